/* bvh_wide.c - BVH2 -> BVH8 collapse with quantized child boxes and
 * leaf triangles copied into SoA blocks, and the wide single-ray traversal
 * (rtp_wide.h documents the node, the encoding and the blocks).
 *
 * Traversal: one node = eight child slab tests on eight AVX2 lanes. Child
 * bounds are read from the float nodes (rtp_wide.fnodes), decoded at build
 * time with the encoder's fmaf (q * scale + origin), so a node costs no
 * widening or conversions; the slab test is the BVH2's (rtp_slab: (b - o) * inv, far
 * distance widened by 1 + 2 gamma(3), here taken into the reciprocal:
 * node_test says why that is as conservative; NaN-keeping max/min with the
 * accumulator as the second operand of max_ps/min_ps, which is the operand
 * returned on NaN). Closest hit: hit children go on the stack sorted by entry distance,
 * closest on top; an entry beyond the closest hit so far is dropped on pop.
 * Any hit: no order and no distances (nothing is culled before the ray
 * ends); a node's leaf children are tested at once, since each may end the
 * ray, and only its inner children go on the stack.
 *
 * Leaves: up to eight triangles of a block at once (rtp_wide_block.h, also
 * used lane by lane by the large-packet kernel), lane by lane the very
 * operations of rtp_tri_test (separate mul/sub intrinsics, and ISO C11
 * builds do not contract them into FMAs). Lanes where an edge function is
 * exactly zero take the scalar rtp_tri_test instead, so its double-precision
 * fallback decides them, and every hit lane goes through rtp_hit_better.
 * The closest hit over a set of triangles with ties to the smaller index
 * does not depend on the order they are tested in, which is why testing a
 * block at once, and testing a merged leaf's triangles that the BVH2 keeps
 * in two leaves, gives the BVH2's answer bit for bit. */
#include "rtp_accel_internal.h"
#include "rtp_wide.h"
#include "rtp_wide_block.h" /* WIDE_AVX2, the block test */

#include <stdlib.h>
#include <string.h>

/* Child i's box: the encoder's (and the format's) decoding expression. */
static void decode(const rtp_wide_node *n, int i, float lo[3], float hi[3])
{
    for (int k = 0; k < 3; k++) {
        lo[k] = fmaf((float)n->qlo[k][i], n->scale[k], n->origin[k]);
        hi[k] = fmaf((float)n->qhi[k][i], n->scale[k], n->origin[k]);
    }
}

/* n with its boxes decoded (rtp_wide_fnode). */
static void decode_node(const rtp_wide_node *n, rtp_wide_fnode *f)
{
    memset(f, 0, sizeof *f);
    for (int i = 0; i < RTP_WIDE_WIDTH; i++) {
        float lo[3], hi[3];
        decode(n, i, lo, hi);
        for (int k = 0; k < 3; k++) {
            f->lo[k][i] = i < n->nchild ? lo[k] : INFINITY;
            f->hi[k][i] = i < n->nchild ? hi[k] : -INFINITY;
        }
        if (i < n->nchild) f->child[i] = n->child[i], f->count[i] = n->count[i];
        if (i < n->nchild && n->count[i]) f->leaves |= (uint8_t)(1u << i);
    }
    f->nchild = n->nchild;
}

/* ---------------------------------------------------------------- build
 *
 * First the BVH2's subtree sizes, saturated at RTP_WIDE_BLOCK + 1 (one
 * byte per node: a wide leaf child is a subtree of at most one block),
 * swept bottom-up in parallel over subtrees. Then two passes, both parallel
 * over subtrees (OpenMP), giving the serial depth-first layout bit for bit
 * whatever the thread count:
 *  1. the top WIDE_TOP_LEVELS wide levels are collapsed serially; below
 *     them, each remaining subtree (a "frontier" root) only counts its wide
 *     nodes and the end of its triangle range;
 *  2. the counts place every subtree in the depth-first array (a node, then
 *     its inner children's subtrees in slot order), and every subtree is
 *     collapsed again, now writing its nodes, float nodes and blocks in
 *     place. Collapsing twice is cheaper than a buffer per subtree and a
 *     copy (each new page of those costs a fault). */

#define RTP_WIDE_PARALLEL_NODES (1u << 18) /* BVH2 nodes from which the collapse uses threads */
#define WIDE_TOP_LEVELS 3 /* up to 1 + 8 + 64 serial nodes and 512 subtrees */
#define WIDE_TOP_MAX 73
#define WIDE_FRONTIER_MAX 512

typedef struct wctx {
    const rtp_bvh_node *b;
    uint32_t node_count;
    const float *pos;
    const uint32_t *idx;
    uint8_t *sat; /* subtree sizes (sizes) */
    float *tris;  /* pass 2 */
    rtp_wide_node *w;
    rtp_wide_fnode *f;
} wctx;

