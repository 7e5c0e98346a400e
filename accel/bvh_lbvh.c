/* bvh_lbvh.c - LBVH builder (Lauterbach et al. 2009; splits found as in
 * Karras 2012, "Thinking parallel III": the highest differing Morton bit).
 *
 *  1. 63-bit Morton codes of the triangle centroids (21 bits per axis,
 *     quantised against the centroid bounds per axis).
 *  2. Stable LSD radix sort of (code, index), 11-bit digits, fixed chunks:
 *     the order is the unique stable order, whatever the thread count.
 *     Equal codes therefore stay in index order. Passes whose digit is the
 *     same for every key are skipped.
 *  3. Topology top-down: a range [f, l] of sorted triangles splits where
 *     the highest bit differing between code[f] and code[l] flips (binary
 *     search); ranges of equal codes split at the middle, and so does every
 *     range once depth + ceil(log2 size) reaches RTP_BVH_MAX_DEPTH (the
 *     depth rule of bvh_build.c, same proof). Leaves hold ONE triangle, so
 *     a subtree over s triangles has exactly 2s - 1 nodes: the depth-first
 *     slot of every node follows from range sizes alone (left child p + 1,
 *     right child p + 2 * s_left), subtrees are written in parallel without
 *     compaction, and max_leaf_size is ignored.
 *  4. Boxes: leaves from their triangle, inner nodes by a reverse sweep over
 *     each task's contiguous slot range, then over the few top nodes.
 * Memory: 24 bytes per triangle for the sort (freed before the nodes are
 * written), 64 bytes per triangle of nodes, prim_order 4.
 */
#include "rtp_accel.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

rtp_status rtp_bvh_build_lbvh_(const float *positions, const uint32_t *indices, uint32_t tri_count,
                               const rtp_build_options *opt, rtp_bvh *out, rtp_error *err);
int rtp_accel_threads_(int requested); /* bvh_build.c */

#define LBVH_CHUNK 65536u
#define LBVH_DIGIT_BITS 11
#define LBVH_BUCKETS (1u << LBVH_DIGIT_BITS)
#define LBVH_MORTON_BITS 21
/* Below this many triangles every phase runs on one thread: parallel regions
 * cost barriers that stall when the cores are shared. (Any choice gives the
 * same tree.) */
#define LBVH_PAR_MIN 262144u

typedef struct lbvh_ctx {
    const float *pos;
    const uint32_t *idx;
    const uint64_t *code;
    const uint32_t *order;
    rtp_bvh_node *nodes;
    uint32_t task_min;
} lbvh_ctx;

typedef struct lbvh_task {
    uint32_t f, l, node, depth;
} lbvh_task;

static inline float fmin2(float a, float b) { return a < b ? a : b; }
static inline float fmax2(float a, float b) { return a > b ? a : b; }

static void tri_box(const float *pos, const uint32_t *idx, uint32_t t, float lo[3], float hi[3])
{
    const float *p0 = pos + 3 * (size_t)idx[3 * (size_t)t];
    const float *p1 = pos + 3 * (size_t)idx[3 * (size_t)t + 1];
    const float *p2 = pos + 3 * (size_t)idx[3 * (size_t)t + 2];
    for (int a = 0; a < 3; a++) {
        lo[a] = fmin2(fmin2(p0[a], p1[a]), p2[a]) + 0.0f; /* -0 -> +0, see bvh_build.c */
        hi[a] = fmax2(fmax2(p0[a], p1[a]), p2[a]) + 0.0f;
    }
}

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

static inline uint32_t quantise(float c, float lo, float scale)
{
    float f = (c - lo) * scale;
    const float top = (float)((1u << LBVH_MORTON_BITS) - 1);
    if (!(f > 0.0f)) return 0;
    if (f >= top) return (1u << LBVH_MORTON_BITS) - 1;
    return (uint32_t)f;
}

static inline int clz64(uint64_t x) { return x ? __builtin_clzll(x) : 64; }

/* Axis of the highest differing bit: x sits at bits 3k + 2, y 3k + 1, z 3k. */
static inline uint8_t bit_axis(uint64_t diff)
{
    int bit = 63 - clz64(diff);
    return (uint8_t)(2 - bit % 3);
}

static uint32_t ceil_log2(uint32_t p)
{
    uint32_t l = 0;
    while (l < 32 && ((uint64_t)1 << l) < p) l++;
    return l;
}

/* Last index of the left part of [f, l] (f < l), and the split axis. */
static uint32_t find_split(const uint64_t *code, uint32_t f, uint32_t l, uint32_t depth, uint8_t *axis)
{
    uint32_t s = l - f + 1;
    uint64_t a = code[f], b = code[l];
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
        if (ns < l && clz64(a ^ code[ns]) > common) split = ns;
    } while (step > 1);
    return split;
}

static void write_leaf(const lbvh_ctx *c, uint32_t k, uint32_t node)
{
    float lo[3], hi[3];
    tri_box(c->pos, c->idx, c->order[k], lo, hi);
    rtp_bvh_node *n = &c->nodes[node];
    memset(n, 0, sizeof *n);
    memcpy(n->bmin, lo, sizeof lo);
    memcpy(n->bmax, hi, sizeof hi);
    n->offset = k;
    n->count = 1;
}

