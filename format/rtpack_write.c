/* rtpack_write.c - serialises a classified scene and its hierarchies. */
#include "rtpack_internal.h"
#include "rtp_file.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <xxhash.h>

#ifndef RTPACK_VERSION_STRING
#define RTPACK_VERSION_STRING "0"
#endif

typedef struct buf {
    uint8_t *data;
    size_t size, cap;
    int failed;
} buf;

static void *buf_grow(buf *b, size_t n)
{
    if (b->failed) return NULL;
    if (n == 0) return b->data ? b->data + b->size : NULL; /* nothing to add (not a failure) */
    if (n > SIZE_MAX - b->size) {
        b->failed = 1;
        return NULL;
    }
    if (b->size + n > b->cap) {
        size_t cap = b->cap ? b->cap : 256;
        while (cap < b->size + n) cap *= 2;
        uint8_t *d = realloc(b->data, cap);
        if (!d) {
            b->failed = 1;
            return NULL;
        }
        b->data = d;
        b->cap = cap;
    }
    void *p = b->data + b->size;
    memset(p, 0, n);
    b->size += n;
    return p;
}

static void buf_put(buf *b, const void *src, size_t n)
{
    void *p = buf_grow(b, n);
    if (p && n) memcpy(p, src, n);
}

static void buf_align(buf *b, size_t a)
{
    size_t pad = (a - b->size % a) % a;
    buf_grow(b, pad);
}

static uint32_t str_add(buf *strings, const char *s)
{
    uint32_t off = (uint32_t)strings->size;
    buf_put(strings, s ? s : "", strlen(s ? s : "") + 1);
    return off;
}

void rtp_scene_flat_counts(const rtp_scene *s, uint32_t *vertex_count, uint32_t *triangle_count)
{
    uint64_t v = 0, t = 0;
    for (uint32_t i = 0; i < s->object_count; i++) {
        if (s->objects[i].frames) continue;
        v += s->objects[i].vertex_count;
        t += s->objects[i].triangle_count;
    }
    *vertex_count = (uint32_t)v;
    if (triangle_count) *triangle_count = (uint32_t)t;
}

void rtp_scene_flatten(const rtp_scene *s, uint32_t frame, float *out, uint32_t *tris)
{
    uint32_t base = 0;
    for (uint32_t i = 0; i < s->object_count; i++) {
        const rtp_object *o = &s->objects[i];
        if (o->frames) continue;
        if (out) memcpy(out + (size_t)base * 3, rtp_object_frame(s, o, frame), (size_t)o->vertex_count * 3 * sizeof(float));
        if (tris) {
            for (uint64_t k = 0; k < (uint64_t)o->triangle_count * 3; k++) *tris++ = o->indices[k] + base;
        }
        base += o->vertex_count;
    }
}

typedef struct sec {
    uint32_t type;
    uint32_t flags;
    buf b;
} sec;

/* Singleton sections, in file order. */
enum { S_META, S_STRINGS, S_OBJECTS, S_BASE, S_BOUNDS, S_XFORMS, S_FTABLE, S_FDATA, S_CAMERAS, S_TOPO, S_NORMALS, N_SEC };

struct rtp_pack_prepared {
    sec secs[N_SEC];
    rtp_pack view;
    const rtp_scene *scene;
};

/* What the frame coder's callback needs: the scene, and the progress to
 * report as it asks for each frame (in order, on the calling thread). */
typedef struct deform_ctx {
    const rtp_scene *s;
    const rtp_pack_input *in;
} deform_ctx;

static const char *stage_of(const rtp_pack_input *in) { return in->progress_stage ? in->progress_stage : "encode"; }