/* One wide node's slots (BVH2 nodes); leaf slots with their triangles
 * [first, first + cnt), inner slots with cnt 0. */
typedef struct wsel {
    uint32_t slot[RTP_WIDE_WIDTH], first[RTP_WIDE_WIDTH], cnt[RTP_WIDE_WIDTH];
    int m;
} wsel;

static double half_area(const rtp_bvh_node *n)
{
    double e0 = (double)n->bmax[0] - n->bmin[0], e1 = (double)n->bmax[1] - n->bmin[1],
           e2 = (double)n->bmax[2] - n->bmin[2];
    return e0 * e1 + e1 * e2 + e2 * e0;
}

/* An inner node whose children break the depth-first layout. */
static int bad_inner(const wctx *c, uint32_t n)
{
    const uint32_t o = c->b[n].offset;
    return o <= n + 1 || o >= c->node_count || n + 1 >= c->node_count;
}

/* A BVH2 node becomes a wide leaf child when it is a leaf or its whole
 * subtree fits one triangle block: one block test is about the cost of one
 * node test, so the inner nodes below it would only add work. Returns 1
 * with its triangle range (subtrees are contiguous in leaf order and the
 * first child of node x is x + 1, so the range starts at the first leaf at
 * or after n), 0 for an inner child. */
static int leaf_range(const wctx *c, uint32_t n, uint32_t *first, uint32_t *count)
{
    const rtp_bvh_node *b = c->b;
    if (!b[n].count && c->sat[n] > RTP_WIDE_BLOCK) return 0;
    uint32_t x = n;
    while (!b[x].count) x++; /* at most RTP_WIDE_BLOCK - 1 steps (sizes_range checked them) */
    *first = b[x].offset;
    *count = b[n].count ? b[n].count : c->sat[n];
    return 1;
}

/* Subtree sizes saturated at RTP_WIDE_BLOCK + 1 (all leaf_range needs),
 * one byte per BVH2 node, swept bottom-up over the subtree occupying
 * [lo, hi): every child index must lie in it, which also keeps two
 * threads' subtrees apart, and every leaf must hold at most
 * RTP_MAX_LEAF_SIZE triangles. 0 for a malformed tree. */
static int sizes_range(const wctx *c, uint32_t lo, uint32_t hi)
{
    for (uint32_t n = hi; n-- > lo;) {
        const rtp_bvh_node *b = &c->b[n];
        uint32_t s;
        if (b->count) {
            /* A wide leaf child keeps its count in a byte (rtp_wide_node):
             * a larger leaf would wrap (256 reads as an inner child, 12,160
             * as 128 triangles), so it is refused here, where every
             * reachable node passes once. */
            if (b->count > RTP_MAX_LEAF_SIZE) return 0;
            s = b->count;
        } else {
            if (b->offset <= n + 1 || b->offset >= hi || n + 1 >= hi) return 0;
            s = (uint32_t)c->sat[n + 1] + c->sat[b->offset];
        }
        c->sat[n] = (uint8_t)(s > RTP_WIDE_BLOCK ? RTP_WIDE_BLOCK + 1 : s);
    }
    return 1;
}

/* The sweep's split: the BVH2's top WIDE_SIZE_LEVELS levels serially, the
 * subtrees below them (contiguous node ranges, in depth-first order) in
 * parallel. */
#define WIDE_SIZE_LEVELS 6
typedef struct wsplit {
    uint32_t lo[1 << WIDE_SIZE_LEVELS], hi[1 << WIDE_SIZE_LEVELS], top[1 << WIDE_SIZE_LEVELS];
    int nr, nt;
} wsplit;

static int split_sizes(const wctx *c, wsplit *sp, uint32_t n, int level)
{
    const rtp_bvh_node *b = c->b;
    if (b[n].count || level == WIDE_SIZE_LEVELS) {
        uint32_t x = n; /* the subtree ends with its last leaf, down the second children */
        while (!b[x].count) {
            if (bad_inner(c, x)) return 0;
            x = b[x].offset;
        }
        if (sp->nr && n < sp->hi[sp->nr - 1]) return 0; /* ranges overlap */
        sp->lo[sp->nr] = n, sp->hi[sp->nr] = x + 1, sp->nr++;
        return 1;
    }
    if (bad_inner(c, n)) return 0;
    sp->top[sp->nt++] = n;
    return split_sizes(c, sp, n + 1, level + 1) && split_sizes(c, sp, b[n].offset, level + 1);
}

