/* skd_build.c - binned SAH build of a spatial kd-tree (rtp_skd.h).
 *
 * Per node, with region B (the parent's region clipped by its plane) and the
 * node's triangles (union box G, centroid box C):
 *  1. Empty-space cut-offs (Havran et al. 2006): while the triangles leave
 *     more than RTP_SKD_CUTOFF of B's extent empty on one side of an axis
 *     (the largest such gap first), emit a one-child node whose plane clips
 *     B to G on that side. At most six per node; none when the depth budget
 *     is needed (below).
 *  2. Binned SAH like the BVH builder: nb = min(32, 4 + p / 20) centroid
 *     bins per axis; each bin keeps its count and the triangles' extent on
 *     that axis only, which is all the planes need. A candidate's cost is
 *         C_trav + C_isect * (A(B_L) N_L + A(B_R) N_R) / A(B)
 *     with B_L = B clipped above at the left triangles' max, B_R = B clipped
 *     below at the right triangles' min (the regions traversal will see).
 *     C_trav = C_isect = 1 as for the BVH. Leaf when p <= max_leaf_size and
 *     the leaf cost p is no worse. Ties: lowest axis, lowest plane.
 *  3. Partition in place by centroid bin; planes = the children's extents.
 * Depth: the BVH's rule (index-median split once d + ceil(log2 p) reaches
 * RTP_SKD_MAX_DEPTH; a cut-off only while d + 1 + ceil(log2 p) <= max), so
 * no leaf is deeper than RTP_SKD_MAX_DEPTH. Coincident centroids and nodes
 * no plane separates also take the median split.
 * Threads: nodes of at least task_min triangles (a function of the triangle
 * count) are built first, sequentially; their smaller subtrees are tasks
 * built in parallel into per-task node buffers and spliced in depth-first
 * order at the end, so the tree does not depend on the thread count.
 */
#include "rtp_accel_internal.h"
#include "rtp_skd.h"

#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define SKD_COST_TRAV 1.0f
#define SKD_COST_ISECT 1.0f
#define SKD_MAX_BINS 32
#define SKD_TASK_FLOOR 4096u
#define SKD_MARKER 0xFFFFFFFFu /* top-buffer placeholder for a task, never in output */

typedef struct sref {
    float lo[3];
    uint32_t id;
    float hi[3];
    uint32_t pad;
} sref;

typedef struct sbox {
    float lo[3], hi[3];
} sbox;

typedef struct srange {
    uint32_t b, e;
    sbox geom, cent;
} srange;

typedef struct nodebuf {
    rtp_skd_node *n;
    uint32_t count, cap;
    int nomem;
} nodebuf;

typedef struct stask {
    srange r;
    sbox region;
    uint32_t depth;
    nodebuf buf;
} stask;

typedef struct skd_ctx {
    sref *refs;
    uint32_t max_leaf, task_min;
    stask *tasks;
    uint32_t ntask, task_cap;
    int nomem;
} skd_ctx;

static inline float fmin2(float a, float b) { return a < b ? a : b; }
static inline float fmax2(float a, float b) { return a > b ? a : b; }

static void sbox_empty(sbox *b)
{
    for (int a = 0; a < 3; a++) b->lo[a] = FLT_MAX, b->hi[a] = -FLT_MAX;
}
static inline float centroid(const sref *r, int a) { return (r->lo[a] + r->hi[a]) * 0.5f; }
static inline void grow_ref(srange *s, const sref *r)
{
    for (int a = 0; a < 3; a++) {
        s->geom.lo[a] = fmin2(s->geom.lo[a], r->lo[a]);
        s->geom.hi[a] = fmax2(s->geom.hi[a], r->hi[a]);
        float c = centroid(r, a);
        s->cent.lo[a] = fmin2(s->cent.lo[a], c);
        s->cent.hi[a] = fmax2(s->cent.hi[a], c);
    }
}
static float half_area(const sbox *b)
{
    float e[3];
    for (int a = 0; a < 3; a++) {
        float d = b->hi[a] - b->lo[a];
        e[a] = d > 0.0f ? d : 0.0f;
    }
    return e[0] * e[1] + e[1] * e[2] + e[2] * e[0];
}
static uint32_t ceil_log2(uint32_t p)
{
    uint32_t l = 0;
    while (l < 32 && ((uint64_t)1 << l) < p) l++;
    return l;
}

