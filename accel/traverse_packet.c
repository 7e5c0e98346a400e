/* traverse_packet.c - ray packets on the BVH2, the BVH8 and the skd-tree.
 *
 * Setup: rtp_ray_valid and rtp_ray_prepare run on eight lanes at once
 * (same selections and divisions, so the same bits as the scalar ones);
 * done lane by lane they were a third of an 8x8 packet's time.
 *
 * Kernels, all starting from that one working set (rtp_packet_internal.h):
 *  - 2x2 (size <= 4), bvh_quad: the four rays sit twice in the eight AVX2
 *    lanes, so one step tests both children of a node (left child in lanes
 *    0..3, right in 4..7) where a half-masked group used to test one node
 *    after the other. Stack entries keep the far child's lanes and entry
 *    distances and are dropped on pop like rtp_bvh_intersect1's. When the
 *    four rays share their direction signs the near and far planes of both
 *    boxes are picked once per node instead of per lane.
 *  - 2x2 on the BVH8 (rtp_wide_intersect_packet, wide_quad): a node's
 *    eight child boxes (float nodes, rtp_wide_fnode) are loaded once and
 *    tested by each ray on eight lanes; leaves as below (leaf_group).
 *  - larger packets on the BVH8 (wide_packet): the groups and ranges of
 *    the BVH2 kernel below, on a tree with 27x fewer nodes (grid1m: 37k
 *    nodes of 256 bytes for 1M nodes of 32 bytes, whose fetches were a
 *    third of a 16x16 packet's time). A popped node loads its eight child
 *    boxes once, the frustum culls all eight at once (children in lanes),
 *    and each inner survivor gets its first and last group inside the
 *    node's range; a leaf child keeps the node's range (its groups are
 *    slab-tested when it is popped anyway, so a range search would only
 *    test them twice). Survivors go on the stack by the nearest corner
 *    along the packet's mean direction (front to back), and their node or
 *    triangle blocks are prefetched while the nearer ones are traced. In a
 *    leaf, each group reaching its box tests either each triangle on its
 *    lanes (tri8s, read from the block rows) or, when lanes x blocks is
 *    less than the triangles (pixel-sized triangles), each lane on the
 *    blocks, eight triangles at once (rtp_wide_block.h, the single-ray
 *    BVH8 test; a primary packet's block rows relative to its origin are
 *    taken once per leaf).
 *  - everything else: rays in groups of eight AVX2 lanes; a traversal step
 *    tests one node against the groups of the packet. Large packets (more
 *    than one group) follow Wald's "first active ray" scheme, with the last
 *    active one as well: a stack entry remembers the range of groups still
 *    active when it was pushed, so groups that missed a box, before or after
 *    the ones that reached it, are never tested again below it (worth
 *    25-50% on 16x16 packets over a 1M-triangle grid, where triangles are
 *    about a pixel).
 *  - large BVH2 packets on a CPU with AVX-512 F/VL/BW/DQ: the same scheme
 *    on 16-lane groups (traverse_packet_avx512.c, its own translation unit
 *    compiled for AVX-512, picked at the first call by rtp_packet_simd;
 *    RTPACK_SIMD=avx2 in the environment keeps the AVX2 kernel).
 *  - secondary (incoherent) packets on the BVH8, closest and any hit
 *    (wide_multi_closest / wide_multi_any, rtp_wide_intersect_secondary
 *    and rtp_wide_occluded_packet): runs of up to 16 rays, each prepared
 *    as a single ray (not through the set-up below), each node tested ray
 *    by ray with the single-ray node test, so a ray pays only for the
 *    nodes it reaches (comment at the kernels).
 *  - any hit on the BVH2 (rtp_bvh_occluded_packet): the 2x2, group and
 *    AVX-512 kernels above with c->any set: a lane whose hit mask gets a
 *    hit in a leaf is cleared from its group's active mask at the end of
 *    that leaf (retire), so it is not tested again, and the traversal stops
 *    once no lane is left (c->live).
 *  When all active rays of a large packet share their origin and direction
 *  signs (primary rays, c->shared), box - origin is one float for the whole
 *  packet: taken once per node, the lanes only multiply by their
 *  reciprocal, with no per-lane plane selection.
 *
 * Frustum culling (large packets only):
 *  - BVH: when all active rays share their origin and the sign of their
 *    dominant direction axis k, the rays lie in the cone over the rectangle
 *    [amin, amax] x [bmin, bmax] of (d_u / d_k, d_v / d_k); its four side
 *    planes plus the plane through the origin perpendicular to k bound every
 *    ray, and a box entirely outside one of them is skipped for the whole
 *    packet before any lane is tested (the five planes on five lanes: this
 *    test is paid at every node; on the BVH8 a node's eight children on
 *    eight lanes, plane after plane). Otherwise the packet is traced with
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
#include "rtp_packet_internal.h"
#include "rtp_skd.h"
#include "rtp_wide.h"
#include "rtp_wide_block.h"

#include <stdlib.h>
#include <string.h>

#if !defined(RTPACK_NO_SIMD) && defined(__AVX2__) && defined(__FMA__) && defined(__BMI2__)
#define PACKET_AVX2 1
#include <immintrin.h>
#include <stdatomic.h>
#endif

#ifdef PACKET_AVX2
/* 1 = AVX2, 2 = AVX-512 for large BVH2 packets; 0 = not decided yet. Racing
 * first calls all store the same value. RTPACK_SIMD=avx2 keeps the AVX2
 * kernels on an AVX-512 machine (the tests run both). */
static _Atomic int simd_level;

static int simd(void)
{
    int s = atomic_load_explicit(&simd_level, memory_order_relaxed);
    if (s) return s;
    s = 1;
#ifdef RTPACK_AVX512
    const char *e = getenv("RTPACK_SIMD");
    if (!(e && !strcmp(e, "avx2")) && __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vl") &&
        __builtin_cpu_supports("avx512bw") && __builtin_cpu_supports("avx512dq"))
        s = 2;
#endif
    atomic_store_explicit(&simd_level, s, memory_order_relaxed);
    return s;
}

const char *rtp_packet_simd(void) { return simd() == 2 ? "avx512" : "avx2"; }
#else
const char *rtp_packet_simd(void) { return "scalar"; }
#endif


static inline int is_active(const rtp_ray_packet *pk, uint32_t i) { return (pk->active[i >> 5] >> (i & 31)) & 1u; }

static void stats_add_packet(rtp_packet_stats *st) { if (st) st->packets++; }

#ifndef PACKET_AVX2
/* Scalar build: every packet is a loop of single rays through `one`. */
typedef struct single_ctx {
    const void *nodes;
    const float *bmin, *bmax, *positions;
    const uint32_t *indices;
} single_ctx;

static uint32_t single_rays(const rtp_ray_packet *pk, rtp_packet_hits *hits, rtp_packet_stats *stats,
                            int (*one)(const single_ctx *, const rtp_ray *, rtp_hit *), const single_ctx *x)
{
    uint32_t n = 0;
    for (uint32_t i = 0; i < pk->size && i < RTP_PACKET_MAX; i++) {
        rtp_hit h = {0, 0, 0, RTP_NO_HIT};
        if (is_active(pk, i)) {
            rtp_ray r;
            r = rtp_packet_get(pk, i);
            if (!rtp_ray_valid(&r) && stats) stats->invalid_rays++;
            n += (uint32_t)one(x, &r, &h);
        }
        hits->t[i] = h.t, hits->u[i] = h.u, hits->v[i] = h.v, hits->prim[i] = h.prim;
    }
    stats_add_packet(stats);
    return n;
}

static int one_bvh(const single_ctx *x, const rtp_ray *r, rtp_hit *h)
{
    return rtp_bvh_intersect1(x->nodes, x->positions, x->indices, r, h);
}
static int one_wide(const single_ctx *x, const rtp_ray *r, rtp_hit *h) { return rtp_wide_intersect1(x->nodes, r, h); }
static int one_skd(const single_ctx *x, const rtp_ray *r, rtp_hit *h)
{
    return rtp_skd_intersect1(x->nodes, x->bmin, x->bmax, x->positions, x->indices, r, h);
}

uint32_t rtp_bvh_intersect_packet(const rtp_bvh_node *nodes, const float *positions, const uint32_t *indices,
                                  const rtp_ray_packet *pk, rtp_packet_hits *hits, rtp_packet_stats *stats)
{
    const single_ctx x = {nodes, NULL, NULL, positions, indices};
    return single_rays(pk, hits, stats, one_bvh, &x);
}

uint32_t rtp_wide_intersect_packet(const rtp_wide *w, const float *positions, const uint32_t *indices,
                                   const rtp_ray_packet *pk, rtp_packet_hits *hits, rtp_packet_stats *stats)
{
    const single_ctx x = {w, NULL, NULL, positions, indices};
    return single_rays(pk, hits, stats, one_wide, &x);
}

uint32_t rtp_skd_intersect_packet(const rtp_skd_node *nodes, const float bmin[3], const float bmax[3],
                                  const float *positions, const uint32_t *indices, const rtp_ray_packet *pk,
                                  rtp_packet_hits *hits, rtp_packet_stats *stats)
{
    const single_ctx x = {nodes, bmin, bmax, positions, indices};
    return single_rays(pk, hits, stats, one_skd, &x);
}

uint32_t rtp_wide_intersect_secondary(const rtp_wide *w, const rtp_ray_packet *pk, rtp_packet_hits *hits,
                                      rtp_packet_stats *stats)
{
    const single_ctx x = {w, NULL, NULL, NULL, NULL};
    return single_rays(pk, hits, stats, one_wide, &x);
}

