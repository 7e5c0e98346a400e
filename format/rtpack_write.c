/* rtpack_write.c - serialises a classified scene and its hierarchies. */
#include "rtpack.h"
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

rtp_status rtp_pack_write(const char *path, const rtp_pack_input *in, double *max_error_out, uint64_t *file_bytes,
                          rtp_error *err)
{
    const rtp_scene *s = in->scene;
    uint32_t nv, nt;
    rtp_scene_flat_counts(s, &nv, &nt);
    const uint32_t nf = s->frame_count;

    enum { N_SEC = 11 };
    sec secs[N_SEC];
    memset(secs, 0, sizeof secs);
    buf *strings = &secs[1].b;
    secs[0].type = RTP_SEC_META;
    secs[1].type = RTP_SEC_STRINGS;
    secs[2].type = RTP_SEC_OBJECTS;
    secs[3].type = RTP_SEC_BASE_POSITIONS;
    secs[4].type = RTP_SEC_FRAME_BOUNDS;
    secs[5].type = RTP_SEC_TRANSFORMS;
    secs[6].type = RTP_SEC_FRAME_TABLE;
    secs[7].type = RTP_SEC_FRAME_DATA;
    secs[8].type = RTP_SEC_CAMERAS;
    secs[9].type = RTP_SEC_TOPOLOGY_FRAMES;
    for (int i = 0; i < N_SEC; i++) secs[i].flags = RTP_SECTION_REQUIRED;
    secs[8].flags = 0; /* cameras are optional: a reader may skip them */

    rtp_meta meta;
    memset(&meta, 0, sizeof meta);
    meta.frame_count = nf;
    meta.object_count = s->object_count;
    meta.vertex_count = nv;
    meta.triangle_count = nt;
    meta.seconds_per_frame = s->seconds_per_frame;
    meta.tolerance = in->tolerance;
    meta.camera_count = s->camera_count;
    meta.hierarchy_count = in->hierarchy_count;
    meta.source_string = str_add(strings, s->source);
    meta.options_string = str_add(strings, in->options);
    meta.tool_string = str_add(strings, "rtpack " RTPACK_VERSION_STRING);

    /* Objects, and the per-frame streams they need. */
    uint32_t vbase = 0, rigid = 0, deform_verts = 0, topo = 0;
    double max_error = 0;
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
            }
            if (o->cls == RTP_CLASS_STATIC || o->cls == RTP_CLASS_RIGID)
                if (o->fit_error > max_error) max_error = o->fit_error;
        }
        buf_put(&secs[2].b, &r, sizeof r);
    }
    meta.rigid_count = rigid;
    meta.deforming_vertex_count = deform_verts;
    meta.max_error = max_error;

    /* Base positions: frame 0 of every fixed-topology vertex. */
    float *base = buf_grow(&secs[3].b, (size_t)nv * 3 * sizeof(float));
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
        buf_put(&secs[4].b, b, sizeof b);
    }
    if (!(all[0] <= all[3]))
        for (int k = 0; k < 6; k++) all[k] = 0;
    memcpy(meta.bounds, all, sizeof all);

    /* Rigid transforms, frame-major. */
    for (uint32_t f = 0; f < nf && rigid; f++)
        for (uint32_t i = 0; i < s->object_count; i++)
            if (s->objects[i].cls == RTP_CLASS_RIGID)
                buf_put(&secs[5].b, s->objects[i].transforms + (size_t)f * 12, 12 * sizeof(float));

    /* Deforming vertices, raw float32 per frame (this version). */
    for (uint32_t f = 0; f < nf; f++) {
        rtp_frame_rec fr;
        memset(&fr, 0, sizeof fr);
        fr.offset = secs[7].b.size;
        fr.size = deform_verts * 3 * (uint32_t)sizeof(float);
        fr.encoding = RTP_FRAME_RAW;
        for (uint32_t i = 0; i < s->object_count; i++) {
            const rtp_object *o = &s->objects[i];
            if (o->cls == RTP_CLASS_DEFORMING)
                buf_put(&secs[7].b, rtp_object_frame(s, o, f), (size_t)o->vertex_count * 3 * sizeof(float));
        }
        buf_put(&secs[6].b, &fr, sizeof fr);
    }

    /* Cameras: records, then float[frame][10] per camera. */
    {
        buf *cb = &secs[8].b;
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
        buf *tb = &secs[9].b;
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
    buf_put(&secs[0].b, &meta, sizeof meta);

    /* Hierarchies: one section each. */
    sec *hs = calloc(in->hierarchy_count ? in->hierarchy_count : 1, sizeof *hs);
    if (!hs) return rtp_fail(err, RTP_ERR_NOMEM, "%s: out of memory", path);
    for (uint32_t h = 0; h < in->hierarchy_count; h++) {
        const rtp_pack_hier_in *src = &in->hierarchies[h];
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
        hs[h].type = RTP_SEC_HIERARCHY;
        hs[h].flags = RTP_SECTION_REQUIRED;
        buf_put(&hs[h].b, &r, sizeof r);
        buf_put(&hs[h].b, src->nodes, (size_t)src->node_count * node_size);
        buf_align(&hs[h].b, RTP_ALIGN);
        buf_put(&hs[h].b, src->triangles, (size_t)src->triangle_count * 3 * sizeof(uint32_t));
    }

    /* Lay out: header, sections (64-aligned), directory. */
    rtp_status st = RTP_OK;
    uint32_t count = N_SEC - 1 + in->hierarchy_count;
    rtp_section *dir = calloc(count, sizeof *dir);
    int failed = !dir;
    for (int i = 0; i < N_SEC; i++) failed |= secs[i].b.failed;
    for (uint32_t h = 0; h < in->hierarchy_count; h++) failed |= hs[h].b.failed;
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
            sec *x = i < N_SEC - 1 ? &secs[i] : &hs[i - (N_SEC - 1)];
            dir[i].type = x->type;
            dir[i].flags = x->flags;
            dir[i].offset = pos;
            dir[i].size = x->b.size;
            dir[i].usize = x->b.size;
            dir[i].checksum = XXH3_64bits(x->b.data ? x->b.data : zeros, x->b.size);
            if (x->b.size) fwrite(x->b.data, 1, x->b.size, af.fp);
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
        hd.required_features = 0;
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
    if (max_error_out) *max_error_out = max_error;
    free(dir);
    for (int i = 0; i < N_SEC; i++) free(secs[i].b.data);
    for (uint32_t h = 0; h < in->hierarchy_count; h++) free(hs[h].b.data);
    free(hs);
    return st;
}
