/* bvh_wide.c - BVH2 -> BVH8 collapse with quantized child boxes, and the
 * wide single-ray traversal (rtp_wide.h documents the node and the
 * encoding).
 *
 * Traversal: one node = eight child slab tests on eight AVX2 lanes. Child
 * bounds are decoded with one FMA (q * scale + origin, exactly the encoder's
 * fmaf), then the slab test is the BVH2's (rtp_slab: (b - o) * inv, far
 * distance times 1 + 2 gamma(3), NaN-keeping max/min with the accumulator
 * as the second operand of max_ps/min_ps, which is the operand returned on
 * NaN). Hit children go on the stack sorted by entry distance, closest on
 * top; an entry beyond the closest hit so far is dropped on pop. Leaves use
 * the same inlined watertight test and tie rule as every other mode. */
#include "rtp_accel_internal.h"
#include "rtp_wide.h"

#include <stdlib.h>
#include <string.h>

#if !defined(RTPACK_NO_SIMD) && defined(__AVX2__) && defined(__FMA__)
#define WIDE_AVX2 1
#include <immintrin.h>
#endif

/* ---------------------------------------------------------------- build */

typedef struct wctx {
    const rtp_bvh_node *b;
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

static uint32_t emit(wctx *c, uint32_t n)
{
    const rtp_bvh_node *b = c->b;
    uint32_t slot[RTP_WIDE_WIDTH];
    int m;
    if (b[n].count) {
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
                if (b[slot[i]].count) continue;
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
        if (b[slot[i]].count) {
            w.child[i] = b[slot[i]].offset;
            w.count[i] = (uint8_t)b[slot[i]].count;
        }
    c->w[me] = w;
    for (int i = 0; i < m && !c->fail; i++)
        if (!b[slot[i]].count) {
            uint32_t ci = emit(c, slot[i]);
            c->w[me].child[i] = ci;
        }
    return me;
}

rtp_status rtp_wide_build(const rtp_bvh_node *nodes, uint32_t node_count, rtp_wide *out, rtp_error *err)
{
    memset(out, 0, sizeof *out);
    if (!nodes || node_count == 0) return rtp_fail(err, RTP_ERR_USAGE, "wide BVH: empty BVH2");
    /* Each wide node consumes at least one distinct BVH2 inner node (or the
     * single root leaf), so node_count bounds the output. */
    size_t bytes = (size_t)node_count * sizeof(rtp_wide_node);
    rtp_wide_node *w = aligned_alloc(64, bytes);
    if (!w) return rtp_fail(err, RTP_ERR_NOMEM, "wide BVH: out of memory for %u nodes", node_count);
    wctx c = {nodes, w, 0, node_count, 0};
    emit(&c, 0);
    if (c.fail) {
        free(w);
        return rtp_fail(err, RTP_ERR_INVALID, "wide BVH: cannot quantize (non-finite boxes or malformed tree)");
    }
    out->nodes = w;
    out->node_count = c.count;
    return RTP_OK;
}

void rtp_wide_free(rtp_wide *w)
{
    if (!w) return;
    free(w->nodes);
    memset(w, 0, sizeof *w);
}

static void decode(const rtp_wide_node *n, int i, float lo[3], float hi[3])
{
    for (int k = 0; k < 3; k++) {
        lo[k] = fmaf((float)n->qlo[k][i], n->scale[k], n->origin[k]);
        hi[k] = fmaf((float)n->qhi[k][i], n->scale[k], n->origin[k]);
    }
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

rtp_status rtp_wide_check(const rtp_wide_node *wide, uint32_t wide_count, const float *positions,
                          uint32_t vertex_count, const uint32_t *indices, uint32_t tri_count, rtp_error *err)
{
    /* Structure first (child > parent makes the reverse sweep below valid),
     * then the content box of every node's subtree bottom-up, then every
     * decoded child box must contain its child's content. */
    for (uint32_t n = 0; n < wide_count; n++) {
        const rtp_wide_node *w = &wide[n];
        if (w->nchild < 1 || w->nchild > RTP_WIDE_WIDTH)
            return rtp_fail(err, RTP_ERR_INVALID, "wide node %u: nchild %u", n, w->nchild);
        for (int r = 0; r < 15; r++)
            if (w->reserved[r]) return rtp_fail(err, RTP_ERR_INVALID, "wide node %u: reserved byte %d", n, r);
        for (int i = w->nchild; i < RTP_WIDE_WIDTH; i++)
            if (w->child[i] || w->count[i] || w->qlo[0][i] || w->qhi[0][i] || w->qlo[1][i] || w->qhi[1][i] ||
                w->qlo[2][i] || w->qhi[2][i])
                return rtp_fail(err, RTP_ERR_INVALID, "wide node %u: unused slot %d not zero", n, i);
        for (int i = 0; i < w->nchild; i++) {
            if (w->count[i]) {
                if (w->child[i] > tri_count || w->count[i] > tri_count - w->child[i])
                    return rtp_fail(err, RTP_ERR_INVALID, "wide node %u child %d: triangles out of range", n, i);
            } else if (w->child[i] <= n || w->child[i] >= wide_count) {
                return rtp_fail(err, RTP_ERR_INVALID, "wide node %u child %d: index %u", n, i, w->child[i]);
            }
        }
    }
    float(*box)[6] = malloc((size_t)(wide_count ? wide_count : 1) * sizeof *box);
    if (!box) return rtp_fail(err, RTP_ERR_NOMEM, "wide check: out of memory");
    rtp_status st = RTP_OK;
    for (uint32_t n = wide_count; n-- > 0 && st == RTP_OK;) {
        const rtp_wide_node *w = &wide[n];
        float lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
        for (int i = 0; i < w->nchild && st == RTP_OK; i++) {
            float clo[3] = {INFINITY, INFINITY, INFINITY}, chi[3] = {-INFINITY, -INFINITY, -INFINITY};
            if (w->count[i]) {
                if (!grow_tris(positions, vertex_count, indices, w->child[i], w->count[i], clo, chi))
                    st = rtp_fail(err, RTP_ERR_INVALID, "wide node %u child %d: vertex index", n, i);
            } else {
                for (int k = 0; k < 3; k++) clo[k] = box[w->child[i]][k], chi[k] = box[w->child[i]][3 + k];
            }
            float dlo[3], dhi[3];
            decode(w, i, dlo, dhi);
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

/* Slab tests of one node's children; returns the hit mask, entry distances
 * in tn (8 floats). */
static inline unsigned node_test(const rtp_wide_node *nd, const rtp_ray_pre *p, const size_t noff[3],
                                 const size_t foff[3], float tmin, float tmax, float *tn)
{
#ifdef WIDE_AVX2
    const uint8_t *base = (const uint8_t *)nd;
    __m256 t0 = _mm256_set1_ps(tmin), t1 = _mm256_set1_ps(tmax);
    for (int k = 0; k < 3; k++) {
        const __m256 s = _mm256_broadcast_ss(&nd->scale[k]), o = _mm256_broadcast_ss(&nd->origin[k]);
        const __m256 qn = _mm256_cvtepi32_ps(_mm256_cvtepu8_epi32(_mm_loadl_epi64((const __m128i *)(base + noff[k]))));
        const __m256 qf = _mm256_cvtepi32_ps(_mm256_cvtepu8_epi32(_mm_loadl_epi64((const __m128i *)(base + foff[k]))));
        const __m256 ro = _mm256_set1_ps(p->org[k]), ri = _mm256_set1_ps(p->inv[k]);
        const __m256 tnk = _mm256_mul_ps(_mm256_sub_ps(_mm256_fmadd_ps(qn, s, o), ro), ri);
        const __m256 tfk = _mm256_mul_ps(_mm256_mul_ps(_mm256_sub_ps(_mm256_fmadd_ps(qf, s, o), ro), ri),
                                         _mm256_set1_ps(RTP_FAR_SCALE));
        t0 = _mm256_max_ps(tnk, t0); /* NaN in tnk: returns t0 */
        t1 = _mm256_min_ps(tfk, t1);
    }
    const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    const __m256 valid = _mm256_castsi256_ps(_mm256_cmpgt_epi32(_mm256_set1_epi32(nd->nchild), lane));
    const __m256 hitm = _mm256_and_ps(_mm256_cmp_ps(t0, t1, _CMP_LE_OQ), valid);
    _mm256_storeu_ps(tn, t0);
    return (unsigned)_mm256_movemask_ps(hitm);
#else
    unsigned bits = 0;
    for (int i = 0; i < nd->nchild; i++) {
        float t0 = tmin, t1 = tmax;
        for (int k = 0; k < 3; k++) {
            const uint8_t qn = *((const uint8_t *)nd + noff[k] + i), qf = *((const uint8_t *)nd + foff[k] + i);
            float tnk = (fmaf((float)qn, nd->scale[k], nd->origin[k]) - p->org[k]) * p->inv[k];
            float tfk = (fmaf((float)qf, nd->scale[k], nd->origin[k]) - p->org[k]) * p->inv[k] * RTP_FAR_SCALE;
            t0 = tnk > t0 ? tnk : t0;
            t1 = tfk < t1 ? tfk : t1;
        }
        tn[i] = t0;
        if (t0 <= t1) bits |= 1u << i;
    }
    return bits;
#endif
}

static int wtraverse(const rtp_wide_node *nodes, const float *pos, const uint32_t *idx, const rtp_ray *ray,
                     rtp_hit *hit, int any)
{
    hit->t = ray->tmax;
    hit->u = hit->v = 0;
    hit->prim = RTP_NO_HIT;
    if (!nodes || !rtp_ray_valid(ray)) return 0;
    rtp_ray_pre p;
    rtp_ray_prepare(ray, &p);
    const float tmin = ray->tmin;
    size_t noff[3], foff[3];
    for (int k = 0; k < 3; k++) {
        const size_t lo = offsetof(rtp_wide_node, qlo) + (size_t)k * RTP_WIDE_WIDTH;
        const size_t hi = offsetof(rtp_wide_node, qhi) + (size_t)k * RTP_WIDE_WIDTH;
        noff[k] = p.neg[k] ? hi : lo;
        foff[k] = p.neg[k] ? lo : hi;
    }
    wentry stack[RTP_WIDE_STACK_SIZE];
    int sp = 0;
    uint32_t ref = 0, cnt = 0;
    for (;;) {
        if (cnt == 0) {
            const rtp_wide_node *nd = &nodes[ref];
            float tn[8];
            unsigned bits = node_test(nd, &p, noff, foff, tmin, hit->t * RTP_CULL_SCALE, tn);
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
            for (uint32_t i = ref, e = ref + cnt; i < e; i++)
                if (rtp_tri_update(&p, tmin, pos, idx, i, hit) && any) return 1;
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

int rtp_wide_intersect1(const rtp_wide_node *nodes, const float *positions, const uint32_t *indices,
                        const rtp_ray *ray, rtp_hit *hit)
{
    return wtraverse(nodes, positions, indices, ray, hit, 0);
}

int rtp_wide_occluded1(const rtp_wide_node *nodes, const float *positions, const uint32_t *indices,
                       const rtp_ray *ray)
{
    rtp_hit h;
    return wtraverse(nodes, positions, indices, ray, &h, 1);
}
