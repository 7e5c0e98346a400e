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
 *   Subtrees of at most SMALL_MAX references use the exact sweep instead of
 *   bins (all p - 1 object splits of the centroid order on each axis, same
 *   cost, same tie rule; see "small subtrees").
 *
 * One pass per level
 *   A bin holds, besides its count, the box of its references and the box
 *   of their centroids. So once a split is chosen, both children's boxes,
 *   counts and centroid bounds (hence their bin grids) are known from the
 *   bins, and a single pass moves every reference to its side and bins it
 *   into its child's bins: no level reads the references twice. The plane
 *   test is a float threshold equivalent to the bin test (split_threshold).
 *   Nodes of at least `task_min` references (the top) split in place over
 *   fixed chunks (each chunk Hoare-partitioned, then the misplaced runs
 *   swapped); below, a subtree moves its references between the reference
 *   array and a scratch array of its size, level by level (left side
 *   written upwards, right side downwards). Small subtrees sort their
 *   references by (centroid, triangle index), so their result does not
 *   depend on the order the references arrive in.
 *
 * Depth bound (a contract: traversal uses a fixed stack of RTP_BVH_MAX_DEPTH)
 *   A node at depth d holding p references switches to a median split once
 *   d + ceil(log2 p) >= RTP_BVH_MAX_DEPTH. A median split lowers
 *   ceil(log2 p) by one per level, so the invariant d + ceil(log2 p) <=
 *   RTP_BVH_MAX_DEPTH (true at the root: p < 2^32) survives every split and
 *   no leaf is deeper than RTP_BVH_MAX_DEPTH. The same median split handles
 *   nodes whose centroids all coincide (duplicates, one shared centroid) and
 *   nodes no plane separates: every node larger than max_leaf_size splits.
 *
 * Determinism and threads
 *   Every step is exact and order-fixed: bins hold counts and min/max boxes
 *   (order-independent, so per-thread bins merge to the same bits), the top
 *   chunks are fixed (task_min and the chunk size depend on the triangle
 *   count only), and every other pass is sequential. So the tree does not
 *   depend on who does the work: one thread builds depth-first into
 *   consecutive slots; several threads run the whole build in one parallel
 *   region as OpenMP tasks (chunks, top nodes, subtrees: whoever is free
 *   takes the next one, so a descheduled thread on a shared machine stalls
 *   nothing but the final join), give top nodes' children slots from an
 *   upper bound (a subtree over p references has at most 2p - 1 nodes) and
 *   compact the slots into the same depth-first array at the end. The
 *   scalar twin (RTPACK_NO_SIMD) does the same float operations in the same
 *   order and builds the same bytes too.
 *
 * Memory (1M triangles): references 32 MB; per thread a scratch of
 *   task_min references (2 MB) and one pair of bin sets per depth (touched
 *   only to the depth used); node slots 2N-1 * 32 bytes reserved, touched
 *   where used (about 1.06 N nodes, rounded up to huge pages), kept as is;
 *   prim_order 4 MB, written at the leaves. The big arrays come from
 *   rtp_big_alloc: with 4 KB pages their first touch alone cost more than
 *   the rest of the build (about 2.3 ms per MB here). Allocation per top
 *   node only.
 */
#include "rtp_accel_internal.h"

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
#define SMALL_MAX 32u        /* subtrees up to this size: exact sweep in local memory */
#define PAR_CHUNK 16384u     /* chunk of the parallel passes */
#define TASK_MIN_FLOOR 4096u /* smallest subtree handed out as a task */
#define BUF_ALIGN 64u
/* Tasks per task loop (each takes a run of chunks): libgomp runs a task
 * loop on the spot, on one thread, once the team holds more than 64 tasks
 * per thread, so a loop over hundreds of chunks must not ask for one task
 * each. */
#define TASKLOOP_TASKS(threads) (8 * (threads))

typedef struct prim_ref {
    float lo[3];
    uint32_t id;
    float hi[3];
    uint32_t pad;
} prim_ref;
_Static_assert(sizeof(prim_ref) == 32, "prim_ref is 32 bytes");

/* ---- 4- and 8-lane vectors: SSE/AVX, or a scalar twin with the same IEEE
 * results (RTPACK_NO_SIMD). Lane 3 (and 7) is don't-care and kept zero
 * where arithmetic touches it (the id bits would be denormals). Both paths
 * do the same single precision operations in the same order, so they build
 * the same tree. */
#if defined(__AVX2__) && !defined(RTPACK_NO_SIMD)
#include <immintrin.h>
#define RTP_BVH_SIMD 1
typedef __m128 v4;
typedef __m256 v8;
static inline v4 v_load3(const float *p)
{
    return _mm_castsi128_ps(_mm_and_si128(_mm_loadu_si128((const __m128i *)(const void *)p), _mm_set_epi32(0, -1, -1, -1)));
}
static inline v4 v_set1(float x) { return _mm_set1_ps(x); }
static inline v4 v_min(v4 a, v4 b) { return _mm_min_ps(a, b); }
static inline v4 v_max(v4 a, v4 b) { return _mm_max_ps(a, b); }
static inline v4 v_add(v4 a, v4 b) { return _mm_add_ps(a, b); }
static inline v4 v_sub(v4 a, v4 b) { return _mm_sub_ps(a, b); }
static inline v4 v_mul(v4 a, v4 b) { return _mm_mul_ps(a, b); }
static inline float v_get(v4 a, int i)
{
    switch (i) {
    case 0: return _mm_cvtss_f32(a);
    case 1: return _mm_cvtss_f32(_mm_movehdup_ps(a));
    default: return _mm_cvtss_f32(_mm_movehl_ps(a, a));
    }
}
static inline void v_store3(float *dst, v4 a)
{
    float f[4];
    _mm_storeu_ps(f, a);
    dst[0] = f[0], dst[1] = f[1], dst[2] = f[2];
}
/* e0 * e1 + e1 * e2 + e2 * e0, summed in that order */
static inline float v_half_area(v4 d)
{
    v4 p = _mm_mul_ps(d, _mm_shuffle_ps(d, d, _MM_SHUFFLE(3, 0, 2, 1)));
    return _mm_cvtss_f32(_mm_add_ss(_mm_add_ss(p, _mm_movehdup_ps(p)), _mm_movehl_ps(p, p)));
}
static inline v8 v8_join(v4 a, v4 b) { return _mm256_insertf128_ps(_mm256_castps128_ps256(a), b, 1); }
static inline v4 v8_lo(v8 a) { return _mm256_castps256_ps128(a); }
static inline v4 v8_hi(v8 a) { return _mm256_extractf128_ps(a, 1); }
static inline v8 v8_min(v8 a, v8 b) { return _mm256_min_ps(a, b); }
static inline v8 v8_max(v8 a, v8 b) { return _mm256_max_ps(a, b); }
static inline v8 v8_set1(float x) { return _mm256_set1_ps(x); }
#else
typedef struct v4 {
    float f[4];
} v4;
typedef struct v8 {
    float f[8];
} v8;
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
static inline float v_half_area(v4 d) { return d.f[0] * d.f[1] + d.f[1] * d.f[2] + d.f[2] * d.f[0]; }
static inline v8 v8_join(v4 a, v4 b)
{
    v8 r;
    for (int i = 0; i < 4; i++) r.f[i] = a.f[i], r.f[4 + i] = b.f[i];
    return r;
}
static inline v4 v8_lo(v8 a) { return (v4){{a.f[0], a.f[1], a.f[2], a.f[3]}}; }
static inline v4 v8_hi(v8 a) { return (v4){{a.f[4], a.f[5], a.f[6], a.f[7]}}; }
static inline v8 v8_min(v8 a, v8 b)
{
    for (int i = 0; i < 8; i++) a.f[i] = a.f[i] < b.f[i] ? a.f[i] : b.f[i];
    return a;
}
static inline v8 v8_max(v8 a, v8 b)
{
    for (int i = 0; i < 8; i++) a.f[i] = a.f[i] > b.f[i] ? a.f[i] : b.f[i];
    return a;
}
static inline v8 v8_set1(float x)
{
    v8 r;
    for (int i = 0; i < 8; i++) r.f[i] = x;
    return r;
}
#endif

typedef struct box3 {
    v4 lo, hi;
} box3;

typedef struct range {
    uint32_t begin, end;
    box3 geom; /* union of the references' boxes */
    box3 cent; /* bounds of the centroids */
} range;

