/* test_aff.c - BART AFF import: TCB splines against hand-computed values,
 * transform hierarchies, includes, tpa, tessellation, cameras, malformed
 * and truncated files, and the shared Kitchen and Robots scenes. */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include "testutil.h"

#include "aff_spline.h"
#include "rtp_import.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static char g_dir[2048];

static const char *tmp_path(const char *name)
{
    static char buf[8][4096];
    static int slot;
    char *out = buf[slot++ & 7];
    snprintf(out, 4096, "%.2047s/%.1024s", g_dir, name);
    return out;
}

static void write_file(const char *name, const char *text)
{
    assert_int_equal(rtp_test_write_str(tmp_path(name), text), 0);
}

static rtp_status load(const char *name, uint32_t frames, rtp_scene *s, rtp_error *err)
{
    rtp_import_options opt;
    memset(&opt, 0, sizeof opt);
    opt.scene_index = -1;
    opt.frames = frames;
    rtp_scene_init(s);
    memset(err, 0, sizeof *err);
    rtp_status st = rtp_import_aff(tmp_path(name), &opt, s, err);
    if (st == RTP_OK) {
        rtp_error verr;
        memset(&verr, 0, sizeof verr);
        assert_int_equal(rtp_scene_validate(s, &verr), RTP_OK);
    }
    return st;
}

static const rtp_object *find_obj(const rtp_scene *s, const char *name)
{
    for (uint32_t i = 0; i < s->object_count; i++)
        if (strcmp(s->objects[i].name, name) == 0) return &s->objects[i];
    return NULL;
}

static const float *vtx(const rtp_scene *s, const rtp_object *o, uint32_t frame, uint32_t v)
{
    return rtp_object_frame(s, o, frame) + (size_t)v * 3;
}

static void assert_vec(const float *p, double x, double y, double z)
{
    assert_true(fabs(p[0] - x) < 1e-5);
    assert_true(fabs(p[1] - y) < 1e-5);
    assert_true(fabs(p[2] - z) < 1e-5);
}

static void assert_error(const char *name, rtp_status code, const char *needle1, const char *needle2)
{
    rtp_scene s;
    rtp_error err;
    rtp_status st = load(name, 0, &s, &err);
    if (st != code || !strstr(err.message, needle1) || (needle2 && !strstr(err.message, needle2)))
        print_error("%s: got %s '%s', wanted %s with '%s' '%s'\n", name, rtp_status_name(st), err.message,
                    rtp_status_name(code), needle1, needle2 ? needle2 : "");
    assert_int_equal(st, code);
    assert_non_null(strstr(err.message, needle1));
    if (needle2) assert_non_null(strstr(err.message, needle2));
    rtp_scene_free(&s);
}

/* ---- spline math against hand-computed Kochanek-Bartels values -------- */

static void set_pos_key(rtp_aff_pos_key *k, double t, double x, double T, double C, double B)
{
    memset(k, 0, sizeof *k);
    k->t = t;
    k->p[0] = x;
    k->tension = T;
    k->continuity = C;
    k->bias = B;
}

static double pos_at(const rtp_aff_pos_key *keys, uint32_t n, double t)
{
    rtp_aff_pos_spline sp;
    assert_true(rtp_aff_pos_init(&sp, keys, n));
    double out[3];
    rtp_aff_pos_eval(&sp, t, out);
    rtp_aff_pos_free(&sp);
    return out[0];
}

static void test_tcb_position(void **state)
{
    (void)state;
    rtp_aff_pos_key k[4];
    /* Keys x = 0, 0, 1, 1 at t = -1, 0, 1, 2, TCB = 0: the segment [0, 1] is
     * P(u) = 0.5 u + 1.5 u^2 - u^3 (Tout = Tin = 0.5). */
    set_pos_key(&k[0], -1, 0, 0, 0, 0);
    set_pos_key(&k[1], 0, 0, 0, 0, 0);
    set_pos_key(&k[2], 1, 1, 0, 0, 0);
    set_pos_key(&k[3], 2, 1, 0, 0, 0);
    assert_true(fabs(pos_at(k, 4, 0.25) - 0.203125) < 1e-12);
    assert_true(fabs(pos_at(k, 4, 0.5) - 0.5) < 1e-12);
    assert_true(fabs(pos_at(k, 4, 0.75) - 0.796875) < 1e-12);
    /* Clamped outside [key 1, key n-2]. */
    assert_true(fabs(pos_at(k, 4, -0.5) - 0.0) < 1e-12);
    assert_true(fabs(pos_at(k, 4, 1.7) - 1.0) < 1e-12);
    /* Tension 1 at key 1: Tout = 0, P = 2.5 u^2 - 1.5 u^3; P(0.5) = 0.4375. */
    set_pos_key(&k[1], 0, 0, 1, 0, 0);
    assert_true(fabs(pos_at(k, 4, 0.5) - 0.4375) < 1e-12);
    /* Continuity 0.5 at key 1: out0 = 0.75, out1 = 0.25, Tout = 0.25, Tin = 0.5,
     * P = 0.25 u + 2 u^2 - 1.25 u^3; P(0.5) = 0.46875. */
    set_pos_key(&k[1], 0, 0, 0, 0.5, 0);
    assert_true(fabs(pos_at(k, 4, 0.5) - 0.46875) < 1e-12);
    /* Bias 0.5 at key 2: in0 = 0.75, in1 = 0.25, Tin = 0.75, Tout = 0.5,
     * P = 0.5 u + 1.25 u^2 - 0.75 u^3; P(0.25) = 0.19140625. */
    set_pos_key(&k[1], 0, 0, 0, 0, 0);
    set_pos_key(&k[2], 1, 1, 0, 0, 0.5);
    assert_true(fabs(pos_at(k, 4, 0.25) - 0.19140625) < 1e-12);
    /* Non-uniform spacing: keys at t = -1, 0, 1, 3 with x = 0, 0, 1, 3.
     * adj1 = 2 * 1 / 3: Tin = (1/3)(3 - 1) + (1/3) * 1 = 1, Tout = 0.5,
     * P = 0.5 u + 1.5 u^2 - 1 u^3 ... with Tin = 1: C2 = 3 - 1 - 1 = 1,
     * C3 = -2 + 0.5 + 1 = -0.5; P(0.5) = 0.25 + 0.25 - 0.0625 = 0.4375. */
    set_pos_key(&k[2], 1, 1, 0, 0, 0);
    set_pos_key(&k[3], 3, 3, 0, 0, 0);
    assert_true(fabs(pos_at(k, 4, 0.5) - 0.4375) < 1e-12);
}