/* All of sat (threads: par); 0 for a malformed tree. */
static int sizes(const wctx *c, int par)
{
    wsplit sp;
    sp.nr = sp.nt = 0;
    if (!split_sizes(c, &sp, 0, 0)) return 0;
    int bad = 0;
#pragma omp parallel for schedule(dynamic, 1) reduction(| : bad) if (par)
    for (int i = 0; i < sp.nr; i++) bad |= !sizes_range(c, sp.lo[i], sp.hi[i]);
    for (int t = sp.nt; t-- > 0;) { /* children before parents: they have larger indices */
        const uint32_t n = sp.top[t], s = (uint32_t)c->sat[n + 1] + c->sat[c->b[n].offset];
        c->sat[n] = (uint8_t)(s > RTP_WIDE_BLOCK ? RTP_WIDE_BLOCK + 1 : s);
    }
    return !bad;
}

/* Adds BVH2 node n as slot i (its area: inner slots only). */
static void put_slot(const wctx *c, wsel *s, double *area, int i, uint32_t n)
{
    s->slot[i] = n;
    if (!leaf_range(c, n, &s->first[i], &s->cnt[i])) {
        /* An inner slot is likely split next; its second child is far away
         * in the array (the first is the next node). */
        const uint32_t o = c->b[n].offset;
        __builtin_prefetch(&c->b[o]), __builtin_prefetch(&c->sat[o]);
        s->cnt[i] = 0, area[i] = half_area(&c->b[n]);
    }
}

/* The slots of the wide node made from BVH2 node n: starting from its two
 * children, the inner slot of largest surface area (the first of equal
 * ones) is replaced by its two children until eight slots are used or only
 * leaves remain. Only ever called on nodes reachable from the root, whose
 * child indices sizes() has checked: a selection cannot fail. */
static void select_slots(const wctx *c, uint32_t n, wsel *s)
{
    double area[RTP_WIDE_WIDTH];
    s->m = 1;
    put_slot(c, s, area, 0, n);
    if (s->cnt[0]) return; /* the root alone is a leaf */
    put_slot(c, s, area, 0, n + 1);
    put_slot(c, s, area, 1, c->b[n].offset);
    s->m = 2;
    while (s->m < RTP_WIDE_WIDTH) {
        int best = -1;
        double best_a = -1;
        for (int i = 0; i < s->m; i++)
            if (!s->cnt[i] && area[i] > best_a) best_a = area[i], best = i;
        if (best < 0) break;
        const uint32_t x = s->slot[best];
        put_slot(c, s, area, best, x + 1);
        put_slot(c, s, area, s->m, c->b[x].offset);
        s->m++;
    }
}

/* Finds the smallest power-of-two scale for which every child's bounds
 * round outward into 0..255 and decode (fmaf) to a box containing the
 * original. Returns 0 only for non-finite input, refused before any of it
 * is converted to an integer. Dividing by s is multiplying by 1 / s: both
 * powers of two, so the double product is exact. */
static int quantize_axis(float origin, float top, const float *clo, const float *chi, int m, float *scale,
                         uint8_t *qlo, uint8_t *qhi)
{
    for (int i = 0; i < m; i++) /* origin and top are their min and max */
        if (!isfinite(clo[i]) || !isfinite(chi[i])) return 0;
    const double ext = (double)top - origin;
    int e = -126;
    if (ext > 0) {
        e = (int)ceil(log2(ext / 255.0));
        if (e < -126) e = -126;
    }
    for (; e <= 127; e++) {
        const float s = ldexpf(1.0f, e);
        const double is = ldexp(1.0, -e);
        int ok = 1;
        for (int i = 0; i < m && ok; i++) {
            double fl = floor(((double)clo[i] - origin) * is), fh = ceil(((double)chi[i] - origin) * is);
            if (fl < 0) fl = 0;
            if (fl > 255) fl = 255;
            if (fh < 0) fh = 0;
            if (fh > 255) {
                ok = 0;
                break;
            }
            int ql = (int)fl, qh = (int)fh;
            while (ql > 0 && fmaf((float)ql, s, origin) > clo[i]) ql--;
            while (qh < 255 && fmaf((float)qh, s, origin) < chi[i]) qh++;
            if (fmaf((float)ql, s, origin) > clo[i] || fmaf((float)qh, s, origin) < chi[i]) ok = 0;
            qlo[i] = (uint8_t)ql;
            qhi[i] = (uint8_t)qh;
        }
        if (ok) {
            *scale = s;
            return 1;
        }
    }
    return 0;
}

/* The quantized node of a selection; child[] and count[] of its leaf
 * slots set, inner slots' child[] left to the caller. 0: not quantizable. */
