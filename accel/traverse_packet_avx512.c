/* traverse_packet_avx512.c - large BVH2 packets on 16 AVX-512 lanes.
 *
 * Compiled with -mavx512f/vl/bw/dq (CMakeLists.txt) and only entered when
 * the CPU has them (rtp_packet_simd in traverse_packet.c), so the default
 * build still runs on any AVX2+FMA machine. It traces from the working set
 * the AVX2 setup filled: two 8-lane groups are one 16-lane group here, which
 * halves the slab and triangle steps of a leaf that the whole packet reaches
 * and the first-active-group search. The traversal (Wald's first active
 * group, the frustum cull, the child order) is bvh_packet's, and the slab
 * and triangle tests repeat rtp_slab / rtp_tri_test operation for operation
 * (masks instead of blends; masked stores so lanes past the packet's size
 * are never written), so every lane still reports what rtp_bvh_intersect1
 * reports. */
#include "rtp_packet_internal.h"

#if !defined(RTPACK_NO_SIMD) && defined(__AVX512F__) && defined(__AVX512VL__) && defined(__AVX512BW__) && \
    defined(__AVX512DQ__)
#include <immintrin.h>

#define MAXG16 (RTP_PACKET_MAX / 16)

typedef struct q16 {
    pctx *c;
    uint32_t G;
    __mmask16 act[MAXG16];
    __mmask16 neg[3][MAXG16];
    __mmask16 km[6][MAXG16];
    int8_t perm[MAXG16][3]; /* as pctx.perm, over both halves */
} q16;

static inline __m512 L16(const float *a, uint32_t g) { return _mm512_load_ps(a + 16 * g); }
static inline __mmask16 signs(const float *a, uint32_t g)
{
    return _mm512_movepi32_mask(_mm512_castps_si512(L16(a, g)));
}

static inline __mmask16 slab16(const q16 *q, uint32_t g, const float bmin[3], const float bmax[3])
{
    const pctx *c = q->c;
    __m512 t0 = L16(c->tbox, g);
    __m512 t1 = _mm512_mul_ps(_mm512_loadu_ps(c->h->t + 16 * g), _mm512_set1_ps(RTP_CULL_SCALE));
    for (int k = 0; k < 3; k++) {
        const __m512 o = L16(c->o[k], g), inv = L16(c->inv[k], g);
        const __m512 lo = _mm512_mul_ps(_mm512_sub_ps(_mm512_set1_ps(bmin[k]), o), inv);
        const __m512 hi = _mm512_mul_ps(_mm512_sub_ps(_mm512_set1_ps(bmax[k]), o), inv);
        const __m512 tn = _mm512_mask_blend_ps(q->neg[k][g], lo, hi);
        const __m512 tf = _mm512_mul_ps(_mm512_mask_blend_ps(q->neg[k][g], hi, lo), _mm512_set1_ps(RTP_FAR_SCALE));
        t0 = _mm512_max_ps(tn, t0); /* NaN (0 * inf) keeps t0 */
        t1 = _mm512_min_ps(tf, t1);
    }
    return _mm512_cmp_ps_mask(t0, t1, _CMP_LE_OQ) & q->act[g];
}

static inline __mmask16 slab16s(const q16 *q, uint32_t g, const sbox *b)
{
    const pctx *c = q->c;
    __m512 t0 = L16(c->tbox, g);
    __m512 t1 = _mm512_mul_ps(_mm512_loadu_ps(c->h->t + 16 * g), _mm512_set1_ps(RTP_CULL_SCALE));
    for (int k = 0; k < 3; k++) {
        const __m512 inv = L16(c->inv[k], g);
        const __m512 tn = _mm512_mul_ps(_mm512_set1_ps(b->n[k]), inv);
        const __m512 tf = _mm512_mul_ps(_mm512_mul_ps(_mm512_set1_ps(b->f[k]), inv), _mm512_set1_ps(RTP_FAR_SCALE));
        t0 = _mm512_max_ps(tn, t0);
        t1 = _mm512_min_ps(tf, t1);
    }
    return _mm512_cmp_ps_mask(t0, t1, _CMP_LE_OQ) & q->act[g];
}