/* Deforming vertices of frame f, in slot order (FRAME_DATA order). */
static void get_deforming(void *ctx, uint32_t f, float *out)
{
    const deform_ctx *dc = ctx;
    const rtp_scene *s = dc->s;
    rtp_progress(&dc->in->progress, stage_of(dc->in), f, 2 * (uint64_t)s->frame_count);
    for (uint32_t i = 0; i < s->object_count; i++) {
        const rtp_object *o = &s->objects[i];
        if (o->cls != RTP_CLASS_DEFORMING) continue;
        memcpy(out, rtp_object_frame(s, o, f), (size_t)o->vertex_count * 12);
        out += (size_t)o->vertex_count * 3;
    }
}

/* ulp of the largest float magnitude the grid can decode to. */
static double grid_ulp(const float b[6], double tol)
{
    double m = 0;
    for (int k = 0; k < 6; k++) m = fmax(m, fabs((double)b[k]));
    m += 2 * tol;
    if (m < 1.1754943508222875e-38) return 1.401298464324817e-45;
    return ldexp(1.0, ilogb(m) - 23);
}

/* The scene-wide grid for an error bound of tol: origin = the scene's
 * bounds minimum, step the largest float32 <= 2 (tol - ulp), so
 * |decoded - source| <= step/2 + ulp/2 < tol per coordinate (FORMAT.md,
 * "QUANTIZED"). Returns 0 (no grid) when tol is at or below float
 * resolution or the grid would need more than RTP_GRID_MAX steps. */
static int grid_choose(const float bounds[6], double tol, rtp_grid *out)
{
    const double step = 2 * (tol - grid_ulp(bounds, tol));
    double ext = 0;
    for (int k = 0; k < 3; k++) ext = fmax(ext, (double)bounds[k + 3] - bounds[k]);
    float fs = (float)step;
    if (fs > step) fs = nextafterf(fs, 0);
    if (!(step > 0) || !(fs > 0) || !isfinite(fs) || ext / fs >= (double)(RTP_GRID_MAX - 2)) return 0;
    for (int k = 0; k < 3; k++) out->origin[k] = bounds[k];
    out->step = fs;
    return 1;
}

/* Chooses the frame encoding and, for QUANTIZED, the grid (for the finer
 * grid_tolerance when one is asked); LOSSLESS when no grid fits. */
static void choose_encoding(const rtp_pack_input *in, const float bounds[6], rtp_meta *meta, rtp_frame_params *prm)
{
    memset(prm, 0, sizeof *prm);
    uint32_t enc = RTP_FRAME_LOSSLESS;
    if (in->frames.mode == RTP_FRAMES_RAW) enc = RTP_FRAME_RAW;
    else if (in->frames.mode != RTP_FRAMES_LOSSLESS && in->tolerance > 0) enc = RTP_FRAME_QUANTIZED;
    if (enc == RTP_FRAME_QUANTIZED) {
        const double gt = in->grid_tolerance > 0 && in->grid_tolerance < in->tolerance ? in->grid_tolerance : in->tolerance;
        if (!grid_choose(bounds, gt, &prm->grid)) {
            enc = RTP_FRAME_LOSSLESS;
        } else {
            memcpy(meta->grid_origin, prm->grid.origin, sizeof meta->grid_origin);
            meta->grid_step = prm->grid.step;
        }
    }
    meta->frame_encoding = enc;
    prm->encoding = enc;
    prm->gop = in->frames.gop ? in->frames.gop : RTP_DEFAULT_GOP;
    prm->no_zstd = in->frames.no_zstd;
    meta->gop = enc == RTP_FRAME_RAW ? 1 : prm->gop;
}

