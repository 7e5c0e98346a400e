/* test_import_simple.c - OBJ sequences, PLY, PC2/MDD caches, the OBJ/PC2
 * writers, input expansion, and classification of imported data. */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include "testutil.h"

#include "rtp_file.h"
#include "rtp_import.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>


static char g_dir[4096];

static const char *tpath(const char *name) { return rtp_test_join(g_dir, name); }
static const char *write_text(const char *name, const char *text) { return rtp_test_write_text(g_dir, name, text); }

static rtp_status import_obj(const char *path, rtp_scene *s, rtp_error *e)
{
    rtp_scene_init(s);
    memset(e, 0, sizeof *e);
    return rtp_import_obj_sequence(&path, 1, NULL, s, e);
}

static void expect_fail(rtp_status st, const rtp_error *e, rtp_status code, const char *a, const char *b)
{
    if (st != code || e->code != code || (a && !strstr(e->message, a)) || (b && !strstr(e->message, b)))
        print_error("status %d (want %d), message '%s', want '%s' and '%s'\n", st, code, e->message, a ? a : "",
                    b ? b : "");
    assert_int_equal(st, code);
    assert_int_equal(e->code, code);
    if (a) assert_non_null(strstr(e->message, a));
    if (b) assert_non_null(strstr(e->message, b));
}

static void expect_tris(const rtp_object *o, const uint32_t *want, uint32_t nt)
{
    assert_int_equal(o->triangle_count, nt);
    for (uint32_t i = 0; i < nt * 3; i++) {
        if (o->indices[i] != want[i]) print_error("index %u: %u, want %u\n", i, o->indices[i], want[i]);
        assert_int_equal(o->indices[i], want[i]);
    }
}

static void expect_pos(const float *p, float x, float y, float z)
{
    assert_true(p[0] == x && p[1] == y && p[2] == z);
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}

/* ---- input expansion --------------------------------------------------- */

static void test_expand_inputs(void **state)
{
    (void)state;
    rtp_error e;
    char **v;
    uint32_t n;
    /* Pattern starting at 1 (no frame 0), stops at the first gap. */
    write_text("pa_0001.obj", "");
    write_text("pa_0002.obj", "");
    write_text("pa_0003.obj", "");
    write_text("pa_0005.obj", "");
    memset(&e, 0, sizeof e);
    assert_int_equal(rtp_expand_inputs(tpath("pa_%04d.obj"), &v, &n, &e), RTP_OK);
    assert_int_equal(n, 3);
    assert_string_equal(v[0], tpath("pa_0001.obj"));
    assert_string_equal(v[2], tpath("pa_0003.obj"));
    rtp_free_paths(v, n);
    /* Pattern starting at 0, unpadded, frame 10 after 9 (numeric order). */
    for (int i = 0; i <= 10; i++) {
        char name[64];
        snprintf(name, sizeof name, "pb_%d.obj", i);
        write_text(name, "");
    }
    assert_int_equal(rtp_expand_inputs(tpath("pb_%d.obj"), &v, &n, &e), RTP_OK);
    assert_int_equal(n, 11);
    assert_string_equal(v[0], tpath("pb_0.obj"));
    assert_string_equal(v[9], tpath("pb_9.obj"));
    assert_string_equal(v[10], tpath("pb_10.obj"));
    rtp_free_paths(v, n);
    /* Glob: natural order, so pb_9 sorts before pb_10. */
    assert_int_equal(rtp_expand_inputs(tpath("pb_*.obj"), &v, &n, &e), RTP_OK);
    assert_int_equal(n, 11);
    assert_string_equal(v[1], tpath("pb_1.obj"));
    assert_string_equal(v[2], tpath("pb_2.obj"));
    assert_string_equal(v[10], tpath("pb_10.obj"));
    rtp_free_paths(v, n);
    /* "%%" is a literal percent. */
    write_text("pc%_1.obj", "");
    assert_int_equal(rtp_expand_inputs(tpath("pc%%_%d.obj"), &v, &n, &e), RTP_OK);
    assert_int_equal(n, 1);
    assert_string_equal(v[0], tpath("pc%_1.obj"));
    rtp_free_paths(v, n);
    /* A plain path expands to itself even when missing. */
    assert_int_equal(rtp_expand_inputs(tpath("missing.obj"), &v, &n, &e), RTP_OK);
    assert_int_equal(n, 1);
    assert_string_equal(v[0], tpath("missing.obj"));
    rtp_free_paths(v, n);
    /* Patterns and globs that match nothing are I/O errors naming them. */
    memset(&e, 0, sizeof e);
    expect_fail(rtp_expand_inputs(tpath("none_%03d.obj"), &v, &n, &e), &e, RTP_ERR_IO, "none_%03d.obj", NULL);
    memset(&e, 0, sizeof e);
    expect_fail(rtp_expand_inputs(tpath("none_*.obj"), &v, &n, &e), &e, RTP_ERR_IO, "none_*.obj", NULL);
}

/* ---- OBJ --------------------------------------------------------------- */

static void test_obj_index_forms(void **state)
{
    (void)state;
    const char *p = write_text("forms.obj",
                               "# every index form\n"
                               "v 0 0 0\n"
                               "v 1 0 0\n"
                               "v 0 1 0\n"
                               "v 0 0 1\n"
                               "vt 0 0\n"
                               "vt 1 0\n"
                               "vn 0 0 1\n"
                               "vn 1 0 0\n"
                               "f 1 2 3\n"
                               "f 1/1 2/2 4/1\n"
                               "f 1//1 3//1 4//2\n"
                               "f 2/1/1 3/2/1 4/2/2\n"
                               "f -4 -3 -1\n"
                               "f -3/-1/-2 -2//-1 -1\n"
                               "v 2 0 0\n"
                               "v 0 2 0\n"
                               "v 0 0 2\n"
                               "f -3 -2 -1\n"
                               "f +1 2 3\n");
    rtp_scene s;
    rtp_error e;
    assert_int_equal(import_obj(p, &s, &e), RTP_OK);
    assert_int_equal(s.frame_count, 1);
    assert_int_equal(s.object_count, 1);
    const rtp_object *o = &s.objects[0];
    assert_string_equal(o->name, "forms");
    assert_null(o->frames);
    assert_null(o->normals); /* some corners have no normal */
    assert_int_equal(o->vertex_count, 7);
    static const uint32_t want[] = {0, 1, 2, 0, 1, 3, 0, 2, 3, 1, 2, 3, 0, 1, 3, 1, 2, 3, 4, 5, 6, 0, 1, 2};
    expect_tris(o, want, 8);
    expect_pos(o->positions + 3 * 3, 0, 0, 1);
    expect_pos(o->positions + 6 * 3, 0, 0, 2);
    rtp_scene_free(&s);
}

static void test_obj_polygons(void **state)
{
    (void)state;
    const char *p = write_text("poly.obj",
                               "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
                               "v 2 0 0\nv 3 0 0\nv 3 1 0\nv 2.5 2 0\nv 2 1 0\n"
                               "f 1 2 3 4\n"
                               "f 5/1 6/1 7/1 8/1 9/1\n");
    rtp_scene s;
    rtp_error e;
    assert_int_equal(import_obj(p, &s, &e), RTP_OK);
    assert_int_equal(s.object_count, 1);
    static const uint32_t want[] = {0, 1, 2, 0, 2, 3, 4, 5, 6, 4, 6, 7, 4, 7, 8};
    expect_tris(&s.objects[0], want, 5);
    assert_int_equal(s.objects[0].vertex_count, 9);
    expect_pos(s.objects[0].positions + 7 * 3, 2.5f, 2, 0);
    rtp_scene_free(&s);
}

static void test_obj_objects_and_lexing(void **state)
{
    (void)state;
    const char *p = write_text("split_07.obj",
                               "mtllib x.mtl\r\n"
                               "v 0 0 0\r\n"
                               "v 1 0 0 1.0\r\n"          /* w ignored */
                               "v 0 1 0 0.5 0.5 0.5\r\n"  /* colours ignored */
                               "v 0 0 \\\r\n 1\r\n"       /* continuation */
                               "v 5 5 5 # trailing comment\r\n"
                               "\tf 1 2 3\r\n"            /* before any o */
                               "o Alpha\r\n"
                               "usemtl m\r\n"
                               "s 1\r\n"
                               "f 4 3 2\r\n"
                               "o Empty\r\n"
                               "o Beta Gamma  \r\n"
                               "g grp\r\n"
                               "f 5 1 4\r\n"
                               "l 1 2\r\n"
                               "p 1\r\n"
                               "vt 0 0\r\n"
                               "cstype bezier\r\n"
                               "curv 0 1 1 2\r\n");
    rtp_scene s;
    rtp_error e;
    assert_int_equal(import_obj(p, &s, &e), RTP_OK);
    assert_int_equal(s.object_count, 3);
    assert_string_equal(s.objects[0].name, "split");
    assert_string_equal(s.objects[1].name, "Alpha");
    assert_string_equal(s.objects[2].name, "Beta Gamma");
    /* Compact vertex arrays in first-use order. */
    const rtp_object *a = &s.objects[1];
    assert_int_equal(a->vertex_count, 3);
    static const uint32_t t012[] = {0, 1, 2};
    expect_tris(a, t012, 1);
    expect_pos(a->positions + 0, 0, 0, 1);
    expect_pos(a->positions + 3, 0, 1, 0);
    expect_pos(a->positions + 6, 1, 0, 0);
    const rtp_object *b = &s.objects[2];
    assert_int_equal(b->vertex_count, 3);
    expect_tris(b, t012, 1);
    expect_pos(b->positions + 0, 5, 5, 5);
    expect_pos(b->positions + 3, 0, 0, 0);
    expect_pos(b->positions + 6, 0, 0, 1);
    rtp_scene_free(&s);
}

static void test_obj_normals(void **state)
{
    (void)state;
    const char *p = write_text("normals.obj",
                               "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n"
                               "vn 0 0 1\nvn 0 1 0\n"
                               "o Good\nf 1//1 2//1 3//1\nf 1/1/1 3//1 4//1\n"
                               "o Conflict\nf 1//1 2//1 3//1\nf 1//2 3//1 4//1\n"
                               "o Partial\nf 1//1 2//1 3\n");
    rtp_scene s;
    rtp_error e;
    assert_int_equal(import_obj(p, &s, &e), RTP_OK);
    assert_int_equal(s.object_count, 3);
    assert_non_null(s.objects[0].normals);
    assert_int_equal(s.objects[0].vertex_count, 4);
    for (int i = 0; i < 4; i++) expect_pos(s.objects[0].normals + 3 * i, 0, 0, 1);
    assert_null(s.objects[1].normals);
    assert_null(s.objects[2].normals);
    memset(&e, 0, sizeof e);
    assert_int_equal(rtp_scene_validate(&s, &e), RTP_OK);
    rtp_scene_free(&s);
}