static void test_tcb_rotation(void **state)
{
    (void)state;
    /* Rotation about z: 0, 0, 90, 90 degrees at t = -1, 0, 1, 2. In half-angle
     * terms the squad control points are p = 0, a = -11.25, b = 56.25,
     * q = 45 degrees; at u = 0.25: slerps give 11.25 and 5.625, the outer
     * slerp at 2u(1-u) = 0.375 gives 9.140625, i.e. a rotation of
     * 18.28125 degrees. At u = 0.5 the result is 45 degrees. */
    rtp_aff_rot_key k[4];
    memset(k, 0, sizeof k);
    double ang[4] = {0, 0, 90, 90};
    for (int i = 0; i < 4; i++) {
        k[i].t = i - 1;
        k[i].axis[2] = 1;
        k[i].angle = ang[i] * M_PI / 180;
    }
    rtp_aff_rot_spline sp;
    assert_true(rtp_aff_rot_init(&sp, k, 4));
    rtp_aff_quat q = rtp_aff_rot_eval(&sp, 0.25);
    double a = 2 * atan2(q.z, q.w) * 180 / M_PI;
    assert_true(fabs(a - 18.28125) < 1e-9);
    assert_true(fabs(q.x) < 1e-12 && fabs(q.y) < 1e-12);
    q = rtp_aff_rot_eval(&sp, 0.5);
    assert_true(fabs(2 * atan2(q.z, q.w) * 180 / M_PI - 45) < 1e-9);
    q = rtp_aff_rot_eval(&sp, 5.0); /* clamped at the last inner key */
    assert_true(fabs(2 * atan2(q.z, q.w) * 180 / M_PI - 90) < 1e-9);
    rtp_aff_rot_free(&sp);

    /* A key more than 180 degrees from its predecessor is flipped, as BART
     * does: 0 -> 270 degrees about z turns the short way (-90). */
    for (int i = 0; i < 4; i++) k[i].angle = (i < 2 ? 0 : 270) * M_PI / 180;
    assert_true(rtp_aff_rot_init(&sp, k, 4));
    q = rtp_aff_rot_eval(&sp, 1.0);
    double m[12];
    rtp_aff_trs_matrix(&q, NULL, NULL, m);
    /* Rotation by 270 = -90 about z maps x to -y. */
    assert_true(fabs(m[0]) < 1e-9 && fabs(m[4] + 1) < 1e-9);
    q = rtp_aff_rot_eval(&sp, 0.5);
    rtp_aff_trs_matrix(&q, NULL, NULL, m);
    /* Halfway the short way: -45 degrees. */
    assert_true(fabs(m[0] - cos(M_PI / 4)) < 1e-9 && fabs(m[4] + sin(M_PI / 4)) < 1e-9);
    rtp_aff_rot_free(&sp);
}

/* ---- whole files -------------------------------------------------------- */

