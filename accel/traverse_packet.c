/* traverse_packet.c - ray packets on the BVH2 and on the skd-tree.
 *
 * One kernel for every packet size: the rays sit in groups of eight AVX2
 * lanes (a 2x2 packet is one group with lanes 4..7 masked off), and a
 * traversal step tests one node against the groups of the packet. Large
 * packets (more than one group) follow Wald's "first active ray" scheme:
 * a stack entry remembers the first group that was still active when it was
 * pushed, so groups that missed a box are never tested again below it.
 *
 * Frustum culling (large packets only):
 *  - BVH: when all active rays share their origin and the sign of their
 *    dominant direction axis k, the rays lie in the cone over the rectangle
 *    [amin, amax] x [bmin, bmax] of (d_u / d_k, d_v / d_k); its four side
 *    planes plus the plane through the origin perpendicular to k bound every
 *    ray, and a box entirely outside one of them is skipped for the whole
 *    packet before any lane is tested. Otherwise the packet is traced with
 *    per-lane box tests only (stats->no_frustum).
 *  - skd: inverse frustum culling (Reshetov, Soupikov, Hurley 2005): in a
 *    leaf, the frustum's four corner rays are tested against the planes
 *    through the origin and each triangle edge; when the corners are all
 *    strictly outside one edge and strictly on the other side of another,
 *    every ray of the beam misses and the triangle is skipped for the packet.
 *    The corner rays bound the packet only if all rays share the origin and
 *    the skd's near-child order needs the same direction signs on all three
 *    axes, so a large packet is first split by direction octant (each part
 *    traced with its own frustum; stats->octant_split / octant_parts); a part
 *    without a common origin is traced as 2x2 packets (stats->small_fallback).
 *    Nodes of the skd are traversed with their regions (the parent's region
 *    clipped by the child's plane) as boxes, so the per-lane tests and the
 *    node frustum test are the BVH's.
 *
 * Equal answers: the triangle test is rtp_tri_test's operations lane by
 * lane (same order, no FMA), lanes whose edge function is exactly zero take
 * the scalar double-precision fallback, ties go to the smaller primitive
 * index, and boxes are culled with RTP_CULL_SCALE like the single-ray
 * paths, so every lane reports what rtp_bvh_intersect1 reports.
 *
 * Frustum and IFC tests keep a relative margin (1e-5 of the magnitudes
 * involved) so rounding can never cull a box or triangle a ray reaches. */
#include "rtp_accel_internal.h"
#include "rtp_skd.h"

#include <stdlib.h>
#include <string.h>

#if !defined(RTPACK_NO_SIMD) && defined(__AVX2__)
#define PACKET_AVX2 1
#include <immintrin.h>
#endif

void rtp_packet_set(rtp_ray_packet *pk, uint32_t i, const rtp_ray *r)
{
    pk->ox[i] = r->org[0], pk->oy[i] = r->org[1], pk->oz[i] = r->org[2];
    pk->dx[i] = r->dir[0], pk->dy[i] = r->dir[1], pk->dz[i] = r->dir[2];
    pk->tmin[i] = r->tmin, pk->tmax[i] = r->tmax;
    pk->active[i >> 5] |= 1u << (i & 31);
}

static void get_ray(const rtp_ray_packet *pk, uint32_t i, rtp_ray *r)
{
    r->org[0] = pk->ox[i], r->org[1] = pk->oy[i], r->org[2] = pk->oz[i];
    r->dir[0] = pk->dx[i], r->dir[1] = pk->dy[i], r->dir[2] = pk->dz[i];
    r->tmin = pk->tmin[i], r->tmax = pk->tmax[i];
}

static inline int is_active(const rtp_ray_packet *pk, uint32_t i) { return (pk->active[i >> 5] >> (i & 31)) & 1u; }

static void stats_add_packet(rtp_packet_stats *st) { if (st) st->packets++; }

#ifndef PACKET_AVX2
/* Scalar build: every packet is a loop of single rays. */
uint32_t rtp_bvh_intersect_packet(const rtp_bvh_node *nodes, const float *positions, const uint32_t *indices,
                                  const rtp_ray_packet *pk, rtp_packet_hits *hits, rtp_packet_stats *stats)
{
    uint32_t n = 0;
    for (uint32_t i = 0; i < pk->size && i < RTP_PACKET_MAX; i++) {
        rtp_hit h = {0, 0, 0, RTP_NO_HIT};
        if (is_active(pk, i)) {
            rtp_ray r;
            get_ray(pk, i, &r);
            if (!rtp_ray_valid(&r) && stats) stats->invalid_rays++;
            n += (uint32_t)rtp_bvh_intersect1(nodes, positions, indices, &r, &h);
        }
        hits->t[i] = h.t, hits->u[i] = h.u, hits->v[i] = h.v, hits->prim[i] = h.prim;
    }
    stats_add_packet(stats);
    return n;
}