typedef struct bad_case {
    const char *text;
    const char *where; /* ":LINE:" */
    const char *what;
} bad_case;

static void test_obj_malformed(void **state)
{
    (void)state;
    static const char tri[] = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";
    static const bad_case cases[] = {
        {"v 1 2\nf 1 1 1\n", ":1:", "missing coordinate"},
        {"v 1 2 x\n", ":1:", "malformed number"},
        {"v 1 2 3x\n", ":1:", "malformed number"},
        {"TRIf 1 2 0\n", ":4:", "index 0"},
        {"TRIf 1 2 4\n", ":4:", "vertex index 4 out of range"},
        {"TRIf 1 2 3\nf 1 2 99\nf 1 2 3\n", ":5:", "out of range"},
        {"TRIf -4 1 2\n", ":4:", "out of range"},
        {"v 0 0 0\n\n# c\nv nan 0 0\n", ":4:", "non-finite"},
        {"v inf 0 0\n", ":1:", "non-finite"},
        {"v 1e39 0 0\n", ":1:", "non-finite"},
        {"TRIf 1 2\n", ":4:", "fewer than 3"},
        {"TRIf 1/x 2 3\n", ":4:", "texture index"},
        {"TRIf 1 2 3abc\n", ":4:", "malformed face index"},
        {"TRIf 99999999999999999999 1 2\n", ":4:", "malformed face index"},
        {"TRIvn 0 0 1\nf 1//0 2//1 3//1\n", ":5:", "normal index 0"},
        {"TRIvn 0 0 1\nf 1//2 2//1 3//1\n", ":5:", "normal index 2 out of range"},
        {"v 0 0 \\\n0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", ":5:", "out of range"},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        char text[512];
        const char *src = cases[i].text;
        if (strncmp(src, "TRI", 3) == 0) snprintf(text, sizeof text, "%s%s", tri, src + 3);
        else snprintf(text, sizeof text, "%s", src);
        const char *p = write_text("bad.obj", text);
        rtp_scene s;
        rtp_error e;
        rtp_status st = import_obj(p, &s, &e);
        char where[64];
        snprintf(where, sizeof where, "bad.obj%s", cases[i].where);
        if (st != RTP_ERR_INVALID || !strstr(e.message, where)) print_error("case %zu: %s\n", i, e.message);
        expect_fail(st, &e, RTP_ERR_INVALID, where, cases[i].what);
        rtp_scene_free(&s);
    }
    /* A missing file is an I/O error naming it. */
    rtp_scene s;
    rtp_error e;
    expect_fail(import_obj(tpath("nope.obj"), &s, &e), &e, RTP_ERR_IO, "nope.obj", NULL);
    rtp_scene_free(&s);
}

static void test_import_files_refuses_nonfinite(void **state)
{
    (void)state;
    /* Through the public dispatcher (expansion, reader, validation). */
    const char *p = write_text("nan_1.obj", "v 0 0 0\nv 1 0 0\nv 0 -nan 0\nf 1 2 3\n");
    rtp_scene s;
    rtp_error e;
    rtp_scene_init(&s);
    memset(&e, 0, sizeof e);
    expect_fail(rtp_import_files(&p, 1, NULL, &s, &e), &e, RTP_ERR_INVALID, "nan_1.obj:3:", "non-finite");
    rtp_scene_free(&s);
    /* A valid file through the same path gets its source set. */
    p = write_text("ok_1.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
    rtp_scene_init(&s);
    memset(&e, 0, sizeof e);
    assert_int_equal(rtp_import_files(&p, 1, NULL, &s, &e), RTP_OK);
    assert_non_null(s.source);
    assert_int_equal(s.objects[0].triangle_count, 1);
    rtp_scene_free(&s);
}

/* A unit cube: 8 vertices, 12 triangles, as OBJ text with the vertices of
 * frame f transformed by fn. */
typedef void (*xform_fn)(int f, int vi, float p[3]);

static void cube_text(char *out, size_t cap, const char *oname, int f, xform_fn fn, int normals, int alt_faces)
{
    static const float c[8][3] = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}, {0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}};
    static const int quads[6][4] = {{1, 4, 3, 2}, {5, 6, 7, 8}, {1, 2, 6, 5}, {2, 3, 7, 6}, {3, 4, 8, 7}, {4, 1, 5, 8}};
    size_t n = strlen(out);
    n += (size_t)snprintf(out + n, cap - n, "o %s\n", oname);
    for (int i = 0; i < 8; i++) {
        float p[3] = {c[i][0], c[i][1], c[i][2]};
        if (fn) fn(f, i, p);
        n += (size_t)snprintf(out + n, cap - n, "v %.9g %.9g %.9g\n", p[0], p[1], p[2]);
    }
    if (normals)
        for (int i = 0; i < 8; i++)
            n += (size_t)snprintf(out + n, cap - n, "vn %.9g %.9g %.9g\n", c[i][0] - 0.5f, c[i][1] - 0.5f,
                                  c[i][2] - 0.5f);
    for (int q = 0; q < 6; q++) {
        const int *v = quads[q];
        if (alt_faces && q == 0) {
            /* Same quad, split along the other diagonal. */
            n += (size_t)snprintf(out + n, cap - n, "f -%d -%d -%d\nf -%d -%d -%d\n", 9 - v[1], 9 - v[2], 9 - v[3],
                                  9 - v[1], 9 - v[3], 9 - v[0]);
            continue;
        }
        if (normals)
            n += (size_t)snprintf(out + n, cap - n, "f %d//%d %d//%d %d//%d %d//%d\n", -(9 - v[0]), -(9 - v[0]),
                                  -(9 - v[1]), -(9 - v[1]), -(9 - v[2]), -(9 - v[2]), -(9 - v[3]), -(9 - v[3]));
        else
            n += (size_t)snprintf(out + n, cap - n, "f %d %d %d %d\n", -(9 - v[0]), -(9 - v[1]), -(9 - v[2]),
                                  -(9 - v[3]));
    }
}

static void wobble(int f, int vi, float p[3])
{
    p[0] += 0.0137f * (float)f * (float)(vi + 1);
    p[1] -= 0.291f * (float)(f * f) / 7.0f;
    p[2] = p[2] * 1.1f + (float)vi * 1e-3f;
}

static rtp_status import_pattern(const char *pattern, const rtp_import_options *opt, rtp_scene *s, rtp_error *e)
{
    char **v;
    uint32_t n;
    rtp_scene_init(s);
    memset(e, 0, sizeof *e);
    rtp_status st = rtp_expand_inputs(pattern, &v, &n, e);
    if (st) return st;
    st = rtp_import_obj_sequence((const char *const *)v, n, opt, s, e);
    rtp_free_paths(v, n);
    return st;
}

static void test_obj_sequence_roundtrip(void **state)
{
    (void)state;
    static char text[8192];
    for (int f = 0; f < 3; f++) {
        text[0] = 0;
        cube_text(text, sizeof text, "Cube", f, wobble, 1, 0);
        cube_text(text, sizeof text, "Plain", f, NULL, 0, 0);
        char name[64];
        snprintf(name, sizeof name, "seq_%04d.obj", f + 1);
        write_text(name, text);
    }
    rtp_import_options opt;
    memset(&opt, 0, sizeof opt);
    opt.fps = 24;
    rtp_scene s;
    rtp_error e;
    assert_int_equal(import_pattern(tpath("seq_%04d.obj"), &opt, &s, &e), RTP_OK);
    assert_int_equal(s.frame_count, 3);
    assert_true(s.seconds_per_frame == 1.0 / 24);
    assert_int_equal(s.object_count, 2);
    const rtp_object *o = &s.objects[0];
    assert_string_equal(o->name, "Cube");
    assert_null(o->frames);
    assert_int_equal(o->vertex_count, 8);
    assert_int_equal(o->triangle_count, 12);
    assert_non_null(o->normals);
    assert_null(s.objects[1].normals);
    /* Frame 2 vertex 3 holds exactly what wobble computes. */
    float want[3] = {0, 1, 0};
    wobble(2, 3, want);
    /* Vertex order is first use: quad 1 4 3 2 first, so local 0..3 = global 0,3,2,1. */
    expect_pos(rtp_object_frame(&s, o, 2) + 1 * 3, want[0], want[1], want[2]);

    /* Write every frame, read them back: bit-identical. */
    for (uint32_t f = 0; f < 3; f++) {
        char name[64];
        snprintf(name, sizeof name, "rt_%u.obj", f);
        memset(&e, 0, sizeof e);
        assert_int_equal(rtp_write_obj_frame(tpath(name), &s, f, &e), RTP_OK);
    }
    memset(&e, 0, sizeof e);
    expect_fail(rtp_write_obj_frame(tpath("rt_9.obj"), &s, 9, &e), &e, RTP_ERR_USAGE, "frame 9", NULL);
    rtp_scene r;
    assert_int_equal(import_pattern(tpath("rt_%d.obj"), &opt, &r, &e), RTP_OK);
    assert_int_equal(r.frame_count, 3);
    assert_int_equal(r.object_count, 2);
    for (uint32_t i = 0; i < 2; i++) {
        const rtp_object *a = &s.objects[i], *b = &r.objects[i];
        assert_string_equal(a->name, b->name);
        assert_int_equal(a->vertex_count, b->vertex_count);
        assert_int_equal(a->triangle_count, b->triangle_count);
        assert_memory_equal(a->indices, b->indices, a->triangle_count * 3 * sizeof(uint32_t));
        assert_memory_equal(a->positions, b->positions, 3 * a->vertex_count * 3 * sizeof(float));
        assert_int_equal(a->normals != NULL, b->normals != NULL);
        if (a->normals) assert_memory_equal(a->normals, b->normals, 3 * a->vertex_count * 3 * sizeof(float));
    }
    rtp_scene_free(&r);
    rtp_scene_free(&s);
}