static void set_view(rtp_pack_prepared *pp, uint32_t max_usize)
{
    rtp_pack *v = &pp->view;
    sec *x = pp->secs;
    v->meta = (const rtp_meta *)x[S_META].b.data;
    v->strings = (const char *)x[S_STRINGS].b.data;
    v->strings_size = x[S_STRINGS].b.size;
    v->objects = (const rtp_object_rec *)x[S_OBJECTS].b.data;
    v->base = (const float *)x[S_BASE].b.data;
    v->frame_bounds = (const float *)x[S_BOUNDS].b.data;
    v->transforms = (const float *)x[S_XFORMS].b.data;
    v->frames = (const rtp_frame_rec *)x[S_FTABLE].b.data;
    v->frame_data = x[S_FDATA].b.data;
    v->frame_data_size = x[S_FDATA].b.size;
    v->cameras = x[S_CAMERAS].b.data;
    v->camera_count = v->meta->camera_count;
    v->topo = x[S_TOPO].b.data;
    v->max_usize = max_usize;
    v->normals = x[S_NORMALS].b.data;
}

void rtp_pack_prepared_free(rtp_pack_prepared *pp)
{
    if (!pp) return;
    for (int i = 0; i < N_SEC; i++) free(pp->secs[i].b.data);
    free(pp);
}

const rtp_pack *rtp_pack_prepared_view(const rtp_pack_prepared *pp) { return &pp->view; }

