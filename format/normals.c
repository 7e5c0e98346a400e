/* normals.c - the optional NORMALS section (`rtpack compile --normals
 * store`): per-vertex normals kept from the source instead of recomputed by
 * the player. FORMAT.md "NORMALS" is the byte-level spec.
 *
 * Only what changes is stored per frame, as for positions: every
 * fixed-topology vertex's normal once (frame 0), which static objects use at
 * every frame and rigid objects turn with the frame's transform (its
 * cofactor matrix, the transform normals follow, also under reflections);
 * the deforming vertices' normals once per frame. Normals are octahedral
 * unit vectors in two snorm16 (Cigolle et al., "A Survey of Efficient
 * Representations for Independent Unit Vectors", JCGT 2014): 4 bytes, at
 * most ~0.006 degrees off; each frame's block is meshopt-coded (neighbours'
 * normals are alike), then zstd-compressed when that is smaller. Frames are
 * independent (no deltas between frames): any frame decodes on its own. Sources without normals get area-weighted vertex normals,
 * which is what the player would have computed. */
#include "rtpack_internal.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <meshoptimizer.h>
#include <zstd.h>

#define NORMALS_HEAD 32u
#define NORMALS_OCT16 1u

void rtp_normals_compute_range(const float *pos, uint32_t lo, uint32_t hi, const uint32_t *tris, uint32_t nt, float *out)
{
    memset(out + (size_t)lo * 3, 0, (size_t)(hi - lo) * 12);
    for (uint32_t t = 0; t < nt; t++) {
        const uint32_t *v = tris + (size_t)t * 3;
        const int own[3] = {v[0] - lo < hi - lo, v[1] - lo < hi - lo, v[2] - lo < hi - lo};
        if (!(own[0] | own[1] | own[2])) continue;
        const float *a = pos + (size_t)v[0] * 3, *b = pos + (size_t)v[1] * 3, *c = pos + (size_t)v[2] * 3;
        const float e1[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]}, e2[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
        /* The cross product's length is twice the area: area weighting. */
        const float n[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]};
        for (int k = 0; k < 3; k++)
            if (own[k])
                for (int j = 0; j < 3; j++) out[(size_t)v[k] * 3 + j] += n[j];
    }
    for (uint32_t i = lo; i < hi; i++) {
        float *n = out + (size_t)i * 3;
        const float l = sqrtf(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
        if (l > 0) n[0] /= l, n[1] /= l, n[2] /= l; /* isolated or degenerate vertices stay zero */
    }
}

void rtp_normals_compute(const float *pos, uint32_t nv, const uint32_t *tris, uint32_t nt, float *out)
{
    rtp_normals_compute_range(pos, 0, nv, tris, nt, out);
}

static inline float sgn(float x) { return x < 0 ? -1.0f : 1.0f; }

static void oct_encode(const float n[3], int16_t out[2])
{
    float x = n[0], y = n[1], z = n[2];
    const float l1 = fabsf(x) + fabsf(y) + fabsf(z);
    if (!(l1 > 0) || !isfinite(l1)) x = 0, y = 0, z = 1;
    else x /= l1, y /= l1, z /= l1;
    if (z < 0) {
        const float ox = x;
        x = (1 - fabsf(y)) * sgn(ox);
        y = (1 - fabsf(ox)) * sgn(y);
    }
    for (int k = 0; k < 2; k++) {
        float v = k ? y : x;
        v = v < -1 ? -1 : v > 1 ? 1 : v;
        out[k] = (int16_t)lrintf(v * 32767.0f);
    }
}

static inline void oct_decode(const int16_t q[2], float n[3])
{
    float x = (float)q[0] / 32767.0f, y = (float)q[1] / 32767.0f;
    x = x < -1 ? -1 : x, y = y < -1 ? -1 : y; /* -32768 */
    const float z = 1 - fabsf(x) - fabsf(y);
    if (z < 0) {
        const float ox = x;
        x = (1 - fabsf(y)) * sgn(ox);
        y = (1 - fabsf(ox)) * sgn(y);
    }
    const float l = sqrtf(x * x + y * y + z * z); /* >= 1/sqrt(3) */
    n[0] = x / l, n[1] = y / l, n[2] = z / l;
}