static void test_obj_topology_change(void **state)
{
    (void)state;
    static char text[8192];
    for (int f = 0; f < 3; f++) {
        text[0] = 0;
        cube_text(text, sizeof text, "Changing", f, NULL, 0, f == 1);
        cube_text(text, sizeof text, "Fixed", f, NULL, 0, 0);
        char name[64];
        snprintf(name, sizeof name, "topo_%d.obj", f);
        write_text(name, text);
    }
    rtp_scene s;
    rtp_error e;
    assert_int_equal(import_pattern(tpath("topo_%d.obj"), NULL, &s, &e), RTP_OK);
    assert_int_equal(s.frame_count, 3);
    assert_int_equal(s.object_count, 2);
    assert_non_null(s.objects[0].frames);
    assert_null(s.objects[0].positions);
    assert_null(s.objects[1].frames);
    assert_int_equal(s.objects[0].frames[1].triangle_count, 12);
    assert_int_equal(s.objects[0].frames[1].vertex_count, 8);
    memset(&e, 0, sizeof e);
    assert_int_equal(rtp_scene_validate(&s, &e), RTP_OK);
    /* Writers: OBJ uses the frame's own mesh; PC2 refuses. */
    memset(&e, 0, sizeof e);
    assert_int_equal(rtp_write_obj_frame(tpath("topo_out.obj"), &s, 1, &e), RTP_OK);
    memset(&e, 0, sizeof e);
    expect_fail(rtp_write_pc2(tpath("topo.pc2"), &s, &e), &e, RTP_ERR_UNSUPPORTED, "Changing", NULL);
    assert_int_equal(rtp_scene_classify(&s, 0, &e), RTP_OK);
    assert_int_equal(s.objects[0].cls, RTP_CLASS_TOPOLOGY);
    assert_int_equal(s.objects[1].cls, RTP_CLASS_STATIC);
    rtp_scene_free(&s);
    rtp_scene r;
    assert_int_equal(import_obj(tpath("topo_out.obj"), &r, &e), RTP_OK);
    assert_int_equal(r.object_count, 2);
    assert_int_equal(r.objects[0].triangle_count, 12);
    rtp_scene_free(&r);

    /* The object list changes (frame 1 lacks "B"): one merged object. */
    for (int f = 0; f < 2; f++) {
        text[0] = 0;
        cube_text(text, sizeof text, "A", f, NULL, 0, 0);
        if (f == 0) cube_text(text, sizeof text, "B", f, NULL, 0, 0);
        char name[64];
        snprintf(name, sizeof name, "list_%d.obj", f);
        write_text(name, text);
    }
    assert_int_equal(import_pattern(tpath("list_%d.obj"), NULL, &s, &e), RTP_OK);
    assert_int_equal(s.object_count, 1);
    assert_string_equal(s.objects[0].name, "list");
    assert_non_null(s.objects[0].frames);
    assert_int_equal(s.objects[0].frames[0].vertex_count, 16);
    assert_int_equal(s.objects[0].frames[0].triangle_count, 24);
    assert_int_equal(s.objects[0].frames[1].vertex_count, 8);
    assert_int_equal(s.objects[0].frames[0].indices[12 * 3], 8); /* B's first index, offset by A's 8 vertices */
    assert_true(s.warning_count >= 1);
    memset(&e, 0, sizeof e);
    assert_int_equal(rtp_scene_validate(&s, &e), RTP_OK);
    assert_int_equal(rtp_scene_classify(&s, 0, &e), RTP_OK);
    assert_int_equal(s.objects[0].cls, RTP_CLASS_TOPOLOGY);
    rtp_scene_free(&s);
}

/* Exact rotation by 90 degrees about z per frame plus a translation. */
static void rigid_motion(int f, int vi, float p[3])
{
    (void)vi;
    for (int k = 0; k < f % 4; k++) {
        float x = p[0];
        p[0] = -p[1];
        p[1] = x;
    }
    p[0] += 1.0f * (float)f;
    p[1] += 2.0f * (float)f;
    p[2] += 0.5f * (float)f;
}

static void dent(int f, int vi, float p[3])
{
    if (vi == 6) p[2] += 0.25f * (float)f;
}

static void test_obj_classification(void **state)
{
    (void)state;
    static char text[16384];
    for (int f = 0; f < 4; f++) {
        text[0] = 0;
        cube_text(text, sizeof text, "Static", f, NULL, 0, 0);
        cube_text(text, sizeof text, "Rigid", f, rigid_motion, 0, 0);
        cube_text(text, sizeof text, "Deforming", f, dent, 0, 0);
        cube_text(text, sizeof text, "Topology", f, NULL, 0, f == 3);
        char name[64];
        snprintf(name, sizeof name, "cls_%02d.obj", f);
        write_text(name, text);
    }
    rtp_scene s;
    rtp_error e;
    assert_int_equal(import_pattern(tpath("cls_%02d.obj"), NULL, &s, &e), RTP_OK);
    assert_int_equal(s.frame_count, 4);
    assert_int_equal(s.object_count, 4);
    assert_int_equal(rtp_scene_classify(&s, 1e-5, &e), RTP_OK);
    assert_int_equal(s.objects[0].cls, RTP_CLASS_STATIC);
    assert_int_equal(s.objects[1].cls, RTP_CLASS_RIGID);
    assert_int_equal(s.objects[2].cls, RTP_CLASS_DEFORMING);
    assert_int_equal(s.objects[3].cls, RTP_CLASS_TOPOLOGY);
    /* The rigid transforms reproduce every frame. */
    const rtp_object *o = &s.objects[1];
    assert_non_null(o->transforms);
    for (uint32_t f = 0; f < s.frame_count; f++)
        for (uint32_t v = 0; v < o->vertex_count; v++) {
            float q[3];
            rtp_xform_point(o->transforms + f * 12, o->positions + v * 3, q);
            const float *want = rtp_object_frame(&s, o, f) + v * 3;
            for (int k = 0; k < 3; k++) assert_true(fabs((double)q[k] - want[k]) <= 1e-5);
        }
    assert_true(o->fit_error <= 1e-5);
    /* Tolerance 0: the static cube stays static (bit-exact frames). */
    assert_int_equal(rtp_scene_classify(&s, 0, &e), RTP_OK);
    assert_int_equal(s.objects[0].cls, RTP_CLASS_STATIC);
    assert_int_equal(s.objects[2].cls, RTP_CLASS_DEFORMING);
    rtp_scene_free(&s);
}

/* Large file: parse speed. 1M triangles with RTPACK_BENCH set, else 200k. */
static void test_obj_speed(void **state)
{
    (void)state;
    int big = getenv("RTPACK_BENCH") != NULL;
    int n = big ? 708 : 317; /* (n-1)^2 * 2 triangles */
    const char *p = tpath("big.obj");
    FILE *fp = fopen(p, "wb");
    assert_non_null(fp);
    for (int y = 0; y < n; y++)
        for (int x = 0; x < n; x++)
            fprintf(fp, "v %.6f %.6f %.6f\n", x * 0.013, y * 0.017, sin(x * 0.1) * cos(y * 0.1));
    for (int y = 0; y + 1 < n; y++)
        for (int x = 0; x + 1 < n; x++) {
            int a = y * n + x + 1, b = a + 1, c = a + n + 1, d = a + n;
            fprintf(fp, "f %d %d %d\nf %d %d %d\n", a, b, c, a, c, d);
        }
    long bytes = ftell(fp);
    fclose(fp);
    rtp_scene s;
    rtp_error e;
    double t0 = now_s();
    assert_int_equal(import_obj(p, &s, &e), RTP_OK);
    double dt = now_s() - t0;
    assert_int_equal(s.objects[0].triangle_count, (uint32_t)((n - 1) * (n - 1) * 2));
    assert_int_equal(s.objects[0].vertex_count, (uint32_t)(n * n));
    print_message("OBJ: %u triangles, %.1f MB in %.3f s: %.1f MB/s, %.2f M tris/s\n", s.objects[0].triangle_count,
                  bytes / 1e6, dt, bytes / 1e6 / dt, s.objects[0].triangle_count / 1e6 / dt);
    rtp_scene_free(&s);
    remove(p);
}

/* ---- PLY --------------------------------------------------------------- */

enum { PA, PLE, PBE };

typedef struct bbuf {
    uint8_t *d;
    size_t n, cap;
} bbuf;

static void bb_put(bbuf *b, const void *p, size_t n)
{
    if (b->n + n > b->cap) {
        b->cap = (b->n + n) * 2 + 256;
        b->d = realloc(b->d, b->cap);
        assert_non_null(b->d);
    }
    memcpy(b->d + b->n, p, n);
    b->n += n;
}

static void bb_str(bbuf *b, const char *s) { bb_put(b, s, strlen(s)); }

static void bb_uint(bbuf *b, int fmt, uint64_t u, int size)
{
    uint8_t t[8];
    for (int i = 0; i < size; i++) t[fmt == PBE ? size - 1 - i : i] = (uint8_t)(u >> (8 * i));
    bb_put(b, t, (size_t)size);
}

/* One value of a PLY type in the given encoding. */
static void emit(bbuf *b, int fmt, const char *type, double v)
{
    if (fmt == PA) {
        char t[64];
        snprintf(t, sizeof t, "%.17g ", v);
        bb_str(b, t);
        return;
    }
    if (!strcmp(type, "char") || !strcmp(type, "int8")) bb_uint(b, fmt, (uint64_t)(int64_t)v, 1);
    else if (!strcmp(type, "uchar") || !strcmp(type, "uint8")) bb_uint(b, fmt, (uint64_t)v, 1);
    else if (!strcmp(type, "short") || !strcmp(type, "int16")) bb_uint(b, fmt, (uint64_t)(int64_t)v, 2);
    else if (!strcmp(type, "ushort") || !strcmp(type, "uint16")) bb_uint(b, fmt, (uint64_t)v, 2);
    else if (!strcmp(type, "int") || !strcmp(type, "int32")) bb_uint(b, fmt, (uint64_t)(int64_t)v, 4);
    else if (!strcmp(type, "uint") || !strcmp(type, "uint32")) bb_uint(b, fmt, (uint64_t)v, 4);
    else if (!strcmp(type, "float") || !strcmp(type, "float32")) {
        float f = (float)v;
        uint32_t u;
        memcpy(&u, &f, 4);
        bb_uint(b, fmt, u, 4);
    } else {
        uint64_t u;
        memcpy(&u, &v, 8);
        bb_uint(b, fmt, u, 8);
    }
}

static void eol(bbuf *b, int fmt)
{
    if (fmt == PA) bb_str(b, "\n");
}

static const char *fmt_name(int fmt)
{
    return fmt == PA ? "ascii" : fmt == PLE ? "binary_little_endian" : "binary_big_endian";
}

