/* rtp_wide_block.h - one ray against the wide tree: its per-ray constants
 * (wray), the test of one node's eight children (node_test), of one
 * triangle block (block_test) and of a leaf's blocks (leaf_test), shared by
 * the single-ray traversals (bvh_wide.c) and the packet kernels on the BVH8
 * (traverse_packet.c: the large-packet kernel runs the block test lane by
 * lane where few rays of a group reach a leaf, the secondary kernels run
 * node and leaf tests ray by ray), so all answer with the very same
 * operations.
 *
 * Up to eight triangles on the eight AVX2 lanes, lane by lane the
 * operations of rtp_tri_test (separate mul/sub intrinsics, and ISO C11
 * builds do not contract them into FMAs). Lanes where an edge function is
 * exactly zero are left to the caller (block_test's *slow), which runs the
 * scalar rtp_tri_test on them (block_lane) so its double-precision fallback
 * decides them; every hit lane goes through rtp_hit_better. */
#ifndef RTP_WIDE_BLOCK_H
#define RTP_WIDE_BLOCK_H

#include "rtp_accel_internal.h"
#include "rtp_wide.h"

#if !defined(RTPACK_NO_SIMD) && defined(__AVX2__) && defined(__FMA__)
#define WIDE_AVX2 1
#include <immintrin.h>
#endif

/* Lane j of block blk (m triangles, first one `prim`) with the scalar
 * test: the NO_SIMD path for every lane, the AVX2 path for lanes that need
 * the double-precision edge functions. */
static inline int block_lane(const rtp_ray_pre *p, float tmin, const float *blk, uint32_t m, uint32_t j, uint32_t prim,
                             rtp_hit *hit)
{
    float v[3][3], t, u, w;
    for (int i = 0; i < 3; i++)
        for (int k = 0; k < 3; k++) v[i][k] = blk[(size_t)(i * 3 + k) * m + j];
    if (!rtp_tri_test(p, tmin, hit->t, v[0], v[1], v[2], &t, &u, &w) || !rtp_hit_better(t, prim, hit)) return 0;
    hit->t = t;
    hit->u = u;
    hit->v = w;
    hit->prim = prim;
    return 1;
}

/* A child's float node (four lines) or triangle blocks, fetched ahead of
 * use: a pushed child while nearer siblings are traced (large packets),
 * the inner children an occlusion ray reaches while it tests the node's
 * leaves (bvh_wide.c). The blocks are 36 bytes a triangle and mostly not in
 * any cache when a packet first reaches them. */
static inline void wide_prefetch(const rtp_wide *w, uint32_t ref, uint32_t cnt)
{
    if (!cnt) {
        const char *p = (const char *)&w->fnodes[ref];
        for (int l = 0; l < 4; l++) __builtin_prefetch(p + 64 * l);
        return;
    }
    /* Addresses as integers: rounding down to the line, or stepping past
     * the end, would be out-of-object pointer arithmetic. */
    const uintptr_t e = (uintptr_t)(w->tris + (size_t)(ref + cnt) * 9);
    for (uintptr_t a = (uintptr_t)(w->tris + (size_t)ref * 9) & ~(uintptr_t)63; a < e; a += 64)
        __builtin_prefetch((const char *)a);
}

/* A ray's constants for the wide tree, set once per ray (wray_init, which
 * also makes its rtp_ray_pre): the
 * rows of a float node that hold its near and far planes (0..2 lower
 * bounds, 3..5 upper, by the direction's signs), and for the block test
 * the origin and shear in kx, ky, kz order, broadcast. */
typedef struct wray {
#ifdef WIDE_AVX2
    __m256 o[3], s[3];
#endif
    int k[3];
    int near[3], far[3];
    float invf[3]; /* inv * RTP_FAR_SCALE: the far planes' reciprocal (node_test) */
} wray;

