/* bvh_build.c - binned SAH BVH2 builder (Wald 2007) and the plumbing shared
 * with the LBVH builder (input checks, rtp_bvh_free).
 *
 * Algorithm
 *   Every triangle becomes a 32-byte primitive reference (its exact box and
 *   its index). A node bins the centroids of its references into
 *   nb = min(SAH_MAX_BINS, 4 + p / 20) equal-width bins per axis (Embree's
 *   rule; fewer bins on small nodes where the sweep would dominate), sweeps
 *   the 3 * (nb - 1) candidate planes and takes the one minimising
 *       C_trav + C_isect * (A_L * N_L + A_R * N_R) / A_node
 *   (A = surface area). It becomes a leaf when p <= max_leaf_size and the
 *   leaf cost C_isect * p is no worse. Ties go to the lowest axis, then the
 *   lowest plane, so the choice is a pure function of the input.
 *
 * Depth bound (a contract: traversal uses a fixed stack of RTP_BVH_MAX_DEPTH)
 *   A node at depth d holding p references switches to an index-median split
 *   once d + ceil(log2 p) >= RTP_BVH_MAX_DEPTH. A median split lowers
 *   ceil(log2 p) by one per level, so the invariant d + ceil(log2 p) <=
 *   RTP_BVH_MAX_DEPTH (true at the root: p < 2^32) survives every split and
 *   no leaf is deeper than RTP_BVH_MAX_DEPTH. The same median split handles
 *   nodes whose centroids all coincide (duplicates, one shared centroid) and
 *   nodes no plane separates: every node larger than max_leaf_size splits.
 *
 * Determinism and threads
 *   Nodes with at least `task_min` references (a function of the triangle
 *   count only) are built one at a time with parallel binning (per-thread
 *   bins hold counts and min/max boxes, exact and order-independent, so the
 *   merge gives the same bits for any thread count) and a parallel in-place
 *   partition over fixed chunks (chunk layout independent of thread count).
 *   Their children get node slots from an upper bound (a subtree over p
 *   references has at most 2p - 1 nodes). Smaller subtrees are independent
 *   tasks built sequentially, depth-first, into their reserved slots. A final
 *   sequential pass compacts the slots into the depth-first array. The tree
 *   is therefore byte-identical for any thread count.
 *
 * Memory (1M triangles): references 32 MB, node slots 2N-1 * 32 bytes
 *   reserved but only touched where used (about 0.6-0.8 N nodes), shrunk at
 *   the end; prim_order 4 MB. No per-node allocation.
 */
#include "rtp_accel.h"

#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#ifdef _OPENMP
#include <omp.h>
#endif

/* Cost constants: part of the documented SAH (rtp_bvh_sah_cost uses the
 * same ones), not of the file format. */
#define SAH_COST_TRAV 1.0f
#define SAH_COST_ISECT 1.0f
#define SAH_MAX_BINS 32
#define PAR_CHUNK 16384u     /* fixed chunk of the parallel partition */
#define TASK_MIN_FLOOR 4096u /* smallest subtree handed out as a task */
#define PAR_MIN 131072u      /* top nodes below this bin and partition sequentially */

typedef struct prim_ref {
    float lo[3];
    uint32_t id;
    float hi[3];
    uint32_t pad;
} prim_ref;
_Static_assert(sizeof(prim_ref) == 32, "prim_ref is 32 bytes");

/* ---- 4-lane vectors: SSE, or a scalar twin with the same IEEE results
 * (RTPACK_NO_SIMD). Lane 3 is don't-care and kept zero where arithmetic
 * touches it (the id bits would be denormals). Both paths do the same single
 * precision operations in the same order, so they build the same tree. */
#if defined(__SSE4_1__) && !defined(RTPACK_NO_SIMD)
#include <immintrin.h>
#define RTP_BVH_SSE 1
typedef __m128 v4;
static inline v4 v_load3(const float *p) { return _mm_castsi128_ps(_mm_and_si128(_mm_loadu_si128((const __m128i *)(const void *)p), _mm_set_epi32(0, -1, -1, -1))); }
static inline v4 v_set1(float x) { return _mm_set1_ps(x); }
static inline v4 v_min(v4 a, v4 b) { return _mm_min_ps(a, b); }
static inline v4 v_max(v4 a, v4 b) { return _mm_max_ps(a, b); }
static inline v4 v_add(v4 a, v4 b) { return _mm_add_ps(a, b); }
static inline v4 v_sub(v4 a, v4 b) { return _mm_sub_ps(a, b); }
static inline v4 v_mul(v4 a, v4 b) { return _mm_mul_ps(a, b); }
static inline float v_get(v4 a, int i)
{
    float f[4];
    _mm_storeu_ps(f, a);
    return f[i];
}
static inline void v_store3(float *dst, v4 a)
{
    float f[4];
    _mm_storeu_ps(f, a);
    dst[0] = f[0], dst[1] = f[1], dst[2] = f[2];
}
#else
typedef struct v4 {
    float f[4];
} v4;
static inline v4 v_load3(const float *p) { return (v4){{p[0], p[1], p[2], 0.0f}}; }
static inline v4 v_set1(float x) { return (v4){{x, x, x, x}}; }
#define RTP_V_OP(name, expr)                                         \
    static inline v4 name(v4 a, v4 b)                                \
    {                                                                \
        v4 r;                                                        \
        for (int i = 0; i < 4; i++) r.f[i] = (expr);                 \
        return r;                                                    \
    }