#define NV_MIXED 5
static const float mx_x[NV_MIXED] = {0.5f, 1.25f, -2.75f, 3.0f, 1e-3f};
static const int mx_y[NV_MIXED] = {0, 1, -2, 300, -32768};
static const double mx_z[NV_MIXED] = {0.1, -0.2, 1e10, 0, 0.3};

/* A PLY exercising property types and orders, unknown elements before,
 * between and after (with lists), faces of 4, 3 and 2 corners, and
 * tristrips with restarts and a degenerate stitch. */
static void mixed_ply(bbuf *b, int fmt)
{
    char h[2048];
    snprintf(h, sizeof h,
             "ply\n"
             "format %s 1.0\n"
             "comment mixed types\n"
             "obj_info generated by test_import_simple\n"
             "element material 2\n"
             "property uchar id\n"
             "property list ushort float coeffs\n"
             "element vertex %d\n"
             "property float64 z\n"
             "property uchar red\n"
             "property float x\n"
             "property list uint8 int16 junk\n"
             "property int16 y\n"
             "property float nz\n"
             "property float32 nx\n"
             "property double ny\n"
             "element empty 5\n"
             "element face 3\n"
             "property int flags\n"
             "property list uchar uint vertex_indices\n"
             "property float quality\n"
             "element tristrips 1\n"
             "property list int int vertex_indices\n"
             "element edge 1\n"
             "property int vertex1\n"
             "property uint32 vertex2\n"
             "end_header\n",
             fmt_name(fmt), NV_MIXED);
    bb_str(b, h);
    /* material */
    emit(b, fmt, "uchar", 7);
    emit(b, fmt, "ushort", 2);
    emit(b, fmt, "float", 1.5);
    emit(b, fmt, "float", 2.5);
    eol(b, fmt);
    emit(b, fmt, "uchar", 8);
    emit(b, fmt, "ushort", 0);
    eol(b, fmt);
    /* vertex */
    for (int i = 0; i < NV_MIXED; i++) {
        emit(b, fmt, "double", mx_z[i]);
        emit(b, fmt, "uchar", 200 + i);
        emit(b, fmt, "float", mx_x[i]);
        emit(b, fmt, "uint8", (double)i);
        for (int k = 0; k < i; k++) emit(b, fmt, "int16", -k);
        emit(b, fmt, "int16", mx_y[i]);
        emit(b, fmt, "float", 1.0);   /* nz */
        emit(b, fmt, "float", -0.5);  /* nx */
        emit(b, fmt, "double", 0.25); /* ny */
        eol(b, fmt);
    }
    /* face */
    static const int f0[] = {0, 1, 2, 3}, f1[] = {0, 2, 4}, f2[] = {1, 3};
    const int *faces[3] = {f0, f1, f2};
    const int fn[3] = {4, 3, 2};
    for (int i = 0; i < 3; i++) {
        emit(b, fmt, "int", -1 - i);
        emit(b, fmt, "uchar", fn[i]);
        for (int k = 0; k < fn[i]; k++) emit(b, fmt, "uint", faces[i][k]);
        emit(b, fmt, "float", 0.75);
        eol(b, fmt);
    }
    /* tristrips */
    static const int strip[] = {0, 1, 2, 3, -1, 4, 2, 1, -1, 0, 0, 1};
    emit(b, fmt, "int", 12);
    for (int k = 0; k < 12; k++) emit(b, fmt, "int", strip[k]);
    eol(b, fmt);
    /* edge */
    emit(b, fmt, "int", 0);
    emit(b, fmt, "uint32", 1);
    eol(b, fmt);
}

static void check_mixed(const rtp_scene *s, const char *name)
{
    assert_int_equal(s->frame_count, 1);
    assert_int_equal(s->object_count, 1);
    const rtp_object *o = &s->objects[0];
    assert_string_equal(o->name, name);
    assert_int_equal(o->vertex_count, NV_MIXED);
    for (int i = 0; i < NV_MIXED; i++) {
        expect_pos(o->positions + 3 * i, mx_x[i], (float)mx_y[i], (float)mx_z[i]);
        expect_pos(o->normals + 3 * i, -0.5f, 0.25f, 1.0f);
    }
    static const uint32_t want[] = {0, 1, 2, 0, 2, 3, 0, 2, 4, 0, 1, 2, 2, 1, 3, 4, 2, 1};
    expect_tris(o, want, 6);
    assert_int_equal(s->warning_count, 1); /* the 2-corner face */
    assert_non_null(strstr(s->warnings[0], "1 faces with fewer than 3"));
}

static void test_ply_mixed_all_encodings(void **state)
{
    (void)state;
    for (int fmt = PA; fmt <= PBE; fmt++) {
        bbuf b = {0};
        mixed_ply(&b, fmt);
        char name[64];
        snprintf(name, sizeof name, "mixed_%d.ply", fmt);
        const char *p = tpath(name);
        assert_int_equal(rtp_test_write(p, b.d, b.n), 0);
        free(b.d);
        rtp_scene s;
        rtp_error e;
        rtp_scene_init(&s);
        memset(&e, 0, sizeof e);
        rtp_status st = rtp_import_ply(p, NULL, &s, &e);
        if (st) print_error("%s\n", e.message);
        assert_int_equal(st, RTP_OK);
        snprintf(name, sizeof name, "mixed_%d", fmt);
        check_mixed(&s, name);
        rtp_scene_free(&s);
    }
}

static void test_ply_ascii_crlf_vertex_index(void **state)
{
    (void)state;
    const char *p = write_text("crlf.ply",
                               "ply\r\nformat ascii 1.0\r\nelement vertex 4\r\nproperty float32 x\r\n"
                               "property float32 y\r\nproperty float32 z\r\nproperty float nx\r\n"
                               "element face 1\r\nproperty list uint8 int32 vertex_index\r\nend_header\r\n"
                               "0 0 0 9\r\n1 0 0 9\r\n1 1 0 9\r\n0 1 0 9\r\n4 3 2 1 0\r\n");
    rtp_scene s;
    rtp_error e;
    rtp_scene_init(&s);
    memset(&e, 0, sizeof e);
    assert_int_equal(rtp_import_ply(p, NULL, &s, &e), RTP_OK);
    const rtp_object *o = &s.objects[0];
    assert_null(o->normals); /* only nx: no normals */
    static const uint32_t want[] = {3, 2, 1, 3, 1, 0};
    expect_tris(o, want, 2);
    expect_pos(o->positions + 6, 1, 1, 0);
    rtp_scene_free(&s);
}

static const char simple_hdr[] = "ply\nformat %s 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                                 "property float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n";

/* Three vertices and two faces; face 1's last index is `last`, vertex 2's x is x2. */
static size_t simple_ply(bbuf *b, int fmt, double last, double x2)
{
    char h[512];
    snprintf(h, sizeof h, simple_hdr, fmt_name(fmt));
    bb_str(b, h);
    size_t hlen = b->n;
    static const float v[3][3] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
    for (int i = 0; i < 3; i++) {
        emit(b, fmt, "float", i == 2 ? x2 : v[i][0]);
        emit(b, fmt, "float", v[i][1]);
        emit(b, fmt, "float", v[i][2]);
        eol(b, fmt);
    }
    for (int f = 0; f < 2; f++) {
        emit(b, fmt, "uchar", 3);
        emit(b, fmt, "int", 0);
        emit(b, fmt, "int", 1);
        emit(b, fmt, "int", f == 1 ? last : 2);
        eol(b, fmt);
    }
    return hlen;
}

static rtp_status import_ply_bytes(const char *name, const bbuf *b, rtp_scene *s, rtp_error *e)
{
    const char *p = tpath(name);
    assert_int_equal(rtp_test_write(p, b->d, b->n), 0);
    rtp_scene_init(s);
    memset(e, 0, sizeof *e);
    return rtp_import_ply(p, NULL, s, e);
}

