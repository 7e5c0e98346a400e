/* samples.c - procedural sample animations (see rtp_samples.h). */
#include "rtp_samples.h"

#include "rtp_file.h"
#include "rtp_gltf_write.h"
#include "rtp_import.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

const char *const rtp_sample_names[] = {"cloth", "twist", "rigid", "hard", "skinned", "terrain", "grid1m", NULL};

static const double PI = 3.14159265358979323846;

/* A (nu x nv) grid of vertices: triangles only; positions filled by caller.
 * Each cell (a, b = a + 1, c = a + nu, d = c + 1) is split along b-c, or
 * with split_ad along a-d as (a, b, d), (a, d, c) (BENCH-SCENES.md's grid). */
static rtp_status grid_cells(rtp_scene *s, const char *name, uint32_t nu, uint32_t nv, int split_ad, rtp_object **out,
                             rtp_error *err)
{
    *out = NULL;
    rtp_object *o = rtp_scene_add_object(s, name);
    if (!o) return rtp_fail(err, RTP_ERR_NOMEM, "sample: out of memory");
    o->vertex_count = nu * nv;
    o->triangle_count = 2 * (nu - 1) * (nv - 1);
    o->indices = malloc((size_t)o->triangle_count * 3 * sizeof(uint32_t));
    o->positions = malloc((size_t)s->frame_count * o->vertex_count * 3 * sizeof(float));
    if (!o->indices || !o->positions) return rtp_fail(err, RTP_ERR_NOMEM, "sample: out of memory");
    uint32_t *t = o->indices;
    for (uint32_t j = 0; j + 1 < nv; j++)
        for (uint32_t i = 0; i + 1 < nu; i++) {
            uint32_t a = j * nu + i, b = a + 1, c = a + nu, d = c + 1;
            if (split_ad) {
                *t++ = a; *t++ = b; *t++ = d;
                *t++ = a; *t++ = d; *t++ = c;
            } else {
                *t++ = a; *t++ = c; *t++ = b;
                *t++ = b; *t++ = c; *t++ = d;
            }
        }
    *out = o;
    return RTP_OK;
}

static rtp_status grid_object(rtp_scene *s, const char *name, uint32_t nu, uint32_t nv, rtp_object **out,
                              rtp_error *err)
{
    return grid_cells(s, name, nu, nv, 0, out, err);
}

static rtp_status gen_cloth(rtp_scene *s, rtp_error *err)
{
    const uint32_t n = 160;
    rtp_object *o = NULL;
    rtp_status st = grid_object(s, "cloth", n, n, &o, err);
    if (st) return st;
    for (uint32_t f = 0; f < s->frame_count; f++) {
        double t = f * s->seconds_per_frame;
        float *p = o->positions + (size_t)f * o->vertex_count * 3;
        for (uint32_t j = 0; j < n; j++)
            for (uint32_t i = 0; i < n; i++) {
                double u = (double)i / (n - 1), v = (double)j / (n - 1);
                /* A flag pinned along u = 0, waves travelling along u whose
                 * amplitude grows away from the pole. */
                double amp = 0.25 * u;
                double y = amp * sin(2 * PI * (1.5 * u - 0.8 * t)) * cos(PI * (v - 0.5) + 0.3 * sin(2 * PI * t));
                double z = 0.08 * u * sin(2 * PI * (2 * v + 0.5 * t));
                *p++ = (float)(2 * u - 1);
                *p++ = (float)(2 * v - 1);
                *p++ = (float)(y + z);
            }
    }
    return RTP_OK;
}