static int make_node(const wctx *c, const wsel *s, rtp_wide_node *w)
{
    const rtp_bvh_node *b = c->b;
    const int m = s->m;
    memset(w, 0, sizeof *w);
    w->nchild = (uint8_t)m;
    for (int k = 0; k < 3; k++) {
        float lo = INFINITY, hi = -INFINITY, clo[RTP_WIDE_WIDTH], chi[RTP_WIDE_WIDTH];
        for (int i = 0; i < m; i++) {
            clo[i] = b[s->slot[i]].bmin[k];
            chi[i] = b[s->slot[i]].bmax[k];
            lo = clo[i] < lo ? clo[i] : lo;
            hi = chi[i] > hi ? chi[i] : hi;
        }
        w->origin[k] = lo;
        uint8_t ql[RTP_WIDE_WIDTH], qh[RTP_WIDE_WIDTH];
        if (!quantize_axis(lo, hi, clo, chi, m, &w->scale[k], ql, qh)) return 0;
        memcpy(w->qlo[k], ql, (size_t)m);
        memcpy(w->qhi[k], qh, (size_t)m);
    }
    for (int i = 0; i < m; i++)
        if (s->cnt[i]) w->child[i] = s->first[i], w->count[i] = (uint8_t)s->cnt[i];
    return 1;
}

/* Copies the leaf's triangles into their blocks (layout: rtp_wide.h). */
static void gather(const wctx *c, uint32_t first, uint32_t count)
{
    for (uint32_t s = first, e = first + count; s < e; s += RTP_WIDE_BLOCK) {
        const uint32_t m = e - s < RTP_WIDE_BLOCK ? e - s : RTP_WIDE_BLOCK;
        float *blk = c->tris + (size_t)s * 9;
        for (uint32_t j = 0; j < m; j++)
            for (int v = 0; v < 3; v++) {
                const float *p = c->pos + (size_t)c->idx[(size_t)(s + j) * 3 + v] * 3;
                for (int k = 0; k < 3; k++) blk[(size_t)(v * 3 + k) * m + j] = p[k];
            }
    }
}

/* Node `me` and its leaves' blocks out of a finished node. */
static void store(const wctx *c, const wsel *s, const rtp_wide_node *w, uint32_t me)
{
    for (int i = 0; i < s->m; i++)
        if (s->cnt[i]) gather(c, s->first[i], s->cnt[i]);
    c->w[me] = *w;
    decode_node(w, &c->f[me]);
}

/* Pass 1: wide nodes in the subtree made from BVH2 node n; *tri_end grows
 * to the end of its triangles. */
static uint32_t count_subtree(const wctx *c, uint32_t n, uint32_t *tri_end)
{
    wsel s;
    select_slots(c, n, &s);
    uint32_t k = 1;
    for (int i = 0; i < s.m; i++) {
        if (s.cnt[i]) {
            if (s.first[i] + s.cnt[i] > *tri_end) *tri_end = s.first[i] + s.cnt[i];
            continue;
        }
        k += count_subtree(c, s.slot[i], tri_end);
    }
    return k;
}

/* Pass 2: the subtree made from BVH2 node n, depth-first from index me;
 * returns the index after it (0: not quantizable). */
static uint32_t emit_subtree(const wctx *c, uint32_t n, uint32_t me)
{
    wsel s;
    rtp_wide_node w;
    select_slots(c, n, &s);
    if (!make_node(c, &s, &w)) return 0;
    uint32_t next = me + 1;
    for (int i = 0; i < s.m && next; i++)
        if (!s.cnt[i]) w.child[i] = next, next = emit_subtree(c, s.slot[i], next);
    if (next) store(c, &s, &w, me);
    return next;
}

/* The serially collapsed top: nodes in depth-first order; an inner slot's
 * kid is a top node (>= 0) or a frontier subtree (-1 - its index). */
typedef struct wtop {
    wsel s;
    int kid[RTP_WIDE_WIDTH];
    uint32_t idx;
} wtop;

typedef struct wfront {
    uint32_t n, count, base, tri_end;
} wfront;

typedef struct wplan {
    wtop top[WIDE_TOP_MAX];
    wfront fr[WIDE_FRONTIER_MAX];
    int ntop, nfr;
} wplan;

/* Selects the top node made from BVH2 node n and, below it, the top levels;
 * returns its index in p->top. */
static int plan_top(const wctx *c, wplan *p, uint32_t n, int level)
{
    const int t = p->ntop++;
    wtop *tp = &p->top[t];
    select_slots(c, n, &tp->s);
    for (int i = 0; i < tp->s.m; i++) {
        tp->kid[i] = 0;
        if (tp->s.cnt[i]) continue;
        if (level + 1 < WIDE_TOP_LEVELS) {
            p->top[t].kid[i] = plan_top(c, p, tp->s.slot[i], level + 1);
        } else {
            p->fr[p->nfr] = (wfront){tp->s.slot[i], 0, 0, 0};
            tp->kid[i] = -1 - p->nfr++;
        }
    }
    return t;
}