static void test_ply_errors(void **state)
{
    (void)state;
    rtp_scene s;
    rtp_error e;
    char want[128];
    /* Index out of range: binary names the byte where face 1 starts. */
    for (int fmt = PLE; fmt <= PBE; fmt++) {
        bbuf b = {0};
        size_t hlen = simple_ply(&b, fmt, 99999, 0);
        expect_fail(import_ply_bytes("bad_bin.ply", &b, &s, &e), &e, RTP_ERR_INVALID, "bad_bin.ply", NULL);
        snprintf(want, sizeof want, "byte %zu: face 1: index 99999 out of range", hlen + 3 * 12 + 13);
        expect_fail(RTP_ERR_INVALID, &e, RTP_ERR_INVALID, want, NULL);
        rtp_scene_free(&s);
        free(b.d);
    }
    /* ASCII names the line of the element (header is 9 lines, 3 vertices, face 0). */
    bbuf b = {0};
    simple_ply(&b, PA, 3, 0);
    expect_fail(import_ply_bytes("bad_a.ply", &b, &s, &e), &e, RTP_ERR_INVALID, "bad_a.ply:14: face 1: index 3",
                NULL);
    rtp_scene_free(&s);
    free(b.d);
    /* Negative index. */
    b = (bbuf){0};
    simple_ply(&b, PLE, -1, 0);
    expect_fail(import_ply_bytes("neg.ply", &b, &s, &e), &e, RTP_ERR_INVALID, "neg.ply: byte", "out of range");
    rtp_scene_free(&s);
    free(b.d);
    /* Non-finite coordinate (binary and ascii). */
    b = (bbuf){0};
    simple_ply(&b, PBE, 2, INFINITY);
    expect_fail(import_ply_bytes("inf.ply", &b, &s, &e), &e, RTP_ERR_INVALID, "vertex 2", "non-finite");
    rtp_scene_free(&s);
    free(b.d);
    b = (bbuf){0};
    simple_ply(&b, PA, 2, NAN);
    expect_fail(import_ply_bytes("nan_a.ply", &b, &s, &e), &e, RTP_ERR_INVALID, "nan_a.ply:12: vertex 2",
                "non-finite");
    rtp_scene_free(&s);
    free(b.d);

    /* Header problems, each naming the header line. */
    static const struct {
        const char *text, *want1, *want2;
    } hdr[] = {
        {"plx\nformat ascii 1.0\nend_header\n", "hdr.ply:1:", "not a PLY"},
        {"ply\nformat ascii 1.0\nelement vertex 3\nproperty flt x\nend_header\n", "hdr.ply:4:", "unknown property type"},
        {"ply\nformat ascii 1.0\nelement vertex 99999999999999999999999\nend_header\n", "hdr.ply:3:", "overflows"},
        {"ply\nformat ascii 1.0\nelement vertex 1x\nend_header\n", "hdr.ply:3:", "malformed element count"},
        {"ply\nformat binary_little_endian 1.0\nelement vertex 1000000\nproperty float x\nproperty float y\n"
         "property float z\nend_header\n\x01\x02",
         "hdr.ply:3:", "does not fit"},
        {"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n", "hdr.ply", "no end_header"},
        {"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n0 0\n",
         "hdr.ply:3:", "lacks x, y or z"},
        {"ply\nformat utf8 1.0\nend_header\n", "hdr.ply:2:", "unknown format"},
        {"ply\nproperty float x\nend_header\n", "hdr.ply:2:", "property before any element"},
        {"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\n"
         "element face 1\nproperty list float int vertex_indices\nend_header\n",
         "hdr.ply:8:", "integer type"},
        {"ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\n"
         "element face 1\nproperty uchar n\nend_header\n0\n",
         "hdr.ply:7:", "no vertex_indices"},
        {"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\n"
         "end_header\n1 2 zz\n",
         "hdr.ply:8: vertex 0:", "malformed number"},
    };
    for (size_t i = 0; i < sizeof hdr / sizeof hdr[0]; i++) {
        const char *p = write_text("hdr.ply", hdr[i].text);
        rtp_scene_init(&s);
        memset(&e, 0, sizeof e);
        rtp_status st = rtp_import_ply(p, NULL, &s, &e);
        if (st == RTP_OK || !strstr(e.message, hdr[i].want1)) print_error("header case %zu: '%s'\n", i, e.message);
        expect_fail(st, &e, RTP_ERR_INVALID, hdr[i].want1, hdr[i].want2);
        rtp_scene_free(&s);
    }

    /* A list whose size runs past the end of the file. */
    b = (bbuf){0};
    bb_str(&b, "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
               "property float z\nelement face 1\nproperty list uint int vertex_indices\nend_header\n");
    size_t hlen = b.n;
    for (int i = 0; i < 9; i++) emit(&b, PLE, "float", 0);
    emit(&b, PLE, "uint", 4000000000.0);
    for (int i = 0; i < 3; i++) emit(&b, PLE, "int", i);
    snprintf(want, sizeof want, "byte %zu: face 0: list of 4000000000 indices runs past", hlen + 36);
    expect_fail(import_ply_bytes("runs.ply", &b, &s, &e), &e, RTP_ERR_INVALID, "runs.ply", want);
    rtp_scene_free(&s);
    free(b.d);
    /* An unknown element's list that runs past the end. */
    b = (bbuf){0};
    bb_str(&b, "ply\nformat binary_big_endian 1.0\nelement junk 1\nproperty list ushort double v\nelement vertex 0\n"
               "property float x\nproperty float y\nproperty float z\nend_header\n");
    emit(&b, PBE, "ushort", 60000);
    emit(&b, PBE, "double", 1);
    expect_fail(import_ply_bytes("junk.ply", &b, &s, &e), &e, RTP_ERR_INVALID, "junk.ply: byte", "junk 0");
    rtp_scene_free(&s);
    free(b.d);
}

/* Every proper prefix of a valid binary PLY fails cleanly. */
static void test_ply_truncation_sweep(void **state)
{
    (void)state;
    for (int fmt = PLE; fmt <= PBE; fmt++) {
        bbuf b = {0};
        mixed_ply(&b, fmt);
        const char *p = tpath("trunc.ply");
        for (size_t len = 0; len <= b.n; len++) {
            assert_int_equal(rtp_test_write(p, b.d, len), 0);
            rtp_scene s;
            rtp_error e;
            rtp_scene_init(&s);
            memset(&e, 0, sizeof e);
            rtp_status st = rtp_import_ply(p, NULL, &s, &e);
            if (len < b.n) {
                if (st == RTP_OK) print_error("prefix of %zu / %zu bytes accepted\n", len, b.n);
                assert_int_equal(st, RTP_ERR_INVALID);
                assert_non_null(strstr(e.message, "trunc.ply"));
            } else {
                assert_int_equal(st, RTP_OK);
                check_mixed(&s, "trunc");
            }
            rtp_scene_free(&s);
        }
        free(b.d);
    }
}


/* The binary fast paths (bulk vertices, triangle-only faces, on every
 * thread above 262,144 elements) against the ASCII encoding of the same
 * mesh, which the general loop reads: the same scene. Layouts: xyz only
 * (copied), xyz with normals and other properties (gathered), big-endian;
 * then an element the fast path stops at deep inside (a quad, an index out
 * of range, a non-finite coordinate), where the general loop takes over
 * with its own message. */
enum { BULK_NV = 300000, BULK_NT = 290000 };

static void bulk_ply(bbuf *b, int fmt, int layout, uint32_t quad_at, uint32_t bad_index_at, uint32_t bad_vertex_at,
                     size_t *vstart, size_t *fstart)
{
    char h[1024];
    snprintf(h, sizeof h,
             "ply\nformat %s 1.0\nelement vertex %d\n%s"
             "element face %d\nproperty list uchar %s vertex_indices\nend_header\n",
             fmt_name(fmt), BULK_NV,
             layout == 0 ? "property float x\nproperty float y\nproperty float z\n"
                         : "property float nx\nproperty float x\nproperty uchar q\nproperty float y\n"
                           "property float z\nproperty float ny\nproperty float nz\n",
             BULK_NT, layout == 0 ? "int" : "uint");
    bb_str(b, h);
    *vstart = b->n;
    for (uint32_t i = 0; i < BULK_NV; i++) {
        const double x = (double)(i % 709) * 0.001 - 0.3, y = (double)(i / 709) * 0.002, z = sin(i * 0.01);
        const double xx = i == bad_vertex_at ? INFINITY : x;
        if (layout == 0) {
            emit(b, fmt, "float", xx), emit(b, fmt, "float", y), emit(b, fmt, "float", z);
        } else {
            emit(b, fmt, "float", 0.5), emit(b, fmt, "float", xx), emit(b, fmt, "uchar", i % 200);
            emit(b, fmt, "float", y), emit(b, fmt, "float", z), emit(b, fmt, "float", -0.25), emit(b, fmt, "float", 1);
        }
        eol(b, fmt);
    }
    *fstart = b->n;
    for (uint32_t t = 0; t < BULK_NT; t++) {
        const uint32_t a = (t * 7919u) % BULK_NV, c = (a + 1) % BULK_NV, d = (a + 709) % BULK_NV;
        const int k = t == quad_at ? 4 : 3;
        emit(b, fmt, "uchar", k);
        emit(b, fmt, layout == 0 ? "int" : "uint", a);
        emit(b, fmt, layout == 0 ? "int" : "uint", c);
        emit(b, fmt, layout == 0 ? "int" : "uint", t == bad_index_at ? BULK_NV : d);
        if (k == 4) emit(b, fmt, layout == 0 ? "int" : "uint", (d + 1) % BULK_NV);
        eol(b, fmt);
    }
}

static void test_ply_binary_bulk(void **state)
{
    (void)state;
    for (int layout = 0; layout < 2; layout++)
        for (int quad = 0; quad < 2; quad++) {
            rtp_scene want;
            rtp_error e;
            size_t vs, fs;
            bbuf a = {0};
            bulk_ply(&a, PA, layout, quad ? 280001 : UINT32_MAX, UINT32_MAX, UINT32_MAX, &vs, &fs);
            assert_int_equal(import_ply_bytes("bulk_a.ply", &a, &want, &e), RTP_OK);
            free(a.d);
            for (int fmt = PLE; fmt <= PBE; fmt++) {
                bbuf b = {0};
                bulk_ply(&b, fmt, layout, quad ? 280001 : UINT32_MAX, UINT32_MAX, UINT32_MAX, &vs, &fs);
                rtp_scene s;
                assert_int_equal(import_ply_bytes("bulk_b.ply", &b, &s, &e), RTP_OK);
                free(b.d);
                const rtp_object *x = &s.objects[0], *y = &want.objects[0];
                assert_int_equal(x->vertex_count, y->vertex_count);
                assert_int_equal(x->triangle_count, y->triangle_count);
                assert_int_equal(x->triangle_count, BULK_NT + quad);
                assert_memory_equal(x->positions, y->positions, (size_t)BULK_NV * 12);
                assert_memory_equal(x->indices, y->indices, (size_t)x->triangle_count * 12);
                assert_int_equal(x->normals != NULL, layout == 1);
                if (layout == 1) assert_memory_equal(x->normals, y->normals, (size_t)BULK_NV * 12);
                rtp_scene_free(&s);
            }
            rtp_scene_free(&want);
        }
    /* Errors deep inside, after the blocks read in parallel. */
    char want[160];
    for (int layout = 0; layout < 2; layout++)
        for (int fmt = PLE; fmt <= PBE; fmt++) {
            bbuf b = {0};
            size_t vs, fs;
            rtp_scene s;
            rtp_error e;
            bulk_ply(&b, fmt, layout, UINT32_MAX, 270000, UINT32_MAX, &vs, &fs);
            expect_fail(import_ply_bytes("bulk_i.ply", &b, &s, &e), &e, RTP_ERR_INVALID, "bulk_i.ply", NULL);
            snprintf(want, sizeof want, "byte %zu: face 270000: index %d out of range (%d vertices)", fs + 270000 * 13,
                     BULK_NV, BULK_NV);
            expect_fail(RTP_ERR_INVALID, &e, RTP_ERR_INVALID, want, NULL);
            rtp_scene_free(&s);
            free(b.d);
            b = (bbuf){0};
            bulk_ply(&b, fmt, layout, UINT32_MAX, UINT32_MAX, 299999, &vs, &fs);
            expect_fail(import_ply_bytes("bulk_v.ply", &b, &s, &e), &e, RTP_ERR_INVALID, "bulk_v.ply", NULL);
            snprintf(want, sizeof want, "byte %zu: vertex 299999: property 'x': non-finite coordinate",
                     vs + (size_t)299999 * (layout ? 25 : 12));
            expect_fail(RTP_ERR_INVALID, &e, RTP_ERR_INVALID, want, NULL);
            rtp_scene_free(&s);
            free(b.d);
        }
}