RTP_V_OP(v_min, a.f[i] < b.f[i] ? a.f[i] : b.f[i])
RTP_V_OP(v_max, a.f[i] > b.f[i] ? a.f[i] : b.f[i])
RTP_V_OP(v_add, a.f[i] + b.f[i])
RTP_V_OP(v_sub, a.f[i] - b.f[i])
RTP_V_OP(v_mul, a.f[i] * b.f[i])
#undef RTP_V_OP
static inline float v_get(v4 a, int i) { return a.f[i]; }
static inline void v_store3(float *dst, v4 a) { dst[0] = a.f[0], dst[1] = a.f[1], dst[2] = a.f[2]; }
#endif

typedef struct box3 {
    v4 lo, hi;
} box3;

typedef struct range {
    uint32_t begin, end;
    box3 geom; /* union of the references' boxes */
    box3 cent; /* bounds of the centroids */
} range;

typedef struct bin_set {
    box3 box[3][SAH_MAX_BINS];
    uint32_t count[3][SAH_MAX_BINS];
} bin_set;

typedef struct binner {
    uint32_t nb;
    v4 lo, scale;
    float lo_s[3], scale_s[3];
} binner;

typedef struct task {
    range r;
    uint32_t node;
    uint32_t depth;
} task;

typedef struct build_ctx {
    prim_ref *refs;
    rtp_bvh_node *nodes;
    uint32_t max_leaf;
    uint32_t task_min;
    int threads;
    task *tasks;
    uint32_t task_count, task_cap;
    int nomem;
} build_ctx;

/* ---- boxes ---- */

static inline void box_empty(box3 *b)
{
    b->lo = v_set1(FLT_MAX);
    b->hi = v_set1(-FLT_MAX);
}
static inline void box_grow(box3 *b, const box3 *o)
{
    b->lo = v_min(b->lo, o->lo);
    b->hi = v_max(b->hi, o->hi);
}
static inline float box_lo(const box3 *b, int a) { return v_get(b->lo, a); }
static inline float box_hi(const box3 *b, int a) { return v_get(b->hi, a); }

/* Half surface area; 0 for an empty or flat box. */
static inline float box_half_area(const box3 *b)
{
    v4 d = v_max(v_sub(b->hi, b->lo), v_set1(0.0f));
    float e0 = v_get(d, 0), e1 = v_get(d, 1), e2 = v_get(d, 2);
    return e0 * e1 + e1 * e2 + e2 * e0;
}

/* Centroid as (lo + hi) * 0.5 (no a * b + c shape, so no FMA contraction can
 * make two uses disagree). Binning and partitioning both use it. */
static inline v4 ref_centroid_v(v4 lo, v4 hi) { return v_mul(v_add(lo, hi), v_set1(0.5f)); }
static inline float ref_centroid(const prim_ref *r, int a) { return (r->lo[a] + r->hi[a]) * 0.5f; }

static inline void grow_ref(box3 *geom, box3 *cent, const prim_ref *r)
{
    v4 lo = v_load3(r->lo), hi = v_load3(r->hi);
    geom->lo = v_min(geom->lo, lo);
    geom->hi = v_max(geom->hi, hi);
    v4 c = ref_centroid_v(lo, hi);
    cent->lo = v_min(cent->lo, c);
    cent->hi = v_max(cent->hi, c);
}

/* ---- binning ---- */

static uint32_t bins_for(uint32_t p)
{
    uint32_t nb = 4 + p / 20;
    return nb < SAH_MAX_BINS ? nb : SAH_MAX_BINS;
}

static void binner_init(binner *bn, const range *r)
{
    bn->nb = bins_for(r->end - r->begin);
    float lo[4] = {0, 0, 0, 0}, sc[4] = {0, 0, 0, 0};
    for (int a = 0; a < 3; a++) {
        float ext = box_hi(&r->cent, a) - box_lo(&r->cent, a);
        lo[a] = box_lo(&r->cent, a);
        /* (1 - 2^-20) keeps the largest centroid inside the last bin. */
        float s = ext > 0.0f ? ((float)bn->nb * (1.0f - 0x1p-20f)) / ext : 0.0f;
        sc[a] = isfinite(s) ? s : 0.0f;
        bn->lo_s[a] = lo[a];
        bn->scale_s[a] = sc[a];
    }
    bn->lo = v_load3(lo);
    bn->scale = v_load3(sc);
}

/* NaN-safe clamp: a NaN product lands in bin 0. The vector path computes the
 * same product lane by lane. */