/* Depth-first indices of the top nodes and the frontier subtrees. */
static uint32_t place(wplan *p, int t, uint32_t next)
{
    wtop *tp = &p->top[t];
    tp->idx = next++;
    for (int i = 0; i < tp->s.m; i++) {
        if (tp->s.cnt[i]) continue;
        if (tp->kid[i] >= 0) {
            next = place(p, tp->kid[i], next);
        } else {
            wfront *f = &p->fr[-1 - tp->kid[i]];
            f->base = next;
            next += f->count;
        }
    }
    return next;
}

rtp_status rtp_wide_build(const rtp_bvh_node *nodes, uint32_t node_count, const float *positions,
                          const uint32_t *indices, rtp_wide *out, rtp_error *err)
{
    memset(out, 0, sizeof *out);
    if (!nodes || node_count == 0 || !positions || !indices)
        return rtp_fail(err, RTP_ERR_USAGE, "wide BVH: empty BVH2 or no triangles");
    /* Threads only pay off on large trees: below ~130k triangles the serial
     * collapse takes a few ms, and on a shared machine each of the three
     * parallel regions may wait a time slice for a descheduled thread
     * (bench_trace saw horse's 103k-node collapse take 17 ms wall at 2
     * threads, 2-3 ms serial). */
    const int par = node_count >= RTP_WIDE_PARALLEL_NODES;
    wctx c = {nodes, node_count, positions, indices, NULL, NULL, NULL, NULL};
    c.sat = rtp_big_alloc(node_count);
    wplan *p = malloc(sizeof *p);
    if (!p || !c.sat) {
        free(p);
        rtp_big_free(c.sat);
        return rtp_fail(err, RTP_ERR_NOMEM, "wide BVH: out of memory for %u nodes", node_count);
    }
    p->ntop = p->nfr = 0;
    /* The one structural check: every node reachable from the root has its
     * children in range (and leaves of at most RTP_MAX_LEAF_SIZE), so the
     * selections below cannot fail; only a box that is not finite can
     * (make_node). */
    if (!sizes(&c, par)) {
        free(p);
        rtp_big_free(c.sat);
        return rtp_fail(err, RTP_ERR_INVALID, "wide BVH: malformed BVH2");
    }
    plan_top(&c, p, 0, 0);
#pragma omp parallel for schedule(dynamic, 1) if (par)
    for (int i = 0; i < p->nfr; i++) p->fr[i].count = count_subtree(&c, p->fr[i].n, &p->fr[i].tri_end);
    uint32_t tri_count = 0;
    for (int t = 0; t < p->ntop; t++)
        for (int i = 0; i < p->top[t].s.m; i++)
            if (p->top[t].s.cnt[i] && p->top[t].s.first[i] + p->top[t].s.cnt[i] > tri_count)
                tri_count = p->top[t].s.first[i] + p->top[t].s.cnt[i];
    for (int i = 0; i < p->nfr; i++) tri_count = p->fr[i].tri_end > tri_count ? p->fr[i].tri_end : tri_count;
    const uint32_t count = place(p, 0, 0);
    /* Big buffers (rtp_base.h): on grid1m 36 MB of blocks, 9.6 MB of float
     * nodes and 4.8 MB of nodes, whose 4 KB pages alone cost more than the
     * collapse. The block array gets 32 bytes of slack: masked block loads
     * never touch it, but then no tool has to know that. */
    c.w = rtp_big_alloc((size_t)count * sizeof *c.w);
    c.f = rtp_big_alloc((size_t)count * sizeof *c.f);
    c.tris = rtp_big_alloc((size_t)tri_count * 9 * sizeof(float) + 32);
    if (!c.w || !c.f || !c.tris) {
        rtp_big_free(c.w);
        rtp_big_free(c.f);
        rtp_big_free(c.tris);
        rtp_big_free(c.sat);
        free(p);
        return rtp_fail(err, RTP_ERR_NOMEM, "wide BVH: out of memory for %u nodes", count);
    }
    memset(c.tris + (size_t)tri_count * 9, 0, 32);
    const int jobs = p->ntop + p->nfr;
    int bad = 0;
#pragma omp parallel for schedule(dynamic, 1) reduction(| : bad) if (par)
    for (int j = 0; j < jobs; j++) {
        if (j < p->nfr) {
            const wfront *f = &p->fr[j];
            bad |= emit_subtree(&c, f->n, f->base) != f->base + f->count;
        } else {
            const wtop *tp = &p->top[j - p->nfr];
            rtp_wide_node w;
            if (!make_node(&c, &tp->s, &w)) {
                bad = 1;
                continue;
            }
            for (int i = 0; i < tp->s.m; i++)
                if (!tp->s.cnt[i]) w.child[i] = tp->kid[i] >= 0 ? p->top[tp->kid[i]].idx : p->fr[-1 - tp->kid[i]].base;
            store(&c, &tp->s, &w, tp->idx);
        }
    }
    free(p);
    rtp_big_free(c.sat);
    if (bad) {
        rtp_big_free(c.w);
        rtp_big_free(c.f);
        rtp_big_free(c.tris);
        return rtp_fail(err, RTP_ERR_INVALID, "wide BVH: cannot quantize a box that is not finite");
    }
    out->nodes = c.w;
    out->node_count = count;
    out->tris = c.tris;
    out->tri_count = tri_count;
    out->fnodes = c.f;
    return RTP_OK;
}