static uint32_t push_node(nodebuf *nb, float p0, float p1, uint32_t child, uint32_t meta)
{
    if (nb->count == nb->cap) {
        uint32_t cap = nb->cap ? nb->cap * 2 : 256;
        rtp_skd_node *n = realloc(nb->n, (size_t)cap * sizeof *n);
        if (!n) {
            nb->nomem = 1;
            return UINT32_MAX;
        }
        nb->n = n;
        nb->cap = cap;
    }
    rtp_skd_node *n = &nb->n[nb->count];
    n->plane[0] = p0;
    n->plane[1] = p1;
    n->child = child;
    n->meta = meta;
    return nb->count++;
}

typedef struct sbins {
    uint32_t count[3][SKD_MAX_BINS];
    float lo[3][SKD_MAX_BINS], hi[3][SKD_MAX_BINS];
} sbins;

typedef struct sbinner {
    uint32_t nb;
    float lo[3], scale[3];
} sbinner;

static inline uint32_t bin_of(const sbinner *bn, float c, int a)
{
    float f = (c - bn->lo[a]) * bn->scale[a];
    if (!(f > 0.0f)) return 0;
    if (f >= (float)(bn->nb - 1)) return bn->nb - 1;
    return (uint32_t)f;
}

static int cent_degenerate(const srange *r)
{
    for (int a = 0; a < 3; a++)
        if (r->cent.hi[a] > r->cent.lo[a]) return 0;
    return 1;
}

static int largest_axis(const sbox *b)
{
    float e0 = b->hi[0] - b->lo[0], e1 = b->hi[1] - b->lo[1], e2 = b->hi[2] - b->lo[2];
    if (e0 >= e1 && e0 >= e2) return 0;
    return e1 >= e2 ? 1 : 2;
}

/* Returns the axis (-1: none) and the bin of the best SAH plane. */
static int skd_best_split(const skd_ctx *ctx, const srange *r, const sbox *region, sbinner *bn, uint32_t *bin,
                          float *cost)
{
    uint32_t p = r->e - r->b;
    uint32_t nb = 4 + p / 20;
    if (nb > SKD_MAX_BINS) nb = SKD_MAX_BINS;
    bn->nb = nb;
    for (int a = 0; a < 3; a++) {
        float ext = r->cent.hi[a] - r->cent.lo[a];
        float s = ext > 0.0f ? ((float)nb * (1.0f - 0x1p-20f)) / ext : 0.0f;
        bn->lo[a] = r->cent.lo[a];
        bn->scale[a] = isfinite(s) ? s : 0.0f;
    }
    sbins bs;
    for (int a = 0; a < 3; a++)
        for (uint32_t i = 0; i < nb; i++) bs.count[a][i] = 0, bs.lo[a][i] = FLT_MAX, bs.hi[a][i] = -FLT_MAX;
    for (uint32_t i = r->b; i < r->e; i++) {
        const sref *s = &ctx->refs[i];
        for (int a = 0; a < 3; a++) {
            uint32_t k = bin_of(bn, centroid(s, a), a);
            bs.count[a][k]++;
            bs.lo[a][k] = fmin2(bs.lo[a][k], s->lo[a]);
            bs.hi[a][k] = fmax2(bs.hi[a][k], s->hi[a]);
        }
    }
    int best_axis = -1;
    float best = FLT_MAX;
    for (int a = 0; a < 3; a++) {
        if (bn->scale[a] == 0.0f) continue;
        float rmin[SKD_MAX_BINS];
        uint32_t rcnt[SKD_MAX_BINS];
        float m = FLT_MAX;
        uint32_t n = 0;
        for (uint32_t i = nb - 1; i > 0; i--) {
            m = fmin2(m, bs.lo[a][i]);
            n += bs.count[a][i];
            rmin[i] = m;
            rcnt[i] = n;
        }
        float M = -FLT_MAX;
        n = 0;
        for (uint32_t i = 1; i < nb; i++) {
            M = fmax2(M, bs.hi[a][i - 1]);
            n += bs.count[a][i - 1];
            if (n == 0 || rcnt[i] == 0) continue;
            sbox L = *region, R = *region;
            L.hi[a] = fmin2(L.hi[a], M);
            R.lo[a] = fmax2(R.lo[a], rmin[i]);
            float c = half_area(&L) * (float)n + half_area(&R) * (float)rcnt[i];
            if (c < best) {
                best = c;
                best_axis = a;
                *bin = i;
            }
        }
    }
    *cost = best;
    return best_axis;
}

