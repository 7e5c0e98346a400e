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

/* A built BVH. prim_order[k] is the original index of the k-th triangle in
 * leaf order; callers permute their triangle array with it once. */
typedef struct rtp_bvh {
    rtp_bvh_node *nodes;
    uint32_t node_count;
    uint32_t *prim_order;
    uint32_t prim_count;
} rtp_bvh;

rtp_status rtp_bvh_build(const float *positions, uint32_t vertex_count,
                         const uint32_t *indices, uint32_t tri_count,
                         const rtp_build_options *opt, rtp_bvh *out, rtp_error *err);
void rtp_bvh_free(rtp_bvh *bvh);

/* Recomputes every box bottom-up from leaf-ordered triangles (indices is the
 * permuted triangle array). Linear in node count. */
void rtp_bvh_refit(rtp_bvh_node *nodes, uint32_t node_count,
                   const float *positions, const uint32_t *indices);

/* SAH cost (traversal cost 1, intersection cost 1 per triangle, normalised
 * by the root area), so refitted and rebuilt trees compare as numbers. */
double rtp_bvh_sah_cost(const rtp_bvh_node *nodes, uint32_t node_count);

/* Structural validation: every triangle exactly once, child > parent,
 * children inside parents, leaves bound their triangles, depth bounded.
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