uint32_t rtp_skd_intersect_packet(const rtp_skd_node *nodes, const float bmin[3], const float bmax[3],
                                  const float *positions, const uint32_t *indices, const rtp_ray_packet *pk,
                                  rtp_packet_hits *hits, rtp_packet_stats *stats)
{
    uint32_t n = 0;
    for (uint32_t i = 0; i < pk->size && i < RTP_PACKET_MAX; i++) {
        rtp_hit h = {0, 0, 0, RTP_NO_HIT};
        if (is_active(pk, i)) {
            rtp_ray r;
            get_ray(pk, i, &r);
            if (!rtp_ray_valid(&r) && stats) stats->invalid_rays++;
            n += (uint32_t)rtp_skd_intersect1(nodes, bmin, bmax, positions, indices, &r, &h);
        }
        hits->t[i] = h.t, hits->u[i] = h.u, hits->v[i] = h.v, hits->prim[i] = h.prim;
    }
    stats_add_packet(stats);
    return n;
}
#else

#define MAXG (RTP_PACKET_MAX / 8)

/* Per-packet working set, SoA, lanes padded to whole groups. */
typedef struct pctx {
    _Alignas(32) float o[3][RTP_PACKET_MAX];
    _Alignas(32) float inv[3][RTP_PACKET_MAX];
    _Alignas(32) float negm[3][RTP_PACKET_MAX]; /* all-ones where the direction's sign bit is set */
    _Alignas(32) float op[3][RTP_PACKET_MAX];   /* origin permuted: org[kx], org[ky], org[kz] */
    _Alignas(32) float sh[3][RTP_PACKET_MAX];   /* sx, sy, sz */
    _Alignas(32) float km[6][RTP_PACKET_MAX];   /* masks kx==0, kx==1, ky==0, ky==1, kz==0, kz==1 */
    _Alignas(32) float tmin[RTP_PACKET_MAX];
    int8_t perm[MAXG][3]; /* kx, ky, kz when uniform over the group's active lanes; perm[g][0] = -1 otherwise */
    uint8_t act[MAXG];
    uint32_t G;
    int neg[3]; /* traversal order: the sign of the first active ray */
    int frustum;
    float fo[3];
    float fn[5][3];     /* inward plane normals (4 sides, then the origin plane) */
    float corner[4][3]; /* corner directions of the cone */
    rtp_packet_hits *h;
    rtp_packet_stats *st;
} pctx;

static inline __m256 L(const float *a, uint32_t g) { return _mm256_load_ps(a + 8 * g); }

/* Prepares the lanes of `mask` (bit i = ray i traced); returns 0 if none. */
static int setup(pctx *c, const rtp_ray_packet *pk, const uint32_t *mask, rtp_packet_hits *hits,
                 rtp_packet_stats *st)
{
    const uint32_t n = pk->size;
    c->G = (n + 7) / 8;
    c->h = hits;
    c->st = st;
    c->frustum = 0;
    int first = -1;
    /* Inactive lanes get a harmless ray's data, prepared once. */
    const rtp_ray dummy = {{0, 0, 0}, 0, {1, 0, 0}, INFINITY};
    rtp_ray_pre dummy_pre;
    rtp_ray_prepare(&dummy, &dummy_pre);
    for (uint32_t i = 0; i < c->G * 8; i++) {
        int on = i < n && ((mask[i >> 5] >> (i & 31)) & 1u);
        rtp_ray r = dummy;
        rtp_ray_pre p = dummy_pre;
        if (on) {
            get_ray(pk, i, &r);
            if (rtp_ray_valid(&r)) {
                rtp_ray_prepare(&r, &p);
            } else {
                if (st) st->invalid_rays++;
                on = 0;
                r = dummy;
            }
        }
        for (int k = 0; k < 3; k++) {
            c->o[k][i] = p.org[k];
            c->inv[k][i] = p.inv[k];
            uint32_t m = p.neg[k] ? 0xFFFFFFFFu : 0;
            memcpy(&c->negm[k][i], &m, 4);
        }
        c->op[0][i] = p.org[p.kx], c->op[1][i] = p.org[p.ky], c->op[2][i] = p.org[p.kz];
        c->sh[0][i] = p.sx, c->sh[1][i] = p.sy, c->sh[2][i] = p.sz;
        const int ks[3] = {p.kx, p.ky, p.kz};
        for (int a = 0; a < 3; a++)
            for (int v = 0; v < 2; v++) {
                uint32_t m = ks[a] == v ? 0xFFFFFFFFu : 0;
                memcpy(&c->km[2 * a + v][i], &m, 4);
            }
        c->tmin[i] = r.tmin;
        if (i < n) {
            hits->t[i] = on ? r.tmax : (i < n ? pk->tmax[i] : INFINITY);
            hits->u[i] = hits->v[i] = 0;
            hits->prim[i] = RTP_NO_HIT;
        }
        const uint32_t g = i / 8, l = i % 8;
        if (l == 0) c->act[g] = 0, c->perm[g][0] = -2;
        if (on) {
            c->act[g] |= (uint8_t)(1u << l);
            if (c->perm[g][0] == -2) c->perm[g][0] = (int8_t)p.kx, c->perm[g][1] = (int8_t)p.ky, c->perm[g][2] = (int8_t)p.kz;
            else if (c->perm[g][0] != p.kx || c->perm[g][1] != p.ky || c->perm[g][2] != p.kz) c->perm[g][0] = -1;
            if (first < 0) {
                first = (int)i;
                for (int k = 0; k < 3; k++) c->neg[k] = p.neg[k];
            }
        }
    }
    /* The hit arrays of padding lanes are scratch: give them finite data. */
    return first >= 0;
}

