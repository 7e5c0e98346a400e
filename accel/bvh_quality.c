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
    if (tri_count == 0) {
        if (node_count != 0)
            return rtp_fail(err, RTP_ERR_INVALID, "bvh: %u nodes for 0 triangles", (unsigned)node_count);
        return RTP_OK;
    }
    if (node_count == 0 || !nodes)
        return rtp_fail(err, RTP_ERR_INVALID, "bvh: no nodes for %u triangles", (unsigned)tri_count);
    if (!positions || !indices) return rtp_fail(err, RTP_ERR_USAGE, "bvh validate: NULL positions or indices");
    if ((uint64_t)node_count > 2 * (uint64_t)tri_count - 1)
        return rtp_fail(err, RTP_ERR_INVALID, "bvh: %u nodes exceed 2 * %u - 1", (unsigned)node_count,
                        (unsigned)tri_count);
    /* Explicit stack of (node, subtree end, depth); depth-bounded. */
    uint32_t st_i[RTP_BVH_MAX_DEPTH + 2], st_e[RTP_BVH_MAX_DEPTH + 2], st_d[RTP_BVH_MAX_DEPTH + 2];
    uint32_t sp = 0;
    uint64_t next_prim = 0;
    st_i[0] = 0;
    st_e[0] = node_count;
    st_d[0] = 0;
    sp = 1;
    while (sp) {
        sp--;
        uint32_t i = st_i[sp], e = st_e[sp], d = st_d[sp];
        const rtp_bvh_node *n = &nodes[i];
        if (d > RTP_BVH_MAX_DEPTH)
            return rtp_fail(err, RTP_ERR_INVALID, "bvh node %u: depth %u exceeds %d", (unsigned)i, (unsigned)d,
                            RTP_BVH_MAX_DEPTH);
        if (n->flags != 0)
            return rtp_fail(err, RTP_ERR_INVALID, "bvh node %u: flags %u, must be zero", (unsigned)i,
                            (unsigned)n->flags);
        if (n->axis > 2)
            return rtp_fail(err, RTP_ERR_INVALID, "bvh node %u: axis %u > 2", (unsigned)i, (unsigned)n->axis);
        if (!box_ok(n))
            return rtp_fail(err, RTP_ERR_INVALID, "bvh node %u: box is empty, inverted or NaN", (unsigned)i);
        if (n->count == 0) {
            uint32_t r = n->offset;
            if (e - i < 3 || !(r > i + 1 && r < e))
                return rtp_fail(err, RTP_ERR_INVALID,
                                "bvh node %u: right child %u outside (%u, %u) after its left subtree",
                                (unsigned)i, (unsigned)r, (unsigned)(i + 1), (unsigned)e);
            if (!box_inside(&nodes[i + 1], n) || !box_inside(&nodes[r], n)) {
                uint32_t c = !box_inside(&nodes[i + 1], n) ? i + 1 : r;
                return rtp_fail(err, RTP_ERR_INVALID, "bvh node %u: child %u box not inside its parent's",
                                (unsigned)i, (unsigned)c);
            }
            /* right first so the left subtree is visited first (pre-order) */
            st_i[sp] = r;
            st_e[sp] = e;
            st_d[sp] = d + 1;
            sp++;
            st_i[sp] = i + 1;
            st_e[sp] = r;
            st_d[sp] = d + 1;
            sp++;
            continue;
        }
        if (e != i + 1)
            return rtp_fail(err, RTP_ERR_INVALID, "bvh node %u: leaf followed by %u unreachable slots",
                            (unsigned)i, (unsigned)(e - i - 1));
        if (n->count > RTP_BVH_MAX_LEAF_SIZE)
            return rtp_fail(err, RTP_ERR_INVALID, "bvh node %u: leaf count %u > %u", (unsigned)i,
                            (unsigned)n->count, (unsigned)RTP_BVH_MAX_LEAF_SIZE);
        if (n->offset != next_prim)
            return rtp_fail(err, RTP_ERR_INVALID,
                            "bvh node %u: leaf starts at triangle %u, expected %u (leaves must cover the "
                            "triangles in order, each once)",
                            (unsigned)i, (unsigned)n->offset, (unsigned)next_prim);
        if (!rtp_range_ok(n->offset, n->count, tri_count))
            return rtp_fail(err, RTP_ERR_INVALID, "bvh node %u: triangles [%u, +%u) outside %u", (unsigned)i,
                            (unsigned)n->offset, (unsigned)n->count, (unsigned)tri_count);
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
        next_prim += n->count;
    }
    if (next_prim != tri_count)
        return rtp_fail(err, RTP_ERR_INVALID, "bvh: leaves cover %u of %u triangles", (unsigned)next_prim,
                        (unsigned)tri_count);
    return RTP_OK;
}