static void load_shared_ply(const char *rel, uint32_t nv, uint32_t nt, int normals)
{
    const char *p = rtp_test_shared_file(rel);
    if (!p) skip();
    rtp_scene s;
    rtp_error e;
    rtp_scene_init(&s);
    memset(&e, 0, sizeof e);
    double t0 = now_s();
    rtp_status st = rtp_import_ply(p, NULL, &s, &e);
    double dt = now_s() - t0;
    if (st) print_error("%s\n", e.message);
    assert_int_equal(st, RTP_OK);
    assert_int_equal(s.object_count, 1);
    assert_int_equal(s.objects[0].vertex_count, nv);
    assert_int_equal(s.objects[0].triangle_count, nt);
    assert_int_equal(s.objects[0].normals != NULL, normals);
    memset(&e, 0, sizeof e);
    assert_int_equal(rtp_scene_validate(&s, &e), RTP_OK);
    print_message("%s: %u vertices, %u triangles in %.3f s\n", rel, nv, nt, dt);
    rtp_scene_free(&s);
}

static void test_ply_shared_bunny(void **state)
{
    (void)state;
    load_shared_ply("static/stanford-bunny/bun_zipper.ply", 35947, 69451, 0);
}

static void test_ply_shared_horse(void **state)
{
    (void)state;
    load_shared_ply("static/cyberware-horse/horse.ply", 48485, 96966, 1);
}

/* ---- point caches ------------------------------------------------------ */

/* Base: a triangle "A" (3 vertices, with normals) and a quad "B" (4). */
static const char base_obj[] = "o A\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1\n"
                               "o B\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\nf 4 5 6 7\n";
#define BASE_POINTS 7

static float cache_value(uint32_t f, uint32_t p, int k) { return (float)f * 10.0f + (float)p + (float)k * 0.125f - 0.3f; }

static void build_pc2(bbuf *b, int32_t points, int32_t samples, float rate)
{
    bb_put(b, "POINTCACHE2", 12);
    bb_uint(b, PLE, 1, 4);
    bb_uint(b, PLE, (uint32_t)points, 4);
    emit(b, PLE, "float", 5.0); /* startFrame */
    emit(b, PLE, "float", rate);
    bb_uint(b, PLE, (uint32_t)samples, 4);
    for (int32_t f = 0; f < samples; f++)
        for (int32_t p = 0; p < points; p++)
            for (int k = 0; k < 3; k++) emit(b, PLE, "float", cache_value((uint32_t)f, (uint32_t)p, k));
}

static void build_mdd(bbuf *b, int32_t frames, int32_t points, const float *times)
{
    bb_uint(b, PBE, (uint32_t)frames, 4);
    bb_uint(b, PBE, (uint32_t)points, 4);
    for (int32_t f = 0; f < frames; f++) emit(b, PBE, "float", times[f]);
    for (int32_t f = 0; f < frames; f++)
        for (int32_t p = 0; p < points; p++)
            for (int k = 0; k < 3; k++) emit(b, PBE, "float", cache_value((uint32_t)f, (uint32_t)p, k));
}

static rtp_status load_base(rtp_scene *s, rtp_error *e)
{
    const char *p = write_text("base.obj", base_obj);
    return import_obj(p, s, e);
}

static void check_cache_positions(const rtp_scene *s, uint32_t frames)
{
    assert_int_equal(s->frame_count, frames);
    uint32_t base = 0;
    for (uint32_t i = 0; i < s->object_count; i++) {
        const rtp_object *o = &s->objects[i];
        assert_null(o->normals);
        for (uint32_t f = 0; f < frames; f++)
            for (uint32_t v = 0; v < o->vertex_count; v++)
                for (int k = 0; k < 3; k++)
                    assert_true(rtp_object_frame(s, o, f)[v * 3 + k] == cache_value(f, base + v, k));
        base += o->vertex_count;
    }
    assert_int_equal(base, BASE_POINTS);
}

static void test_pc2_roundtrip(void **state)
{
    (void)state;
    bbuf b = {0};
    build_pc2(&b, BASE_POINTS, 4, 2.0f);
    const char *cache = tpath("anim.pc2");
    assert_int_equal(rtp_test_write(cache, b.d, b.n), 0);
    rtp_scene s;
    rtp_error e;
    assert_int_equal(load_base(&s, &e), RTP_OK);
    assert_non_null(s.objects[0].normals);
    rtp_import_options opt;
    memset(&opt, 0, sizeof opt);
    opt.fps = 25;
    assert_int_equal(rtp_import_pointcache(cache, &opt, &s, &e), RTP_OK);
    check_cache_positions(&s, 4);
    assert_true(fabs(s.seconds_per_frame - 2.0 / 25) < 1e-12); /* sampleRate frames per sample */
    /* Written back: same points and samples, same data bytes. */
    assert_int_equal(rtp_write_pc2(tpath("out.pc2"), &s, &e), RTP_OK);
    uint8_t *d;
    size_t n;
    assert_int_equal(rtp_read_file(tpath("out.pc2"), &d, &n, &e), RTP_OK);
    assert_int_equal(n, b.n);
    assert_memory_equal(d, b.d, 20);           /* signature, version, points */
    assert_memory_equal(d + 28, b.d + 28, 4);  /* samples */
    assert_memory_equal(d + 32, b.d + 32, n - 32);
    free(d);
    /* Classification of the cached animation: every vertex moves by
     * +10 per frame, a translation. */
    assert_int_equal(rtp_scene_classify(&s, 1e-4, &e), RTP_OK);
    assert_int_equal(s.objects[0].cls, RTP_CLASS_RIGID);
    assert_int_equal(s.objects[1].cls, RTP_CLASS_RIGID);
    rtp_scene_free(&s);
    free(b.d);

    /* Through the dispatcher: BASE.obj CACHE.pc2. */
    const char *in[2] = {tpath("base.obj"), tpath("out.pc2")};
    rtp_scene_init(&s);
    memset(&e, 0, sizeof e);
    assert_int_equal(rtp_import_files(in, 2, NULL, &s, &e), RTP_OK);
    check_cache_positions(&s, 4);
    assert_true(fabs(s.seconds_per_frame - 1.0 / 30) < 1e-12);
    rtp_scene_free(&s);
}

static void test_mdd_roundtrip(void **state)
{
    (void)state;
    static const float times[3] = {0.0f, 0.04f, 0.08f};
    bbuf b = {0};
    build_mdd(&b, 3, BASE_POINTS, times);
    const char *cache = tpath("anim.mdd");
    assert_int_equal(rtp_test_write(cache, b.d, b.n), 0);
    rtp_scene s;
    rtp_error e;
    assert_int_equal(load_base(&s, &e), RTP_OK);
    assert_int_equal(rtp_import_pointcache(cache, NULL, &s, &e), RTP_OK);
    check_cache_positions(&s, 3);
    assert_true(fabs(s.seconds_per_frame - 0.04) < 1e-6);
    assert_int_equal(s.warning_count, 0);
    rtp_scene_free(&s);
    free(b.d);
    /* Times that do not increase: 1 / fps, with a warning. */
    static const float flat[3] = {0, 0, 0};
    b = (bbuf){0};
    build_mdd(&b, 3, BASE_POINTS, flat);
    assert_int_equal(rtp_test_write(cache, b.d, b.n), 0);
    rtp_import_options opt;
    memset(&opt, 0, sizeof opt);
    opt.fps = 50;
    assert_int_equal(load_base(&s, &e), RTP_OK);
    assert_int_equal(rtp_import_pointcache(cache, &opt, &s, &e), RTP_OK);
    assert_true(s.seconds_per_frame == 1.0 / 50);
    assert_int_equal(s.warning_count, 1);
    rtp_scene_free(&s);
    free(b.d);
}

static void test_pointcache_mismatch(void **state)
{
    (void)state;
    rtp_scene s;
    rtp_error e;
    bbuf b = {0};
    build_pc2(&b, BASE_POINTS + 1, 2, 1.0f);
    const char *cache = tpath("mismatch.pc2");
    assert_int_equal(rtp_test_write(cache, b.d, b.n), 0);
    free(b.d);
    assert_int_equal(load_base(&s, &e), RTP_OK);
    expect_fail(rtp_import_pointcache(cache, NULL, &s, &e), &e, RTP_ERR_INVALID, "8 points", "7 vertices");
    assert_non_null(strstr(e.message, "mismatch.pc2"));
    /* The scene is untouched. */
    assert_int_equal(s.frame_count, 1);
    assert_non_null(s.objects[0].normals);
    rtp_scene_free(&s);
    /* MDD too. */
    static const float times[2] = {0, 1};
    b = (bbuf){0};
    build_mdd(&b, 2, 3, times);
    cache = tpath("mismatch.mdd");
    assert_int_equal(rtp_test_write(cache, b.d, b.n), 0);
    free(b.d);
    assert_int_equal(load_base(&s, &e), RTP_OK);
    expect_fail(rtp_import_pointcache(cache, NULL, &s, &e), &e, RTP_ERR_INVALID, "3 points", "7 vertices");
    rtp_scene_free(&s);
    /* Bad headers. */
    b = (bbuf){0};
    build_pc2(&b, BASE_POINTS, 2, 1.0f);
    b.d[12] = 2; /* version */
    assert_int_equal(rtp_test_write(tpath("v2.pc2"), b.d, b.n), 0);
    assert_int_equal(load_base(&s, &e), RTP_OK);
    expect_fail(rtp_import_pointcache(tpath("v2.pc2"), NULL, &s, &e), &e, RTP_ERR_UNSUPPORTED, "v2.pc2: byte 12",
                "version 2");
    rtp_scene_free(&s);
    b.d[12] = 1;
    b.d[0] = 'X';
    assert_int_equal(rtp_test_write(tpath("sig.pc2"), b.d, b.n), 0);
    assert_int_equal(load_base(&s, &e), RTP_OK);
    expect_fail(rtp_import_pointcache(tpath("sig.pc2"), NULL, &s, &e), &e, RTP_ERR_INVALID, "sig.pc2", "signature");
    rtp_scene_free(&s);
    free(b.d);
    /* A huge sample count: overflow-free truncation error. */
    b = (bbuf){0};
    build_pc2(&b, BASE_POINTS, 1, 1.0f);
    b.d[28] = b.d[29] = b.d[30] = 0xff;
    b.d[31] = 0x7f;
    assert_int_equal(rtp_test_write(tpath("huge.pc2"), b.d, b.n), 0);
    assert_int_equal(load_base(&s, &e), RTP_OK);
    expect_fail(rtp_import_pointcache(tpath("huge.pc2"), NULL, &s, &e), &e, RTP_ERR_INVALID, "huge.pc2: byte 116",
                "truncated in frame 1");
    rtp_scene_free(&s);
    free(b.d);
    /* NaN in the cache. */
    b = (bbuf){0};
    build_pc2(&b, BASE_POINTS, 2, 1.0f);
    memcpy(b.d + 32 + 12 * 8 + 4, "\x00\x00\xc0\x7f", 4); /* frame 1, point 1, y */
    assert_int_equal(rtp_test_write(tpath("nan.pc2"), b.d, b.n), 0);
    assert_int_equal(load_base(&s, &e), RTP_OK);
    expect_fail(rtp_import_pointcache(tpath("nan.pc2"), NULL, &s, &e), &e, RTP_ERR_INVALID, "nan.pc2: byte 132",
                "non-finite");
    rtp_scene_free(&s);
    free(b.d);
}