static inline __mmask16 slab(const q16 *q, uint32_t g, const float bmin[3], const float bmax[3], const sbox *b)
{
    return q->c->shared ? slab16s(q, g, b) : slab16(q, g, bmin, bmax);
}

static inline __m512 sel3(const float *p, const q16 *q, int a, uint32_t g)
{
    const __m512 x = _mm512_set1_ps(p[0]), y = _mm512_set1_ps(p[1]), z = _mm512_set1_ps(p[2]);
    return _mm512_mask_blend_ps(q->km[2 * a][g], _mm512_mask_blend_ps(q->km[2 * a + 1][g], z, y), x);
}

/* tri8 on 16 lanes. */
static inline void tri16(const q16 *q, uint32_t g, __mmask16 m, const float *p0, const float *p1, const float *p2,
                         uint32_t prim)
{
    pctx *c = q->c;
    __m512 P0[3], P1[3], P2[3];
    const int8_t *pm = q->perm[g];
    if (pm[0] >= 0) {
        for (int a = 0; a < 3; a++) {
            P0[a] = _mm512_set1_ps(p0[pm[a]]);
            P1[a] = _mm512_set1_ps(p1[pm[a]]);
            P2[a] = _mm512_set1_ps(p2[pm[a]]);
        }
    } else {
        for (int a = 0; a < 3; a++) {
            P0[a] = sel3(p0, q, a, g);
            P1[a] = sel3(p1, q, a, g);
            P2[a] = sel3(p2, q, a, g);
        }
    }
    const __m512 ox = L16(c->op[0], g), oy = L16(c->op[1], g), oz = L16(c->op[2], g);
    const __m512 sx = L16(c->sh[0], g), sy = L16(c->sh[1], g), sz = L16(c->sh[2], g);
    const __m512 ax = _mm512_sub_ps(P0[0], ox), ay = _mm512_sub_ps(P0[1], oy), az = _mm512_sub_ps(P0[2], oz);
    const __m512 bx = _mm512_sub_ps(P1[0], ox), by = _mm512_sub_ps(P1[1], oy), bz = _mm512_sub_ps(P1[2], oz);
    const __m512 cx = _mm512_sub_ps(P2[0], ox), cy = _mm512_sub_ps(P2[1], oy), cz = _mm512_sub_ps(P2[2], oz);
    const __m512 Ax = _mm512_sub_ps(ax, _mm512_mul_ps(sx, az)), Ay = _mm512_sub_ps(ay, _mm512_mul_ps(sy, az));
    const __m512 Bx = _mm512_sub_ps(bx, _mm512_mul_ps(sx, bz)), By = _mm512_sub_ps(by, _mm512_mul_ps(sy, bz));
    const __m512 Cx = _mm512_sub_ps(cx, _mm512_mul_ps(sx, cz)), Cy = _mm512_sub_ps(cy, _mm512_mul_ps(sy, cz));
    const __m512 U = _mm512_sub_ps(_mm512_mul_ps(Cx, By), _mm512_mul_ps(Cy, Bx));
    const __m512 V = _mm512_sub_ps(_mm512_mul_ps(Ax, Cy), _mm512_mul_ps(Ay, Cx));
    const __m512 W = _mm512_sub_ps(_mm512_mul_ps(Bx, Ay), _mm512_mul_ps(By, Ax));
    const __m512 zero = _mm512_setzero_ps();
    const __mmask16 zm = (__mmask16)((_mm512_cmp_ps_mask(U, zero, _CMP_EQ_OQ) | _mm512_cmp_ps_mask(V, zero, _CMP_EQ_OQ) |
                                      _mm512_cmp_ps_mask(W, zero, _CMP_EQ_OQ)) & m);
    const __m512 mn = _mm512_min_ps(U, _mm512_min_ps(V, W)), mx = _mm512_max_ps(U, _mm512_max_ps(V, W));
    const __mmask16 out = _mm512_cmp_ps_mask(mn, zero, _CMP_LT_OQ) & _mm512_cmp_ps_mask(mx, zero, _CMP_GT_OQ);
    __mmask16 ok = (__mmask16)(~out & m & ~zm);
    if (ok) {
        const __m512 det = _mm512_add_ps(_mm512_add_ps(U, V), W);
        const __m512 Az = _mm512_mul_ps(sz, az), Bz = _mm512_mul_ps(sz, bz), Cz = _mm512_mul_ps(sz, cz);
        const __m512 T = _mm512_add_ps(_mm512_add_ps(_mm512_mul_ps(U, Az), _mm512_mul_ps(V, Bz)), _mm512_mul_ps(W, Cz));
        const __m512 rcp = _mm512_div_ps(_mm512_set1_ps(1.0f), det);
        const __m512 t = _mm512_mul_ps(T, rcp);
        const __m512 ht = _mm512_loadu_ps(c->h->t + 16 * g);
        ok &= _mm512_cmp_ps_mask(det, zero, _CMP_NEQ_OQ) & _mm512_cmp_ps_mask(t, L16(c->tmin, g), _CMP_GE_OQ) &
              _mm512_cmp_ps_mask(t, ht, _CMP_LE_OQ);
        if (ok) {
            unsigned better = ok & _mm512_cmp_ps_mask(t, ht, _CMP_LT_OQ);
            unsigned tie = ok & ~better;
            while (tie) { /* t == hit t: the smaller index wins */
                const unsigned l = (unsigned)__builtin_ctz(tie);
                tie &= tie - 1;
                if (prim < c->h->prim[16 * g + l]) better |= 1u << l;
            }
            if (better) {
                const __mmask16 bm = (__mmask16)better;
                _mm512_mask_storeu_ps(c->h->t + 16 * g, bm, t);
                _mm512_mask_storeu_ps(c->h->u + 16 * g, bm, _mm512_mul_ps(V, rcp));
                _mm512_mask_storeu_ps(c->h->v + 16 * g, bm, _mm512_mul_ps(W, rcp));
                _mm512_mask_storeu_epi32(c->h->prim + 16 * g, bm, _mm512_set1_epi32((int)prim));
            }
        }
    }
    for (unsigned z = zm; z;) { /* an edge function was 0: the scalar test decides in double */
        const unsigned l = (unsigned)__builtin_ctz(z);
        z &= z - 1;
        lane_tri(c, 16 * g + l, p0, p1, p2, prim);
    }
}

