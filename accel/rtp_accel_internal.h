/* rtp_accel_internal.h - shared by accel/ translation units only.
 *
 * The triangle test and the slab test live here as static inline functions
 * so every traversal (BVH2, wide BVH, skd, packets) inlines the very same
 * float operations. That is what makes the modes agree bit for bit: the
 * SIMD kernels in traverse_packet.c repeat these operations in the same
 * order (no FMA contraction: the build is ISO C11, where GCC's default is
 * -ffp-contract=off), and every traversal resolves equal distances the same
 * way (rtp_hit_better: smaller t, then smaller primitive index), so the
 * answer does not depend on the order in which leaves are visited. */
#ifndef RTP_ACCEL_INTERNAL_H
#define RTP_ACCEL_INTERNAL_H

#include "rtp_accel.h"

#include <math.h>
#if !defined(RTPACK_NO_SIMD) && defined(__AVX__)
#include <immintrin.h>
#endif

/* Per-ray precomputation: the shear of the watertight test and the
 * reciprocal direction of the slab test. */
typedef struct rtp_ray_pre {
    float org[3];
    float inv[3];
    int neg[3]; /* sign bit of the direction: -0.0 counts as negative, like 1/-0 = -inf */
    int kx, ky, kz;
    float sx, sy, sz;
} rtp_ray_pre;

void rtp_ray_prepare(const rtp_ray *r, rtp_ray_pre *p);

/* rtp_ray_valid and rtp_ray_prepare inline, for the single-ray traversals:
 * called through intersect.c, the prepared ray came back through memory
 * written as 4-byte stores and read as wider loads, which cannot forward
 * (8% of the wide traversal on the cloth, beside the call itself). */
static inline int rtp_ray_valid_i(const rtp_ray *r)
{
    for (int k = 0; k < 3; k++)
        if (!isfinite(r->org[k]) || !isfinite(r->dir[k])) return 0;
    if (r->dir[0] == 0 && r->dir[1] == 0 && r->dir[2] == 0) return 0;
    /* tmax may be +inf (the usual "no limit"); tmin must be finite. */
    if (!isfinite(r->tmin) || isnan(r->tmax) || r->tmin < 0 || r->tmax < r->tmin) return 0;
    return 1;
}

static inline void rtp_ray_prepare_i(const rtp_ray *r, rtp_ray_pre *p)
{
    const float *d = r->dir;
    int kz = 0;
    if (fabsf(d[1]) > fabsf(d[kz])) kz = 1;
    if (fabsf(d[2]) > fabsf(d[kz])) kz = 2;
    int kx = kz == 2 ? 0 : kz + 1;
    int ky = kx == 2 ? 0 : kx + 1;
    if (d[kz] < 0) {
        int t = kx;
        kx = ky;
        ky = t;
    }
    p->kx = kx;
    p->ky = ky;
    p->kz = kz;
#if !defined(RTPACK_NO_SIMD) && defined(__AVX__)
    /* The six divisions as one vector division: IEEE division is correctly
     * rounded either way, so these are the scalar quotients' bits, and a
     * single ray (the wide BVH's) cannot hide six serial divides. */
    float q[8];
    _mm256_storeu_ps(q, _mm256_div_ps(_mm256_setr_ps(1.0f, 1.0f, 1.0f, d[kx], d[ky], 1.0f, 1.0f, 1.0f),
                                      _mm256_setr_ps(d[0], d[1], d[2], d[kz], d[kz], d[kz], 1.0f, 1.0f)));
    p->sx = q[3];
    p->sy = q[4];
    p->sz = q[5];
    for (int k = 0; k < 3; k++) {
        p->org[k] = r->org[k];
        p->inv[k] = q[k]; /* +-inf for +-0: the slab test handles it */
        p->neg[k] = signbit(d[k]) != 0;
    }
#else
    p->sx = d[kx] / d[kz];
    p->sy = d[ky] / d[kz];
    p->sz = 1.0f / d[kz];
    for (int k = 0; k < 3; k++) {
        p->org[k] = r->org[k];
        p->inv[k] = 1.0f / d[k]; /* +-inf for +-0: the slab test handles it */
        p->neg[k] = signbit(d[k]) != 0;
    }
#endif
}