static void write_inner(rtp_bvh_node *n, uint32_t right, uint8_t axis)
{
    memset(n, 0, sizeof *n);
    n->offset = right;
    n->axis = axis;
}

static void union_children(rtp_bvh_node *nodes, uint32_t i)
{
    const rtp_bvh_node *l = &nodes[i + 1], *r = &nodes[nodes[i].offset];
    for (int a = 0; a < 3; a++) {
        nodes[i].bmin[a] = fmin2(l->bmin[a], r->bmin[a]);
        nodes[i].bmax[a] = fmax2(l->bmax[a], r->bmax[a]);
    }
}

static void emit(const lbvh_ctx *c, uint32_t f, uint32_t l, uint32_t node, uint32_t depth)
{
    if (f == l) {
        write_leaf(c, f, node);
        return;
    }
    uint8_t axis;
    uint32_t sp = find_split(c->code, f, l, depth, &axis);
    uint32_t right = node + 2 * (sp - f + 1);
    write_inner(&c->nodes[node], right, axis);
    emit(c, f, sp, node + 1, depth + 1);
    emit(c, sp + 1, l, right, depth + 1);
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
    uint32_t sp = find_split(c->code, f, l, depth, &axis);
    uint32_t right = node + 2 * (sp - f + 1);
    write_inner(&c->nodes[node], right, axis);
    top[(*ntop)++] = node;
    return emit_top(c, f, sp, node + 1, depth + 1, top, ntop, tasks, ntask, cap) &&
           emit_top(c, sp + 1, l, right, depth + 1, top, ntop, tasks, ntask, cap);
}

/* Stable LSD radix sort of code[] carrying val[]; result in code/val. */
static int radix_sort(uint64_t *code, uint32_t *val, uint64_t *code2, uint32_t *val2, uint32_t n, int threads)
{
    uint32_t nch = (n + LBVH_CHUNK - 1) / LBVH_CHUNK;
    uint32_t *hist = malloc((size_t)nch * LBVH_BUCKETS * sizeof *hist);
    if (!hist) return 0;
    uint64_t *src = code, *dst = code2;
    uint32_t *vs = val, *vd = val2;
    for (int shift = 0; shift < 64; shift += LBVH_DIGIT_BITS) {
#pragma omp parallel for schedule(static) num_threads(threads) if (n >= LBVH_PAR_MIN)
        for (uint32_t ch = 0; ch < nch; ch++) {
            uint32_t *h = hist + (size_t)ch * LBVH_BUCKETS;
            memset(h, 0, LBVH_BUCKETS * sizeof *h);
            uint32_t b = ch * LBVH_CHUNK, e = n - b > LBVH_CHUNK ? b + LBVH_CHUNK : n;
            for (uint32_t i = b; i < e; i++) h[(src[i] >> shift) & (LBVH_BUCKETS - 1)]++;
        }
        /* Exclusive prefix over (digit, chunk); skip a pass that would not move anything. */
        uint32_t run = 0;
        int trivial = 0;
        for (uint32_t d = 0; d < LBVH_BUCKETS; d++) {
            uint32_t tot = 0;
            for (uint32_t ch = 0; ch < nch; ch++) {
                uint32_t *h = hist + (size_t)ch * LBVH_BUCKETS + d;
                uint32_t v = *h;
                *h = run;
                run += v;
                tot += v;
            }
            if (tot == n) trivial = 1;
        }
        if (trivial) continue;
#pragma omp parallel for schedule(static) num_threads(threads) if (n >= LBVH_PAR_MIN)
        for (uint32_t ch = 0; ch < nch; ch++) {
            uint32_t *h = hist + (size_t)ch * LBVH_BUCKETS;
            uint32_t b = ch * LBVH_CHUNK, e = n - b > LBVH_CHUNK ? b + LBVH_CHUNK : n;
            for (uint32_t i = b; i < e; i++) {
                uint32_t o = h[(src[i] >> shift) & (LBVH_BUCKETS - 1)]++;
                dst[o] = src[i];
                vd[o] = vs[i];
            }
        }
        uint64_t *t = src;
        src = dst;
        dst = t;
        uint32_t *tv = vs;
        vs = vd;
        vd = tv;
    }
    if (src != code) {
        memcpy(code, src, (size_t)n * sizeof *code);
        memcpy(val, vs, (size_t)n * sizeof *val);
    }
    free(hist);
    return 1;
}