static rtp_status gen_twist(rtp_scene *s, rtp_error *err)
{
    const uint32_t seg = 64, rings = 96;
    rtp_object *o = NULL;
    rtp_status st = grid_object(s, "twist", seg + 1, rings, &o, err);
    if (st) return st;
    for (uint32_t f = 0; f < s->frame_count; f++) {
        double t = f * s->seconds_per_frame;
        double twist = 1.5 * sin(2 * PI * t / 2.0), bend = 0.6 * sin(2 * PI * t / 3.0);
        float *p = o->positions + (size_t)f * o->vertex_count * 3;
        for (uint32_t r = 0; r < rings; r++) {
            double h = (double)r / (rings - 1); /* 0..1 up the column */
            for (uint32_t k = 0; k <= seg; k++) {
                /* Square-ish cross-section (superellipse) so the twist shows. */
                double a = 2 * PI * k / seg + twist * h;
                double ca = cos(a), sa = sin(a);
                double rad = 0.25 / pow(pow(fabs(cos(2 * PI * k / seg)), 4) + pow(fabs(sin(2 * PI * k / seg)), 4), 0.25);
                double x = rad * ca, z = rad * sa, y = 2 * h - 1;
                /* Bend: rotate about z by an angle growing with height. */
                double b = bend * h, cb = cos(b), sb = sin(b);
                double bx = x * cb - (y + 1) * sb, by = x * sb + (y + 1) * cb - 1;
                *p++ = (float)bx;
                *p++ = (float)by;
                *p++ = (float)z;
            }
        }
    }
    return RTP_OK;
}

static const float cube_v[8][3] = {{-1, -1, -1}, {1, -1, -1}, {1, 1, -1}, {-1, 1, -1},
                                   {-1, -1, 1},  {1, -1, 1},  {1, 1, 1},  {-1, 1, 1}};
static const uint32_t cube_t[12][3] = {{0, 2, 1}, {0, 3, 2}, {4, 5, 6}, {4, 6, 7}, {0, 1, 5}, {0, 5, 4},
                                       {2, 3, 7}, {2, 7, 6}, {1, 2, 6}, {1, 6, 5}, {0, 4, 7}, {0, 7, 3}};

static rtp_object *add_mesh(rtp_scene *s, const char *name, uint32_t nv, uint32_t nt, rtp_error *err)
{
    rtp_object *o = rtp_scene_add_object(s, name);
    if (!o) return NULL;
    o->vertex_count = nv;
    o->triangle_count = nt;
    o->indices = malloc((size_t)nt * 3 * sizeof(uint32_t) + 1);
    o->positions = malloc((size_t)s->frame_count * nv * 3 * sizeof(float) + 1);
    if (!o->indices || !o->positions) return NULL;
    return o;
}

static rtp_status gen_rigid(rtp_scene *s, rtp_error *err)
{
    rtp_object *floor = NULL;
    rtp_status st = grid_object(s, "floor", 21, 21, &floor, err);
    if (st) return st;
    for (uint32_t f = 0; f < s->frame_count; f++) {
        float *p = floor->positions + (size_t)f * floor->vertex_count * 3;
        for (uint32_t j = 0; j < 21; j++)
            for (uint32_t i = 0; i < 21; i++) {
                *p++ = (float)(-2 + 0.2 * i);
                *p++ = -1.0f;
                *p++ = (float)(-2 + 0.2 * j);
            }
    }
    for (int b = 0; b < 3; b++) {
        char name[32];
        snprintf(name, sizeof name, "box%d", b);
        rtp_object *o = add_mesh(s, name, 8, 12, err);
        if (!o) return rtp_fail(err, RTP_ERR_NOMEM, "sample: out of memory");
        memcpy(o->indices, cube_t, sizeof cube_t);
        double size = 0.2 + 0.1 * b;
        for (uint32_t f = 0; f < s->frame_count; f++) {
            double t = f * s->seconds_per_frame;
            double ang = (b + 1) * t * PI / 2, ca = cos(ang), sa = sin(ang);
            double cx = 1.2 * cos(2 * PI * (t / 4 + b / 3.0)), cz = 1.2 * sin(2 * PI * (t / 4 + b / 3.0));
            double cy = -1 + size + 0.4 * fabs(sin(PI * t + b));
            float *p = o->positions + (size_t)f * 8 * 3;
            for (int v = 0; v < 8; v++) {
                double x = cube_v[v][0] * size, y = cube_v[v][1] * size, z = cube_v[v][2] * size;
                *p++ = (float)(cx + ca * x + sa * z);
                *p++ = (float)(cy + y);
                *p++ = (float)(cz - sa * x + ca * z);
            }
        }
    }
    return RTP_OK;
}