void rtp_wide_free(rtp_wide *w)
{
    if (!w) return;
    rtp_big_free(w->nodes);
    rtp_big_free(w->tris);
    rtp_big_free(w->fnodes);
    memset(w, 0, sizeof *w);
}

/* Bounds of triangles [first, first + count) into lo/hi (grown). */
static int grow_tris(const float *positions, uint32_t vertex_count, const uint32_t *indices, uint32_t first,
                     uint32_t count, float lo[3], float hi[3])
{
    for (uint32_t t = first; t < first + count; t++)
        for (int v = 0; v < 3; v++) {
            const uint32_t vi = indices[(size_t)t * 3 + v];
            if (vi >= vertex_count) return 0;
            for (int k = 0; k < 3; k++) {
                const float x = positions[(size_t)vi * 3 + k];
                lo[k] = x < lo[k] ? x : lo[k];
                hi[k] = x > hi[k] ? x : hi[k];
            }
        }
    return 1;
}

/* Do the leaf's blocks hold exactly its triangles' vertices? (bit-exact:
 * the traversal answers from the copies alone) */
static int blocks_match(const rtp_wide *w, const float *positions, const uint32_t *indices, uint32_t first,
                        uint32_t count)
{
    for (uint32_t s = first, e = first + count; s < e; s += RTP_WIDE_BLOCK) {
        const uint32_t m = e - s < RTP_WIDE_BLOCK ? e - s : RTP_WIDE_BLOCK;
        const float *blk = w->tris + (size_t)s * 9;
        for (uint32_t j = 0; j < m; j++)
            for (int v = 0; v < 3; v++)
                for (int k = 0; k < 3; k++)
                    if (memcmp(&blk[(size_t)(v * 3 + k) * m + j],
                               &positions[(size_t)indices[(size_t)(s + j) * 3 + v] * 3 + k], sizeof(float)))
                        return 0;
    }
    return 1;
}

