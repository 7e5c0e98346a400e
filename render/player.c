/* player.c - see rtp_player.h. */
#include "rtp_player.h"
#include "rtp_file.h"
#include "rtp_live.h"

#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <time.h>

static double now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

/* ------------------------------------------------------------ the writer */

/* One job at a time: the main thread hands over a finished image and
 * renders the next frame into the other of two images meanwhile. */
typedef struct writer {
    pthread_t thread;
    pthread_mutex_t mu;
    pthread_cond_t cv;
    int started, busy, quit;
    char path[4096];
    const rtp_image *img;
    rtp_status st;
    rtp_error err;
    double ms, done_at; /* the write's time; since_start at its end */
    double (*since_start_ms)(void);
} writer;

static rtp_status write_one(const char *path, const rtp_image *img, rtp_error *err)
{
    /* The directory part of the path, created as needed. */
    char dir[4096];
    snprintf(dir, sizeof dir, "%s", path);
    char *slash = strrchr(dir, '/');
    if (slash && slash != dir) {
        *slash = 0;
        rtp_status st = rtp_make_dirs(dir, err);
        if (st) return st;
    }
    return rtp_image_write(path, img, err);
}

static void *writer_main(void *arg)
{
    writer *w = arg;
    pthread_mutex_lock(&w->mu);
    for (;;) {
        while (!w->busy && !w->quit) pthread_cond_wait(&w->cv, &w->mu);
        if (!w->busy) break; /* quit with nothing left to write */
        pthread_mutex_unlock(&w->mu);
        rtp_error e;
        memset(&e, 0, sizeof e);
        const double t0 = now_ms();
        rtp_status st = write_one(w->path, w->img, &e);
        const double ms = now_ms() - t0, at = w->since_start_ms ? w->since_start_ms() : 0;
        pthread_mutex_lock(&w->mu);
        w->st = st;
        w->err = e;
        w->ms = ms;
        w->done_at = at;
        w->busy = 0;
        pthread_cond_broadcast(&w->cv);
    }
    pthread_mutex_unlock(&w->mu);
    return NULL;
}

/* Waits for the job in flight, if any; returns its status (error in *err). */
static rtp_status writer_wait(writer *w, double *ms, double *done_at, rtp_error *err)
{
    pthread_mutex_lock(&w->mu);
    while (w->busy) pthread_cond_wait(&w->cv, &w->mu);
    rtp_status st = w->st;
    if (st) *err = w->err;
    *ms = w->ms;
    *done_at = w->done_at;
    w->st = RTP_OK;
    pthread_mutex_unlock(&w->mu);
    return st;
}

static void writer_submit(writer *w, const char *path, const rtp_image *img)
{
    pthread_mutex_lock(&w->mu);
    snprintf(w->path, sizeof w->path, "%s", path);
    w->img = img;
    w->busy = 1;
    pthread_cond_broadcast(&w->cv);
    pthread_mutex_unlock(&w->mu);
}

static void writer_stop(writer *w)
{
    if (!w->started) return;
    pthread_mutex_lock(&w->mu);
    w->quit = 1;
    pthread_cond_broadcast(&w->cv);
    pthread_mutex_unlock(&w->mu);
    pthread_join(w->thread, NULL);
    pthread_mutex_destroy(&w->mu);
    pthread_cond_destroy(&w->cv);
    w->started = 0;
}

/* ------------------------------------------- topology-changing objects */

/* The topology-changing objects of one frame, concatenated. */
typedef struct topo_mesh {
    float *pos, *nrm;
    uint32_t *tris, *leaf;
    uint32_t nv, nt, cap_v, cap_t;
} topo_mesh;

static void topo_free(topo_mesh *t)
{
    free(t->pos), free(t->nrm), free(t->tris), free(t->leaf);
    memset(t, 0, sizeof *t);
}

/* A fresh LBVH over this frame's topology-changing objects (refit cannot
 * follow a changing topology). */