/* Normals of fixed-topology object o at frame f (its own vertex numbering). */
static void object_normals(const rtp_object *o, uint32_t f, float *out)
{
    const uint32_t fr = o->single_frame ? 0 : f;
    const size_t n3 = (size_t)o->vertex_count * 3;
    if (o->normals) memcpy(out, o->normals + fr * n3, n3 * 4);
    else rtp_normals_compute(o->positions + fr * n3, o->vertex_count, o->indices, o->triangle_count, out);
}

typedef struct nbuf {
    uint8_t *data;
    size_t size, cap;
} nbuf;

static int nput(nbuf *b, const void *src, size_t n)
{
    if (n > b->cap - b->size) {
        size_t cap = b->cap ? b->cap : 4096;
        while (n > cap - b->size) cap *= 2;
        uint8_t *d = realloc(b->data, cap);
        if (!d) return 0;
        b->data = d, b->cap = cap;
    }
    if (n) memcpy(b->data + b->size, src, n);
    b->size += n;
    return 1;
}

rtp_status rtp_normals_encode(const rtp_scene *s, uint32_t nv, uint32_t dv, int no_zstd, uint8_t **data,
                              uint64_t *size, rtp_error *err)
{
    *data = NULL, *size = 0;
    const uint32_t nf = s->frame_count;
    uint32_t maxv = 1;
    for (uint32_t i = 0; i < s->object_count; i++)
        if (s->objects[i].cls != RTP_CLASS_TOPOLOGY && s->objects[i].vertex_count > maxv) maxv = s->objects[i].vertex_count;
    nbuf b = {0};
    const uint64_t recs = NORMALS_HEAD + (uint64_t)nv * 4;
    float *tmp = malloc((size_t)maxv * 12);
    int16_t *q = malloc(((size_t)(nv > dv ? nv : dv) + 1) * 4);
    const size_t mcap = meshopt_encodeVertexBufferBound(dv, 4), zcap = ZSTD_compressBound(mcap);
    uint8_t *z = malloc(zcap + 1), *mo = malloc(mcap + 1);
    uint8_t *table = calloc((size_t)nf + 1, 16);
    int ok = tmp && q && z && mo && table;
    uint32_t head[4] = {NORMALS_OCT16, nv, nf, 0};
    const uint64_t offs[2] = {NORMALS_HEAD, recs};
    ok = ok && nput(&b, head, 16) && nput(&b, offs, 16);
    /* Frame 0 of every fixed-topology vertex. */
    uint32_t at = 0;
    for (uint32_t i = 0; i < s->object_count && ok; i++) {
        const rtp_object *o = &s->objects[i];
        if (o->cls == RTP_CLASS_TOPOLOGY) continue;
        object_normals(o, 0, tmp);
        for (uint32_t v = 0; v < o->vertex_count; v++) oct_encode(tmp + (size_t)v * 3, q + (size_t)(at + v) * 2);
        at += o->vertex_count;
    }
    ok = ok && nput(&b, q, (size_t)nv * 4) && nput(&b, table, (size_t)nf * 16);
    /* Deforming vertices, every frame. */
    for (uint32_t f = 0; f < nf && ok; f++) {
        uint32_t d = 0;
        for (uint32_t i = 0; i < s->object_count; i++) {
            const rtp_object *o = &s->objects[i];
            if (o->cls != RTP_CLASS_DEFORMING) continue;
            object_normals(o, f, tmp);
            for (uint32_t v = 0; v < o->vertex_count; v++) oct_encode(tmp + (size_t)v * 3, q + (size_t)(d + v) * 2);
            d += o->vertex_count;
        }
        /* Neighbouring vertices have similar normals: meshopt's byte-wise
         * delta coding, then zstd where it shrinks the block further. */
        meshopt_encodeVertexVersion(0); /* the stream version FORMAT.md names (header byte 0xA0) */
        const size_t raw = dv ? meshopt_encodeVertexBuffer(mo, mcap, q, dv, 4) : 0;
        if (dv && !raw) {
            ok = 0;
            break;
        }
        const void *blk = mo;
        size_t n = raw;
        if (!no_zstd && raw) {
            size_t r = ZSTD_compress(z, zcap, mo, raw, 9);
            if (!ZSTD_isError(r) && r < raw) blk = z, n = r;
        }
        static const uint8_t pad[4];
        ok = nput(&b, pad, (4 - b.size % 4) % 4); /* block offsets are multiples of 4 (FORMAT.md) */
        if (!ok) break;
        const uint64_t off = b.size;
        const uint32_t sz[2] = {(uint32_t)n, (uint32_t)raw};
        memcpy(b.data + recs + (size_t)f * 16, &off, 8);
        memcpy(b.data + recs + (size_t)f * 16 + 8, sz, 8);
        ok = nput(&b, blk, n);
    }
    free(tmp), free(q), free(z), free(mo), free(table);
    if (!ok) {
        free(b.data);
        return rtp_fail(err, RTP_ERR_NOMEM, "NORMALS: out of memory");
    }
    *data = b.data;
    *size = b.size;
    return RTP_OK;
}

