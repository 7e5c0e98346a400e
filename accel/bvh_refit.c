/* bvh_refit.c - bottom-up box refit of a depth-first BVH.
 *
 * Depth-first layout means the subtree of node i is the contiguous slot range
 * [i, end): a reverse sweep over it meets every child before its parent. The
 * top of the tree is cut into independent subtree ranges of at most `grain`
 * nodes (a function of node_count only), swept in parallel; the few nodes
 * above them are then swept sequentially, in reverse pre-order. min/max are
 * exact, so the result is the same for any thread count.
 */
#include "rtp_accel.h"

#include <stdlib.h>

#define REFIT_MAX_TOP 4096
#define REFIT_PAR_MIN 262144u

static inline float fmin2(float a, float b) { return a < b ? a : b; }
static inline float fmax2(float a, float b) { return a > b ? a : b; }

static inline void refit_leaf(rtp_bvh_node *n, const float *pos, const uint32_t *idx)
{
    float lo[3], hi[3];
    const uint32_t *t = idx + 3 * (size_t)n->offset;
    const float *p = pos + 3 * (size_t)t[0];
    for (int a = 0; a < 3; a++) lo[a] = hi[a] = p[a];
    for (uint32_t k = 1; k < 3 * (uint32_t)n->count; k++) {
        p = pos + 3 * (size_t)t[k];
        for (int a = 0; a < 3; a++) {
            lo[a] = fmin2(lo[a], p[a]);
            hi[a] = fmax2(hi[a], p[a]);
        }
    }
    /* + 0.0f turns -0 into +0, as the builders do: same bytes as a build. */
    for (int a = 0; a < 3; a++) {
        n->bmin[a] = lo[a] + 0.0f;
        n->bmax[a] = hi[a] + 0.0f;
    }
}

static inline void refit_inner(rtp_bvh_node *nodes, uint32_t i)
{
    const rtp_bvh_node *l = &nodes[i + 1], *r = &nodes[nodes[i].offset];
    for (int a = 0; a < 3; a++) {
        nodes[i].bmin[a] = fmin2(l->bmin[a], r->bmin[a]);
        nodes[i].bmax[a] = fmax2(l->bmax[a], r->bmax[a]);
    }
}

static void sweep(rtp_bvh_node *nodes, uint32_t b, uint32_t e, const float *pos, const uint32_t *idx)
{
    for (uint32_t i = e; i-- > b;) {
        if (nodes[i].count) refit_leaf(&nodes[i], pos, idx);
        else refit_inner(nodes, i);
    }
}

void rtp_bvh_refit(rtp_bvh_node *nodes, uint32_t node_count, const float *positions, const uint32_t *indices)
{
    if (node_count == 0) return;
    uint32_t grain = node_count / 64;
    if (grain < 4096) grain = 4096;
    /* Small trees refit in well under a millisecond: a parallel region would
     * cost more than it saves (and stalls when the cores are shared). */
    if (node_count <= grain || node_count < REFIT_PAR_MIN) {
        sweep(nodes, 0, node_count, positions, indices);
        return;
    }
    /* Split [0, node_count) top-down into subtree ranges <= grain. */
    uint32_t *top = malloc(2 * REFIT_MAX_TOP * sizeof *top);
    uint32_t *rb = malloc(2 * REFIT_MAX_TOP * sizeof *rb);
    if (!top || !rb) {
        free(top);
        free(rb);
        sweep(nodes, 0, node_count, positions, indices);
        return;
    }
    uint32_t *re = rb + REFIT_MAX_TOP;
    uint32_t ntop = 0, nr = 0;
    uint32_t stb[RTP_BVH_MAX_DEPTH + 2], ste[RTP_BVH_MAX_DEPTH + 2];
    uint32_t sp = 0;
    stb[sp] = 0;
    ste[sp] = node_count;
    sp++;
    int overflow = 0;
    while (sp && !overflow) {
        sp--;
        uint32_t b = stb[sp], e = ste[sp];
        if (e - b <= grain || nodes[b].count) {
            if (nr == REFIT_MAX_TOP) overflow = 1;
            else {
                rb[nr] = b;
                re[nr] = e;
                nr++;
            }
            continue;
        }
        if (ntop == 2 * REFIT_MAX_TOP || sp + 2 > RTP_BVH_MAX_DEPTH + 2) {
            overflow = 1;
            continue;
        }
        top[ntop++] = b; /* pre-order */
        uint32_t r = nodes[b].offset;
        stb[sp] = r;
        ste[sp] = e;
        sp++;
        stb[sp] = b + 1;
        ste[sp] = r;
        sp++;
    }
    if (overflow) {
        sweep(nodes, 0, node_count, positions, indices);
    } else {
#pragma omp parallel for schedule(dynamic, 1)
        for (uint32_t k = 0; k < nr; k++) sweep(nodes, rb[k], re[k], positions, indices);
        for (uint32_t k = ntop; k-- > 0;) refit_inner(nodes, top[k]);
    }
    free(top);
    free(rb);
}
