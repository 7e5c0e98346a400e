/* bvh_lbvh.c - LBVH builder (Lauterbach et al. 2009; splits found as in
 * Karras 2012, "Thinking parallel III": the highest differing Morton bit).
 *
 *  1. Centroids and their bounds in one pass over the triangles (into the
 *     not yet written node array), then 63-bit Morton codes (21 bits per
 *     axis, quantised against the centroid bounds per axis; BMI2 pdep, or
 *     the shift-and-mask spread under RTPACK_NO_SIMD).
 *  2. Sort keys: the top 64 - b Morton bits above the triangle index in
 *     the low b = max(ceil(log2 n), 64 - LBVH_KEY_CODE_BITS) bits, so one
 *     64-bit array carries both. Stable radix sort over the code bits only:
 *     one MSD pass on the 8 highest differing bits over fixed chunks
 *     (per-chunk histograms, fixed prefix), then each bucket LSD-sorted in
 *     cache (a bucket too big for that gets an MSD pass of its own, on the
 *     bits that vary inside it). The order is the unique stable order,
 *     whatever the thread count; equal (truncated) codes stay in index
 *     order. The node array is the sort's scratch.
 *  3. Topology top-down on the truncated codes: a range [f, l] of sorted
 *     triangles splits where the highest bit differing between code[f] and
 *     code[l] flips (binary search); ranges of equal codes split at the
 *     middle, and so does every range once depth + ceil(log2 size) reaches
 *     RTP_BVH_MAX_DEPTH (the depth rule of bvh_build.c, same proof). Leaves
 *     hold ONE triangle, so a subtree over s triangles has exactly 2s - 1
 *     nodes: the depth-first slot of every node follows from range sizes
 *     alone (left child p + 1, right child p + 2 * s_left), subtrees are
 *     written in parallel without compaction, and max_leaf_size is ignored.
 *  4. Boxes: leaves from their triangle, inner nodes as each task's
 *     recursion returns, then the few top nodes by a reverse sweep.
 * Memory: 8 bytes per triangle of keys, 64 bytes per triangle of nodes
 * (also the scratch of steps 1-2), prim_order 4, all from rtp_big_alloc
 * (huge pages: with 4 KB pages the first touch of these 76 MB per million
 * triangles cost more than the build itself).
 */
#include "rtp_accel_internal.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>
#if defined(__BMI2__) && !defined(RTPACK_NO_SIMD)
#include <immintrin.h>
#define LBVH_PDEP 1
#endif

#define LBVH_CHUNK 65536u
/* msd_sort: the first digit's bits (256 buckets: few enough write streams
 * for the scatter, a few thousand keys per bucket at 1M), the digit bits of
 * the in-cache passes, the bucket size sorted in cache (larger ones, from
 * clustered input, get an MSD pass of their own), and the size below which
 * a bucket is insertion-sorted. */
#define LBVH_MSD_BITS 8
#define LBVH_BUCKET_DIGIT_BITS 10
#define LBVH_BUCKET_MAX 65536u
#define LBVH_INSERTION_MAX 32u
#define LBVH_MORTON_BITS 21
/* Morton bits kept in a sort key (fewer if the index needs more than 28):
 * 12 per axis (msd_sort: one 8-bit pass, then in-cache passes of at most
 * 10 bits). Measured on spheres, soups and the wide-range test mesh, 44
 * bits gave the same SAH cost within 0.01%. */
#define LBVH_KEY_CODE_BITS 36
/* Below this many triangles every phase runs on one thread: parallel regions
 * cost barriers that stall when the cores are shared. (Any choice gives the
 * same tree.) */
#define LBVH_PAR_MIN 262144u
#define LBVH_AHEAD 16u /* leaves */

typedef struct lbvh_ctx {
    const float *pos;
    const uint32_t *idx;
    const uint64_t *key;
    uint64_t cmask; /* code bits of a key */
    uint32_t *order;
    rtp_bvh_node *nodes;
    uint32_t task_min;
    uint32_t n;
} lbvh_ctx;

typedef struct lbvh_task {
    uint32_t f, l, node, depth;
} lbvh_task;