/* Large caches go through the bulk copy on every thread (stretches of 1M
 * floats): every value lands where the loop over objects, frames and values
 * put it, and the non-finite value named is the first in that order (object
 * 0's frame 2 before object 1's frame 0, although it comes later in the
 * file), in PC2 and MDD. */
static void bulk_base(rtp_scene *s, const uint32_t *nv, uint32_t n)
{
    rtp_scene_init(s);
    s->frame_count = 1;
    s->seconds_per_frame = 1.0 / 30;
    for (uint32_t i = 0; i < n; i++) {
        rtp_object *o = rtp_scene_add_object(s, i ? "B" : "A");
        assert_non_null(o);
        o->vertex_count = nv[i];
        o->positions = calloc((size_t)nv[i] * 3 + 1, sizeof(float));
        o->indices = malloc(4);
        assert_true(o->positions && o->indices);
    }
}

static void test_pointcache_bulk(void **state)
{
    (void)state;
    static const uint32_t nv[2] = {400000, 300001};
    const uint32_t points = nv[0] + nv[1], frames = 3;
    static const float times[3] = {0, 0.5f, 1};
    for (int kind = 0; kind < 2; kind++) {
        bbuf b = {0};
        if (kind == 0) build_pc2(&b, (int32_t)points, (int32_t)frames, 1.0f);
        else build_mdd(&b, (int32_t)frames, (int32_t)points, times);
        const size_t data = kind == 0 ? 32 : 8 + 4 * frames;
        const char *cache = tpath(kind == 0 ? "bulk.pc2" : "bulk.mdd");
        assert_int_equal(rtp_test_write(cache, b.d, b.n), 0);
        rtp_scene s;
        rtp_error e = {0};
        bulk_base(&s, nv, 2);
        assert_int_equal(rtp_import_pointcache(cache, NULL, &s, &e), RTP_OK);
        for (uint32_t f = 0; f < frames; f++) {
            uint32_t base = 0;
            for (uint32_t i = 0; i < 2; i++) {
                const float *p = rtp_object_frame(&s, &s.objects[i], f);
                for (uint32_t v = 0; v < nv[i]; v += 997)
                    for (int k = 0; k < 3; k++) assert_true(p[v * 3 + k] == cache_value(f, base + v, k));
                assert_true(p[(nv[i] - 1) * 3 + 2] == cache_value(f, base + nv[i] - 1, 2));
                base += nv[i];
            }
        }
        rtp_scene_free(&s);
        /* object 1 (point 400010), frame 0, z: a NaN; object 0 (point
         * 399999), frame 2, x: an infinity */
        const size_t nan_at = data + ((size_t)0 * points + 400010) * 12 + 8;
        const size_t inf_at = data + ((size_t)2 * points + 399999) * 12;
        memcpy(b.d + nan_at, kind == 0 ? "\x00\x00\xc0\x7f" : "\x7f\xc0\x00\x00", 4);
        assert_int_equal(rtp_test_write(cache, b.d, b.n), 0);
        bulk_base(&s, nv, 2);
        char want[160];
        snprintf(want, sizeof want, "byte %zu: frame 0: point 400010: non-finite", nan_at);
        expect_fail(rtp_import_pointcache(cache, NULL, &s, &e), &e, RTP_ERR_INVALID, want, NULL);
        rtp_scene_free(&s);
        memcpy(b.d + inf_at, kind == 0 ? "\x00\x00\x80\x7f" : "\x7f\x80\x00\x00", 4);
        assert_int_equal(rtp_test_write(cache, b.d, b.n), 0);
        bulk_base(&s, nv, 2);
        memset(&e, 0, sizeof e);
        snprintf(want, sizeof want, "byte %zu: frame 2: point 399999: non-finite", inf_at);
        expect_fail(rtp_import_pointcache(cache, NULL, &s, &e), &e, RTP_ERR_INVALID, want, NULL);
        rtp_scene_free(&s);
        free(b.d);
    }
}

/* Every proper prefix of a valid PC2 and MDD fails cleanly and leaves the
 * base scene untouched. */
static void test_pointcache_truncation_sweep(void **state)
{
    (void)state;
    static const float times[2] = {0, 0.5f};
    for (int kind = 0; kind < 2; kind++) {
        bbuf b = {0};
        if (kind == 0) build_pc2(&b, BASE_POINTS, 2, 1.0f);
        else build_mdd(&b, 2, BASE_POINTS, times);
        char p[sizeof g_dir + 256]; /* tpath's buffers rotate; load_base uses them */
        snprintf(p, sizeof p, "%s", tpath(kind == 0 ? "trunc.pc2" : "trunc.mdd"));
        for (size_t len = 0; len <= b.n; len++) {
            assert_int_equal(rtp_test_write(p, b.d, len), 0);
            rtp_scene s;
            rtp_error e;
            assert_int_equal(load_base(&s, &e), RTP_OK);
            rtp_status st = rtp_import_pointcache(p, NULL, &s, &e);
            if (len < b.n) {
                if (st == RTP_OK) print_error("prefix of %zu / %zu bytes accepted\n", len, b.n);
                assert_int_equal(st, RTP_ERR_INVALID);
                if (!strstr(e.message, kind == 0 ? "trunc.pc2" : "trunc.mdd") || !strstr(e.message, "byte"))
                    print_error("len %zu: %s\n", len, e.message);
                assert_non_null(strstr(e.message, kind == 0 ? "trunc.pc2" : "trunc.mdd"));
                assert_non_null(strstr(e.message, "byte"));
                assert_int_equal(s.frame_count, 1);
                assert_non_null(s.objects[0].normals);
            } else {
                assert_int_equal(st, RTP_OK);
                check_cache_positions(&s, 2);
            }
            rtp_scene_free(&s);
        }
        free(b.d);
    }
}

/* Every byte of a valid binary PLY, PC2 and MDD patched to a few values:
 * never a crash (ASan build), only success or a clean INVALID/UNSUPPORTED. */
static void test_patch_sweep(void **state)
{
    (void)state;
    static const uint8_t values[] = {0x00, 0xff, '\n'};
    static const float times[2] = {0, 0.5f};
    for (int kind = 0; kind < 3; kind++) {
        bbuf b = {0};
        if (kind == 0) mixed_ply(&b, PLE);
        else if (kind == 1) build_pc2(&b, BASE_POINTS, 2, 1.0f);
        else build_mdd(&b, 2, BASE_POINTS, times);
        char p[sizeof g_dir + 256];
        snprintf(p, sizeof p, "%s", tpath(kind == 0 ? "patch.ply" : kind == 1 ? "patch.pc2" : "patch.mdd"));
        uint8_t *copy = malloc(b.n);
        assert_non_null(copy);
        unsigned ok = 0, failed = 0;
        for (size_t i = 0; i < b.n; i++)
            for (size_t v = 0; v < sizeof values; v++) {
                memcpy(copy, b.d, b.n);
                if (copy[i] == values[v]) continue;
                copy[i] = values[v];
                assert_int_equal(rtp_test_write(p, copy, b.n), 0);
                rtp_scene s;
                rtp_error e;
                rtp_status st;
                if (kind == 0) {
                    rtp_scene_init(&s);
                    memset(&e, 0, sizeof e);
                    st = rtp_import_ply(p, NULL, &s, &e);
                } else {
                    assert_int_equal(load_base(&s, &e), RTP_OK);
                    st = rtp_import_pointcache(p, NULL, &s, &e);
                }
                if (st == RTP_OK) {
                    memset(&e, 0, sizeof e);
                    st = rtp_scene_validate(&s, &e); /* what was accepted is consistent */
                    assert_int_equal(st, RTP_OK);
                    ok++;
                } else {
                    assert_true(st == RTP_ERR_INVALID || st == RTP_ERR_UNSUPPORTED);
                    assert_non_null(strstr(e.message, "patch."));
                    failed++;
                }
                rtp_scene_free(&s);
            }
        print_message("patch sweep %d: %u accepted, %u refused\n", kind, ok, failed);
        free(copy);
        free(b.d);
    }
}

/* OBJ prefixes and byte patches: success or a clean INVALID naming the
 * file and a line. */
static void test_obj_hostile_sweep(void **state)
{
    (void)state;
    static const char text[] = "o A\nv 0 0 0\nv 1 0 0 \\\n\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1\n"
                               "o B\nv 2 0 0\nf -1 1/1 -2/2/1 3\n";
    const size_t n = sizeof text - 1;
    char p[sizeof g_dir + 256];
    snprintf(p, sizeof p, "%s", tpath("hostile.obj"));
    static const char values[] = {0, '\n', '/', '-', '\\', '#', 'e', '9', ' '};
    char buf[sizeof text];
    /* Cases 0..n: the prefix of that length; then one patched byte of the
     * whole text per (position, value). */
    for (size_t c = 0; c <= n + n * sizeof values; c++) {
        size_t len = c <= n ? c : n;
        memcpy(buf, text, len);
        if (c > n) buf[(c - n - 1) / sizeof values] = values[(c - n - 1) % sizeof values];
        assert_int_equal(rtp_test_write(p, buf, len), 0);
        rtp_scene s;
        rtp_error e;
        rtp_status st = import_obj(p, &s, &e);
        if (st == RTP_OK) {
            memset(&e, 0, sizeof e);
            assert_int_equal(rtp_scene_validate(&s, &e), RTP_OK);
        } else {
            assert_int_equal(st, RTP_ERR_INVALID);
            assert_non_null(strstr(e.message, "hostile.obj:"));
        }
        rtp_scene_free(&s);
    }
}

/* Issue 17 F14: a PLY header of many properties parses in linear time (the
 * duplicate check was a scan of every earlier property: 100k took 11 s). */