/* Is the frustum buildable (common origin, dominant-axis sign shared)? */
static int build_frustum(pctx *c, const rtp_ray_packet *pk, const uint32_t *mask)
{
    int first = -1;
    for (uint32_t i = 0; i < pk->size; i++)
        if ((c->act[i / 8] >> (i % 8)) & 1u) {
            first = (int)i;
            break;
        }
    (void)mask;
    if (first < 0) return 0;
    const float o[3] = {pk->ox[first], pk->oy[first], pk->oz[first]};
    const float d0[3] = {pk->dx[first], pk->dy[first], pk->dz[first]};
    int k = 0;
    if (fabsf(d0[1]) > fabsf(d0[k])) k = 1;
    if (fabsf(d0[2]) > fabsf(d0[k])) k = 2;
    const int u = (k + 1) % 3, v = (k + 2) % 3;
    const int sneg = signbit(d0[k]) != 0;
    float amin = INFINITY, amax = -INFINITY, bmin = INFINITY, bmax = -INFINITY;
    for (uint32_t i = (uint32_t)first; i < pk->size; i++) {
        if (!((c->act[i / 8] >> (i % 8)) & 1u)) continue;
        if (pk->ox[i] != o[0] || pk->oy[i] != o[1] || pk->oz[i] != o[2]) return 0;
        const float d[3] = {pk->dx[i], pk->dy[i], pk->dz[i]};
        if (d[k] == 0.0f || (signbit(d[k]) != 0) != sneg) return 0;
        const float a = d[u] / d[k], b = d[v] / d[k];
        amin = a < amin ? a : amin, amax = a > amax ? a : amax;
        bmin = b < bmin ? b : bmin, bmax = b > bmax ? b : bmax;
    }
    if (!isfinite(amin) || !isfinite(amax) || !isfinite(bmin) || !isfinite(bmax)) return 0;
    /* Widen for the rounding of the quotients. */
    const float ea = 1e-5f * (fabsf(amin) + fabsf(amax)) + 1e-30f, eb = 1e-5f * (fabsf(bmin) + fabsf(bmax)) + 1e-30f;
    amin -= ea, amax += ea, bmin -= eb, bmax += eb;
    const float s = sneg ? -1.0f : 1.0f;
    memset(c->fn, 0, sizeof c->fn);
    /* y = x - o, y_k of sign s; inside: s (y_u - amin y_k) >= 0, s (amax y_k - y_u) >= 0, same for v. */
    c->fn[0][u] = s, c->fn[0][k] = -s * amin;
    c->fn[1][u] = -s, c->fn[1][k] = s * amax;
    c->fn[2][v] = s, c->fn[2][k] = -s * bmin;
    c->fn[3][v] = -s, c->fn[3][k] = s * bmax;
    c->fn[4][k] = s;
    const float ca[4] = {amin, amax, amax, amin}, cb[4] = {bmin, bmin, bmax, bmax};
    for (int i = 0; i < 4; i++) c->corner[i][u] = s * ca[i], c->corner[i][v] = s * cb[i], c->corner[i][k] = s;
    memcpy(c->fo, o, sizeof o);
    return 1;
}

/* 1 when the box lies strictly outside one frustum plane. */
static inline int frustum_cull(const pctx *c, const float bmin[3], const float bmax[3])
{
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
}

/* Inverse frustum culling of one triangle: 1 when every ray of the beam
 * misses it. */