static rtp_status build_topology(const rtp_pack *p, uint32_t f, uint32_t n, topo_mesh *t, rtp_bvh *bvh, int threads,
                                 rtp_error *err)
{
    uint64_t nv = 0, nt = 0;
    for (uint32_t i = 0; i < n; i++) {
        uint32_t v, tr;
        const float *pp;
        const uint32_t *ti;
        rtp_pack_topology_frame(p, i, f, &v, &pp, &tr, &ti);
        nv += v;
        nt += tr;
    }
    if (nv > UINT32_MAX / 4 || nt > UINT32_MAX / 4) return rtp_fail(err, RTP_ERR_RUNTIME, "frame %u: topology too large", f);
    if (nv > t->cap_v || nt > t->cap_t) {
        topo_free(t);
        t->pos = malloc(nv * 12 + 16), t->nrm = malloc(nv * 12 + 16);
        t->tris = malloc(nt * 12 + 16), t->leaf = malloc(nt * 12 + 16);
        t->cap_v = (uint32_t)nv, t->cap_t = (uint32_t)nt;
        if (!t->pos || !t->nrm || !t->tris || !t->leaf) {
            topo_free(t);
            return rtp_fail(err, RTP_ERR_NOMEM, "out of memory for the topology-changing objects");
        }
    }
    uint32_t vb = 0, tb = 0;
    for (uint32_t i = 0; i < n; i++) {
        uint32_t v, tr;
        const float *pp;
        const uint32_t *ti;
        rtp_pack_topology_frame(p, i, f, &v, &pp, &tr, &ti);
        if (v) memcpy(t->pos + (size_t)vb * 3, pp, (size_t)v * 12); /* pos is NULL while every record is empty */
        for (uint64_t k = 0; k < (uint64_t)tr * 3; k++) t->tris[(size_t)tb * 3 + k] = ti[k] + vb;
        vb += v;
        tb += tr;
    }
    t->nv = vb;
    t->nt = tb;
    rtp_build_options bo = {RTP_BUILDER_LBVH, 0, threads};
    rtp_status st = rtp_bvh_build(t->pos, vb, t->tris, tb, &bo, bvh, err);
    if (st) return st;
    for (uint32_t k = 0; k < tb; k++) memcpy(t->leaf + (size_t)k * 3, t->tris + (size_t)bvh->prim_order[k] * 3, 12);
    rtp_vertex_normals(t->pos, vb, t->leaf, tb, t->nrm);
    return RTP_OK;
}

/* ------------------------------------------------------- the image module */

static int ends_with(const char *s, const char *ext)
{
    size_t n = strlen(s), e = strlen(ext);
    return n >= e && strcasecmp(s + n - e, ext) == 0;
}

static void *preload_main(void *arg)
{
    (void)arg;
    rtp_image_preload();
    return NULL;
}

/* ------------------------------------------------------------ the player */

typedef struct player {
    rtp_pack *p;
    const rtp_player_options *o;
    const rtp_meta *m;
    int animated;
    size_t nv, nt;
    float *pos, *normals; /* decoded positions (animated), normals */
    rtp_frame_decoder *dec;
    rtp_live live;
    int cur_h, borrowed;
    rtp_rebuild_policy policy;
    topo_mesh topo;
    rtp_bvh tbvh;
    rtp_geometry g, tg;
    rtp_view view;
    /* --reference */
    float *ref_pos, *ref_nrm;
    uint32_t *ref_tris;
    rtp_image ref_img;
} player;

/* Stage 1 (with the start of 2): the frame's hierarchy where a stored one
 * starts, then its vertex data. */
