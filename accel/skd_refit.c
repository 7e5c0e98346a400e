/* skd_refit.c - bottom-up plane refit of an skd tree (rtp_skd.h).
 *
 * Each subtree's triangle box is computed bottom-up; a two-child node's
 * planes become the left box's max and the right box's min on its axis, a
 * cut-off node's plane the child's extent on the cut side, and the root
 * region the union of everything. Subtrees above `grain` nodes run as OpenMP
 * tasks; min/max are exact, so the bits do not depend on threads.
 */
#include "rtp_skd.h"

#include <float.h>

typedef struct rbox {
    float lo[3], hi[3];
} rbox;

static inline float fmin2(float a, float b) { return a < b ? a : b; }
static inline float fmax2(float a, float b) { return a > b ? a : b; }

#define SKD_REFIT_GRAIN 8192u
#define SKD_REFIT_PAR_MIN 262144u

static void leaf_box(const rtp_skd_node *n, const float *pos, const uint32_t *idx, rbox *b)
{
    for (int a = 0; a < 3; a++) b->lo[a] = FLT_MAX, b->hi[a] = -FLT_MAX;
    uint32_t cnt = n->meta >> RTP_SKD_COUNT_SHIFT;
    const uint32_t *t = idx + 3 * (size_t)n->child;
    for (uint32_t k = 0; k < 3 * cnt; k++) {
        const float *p = pos + 3 * (size_t)t[k];
        for (int a = 0; a < 3; a++) {
            b->lo[a] = fmin2(b->lo[a], p[a]);
            b->hi[a] = fmax2(b->hi[a], p[a]);
        }
    }
    for (int a = 0; a < 3; a++) b->lo[a] += 0.0f, b->hi[a] += 0.0f; /* -0 -> +0 as the builder */
}

static void rec(rtp_skd_node *nodes, uint32_t i, uint32_t end, const float *pos, const uint32_t *idx, rbox *out)
{
    rtp_skd_node *n = &nodes[i];
    uint32_t axis = n->meta & 3u;
    if (axis == RTP_SKD_LEAF) {
        leaf_box(n, pos, idx, out);
        return;
    }
    uint32_t has = n->meta & (RTP_SKD_HAS_LEFT | RTP_SKD_HAS_RIGHT);
    if (has != (RTP_SKD_HAS_LEFT | RTP_SKD_HAS_RIGHT)) {
        rec(nodes, i + 1, end, pos, idx, out);
        if (has == RTP_SKD_HAS_LEFT) n->plane[0] = out->hi[axis];
        else n->plane[1] = out->lo[axis];
        return;
    }
    uint32_t r = n->child;
    rbox bl, br;
    if (end - i > SKD_REFIT_GRAIN) {
#pragma omp task shared(bl) firstprivate(nodes, i, r, pos, idx)
        rec(nodes, i + 1, r, pos, idx, &bl);
        rec(nodes, r, end, pos, idx, &br);
#pragma omp taskwait
    } else {
        rec(nodes, i + 1, r, pos, idx, &bl);
        rec(nodes, r, end, pos, idx, &br);
    }
    n->plane[0] = bl.hi[axis];
    n->plane[1] = br.lo[axis];
    for (int a = 0; a < 3; a++) {
        out->lo[a] = fmin2(bl.lo[a], br.lo[a]);
        out->hi[a] = fmax2(bl.hi[a], br.hi[a]);
    }
}

void rtp_skd_refit(rtp_skd_node *nodes, uint32_t node_count, const float *positions, const uint32_t *indices,
                   float bmin[3], float bmax[3])
{
    if (node_count == 0) return;
    rbox b;
    if (node_count >= SKD_REFIT_PAR_MIN) { /* small trees: no parallel region (see bvh_refit.c) */
#pragma omp parallel
#pragma omp single
        rec(nodes, 0, node_count, positions, indices, &b);
    } else {
        rec(nodes, 0, node_count, positions, indices, &b);
    }
    for (int a = 0; a < 3; a++) bmin[a] = b.lo[a], bmax[a] = b.hi[a];
}