static inline void wray_init(const rtp_ray *ray, rtp_ray_pre *p, wray *r)
{
    rtp_ray_prepare_i(ray, p);
    r->k[0] = p->kx, r->k[1] = p->ky, r->k[2] = p->kz;
    for (int k = 0; k < 3; k++) {
        r->near[k] = p->neg[k] ? 3 + k : k;
        r->far[k] = p->neg[k] ? k : 3 + k;
        r->invf[k] = p->inv[k] * RTP_FAR_SCALE;
    }
#ifdef WIDE_AVX2
    r->s[0] = _mm256_set1_ps(p->sx), r->s[1] = _mm256_set1_ps(p->sy), r->s[2] = _mm256_set1_ps(p->sz);
    for (int k = 0; k < 3; k++) r->o[k] = _mm256_set1_ps(p->org[r->k[k]]);
#endif
}

#ifdef WIDE_AVX2

/* Lanes 0..m-1 of a block as a mask. */
static inline __m256 block_live(uint32_t m)
{
    return _mm256_castsi256_ps(_mm256_cmpgt_epi32(_mm256_set1_epi32((int)m), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7)));
}

/* The first step of rtp_tri_test: the block's vertices relative to the
 * ray origin in kx, ky, kz order (ax ay az bx by bz cx cy cz). It only
 * depends on the origin and the axis order, so rays sharing both (a
 * primary packet) can share it. */
static inline void block_rows(const float *blk, uint32_t m, const int k[3], const __m256 o[3], __m256 d[9])
{
    /* Whole 8-float loads, not masked ones: a row of m < 8 triangles runs
     * on into the next row (or, for the very last row, into the 32 zero
     * bytes rtp_wide_build allocates past the blocks), and lanes m..7 are
     * masked off by block_live in every decision of block_hit. Same
     * answers; a few percent on single occlusion rays (bench_trace AO
     * pass, three runs each under load: grid1m 0.91-0.96x of
     * rtcOccluded1 with masked loads, 0.94-0.99x with these). */
    for (int v = 0; v < 3; v++)
        for (int a = 0; a < 3; a++) d[3 * v + a] = _mm256_sub_ps(_mm256_loadu_ps(blk + (size_t)(v * 3 + k[a]) * m), o[a]);
}

/* The rest of rtp_tri_test, operation for operation, on the rows of a
 * block of m triangles starting at leaf-order triangle s (sx, sy, sz:
 * the ray's shear). Returns 1 when hit improved (any: 1 as soon as a lane
 * hits, hit untouched); lanes with a zero edge function, not decided here,
 * in *slow. */