static rtp_status stage_decode(player *pl, uint32_t f, rtp_frame_report *r, rtp_error *err)
{
    const rtp_player_options *o = pl->o;
    double t0 = now_ms();
    int hf = rtp_pack_find_hierarchy(pl->p, o->accel, f);
    /* At its start frame a stored hierarchy is exact as it is (the compiler
     * built it on that frame's decoded positions), so it is traced from the
     * mapping; the copy that later frames refit is made when the next frame
     * needs it. That copy costs first-touch page faults on both sides (the
     * cloth's 2.2 MB: ~10 ms in a VM), which a first frame would otherwise
     * wait for. */
    int copy = pl->borrowed; /* the frame after a borrowed start frame */
    if (hf >= 0 && hf != pl->cur_h && (o->use_keyframes || pl->cur_h < 0)) {
        pl->cur_h = hf;
        rtp_hierarchy_view hv = rtp_pack_hierarchy(pl->p, (uint32_t)hf);
        copy = pl->animated && f != hv.rec->start_frame;
        if (!copy) rtp_live_borrow(&pl->live, &hv);
    }
    pl->borrowed = pl->animated && pl->cur_h >= 0 && !copy && pl->live.nodes == NULL;
    if (copy) {
        rtp_hierarchy_view hv = rtp_pack_hierarchy(pl->p, (uint32_t)pl->cur_h);
        rtp_status st = rtp_live_load(&pl->live, &hv, err);
        if (st) return st;
    }
    const double t1 = now_ms();
    r->load_ms = t1 - t0;
    if (pl->animated) {
        /* The decoded frame inside its stored box (FRAME_BOUNDS): what the
         * structural checks at open cannot see (a changed delta chain, a
         * huge scale in a transform) is refused here instead of traced. One
         * pass over the frame's vertices (the cloth: decode 0.10 -> 0.15 ms
         * a frame, beside 1 ms of refit and normals), which is also the
         * finite check of RAW and LOSSLESS frames. */
        rtp_status st = rtp_frame_decoder_decode_checked(pl->dec, f, pl->pos, err);
        if (st) return st;
    }
    r->decode_ms = now_ms() - t1;
    return RTP_OK;
}

/* Stage 2: refit, rebuild by policy, the BVH8, normals and the
 * topology-changing objects; fills pl->g. */
static rtp_status stage_maintain(player *pl, uint32_t f, rtp_frame_report *r, rtp_player_summary *sum,
                                 rtp_error *err)
{
    const rtp_player_options *o = pl->o;
    const double t0 = now_ms();
    const float *fpos = pl->animated ? pl->pos : rtp_pack_base_positions(pl->p);
    rtp_status st = RTP_OK;
    if (pl->animated) {
        if (!pl->borrowed) rtp_live_refit(&pl->live, pl->pos);
        if (!o->use_keyframes) {
            double cost = pl->policy.kind == RTP_REBUILD_AUTO ? rtp_live_cost(&pl->live) : 0;
            if (f == o->first) rtp_rebuild_note_built(&pl->policy, f, pl->live.built_cost);
            else if (rtp_rebuild_should(&pl->policy, f, cost)) {
                st = rtp_live_rebuild(&pl->live, pl->pos, (uint32_t)pl->nv, o->threads, err);
                if (st) return st;
                sum->rebuilds++;
                rtp_rebuild_note_built(&pl->policy, f, pl->live.built_cost);
            }
        }
        if (o->wide && (st = rtp_live_update_wide(&pl->live, pl->pos, err))) return st;
    } else if (o->wide && !pl->live.wide.nodes && (st = rtp_live_update_wide(&pl->live, fpos, err)))
        return st;
    pl->g = rtp_live_geometry(&pl->live, fpos, pl->normals);
    r->refit_ms = now_ms() - t0;
    if (sum->ready_ms < 0) sum->ready_ms = o->since_start_ms ? o->since_start_ms() : 0;
    if (o->want_cost) { /* outside the timings; no walk while nothing was refitted (rtp_live_cost) */
        double cost = rtp_live_cost(&pl->live), ref_cost = pl->live.built_cost;
        if (o->cost_vs_fresh && pl->animated) {
            rtp_live fresh;
            memset(&fresh, 0, sizeof fresh);
            rtp_hierarchy_view hv = rtp_pack_hierarchy(pl->p, (uint32_t)pl->cur_h);
            if (rtp_live_load(&fresh, &hv, err) == RTP_OK &&
                rtp_live_rebuild(&fresh, fpos, (uint32_t)pl->nv, o->threads, err) == RTP_OK)
                ref_cost = fresh.built_cost;
            rtp_live_free(&fresh);
        }
        r->cost_ratio = ref_cost > 0 ? cost / ref_cost : 1;
        if (r->cost_ratio > sum->max_cost_ratio) sum->max_cost_ratio = r->cost_ratio;
    }
    const double t2 = now_ms();
    /* Normals follow the geometry: every frame when it moves, once
     * otherwise; stored ones (--normals store) are decoded instead. */
    if (pl->animated || f == o->first) {
        if (!rtp_pack_has_normals(pl->p))
            rtp_vertex_normals(pl->g.positions, (uint32_t)pl->nv, pl->g.triangles, (uint32_t)pl->nt, pl->normals);
        else if ((st = rtp_pack_decode_normals(pl->p, f, pl->normals, err)))
            return st;
    }
    const uint32_t topo_n = rtp_pack_topology_object_count(pl->p);
    rtp_bvh_free(&pl->tbvh);
    if (topo_n) {
        if ((st = build_topology(pl->p, f, topo_n, &pl->topo, &pl->tbvh, o->threads, err))) return st;
        memset(&pl->tg, 0, sizeof pl->tg);
        pl->tg.kind = pl->tbvh.node_count ? RTP_TRACE_BVH2 : RTP_TRACE_NONE;
        pl->tg.nodes = pl->tbvh.nodes;
        pl->tg.node_count = pl->tbvh.node_count;
        pl->tg.positions = pl->topo.pos;
        pl->tg.triangles = pl->topo.leaf;
        pl->tg.triangle_count = pl->topo.nt;
        pl->tg.normals = pl->topo.nrm;
        pl->g.next = &pl->tg;
    }
    r->refit_ms += now_ms() - t2; /* normals and topology are maintenance too */
    return RTP_OK;
}