static inline float fmin2(float a, float b) { return a < b ? a : b; }
static inline float fmax2(float a, float b) { return a > b ? a : b; }

static inline void tri_box(const float *pos, const uint32_t *idx, uint32_t t, float lo[3], float hi[3])
{
    const float *p0 = pos + 3 * (size_t)idx[3 * (size_t)t];
    const float *p1 = pos + 3 * (size_t)idx[3 * (size_t)t + 1];
    const float *p2 = pos + 3 * (size_t)idx[3 * (size_t)t + 2];
    for (int a = 0; a < 3; a++) {
        lo[a] = fmin2(fmin2(p0[a], p1[a]), p2[a]) + 0.0f; /* -0 -> +0, see bvh_build.c */
        hi[a] = fmax2(fmax2(p0[a], p1[a]), p2[a]) + 0.0f;
    }
}


#ifndef LBVH_PDEP
/* Spreads the low 21 bits of v to every third bit. */
static inline uint64_t spread3(uint64_t v)
{
    v &= 0x1FFFFFu;
    v = (v | v << 32) & 0x1F00000000FFFFull;
    v = (v | v << 16) & 0x1F0000FF0000FFull;
    v = (v | v << 8) & 0x100F00F00F00F00Full;
    v = (v | v << 4) & 0x10C30C30C30C30C3ull;
    v = (v | v << 2) & 0x1249249249249249ull;
    return v;
}
#endif

/* x at bits 3k + 2, y at 3k + 1, z at 3k. */
static inline uint64_t morton3(uint32_t x, uint32_t y, uint32_t z)
{
#ifdef LBVH_PDEP
    return _pdep_u64(x, 0x4924924924924924ull) | _pdep_u64(y, 0x2492492492492492ull) |
           _pdep_u64(z, 0x1249249249249249ull);
#else
    return spread3(x) << 2 | spread3(y) << 1 | spread3(z);
#endif
}

static inline uint32_t quantise(float c, float lo, float scale)
{
    float f = (c - lo) * scale;
    const float top = (float)((1u << LBVH_MORTON_BITS) - 1);
    if (!(f > 0.0f)) return 0;
    if (f >= top) return (1u << LBVH_MORTON_BITS) - 1;
    return (uint32_t)f;
}

static inline int clz64(uint64_t x) { return x ? __builtin_clzll(x) : 64; }

/* Axis of the highest differing key bit: key bit j holds Morton bit j - 1. */
static inline uint8_t bit_axis(uint64_t diff)
{
    int bit = 63 - clz64(diff) - 1;
    return (uint8_t)(2 - bit % 3);
}

static inline uint32_t ceil_log2(uint32_t p) { return p <= 1 ? 0 : 32u - (uint32_t)__builtin_clz(p - 1); }

/* Last index of the left part of [f, l] (f < l), and the split axis. */
static uint32_t find_split(const lbvh_ctx *c, uint32_t f, uint32_t l, uint32_t depth, uint8_t *axis)
{
    const uint64_t *key = c->key, m = c->cmask;
    uint32_t s = l - f + 1;
    uint64_t a = key[f] & m, b = key[l] & m;
    if (a == b || depth + ceil_log2(s) >= RTP_BVH_MAX_DEPTH) {
        *axis = a == b ? 0 : bit_axis(a ^ b);
        return f + (s + 1) / 2 - 1; /* left gets ceil(s / 2) */
    }
    int common = clz64(a ^ b);
    *axis = bit_axis(a ^ b);
    uint32_t split = f, step = l - f;
    do {
        step = (step + 1) >> 1;
        uint32_t ns = split + step;
        uint32_t nc = ns < l ? ns : l; /* key[l] never qualifies */
        split = clz64((a ^ key[nc]) & m) > common ? nc : split;
    } while (step > 1);
    return split;
}

