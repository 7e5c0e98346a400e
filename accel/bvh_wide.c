/* bvh_wide.c - BVH2 -> BVH8 collapse with quantized child boxes and
 * leaf triangles copied into SoA blocks, and the wide single-ray traversal
 * (rtp_wide.h documents the node, the encoding and the blocks).
 *
 * Traversal: one node = eight child slab tests on eight AVX2 lanes. Child
 * bounds are read from the float nodes (rtp_wide.fnodes), decoded at build
 * time with the encoder's fmaf (q * scale + origin), so a node costs no
 * widening or conversions; the slab test is the BVH2's (rtp_slab: (b - o) * inv, far
 * distance times 1 + 2 gamma(3), NaN-keeping max/min with the accumulator
 * as the second operand of max_ps/min_ps, which is the operand returned on
 * NaN). Closest hit: hit children go on the stack sorted by entry distance,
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
    }
    f->nchild = n->nchild;
}

/* ---------------------------------------------------------------- build */

typedef struct wctx {
    const rtp_bvh_node *b;
    const uint32_t *sub;   /* triangles in the BVH2 subtree of each node */
    const uint32_t *first; /* its first triangle (subtrees are contiguous in leaf order) */
    const float *pos;
    const uint32_t *idx;
    float *tris;
    rtp_wide_node *w;
    uint32_t count, cap;
    int fail;
} wctx;

static double half_area(const rtp_bvh_node *n)
{
    double e0 = (double)n->bmax[0] - n->bmin[0], e1 = (double)n->bmax[1] - n->bmin[1],
           e2 = (double)n->bmax[2] - n->bmin[2];
    return e0 * e1 + e1 * e2 + e2 * e0;
}

/* Finds the smallest power-of-two scale for which every child's bounds
 * round outward into 0..255 and decode (fmaf) to a box containing the
 * original. Returns 0 only for non-finite input. */