static void test_translation_file(void **state)
{
    (void)state;
    write_file("transl.aff",
               "# a triangle moving along x\n"
               "a 0 1 5\n"
               "p 3 0 0 5  1 0 5  0 1 5\n"
               "x mover\n{\n  p 3\n  0 0 0\n  1 0 0\n  0 1 0\n}\n"
               "k mover\n{\n  transl 4\n  -1 0 0 0  0 0 0\n   0 0 0 0  0 0 0\n   1 1 0 0  0 0 0\n   2 1 0 0  0 0 0\n}\n");
    rtp_scene s;
    rtp_error err;
    assert_int_equal(load("transl.aff", 0, &s, &err), RTP_OK);
    assert_int_equal(s.frame_count, 5);
    assert_true(fabs(s.seconds_per_frame - 0.25) < 1e-12);
    assert_int_equal(s.object_count, 2);
    const rtp_object *st = find_obj(&s, "static"), *mv = find_obj(&s, "mover");
    assert_non_null(st);
    assert_non_null(mv);
    assert_int_equal(mv->triangle_count, 1);
    assert_vec(vtx(&s, mv, 0, 0), 0, 0, 0);
    assert_vec(vtx(&s, mv, 1, 0), 0.203125, 0, 0);
    assert_vec(vtx(&s, mv, 2, 1), 1.5, 0, 0);
    assert_vec(vtx(&s, mv, 3, 0), 0.796875, 0, 0);
    assert_vec(vtx(&s, mv, 4, 2), 1, 1, 0);
    assert_vec(vtx(&s, st, 4, 1), 1, 0, 5);
    assert_int_equal(rtp_scene_classify(&s, 1e-5, &err), RTP_OK);
    assert_int_equal(find_obj(&s, "static")->cls, RTP_CLASS_STATIC);
    assert_int_equal(find_obj(&s, "mover")->cls, RTP_CLASS_RIGID);
    /* The summary warning is always there, and names what was ignored. */
    assert_true(s.warning_count >= 1);
    assert_non_null(strstr(s.warnings[0], "ignored"));
    rtp_scene_free(&s);

    /* opt.frames and opt.fps. */
    assert_int_equal(load("transl.aff", 3, &s, &err), RTP_OK);
    assert_int_equal(s.frame_count, 3);
    assert_true(fabs(s.seconds_per_frame - 0.5) < 1e-12);
    assert_vec(vtx(&s, find_obj(&s, "mover"), 1, 1), 1.5, 0, 0);
    rtp_scene_free(&s);
    rtp_import_options opt;
    memset(&opt, 0, sizeof opt);
    opt.fps = 10;
    rtp_scene_init(&s);
    memset(&err, 0, sizeof err);
    assert_int_equal(rtp_import_aff(tmp_path("transl.aff"), &opt, &s, &err), RTP_OK);
    assert_int_equal(s.frame_count, 11);
    assert_true(fabs(s.seconds_per_frame - 0.1) < 1e-12);
    assert_vec(vtx(&s, find_obj(&s, "mover"), 5, 0), 0.5, 0, 0);
    rtp_scene_free(&s);
}

static void test_trs_order_and_nesting(void **state)
{
    (void)state;
    /* The keyframes come after the transforms that use them, as in kitchen.aff. */
    write_file("nest.aff",
               "a 0 1 3\n"
               "x both { p 3 1 0 0  0 0 0  0 0 1 }\n"
               "x arm {\n"
               "  p 3 0 0 0  0 0 1  0 0 2\n"
               "  xs 1 1 1  0 0 1 0  0 2 0 {\n"
               "    x hand { p 3 1 0 0  0 0 0  0 0 1 }\n"
               "  }\n"
               "}\n"
               "k both {\n"
               "  transl 4 -1 0 0 0 0 0 0  0 0 0 0 0 0 0  1 1 0 0 0 0 0  2 1 0 0 0 0 0\n"
               "  rot 4 -1 0 0 1 0 0 0 0  0 0 0 1 0 0 0 0  1 0 0 1 90 0 0 0  2 0 0 1 90 0 0 0\n"
               "  scale 4 -1 1 1 1 0 0 0  0 1 1 1 0 0 0  1 2 2 2 0 0 0  2 2 2 2 0 0 0\n"
               "}\n"
               "k arm { transl 4 -1 0 0 0 0 0 0  0 0 0 0 0 0 0  1 1 0 0 0 0 0  2 1 0 0 0 0 0 }\n"
               "k hand { rot 4 -1 0 0 1 0 0 0 0  0 0 0 1 0 0 0 0  1 0 0 1 90 0 0 0  2 0 0 1 90 0 0 0 }\n");
    rtp_scene s;
    rtp_error err;
    assert_int_equal(load("nest.aff", 0, &s, &err), RTP_OK);
    assert_int_equal(s.object_count, 3);
    assert_null(find_obj(&s, "static"));
    /* t = 0.5: scale 1.5, then 45 degrees about z, then +0.5 in x (T*R*S). */
    const rtp_object *b = find_obj(&s, "both");
    double c45 = cos(M_PI / 4);
    assert_vec(vtx(&s, b, 1, 0), 0.5 + 1.5 * c45, 1.5 * c45, 0);
    assert_vec(vtx(&s, b, 1, 2), 0.5, 0, 1.5);
    /* Nested: world = T_arm * XS(0,2,0) * R_hand. */
    const rtp_object *h = find_obj(&s, "hand"), *a = find_obj(&s, "arm");
    assert_non_null(h);
    assert_non_null(a);
    assert_vec(vtx(&s, h, 1, 0), 0.5 + c45, 2 + c45, 0);
    assert_vec(vtx(&s, h, 2, 0), 1, 3, 0);
    assert_vec(vtx(&s, a, 2, 2), 1, 0, 2);
    assert_int_equal(rtp_scene_classify(&s, 1e-5, &err), RTP_OK);
    assert_int_equal(h->cls, RTP_CLASS_RIGID);
    assert_int_equal(a->cls, RTP_CLASS_RIGID);
    rtp_scene_free(&s);
}