/* Writes the subtree of [f, l] at slot node, boxes included. */
static void emit(const lbvh_ctx *c, uint32_t f, uint32_t l, uint32_t node, uint32_t depth, float lo[3],
                 float hi[3])
{
    rtp_bvh_node *n = &c->nodes[node];
    if (f == l) {
        /* Leaves come in order f, f + 1, ...: fetch the triangles of later
         * leaves ahead (indices 2 * LBVH_AHEAD on, vertices LBVH_AHEAD on). */
        if (f + 2 * LBVH_AHEAD < c->n)
            __builtin_prefetch(c->idx + 3 * (size_t)(c->key[f + 2 * LBVH_AHEAD] & ~c->cmask));
        if (f + LBVH_AHEAD < c->n) {
            const uint32_t *v = c->idx + 3 * (size_t)(c->key[f + LBVH_AHEAD] & ~c->cmask);
            __builtin_prefetch(c->pos + 3 * (size_t)v[0]);
            __builtin_prefetch(c->pos + 3 * (size_t)v[1]);
            __builtin_prefetch(c->pos + 3 * (size_t)v[2]);
        }
        uint32_t t = (uint32_t)(c->key[f] & ~c->cmask);
        c->order[f] = t;
        tri_box(c->pos, c->idx, t, lo, hi);
        *n = (rtp_bvh_node){{lo[0], lo[1], lo[2]}, f, {hi[0], hi[1], hi[2]}, 1, 0, 0};
        return;
    }
    uint8_t axis;
    uint32_t sp = find_split(c, f, l, depth, &axis);
    uint32_t right = node + 2 * (sp - f + 1);
    float rlo[3], rhi[3];
    emit(c, f, sp, node + 1, depth + 1, lo, hi);
    emit(c, sp + 1, l, right, depth + 1, rlo, rhi);
    for (int a = 0; a < 3; a++) { /* the arithmetic of union_children */
        lo[a] = fmin2(lo[a], rlo[a]);
        hi[a] = fmax2(hi[a], rhi[a]);
    }
    *n = (rtp_bvh_node){{lo[0], lo[1], lo[2]}, right, {hi[0], hi[1], hi[2]}, 0, axis, 0};
}

static void write_inner(rtp_bvh_node *n, uint32_t right, uint8_t axis)
{
    *n = (rtp_bvh_node){{0, 0, 0}, right, {0, 0, 0}, 0, axis, 0};
}

static inline void union_children(rtp_bvh_node *nodes, uint32_t i)
{
    const rtp_bvh_node *l = &nodes[i + 1], *r = &nodes[nodes[i].offset];
    for (int a = 0; a < 3; a++) {
        nodes[i].bmin[a] = fmin2(l->bmin[a], r->bmin[a]);
        nodes[i].bmax[a] = fmax2(l->bmax[a], r->bmax[a]);
    }
}

/* Top nodes (ranges of task_min or more) in pre-order, tasks below them. */
static int emit_top(const lbvh_ctx *c, uint32_t f, uint32_t l, uint32_t node, uint32_t depth, uint32_t *top,
                    uint32_t *ntop, lbvh_task *tasks, uint32_t *ntask, uint32_t cap)
{
    if (l - f + 1 < c->task_min || f == l) {
        if (*ntask == cap) return 0;
        tasks[(*ntask)++] = (lbvh_task){f, l, node, depth};
        return 1;
    }
    if (*ntop == cap) return 0;
    uint8_t axis;
    uint32_t sp = find_split(c, f, l, depth, &axis);
    uint32_t right = node + 2 * (sp - f + 1);
    write_inner(&c->nodes[node], right, axis);
    top[(*ntop)++] = node;
    return emit_top(c, f, sp, node + 1, depth + 1, top, ntop, tasks, ntask, cap) &&
           emit_top(c, sp + 1, l, right, depth + 1, top, ntop, tasks, ntask, cap);
}

/* Stable LSD sort of a (cache-sized) bucket on bits [lo_bit, hi_bit) of
 * its keys, from a, with b as scratch (both of n keys); returns which of
 * the two holds the result. */