/* A bin: lanes 0-3 of lo/hi bound the references, lanes 4-7 their
 * centroids. */
typedef struct bin_ent {
    v8 lo, hi;
} bin_ent;

typedef struct bin_set {
    bin_ent e[3][SAH_MAX_BINS];
    uint32_t count[3][SAH_MAX_BINS];
} bin_set;

typedef struct binner {
    uint32_t nb;
    v4 lo, scale, last; /* last: (float)(nb - 1) in every lane */
    float lo_s[3], scale_s[3];
} binner;

/* Bins of one node, ready for its decision. */
typedef struct node_bins {
    binner bn;
    bin_set bs;
} node_bins;


typedef struct build_ctx {
    prim_ref *refs;
    uint32_t *order; /* prim_order, written at the leaves */
    rtp_bvh_node *nodes;
    uint32_t max_leaf;
    uint32_t task_min;
    int threads;
    int nomem;
    uint32_t scratch_refs;
    uint32_t (*blocks)[2]; /* threads > 1: (first slot, node count) of every subtree */
    uint32_t block_count, block_cap;
} build_ctx;

/* Per-thread scratch: the bins of both children of a node at depth d live
 * in pair d + 1, so a right child's bins survive its left sibling's
 * subtree. */
typedef struct scratch {
    node_bins pair[RTP_BVH_MAX_DEPTH + 2][2];
    prim_ref *refs; /* task_min slots (or tri_count if fewer) */
} scratch;

static void *aligned_malloc(size_t n)
{
    size_t r = (n + BUF_ALIGN - 1) / BUF_ALIGN * BUF_ALIGN;
    return aligned_alloc(BUF_ALIGN, r ? r : BUF_ALIGN);
}

/* Thread number inside the build's own team (0 without OpenMP). Only
 * meaningful inside that team: with one thread the build opens no region,
 * and a caller's enclosing parallel region must not pick the slot, so
 * per-thread slots go through thread_slot. */
static int thread_id(void)
{
#ifdef _OPENMP
    return omp_get_thread_num();
#else
    return 0;
#endif
}
static int thread_slot(int threads) { return threads > 1 ? thread_id() : 0; }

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
static inline float box_half_area(const box3 *b) { return v_half_area(v_max(v_sub(b->hi, b->lo), v_set1(0.0f))); }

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

