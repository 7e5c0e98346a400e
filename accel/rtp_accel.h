/* rtp_accel.h - building, refitting, measuring and traversing hierarchies.
 *
 * Everything works on plain arrays: positions (xyz float triples), triangles
 * (uint32 index triples) and the on-disk node structs of rtp_nodes.h, so the
 * same code runs on freshly built trees and on trees mapped from a file.
 * Thread safety: build/refit may use OpenMP internally; traversal functions
 * are reentrant and read-only on the tree.
 */
#ifndef RTP_ACCEL_H
#define RTP_ACCEL_H

#include "rtp_base.h"
#include "rtp_nodes.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef enum rtp_builder { RTP_BUILDER_SAH = 0, RTP_BUILDER_LBVH = 1 } rtp_builder;

typedef struct rtp_build_options {
    rtp_builder builder;
    uint32_t max_leaf_size;   /* 0 = default */
    int threads;              /* 0 = all; the result never depends on it */
} rtp_build_options;

/* Limits of every BVH the builders produce and rtp_bvh_validate accepts.
 * RTP_BVH_MAX_DEPTH: no leaf is deeper than this (root depth 0), so a
 * traversal stack of RTP_BVH_MAX_DEPTH entries always suffices. Leaves hold
 * 1..RTP_BVH_MAX_LEAF_SIZE triangles (max_leaf_size is clamped to it; the
 * default is RTP_BVH_DEFAULT_LEAF_SIZE for both builders). */
#define RTP_BVH_MAX_DEPTH 64
#define RTP_BVH_MAX_LEAF_SIZE 255u
#define RTP_BVH_DEFAULT_LEAF_SIZE 4u
#define RTP_BVH_MAX_TRIANGLES 0x7FFFFFFFu /* 2N - 1 node slots fit in uint32 */

/* A built BVH. prim_order[k] is the original index of the k-th triangle in
 * leaf order; callers permute their triangle array with it once
 * (leaf_indices[3k + v] = indices[3 * prim_order[k] + v]). A leaf's `offset`
 * indexes that leaf order, and the leaves met in depth-first order cover
 * [0, prim_count) consecutively. tri_count == 0 gives node_count == 0 and
 * nodes == NULL: callers must not traverse an empty tree. */
typedef struct rtp_bvh {
    rtp_bvh_node *nodes;
    uint32_t node_count;
    uint32_t *prim_order;
    uint32_t prim_count;
} rtp_bvh;

/* Builds over tri_count triangles (indices checked against vertex_count;
 * non-finite coordinates are refused with RTP_ERR_INVALID). SAH: binned SAH
 * (bvh_build.c documents bins, costs and the depth rule); LBVH: Morton codes
 * and a Karras radix tree (bvh_lbvh.c). Uses up to opt->threads OpenMP
 * threads; the result is byte-identical for every thread count. opt may be
 * NULL (SAH, defaults). On failure *out is zeroed. */
rtp_status rtp_bvh_build(const float *positions, uint32_t vertex_count,
                         const uint32_t *indices, uint32_t tri_count,
                         const rtp_build_options *opt, rtp_bvh *out, rtp_error *err);
/* Frees nodes and prim_order and zeroes *bvh (NULL-safe). */
void rtp_bvh_free(rtp_bvh *bvh);

/* Recomputes every box bottom-up from leaf-ordered triangles (indices is the
 * permuted triangle array). Linear in node count, parallel over subtrees
 * (OpenMP), same bits for any thread count. Topology and the leaf order are
 * kept; expects a tree that passed rtp_bvh_validate (no checks here). */
void rtp_bvh_refit(rtp_bvh_node *nodes, uint32_t node_count,
                   const float *positions, const uint32_t *indices);

/* SAH cost (traversal cost 1, intersection cost 1 per triangle, normalised
 * by the root area), so refitted and rebuilt trees compare as numbers:
 *   sum_inner A(n)/A(root) + sum_leaf count(l) * A(l)/A(root).
 * 0 for an empty tree; a zero-area root counts every ratio as 1. */
double rtp_bvh_sah_cost(const rtp_bvh_node *nodes, uint32_t node_count);

/* Structural validation: every triangle exactly once, child > parent,
 * children inside parents, leaves bound their triangles, depth bounded.
 * Precisely: the subtree of node i occupies the contiguous slots [i, end)
 * (left child i + 1, right child `offset` with i + 1 < offset < end), leaf
 * counts are 1..RTP_BVH_MAX_LEAF_SIZE, leaves in depth-first order cover
 * [0, tri_count) consecutively, every box is ordered (min <= max, no NaN)
 * and contains its children's boxes, leaf boxes contain their vertices
 * (exact float comparison; indices are the leaf-ordered triangles), vertex
 * indices < vertex_count, flags == 0, axis <= 2, depth <= RTP_BVH_MAX_DEPTH.
 * Safe on hostile input (reads only inside the given arrays).
 * Returns RTP_OK or RTP_ERR_INVALID naming the node. */
rtp_status rtp_bvh_validate(const rtp_bvh_node *nodes, uint32_t node_count,
                            const float *positions, uint32_t vertex_count,
                            const uint32_t *indices, uint32_t tri_count, rtp_error *err);

/* ---- rays ---- */
typedef struct rtp_ray {
    float org[3];
    float tmin;
    float dir[3];
    float tmax;
} rtp_ray;

typedef struct rtp_hit {
    float t, u, v;       /* barycentrics of vertices 1 and 2 */
    uint32_t prim;       /* leaf-order triangle index; RTP_NO_HIT if none */
} rtp_hit;

#define RTP_NO_HIT 0xFFFFFFFFu

/* Rejects NaN/Inf components and a zero direction (returns 0). */
int rtp_ray_valid(const rtp_ray *r);

/* Closest hit on a BVH. Returns 1 on hit. */
int rtp_bvh_intersect1(const rtp_bvh_node *nodes, const float *positions,
                       const uint32_t *indices, const rtp_ray *ray, rtp_hit *hit);
/* Any hit within [tmin, tmax]: returns 1 if occluded. */
int rtp_bvh_occluded1(const rtp_bvh_node *nodes, const float *positions,
                      const uint32_t *indices, const rtp_ray *ray);

/* Watertight ray/triangle test (Woop, Benthin, Wald 2013). Updates hit when
 * closer than hit->t. Returns 1 on a closer hit. */
int rtp_intersect_triangle(const rtp_ray *ray, const float *p0, const float *p1,
                           const float *p2, rtp_hit *hit);

#ifdef __cplusplus
}
#endif
#endif
