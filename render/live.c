/* live.c - see rtp_live.h. */
#include "rtp_live.h"

#include <stdlib.h>
#include <string.h>

static size_t node_size(rtp_hier_kind k) { return k == RTP_HIER_SKD ? sizeof(rtp_skd_node) : sizeof(rtp_bvh_node); }

void rtp_live_borrow(rtp_live *l, const rtp_hierarchy_view *h)
{
    rtp_live_free(l); /* a copy of the previous hierarchy, if any */
    l->kind = (rtp_hier_kind)h->rec->kind;
    l->view_nodes = h->nodes;
    l->node_count = h->rec->node_count;
    l->view_triangles = h->triangles;
    l->triangle_count = h->rec->triangle_count;
    memcpy(l->bmin, h->rec->bounds, 12);
    memcpy(l->bmax, h->rec->bounds + 3, 12);
    l->built_cost = h->rec->sah_cost;
}

rtp_status rtp_live_load(rtp_live *l, const rtp_hierarchy_view *h, rtp_error *err)
{
    rtp_live_borrow(l, h); /* releases what l held */
    size_t nb = (size_t)l->node_count * node_size(l->kind), tb = (size_t)l->triangle_count * 12;
    /* Huge pages where the system gives them: this copy is all first-touch
     * page faults (the cloth's 2.2 MB: 5-7 ms in a VM with 4 KB pages). */
    l->nodes = rtp_big_alloc(nb + 1);
    l->triangles = rtp_big_alloc(tb + 1);
    if (!l->nodes || !l->triangles) {
        rtp_live_free(l);
        return rtp_fail(err, RTP_ERR_NOMEM, "out of memory for a hierarchy of %u nodes", h->rec->node_count);
    }
    memcpy(l->nodes, h->nodes, nb);
    memcpy(l->triangles, h->triangles, tb);
    l->view_nodes = l->nodes;
    l->view_triangles = l->triangles;
    return RTP_OK;
}

void rtp_live_free(rtp_live *l)
{
    rtp_big_free(l->nodes);
    rtp_big_free(l->triangles);
    rtp_wide_free(&l->wide);
    int want = l->want_wide;
    memset(l, 0, sizeof *l);
    l->want_wide = want;
}

rtp_status rtp_live_update_wide(rtp_live *l, const float *positions, rtp_error *err)
{
    if (!l->want_wide || l->kind != RTP_HIER_BVH2 || !l->node_count) return RTP_OK;
    rtp_wide_free(&l->wide);
    return rtp_wide_build(l->view_nodes, l->node_count, positions, l->view_triangles, &l->wide, err);
}

void rtp_live_refit(rtp_live *l, const float *positions)
{
    if (!l->nodes || !l->node_count) return;
    l->refitted = 1;
    if (l->kind == RTP_HIER_SKD)
        rtp_skd_refit(l->nodes, l->node_count, positions, l->triangles, l->bmin, l->bmax);
    else
        rtp_bvh_refit(l->nodes, l->node_count, positions, l->triangles);
}

double rtp_live_cost(const rtp_live *l)
{
    if (!l->node_count) return 0;
    if (!l->refitted) return l->built_cost;
    return l->kind == RTP_HIER_SKD ? rtp_skd_sah_cost(l->view_nodes, l->node_count, l->bmin, l->bmax)
                                   : rtp_bvh_sah_cost(l->view_nodes, l->node_count);
}

rtp_status rtp_live_rebuild(rtp_live *l, const float *positions, uint32_t vertex_count, int threads, rtp_error *err)
{
    if (!l->triangles || !l->triangle_count) return RTP_OK;
    rtp_build_options bo;
    memset(&bo, 0, sizeof bo);
    bo.threads = threads;
    const uint32_t nt = l->triangle_count;
    uint32_t *order = NULL, *perm = malloc((size_t)nt * 12 + 1);
    void *nodes = NULL;
    uint32_t count = 0;
    rtp_status st = perm ? RTP_OK : rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
    rtp_bvh b;
    rtp_skd k;
    memset(&b, 0, sizeof b);
    memset(&k, 0, sizeof k);
    if (!st && l->kind == RTP_HIER_SKD) {
        st = rtp_skd_build(positions, vertex_count, l->triangles, nt, &bo, &k, err);
        nodes = k.nodes, count = k.node_count, order = k.prim_order;
    } else if (!st) {
        st = rtp_bvh_build(positions, vertex_count, l->triangles, nt, &bo, &b, err);
        nodes = b.nodes, count = b.node_count, order = b.prim_order;
    }
    if (!st) {
        /* The fresh tree owns a new leaf order: permute the triangles. */
        for (uint32_t i = 0; i < nt; i++) memcpy(perm + (size_t)i * 3, l->triangles + (size_t)order[i] * 3, 12);
        size_t nb = (size_t)count * node_size(l->kind);
        void *grown = rtp_big_alloc(nb + 1);
        if (!grown) st = rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
        else {
            rtp_big_free(l->nodes);
            l->nodes = grown;
            memcpy(l->nodes, nodes, nb);
            memcpy(l->triangles, perm, (size_t)nt * 12);
            l->node_count = count;
            l->view_nodes = l->nodes;
            if (l->kind == RTP_HIER_SKD) {
                memcpy(l->bmin, k.bmin, 12);
                memcpy(l->bmax, k.bmax, 12);
            }
            l->refitted = 1; /* new nodes: walked once */
            l->built_cost = rtp_live_cost(l);
            l->refitted = 0;
        }
    }
    free(perm);
    rtp_bvh_free(&b);
    rtp_skd_free(&k);
    return st;
}

rtp_geometry rtp_live_geometry(const rtp_live *l, const float *positions, const float *normals)
{
    rtp_geometry g;
    memset(&g, 0, sizeof g);
    if (!l->node_count) g.kind = RTP_TRACE_NONE;
    else if (l->kind == RTP_HIER_SKD) {
        g.kind = RTP_TRACE_SKD;
        g.skd_nodes = l->view_nodes;
        memcpy(g.skd_bmin, l->bmin, 12);
        memcpy(g.skd_bmax, l->bmax, 12);
    } else {
        g.nodes = l->view_nodes;
        g.node_count = l->node_count;
        g.wide = l->want_wide && l->wide.nodes ? &l->wide : NULL;
        g.kind = g.wide ? RTP_TRACE_BVH8 : RTP_TRACE_BVH2;
    }
    g.positions = positions;
    g.triangles = l->view_triangles;
    g.triangle_count = l->triangle_count;
    g.normals = normals;
    return g;
}
