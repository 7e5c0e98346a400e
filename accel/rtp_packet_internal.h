/* rtp_packet_internal.h - the working set of a ray packet, shared by the
 * AVX2 kernels (traverse_packet.c) and the AVX-512 kernel for large BVH2
 * packets (traverse_packet_avx512.c, chosen at run time). The AVX2 setup
 * fills it once; either kernel then traces from it, so both start from the
 * very same per-lane data. */
#ifndef RTP_PACKET_INTERNAL_H
#define RTP_PACKET_INTERNAL_H

#include "rtp_accel_internal.h"

#include <string.h>

#if !defined(RTPACK_NO_SIMD) && defined(__AVX2__)
#include <immintrin.h>
#endif

#define MAXG (RTP_PACKET_MAX / 8)

/* Per-packet working set, SoA, lanes padded to whole groups of 8 (64-byte
 * aligned so the AVX-512 kernel can read two groups as one). */
typedef struct pctx {
    _Alignas(64) float o[3][RTP_PACKET_MAX];
    _Alignas(64) float inv[3][RTP_PACKET_MAX];
    _Alignas(64) float negm[3][RTP_PACKET_MAX]; /* all-ones where the direction's sign bit is set */
    _Alignas(64) float op[3][RTP_PACKET_MAX];   /* origin permuted: org[kx], org[ky], org[kz] */
    _Alignas(64) float sh[3][RTP_PACKET_MAX];   /* sx, sy, sz */
    _Alignas(64) float km[6][RTP_PACKET_MAX];   /* masks kx==0, kx==1, ky==0, ky==1, kz==0, kz==1 */
    _Alignas(64) float tmin[RTP_PACKET_MAX];    /* the triangle tests' */
    _Alignas(64) float tbox[RTP_PACKET_MAX];    /* the box tests': tmin * RTP_TMIN_SCALE */
    int8_t perm[MAXG][3]; /* kx, ky, kz when uniform over the group's active lanes; perm[g][0] = -1 otherwise */
    uint8_t act[MAXG];   /* lanes still traced; any-hit kernels clear a lane once it is occluded */
    uint32_t G;
    int any;       /* any hit: a lane retires at the end of the first leaf that hits it */
    uint32_t live; /* active lanes not retired; a traversal stops at 0 */
    int neg[3]; /* traversal order: the sign of the first active ray */
    int frustum;
    int shared; /* common origin so[] and the direction signs neg[] on every active lane */
    int uperm;  /* shared, and one axis order perm[] on every group with active lanes */
    float so[3];
    float fo[3];
    float fn[5][3];     /* inward plane normals (4 sides, then the origin plane) */
    _Alignas(32) float fnv[3][8];  /* fn transposed: component k of plane i in lane i (lanes 5..7 zero) */
    _Alignas(32) float fsel[3][8]; /* all-ones where fnv >= 0: the box corner farthest inside */
    float corner[4][3]; /* corner directions of the cone */
    rtp_packet_hits *h;
    rtp_packet_stats *st;
} pctx;

/* 1 when the box lies strictly outside one frustum plane: the five planes
 * on five lanes, every node of a large packet pays this before any lane. */
static inline int frustum_cull(const pctx *c, const float bmin[3], const float bmax[3])
{
#if !defined(RTPACK_NO_SIMD) && defined(__AVX2__)
    __m256 d = _mm256_setzero_ps(), m = _mm256_setzero_ps();
    const __m256 sign = _mm256_set1_ps(-0.0f);
    for (int k = 0; k < 3; k++) {
        const __m256 y = _mm256_sub_ps(_mm256_blendv_ps(_mm256_set1_ps(bmin[k]), _mm256_set1_ps(bmax[k]),
                                                        _mm256_load_ps(c->fsel[k])),
                                       _mm256_set1_ps(c->fo[k]));
        const __m256 p = _mm256_mul_ps(_mm256_load_ps(c->fnv[k]), y);
        d = _mm256_add_ps(d, p);
        m = _mm256_add_ps(m, _mm256_andnot_ps(sign, p));
    }
    return _mm256_movemask_ps(_mm256_cmp_ps(d, _mm256_mul_ps(_mm256_set1_ps(-1e-5f), m), _CMP_LT_OQ)) != 0;
#else
    for (int i = 0; i < 5; i++) {
        const float *n = c->fn[i];
        float d = 0, m = 0;
        for (int k = 0; k < 3; k++) {
            const float y = (n[k] >= 0 ? bmax[k] : bmin[k]) - c->fo[k];
            d += n[k] * y;
            m += fabsf(n[k] * y);
        }
        if (d < -1e-5f * m) return 1;
    }
    return 0;
#endif
}

/* Lane i's kx, ky, kz (rtp_ray_prepare's axis permutation) from its masks. */
static inline void lane_axes(const pctx *c, uint32_t i, int k[3])
{
    for (int a = 0; a < 3; a++) {
        uint32_t m;
        memcpy(&m, &c->km[2 * a][i], 4);
        k[a] = m ? 0 : (memcpy(&m, &c->km[2 * a + 1][i], 4), m ? 1 : 2);
    }
}

/* Lane i as the scalar precomputation (for the double-precision fallback). */
static inline void lane_pre(const pctx *c, uint32_t i, rtp_ray_pre *p)
{
    for (int k = 0; k < 3; k++) {
        p->org[k] = c->o[k][i];
        p->inv[k] = c->inv[k][i];
        uint32_t m;
        memcpy(&m, &c->negm[k][i], 4);
        p->neg[k] = m != 0;
    }
    int k[3];
    lane_axes(c, i, k);
    p->kx = k[0], p->ky = k[1], p->kz = k[2];
    p->sx = c->sh[0][i], p->sy = c->sh[1][i], p->sz = c->sh[2][i];
}

/* A box for a packet with a shared origin and shared signs: box - origin is
 * the same float for every lane, so it is taken once per node (near and far
 * planes already picked), leaving the products to the lanes. */
typedef struct sbox {
    float n[3], f[3];
} sbox;

static inline sbox shared_box(const pctx *c, const float bmin[3], const float bmax[3])
{
    sbox b;
    for (int k = 0; k < 3; k++) {
        b.n[k] = (c->neg[k] ? bmax[k] : bmin[k]) - c->so[k];
        b.f[k] = (c->neg[k] ? bmin[k] : bmax[k]) - c->so[k];
    }
    return b;
}

/* The zero-edge fallback of one lane: rtp_tri_test (in double where an
 * edge function is 0) and the tie rule, on the lane's hit. */
static inline void lane_tri(pctx *c, uint32_t i, const float *p0, const float *p1, const float *p2, uint32_t prim)
{
    rtp_ray_pre p;
    lane_pre(c, i, &p);
    float t, u, v;
    rtp_hit cur = {c->h->t[i], c->h->u[i], c->h->v[i], c->h->prim[i]};
    if (rtp_tri_test(&p, c->tmin[i], cur.t, p0, p1, p2, &t, &u, &v) && rtp_hit_better(t, prim, &cur))
        c->h->t[i] = t, c->h->u[i] = u, c->h->v[i] = v, c->h->prim[i] = prim;
}

/* A large packet's pending node and the range [g, e) of ray groups that
 * may still reach it (groups outside missed an ancestor's box). */
typedef struct pentry {
    uint32_t node, g, e;
} pentry;

/* Large BVH2 packets on 16 lanes (traverse_packet_avx512.c); only called
 * when the CPU has AVX-512 F/VL/BW/DQ. */
void rtp_bvh_packet_avx512(pctx *c, const rtp_bvh_node *nodes, const float *pos, const uint32_t *idx);

#endif