static inline uint32_t bin_clamp(float f, uint32_t nb)
{
    if (!(f > 0.0f)) return 0;
    if (f >= (float)(nb - 1)) return nb - 1;
    return (uint32_t)f;
}
static inline uint32_t bin_of(const binner *bn, float c, int a)
{
    return bin_clamp((c - bn->lo_s[a]) * bn->scale_s[a], bn->nb);
}

static void bins_clear(bin_set *bs, uint32_t nb)
{
    for (int a = 0; a < 3; a++)
        for (uint32_t i = 0; i < nb; i++) {
            box_empty(&bs->box[a][i]);
            bs->count[a][i] = 0;
        }
}

static inline void bin_one(const binner *bn, const prim_ref *r, bin_set *bs)
{
    v4 lo = v_load3(r->lo), hi = v_load3(r->hi);
    v4 f = v_mul(v_sub(ref_centroid_v(lo, hi), bn->lo), bn->scale);
    uint32_t k[3];
#ifdef RTP_BVH_SSE
    /* same clamp as bin_clamp: NaN and <= 0 -> 0, >= nb - 1 -> nb - 1 */
    __m128 fc = _mm_and_ps(f, _mm_cmpgt_ps(f, _mm_setzero_ps()));
    fc = _mm_min_ps(fc, _mm_set1_ps((float)(bn->nb - 1)));
    __m128i ki = _mm_cvttps_epi32(fc);
    k[0] = (uint32_t)_mm_cvtsi128_si32(ki);
    k[1] = (uint32_t)_mm_extract_epi32(ki, 1);
    k[2] = (uint32_t)_mm_extract_epi32(ki, 2);
#else
    for (int a = 0; a < 3; a++) k[a] = bin_clamp(v_get(f, a), bn->nb);
#endif
    for (int a = 0; a < 3; a++) {
        box3 *bx = &bs->box[a][k[a]];
        bx->lo = v_min(bx->lo, lo);
        bx->hi = v_max(bx->hi, hi);
        bs->count[a][k[a]]++;
    }
}

static void bins_merge(bin_set *dst, const bin_set *src, uint32_t nb);

/* Neighbouring references usually fall into the same bin; alternating two
 * bin sets breaks the store-to-load dependency chain on that bin. */
static void bin_refs(const binner *bn, const prim_ref *refs, uint32_t b, uint32_t e, bin_set *bs)
{
    if (e - b < 64) {
        for (uint32_t i = b; i < e; i++) bin_one(bn, &refs[i], bs);
        return;
    }
    bin_set other;
    bins_clear(&other, bn->nb);
    uint32_t i = b;
    for (; i + 1 < e; i += 2) {
        bin_one(bn, &refs[i], bs);
        bin_one(bn, &refs[i + 1], &other);
    }
    if (i < e) bin_one(bn, &refs[i], bs);
    bins_merge(bs, &other, bn->nb);
}

static void bins_merge(bin_set *dst, const bin_set *src, uint32_t nb)
{
    for (int a = 0; a < 3; a++)
        for (uint32_t i = 0; i < nb; i++) {
            box_grow(&dst->box[a][i], &src->box[a][i]);
            dst->count[a][i] += src->count[a][i];
        }
}

typedef struct split {
    int axis;      /* -1: no plane separates the references */
    uint32_t bin;  /* left side = bins [0, bin) */
    float cost;    /* A_L * N_L + A_R * N_R */
} split;

static split best_split(const bin_set *bs, uint32_t nb)
{
    split s = {-1, 0, FLT_MAX};
    float rarea[SAH_MAX_BINS];
    uint32_t rcount[SAH_MAX_BINS];
    for (int a = 0; a < 3; a++) {
        box3 acc;
        box_empty(&acc);
        uint32_t n = 0;
        for (uint32_t i = nb - 1; i > 0; i--) {
            box_grow(&acc, &bs->box[a][i]);
            n += bs->count[a][i];
            rarea[i] = n ? box_half_area(&acc) : 0.0f;
            rcount[i] = n;
        }
        box_empty(&acc);
        n = 0;
        for (uint32_t i = 1; i < nb; i++) {
            box_grow(&acc, &bs->box[a][i - 1]);
            n += bs->count[a][i - 1];
            if (n == 0 || rcount[i] == 0) continue;
            float c = box_half_area(&acc) * (float)n + rarea[i] * (float)rcount[i];
            if (c < s.cost) {
                s.cost = c;
                s.axis = a;
                s.bin = i;
            }
        }
    }
    return s;
}

/* ---- partitions ---- */

static inline int goes_left(const binner *bn, const prim_ref *r, int axis, uint32_t bin)
{
    return bin_of(bn, ref_centroid(r, axis), axis) < bin;
}

