/* skd_quality.c - SAH cost and structural validation of an skd tree; the
 * rules are listed in rtp_skd.h. Both walk the tree depth-first with the
 * region of every node derived from the root box and the planes above it.
 */
#include "rtp_skd.h"

#include <math.h>

typedef struct walk {
    uint32_t i, end, depth;
    float lo[3], hi[3];
} walk;

#define SKD_STACK (2 * RTP_SKD_MAX_DEPTH + 4)

static inline float fmin2(float a, float b) { return a < b ? a : b; }
static inline float fmax2(float a, float b) { return a > b ? a : b; }

static double half_area(const float *lo, const float *hi)
{
    double e[3];
    for (int a = 0; a < 3; a++) {
        double d = (double)hi[a] - (double)lo[a];
        e[a] = d > 0.0 ? d : 0.0;
    }
    return e[0] * e[1] + e[1] * e[2] + e[2] * e[0];
}

/* Child regions of an inner node w; returns the number of children (1, 2)
 * with the first at c[0] (slot i + 1) and the second at c[1]. */
static int children(const rtp_skd_node *n, const walk *w, walk c[2])
{
    uint32_t a = n->meta & 3u;
    uint32_t has = n->meta & (RTP_SKD_HAS_LEFT | RTP_SKD_HAS_RIGHT);
    c[0] = *w;
    c[0].i = w->i + 1;
    c[0].depth = w->depth + 1;
    if (has == (RTP_SKD_HAS_LEFT | RTP_SKD_HAS_RIGHT)) {
        c[1] = c[0];
        c[0].end = n->child;
        c[1].i = n->child;
        c[0].hi[a] = fmin2(c[0].hi[a], n->plane[0]);
        c[1].lo[a] = fmax2(c[1].lo[a], n->plane[1]);
        return 2;
    }
    if (has == RTP_SKD_HAS_LEFT) c[0].hi[a] = fmin2(c[0].hi[a], n->plane[0]);
    else c[0].lo[a] = fmax2(c[0].lo[a], n->plane[1]);
    return 1;
}

double rtp_skd_sah_cost(const rtp_skd_node *nodes, uint32_t node_count, const float bmin[3], const float bmax[3])
{
    if (!nodes || node_count == 0) return 0.0;
    double root = half_area(bmin, bmax);
    double sum = 0.0;
    walk st[SKD_STACK];
    uint32_t sp = 0;
    st[sp++] = (walk){0, node_count, 0, {bmin[0], bmin[1], bmin[2]}, {bmax[0], bmax[1], bmax[2]}};
    while (sp) {
        walk w = st[--sp];
        const rtp_skd_node *n = &nodes[w.i];
        double a = root > 0.0 ? half_area(w.lo, w.hi) : 1.0;
        if ((n->meta & 3u) == RTP_SKD_LEAF) {
            sum += a * (double)(n->meta >> RTP_SKD_COUNT_SHIFT);
            continue;
        }
        sum += a;
        walk c[2];
        int k = children(n, &w, c);
        if (sp + 2 > SKD_STACK) return INFINITY; /* deeper than any valid tree */
        for (int j = k; j-- > 0;) st[sp++] = c[j];
    }
    return sum / (root > 0.0 ? root : 1.0);
}

rtp_status rtp_skd_validate(const rtp_skd_node *nodes, uint32_t node_count, const float bmin[3], const float bmax[3],
                            const float *positions, uint32_t vertex_count, const uint32_t *indices,
                            uint32_t tri_count, rtp_error *err)
{
    /* The layout: the format's one structural validator (rtp_nodes.h). */
    rtp_error e = {0};
    if (rtp_skd_check_nodes(nodes, node_count, tri_count, &e)) return rtp_fail(err, e.code, "skd: %s", e.message);
    if (node_count == 0) return RTP_OK;
    if (!bmin || !bmax || !positions || !indices)
        return rtp_fail(err, RTP_ERR_USAGE, "skd validate: NULL argument");
    const int bad = rtp_box_bad_axis(bmin, bmax);
    if (bad >= 0) return rtp_fail(err, RTP_ERR_INVALID, "skd: root box axis %d is not finite and ordered", bad);
    /* Then the geometry: every leaf's vertices inside the region the planes
     * above it cut, walked with the layout already known to be a tree of
     * bounded depth. */
    walk st[SKD_STACK];
    uint32_t sp = 0;
    st[sp++] = (walk){0, node_count, 0, {bmin[0], bmin[1], bmin[2]}, {bmax[0], bmax[1], bmax[2]}};
    while (sp) {
        walk w = st[--sp];
        const rtp_skd_node *n = &nodes[w.i];
        if ((n->meta & 3u) == RTP_SKD_LEAF) {
            const uint32_t cnt = n->meta >> RTP_SKD_COUNT_SHIFT;
            for (uint32_t t = n->child; t < n->child + cnt; t++)
                for (int v = 0; v < 3; v++) {
                    uint32_t vi = indices[3 * (size_t)t + v];
                    if (vi >= vertex_count)
                        return rtp_fail(err, RTP_ERR_INVALID, "skd node %u: triangle %u vertex %u >= %u",
                                        (unsigned)w.i, (unsigned)t, (unsigned)vi, (unsigned)vertex_count);
                    const float *p = positions + 3 * (size_t)vi;
                    for (int a = 0; a < 3; a++)
                        if (!(p[a] >= w.lo[a] && p[a] <= w.hi[a]))
                            return rtp_fail(err, RTP_ERR_INVALID,
                                            "skd node %u: triangle %u vertex %u outside the leaf region on axis %d "
                                            "(planes above it inconsistent)",
                                            (unsigned)w.i, (unsigned)t, (unsigned)vi, a);
                }
            continue;
        }
        if (!isfinite(n->plane[0]) || !isfinite(n->plane[1]))
            return rtp_fail(err, RTP_ERR_INVALID, "skd node %u: plane not finite", (unsigned)w.i);
        walk c[2];
        int k = children(n, &w, c);
        for (int j = k; j-- > 0;) st[sp++] = c[j];
    }
    return RTP_OK;
}