static void test_includes(void **state)
{
    (void)state;
    char sub[4200];
    snprintf(sub, sizeof sub, "mkdir -p '%.2047s/sub'", g_dir);
    assert_int_equal(system(sub), 0);
    write_file("sub/part.aff", "p 3 0 0 0 1 0 0 0 1 0\ni 0 leaf.aff\n");
    write_file("sub/leaf.aff", "m vertices 4 0 0 0 1 0 0 1 1 0 0 1 0\n triangles 2 0 1 2 0 2 3\n");
    write_file("top.aff",
               "i 0 sub/part.aff\n"
               "xs 1 1 1 0 1 0 0 10 0 0 { i 0 sub/part.aff }\n"
               "i 1 sub/part.aff\n" /* detail 1 > 0: skipped */);
    rtp_scene s;
    rtp_error err;
    assert_int_equal(load("top.aff", 0, &s, &err), RTP_OK);
    assert_int_equal(s.frame_count, 1);
    assert_int_equal(s.object_count, 1);
    assert_int_equal(s.objects[0].triangle_count, 6);
    assert_int_equal(s.objects[0].vertex_count, 14);
    assert_vec(vtx(&s, &s.objects[0], 0, 7), 10, 0, 0);
    assert_non_null(strstr(s.warnings[0], "1 include skipped by detail level"));
    assert_non_null(strstr(s.warnings[0], "5 files read"));
    rtp_scene_free(&s);

    /* Missing include: I/O error naming the including file and line. */
    write_file("missing.aff", "p 3 0 0 0 1 0 0 0 1 0\n\ni 0 nowhere.aff\n");
    assert_error("missing.aff", RTP_ERR_IO, "missing.aff:3:", "nowhere.aff");

    /* Cycle. */
    write_file("cyc1.aff", "i 0 cyc2.aff\n");
    write_file("cyc2.aff", "p 3 0 0 0 1 0 0 0 1 0\ni 0 cyc1.aff\n");
    assert_error("cyc1.aff", RTP_ERR_INVALID, "cyc2.aff:2:", "cycle");

    /* Depth limit: a chain of 40 files. */
    for (int i = 0; i < 40; i++) {
        char name[64], text[64];
        snprintf(name, sizeof name, "deep%d.aff", i);
        snprintf(text, sizeof text, "i 0 deep%d.aff\n", i + 1);
        write_file(name, text);
    }
    write_file("deep40.aff", "p 3 0 0 0 1 0 0 0 1 0\n");
    assert_error("deep0.aff", RTP_ERR_INVALID, "deeper than 32", "deep31.aff:1:");
    /* A chain of 31 includes (32 files open) is fine. */
    write_file("deep31.aff", "p 3 0 0 0 1 0 0 0 1 0\n");
    assert_int_equal(load("deep0.aff", 0, &s, &err), RTP_OK);
    assert_int_equal(s.objects[0].triangle_count, 1);
    rtp_scene_free(&s);
}

static void test_tpa_deforming(void **state)
{
    (void)state;
    /* Two animated triangles: one still, one whose apex moves 0 -> 2 in z
     * between t = 0 and t = 1 (linear, clamped outside). */
    write_file("tpa.aff",
               "a 0 1 5\n"
               "tpa 1\n 0\n 0 0 0 0 0 1  1 0 0 0 0 1  0 1 0 0 0 1\n"
               "tpa 3\n"
               " 0.0  5 0 0 0 0 1  6 0 0 0 0 1  5 1 0 0 0 1\n"
               " 0.5  5 0 0 0 0 1  6 0 0 0 0 1  5 1 1 0 0 1\n"
               " 1.0  5 0 0 0 0 1  6 0 0 0 0 1  5 1 2 0 0 1\n");
    rtp_scene s;
    rtp_error err;
    assert_int_equal(load("tpa.aff", 0, &s, &err), RTP_OK);
    const rtp_object *o = find_obj(&s, "tpa");
    assert_non_null(o);
    assert_int_equal(o->triangle_count, 2);
    assert_int_equal(o->vertex_count, 6);
    assert_vec(vtx(&s, o, 1, 5), 5, 1, 0.5);
    assert_vec(vtx(&s, o, 3, 5), 5, 1, 1.5);
    assert_vec(vtx(&s, o, 4, 5), 5, 1, 2);
    assert_vec(vtx(&s, o, 4, 1), 1, 0, 0);
    assert_int_equal(rtp_scene_classify(&s, 1e-5, &err), RTP_OK);
    assert_int_equal(o->cls, RTP_CLASS_DEFORMING);
    rtp_scene_free(&s);
}

static void test_spheres_cones_camera(void **state)
{
    (void)state;
    write_file("prims.aff",
               "v from 0 0 5 at 0 0 0 up 0 1 0 angle 40 hither 0.1 resolution 64 48\n"
               "b 0 0 0\nl 1 1 1\nl 2 2 2 1 1 1\nfm 1 1 1 1 1 1 1 1 1 1 0 1\n"
               "s 1 2 3 2\n"
               "c 0 0 0 1  0 0 4 0.5\n");
    rtp_scene s;
    rtp_error err;
    assert_int_equal(load("prims.aff", 0, &s, &err), RTP_OK);
    assert_int_equal(s.object_count, 1);
    const rtp_object *o = &s.objects[0];
    assert_int_equal(o->triangle_count, 224 + 32);
    assert_int_equal(o->vertex_count, 114 + 32);
    for (uint32_t v = 0; v < 114; v++) {
        const float *p = vtx(&s, o, 0, v);
        double d = sqrt((p[0] - 1) * (p[0] - 1) + (p[1] - 2) * (p[1] - 2) + (p[2] - 3) * (p[2] - 3));
        assert_true(fabs(d - 2) < 1e-5);
    }
    assert_non_null(strstr(s.warnings[0], "spheres tessellated: 1"));
    assert_non_null(strstr(s.warnings[0], "cones tessellated: 1"));
    assert_non_null(strstr(s.warnings[0], "2 lights"));
    assert_non_null(strstr(s.warnings[0], "1 material"));
    assert_int_equal(s.camera_count, 1);
    assert_vec(s.cameras[0].eye, 0, 0, 5);
    assert_vec(s.cameras[0].target, 0, 0, 0);
    assert_vec(s.cameras[0].up, 0, 1, 0);
    assert_true(fabs(s.cameras[0].fov_y_deg[0] - 40) < 1e-6);
    rtp_scene_free(&s);

    /* Animated camera: eye from the translation, view along the rotation's
     * -z, up its y. Rotation 90 degrees about y: -z maps to -x. */
    write_file("cam.aff",
               "v from 0 0 5 at 0 0 0 up 0 1 0 angle 30\n"
               "a 0 1 2\n"
               "p 3 0 0 0 1 0 0 0 1 0\n"
               "k camera {\n"
               "  transl 4 -1 0 0 0 0 0 0  0 0 0 0 0 0 0  1 4 0 0 0 0 0  2 4 0 0 0 0 0\n"
               "  rot 4 -1 0 1 0 90 0 0 0  0 0 1 0 90 0 0 0  1 0 1 0 90 0 0 0  2 0 1 0 90 0 0 0\n"
               "}\n");
    assert_int_equal(load("cam.aff", 0, &s, &err), RTP_OK);
    assert_int_equal(s.camera_count, 1);
    assert_vec(s.cameras[0].eye, 0, 0, 0);
    assert_vec(s.cameras[0].eye + 3, 4, 0, 0);
    assert_vec(s.cameras[0].target + 3, 3, 0, 0);
    assert_vec(s.cameras[0].up + 3, 0, 1, 0);
    assert_true(fabs(s.cameras[0].fov_y_deg[1] - 30) < 1e-6);
    rtp_scene_free(&s);
}

