/* rtp_nodes.h - hierarchy nodes exactly as they lie in a .rtpack file.
 *
 * accel/ builds, refits and traverses these structs in place, straight from
 * the file mapping; format/ validates them at open. Little-endian, no
 * pointers, no padding. Changing a field here is a format change (FORMAT.md).
 */
#ifndef RTP_NODES_H
#define RTP_NODES_H

#include <stddef.h>
#include <stdint.h>

#include "rtp_base.h"

#ifdef __cplusplus
extern "C" {
#define RTP_STATIC_ASSERT(c, m) static_assert(c, m)
#else
#define RTP_STATIC_ASSERT(c, m) _Static_assert(c, m)
#endif

/* BVH2 node, 32 bytes. Nodes are stored depth-first: an inner node's left
 * child is the next node (i + 1) and its right child is at `offset`, so every
 * child index is greater than its parent's (no cycles; refit is one reverse
 * sweep). Leaves reference `count` consecutive triangles starting at
 * `offset` in the leaf-ordered triangle array (no index indirection).
 *   count == 0: inner node; axis = split axis (0,1,2) used to order children.
 *   count  > 0: leaf. */
typedef struct rtp_bvh_node {
    float bmin[3];
    uint32_t offset;
    float bmax[3];
    uint16_t count;
    uint8_t axis;
    uint8_t flags;  /* reserved, must be zero */
} rtp_bvh_node;

RTP_STATIC_ASSERT(sizeof(rtp_bvh_node) == 32, "BVH node is 32 bytes on disk");
RTP_STATIC_ASSERT(offsetof(rtp_bvh_node, offset) == 12, "layout");
RTP_STATIC_ASSERT(offsetof(rtp_bvh_node, bmax) == 16, "layout");
RTP_STATIC_ASSERT(offsetof(rtp_bvh_node, count) == 28, "layout");

/* Spatial kd-tree (skd) node, 16 bytes: two planes on one axis, the left
 * child's upper bound and the right child's lower bound (they may overlap).
 * Depth-first like the BVH: the first child is at i + 1, the second at
 * `child`. `meta` bits 0-1: axis 0..2, or 3 for a leaf; bits 2-3: which
 * children exist (bit 2 left, bit 3 right; an empty side is not stored, so
 * an inner node with a single child has it at i + 1); bits 4-31 for a leaf:
 * triangle count, and `child` is then the first triangle. The root's box is
 * stored once per hierarchy (RTP_SEC_HIERARCHY header), not per node. */
typedef struct rtp_skd_node {
    float plane[2];
    uint32_t child;
    uint32_t meta;
} rtp_skd_node;

RTP_STATIC_ASSERT(sizeof(rtp_skd_node) == 16, "skd node is 16 bytes on disk");

/* Limits every kernel relies on, part of the format (FORMAT.md, "1.0
 * (reader rule)"): never change them without a format change.
 * RTP_MAX_TREE_DEPTH: no node deeper (root depth 0), so traversal stacks of
 * RTP_MAX_TREE_DEPTH + 1 entries never overflow. RTP_MAX_LEAF_SIZE: a leaf
 * (BVH2 or skd) holds 1..255 triangles: the packet kernels keep per-leaf
 * state in arrays of 256 and the BVH8 keeps leaf counts in a byte. */
#define RTP_MAX_TREE_DEPTH 64
#define RTP_MAX_LEAF_SIZE 255u

#define RTP_SKD_LEAF 3u
#define RTP_SKD_HAS_LEFT 4u
#define RTP_SKD_HAS_RIGHT 8u
#define RTP_SKD_COUNT_SHIFT 4

/* The structural validator of the node layouts, shared by the reader (at
 * open) and accel/ (rtp_bvh_validate, rtp_skd_validate, the builders'
 * tests, rtp_wide_build's input): every rule a traversal, refit or
 * collapse relies on for memory safety and termination, in one pass over
 * the nodes (linear time, no allocation, reads only nodes[0 .. node_count)).
 * The rules (FORMAT.md "BVH2 node", "skd node"):
 *  - tri_count == 0 exactly when node_count == 0;
 *  - pre-order layout: the subtree of node i occupies the slots [i, end),
 *    its first child is i + 1 and a second child c lies in (i + 1, end), so
 *    the walk meets node i as the i-th node, every node exactly once: a node
 *    reached twice (a DAG) or never fails at once, before anything below it;
 *  - depth <= RTP_MAX_TREE_DEPTH;
 *  - leaves hold 1..RTP_MAX_LEAF_SIZE triangles and, in walk order, cover
 *    [0, tri_count) consecutively;
 *  - BVH2: flags zero, axis 0..2. skd: meta bits 0-1 axis or leaf; inner
 *    nodes have bits 4-31 zero and at least one of bits 2-3; a one-child
 *    node's `child` is i + 1; a leaf has bits 2-3 zero.
 * Boxes and planes are not looked at (a NaN only makes rays miss);
 * rtp_bvh_validate / rtp_skd_validate add the geometric checks. On failure
 * the message names the node ("node 17: ..."); callers prefix the file. */
rtp_status rtp_bvh_check_nodes(const rtp_bvh_node *nodes, uint32_t node_count, uint32_t tri_count, rtp_error *err);
rtp_status rtp_skd_check_nodes(const rtp_skd_node *nodes, uint32_t node_count, uint32_t tri_count, rtp_error *err);

#ifdef __cplusplus
}
#endif
#endif
