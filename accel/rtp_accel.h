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
 * 1..RTP_BVH_MAX_LEAF_SIZE triangles (SAH: max_leaf_size, default
 * RTP_BVH_DEFAULT_LEAF_SIZE, clamped to the maximum; the SAH cost decides
 * below it. LBVH: always one triangle per leaf, max_leaf_size ignored). */
#define RTP_BVH_MAX_DEPTH RTP_MAX_TREE_DEPTH   /* rtp_nodes.h: the format's limits */
#define RTP_BVH_MAX_LEAF_SIZE RTP_MAX_LEAF_SIZE
#define RTP_BVH_DEFAULT_LEAF_SIZE 4u
#define RTP_BVH_MAX_TRIANGLES 0x7FFFFFFFu /* 2N - 1 node slots fit in uint32 */

/* A built BVH. prim_order[k] is the original index of the k-th triangle in
 * leaf order; callers permute their triangle array with it once
 * (leaf_indices[3k + v] = indices[3 * prim_order[k] + v]). A leaf's `offset`
 * indexes that leaf order, and the leaves met in depth-first order cover
 * [0, prim_count) consecutively. tri_count == 0 gives node_count == 0 and
 * nodes == NULL: callers must not traverse an empty tree. Both arrays come
 * from rtp_big_alloc (huge pages: a fresh build's first touch is most of
 * its cost otherwise) and are released with rtp_bvh_free, or each with
 * rtp_big_free; never with free(). */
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

/* Closest hit on a BVH. Returns 1 on hit. A hit is a triangle whose
 * watertight test (rtp_intersect_triangle's) gives tmin <= t <= tmax: both
 * ends of the interval are closed. */
int rtp_bvh_intersect1(const rtp_bvh_node *nodes, const float *positions,
                       const uint32_t *indices, const rtp_ray *ray, rtp_hit *hit);

/* Any hit (occlusion). Every any-hit function of accel/ (single rays and
 * packets, BVH2, BVH8 and skd) keeps one convention: a ray is occluded iff
 * some triangle's watertight test gives a t with tmin <= t <= tmax, the
 * same closed interval, and the same t, as the closest-hit functions, so
 * occluded1(ray) == intersect1(ray) on the same structure for every ray; a
 * ray refused by rtp_ray_valid is not occluded. The first hit found ends
 * the ray: children are visited in no particular order and no distance is
 * kept. Returns 1 if occluded. Boxes are culled with relative margins at
 * both ends of the interval (tmin * (1 - 2^-16), tmax * (1 + 2^-16)), so a
 * hit is found whenever its computed t and its box's computed distances
 * differ by less than that; tests/test_occluded.c checks the answers
 * against a brute-force loop over every triangle, intervals ending exactly
 * at a hit included. */
int rtp_bvh_occluded1(const rtp_bvh_node *nodes, const float *positions,
                      const uint32_t *indices, const rtp_ray *ray);

/* Watertight ray/triangle test (Woop, Benthin, Wald 2013). Updates hit when
 * closer than hit->t. Returns 1 on a closer hit. */
int rtp_intersect_triangle(const rtp_ray *ray, const float *p0, const float *p1,
                           const float *p2, rtp_hit *hit);

/* ---- traversal: robust secondary rays, skd, packets ----
 * Every traversal below answers exactly like rtp_bvh_intersect1 on the same
 * triangles: the closest hit, ties in t broken towards the smaller
 * leaf-order primitive index, so the order of visiting leaves never
 * changes the answer. Invalid rays (rtp_ray_valid) are refused: no hit,
 * nothing read. */

/* Moves a hit point p off its surface along the unit normal n (pointing to
 * the side the new ray leaves towards) so the new ray does not hit the
 * surface it starts on (Waechter and Binder, Ray Tracing Gems ch. 6). Use
 * with tmin = 0. out may alias p. */
void rtp_offset_ray_origin(const float p[3], const float n[3], float out[3]);

/* Closest hit / any hit on a spatial kd-tree (rtp_skd.h) with root region
 * (bmin, bmax). prim in hit is the skd's leaf-order index. */
int rtp_skd_intersect1(const rtp_skd_node *nodes, const float bmin[3], const float bmax[3],
                       const float *positions, const uint32_t *indices, const rtp_ray *ray, rtp_hit *hit);
int rtp_skd_occluded1(const rtp_skd_node *nodes, const float bmin[3], const float bmax[3],
                      const float *positions, const uint32_t *indices, const rtp_ray *ray);

/* A packet of up to RTP_PACKET_MAX rays in SoA layout (32-byte aligned
 * arrays; the packet may live in any memory, the hits need 32-byte
 * alignment: declared objects or aligned_alloc, not plain malloc). Rays are traced in groups of 8 AVX2 lanes: size 4 (2x2) is one
 * group with lanes 4..7 masked off; larger sizes (64 = 8x8, 256 = 16x16) are
 * large packets with frustum culling (traverse_packet.c). The scalar build
 * (RTPACK_NO_SIMD) traces every packet as single rays. Rays whose bit in `active` is clear are not traced
 * and get RTP_NO_HIT. Ray i of an 8x8/16x16 packet should be pixel
 * (i % w, i / w): coherence is what makes packets fast, not correctness. */