static void test_backwards_keys(void **state)
{
    (void)state;
    /* Robot1.aff's gun_rot1 track restarts its times midway; BART accepts
     * that and so do we, with one warning. The segment search takes the
     * first segment whose end lies after t. */
    write_file("back_k.aff",
               "a 0 3 4\nx t { p 3 0 0 0 1 0 0 0 1 0 }\n"
               "k t {\n transl 6\n -1 0 0 0 0 0 0\n 0 0 0 0 0 0 0\n 2 2 0 0 0 0 0\n 1 5 0 0 0 0 0\n 3 3 0 0 0 0 0\n 4 3 0 0 0 0 0\n}\n");
    rtp_scene s;
    rtp_error err;
    assert_int_equal(load("back_k.aff", 0, &s, &err), RTP_OK);
    int warned = 0;
    for (uint32_t i = 0; i < s.warning_count; i++) warned |= strstr(s.warnings[i], "backwards") != NULL;
    assert_true(warned);
    const rtp_object *o = find_obj(&s, "t");
    /* Keys (t, x): (-1,0) (0,0) (2,2) (1,5) (3,3) (4,3); segments [0,2],
     * [2,1] (never chosen), [1,3]. t = 1 lies in [0,2]: Tout = 4/3, Tin = 10,
     * P(0.5) = 2/3 - 5/3 + 11/12 = -1/12. t = 2 is past the end of [0,2] and
     * of [2,1], so [1,3] is used at u = 0.5: Tout = 2, Tin = -4/3,
     * P = 5 + 1 - 13/6 + 7/12 = 53/12. t = 3 clamps to key n-2 (x = 3). */
    assert_vec(vtx(&s, o, 0, 0), 0, 0, 0);
    assert_vec(vtx(&s, o, 1, 0), -1.0 / 12, 0, 0);
    assert_vec(vtx(&s, o, 2, 0), 53.0 / 12, 0, 0);
    assert_vec(vtx(&s, o, 3, 0), 3, 0, 0);
    rtp_scene_free(&s);
}

static void test_frame_rule(void **state)
{
    (void)state;
    /* BART: n frames over [start, end], step (end - start) / (n - 1). */
    write_file("rule.aff", "a 0.0 20.0 800\np 3 0 0 0 1 0 0 0 1 0\n");
    rtp_scene s;
    rtp_error err;
    assert_int_equal(load("rule.aff", 0, &s, &err), RTP_OK);
    assert_int_equal(s.frame_count, 800);
    assert_true(fabs(s.seconds_per_frame - 20.0 / 799.0) < 1e-12);
    rtp_scene_free(&s);
}