static inline int block_hit(const __m256 d[9], uint32_t m, uint32_t s, const __m256 sh[3], float tmin, rtp_hit *hit,
                            int any, unsigned *slow)
{
    const __m256 ax = d[0], ay = d[1], az = d[2], bx = d[3], by = d[4], bz = d[5], cx = d[6], cy = d[7], cz = d[8];
    const __m256 Ax = _mm256_sub_ps(ax, _mm256_mul_ps(sh[0], az)), Ay = _mm256_sub_ps(ay, _mm256_mul_ps(sh[1], az));
    const __m256 Bx = _mm256_sub_ps(bx, _mm256_mul_ps(sh[0], bz)), By = _mm256_sub_ps(by, _mm256_mul_ps(sh[1], bz));
    const __m256 Cx = _mm256_sub_ps(cx, _mm256_mul_ps(sh[0], cz)), Cy = _mm256_sub_ps(cy, _mm256_mul_ps(sh[1], cz));
    const __m256 U = _mm256_sub_ps(_mm256_mul_ps(Cx, By), _mm256_mul_ps(Cy, Bx));
    const __m256 V = _mm256_sub_ps(_mm256_mul_ps(Ax, Cy), _mm256_mul_ps(Ay, Cx));
    const __m256 W = _mm256_sub_ps(_mm256_mul_ps(Bx, Ay), _mm256_mul_ps(By, Ax));
    const __m256 zero = _mm256_setzero_ps(), live = block_live(m);
    const __m256 edge0 = _mm256_or_ps(_mm256_or_ps(_mm256_cmp_ps(U, zero, _CMP_EQ_OQ), _mm256_cmp_ps(V, zero, _CMP_EQ_OQ)),
                                      _mm256_cmp_ps(W, zero, _CMP_EQ_OQ));
    const __m256 neg = _mm256_or_ps(_mm256_or_ps(_mm256_cmp_ps(U, zero, _CMP_LT_OQ), _mm256_cmp_ps(V, zero, _CMP_LT_OQ)),
                                    _mm256_cmp_ps(W, zero, _CMP_LT_OQ));
    const __m256 pos = _mm256_or_ps(_mm256_or_ps(_mm256_cmp_ps(U, zero, _CMP_GT_OQ), _mm256_cmp_ps(V, zero, _CMP_GT_OQ)),
                                    _mm256_cmp_ps(W, zero, _CMP_GT_OQ));
    *slow = (unsigned)_mm256_movemask_ps(_mm256_and_ps(edge0, live));
    /* Lanes still in the running: live, no zero edge, not both signs. */
    const __m256 inside = _mm256_andnot_ps(_mm256_or_ps(edge0, _mm256_and_ps(neg, pos)), live);
    if (!_mm256_movemask_ps(inside)) return 0;
    const __m256 det = _mm256_add_ps(_mm256_add_ps(U, V), W);
    const __m256 T = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(U, _mm256_mul_ps(sh[2], az)),
                                                 _mm256_mul_ps(V, _mm256_mul_ps(sh[2], bz))),
                                   _mm256_mul_ps(W, _mm256_mul_ps(sh[2], cz)));
    const __m256 rcp = _mm256_div_ps(_mm256_set1_ps(1.0f), det);
    const __m256 t = _mm256_mul_ps(T, rcp);
    const __m256 ok = _mm256_and_ps(_mm256_and_ps(inside, _mm256_cmp_ps(det, zero, _CMP_NEQ_UQ)),
                                    _mm256_and_ps(_mm256_cmp_ps(t, _mm256_set1_ps(tmin), _CMP_GE_OQ),
                                                  _mm256_cmp_ps(t, _mm256_set1_ps(hit->t), _CMP_LE_OQ)));
    unsigned bits = (unsigned)_mm256_movemask_ps(ok);
    if (!bits) return 0;
    if (any) return 1;
    float tv[8], uv[8], vv[8];
    _mm256_storeu_ps(tv, t);
    _mm256_storeu_ps(uv, _mm256_mul_ps(V, rcp));
    _mm256_storeu_ps(vv, _mm256_mul_ps(W, rcp));
    int found = 0;
    do {
        const unsigned j = (unsigned)__builtin_ctz(bits);
        bits &= bits - 1;
        if (rtp_hit_better(tv[j], s + j, hit)) {
            hit->t = tv[j];
            hit->u = uv[j];
            hit->v = vv[j];
            hit->prim = s + j;
            found = 1;
        }
    } while (bits);
    return found;
}

/* Both steps: the block of m triangles starting at triangle s. */
static inline int block_test(const float *blk, uint32_t m, uint32_t s, const wray *r, float tmin, rtp_hit *hit,
                             int any, unsigned *slow)
{
    __m256 d[9];
    block_rows(blk, m, r->k, r->o, d);
    return block_hit(d, m, s, r->s, tmin, hit, any, slow);
}
#endif

