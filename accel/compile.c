/* compile.c - the `rtpack compile` pipeline. */
#include "rtp_accel_internal.h"
#include "rtp_compile.h"
#include "rtp_skd.h"

#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

/* Compiles retried on a finer grid at most (see rtp_compile). */
#define RTP_GRID_RETRIES 6

static double now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

/* One built hierarchy of either kind, owning its arrays. */
typedef struct tree {
    rtp_hier_kind kind;
    void *nodes;
    uint32_t node_count;
    uint32_t *leaf_tris;      /* leaf order */
    float bounds[6];
    double cost;
} tree;

/* Frees an array a builder of this kind returned: rtp_bvh_build's nodes
 * and prim_order come from rtp_big_alloc, rtp_skd_build's from malloc. */
static void builder_free(rtp_hier_kind kind, void *p)
{
    if (kind == RTP_HIER_BVH2) rtp_big_free(p);
    else free(p);
}

static void tree_free(tree *t)
{
    builder_free(t->kind, t->nodes);
    rtp_big_free(t->leaf_tris);
    memset(t, 0, sizeof *t);
}

static size_t node_size(rtp_hier_kind k) { return k == RTP_HIER_SKD ? sizeof(rtp_skd_node) : sizeof(rtp_bvh_node); }

static rtp_status tree_build(rtp_hier_kind kind, const float *pos, uint32_t nv, const uint32_t *tris, uint32_t nt,
                             const rtp_build_options *bo, tree *t, rtp_error *err)
{
    memset(t, 0, sizeof *t);
    t->kind = kind;
    uint32_t *order;
    rtp_status st;
    if (kind == RTP_HIER_BVH2) {
        rtp_bvh b;
        st = rtp_bvh_build(pos, nv, tris, nt, bo, &b, err);
        if (st) return st;
        t->nodes = b.nodes;
        t->node_count = b.node_count;
        order = b.prim_order;
        if (b.node_count) {
            memcpy(t->bounds, b.nodes[0].bmin, 12);
            memcpy(t->bounds + 3, b.nodes[0].bmax, 12);
        }
        t->cost = rtp_bvh_sah_cost(b.nodes, b.node_count);
    } else {
        rtp_skd k;
        st = rtp_skd_build(pos, nv, tris, nt, bo, &k, err);
        if (st) return st;
        t->nodes = k.nodes;
        t->node_count = k.node_count;
        order = k.prim_order;
        memcpy(t->bounds, k.bmin, 12);
        memcpy(t->bounds + 3, k.bmax, 12);
        t->cost = rtp_skd_sah_cost(k.nodes, k.node_count, k.bmin, k.bmax);
    }
    t->leaf_tris = rtp_big_alloc((size_t)nt * 12 + 16);
    if (t->leaf_tris) {
        /* a gather from all over tris: parallel, like the build it follows */
        int threads = rtp_accel_threads_(bo ? bo->threads : 0);
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1 && nt >= 262144)
        for (uint32_t k = 0; k < nt; k++) memcpy(t->leaf_tris + (size_t)k * 3, tris + (size_t)order[k] * 3, 12);
    }
    builder_free(kind, order);
    if (!t->leaf_tris) {
        tree_free(t);
        return rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
    }
    return RTP_OK;
}

/* SAH cost of key's tree refitted to pos (work: scratch of node_count nodes). */
static double refit_cost(const tree *key, const float *pos, void *work)
{
    memcpy(work, key->nodes, (size_t)key->node_count * node_size(key->kind));
    if (key->kind == RTP_HIER_BVH2) {
        rtp_bvh_refit(work, key->node_count, pos, key->leaf_tris);
        return rtp_bvh_sah_cost(work, key->node_count);
    }
    float bmin[3], bmax[3];
    rtp_skd_refit(work, key->node_count, pos, key->leaf_tris, bmin, bmax);
    return rtp_skd_sah_cost(work, key->node_count, bmin, bmax);
}

typedef struct keyframe {
    tree t;
    uint32_t start;
    double worst;
    uint32_t worst_frame;
    double worst_cost;
} keyframe;

/* Appends k to *kf (count *n), which then owns its tree; 0 when out of
 * memory (k still the caller's). */