rtp_status rtp_normals_validate(const uint8_t *sec, uint64_t size, const rtp_meta *m, const char *name, int *usable,
                                rtp_error *err)
{
    *usable = 0;
    if (size < NORMALS_HEAD) return rtp_fail(err, RTP_ERR_INVALID, "%s: NORMALS: shorter than its head", name);
    uint32_t head[4];
    uint64_t offs[2];
    memcpy(head, sec, 16);
    memcpy(offs, sec + 16, 16);
    /* An encoding from a later writer: the section is optional, so the
     * file stays readable and the player recomputes normals. */
    if (head[0] != NORMALS_OCT16) return RTP_OK;
    if (head[1] != m->vertex_count || head[2] != m->frame_count || head[3])
        return rtp_fail(err, RTP_ERR_INVALID, "%s: NORMALS: byte 4: counts disagree with META", name);
    const uint64_t nf = m->frame_count, dv = m->deforming_vertex_count;
    if (offs[0] % 4 || !rtp_range_ok(offs[0], (uint64_t)m->vertex_count * 4, size) || offs[1] % 4 ||
        !rtp_range_ok(offs[1], nf * 16, size))
        return rtp_fail(err, RTP_ERR_INVALID, "%s: NORMALS: byte 16: arrays outside the section", name);
    for (uint64_t f = 0; f < nf; f++) {
        uint64_t off;
        uint32_t sz[2];
        memcpy(&off, sec + offs[1] + f * 16, 8);
        memcpy(sz, sec + offs[1] + f * 16 + 8, 8);
        if (sz[1] > meshopt_encodeVertexBufferBound(dv, 4) || (dv != 0) != (sz[1] != 0) || sz[0] > sz[1] ||
            (sz[0] == 0 && sz[1] != 0) || off % 4 || !rtp_range_ok(off, sz[0], size))
            return rtp_fail(err, RTP_ERR_INVALID, "%s: NORMALS: frame %llu: block record invalid", name,
                            (unsigned long long)f);
    }
    *usable = 1;
    return RTP_OK;
}

int rtp_pack_has_normals(const rtp_pack *p) { return p->normals != NULL; }