static inline int ifc_cull(const pctx *c, const float *p0, const float *p1, const float *p2)
{
    const float *v[3] = {p0, p1, p2};
    float a[3][3];
    for (int i = 0; i < 3; i++)
        for (int k = 0; k < 3; k++) a[i][k] = v[i][k] - c->fo[k];
    int pos = 0, neg = 0;
    for (int e = 0; e < 3; e++) {
        /* Normal of the plane through the origin and edge (p, q):
         * (p - o) x (q - o) = (p - o) x (q - p). The second form keeps the
         * short edge vector exact instead of cancelling two long ones (a far
         * camera and tiny triangles made the first form wrong by more than
         * the margin). */
        const float *x = a[e], *pp = v[e], *qq = v[(e + 1) % 3];
        const float y[3] = {qq[0] - pp[0], qq[1] - pp[1], qq[2] - pp[2]};
        const float n[3] = {x[1] * y[2] - x[2] * y[1], x[2] * y[0] - x[0] * y[2], x[0] * y[1] - x[1] * y[0]};
        int all_pos = 1, all_neg = 1;
        for (int q = 0; q < 4; q++) {
            const float *d = c->corner[q];
            const float s = n[0] * d[0] + n[1] * d[1] + n[2] * d[2];
            const float m = 1e-5f * (fabsf(n[0] * d[0]) + fabsf(n[1] * d[1]) + fabsf(n[2] * d[2])) + 1e-35f;
            all_pos &= s > m;
            all_neg &= s < -m;
        }
        pos |= all_pos, neg |= all_neg;
    }
    return pos && neg;
}

/* Lanes of group g whose ray overlaps the box (rtp_slab's operations). */
static inline unsigned slab8(const pctx *c, uint32_t g, const float bmin[3], const float bmax[3])
{
    __m256 t0 = L(c->tmin, g);
    __m256 t1 = _mm256_mul_ps(L(c->h->t, g), _mm256_set1_ps(RTP_CULL_SCALE));
    for (int k = 0; k < 3; k++) {
        const __m256 o = L(c->o[k], g), inv = L(c->inv[k], g), ng = L(c->negm[k], g);
        const __m256 lo = _mm256_mul_ps(_mm256_sub_ps(_mm256_set1_ps(bmin[k]), o), inv);
        const __m256 hi = _mm256_mul_ps(_mm256_sub_ps(_mm256_set1_ps(bmax[k]), o), inv);
        const __m256 tn = _mm256_blendv_ps(lo, hi, ng);
        const __m256 tf = _mm256_mul_ps(_mm256_blendv_ps(hi, lo, ng), _mm256_set1_ps(RTP_FAR_SCALE));
        t0 = _mm256_max_ps(tn, t0); /* NaN (0 * inf) keeps t0 */
        t1 = _mm256_min_ps(tf, t1);
    }
    return (unsigned)_mm256_movemask_ps(_mm256_cmp_ps(t0, t1, _CMP_LE_OQ)) & c->act[g];
}

static void lane_pre(const pctx *c, uint32_t i, rtp_ray_pre *p)
{
    for (int k = 0; k < 3; k++) {
        p->org[k] = c->o[k][i];
        p->inv[k] = c->inv[k][i];
        uint32_t m;
        memcpy(&m, &c->negm[k][i], 4);
        p->neg[k] = m != 0;
    }
    uint32_t m;
    memcpy(&m, &c->km[0][i], 4);
    p->kx = m ? 0 : (memcpy(&m, &c->km[1][i], 4), m ? 1 : 2);
    memcpy(&m, &c->km[2][i], 4);
    p->ky = m ? 0 : (memcpy(&m, &c->km[3][i], 4), m ? 1 : 2);
    memcpy(&m, &c->km[4][i], 4);
    p->kz = m ? 0 : (memcpy(&m, &c->km[5][i], 4), m ? 1 : 2);
    p->sx = c->sh[0][i], p->sy = c->sh[1][i], p->sz = c->sh[2][i];
}

static inline __m256 sel3(const float *p, const pctx *c, int a, uint32_t g)
{
    /* p[k_a] per lane: k_a == 0 ? x : k_a == 1 ? y : z */
    const __m256 x = _mm256_set1_ps(p[0]), y = _mm256_set1_ps(p[1]), z = _mm256_set1_ps(p[2]);
    return _mm256_blendv_ps(_mm256_blendv_ps(z, y, L(c->km[2 * a + 1], g)), x, L(c->km[2 * a], g));
}

/* rtp_tri_test + rtp_hit_better on the lanes `m` of group g, for leaf-order
 * triangle prim. */