static void test_malformed(void **state)
{
    (void)state;
    write_file("unknown.aff", "p 3 0 0 0 1 0 0 0 1 0\n\nzz 1 2 3\n");
    assert_error("unknown.aff", RTP_ERR_INVALID, "unknown.aff:3:", "unknown directive 'zz'");
    write_file("trunc_k.aff", "a 0 1 2\nx t { p 3 0 0 0 1 0 0 0 1 0 }\nk t {\n transl 4\n -1 0 0 0 0 0 0\n 0 0 0 0 0 0 0\n 1 1");
    /* Cut short: the count is more than the rest of the file holds. */
    assert_error("trunc_k.aff", RTP_ERR_INVALID, "trunc_k.aff:4:", "'transl' key count 4 is more than the rest");
    /* Keys missing before the closing brace. */
    write_file("short_k.aff", "a 0 1 2\nx t { p 3 0 0 0 1 0 0 0 1 0 }\nk t {\n rot 4\n -1 0 1 0 0 0 0 0\n 0 0 1 0 0 0 0 0\n"
                              " 1 0 1 0 0 0 0 0\n}\n# padding so that the count fits in the file\n");
    assert_error("short_k.aff", RTP_ERR_INVALID, "short_k.aff:8:", "'rot' key 4 of 4 of 't'), got '}'");
    write_file("eof_k.aff", "a 0 1 2\nx t { p 3 0 0 0 1 0 0 0 1 0 }\nk t {\n rot 4\n -1 0 1 0 0 0 0 0\n 0 0 1 0 0 0 0 0\n"
                            " 1 0 1 0 0 0 0 0\n 2 0 1 0 0 0 0 0\n");
    assert_error("eof_k.aff", RTP_ERR_INVALID, "eof_k.aff:9:", "unexpected end of file in keyframes of 't'");
    write_file("few_k.aff", "x t { }\nk t {\n rot 3\n 0 0 1 0 0 0 0 0\n 1 0 1 0 0 0 0 0\n 2 0 1 0 0 0 0 0\n}\n");
    assert_error("few_k.aff", RTP_ERR_INVALID, "few_k.aff:3:", "at least 4 keys");
    write_file("track.aff", "k t {\n wobble 4\n}\n");
    assert_error("track.aff", RTP_ERR_INVALID, "track.aff:2:", "unknown track 'wobble'");
    write_file("index.aff", "m vertices 3 0 0 0 1 0 0 0 1 0\ntriangles 1\n0 1 3\n");
    assert_error("index.aff", RTP_ERR_INVALID, "index.aff:3:", "vertex index");
    write_file("count.aff", "m vertices 4000000000\n0 0 0\n");
    assert_error("count.aff", RTP_ERR_INVALID, "count.aff:1:", "more than the rest of the file");
    write_file("close.aff", "p 3 0 0 0 1 0 0 0 1 0\n}\n");
    assert_error("close.aff", RTP_ERR_INVALID, "close.aff:2:", "without a matching");
    write_file("open.aff", "\nxs 1 1 1 0 1 0 0 0 0 0 {\n p 3 0 0 0 1 0 0 0 1 0\n");
    assert_error("open.aff", RTP_ERR_INVALID, "open.aff:2:", "never closed");
    write_file("nan.aff", "p 3 0 0 0 1 0 0 0 nan 0\n");
    assert_error("nan.aff", RTP_ERR_INVALID, "nan.aff:1:", "finite number");
    write_file("poly.aff", "p 2 0 0 0 1 0 0\n");
    assert_error("poly.aff", RTP_ERR_INVALID, "poly.aff:1:", "at least 3 vertices");
    write_file("frames.aff", "a 0 1 2000000000\np 3 0 0 0 1 0 0 0 1 0\n");
    assert_error("frames.aff", RTP_ERR_INVALID, "frames.aff", "exceed the limit");
    write_file("view.aff", "v from 0 0 0 at 0 0 1 angle 40\n");
    assert_error("view.aff", RTP_ERR_INVALID, "view.aff:1:", "needs from, at, up and angle");
    /* An include's own error keeps its own file and line. */
    write_file("inc_bad.aff", "i 0 unknown.aff\n");
    assert_error("inc_bad.aff", RTP_ERR_INVALID, "unknown.aff:3:", "unknown directive");
}

/* F15: the expansion limit (aff.c's header comment). Each file is tiny and
 * would have asked for gigabytes or hours. */
static void test_expansion_limit(void **state)
{
    (void)state;
    /* 1M frames of a keyframed sphere and cone: 123 bytes, 1.8 GB of positions. */
    const char *bomb = "a 0 1 1048576\n"
                       "k n { transl 4 0 0 0 0 0 0 0 1 1 0 0 0 0 0 2 2 0 0 0 0 0 3 3 0 0 0 0 0 }\n"
                       "x n { s 0 0 0 1 c 0 0 0 1 0 1 0 1 }\n";
    write_file("bomb.aff", bomb);
    assert_error("bomb.aff", RTP_ERR_RUNTIME, "bomb.aff: sampling 1048576 frames at 2.0 KiB a frame",
                 "past its expansion limit of 64 MiB (64 MiB + 2 KiB per byte of the 123 bytes of distinct files read); "
                 "--frames N samples N frames as asked");
    /* A count the caller gives is taken as asked. */
    rtp_scene s;
    rtp_error err;
    assert_int_equal(load("bomb.aff", 4, &s, &err), RTP_OK);
    assert_int_equal(s.frame_count, 4);
    rtp_scene_free(&s);

    /* 24 files, each including the next twice: 2^24 loads of the last. */
    char name[32], text[128];
    for (int i = 0; i < 24; i++) {
        snprintf(name, sizeof name, "dbl%d.aff", i);
        snprintf(text, sizeof text, "i 0 dbl%d.aff\ni 0 dbl%d.aff\n", i + 1, i + 1);
        write_file(name, text);
    }
    write_file("dbl24.aff", "p 3 0 0 0 1 0 0 0 1 0\n");
    assert_error("dbl0.aff", RTP_ERR_RUNTIME, "/dbl23.aff:2: include '",
                 "/dbl24.aff' (file load 16525, 413158 bytes read) takes the scene past its expansion limit of 65 MiB "
                 "(64 MiB + 2 KiB per byte of the 676 bytes of distinct files read)");

    /* The same doubling over 20 spheres (200 bytes, 6760 elements): the
     * geometry reaches the limit first. */
    for (int i = 0; i < 12; i++) {
        snprintf(name, sizeof name, "sph%d.aff", i);
        snprintf(text, sizeof text, "i 0 sph%d.aff\ni 0 sph%d.aff\n", i + 1, i + 1);
        write_file(name, text);
    }
    char spheres[256] = "";
    for (int i = 0; i < 20; i++) strcat(spheres, "s 0 0 0 1\n");
    write_file("sph12.aff", spheres);
    assert_error("sph0.aff", RTP_ERR_RUNTIME,
                 "/sph12.aff:2: the geometry takes the scene past its expansion limit of 65 MiB (64 MiB + 2 KiB per "
                 "byte of the 518 bytes of distinct files read)",
                 NULL);
}