/* Any hit, ray by ray through `one`. */
static uint32_t single_occluded(const rtp_ray_packet *pk, uint32_t *occluded, rtp_packet_stats *stats,
                                int (*one)(const single_ctx *, const rtp_ray *), const single_ctx *x)
{
    uint32_t n = 0;
    memset(occluded, 0, RTP_PACKET_MAX / 8);
    stats_add_packet(stats);
    if (pk->size > RTP_PACKET_MAX) return 0; /* as the SIMD build */
    for (uint32_t i = 0; i < pk->size; i++) {
        if (!is_active(pk, i)) continue;
        rtp_ray r;
        r = rtp_packet_get(pk, i);
        if (!rtp_ray_valid(&r) && stats) stats->invalid_rays++;
        if (one(x, &r)) occluded[i >> 5] |= 1u << (i & 31), n++;
    }
    return n;
}

static int occ_bvh(const single_ctx *x, const rtp_ray *r) { return rtp_bvh_occluded1(x->nodes, x->positions, x->indices, r); }
static int occ_wide(const single_ctx *x, const rtp_ray *r) { return rtp_wide_occluded1(x->nodes, r); }

uint32_t rtp_bvh_occluded_packet(const rtp_bvh_node *nodes, const float *positions, const uint32_t *indices,
                                 const rtp_ray_packet *pk, uint32_t occluded[RTP_PACKET_MAX / 32],
                                 rtp_packet_stats *stats)
{
    const single_ctx x = {nodes, NULL, NULL, positions, indices};
    return single_occluded(pk, occluded, stats, occ_bvh, &x);
}

uint32_t rtp_wide_occluded_packet(const rtp_wide *w, const rtp_ray_packet *pk, uint32_t occluded[RTP_PACKET_MAX / 32],
                                  rtp_packet_stats *stats)
{
    const single_ctx x = {w, NULL, NULL, NULL, NULL};
    return single_occluded(pk, occluded, stats, occ_wide, &x);
}
#else

static inline __m256 L(const float *a, uint32_t g) { return _mm256_load_ps(a + 8 * g); }
/* The caller's packet: unaligned loads (free on aligned data), so a packet
 * in malloc'd memory works too. */
static inline __m256 LU(const float *a, uint32_t g) { return _mm256_loadu_ps(a + 8 * g); }

/* The frustum of rays from o whose d[u] / d[k], d[v] / d[k] lie in
 * [amin, amax] x [bmin, bmax] and whose d[k] has sign sneg. */
static int frustum_planes(pctx *c, const float o[3], int k, int sneg, float amin, float amax, float bmin, float bmax)
{
    const int u = (k + 1) % 3, v = (k + 2) % 3;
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
    memset(c->fnv, 0, sizeof c->fnv);
    memset(c->fsel, 0, sizeof c->fsel);
    for (int i = 0; i < 5; i++)
        for (int j = 0; j < 3; j++) {
            const uint32_t all = c->fn[i][j] >= 0 ? 0xFFFFFFFFu : 0;
            c->fnv[j][i] = c->fn[i][j];
            memcpy(&c->fsel[j][i], &all, 4);
        }
    memcpy(c->fo, o, 3 * sizeof *o);
    return 1;
}

static inline __m256 absv(__m256 x) { return _mm256_andnot_ps(_mm256_set1_ps(-0.0f), x); }
static inline __m256 finitev(__m256 x) { return _mm256_cmp_ps(absv(x), _mm256_set1_ps(INFINITY), _CMP_LT_OQ); }
/* m0 ? x : m1 ? y : z */
static inline __m256 pick3(__m256 m0, __m256 m1, __m256 x, __m256 y, __m256 z)
{
    return _mm256_blendv_ps(_mm256_blendv_ps(z, y, m1), x, m0);
}

/* Prepares the lanes of `mask` (bit i = ray i traced); returns 0 if none.
 * The selections and divisions are rtp_ray_prepare's, so every lane gets
 * the bits a single ray gets. */
static int setup(pctx *c, const rtp_ray_packet *pk, const uint32_t *mask, rtp_packet_hits *hits,
                 rtp_packet_stats *st)
{
    const uint32_t n = pk->size;
    c->G = (n + 7) / 8;
    c->h = hits;
    c->st = st;
    c->frustum = c->shared = c->uperm = 0; /* packet_begin sets them for more than one group */
    c->any = 0;
    c->live = 0;
    int first = -1;
    const __m256 zero = _mm256_setzero_ps(), one = _mm256_set1_ps(1.0f), inf = _mm256_set1_ps(INFINITY);
    for (uint32_t g = 0; g < c->G; g++) {
        const uint32_t i0 = 8 * g;
        unsigned on = (mask[i0 >> 5] >> (i0 & 31)) & 0xFFu;
        if (n - i0 < 8) on &= (1u << (n - i0)) - 1;
        __m256 o[3] = {LU(pk->ox, g), LU(pk->oy, g), LU(pk->oz, g)};
        __m256 d[3] = {LU(pk->dx, g), LU(pk->dy, g), LU(pk->dz, g)};
        __m256 tmin = LU(pk->tmin, g);
        const __m256 tmax = LU(pk->tmax, g);
        /* rtp_ray_valid */
        __m256 ok = _mm256_and_ps(_mm256_and_ps(finitev(o[0]), finitev(o[1])), finitev(o[2]));
        ok = _mm256_and_ps(ok, _mm256_and_ps(_mm256_and_ps(finitev(d[0]), finitev(d[1])), finitev(d[2])));
        ok = _mm256_and_ps(ok, _mm256_or_ps(_mm256_or_ps(_mm256_cmp_ps(d[0], zero, _CMP_NEQ_UQ),
                                                         _mm256_cmp_ps(d[1], zero, _CMP_NEQ_UQ)),
                                            _mm256_cmp_ps(d[2], zero, _CMP_NEQ_UQ)));
        ok = _mm256_and_ps(ok, _mm256_and_ps(finitev(tmin), _mm256_cmp_ps(tmin, zero, _CMP_GE_OQ)));
        ok = _mm256_and_ps(ok, _mm256_cmp_ps(tmax, tmin, _CMP_GE_OQ)); /* also refuses a NaN tmax */
        const unsigned valid = (unsigned)_mm256_movemask_ps(ok);
        if (st) st->invalid_rays += (uint64_t)__builtin_popcount(on & ~valid);
        on &= valid;
        c->act[g] = (uint8_t)on;
        c->live += (uint32_t)__builtin_popcount(on);
        /* Lanes not traced get a harmless ray: origin 0, direction +x. */
        _Alignas(32) static const uint32_t bits[8] = {1, 2, 4, 8, 16, 32, 64, 128};
        const __m256i bv = _mm256_load_si256((const __m256i *)bits);
        const __m256 onm = _mm256_castsi256_ps(_mm256_cmpeq_epi32(_mm256_and_si256(_mm256_set1_epi32((int)on), bv), bv));
        for (int k = 0; k < 3; k++) o[k] = _mm256_and_ps(o[k], onm);
        d[0] = _mm256_blendv_ps(one, d[0], onm);
        d[1] = _mm256_and_ps(d[1], onm), d[2] = _mm256_and_ps(d[2], onm);
        tmin = _mm256_and_ps(tmin, onm);
        /* rtp_ray_prepare: kz = the first axis of largest |d|, then kx, ky
         * cyclic after it, swapped when d[kz] < 0. */
        const __m256 a0 = absv(d[0]), a1 = absv(d[1]), a2 = absv(d[2]);
        const __m256 m1 = _mm256_cmp_ps(a1, a0, _CMP_GT_OQ);
        const __m256 kz2 = _mm256_cmp_ps(a2, _mm256_blendv_ps(a0, a1, m1), _CMP_GT_OQ);
        const __m256 kz1 = _mm256_andnot_ps(kz2, m1), kz0 = _mm256_andnot_ps(_mm256_or_ps(kz2, m1), _mm256_castsi256_ps(_mm256_set1_epi32(-1)));
        const __m256 dkz = pick3(kz0, kz1, d[0], d[1], d[2]);
        const __m256 sw = _mm256_cmp_ps(dkz, zero, _CMP_LT_OQ);
        const __m256 kx0 = _mm256_blendv_ps(kz2, kz1, sw), kx1 = _mm256_blendv_ps(kz0, kz2, sw);
        const __m256 ky0 = _mm256_blendv_ps(kz1, kz2, sw), ky1 = _mm256_blendv_ps(kz2, kz0, sw);
        const __m256 dkx = pick3(kx0, kx1, d[0], d[1], d[2]), dky = pick3(ky0, ky1, d[0], d[1], d[2]);
        _mm256_store_ps(c->sh[0] + i0, _mm256_div_ps(dkx, dkz));
        _mm256_store_ps(c->sh[1] + i0, _mm256_div_ps(dky, dkz));
        const __m256 inv[3] = {_mm256_div_ps(one, d[0]), _mm256_div_ps(one, d[1]), _mm256_div_ps(one, d[2])};
        /* 1 / d[kz] is inv[kz]: the same division */
        _mm256_store_ps(c->sh[2] + i0, pick3(kz0, kz1, inv[0], inv[1], inv[2]));
        _mm256_store_ps(c->op[0] + i0, pick3(kx0, kx1, o[0], o[1], o[2]));
        _mm256_store_ps(c->op[1] + i0, pick3(ky0, ky1, o[0], o[1], o[2]));
        _mm256_store_ps(c->op[2] + i0, pick3(kz0, kz1, o[0], o[1], o[2]));
        const __m256 km[6] = {kx0, kx1, ky0, ky1, kz0, kz1};
        for (int j = 0; j < 6; j++) _mm256_store_ps(c->km[j] + i0, km[j]);
        for (int k = 0; k < 3; k++) {
            _mm256_store_ps(c->o[k] + i0, o[k]);
            _mm256_store_ps(c->inv[k] + i0, inv[k]); /* +-inf for +-0: the slab test handles it */
            _mm256_store_ps(c->negm[k] + i0, _mm256_castsi256_ps(_mm256_srai_epi32(_mm256_castps_si256(d[k]), 31)));
        }
        _mm256_store_ps(c->tmin + i0, tmin);
        _mm256_store_ps(c->tbox + i0, _mm256_mul_ps(tmin, _mm256_set1_ps(RTP_TMIN_SCALE)));
        /* Untraced lanes report RTP_NO_HIT at their tmax; padding lanes are
         * scratch and get +inf. */
        const __m256 pad = _mm256_castsi256_ps(_mm256_cmpgt_epi32(_mm256_set1_epi32((int)(n - i0)),
                                                                  _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7)));
        _mm256_store_ps(hits->t + i0, _mm256_blendv_ps(inf, tmax, pad));
        _mm256_store_ps(hits->u + i0, zero);
        _mm256_store_ps(hits->v + i0, zero);
        _mm256_store_si256((__m256i *)(hits->prim + i0), _mm256_set1_epi32(-1));
        /* One permutation for the whole group lets tri8 broadcast vertices. */
        c->perm[g][0] = -1;
        if (on) {
            int uniform = 1;
            for (int j = 0; j < 6; j++) {
                const unsigned b = (unsigned)_mm256_movemask_ps(km[j]) & on;
                uniform &= b == 0 || b == on;
            }
            const unsigned l = (unsigned)__builtin_ctz(on);
            if (uniform) {
                uint32_t w[6];
                for (int j = 0; j < 6; j++) w[j] = ((unsigned)_mm256_movemask_ps(km[j]) >> l) & 1u;
                c->perm[g][0] = (int8_t)(w[0] ? 0 : w[1] ? 1 : 2);
                c->perm[g][1] = (int8_t)(w[2] ? 0 : w[3] ? 1 : 2);
                c->perm[g][2] = (int8_t)(w[4] ? 0 : w[5] ? 1 : 2);
            }
            if (first < 0) {
                first = (int)(i0 + l);
                for (int k = 0; k < 3; k++) c->neg[k] = ((unsigned)_mm256_movemask_ps(d[k]) >> l) & 1u;
            }
        }
    }
    return first >= 0;
}