/* The exact path for --reference: source positions, a fresh SAH build,
 * double precision; PSNR of img against it. */
static rtp_status reference_compare(player *pl, uint32_t f, const rtp_render_options *ro, const rtp_image *img,
                                    rtp_frame_report *r, rtp_error *err)
{
    const rtp_player_options *o = pl->o;
    rtp_scene_flatten(o->reference, f, pl->ref_pos, NULL);
    rtp_bvh rb;
    rtp_build_options bo = {RTP_BUILDER_SAH, 0, o->threads};
    rtp_status st = rtp_bvh_build(pl->ref_pos, (uint32_t)pl->nv, pl->ref_tris, (uint32_t)pl->nt, &bo, &rb, err);
    if (st) return st;
    uint32_t *rt = malloc(pl->nt * 12 + 16);
    if (!rt) st = rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
    else {
        for (size_t k = 0; k < pl->nt; k++) memcpy(rt + k * 3, pl->ref_tris + (size_t)rb.prim_order[k] * 3, 12);
        rtp_vertex_normals(pl->ref_pos, (uint32_t)pl->nv, rt, (uint32_t)pl->nt, pl->ref_nrm);
        rtp_geometry rg = {.kind = rb.node_count ? RTP_TRACE_BVH2 : RTP_TRACE_NONE, .nodes = rb.nodes,
                           .node_count = rb.node_count, .positions = pl->ref_pos, .triangles = rt,
                           .triangle_count = (uint32_t)pl->nt, .normals = pl->ref_nrm};
        rtp_render_options rro = *ro;
        rro.precise = 1;
        rtp_render(&rg, &pl->view, &rro, &pl->ref_img, NULL);
        st = rtp_image_compare(img, &pl->ref_img, &r->psnr, &r->max_abs, err);
        free(rt);
    }
    rtp_bvh_free(&rb);
    return st;
}

static void player_free(player *pl)
{
    rtp_live_free(&pl->live);
    rtp_frame_decoder_free(pl->dec);
    topo_free(&pl->topo);
    rtp_bvh_free(&pl->tbvh);
    rtp_big_free(pl->pos);
    rtp_big_free(pl->normals);
    free(pl->ref_pos);
    free(pl->ref_nrm);
    free(pl->ref_tris);
    rtp_image_free(&pl->ref_img);
}