rtp_status rtp_pack_prepare(const rtp_pack_input *in, rtp_pack_prepared **out, rtp_error *err)
{
    *out = NULL;
    const rtp_scene *s = in->scene;
    uint32_t nv, nt;
    rtp_scene_flat_counts(s, &nv, &nt);
    const uint32_t nf = s->frame_count;
    rtp_pack_prepared *pp = calloc(1, sizeof *pp);
    if (!pp) return rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
    pp->scene = s;
    sec *secs = pp->secs;
    static const uint32_t types[N_SEC] = {RTP_SEC_META,       RTP_SEC_STRINGS,     RTP_SEC_OBJECTS, RTP_SEC_BASE_POSITIONS,
                                          RTP_SEC_FRAME_BOUNDS, RTP_SEC_TRANSFORMS, RTP_SEC_FRAME_TABLE,
                                          RTP_SEC_FRAME_DATA, RTP_SEC_CAMERAS,     RTP_SEC_TOPOLOGY_FRAMES,
                                          RTP_SEC_NORMALS};
    for (int i = 0; i < N_SEC; i++) {
        secs[i].type = types[i];
        secs[i].flags = RTP_SECTION_REQUIRED;
    }
    secs[S_CAMERAS].flags = 0; /* cameras are optional: a reader may skip them */
    secs[S_NORMALS].flags = 0; /* so are stored normals: a player can compute them */
    buf *strings = &secs[S_STRINGS].b;

    rtp_meta meta;
    memset(&meta, 0, sizeof meta);
    meta.frame_count = nf;
    meta.object_count = s->object_count;
    meta.vertex_count = nv;
    meta.triangle_count = nt;
    meta.seconds_per_frame = s->seconds_per_frame;
    meta.tolerance = in->tolerance;
    meta.camera_count = s->camera_count;
    meta.rebuild_threshold = in->rebuild_threshold;
    meta.source_string = str_add(strings, s->source);
    meta.options_string = str_add(strings, in->options);
    meta.tool_string = str_add(strings, "rtpack " RTPACK_VERSION_STRING);

    /* Objects, and the per-frame streams they need. */
    uint32_t vbase = 0, rigid = 0, deform_verts = 0, topo = 0, nspan = 0;
    struct rtp_row_span *spans = calloc((size_t)s->object_count + 1, sizeof *spans);
    if (!spans) {
        rtp_pack_prepared_free(pp);
        return rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
    }
    for (uint32_t i = 0; i < s->object_count; i++) {
        const rtp_object *o = &s->objects[i];
        rtp_object_rec r;
        memset(&r, 0, sizeof r);
        r.cls = o->cls;
        r.name_string = str_add(strings, o->name);
        r.fit_error = (float)o->fit_error;
        if (o->cls == RTP_CLASS_TOPOLOGY) {
            r.slot = topo++;
        } else {
            r.first_vertex = vbase;
            r.vertex_count = o->vertex_count;
            r.triangle_count = o->triangle_count;
            vbase += o->vertex_count;
            if (o->cls == RTP_CLASS_RIGID) r.slot = rigid++;
            if (o->cls == RTP_CLASS_DEFORMING) {
                r.slot = deform_verts;
                deform_verts += o->vertex_count;
                /* Its row distance goes into the record only if a block
                 * uses it (below). */
                spans[nspan].first = r.slot;
                spans[nspan].count = o->vertex_count;
                spans[nspan].row = o->single_frame || in->frames.mode == RTP_FRAMES_RAW
                                       ? 0
                                       : rtp_row_length_choose(o->indices, o->triangle_count, o->positions,
                                                               o->vertex_count, nf);
                nspan++;
            }
        }
        buf_put(&secs[S_OBJECTS].b, &r, sizeof r);
    }
    meta.rigid_count = rigid;
    meta.deforming_vertex_count = deform_verts;

    /* Base positions: frame 0 of every fixed-topology vertex (deforming ones
     * are replaced by decoded frame 0 below). */
    float *base = buf_grow(&secs[S_BASE].b, (size_t)nv * 3 * sizeof(float));
    if (base) rtp_scene_flatten(s, 0, base, NULL);

    /* Per-frame bounds, and the whole animation's. */
    float all[6] = {INFINITY, INFINITY, INFINITY, -INFINITY, -INFINITY, -INFINITY};
    for (uint32_t f = 0; f < nf; f++) {
        float b[6];
        if (!rtp_scene_frame_bounds(s, f, b, b + 3))
            for (int k = 0; k < 6; k++) b[k] = 0;
        for (int k = 0; k < 3; k++) {
            all[k] = fminf(all[k], b[k]);
            all[k + 3] = fmaxf(all[k + 3], b[k + 3]);
        }
        buf_put(&secs[S_BOUNDS].b, b, sizeof b);
    }
    if (!(all[0] <= all[3]))
        for (int k = 0; k < 6; k++) all[k] = 0;
    memcpy(meta.bounds, all, sizeof all);

    /* Rigid transforms, frame-major. */
    for (uint32_t f = 0; f < nf && rigid; f++)
        for (uint32_t i = 0; i < s->object_count; i++)
            if (s->objects[i].cls == RTP_CLASS_RIGID)
                buf_put(&secs[S_XFORMS].b, s->objects[i].transforms + (size_t)f * 12, 12 * sizeof(float));

    /* Deforming vertices: frame table and blocks (frame_codec.c). */
    rtp_frame_params prm;
    choose_encoding(in, all, &meta, &prm);
    prm.span_count = nspan;
    prm.spans = spans;
    /* One grid for the whole scene: static objects are snapped to the
     * deforming vertices' grid as well (the frame codec's own rounding), so
     * a static vertex that coincides with a deforming one in the source
     * decodes to the same float and no crack opens between them. Only
     * objects whose motion (fit_error: a static object may move up to the
     * tolerance) leaves room for the snap (at most step / 2 + ulp) are
     * snapped, so the error bound holds (and is measured below).
     * Rigid objects keep exact base positions: their transforms could scale
     * a snapping error beyond the tolerance. Scenes without deforming
     * vertices keep their exact positions (nothing to line up with). */
    if (meta.frame_encoding == RTP_FRAME_QUANTIZED && deform_verts && base) {
        uint32_t at = 0;
        for (uint32_t i = 0; i < s->object_count; i++) {
            const rtp_object *o = &s->objects[i];
            if (o->cls == RTP_CLASS_TOPOLOGY) continue;
            if (o->cls == RTP_CLASS_STATIC && o->fit_error + 0.5 * prm.grid.step + grid_ulp(all, in->tolerance) <= in->tolerance)
                for (size_t k = (size_t)at * 3; k < ((size_t)at + o->vertex_count) * 3; k++) {
                    const int axis = (int)(k % 3);
                    base[k] = rtp_grid_decode(prm.grid.origin[axis], prm.grid.step,
                                              rtp_grid_quantize(prm.grid, axis, base[k]));
                }
            at += o->vertex_count;
        }
    }
    uint32_t max_usize = 0;
    rtp_status st = RTP_OK;
    {
        rtp_frame_rec *table = buf_grow(&secs[S_FTABLE].b, (size_t)nf * sizeof(rtp_frame_rec));
        uint8_t *fdata = NULL;
        uint64_t fsize = 0;
        if (!table) st = rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
        if (!st)
        {
            deform_ctx dc = {s, in};
            rtp_progress(&in->progress, stage_of(in), 0, 2 * (uint64_t)nf);
            st = rtp_frames_encode(&prm, nf, deform_verts, get_deforming, &dc, table, &fdata, &fsize, &max_usize,
                                   err);
        }
        if (!st) {
            secs[S_FDATA].b.data = fdata;
            secs[S_FDATA].b.size = secs[S_FDATA].b.cap = (size_t)fsize;
        }
        /* Row distances, when a block predicts from them. */
        int rows = 0;
        for (uint32_t f = 0; !st && f < nf; f++) rows |= (table[f].flags & RTP_FRAME_ROWS) != 0;
        rtp_object_rec *recs = (rtp_object_rec *)secs[S_OBJECTS].b.data;
        for (uint32_t i = 0, j = 0; rows && recs && !secs[S_OBJECTS].b.failed && i < s->object_count; i++)
            if (recs[i].cls == RTP_CLASS_DEFORMING) recs[i].row_length = spans[j++].row;
    }
    free(spans);

    /* Cameras: records, then float[frame][10] per camera. */
    if (s->camera_count) {
        buf *cb = &secs[S_CAMERAS].b;
        size_t recs = (size_t)s->camera_count * sizeof(rtp_camera_rec);
        buf_grow(cb, recs);
        for (uint32_t c = 0; c < s->camera_count && !cb->failed; c++) {
            const rtp_camera *cam = &s->cameras[c];
            rtp_camera_rec r;
            memset(&r, 0, sizeof r);
            r.name_string = str_add(strings, cam->name);
            r.data_offset = cb->size;
            for (uint32_t f = 0; f < nf; f++) {
                float v[10];
                memcpy(v, cam->eye + (size_t)f * 3, 12);
                memcpy(v + 3, cam->target + (size_t)f * 3, 12);
                memcpy(v + 6, cam->up + (size_t)f * 3, 12);
                v[9] = cam->fov_y_deg[f];
                buf_put(cb, v, sizeof v);
            }
            if (!cb->failed) memcpy(cb->data + (size_t)c * sizeof r, &r, sizeof r);
        }
    }

    /* Topology-changing objects: u32 object count, u32 frame count, then
     * records {u64 offset, u32 vertices, u32 triangles} object-major, then
     * data (positions, then triangles) at 4-byte alignment. */
    {
        buf *tb = &secs[S_TOPO].b;
        uint32_t head[2] = {topo, nf};
        buf_put(tb, head, sizeof head);
        size_t rec0 = tb->size;
        buf_grow(tb, (size_t)topo * nf * 16);
        uint32_t k = 0;
        for (uint32_t i = 0; i < s->object_count && !tb->failed; i++) {
            const rtp_object *o = &s->objects[i];
            if (o->cls != RTP_CLASS_TOPOLOGY) continue;
            for (uint32_t f = 0; f < nf && !tb->failed; f++) {
                const rtp_frame_mesh *m = &o->frames[f];
                uint64_t off = tb->size;
                buf_put(tb, m->positions, (size_t)m->vertex_count * 3 * sizeof(float));
                buf_put(tb, m->indices, (size_t)m->triangle_count * 3 * sizeof(uint32_t));
                if (tb->failed) break;
                uint8_t *r = tb->data + rec0 + ((size_t)k * nf + f) * 16;
                memcpy(r, &off, 8);
                memcpy(r + 8, &m->vertex_count, 4);
                memcpy(r + 12, &m->triangle_count, 4);
            }
            k++;
        }
    }
    if (!st && in->frames.store_normals) {
        uint8_t *nd = NULL;
        uint64_t ns = 0;
        st = rtp_normals_encode(s, nv, deform_verts, in->frames.no_zstd, &nd, &ns, err);
        if (!st) {
            secs[S_NORMALS].b.data = nd;
            secs[S_NORMALS].b.size = secs[S_NORMALS].b.cap = (size_t)ns;
        }
    }
    buf_put(&secs[S_META].b, &meta, sizeof meta);
    for (int i = 0; i < N_SEC && !st; i++)
        if (secs[i].b.failed) st = rtp_fail(err, RTP_ERR_NOMEM, "out of memory while serialising");
    if (st) {
        rtp_pack_prepared_free(pp);
        return st;
    }
    set_view(pp, max_usize);
    pp->view.topo_count = topo;

    /* Decode every frame exactly as a reader will: BASE_POSITIONS of
     * deforming objects become decoded frame 0, and max_error is measured
     * per coordinate against the source. */
    float *dec = malloc((size_t)nv * 12 + 16), *ref = malloc((size_t)nv * 12 + 16);
    rtp_frame_decoder *d = NULL;
    if (!dec || !ref) st = rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
    if (!st) st = rtp_frame_decoder_create(&pp->view, &d, err);
    double max_error = 0;
    /* FRAME_BOUNDS and META.bounds become the boxes of what a reader
     * decodes (the source's, computed above, only place the grid):
     * quantized positions may lie outside the source's box. */
    float *fb = (float *)secs[S_BOUNDS].b.data, all_dec[6] = {INFINITY, INFINITY, INFINITY, -INFINITY, -INFINITY, -INFINITY};
    for (uint32_t f = 0; f < nf && !st; f++) {
        st = rtp_frame_decoder_decode(d, f, dec, err);
        if (st) break;
        float b[6] = {INFINITY, INFINITY, INFINITY, -INFINITY, -INFINITY, -INFINITY};
        rtp_bounds_grow(b, b + 3, dec, nv);
        for (uint32_t i = 0; i < s->object_count; i++)
            if (s->objects[i].cls == RTP_CLASS_TOPOLOGY)
                rtp_bounds_grow(b, b + 3, s->objects[i].frames[f].positions, s->objects[i].frames[f].vertex_count);
        if (!(b[0] <= b[3]))
            for (int k = 0; k < 6; k++) b[k] = 0;
        else
            for (int k = 0; k < 3; k++) {
                all_dec[k] = fminf(all_dec[k], b[k]);
                all_dec[k + 3] = fmaxf(all_dec[k + 3], b[k + 3]);
            }
        if (fb) memcpy(fb + (size_t)f * 6, b, sizeof b);
        rtp_progress(&in->progress, stage_of(in), (uint64_t)nf + f + 1, 2 * (uint64_t)nf);
        rtp_scene_flatten(s, f, ref, NULL);
        for (size_t k = 0; k < (size_t)nv * 3; k++) {
            double e = fabs((double)dec[k] - ref[k]);
            if (!(e <= max_error)) max_error = e == e ? e : INFINITY;
        }
        if (f == 0)
            for (uint32_t i = 0; i < s->object_count; i++) {
                const rtp_object_rec *o = &pp->view.objects[i];
                if (o->cls == RTP_CLASS_DEFORMING && o->vertex_count && base)
                    memcpy(base + (size_t)o->first_vertex * 3, dec + (size_t)o->first_vertex * 3,
                           (size_t)o->vertex_count * 12);
            }
    }
    rtp_frame_decoder_free(d);
    free(dec);
    free(ref);
    if (st) {
        rtp_pack_prepared_free(pp);
        return st;
    }
    if (!(all_dec[0] <= all_dec[3]))
        for (int k = 0; k < 6; k++) all_dec[k] = 0;
    ((rtp_meta *)secs[S_META].b.data)->max_error = max_error;
    memcpy(((rtp_meta *)secs[S_META].b.data)->bounds, all_dec, sizeof all_dec);
    *out = pp;
    return RTP_OK;
}