/* Hoare partition of [b, e) in place; fills both children's bounds. */
static uint32_t partition_seq(prim_ref *refs, uint32_t b, uint32_t e, const binner *bn, int axis,
                              uint32_t bin, range *L, range *R)
{
    uint32_t i = b, j = e;
    box_empty(&L->geom);
    box_empty(&L->cent);
    box_empty(&R->geom);
    box_empty(&R->cent);
    for (;;) {
        while (i < j && goes_left(bn, &refs[i], axis, bin)) {
            grow_ref(&L->geom, &L->cent, &refs[i]);
            i++;
        }
        while (i < j && !goes_left(bn, &refs[j - 1], axis, bin)) {
            grow_ref(&R->geom, &R->cent, &refs[j - 1]);
            j--;
        }
        if (i >= j) break;
        prim_ref t = refs[i];
        refs[i] = refs[j - 1];
        refs[j - 1] = t;
        grow_ref(&L->geom, &L->cent, &refs[i]);
        grow_ref(&R->geom, &R->cent, &refs[j - 1]);
        i++;
        j--;
    }
    L->begin = b;
    L->end = i;
    R->begin = i;
    R->end = e;
    return i;
}

static void bounds_seq(const prim_ref *refs, uint32_t b, uint32_t e, range *r)
{
    box_empty(&r->geom);
    box_empty(&r->cent);
    for (uint32_t i = b; i < e; i++) grow_ref(&r->geom, &r->cent, &refs[i]);
    r->begin = b;
    r->end = e;
}

/* Parallel in-place partition. Each fixed chunk is Hoare-partitioned on its
 * own; then the right-class references inside the final left region and the
 * left-class ones inside the right region (equally many) are swapped k-th
 * with k-th. Chunking is fixed, so the result does not depend on threads. */
typedef struct chunk_info {
    uint32_t b, e, mid;
    box3 lg, lc, rg, rc;
} chunk_info;

/* k-th element (0-based) of the union of runs [s_i, e_i) given prefix sums. */
typedef struct runs {
    uint32_t n;
    uint32_t *s, *len, *pre; /* pre[i] = sum of len[0..i) */
} runs;

static uint32_t run_find(const runs *r, uint32_t k)
{
    uint32_t lo = 0, hi = r->n; /* find largest i with pre[i] <= k */
    while (hi - lo > 1) {
        uint32_t m = lo + (hi - lo) / 2;
        if (r->pre[m] <= k) lo = m;
        else hi = m;
    }
    return lo;
}

static int partition_par(build_ctx *ctx, const range *r, const binner *bn, int axis, uint32_t bin,
                         range *L, range *R)
{
    prim_ref *refs = ctx->refs;
    uint32_t b = r->begin, e = r->end;
    uint32_t nch = (e - b + PAR_CHUNK - 1) / PAR_CHUNK;
    chunk_info *ch = malloc(nch * sizeof *ch);
    uint32_t *buf = malloc((size_t)nch * 6 * sizeof *buf);
    if (!ch || !buf) {
        free(ch);
        free(buf);
        return 0;
    }
#pragma omp parallel for schedule(dynamic, 1) num_threads(ctx->threads)
    for (uint32_t c = 0; c < nch; c++) {
        uint32_t cb = b + c * PAR_CHUNK;
        uint32_t ce = e - cb > PAR_CHUNK ? cb + PAR_CHUNK : e;
        range l, rr;
        ch[c].b = cb;
        ch[c].e = ce;
        ch[c].mid = partition_seq(refs, cb, ce, bn, axis, bin, &l, &rr);
        ch[c].lg = l.geom;
        ch[c].lc = l.cent;
        ch[c].rg = rr.geom;
        ch[c].rc = rr.cent;
    }
    box_empty(&L->geom);
    box_empty(&L->cent);
    box_empty(&R->geom);
    box_empty(&R->cent);
    uint32_t nleft = 0;
    for (uint32_t c = 0; c < nch; c++) {
        nleft += ch[c].mid - ch[c].b;
        box_grow(&L->geom, &ch[c].lg);
        box_grow(&L->cent, &ch[c].lc);
        box_grow(&R->geom, &ch[c].rg);
        box_grow(&R->cent, &ch[c].rc);
    }
    uint32_t split_at = b + nleft;
    /* Misplaced runs: right-class parts [mid, e) below split_at, and
     * left-class parts [b, mid) at or above split_at. */
    runs mr = {0, buf, buf + nch, buf + 2 * nch}; /* right-class in left region */
    runs ml = {0, buf + 3 * nch, buf + 4 * nch, buf + 5 * nch};
    uint32_t tot_r = 0, tot_l = 0;
    for (uint32_t c = 0; c < nch; c++) {
        uint32_t s = ch[c].mid, t = ch[c].e < split_at ? ch[c].e : split_at;
        if (s < t) {
            mr.s[mr.n] = s;
            mr.len[mr.n] = t - s;
            mr.pre[mr.n] = tot_r;
            tot_r += t - s;
            mr.n++;
        }
        s = ch[c].b > split_at ? ch[c].b : split_at;
        t = ch[c].mid;
        if (s < t) {
            ml.s[ml.n] = s;
            ml.len[ml.n] = t - s;
            ml.pre[ml.n] = tot_l;
            tot_l += t - s;
            ml.n++;
        }
    }
    /* tot_r == tot_l by construction. */
    uint32_t m = tot_r < tot_l ? tot_r : tot_l;
    uint32_t nsw = (m + PAR_CHUNK - 1) / PAR_CHUNK;
#pragma omp parallel for schedule(static) num_threads(ctx->threads)
    for (uint32_t w = 0; w < nsw; w++) {
        uint32_t k0 = w * PAR_CHUNK, k1 = m - k0 > PAR_CHUNK ? k0 + PAR_CHUNK : m;
        uint32_t ir = run_find(&mr, k0), il = run_find(&ml, k0);
        uint32_t pr = mr.s[ir] + (k0 - mr.pre[ir]), pl = ml.s[il] + (k0 - ml.pre[il]);
        uint32_t er = mr.s[ir] + mr.len[ir], el = ml.s[il] + ml.len[il];
        for (uint32_t k = k0; k < k1; k++) {
            if (pr == er) {
                ir++;
                pr = mr.s[ir];
                er = pr + mr.len[ir];
            }
            if (pl == el) {
                il++;
                pl = ml.s[il];
                el = pl + ml.len[il];
            }
            prim_ref t = refs[pr];
            refs[pr] = refs[pl];
            refs[pl] = t;
            pr++;
            pl++;
        }
    }
    free(ch);
    free(buf);
    L->begin = b;
    L->end = split_at;
    R->begin = split_at;
    R->end = e;
    return 1;
}