/* A reference's box (lane 3 zero). Buffers are 64-byte aligned. */
#ifdef RTP_BVH_SIMD
#define REF_LOAD(ref, R, lo, hi)                                                                     \
    __m256 R = _mm256_load_ps((const float *)(const void *)(ref));                                   \
    __m256 R##m_ = _mm256_and_ps(R, _mm256_castsi256_ps(_mm256_set_epi32(0, -1, -1, -1, 0, -1, -1, -1))); \
    v4 lo = v8_lo(R##m_), hi = v8_hi(R##m_)
#define REF_STORE(dst, R) _mm256_store_ps((float *)(void *)(dst), R)
#else
#define REF_LOAD(ref, R, lo, hi)  \
    prim_ref R = *(ref);          \
    v4 lo = v_load3(R.lo), hi = v_load3(R.hi)
#define REF_STORE(dst, R) (*(dst) = R)
#endif

/* ---- binning ---- */

static uint32_t bins_for(uint32_t p)
{
    uint32_t nb = 4 + p / 20;
    return nb < SAH_MAX_BINS ? nb : SAH_MAX_BINS;
}

static void binner_init(binner *bn, uint32_t p, const box3 *cent)
{
    bn->nb = bins_for(p);
    float lo[4] = {0, 0, 0, 0}, sc[4] = {0, 0, 0, 0};
    for (int a = 0; a < 3; a++) {
        float ext = box_hi(cent, a) - box_lo(cent, a);
        lo[a] = box_lo(cent, a);
        /* (1 - 2^-20) keeps the largest centroid inside the last bin. */
        float s = ext > 0.0f ? ((float)bn->nb * (1.0f - 0x1p-20f)) / ext : 0.0f;
        sc[a] = isfinite(s) ? s : 0.0f;
        bn->lo_s[a] = lo[a];
        bn->scale_s[a] = sc[a];
    }
    bn->lo = v_load3(lo);
    bn->scale = v_load3(sc);
    bn->last = v_set1((float)(bn->nb - 1));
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

static inline void bin_index3(const binner *bn, v4 c, uint32_t k[3])
{
    v4 f = v_mul(v_sub(c, bn->lo), bn->scale);
#ifdef RTP_BVH_SIMD
    /* same clamp as bin_clamp: NaN and <= 0 -> 0, >= nb - 1 -> nb - 1 */
    __m128 fc = _mm_and_ps(f, _mm_cmpgt_ps(f, _mm_setzero_ps()));
    fc = _mm_min_ps(fc, bn->last);
    __m128i ki = _mm_cvttps_epi32(fc);
    k[0] = (uint32_t)_mm_cvtsi128_si32(ki);
    k[1] = (uint32_t)_mm_extract_epi32(ki, 1);
    k[2] = (uint32_t)_mm_extract_epi32(ki, 2);
#else
    for (int a = 0; a < 3; a++) k[a] = bin_clamp(v_get(f, a), bn->nb);
#endif
}

static void bins_clear(bin_set *bs, uint32_t nb)
{
    bin_ent empty = {v8_set1(FLT_MAX), v8_set1(-FLT_MAX)};
    for (int a = 0; a < 3; a++) {
        for (uint32_t i = 0; i < nb; i++) bs->e[a][i] = empty;
        memset(bs->count[a], 0, nb * sizeof bs->count[a][0]);
    }
}

static inline void bin_put(const binner *bn, bin_set *bs, v4 lo, v4 hi, v4 c)
{
    uint32_t k[3];
    bin_index3(bn, c, k);
    v8 l8 = v8_join(lo, c), h8 = v8_join(hi, c);
    for (int a = 0; a < 3; a++) {
        bin_ent *en = &bs->e[a][k[a]];
        en->lo = v8_min(en->lo, l8);
        en->hi = v8_max(en->hi, h8);
        bs->count[a][k[a]]++;
    }
}

static void bin_refs(const binner *bn, const prim_ref *refs, uint32_t b, uint32_t e, bin_set *bs)
{
    for (uint32_t i = b; i < e; i++) {
        REF_LOAD(&refs[i], R, lo, hi);
        (void)R;
        bin_put(bn, bs, lo, hi, ref_centroid_v(lo, hi));
    }
}

static void bins_merge(bin_set *dst, const bin_set *src, uint32_t nb)
{
    for (int a = 0; a < 3; a++)
        for (uint32_t i = 0; i < nb; i++) {
            dst->e[a][i].lo = v8_min(dst->e[a][i].lo, src->e[a][i].lo);
            dst->e[a][i].hi = v8_max(dst->e[a][i].hi, src->e[a][i].hi);
            dst->count[a][i] += src->count[a][i];
        }
}

typedef struct split {
    int axis;      /* -1: no plane separates the references */
    uint32_t bin;  /* left side = bins [0, bin) */
    float cost;    /* A_L * N_L + A_R * N_R */
} split;

static inline box3 ent_geom(const bin_ent *en) { return (box3){v8_lo(en->lo), v8_lo(en->hi)}; }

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
            box3 g = ent_geom(&bs->e[a][i]);
            box_grow(&acc, &g);
            n += bs->count[a][i];
            rarea[i] = n ? box_half_area(&acc) : 0.0f;
            rcount[i] = n;
        }
        box_empty(&acc);
        n = 0;
        for (uint32_t i = 1; i < nb; i++) {
            box3 g = ent_geom(&bs->e[a][i - 1]);
            box_grow(&acc, &g);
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

/* Union of bins [b, e) of one axis: boxes and centroid bounds. */
static void bins_bounds(const bin_set *bs, int a, uint32_t b, uint32_t e, range *r)
{
    v8 lo = v8_set1(FLT_MAX), hi = v8_set1(-FLT_MAX);
    for (uint32_t i = b; i < e; i++) {
        lo = v8_min(lo, bs->e[a][i].lo);
        hi = v8_max(hi, bs->e[a][i].hi);
    }
    r->geom.lo = v8_lo(lo);
    r->geom.hi = v8_lo(hi);
    r->cent.lo = v8_hi(lo);
    r->cent.hi = v8_hi(hi);
}

/* ---- the split pass ---- */

/* Float bits mapped so that unsigned order is numeric order (-0 just below
 * +0; no NaN reaches here). */
static inline uint32_t float_key(float f)
{
    uint32_t u;
    memcpy(&u, &f, sizeof u);
    return (u & 0x80000000u) ? ~u : (u | 0x80000000u);
}
static inline float key_float(uint32_t k)
{
    uint32_t u = (k & 0x80000000u) ? (k & 0x7FFFFFFFu) : ~k;
    float f;
    memcpy(&f, &u, sizeof f);
    return f;
}

/* The plane as a float threshold: bin_of is monotone in the centroid
 * (rounding is monotone), so "bin < k" is "c < t" for the smallest float t
 * with bin_of(t) >= k, found by bisection on the ordered bits between the
 * node's centroid bounds. bin_of gives -0 and +0 the same bin, and float
 * comparison treats them as equal, so the two tests agree on every value. */
static float split_threshold(const binner *bn, int a, uint32_t k, float clo, float chi)
{
    uint32_t lo = float_key(clo), hi = float_key(chi); /* bin_of(clo) = 0 < k */
    if (bin_of(bn, chi, a) < k) return INFINITY;      /* cannot happen: bins saw a right side */
    while (hi - lo > 1) {                             /* bin(lo) < k <= bin(hi) */
        uint32_t m = lo + (hi - lo) / 2;
        if (bin_of(bn, key_float(m), a) < k) lo = m;
        else hi = m;
    }
    return key_float(hi);
}

typedef struct split_plan {
    int axis;
    float thr;
    binner child[2]; /* left, right */
    int bin_children;
} split_plan;

static inline int ref_left(v4 c, const split_plan *sp)
{
#ifdef RTP_BVH_SIMD
    return (_mm_movemask_ps(_mm_cmplt_ps(c, _mm_set1_ps(sp->thr))) & (1 << sp->axis)) != 0;
#else
    return v_get(c, sp->axis) < sp->thr;
#endif
}

/* Moves src[0, n) to dst[0, n): the left side upwards from 0, the right side
 * downwards from n, binning each reference into its child's bins. Writes
 * stay inside dst[0, n) whatever the classification. Returns the number
 * sent left. */
static uint32_t split_move(const prim_ref *src, prim_ref *dst, uint32_t n, const split_plan *sp, bin_set *bl,
                           bin_set *br)
{
    uint32_t wl = 0, wr = n;
    if (sp->bin_children) {
        for (uint32_t i = 0; i < n; i++) {
            REF_LOAD(&src[i], R, lo, hi);
            v4 c = ref_centroid_v(lo, hi);
            int left = ref_left(c, sp);
            uint32_t pos = left ? wl : wr - 1;
            wl += (uint32_t)left;
            wr -= (uint32_t)!left;
            REF_STORE(&dst[pos], R);
            bin_put(&sp->child[!left], left ? bl : br, lo, hi, c);
        }
    } else {
        for (uint32_t i = 0; i < n; i++) {
            REF_LOAD(&src[i], R, lo, hi);
            v4 c = ref_centroid_v(lo, hi);
            int left = ref_left(c, sp);
            uint32_t pos = left ? wl : wr - 1;
            wl += (uint32_t)left;
            wr -= (uint32_t)!left;
            REF_STORE(&dst[pos], R);
        }
    }
    return wl;
}

/* Hoare partition of refs[0, n) in place, binning every reference once
 * into its side's bins. Returns the number on the left. */
static uint32_t hoare_bin(prim_ref *refs, uint32_t n, const split_plan *sp, bin_set *bl, bin_set *br)
{
    uint32_t i = 0, j = n;
    for (;;) {
        while (i < j) {
            REF_LOAD(&refs[i], R, lo, hi);
            (void)R;
            v4 c = ref_centroid_v(lo, hi);
            if (!ref_left(c, sp)) break;
            bin_put(&sp->child[0], bl, lo, hi, c);
            i++;
        }
        while (i < j) {
            REF_LOAD(&refs[j - 1], R, lo, hi);
            (void)R;
            v4 c = ref_centroid_v(lo, hi);
            if (ref_left(c, sp)) break;
            bin_put(&sp->child[1], br, lo, hi, c);
            j--;
        }
        if (i >= j) break;
        prim_ref t = refs[i];
        refs[i] = refs[j - 1];
        refs[j - 1] = t;
        {
            REF_LOAD(&refs[i], R, lo, hi);
            (void)R;
            bin_put(&sp->child[0], bl, lo, hi, ref_centroid_v(lo, hi));
        }
        {
            REF_LOAD(&refs[j - 1], R, lo, hi);
            (void)R;
            bin_put(&sp->child[1], br, lo, hi, ref_centroid_v(lo, hi));
        }
        i++;
        j--;
    }
    return i;
}

/* k-th element (0-based) of the union of runs [s_i, s_i + len_i) given
 * prefix sums. */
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

static void bounds_seq(const prim_ref *refs, uint32_t b, uint32_t e, range *r)
{
    box_empty(&r->geom);
    box_empty(&r->cent);
    for (uint32_t i = b; i < e; i++) grow_ref(&r->geom, &r->cent, &refs[i]);
    r->begin = b;
    r->end = e;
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

static uint32_t write_leaf(build_ctx *ctx, const prim_ref *refs, const range *r, uint32_t node)
{
    for (uint32_t i = r->begin; i < r->end; i++) ctx->order[i] = refs[i - r->begin].id;
    write_node(&ctx->nodes[node], &r->geom, r->begin, (uint16_t)(r->end - r->begin), 0);
    return node + 1;
}

enum decision { DEC_LEAF, DEC_SAH, DEC_MEDIAN };

/* Decides what node r (with p > SMALL_MAX, binned) becomes; for DEC_SAH
 * fills the split. */
static enum decision decide(const build_ctx *ctx, const range *r, uint32_t depth, const node_bins *nb, split *sp)
{
    uint32_t p = r->end - r->begin;
    int must_split = p > ctx->max_leaf;
    if (depth + ceil_log2(p) >= RTP_BVH_MAX_DEPTH || cent_degenerate(r))
        return must_split ? DEC_MEDIAN : DEC_LEAF;
    *sp = best_split(&nb->bs, nb->bn.nb);
    if (sp->axis < 0) return must_split ? DEC_MEDIAN : DEC_LEAF;
    if (!must_split) {
        float area = box_half_area(&r->geom);
        float split_cost = SAH_COST_TRAV * area + SAH_COST_ISECT * sp->cost;
        float leaf_cost = SAH_COST_ISECT * (float)p * area;
        if (leaf_cost <= split_cost) return DEC_LEAF;
    }
    return DEC_SAH;
}

/* Children ranges, bins grids and the threshold of an SAH split of r. */
static void plan_split(const range *r, const node_bins *nb, const split *sp, range *L, range *R, split_plan *pl)
{
    uint32_t nl = 0;
    for (uint32_t i = 0; i < sp->bin; i++) nl += nb->bs.count[sp->axis][i];
    bins_bounds(&nb->bs, sp->axis, 0, sp->bin, L);
    bins_bounds(&nb->bs, sp->axis, sp->bin, nb->bn.nb, R);
    L->begin = r->begin;
    L->end = r->begin + nl;
    R->begin = L->end;
    R->end = r->end;
    pl->axis = sp->axis;
    pl->thr = split_threshold(&nb->bn, sp->axis, sp->bin, box_lo(&r->cent, sp->axis), box_hi(&r->cent, sp->axis));
    binner_init(&pl->child[0], L->end - L->begin, &L->cent);
    binner_init(&pl->child[1], R->end - R->begin, &R->cent);
    pl->bin_children = L->end - L->begin > SMALL_MAX || R->end - R->begin > SMALL_MAX;
}

/* ---- small subtrees: exact sweep SAH in local memory ----
 * A subtree of at most SMALL_MAX references is built from a local copy:
 * the references are sorted once per axis by (centroid, triangle index),
 * and every node evaluates all q - 1 object splits of each sorted order
 * (the full-sweep SAH: same cost formula and tie rule as the bins, lowest
 * axis, then lowest split). A split keeps the three orders sorted by a
 * stable partition, so nothing is sorted twice. Sorting on the index as
 * well makes the result independent of the order the references arrive
 * in. Leaves list their triangles in the x order. */
typedef struct small_build {
    v8 box[SMALL_MAX];          /* local id -> reference box as [lo | -hi] */
    uint64_t key[3][SMALL_MAX]; /* local id -> (centroid bits, triangle index) */
    uint32_t id[SMALL_MAX];
    uint8_t ord[3][SMALL_MAX];  /* per axis: ids sorted within every node segment */
    uint8_t side[SMALL_MAX];    /* 1: goes left in the current split */
    v4 rarea[SMALL_MAX];        /* suffix areas of one sweep, per axis */
} small_build;

/* Boxes as [lo | -hi] grow with a single min. The half area from lo - hi =
 * -(hi - lo) clamped to <= 0: the products of two negated extents have the
 * bits of box_half_area's (no -0 occurs: boxes hold no -0). */
static inline v8 nbox_of(const box3 *b) { return v8_join(b->lo, v_sub(v_set1(0.0f), b->hi)); }
static inline box3 nbox_box(v8 n) { return (box3){v8_lo(n), v_sub(v_set1(0.0f), v8_hi(n))}; }
static inline float nbox_half_area(v8 n) { return v_half_area(v_min(v_add(v8_lo(n), v8_hi(n)), v_set1(0.0f))); }

/* The half areas of three [lo | -hi] boxes in lanes 0-2 (lane 3 zero), each
 * with nbox_half_area's bits: transposed, the products and sums are the
 * same per lane. */
#ifdef RTP_BVH_SIMD
static inline v4 nbox_half_area3(v8 b0, v8 b1, v8 b2)
{
    const v4 z = _mm_setzero_ps();
    v4 e0 = _mm_min_ps(_mm_add_ps(v8_lo(b0), v8_hi(b0)), z);
    v4 e1 = _mm_min_ps(_mm_add_ps(v8_lo(b1), v8_hi(b1)), z);
    v4 e2 = _mm_min_ps(_mm_add_ps(v8_lo(b2), v8_hi(b2)), z);
    v4 u0 = _mm_unpacklo_ps(e0, e1), u1 = _mm_unpackhi_ps(e0, e1);
    v4 u2 = _mm_unpacklo_ps(e2, z), u3 = _mm_unpackhi_ps(e2, z);
    v4 x = _mm_movelh_ps(u0, u2), y = _mm_movehl_ps(u2, u0), w = _mm_movelh_ps(u1, u3);
    return _mm_add_ps(_mm_add_ps(_mm_mul_ps(x, y), _mm_mul_ps(y, w)), _mm_mul_ps(w, x));
}
#else
static inline v4 nbox_half_area3(v8 b0, v8 b1, v8 b2)
{
    return (v4){{nbox_half_area(b0), nbox_half_area(b1), nbox_half_area(b2), 0.0f}};
}
#endif

/* The keys are distinct (the index breaks ties), so each one's rank, the
 * number of smaller keys, is its place: a branch-free count instead of a
 * comparison sort. */
static void small_sort(small_build *sb, int a, uint32_t q)
{
    uint8_t *o = sb->ord[a];
    const uint64_t *k = sb->key[a];
#ifdef RTP_BVH_SIMD
    /* signed 64-bit compares on keys with the top bit flipped; padding
     * above every key */
    _Alignas(32) int64_t s[SMALL_MAX + 3];
    uint32_t q4 = (q + 3) & ~3u;
    for (uint32_t i = 0; i < q; i++) s[i] = (int64_t)(k[i] ^ 0x8000000000000000ull);
    for (uint32_t i = q; i < q4; i++) s[i] = INT64_MAX;
    for (uint32_t i = 0; i < q; i++) {
        __m256i ki = _mm256_set1_epi64x(s[i]), acc = _mm256_setzero_si256();
        for (uint32_t j = 0; j < q4; j += 4)
            acc = _mm256_sub_epi64(acc, _mm256_cmpgt_epi64(ki, _mm256_load_si256((const __m256i *)(const void *)(s + j))));
        __m128i h = _mm_add_epi64(_mm256_castsi256_si128(acc), _mm256_extracti128_si256(acc, 1));
        h = _mm_add_epi64(h, _mm_unpackhi_epi64(h, h));
        o[_mm_cvtsi128_si32(h)] = (uint8_t)i;
    }
#else
    for (uint32_t i = 0; i < q; i++) {
        uint32_t r = 0;
        for (uint32_t j = 0; j < q; j++) r += k[j] < k[i];
        o[r] = (uint8_t)i;
    }
#endif
}

static float small_cent(const small_build *sb, int a, uint32_t i)
{
    box3 bx = nbox_box(sb->box[i]);
    return (box_lo(&bx, a) + box_hi(&bx, a)) * 0.5f;
}

/* Builds segment [b, e) of the sorted orders (its box: geom) into slots
 * from `node`; returns the next free slot. Leaf offsets are base + b; the
 * caller writes the final order ord[0]. */
static uint32_t small_node(build_ctx *ctx, small_build *sb, uint32_t base, uint32_t b, uint32_t e, v8 geom,
                           uint32_t node, uint32_t depth)
{
    uint32_t q = e - b;
    int must_split = q > ctx->max_leaf;
    int axis = -1;
    uint32_t at = 0;
    if (q == 1) goto leaf;
    int degenerate = 1;
    for (int a = 0; a < 3; a++)
        if ((sb->key[a][sb->ord[a][b]] >> 32) != (sb->key[a][sb->ord[a][e - 1]] >> 32)) degenerate = 0;
    if (q == 2 && !degenerate && depth + 1 < RTP_BVH_MAX_DEPTH) {
        /* every axis gives the cost A(first) + A(second): axis 0 wins */
        uint8_t f = sb->ord[0][b], g2 = sb->ord[0][b + 1];
        float best = nbox_half_area(sb->box[f]) * 1.0f + nbox_half_area(sb->box[g2]) * 1.0f;
        if (!must_split) {
            float area = nbox_half_area(geom);
            if (SAH_COST_ISECT * 2.0f * area <= SAH_COST_TRAV * area + SAH_COST_ISECT * best) goto leaf;
        }
        box3 gb = nbox_box(geom), lb = nbox_box(sb->box[f]), rb = nbox_box(sb->box[g2]);
        write_node(&ctx->nodes[node], &gb, node + 2, 0, 0);
        write_node(&ctx->nodes[node + 1], &lb, base + b, 1, 0);
        write_node(&ctx->nodes[node + 2], &rb, base + b + 1, 1, 0);
        return node + 3;
    }
    if (degenerate) {
        if (!must_split) goto leaf;
    } else if (depth + ceil_log2(q) < RTP_BVH_MAX_DEPTH) {
        /* the three axes' sweeps side by side, areas three at a time */
        const uint8_t *o0 = sb->ord[0], *o1 = sb->ord[1], *o2 = sb->ord[2];
        v8 a0 = sb->box[o0[e - 1]], a1 = sb->box[o1[e - 1]], a2 = sb->box[o2[e - 1]];
        for (uint32_t i = e - 1; i > b; i--) {
            sb->rarea[i - b] = nbox_half_area3(a0, a1, a2);
            a0 = v8_min(a0, sb->box[o0[i - 1]]);
            a1 = v8_min(a1, sb->box[o1[i - 1]]);
            a2 = v8_min(a2, sb->box[o2[i - 1]]);
        }
        a0 = a1 = a2 = v8_set1(FLT_MAX);
        float bcost[3] = {FLT_MAX, FLT_MAX, FLT_MAX};
        uint32_t bn[3] = {0, 0, 0};
#ifdef RTP_BVH_SIMD
        __m128 bc = _mm_set1_ps(FLT_MAX);
        __m128i bi = _mm_setzero_si128();
#endif
        for (uint32_t i = b + 1; i < e; i++) {
            a0 = v8_min(a0, sb->box[o0[i - 1]]);
            a1 = v8_min(a1, sb->box[o1[i - 1]]);
            a2 = v8_min(a2, sb->box[o2[i - 1]]);
            uint32_t n = i - b;
            v4 c = v_add(v_mul(nbox_half_area3(a0, a1, a2), v_set1((float)n)),
                         v_mul(sb->rarea[n], v_set1((float)(q - n))));
#ifdef RTP_BVH_SIMD
            __m128 lt = _mm_cmplt_ps(c, bc); /* strict: the first of equal costs stays */
            bc = _mm_blendv_ps(bc, c, lt);
            bi = _mm_blendv_epi8(bi, _mm_set1_epi32((int)n), _mm_castps_si128(lt));
#else
            for (int a = 0; a < 3; a++)
                if (c.f[a] < bcost[a]) bcost[a] = c.f[a], bn[a] = n;
#endif
        }
#ifdef RTP_BVH_SIMD
        {
            float t[4];
            uint32_t u[4];
            _mm_storeu_ps(t, bc);
            _mm_storeu_si128((__m128i *)(void *)u, bi);
            for (int a = 0; a < 3; a++) bcost[a] = t[a], bn[a] = u[a];
        }
#endif
        /* lowest axis, then lowest split, among equal costs */
        float best = FLT_MAX;
        for (int a = 0; a < 3; a++)
            if (bcost[a] < best) best = bcost[a], axis = a, at = bn[a];
        if (axis >= 0 && !must_split) {
            float area = nbox_half_area(geom);
            float split_cost = SAH_COST_TRAV * area + SAH_COST_ISECT * best;
            float leaf_cost = SAH_COST_ISECT * (float)q * area;
            if (leaf_cost <= split_cost) goto leaf;
        }
        if (axis < 0 && !must_split) goto leaf;
    }
    if (axis < 0) {
        /* depth rule, coincident centroids, or no finite cost: median of
         * the order along the widest centroid (or box) extent */
        float best_ext = -1.0f;
        box3 g = nbox_box(geom);
        axis = 0;
        for (int a = 0; a < 3; a++) {
            const uint8_t *o = sb->ord[a];
            float ext = degenerate ? box_hi(&g, a) - box_lo(&g, a)
                                   : small_cent(sb, a, o[e - 1]) - small_cent(sb, a, o[b]);
            if (ext > best_ext) {
                best_ext = ext;
                axis = a;
            }
        }
        at = q / 2;
    }
    {
        const uint8_t *o = sb->ord[axis];
        v8 lb = v8_set1(FLT_MAX), rb = v8_set1(FLT_MAX);
        for (uint32_t i = b; i < b + at; i++) {
            lb = v8_min(lb, sb->box[o[i]]);
            sb->side[o[i]] = 1;
        }
        for (uint32_t i = b + at; i < e; i++) {
            rb = v8_min(rb, sb->box[o[i]]);
            sb->side[o[i]] = 0;
        }
        /* stable partition of the other two orders */
        for (int a = 0; a < 3; a++) {
            if (a == axis) continue;
            uint8_t *oa = sb->ord[a], r[SMALL_MAX];
            uint32_t nl = b, nr = 0;
            for (uint32_t i = b; i < e; i++) {
                uint8_t v = oa[i];
                oa[nl] = v;
                r[nr] = v;
                nl += sb->side[v];
                nr += 1u - sb->side[v];
            }
            memcpy(oa + nl, r, nr);
        }
        uint32_t right = small_node(ctx, sb, base, b, b + at, lb, node + 1, depth + 1);
        box3 g = nbox_box(geom);
        write_node(&ctx->nodes[node], &g, right, 0, (uint8_t)axis);
        return small_node(ctx, sb, base, b + at, e, rb, right, depth + 1);
    }
leaf:
    {
        box3 g = nbox_box(geom);
        write_node(&ctx->nodes[node], &g, base + b, (uint16_t)q, 0);
    }
    return node + 1;
}

static uint32_t build_small(build_ctx *ctx, const prim_ref *refs, const range *r, uint32_t node, uint32_t depth)
{
    small_build sb;
    uint32_t q = r->end - r->begin;
    for (uint32_t i = 0; i < q; i++) {
        REF_LOAD(&refs[i], R, lo, hi);
        (void)R;
        sb.box[i] = v8_join(lo, v_sub(v_set1(0.0f), hi));
        sb.id[i] = refs[i].id;
        v4 c = ref_centroid_v(lo, hi);
        for (int a = 0; a < 3; a++) sb.key[a][i] = (uint64_t)float_key(v_get(c, a)) << 32 | refs[i].id;
    }
    for (int a = 0; a < 3; a++) small_sort(&sb, a, q);
    uint32_t next = small_node(ctx, &sb, r->begin, 0, q, nbox_of(&r->geom), node, depth);
    for (uint32_t i = 0; i < q; i++) ctx->order[r->begin + i] = sb.id[sb.ord[0][i]];
    return next;
}

/* ---- sequential depth-first build ---- */

/* Where a subtree's references live: buffer 0 is the reference array,
 * buffer 1 a per-thread scratch array standing for indices from base[1].
 * Every node below the parallel top moves its references from one to the
 * other, so a subtree of p references needs p scratch slots. */
typedef struct refbufs {
    prim_ref *p[2];
    uint32_t base[2];
} refbufs;

static inline prim_ref *rb_at(const refbufs *rb, int k, uint32_t i) { return rb->p[k] + (i - rb->base[k]); }

/* Median split of r in buffer order: both halves bounded and, when large,
 * binned (into kids). refs points at r's first reference. */
static void median_children(const prim_ref *refs, const range *r, range *L, range *R, node_bins *kl, node_bins *kr)
{
    uint32_t p = r->end - r->begin, h = p / 2;
    bounds_seq(refs, 0, h, L);
    bounds_seq(refs, h, p, R);
    L->begin = r->begin, L->end = r->begin + h;
    R->begin = r->begin + h, R->end = r->end;
    const range *c[2] = {L, R};
    const prim_ref *cr[2] = {refs, refs + h};
    node_bins *kids[2] = {kl, kr};
    for (int s = 0; s < 2; s++) {
        uint32_t n = c[s]->end - c[s]->begin;
        if (n <= SMALL_MAX) continue;
        binner_init(&kids[s]->bn, n, &c[s]->cent);
        bins_clear(&kids[s]->bs, kids[s]->bn.nb);
        bin_refs(&kids[s]->bn, cr[s], 0, n, &kids[s]->bs);
    }
}

/* After a split pass sent nl of r's references left: the children. The
 * bins predicted the count (the threshold test is the bin test), so the
 * fallback recomputing the bounds never runs; it keeps the tree valid if
 * that reasoning ever failed. */
static void split_children(const prim_ref *refs, const range *r, uint32_t nl, range *L, range *R)
{
    if (nl == L->end - L->begin) return;
    uint32_t p = r->end - r->begin;
    bounds_seq(refs, 0, nl, L);
    bounds_seq(refs, nl, p, R);
    L->begin = r->begin, L->end = r->begin + nl;
    R->begin = r->begin + nl, R->end = r->end;
}

/* Builds r (in buffer k, bins nb when p > SMALL_MAX) into consecutive slots
 * from `node`; returns the next free slot. Recursion depth is bounded by
 * RTP_BVH_MAX_DEPTH. */
static uint32_t build_seq(build_ctx *ctx, scratch *ws, const refbufs *rb, int k, const range *r,
                          const node_bins *nb, uint32_t node, uint32_t depth)
{
    const prim_ref *src = rb_at(rb, k, r->begin);
    uint32_t p = r->end - r->begin;
    if (p <= SMALL_MAX) return build_small(ctx, src, r, node, depth);
    split sp = {-1, 0, 0};
    enum decision d = decide(ctx, r, depth, nb, &sp);
    if (d == DEC_LEAF) return write_leaf(ctx, src, r, node);
    range L, R;
    int axis, ck = k;
    node_bins *kids = ws->pair[depth + 1];
    if (d == DEC_SAH) {
        split_plan pl;
        plan_split(r, nb, &sp, &L, &R, &pl);
        axis = sp.axis;
        ck = k ^ 1;
        kids[0].bn = pl.child[0];
        kids[1].bn = pl.child[1];
        if (pl.bin_children) {
            bins_clear(&kids[0].bs, pl.child[0].nb);
            bins_clear(&kids[1].bs, pl.child[1].nb);
        }
        prim_ref *dst = rb_at(rb, ck, r->begin);
        uint32_t nl = split_move(src, dst, p, &pl, &kids[0].bs, &kids[1].bs);
        split_children(dst, r, nl, &L, &R);
    } else {
        axis = largest_axis(cent_degenerate(r) ? &r->geom : &r->cent);
        median_children(src, r, &L, &R, &kids[0], &kids[1]);
    }
    uint32_t right = build_seq(ctx, ws, rb, ck, &L, &kids[0], node + 1, depth + 1);
    write_node(&ctx->nodes[node], &r->geom, right, 0, (uint8_t)axis);
    return build_seq(ctx, ws, rb, ck, &R, &kids[1], right, depth + 1);
}

/* A subtree below the top: its references in the reference array, its
 * scratch the thread's. */
static uint32_t build_subtree(build_ctx *ctx, scratch *ws, const range *r, const node_bins *nb, uint32_t node,
                              uint32_t depth)
{
    refbufs rb = {{ctx->refs, ws->refs}, {0, r->begin}};
    return build_seq(ctx, ws, &rb, 0, r, nb, node, depth);
}

/* ---- the top of the tree: nodes of at least task_min references ----
 * Split in place over fixed chunks, in parallel when threads > 1 (the same
 * chunks and the same result for one thread): every chunk is
 * Hoare-partitioned on its own, binning each reference into its child's
 * bins; then the right-class references inside the final left region and
 * the left-class ones inside the right region (equally many) are swapped
 * k-th with k-th. */

typedef struct chunk_info {
    uint32_t b, e, mid;
} chunk_info;

static int split_top(build_ctx *ctx, const range *r, const split_plan *pl, node_bins *kl, node_bins *kr, uint32_t *nl_out)
{
    prim_ref *refs = ctx->refs;
    uint32_t b = r->begin, e = r->end;
    uint32_t nch = (e - b + PAR_CHUNK - 1) / PAR_CHUNK;
    chunk_info *ch = malloc(nch * sizeof *ch);
    uint32_t *buf = malloc((size_t)nch * 6 * sizeof *buf);
    /* one pair of bins per thread when chunks run as tasks */
    bin_set *cbins = ctx->threads > 1 ? aligned_malloc((size_t)ctx->threads * 2 * sizeof *cbins) : NULL;
    if (!ch || !buf || (ctx->threads > 1 && !cbins)) {
        free(ch);
        free(buf);
        free(cbins);
        return 0;
    }
    if (cbins) {
        for (int t = 0; t < ctx->threads; t++) {
            bins_clear(&cbins[2 * t], pl->child[0].nb);
            bins_clear(&cbins[2 * t + 1], pl->child[1].nb);
        }
#pragma omp taskloop num_tasks(TASKLOOP_TASKS(ctx->threads))
        for (uint32_t c = 0; c < nch; c++) {
            uint32_t cb = b + c * PAR_CHUNK;
            uint32_t ce = e - cb > PAR_CHUNK ? cb + PAR_CHUNK : e;
            int t = thread_id();
            bin_set *lb = &cbins[2 * t], *rb = &cbins[2 * t + 1];
            ch[c].b = cb;
            ch[c].e = ce;
            ch[c].mid = cb + hoare_bin(refs + cb, ce - cb, pl, lb, rb);
        }
        for (int t = 0; t < ctx->threads; t++) {
            bins_merge(&kl->bs, &cbins[2 * t], pl->child[0].nb);
            bins_merge(&kr->bs, &cbins[2 * t + 1], pl->child[1].nb);
        }
        free(cbins);
    } else {
        for (uint32_t c = 0; c < nch; c++) {
            uint32_t cb = b + c * PAR_CHUNK;
            uint32_t ce = e - cb > PAR_CHUNK ? cb + PAR_CHUNK : e;
            ch[c].b = cb;
            ch[c].e = ce;
            ch[c].mid = cb + hoare_bin(refs + cb, ce - cb, pl, &kl->bs, &kr->bs);
        }
    }
    uint32_t nleft = 0;
    for (uint32_t c = 0; c < nch; c++) nleft += ch[c].mid - ch[c].b;
    uint32_t split_at = b + nleft;
    /* Misplaced runs: right-class parts [mid, e) below split_at, and
     * left-class parts [b, mid) at or above split_at. */
    runs mr = {0, buf, buf + nch, buf + 2 * nch};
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
#pragma omp taskloop num_tasks(TASKLOOP_TASKS(ctx->threads)) if (ctx->threads > 1 && nsw > 1)
    for (uint32_t w = 0; w < nsw; w++) {
        uint32_t k0 = w * PAR_CHUNK, k1 = m - k0 > PAR_CHUNK ? k0 + PAR_CHUNK : m;
        uint32_t ir = run_find(&mr, k0), il = run_find(&ml, k0);
        uint32_t pr = mr.s[ir] + (k0 - mr.pre[ir]), pl_ = ml.s[il] + (k0 - ml.pre[il]);
        uint32_t er = mr.s[ir] + mr.len[ir], el = ml.s[il] + ml.len[il];
        for (uint32_t k = k0; k < k1; k++) {
            if (pr == er) {
                ir++;
                pr = mr.s[ir];
                er = pr + mr.len[ir];
            }
            if (pl_ == el) {
                il++;
                pl_ = ml.s[il];
                el = pl_ + ml.len[il];
            }
            prim_ref t = refs[pr];
            refs[pr] = refs[pl_];
            refs[pl_] = t;
            pr++;
            pl_++;
        }
    }
    free(ch);
    free(buf);
    *nl_out = nleft;
    return 1;
}

static scratch *scratch_new(uint32_t nrefs)
{
    scratch *ws = aligned_malloc(sizeof *ws);
    if (!ws) return NULL;
    ws->refs = rtp_big_alloc((size_t)nrefs * sizeof *ws->refs);
    if (!ws->refs) {
        free(ws);
        return NULL;
    }
    return ws;
}

static void scratch_free(scratch *ws)
{
    if (!ws) return;
    rtp_big_free(ws->refs);
    free(ws);
}

/* Splits top node r (bins nb, p >= task_min) into L and R with kids' bins;
 * returns the node's axis, or -1 on out of memory. */
static int top_split(build_ctx *ctx, const range *r, const node_bins *nb, uint32_t depth, range *L, range *R,
                     node_bins *kl, node_bins *kr)
{
    split sp = {-1, 0, 0};
    enum decision d = decide(ctx, r, depth, nb, &sp);
    /* p >= task_min > max_leaf: d is never DEC_LEAF here. */
    if (d == DEC_SAH) {
        split_plan pl;
        plan_split(r, nb, &sp, L, R, &pl);
        kl->bn = pl.child[0];
        kr->bn = pl.child[1];
        bins_clear(&kl->bs, pl.child[0].nb);
        bins_clear(&kr->bs, pl.child[1].nb);
        pl.bin_children = 1;
        uint32_t nl = 0;
        if (!split_top(ctx, r, &pl, kl, kr, &nl)) return -1;
        split_children(ctx->refs + r->begin, r, nl, L, R);
        return sp.axis;
    }
    median_children(ctx->refs + r->begin, r, L, R, kl, kr);
    return largest_axis(cent_degenerate(r) ? &r->geom : &r->cent);
}

/* One thread: the top node by node, depth-first, the subtrees below built
 * on the spot into consecutive slots; returns the next free slot. */
static uint32_t build_top(build_ctx *ctx, scratch *ws, const range *r, const node_bins *nb, uint32_t node,
                          uint32_t depth)
{
    if (ctx->nomem) return node + 1;
    if (r->end - r->begin < ctx->task_min) return build_subtree(ctx, ws, r, nb, node, depth);
    range L, R;
    node_bins *kids = ws->pair[depth + 1];
    int axis = top_split(ctx, r, nb, depth, &L, &R, &kids[0], &kids[1]);
    if (axis < 0) {
        ctx->nomem = 1;
        return node + 1;
    }
    uint32_t right = build_top(ctx, ws, &L, &kids[0], node + 1, depth + 1);
    write_node(&ctx->nodes[node], &r->geom, right, 0, (uint8_t)axis);
    return build_top(ctx, ws, &R, &kids[1], right, depth + 1);
}

/* Several threads: every top node is an OpenMP task (its chunks and swaps
 * task loops), children get upper-bound slots (left at node + 1, right after
 * the 2 * p_left - 1 slots the left subtree may need; compacted at the
 * end), and a subtree below task_min is one task on the thread's scratch.
 * Work is taken by whichever thread is free, so a descheduled thread on a
 * shared machine does not stall a barrier. nb is owned (freed here). */
static void top_task(build_ctx *ctx, scratch **tws, range r, node_bins *nb, uint32_t node, uint32_t depth)
{
    int failed;
#pragma omp atomic read
    failed = ctx->nomem;
    if (failed) {
        free(nb);
        return;
    }
    if (r.end - r.begin < ctx->task_min) {
        int id = thread_id();
        if (!tws[id]) tws[id] = scratch_new(ctx->scratch_refs);
        if (!tws[id]) {
            free(nb);
#pragma omp atomic write
            ctx->nomem = 1;
            return;
        }
        uint32_t n = build_subtree(ctx, tws[id], &r, nb, node, depth) - node, k;
        free(nb);
#pragma omp atomic capture
        k = ctx->block_count++;
        if (k < ctx->block_cap) {
            ctx->blocks[k][0] = node;
            ctx->blocks[k][1] = n;
        }
        return;
    }
    range L, R;
    node_bins *kl = aligned_malloc(sizeof *kl), *kr = aligned_malloc(sizeof *kr);
    int axis = kl && kr ? top_split(ctx, &r, nb, depth, &L, &R, kl, kr) : -1;
    free(nb);
    if (axis < 0) {
        free(kl);
        free(kr);
#pragma omp atomic write
        ctx->nomem = 1;
        return;
    }
    uint32_t right = node + 2 * (L.end - L.begin); /* node + 1 + (2 * pl - 1) */
    write_node(&ctx->nodes[node], &r.geom, right, 0, (uint8_t)axis);
#pragma omp task firstprivate(L, kl, node, depth)
    top_task(ctx, tws, L, kl, node + 1, depth + 1);
#pragma omp task firstprivate(R, kr, right, depth)
    top_task(ctx, tws, R, kr, right, depth + 1);
}

/* Packs the used slots into the depth-first array in place, knowing where
 * whole subtrees sit: each block (already depth-first and contiguous) is
 * copied in one pass with its right-child offsets moved by the same
 * distance; the rest goes node by node through the stack. Visiting in
 * pre-order meets the slots in increasing index order and the write index k
 * never passes the read index, so nothing unread is overwritten. blocks
 * sorted by first slot. */
static uint32_t compact_blocks(rtp_bvh_node *nodes, const uint32_t (*blocks)[2], uint32_t nblocks)
{
    uint32_t st_old[RTP_BVH_MAX_DEPTH + 2], st_parent[RTP_BVH_MAX_DEPTH + 2];
    uint32_t sp = 0, j = 0, k = 0, bi = 0;
    for (;;) {
        if (bi < nblocks && blocks[bi][0] == j) {
            uint32_t n = blocks[bi++][1], d = j - k;
            for (uint32_t t = 0; t < n; t++) {
                rtp_bvh_node c = nodes[j + t];
                c.offset -= c.count == 0 ? d : 0;
                nodes[k + t] = c;
            }
            k += n;
        } else {
            rtp_bvh_node c = nodes[j];
            nodes[k] = c;
            if (c.count == 0) {
                st_old[sp] = c.offset;
                st_parent[sp] = k;
                sp++;
                j++;
                k++;
                continue;
            }
            k++;
        }
        if (sp == 0) break;
        sp--;
        nodes[st_parent[sp]].offset = k;
        j = st_old[sp];
    }
    return k;
}

static int block_cmp(const void *a, const void *b)
{
    uint32_t x = *(const uint32_t *)a, y = *(const uint32_t *)b;
    return (x > y) - (x < y);
}

/* ---- shared plumbing (rtp_accel_internal.h) ---- */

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

/* The index check reads every index: parallel above this many, since it
 * runs before either builder's first parallel pass. The first bad index is
 * a min-reduction, so the message does not depend on the thread count. */
#define CHECK_PAR_MIN 786432u

rtp_status rtp_accel_check_input_(const float *positions, uint32_t vertex_count, const uint32_t *indices,
                                  uint32_t tri_count, int threads, rtp_error *err)
{
    if (tri_count > RTP_BVH_MAX_TRIANGLES)
        return rtp_fail(err, RTP_ERR_INVALID, "bvh build: %u triangles exceed the limit of %u",
                        (unsigned)tri_count, (unsigned)RTP_BVH_MAX_TRIANGLES);
    if (tri_count && (!positions || !indices))
        return rtp_fail(err, RTP_ERR_USAGE, "bvh build: NULL positions or indices");
    const uint64_t ni = (uint64_t)tri_count * 3;
    uint64_t first = UINT64_MAX;
#pragma omp parallel for schedule(static) num_threads(threads) reduction(min: first) if (threads > 1 && ni >= CHECK_PAR_MIN)
    for (uint64_t c = 0; c < ni; c += PAR_CHUNK) {
        uint64_t e = ni - c > PAR_CHUNK ? c + PAR_CHUNK : ni;
        uint32_t worst = 0; /* branch-free scan, then find the first */
        for (uint64_t i = c; i < e; i++) worst = indices[i] > worst ? indices[i] : worst;
        if (worst < vertex_count) continue;
        for (uint64_t i = c; i < e; i++)
            if (indices[i] >= vertex_count) {
                first = i < first ? i : first;
                break;
            }
    }
    if (first != UINT64_MAX)
        return rtp_fail(err, RTP_ERR_INVALID, "bvh build: triangle %u: vertex index %u >= vertex count %u",
                        (unsigned)(first / 3), (unsigned)indices[first], (unsigned)vertex_count);
    return RTP_OK;
}

/* Fills refs from the triangles; returns 0 if a referenced coordinate is not
 * finite (its index in *bad). Parallel, exact, so thread-count independent. */
/* Per-thread partial results of the task loops (a task runs on one thread
 * from start to end, so a thread's slot is never shared; the merges are
 * exact, so the result does not depend on who ran what). */
typedef struct refs_acc {
    range r;
    uint32_t bad;
} refs_acc;

/* Fills refs from the triangles; returns 0 if a referenced coordinate is not
 * finite (its index in *bad). Chunks are tasks; exact, so thread-count
 * independent. acc: one per thread. */
static int make_refs(prim_ref *refs, const float *pos, const uint32_t *idx, uint32_t n, refs_acc *acc,
                     int threads, range *root, uint32_t *bad)
{
    for (int t = 0; t < threads; t++) {
        box_empty(&acc[t].r.geom);
        box_empty(&acc[t].r.cent);
        acc[t].bad = UINT32_MAX;
    }
    uint32_t nch = (n + PAR_CHUNK - 1) / PAR_CHUNK;
#pragma omp taskloop num_tasks(TASKLOOP_TASKS(threads)) if (threads > 1)
    for (uint32_t k = 0; k < nch; k++) {
        refs_acc *loc = &acc[thread_slot(threads)];
        uint32_t cb = k * PAR_CHUNK, ce = n - cb > PAR_CHUNK ? cb + PAR_CHUNK : n;
        for (uint32_t i = cb; i < ce; i++) {
            const float *p0 = pos + 3 * (size_t)idx[3 * (size_t)i];
            const float *p1 = pos + 3 * (size_t)idx[3 * (size_t)i + 1];
            const float *p2 = pos + 3 * (size_t)idx[3 * (size_t)i + 2];
#ifdef RTP_BVH_SIMD
            /* the scalar lines below, lane by lane (min(a, b) = a < b ? a : b) */
            const __m128i m3 = _mm_set_epi32(0, -1, -1, -1);
            v4 q0 = _mm_maskload_ps(p0, m3), q1 = _mm_maskload_ps(p1, m3), q2 = _mm_maskload_ps(p2, m3);
            v4 lo = v_add(v_min(q2, v_min(q0, q1)), v_set1(0.0f));
            v4 hi = v_add(v_max(q2, v_max(q0, q1)), v_set1(0.0f));
            v4 z = _mm_setzero_ps();
            int fin = _mm_movemask_ps(_mm_and_ps(_mm_and_ps(_mm_cmpeq_ps(v_sub(q0, q0), z), _mm_cmpeq_ps(v_sub(q1, q1), z)),
                                                 _mm_cmpeq_ps(v_sub(q2, q2), z))) == 0xF;
            if (!fin && i < loc->bad) loc->bad = i;
            v4 lid = _mm_castsi128_ps(_mm_insert_epi32(_mm_castps_si128(lo), (int)i, 3));
            _mm256_store_ps((float *)(void *)&refs[i], v8_join(lid, hi));
            loc->r.geom.lo = v_min(loc->r.geom.lo, lo);
            loc->r.geom.hi = v_max(loc->r.geom.hi, hi);
            v4 cc = ref_centroid_v(lo, hi);
            loc->r.cent.lo = v_min(loc->r.cent.lo, cc);
            loc->r.cent.hi = v_max(loc->r.cent.hi, cc);
#else
            float lo[3], hi[3];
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
            if (!fin && i < loc->bad) loc->bad = i;
            prim_ref *r = &refs[i];
            memcpy(r->lo, lo, sizeof r->lo);
            memcpy(r->hi, hi, sizeof r->hi);
            r->id = i;
            r->pad = 0;
            grow_ref(&loc->r.geom, &loc->r.cent, r);
#endif
        }
    }
    uint32_t first_bad = UINT32_MAX;
    box_empty(&root->geom);
    box_empty(&root->cent);
    for (int t = 0; t < threads; t++) {
        box_grow(&root->geom, &acc[t].r.geom);
        box_grow(&root->cent, &acc[t].r.cent);
        if (acc[t].bad < first_bad) first_bad = acc[t].bad;
    }
    root->begin = 0;
    root->end = n;
    *bad = first_bad;
    return first_bad == UINT32_MAX;
}

/* Bins of the root, parallel over fixed chunks (exact merge). */
/* Bins of the root; chunks are tasks, bins per thread (loc), merged
 * exactly. */
static void bin_root(const build_ctx *ctx, const range *r, node_bins *nb, bin_set *loc)
{
    uint32_t n = r->end - r->begin;
    binner_init(&nb->bn, n, &r->cent);
    bins_clear(&nb->bs, nb->bn.nb);
    for (int t = 0; t < ctx->threads; t++) bins_clear(&loc[t], nb->bn.nb);
    uint32_t nch = (n + PAR_CHUNK - 1) / PAR_CHUNK;
#pragma omp taskloop num_tasks(TASKLOOP_TASKS(ctx->threads)) if (ctx->threads > 1)
    for (uint32_t k = 0; k < nch; k++) {
        uint32_t cb = r->begin + k * PAR_CHUNK, ce = r->end - cb > PAR_CHUNK ? cb + PAR_CHUNK : r->end;
        bin_refs(&nb->bn, ctx->refs, cb, ce, &loc[thread_slot(ctx->threads)]);
    }
    for (int t = 0; t < ctx->threads; t++) bins_merge(&nb->bs, &loc[t], nb->bn.nb);
}

typedef struct build_run {
    build_ctx *ctx;
    const float *positions;
    const uint32_t *indices;
    uint32_t tri_count;
    refs_acc *acc;
    bin_set *loc;
    node_bins *root_bins;
    scratch **tws;
    int par;
    int ok;          /* out: 0 if a coordinate is not finite (index in bad) */
    uint32_t bad;
    uint32_t count;  /* out: node count (when !par) */
} build_run;

/* References, root bins, tree: run by one thread, or by the single thread
 * of the build's region spawning tasks. */
static void run_build(build_run *b)
{
    build_ctx *ctx = b->ctx;
    range root;
    b->ok = make_refs(ctx->refs, b->positions, b->indices, b->tri_count, b->acc, ctx->threads, &root, &b->bad);
    if (!b->ok) return;
    if (b->tri_count > SMALL_MAX) bin_root(ctx, &root, b->root_bins, b->loc);
    if (!b->par) {
        b->count = build_top(ctx, b->tws[0], &root, b->root_bins, 0, 0);
        return;
    }
    node_bins *rb = aligned_malloc(sizeof *rb);
    if (!rb) {
        ctx->nomem = 1;
        return;
    }
    *rb = *b->root_bins;
    top_task(ctx, b->tws, root, rb, 0, 0);
}

static rtp_status build_sah(const float *positions, const uint32_t *indices, uint32_t tri_count,
                            const rtp_build_options *opt, rtp_bvh *out, rtp_error *err)
{
    build_ctx ctx;
    memset(&ctx, 0, sizeof ctx);
    ctx.threads = rtp_accel_threads_(opt ? opt->threads : 0);
    uint32_t ml = opt && opt->max_leaf_size ? opt->max_leaf_size : RTP_BVH_DEFAULT_LEAF_SIZE;
    ctx.max_leaf = ml < RTP_BVH_MAX_LEAF_SIZE ? ml : RTP_BVH_MAX_LEAF_SIZE;
    /* A function of the triangle count only (never of threads): the top
     * splits in place over chunks, the rest through a scratch buffer, so
     * where the top ends shapes the leaf order. Few, large top nodes: each
     * costs parallel regions (barriers), which are slow when the cores are
     * shared; 16+ tasks balance 2-8 threads. */
    uint32_t tm = tri_count / 16;
    ctx.task_min = tm > TASK_MIN_FLOOR ? tm : TASK_MIN_FLOOR;
    ctx.scratch_refs = tri_count < ctx.task_min ? tri_count : ctx.task_min;
    int par = ctx.threads > 1 && tri_count >= ctx.task_min;

    size_t nslots = 2 * (size_t)tri_count - 1;
    ctx.refs = rtp_big_alloc((size_t)tri_count * sizeof *ctx.refs);
    ctx.order = rtp_big_alloc((size_t)tri_count * sizeof *ctx.order);
    ctx.nodes = rtp_big_alloc(nslots * sizeof *ctx.nodes);
    node_bins *root_bins = aligned_malloc(sizeof *root_bins);
    refs_acc *acc = aligned_malloc((size_t)ctx.threads * sizeof *acc);
    bin_set *loc = aligned_malloc((size_t)ctx.threads * sizeof *loc);
    scratch **tws = calloc((size_t)ctx.threads, sizeof *tws);
    if (tws) tws[0] = scratch_new(ctx.scratch_refs);
    if (par) {
        /* subtrees: at most one per top node plus one; top nodes hold at
         * least task_min references each and are at most 65 deep */
        ctx.block_cap = (RTP_BVH_MAX_DEPTH + 1) * (tri_count / ctx.task_min) + 2;
        ctx.blocks = malloc((size_t)ctx.block_cap * sizeof *ctx.blocks);
    }
    rtp_status st = RTP_OK;
    if (!ctx.refs || !ctx.order || !ctx.nodes || !root_bins || !acc || !loc || !tws || !tws[0] ||
        (par && !ctx.blocks)) {
        st = rtp_fail(err, RTP_ERR_NOMEM, "bvh build: out of memory for %u triangles", (unsigned)tri_count);
        goto done;
    }
    build_run run = {&ctx, positions, indices, tri_count, acc, loc, root_bins, tws, par, 1, 0, 0};
    if (ctx.threads == 1) {
        run_build(&run);
    } else {
        /* One parallel region for the whole build, everything in it tasks:
         * whoever is free takes the next chunk or subtree, and the build
         * waits for a descheduled thread only once, at the end. */
#pragma omp parallel num_threads(ctx.threads)
#pragma omp single
        run_build(&run);
    }
    if (!run.ok) {
        st = rtp_fail(err, RTP_ERR_INVALID, "bvh build: triangle %u has a non-finite vertex coordinate",
                      (unsigned)run.bad);
        goto done;
    }
    out->node_count = run.count;
    if (par && !ctx.nomem) {
        if (ctx.block_count > ctx.block_cap) ctx.nomem = 1; /* cannot happen (bound above) */
        else {
            qsort(ctx.blocks, ctx.block_count, sizeof *ctx.blocks, block_cmp);
            out->node_count = compact_blocks(ctx.nodes, (const uint32_t(*)[2])ctx.blocks, ctx.block_count);
        }
    }
    if (ctx.nomem) st = rtp_fail(err, RTP_ERR_NOMEM, "bvh build: out of memory");
done:
    if (tws)
        for (int t = 0; t < ctx.threads; t++) scratch_free(tws[t]);
    free(tws);
    free(loc);
    free(acc);
    free(ctx.blocks);
    free(root_bins);
    rtp_big_free(ctx.refs);
    if (st != RTP_OK) {
        rtp_big_free(ctx.nodes);
        rtp_big_free(ctx.order);
        memset(out, 0, sizeof *out);
        return st;
    }
    /* Not shrunk: the slots past node_count were never touched (or, with
     * huge pages, share pages with used ones), and a copy would pay the
     * first-touch cost again. */
    out->nodes = ctx.nodes;
    out->prim_order = ctx.order;
    out->prim_count = tri_count;
    return RTP_OK;
}

rtp_status rtp_bvh_build(const float *positions, uint32_t vertex_count, const uint32_t *indices,
                         uint32_t tri_count, const rtp_build_options *opt, rtp_bvh *out, rtp_error *err)
{
    if (!out) return rtp_fail(err, RTP_ERR_USAGE, "bvh build: NULL output");
    memset(out, 0, sizeof *out);
    rtp_status s =
        rtp_accel_check_input_(positions, vertex_count, indices, tri_count, rtp_accel_threads_(opt ? opt->threads : 0), err);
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
    rtp_big_free(bvh->nodes);
    rtp_big_free(bvh->prim_order);
    memset(bvh, 0, sizeof *bvh);
}
