/* write_mesh.c - OBJ (one frame) and PC2 (all frames) writers.
 *
 * Both write through rtp_atomic_open / rtp_atomic_commit, so a failed write
 * never leaves a partial file at `path`.
 *
 * OBJ: one `o` per object (names with whitespace, control characters, # or backslash have
 * them replaced by '_', an empty name becomes object_N), `v` with %.9g (nine
 * significant digits round-trip every float exactly; the library never calls
 * setlocale, so the decimal point is '.'), `vn` + `f a//a` when the object has
 * normals, else `f a b c`, 1-based and global across objects. Objects with
 * per-frame meshes write that frame's mesh.
 *
 * PC2: header (version 1, startFrame 0, sampleRate 1 = one sample per frame),
 * then every frame's positions of every object concatenated in object order,
 * little-endian whatever the host. Fixed-topology scenes only.
 */
#include "rtp_import.h"
#include "rtp_file.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static void write_name(FILE *fp, const char *name, uint32_t index)
{
    if (!name || !*name) {
        fprintf(fp, "o object_%u\n", index);
        return;
    }
    fputs("o ", fp);
    for (const unsigned char *c = (const unsigned char *)name; *c; c++)
        fputc(*c <= ' ' || *c == 0x7f || *c == '#' || *c == '\\' ? '_' : *c, fp);
    fputc('\n', fp);
}

rtp_status rtp_write_obj_frame(const char *path, const rtp_scene *scene, uint32_t frame, rtp_error *err)
{
    return rtp_write_obj_frame_labelled(path, scene, frame, frame, scene->frame_count, err);
}

rtp_status rtp_write_obj_frame_labelled(const char *path, const rtp_scene *scene, uint32_t frame, uint32_t label_frame,
                                        uint32_t label_count, rtp_error *err)
{
    if (frame >= scene->frame_count)
        return rtp_fail(err, RTP_ERR_USAGE, "%s: frame %u does not exist (the scene has %u frames)", path, frame,
                        scene->frame_count);
    rtp_atomic_file af;
    rtp_status st = rtp_atomic_open(&af, path, err);
    if (st) return st;
    FILE *fp = af.fp;
    fprintf(fp, "# rtpack OBJ export: frame %u of %u\n", label_frame, label_count);
    uint64_t base = 1; /* OBJ indices are 1-based and global */
    for (uint32_t i = 0; i < scene->object_count; i++) {
        const rtp_object *o = &scene->objects[i];
        uint32_t nv, nt;
        const float *pos, *nrm = NULL;
        const uint32_t *idx;
        if (o->frames) {
            const rtp_frame_mesh *m = &o->frames[frame];
            nv = m->vertex_count;
            nt = m->triangle_count;
            pos = m->positions;
            idx = m->indices;
        } else {
            nv = o->vertex_count;
            nt = o->triangle_count;
            pos = rtp_object_frame(scene, o, frame);
            idx = o->indices;
            if (o->normals) nrm = o->normals + (size_t)frame * nv * 3;
        }
        write_name(fp, o->name, i);
        for (uint32_t v = 0; v < nv; v++)
            fprintf(fp, "v %.9g %.9g %.9g\n", pos[(size_t)v * 3], pos[(size_t)v * 3 + 1], pos[(size_t)v * 3 + 2]);
        if (nrm)
            for (uint32_t v = 0; v < nv; v++)
                fprintf(fp, "vn %.9g %.9g %.9g\n", nrm[(size_t)v * 3], nrm[(size_t)v * 3 + 1], nrm[(size_t)v * 3 + 2]);
        for (uint32_t t = 0; t < nt; t++) {
            unsigned long long a = base + idx[(size_t)t * 3], b = base + idx[(size_t)t * 3 + 1],
                               c = base + idx[(size_t)t * 3 + 2];
            if (nrm) fprintf(fp, "f %llu//%llu %llu//%llu %llu//%llu\n", a, a, b, b, c, c);
            else fprintf(fp, "f %llu %llu %llu\n", a, b, c);
        }
        base += nv;
    }
    return rtp_atomic_commit(&af, err);
}

static void put_le32(uint8_t *b, uint32_t v)
{
    b[0] = (uint8_t)v;
    b[1] = (uint8_t)(v >> 8);
    b[2] = (uint8_t)(v >> 16);
    b[3] = (uint8_t)(v >> 24);
}

static uint32_t f32_bits(float f)
{
    uint32_t u;
    memcpy(&u, &f, 4);
    return u;
}

rtp_status rtp_write_pc2(const char *path, const rtp_scene *scene, rtp_error *err)
{
    uint64_t points = 0;
    for (uint32_t i = 0; i < scene->object_count; i++) {
        if (scene->objects[i].frames)
            return rtp_fail(err, RTP_ERR_UNSUPPORTED, "%s: object '%s' changes topology: PC2 needs fixed topology", path,
                            scene->objects[i].name);
        points += scene->objects[i].vertex_count;
    }
    if (points > INT32_MAX)
        return rtp_fail(err, RTP_ERR_UNSUPPORTED, "%s: %llu points do not fit in PC2's int32 count", path,
                        (unsigned long long)points);
    if (scene->frame_count > INT32_MAX)
        return rtp_fail(err, RTP_ERR_UNSUPPORTED, "%s: %u frames do not fit in PC2's int32 count", path,
                        scene->frame_count);
    rtp_atomic_file af;
    rtp_status st = rtp_atomic_open(&af, path, err);
    if (st) return st;
    uint8_t h[32];
    memset(h, 0, sizeof h);
    memcpy(h, "POINTCACHE2", 12); /* includes the NUL */
    put_le32(h + 12, 1);
    put_le32(h + 16, (uint32_t)points);
    put_le32(h + 20, f32_bits(0.0f));
    put_le32(h + 24, f32_bits(1.0f));
    put_le32(h + 28, scene->frame_count);
    fwrite(h, 1, sizeof h, af.fp);
    uint8_t buf[12 * 256];
    for (uint32_t f = 0; f < scene->frame_count; f++)
        for (uint32_t i = 0; i < scene->object_count; i++) {
            const rtp_object *o = &scene->objects[i];
            const float *p = rtp_object_frame(scene, o, f);
            size_t n = (size_t)o->vertex_count * 3;
            for (size_t k = 0; k < n;) {
                size_t chunk = n - k < sizeof buf / 4 ? n - k : sizeof buf / 4;
                for (size_t j = 0; j < chunk; j++) put_le32(buf + 4 * j, f32_bits(p[k + j]));
                fwrite(buf, 4, chunk, af.fp);
                k += chunk;
            }
        }
    return rtp_atomic_commit(&af, err);
}
