/* test_md2.c - Quake II MD2 import: decoding, animation groups, hostile
 * headers (truncation sweep, byte patches), and the shared sydney.md2. */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include "testutil.h"

#include "rtp_import.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static char g_path[4096];

/* A small model written here: 4 vertices, 2 triangles, 4 st, frames
 * "run1", "run2", "walk1", one glcmd. Layout: header 68, st @68 (16),
 * tris @84 (24), frames @108 (3 x 56), glcmds @276 (4), end 280. */
enum { MINI_SIZE = 280, OFS_ST = 68, OFS_TRIS = 84, OFS_FRAMES = 108, OFS_GL = 276 };

static void put32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
    p[2] = (uint8_t)(v >> 16);
    p[3] = (uint8_t)(v >> 24);
}

static void putf(uint8_t *p, float f)
{
    uint32_t u;
    memcpy(&u, &f, 4);
    put32(p, u);
}

static void put16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
}

static void build_mini(uint8_t *d)
{
    memset(d, 0, MINI_SIZE);
    memcpy(d, "IDP2", 4);
    uint32_t h[17] = {0, 8, 64, 64, 56, 0, 4, 4, 2, 1, 3, OFS_ST, OFS_ST, OFS_TRIS, OFS_FRAMES, OFS_GL, MINI_SIZE};
    for (int i = 1; i < 17; i++) put32(d + 4 * i, h[i]);
    for (int i = 0; i < 4; i++) {
        put16(d + OFS_ST + 4 * i, (uint16_t)(i * 10));
        put16(d + OFS_ST + 4 * i + 2, (uint16_t)(i * 5));
    }
    const uint16_t tris[2][6] = {{0, 1, 2, 0, 1, 2}, {0, 2, 3, 0, 2, 3}};
    for (int t = 0; t < 2; t++)
        for (int k = 0; k < 6; k++) put16(d + OFS_TRIS + 12 * t + 2 * k, tris[t][k]);
    const char *names[3] = {"run1", "run2", "walk1"};
    for (int f = 0; f < 3; f++) {
        uint8_t *fr = d + OFS_FRAMES + 56 * f;
        putf(fr + 0, 0.5f);
        putf(fr + 4, 0.25f);
        putf(fr + 8, 2.0f);
        putf(fr + 12, (float)f); /* translate x = frame number */
        putf(fr + 16, -1.0f);
        putf(fr + 20, 10.0f);
        memcpy(fr + 24, names[f], strlen(names[f]));
        for (int v = 0; v < 4; v++) {
            fr[40 + 4 * v + 0] = (uint8_t)(v * 10 + f);
            fr[40 + 4 * v + 1] = (uint8_t)(v * 20 + (v == 3 ? 7 * f : 0)); /* vertex 3 moves on its own */
            fr[40 + 4 * v + 2] = (uint8_t)(255 - v);
            fr[40 + 4 * v + 3] = 0;
        }
    }
}

static rtp_status load_bytes(const uint8_t *d, size_t n, const char *animation, uint32_t frames, double fps,
                             rtp_scene *s, rtp_error *err)
{
    assert_int_equal(rtp_test_write(g_path, d, n), 0);
    rtp_import_options opt;
    memset(&opt, 0, sizeof opt);
    opt.scene_index = -1;
    opt.animation = animation;
    opt.frames = frames;
    opt.fps = fps;
    rtp_scene_init(s);
    memset(err, 0, sizeof *err);
    rtp_status st = rtp_import_md2(g_path, &opt, s, err);
    if (st == RTP_OK) {
        rtp_error verr;
        memset(&verr, 0, sizeof verr);
        assert_int_equal(rtp_scene_validate(s, &verr), RTP_OK);
    } else {
        assert_true(err->message[0] != 0);
        assert_non_null(strstr(err->message, "mini.md2"));
    }
    return st;
}

static void assert_vec(const float *p, double x, double y, double z)
{
    assert_true(fabs(p[0] - x) < 1e-5);
    assert_true(fabs(p[1] - y) < 1e-5);
    assert_true(fabs(p[2] - z) < 1e-5);
}