/* gamma(3), gamma(n) = n u / (1 - n u), u = 2^-24 (pbrt-v4): the relative
 * error bound of a slab distance. */
#define RTP_GAMMA3 (3.0f * 0x1p-24f / (1.0f - 3.0f * 0x1p-24f))
/* Far distances times 1 + 2 gamma(3); the matching lower bound for
 * distances that bound an interval from below (skd planes), 1 - 2 gamma(3). */
#define RTP_FAR_SCALE (1.0f + 2.0f * RTP_GAMMA3)
#define RTP_NEAR_SCALE (1.0f - 2.0f * RTP_GAMMA3)

/* Boxes are culled against the closest hit times this factor (and stack
 * entries on pop likewise): a box whose entry lies barely beyond the current
 * hit may still hold a triangle whose computed t ties or beats it (the
 * triangle's and the box's distances carry different rounding errors, and a
 * triangle on a box face meets it at the same true distance). Without the
 * margin whether such a triangle is found would depend on the visiting
 * order, and the modes could disagree. */
#define RTP_CULL_SCALE (1.0f + 0x1p-16f)

/* The same margin at the interval's near end: boxes are tested from
 * tmin * RTP_TMIN_SCALE (still 0 for tmin = 0), triangles from tmin. A
 * triangle's computed t and its box's computed exit carry different
 * rounding errors too (more so when t is small against the triangle's
 * size: the watertight test's T cancels), so a box whose computed exit
 * lies barely before tmin may hold a triangle whose t is >= tmin; without
 * the margin every kernel alike refused such a hit (an interval starting
 * exactly at a hit), which the brute-force any-hit test found. */
#define RTP_TMIN_SCALE (1.0f - 0x1p-16f)

/* Traversal stack entries. Validated trees are at most RTP_MAX_TREE_DEPTH
 * deep, and a depth-first traversal keeps at most one entry per level for
 * a binary tree (seven for BVH8), so these sizes leave a wide margin; a
 * push onto a full stack is dropped (defined behaviour, never an overflow)
 * and can only happen on trees the validator refuses. */
#define RTP_STACK_SIZE 128
#define RTP_WIDE_STACK_SIZE (7 * RTP_MAX_TREE_DEPTH + 8)

/* Is (t, prim) a better hit than h? Closest first, ties to the smaller
 * primitive index, so every traversal order gives the same answer. */
static inline int rtp_hit_better(float t, uint32_t prim, const rtp_hit *h)
{
    return t < h->t || (t == h->t && prim < h->prim);
}

/* The three edge functions in double precision (Woop et al. section 3.3). */
void rtp_edge_double(float Ax, float Ay, float Bx, float By, float Cx, float Cy, float *U, float *V, float *W);

/* Watertight ray/triangle test (Woop, Benthin, Wald 2013). On a hit with
 * tmin <= t <= tmax returns 1 and t, u, v (the caller decides whether it is
 * better). The SIMD copies in traverse_packet.c and bvh_wide.c follow these
 * operations one for one. */
static inline int rtp_tri_test(const rtp_ray_pre *p, float tmin, float tmax, const float *p0, const float *p1,
                               const float *p2, float *t_out, float *u_out, float *v_out)
{
    const int kx = p->kx, ky = p->ky, kz = p->kz;
    const float ax = p0[kx] - p->org[kx], ay = p0[ky] - p->org[ky], az = p0[kz] - p->org[kz];
    const float bx = p1[kx] - p->org[kx], by = p1[ky] - p->org[ky], bz = p1[kz] - p->org[kz];
    const float cx = p2[kx] - p->org[kx], cy = p2[ky] - p->org[ky], cz = p2[kz] - p->org[kz];
    const float Ax = ax - p->sx * az, Ay = ay - p->sy * az;
    const float Bx = bx - p->sx * bz, By = by - p->sy * bz;
    const float Cx = cx - p->sx * cz, Cy = cy - p->sy * cz;
    float U = Cx * By - Cy * Bx;
    float V = Ax * Cy - Ay * Cx;
    float W = Bx * Ay - By * Ax;
    if (U == 0.0f || V == 0.0f || W == 0.0f) rtp_edge_double(Ax, Ay, Bx, By, Cx, Cy, &U, &V, &W);
    if ((U < 0.0f || V < 0.0f || W < 0.0f) && (U > 0.0f || V > 0.0f || W > 0.0f)) return 0;
    const float det = U + V + W;
    if (det == 0.0f) return 0;
    const float Az = p->sz * az, Bz = p->sz * bz, Cz = p->sz * cz;
    const float T = U * Az + V * Bz + W * Cz;
    const float rcp = 1.0f / det;
    const float t = T * rcp;
    if (!(t >= tmin && t <= tmax)) return 0;
    *t_out = t;
    *u_out = V * rcp;
    *v_out = W * rcp;
    return 1;
}