/* Degenerate geometry: zero-area (collinear and coincident), slivers of
 * 1e-7 aspect, duplicated triangles, and the whole set again at +1e6. */
static rtp_status gen_hard(rtp_scene *s, rtp_error *err)
{
    uint32_t state = 12345u;
    for (int copy = 0; copy < 2; copy++) {
        rtp_object *o = add_mesh(s, copy ? "hard_offset_1e6" : "hard", 4 * 64 * 3, 4 * 64, err);
        if (!o) return rtp_fail(err, RTP_ERR_NOMEM, "sample: out of memory");
        const double off = copy ? 1e6 : 0;
        float *p0 = o->positions;
        for (uint32_t t = 0; t < o->triangle_count; t++) {
            double a[3], b[3], c[3];
            for (int k = 0; k < 3; k++) {
                state = state * 1664525u + 1013904223u;
                a[k] = (state >> 8) / 16777216.0 * 2 - 1;
            }
            int kind = t % 4;
            for (int k = 0; k < 3; k++) {
                if (kind == 0) { /* collinear */
                    b[k] = a[k] + 0.1 * (k + 1);
                    c[k] = a[k] + 0.2 * (k + 1);
                } else if (kind == 1) { /* sliver */
                    b[k] = a[k] + (k == 0 ? 0.3 : 0);
                    c[k] = a[k] + (k == 0 ? 0.15 : (k == 1 ? 3e-8 : 0));
                } else { /* a normal triangle, and kind 3 repeats kind 2's (duplicate) */
                    b[k] = a[k] + (k == 1 ? 0.1 : 0);
                    c[k] = a[k] + (k == 2 ? 0.1 : 0);
                }
            }
            if (kind == 3) {
                memcpy(p0 + (size_t)t * 9, p0 + (size_t)(t - 1) * 9, 9 * sizeof(float));
            } else {
                for (int k = 0; k < 3; k++) {
                    p0[(size_t)t * 9 + k] = (float)(a[k] + off);
                    p0[(size_t)t * 9 + 3 + k] = (float)(b[k] + off);
                    p0[(size_t)t * 9 + 6 + k] = (float)(c[k] + off);
                }
            }
            for (int k = 0; k < 3; k++) o->indices[t * 3 + k] = t * 3 + k;
        }
        /* Every frame equal: the hard sample is static. */
        for (uint32_t f = 1; f < s->frame_count; f++)
            memcpy(o->positions + (size_t)f * o->vertex_count * 3, p0, (size_t)o->vertex_count * 3 * sizeof(float));
    }
    return RTP_OK;
}

/* A static 1M-triangle height field (sums of sines, no randomness): the
 * "large static scan" stand-in for load and trace benchmarks. */
static rtp_status gen_terrain(rtp_scene *s, rtp_error *err)
{
    const uint32_t n = 708; /* 2 * 707^2 = 999,698 triangles */
    rtp_object *o = NULL;
    rtp_status st = grid_object(s, "terrain", n, n, &o, err);
    if (st) return st;
    float *p = o->positions;
    for (uint32_t j = 0; j < n; j++)
        for (uint32_t i = 0; i < n; i++) {
            double u = (double)i / (n - 1) * 2 - 1, v = (double)j / (n - 1) * 2 - 1, h = 0, a = 0.25, f = 1.5;
            for (int oct = 0; oct < 5; oct++, a *= 0.5, f *= 2.03)
                h += a * sin(f * PI * u + 1.3 * oct) * cos(f * PI * v * 0.9 + 0.7 * oct);
            *p++ = (float)u;
            *p++ = (float)h;
            *p++ = (float)v;
        }
    for (uint32_t f = 1; f < s->frame_count; f++)
        memcpy(o->positions + (size_t)f * o->vertex_count * 3, o->positions, (size_t)o->vertex_count * 12);
    return RTP_OK;
}

/* The "1M grid" of ../shared/BENCH-SCENES.md, exactly: 709 x 709 vertices
 * in z-up heightfield form, float arithmetic as the definition gives it,
 * triangles (a, b, d), (a, d, c) per cell: 1,002,528 triangles. The scene
 * on which first-image and per-frame speed are checked against Embree. */