static void test_decode(void **state)
{
    (void)state;
    uint8_t d[MINI_SIZE];
    build_mini(d);
    rtp_scene s;
    rtp_error err;
    assert_int_equal(load_bytes(d, sizeof d, NULL, 0, 0, &s, &err), RTP_OK);
    assert_int_equal(s.object_count, 1);
    assert_string_equal(s.objects[0].name, "mini");
    assert_int_equal(s.frame_count, 3);
    assert_true(fabs(s.seconds_per_frame - 0.1) < 1e-12); /* 10 fps default */
    const rtp_object *o = &s.objects[0];
    assert_int_equal(o->vertex_count, 4);
    assert_int_equal(o->triangle_count, 2);
    assert_int_equal(o->indices[3], 0);
    assert_int_equal(o->indices[4], 2);
    assert_int_equal(o->indices[5], 3);
    /* frame 2, vertex 3: v = (32, 74, 252) * (0.5, 0.25, 2) + (2, -1, 10) in
     * the file, (x, y, z) -> (y, z, x) after the Z-up to Y-up rotation. */
    assert_vec(rtp_object_frame(&s, o, 2) + 9, 74 * 0.25 - 1, 252 * 2 + 10, 32 * 0.5 + 2);
    assert_vec(rtp_object_frame(&s, o, 0), -1, 255 * 2 + 10, 0);
    assert_int_equal(rtp_scene_classify(&s, 1e-6, &err), RTP_OK);
    assert_int_equal(o->cls, RTP_CLASS_DEFORMING);
    rtp_scene_free(&s);
}

static void test_groups(void **state)
{
    (void)state;
    uint8_t d[MINI_SIZE];
    build_mini(d);
    rtp_scene s;
    rtp_error err;
    assert_int_equal(load_bytes(d, sizeof d, "run", 0, 0, &s, &err), RTP_OK);
    assert_int_equal(s.frame_count, 2);
    assert_string_equal(s.objects[0].name, "mini:run");
    rtp_scene_free(&s);
    assert_int_equal(load_bytes(d, sizeof d, "walk", 0, 30, &s, &err), RTP_OK);
    assert_int_equal(s.frame_count, 1);
    assert_true(fabs(s.seconds_per_frame - 1.0 / 30) < 1e-12);
    assert_vec(rtp_object_frame(&s, &s.objects[0], 0), -1, 520, 3);
    rtp_scene_free(&s);
    assert_int_equal(load_bytes(d, sizeof d, "1", 0, 0, &s, &err), RTP_OK); /* by index */
    assert_string_equal(s.objects[0].name, "mini:walk");
    rtp_scene_free(&s);
    assert_int_equal(load_bytes(d, sizeof d, "jump", 0, 0, &s, &err), RTP_ERR_USAGE);
    assert_non_null(strstr(err.message, "groups: run, walk"));
    rtp_scene_free(&s);
    /* Resampling "run" (2 key frames) to 5 frames: linear in between. */
    assert_int_equal(load_bytes(d, sizeof d, "run", 5, 0, &s, &err), RTP_OK);
    assert_int_equal(s.frame_count, 5);
    assert_true(fabs(s.seconds_per_frame - 0.1 / 4) < 1e-12);
    assert_vec(rtp_object_frame(&s, &s.objects[0], 2), -1, 520, 0.25 + 0.5);
    assert_vec(rtp_object_frame(&s, &s.objects[0], 4), -1, 520, 0.5 + 1);
    rtp_scene_free(&s);
}

/* The import's axes: MD2 is Z up, facing +X; the file is Y up, facing +Z.
 * Frame 0 made an axis tripod: vertex 0 at the origin, 1 on +X (10),
 * 2 on +Y (20), 3 on +Z (30), unit scale, no translation. */