/* Every prefix of a valid file either loads (and validates) or fails with a
 * message; never a crash (the sanitizers watch). */
static void test_truncation_sweep(void **state)
{
    (void)state;
    const char *text = "v from 0 0 5 at 0 0 0 up 0 1 0 angle 40\n"
                       "a 0 1 3\n"
                       "xs 1 1 1 0 1 0 10 0 0 0 {\n"
                       " x t { m vertices 3 0 0 0 1 0 0 0 1 0 normals 1 0 0 1 texturecoords 1 a.ppm 0 0\n"
                       " triangles 1 0 1 2 0 0 0 0 0 0 }\n"
                       "}\n"
                       "tpa 2 0 0 0 0 0 0 1 1 0 0 0 0 1 0 1 0 0 0 1 1 0 0 1 0 0 1 1 0 1 0 0 1 0 1 1 0 0 1\n"
                       "s 0 0 0 1\nc 0 0 0 1 0 1 0 0.5\n"
                       "k t { transl 4 -1 0 0 0 0 0 0 0 0 0 0 0 0 0 1 1 0 0 0 0 0 2 1 0 0 0 0 0\n"
                       " rot 4 -1 0 1 0 0 0 0 0 0 0 1 0 0 0 0 0 1 0 1 0 90 0 0 0 2 0 1 0 90 0 0 0 }\n";
    size_t n = strlen(text);
    int ok = 0, failed = 0;
    for (size_t len = 0; len <= n; len++) {
        assert_int_equal(rtp_test_write(tmp_path("sweep.aff"), text, len), 0);
        rtp_scene s;
        rtp_error err;
        rtp_status st = load("sweep.aff", 0, &s, &err);
        if (st == RTP_OK) {
            ok++;
        } else {
            failed++;
            assert_true(err.message[0] != 0);
            assert_non_null(strstr(err.message, "sweep.aff"));
        }
        rtp_scene_free(&s);
    }
    assert_true(ok > 0 && failed > 0);
    /* Each byte replaced by a few hostile values. */
    char *buf = malloc(n + 1);
    const char subst[] = {'}', '{', '9', '-', '.', 'x', '#', '\n', 0};
    for (size_t i = 0; i < n; i++)
        for (size_t k = 0; k < sizeof subst; k++) {
            memcpy(buf, text, n);
            buf[i] = subst[k];
            assert_int_equal(rtp_test_write(tmp_path("patch.aff"), buf, n), 0);
            rtp_scene s;
            rtp_error err;
            rtp_status st = load("patch.aff", 4, &s, &err);
            if (st != RTP_OK) assert_true(err.message[0] != 0);
            rtp_scene_free(&s);
        }
    free(buf);
}

/* ---- the shared BART scenes -------------------------------------------- */

static uint64_t total_tris(const rtp_scene *s, uint64_t *verts)
{
    uint64_t t = 0, v = 0;
    for (uint32_t i = 0; i < s->object_count; i++) {
        t += s->objects[i].triangle_count;
        v += s->objects[i].vertex_count;
    }
    if (verts) *verts = v;
    return t;
}

static void count_classes(const rtp_scene *s, uint32_t counts[5])
{
    memset(counts, 0, 5 * sizeof *counts);
    for (uint32_t i = 0; i < s->object_count; i++) counts[s->objects[i].cls]++;
}

static double diagonal(const rtp_scene *s)
{
    float a[3], b[3];
    assert_true(rtp_scene_bounds(s, a, b));
    return sqrt((double)(b[0] - a[0]) * (b[0] - a[0]) + (double)(b[1] - a[1]) * (b[1] - a[1]) +
                (double)(b[2] - a[2]) * (b[2] - a[2]));
}

static int bounds_differ(const rtp_scene *s, uint32_t f0, uint32_t f1)
{
    float a0[3], b0[3], a1[3], b1[3];
    assert_true(rtp_scene_frame_bounds(s, f0, a0, b0));
    assert_true(rtp_scene_frame_bounds(s, f1, a1, b1));
    for (int k = 0; k < 3; k++)
        if (a0[k] != a1[k] || b0[k] != b1[k]) return 1;
    return 0;
}

static void object_bounds(const rtp_scene *s, const rtp_object *o, uint32_t f, float lo[3], float hi[3])
{
    for (int k = 0; k < 3; k++) {
        lo[k] = INFINITY;
        hi[k] = -INFINITY;
    }
    for (uint32_t v = 0; v < o->vertex_count; v++)
        for (int k = 0; k < 3; k++) {
            float x = vtx(s, o, f, v)[k];
            lo[k] = fminf(lo[k], x);
            hi[k] = fmaxf(hi[k], x);
        }
}