static double diagonal(const float *b)
{
    return sqrt(((double)b[3] - b[0]) * ((double)b[3] - b[0]) + ((double)b[4] - b[1]) * ((double)b[4] - b[1]) +
                ((double)b[5] - b[2]) * ((double)b[5] - b[2]));
}

rtp_status rtp_player_run(rtp_pack *p, const rtp_player_options *o, rtp_player_report_fn report, void *user,
                          rtp_player_summary *sum, rtp_error *err)
{
    memset(sum, 0, sizeof *sum);
    sum->ready_ms = sum->first_frame_ms = -1;
    sum->worst_psnr = INFINITY;
    player pl;
    memset(&pl, 0, sizeof pl);
    pl.p = p;
    pl.o = o;
    pl.m = rtp_pack_meta(p);
    pl.cur_h = -1;
    pl.policy = o->policy;
    pl.view = o->view;
    pl.live.want_wide = o->wide;
    const rtp_meta *m = pl.m;
    if (o->first > o->last || o->last >= m->frame_count)
        return rtp_fail(err, RTP_ERR_USAGE, "frames %u-%u outside the file's frames 0-%u", o->first, o->last,
                        m->frame_count - 1);
    if (o->output_plain && o->first != o->last)
        return rtp_fail(err, RTP_ERR_USAGE, "%s: %u frames need a frame number in the output path (such as %%04d)",
                        o->output, o->last - o->first + 1);
    for (uint32_t i = 0; i < m->object_count; i++)
        pl.animated |= rtp_pack_objects(p)[i].cls == RTP_CLASS_RIGID || rtp_pack_objects(p)[i].cls == RTP_CLASS_DEFORMING;
    pl.nv = m->vertex_count, pl.nt = m->triangle_count;
    rtp_render_options ro = o->render;
    ro.scene_diagonal = (float)diagonal(m->bounds);
    /* Only EXR carries the depth, normal and id planes: other formats skip
     * writing them (a fifth of a frame's memory traffic). */
    ro.rgb_only = !ends_with(o->output, ".exr");
    /* The frame's positions and normals: written at once by frame 0, so
     * huge pages where the system gives them (rtp_big_alloc). */
    pl.normals = rtp_big_alloc(pl.nv * 12 + 16);
    if (pl.animated) pl.pos = rtp_big_alloc(pl.nv * 12 + 16);
    rtp_status st = RTP_OK;
    if (!pl.normals || (pl.animated && !pl.pos)) st = rtp_fail(err, RTP_ERR_NOMEM, "out of memory for %zu vertices", pl.nv);
    if (!st && pl.animated) st = rtp_frame_decoder_create(p, &pl.dec, err);
    if (!st && o->reference) {
        pl.ref_pos = malloc(pl.nv * 12 + 16);
        pl.ref_nrm = malloc(pl.nv * 12 + 16);
        pl.ref_tris = malloc(pl.nt * 12 + 16);
        if (!pl.ref_pos || !pl.ref_nrm || !pl.ref_tris) st = rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
        if (!st) st = rtp_image_alloc(&pl.ref_img, o->width, o->height, err);
        if (!st) rtp_scene_flatten(o->reference, 0, NULL, pl.ref_tris);
    }
    /* Two images: the writer writes one while the next frame is traced into
     * the other. */
    rtp_image img[2];
    memset(img, 0, sizeof img);
    if (!st) st = rtp_image_alloc(&img[0], o->width, o->height, err);
    if (!st && o->first != o->last) st = rtp_image_alloc(&img[1], o->width, o->height, err);
    writer w;
    memset(&w, 0, sizeof w);
    w.since_start_ms = o->since_start_ms;
    if (!st) {
        pthread_mutex_init(&w.mu, NULL);
        pthread_cond_init(&w.cv, NULL);
        if (pthread_create(&w.thread, NULL, writer_main, &w) != 0) {
            pthread_mutex_destroy(&w.mu);
            pthread_cond_destroy(&w.cv);
            st = rtp_fail(err, RTP_ERR_NOMEM, "cannot start the image writer thread");
        } else
            w.started = 1;
    }
    /* The image module (OpenImageIO, ~200 ms of dynamic loading) only for
     * the formats that need it, loaded beside the first frame once it is
     * ready to trace (beside the open and the decode its page faults and
     * the loader lock stretched them). */
    pthread_t preload;
    int preloading = 0;
    const int needs_module = rtp_image_needs_module(o->output);

    rtp_frame_report pending; /* the frame being written */
    int have_pending = 0;
    for (uint32_t f = o->first; !st && f <= o->last; f++) {
        rtp_frame_report r;
        memset(&r, 0, sizeof r);
        r.frame = f;
        r.cost_ratio = 1;
        r.psnr = INFINITY;
        if ((st = stage_decode(&pl, f, &r, err))) break;
        if ((st = stage_maintain(&pl, f, &r, sum, err))) break;
        if (needs_module && !preloading) preloading = pthread_create(&preload, NULL, preload_main, NULL) == 0;
        if (o->camera >= 0) {
            float cv[10];
            rtp_pack_camera(p, (uint32_t)o->camera, f, cv);
            memcpy(pl.view.eye, cv, 12);
            memcpy(pl.view.target, cv + 3, 12);
            memcpy(pl.view.up, cv + 6, 12);
            pl.view.fov_y_deg = cv[9];
        }
        ro.seed = f;
        rtp_image *cur = &img[(f - o->first) & 1];
        /* Stage 3. The image traced into was handed to the writer two
         * frames ago; its write was waited for when the last frame was
         * handed over (below), so it is free. */
        rtp_render(&pl.g, &pl.view, &ro, cur, &r.rs);
        r.trace_ms = r.rs.trace_ms;
        r.mrays_per_s = r.rs.trace_ms > 0 ? r.rs.rays / (r.rs.trace_ms * 1e3) : 0;
        sum->tracer = r.rs.tracer;
        if (o->reference) {
            if ((st = reference_compare(&pl, f, &ro, cur, &r, err))) break;
            if (r.psnr < sum->worst_psnr) sum->worst_psnr = r.psnr;
            if (r.max_abs > sum->worst_abs) sum->worst_abs = r.max_abs;
            sum->sum_psnr += isfinite(r.psnr) ? r.psnr : 100;
        }
        /* Stage 4: wait for the previous frame's write, report it, hand
         * this one over. */
        char out[4096];
        int n = o->output_plain ? snprintf(out, sizeof out, "%s", o->output) : snprintf(out, sizeof out, o->output, f);
        if (n < 0 || (size_t)n >= sizeof out) {
            st = rtp_fail(err, RTP_ERR_USAGE, "output path for frame %u is longer than %zu bytes", f, sizeof out - 1);
            break;
        }
        if (have_pending) {
            double done_at;
            if ((st = writer_wait(&w, &pending.write_ms, &done_at, err))) break;
            if (sum->first_frame_ms < 0) sum->first_frame_ms = done_at;
            sum->write_ms += pending.write_ms;
            sum->frames++;
            if (report) report(user, &pending);
        }
        writer_submit(&w, out, cur);
        pending = r;
        have_pending = 1;
        sum->load_ms += r.load_ms;
        sum->decode_ms += r.decode_ms;
        sum->refit_ms += r.refit_ms;
        sum->trace_ms += r.trace_ms;
        sum->rays += r.rs.rays;
    }
    if (have_pending) {
        double done_at;
        rtp_error werr;
        memset(&werr, 0, sizeof werr);
        rtp_status ws = writer_wait(&w, &pending.write_ms, &done_at, &werr);
        if (!ws) {
            if (sum->first_frame_ms < 0) sum->first_frame_ms = done_at;
            sum->write_ms += pending.write_ms;
            sum->frames++;
            if (report && !st) report(user, &pending);
        } else if (!st) {
            st = ws;
            *err = werr;
        }
    }
    writer_stop(&w);
    /* Exit must never run library destructors while the loader thread is
     * still in dlopen running the library's constructors. */
    if (preloading) pthread_join(preload, NULL);
    rtp_image_free(&img[0]);
    rtp_image_free(&img[1]);
    player_free(&pl);
    return st;
}