static int push_keyframe(keyframe **kf, uint32_t *n, const keyframe *k)
{
    keyframe *g = realloc(*kf, (*n + 1) * sizeof **kf);
    if (!g) return 0;
    *kf = g;
    (*kf)[(*n)++] = *k;
    return 1;
}

/* Refits through every decoded frame (what the player sees) and stores a
 * rebuilt hierarchy wherever refit cost / fresh cost would exceed K.
 * Appends to *kf (count *n). */
/* Progress of one attempt's hierarchy stage: frames over all kinds. */
typedef struct stage_progress {
    const rtp_progress_cb *cb;
    const char *stage;
    uint64_t base, total;
} stage_progress;

static rtp_status keyframes_for(rtp_hier_kind kind, const rtp_pack *view, const uint32_t *tris, double K,
                                int animated, const rtp_build_options *bo, keyframe **kf, uint32_t *n, double *build_ms,
                                const stage_progress *sp, rtp_error *err)
{
    const rtp_meta *m = rtp_pack_meta(view);
    const uint32_t nv = m->vertex_count, nt = m->triangle_count, nf = m->frame_count;
    float *pos = malloc((size_t)nv * 12 + 16);
    rtp_frame_decoder *d = NULL;
    void *work = NULL;
    rtp_status st = pos ? rtp_frame_decoder_create(view, &d, err) : rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
    if (!st) st = rtp_frame_decoder_decode(d, 0, pos, err);
    keyframe cur;
    memset(&cur, 0, sizeof cur);
    if (!st) {
        double t0 = now_ms();
        st = tree_build(kind, pos, nv, tris, nt, bo, &cur.t, err);
        *build_ms = now_ms() - t0;
    }
    cur.worst = 1;
    cur.worst_cost = cur.t.cost;
    if (!st && !(work = malloc((size_t)cur.t.node_count * node_size(kind) + 64)))
        st = rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
    /* Fresh builds to measure the true ratio: every `stride` frames, where
     * stride keeps triangles x checked frames within the budget, and at
     * every frame whose estimate (fresh cost as last measured) exceeds K. */
    const double checks = nf > 1 ? (double)nt * (nf - 1) / RTP_EXACT_KEYFRAME_BUDGET : 1;
    const uint32_t stride = checks <= 1 ? 1u : (uint32_t)ceil(checks);
    double c_fresh = cur.t.cost;
    if (!st) rtp_progress(sp->cb, sp->stage, sp->base + 1, sp->total);
    for (uint32_t f = 1; f < nf && !st && animated && nt && cur.t.cost > 0; f++) {
        if (f > 1) rtp_progress(sp->cb, sp->stage, sp->base + f, sp->total);
        if ((st = rtp_frame_decoder_decode(d, f, pos, err))) break;
        double c_ref = refit_cost(&cur.t, pos, work);
        double ratio = c_ref / c_fresh; /* estimate: fresh cost as last measured */
        if (isfinite(K) && ((f - cur.start) % stride == 0 || ratio > K)) {
            tree fresh;
            if ((st = tree_build(kind, pos, nv, tris, nt, bo, &fresh, err))) break;
            ratio = fresh.cost > 0 ? c_ref / fresh.cost : 1;
            if (fresh.cost > 0) c_fresh = fresh.cost;
            if (ratio > K) {
                void *w2 = realloc(work, (size_t)fresh.node_count * node_size(kind) + 64);
                if (w2) work = w2;
                if (!w2 || !push_keyframe(kf, n, &cur)) {
                    tree_free(&fresh);
                    st = rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
                    break;
                }
                memset(&cur, 0, sizeof cur);
                cur.t = fresh;
                cur.start = f;
                cur.worst = 1;
                cur.worst_frame = f;
                cur.worst_cost = fresh.cost;
                continue;
            }
            tree_free(&fresh);
        }
        if (ratio > cur.worst) {
            cur.worst = ratio;
            cur.worst_frame = f;
            cur.worst_cost = c_ref;
        }
    }
    /* every frame counted, also those a static scene does not refit */
    if (!st) rtp_progress(sp->cb, sp->stage, sp->base + nf, sp->total);
    if (!st) {
        if (push_keyframe(kf, n, &cur)) memset(&cur, 0, sizeof cur);
        else st = rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
    }
    tree_free(&cur.t);
    free(work);
    free(pos);
    rtp_frame_decoder_free(d);
    return st;
}