rtp_status rtp_bvh_build_lbvh_(const float *positions, const uint32_t *indices, uint32_t tri_count,
                               const rtp_build_options *opt, rtp_bvh *out, rtp_error *err)
{
    int threads = rtp_accel_threads_(opt ? opt->threads : 0);
    uint32_t n = tri_count;
    /* Centroid bounds; refuse non-finite input like the SAH builder. */
    float clo[3] = {INFINITY, INFINITY, INFINITY}, chi[3] = {-INFINITY, -INFINITY, -INFINITY};
    uint32_t bad = UINT32_MAX;
#pragma omp parallel num_threads(threads) if (n >= LBVH_PAR_MIN)
    {
        float lo_[3] = {INFINITY, INFINITY, INFINITY}, hi_[3] = {-INFINITY, -INFINITY, -INFINITY};
        uint32_t lbad = UINT32_MAX;
#pragma omp for schedule(static)
        for (uint32_t t = 0; t < n; t++) {
            float lo[3], hi[3];
            tri_box(positions, indices, t, lo, hi);
            for (int v = 0; v < 3; v++) { /* min/max would swallow a NaN: test each vertex */
                const float *pv = positions + 3 * (size_t)indices[3 * (size_t)t + v];
                if (!isfinite(pv[0]) || !isfinite(pv[1]) || !isfinite(pv[2])) lbad = t < lbad ? t : lbad;
            }
            for (int a = 0; a < 3; a++) {
                float cc = (lo[a] + hi[a]) * 0.5f;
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
    if (bad != UINT32_MAX)
        return rtp_fail(err, RTP_ERR_INVALID, "bvh build: triangle %u has a non-finite vertex coordinate",
                        (unsigned)bad);
    float scale[3];
    for (int a = 0; a < 3; a++) {
        float ext = chi[a] - clo[a];
        float s = ext > 0.0f ? (float)(1u << LBVH_MORTON_BITS) / ext : 0.0f;
        scale[a] = isfinite(s) ? s : 0.0f;
    }
    uint64_t *code = malloc((size_t)n * 2 * sizeof *code);
    uint32_t *val = malloc((size_t)n * 2 * sizeof *val);
    if (!code || !val) {
        free(code);
        free(val);
        return rtp_fail(err, RTP_ERR_NOMEM, "bvh build: out of memory for %u triangles", (unsigned)n);
    }
#pragma omp parallel for schedule(static) num_threads(threads) if (n >= LBVH_PAR_MIN)
    for (uint32_t t = 0; t < n; t++) {
        float lo[3], hi[3];
        tri_box(positions, indices, t, lo, hi);
        uint64_t q[3];
        for (int a = 0; a < 3; a++) q[a] = quantise((lo[a] + hi[a]) * 0.5f, clo[a], scale[a]);
        code[t] = spread3(q[0]) << 2 | spread3(q[1]) << 1 | spread3(q[2]);
        val[t] = t;
    }
    if (!radix_sort(code, val, code + n, val + n, n, threads)) {
        free(code);
        free(val);
        return rtp_fail(err, RTP_ERR_NOMEM, "bvh build: out of memory");
    }
    /* Drop the sort's second halves. */
    uint64_t *c2 = realloc(code, (size_t)n * sizeof *code);
    if (c2) code = c2;
    uint32_t *v2 = realloc(val, (size_t)n * sizeof *val);
    if (v2) val = v2;

    uint32_t node_count = 2 * n - 1;
    rtp_bvh_node *nodes = malloc((size_t)node_count * sizeof *nodes);
    uint32_t tmin = n / 16 > 4096 ? n / 16 : 4096; /* a function of n only */
    uint32_t cap = 2 * (n / tmin + 1) * (RTP_BVH_MAX_DEPTH + 1);
    uint32_t *top = malloc((size_t)cap * sizeof *top);
    lbvh_task *tasks = malloc((size_t)cap * sizeof *tasks);
    if (!nodes || !top || !tasks) {
        free(nodes);
        free(top);
        free(tasks);
        free(code);
        free(val);
        return rtp_fail(err, RTP_ERR_NOMEM, "bvh build: out of memory for %u nodes", (unsigned)node_count);
    }
    lbvh_ctx c = {positions, indices, code, val, nodes, tmin};
    uint32_t ntop = 0, ntask = 0;
    int ok = emit_top(&c, 0, n - 1, 0, 0, top, &ntop, tasks, &ntask, cap);
    if (ok) {
#pragma omp parallel for schedule(dynamic, 1) num_threads(threads) if (n >= LBVH_PAR_MIN)
        for (uint32_t k = 0; k < ntask; k++) {
            const lbvh_task *t = &tasks[k];
            emit(&c, t->f, t->l, t->node, t->depth);
            uint32_t end = t->node + 2 * (t->l - t->f + 1) - 1;
            for (uint32_t i = end; i-- > t->node;)
                if (nodes[i].count == 0) union_children(nodes, i);
        }
        for (uint32_t k = ntop; k-- > 0;) union_children(nodes, top[k]);
    }
    free(top);
    free(tasks);
    free(code);
    if (!ok) { /* cannot happen: cap bounds the top tree */
        free(nodes);
        free(val);
        return rtp_fail(err, RTP_ERR_RUNTIME, "bvh build: LBVH top tree overflow");
    }
    out->nodes = nodes;
    out->node_count = node_count;
    out->prim_order = val;
    out->prim_count = n;
    return RTP_OK;
}
