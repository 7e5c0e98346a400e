/* rtp_skd.h - spatial kd-tree (skd, Havran/Herzog/Seidel 2006; the bounding
 * interval hierarchy of Woop/Waechter) over triangles: build, refit, SAH
 * cost and validation, parallel to the BVH API of rtp_accel.h.
 *
 * Every triangle is in exactly one leaf (no splitting of triangles); a node
 * splits its region on one axis with two planes, the left child's upper bound
 * plane[0] and the right child's lower bound plane[1], which may overlap
 * (plane[0] > plane[1]). Node layout and meta bits: rtp_nodes.h. Semantics
 * used by the builder, refit, cost and validator (and expected of traversal):
 *   - The root region is the box (bmin, bmax) stored with the tree.
 *   - Two children (HAS_LEFT | HAS_RIGHT): left at i + 1 with region
 *     [lo, min(hi, plane[0])] on the axis, right at `child` with region
 *     [max(lo, plane[1]), hi]; other axes inherit the parent's region.
 *   - One child (empty-space cut-off; the empty side is not stored): the
 *     child is at i + 1. HAS_LEFT only: region [lo, min(hi, plane[0])];
 *     HAS_RIGHT only: region [max(lo, plane[1]), hi]. The unused plane is written as 0
 *     and ignored; `child` of a one-child node is written as i + 1.
 *   - Leaf (axis bits == RTP_SKD_LEAF, HAS bits 0): triangles
 *     [child, child + (meta >> 4)) in leaf order; count >= 1; both planes
 *     written as 0 and ignored.
 *   - Depth-first: the subtree of node i is the slot range [i, end), so
 *     every child index is greater than its parent's. Leaves met in
 *     depth-first order cover [0, tri_count) consecutively.
 * Thread safety as rtp_accel.h: build/refit use OpenMP inside; the result is
 * byte-identical for any thread count.
 */
#ifndef RTP_SKD_H
#define RTP_SKD_H

#include "rtp_accel.h"

#ifdef __cplusplus
extern "C" {
#endif

/* No leaf is deeper than this (root depth 0; one-child cut-off nodes count),
 * so a traversal stack of RTP_SKD_MAX_DEPTH entries suffices. */
#define RTP_SKD_MAX_DEPTH RTP_MAX_TREE_DEPTH   /* rtp_nodes.h: the format's limits */
#define RTP_SKD_MAX_LEAF_SIZE RTP_MAX_LEAF_SIZE
#define RTP_SKD_DEFAULT_LEAF_SIZE 4u
/* Empty-space cut-off: a one-child node is emitted when the triangles leave
 * more than this fraction of the region's extent empty on one side. */
#define RTP_SKD_CUTOFF 0.15f

typedef struct rtp_skd {
    rtp_skd_node *nodes;
    uint32_t node_count;
    uint32_t *prim_order; /* as rtp_bvh: prim_order[k] = original index of leaf-order triangle k */
    uint32_t prim_count;
    float bmin[3], bmax[3]; /* root region: the triangles' bounds */
} rtp_skd;

/* Binned SAH skd build (skd_build.c documents costs, bins, cut-offs). opt
 * may be NULL; opt->builder is ignored; max_leaf_size and threads as for the
 * BVH. tri_count == 0 gives node_count 0, nodes NULL. */
rtp_status rtp_skd_build(const float *positions, uint32_t vertex_count, const uint32_t *indices,
                         uint32_t tri_count, const rtp_build_options *opt, rtp_skd *out, rtp_error *err);
void rtp_skd_free(rtp_skd *skd);

/* Recomputes every plane bottom-up from the leaf-ordered triangles (indices
 * permuted by prim_order) and the root region (bmin/bmax, written). Planes
 * of two-child nodes become the children's extents on the axis; cut-off
 * planes the child's extent on the cut side. Topology kept; linear in node
 * count; parallel; expects a validated tree. */
void rtp_skd_refit(rtp_skd_node *nodes, uint32_t node_count, const float *positions,
                   const uint32_t *indices, float bmin[3], float bmax[3]);

/* SAH cost with the BVH's constants (1 per node visited including cut-off
 * nodes, 1 per triangle), region areas normalised by the root region. */
double rtp_skd_sah_cost(const rtp_skd_node *nodes, uint32_t node_count, const float bmin[3],
                        const float bmax[3]);

/* Structure as documented above, meta bits, depth <= RTP_SKD_MAX_DEPTH, leaf
 * counts 1..RTP_SKD_MAX_LEAF_SIZE, every triangle exactly once, every vertex
 * inside its leaf's region (so planes are consistent with the triangles),
 * finite planes and root box. Safe on hostile input. */
rtp_status rtp_skd_validate(const rtp_skd_node *nodes, uint32_t node_count, const float bmin[3],
                            const float bmax[3], const float *positions, uint32_t vertex_count,
                            const uint32_t *indices, uint32_t tri_count, rtp_error *err);

#ifdef __cplusplus
}
#endif
#endif