/* One coding of the frames and the keyframe search over them. */
typedef struct attempt {
    rtp_pack_prepared *pp;
    keyframe *kf;
    uint32_t nkf;
    uint32_t first[3], count[3]; /* by rtp_hier_kind: its keyframes in kf */
    double build_ms[3];
    double encode_ms, keyframe_ms;
    double grid_tolerance;
    uint64_t frame_bytes;        /* FRAME_DATA */
    uint64_t extra_bytes;        /* hierarchies after each kind's first */
    uint64_t bytes;              /* FRAME_DATA + all hierarchies (nodes, leaf triangles) */
} attempt;

static void attempt_free(attempt *a)
{
    for (uint32_t i = 0; i < a->nkf; i++) tree_free(&a->kf[i].t);
    free(a->kf);
    rtp_pack_prepared_free(a->pp);
    memset(a, 0, sizeof *a);
}

/* try: 0 for the grid asked for, N for the N-th finer one (the stage
 * names say which). */
static rtp_status run_attempt(rtp_pack_input *in, const uint32_t *tris, double K, int animated, uint32_t accel,
                              const rtp_build_options *bo, const rtp_progress_cb *cb, int try, attempt *a,
                              rtp_error *err)
{
    memset(a, 0, sizeof *a);
    char enc[64], hier[64];
    snprintf(enc, sizeof enc, try ? "encode, finer grid %d" : "encode", try);
    snprintf(hier, sizeof hier, try ? "hierarchies, finer grid %d" : "hierarchies", try);
    in->progress = *cb;
    in->progress_stage = enc;
    double t0 = now_ms();
    rtp_status st = rtp_pack_prepare(in, &a->pp, err);
    a->encode_ms = now_ms() - t0;
    in->progress_stage = NULL;
    if (st) return st;
    const rtp_pack *view = rtp_pack_prepared_view(a->pp);
    const uint32_t nt = rtp_pack_meta(view)->triangle_count, nf = rtp_pack_meta(view)->frame_count;
    int kinds = 0;
    for (int k = RTP_HIER_BVH2; k <= RTP_HIER_SKD; k++) kinds += (accel & (k == RTP_HIER_BVH2 ? RTP_ACCEL_BVH : RTP_ACCEL_SKD)) != 0;
    stage_progress sp = {cb, hier, 0, (uint64_t)nf * (uint64_t)kinds};
    rtp_progress(cb, hier, 0, sp.total);
    t0 = now_ms();
    for (int k = RTP_HIER_BVH2; k <= RTP_HIER_SKD && !st; k++) {
        if (!(accel & (k == RTP_HIER_BVH2 ? RTP_ACCEL_BVH : RTP_ACCEL_SKD))) continue;
        a->first[k] = a->nkf;
        st = keyframes_for((rtp_hier_kind)k, view, tris, K, animated, bo, &a->kf, &a->nkf, &a->build_ms[k], &sp, err);
        a->count[k] = a->nkf - a->first[k];
        sp.base += nf;
    }
    a->keyframe_ms = now_ms() - t0;
    a->frame_bytes = rtp_pack_frame_data_size(view);
    a->bytes = a->frame_bytes;
    for (int k = RTP_HIER_BVH2; k <= RTP_HIER_SKD; k++)
        for (uint32_t i = a->first[k]; i < a->first[k] + a->count[k]; i++) {
            const uint64_t b = (uint64_t)a->kf[i].t.node_count * node_size(a->kf[i].t.kind) + (uint64_t)nt * 12;
            a->bytes += b;
            if (i > a->first[k]) a->extra_bytes += b;
        }
    return st;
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
    /* In double: the extent of finite floats can exceed FLT_MAX (from -3e38
     * to 3e38), where a float difference is inf, the tolerance became inf
     * and every motion was dropped. Such a scene cannot be stored (extents,
     * the quantization grid and the tolerance are floats in the file), so it
     * is refused. */
    double ext[3], diag2 = 0;
    for (int k = 0; k < 3; k++) {
        ext[k] = (double)bmax[k] - (double)bmin[k];
        diag2 += ext[k] * ext[k];
    }
    double diag = sqrt(diag2);
    for (int k = 0; k < 3; k++)
        if (!(ext[k] <= FLT_MAX))
            return rtp_fail(err, RTP_ERR_INVALID,
                            "scene: extent %.9g along %c (from %.9g to %.9g) is not finite in float (more than %g)", ext[k],
                            "xyz"[k], (double)bmin[k], (double)bmax[k], (double)FLT_MAX);
    double tol = opt->tolerance;
    if (tol < 0) tol = RTP_DEFAULT_TOLERANCE_REL * diag;
    else if (opt->tolerance_relative) tol *= diag;
    if (!(tol <= FLT_MAX))
        return rtp_fail(err, RTP_ERR_INVALID, "scene: tolerance %.9g (bounding diagonal %.9g) is not finite in float", tol,
                        diag);
    stats->tolerance = tol;
    double K = opt->rebuild_threshold;
    if (K == 0) K = RTP_DEFAULT_REBUILD_THRESHOLD;
    if (!(K >= 1)) /* K < 1 would store a hierarchy at every frame; NaN means nothing */
        return rtp_fail(err, RTP_ERR_USAGE, "rebuild threshold %g: expected >= 1, 0 (default) or RTP_REBUILD_THRESHOLD_NEVER", K);
    stats->rebuild_threshold = K;

    rtp_progress(&opt->progress, "classify", 0, 1);
    if ((st = rtp_scene_classify(scene, tol, err))) return st;
    rtp_progress(&opt->progress, "classify", 1, 1);

    uint32_t nv, nt;
    rtp_scene_flat_counts(scene, &nv, &nt);
    uint32_t *tris = malloc((size_t)nt * 3 * sizeof(uint32_t) + 16);
    if (!tris) return rtp_fail(err, RTP_ERR_NOMEM, "out of memory for %u triangles", nt);
    rtp_scene_flatten(scene, 0, NULL, tris);

    /* Frames first: hierarchies are built over the decoded positions. */
    rtp_pack_input in;
    memset(&in, 0, sizeof in);
    in.scene = scene;
    in.tolerance = tol;
    in.options = opt->options_string ? opt->options_string : "";
    in.frames = opt->frames;
    in.rebuild_threshold = isfinite(K) ? (float)K : 0;

    int animated = 0;
    for (uint32_t i = 0; i < scene->object_count; i++)
        animated |= scene->objects[i].cls == RTP_CLASS_RIGID || scene->objects[i].cls == RTP_CLASS_DEFORMING;
    rtp_build_options bo;
    memset(&bo, 0, sizeof bo);
    bo.builder = opt->builder;
    bo.threads = opt->threads;
    const uint32_t accel = opt->accel ? opt->accel : RTP_ACCEL_BVH;

    /* The tolerance is a bound, and a finer grid always meets it. A grid
     * coarser than the mesh's triangles makes decoded frames jitter by a
     * step; refit then degrades past K within a frame and nearly every frame
     * stores a hierarchy (the twist sample at 1e-2 of the diagonal: 60
     * keyframes, 35 MB, against 0.8 MB at 1e-3). So when the keyframes after
     * each kind's first outweigh the frame data, the frames are coded again
     * on a grid of half the step, until they no longer do (at most
     * RTP_GRID_RETRIES times), and the smallest file is kept. Sizes only, so
     * the choice is deterministic. */
    attempt best, cur;
    memset(&best, 0, sizeof best);
    double gtol = tol;
    for (int tries = 0; !st; tries++) {
        in.grid_tolerance = gtol;
        rtp_error e2 = {0};
        st = run_attempt(&in, tris, K, animated, accel, &bo, &opt->progress, tries, &cur, tries ? &e2 : err);
        stats->encode_ms += cur.encode_ms;
        stats->keyframe_ms += cur.keyframe_ms;
        if (st) {
            attempt_free(&cur);
            if (tries) st = RTP_OK; /* a failed retry (out of memory): keep the file already made */
            break;
        }
        cur.grid_tolerance = gtol;
        const int quantized = rtp_pack_meta(rtp_pack_prepared_view(cur.pp))->frame_encoding == RTP_FRAME_QUANTIZED;
        const int more = quantized && tries < RTP_GRID_RETRIES && cur.extra_bytes > cur.frame_bytes;
        /* A retry's grid may have become too fine to quantize (LOSSLESS):
         * that is not the grid asked for, so it never wins. */
        if (!tries || (quantized && cur.bytes < best.bytes)) {
            attempt_free(&best);
            best = cur;
        } else {
            attempt_free(&cur);
        }
        if (!more) break;
        gtol *= 0.5;
    }
    if (!st && best.grid_tolerance < tol)
        rtp_scene_warn(scene,
                       "tolerance %.3g: frames coded on a grid for %.3g instead (max error %.3g); on the coarser grid "
                       "decoded triangles jittered, refit degraded within frames and keyframe hierarchies outweighed "
                       "the frame data",
                       tol, best.grid_tolerance, rtp_pack_meta(rtp_pack_prepared_view(best.pp))->max_error);
    rtp_pack_prepared *pp = best.pp;
    const rtp_pack *view = pp ? rtp_pack_prepared_view(pp) : NULL;
    keyframe *kf = best.kf;
    const uint32_t nkf = best.nkf;
    stats->grid_tolerance = best.grid_tolerance;
    for (int k = RTP_HIER_BVH2; k <= RTP_HIER_SKD && !st; k++) {
        if (!best.count[k]) continue;
        const uint32_t first = best.first[k];
        stats->keyframes[k] = best.count[k];
        stats->build_ms[k] = best.build_ms[k];
        stats->sah_cost[k] = kf[first].t.cost;
        stats->node_count[k] = kf[first].t.node_count;
        for (uint32_t i = first; i < first + best.count[k]; i++) stats->worst_ratio[k] = fmax(stats->worst_ratio[k], kf[i].worst);
    }

    if (!st) {
        rtp_pack_hier_in *hier = calloc(nkf ? nkf : 1, sizeof *hier);
        if (!hier) st = rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
        for (uint32_t i = 0; i < nkf && !st; i++) {
            rtp_pack_hier_in *h = &hier[i];
            h->kind = kf[i].t.kind;
            h->start_frame = kf[i].start;
            h->nodes = kf[i].t.nodes;
            h->node_count = kf[i].t.node_count;
            h->triangles = kf[i].t.leaf_tris;
            h->triangle_count = nt;
            memcpy(h->bounds, kf[i].t.bounds, sizeof h->bounds);
            h->sah_cost = (float)kf[i].t.cost;
            h->builder = h->kind == RTP_HIER_BVH2 ? opt->builder : 0;
            h->worst_ratio = (float)kf[i].worst;
            h->worst_frame = kf[i].worst_frame;
            h->worst_refit_cost = (float)kf[i].worst_cost;
        }
        rtp_progress(&opt->progress, "write", 0, 1);
        if (!st) st = rtp_pack_write_prepared(out_path, pp, nkf, hier, &stats->file_bytes, err);
        if (!st) rtp_progress(&opt->progress, "write", 1, 1);
        free(hier);
    }
    if (view) {
        const rtp_meta *m = rtp_pack_meta(view);
        stats->max_error = m->max_error;
        stats->frame_encoding = m->frame_encoding;
        stats->deforming_vertices = m->deforming_vertex_count;
        stats->frame_data_bytes = rtp_pack_frame_data_size(view);
        if (m->deforming_vertex_count)
            stats->frame_bytes_per_vertex_frame =
                (double)stats->frame_data_bytes / ((double)m->deforming_vertex_count * m->frame_count);
        for (uint32_t f = 0; f < m->frame_count; f++) {
            const rtp_frame_rec *fr = rtp_pack_frame(view, f);
            stats->intra_frames += fr->type == RTP_FRAME_INTRA;
            stats->delta_frames += fr->type == RTP_FRAME_DELTA;
            stats->repeat_frames += fr->type == RTP_FRAME_REPEAT;
            stats->zstd_frames += (fr->flags & RTP_FRAME_ZSTD) != 0;
            stats->row_frames += (fr->flags & RTP_FRAME_ROWS) != 0;
        }
    }
    stats->objects = scene->object_count;
    stats->frames = scene->frame_count;
    stats->vertices = nv;
    stats->triangles = nt;
    for (uint32_t i = 0; i < scene->object_count; i++) stats->class_count[scene->objects[i].cls]++;
    if (nv && scene->frame_count) stats->bytes_per_vertex_frame = (double)stats->file_bytes / ((double)nv * scene->frame_count);
    attempt_free(&best);
    free(tris);
    return st;
}
