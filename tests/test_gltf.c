/* test_gltf.c - glTF / Draco import: closed-form animation sampling on assets
 * written by rtp_gltf_write_test_asset, accessor rules on hand-written files,
 * clean failures, and every shared glTF / Draco file against the manifest. */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include "testutil.h"

#include "rtp_gltf_write.h"
#include "rtp_import.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#define PI 3.14159265358979323846

static char g_path[4096];

static const char *tmp_file(const char *name)
{
    static const char *dir;
    if (!dir) {
        static char buf[4096];
        const char *d = rtp_test_tmpdir("test_gltf");
        assert_non_null(d);
        snprintf(buf, sizeof buf, "%s", d);
        dir = buf;
    }
    int n = snprintf(g_path, sizeof g_path, "%s/%s", dir, name);
    assert_true(n > 0 && (size_t)n < sizeof g_path);
    return g_path;
}

static rtp_import_options default_options(void)
{
    rtp_import_options o;
    memset(&o, 0, sizeof o);
    o.scene_index = -1;
    return o;
}

/* Imports and validates; on failure returns the status with err filled. */
static rtp_status import(const char *path, const rtp_import_options *opt, rtp_scene *s, rtp_error *err)
{
    rtp_scene_init(s);
    memset(err, 0, sizeof *err);
    size_t n = strlen(path);
    rtp_status st = (n > 4 && strcmp(path + n - 4, ".drc") == 0) ? rtp_import_drc(path, opt, s, err)
                                                                  : rtp_import_gltf(path, opt, s, err);
    if (st == RTP_OK) st = rtp_scene_validate(s, err);
    return st;
}

static void write_asset(const char *path, rtp_gltf_test_kind kind, const rtp_gltf_test_params *p)
{
    rtp_error err;
    memset(&err, 0, sizeof err);
    rtp_status st = rtp_gltf_write_test_asset(path, kind, p, &err);
    if (st) fprintf(stderr, "%s\n", err.message);
    assert_int_equal(st, RTP_OK);
}

static const rtp_object *find_object(const rtp_scene *s, const char *name)
{
    for (uint32_t i = 0; i < s->object_count; i++)
        if (strcmp(s->objects[i].name, name) == 0) return &s->objects[i];
    fail_msg("no object '%s'", name);
    return NULL;
}

static void assert_close(double got, double want, const char *what, uint32_t f, uint32_t v)
{
    double tol = 1e-5 * fmax(1.0, fabs(want));
    if (!(fabs(got - want) <= tol)) fail_msg("%s: frame %u vertex %u: got %.9g, want %.9g", what, f, v, got, want);
}

/* ---- closed-form reference (column-major 4x4, glTF's convention) ------- */

typedef struct { double m[16]; } mat4;

static mat4 mat_trs(const double t[3], const double q[4], const double s[3])
{
    double x = q[0], y = q[1], z = q[2], w = q[3];
    mat4 r;
    memset(&r, 0, sizeof r);
    r.m[0] = (1 - 2 * (y * y + z * z)) * s[0];
    r.m[1] = 2 * (x * y + z * w) * s[0];
    r.m[2] = 2 * (x * z - y * w) * s[0];
    r.m[4] = 2 * (x * y - z * w) * s[1];
    r.m[5] = (1 - 2 * (x * x + z * z)) * s[1];
    r.m[6] = 2 * (y * z + x * w) * s[1];
    r.m[8] = 2 * (x * z + y * w) * s[2];
    r.m[9] = 2 * (y * z - x * w) * s[2];
    r.m[10] = (1 - 2 * (x * x + y * y)) * s[2];
    r.m[12] = t[0];
    r.m[13] = t[1];
    r.m[14] = t[2];
    r.m[15] = 1;
    return r;
}

static void mat_apply(const mat4 *m, const float v[3], double out[3])
{
    for (int r = 0; r < 3; r++) out[r] = m->m[r] * v[0] + m->m[4 + r] * v[1] + m->m[8 + r] * v[2] + m->m[12 + r];
}

static void qnorm(double q[4])
{
    double n = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    for (int i = 0; i < 4; i++) q[i] /= n;
}

/* Spherical linear interpolation, glTF 2.0 Appendix C. */
static void slerp_ref(const double a[4], const double b0[4], double s, double out[4])
{
    double b[4] = {b0[0], b0[1], b0[2], b0[3]};
    double d = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3];
    if (d < 0) {
        d = -d;
        for (int i = 0; i < 4; i++) b[i] = -b[i];
    }
    double th = acos(fmin(d, 1.0));
    for (int i = 0; i < 4; i++)
        out[i] = th < 1e-9 ? a[i] : (sin((1 - s) * th) * a[i] + sin(s * th) * b[i]) / sin(th);
    qnorm(out);
}

static void quat_axis_angle_f(double x, double y, double z, double deg, double q[4])
{
    double n = sqrt(x * x + y * y + z * z), h = deg * PI / 360.0;
    q[0] = (float)(x / n * sin(h));
    q[1] = (float)(y / n * sin(h));
    q[2] = (float)(z / n * sin(h));
    q[3] = (float)cos(h);
}

/* The BOX_* keys exactly as rtp_gltf_write.h documents them. */
static const double BOX_TIMES[3] = {0.0, (double)0.8f, 2.0};

static void box_value(int path, int k, double *v)
{
    static const float tv[3][3] = {{0, 0, 0}, {1, 2, -1}, {3, 0, 1}};
    static const float sv[3][3] = {{1, 1, 1}, {2, 0.5f, 1}, {1, 1, 3}};
    if (path == 0)
        for (int i = 0; i < 3; i++) v[i] = tv[k][i];
    else if (path == 2)
        for (int i = 0; i < 3; i++) v[i] = sv[k][i];
    else if (k == 0) {
        v[0] = v[1] = v[2] = 0;
        v[3] = 1;
    } else if (k == 1)
        quat_axis_angle_f(0, 0, 1, 90, v);
    else
        quat_axis_angle_f(1, 1, 0, 120, v);
}

static void box_tangent(int path, int k, int out_tangent, double *v)
{
    double kf = k;
    memset(v, 0, 4 * sizeof *v);
    if (path == 0) {
        if (!out_tangent) v[0] = kf + 1, v[2] = -1;
        else v[1] = 2, v[2] = kf;
    } else if (path == 1) {
        if (!out_tangent) v[2] = (float)(0.1f * (float)(kf + 1));
        else v[0] = (double)0.2f, v[3] = (float)(-0.1f * (float)kf);
    } else {
        if (!out_tangent) v[0] = 0.5;
        else v[2] = 0.25 * (kf + 1);
    }
}

/* Expected TRS of node "box" at time t for interpolation 0 STEP, 1 LINEAR,
 * 2 CUBICSPLINE, computed straight from the spec's formulas. */
static void box_expected(int interp, double t, double T[3], double R[4], double S[3])
{
    double *out[3] = {T, R, S};
    for (int path = 0; path < 3; path++) {
        int n = path == 1 ? 4 : 3;
        double *o = out[path];
        if (t <= BOX_TIMES[0] || t >= BOX_TIMES[2]) {
            box_value(path, t <= BOX_TIMES[0] ? 0 : 2, o);
            continue;
        }
        int i = t < BOX_TIMES[1] ? 0 : 1;
        double td = BOX_TIMES[i + 1] - BOX_TIMES[i], s = (t - BOX_TIMES[i]) / td;
        double v0[4], v1[4];
        box_value(path, i, v0);
        box_value(path, i + 1, v1);
        if (interp == 0) {
            memcpy(o, v0, n * sizeof *o);
        } else if (interp == 1) {
            if (path == 1) slerp_ref(v0, v1, s, o);
            else
                for (int c = 0; c < n; c++) o[c] = v0[c] + s * (v1[c] - v0[c]);
        } else {
            double b0[4], a1[4];
            box_tangent(path, i, 1, b0);
            box_tangent(path, i + 1, 0, a1);
            double s2 = s * s, s3 = s2 * s;
            for (int c = 0; c < n; c++)
                o[c] = (2 * s3 - 3 * s2 + 1) * v0[c] + (s3 - 2 * s2 + s) * td * b0[c] + (-2 * s3 + 3 * s2) * v1[c] +
                       (s3 - s2) * td * a1[c];
            if (path == 1) qnorm(o);
        }
    }
}