/* Slab tests of one node's children; returns the hit mask of the used
 * slots (rtp_wide_used: why), entry distances in tn (8 floats; NULL: not
 * wanted). The rows read are the ray's near and far planes (wray).
 * rtp_slab's test but for the far distance's margin, taken into the
 * reciprocal once per ray: (b - o) * (inv * (1 + 2 gamma(3))) instead of
 * ((b - o) * inv) * (1 + 2 gamma(3)), three multiplies fewer per node.
 * Still conservative: four roundings of relative error u each leave at
 * least (1 - u)^4 (1 + 6u) > 1 times the true distance (the sign of b - o
 * is exact, so the scale only ever widens), and an inv of +-inf stays one
 * (0 * inf is NaN: the accumulator is kept, as in rtp_slab). The nodes a
 * ray visits may differ from rtp_slab's in the last ulp; the answers do
 * not (every test is conservative, every hit goes through rtp_hit_better). */
static inline unsigned node_test(const rtp_wide_fnode *nd, const rtp_ray_pre *p, const wray *r, float tmin, float tmax,
                                 float *tn)
{
    const int *near = r->near, *far = r->far;
    const float *rows = &nd->lo[0][0];
#ifdef WIDE_AVX2
    __m256 t0 = _mm256_set1_ps(tmin), t1 = _mm256_set1_ps(tmax);
    for (int k = 0; k < 3; k++) {
        const __m256 ro = _mm256_set1_ps(p->org[k]), ri = _mm256_set1_ps(p->inv[k]);
        const __m256 tnk = _mm256_mul_ps(_mm256_sub_ps(_mm256_load_ps(rows + 8 * near[k]), ro), ri);
        const __m256 tfk = _mm256_mul_ps(_mm256_sub_ps(_mm256_load_ps(rows + 8 * far[k]), ro), _mm256_set1_ps(r->invf[k]));
        t0 = _mm256_max_ps(tnk, t0); /* NaN in tnk: returns t0 */
        t1 = _mm256_min_ps(tfk, t1);
    }
    if (tn) _mm256_storeu_ps(tn, t0);
    return (unsigned)_mm256_movemask_ps(_mm256_cmp_ps(t0, t1, _CMP_LE_OQ)) & rtp_wide_used(nd);
#else
    unsigned bits = 0;
    for (int i = 0; i < RTP_WIDE_WIDTH; i++) {
        float t0 = tmin, t1 = tmax;
        for (int k = 0; k < 3; k++) {
            const float tnk = (rows[8 * near[k] + i] - p->org[k]) * p->inv[k];
            const float tfk = (rows[8 * far[k] + i] - p->org[k]) * r->invf[k];
            t0 = tnk > t0 ? tnk : t0;
            t1 = tfk < t1 ? tfk : t1;
        }
        if (tn) tn[i] = t0;
        if (t0 <= t1) bits |= 1u << i;
    }
    return bits & rtp_wide_used(nd);
#endif
}

/* Triangles [first, first + cnt) of a leaf child, block by block
 * (block_test, then block_lane for the lanes it leaves); 1 when hit improved (any: as soon as something is
 * hit). */
static inline int leaf_test(const float *tris, uint32_t first, uint32_t cnt, const rtp_ray_pre *p, const wray *r,
                            float tmin, rtp_hit *hit, int any)
{
    int found = 0;
    for (uint32_t s = first, e = first + cnt; s < e; s += RTP_WIDE_BLOCK) {
        const uint32_t m = e - s < RTP_WIDE_BLOCK ? e - s : RTP_WIDE_BLOCK;
        const float *blk = tris + (size_t)s * 9;
#ifdef WIDE_AVX2
        unsigned slow;
        if (block_test(blk, m, s, r, tmin, hit, any, &slow)) {
            if (any) return 1;
            found = 1;
        }
        for (; slow; slow &= slow - 1) {
            const unsigned j = (unsigned)__builtin_ctz(slow);
            if (block_lane(p, tmin, blk, m, j, s + j, hit)) {
                if (any) return 1;
                found = 1;
            }
        }
#else
        for (uint32_t j = 0; j < m; j++)
            if (block_lane(p, tmin, blk, m, j, s + j, hit)) {
                if (any) return 1;
                found = 1;
            }
#endif
    }
    return found;
}

#endif