static uint32_t partition(sref *refs, uint32_t b, uint32_t e, const sbinner *bn, int axis, uint32_t bin,
                          srange *L, srange *R)
{
    uint32_t i = b, j = e;
    sbox_empty(&L->geom), sbox_empty(&L->cent), sbox_empty(&R->geom), sbox_empty(&R->cent);
    for (;;) {
        while (i < j && bin_of(bn, centroid(&refs[i], axis), axis) < bin) grow_ref(L, &refs[i++]);
        while (i < j && bin_of(bn, centroid(&refs[j - 1], axis), axis) >= bin) grow_ref(R, &refs[--j]);
        if (i >= j) break;
        sref t = refs[i];
        refs[i] = refs[j - 1];
        refs[j - 1] = t;
        grow_ref(L, &refs[i++]);
        grow_ref(R, &refs[--j]);
    }
    L->b = b, L->e = i, R->b = i, R->e = e;
    return i;
}

static void bounds(const sref *refs, uint32_t b, uint32_t e, srange *r)
{
    sbox_empty(&r->geom), sbox_empty(&r->cent);
    r->b = b, r->e = e;
    for (uint32_t i = b; i < e; i++) grow_ref(r, &refs[i]);
}

static void push_task(skd_ctx *ctx, const srange *r, const sbox *region, uint32_t depth)
{
    if (ctx->ntask == ctx->task_cap) {
        uint32_t cap = ctx->task_cap ? 2 * ctx->task_cap : 64;
        stask *t = realloc(ctx->tasks, (size_t)cap * sizeof *t);
        if (!t) {
            ctx->nomem = 1;
            return;
        }
        ctx->tasks = t;
        ctx->task_cap = cap;
    }
    stask *t = &ctx->tasks[ctx->ntask++];
    memset(t, 0, sizeof *t);
    t->r = *r;
    t->region = *region;
    t->depth = depth;
}

/* Appends the subtree of r (region `region`) to buf in depth-first order. In
 * top mode, subtrees under task_min triangles become a marker + a task. */
static void build(skd_ctx *ctx, nodebuf *buf, const srange *r_in, const sbox *region_in, uint32_t depth, int top)
{
    srange r = *r_in;
    sbox region = *region_in;
    uint32_t p = r.e - r.b;
    if (buf->nomem || ctx->nomem) return;
    if (top && p < ctx->task_min) {
        push_node(buf, 0.0f, 0.0f, ctx->ntask, SKD_MARKER);
        push_task(ctx, &r, &region, depth);
        return;
    }
    /* 1. empty-space cut-offs */
    while (depth + 1 + ceil_log2(p) <= RTP_SKD_MAX_DEPTH) {
        float best = RTP_SKD_CUTOFF;
        int ba = -1, side = 0;
        for (int a = 0; a < 3; a++) {
            float ext = region.hi[a] - region.lo[a];
            if (!(ext > 0.0f)) continue;
            float glo = (r.geom.lo[a] - region.lo[a]) / ext, ghi = (region.hi[a] - r.geom.hi[a]) / ext;
            if (glo > best) best = glo, ba = a, side = 0;
            if (ghi > best) best = ghi, ba = a, side = 1;
        }
        if (ba < 0) break;
        uint32_t self = buf->count;
        if (side == 0) {
            push_node(buf, 0.0f, r.geom.lo[ba], self + 1, (uint32_t)ba | RTP_SKD_HAS_RIGHT);
            region.lo[ba] = r.geom.lo[ba];
        } else {
            push_node(buf, r.geom.hi[ba], 0.0f, self + 1, (uint32_t)ba | RTP_SKD_HAS_LEFT);
            region.hi[ba] = r.geom.hi[ba];
        }
        if (buf->nomem) return;
        depth++;
    }
    /* 2. leaf or split */
    int must_split = p > ctx->max_leaf;
    int median = depth + ceil_log2(p) >= RTP_SKD_MAX_DEPTH || cent_degenerate(&r);
    sbinner bn;
    uint32_t bin = 0;
    int axis = -1;
    if (p == 1) {
        median = 0, must_split = 0;
    } else if (!median) {
        float cost;
        axis = skd_best_split(ctx, &r, &region, &bn, &bin, &cost);
        if (axis < 0) median = 1;
        else if (!must_split) {
            float area = half_area(&region);
            if (SKD_COST_ISECT * (float)p * area <= SKD_COST_TRAV * area + SKD_COST_ISECT * cost) axis = -1;
        }
    }
    if (p == 1 || (!must_split && (median || axis < 0))) {
        push_node(buf, 0.0f, 0.0f, r.b, RTP_SKD_LEAF | (p << RTP_SKD_COUNT_SHIFT));
        return;
    }
    srange L, R;
    if (!median) {
        partition(ctx->refs, r.b, r.e, &bn, axis, bin, &L, &R);
        if (L.e == L.b || R.e == R.b) median = 1;
    }
    if (median) {
        axis = largest_axis(cent_degenerate(&r) ? &r.geom : &r.cent);
        uint32_t mid = r.b + p / 2;
        bounds(ctx->refs, r.b, mid, &L);
        bounds(ctx->refs, mid, r.e, &R);
    }
    uint32_t self = push_node(buf, L.geom.hi[axis], R.geom.lo[axis], 0,
                              (uint32_t)axis | RTP_SKD_HAS_LEFT | RTP_SKD_HAS_RIGHT);
    if (buf->nomem) return;
    sbox rl = region, rr = region;
    rl.hi[axis] = fmin2(rl.hi[axis], L.geom.hi[axis]);
    rr.lo[axis] = fmax2(rr.lo[axis], R.geom.lo[axis]);
    build(ctx, buf, &L, &rl, depth + 1, top);
    if (buf->nomem) return;
    buf->n[self].child = buf->count;
    build(ctx, buf, &R, &rr, depth + 1, top);
}