/* Is the frustum buildable (common origin, dominant-axis sign shared)? */
static int build_frustum(pctx *c, const rtp_ray_packet *pk)
{
    uint32_t fg = 0;
    while (fg < c->G && !c->act[fg]) fg++;
    if (fg >= c->G) return 0;
    const uint32_t first = 8 * fg + (uint32_t)__builtin_ctz(c->act[fg]);
    const float o[3] = {pk->ox[first], pk->oy[first], pk->oz[first]};
    const float d0[3] = {pk->dx[first], pk->dy[first], pk->dz[first]};
    int k = 0;
    if (fabsf(d0[1]) > fabsf(d0[k])) k = 1;
    if (fabsf(d0[2]) > fabsf(d0[k])) k = 2;
    const int u = (k + 1) % 3, v = (k + 2) % 3;
    const float *dir[3] = {pk->dx, pk->dy, pk->dz};
    const int sneg = signbit(d0[k]) != 0;
    const __m256 ox = _mm256_set1_ps(o[0]), oy = _mm256_set1_ps(o[1]), oz = _mm256_set1_ps(o[2]);
    __m256 amin = _mm256_set1_ps(INFINITY), bmin = amin, amax = _mm256_set1_ps(-INFINITY), bmax = amax;
    for (uint32_t g = fg; g < c->G; g++) {
        const unsigned act = c->act[g];
        if (!act) continue;
        const __m256 same = _mm256_and_ps(_mm256_and_ps(_mm256_cmp_ps(LU(pk->ox, g), ox, _CMP_EQ_OQ),
                                                        _mm256_cmp_ps(LU(pk->oy, g), oy, _CMP_EQ_OQ)),
                                          _mm256_cmp_ps(LU(pk->oz, g), oz, _CMP_EQ_OQ));
        const __m256 dk = L(dir[k], g);
        const __m256 ok = _mm256_and_ps(same, _mm256_cmp_ps(dk, _mm256_setzero_ps(), _CMP_NEQ_OQ));
        if (((unsigned)_mm256_movemask_ps(ok) & act) != act) return 0;
        if (((unsigned)_mm256_movemask_ps(dk) & act) != (sneg ? act : 0)) return 0;
        _Alignas(32) static const uint32_t bits[8] = {1, 2, 4, 8, 16, 32, 64, 128};
        const __m256i bv = _mm256_load_si256((const __m256i *)bits);
        const __m256 am = _mm256_castsi256_ps(_mm256_cmpeq_epi32(_mm256_and_si256(_mm256_set1_epi32((int)act), bv), bv));
        const __m256 a = _mm256_div_ps(L(dir[u], g), dk), b = _mm256_div_ps(L(dir[v], g), dk);
        amin = _mm256_blendv_ps(amin, _mm256_min_ps(a, amin), am), amax = _mm256_blendv_ps(amax, _mm256_max_ps(a, amax), am);
        bmin = _mm256_blendv_ps(bmin, _mm256_min_ps(b, bmin), am), bmax = _mm256_blendv_ps(bmax, _mm256_max_ps(b, bmax), am);
    }
    _Alignas(32) float r[4][8];
    _mm256_store_ps(r[0], amin), _mm256_store_ps(r[1], amax), _mm256_store_ps(r[2], bmin), _mm256_store_ps(r[3], bmax);
    float lo_a = INFINITY, hi_a = -INFINITY, lo_b = INFINITY, hi_b = -INFINITY;
    for (int l = 0; l < 8; l++) {
        lo_a = r[0][l] < lo_a ? r[0][l] : lo_a, hi_a = r[1][l] > hi_a ? r[1][l] : hi_a;
        lo_b = r[2][l] < lo_b ? r[2][l] : lo_b, hi_b = r[3][l] > hi_b ? r[3][l] : hi_b;
    }
    return frustum_planes(c, o, k, sneg, lo_a, hi_a, lo_b, hi_b);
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
    __m256 t0 = L(c->tbox, g);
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

/* slab8 for a shared packet (sbox: box - origin taken once per node). */
static inline unsigned slab8s(const pctx *c, uint32_t g, const sbox *b)
{
    __m256 t0 = L(c->tbox, g);
    __m256 t1 = _mm256_mul_ps(L(c->h->t, g), _mm256_set1_ps(RTP_CULL_SCALE));
    for (int k = 0; k < 3; k++) {
        const __m256 inv = L(c->inv[k], g);
        const __m256 tn = _mm256_mul_ps(_mm256_set1_ps(b->n[k]), inv);
        const __m256 tf = _mm256_mul_ps(_mm256_mul_ps(_mm256_set1_ps(b->f[k]), inv), _mm256_set1_ps(RTP_FAR_SCALE));
        t0 = _mm256_max_ps(tn, t0);
        t1 = _mm256_min_ps(tf, t1);
    }
    return (unsigned)_mm256_movemask_ps(_mm256_cmp_ps(t0, t1, _CMP_LE_OQ)) & c->act[g];
}

/* Is every active lane's origin the first's, bit for bit (so box - origin
 * is the lane's own difference, signed zeros included), and are its signs
 * neg[]? */
static int shared_rays(pctx *c, const rtp_ray_packet *pk)
{
    uint32_t fg = 0;
    while (fg < c->G && !c->act[fg]) fg++;
    if (fg >= c->G) return 0;
    const uint32_t first = 8 * fg + (uint32_t)__builtin_ctz(c->act[fg]);
    c->so[0] = pk->ox[first], c->so[1] = pk->oy[first], c->so[2] = pk->oz[first];
    __m256i so[3];
    for (int k = 0; k < 3; k++) so[k] = _mm256_castps_si256(_mm256_set1_ps(c->so[k]));
    for (uint32_t g = fg; g < c->G; g++) {
        const unsigned act = c->act[g];
        if (!act) continue;
        __m256i same = _mm256_set1_epi32(-1);
        for (int k = 0; k < 3; k++)
            same = _mm256_and_si256(same, _mm256_cmpeq_epi32(_mm256_castps_si256(L(c->o[k], g)), so[k]));
        if (((unsigned)_mm256_movemask_ps(_mm256_castsi256_ps(same)) & act) != act) return 0;
        for (int k = 0; k < 3; k++)
            if (((unsigned)_mm256_movemask_ps(L(c->negm[k], g)) & act) != (c->neg[k] ? act : 0)) return 0;
    }
    return 1;
}

static inline __m256 sel3(const float *p, uint32_t cs, const pctx *c, int a, uint32_t g)
{
    /* p[k_a] per lane: k_a == 0 ? x : k_a == 1 ? y : z */
    const __m256 x = _mm256_set1_ps(p[0]), y = _mm256_set1_ps(p[cs]), z = _mm256_set1_ps(p[2 * cs]);
    return _mm256_blendv_ps(_mm256_blendv_ps(z, y, L(c->km[2 * a + 1], g)), x, L(c->km[2 * a], g));
}

/* rtp_tri_test + rtp_hit_better on the lanes `m` of group g, for leaf-order
 * triangle prim whose vertex v has coordinate k at pv[k * cs]: cs = 1 for
 * the indexed mesh, the block's triangle count for a triangle of a BVH8
 * block (one row per coordinate, rtp_wide.h). */
static inline void tri8s(pctx *c, uint32_t g, unsigned m, const float *p0, const float *p1, const float *p2,
                         uint32_t cs, uint32_t prim)
{
    __m256 P0[3], P1[3], P2[3];
    const int8_t *pm = c->perm[g];
    if (pm[0] >= 0) {
        for (int a = 0; a < 3; a++) {
            P0[a] = _mm256_set1_ps(p0[pm[a] * cs]);
            P1[a] = _mm256_set1_ps(p1[pm[a] * cs]);
            P2[a] = _mm256_set1_ps(p2[pm[a] * cs]);
        }
    } else {
        for (int a = 0; a < 3; a++) {
            P0[a] = sel3(p0, cs, c, a, g);
            P1[a] = sel3(p1, cs, c, a, g);
            P2[a] = sel3(p2, cs, c, a, g);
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
    if (zm) { /* an edge function was 0: the scalar test decides in double */
        float v[3][3];
        for (int k = 0; k < 3; k++) v[0][k] = p0[k * cs], v[1][k] = p1[k * cs], v[2][k] = p2[k * cs];
        for (unsigned z = zm; z; z &= z - 1) lane_tri(c, 8 * g + (unsigned)__builtin_ctz(z), v[0], v[1], v[2], prim);
    }
}

static inline void tri8(pctx *c, uint32_t g, unsigned m, const float *p0, const float *p1, const float *p2,
                        uint32_t prim)
{
    tri8s(c, g, m, p0, p1, p2, 1, prim);
}

/* Any hit: the lanes of group g that have a hit (every hit the kernels
 * keep has tmin <= t <= tmax) are occluded and leave the traversal. */
static inline void retire(pctx *c, uint32_t g)
{
    const __m256i prim = _mm256_load_si256((const __m256i *)(c->h->prim + 8 * g));
    const unsigned hit = ~(unsigned)_mm256_movemask_ps(_mm256_castsi256_ps(_mm256_cmpeq_epi32(prim, _mm256_set1_epi32(-1)))) &
                         c->act[g];
    c->act[g] &= (uint8_t)~hit;
    c->live -= (uint32_t)__builtin_popcount(hit);
}

static inline void leaf(pctx *c, uint32_t g0, uint32_t e, unsigned m0, const float bmin[3], const float bmax[3],
                        const float *pos, const uint32_t *idx, uint32_t first, uint32_t count, int ifc)
{
    /* Group-major: each group tests its lanes against the leaf box once,
     * then against every (not culled) triangle. BVH2 and skd leaves alike
     * hold at most RTP_MAX_LEAF_SIZE triangles (rtp_nodes.h: the reader and
     * the validators refuse larger ones). */
    uint8_t culled[RTP_MAX_LEAF_SIZE + 1];
    for (uint32_t i = 0; i < count; i++) {
        culled[i] = 0;
        if (ifc) {
            const uint32_t *t = idx + (size_t)(first + i) * 3;
            culled[i] = (uint8_t)ifc_cull(c, pos + (size_t)t[0] * 3, pos + (size_t)t[1] * 3, pos + (size_t)t[2] * 3);
            if (culled[i] && c->st) c->st->frustum_culled++;
        }
    }
    const sbox sb = c->shared ? shared_box(c, bmin, bmax) : (sbox){{0, 0, 0}, {0, 0, 0}};
    for (uint32_t g = g0; g < e; g++) {
        const unsigned m = g == g0 ? m0 : c->shared ? slab8s(c, g, &sb) : slab8(c, g, bmin, bmax);
        if (!m) continue;
        for (uint32_t i = 0; i < count; i++) {
            if (culled[i]) continue;
            const uint32_t *t = idx + (size_t)(first + i) * 3;
            tri8(c, g, m, pos + (size_t)t[0] * 3, pos + (size_t)t[1] * 3, pos + (size_t)t[2] * 3, first + i);
        }
        if (c->any) retire(c, g);
    }
}

/* First group in [g, e) with a lane hitting the box (e when none); its
 * mask in *m. */
static inline uint32_t first_group(const pctx *c, uint32_t g, uint32_t e, const float bmin[3], const float bmax[3],
                                   unsigned *m)
{
    if (c->shared) {
        const sbox sb = shared_box(c, bmin, bmax);
        for (; g < e; g++)
            if ((*m = slab8s(c, g, &sb)) != 0) return g;
        return g;
    }
    for (; g < e; g++)
        if ((*m = slab8(c, g, bmin, bmax)) != 0) return g;
    return g;
}

/* One past the last group in (g, e) with a lane hitting the box, g + 1
 * when only g does (Wald's first and last active ray, per group): groups
 * below a box that no ray of theirs reaches are not tested again in its
 * subtree, which matters most when triangles are about a pixel wide. */
static inline uint32_t last_group(const pctx *c, uint32_t g, uint32_t e, const float bmin[3], const float bmax[3])
{
    if (c->shared) {
        const sbox sb = shared_box(c, bmin, bmax);
        for (; e > g + 1; e--)
            if (slab8s(c, e - 1, &sb)) return e;
        return g + 1;
    }
    for (; e > g + 1; e--)
        if (slab8(c, e - 1, bmin, bmax)) return e;
    return g + 1;
}

static void bvh_packet(pctx *c, const rtp_bvh_node *nodes, const float *pos, const uint32_t *idx)
{
    pentry stack[RTP_STACK_SIZE];
    int sp = 0;
    uint32_t n = 0, g = 0, e = c->G;
    for (;;) {
        const rtp_bvh_node *nd = &nodes[n];
        unsigned m = 0;
        if (c->frustum && frustum_cull(c, nd->bmin, nd->bmax)) {
            if (c->st) c->st->frustum_culled++;
            goto pop;
        }
        g = first_group(c, g, e, nd->bmin, nd->bmax, &m);
        if (g >= e) goto pop;
        e = last_group(c, g, e, nd->bmin, nd->bmax);
        if (nd->count) {
            leaf(c, g, e, m, nd->bmin, nd->bmax, pos, idx, nd->offset, nd->count, 0);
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

/* 2x2 packets: the four rays sit twice in the eight lanes, so one slab
 * step tests both children of a node (lanes 0..3 the left, 4..7 the right
 * child) instead of half-empty lanes testing one node after the other. A
 * stack entry keeps the far child's lanes and their entry distances, and
 * is dropped on pop where every lane entered beyond its closest hit: lane
 * by lane what rtp_bvh_intersect1 does. */
typedef struct qentry {
    _Alignas(16) float tn[4];
    uint32_t node, m;
} qentry;

static void bvh_quad(pctx *c, const rtp_bvh_node *nodes, const float *pos, const uint32_t *idx)
{
    const rtp_bvh_node *root = &nodes[0];
    unsigned m = slab8(c, 0, root->bmin, root->bmax) & 0xFu;
    if (!m) return;
    for (int k = 0; k < 3; k++) {
        memcpy(c->o[k] + 4, c->o[k], 16);
        memcpy(c->inv[k] + 4, c->inv[k], 16);
        memcpy(c->negm[k] + 4, c->negm[k], 16);
    }
    memcpy(c->tbox + 4, c->tbox, 16);
    const __m256 o0 = L(c->o[0], 0), o1 = L(c->o[1], 0), o2 = L(c->o[2], 0);
    const __m256 i0 = L(c->inv[0], 0), i1 = L(c->inv[1], 0), i2 = L(c->inv[2], 0);
    const __m256 n0 = L(c->negm[0], 0), n1 = L(c->negm[1], 0), n2 = L(c->negm[2], 0);
    const __m256 tbox = L(c->tbox, 0), far = _mm256_set1_ps(RTP_FAR_SCALE), cull = _mm256_set1_ps(RTP_CULL_SCALE);
    /* Usually all four rays have the direction signs of the first. */
    const unsigned act = c->act[0];
    int uni = 1;
    for (int k = 0; k < 3; k++) uni &= ((unsigned)_mm256_movemask_ps(L(c->negm[k], 0)) & act) == (c->neg[k] ? act : 0);
    const __m256 sm = _mm256_castsi256_ps(_mm256_setr_epi32(-c->neg[0], -c->neg[1], -c->neg[2], 0, -c->neg[0],
                                                            -c->neg[1], -c->neg[2], 0));
    qentry stack[RTP_STACK_SIZE];
    int sp = 0;
    uint32_t n = 0;
    for (;;) {
        const rtp_bvh_node *nd = &nodes[n];
        if (nd->count) {
            for (uint32_t i = nd->offset, e = nd->offset + nd->count; i < e; i++) {
                const uint32_t *t = idx + (size_t)i * 3;
                tri8(c, 0, m, pos + (size_t)t[0] * 3, pos + (size_t)t[1] * 3, pos + (size_t)t[2] * 3, i);
            }
            if (c->any) retire(c, 0);
            goto pop;
        }
        {
            const uint32_t ca = n + 1, cb = nd->offset;
            /* A node is bmin, offset, bmax, count: one load per child, and
             * an in-lane broadcast gives each half its child's plane. */
            const __m256 A = _mm256_loadu_ps((const float *)&nodes[ca]), B = _mm256_loadu_ps((const float *)&nodes[cb]);
            const __m256 lo = _mm256_permute2f128_ps(A, B, 0x20), hi = _mm256_permute2f128_ps(A, B, 0x31);
            const __m256 ht = _mm256_broadcast_ps((const __m128 *)c->h->t);
            __m256 t0 = tbox, t1 = _mm256_mul_ps(ht, cull);
#define QAXIS(K, O, I, N)                                                                                             \
    do {                                                                                                              \
        const __m256 l = _mm256_mul_ps(_mm256_sub_ps(_mm256_permute_ps(lo, 0x55 * K), O), I);                         \
        const __m256 h = _mm256_mul_ps(_mm256_sub_ps(_mm256_permute_ps(hi, 0x55 * K), O), I);                         \
        t0 = _mm256_max_ps(_mm256_blendv_ps(l, h, N), t0);                                                            \
        t1 = _mm256_min_ps(_mm256_mul_ps(_mm256_blendv_ps(h, l, N), far), t1);                                        \
    } while (0)
            if (uni) { /* near and far planes picked once for both boxes */
                const __m256 nr = _mm256_blendv_ps(lo, hi, sm), fr = _mm256_blendv_ps(hi, lo, sm);
#define QAXU(K, O, I)                                                                                                \
    do {                                                                                                              \
        t0 = _mm256_max_ps(_mm256_mul_ps(_mm256_sub_ps(_mm256_permute_ps(nr, 0x55 * K), O), I), t0);                  \
        t1 = _mm256_min_ps(_mm256_mul_ps(_mm256_mul_ps(_mm256_sub_ps(_mm256_permute_ps(fr, 0x55 * K), O), I), far), t1); \
    } while (0)
                QAXU(0, o0, i0);
                QAXU(1, o1, i1);
                QAXU(2, o2, i2);
#undef QAXU
            } else {
                QAXIS(0, o0, i0, n0);
                QAXIS(1, o1, i1, n1);
                QAXIS(2, o2, i2, n2);
            }
#undef QAXIS
            const unsigned hm = (unsigned)_mm256_movemask_ps(_mm256_cmp_ps(t0, t1, _CMP_LE_OQ)) & (m | m << 4);
            const unsigned ha = hm & 0xFu, hb = hm >> 4;
            if (ha && hb) {
                const int swap = c->neg[nd->axis];
                if (sp < RTP_STACK_SIZE) {
                    qentry *e = &stack[sp++];
                    _mm_store_ps(e->tn, swap ? _mm256_castps256_ps128(t0) : _mm256_extractf128_ps(t0, 1));
                    e->node = swap ? ca : cb, e->m = swap ? ha : hb;
                }
                n = swap ? cb : ca, m = swap ? hb : ha;
                continue;
            }
            if (ha | hb) {
                n = ha ? ca : cb, m = ha | hb;
                continue;
            }
        }
    pop:
        for (;;) {
            if (sp == 0 || !c->live) return;
            const qentry *e = &stack[--sp];
            const __m128 tc = _mm_mul_ps(_mm_load_ps(c->h->t), _mm_set1_ps(RTP_CULL_SCALE));
            /* act: an any-hit packet's rays that are not occluded yet */
            m = e->m & c->act[0] & (unsigned)_mm_movemask_ps(_mm_cmp_ps(_mm_load_ps(e->tn), tc, _CMP_LE_OQ));
            if (m) {
                n = e->node;
                break;
            }
        }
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
        g = first_group(c, g, c->G, lo, hi, &m);
        if (g >= c->G) goto pop;
        {
            const uint32_t axis = nd->meta & 3u;
            if (axis == RTP_SKD_LEAF) {
                leaf(c, g, c->G, m, lo, hi, pos, idx, nd->child, nd->meta >> RTP_SKD_COUNT_SHIFT, ifc);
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

/* The working set of a packet for the group kernels (every size on the
 * BVH2, more than four rays on the BVH8): setup, then for a large packet
 * its frustum and whether its rays share origin and signs. The hit arrays
 * are the working set and need whole groups: the kernel traces into *pad
 * when the caller's size is not a multiple of 8 (packet_end copies back).
 * Returns 0 when there is nothing to trace (hits already filled in). */
/* Do all groups with active lanes have the same uniform axis order? */
static int uniform_perm(const pctx *c)
{
    int first = -1;
    for (uint32_t g = 0; g < c->G; g++) {
        if (!c->act[g]) continue;
        if (c->perm[g][0] < 0) return 0;
        if (first < 0) first = (int)g;
        else if (memcmp(c->perm[g], c->perm[first], 3)) return 0;
    }
    return 1;
}

static int packet_begin(pctx *c, const rtp_ray_packet *pk, rtp_packet_hits *hits, rtp_packet_hits *pad, int have_tree,
                        rtp_packet_stats *stats)
{
    if (!setup(c, pk, pk->active, pk->size % 8 ? pad : hits, stats) || !have_tree) {
        for (uint32_t i = 0; i < pk->size; i++) hits->prim[i] = RTP_NO_HIT, hits->t[i] = pk->tmax[i], hits->u[i] = hits->v[i] = 0;
        return 0;
    }
    if (c->G > 1) {
        c->frustum = build_frustum(c, pk);
        c->shared = shared_rays(c, pk);
        c->uperm = c->shared && uniform_perm(c);
        if (stats) {
            if (c->frustum) stats->frustum++;
            else stats->no_frustum++;
        }
    }
    return 1;
}

static uint32_t packet_end(const pctx *c, const rtp_ray_packet *pk, rtp_packet_hits *hits)
{
    const rtp_packet_hits *h = c->h;
    if (h != hits) {
        memcpy(hits->t, h->t, pk->size * 4), memcpy(hits->u, h->u, pk->size * 4);
        memcpy(hits->v, h->v, pk->size * 4), memcpy(hits->prim, h->prim, pk->size * 4);
    }
    return count_hits(pk, hits);
}

uint32_t rtp_bvh_intersect_packet(const rtp_bvh_node *nodes, const float *positions, const uint32_t *indices,
                                  const rtp_ray_packet *pk, rtp_packet_hits *hits, rtp_packet_stats *stats)
{
    stats_add_packet(stats);
    if (pk->size == 0 || pk->size > RTP_PACKET_MAX) return 0;
    pctx c;
    rtp_packet_hits pad;
    if (!packet_begin(&c, pk, hits, &pad, nodes != NULL, stats)) return 0;
    if (pk->size <= 4) bvh_quad(&c, nodes, positions, indices);
#ifdef RTPACK_AVX512
    else if (c.G > 1 && simd() == 2) rtp_bvh_packet_avx512(&c, nodes, positions, indices);
#endif
    else bvh_packet(&c, nodes, positions, indices);
    return packet_end(&c, pk, hits);
}

/* ------------------------------------------------- BVH8 leaves */

/* Lane i against one block whose rows (block_rows) it shares. */
static inline void lane_block(pctx *c, uint32_t i, const __m256 d[9], const float *blk, uint32_t bm, uint32_t s)
{
    const __m256 sh[3] = {_mm256_set1_ps(c->sh[0][i]), _mm256_set1_ps(c->sh[1][i]), _mm256_set1_ps(c->sh[2][i])};
    const float tmin = c->tmin[i];
    rtp_hit hit = {c->h->t[i], c->h->u[i], c->h->v[i], c->h->prim[i]};
    unsigned slow;
    block_hit(d, bm, s, sh, tmin, &hit, 0, &slow);
    if (slow) { /* a zero edge function: the scalar test decides in double */
        rtp_ray_pre p;
        lane_pre(c, i, &p);
        for (; slow; slow &= slow - 1) {
            const unsigned j = (unsigned)__builtin_ctz(slow);
            block_lane(&p, tmin, blk, bm, j, s + j, &hit);
        }
    }
    c->h->t[i] = hit.t, c->h->u[i] = hit.u, c->h->v[i] = hit.v, c->h->prim[i] = hit.prim;
}

/* The lanes m of group g one by one against the leaf's blocks, eight
 * triangles on eight lanes (rtp_wide_block.h, the single-ray BVH8 test):
 * cheaper than tri8 per triangle when few lanes of the group reach the
 * leaf. When the lanes share origin and axis order (a primary packet), a
 * block's vertices relative to the origin are taken once for all of them. */
static void leaf_lanes(pctx *c, uint32_t g, unsigned m, const float *tris, uint32_t first, uint32_t cnt)
{
    const int uniform = c->perm[g][0] >= 0, common = uniform && c->shared;
    int k[3] = {0, 1, 2};
    if (uniform)
        for (int a = 0; a < 3; a++) k[a] = c->perm[g][a];
    for (uint32_t s = first, e = first + cnt; s < e; s += RTP_WIDE_BLOCK) {
        const uint32_t bm = e - s < RTP_WIDE_BLOCK ? e - s : RTP_WIDE_BLOCK;
        const float *blk = tris + (size_t)s * 9;
        __m256 d[9], o[3];
        if (common) {
            const uint32_t i0 = 8 * g + (unsigned)__builtin_ctz(m);
            for (int a = 0; a < 3; a++) o[a] = _mm256_set1_ps(c->op[a][i0]);
            block_rows(blk, bm, k, o, d);
            for (unsigned b = m; b; b &= b - 1) lane_block(c, 8 * g + (unsigned)__builtin_ctz(b), d, blk, bm, s);
            continue;
        }
        for (unsigned b = m; b; b &= b - 1) {
            const uint32_t i = 8 * g + (unsigned)__builtin_ctz(b);
            if (!uniform) lane_axes(c, i, k);
            for (int a = 0; a < 3; a++) o[a] = _mm256_set1_ps(c->op[a][i]);
            block_rows(blk, bm, k, o, d);
            lane_block(c, i, d, blk, bm, s);
        }
    }
}

/* Triangles [first, first + cnt) of a BVH8 leaf on the lanes m of group
 * g: each lane on the blocks (leaf_lanes) when lanes x blocks is less than
 * the triangles (fewer tests), else each triangle on those lanes (tri8s,
 * straight from the block rows). Both are rtp_tri_test's operations, so the choice never
 * changes an answer. */
static inline void leaf_group(pctx *c, uint32_t g, unsigned m, const float *tris, uint32_t first, uint32_t cnt)
{
    const uint32_t nblk = (cnt + RTP_WIDE_BLOCK - 1) / RTP_WIDE_BLOCK;
    if ((uint32_t)__builtin_popcount(m) * nblk < cnt) {
        leaf_lanes(c, g, m, tris, first, cnt);
        return;
    }
    for (uint32_t s = first, e = first + cnt; s < e; s += RTP_WIDE_BLOCK) {
        const uint32_t bm = e - s < RTP_WIDE_BLOCK ? e - s : RTP_WIDE_BLOCK;
        const float *blk = tris + (size_t)s * 9;
        for (uint32_t j = 0; j < bm; j++) tri8s(c, g, m, blk + j, blk + 3 * bm + j, blk + 6 * bm + j, bm, s + j);
    }
}

/* 2x2 packets over the BVH8: a node's eight child boxes (float nodes) are
 * loaded once and tested by each of the four rays on eight lanes, so the
 * rays share the node fetch, and
 * the four tests are independent work for the core where the BVH2 kernel
 * waits on one node after the other. Hit children go on the stack with the
 * rays that reached them and those rays' entry distances, sorted by the
 * smallest of them (closest on top); a pop keeps the rays that still enter
 * before their closest hit, ray by ray what rtp_wide_intersect1 does. */
static inline void wide_boxes(const rtp_wide_fnode *nd, __m256 lo[3], __m256 hi[3])
{
    for (int k = 0; k < 3; k++) lo[k] = _mm256_load_ps(nd->lo[k]), hi[k] = _mm256_load_ps(nd->hi[k]);
}

typedef struct wqentry {
    _Alignas(16) float tn[4];
    uint32_t ref, cnt, m; /* cnt 0: inner node ref; else triangles [ref, ref + cnt) */
    float key;
} wqentry;

static void wide_quad(pctx *c, const rtp_wide_fnode *nodes, const float *tris)
{
    const unsigned act = c->act[0] & 0xFu;
    wqentry stack[RTP_WIDE_STACK_SIZE];
    int sp = 0;
    uint32_t ref = 0, cnt = 0;
    unsigned m = act;
    const __m256 inf = _mm256_set1_ps(INFINITY), far = _mm256_set1_ps(RTP_FAR_SCALE);
    _Alignas(32) float tn[4][8]; /* rows of rays a node does not test keep older, unused values */
    for (int l = 0; l < 4; l++) _mm256_store_ps(tn[l], inf);
    for (;;) {
        if (cnt == 0) {
            const rtp_wide_fnode *nd = &nodes[ref];
            __m256 lo[3], hi[3];
            wide_boxes(nd, lo, hi);
            const unsigned used = rtp_wide_used(nd);
            __m256 key = inf;
            uint32_t cm = 0; /* nibble j: the rays reaching child j */
            unsigned any = 0;
            for (unsigned r = m; r;) {
                const unsigned l = (unsigned)__builtin_ctz(r);
                r &= r - 1;
                __m256 t0 = _mm256_set1_ps(c->tbox[l]);
                __m256 t1 = _mm256_set1_ps(c->h->t[l] * RTP_CULL_SCALE);
                for (int k = 0; k < 3; k++) {
                    uint32_t neg;
                    memcpy(&neg, &c->negm[k][l], 4);
                    const __m256 ro = _mm256_set1_ps(c->o[k][l]), ri = _mm256_set1_ps(c->inv[k][l]);
                    const __m256 tnk = _mm256_mul_ps(_mm256_sub_ps(neg ? hi[k] : lo[k], ro), ri);
                    const __m256 tfk = _mm256_mul_ps(_mm256_mul_ps(_mm256_sub_ps(neg ? lo[k] : hi[k], ro), ri), far);
                    t0 = _mm256_max_ps(tnk, t0); /* NaN in tnk: returns t0 */
                    t1 = _mm256_min_ps(tfk, t1);
                }
                const __m256 hm = _mm256_cmp_ps(t0, t1, _CMP_LE_OQ);
                const unsigned bits = (unsigned)_mm256_movemask_ps(hm) & used;
                _mm256_store_ps(tn[l], t0);
                key = _mm256_min_ps(_mm256_blendv_ps(inf, t0, hm), key);
                cm |= _pdep_u32(bits, 0x11111111u) << l;
                any |= bits;
            }
            if (any) {
                _Alignas(32) float kv[8];
                _mm256_store_ps(kv, key);
                if (sp + RTP_WIDE_WIDTH > RTP_WIDE_STACK_SIZE) goto pop; /* refused trees only */
                /* Insertion into [base, sp), descending key: the closest ends on top. */
                const int base = sp;
                for (unsigned b = any; b;) {
                    const unsigned j = (unsigned)__builtin_ctz(b);
                    b &= b - 1;
                    wqentry e;
                    e.ref = nd->child[j], e.cnt = nd->count[j], e.m = (cm >> (4 * j)) & 0xFu, e.key = kv[j];
                    for (int l = 0; l < 4; l++) e.tn[l] = tn[l][j];
                    int i = sp++;
                    while (i > base && stack[i - 1].key < e.key) {
                        stack[i] = stack[i - 1];
                        i--;
                    }
                    stack[i] = e;
                }
                --sp;
                ref = stack[sp].ref, cnt = stack[sp].cnt, m = stack[sp].m;
                continue;
            }
        } else {
            leaf_group(c, 0, m, tris, ref, cnt);
        }
    pop:
        for (;;) {
            if (sp == 0) return;
            const wqentry *e = &stack[--sp];
            const __m128 tc = _mm_mul_ps(_mm_load_ps(c->h->t), _mm_set1_ps(RTP_CULL_SCALE));
            m = e->m & (unsigned)_mm_movemask_ps(_mm_cmp_ps(_mm_load_ps(e->tn), tc, _CMP_LE_OQ));
            if (m) {
                ref = e->ref, cnt = e->cnt;
                break;
            }
        }
    }
}

/* Up to four rays. */
static void wide_packet4(const rtp_wide *w, const rtp_ray_packet *pk, rtp_packet_hits *hits, rtp_packet_stats *stats)
{
    pctx c;
    rtp_packet_hits pad;
    if (!setup(&c, pk, pk->active, &pad, stats) || !w || !w->fnodes || !w->tris) {
        for (uint32_t i = 0; i < pk->size; i++) hits->prim[i] = RTP_NO_HIT, hits->t[i] = pk->tmax[i], hits->u[i] = hits->v[i] = 0;
        return;
    }
    wide_quad(&c, w->fnodes, w->tris);
    memcpy(hits->t, pad.t, pk->size * 4), memcpy(hits->u, pad.u, pk->size * 4);
    memcpy(hits->v, pad.v, pk->size * 4), memcpy(hits->prim, pad.prim, pk->size * 4);
}

/* ------------------------------------------------ large packets, BVH8 */

/* frustum_cull for a node's eight children at once (children in lanes,
 * the five planes one after the other): the same sums in the same order
 * and the same margin; terms of a zero plane coefficient add exact zeros
 * and are skipped. Returns the culled children's bits. */
static inline unsigned frustum_cull8(const pctx *c, const __m256 lo[3], const __m256 hi[3])
{
    const __m256 sign = _mm256_set1_ps(-0.0f);
    __m256 out = _mm256_setzero_ps();
    for (int i = 0; i < 5; i++) {
        __m256 d = _mm256_setzero_ps(), m = d;
        for (int k = 0; k < 3; k++) {
            const float n = c->fn[i][k];
            if (n == 0) continue;
            const __m256 p = _mm256_mul_ps(_mm256_set1_ps(n), _mm256_sub_ps(n >= 0 ? hi[k] : lo[k], _mm256_set1_ps(c->fo[k])));
            d = _mm256_add_ps(d, p);
            m = _mm256_add_ps(m, _mm256_andnot_ps(sign, p));
        }
        out = _mm256_or_ps(out, _mm256_cmp_ps(d, _mm256_mul_ps(_mm256_set1_ps(-1e-5f), m), _CMP_LT_OQ));
    }
    return (unsigned)_mm256_movemask_ps(out);
}

/* A pending child of a large BVH8 packet: the groups [g, e) that may reach
 * it, its box (a leaf's groups are tested against it when it is popped)
 * and its order key. */
typedef struct wpentry {
    uint32_t ref, cnt; /* cnt 0: inner node ref; else triangles [ref, ref + cnt) */
    uint32_t g, e;
    float lo[3], hi[3];
    float key;
} wpentry;

/* A leaf child, group by group: the lanes reaching its box, then either
 * each triangle on those lanes (tri8s, straight from the block rows) or,
 * when fewer lanes than triangles are left, each lane on the blocks. Both
 * are rtp_tri_test's operations, so the choice never changes an answer. */
static void wide_leaf(pctx *c, const float *tris, const wpentry *en)
{
    const sbox sb = c->shared ? shared_box(c, en->lo, en->hi) : (sbox){{0, 0, 0}, {0, 0, 0}};
    /* A one-block leaf of a packet with one origin and one axis order:
     * the block's rows relative to the origin are the same for every lane
     * of every group, so they are taken once (on first use) for the leaf. */
    const int once = c->uperm && en->cnt <= RTP_WIDE_BLOCK;
    const float *blk = tris + (size_t)en->ref * 9;
    __m256 d[9];
    int have = 0;
    for (uint32_t g = en->g; g < en->e; g++) {
        const unsigned m = c->shared ? slab8s(c, g, &sb) : slab8(c, g, en->lo, en->hi);
        if (!m) continue;
        if (!once || (uint32_t)__builtin_popcount(m) >= en->cnt) {
            leaf_group(c, g, m, tris, en->ref, en->cnt);
            continue;
        }
        if (!have) {
            int k[3];
            __m256 o[3];
            for (int a = 0; a < 3; a++) k[a] = c->perm[g][a], o[a] = _mm256_set1_ps(c->so[k[a]]);
            block_rows(blk, en->cnt, k, o, d);
            have = 1;
        }
        for (unsigned b = m; b; b &= b - 1) lane_block(c, 8 * g + (unsigned)__builtin_ctz(b), d, blk, en->cnt, en->ref);
    }
}

/* An inner node reached by groups [g, e): its children's boxes decoded
 * once, culled at once by the frustum, then each survivor's first and last
 * group (first_group / last_group inside [g, e)); the survivors go on the
 * stack sorted by key, the nearest on top. The key is the box's nearest
 * corner along the packet's mean direction `dir`: front to back for a
 * coherent packet, and only an order (any order gives the same answers). */
static void wide_node(pctx *c, const rtp_wide *w, uint32_t ref, uint32_t g, uint32_t e, const float dir[3],
                      wpentry *stack, int *sp)
{
    const rtp_wide_fnode *nd = &w->fnodes[ref];
    if (*sp + RTP_WIDE_WIDTH > RTP_WIDE_STACK_SIZE) return; /* refused trees only */
    __m256 lo[3], hi[3];
    wide_boxes(nd, lo, hi);
    unsigned live = rtp_wide_used(nd);
    if (c->frustum) {
        const unsigned cull = frustum_cull8(c, lo, hi) & live;
        if (cull && c->st) c->st->frustum_culled += (uint64_t)__builtin_popcount(cull);
        live &= ~cull;
        if (!live) return;
    }
    _Alignas(32) float bl[3][8], bh[3][8], kv[8];
    __m256 key = _mm256_setzero_ps();
    for (int k = 0; k < 3; k++) {
        _mm256_store_ps(bl[k], lo[k]), _mm256_store_ps(bh[k], hi[k]);
        key = _mm256_fmadd_ps(_mm256_set1_ps(dir[k]), dir[k] >= 0 ? lo[k] : hi[k], key);
    }
    _mm256_store_ps(kv, key);
    const int base = *sp;
    for (; live; live &= live - 1) {
        const unsigned j = (unsigned)__builtin_ctz(live);
        wpentry en;
        for (int k = 0; k < 3; k++) en.lo[k] = bl[k][j], en.hi[k] = bh[k][j];
        en.ref = nd->child[j], en.cnt = nd->count[j], en.key = kv[j];
        if (en.cnt) {
            en.g = g, en.e = e;
        } else {
            unsigned m;
            en.g = first_group(c, g, e, en.lo, en.hi, &m);
            if (en.g >= e) continue;
            en.e = last_group(c, en.g, e, en.lo, en.hi);
        }
        wide_prefetch(w, en.ref, en.cnt);
        int i = (*sp)++; /* insertion into [base, sp), descending key */
        while (i > base && stack[i - 1].key < en.key) {
            stack[i] = stack[i - 1];
            i--;
        }
        stack[i] = en;
    }
}

/* The sum of the active rays' directions (only an order key; padding and
 * inactive lanes masked off). */
static void mean_dir(const pctx *c, const rtp_ray_packet *pk, float dir[3])
{
    _Alignas(32) static const uint32_t bits[8] = {1, 2, 4, 8, 16, 32, 64, 128};
    const __m256i bv = _mm256_load_si256((const __m256i *)bits);
    __m256 sx = _mm256_setzero_ps(), sy = sx, sz = sx;
    for (uint32_t g = 0; g < c->G; g++) {
        const __m256 on = _mm256_castsi256_ps(_mm256_cmpeq_epi32(_mm256_and_si256(_mm256_set1_epi32(c->act[g]), bv), bv));
        sx = _mm256_add_ps(sx, _mm256_and_ps(LU(pk->dx, g), on));
        sy = _mm256_add_ps(sy, _mm256_and_ps(LU(pk->dy, g), on));
        sz = _mm256_add_ps(sz, _mm256_and_ps(LU(pk->dz, g), on));
    }
    _Alignas(32) float v[3][8];
    _mm256_store_ps(v[0], sx), _mm256_store_ps(v[1], sy), _mm256_store_ps(v[2], sz);
    for (int k = 0; k < 3; k++) {
        dir[k] = 0;
        for (int l = 0; l < 8; l++) dir[k] += v[k][l];
    }
}

static void wide_packet(pctx *c, const rtp_wide *w, const float dir[3])
{
    wpentry stack[RTP_WIDE_STACK_SIZE];
    int sp = 0;
    uint32_t ref = 0, g = 0, e = c->G;
    for (;;) {
        wide_node(c, w, ref, g, e, dir, stack, &sp);
        for (;;) {
            if (sp == 0) return;
            const wpentry *en = &stack[--sp];
            if (!en->cnt) {
                ref = en->ref, g = en->g, e = en->e;
                break;
            }
            wide_leaf(c, w->tris, en);
        }
    }
}

/* 2x2 and smaller: wide_quad; larger packets: the group kernel above. */
uint32_t rtp_wide_intersect_packet(const rtp_wide *w, const float *positions, const uint32_t *indices,
                                   const rtp_ray_packet *pk, rtp_packet_hits *hits, rtp_packet_stats *stats)
{
    const rtp_wide_fnode *nodes = w ? w->fnodes : NULL;
    stats_add_packet(stats);
    if (pk->size == 0 || pk->size > RTP_PACKET_MAX) return 0;
    if (pk->size <= 4) {
        wide_packet4(w, pk, hits, stats);
        return count_hits(pk, hits);
    }
    pctx c;
    rtp_packet_hits pad;
    if (!packet_begin(&c, pk, hits, &pad, nodes && w->tris, stats)) return 0;
    float dir[3];
    mean_dir(&c, pk, dir);
    wide_packet(&c, w, dir);
    return packet_end(&c, pk, hits);
}

/* ------------------------------------------- secondary packets, BVH8
 *
 * Up to RTP_SECONDARY_MAX incoherent rays (ambient occlusion, shadows,
 * bounces: no common origin, directions anywhere). A popped node is tested
 * by each ray that reached it, on eight lanes, one child per lane: the
 * single-ray node test (node_test), ray after ray. The rays share the
 * node's fetch and their tests are independent work for the core, while a
 * ray pays only for the nodes it reaches itself (a group test, one ray per
 * lane, pays for every lane at every node, and incoherent rays leave most
 * lanes idle below the top levels). What each ray reached is gathered into
 * per-child ray masks: byte j of cm[0] / cm[1] holds the rays 0..7 / 8..15
 * that reached child j (_pdep_u64 spreads a ray's eight child bits one per
 * byte). Leaves are tested ray by ray with the single-ray leaf test
 * (leaf_test), so every ray gets rtp_wide_intersect1's or
 * rtp_wide_occluded1's answer bit for bit. */

/* A ray's single-ray constants: made as rtp_wide_intersect1 makes them
 * (rtp_ray_valid_i, wray_init), not from the packet
 * working set, whose eight-lane set-up cost a run of four rays more than
 * it saved. */
typedef struct mray {
    wray wr;
    rtp_ray_pre p;
    float tmin, tbox, tmax, tcull;
} mray;

/* The run's active, valid rays (packet lanes b0 + i, i in the returned
 * mask; refused ones counted in stats) prepared into R. */
static uint32_t multi_rays(const rtp_ray_packet *pk, uint32_t b0, rtp_packet_stats *st, mray *R)
{
    const uint32_t n = pk->size - b0 < RTP_SECONDARY_MAX ? pk->size - b0 : RTP_SECONDARY_MAX;
    uint32_t act = 0;
    for (uint32_t l = 0; l < n; l++) {
        if (!is_active(pk, b0 + l)) continue;
        rtp_ray r;
        r = rtp_packet_get(pk, b0 + l);
        if (!rtp_ray_valid_i(&r)) {
            if (st) st->invalid_rays++;
            continue;
        }
        wray_init(&r, &R[l].p, &R[l].wr);
        R[l].tmin = r.tmin, R[l].tbox = r.tmin * RTP_TMIN_SCALE;
        R[l].tmax = r.tmax, R[l].tcull = r.tmax * RTP_CULL_SCALE; /* any hit: never lowered */
        act |= 1u << l;
    }
    return act;
}

/* The rays that reached child j (cm0, cm1: the per-child masks above). */
static inline uint32_t child_rays(uint64_t cm0, uint64_t cm1, unsigned j)
{
    return (uint32_t)((cm0 >> (8 * j)) & 0xFFu) | (uint32_t)((cm1 >> (8 * j)) & 0xFFu) << 8;
}

/* Each ray of m against node nd's children (node_test, from the ray's
 * tbox to its tcull, or with ht to its current hit t ht[ray] times
 * RTP_CULL_SCALE; the entry distances into tn[ray] when tn is not NULL);
 * returns the children any ray reached and the per-child ray masks in
 * *cm0, *cm1 (rays 0..7 and 8..15 in two loops, so each mask stays in a
 * register). */
static inline unsigned multi_node(const rtp_wide_fnode *nd, const mray *R, uint32_t m, const float *ht,
                                  float (*tn)[8], uint64_t *cm0, uint64_t *cm1)
{
    unsigned reached = 0;
    uint64_t c0 = 0, c1 = 0;
    for (uint32_t r = m & 0xFFu; r; r &= r - 1) {
        const unsigned l = (unsigned)__builtin_ctz(r);
        const unsigned bits =
            node_test(nd, &R[l].p, &R[l].wr, R[l].tbox, ht ? ht[l] * RTP_CULL_SCALE : R[l].tcull, tn ? tn[l] : NULL);
        reached |= bits;
        c0 |= _pdep_u64(bits, 0x0101010101010101ull) << l;
    }
    for (uint32_t r = m >> 8; r; r &= r - 1) {
        const unsigned l = (unsigned)__builtin_ctz(r) + 8;
        const unsigned bits =
            node_test(nd, &R[l].p, &R[l].wr, R[l].tbox, ht ? ht[l] * RTP_CULL_SCALE : R[l].tcull, tn ? tn[l] : NULL);
        reached |= bits;
        c1 |= _pdep_u64(bits, 0x0101010101010101ull) << (l - 8);
    }
    *cm0 = c0, *cm1 = c1;
    return reached;
}

/* Any hit for the lanes act (bit i: lane b0 + i) of up to 16; returns the
 * occluded ones. No order and no distances: a node's leaf children are
 * tested at once by the rays that reach them (each may end its ray), its
 * inner children are prefetched and pushed with their rays, and a ray that
 * is occluded leaves every mask from then on; the packet ends when all are. */
typedef struct maentry {
    uint32_t ref, m;
} maentry;

static uint32_t wide_multi_any(const rtp_wide *w, const mray *R, uint32_t act)
{
    const rtp_wide_fnode *nodes = w->fnodes;
    const float *tris = w->tris;
    maentry stack[RTP_WIDE_STACK_SIZE];
    int sp = 0;
    uint32_t ref = 0, m = act, done = 0;
    for (;;) {
        const rtp_wide_fnode *nd = &nodes[ref];
        uint64_t cm0, cm1;
        const unsigned reached = multi_node(nd, R, m, NULL, NULL, &cm0, &cm1);
        const unsigned leaves = reached & nd->leaves, inner = reached & ~leaves;
        for (unsigned b = inner; b; b &= b - 1) wide_prefetch(w, nd->child[__builtin_ctz(b)], 0);
        for (unsigned b = leaves; b; b &= b - 1) {
            const unsigned j = (unsigned)__builtin_ctz(b);
            for (uint32_t r = child_rays(cm0, cm1, j) & ~done; r; r &= r - 1) {
                const unsigned l = (unsigned)__builtin_ctz(r);
                rtp_hit h = {R[l].tmax, 0, 0, RTP_NO_HIT};
                if (leaf_test(tris, nd->child[j], nd->count[j], &R[l].p, &R[l].wr, R[l].tmin, &h, 1)) done |= 1u << l;
            }
            if (done == act) return done;
        }
        if (sp + RTP_WIDE_WIDTH <= RTP_WIDE_STACK_SIZE) /* else: refused trees only */
            for (unsigned b = inner; b; b &= b - 1) {
                const unsigned j = (unsigned)__builtin_ctz(b);
                const uint32_t rm = child_rays(cm0, cm1, j) & ~done;
                if (rm) stack[sp++] = (maentry){nd->child[j], rm};
            }
        for (;;) {
            if (sp == 0) return done;
            --sp;
            m = stack[sp].m & ~done;
            if (m) break;
        }
        ref = stack[sp].ref;
    }
}

/* Closest hits of the rays act of R (bit i: packet lane b0 + i) into the
 * caller's hits (H, already set to RTP_NO_HIT at each ray's tmax). Children go on the stack sorted by the least entry distance
 * of their rays (nearest on top), with each ray's own entry distance; a pop
 * keeps the rays that still enter before their closest hit, ray by ray
 * what rtp_wide_intersect1 does. */
typedef struct mcentry {
    uint32_t ref, cnt, m; /* cnt 0: inner node ref; else triangles [ref, ref + cnt) */
    float key;
    float tn[RTP_SECONDARY_MAX];
} mcentry;

static void wide_multi_closest(const rtp_wide *w, const mray *R, uint32_t act, rtp_packet_hits *H, uint32_t b0)
{
    const rtp_wide_fnode *nodes = w->fnodes;
    const float *tris = w->tris;
    mcentry stack[RTP_WIDE_STACK_SIZE];
    int sp = 0;
    uint32_t ref = 0, cnt = 0, m = act;
    _Alignas(32) float tn[RTP_SECONDARY_MAX][8];
    for (;;) {
        if (!cnt) {
            const rtp_wide_fnode *nd = &nodes[ref];
            uint64_t cm0, cm1;
            const unsigned reached = multi_node(nd, R, m, H->t + b0, tn, &cm0, &cm1);
            if (reached && sp + RTP_WIDE_WIDTH <= RTP_WIDE_STACK_SIZE) { /* else: refused trees only */
                const int base = sp;
                for (unsigned b = reached; b; b &= b - 1) {
                    const unsigned j = (unsigned)__builtin_ctz(b);
                    mcentry e;
                    e.ref = nd->child[j], e.cnt = nd->count[j], e.m = child_rays(cm0, cm1, j), e.key = INFINITY;
                    for (uint32_t r = e.m; r; r &= r - 1) {
                        const unsigned l = (unsigned)__builtin_ctz(r);
                        e.tn[l] = tn[l][j];
                        e.key = tn[l][j] < e.key ? tn[l][j] : e.key;
                    }
                    int i = sp++; /* insertion into [base, sp), descending key: the nearest ends on top */
                    while (i > base && stack[i - 1].key < e.key) {
                        stack[i] = stack[i - 1];
                        i--;
                    }
                    stack[i] = e;
                }
            }
        } else {
            for (uint32_t r = m; r; r &= r - 1) {
                const unsigned l = (unsigned)__builtin_ctz(r), i = b0 + l;
                rtp_hit h = {H->t[i], H->u[i], H->v[i], H->prim[i]};
                if (leaf_test(tris, ref, cnt, &R[l].p, &R[l].wr, R[l].tmin, &h, 0))
                    H->t[i] = h.t, H->u[i] = h.u, H->v[i] = h.v, H->prim[i] = h.prim;
            }
        }
        for (;;) {
            if (sp == 0) return;
            const mcentry *e = &stack[--sp];
            m = 0;
            for (uint32_t r = e->m; r; r &= r - 1) {
                const unsigned l = (unsigned)__builtin_ctz(r);
                if (e->tn[l] <= H->t[b0 + l] * RTP_CULL_SCALE) m |= 1u << l;
            }
            if (m) {
                ref = e->ref, cnt = e->cnt;
                break;
            }
        }
    }
}

uint32_t rtp_wide_intersect_secondary(const rtp_wide *w, const rtp_ray_packet *pk, rtp_packet_hits *hits,
                                      rtp_packet_stats *stats)
{
    stats_add_packet(stats);
    if (pk->size == 0 || pk->size > RTP_PACKET_MAX) return 0;
    for (uint32_t i = 0; i < pk->size; i++) hits->prim[i] = RTP_NO_HIT, hits->t[i] = pk->tmax[i], hits->u[i] = hits->v[i] = 0;
    if (!w || !w->fnodes || !w->tris) return 0;
    uint32_t n = 0;
    for (uint32_t b0 = 0; b0 < pk->size; b0 += RTP_SECONDARY_MAX) {
        mray R[RTP_SECONDARY_MAX];
        const uint32_t act = multi_rays(pk, b0, stats, R);
        if (!act) continue;
        wide_multi_closest(w, R, act, hits, b0);
        for (uint32_t a = act; a; a &= a - 1) n += hits->prim[b0 + (uint32_t)__builtin_ctz(a)] != RTP_NO_HIT;
    }
    return n;
}

/* Occlusion bits out of a working set's hits (any-hit group kernels). */
static uint32_t occluded_bits(const rtp_ray_packet *pk, const rtp_packet_hits *h, uint32_t *occluded)
{
    uint32_t n = 0;
    for (uint32_t i = 0; i < pk->size; i++)
        if (h->prim[i] != RTP_NO_HIT) occluded[i >> 5] |= 1u << (i & 31), n++;
    return n;
}

uint32_t rtp_wide_occluded_packet(const rtp_wide *w, const rtp_ray_packet *pk, uint32_t occluded[RTP_PACKET_MAX / 32],
                                  rtp_packet_stats *stats)
{
    stats_add_packet(stats);
    memset(occluded, 0, RTP_PACKET_MAX / 8);
    if (pk->size == 0 || pk->size > RTP_PACKET_MAX) return 0;
    if (!w || !w->fnodes || !w->tris) return 0;
    uint32_t n = 0;
    for (uint32_t b0 = 0; b0 < pk->size; b0 += RTP_SECONDARY_MAX) {
        mray R[RTP_SECONDARY_MAX];
        const uint32_t act = multi_rays(pk, b0, stats, R);
        if (!act) continue;
        const uint32_t occ = wide_multi_any(w, R, act);
        occluded[b0 >> 5] |= occ << (b0 & 31);
        n += (uint32_t)__builtin_popcount(occ);
    }
    return n;
}

/* Any hit on the BVH2: the closest-hit kernels with c.any set, so a lane
 * leaves the traversal (retire) at the end of the first leaf that hits it
 * and a packet stops once every lane has. */
uint32_t rtp_bvh_occluded_packet(const rtp_bvh_node *nodes, const float *positions, const uint32_t *indices,
                                 const rtp_ray_packet *pk, uint32_t occluded[RTP_PACKET_MAX / 32],
                                 rtp_packet_stats *stats)
{
    stats_add_packet(stats);
    memset(occluded, 0, RTP_PACKET_MAX / 8);
    if (pk->size == 0 || pk->size > RTP_PACKET_MAX) return 0;
    pctx c;
    rtp_packet_hits h;
    if (!packet_begin(&c, pk, &h, &h, nodes != NULL, stats)) return 0;
    c.any = 1;
    if (pk->size <= 4) bvh_quad(&c, nodes, positions, indices);
#ifdef RTPACK_AVX512
    else if (c.G > 1 && simd() == 2) rtp_bvh_packet_avx512(&c, nodes, positions, indices);
#endif
    else bvh_packet(&c, nodes, positions, indices);
    return occluded_bits(pk, &h, occluded);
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
    if (large) {
        c.frustum = build_frustum(&c, pk);
        c.shared = c.frustum && shared_rays(&c, pk);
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
                        r = rtp_packet_get(pk, i);
                        rtp_skd_intersect1(nodes, bmin, bmax, pos, idx, &r, &hh);
                        out->t[i] = hh.t, out->u[i] = hh.u, out->v[i] = hh.v, out->prim[i] = hh.prim;
                    }
                return;
            }
            for (uint32_t b = 0; b < pk->size; b += 4) {
                memset(sub->active, 0, sizeof sub->active);
                sub->size = 4;
                int any = 0;
                /* Only the lanes setup found valid (c.act): invalid ones
                 * already hold RTP_NO_HIT, and a chunk of only invalid rays
                 * must not copy back a hit it never traced. */
                for (uint32_t i = b, j = 0; j < 4; i++, j++) {
                    rtp_ray r = {{0, 0, 0}, 0, {1, 0, 0}, INFINITY};
                    const int on = i < pk->size && ((c.act[i / 8] >> (i % 8)) & 1u);
                    if (on) r = rtp_packet_get(pk, i);
                    rtp_packet_set(sub, j, &r);
                    if (!on) sub->active[0] &= ~(1u << j);
                    any |= on;
                }
                if (!any) continue;
                skd_part(nodes, bmin, bmax, pos, idx, sub, sub->active, sh, st, 0);
                for (uint32_t i = b, j = 0; j < 4 && i < pk->size; i++, j++)
                    if ((c.act[i / 8] >> (i % 8)) & 1u)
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
