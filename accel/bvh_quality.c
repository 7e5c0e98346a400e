/* bvh_quality.c - SAH cost and structural validation of a depth-first BVH.
 *
 * The validator is the gate for trees from files as well as a test oracle:
 * it reads only inside the arrays it is given, whatever they contain, and
 * checks the rules listed at rtp_bvh_validate in rtp_accel.h.
 */
#include "rtp_accel.h"

#include <math.h>

static double half_area(const float *lo, const float *hi)
{
    double e[3];
    for (int a = 0; a < 3; a++) {
        double d = (double)hi[a] - (double)lo[a];
        e[a] = d > 0.0 ? d : 0.0;
    }
    return e[0] * e[1] + e[1] * e[2] + e[2] * e[0];
}

double rtp_bvh_sah_cost(const rtp_bvh_node *nodes, uint32_t node_count)
{
    if (node_count == 0 || !nodes) return 0.0;
    double root = half_area(nodes[0].bmin, nodes[0].bmax);
    double sum_inner = 0.0, sum_leaf = 0.0;
    for (uint32_t i = 0; i < node_count; i++) {
        double a = root > 0.0 ? half_area(nodes[i].bmin, nodes[i].bmax) : 1.0;
        if (nodes[i].count) sum_leaf += a * nodes[i].count;
        else sum_inner += a;
    }
    double norm = root > 0.0 ? root : 1.0;
    return (1.0 * sum_inner + 1.0 * sum_leaf) / norm;
}

static int box_ok(const rtp_bvh_node *n)
{
    for (int a = 0; a < 3; a++)
        if (!(n->bmin[a] <= n->bmax[a])) return 0; /* also rejects NaN */
    return 1;
}

static int box_inside(const rtp_bvh_node *c, const rtp_bvh_node *p)
{
    for (int a = 0; a < 3; a++)
        if (!(c->bmin[a] >= p->bmin[a] && c->bmax[a] <= p->bmax[a])) return 0;
    return 1;
}

rtp_status rtp_bvh_validate(const rtp_bvh_node *nodes, uint32_t node_count, const float *positions,
                            uint32_t vertex_count, const uint32_t *indices, uint32_t tri_count, rtp_error *err)
{
    /* The layout: the format's one structural validator (rtp_nodes.h). */
    rtp_error e = {0};
    if (rtp_bvh_check_nodes(nodes, node_count, tri_count, &e))
        return rtp_fail(err, e.code, "bvh: %s", e.message);
    if (node_count == 0) return RTP_OK;
    if (!positions || !indices) return rtp_fail(err, RTP_ERR_USAGE, "bvh validate: NULL positions or indices");
    /* Then the geometry, node by node: with the layout valid, an inner
     * node's children are i + 1 and `offset`, and the leaves' ranges cover
     * [0, tri_count) once. */
    for (uint32_t i = 0; i < node_count; i++) {
        const rtp_bvh_node *n = &nodes[i];
        if (!box_ok(n))
            return rtp_fail(err, RTP_ERR_INVALID, "bvh node %u: box is empty, inverted or NaN", (unsigned)i);
        if (n->count == 0) {
            if (!box_inside(&nodes[i + 1], n) || !box_inside(&nodes[n->offset], n)) {
                uint32_t c = !box_inside(&nodes[i + 1], n) ? i + 1 : n->offset;
                return rtp_fail(err, RTP_ERR_INVALID, "bvh node %u: child %u box not inside its parent's",
                                (unsigned)i, (unsigned)c);
            }
            continue;
        }
        for (uint32_t t = n->offset; t < n->offset + (uint32_t)n->count; t++)
            for (int v = 0; v < 3; v++) {
                uint32_t vi = indices[3 * (size_t)t + v];
                if (vi >= vertex_count)
                    return rtp_fail(err, RTP_ERR_INVALID, "bvh node %u: triangle %u vertex %u >= %u",
                                    (unsigned)i, (unsigned)t, (unsigned)vi, (unsigned)vertex_count);
                const float *p = positions + 3 * (size_t)vi;
                for (int a = 0; a < 3; a++)
                    if (!(p[a] >= n->bmin[a] && p[a] <= n->bmax[a]))
                        return rtp_fail(err, RTP_ERR_INVALID,
                                        "bvh node %u: triangle %u vertex %u outside the leaf box", (unsigned)i,
                                        (unsigned)t, (unsigned)vi);
            }
    }
    return RTP_OK;
}