static void test_axes(void **state)
{
    (void)state;
    uint8_t d[MINI_SIZE];
    build_mini(d);
    uint8_t *fr = d + OFS_FRAMES;
    for (int k = 0; k < 3; k++) {
        putf(fr + 4 * k, 1.0f);
        putf(fr + 12 + 4 * k, 0.0f);
    }
    memset(fr + 40, 0, 16);
    fr[40 + 4 * 1 + 0] = 10;
    fr[40 + 4 * 2 + 1] = 20;
    fr[40 + 4 * 3 + 2] = 30;
    rtp_scene s;
    rtp_error err;
    assert_int_equal(load_bytes(d, sizeof d, NULL, 0, 0, &s, &err), RTP_OK);
    const float *p = rtp_object_frame(&s, &s.objects[0], 0);
    assert_vec(p, 0, 0, 0);
    assert_vec(p + 3, 0, 0, 10); /* forward +X -> +Z */
    assert_vec(p + 6, 20, 0, 0); /* left +Y -> +X */
    assert_vec(p + 9, 0, 30, 0); /* up +Z -> +Y */
    /* A proper rotation: the images of the axes keep their orientation,
     * det [R e_x, R e_y, R e_z] = +1 (here scaled by 10 * 20 * 30). */
    const float *a = p + 3, *b = p + 6, *c = p + 9;
    double det = a[0] * ((double)b[1] * c[2] - (double)b[2] * c[1]) - a[1] * ((double)b[0] * c[2] - (double)b[2] * c[0]) +
                 a[2] * ((double)b[0] * c[1] - (double)b[1] * c[0]);
    assert_true(fabs(det - 6000) < 1e-6);
    /* Triangle (0, 1, 2) lies in the file's ground plane with its normal
     * (by its winding) up +Z; after import the same winding gives +Y. */
    const uint32_t *t = s.objects[0].indices;
    const float *v0 = p + 3 * t[0], *v1 = p + 3 * t[1], *v2 = p + 3 * t[2];
    float e1[3], e2[3];
    for (int k = 0; k < 3; k++) {
        e1[k] = v1[k] - v0[k];
        e2[k] = v2[k] - v0[k];
    }
    assert_vec((float[3]){e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]},
               0, 200, 0);
    rtp_scene_free(&s);
}

static void expect_fail(const uint8_t *d, size_t n, rtp_status code, const char *needle)
{
    rtp_scene s;
    rtp_error err;
    rtp_status st = load_bytes(d, n, NULL, 0, 0, &s, &err);
    if (st != code || !strstr(err.message, needle))
        print_error("got %s '%s', wanted %s '%s'\n", rtp_status_name(st), err.message, rtp_status_name(code), needle);
    assert_int_equal(st, code);
    assert_non_null(strstr(err.message, needle));
    rtp_scene_free(&s);
}

static void test_hostile_headers(void **state)
{
    (void)state;
    uint8_t d[MINI_SIZE];
    build_mini(d);
    memcpy(d, "IDP3", 4);
    expect_fail(d, sizeof d, RTP_ERR_INVALID, "IDP2");
    build_mini(d);
    put32(d + 4, 7);
    expect_fail(d, sizeof d, RTP_ERR_UNSUPPORTED, "version 7");
    build_mini(d);
    put32(d + 4 * 14, 0x7fffff00); /* ofs_frames far outside */
    expect_fail(d, sizeof d, RTP_ERR_INVALID, "frame section");
    build_mini(d);
    put32(d + 4 * 10, 0x7fffffff); /* num_frames * framesize overflows the file */
    expect_fail(d, sizeof d, RTP_ERR_INVALID, "frame section");
    build_mini(d);
    put32(d + 4 * 6, 0x3fffffff); /* num_xyz: framesize no longer matches */
    expect_fail(d, sizeof d, RTP_ERR_INVALID, "framesize");
    build_mini(d);
    put32(d + 4 * 8, 0xfffffff0); /* negative num_tris */
    expect_fail(d, sizeof d, RTP_ERR_INVALID, "num_tris is negative");
    build_mini(d);
    put32(d + 4 * 16, MINI_SIZE + 1); /* ofs_end beyond the file */
    expect_fail(d, sizeof d, RTP_ERR_INVALID, "truncated");
    build_mini(d);
    put16(d + OFS_TRIS + 12 + 4, 9); /* vertex index 9 of 4 */
    expect_fail(d, sizeof d, RTP_ERR_INVALID, "triangle 1: vertex index 9");
    build_mini(d);
    putf(d + OFS_FRAMES + 56 + 4, INFINITY);
    expect_fail(d, sizeof d, RTP_ERR_INVALID, "frame 1: scale or translate is not finite");
    build_mini(d);
    put32(d + 4 * 10, 0);
    expect_fail(d, sizeof d, RTP_ERR_INVALID, "num_frames is 0");
}