static uint64_t *bucket_sort(uint64_t *a, uint64_t *b, uint32_t n, int lo_bit, int hi_bit)
{
    if (n < 2 || hi_bit <= lo_bit) return a;
    const uint64_t m = (hi_bit >= 64 ? ~(uint64_t)0 : ((uint64_t)1 << hi_bit) - 1) & ~(((uint64_t)1 << lo_bit) - 1);
    if (n <= LBVH_INSERTION_MAX) { /* stable insertion sort on the masked bits */
        for (uint32_t i = 1; i < n; i++) {
            uint64_t k = a[i];
            uint32_t j = i;
            while (j > 0 && (a[j - 1] & m) > (k & m)) {
                a[j] = a[j - 1];
                j--;
            }
            a[j] = k;
        }
        return a;
    }
    int cb = hi_bit - lo_bit;
    int passes = (cb + LBVH_BUCKET_DIGIT_BITS - 1) / LBVH_BUCKET_DIGIT_BITS;
    int dbits = (cb + passes - 1) / passes;
    uint32_t buckets = 1u << dbits, dmask = buckets - 1;
    uint32_t h[1u << LBVH_BUCKET_DIGIT_BITS];
    uint64_t *src = a, *dst = b;
    for (int p = 0; p < passes; p++) {
        int shift = lo_bit + p * dbits;
        memset(h, 0, buckets * sizeof *h);
        for (uint32_t i = 0; i < n; i++) h[(src[i] >> shift) & dmask]++;
        uint32_t run = 0;
        int trivial = 0;
        for (uint32_t d = 0; d < buckets; d++) {
            uint32_t v = h[d];
            trivial |= v == n;
            h[d] = run;
            run += v;
        }
        if (trivial) continue;
        for (uint32_t i = 0; i < n; i++) {
            uint64_t k = src[i];
            dst[h[(k >> shift) & dmask]++] = k;
        }
        uint64_t *t = src;
        src = dst;
        dst = t;
    }
    return src;
}

/* The unique stable order of key[] on bits [lo_bit, 64) (the keys are
 * distinct anyway: their low bits are the index), in place, tmp as scratch,
 * with few passes over memory: one most-significant-digit pass
 * (LBVH_MSD_BITS below the highest bit that differs between keys,
 * `varying`) over fixed chunks into tmp, then every bucket, a few thousand
 * keys, sorted in cache by bucket_sort in parallel and written back to key.
 * A bucket too big for that (clustered input) is copied back and sorted the
 * same way on the bits that vary inside it, which lie below this pass's
 * digit: each level takes at least one bit. */
static int msd_sort(uint64_t *key, uint64_t *tmp, uint32_t n, int lo_bit, uint64_t varying, int threads)
{
    varying &= ~(((uint64_t)1 << lo_bit) - 1);
    if (!varying) return 1; /* one code: index order is the order */
    int top = 64 - clz64(varying);
    int dbits = top - lo_bit < LBVH_MSD_BITS ? top - lo_bit : LBVH_MSD_BITS;
    int shift = top - dbits;
    uint32_t buckets = 1u << dbits, dmask = buckets - 1;
    uint32_t nch = (n + LBVH_CHUNK - 1) / LBVH_CHUNK;
    uint32_t *hist = malloc(((size_t)nch + 1) * buckets * sizeof *hist);
    if (!hist) return 0;
    uint32_t *start = hist + (size_t)nch * buckets; /* first key of each bucket */
#pragma omp parallel for schedule(dynamic, 1) num_threads(threads) if (n >= LBVH_PAR_MIN)
    for (uint32_t ch = 0; ch < nch; ch++) {
        uint32_t *h = hist + (size_t)ch * buckets;
        memset(h, 0, buckets * sizeof *h);
        uint32_t b = ch * LBVH_CHUNK, e = n - b > LBVH_CHUNK ? b + LBVH_CHUNK : n;
        for (uint32_t i = b; i < e; i++) h[(key[i] >> shift) & dmask]++;
    }
    uint32_t run = 0;
    for (uint32_t d = 0; d < buckets; d++) {
        start[d] = run;
        for (uint32_t ch = 0; ch < nch; ch++) {
            uint32_t *h = hist + (size_t)ch * buckets + d;
            uint32_t v = *h;
            *h = run;
            run += v;
        }
    }
#pragma omp parallel for schedule(dynamic, 1) num_threads(threads) if (n >= LBVH_PAR_MIN)
    for (uint32_t ch = 0; ch < nch; ch++) {
        uint32_t *h = hist + (size_t)ch * buckets;
        uint32_t b = ch * LBVH_CHUNK, e = n - b > LBVH_CHUNK ? b + LBVH_CHUNK : n;
        for (uint32_t i = b; i < e; i++) {
            uint64_t k = key[i];
            tmp[h[(k >> shift) & dmask]++] = k;
        }
    }
#pragma omp parallel for schedule(dynamic, 4) num_threads(threads) if (n >= LBVH_PAR_MIN)
    for (uint32_t d = 0; d < buckets; d++) {
        uint32_t b = start[d], e = d + 1 < buckets ? start[d + 1] : n;
        if (e - b > LBVH_BUCKET_MAX) continue;
        if (bucket_sort(tmp + b, key + b, e - b, lo_bit, shift) == tmp + b)
            memcpy(key + b, tmp + b, (size_t)(e - b) * sizeof *key);
    }
    int ok = 1;
    for (uint32_t d = 0; d < buckets && ok; d++) {
        uint32_t b = start[d], e = d + 1 < buckets ? start[d + 1] : n;
        if (e - b <= LBVH_BUCKET_MAX) continue;
        uint64_t kand = ~(uint64_t)0, kor = 0;
        for (uint32_t i = b; i < e; i++) {
            key[i] = tmp[i];
            kand &= tmp[i];
            kor |= tmp[i];
        }
        ok = msd_sort(key + b, tmp + b, e - b, lo_bit, kand ^ kor, threads);
    }
    free(hist);
    return ok;
}