static void bounds_par(build_ctx *ctx, uint32_t b, uint32_t e, range *out)
{
    uint32_t nch = (e - b + PAR_CHUNK - 1) / PAR_CHUNK;
    box3 g, c;
    box_empty(&g);
    box_empty(&c);
#pragma omp parallel num_threads(ctx->threads)
    {
        range loc;
        box_empty(&loc.geom);
        box_empty(&loc.cent);
#pragma omp for schedule(static)
        for (uint32_t k = 0; k < nch; k++) {
            uint32_t cb = b + k * PAR_CHUNK, ce = e - cb > PAR_CHUNK ? cb + PAR_CHUNK : e;
            for (uint32_t i = cb; i < ce; i++) grow_ref(&loc.geom, &loc.cent, &ctx->refs[i]);
        }
#pragma omp critical(rtp_bvh_bounds)
        {
            box_grow(&g, &loc.geom);
            box_grow(&c, &loc.cent);
        }
    }
    out->begin = b;
    out->end = e;
    out->geom = g;
    out->cent = c;
}

/* ---- node decisions ---- */

static uint32_t ceil_log2(uint32_t p)
{
    uint32_t l = 0;
    while (l < 32 && ((uint64_t)1 << l) < p) l++;
    return l;
}

static int cent_degenerate(const range *r)
{
    const box3 *c = &r->cent;
    return !(box_hi(c, 0) > box_lo(c, 0)) && !(box_hi(c, 1) > box_lo(c, 1)) && !(box_hi(c, 2) > box_lo(c, 2));
}

static int largest_axis(const box3 *b)
{
    float e0 = box_hi(b, 0) - box_lo(b, 0), e1 = box_hi(b, 1) - box_lo(b, 1), e2 = box_hi(b, 2) - box_lo(b, 2);
    if (e0 >= e1 && e0 >= e2) return 0;
    return e1 >= e2 ? 1 : 2;
}

static void write_node(rtp_bvh_node *n, const box3 *b, uint32_t offset, uint16_t count, uint8_t axis)
{
    memset(n, 0, sizeof *n);
    v_store3(n->bmin, b->lo);
    v_store3(n->bmax, b->hi);
    n->offset = offset;
    n->count = count;
    n->axis = axis;
}

enum decision { DEC_LEAF, DEC_SAH, DEC_MEDIAN };

/* Decides what node r becomes; for DEC_SAH fills the split. bins must have
 * been filled when sah_ok. */
static enum decision decide(const build_ctx *ctx, const range *r, uint32_t depth, const bin_set *bs,
                            uint32_t nb, split *sp)
{
    uint32_t p = r->end - r->begin;
    if (p == 1) return DEC_LEAF;
    int must_split = p > ctx->max_leaf;
    if (depth + ceil_log2(p) >= RTP_BVH_MAX_DEPTH || cent_degenerate(r))
        return must_split ? DEC_MEDIAN : DEC_LEAF;
    *sp = best_split(bs, nb);
    if (sp->axis < 0) return must_split ? DEC_MEDIAN : DEC_LEAF;
    if (!must_split) {
        float area = box_half_area(&r->geom);
        float split_cost = SAH_COST_TRAV * area + SAH_COST_ISECT * sp->cost;
        float leaf_cost = SAH_COST_ISECT * (float)p * area;
        if (leaf_cost <= split_cost) return DEC_LEAF;
    }
    return DEC_SAH;
}

static int needs_bins(const build_ctx *ctx, const range *r, uint32_t depth)
{
    uint32_t p = r->end - r->begin;
    return p > 1 && depth + ceil_log2(p) < RTP_BVH_MAX_DEPTH && !cent_degenerate(r);
}

/* Sequential depth-first build of r into slots starting at `node`; returns
 * the next free slot. Recursion depth is bounded by RTP_BVH_MAX_DEPTH. */