/* Tests leaf-order triangle i and keeps it in hit when better. */
static inline int rtp_tri_update(const rtp_ray_pre *p, float tmin, const float *pos, const uint32_t *idx, uint32_t i,
                                 rtp_hit *hit)
{
    const uint32_t *tri = idx + (size_t)i * 3;
    float t, u, v;
    if (!rtp_tri_test(p, tmin, hit->t, pos + (size_t)tri[0] * 3, pos + (size_t)tri[1] * 3, pos + (size_t)tri[2] * 3,
                      &t, &u, &v))
        return 0;
    if (!rtp_hit_better(t, i, hit)) return 0;
    hit->t = t;
    hit->u = u;
    hit->v = v;
    hit->prim = i;
    return 1;
}

/* Conservative slab test (Ize 2013; pbrt-v4's 1 + 2*gamma(3) on the far
 * distance). A NaN from 0 * inf (origin on a slab plane, direction +-0 on
 * that axis) fails every comparison and so leaves the interval unchanged,
 * which is the conservative answer. Returns 1 and the entry distance when
 * the box overlaps [tmin, tmax]. */
static inline int rtp_slab(const rtp_ray_pre *p, const float bmin[3], const float bmax[3], float tmin, float tmax,
                           float *t_enter)
{
    float t0 = tmin, t1 = tmax;
    for (int k = 0; k < 3; k++) {
        float tn = ((p->neg[k] ? bmax[k] : bmin[k]) - p->org[k]) * p->inv[k];
        float tf = ((p->neg[k] ? bmin[k] : bmax[k]) - p->org[k]) * p->inv[k];
        tf *= RTP_FAR_SCALE;
        t0 = tn > t0 ? tn : t0;
        t1 = tf < t1 ? tf : t1;
    }
    *t_enter = t0;
    return t0 <= t1;
}

/* Conservative parametric interval [t0, t1] of a ray in a box (the skd's
 * root region); traverse_skd.c. */
int rtp_skd_root_interval(const rtp_ray_pre *p, const float bmin[3], const float bmax[3], float tmin, float tmax,
                          float *t0, float *t1);

/* Frustum of a ray packet with a common origin whose directions all have
 * the same nonzero sign on axis k: the four planes through the origin that
 * bound the rays' projections (d[u]/d[k], d[v]/d[k]) onto the plane
 * d[k] = sign. n[i] points inward; a point x is outside plane i when
 * dot(n[i], x - org) < 0. */
typedef struct rtp_frustum {
    float org[3];
    float n[4][3];
    int valid;
} rtp_frustum;

/* ---- build plumbing (bvh_build.c; used by bvh_lbvh.c, skd_build.c and
 * compile.c too) ---- */

/* Threads a build runs on: requested when > 0, else OpenMP's default; >= 1. */
int rtp_accel_threads_(int requested);
/* Every builder's input check: at most RTP_BVH_MAX_TRIANGLES triangles,
 * positions and indices given, every index below vertex_count (the first
 * bad one named, whatever the thread count). */
rtp_status rtp_accel_check_input_(const float *positions, uint32_t vertex_count, const uint32_t *indices,
                                  uint32_t tri_count, int threads, rtp_error *err);
/* The LBVH builder behind rtp_bvh_build (bvh_lbvh.c); input checked. */
rtp_status rtp_bvh_build_lbvh_(const float *positions, const uint32_t *indices, uint32_t tri_count,
                               const rtp_build_options *opt, rtp_bvh *out, rtp_error *err);

#endif