static int quantize_axis(float origin, float top, const float *clo, const float *chi, int m, float *scale,
                         uint8_t *qlo, uint8_t *qhi)
{
    const double ext = (double)top - origin;
    int e = -126;
    if (ext > 0) {
        e = (int)ceil(log2(ext / 255.0));
        if (e < -126) e = -126;
    }
    for (; e <= 127; e++) {
        const float s = ldexpf(1.0f, e);
        int ok = 1;
        for (int i = 0; i < m && ok; i++) {
            double fl = floor(((double)clo[i] - origin) / s), fh = ceil(((double)chi[i] - origin) / s);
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

/* A BVH2 node becomes a wide leaf child when it is a leaf or its whole
 * subtree fits one triangle block: one block test is about the cost of one
 * node test, so the inner nodes below it would only add work. */
static int as_leaf(const wctx *c, uint32_t n) { return c->b[n].count || c->sub[n] <= RTP_WIDE_BLOCK; }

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

static uint32_t emit(wctx *c, uint32_t n)
{
    const rtp_bvh_node *b = c->b;
    uint32_t slot[RTP_WIDE_WIDTH];
    int m;
    if (as_leaf(c, n)) {
        slot[0] = n;
        m = 1;
    } else {
        slot[0] = n + 1;
        slot[1] = b[n].offset;
        m = 2;
        while (m < RTP_WIDE_WIDTH) {
            int best = -1;
            double best_a = -1;
            for (int i = 0; i < m; i++) {
                if (as_leaf(c, slot[i])) continue;
                double a = half_area(&b[slot[i]]);
                if (a > best_a) best_a = a, best = i;
            }
            if (best < 0) break;
            uint32_t s = slot[best];
            slot[best] = s + 1;
            slot[m++] = b[s].offset;
        }
    }
    if (c->count >= c->cap) {
        c->fail = 1;
        return 0;
    }
    const uint32_t me = c->count++;
    rtp_wide_node w;
    memset(&w, 0, sizeof w);
    w.nchild = (uint8_t)m;
    for (int k = 0; k < 3; k++) {
        float lo = INFINITY, hi = -INFINITY, clo[RTP_WIDE_WIDTH], chi[RTP_WIDE_WIDTH];
        for (int i = 0; i < m; i++) {
            clo[i] = b[slot[i]].bmin[k];
            chi[i] = b[slot[i]].bmax[k];
            lo = clo[i] < lo ? clo[i] : lo;
            hi = chi[i] > hi ? chi[i] : hi;
        }
        w.origin[k] = lo;
        uint8_t ql[RTP_WIDE_WIDTH], qh[RTP_WIDE_WIDTH];
        if (!quantize_axis(lo, hi, clo, chi, m, &w.scale[k], ql, qh)) {
            c->fail = 1;
            return 0;
        }
        memcpy(w.qlo[k], ql, (size_t)m);
        memcpy(w.qhi[k], qh, (size_t)m);
    }
    for (int i = 0; i < m; i++)
        if (as_leaf(c, slot[i])) {
            w.child[i] = c->first[slot[i]];
            w.count[i] = (uint8_t)c->sub[slot[i]];
            gather(c, w.child[i], w.count[i]);
        }
    c->w[me] = w;
    for (int i = 0; i < m && !c->fail; i++)
        if (!as_leaf(c, slot[i])) {
            uint32_t ci = emit(c, slot[i]);
            c->w[me].child[i] = ci;
        }
    return me;
}

rtp_status rtp_wide_build(const rtp_bvh_node *nodes, uint32_t node_count, const float *positions,
                          const uint32_t *indices, rtp_wide *out, rtp_error *err)
{
    memset(out, 0, sizeof *out);
    if (!nodes || node_count == 0 || !positions || !indices)
        return rtp_fail(err, RTP_ERR_USAGE, "wide BVH: empty BVH2 or no triangles");
    /* Subtree sizes bottom-up (children have larger indices than parents);
     * a leaf or a merged subtree takes at most RTP_BVH_MAX_LEAF_SIZE
     * triangles, so a leaf child's count fits its uint8. */
    uint32_t *sub = malloc((size_t)node_count * 2 * sizeof *sub);
    if (!sub) return rtp_fail(err, RTP_ERR_NOMEM, "wide BVH: out of memory for %u nodes", node_count);
    uint32_t *first = sub + node_count, tri_count = 0;
    for (uint32_t n = node_count; n-- > 0;) {
        const rtp_bvh_node *b = &nodes[n];
        if (b->count) {
            sub[n] = b->count;
            first[n] = b->offset;
            if (b->offset + b->count > tri_count) tri_count = b->offset + b->count;
        } else if (b->offset <= n + 1 || b->offset >= node_count || n + 1 >= node_count) {
            free(sub);
            return rtp_fail(err, RTP_ERR_INVALID, "wide BVH: malformed BVH2 at node %u", n);
        } else {
            sub[n] = sub[n + 1] + sub[b->offset];
            first[n] = first[n + 1];
        }
    }
    /* Each wide node consumes at least one distinct BVH2 inner node (or the
     * single root leaf), so node_count bounds the output. The block array
     * gets 32 bytes of slack: masked block loads never touch it, but then no
     * tool has to know that. */
    size_t bytes = (size_t)node_count * sizeof(rtp_wide_node);
    rtp_wide_node *w = aligned_alloc(64, bytes);
    float *tris = malloc((size_t)tri_count * 9 * sizeof(float) + 32);
    if (!w || !tris) {
        free(sub);
        free(w);
        free(tris);
        return rtp_fail(err, RTP_ERR_NOMEM, "wide BVH: out of memory for %u nodes", node_count);
    }
    wctx c = {nodes, sub, first, positions, indices, tris, w, 0, node_count, 0};
    emit(&c, 0);
    free(sub);
    if (c.fail) {
        free(w);
        free(tris);
        return rtp_fail(err, RTP_ERR_INVALID, "wide BVH: cannot quantize (non-finite boxes or malformed tree)");
    }
    /* The bound is loose (grid1m: 37k wide nodes for 1M BVH2 nodes), so
     * keep only what was used. */
    rtp_wide_node *fit = aligned_alloc(64, (size_t)c.count * sizeof(rtp_wide_node));
    if (fit) {
        memcpy(fit, w, (size_t)c.count * sizeof(rtp_wide_node));
        free(w);
        w = fit;
    }
    rtp_wide_fnode *fn = aligned_alloc(64, (size_t)c.count * sizeof *fn);
    if (!fn) {
        free(w);
        free(tris);
        return rtp_fail(err, RTP_ERR_NOMEM, "wide BVH: out of memory for %u nodes", c.count);
    }
    for (uint32_t n = 0; n < c.count; n++) decode_node(&w[n], &fn[n]);
    out->nodes = w;
    out->node_count = c.count;
    out->tris = tris;
    out->tri_count = tri_count;
    out->fnodes = fn;
    return RTP_OK;
}

void rtp_wide_free(rtp_wide *w)
{
    if (!w) return;
    free(w->nodes);
    free(w->tris);
    free(w->fnodes);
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

/* Slab tests of one node's children; returns the hit mask of the used
 * slots (rtp_wide_used: why), entry distances in tn (8 floats).
 * near[k] / far[k]: axis k's near and far row (0..2 lo, 3..5 hi) for this
 * ray's direction signs. */
static inline unsigned node_test(const rtp_wide_fnode *nd, const rtp_ray_pre *p, const int near[3], const int far[3],
                                 float tmin, float tmax, float *tn)
{
    const float *rows = &nd->lo[0][0];
#ifdef WIDE_AVX2
    __m256 t0 = _mm256_set1_ps(tmin), t1 = _mm256_set1_ps(tmax);
    for (int k = 0; k < 3; k++) {
        const __m256 ro = _mm256_set1_ps(p->org[k]), ri = _mm256_set1_ps(p->inv[k]);
        const __m256 tnk = _mm256_mul_ps(_mm256_sub_ps(_mm256_load_ps(rows + 8 * near[k]), ro), ri);
        const __m256 tfk = _mm256_mul_ps(_mm256_mul_ps(_mm256_sub_ps(_mm256_load_ps(rows + 8 * far[k]), ro), ri),
                                         _mm256_set1_ps(RTP_FAR_SCALE));
        t0 = _mm256_max_ps(tnk, t0); /* NaN in tnk: returns t0 */
        t1 = _mm256_min_ps(tfk, t1);
    }
    _mm256_storeu_ps(tn, t0);
    return (unsigned)_mm256_movemask_ps(_mm256_cmp_ps(t0, t1, _CMP_LE_OQ)) & rtp_wide_used(nd);
#else
    unsigned bits = 0;
    for (int i = 0; i < RTP_WIDE_WIDTH; i++) {
        float t0 = tmin, t1 = tmax;
        for (int k = 0; k < 3; k++) {
            const float tnk = (rows[8 * near[k] + i] - p->org[k]) * p->inv[k];
            const float tfk = (rows[8 * far[k] + i] - p->org[k]) * p->inv[k] * RTP_FAR_SCALE;
            t0 = tnk > t0 ? tnk : t0;
            t1 = tfk < t1 ? tfk : t1;
        }
        tn[i] = t0;
        if (t0 <= t1) bits |= 1u << i;
    }
    return bits & rtp_wide_used(nd);
#endif
}

#ifdef WIDE_AVX2
#define WRAY_ARG , &wr
#else
#define WRAY_ARG
#endif

/* Triangles [first, first + cnt) of a leaf child, block by block
 * (rtp_wide_block.h); 1 when hit improved (any: as soon as something is
 * hit). */
static inline int leaf_test(const float *tris, uint32_t first, uint32_t cnt, const rtp_ray_pre *p,
#ifdef WIDE_AVX2
                            const wray *r,
#endif
                            float tmin, rtp_hit *hit, int any)
{
    int found = 0;
    for (uint32_t s = first, e = first + cnt; s < e; s += RTP_WIDE_BLOCK) {
        const uint32_t m = e - s < RTP_WIDE_BLOCK ? e - s : RTP_WIDE_BLOCK;
        const float *blk = tris + (size_t)s * 9;
#ifdef WIDE_AVX2
        unsigned slow;
        if (block_test(blk, m, s, r, tmin, hit, any, &slow)) {
            if (any) return 1;
            found = 1;
        }
        for (; slow; slow &= slow - 1) {
            const unsigned j = (unsigned)__builtin_ctz(slow);
            if (block_lane(p, tmin, blk, m, j, s + j, hit)) {
                if (any) return 1;
                found = 1;
            }
        }
#else
        for (uint32_t j = 0; j < m; j++)
            if (block_lane(p, tmin, blk, m, j, s + j, hit)) {
                if (any) return 1;
                found = 1;
            }
#endif
    }
    return found;
}

static inline int wtraverse(const rtp_wide *w, const rtp_ray *ray, rtp_hit *hit, int any)
{
    hit->t = ray->tmax;
    hit->u = hit->v = 0;
    hit->prim = RTP_NO_HIT;
    if (!w || !w->fnodes || !rtp_ray_valid_i(ray)) return 0;
    const rtp_wide_fnode *nodes = w->fnodes;
    const float *tris = w->tris;
    rtp_ray_pre p;
    rtp_ray_prepare_i(ray, &p);
    const float tmin = ray->tmin;
    int near[3], far[3]; /* rows of a float node: 0..2 lower bounds, 3..5 upper */
    for (int k = 0; k < 3; k++) {
        near[k] = p.neg[k] ? 3 + k : k;
        far[k] = p.neg[k] ? k : 3 + k;
    }
#ifdef WIDE_AVX2
    wray wr;
    wr.k[0] = p.kx, wr.k[1] = p.ky, wr.k[2] = p.kz;
    wr.s[0] = _mm256_set1_ps(p.sx), wr.s[1] = _mm256_set1_ps(p.sy), wr.s[2] = _mm256_set1_ps(p.sz);
    for (int k = 0; k < 3; k++) wr.o[k] = _mm256_set1_ps(p.org[wr.k[k]]);
#endif
    wentry stack[RTP_WIDE_STACK_SIZE];
    int sp = 0;
    uint32_t ref = 0, cnt = 0;
    for (;;) {
        if (cnt == 0) {
            const rtp_wide_fnode *nd = &nodes[ref];
            float tn[8];
            unsigned bits = node_test(nd, &p, near, far, tmin, hit->t * RTP_CULL_SCALE, tn);
            if (bits) {
                unsigned i = (unsigned)__builtin_ctz(bits);
                bits &= bits - 1;
                if (!bits) {
                    ref = nd->child[i];
                    cnt = nd->count[i];
                    continue;
                }
                if (sp + RTP_WIDE_WIDTH > RTP_WIDE_STACK_SIZE) goto pop; /* refused trees only */
                if (any) {
                    /* Nothing is culled until the ray ends, so no order:
                     * this node's leaves right away (each may end the ray,
                     * with no stack traffic), then its inner children. */
                    unsigned inner = 0;
                    bits |= 1u << i;
                    do {
                        const unsigned j = (unsigned)__builtin_ctz(bits);
                        bits &= bits - 1;
                        if (!nd->count[j]) inner |= 1u << j;
                        else if (leaf_test(tris, nd->child[j], nd->count[j], &p WRAY_ARG, tmin, hit, 1)) return 1;
                    } while (bits);
                    if (!inner) goto pop;
                    i = (unsigned)__builtin_ctz(inner);
                    inner &= inner - 1;
                    for (; inner; inner &= inner - 1)
                        stack[sp++] = (wentry){nd->child[__builtin_ctz(inner)], 0, 0.0f};
                    ref = nd->child[i];
                    cnt = 0;
                    continue;
                }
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
        } else if (leaf_test(tris, ref, cnt, &p WRAY_ARG, tmin, hit, any) && any) {
            return 1;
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

int rtp_wide_intersect1(const rtp_wide *w, const rtp_ray *ray, rtp_hit *hit) { return wtraverse(w, ray, hit, 0); }

int rtp_wide_occluded1(const rtp_wide *w, const rtp_ray *ray)
{
    rtp_hit h;
    return wtraverse(w, ray, &h, 1);
}