static uint32_t build_seq(build_ctx *ctx, const range *r, uint32_t node, uint32_t depth)
{
    bin_set bs;
    binner bn;
    split sp = {-1, 0, 0};
    uint32_t nb = 0;
    if (needs_bins(ctx, r, depth)) {
        binner_init(&bn, r);
        nb = bn.nb;
        bins_clear(&bs, nb);
        bin_refs(&bn, ctx->refs, r->begin, r->end, &bs);
    }
    enum decision d = decide(ctx, r, depth, &bs, nb, &sp);
    if (d == DEC_LEAF) {
        write_node(&ctx->nodes[node], &r->geom, r->begin, (uint16_t)(r->end - r->begin), 0);
        return node + 1;
    }
    range L, R;
    int axis = 0;
    if (d == DEC_SAH) {
        axis = sp.axis;
        partition_seq(ctx->refs, r->begin, r->end, &bn, axis, sp.bin, &L, &R);
        if (L.end == L.begin || R.end == R.begin) d = DEC_MEDIAN; /* cannot happen; stay safe */
    }
    if (d == DEC_MEDIAN) {
        axis = largest_axis(cent_degenerate(r) ? &r->geom : &r->cent);
        uint32_t mid = r->begin + (r->end - r->begin) / 2;
        bounds_seq(ctx->refs, r->begin, mid, &L);
        bounds_seq(ctx->refs, mid, r->end, &R);
    }
    uint32_t right = build_seq(ctx, &L, node + 1, depth + 1);
    write_node(&ctx->nodes[node], &r->geom, right, 0, (uint8_t)axis);
    return build_seq(ctx, &R, right, depth + 1);
}

static void push_task(build_ctx *ctx, const range *r, uint32_t node, uint32_t depth)
{
    if (ctx->task_count == ctx->task_cap) {
        uint32_t cap = ctx->task_cap ? ctx->task_cap * 2 : 64;
        task *t = realloc(ctx->tasks, cap * sizeof *t);
        if (!t) {
            ctx->nomem = 1;
            return;
        }
        ctx->tasks = t;
        ctx->task_cap = cap;
    }
    ctx->tasks[ctx->task_count++] = (task){*r, node, depth};
}

/* Top of the tree: big nodes one by one with parallel binning/partition;
 * children placed at upper-bound slots (left at node + 1, right after the
 * 2 * p_left - 1 slots the left subtree may need). */
static void build_top(build_ctx *ctx, const range *r, uint32_t node, uint32_t depth)
{
    uint32_t p = r->end - r->begin;
    if (p < ctx->task_min || ctx->nomem) {
        push_task(ctx, r, node, depth);
        return;
    }
    bin_set bs;
    binner bn;
    split sp = {-1, 0, 0};
    uint32_t nb = 0;
    if (needs_bins(ctx, r, depth)) {
        binner_init(&bn, r);
        nb = bn.nb;
        bins_clear(&bs, nb);
        uint32_t nch = (p + PAR_CHUNK - 1) / PAR_CHUNK;
        /* Parallel regions cost barriers (slow on shared cores): only for
         * big nodes. A function of p only, so still thread-independent. */
#pragma omp parallel num_threads(ctx->threads) if (p >= PAR_MIN)
        {
            bin_set loc;
            bins_clear(&loc, nb);
#pragma omp for schedule(static)
            for (uint32_t k = 0; k < nch; k++) {
                uint32_t cb = r->begin + k * PAR_CHUNK;
                uint32_t ce = r->end - cb > PAR_CHUNK ? cb + PAR_CHUNK : r->end;
                bin_refs(&bn, ctx->refs, cb, ce, &loc);
            }
            /* min/max and integer counts: merge order does not matter. */
#pragma omp critical(rtp_bvh_bins)
            bins_merge(&bs, &loc, nb);
        }
    }
    enum decision d = decide(ctx, r, depth, &bs, nb, &sp);
    /* p >= task_min > max_leaf: d is never DEC_LEAF here. */
    range L, R;
    int axis = 0;
    if (d == DEC_SAH) {
        axis = sp.axis;
        if (p < PAR_MIN) {
            partition_seq(ctx->refs, r->begin, r->end, &bn, axis, sp.bin, &L, &R);
        } else if (!partition_par(ctx, r, &bn, axis, sp.bin, &L, &R)) {
            ctx->nomem = 1;
            return;
        }
        if (L.end == L.begin || R.end == R.begin) d = DEC_MEDIAN;
    }
    if (d != DEC_SAH) {
        axis = largest_axis(cent_degenerate(r) ? &r->geom : &r->cent);
        uint32_t mid = r->begin + p / 2;
        if (p < PAR_MIN) {
            bounds_seq(ctx->refs, r->begin, mid, &L);
            bounds_seq(ctx->refs, mid, r->end, &R);
        } else {
            bounds_par(ctx, r->begin, mid, &L);
            bounds_par(ctx, mid, r->end, &R);
        }
    }
    uint32_t pl = L.end - L.begin;
    uint32_t right = node + 2 * pl; /* node + 1 + (2 * pl - 1) */
    write_node(&ctx->nodes[node], &r->geom, right, 0, (uint8_t)axis);
    build_top(ctx, &L, node + 1, depth + 1);
    build_top(ctx, &R, right, depth + 1);
}