rtp_status rtp_wide_check(const rtp_wide *w, const float *positions, uint32_t vertex_count, const uint32_t *indices,
                          uint32_t tri_count, rtp_error *err)
{
    /* Structure first (child > parent makes the reverse sweep below valid;
     * leaf children must cover every triangle exactly once), then the
     * content box of every node's subtree bottom-up, then every decoded
     * child box must contain its child's content and every block must
     * match the triangles it copies. */
    const rtp_wide_node *wide = w->nodes;
    const uint32_t wide_count = w->node_count;
    if (!wide || !wide_count || !w->tris || !w->fnodes) return rtp_fail(err, RTP_ERR_INVALID, "wide tree: empty");
    if (w->tri_count != tri_count)
        return rtp_fail(err, RTP_ERR_INVALID, "wide tree: %u triangles, expected %u", w->tri_count, tri_count);
    uint8_t *seen = calloc((size_t)tri_count + 1, 1);
    if (!seen) return rtp_fail(err, RTP_ERR_NOMEM, "wide check: out of memory");
    for (uint32_t n = 0; n < wide_count; n++) {
        const rtp_wide_node *nd = &wide[n];
        rtp_status st = RTP_OK;
        if (nd->nchild < 1 || nd->nchild > RTP_WIDE_WIDTH)
            st = rtp_fail(err, RTP_ERR_INVALID, "wide node %u: nchild %u", n, nd->nchild);
        for (int r = 0; r < 15 && st == RTP_OK; r++)
            if (nd->reserved[r]) st = rtp_fail(err, RTP_ERR_INVALID, "wide node %u: reserved byte %d", n, r);
        if (st == RTP_OK) {
            rtp_wide_fnode f;
            decode_node(nd, &f);
            if (memcmp(&f, &w->fnodes[n], sizeof f))
                st = rtp_fail(err, RTP_ERR_INVALID, "wide node %u: float node differs from the quantized one", n);
        }
        for (int i = nd->nchild; i < RTP_WIDE_WIDTH && st == RTP_OK; i++)
            if (nd->child[i] || nd->count[i] || nd->qlo[0][i] || nd->qhi[0][i] || nd->qlo[1][i] || nd->qhi[1][i] ||
                nd->qlo[2][i] || nd->qhi[2][i])
                st = rtp_fail(err, RTP_ERR_INVALID, "wide node %u: unused slot %d not zero", n, i);
        for (int i = 0; i < nd->nchild && st == RTP_OK; i++) {
            if (nd->count[i]) {
                if (nd->child[i] > tri_count || nd->count[i] > tri_count - nd->child[i]) {
                    st = rtp_fail(err, RTP_ERR_INVALID, "wide node %u child %d: triangles out of range", n, i);
                    break;
                }
                for (uint32_t t = nd->child[i]; t < nd->child[i] + nd->count[i] && st == RTP_OK; t++)
                    if (seen[t]++) st = rtp_fail(err, RTP_ERR_INVALID, "wide node %u child %d: triangle %u twice", n, i, t);
            } else if (nd->child[i] <= n || nd->child[i] >= wide_count) {
                st = rtp_fail(err, RTP_ERR_INVALID, "wide node %u child %d: index %u", n, i, nd->child[i]);
            }
        }
        if (st != RTP_OK) {
            free(seen);
            return st;
        }
    }
    for (uint32_t t = 0; t < tri_count; t++)
        if (!seen[t]) {
            free(seen);
            return rtp_fail(err, RTP_ERR_INVALID, "wide tree: triangle %u in no leaf", t);
        }
    free(seen);
    float(*box)[6] = malloc((size_t)wide_count * sizeof *box);
    if (!box) return rtp_fail(err, RTP_ERR_NOMEM, "wide check: out of memory");
    rtp_status st = RTP_OK;
    for (uint32_t n = wide_count; n-- > 0 && st == RTP_OK;) {
        const rtp_wide_node *nd = &wide[n];
        float lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
        for (int i = 0; i < nd->nchild && st == RTP_OK; i++) {
            float clo[3] = {INFINITY, INFINITY, INFINITY}, chi[3] = {-INFINITY, -INFINITY, -INFINITY};
            if (nd->count[i]) {
                if (!grow_tris(positions, vertex_count, indices, nd->child[i], nd->count[i], clo, chi))
                    st = rtp_fail(err, RTP_ERR_INVALID, "wide node %u child %d: vertex index", n, i);
                else if (!blocks_match(w, positions, indices, nd->child[i], nd->count[i]))
                    st = rtp_fail(err, RTP_ERR_INVALID, "wide node %u child %d: triangle block differs", n, i);
            } else {
                for (int k = 0; k < 3; k++) clo[k] = box[nd->child[i]][k], chi[k] = box[nd->child[i]][3 + k];
            }
            float dlo[3], dhi[3];
            decode(nd, i, dlo, dhi);
            for (int k = 0; k < 3 && st == RTP_OK; k++) {
                if (!(dlo[k] <= dhi[k]) || clo[k] < dlo[k] || chi[k] > dhi[k])
                    st = rtp_fail(err, RTP_ERR_INVALID, "wide node %u child %d: decoded box misses its content", n, i);
                lo[k] = clo[k] < lo[k] ? clo[k] : lo[k];
                hi[k] = chi[k] > hi[k] ? chi[k] : hi[k];
            }
        }
        for (int k = 0; k < 3; k++) box[n][k] = lo[k], box[n][3 + k] = hi[k];
    }
    free(box);
    return st;
}

/* ------------------------------------------------------------ traversal */

typedef struct wentry {
    uint32_t ref, cnt; /* cnt 0: inner node ref; else leaf: triangles [ref, ref + cnt) */
    float t;
} wentry;

