/* compile.c - the `rtpack compile` pipeline. */
#include "rtp_compile.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static double now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

rtp_status rtp_parse_tolerance(const char *s, double *value, int *relative, rtp_error *err)
{
    char *end;
    double v = strtod(s, &end);
    *relative = 0;
    if (end == s || !isfinite(v) || v < 0)
        return rtp_fail(err, RTP_ERR_USAGE, "--tolerance: '%s' is not a non-negative number", s);
    if (strcmp(end, "%") == 0) {
        v /= 100;
        *relative = 1;
    } else if (strcmp(end, "rel") == 0) {
        *relative = 1;
    } else if (*end) {
        return rtp_fail(err, RTP_ERR_USAGE, "--tolerance: '%s': expected a number, N%% or Nrel", s);
    }
    *value = v;
    return RTP_OK;
}

rtp_status rtp_compile(rtp_scene *scene, const rtp_compile_options *opt, const char *out_path,
                       rtp_compile_stats *stats, rtp_error *err)
{
    rtp_compile_stats local;
    if (!stats) stats = &local;
    memset(stats, 0, sizeof *stats);
    rtp_status st = rtp_scene_validate(scene, err);
    if (st) return st;

    float bmin[3] = {0, 0, 0}, bmax[3] = {0, 0, 0};
    rtp_scene_bounds(scene, bmin, bmax);
    double diag = sqrt((double)(bmax[0] - bmin[0]) * (bmax[0] - bmin[0]) + (double)(bmax[1] - bmin[1]) * (bmax[1] - bmin[1]) +
                       (double)(bmax[2] - bmin[2]) * (bmax[2] - bmin[2]));
    double tol = opt->tolerance;
    if (tol < 0) tol = RTP_DEFAULT_TOLERANCE_REL * diag;
    else if (opt->tolerance_relative) tol *= diag;
    stats->tolerance = tol;

    if ((st = rtp_scene_classify(scene, tol, err))) return st;

    uint32_t nv, nt;
    rtp_scene_flat_counts(scene, &nv, &nt);
    float *pos = malloc((size_t)nv * 3 * sizeof(float) + 16);
    uint32_t *tris = malloc((size_t)nt * 3 * sizeof(uint32_t) + 16);
    if (!pos || !tris) {
        free(pos);
        free(tris);
        return rtp_fail(err, RTP_ERR_NOMEM, "out of memory for %u vertices", nv);
    }
    rtp_scene_flatten(scene, 0, pos, tris);

    rtp_pack_hier_in hier[2];
    uint32_t hcount = 0;
    rtp_bvh bvh;
    memset(&bvh, 0, sizeof bvh);
    uint32_t *leaf_tris = NULL;
    uint32_t accel = opt->accel ? opt->accel : RTP_ACCEL_BVH;
    if (accel & RTP_ACCEL_BVH) {
        rtp_build_options bo;
        memset(&bo, 0, sizeof bo);
        bo.builder = opt->builder;
        bo.threads = opt->threads;
        double t0 = now_ms();
        st = rtp_bvh_build(pos, nv, tris, nt, &bo, &bvh, err);
        stats->build_ms[RTP_HIER_BVH2] = now_ms() - t0;
        if (!st) {
            leaf_tris = malloc((size_t)nt * 3 * sizeof(uint32_t) + 16);
            if (!leaf_tris) st = rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
        }
        if (!st) {
            for (uint32_t k = 0; k < nt; k++) memcpy(leaf_tris + (size_t)k * 3, tris + (size_t)bvh.prim_order[k] * 3, 12);
            rtp_pack_hier_in *h = &hier[hcount++];
            memset(h, 0, sizeof *h);
            h->kind = RTP_HIER_BVH2;
            h->nodes = bvh.nodes;
            h->node_count = bvh.node_count;
            h->triangles = leaf_tris;
            h->triangle_count = nt;
            if (bvh.node_count) {
                memcpy(h->bounds, bvh.nodes[0].bmin, 12);
                memcpy(h->bounds + 3, bvh.nodes[0].bmax, 12);
            }
            h->sah_cost = (float)rtp_bvh_sah_cost(bvh.nodes, bvh.node_count);
            h->builder = opt->builder;
            stats->sah_cost[RTP_HIER_BVH2] = h->sah_cost;
            stats->node_count[RTP_HIER_BVH2] = bvh.node_count;
        }
    }
    if (!st) {
        rtp_pack_input in;
        memset(&in, 0, sizeof in);
        in.scene = scene;
        in.tolerance = tol;
        in.options = opt->options_string ? opt->options_string : "";
        in.hierarchy_count = hcount;
        in.hierarchies = hier;
        st = rtp_pack_write(out_path, &in, &stats->max_error, &stats->file_bytes, err);
    }
    stats->objects = scene->object_count;
    stats->frames = scene->frame_count;
    stats->vertices = nv;
    stats->triangles = nt;
    for (uint32_t i = 0; i < scene->object_count; i++) stats->class_count[scene->objects[i].cls]++;
    if (nv && scene->frame_count) stats->bytes_per_vertex_frame = (double)stats->file_bytes / ((double)nv * scene->frame_count);
    rtp_bvh_free(&bvh);
    free(leaf_tris);
    free(pos);
    free(tris);
    return st;
}