/* Any hit: group g's lanes with a hit are occluded and leave (retire in
 * traverse_packet.c, on 16 lanes). */
static inline void retire16(q16 *q, uint32_t g)
{
    const __mmask16 hit =
        _mm512_cmpneq_epi32_mask(_mm512_loadu_si512(q->c->h->prim + 16 * g), _mm512_set1_epi32(-1)) & q->act[g];
    q->act[g] &= (__mmask16)~hit;
    q->c->live -= (uint32_t)__builtin_popcount(hit);
}

static inline void leaf16(q16 *q, uint32_t g0, uint32_t e, __mmask16 m0, const float bmin[3],
                          const float bmax[3], const float *pos, const uint32_t *idx, uint32_t first, uint32_t count)
{
    const sbox sb = q->c->shared ? shared_box(q->c, bmin, bmax) : (sbox){{0, 0, 0}, {0, 0, 0}};
    for (uint32_t g = g0; g < e; g++) {
        const __mmask16 m = g == g0 ? m0 : slab(q, g, bmin, bmax, &sb);
        if (!m) continue;
        for (uint32_t i = 0; i < count; i++) {
            const uint32_t *t = idx + (size_t)(first + i) * 3;
            tri16(q, g, m, pos + (size_t)t[0] * 3, pos + (size_t)t[1] * 3, pos + (size_t)t[2] * 3, first + i);
        }
        if (q->c->any) retire16(q, g);
    }
}