/* Mesh-space cube vertices, taken from STATIC_BOX (a pure translation of
 * (1, 2, 3), itself checked against the documented corners). */
static float g_cube[24 * 3];

static void load_cube(void)
{
    const char *p = tmp_file("static_box.gltf");
    write_asset(p, RTP_GLTF_TEST_STATIC_BOX, NULL);
    rtp_scene s;
    rtp_error err;
    rtp_import_options o = default_options();
    assert_int_equal(import(p, &o, &s, &err), RTP_OK);
    assert_int_equal(s.frame_count, 1);
    assert_int_equal(s.object_count, 1);
    const rtp_object *ob = &s.objects[0];
    assert_string_equal(ob->name, "box/cube");
    assert_int_equal(ob->vertex_count, 24);
    assert_int_equal(ob->triangle_count, 12);
    const float off[3] = {1, 2, 3};
    for (int i = 0; i < 72; i++) {
        g_cube[i] = ob->positions[i] - off[i % 3];
        assert_true(fabsf(fabsf(g_cube[i]) - 0.5f) < 1e-7f);
    }
    rtp_scene_free(&s);
}

static void check_box(rtp_gltf_test_kind kind, int interp, const uint32_t *frames, int nframes)
{
    char name[64];
    snprintf(name, sizeof name, "box_%d.gltf", interp);
    const char *p = tmp_file(name);
    write_asset(p, kind, NULL);
    load_cube();
    p = tmp_file(name);
    rtp_scene s;
    rtp_error err;
    rtp_import_options o = default_options();
    rtp_status st = import(p, &o, &s, &err);
    if (st) fail_msg("%s", err.message);
    assert_int_equal(s.frame_count, 61); /* round(2.0 * 30) + 1 */
    assert_true(fabs(s.seconds_per_frame - 1.0 / 30) < 1e-12);
    assert_int_equal(s.object_count, 2);
    const rtp_object *box = find_object(&s, "box/cube");
    for (int k = 0; k < nframes; k++) {
        uint32_t f = frames[k];
        double t = f / 30.0, T[3], R[4], S[3];
        box_expected(interp, t, T, R, S);
        mat4 M = mat_trs(T, R, S);
        const float *P = rtp_object_frame(&s, box, f);
        for (uint32_t v = 0; v < 24; v++) {
            double want[3];
            mat_apply(&M, &g_cube[v * 3], want);
            for (int c = 0; c < 3; c++) assert_close(P[v * 3 + c], want[c], "box position", f, v);
        }
    }
    /* The camera is static: eye (0,0,10), looking down -Z, up +Y. */
    assert_int_equal(s.camera_count, 1);
    assert_string_equal(s.cameras[0].name, "cam");
    for (uint32_t f = 0; f < s.frame_count; f++) {
        assert_close(s.cameras[0].eye[f * 3 + 2], 10, "camera eye", f, 0);
        assert_close(s.cameras[0].target[f * 3 + 2], 9, "camera target", f, 0);
        assert_close(s.cameras[0].up[f * 3 + 1], 1, "camera up", f, 0);
        assert_close(s.cameras[0].fov_y_deg[f], 0.8 * 180 / PI, "camera fov", f, 0);
    }
    /* Classification from the sampled data: the animated box is rigid (an
     * affine transform per frame), the never-animated instance static. */
    assert_int_equal(rtp_scene_classify(&s, 1e-4, &err), RTP_OK);
    assert_int_equal(find_object(&s, "box/cube")->cls, RTP_CLASS_RIGID);
    assert_int_equal(find_object(&s, "mirror/cube")->cls, RTP_CLASS_STATIC);
    rtp_scene_free(&s);
}

static void test_box_linear(void **state)
{
    (void)state;
    /* t = 0, 0.4 (slerp about Z), 0.7, 1.1, 1.5 (slerp between different
     * axes), 1.9, 2.0 */
    const uint32_t frames[] = {0, 12, 21, 33, 45, 57, 60};
    check_box(RTP_GLTF_TEST_BOX_LINEAR, 1, frames, 7);
}

static void test_box_step(void **state)
{
    (void)state;
    /* Frame 24 (t = 0.8) is left out: 0.8 in double is below the float key
     * 0.8f, a legitimate either-side case. */
    const uint32_t frames[] = {0, 1, 12, 23, 25, 40, 59, 60};
    check_box(RTP_GLTF_TEST_BOX_STEP, 0, frames, 8);
}

static void test_box_cubic(void **state)
{
    (void)state;
    const uint32_t frames[] = {0, 6, 12, 20, 30, 45, 55, 60};
    check_box(RTP_GLTF_TEST_BOX_CUBIC, 2, frames, 8);
}

/* A negative-determinant instance flips winding: every triangle of the
 * mirrored cube still faces away from its centre (0, -3, 0). */
static void test_mirror_winding(void **state)
{
    (void)state;
    const char *p = tmp_file("mirror.glb");
    write_asset(p, RTP_GLTF_TEST_BOX_LINEAR, NULL);
    rtp_scene s;
    rtp_error err;
    rtp_import_options o = default_options();
    assert_int_equal(import(p, &o, &s, &err), RTP_OK);
    const char *names[2] = {"mirror/cube", "box/cube"};
    const double centre[2][3] = {{0, -3, 0}, {0, 0, 0}};
    for (int k = 0; k < 2; k++) {
        const rtp_object *ob = find_object(&s, names[k]);
        const float *P = rtp_object_frame(&s, ob, 0);
        for (uint32_t t = 0; t < ob->triangle_count; t++) {
            const float *a = &P[ob->indices[t * 3] * 3], *b = &P[ob->indices[t * 3 + 1] * 3],
                        *c = &P[ob->indices[t * 3 + 2] * 3];
            double e1[3], e2[3], n[3], m[3];
            for (int i = 0; i < 3; i++) {
                e1[i] = b[i] - a[i];
                e2[i] = c[i] - a[i];
                m[i] = (a[i] + b[i] + c[i]) / 3 - centre[k][i];
            }
            n[0] = e1[1] * e2[2] - e1[2] * e2[1];
            n[1] = e1[2] * e2[0] - e1[0] * e2[2];
            n[2] = e1[0] * e2[1] - e1[1] * e2[0];
            assert_true(n[0] * m[0] + n[1] * m[1] + n[2] * m[2] > 0);
            /* Normals follow the geometry (inverse transpose of the mirror). */
            const float *N = &ob->normals[ob->indices[t * 3] * 3];
            assert_true(N[0] * n[0] + N[1] * n[1] + N[2] * n[2] > 0);
        }
    }
    rtp_scene_free(&s);
}

/* Skinned cylinder: p = sum_j w_j (world_j * IBM_j) v, with the mesh node's
 * own translation ignored (spec), weights renormalized on odd rows. */
