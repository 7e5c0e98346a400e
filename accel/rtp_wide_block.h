/* rtp_wide_block.h - the test of one ray against one triangle block of the
 * wide tree (layout: rtp_wide.h), shared by the single-ray traversal
 * (bvh_wide.c) and the large-packet kernel on the BVH8 (traverse_packet.c,
 * which runs it lane by lane where few rays of a group reach a leaf), so
 * both answer with the very same operations.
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

#ifdef WIDE_AVX2
/* The block test's per-ray constants, broadcast once: origin and shear in
 * kx, ky, kz order. */
typedef struct wray {
    __m256 o[3], s[3];
    int k[3];
} wray;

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
    const __m256i lm = _mm256_castps_si256(block_live(m));
    for (int v = 0; v < 3; v++)
        for (int a = 0; a < 3; a++)
            d[3 * v + a] = _mm256_sub_ps(_mm256_maskload_ps(blk + (size_t)(v * 3 + k[a]) * m, lm), o[a]);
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

#endif