static inline void tri8(pctx *c, uint32_t g, unsigned m, const float *p0, const float *p1, const float *p2,
                        uint32_t prim)
{
    __m256 P0[3], P1[3], P2[3];
    const int8_t *pm = c->perm[g];
    if (pm[0] >= 0) {
        for (int a = 0; a < 3; a++) {
            P0[a] = _mm256_set1_ps(p0[pm[a]]);
            P1[a] = _mm256_set1_ps(p1[pm[a]]);
            P2[a] = _mm256_set1_ps(p2[pm[a]]);
        }
    } else {
        for (int a = 0; a < 3; a++) {
            P0[a] = sel3(p0, c, a, g);
            P1[a] = sel3(p1, c, a, g);
            P2[a] = sel3(p2, c, a, g);
        }
    }
    const __m256 ox = L(c->op[0], g), oy = L(c->op[1], g), oz = L(c->op[2], g);
    const __m256 sx = L(c->sh[0], g), sy = L(c->sh[1], g), sz = L(c->sh[2], g);
    const __m256 ax = _mm256_sub_ps(P0[0], ox), ay = _mm256_sub_ps(P0[1], oy), az = _mm256_sub_ps(P0[2], oz);
    const __m256 bx = _mm256_sub_ps(P1[0], ox), by = _mm256_sub_ps(P1[1], oy), bz = _mm256_sub_ps(P1[2], oz);
    const __m256 cx = _mm256_sub_ps(P2[0], ox), cy = _mm256_sub_ps(P2[1], oy), cz = _mm256_sub_ps(P2[2], oz);
    const __m256 Ax = _mm256_sub_ps(ax, _mm256_mul_ps(sx, az)), Ay = _mm256_sub_ps(ay, _mm256_mul_ps(sy, az));
    const __m256 Bx = _mm256_sub_ps(bx, _mm256_mul_ps(sx, bz)), By = _mm256_sub_ps(by, _mm256_mul_ps(sy, bz));
    const __m256 Cx = _mm256_sub_ps(cx, _mm256_mul_ps(sx, cz)), Cy = _mm256_sub_ps(cy, _mm256_mul_ps(sy, cz));
    const __m256 U = _mm256_sub_ps(_mm256_mul_ps(Cx, By), _mm256_mul_ps(Cy, Bx));
    const __m256 V = _mm256_sub_ps(_mm256_mul_ps(Ax, Cy), _mm256_mul_ps(Ay, Cx));
    const __m256 W = _mm256_sub_ps(_mm256_mul_ps(Bx, Ay), _mm256_mul_ps(By, Ax));
    const __m256 zero = _mm256_setzero_ps();
    const unsigned zm = (unsigned)_mm256_movemask_ps(_mm256_or_ps(
                            _mm256_or_ps(_mm256_cmp_ps(U, zero, _CMP_EQ_OQ), _mm256_cmp_ps(V, zero, _CMP_EQ_OQ)),
                            _mm256_cmp_ps(W, zero, _CMP_EQ_OQ))) & m;
    const __m256 mn = _mm256_min_ps(U, _mm256_min_ps(V, W)), mx = _mm256_max_ps(U, _mm256_max_ps(V, W));
    const __m256 out = _mm256_and_ps(_mm256_cmp_ps(mn, zero, _CMP_LT_OQ), _mm256_cmp_ps(mx, zero, _CMP_GT_OQ));
    unsigned ok = (unsigned)_mm256_movemask_ps(out) ^ 0xFFu;
    ok &= m & ~zm;
    if (ok) {
        const __m256 det = _mm256_add_ps(_mm256_add_ps(U, V), W);
        const __m256 Az = _mm256_mul_ps(sz, az), Bz = _mm256_mul_ps(sz, bz), Cz = _mm256_mul_ps(sz, cz);
        const __m256 T = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(U, Az), _mm256_mul_ps(V, Bz)), _mm256_mul_ps(W, Cz));
        const __m256 rcp = _mm256_div_ps(_mm256_set1_ps(1.0f), det);
        const __m256 t = _mm256_mul_ps(T, rcp);
        const __m256 ht = L(c->h->t, g);
        const __m256 in = _mm256_and_ps(_mm256_cmp_ps(det, zero, _CMP_NEQ_OQ),
                                        _mm256_and_ps(_mm256_cmp_ps(t, L(c->tmin, g), _CMP_GE_OQ),
                                                      _mm256_cmp_ps(t, ht, _CMP_LE_OQ)));
        ok &= (unsigned)_mm256_movemask_ps(in);
        if (ok) {
            unsigned better = ok & (unsigned)_mm256_movemask_ps(_mm256_cmp_ps(t, ht, _CMP_LT_OQ));
            unsigned tie = ok & ~better;
            while (tie) { /* t == hit t: the smaller index wins */
                const unsigned l = (unsigned)__builtin_ctz(tie);
                tie &= tie - 1;
                if (prim < c->h->prim[8 * g + l]) better |= 1u << l;
            }
            if (better) {
                _Alignas(32) static const uint32_t bits[8] = {1, 2, 4, 8, 16, 32, 64, 128};
                const __m256 bm = _mm256_castsi256_ps(_mm256_cmpeq_epi32(
                    _mm256_and_si256(_mm256_set1_epi32((int)better), _mm256_load_si256((const __m256i *)bits)),
                    _mm256_load_si256((const __m256i *)bits)));
                const __m256 u = _mm256_mul_ps(V, rcp), v = _mm256_mul_ps(W, rcp);
                _mm256_store_ps(c->h->t + 8 * g, _mm256_blendv_ps(ht, t, bm));
                _mm256_store_ps(c->h->u + 8 * g, _mm256_blendv_ps(L(c->h->u, g), u, bm));
                _mm256_store_ps(c->h->v + 8 * g, _mm256_blendv_ps(L(c->h->v, g), v, bm));
                const __m256 pr = _mm256_castsi256_ps(_mm256_set1_epi32((int)prim));
                _mm256_store_ps((float *)c->h->prim + 8 * g,
                                _mm256_blendv_ps(_mm256_load_ps((const float *)c->h->prim + 8 * g), pr, bm));
            }
        }
    }
    for (unsigned z = zm; z;) { /* an edge function was 0: the scalar test decides in double */
        const unsigned l = (unsigned)__builtin_ctz(z);
        z &= z - 1;
        const uint32_t i = 8 * g + l;
        rtp_ray_pre p;
        lane_pre(c, i, &p);
        float t, u, v;
        rtp_hit cur = {c->h->t[i], c->h->u[i], c->h->v[i], c->h->prim[i]};
        if (rtp_tri_test(&p, c->tmin[i], cur.t, p0, p1, p2, &t, &u, &v) && rtp_hit_better(t, prim, &cur)) {
            c->h->t[i] = t, c->h->u[i] = u, c->h->v[i] = v, c->h->prim[i] = prim;
        }
    }
}