rtp_status rtp_pack_decode_normals(const rtp_pack *p, uint32_t frame, float *out, rtp_error *err)
{
    const rtp_meta *m = p->meta;
    if (!p->normals) return rtp_fail(err, RTP_ERR_USAGE, "the file stores no normals (compile with --normals store)");
    if (frame >= m->frame_count)
        return rtp_fail(err, RTP_ERR_USAGE, "frame %u out of range (%u frames)", frame, m->frame_count);
    /* Validated at open: offsets, counts and block sizes. */
    const uint8_t *sec = p->normals;
    uint64_t offs[2], off;
    uint32_t sz[2];
    memcpy(offs, sec + 16, 16);
    memcpy(&off, sec + offs[1] + (uint64_t)frame * 16, 8);
    memcpy(sz, sec + offs[1] + (uint64_t)frame * 16 + 8, 8);
    const int16_t *base = (const int16_t *)(sec + offs[0]);
    const uint32_t dv = m->deforming_vertex_count;
    int16_t *def = malloc((size_t)dv * 4 + 4);
    uint8_t *z = sz[0] < sz[1] ? malloc(sz[1]) : NULL;
    if (!def || (sz[0] < sz[1] && !z)) {
        free(def), free(z);
        return rtp_fail(err, RTP_ERR_NOMEM, "NORMALS: out of memory");
    }
    const uint8_t *blk = sec + off;
    if (z) {
        size_t r = ZSTD_decompress(z, sz[1], blk, sz[0]);
        if (ZSTD_isError(r) || r != sz[1]) {
            free(def), free(z);
            return rtp_fail(err, RTP_ERR_INVALID, "NORMALS: frame %u: zstd block does not decode to %u bytes", frame,
                            sz[1]);
        }
        blk = z;
    }
    if (dv && (blk[0] != RTP_MESHOPT_HEADER || meshopt_decodeVertexBuffer(def, dv, 4, blk, sz[1]) != 0)) {
        free(def), free(z);
        return rtp_fail(err, RTP_ERR_INVALID, "NORMALS: frame %u: meshopt vertex stream does not decode", frame);
    }
    free(z);
    for (uint32_t i = 0; i < m->object_count; i++) {
        const rtp_object_rec *o = &p->objects[i];
        if (o->cls == RTP_CLASS_TOPOLOGY) continue; /* no global vertices (first_vertex unused) */
        float *dst = out + (size_t)o->first_vertex * 3;
        const int16_t *src = base + (size_t)o->first_vertex * 2;
        switch (o->cls) {
        case RTP_CLASS_STATIC:
            for (uint32_t v = 0; v < o->vertex_count; v++) oct_decode(src + (size_t)v * 2, dst + (size_t)v * 3);
            break;
        case RTP_CLASS_RIGID: {
            const float *x = p->transforms + ((size_t)frame * m->rigid_count + o->slot) * 12;
            /* Cofactor of the linear part: how a surface normal maps. */
            const float a = x[0], b = x[1], c = x[2], d = x[4], e = x[5], f = x[6], g = x[8], h = x[9], k = x[10];
            const float cof[9] = {e * k - f * h, f * g - d * k, d * h - e * g, c * h - b * k, a * k - c * g,
                                  b * g - a * h, b * f - c * e, c * d - a * f, a * e - b * d};
            for (uint32_t v = 0; v < o->vertex_count; v++) {
                float n[3], r[3];
                oct_decode(src + (size_t)v * 2, n);
                for (int j = 0; j < 3; j++) r[j] = cof[3 * j] * n[0] + cof[3 * j + 1] * n[1] + cof[3 * j + 2] * n[2];
                const float l = sqrtf(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
                float *o3 = dst + (size_t)v * 3;
                if (l > 0 && isfinite(l)) o3[0] = r[0] / l, o3[1] = r[1] / l, o3[2] = r[2] / l;
                else o3[0] = n[0], o3[1] = n[1], o3[2] = n[2];
            }
            break;
        }
        case RTP_CLASS_DEFORMING:
            for (uint32_t v = 0; v < o->vertex_count; v++)
                oct_decode(def + ((size_t)o->slot + v) * 2, dst + (size_t)v * 3);
            break;
        default:
            break;
        }
    }
    free(def);
    return RTP_OK;
}