/* First group in [g, e) whose rays reach the box, and one past the last
 * (traverse_packet.c's first_group / last_group on 16 lanes). */
static inline uint32_t first_group(const q16 *q, uint32_t g, uint32_t e, const float bmin[3], const float bmax[3],
                                   __mmask16 *m)
{
    const sbox sb = q->c->shared ? shared_box(q->c, bmin, bmax) : (sbox){{0, 0, 0}, {0, 0, 0}};
    for (; g < e; g++)
        if ((*m = slab(q, g, bmin, bmax, &sb)) != 0) return g;
    return g;
}

static inline uint32_t last_group(const q16 *q, uint32_t g, uint32_t e, const float bmin[3], const float bmax[3])
{
    const sbox sb = q->c->shared ? shared_box(q->c, bmin, bmax) : (sbox){{0, 0, 0}, {0, 0, 0}};
    for (; e > g + 1; e--)
        if (slab(q, e - 1, bmin, bmax, &sb)) return e;
    return g + 1;
}

void rtp_bvh_packet_avx512(pctx *c, const rtp_bvh_node *nodes, const float *pos, const uint32_t *idx)
{
    q16 q;
    q.c = c;
    q.G = (c->G + 1) / 2;
    for (uint32_t g = 0; g < q.G; g++) {
        /* An odd last group's upper half holds no ray: never active. */
        const unsigned lo = c->act[2 * g], hi = 2 * g + 1 < c->G ? c->act[2 * g + 1] : 0;
        q.act[g] = (__mmask16)(lo | hi << 8);
        for (int k = 0; k < 3; k++) q.neg[k][g] = signs(c->negm[k], g);
        for (int j = 0; j < 6; j++) q.km[j][g] = signs(c->km[j], g);
        const int8_t *a = c->perm[2 * g], *b = hi ? c->perm[2 * g + 1] : a;
        if (!lo) a = b;
        q.perm[g][0] = -1;
        if (a[0] >= 0 && a[0] == b[0] && a[1] == b[1] && a[2] == b[2]) memcpy(q.perm[g], a, 3);
    }
    pentry stack[RTP_STACK_SIZE];
    int sp = 0;
    uint32_t n = 0, g = 0, e = q.G;
    for (;;) {
        const rtp_bvh_node *nd = &nodes[n];
        __mmask16 m = 0;
        if (c->frustum && frustum_cull(c, nd->bmin, nd->bmax)) {
            if (c->st) c->st->frustum_culled++;
            goto pop;
        }
        g = first_group(&q, g, e, nd->bmin, nd->bmax, &m);
        if (g >= e) goto pop;
        e = last_group(&q, g, e, nd->bmin, nd->bmax);
        if (nd->count) {
            leaf16(&q, g, e, m, nd->bmin, nd->bmax, pos, idx, nd->offset, nd->count);
            goto pop;
        }
        {
            uint32_t first = n + 1, second = nd->offset;
            if (c->neg[nd->axis]) {
                uint32_t tmp = first;
                first = second;
                second = tmp;
            }
            if (sp < RTP_STACK_SIZE) stack[sp++] = (pentry){second, g, e};
            n = first;
            continue;
        }
    pop:
        if (sp == 0 || !c->live) return; /* live: 0 once every lane is occluded (any hit) */
        --sp;
        n = stack[sp].node;
        g = stack[sp].g;
        e = stack[sp].e;
    }
}
#else
/* Without AVX-512 code generation this unit is empty (dispatch never picks
 * it); the typedef keeps ISO C's translation unit non-empty. */
typedef int rtp_packet_avx512_unused;
#endif