static inline void leaf(pctx *c, uint32_t g0, unsigned m0, const float bmin[3], const float bmax[3],
                        const float *pos, const uint32_t *idx, uint32_t first, uint32_t count, int ifc)
{
    /* Group-major: each group tests its lanes against the leaf box once,
     * then against every (not culled) triangle. */
    uint8_t culled[RTP_BVH_MAX_LEAF_SIZE + 1];
    for (uint32_t i = 0; i < count; i++) {
        culled[i] = 0;
        if (ifc) {
            const uint32_t *t = idx + (size_t)(first + i) * 3;
            culled[i] = (uint8_t)ifc_cull(c, pos + (size_t)t[0] * 3, pos + (size_t)t[1] * 3, pos + (size_t)t[2] * 3);
            if (culled[i] && c->st) c->st->frustum_culled++;
        }
    }
    for (uint32_t g = g0; g < c->G; g++) {
        const unsigned m = g == g0 ? m0 : slab8(c, g, bmin, bmax);
        if (!m) continue;
        for (uint32_t i = 0; i < count; i++) {
            if (culled[i]) continue;
            const uint32_t *t = idx + (size_t)(first + i) * 3;
            tri8(c, g, m, pos + (size_t)t[0] * 3, pos + (size_t)t[1] * 3, pos + (size_t)t[2] * 3, first + i);
        }
    }
}

/* First group at or after g with a lane hitting the box; its mask in *m. */
static inline uint32_t first_group(const pctx *c, uint32_t g, const float bmin[3], const float bmax[3], unsigned *m)
{
    for (; g < c->G; g++)
        if ((*m = slab8(c, g, bmin, bmax)) != 0) return g;
    return g;
}

typedef struct pentry {
    uint32_t node, g;
} pentry;

static void bvh_packet(pctx *c, const rtp_bvh_node *nodes, const float *pos, const uint32_t *idx)
{
    pentry stack[RTP_STACK_SIZE];
    int sp = 0;
    uint32_t n = 0, g = 0;
    for (;;) {
        const rtp_bvh_node *nd = &nodes[n];
        unsigned m = 0;
        if (c->frustum && frustum_cull(c, nd->bmin, nd->bmax)) {
            if (c->st) c->st->frustum_culled++;
            goto pop;
        }
        g = first_group(c, g, nd->bmin, nd->bmax, &m);
        if (g >= c->G) goto pop;
        if (nd->count) {
            leaf(c, g, m, nd->bmin, nd->bmax, pos, idx, nd->offset, nd->count, 0);
            goto pop;
        }
        {
            uint32_t first = n + 1, second = nd->offset;
            if (c->neg[nd->axis]) {
                uint32_t tmp = first;
                first = second;
                second = tmp;
            }
            if (sp < RTP_STACK_SIZE) stack[sp++] = (pentry){second, g};
            n = first;
            continue;
        }
    pop:
        if (sp == 0) return;
        --sp;
        n = stack[sp].node;
        g = stack[sp].g;
    }
}

typedef struct sentry {
    uint32_t node, g;
    float lo[3], hi[3];
} sentry;