static inline int wtraverse(const rtp_wide *w, const rtp_ray *ray, rtp_hit *hit)
{
    hit->t = ray->tmax;
    hit->u = hit->v = 0;
    hit->prim = RTP_NO_HIT;
    if (!w || !w->fnodes || !rtp_ray_valid_i(ray)) return 0;
    const rtp_wide_fnode *nodes = w->fnodes;
    const float *tris = w->tris;
    wray wr;
    rtp_ray_pre p;
    wray_init(ray, &p, &wr);
    const float tmin = ray->tmin, tbox = tmin * RTP_TMIN_SCALE;
    wentry stack[RTP_WIDE_STACK_SIZE];
    int sp = 0;
    uint32_t ref = 0, cnt = 0;
    for (;;) {
        if (cnt == 0) {
            const rtp_wide_fnode *nd = &nodes[ref];
            float tn[8];
            unsigned bits = node_test(nd, &p, &wr, tbox, hit->t * RTP_CULL_SCALE, tn);
            /* the inner children it hit, ahead of their pop (with the far
             * scale in the reciprocal, node_test: 2-7% on diffuse bounces,
             * bench_trace, one thread; primaries unchanged) */
            for (unsigned b = bits & ~nd->leaves; b; b &= b - 1) wide_prefetch(w, nd->child[__builtin_ctz(b)], 0);
            if (bits) {
                unsigned i = (unsigned)__builtin_ctz(bits);
                bits &= bits - 1;
                if (!bits) {
                    ref = nd->child[i];
                    cnt = nd->count[i];
                    continue;
                }
                if (sp + RTP_WIDE_WIDTH > RTP_WIDE_STACK_SIZE) goto pop; /* refused trees only */
                /* Insertion into [base, sp), descending t: the closest ends on top. */
                const int base = sp;
                for (;;) {
                    wentry e = {nd->child[i], nd->count[i], tn[i]};
                    int j = sp++;
                    while (j > base && stack[j - 1].t < e.t) {
                        stack[j] = stack[j - 1];
                        j--;
                    }
                    stack[j] = e;
                    if (!bits) break;
                    i = (unsigned)__builtin_ctz(bits);
                    bits &= bits - 1;
                }
                --sp;
                ref = stack[sp].ref;
                cnt = stack[sp].cnt;
                continue;
            }
        } else {
            leaf_test(tris, ref, cnt, &p, &wr, tmin, hit, 0);
        }
    pop:
        for (;;) {
            if (sp == 0) return hit->prim != RTP_NO_HIT;
            --sp;
            if (stack[sp].t <= hit->t * RTP_CULL_SCALE) break;
        }
        ref = stack[sp].ref;
        cnt = stack[sp].cnt;
    }
}

int rtp_wide_intersect1(const rtp_wide *w, const rtp_ray *ray, rtp_hit *hit) { return wtraverse(w, ray, hit); }

/* Any hit: nothing is culled before the ray ends, so there is no order to
 * keep and no distance to store. The inner children a node's test hits are
 * prefetched (four lines each), then its leaf children are tested while
 * those lines arrive (each may end the ray, with no stack traffic), and the
 * inner children go on the stack (the first one is taken at once).
 * Prefetching the leaves' blocks as well, or all but the first one tested,
 * was slower on the bunny and the horse (bench_trace, AO rays): their
 * blocks are mostly in L2, and the loop over their lines costs more than it
 * hides; the 1M grid's nodes are not, and the node prefetch is worth about
 * 5% there. */
static int woccluded(const rtp_wide *w, const rtp_ray *ray)
{
    if (!w || !w->fnodes || !rtp_ray_valid_i(ray)) return 0;
    const rtp_wide_fnode *nodes = w->fnodes;
    const float *tris = w->tris;
    wray wr;
    rtp_ray_pre p;
    wray_init(ray, &p, &wr);
    const float tmin = ray->tmin, tbox = tmin * RTP_TMIN_SCALE, tcull = ray->tmax * RTP_CULL_SCALE;
    rtp_hit hit = {ray->tmax, 0, 0, RTP_NO_HIT};
    uint32_t stack[RTP_WIDE_STACK_SIZE];
    int sp = 0;
    uint32_t ref = 0;
    for (;;) {
        const rtp_wide_fnode *nd = &nodes[ref];
        const unsigned bits = node_test(nd, &p, &wr, tbox, tcull, NULL);
        unsigned leaves = bits & nd->leaves, inner = bits & ~leaves;
        for (unsigned b = inner; b; b &= b - 1) wide_prefetch(w, nd->child[__builtin_ctz(b)], 0);
        for (; leaves; leaves &= leaves - 1) {
            const unsigned j = (unsigned)__builtin_ctz(leaves);
            if (leaf_test(tris, nd->child[j], nd->count[j], &p, &wr, tmin, &hit, 1)) return 1;
        }
        if (inner && sp + RTP_WIDE_WIDTH <= RTP_WIDE_STACK_SIZE) { /* else: refused trees only */
            ref = nd->child[__builtin_ctz(inner)];
            for (inner &= inner - 1; inner; inner &= inner - 1) stack[sp++] = nd->child[__builtin_ctz(inner)];
            continue;
        }
        if (sp == 0) return 0;
        ref = stack[--sp];
    }
}

int rtp_wide_occluded1(const rtp_wide *w, const rtp_ray *ray) { return woccluded(w, ray); }