static void test_skinned_cylinder(void **state)
{
    (void)state;
    const uint32_t SEG = 12, RINGS = 6;
    rtp_gltf_test_params prm = {SEG, RINGS, 0};
    const char *p = tmp_file("cylinder.gltf");
    write_asset(p, RTP_GLTF_TEST_SKINNED_CYLINDER, &prm);
    rtp_scene s;
    rtp_error err;
    rtp_import_options o = default_options();
    rtp_status st = import(p, &o, &s, &err);
    if (st) fail_msg("%s", err.message);
    assert_int_equal(s.frame_count, 31);
    const rtp_object *cyl = find_object(&s, "skinned/cylinder");
    assert_int_equal(cyl->vertex_count, (RINGS + 1) * SEG);
    assert_int_equal(cyl->triangle_count, 2 * RINGS * SEG);
    assert_non_null(cyl->normals);
    const uint32_t frames[] = {0, 7, 15, 22, 30};
    for (int k = 0; k < 5; k++) {
        uint32_t f = frames[k];
        double t = f / 30.0, th = t * PI / 2, c = cos(th), sn = sin(th);
        const float *P = rtp_object_frame(&s, cyl, f);
        const float *N = cyl->normals + (size_t)f * cyl->vertex_count * 3;
        for (uint32_t r = 0; r <= RINGS; r++)
            for (uint32_t sg = 0; sg < SEG; sg++) {
                uint32_t v = r * SEG + sg;
                double a = 2 * PI * sg / SEG;
                float x = (float)(0.5 * cos(a)), y = (float)(2.0 * r / RINGS), z = (float)(-0.5 * sin(a));
                double h = (double)(float)(y / 2.0), w0 = (float)(1 - h), w1 = (float)h;
                double sum = w0 + w1;
                w0 /= sum;
                w1 /= sum;
                /* J0 v = v + (t,0,0); J1 v = Rz(th) (v - (0,1,0)) + (t,1,0). */
                double j0[3] = {x + t, y, z};
                double j1[3] = {x * c - (y - 1) * sn + t, x * sn + (y - 1) * c + 1, z};
                for (int i = 0; i < 3; i++)
                    assert_close(P[v * 3 + i], w0 * j0[i] + w1 * j1[i], "skinned position", f, v);
                /* Blended 3x3 = w0 I + w1 Rz = [[p,-q,0],[q,p,0],[0,0,1]]: its
                 * inverse transpose is the xy block / (p^2 + q^2), z kept. */
                double nx = (float)cos(a), nz = (float)(-sin(a));
                double pp = w0 + w1 * c, q = w1 * sn, d2 = pp * pp + q * q;
                double n[3] = {pp * nx / d2, q * nx / d2, nz};
                double len = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
                for (int i = 0; i < 3; i++) assert_close(N[v * 3 + i], n[i] / len, "skinned normal", f, v);
            }
    }
    assert_int_equal(rtp_scene_classify(&s, 1e-4, &err), RTP_OK);
    assert_int_equal(find_object(&s, "skinned/cylinder")->cls, RTP_CLASS_DEFORMING);
    assert_int_equal(find_object(&s, "ground/ground")->cls, RTP_CLASS_STATIC);
    /* The odd rows' weights do not sum to one: one warning says so. */
    int warned = 0;
    for (uint32_t i = 0; i < s.warning_count; i++) warned |= strstr(s.warnings[i], "renormalized") != NULL;
    assert_true(warned);
    rtp_scene_free(&s);

    /* The same asset as .glb gives bit-identical frames. */
    rtp_scene s2, s3;
    const char *pg = tmp_file("cylinder.glb");
    write_asset(pg, RTP_GLTF_TEST_SKINNED_CYLINDER, &prm);
    assert_int_equal(import(pg, &o, &s2, &err), RTP_OK);
    p = tmp_file("cylinder.gltf");
    assert_int_equal(import(p, &o, &s3, &err), RTP_OK);
    const rtp_object *a = find_object(&s2, "skinned/cylinder"), *b = find_object(&s3, "skinned/cylinder");
    assert_memory_equal(a->positions, b->positions, (size_t)s2.frame_count * a->vertex_count * 3 * sizeof(float));
    rtp_scene_free(&s2);
    rtp_scene_free(&s3);
}

/* Morph cube: p = base + sum_i w_i d_i, target 1 a sparse accessor, the
 * animated instance follows the weights channel, the other the mesh's
 * default weights. */
static void test_morph_cube(void **state)
{
    (void)state;
    load_cube();
    const char *p = tmp_file("morph.gltf");
    write_asset(p, RTP_GLTF_TEST_MORPH_CUBE, NULL);
    rtp_scene s;
    rtp_error err;
    rtp_import_options o = default_options();
    rtp_status st = import(p, &o, &s, &err);
    if (st) fail_msg("%s", err.message);
    assert_int_equal(s.frame_count, 61);
    const rtp_object *pulse = find_object(&s, "pulse/morph"), *rest = find_object(&s, "rest/morph");
    const uint32_t frames[] = {0, 9, 15, 30, 38, 45, 60};
    for (int k = 0; k < 7; k++) {
        uint32_t f = frames[k];
        double t = f / 30.0, w0, w1;
        if (t <= 1) {
            w0 = t;
            w1 = 0.5 * t;
        } else {
            w0 = 1 + (t - 1) * (0.25 - 1);
            w1 = 0.5 + (t - 1) * 0.5;
        }
        const float *P = rtp_object_frame(&s, pulse, f), *Q = rtp_object_frame(&s, rest, f);
        for (uint32_t v = 0; v < 24; v++) {
            const float *b = &g_cube[v * 3];
            double d0y = (b[0] > 0 && b[1] > 0) ? 0.5 : 0, d1x = b[0] > 0 ? (double)0.3f : 0;
            double want[3] = {b[0] + w1 * d1x, b[1] + w0 * d0y, b[2] + 2};
            double rest_want[3] = {b[0] + 3, b[1] + 0.5 * d0y, b[2]};
            for (int c = 0; c < 3; c++) {
                assert_close(P[v * 3 + c], want[c], "morph position", f, v);
                assert_close(Q[v * 3 + c], rest_want[c], "default-weight position", f, v);
            }
        }
    }
    assert_int_equal(rtp_scene_classify(&s, 1e-4, &err), RTP_OK);
    assert_int_equal(find_object(&s, "pulse/morph")->cls, RTP_CLASS_DEFORMING);
    assert_int_equal(find_object(&s, "rest/morph")->cls, RTP_CLASS_STATIC);
    rtp_scene_free(&s);
}

/* --frames, --fps, --animation, --scene. */
static void test_options(void **state)
{
    (void)state;
    load_cube();
    const char *p = tmp_file("options.gltf");
    write_asset(p, RTP_GLTF_TEST_BOX_LINEAR, NULL);
    char path[4096];
    snprintf(path, sizeof path, "%s", p);
    rtp_scene s;
    rtp_error err;
    rtp_import_options o = default_options();
    o.frames = 5;
    assert_int_equal(import(path, &o, &s, &err), RTP_OK);
    assert_int_equal(s.frame_count, 5);
    assert_true(fabs(s.seconds_per_frame - 0.5) < 1e-12);
    {
        /* The last frame lands on the last key: (3,0,1), 120 deg about (1,1,0), (1,1,3). */
        double T[3], R[4], S[3];
        box_expected(1, 2.0, T, R, S);
        mat4 M = mat_trs(T, R, S);
        const float *P = rtp_object_frame(&s, find_object(&s, "box/cube"), 4);
        for (uint32_t v = 0; v < 24; v++) {
            double want[3];
            mat_apply(&M, &g_cube[v * 3], want);
            for (int c = 0; c < 3; c++) assert_close(P[v * 3 + c], want[c], "last frame", 4, v);
        }
    }
    rtp_scene_free(&s);
    o = default_options();
    o.fps = 10;
    o.animation = "move";
    assert_int_equal(import(path, &o, &s, &err), RTP_OK);
    assert_int_equal(s.frame_count, 21);
    rtp_scene_free(&s);
    o.animation = "0";
    assert_int_equal(import(path, &o, &s, &err), RTP_OK);
    rtp_scene_free(&s);
    o.animation = "nope";
    assert_int_equal(import(path, &o, &s, &err), RTP_ERR_USAGE);
    assert_non_null(strstr(err.message, "nope"));
    assert_non_null(strstr(err.message, "move"));
    rtp_scene_free(&s);
    o = default_options();
    o.scene_index = 3;
    assert_int_equal(import(path, &o, &s, &err), RTP_ERR_USAGE);
    assert_non_null(strstr(err.message, "scene 3"));
    rtp_scene_free(&s);
}

/* ---- hand-written files ------------------------------------------------- */