static void skd_packet(pctx *c, const rtp_skd_node *nodes, const float bmin[3], const float bmax[3],
                       const float *pos, const uint32_t *idx, int ifc)
{
    sentry stack[RTP_STACK_SIZE];
    int sp = 0;
    uint32_t n = 0, g = 0;
    float lo[3] = {bmin[0], bmin[1], bmin[2]}, hi[3] = {bmax[0], bmax[1], bmax[2]};
    for (;;) {
        const rtp_skd_node *nd = &nodes[n];
        unsigned m = 0;
        if (c->frustum && frustum_cull(c, lo, hi)) goto pop;
        g = first_group(c, g, lo, hi, &m);
        if (g >= c->G) goto pop;
        {
            const uint32_t axis = nd->meta & 3u;
            if (axis == RTP_SKD_LEAF) {
                leaf(c, g, m, lo, hi, pos, idx, nd->child, nd->meta >> RTP_SKD_COUNT_SHIFT, ifc);
                goto pop;
            }
            const int has_l = (nd->meta & RTP_SKD_HAS_LEFT) != 0, has_r = (nd->meta & RTP_SKD_HAS_RIGHT) != 0;
            const uint32_t left = n + 1, right = has_l ? nd->child : n + 1;
            /* Regions: left [lo, min(hi, p0)], right [max(lo, p1), hi] on the axis. */
            const float lhi = nd->plane[0] < hi[axis] ? nd->plane[0] : hi[axis];
            const float rlo = nd->plane[1] > lo[axis] ? nd->plane[1] : lo[axis];
            if (has_l && has_r) {
                sentry far;
                far.g = g;
                memcpy(far.lo, lo, sizeof lo);
                memcpy(far.hi, hi, sizeof hi);
                if (!c->neg[axis]) { /* near = left */
                    far.node = right, far.lo[axis] = rlo;
                    hi[axis] = lhi, n = left;
                } else {
                    far.node = left, far.hi[axis] = lhi;
                    lo[axis] = rlo, n = right;
                }
                if (sp < RTP_STACK_SIZE) stack[sp++] = far;
                continue;
            }
            if (has_l) hi[axis] = lhi, n = left;
            else if (has_r) lo[axis] = rlo, n = right;
            else goto pop;
            continue;
        }
    pop:
        if (sp == 0) return;
        --sp;
        n = stack[sp].node;
        g = stack[sp].g;
        memcpy(lo, stack[sp].lo, sizeof lo);
        memcpy(hi, stack[sp].hi, sizeof hi);
    }
}

static uint32_t count_hits(const rtp_ray_packet *pk, const rtp_packet_hits *hits)
{
    uint32_t n = 0;
    for (uint32_t i = 0; i < pk->size; i++) n += hits->prim[i] != RTP_NO_HIT;
    return n;
}

/* The hit arrays are the working set and need whole groups: trace into a
 * padded copy when the caller's size is not a multiple of 8. */
uint32_t rtp_bvh_intersect_packet(const rtp_bvh_node *nodes, const float *positions, const uint32_t *indices,
                                  const rtp_ray_packet *pk, rtp_packet_hits *hits, rtp_packet_stats *stats)
{
    stats_add_packet(stats);
    if (pk->size == 0 || pk->size > RTP_PACKET_MAX) return 0;
    pctx c;
    rtp_packet_hits pad, *h = pk->size % 8 ? &pad : hits;
    if (!setup(&c, pk, pk->active, h, stats) || !nodes) {
        if (h != hits) memcpy(hits, h, sizeof *h);
        for (uint32_t i = 0; i < pk->size; i++) hits->prim[i] = RTP_NO_HIT, hits->t[i] = pk->tmax[i];
        return 0;
    }
    for (uint32_t i = pk->size; i < c.G * 8; i++) h->t[i] = INFINITY, h->u[i] = h->v[i] = 0, h->prim[i] = RTP_NO_HIT;
    if (c.G > 1) {
        c.frustum = build_frustum(&c, pk, pk->active);
        if (stats) {
            if (c.frustum) stats->frustum++;
            else stats->no_frustum++;
        }
    }
    bvh_packet(&c, nodes, positions, indices);
    if (h != hits) {
        memcpy(hits->t, h->t, pk->size * 4), memcpy(hits->u, h->u, pk->size * 4);
        memcpy(hits->v, h->v, pk->size * 4), memcpy(hits->prim, h->prim, pk->size * 4);
    }
    return count_hits(pk, hits);
}

static void merge(const rtp_ray_packet *pk, const uint32_t *mask, const rtp_packet_hits *from, rtp_packet_hits *to)
{
    for (uint32_t i = 0; i < pk->size; i++)
        if ((mask[i >> 5] >> (i & 31)) & 1u)
            to->t[i] = from->t[i], to->u[i] = from->u[i], to->v[i] = from->v[i], to->prim[i] = from->prim[i];
}