rtp_status rtp_bvh_build_lbvh_(const float *positions, const uint32_t *indices, uint32_t tri_count,
                               const rtp_build_options *opt, rtp_bvh *out, rtp_error *err)
{
    int threads = rtp_accel_threads_(opt ? opt->threads : 0);
    uint32_t n = tri_count;
    uint32_t node_count = 2 * n - 1;
    uint32_t tmin = n / 16 > 4096 ? n / 16 : 4096; /* a function of n only */
    uint32_t cap = 2 * (n / tmin + 1) * (RTP_BVH_MAX_DEPTH + 1);
    rtp_bvh_node *nodes = rtp_big_alloc((size_t)node_count * sizeof *nodes);
    uint64_t *key = rtp_big_alloc((size_t)n * sizeof *key);
    uint32_t *order = rtp_big_alloc((size_t)n * sizeof *order);
    uint32_t *top = malloc((size_t)cap * sizeof *top);
    lbvh_task *tasks = malloc((size_t)cap * sizeof *tasks);
    if (!nodes || !key || !order || !top || !tasks) {
        rtp_big_free(nodes);
        rtp_big_free(key);
        rtp_big_free(order);
        free(top);
        free(tasks);
        return rtp_fail(err, RTP_ERR_NOMEM, "bvh build: out of memory for %u triangles", (unsigned)n);
    }
    /* Centroids (12 bytes each, inside the 64 per triangle of nodes) and
     * their bounds; refuse non-finite input like the SAH builder. */
    float *cent = (float *)(void *)nodes;
    float clo[3] = {INFINITY, INFINITY, INFINITY}, chi[3] = {-INFINITY, -INFINITY, -INFINITY};
    uint32_t bad = UINT32_MAX;
#pragma omp parallel num_threads(threads) if (n >= LBVH_PAR_MIN)
    {
        float lo_[3] = {INFINITY, INFINITY, INFINITY}, hi_[3] = {-INFINITY, -INFINITY, -INFINITY};
        uint32_t lbad = UINT32_MAX;
#pragma omp for schedule(dynamic, 16384)
        for (uint32_t t = 0; t < n; t++) {
            const float *p0 = positions + 3 * (size_t)indices[3 * (size_t)t];
            const float *p1 = positions + 3 * (size_t)indices[3 * (size_t)t + 1];
            const float *p2 = positions + 3 * (size_t)indices[3 * (size_t)t + 2];
            /* min/max would swallow a NaN: test each coordinate */
            int fin = 1;
            for (int a = 0; a < 3; a++) fin &= isfinite(p0[a]) & isfinite(p1[a]) & isfinite(p2[a]);
            if (!fin) lbad = t < lbad ? t : lbad;
            for (int a = 0; a < 3; a++) {
                float lo = fmin2(fmin2(p0[a], p1[a]), p2[a]) + 0.0f;
                float hi = fmax2(fmax2(p0[a], p1[a]), p2[a]) + 0.0f;
                float cc = (lo + hi) * 0.5f;
                cent[3 * (size_t)t + a] = cc;
                lo_[a] = fmin2(lo_[a], cc);
                hi_[a] = fmax2(hi_[a], cc);
            }
        }
#pragma omp critical(rtp_lbvh_bounds)
        {
            for (int a = 0; a < 3; a++) {
                clo[a] = fmin2(clo[a], lo_[a]);
                chi[a] = fmax2(chi[a], hi_[a]);
            }
            if (lbad < bad) bad = lbad;
        }
    }
    if (bad != UINT32_MAX) {
        rtp_big_free(nodes);
        rtp_big_free(key);
        rtp_big_free(order);
        free(top);
        free(tasks);
        return rtp_fail(err, RTP_ERR_INVALID, "bvh build: triangle %u has a non-finite vertex coordinate",
                        (unsigned)bad);
    }
    float scale[3];
    for (int a = 0; a < 3; a++) {
        float ext = chi[a] - clo[a];
        float s = ext > 0.0f ? (float)(1u << LBVH_MORTON_BITS) / ext : 0.0f;
        scale[a] = isfinite(s) ? s : 0.0f;
    }
    int ibits = (int)ceil_log2(n);
    if (ibits < 64 - LBVH_KEY_CODE_BITS) ibits = 64 - LBVH_KEY_CODE_BITS;
    int cshift = 63 - (64 - ibits); /* Morton bits dropped */
    uint64_t imask = ((uint64_t)1 << ibits) - 1;
    uint64_t kand = ~(uint64_t)0, kor = 0; /* bits that differ between keys: kand ^ kor */
#pragma omp parallel for schedule(dynamic, 16384) num_threads(threads) if (n >= LBVH_PAR_MIN) \
    reduction(&: kand) reduction(|: kor)
    for (uint32_t t = 0; t < n; t++) {
        const float *cc = cent + 3 * (size_t)t;
        uint64_t m = morton3(quantise(cc[0], clo[0], scale[0]), quantise(cc[1], clo[1], scale[1]),
                             quantise(cc[2], clo[2], scale[2]));
        uint64_t k = (m >> cshift) << ibits | t;
        key[t] = k;
        kand &= k;
        kor |= k;
    }
    if (!msd_sort(key, (uint64_t *)(void *)nodes, n, ibits, kand ^ kor, threads)) {
        rtp_big_free(nodes);
        rtp_big_free(key);
        rtp_big_free(order);
        free(top);
        free(tasks);
        return rtp_fail(err, RTP_ERR_NOMEM, "bvh build: out of memory");
    }

    lbvh_ctx c = {positions, indices, key, ~imask, order, nodes, tmin, n};
    uint32_t ntop = 0, ntask = 0;
    int ok = emit_top(&c, 0, n - 1, 0, 0, top, &ntop, tasks, &ntask, cap);
    if (ok) {
#pragma omp parallel for schedule(dynamic, 1) num_threads(threads) if (n >= LBVH_PAR_MIN)
        for (uint32_t k = 0; k < ntask; k++) {
            const lbvh_task *t = &tasks[k];
            float lo[3], hi[3];
            emit(&c, t->f, t->l, t->node, t->depth, lo, hi);
        }
        for (uint32_t k = ntop; k-- > 0;) union_children(nodes, top[k]);
    }
    free(top);
    free(tasks);
    rtp_big_free(key);
    if (!ok) { /* cannot happen: cap bounds the top tree */
        rtp_big_free(nodes);
        rtp_big_free(order);
        return rtp_fail(err, RTP_ERR_RUNTIME, "bvh build: LBVH top tree overflow");
    }
    out->nodes = nodes;
    out->node_count = node_count;
    out->prim_order = order;
    out->prim_count = n;
    return RTP_OK;
}