/* Packs the used slots into the depth-first array in place. Visiting in
 * pre-order meets the slots in increasing index order and the write index k
 * never passes the read index, so nothing unread is overwritten. */
uint32_t rtp_bvh_compact_(rtp_bvh_node *nodes);
uint32_t rtp_bvh_compact_(rtp_bvh_node *nodes)
{
    uint32_t st_old[RTP_BVH_MAX_DEPTH + 2], st_parent[RTP_BVH_MAX_DEPTH + 2];
    uint32_t sp = 0, j = 0, k = 0;
    for (;;) {
        rtp_bvh_node n = nodes[j];
        nodes[k] = n;
        if (n.count == 0) {
            st_old[sp] = n.offset;
            st_parent[sp] = k;
            sp++;
            j++;
            k++;
            continue;
        }
        k++;
        if (sp == 0) break;
        sp--;
        nodes[st_parent[sp]].offset = k;
        j = st_old[sp];
    }
    return k;
}

/* ---- shared plumbing ---- */

/* Internal to accel/ (no private header in this folder yet): bvh_lbvh.c. */
rtp_status rtp_bvh_build_lbvh_(const float *positions, const uint32_t *indices, uint32_t tri_count,
                               const rtp_build_options *opt, rtp_bvh *out, rtp_error *err);
int rtp_accel_threads_(int requested);
rtp_status rtp_accel_check_input_(const float *positions, uint32_t vertex_count, const uint32_t *indices,
                                  uint32_t tri_count, rtp_error *err);

int rtp_accel_threads_(int requested)
{
#ifdef _OPENMP
    int t = requested > 0 ? requested : omp_get_max_threads();
#else
    int t = 1;
    (void)requested;
#endif
    return t > 0 ? t : 1;
}

rtp_status rtp_accel_check_input_(const float *positions, uint32_t vertex_count, const uint32_t *indices,
                                  uint32_t tri_count, rtp_error *err)
{
    if (tri_count > RTP_BVH_MAX_TRIANGLES)
        return rtp_fail(err, RTP_ERR_INVALID, "bvh build: %u triangles exceed the limit of %u",
                        (unsigned)tri_count, (unsigned)RTP_BVH_MAX_TRIANGLES);
    if (tri_count && (!positions || !indices))
        return rtp_fail(err, RTP_ERR_USAGE, "bvh build: NULL positions or indices");
    for (uint64_t i = 0; i < (uint64_t)tri_count * 3; i++)
        if (indices[i] >= vertex_count)
            return rtp_fail(err, RTP_ERR_INVALID, "bvh build: triangle %u: vertex index %u >= vertex count %u",
                            (unsigned)(i / 3), (unsigned)indices[i], (unsigned)vertex_count);
    return RTP_OK;
}

/* Fills refs from the triangles; returns 0 if a referenced coordinate is not
 * finite (its index in *bad). Parallel, exact, so thread-count independent. */
static int make_refs(prim_ref *refs, const float *pos, const uint32_t *idx, uint32_t n, int threads,
                     range *root, uint32_t *bad)
{
    int ok = 1;
    uint32_t first_bad = UINT32_MAX;
    box3 g, c;
    box_empty(&g);
    box_empty(&c);
#pragma omp parallel num_threads(threads)
    {
        range loc;
        box_empty(&loc.geom);
        box_empty(&loc.cent);
        uint32_t lbad = UINT32_MAX;
#pragma omp for schedule(static)
        for (uint32_t i = 0; i < n; i++) {
            float lo[3], hi[3];
            const float *p0 = pos + 3 * (size_t)idx[3 * (size_t)i];
            const float *p1 = pos + 3 * (size_t)idx[3 * (size_t)i + 1];
            const float *p2 = pos + 3 * (size_t)idx[3 * (size_t)i + 2];
            int fin = 1;
            for (int a = 0; a < 3; a++) {
                lo[a] = p0[a] < p1[a] ? p0[a] : p1[a];
                lo[a] = p2[a] < lo[a] ? p2[a] : lo[a];
                hi[a] = p0[a] > p1[a] ? p0[a] : p1[a];
                hi[a] = p2[a] > hi[a] ? p2[a] : hi[a];
                /* -0 -> +0: min/max of +-0 depend on operand order, and the
                 * parallel merges must not (same for refit). */
                lo[a] += 0.0f;
                hi[a] += 0.0f;
                fin &= isfinite(p0[a]) && isfinite(p1[a]) && isfinite(p2[a]);
            }
            if (!fin && i < lbad) lbad = i;
            prim_ref *r = &refs[i];
            memcpy(r->lo, lo, sizeof r->lo);
            memcpy(r->hi, hi, sizeof r->hi);
            r->id = i;
            r->pad = 0;
            grow_ref(&loc.geom, &loc.cent, r);
        }
#pragma omp critical(rtp_bvh_refs)
        {
            box_grow(&g, &loc.geom);
            box_grow(&c, &loc.cent);
            if (lbad < first_bad) first_bad = lbad;
        }
    }
    if (first_bad != UINT32_MAX) {
        ok = 0;
        *bad = first_bad;
    }
    root->begin = 0;
    root->end = n;
    root->geom = g;
    root->cent = c;
    return ok;
}