rtp_status rtp_skd_build(const float *positions, uint32_t vertex_count, const uint32_t *indices, uint32_t tri_count,
                         const rtp_build_options *opt, rtp_skd *out, rtp_error *err)
{
    if (!out) return rtp_fail(err, RTP_ERR_USAGE, "skd build: NULL output");
    memset(out, 0, sizeof *out);
    int threads = rtp_accel_threads_(opt ? opt->threads : 0);
    rtp_status st = rtp_accel_check_input_(positions, vertex_count, indices, tri_count, threads, err);
    if (st != RTP_OK) return st;
    if (tri_count == 0) return RTP_OK;
    skd_ctx ctx;
    memset(&ctx, 0, sizeof ctx);
    uint32_t ml = opt && opt->max_leaf_size ? opt->max_leaf_size : RTP_SKD_DEFAULT_LEAF_SIZE;
    ctx.max_leaf = ml < RTP_SKD_MAX_LEAF_SIZE ? ml : RTP_SKD_MAX_LEAF_SIZE;
    ctx.task_min = tri_count / 16 > SKD_TASK_FLOOR ? tri_count / 16 : SKD_TASK_FLOOR;
    ctx.refs = malloc((size_t)tri_count * sizeof *ctx.refs);
    if (!ctx.refs) return rtp_fail(err, RTP_ERR_NOMEM, "skd build: out of memory for %u triangles", (unsigned)tri_count);

    srange root;
    sbox_empty(&root.geom), sbox_empty(&root.cent);
    root.b = 0, root.e = tri_count;
    uint32_t bad = UINT32_MAX;
#pragma omp parallel num_threads(threads)
    {
        srange loc;
        sbox_empty(&loc.geom), sbox_empty(&loc.cent);
        uint32_t lbad = UINT32_MAX;
#pragma omp for schedule(static)
        for (uint32_t t = 0; t < tri_count; t++) {
            sref *s = &ctx.refs[t];
            const float *p0 = positions + 3 * (size_t)indices[3 * (size_t)t];
            const float *p1 = positions + 3 * (size_t)indices[3 * (size_t)t + 1];
            const float *p2 = positions + 3 * (size_t)indices[3 * (size_t)t + 2];
            for (int a = 0; a < 3; a++) {
                s->lo[a] = fmin2(fmin2(p0[a], p1[a]), p2[a]) + 0.0f; /* -0 -> +0 */
                s->hi[a] = fmax2(fmax2(p0[a], p1[a]), p2[a]) + 0.0f;
                if (!isfinite(p0[a]) || !isfinite(p1[a]) || !isfinite(p2[a])) lbad = t < lbad ? t : lbad;
            }
            s->id = t;
            s->pad = 0;
            grow_ref(&loc, s);
        }
#pragma omp critical(rtp_skd_refs)
        {
            for (int a = 0; a < 3; a++) {
                root.geom.lo[a] = fmin2(root.geom.lo[a], loc.geom.lo[a]);
                root.geom.hi[a] = fmax2(root.geom.hi[a], loc.geom.hi[a]);
                root.cent.lo[a] = fmin2(root.cent.lo[a], loc.cent.lo[a]);
                root.cent.hi[a] = fmax2(root.cent.hi[a], loc.cent.hi[a]);
            }
            if (lbad < bad) bad = lbad;
        }
    }
    if (bad != UINT32_MAX) {
        free(ctx.refs);
        return rtp_fail(err, RTP_ERR_INVALID, "skd build: triangle %u has a non-finite vertex coordinate",
                        (unsigned)bad);
    }
    nodebuf top = {0};
    build(&ctx, &top, &root, &root.geom, 0, 1);
    int nomem = ctx.nomem || top.nomem;
    if (!nomem) {
#pragma omp parallel for schedule(dynamic, 1) num_threads(threads)
        for (uint32_t k = 0; k < ctx.ntask; k++) {
            stask *t = &ctx.tasks[k];
            build(&ctx, &t->buf, &t->r, &t->region, t->depth, 0);
        }
        for (uint32_t k = 0; k < ctx.ntask; k++) nomem |= ctx.tasks[k].buf.nomem;
    }
    /* Splice: top nodes in order, each marker replaced by its task's nodes. */
    uint64_t total = top.count;
    for (uint32_t k = 0; k < ctx.ntask; k++) total += (uint64_t)ctx.tasks[k].buf.count - 1;
    rtp_skd_node *nodes = NULL;
    uint32_t *map = NULL;
    if (!nomem && total <= UINT32_MAX) {
        nodes = malloc((size_t)total * sizeof *nodes);
        map = malloc((size_t)top.count * sizeof *map);
    }
    if (!nodes || !map) {
        for (uint32_t k = 0; k < ctx.ntask; k++) free(ctx.tasks[k].buf.n);
        free(ctx.tasks), free(top.n), free(nodes), free(map), free(ctx.refs);
        return rtp_fail(err, RTP_ERR_NOMEM, "skd build: out of memory");
    }
    uint32_t pos = 0;
    for (uint32_t j = 0; j < top.count; j++) {
        map[j] = pos;
        const rtp_skd_node *n = &top.n[j];
        if (n->meta == SKD_MARKER) {
            stask *t = &ctx.tasks[n->child];
            for (uint32_t i = 0; i < t->buf.count; i++) {
                rtp_skd_node m = t->buf.n[i];
                if ((m.meta & 3u) != RTP_SKD_LEAF) m.child += pos;
                nodes[pos + i] = m;
            }
            pos += t->buf.count;
            free(t->buf.n);
        } else {
            nodes[pos++] = *n;
        }
    }
    for (uint32_t j = 0; j < top.count; j++) {
        const rtp_skd_node *n = &top.n[j];
        if (n->meta == SKD_MARKER || (n->meta & 3u) == RTP_SKD_LEAF) continue;
        nodes[map[j]].child = map[n->child];
    }
    free(map);
    free(top.n);
    free(ctx.tasks);
    uint32_t *order = malloc((size_t)tri_count * sizeof *order);
    if (!order) {
        free(nodes), free(ctx.refs);
        return rtp_fail(err, RTP_ERR_NOMEM, "skd build: out of memory");
    }
    for (uint32_t i = 0; i < tri_count; i++) order[i] = ctx.refs[i].id;
    free(ctx.refs);
    out->nodes = nodes;
    out->node_count = (uint32_t)total;
    out->prim_order = order;
    out->prim_count = tri_count;
    memcpy(out->bmin, root.geom.lo, sizeof out->bmin);
    memcpy(out->bmax, root.geom.hi, sizeof out->bmax);
    return RTP_OK;
}

void rtp_skd_free(rtp_skd *skd)
{
    if (!skd) return;
    free(skd->nodes);
    free(skd->prim_order);
    memset(skd, 0, sizeof *skd);
}