rtp_status rtp_pack_write_prepared(const char *path, const rtp_pack_prepared *pp, uint32_t hierarchy_count,
                                   const rtp_pack_hier_in *hierarchies, uint64_t *file_bytes, rtp_error *err)
{
    const sec *secs = pp->secs;
    const uint32_t nf = pp->view.meta->frame_count;
    rtp_meta meta = *pp->view.meta;
    meta.hierarchy_count = hierarchy_count;

    /* Hierarchies: one section each; end_frame from the next of its kind. */
    sec *hs = calloc(hierarchy_count ? hierarchy_count : 1, sizeof *hs);
    if (!hs) return rtp_fail(err, RTP_ERR_NOMEM, "%s: out of memory", path);
    for (uint32_t h = 0; h < hierarchy_count; h++) {
        const rtp_pack_hier_in *src = &hierarchies[h];
        rtp_hierarchy_rec r;
        memset(&r, 0, sizeof r);
        size_t node_size = src->kind == RTP_HIER_SKD ? sizeof(rtp_skd_node) : sizeof(rtp_bvh_node);
        r.kind = src->kind;
        r.start_frame = src->start_frame;
        r.node_count = src->node_count;
        r.triangle_count = src->triangle_count;
        r.node_offset = sizeof r;
        r.triangle_offset = (r.node_offset + (uint64_t)src->node_count * node_size + RTP_ALIGN - 1) / RTP_ALIGN * RTP_ALIGN;
        memcpy(r.bounds, src->bounds, sizeof r.bounds);
        r.sah_cost = src->sah_cost;
        r.builder = src->builder;
        r.end_frame = nf;
        for (uint32_t g = h + 1; g < hierarchy_count; g++)
            if (hierarchies[g].kind == src->kind) {
                r.end_frame = hierarchies[g].start_frame;
                break;
            }
        r.worst_ratio = src->worst_ratio;
        r.worst_frame = src->worst_frame;
        r.worst_refit_cost = src->worst_refit_cost;
        hs[h].type = RTP_SEC_HIERARCHY;
        hs[h].flags = RTP_SECTION_REQUIRED;
        buf_put(&hs[h].b, &r, sizeof r);
        buf_put(&hs[h].b, src->nodes, (size_t)src->node_count * node_size);
        buf_align(&hs[h].b, RTP_ALIGN);
        buf_put(&hs[h].b, src->triangles, (size_t)src->triangle_count * 3 * sizeof(uint32_t));
    }

    /* Lay out: header, sections (64-aligned), directory. Absent optional
     * sections (no cameras, no stored normals) are not written. */
    const sec *order[N_SEC];
    uint32_t nsing = 0;
    for (int i = 0; i < N_SEC; i++)
        if ((i != S_CAMERAS || meta.camera_count) && (i != S_NORMALS || secs[i].b.data)) order[nsing++] = &secs[i];
    rtp_status st = RTP_OK;
    uint32_t count = nsing + hierarchy_count;
    rtp_section *dir = calloc(count, sizeof *dir);
    int failed = !dir;
    for (uint32_t h = 0; h < hierarchy_count; h++) failed |= hs[h].b.failed;
    rtp_atomic_file af;
    memset(&af, 0, sizeof af);
    if (failed) st = rtp_fail(err, RTP_ERR_NOMEM, "%s: out of memory while serialising", path);
    if (!st) st = rtp_atomic_open(&af, path, err);
    if (!st) {
        static const uint8_t zeros[RTP_ALIGN];
        uint64_t pos = 0;
        fwrite(zeros, 1, sizeof(rtp_header), af.fp); /* header is written last */
        pos = sizeof(rtp_header);
        for (uint32_t i = 0; i < count; i++) {
            const sec *x = i < nsing ? order[i] : &hs[i - nsing];
            const uint8_t *data = x->b.data ? x->b.data : zeros;
            if (x->type == RTP_SEC_META) data = (const uint8_t *)&meta;
            dir[i].type = x->type;
            dir[i].flags = x->flags;
            dir[i].offset = pos;
            dir[i].size = x->b.size;
            dir[i].usize = x->b.size;
            dir[i].checksum = XXH3_64bits(data, x->b.size);
            if (x->b.size) fwrite(data, 1, x->b.size, af.fp);
            pos += x->b.size;
            size_t pad = (RTP_ALIGN - pos % RTP_ALIGN) % RTP_ALIGN;
            fwrite(zeros, 1, pad, af.fp);
            pos += pad;
        }
        rtp_header hd;
        memset(&hd, 0, sizeof hd);
        memcpy(hd.magic, RTP_MAGIC, 8);
        hd.version_major = RTP_VERSION_MAJOR;
        hd.version_minor = RTP_VERSION_MINOR;
        hd.flags = RTP_FLAG_COMPLETE;
        /* The narrow-frames, signed-deltas and row-prediction features
         * whenever one block uses them (FORMAT.md "FRAME_TABLE"), so that
         * readers without them refuse by name. */
        hd.required_features = 0;
        const rtp_frame_rec *ft = (const rtp_frame_rec *)pp->secs[S_FTABLE].b.data;
        for (uint32_t f = 0; ft && f < nf; f++) {
            if (ft[f].flags & RTP_FRAME_WIDTH_MASK) hd.required_features |= RTP_FEATURE_NARROW_FRAMES;
            if (ft[f].flags & RTP_FRAME_SIGNED) hd.required_features |= RTP_FEATURE_SIGNED_DELTAS;
            if (ft[f].flags & RTP_FRAME_ROWS) hd.required_features |= RTP_FEATURE_ROW_PREDICTION;
        }
        hd.directory_offset = pos;
        hd.section_count = count;
        hd.directory_checksum = XXH3_64bits(dir, (size_t)count * sizeof *dir);
        fwrite(dir, sizeof *dir, count, af.fp);
        pos += (uint64_t)count * sizeof *dir;
        hd.file_size = pos;
        hd.header_checksum = XXH3_64bits(&hd, offsetof(rtp_header, header_checksum));
        /* The complete header goes in last: a file cut short before this
         * point starts with 64 zero bytes and is refused as incomplete. */
        if (fflush(af.fp) != 0 || fseek(af.fp, 0, SEEK_SET) != 0 || fwrite(&hd, sizeof hd, 1, af.fp) != 1)
            st = rtp_fail(err, RTP_ERR_IO, "%s: write error", path);
        if (!st) st = rtp_atomic_commit(&af, err);
        else rtp_atomic_abort(&af);
        if (!st && file_bytes) *file_bytes = pos;
    }
    free(dir);
    for (uint32_t h = 0; h < hierarchy_count; h++) free(hs[h].b.data);
    free(hs);
    return st;
}

rtp_status rtp_pack_write(const char *path, const rtp_pack_input *in, double *max_error_out, uint64_t *file_bytes,
                          rtp_error *err)
{
    rtp_pack_prepared *pp;
    rtp_status st = rtp_pack_prepare(in, &pp, err);
    if (st) return st;
    if (max_error_out) *max_error_out = pp->view.meta->max_error;
    st = rtp_pack_write_prepared(path, pp, in->hierarchy_count, in->hierarchies, file_bytes, err);
    rtp_pack_prepared_free(pp);
    return st;
}