static rtp_status build_sah(const float *positions, const uint32_t *indices, uint32_t tri_count,
                            const rtp_build_options *opt, rtp_bvh *out, rtp_error *err)
{
    build_ctx ctx;
    memset(&ctx, 0, sizeof ctx);
    ctx.threads = rtp_accel_threads_(opt ? opt->threads : 0);
    uint32_t ml = opt && opt->max_leaf_size ? opt->max_leaf_size : RTP_BVH_DEFAULT_LEAF_SIZE;
    ctx.max_leaf = ml < RTP_BVH_MAX_LEAF_SIZE ? ml : RTP_BVH_MAX_LEAF_SIZE;
    /* A function of the triangle count only (never of threads). */
    /* Few, large top nodes: each costs parallel regions (barriers), which
     * are slow when the cores are shared; 16+ tasks balance 2-8 threads. */
    uint32_t tm = tri_count / 16;
    ctx.task_min = tm > TASK_MIN_FLOOR ? tm : TASK_MIN_FLOOR;

    size_t nslots = 2 * (size_t)tri_count - 1;
    ctx.refs = malloc((size_t)tri_count * sizeof *ctx.refs);
    ctx.nodes = malloc(nslots * sizeof *ctx.nodes);
    if (!ctx.refs || !ctx.nodes) {
        free(ctx.refs);
        free(ctx.nodes);
        return rtp_fail(err, RTP_ERR_NOMEM, "bvh build: out of memory for %u triangles", (unsigned)tri_count);
    }
    range root;
    uint32_t bad = 0;
    if (!make_refs(ctx.refs, positions, indices, tri_count, ctx.threads, &root, &bad)) {
        free(ctx.refs);
        free(ctx.nodes);
        return rtp_fail(err, RTP_ERR_INVALID, "bvh build: triangle %u has a non-finite vertex coordinate",
                        (unsigned)bad);
    }
    build_top(&ctx, &root, 0, 0);
    if (!ctx.nomem) {
        /* Independent subtrees, each writing only its own slots and refs. */
#pragma omp parallel for schedule(dynamic, 1) num_threads(ctx.threads)
        for (uint32_t t = 0; t < ctx.task_count; t++)
            build_seq(&ctx, &ctx.tasks[t].r, ctx.tasks[t].node, ctx.tasks[t].depth);
    }
    free(ctx.tasks);
    if (ctx.nomem) {
        free(ctx.refs);
        free(ctx.nodes);
        return rtp_fail(err, RTP_ERR_NOMEM, "bvh build: out of memory");
    }
    uint32_t count = rtp_bvh_compact_(ctx.nodes);
    rtp_bvh_node *shrunk = realloc(ctx.nodes, (size_t)count * sizeof *shrunk);
    if (shrunk) ctx.nodes = shrunk;
    /* prim_order reuses the reference buffer: ids are packed to the front. */
    uint32_t *order = (uint32_t *)(void *)ctx.refs;
    for (uint32_t i = 0; i < tri_count; i++) {
        uint32_t id = ctx.refs[i].id; /* read before the write below reaches it */
        order[i] = id;
    }
    uint32_t *o2 = realloc(order, (size_t)tri_count * sizeof *o2);
    out->nodes = ctx.nodes;
    out->node_count = count;
    out->prim_order = o2 ? o2 : order;
    out->prim_count = tri_count;
    return RTP_OK;
}

rtp_status rtp_bvh_build(const float *positions, uint32_t vertex_count, const uint32_t *indices,
                         uint32_t tri_count, const rtp_build_options *opt, rtp_bvh *out, rtp_error *err)
{
    if (!out) return rtp_fail(err, RTP_ERR_USAGE, "bvh build: NULL output");
    memset(out, 0, sizeof *out);
    rtp_status s = rtp_accel_check_input_(positions, vertex_count, indices, tri_count, err);
    if (s != RTP_OK) return s;
    if (tri_count == 0) return RTP_OK; /* empty tree: node_count 0, nodes NULL */
    if (opt && opt->builder == RTP_BUILDER_LBVH)
        return rtp_bvh_build_lbvh_(positions, indices, tri_count, opt, out, err);
    if (opt && opt->builder != RTP_BUILDER_SAH)
        return rtp_fail(err, RTP_ERR_USAGE, "bvh build: unknown builder %d", (int)opt->builder);
    return build_sah(positions, indices, tri_count, opt, out, err);
}

void rtp_bvh_free(rtp_bvh *bvh)
{
    if (!bvh) return;
    free(bvh->nodes);
    free(bvh->prim_order);
    memset(bvh, 0, sizeof *bvh);
}