#define RTP_PACKET_MAX 256
#ifdef __cplusplus
#define RTP_ALIGN32 alignas(32)
#else
#define RTP_ALIGN32 _Alignas(32)
#endif
typedef struct rtp_ray_packet {
    RTP_ALIGN32 float ox[RTP_PACKET_MAX];
    RTP_ALIGN32 float oy[RTP_PACKET_MAX];
    RTP_ALIGN32 float oz[RTP_PACKET_MAX];
    RTP_ALIGN32 float dx[RTP_PACKET_MAX];
    RTP_ALIGN32 float dy[RTP_PACKET_MAX];
    RTP_ALIGN32 float dz[RTP_PACKET_MAX];
    RTP_ALIGN32 float tmin[RTP_PACKET_MAX];
    RTP_ALIGN32 float tmax[RTP_PACKET_MAX];
    uint32_t active[RTP_PACKET_MAX / 32];
    uint32_t size; /* 1..RTP_PACKET_MAX */
} rtp_ray_packet;

typedef struct rtp_packet_hits {
    RTP_ALIGN32 float t[RTP_PACKET_MAX];
    RTP_ALIGN32 float u[RTP_PACKET_MAX];
    RTP_ALIGN32 float v[RTP_PACKET_MAX];
    RTP_ALIGN32 uint32_t prim[RTP_PACKET_MAX];
} rtp_packet_hits;

/* Counters of how packets were traced; accumulate over calls (the caller
 * zeroes them; not thread-safe: one per thread, then add up). */
typedef struct rtp_packet_stats {
    uint64_t packets;         /* calls */
    uint64_t invalid_rays;    /* active rays refused by rtp_ray_valid */
    uint64_t frustum;         /* large packets traced with a bounding frustum */
    uint64_t no_frustum;      /* BVH large packets without one (no common origin, or the
                                 dominant axis changes sign): per-ray box tests only */
    uint64_t octant_split;    /* skd large packets whose rays span several octants: split */
    uint64_t octant_parts;    /* one-octant sub-packets those splits produced */
    uint64_t small_fallback;  /* skd large packets (or parts) without a common origin:
                                 no inverse frustum, traced as 2x2 packets */
    uint64_t frustum_culled;  /* nodes (BVH) / triangles (skd) culled by the frustum */
} rtp_packet_stats;

/* The kernels packets run on: "avx512" (large BVH2 packets on 16 lanes,
 * when the CPU has AVX-512 F/VL/BW/DQ and RTPACK_SIMD is not "avx2" in the
 * environment at the first call), "avx2", or "scalar" (RTPACK_NO_SIMD).
 * The answers are the same on all of them. */
const char *rtp_packet_simd(void);

/* Sets ray i of a packet from a single ray (and marks it active). Inline:
 * as a call per ray it cost a fifth of an 8x8 packet's time. */
static inline void rtp_packet_set(rtp_ray_packet *pk, uint32_t i, const rtp_ray *r)
{
    pk->ox[i] = r->org[0], pk->oy[i] = r->org[1], pk->oz[i] = r->org[2];
    pk->dx[i] = r->dir[0], pk->dy[i] = r->dir[1], pk->dz[i] = r->dir[2];
    pk->tmin[i] = r->tmin, pk->tmax[i] = r->tmax;
    pk->active[i >> 5] |= 1u << (i & 31);
}

/* Ray i of a packet as a single ray (rtp_packet_set's inverse, activity aside). */
static inline rtp_ray rtp_packet_get(const rtp_ray_packet *pk, uint32_t i)
{
    const rtp_ray r = {{pk->ox[i], pk->oy[i], pk->oz[i]}, pk->tmin[i], {pk->dx[i], pk->dy[i], pk->dz[i]}, pk->tmax[i]};
    return r;
}

/* Closest hits of every active ray; returns the number of rays that hit.
 * stats may be NULL. */
uint32_t rtp_bvh_intersect_packet(const rtp_bvh_node *nodes, const float *positions, const uint32_t *indices,
                                  const rtp_ray_packet *pk, rtp_packet_hits *hits, rtp_packet_stats *stats);
uint32_t rtp_skd_intersect_packet(const rtp_skd_node *nodes, const float bmin[3], const float bmax[3],
                                  const float *positions, const uint32_t *indices, const rtp_ray_packet *pk,
                                  rtp_packet_hits *hits, rtp_packet_stats *stats);

/* Any hit of every active ray of a packet (the any-hit convention above):
 * bit i of occluded (RTP_PACKET_MAX / 32 words, every word written) is set
 * iff ray i is active, valid and occluded; returns the number set. The
 * packet needs no coherence: AO, shadow and bounce rays with different
 * origins and directions are what it is for. Sizes 1..4 (2x2) run the 2x2
 * kernel, larger ones groups of 8 lanes (two groups, 16 rays, are one
 * 16-lane group on the AVX-512 kernel when rtp_packet_simd says "avx512")
 * with the closest-hit packet kernels' traversal: each lane has its own
 * termination bit, leaves the traversal at the end of the first leaf that
 * hits it, and the packet stops when every lane has. Packets of 64 or 256
 * rays with a common origin also get the frustum culling. Reentrant and
 * read-only on the tree (stats: one per thread); the packet and occluded
 * may be in any memory. The scalar build traces single rays. */
uint32_t rtp_bvh_occluded_packet(const rtp_bvh_node *nodes, const float *positions, const uint32_t *indices,
                                 const rtp_ray_packet *pk, uint32_t occluded[RTP_PACKET_MAX / 32],
                                 rtp_packet_stats *stats);

#ifdef __cplusplus
}
#endif
#endif