static void base64(const uint8_t *in, size_t n, char *out)
{
    static const char tab[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    size_t o = 0;
    for (size_t i = 0; i < n; i += 3) {
        uint32_t v = (uint32_t)in[i] << 16 | (i + 1 < n ? (uint32_t)in[i + 1] << 8 : 0) | (i + 2 < n ? in[i + 2] : 0);
        out[o++] = tab[v >> 18 & 63];
        out[o++] = tab[v >> 12 & 63];
        out[o++] = i + 1 < n ? tab[v >> 6 & 63] : '=';
        out[o++] = i + 2 < n ? tab[v & 63] : '=';
    }
    out[o] = 0;
}

/* byteStride (interleaved), byteOffset, normalized BYTE, sparse, non-indexed
 * TRIANGLE_STRIP / TRIANGLE_FAN / TRIANGLES, several primitives. */
static void test_accessor_rules(void **state)
{
    (void)state;
    uint8_t buf[128];
    memset(buf, 0, sizeof buf);
    const float inter[4][6] = {{0, 0, 0, 0, 0, 1}, {1, 0, 0, 0, 0, 1}, {0, 1, 0, 0, 0, 1}, {1, 1, 0, 0, 0, 1}};
    memcpy(buf, inter, 96);
    const int8_t q[4][4] = {{127, 0, 0, 0}, {0, 127, 0, 0}, {-127, 0, 0, 0}, {0, -128, 0, 0}};
    memcpy(buf + 96, q, 16);
    buf[112] = 1;
    const float sv[3] = {5, 5, 5};
    memcpy(buf + 116, sv, 12);
    char b64[200];
    base64(buf, sizeof buf, b64);
    char json[4096];
    snprintf(json, sizeof json,
             "{\"asset\":{\"version\":\"2.0\"},\"scene\":0,\"scenes\":[{\"nodes\":[0,1]}],"
             "\"nodes\":[{\"mesh\":0,\"scale\":[2,2,2]},{\"mesh\":1,\"translation\":[0,0,1]}],"
             "\"meshes\":[{\"name\":\"m0\",\"primitives\":["
             "{\"attributes\":{\"POSITION\":0,\"NORMAL\":1},\"mode\":5},"
             "{\"attributes\":{\"POSITION\":2},\"mode\":6}]},"
             "{\"name\":\"m1\",\"primitives\":[{\"attributes\":{\"POSITION\":3}}]}],"
             "\"accessors\":["
             "{\"bufferView\":0,\"componentType\":5126,\"count\":4,\"type\":\"VEC3\",\"min\":[0,0,0],\"max\":[1,1,0]},"
             "{\"bufferView\":0,\"byteOffset\":12,\"componentType\":5126,\"count\":4,\"type\":\"VEC3\"},"
             "{\"bufferView\":1,\"componentType\":5120,\"normalized\":true,\"count\":4,\"type\":\"VEC3\"},"
             "{\"bufferView\":0,\"componentType\":5126,\"count\":3,\"type\":\"VEC3\",\"min\":[0,0,0],\"max\":[0,0,0],"
             "\"sparse\":{\"count\":1,\"indices\":{\"bufferView\":2,\"componentType\":5121},"
             "\"values\":{\"bufferView\":3}}}],"
             "\"bufferViews\":[{\"buffer\":0,\"byteLength\":96,\"byteStride\":24},"
             "{\"buffer\":0,\"byteOffset\":96,\"byteLength\":16,\"byteStride\":4},"
             "{\"buffer\":0,\"byteOffset\":112,\"byteLength\":1},"
             "{\"buffer\":0,\"byteOffset\":116,\"byteLength\":12}],"
             "\"buffers\":[{\"byteLength\":128,\"uri\":\"data:application/octet-stream;base64,%s\"}]}",
             b64);
    const char *p = tmp_file("rules.gltf");
    assert_int_equal(rtp_test_write_str(p, json), 0);
    rtp_scene s;
    rtp_error err;
    rtp_import_options o = default_options();
    rtp_status st = import(p, &o, &s, &err);
    if (st) fail_msg("%s", err.message);
    assert_int_equal(s.object_count, 2);
    const rtp_object *a = find_object(&s, "node0/m0"), *b = find_object(&s, "node1/m1");
    assert_int_equal(a->vertex_count, 8);
    assert_int_equal(a->triangle_count, 4);
    assert_null(a->normals); /* the fan primitive has none */
    const uint32_t want_idx[12] = {0, 1, 2, 1, 3, 2, 5, 6, 4, 6, 7, 4};
    assert_memory_equal(a->indices, want_idx, sizeof want_idx);
    const float want_a[24] = {0, 0, 0, 2, 0, 0, 0, 2, 0, 2, 2, 0, 2, 0, 0, 0, 2, 0, -2, 0, 0, 0, -2, 0};
    for (int i = 0; i < 24; i++) assert_close(a->positions[i], want_a[i], "accessor rules", 0, (uint32_t)i / 3);
    assert_int_equal(b->vertex_count, 3);
    assert_int_equal(b->triangle_count, 1);
    const float want_b[9] = {0, 0, 1, 5, 5, 6, 0, 1, 1};
    for (int i = 0; i < 9; i++) assert_close(b->positions[i], want_b[i], "sparse", 0, (uint32_t)i / 3);
    rtp_scene_free(&s);
}

typedef struct bad_case {
    const char *file;
    const char *json;
    rtp_status code;
    const char *needles[4];
} bad_case;

/* 36 bytes: a triangle (0,0,0) (1,0,0) (0,1,0); then indices 0 1 7. */
#define TRI_B64 "AAAAAAAAAAAAAAAAAACAPwAAAAAAAAAAAAAAAAAAgD8AAAAAAAEHAA=="
/* 96 bytes: the same triangle, JOINTS_0 (UNSIGNED_BYTE) 0 0 5 (x,0,0,0),
 * WEIGHTS_0 (1,0,0,0) each. */
#define SKIN_B64                                                                                                      \
    "AAAAAAAAAAAAAAAAAACAPwAAAAAAAAAAAAAAAAAAgD8AAAAAAAAAAAAAAAAFAAAAAACAPwAAAAAAAAAAAAAAAAAAgD8AAAAAAAAAAAAAAAAAAIA/" \
    "AAAAAAAAAAAAAAAA"
#define HDR "{\"asset\":{\"version\":\"2.0\"},\"scene\":0,\"scenes\":[{\"nodes\":[0]}],"
#define BUF "\"buffers\":[{\"byteLength\":40,\"uri\":\"data:application/octet-stream;base64," TRI_B64 "\"}]"

static void test_malformed(void **state)
{
    (void)state;
    const bad_case cases[] = {
        {"past_view.gltf",
         HDR "\"nodes\":[{\"mesh\":0}],\"meshes\":[{\"name\":\"tri\",\"primitives\":[{\"attributes\":{\"POSITION\":0}}]}],"
             "\"accessors\":[{\"bufferView\":0,\"componentType\":5126,\"count\":4,\"type\":\"VEC3\"}],"
             "\"bufferViews\":[{\"buffer\":0,\"byteLength\":36}]," BUF "}",
         RTP_ERR_INVALID, {"past_view.gltf", "mesh 0 'tri' primitive 0", "accessor 0", "bufferView 0"}},
        {"view_past_buffer.gltf",
         HDR "\"nodes\":[{\"mesh\":0}],\"meshes\":[{\"primitives\":[{\"attributes\":{\"POSITION\":0}}]}],"
             "\"accessors\":[{\"bufferView\":0,\"componentType\":5126,\"count\":3,\"type\":\"VEC3\"}],"
             "\"bufferViews\":[{\"buffer\":0,\"byteOffset\":8,\"byteLength\":36}]," BUF "}",
         RTP_ERR_INVALID, {"view_past_buffer.gltf", "primitive 0", "accessor 0", "outside buffer 0"}},
        {"bad_index.gltf",
         HDR "\"nodes\":[{\"mesh\":0}],\"meshes\":[{\"primitives\":[{\"attributes\":{\"POSITION\":0},\"indices\":1}]}],"
             "\"accessors\":[{\"bufferView\":0,\"componentType\":5126,\"count\":3,\"type\":\"VEC3\"},"
             "{\"bufferView\":1,\"componentType\":5121,\"count\":3,\"type\":\"SCALAR\"}],"
             "\"bufferViews\":[{\"buffer\":0,\"byteLength\":36},{\"buffer\":0,\"byteOffset\":36,\"byteLength\":3}]," BUF "}",
         RTP_ERR_INVALID, {"bad_index.gltf", "mesh 0 '' primitive 0", "accessor 1", "index 7"}},
        {"required_ext.gltf",
         HDR "\"extensionsUsed\":[\"EXT_meshopt_compression\"],\"extensionsRequired\":[\"EXT_meshopt_compression\"],"
             "\"nodes\":[{\"mesh\":0}],\"meshes\":[{\"primitives\":[{\"attributes\":{\"POSITION\":0}}]}],"
             "\"accessors\":[{\"bufferView\":0,\"componentType\":5126,\"count\":3,\"type\":\"VEC3\"}],"
             "\"bufferViews\":[{\"buffer\":0,\"byteLength\":36}]," BUF "}",
         RTP_ERR_UNSUPPORTED, {"required_ext.gltf", "EXT_meshopt_compression", NULL, NULL}},
        {"no_joints.gltf",
         HDR "\"nodes\":[{\"mesh\":0,\"skin\":0}],\"skins\":[{\"joints\":[]}],"
             "\"meshes\":[{\"primitives\":[{\"attributes\":{\"POSITION\":0,\"JOINTS_0\":1,\"WEIGHTS_0\":2}}]}],"
             "\"accessors\":[{\"bufferView\":0,\"componentType\":5126,\"count\":3,\"type\":\"VEC3\"},"
             "{\"componentType\":5121,\"count\":3,\"type\":\"VEC4\"},"
             "{\"componentType\":5126,\"count\":3,\"type\":\"VEC4\"}],"
             "\"bufferViews\":[{\"buffer\":0,\"byteLength\":36}]," BUF "}",
         RTP_ERR_INVALID, {"no_joints.gltf", "skin 0", "no joints", NULL}},
        {"bad_joint.gltf",
         HDR "\"nodes\":[{\"mesh\":0,\"skin\":0},{}],\"skins\":[{\"joints\":[1]}],"
             "\"meshes\":[{\"primitives\":[{\"attributes\":{\"POSITION\":0,\"JOINTS_0\":1,\"WEIGHTS_0\":2}}]}],"
             "\"accessors\":[{\"bufferView\":0,\"componentType\":5126,\"count\":3,\"type\":\"VEC3\"},"
             "{\"bufferView\":1,\"componentType\":5121,\"count\":3,\"type\":\"VEC4\"},"
             "{\"bufferView\":2,\"componentType\":5126,\"count\":3,\"type\":\"VEC4\"}],"
             "\"bufferViews\":[{\"buffer\":0,\"byteLength\":36},{\"buffer\":0,\"byteOffset\":36,\"byteLength\":12},"
             "{\"buffer\":0,\"byteOffset\":48,\"byteLength\":48}],"
             "\"buffers\":[{\"byteLength\":96,\"uri\":\"data:application/octet-stream;base64," SKIN_B64 "\"}]}",
         RTP_ERR_INVALID, {"bad_joint.gltf", "primitive 0: accessor 1 (JOINTS_0): joint 5 at vertex 2", "skin 0", NULL}},
        /* Issue 17 F16: a count its bufferView cannot hold is invalid input
         * before anything is allocated (it was out of memory, exit 4). */
        {"count_2p31.gltf",
         HDR "\"nodes\":[{\"mesh\":0}],\"meshes\":[{\"primitives\":[{\"attributes\":{\"POSITION\":0}}]}],"
             "\"accessors\":[{\"bufferView\":0,\"componentType\":5126,\"count\":2147483648,\"type\":\"VEC3\"}],"
             "\"bufferViews\":[{\"buffer\":0,\"byteLength\":36}]," BUF "}",
         RTP_ERR_INVALID, {"count_2p31.gltf", "accessor 0", "outside bufferView 0", NULL}},
        /* F15: elements without a bufferView are bounded by the input's bytes. */
        {"virtual_huge.gltf",
         HDR "\"nodes\":[{\"mesh\":0}],\"meshes\":[{\"primitives\":[{\"attributes\":{\"POSITION\":0}}]}],"
             "\"accessors\":[{\"componentType\":5126,\"count\":60000000,\"type\":\"VEC3\"}]}",
         RTP_ERR_INVALID, {"virtual_huge.gltf", "accessor 0", "without a bufferView", NULL}},
        /* F24: negative offsets are refused, not read as 0. */
        {"neg_offset.gltf",
         HDR "\"nodes\":[{\"mesh\":0}],\"meshes\":[{\"primitives\":[{\"attributes\":{\"POSITION\":0}}]}],"
             "\"accessors\":[{\"bufferView\":0,\"byteOffset\":-12,\"componentType\":5126,\"count\":3,\"type\":\"VEC3\"}],"
             "\"bufferViews\":[{\"buffer\":0,\"byteLength\":36}]," BUF "}",
         RTP_ERR_INVALID, {"neg_offset.gltf", "accessor 0: byteOffset -12", NULL, NULL}},
        {"bad_json.gltf", "{\"asset\":{\"version\":\"2.0\"},\"nodes\":[", RTP_ERR_INVALID, {"bad_json.gltf", NULL, NULL, NULL}},
    };
    for (size_t i = 0; i < sizeof cases / sizeof *cases; i++) {
        const char *p = tmp_file(cases[i].file);
        assert_int_equal(rtp_test_write_str(p, cases[i].json), 0);
        rtp_scene s;
        rtp_error err;
        rtp_import_options o = default_options();
        rtp_status st = import(p, &o, &s, &err);
        printf("  %-22s -> %s: %s\n", cases[i].file, rtp_status_name(st), err.message);
        if (st != cases[i].code) fail_msg("%s: status %d, want %d (%s)", cases[i].file, st, cases[i].code, err.message);
        for (int k = 0; k < 4 && cases[i].needles[k]; k++)
            if (!strstr(err.message, cases[i].needles[k]))
                fail_msg("%s: message '%s' lacks '%s'", cases[i].file, err.message, cases[i].needles[k]);
        rtp_scene_free(&s);
    }
}

/* External .bin: loads; missing -> I/O error naming it; short -> error. */
static void test_external_buffer(void **state)
{
    (void)state;
    rtp_gltf_test_params prm = {0, 0, 1};
    const char *p = tmp_file("ext.gltf");
    char gltf[4096], bin[4096];
    snprintf(gltf, sizeof gltf, "%s", p);
    write_asset(gltf, RTP_GLTF_TEST_BOX_CUBIC, &prm);
    snprintf(bin, sizeof bin, "%s", tmp_file("ext.bin"));
    rtp_scene s;
    rtp_error err;
    rtp_import_options o = default_options();
    assert_int_equal(import(gltf, &o, &s, &err), RTP_OK);
    assert_int_equal(s.object_count, 2);
    rtp_scene_free(&s);
    /* Short file. */
    FILE *fp = fopen(bin, "rb");
    assert_non_null(fp);
    fseek(fp, 0, SEEK_END);
    long n = ftell(fp);
    fclose(fp);
    assert_int_equal(truncate(bin, n - 10), 0);
    rtp_status st = import(gltf, &o, &s, &err);
    printf("  short .bin   -> %s: %s\n", rtp_status_name(st), err.message);
    assert_int_not_equal(st, RTP_OK);
    assert_non_null(strstr(err.message, "ext.gltf"));
    assert_non_null(strstr(err.message, "ext.bin"));
    rtp_scene_free(&s);
    /* Missing file. */
    assert_int_equal(unlink(bin), 0);
    st = import(gltf, &o, &s, &err);
    printf("  missing .bin -> %s: %s\n", rtp_status_name(st), err.message);
    assert_int_equal(st, RTP_ERR_IO);
    assert_non_null(strstr(err.message, "ext.bin"));
    rtp_scene_free(&s);
    /* Missing .gltf. */
    st = import(tmp_file("absent.gltf"), &o, &s, &err);
    assert_int_equal(st, RTP_ERR_IO);
    rtp_scene_free(&s);
}

/* ---- shared third-party files ------------------------------------------- */

typedef struct shared_case {
    const char *rel;
    rtp_status code;   /* expected status */
    uint32_t objects;  /* expected objects (instances in the scene) */
    uint32_t vertices; /* summed over objects */
    uint32_t triangles;
    const char *needle; /* substring of the error message */
    const char *note;
} shared_case;

/* Triangles and vertices are the manifest's unless the note says otherwise:
 * the manifest counts every mesh once, whether or not a node of the scene
 * instantiates it, and counts POINTS/LINES vertices; the importer produces
 * one object per (node, mesh) instance of the chosen scene, triangles only. */
static const shared_case SHARED[] = {
    {"skinned/CesiumMan/glTF/CesiumMan.gltf", RTP_OK, 1, 3273, 4672, NULL, NULL},
    {"skinned/CesiumMan/glTF_Binary/CesiumMan.glb", RTP_OK, 1, 3273, 4672, NULL, NULL},
    {"skinned/quad_skin/quad_skin.glb", RTP_OK, 1, 4, 2, NULL, "skin without animation"},
    {"skinned/simple_skin/simple_skin.gltf", RTP_OK, 1, 10, 8, NULL, NULL},
    {"morph/AnimatedMorphCube/glTF/AnimatedMorphCube.gltf", RTP_OK, 1, 24, 12, NULL, NULL},
    {"morph/MorphPrimitivesTest/glTF/MorphPrimitivesTest.gltf", RTP_OK, 1, 30, 32, NULL, "2 primitives, 1 object"},
    {"morph/SimpleMorph/glTF/SimpleMorph.gltf", RTP_OK, 1, 3, 1, NULL, NULL},
    {"morph/SparseMorphTargets-issue280/singleBlendshapeCube_sparse.glb", RTP_OK, 1, 24, 12, NULL, NULL},
    {"rigid/AnimatedTriangle/AnimatedTriangle.gltf", RTP_OK, 1, 3, 1, NULL, NULL},
    {"rigid/BoxAnimated/BoxAnimated.gltf", RTP_OK, 2, 320, 254, NULL, NULL},
    {"rigid/InterpolationTest/glTF/InterpolationTest.gltf", RTP_OK, 10, 220, 110, NULL, NULL},
    {"draco/BoxDraco/BoxDraco.gltf", RTP_OK, 1, 24, 12, NULL, NULL},
    {"draco/Box_Draco/Box.glb", RTP_OK, 1, 24, 12, NULL, NULL},
    {"draco/Box_Draco/Box_Draco.glb", RTP_OK, 1, 24, 12, NULL, NULL},
    {"draco/DracoSparseMesh/DracoSparseMesh.gltf", RTP_OK, 1, 62, 102, NULL, "JOINTS_0 has no bufferView: zeros"},
    {"draco/draco-testdata/bunny_gltf.drc", RTP_OK, 1, 34834, 69451, NULL, NULL},
    {"draco/draco-testdata/car.drc", RTP_OK, 1, 1856, 1744, NULL, NULL},
    {"draco/draco-testdata/cube_att.drc", RTP_OK, 1, 24, 12, NULL, NULL},
    {"draco/draco-testdata/cube_att.obj.edgebreaker.cl10.2.2.drc", RTP_OK, 1, 24, 12, NULL, NULL},
    {"draco/draco-testdata/cube_att.obj.edgebreaker.cl4.2.2.drc", RTP_OK, 1, 24, 12, NULL, NULL},
    {"draco/draco-testdata/cube_att.obj.sequential.cl3.2.2.drc", RTP_OK, 1, 24, 12, NULL, NULL},
    {"draco/draco-testdata/octagon_preserved.drc", RTP_OK, 1, 16, 6, NULL, NULL},
    {"draco/draco-testdata/pc_color.drc", RTP_ERR_UNSUPPORTED, 0, 0, 0, "no faces", "point cloud"},
    {"draco/draco-testdata/pc_kd_color.drc", RTP_ERR_UNSUPPORTED, 0, 0, 0, "no faces", "point cloud"},
    {"draco/draco-testdata/point_cloud_no_qp.drc", RTP_ERR_UNSUPPORTED, 0, 0, 0, "no faces", "point cloud"},
    {"draco/draco-testdata/test_nm.obj.edgebreaker.0.10.0.drc", RTP_OK, 1, 99, 170, NULL, NULL},
    {"draco/draco-testdata/test_nm.obj.edgebreaker.0.9.1.drc", RTP_OK, 1, 99, 170, NULL, NULL},
    {"draco/draco-testdata/test_nm.obj.edgebreaker.1.0.0.drc", RTP_OK, 1, 99, 170, NULL, NULL},
    {"draco/draco-testdata/test_nm.obj.edgebreaker.1.1.0.drc", RTP_OK, 1, 99, 170, NULL, NULL},
    {"draco/draco-testdata/test_nm.obj.edgebreaker.cl10.2.2.drc", RTP_OK, 1, 99, 170, NULL, NULL},
    {"draco/draco-testdata/test_nm.obj.edgebreaker.cl4.2.2.drc", RTP_OK, 1, 99, 170, NULL, NULL},
    {"draco/draco-testdata/test_nm.obj.sequential.0.10.0.drc", RTP_OK, 1, 97, 170, NULL, NULL},
    {"draco/draco-testdata/test_nm.obj.sequential.0.9.1.drc", RTP_OK, 1, 97, 170, NULL, NULL},
    {"draco/draco-testdata/test_nm.obj.sequential.1.0.0.drc", RTP_OK, 1, 97, 170, NULL, NULL},
    {"draco/draco-testdata/test_nm.obj.sequential.1.1.0.drc", RTP_OK, 1, 97, 170, NULL, NULL},
    {"draco/draco-testdata/test_nm.obj.sequential.cl3.2.2.drc", RTP_OK, 1, 97, 170, NULL, NULL},
    {"draco/draco-testdata/test_nm_quant.0.9.0.drc", RTP_OK, 1, 99, 170, NULL, NULL},
    /* hard cases */
    {"hard/SimpleSparseAccessor/glTF/SimpleSparseAccessor.gltf", RTP_OK, 1, 14, 12, NULL, "sparse positions"},
    {"hard/assimp-glTF2/BoxBadNormals.glb", RTP_OK, 1, 24, 12, NULL, "bad normals are renormalized"},
    {"hard/assimp-glTF2/BoxWithInfinites.glb", RTP_ERR_INVALID, 0, 0, 0, "POSITION: accessor 2: element 0 has a non-finite", NULL},
    {"hard/assimp-glTF2/RecursiveNodes.gltf", RTP_ERR_INVALID, 0, 0, 0, "cycle", NULL},
    {"hard/assimp-glTF2/DegeneratePrimitives/LineLoopFirstIndexOutOfRange.gltf", RTP_OK, 0, 0, 0, NULL, "lines skipped"},
    {"hard/assimp-glTF2/DegeneratePrimitives/LineLoopOneIndex.gltf", RTP_OK, 0, 0, 0, NULL, "lines skipped"},
    {"hard/assimp-glTF2/DegeneratePrimitives/LineStripOneIndex.gltf", RTP_OK, 0, 0, 0, NULL, "lines skipped"},
    {"hard/assimp-glTF2/DegeneratePrimitives/TriangleFanTwoIndices.gltf", RTP_OK, 0, 0, 0, NULL, "0 triangles, skipped"},
    {"hard/assimp-glTF2/DegeneratePrimitives/TriangleStripOneIndex.gltf", RTP_OK, 0, 0, 0, NULL, "0 triangles, skipped"},
    {"hard/assimp-glTF2/IndexOutOfRange/AllIndicesOutOfRange.gltf", RTP_ERR_INVALID, 0, 0, 0,
     "mesh 0 'Mesh' primitive 0: indices accessor 0: index 65535", NULL},
    {"hard/assimp-glTF2/IndexOutOfRange/IndexOutOfRange.gltf", RTP_ERR_INVALID, 0, 0, 0,
     "mesh 0 'Mesh' primitive 0: indices accessor 0: index 255", NULL},
    {"hard/draco-testdata/one_face_123_mirror.gltf", RTP_OK, 1, 3, 1, NULL, NULL},
    {"hard/glTF-Asset-Generator/Mesh_PrimitiveMode/Mesh_PrimitiveMode_00.gltf", RTP_OK, 0, 0, 0, NULL, "points"},
    {"hard/glTF-Asset-Generator/Mesh_PrimitiveMode/Mesh_PrimitiveMode_01.gltf", RTP_OK, 0, 0, 0, NULL, "lines"},
    {"hard/glTF-Asset-Generator/Mesh_PrimitiveMode/Mesh_PrimitiveMode_02.gltf", RTP_OK, 0, 0, 0, NULL, "lines"},
    {"hard/glTF-Asset-Generator/Mesh_PrimitiveMode/Mesh_PrimitiveMode_03.gltf", RTP_OK, 0, 0, 0, NULL, "lines"},
    {"hard/glTF-Asset-Generator/Mesh_PrimitiveMode/Mesh_PrimitiveMode_04.gltf", RTP_OK, 1, 4, 2, NULL, "strip"},
    {"hard/glTF-Asset-Generator/Mesh_PrimitiveMode/Mesh_PrimitiveMode_05.gltf", RTP_OK, 1, 4, 2, NULL, "fan"},
    {"hard/glTF-Asset-Generator/Mesh_PrimitiveMode/Mesh_PrimitiveMode_06.gltf", RTP_OK, 1, 6, 2, NULL, NULL},
    {"hard/glTF-Asset-Generator/Mesh_PrimitiveMode/Mesh_PrimitiveMode_07.gltf", RTP_OK, 0, 0, 0, NULL, "points"},
    {"hard/glTF-Asset-Generator/Mesh_PrimitiveMode/Mesh_PrimitiveMode_08.gltf", RTP_OK, 0, 0, 0, NULL, "lines"},
    {"hard/glTF-Asset-Generator/Mesh_PrimitiveMode/Mesh_PrimitiveMode_09.gltf", RTP_OK, 0, 0, 0, NULL, "lines"},
    {"hard/glTF-Asset-Generator/Mesh_PrimitiveMode/Mesh_PrimitiveMode_10.gltf", RTP_OK, 0, 0, 0, NULL, "lines"},
    {"hard/glTF-Asset-Generator/Mesh_PrimitiveMode/Mesh_PrimitiveMode_11.gltf", RTP_OK, 1, 4, 2, NULL, "indexed strip"},
    {"hard/glTF-Asset-Generator/Mesh_PrimitiveMode/Mesh_PrimitiveMode_12.gltf", RTP_OK, 1, 4, 2, NULL, "indexed fan"},
    {"hard/glTF-Asset-Generator/Mesh_PrimitiveMode/Mesh_PrimitiveMode_13.gltf", RTP_OK, 1, 4, 2, NULL, NULL},
    {"hard/glTF-Asset-Generator/Mesh_PrimitiveMode/Mesh_PrimitiveMode_14.gltf", RTP_OK, 1, 4, 2, NULL, NULL},
    {"hard/glTF-Asset-Generator/Mesh_PrimitiveMode/Mesh_PrimitiveMode_15.gltf", RTP_OK, 1, 4, 2, NULL, NULL},
    /* glTF-Validator files: their meshes are not referenced by any node
     * (validator: UNUSED_OBJECT), so the scene has no objects. */
    {"hard/glTF-Validator/accessor_data/get_elements_sparse.gltf", RTP_OK, 0, 0, 0, NULL, "no mesh"},
    {"hard/glTF-Validator/accessor_data/out_of_range_elements_float.gltf", RTP_OK, 0, 0, 0, NULL, "min/max not trusted"},
    {"hard/glTF-Validator/animation_data/invalid_input_values.gltf", RTP_ERR_INVALID, 0, 0, 0,
     "sampler input accessor 0: time -1 at key 0 is negative", NULL},
    /* Its input accessor has no bufferView: times are [0, 0]. */
    {"hard/glTF-Validator/animation_data/quaternion_non_unit_values.gltf", RTP_ERR_INVALID, 0, 0, 0,
     "is not greater than the previous", NULL},
    {"hard/glTF-Validator/mesh/morph_weights_wrong_count.gltf", RTP_OK, 0, 0, 0, NULL, "unused mesh"},
    {"hard/glTF-Validator/mesh/position_accessor_no_bounds.gltf", RTP_OK, 0, 0, 0, NULL, "unused mesh"},
    {"hard/glTF-Validator/mesh/primitive_incompatible_mode.gltf", RTP_OK, 0, 0, 0, NULL, "unused mesh"},
    {"hard/glTF-Validator/mesh_data/index_buffer_degenerate_triangle.gltf", RTP_OK, 0, 0, 0, NULL, "unused mesh"},
    {"hard/glTF-Validator/mesh_data/index_buffer_primitive_restart.gltf", RTP_OK, 0, 0, 0, NULL, "unused mesh"},
    {"hard/tinygltf/unassigned-skeleton.gltf", RTP_OK, 1, 10, 8, NULL, "skin without skeleton"},
    {"hard/tinygltf/zero-sized-bin-chunk-issue-440.glb", RTP_OK, 1, 3, 1, NULL, NULL},
};

static void test_shared_files(void **state)
{
    (void)state;
    if (!rtp_test_shared_data()) skip();
    int ran = 0;
    for (size_t i = 0; i < sizeof SHARED / sizeof *SHARED; i++) {
        const shared_case *c = &SHARED[i];
        const char *p = rtp_test_shared_file(c->rel);
        if (!p) {
            printf("  (absent) %s\n", c->rel);
            continue;
        }
        ran++;
        rtp_scene s;
        rtp_error err;
        rtp_import_options o = default_options();
        struct timespec t0, t1;
        clock_gettime(CLOCK_MONOTONIC, &t0);
        rtp_status st = import(p, &o, &s, &err);
        clock_gettime(CLOCK_MONOTONIC, &t1);
        double ms = (t1.tv_sec - t0.tv_sec) * 1e3 + (t1.tv_nsec - t0.tv_nsec) / 1e6;
        uint64_t nv = 0, nt = 0;
        for (uint32_t k = 0; k < s.object_count; k++) {
            nv += s.objects[k].vertex_count;
            nt += s.objects[k].triangle_count;
        }
        printf("  %-72s %-15s objs %u verts %llu tris %llu frames %u %.1f ms%s%s\n", c->rel, rtp_status_name(st),
               s.object_count, (unsigned long long)nv, (unsigned long long)nt, s.frame_count, ms, st ? ": " : "",
               st ? err.message : "");
        if (st != c->code) fail_msg("%s: status %s, want %s: %s", c->rel, rtp_status_name(st), rtp_status_name(c->code), err.message);
        if (st == RTP_OK) {
            assert_int_equal(s.object_count, c->objects);
            assert_int_equal(nv, c->vertices);
            assert_int_equal(nt, c->triangles);
            /* rtp_scene_validate already checked every coordinate is finite. */
            assert_int_equal(rtp_scene_classify(&s, 1e-5, &err), RTP_OK);
        } else {
            assert_non_null(strstr(err.message, p));
            if (c->needle && !strstr(err.message, c->needle))
                fail_msg("%s: message '%s' lacks '%s'", c->rel, err.message, c->needle);
        }
        rtp_scene_free(&s);
    }
    if (!ran) skip();
}

/* Classes of the shared animated files, computed from the sampled data. */
static void test_shared_classes(void **state)
{
    (void)state;
    static const struct {
        const char *rel, *object;
        rtp_class cls;
    } cases[] = {
        {"skinned/CesiumMan/glTF_Binary/CesiumMan.glb", "node1/Cesium_Man", RTP_CLASS_DEFORMING},
        {"skinned/simple_skin/simple_skin.gltf", "node0/mesh0", RTP_CLASS_DEFORMING},
        {"morph/AnimatedMorphCube/glTF/AnimatedMorphCube.gltf", "AnimatedMorphCube/Cube", RTP_CLASS_DEFORMING},
        {"rigid/AnimatedTriangle/AnimatedTriangle.gltf", "node0/mesh0", RTP_CLASS_RIGID},
        {"rigid/BoxAnimated/BoxAnimated.gltf", "node2/inner_box", RTP_CLASS_RIGID},
        {"rigid/InterpolationTest/glTF/InterpolationTest.gltf", "Cube/Cube", RTP_CLASS_RIGID},
        {"rigid/InterpolationTest/glTF/InterpolationTest.gltf", "Plane/Plane.001", RTP_CLASS_STATIC},
    };
    int ran = 0;
    for (size_t i = 0; i < sizeof cases / sizeof *cases; i++) {
        const char *p = rtp_test_shared_file(cases[i].rel);
        if (!p) continue;
        ran++;
        rtp_scene s;
        rtp_error err;
        rtp_import_options o = default_options();
        assert_int_equal(import(p, &o, &s, &err), RTP_OK);
        assert_int_equal(rtp_scene_classify(&s, 1e-5, &err), RTP_OK);
        const rtp_object *ob = find_object(&s, cases[i].object);
        if (ob->cls != cases[i].cls)
            fail_msg("%s: %s is %s, want %s", cases[i].rel, cases[i].object, rtp_class_name(ob->cls),
                     rtp_class_name(cases[i].cls));
        rtp_scene_free(&s);
    }
    if (!ran) skip();
}

/* Every animation of InterpolationTest selects by name and samples finite. */
static void test_shared_interpolation_names(void **state)
{
    (void)state;
    const char *p = rtp_test_shared_file("rigid/InterpolationTest/glTF/InterpolationTest.gltf");
    if (!p) skip();
    char path[4096];
    snprintf(path, sizeof path, "%s", p);
    const char *names[] = {"Step Scale", "Linear Scale", "CubicSpline Scale", "Step Rotation", "CubicSpline Rotation",
                           "Linear Rotation", "Step Translation", "CubicSpline Translation", "Linear Translation"};
    for (int i = 0; i < 9; i++) {
        rtp_scene s;
        rtp_error err;
        rtp_import_options o = default_options();
        o.animation = names[i];
        rtp_status st = import(path, &o, &s, &err);
        if (st) fail_msg("%s: %s", names[i], err.message);
        assert_true(s.frame_count > 1);
        assert_int_equal(rtp_scene_classify(&s, 1e-5, &err), RTP_OK);
        int rigid = 0;
        for (uint32_t k = 0; k < s.object_count; k++) rigid += s.objects[k].cls == RTP_CLASS_RIGID;
        assert_int_equal(rigid, 1);
        rtp_scene_free(&s);
    }
}

/* Box.glb against Box_Draco.glb: Draco reorders vertices, so each vertex must
 * have a counterpart in the other within the quantization step. The glTF
 * extension does not record the bits; Draco's default for positions is 11
 * (glTF-Pipeline / gltf-transform default 11-14), so the bound is the bounding
 * box's extent / (2^11 - 1) per axis, with slack for one rounding. */
static void test_draco_vs_plain(void **state)
{
    (void)state;
    const char *a = rtp_test_shared_file("draco/Box_Draco/Box.glb");
    const char *b = rtp_test_shared_file("draco/Box_Draco/Box_Draco.glb");
    if (!a || !b) skip();
    char pa[4096], pb[4096];
    snprintf(pa, sizeof pa, "%s", a);
    snprintf(pb, sizeof pb, "%s", b);
    rtp_scene sa, sb;
    rtp_error err;
    rtp_import_options o = default_options();
    assert_int_equal(import(pa, &o, &sa, &err), RTP_OK);
    assert_int_equal(import(pb, &o, &sb, &err), RTP_OK);
    assert_int_equal(sa.object_count, 1);
    assert_int_equal(sb.object_count, 1);
    const rtp_object *x = &sa.objects[0], *y = &sb.objects[0];
    assert_int_equal(x->vertex_count, y->vertex_count);
    assert_int_equal(x->triangle_count, y->triangle_count);
    float lo[3], hi[3];
    assert_true(rtp_scene_bounds(&sa, lo, hi));
    double step = 0;
    for (int k = 0; k < 3; k++) step = fmax(step, (hi[k] - lo[k]) / ((1 << 11) - 1));
    double worst = 0;
    for (int dir = 0; dir < 2; dir++) {
        const rtp_object *u = dir ? y : x, *v = dir ? x : y;
        for (uint32_t i = 0; i < u->vertex_count; i++) {
            double best = INFINITY;
            for (uint32_t j = 0; j < v->vertex_count; j++) {
                double d = 0;
                for (int k = 0; k < 3; k++) d = fmax(d, fabs((double)u->positions[i * 3 + k] - v->positions[j * 3 + k]));
                best = fmin(best, d);
            }
            worst = fmax(worst, best);
        }
    }
    printf("  Box vs Box_Draco: largest vertex distance %.3g (bound %.3g)\n", worst, step);
    assert_true(worst <= step);
    rtp_scene_free(&sa);
    rtp_scene_free(&sb);
}

/* Hostile-input sweep (ufbx style): a small skinned .glb and a morph .gltf
 * truncated at every length and with every byte patched must import or fail
 * with a message naming the file; never crash (run under ASan/UBSan). */
static void sweep(const char *src, const char *dst_name)
{
    FILE *fp = fopen(src, "rb");
    assert_non_null(fp);
    uint8_t data[65536];
    size_t n = fread(data, 1, sizeof data, fp);
    fclose(fp);
    assert_true(n > 0 && n < sizeof data);
    char dst[4096];
    snprintf(dst, sizeof dst, "%s", tmp_file(dst_name));
    uint8_t copy[65536];
    uint32_t ok = 0, failed = 0;
    for (size_t len = 0; len <= n; len += (len < 64 ? 1 : 7)) {
        assert_int_equal(rtp_test_write(dst, data, len), 0);
        rtp_scene s;
        rtp_error err;
        rtp_import_options o = default_options();
        rtp_status st = import(dst, &o, &s, &err);
        if (st) {
            failed++;
            assert_non_null(strstr(err.message, dst));
        } else
            ok++;
        rtp_scene_free(&s);
    }
    static const uint8_t patches[] = {0x00, 0xff, '9', '-'};
    for (size_t i = 0; i < n; i++)
        for (size_t k = 0; k < sizeof patches; k++) {
            memcpy(copy, data, n);
            if (copy[i] == patches[k]) continue;
            copy[i] = patches[k];
            assert_int_equal(rtp_test_write(dst, copy, n), 0);
            rtp_scene s;
            rtp_error err;
            rtp_import_options o = default_options();
            rtp_status st = import(dst, &o, &s, &err);
            if (st) {
                failed++;
                if (!strstr(err.message, dst)) fail_msg("byte %zu = 0x%02x: message '%s' lacks the file", i, patches[k], err.message);
            } else
                ok++;
            rtp_scene_free(&s);
        }
    printf("  sweep %s: %u imported, %u failed cleanly\n", dst_name, ok, failed);
}

static void test_hostile_sweep(void **state)
{
    (void)state;
    rtp_gltf_test_params prm = {3, 1, 0};
    char a[4096], b[4096];
    snprintf(a, sizeof a, "%s", tmp_file("sweep_src.glb"));
    write_asset(a, RTP_GLTF_TEST_SKINNED_CYLINDER, &prm);
    snprintf(b, sizeof b, "%s", tmp_file("sweep_src.gltf"));
    write_asset(b, RTP_GLTF_TEST_MORPH_CUBE, NULL);
    sweep(a, "sweep.glb");
    sweep(b, "sweep.gltf");
    const char *d = rtp_test_shared_file("draco/Box_Draco/Box_Draco.glb");
    if (d) {
        snprintf(a, sizeof a, "%s", d);
        sweep(a, "sweep_draco.glb");
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_box_linear),
        cmocka_unit_test(test_box_step),
        cmocka_unit_test(test_box_cubic),
        cmocka_unit_test(test_mirror_winding),
        cmocka_unit_test(test_skinned_cylinder),
        cmocka_unit_test(test_morph_cube),
        cmocka_unit_test(test_options),
        cmocka_unit_test(test_accessor_rules),
        cmocka_unit_test(test_malformed),
        cmocka_unit_test(test_external_buffer),
        cmocka_unit_test(test_shared_files),
        cmocka_unit_test(test_shared_classes),
        cmocka_unit_test(test_shared_interpolation_names),
        cmocka_unit_test(test_draco_vs_plain),
        cmocka_unit_test(test_hostile_sweep),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