/* Traces the lanes of mask (all of one octant) on the skd. */
static void skd_part(const rtp_skd_node *nodes, const float bmin[3], const float bmax[3], const float *pos,
                     const uint32_t *idx, const rtp_ray_packet *pk, const uint32_t *mask, rtp_packet_hits *out,
                     rtp_packet_stats *st, int large)
{
    pctx c;
    rtp_packet_hits tmp;
    if (!setup(&c, pk, mask, &tmp, st)) return;
    for (uint32_t i = pk->size; i < c.G * 8; i++) tmp.t[i] = INFINITY, tmp.u[i] = tmp.v[i] = 0, tmp.prim[i] = RTP_NO_HIT;
    if (large) {
        c.frustum = build_frustum(&c, pk, mask);
        if (c.frustum) {
            if (st) st->frustum++;
        } else {
            /* No common origin: no inverse frustum; trace as 2x2 packets. */
            if (st) st->small_fallback++;
            rtp_ray_packet *sub = aligned_alloc(32, sizeof *sub);
            rtp_packet_hits *sh = aligned_alloc(32, sizeof *sh);
            if (!sub || !sh) { /* out of memory: single rays, same answers */
                free(sub), free(sh);
                for (uint32_t i = 0; i < pk->size; i++)
                    if ((mask[i >> 5] >> (i & 31)) & 1u) {
                        rtp_ray r;
                        rtp_hit hh;
                        get_ray(pk, i, &r);
                        rtp_skd_intersect1(nodes, bmin, bmax, pos, idx, &r, &hh);
                        out->t[i] = hh.t, out->u[i] = hh.u, out->v[i] = hh.v, out->prim[i] = hh.prim;
                    }
                return;
            }
            for (uint32_t b = 0; b < pk->size; b += 4) {
                memset(sub->active, 0, sizeof sub->active);
                sub->size = 4;
                int any = 0;
                for (uint32_t i = b, j = 0; j < 4; i++, j++) {
                    rtp_ray r = {{0, 0, 0}, 0, {1, 0, 0}, INFINITY};
                    const int on = i < pk->size && ((mask[i >> 5] >> (i & 31)) & 1u);
                    if (on) get_ray(pk, i, &r);
                    rtp_packet_set(sub, j, &r);
                    if (!on) sub->active[0] &= ~(1u << j);
                    any |= on;
                }
                if (!any) continue;
                skd_part(nodes, bmin, bmax, pos, idx, sub, sub->active, sh, st, 0);
                for (uint32_t i = b, j = 0; j < 4 && i < pk->size; i++, j++)
                    if ((mask[i >> 5] >> (i & 31)) & 1u)
                        out->t[i] = sh->t[j], out->u[i] = sh->u[j], out->v[i] = sh->v[j], out->prim[i] = sh->prim[j];
            }
            free(sub);
            free(sh);
            return;
        }
    }
    skd_packet(&c, nodes, bmin, bmax, pos, idx, c.frustum);
    merge(pk, mask, &tmp, out);
}

uint32_t rtp_skd_intersect_packet(const rtp_skd_node *nodes, const float bmin[3], const float bmax[3],
                                  const float *positions, const uint32_t *indices, const rtp_ray_packet *pk,
                                  rtp_packet_hits *hits, rtp_packet_stats *stats)
{
    stats_add_packet(stats);
    if (pk->size == 0 || pk->size > RTP_PACKET_MAX) return 0;
    for (uint32_t i = 0; i < pk->size; i++) hits->t[i] = pk->tmax[i], hits->u[i] = hits->v[i] = 0, hits->prim[i] = RTP_NO_HIT;
    if (!nodes) return 0;
    if (pk->size <= 8) {
        skd_part(nodes, bmin, bmax, positions, indices, pk, pk->active, hits, stats, 0);
        return count_hits(pk, hits);
    }
    /* Split by direction octant (sign bits; -0.0 counts as negative, as in
     * the traversal order). */
    uint32_t parts[8][RTP_PACKET_MAX / 32];
    memset(parts, 0, sizeof parts);
    unsigned used = 0;
    for (uint32_t i = 0; i < pk->size; i++) {
        if (!is_active(pk, i)) continue;
        const unsigned o = (signbit(pk->dx[i]) ? 1u : 0) | (signbit(pk->dy[i]) ? 2u : 0) | (signbit(pk->dz[i]) ? 4u : 0);
        parts[o][i >> 5] |= 1u << (i & 31);
        used |= 1u << o;
    }
    if (stats && __builtin_popcount(used) > 1) {
        stats->octant_split++;
        stats->octant_parts += (uint64_t)__builtin_popcount(used);
    }
    for (unsigned o = 0; o < 8; o++)
        if (used >> o & 1u) skd_part(nodes, bmin, bmax, positions, indices, pk, parts[o], hits, stats, 1);
    return count_hits(pk, hits);
}
#endif