static void test_truncation_and_patch_sweep(void **state)
{
    (void)state;
    uint8_t d[MINI_SIZE], p[MINI_SIZE];
    build_mini(d);
    rtp_scene s;
    rtp_error err;
    /* Every truncation fails cleanly (ofs_end and the header say more). */
    for (size_t n = 0; n < MINI_SIZE; n++) {
        assert_int_equal(load_bytes(d, n, NULL, 0, 0, &s, &err), RTP_ERR_INVALID);
        rtp_scene_free(&s);
    }
    /* Every byte patched with a few values: success (and a valid scene) or
     * a clean error. */
    const uint8_t vals[] = {0x00, 0x01, 0x7f, 0x80, 0xfe, 0xff};
    int ok = 0, bad = 0;
    for (size_t i = 0; i < MINI_SIZE; i++)
        for (size_t k = 0; k < sizeof vals; k++) {
            memcpy(p, d, sizeof d);
            p[i] = vals[k];
            if (load_bytes(p, sizeof p, k & 1 ? "run" : NULL, 0, 0, &s, &err) == RTP_OK)
                ok++;
            else
                bad++;
            rtp_scene_free(&s);
        }
    assert_true(ok > 0 && bad > 0);
}

static void test_sydney(void **state)
{
    (void)state;
    const char *path = rtp_test_shared_file("sequences/md2-sydney/sydney.md2");
    if (!path) skip();
    rtp_import_options opt;
    memset(&opt, 0, sizeof opt);
    opt.scene_index = -1;
    rtp_scene s;
    rtp_error err;
    rtp_scene_init(&s);
    memset(&err, 0, sizeof err);
    assert_int_equal(rtp_import_files(&path, 1, &opt, &s, &err), RTP_OK);
    /* MANIFEST.md: 679 triangles, 342 vertices, 198 frames. */
    assert_int_equal(s.object_count, 1);
    assert_int_equal(s.objects[0].triangle_count, 679);
    assert_int_equal(s.objects[0].vertex_count, 342);
    assert_int_equal(s.frame_count, 198);
    float a[3], b[3];
    assert_true(rtp_scene_bounds(&s, a, b));
    double diag = sqrt((double)(b[0] - a[0]) * (b[0] - a[0]) + (double)(b[1] - a[1]) * (b[1] - a[1]) +
                       (double)(b[2] - a[2]) * (b[2] - a[2]));
    assert_true(diag > 1 && diag < 1e4);
    /* Upright after import: in frame 0 ("stand01") the figure is taller
     * along +Y than it is wide or deep. */
    float lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    const float *p0 = rtp_object_frame(&s, &s.objects[0], 0);
    for (uint32_t v = 0; v < s.objects[0].vertex_count; v++)
        for (int k = 0; k < 3; k++) {
            lo[k] = fminf(lo[k], p0[v * 3 + k]);
            hi[k] = fmaxf(hi[k], p0[v * 3 + k]);
        }
    assert_true(hi[1] - lo[1] > 2 * (hi[0] - lo[0]) && hi[1] - lo[1] > 2 * (hi[2] - lo[2]));
    rtp_scene_free(&s);

    const char *groups[] = {"stand", "run", "attack", "pain", "jump", "flip", "salute", "taunt",
                            "wave", "point", "crstnd", "crwalk", "crattak", "crpain", "crdeth", "death"};
    const uint32_t counts[] = {40, 6, 8, 12, 6, 12, 11, 17, 11, 12, 19, 6, 9, 4, 5, 20};
    for (int g = 0; g < 16; g++) {
        opt.animation = groups[g];
        rtp_scene_init(&s);
        memset(&err, 0, sizeof err);
        assert_int_equal(rtp_import_files(&path, 1, &opt, &s, &err), RTP_OK);
        assert_int_equal(s.frame_count, counts[g]);
        if (g == 1) {
            assert_string_equal(s.objects[0].name, "sydney:run");
            assert_int_equal(rtp_scene_classify(&s, 1e-4 * diag, &err), RTP_OK);
            assert_int_equal(s.objects[0].cls, RTP_CLASS_DEFORMING);
        }
        rtp_scene_free(&s);
    }
    opt.animation = "15"; /* by index: death */
    rtp_scene_init(&s);
    memset(&err, 0, sizeof err);
    assert_int_equal(rtp_import_files(&path, 1, &opt, &s, &err), RTP_OK);
    assert_int_equal(s.frame_count, 20);
    rtp_scene_free(&s);
}

static int setup(void **state)
{
    (void)state;
    const char *d = rtp_test_tmpdir("test_md2");
    if (!d) return -1;
    snprintf(g_path, sizeof g_path, "%.4000s/mini.md2", d);
    return 0;
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_decode),
        cmocka_unit_test(test_groups),
        cmocka_unit_test(test_axes),
        cmocka_unit_test(test_hostile_headers),
        cmocka_unit_test(test_truncation_and_patch_sweep),
        cmocka_unit_test(test_sydney),
    };
    return cmocka_run_group_tests(tests, setup, NULL);
}
