/* bench_mesh.c - see bench_mesh.h. */
#include "bench_mesh.h"

#include "rtp_import.h"
#include "rtp_samples.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

void bench_mesh_free(bench_mesh *m)
{
    free(m->pos);
    free(m->idx);
    memset(m, 0, sizeof *m);
}

static int from_scene(bench_mesh *m, const rtp_scene *s)
{
    uint32_t nv = 0, nt = 0;
    for (uint32_t o = 0; o < s->object_count; o++) {
        if (s->objects[o].frames) continue;
        nv += s->objects[o].vertex_count, nt += s->objects[o].triangle_count;
    }
    if (!nt) return 0;
    m->nv = nv, m->nt = nt;
    m->pos = calloc((size_t)nv * 3 + 4, sizeof(float));
    m->idx = calloc((size_t)nt * 3 + 3, sizeof(uint32_t));
    if (!m->pos || !m->idx) return 0;
    uint32_t vb = 0, tb = 0;
    for (uint32_t o = 0; o < s->object_count; o++) {
        const rtp_object *ob = &s->objects[o];
        if (ob->frames) continue;
        memcpy(m->pos + (size_t)vb * 3, rtp_object_frame(s, ob, 0), (size_t)ob->vertex_count * 12);
        for (size_t i = 0; i < (size_t)ob->triangle_count * 3; i++) m->idx[(size_t)tb * 3 + i] = ob->indices[i] + vb;
        vb += ob->vertex_count, tb += ob->triangle_count;
    }
    return 1;
}

int bench_mesh_load(bench_mesh *m, const char *what, const char *data)
{
    memset(m, 0, sizeof *m);
    snprintf(m->name, sizeof m->name, "%s", what);
    rtp_error err = {0};
    rtp_scene s;
    rtp_scene_init(&s);
    int ok;
    if (strcmp(what, "cloth") == 0 || strcmp(what, "grid1m") == 0) {
        ok = rtp_sample_generate(what, 1, &s, &err) == RTP_OK && from_scene(m, &s);
    } else {
        char path[1024];
        const char *rel = strcmp(what, "bunny") == 0   ? "static/stanford-bunny/bun_zipper.ply"
                          : strcmp(what, "horse") == 0 ? "static/cyberware-horse/horse.ply"
                                                       : what;
        snprintf(path, sizeof path, "%s/%s", data, rel);
        ok = rtp_import_ply(path, NULL, &s, &err) == RTP_OK && from_scene(m, &s);
        if (!ok && err.message[0]) fprintf(stderr, "%s\n", err.message);
    }
    rtp_scene_free(&s);
    if (!ok) {
        bench_mesh_free(m);
        snprintf(m->name, sizeof m->name, "%s", what);
    }
    return ok;
}

uint32_t *bench_mesh_permute(const bench_mesh *m, const uint32_t *order)
{
    uint32_t *out = malloc((size_t)m->nt * 12 + 12);
    if (!out) return NULL;
    for (uint32_t k = 0; k < m->nt; k++)
        for (int v = 0; v < 3; v++) out[3 * (size_t)k + v] = m->idx[3 * (size_t)order[k] + v];
    return out;
}