static void test_ply_many_properties(void **state)
{
    (void)state;
    const int n = 200000;
    const char *p = tpath("many_props.ply");
    FILE *fp = fopen(p, "wb");
    assert_non_null(fp);
    fprintf(fp, "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n");
    for (int i = 0; i < n; i++) fprintf(fp, "property uchar extra_property_%d\n", i);
    fprintf(fp, "element face 1\nproperty list uchar int vertex_indices\nend_header\n");
    const float v[3][3] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
    for (int k = 0; k < 3; k++) {
        fwrite(v[k], 4, 3, fp);
        for (int i = 0; i < n; i++) fputc(0, fp);
    }
    const uint8_t cnt = 3;
    const int32_t f[3] = {0, 1, 2};
    fwrite(&cnt, 1, 1, fp);
    fwrite(f, 4, 3, fp);
    assert_int_equal(fclose(fp), 0);
    rtp_scene s;
    rtp_scene_init(&s);
    rtp_error e = {0};
    clock_t c0 = clock();
    rtp_status st = rtp_import_ply(p, NULL, &s, &e);
    double secs = (double)(clock() - c0) / CLOCKS_PER_SEC;
    printf("  PLY with %d properties: %.3f s CPU\n", n, secs);
    if (st) fail_msg("%s", e.message);
    assert_int_equal(s.objects[0].triangle_count, 1);
    rtp_scene_free(&s);
    assert_true(secs < 4.0); /* quadratic: about 40 s here */
    /* The duplicate check still works through the hash set. */
    const char *dup = write_text("dup_prop.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"
                                                 "property float y\nproperty float z\nproperty float y\nend_header\n0 0 0 0\n");
    rtp_scene_init(&s);
    memset(&e, 0, sizeof e);
    expect_fail(rtp_import_ply(dup, NULL, &s, &e), &e, RTP_ERR_INVALID, "dup_prop.ply:7", "duplicate property 'y'");
    rtp_scene_free(&s);
}

/* Issue 17 F18/F19: only regular files are read; a directory or a FIFO
 * fails at once with "not a regular file" (a FIFO used to block forever, a
 * directory to report 9223372036854775807 bytes). */
static void test_read_not_regular(void **state)
{
    (void)state;
    const char *dir = tpath("a_dir.obj");
    char d[4096], f[4096];
    snprintf(d, sizeof d, "%s", dir);
    mkdir(d, 0777);
    snprintf(f, sizeof f, "%s", tpath("a_fifo.ply"));
    unlink(f);
    assert_int_equal(mkfifo(f, 0666), 0);
    uint8_t *data;
    size_t size;
    rtp_error e = {0};
    expect_fail(rtp_read_file(d, &data, &size, &e), &e, RTP_ERR_IO, "a_dir.obj: not a regular file", NULL);
    memset(&e, 0, sizeof e);
    expect_fail(rtp_read_file(f, &data, &size, &e), &e, RTP_ERR_IO, "a_fifo.ply: not a regular file", NULL);
    rtp_scene s;
    rtp_scene_init(&s);
    memset(&e, 0, sizeof e);
    const char *in = d;
    expect_fail(rtp_import_files(&in, 1, NULL, &s, &e), &e, RTP_ERR_IO, "a_dir.obj: not a regular file", NULL);
    rtp_scene_free(&s);
    rtp_scene_init(&s);
    memset(&e, 0, sizeof e);
    in = f;
    expect_fail(rtp_import_files(&in, 1, NULL, &s, &e), &e, RTP_ERR_IO, "a_fifo.ply: not a regular file", NULL);
    rtp_scene_free(&s);
    unlink(f);
    rmdir(d);
}

/* Layers: a one-frame scene (a camera, a topology record) added to a
 * 3-frame one holds its pose: cameras repeat, the record becomes the
 * object's fixed mesh stored once; and the other way round. */
static void one_frame_scene(rtp_scene *s)
{
    rtp_scene_init(s);
    rtp_object *o = rtp_scene_add_object(s, "held");
    assert_non_null(o);
    o->frames = calloc(1, sizeof *o->frames);
    o->frames[0].vertex_count = 3;
    o->frames[0].triangle_count = 1;
    o->frames[0].positions = malloc(9 * sizeof(float));
    o->frames[0].indices = malloc(3 * sizeof(uint32_t));
    for (int i = 0; i < 9; i++) o->frames[0].positions[i] = (float)(i == 3 || i == 7);
    for (int i = 0; i < 3; i++) o->frames[0].indices[i] = (uint32_t)i;
    rtp_camera *c = rtp_scene_add_camera(s, "cam");
    assert_non_null(c);
    c->eye = malloc(3 * sizeof(float));
    c->target = calloc(3, sizeof(float));
    c->up = malloc(3 * sizeof(float));
    c->fov_y_deg = malloc(sizeof(float));
    c->eye[0] = 1, c->eye[1] = 2, c->eye[2] = 3;
    c->up[0] = 0, c->up[1] = 1, c->up[2] = 0;
    c->fov_y_deg[0] = 40;
    s->source = strdup("one.obj");
}

static void animated_scene(rtp_scene *s, uint32_t frames, double spf)
{
    rtp_scene_init(s);
    s->frame_count = frames;
    s->seconds_per_frame = spf;
    rtp_object *o = rtp_scene_add_object(s, "moving");
    o->vertex_count = 3;
    o->triangle_count = 1;
    o->positions = calloc((size_t)frames * 9, sizeof(float));
    o->indices = malloc(3 * sizeof(uint32_t));
    for (uint32_t f = 0; f < frames; f++) {
        o->positions[f * 9 + 3] = 1;
        o->positions[f * 9 + 7] = 1 + (float)f;
    }
    for (int i = 0; i < 3; i++) o->indices[i] = (uint32_t)i;
    s->source = strdup("anim.obj");
}

static void check_layered(const rtp_scene *s, uint32_t held)
{
    rtp_error e = {0};
    assert_int_equal(s->frame_count, 3);
    assert_true(fabs(s->seconds_per_frame - 0.04) < 1e-12);
    assert_int_equal(s->object_count, 2);
    const rtp_object *o = &s->objects[held];
    assert_string_equal(o->name, "held");
    assert_null(o->frames);
    assert_true(o->single_frame);
    assert_int_equal(o->vertex_count, 3);
    assert_int_equal(o->triangle_count, 1);
    assert_true(rtp_object_frame(s, o, 2)[3] == 1.0f);
    assert_int_equal(s->camera_count, 1);
    for (uint32_t f = 0; f < 3; f++) {
        assert_true(s->cameras[0].eye[f * 3 + 2] == 3.0f);
        assert_true(s->cameras[0].up[f * 3 + 1] == 1.0f);
        assert_true(s->cameras[0].fov_y_deg[f] == 40.0f);
    }
    assert_int_equal(rtp_scene_validate(s, &e), RTP_OK);
}

static void test_scene_append_layers(void **state)
{
    (void)state;
    rtp_error e = {0};
    rtp_scene a, b;
    animated_scene(&a, 3, 0.04);
    one_frame_scene(&b);
    assert_int_equal(rtp_scene_append(&a, &b, "one.obj", &e), RTP_OK);
    assert_int_equal(b.object_count, 0);
    check_layered(&a, 1);
    assert_string_equal(a.source, "anim.obj one.obj");
    rtp_scene_free(&a);
    rtp_scene_free(&b);

    one_frame_scene(&a);
    animated_scene(&b, 3, 0.04);
    assert_int_equal(rtp_scene_append(&a, &b, "anim.obj", &e), RTP_OK);
    check_layered(&a, 0);
    rtp_scene_free(&a);
    rtp_scene_free(&b);

    /* Into a fresh scene: taken as it is. */
    rtp_scene_init(&a);
    animated_scene(&b, 3, 0.04);
    assert_int_equal(rtp_scene_append(&a, &b, "anim.obj", &e), RTP_OK);
    assert_int_equal(a.frame_count, 3);
    assert_int_equal(a.object_count, 1);
    rtp_scene_free(&a);
    rtp_scene_free(&b);

    /* Two animations: same count and step, or refused naming the layer. */
    animated_scene(&a, 3, 0.04);
    animated_scene(&b, 4, 0.04);
    expect_fail(rtp_scene_append(&a, &b, "b.pc2", &e), &e, RTP_ERR_USAGE, "layer b.pc2: 4 frames",
                "have 3");
    rtp_scene_free(&b);
    animated_scene(&b, 3, 0.05);
    memset(&e, 0, sizeof e); /* the first error is kept */
    expect_fail(rtp_scene_append(&a, &b, "b.pc2", &e), &e, RTP_ERR_USAGE, "layer b.pc2: a frame every 0.05 s",
                "every 0.04 s");
    rtp_scene_free(&b);
    animated_scene(&b, 3, 0.04 * (1 + 1e-12));
    assert_int_equal(rtp_scene_append(&a, &b, "b.pc2", &e), RTP_OK);
    assert_int_equal(a.object_count, 2);
    rtp_scene_free(&a);
    rtp_scene_free(&b);
}

int main(void)
{
    const char *d = rtp_test_tmpdir("test_import_simple");
    if (!d) {
        fprintf(stderr, "cannot create the test directory\n");
        return 1;
    }
    snprintf(g_dir, sizeof g_dir, "%s", d);
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_expand_inputs),
        cmocka_unit_test(test_obj_index_forms),
        cmocka_unit_test(test_obj_polygons),
        cmocka_unit_test(test_obj_objects_and_lexing),
        cmocka_unit_test(test_obj_normals),
        cmocka_unit_test(test_obj_malformed),
        cmocka_unit_test(test_import_files_refuses_nonfinite),
        cmocka_unit_test(test_obj_sequence_roundtrip),
        cmocka_unit_test(test_obj_topology_change),
        cmocka_unit_test(test_obj_classification),
        cmocka_unit_test(test_obj_speed),
        cmocka_unit_test(test_ply_mixed_all_encodings),
        cmocka_unit_test(test_ply_ascii_crlf_vertex_index),
        cmocka_unit_test(test_ply_errors),
        cmocka_unit_test(test_ply_truncation_sweep),
        cmocka_unit_test(test_ply_binary_bulk),
        cmocka_unit_test(test_ply_shared_bunny),
        cmocka_unit_test(test_ply_shared_horse),
        cmocka_unit_test(test_pc2_roundtrip),
        cmocka_unit_test(test_mdd_roundtrip),
        cmocka_unit_test(test_pointcache_mismatch),
        cmocka_unit_test(test_pointcache_truncation_sweep),
        cmocka_unit_test(test_pointcache_bulk),
        cmocka_unit_test(test_patch_sweep),
        cmocka_unit_test(test_obj_hostile_sweep),
        cmocka_unit_test(test_ply_many_properties),
        cmocka_unit_test(test_read_not_regular),
        cmocka_unit_test(test_scene_append_layers),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