static void test_kitchen(void **state)
{
    (void)state;
    const char *path = rtp_test_shared_file("sequences/BART-kitchen/aff/kitchen.aff");
    if (!path) skip();
    rtp_import_options opt;
    memset(&opt, 0, sizeof opt);
    opt.scene_index = -1;
    opt.frames = 10;
    rtp_scene s;
    rtp_scene_init(&s);
    rtp_error err;
    memset(&err, 0, sizeof err);
    assert_int_equal(rtp_import_files(&path, 1, &opt, &s, &err), RTP_OK);
    uint64_t verts;
    /* MANIFEST.md: 110561 triangles, 63706 vertices (m triangles, includes
     * expanded; the scene has no polygons, spheres or cones). */
    assert_int_equal(total_tris(&s, &verts), 110561);
    assert_int_equal(verts, 63706);
    assert_int_equal(s.frame_count, 10);
    assert_true(fabs(s.seconds_per_frame - 20.0 / 9.0) < 1e-9);
    assert_non_null(find_obj(&s, "static"));
    const rtp_object *car = find_obj(&s, "toycar");
    assert_non_null(car);
    assert_int_equal(s.camera_count, 1);
    /* The camera moves. */
    assert_true(fabs(s.cameras[0].eye[0] - s.cameras[0].eye[5 * 3]) > 1e-3);
    /* The car drives (keys from t = 3 s on): its bounds differ between frames. */
    float lo0[3], hi0[3], lo1[3], hi1[3];
    object_bounds(&s, car, 0, lo0, hi0);
    object_bounds(&s, car, 5, lo1, hi1);
    assert_true(fabs(lo0[0] - lo1[0]) + fabs(lo0[2] - lo1[2]) + fabs(hi0[0] - hi1[0]) + fabs(hi0[2] - hi1[2]) > 1e-2);
    assert_int_equal(rtp_scene_classify(&s, 1e-4 * diagonal(&s), &err), RTP_OK);
    uint32_t cls[5];
    count_classes(&s, cls);
    assert_int_equal(find_obj(&s, "static")->cls, RTP_CLASS_STATIC);
    assert_int_equal(car->cls, RTP_CLASS_RIGID);
    /* static + the car + its 4 wheels (the front wheels nest a rolling
     * transform inside a steering one: rotating_wheel_*#2). */
    assert_int_equal(s.object_count, 6);
    assert_int_equal(cls[RTP_CLASS_RIGID], 5);
    assert_int_equal(cls[RTP_CLASS_DEFORMING] + cls[RTP_CLASS_TOPOLOGY], 0);
    for (uint32_t i = 0; i < s.object_count; i++)
        print_message("kitchen object %-24s %6u tris %6u verts %s\n", s.objects[i].name, s.objects[i].triangle_count,
                      s.objects[i].vertex_count, rtp_class_name(s.objects[i].cls));
    for (uint32_t i = 0; i < s.warning_count; i++) print_message("kitchen warning: %s\n", s.warnings[i]);
    rtp_scene_free(&s);
}

static void test_robots(void **state)
{
    (void)state;
    const char *path = rtp_test_shared_file("sequences/BART-robots/aff/Robot.aff");
    if (!path) skip();
    rtp_import_options opt;
    memset(&opt, 0, sizeof opt);
    opt.scene_index = -1;
    opt.frames = 10;
    rtp_scene s;
    rtp_scene_init(&s);
    rtp_error err;
    memset(&err, 0, sizeof err);
    assert_int_equal(rtp_import_files(&path, 1, &opt, &s, &err), RTP_OK);
    uint64_t verts;
    /* MANIFEST.md: 71708 triangles, 134127 vertices. */
    assert_int_equal(total_tris(&s, &verts), 71708);
    assert_int_equal(verts, 134127);
    assert_true(fabs(s.seconds_per_frame - 50.0 / 9.0) < 1e-9);
    assert_int_equal(s.camera_count, 1);
    /* The robots walk: the scene's bounds change over time. */
    assert_true(bounds_differ(&s, 0, 5) && bounds_differ(&s, 0, 9));
    assert_int_equal(rtp_scene_classify(&s, 1e-4 * diagonal(&s), &err), RTP_OK);
    uint32_t cls[5];
    count_classes(&s, cls);
    print_message("robots: %u objects: %u static, %u rigid, %u deforming\n", s.object_count, cls[RTP_CLASS_STATIC],
                  cls[RTP_CLASS_RIGID], cls[RTP_CLASS_DEFORMING]);
    for (uint32_t i = 0; i < s.warning_count; i++) print_message("robots warning: %s\n", s.warnings[i]);
    assert_non_null(find_obj(&s, "static"));
    assert_int_equal(find_obj(&s, "static")->cls, RTP_CLASS_STATIC);
    /* 10 robots x 16 animated parts with geometry; the city is static. */
    assert_int_equal(s.object_count, 161);
    assert_int_equal(cls[RTP_CLASS_RIGID], 160);
    assert_int_equal(cls[RTP_CLASS_DEFORMING] + cls[RTP_CLASS_TOPOLOGY], 0);
    rtp_scene_free(&s);
}

static int setup(void **state)
{
    (void)state;
    const char *d = rtp_test_tmpdir("test_aff");
    if (!d) return -1;
    snprintf(g_dir, sizeof g_dir, "%.2047s", d);
    return 0;
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_tcb_position),
        cmocka_unit_test(test_tcb_rotation),
        cmocka_unit_test(test_translation_file),
        cmocka_unit_test(test_trs_order_and_nesting),
        cmocka_unit_test(test_includes),
        cmocka_unit_test(test_tpa_deforming),
        cmocka_unit_test(test_spheres_cones_camera),
        cmocka_unit_test(test_backwards_keys),
        cmocka_unit_test(test_frame_rule),
        cmocka_unit_test(test_malformed),
        cmocka_unit_test(test_expansion_limit),
        cmocka_unit_test(test_truncation_sweep),
        cmocka_unit_test(test_kitchen),
        cmocka_unit_test(test_robots),
    };
    return cmocka_run_group_tests(tests, setup, NULL);
}