static rtp_status gen_grid1m(rtp_scene *s, rtp_error *err)
{
    const uint32_t n = 709;
    rtp_object *o = NULL;
    rtp_status st = grid_cells(s, "grid1m", n, n, 1, &o, err);
    if (st) return st;
    float *p = o->positions;
    for (uint32_t j = 0; j < n; j++)
        for (uint32_t i = 0; i < n; i++) {
            const float x = -1 + 2 * (float)i / 708, y = -1 + 2 * (float)j / 708;
            *p++ = x;
            *p++ = y;
            *p++ = 0.1f * sinf(6 * x) * cosf(5 * y) + 0.02f * sinf(23 * x + 17 * y);
        }
    for (uint32_t f = 1; f < s->frame_count; f++)
        memcpy(o->positions + (size_t)f * o->vertex_count * 3, o->positions, (size_t)o->vertex_count * 12);
    return RTP_OK;
}

rtp_status rtp_sample_generate(const char *name, uint32_t frames, rtp_scene *s, rtp_error *err)
{
    rtp_scene_init(s);
    s->seconds_per_frame = 1.0 / 30.0;
    if (strcmp(name, "cloth") == 0) {
        s->frame_count = frames ? frames : 60;
        return gen_cloth(s, err);
    }
    if (strcmp(name, "twist") == 0) {
        s->frame_count = frames ? frames : 60;
        return gen_twist(s, err);
    }
    if (strcmp(name, "rigid") == 0) {
        s->frame_count = frames ? frames : 60;
        return gen_rigid(s, err);
    }
    if (strcmp(name, "hard") == 0) {
        s->frame_count = frames ? frames : 2;
        return gen_hard(s, err);
    }
    if (strcmp(name, "terrain") == 0) {
        s->frame_count = frames ? frames : 1;
        return gen_terrain(s, err);
    }
    if (strcmp(name, "grid1m") == 0) {
        s->frame_count = frames ? frames : 1;
        return gen_grid1m(s, err);
    }
    return rtp_fail(err, RTP_ERR_USAGE, "unknown sample '%s' (cloth, twist, rigid, hard, skinned, terrain, grid1m)", name);
}

rtp_status rtp_sample_write(const char *name, uint32_t frames, const char *dir, char *input_out, size_t input_size,
                            rtp_error *err)
{
    if (rtp_make_dirs(dir, err)) return err->code;
    if (strcmp(name, "skinned") == 0) {
        /* A skinned glTF written by our glTF writer: a two-joint cylinder of
         * 256 x 128 quads (65,536 triangles) bending over one second. */
        rtp_gltf_test_params gp = {256, 128, 0};
        char path[4096];
        snprintf(path, sizeof path, "%s/skinned.glb", dir);
        snprintf(input_out, input_size, "%s", path);
        return rtp_gltf_write_test_asset(path, RTP_GLTF_TEST_SKINNED_CYLINDER, &gp, err);
    }
    rtp_scene s;
    rtp_status st = rtp_sample_generate(name, frames, &s, err);
    char path[4096];
    if (!st && (strcmp(name, "twist") == 0 || (strcmp(name, "grid1m") == 0 && s.frame_count > 1))) {
        /* A base mesh plus a point cache, as DCC tools export deformation
         * (the 1M grid's frames are all alike: a static scene played over
         * several frames, to time steady-state tracing). */
        snprintf(path, sizeof path, "%s/%s.obj", dir, name);
        st = rtp_write_obj_frame(path, &s, 0, err);
        snprintf(path, sizeof path, "%s/%s.pc2", dir, name);
        if (!st) st = rtp_write_pc2(path, &s, err);
        snprintf(input_out, input_size, "%s/%s.obj %s/%s.pc2", dir, name, dir, name);
    } else {
        for (uint32_t f = 0; f < s.frame_count && !st; f++) {
            snprintf(path, sizeof path, "%s/%s_%04u.obj", dir, name, f);
            st = rtp_write_obj_frame(path, &s, f, err);
        }
        snprintf(input_out, input_size, "%s/%s_%%04d.obj", dir, name);
    }
    rtp_scene_free(&s);
    return st;
}
