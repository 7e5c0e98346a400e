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

/* Depth bound of every stored tree (root depth 0): readers refuse deeper
 * trees, so traversal stacks of RTP_MAX_TREE_DEPTH + 1 entries never overflow. */
#define RTP_MAX_TREE_DEPTH 64

#define RTP_SKD_LEAF 3u
#define RTP_SKD_HAS_LEFT 4u
#define RTP_SKD_HAS_RIGHT 8u

#ifdef __cplusplus
}
#endif
#endif
