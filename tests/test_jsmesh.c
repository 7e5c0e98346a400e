/* test_jsmesh.c - the JavaScript / JSON mesh module reader (npm "bunny"
 * shape): accepted spellings and object forms, every refusal with its
 * file:line, truncation and byte-patch sweeps, and the shared npm bunny.
 *
 * rtp_import_jsmesh is called directly (declared in rtp_jsmesh.h), so the
 * test does not depend on import.c's dispatch. */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include "testutil.h"

#include "rtp_jsmesh.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

static char g_dir[4096];

static const char *tpath(const char *name) { return rtp_test_join(g_dir, name); }
static const char *write_text(const char *name, const char *text) { return rtp_test_write_text(g_dir, name, text); }

static rtp_status import_js(const char *path, rtp_scene *s, rtp_error *e)
{
    rtp_scene_init(s);
    memset(e, 0, sizeof *e);
    return rtp_import_jsmesh(path, NULL, s, e);
}

static void expect_pos(const float *p, float x, float y, float z)
{
    if (!(p[0] == x && p[1] == y && p[2] == z))
        print_error("position (%.9g %.9g %.9g), want (%.9g %.9g %.9g)\n", p[0], p[1], p[2], x, y, z);
    assert_true(p[0] == x && p[1] == y && p[2] == z);
}

static void expect_tris(const rtp_object *o, const uint32_t *want, uint32_t nt)
{
    assert_int_equal(o->triangle_count, nt);
    for (uint32_t i = 0; i < nt * 3; i++) {
        if (o->indices[i] != want[i]) print_error("index %u: %u, want %u\n", i, o->indices[i], want[i]);
        assert_int_equal(o->indices[i], want[i]);
    }
}

/* ---- accepted files ------------------------------------------------------ */

static void test_bunny_shape(void **state)
{
    (void)state;
    /* Exactly the npm package's layout: no spaces, no semicolons, LF at the end. */
    const char *p = write_text("quad.js",
                               "exports.positions=[[0,0,0],[1,0,0],[1,1,0],[-0.5,1.25,2.5e-1]]\n"
                               "exports.cells=[[0,1,2],[0,2,3]]\n");
    rtp_scene s;
    rtp_error e;
    assert_int_equal(import_js(p, &s, &e), RTP_OK);
    assert_int_equal(s.frame_count, 1);
    assert_true(s.seconds_per_frame > 0);
    assert_int_equal(s.object_count, 1);
    const rtp_object *o = &s.objects[0];
    assert_string_equal(o->name, "quad");
    assert_null(o->frames);
    assert_null(o->normals);
    assert_int_equal(o->vertex_count, 4);
    expect_pos(o->positions, 0, 0, 0);
    expect_pos(o->positions + 9, -0.5f, 1.25f, 0.25f);
    static const uint32_t want[] = {0, 1, 2, 0, 2, 3};
    expect_tris(o, want, 2);
    assert_int_equal(s.warning_count, 0);
    assert_int_equal(rtp_scene_validate(&s, &e), RTP_OK);
    assert_int_equal(rtp_scene_classify(&s, 1e-4, &e), RTP_OK);
    assert_int_equal(s.objects[0].cls, RTP_CLASS_STATIC);
    rtp_scene_free(&s);
}

static void test_other_spellings(void **state)
{
    (void)state;
    /* BOM, CRLF, comments, module.exports, spaces around every token,
     * semicolons, cells first, a pentagon (fan), exponents, -0. */
    const char *p = write_text("spelled.js",
                               "\xEF\xBB\xBF// generated\r\n"
                               "/* a block\n   comment */ module . exports . cells = [ [ 0 , 1 , 2 , 3 , 4 ] ,\n"
                               "  [4,3,2] ] ;\n"
                               "exports.positions = [\n"
                               "  [ 1E2 , -0 , 0.5e+1 ], // trailing comment\n"
                               "  [1e-2, 2, 3], [0, 0, 1], [-1.5, 7, 8], [9, 10, 11]\n"
                               "];\n");
    rtp_scene s;
    rtp_error e;
    rtp_status st = import_js(p, &s, &e);
    if (st) print_error("%s\n", e.message);
    assert_int_equal(st, RTP_OK);
    const rtp_object *o = &s.objects[0];
    assert_string_equal(o->name, "spelled");
    assert_int_equal(o->vertex_count, 5);
    expect_pos(o->positions, 100, 0, 5);
    expect_pos(o->positions + 3, 0.01f, 2, 3);
    static const uint32_t want[] = {0, 1, 2, 0, 2, 3, 0, 3, 4, 4, 3, 2};
    expect_tris(o, want, 4);
    rtp_scene_free(&s);
}

static void test_names(void **state)
{
    (void)state;
    const char *text = "exports.positions=[[0,0,0],[1,0,0],[0,1,0]]\nexports.cells=[[0,1,2]]\n";
    char dir[sizeof g_dir + 64];
    snprintf(dir, sizeof dir, "%s/my-package", g_dir);
    mkdir(dir, 0777);
    const char *p = write_text("my-package/index.js", text);
    rtp_scene s;
    rtp_error e;
    assert_int_equal(import_js(p, &s, &e), RTP_OK);
    assert_string_equal(s.objects[0].name, "my-package");
    rtp_scene_free(&s);
    p = write_text("tri.mesh.js", text);
    assert_int_equal(import_js(p, &s, &e), RTP_OK);
    assert_string_equal(s.objects[0].name, "tri.mesh");
    rtp_scene_free(&s);
    /* Empty arrays: a valid module with nothing to draw, one warning. */
    p = write_text("empty.js", "exports.positions=[]\nexports.cells=[]\n");
    assert_int_equal(import_js(p, &s, &e), RTP_OK);
    assert_int_equal(s.objects[0].vertex_count, 0);
    assert_int_equal(s.objects[0].triangle_count, 0);
    assert_int_equal(s.warning_count, 1);
    assert_non_null(strstr(s.warnings[0], "no triangles"));
    rtp_scene_free(&s);
}

static void test_object_forms(void **state)
{
    (void)state;
    /* A .json file (import.c sends .json here too), cells first. */
    const char *p = write_text("mesh.json",
                               "{\n  \"cells\": [[0, 1, 2], [0, 2, 3]],\n"
                               "  \"positions\": [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.5]]\n}\n");
    rtp_scene s;
    rtp_error e;
    rtp_status st = import_js(p, &s, &e);
    if (st) print_error("%s\n", e.message);
    assert_int_equal(st, RTP_OK);
    assert_string_equal(s.objects[0].name, "mesh");
    assert_int_equal(s.objects[0].vertex_count, 4);
    expect_pos(s.objects[0].positions + 9, 0, 1, 0.5f);
    static const uint32_t want[] = {0, 1, 2, 0, 2, 3};
    expect_tris(&s.objects[0], want, 2);
    rtp_scene_free(&s);
    /* module.exports = {...}: bare or quoted keys, optional semicolon. */
    p = write_text("obj.js", "module.exports = {positions: [[0,0,0],[1,0,0],[0,1,0]], \"cells\": [[2,1,0]]};\n");
    st = import_js(p, &s, &e);
    if (st) print_error("%s\n", e.message);
    assert_int_equal(st, RTP_OK);
    assert_int_equal(s.objects[0].triangle_count, 1);
    assert_int_equal(s.objects[0].indices[0], 2);
    rtp_scene_free(&s);
}

/* ---- refusals ------------------------------------------------------------ */

typedef struct bad_case {
    const char *text;
    const char *want;  /* substring of the message */
    unsigned line;
} bad_case;

static void test_malformed(void **state)
{
    (void)state;
    static const bad_case cases[] = {
        {"", "end of file without exports.positions", 1},
        {"\n\n", "end of file without exports.positions", 3},
        {"var x = 1\n", "expected exports.positions or exports.cells, found 'var'", 1},
        {"exports.normals=[]\n", "unexpected export 'normals'", 1},
        {"exports.positions=[[0,0,0]]\n", "end of file without exports.cells", 2},
        {"exports.cells=[[0,1,2]]\n", "end of file without exports.positions", 2},
        {"exports.positions=[]\nexports.positions=[]\n", "exports.positions assigned twice", 2},
        {"exports.positions=[[0,0]]", "expected ',' between coordinates", 1},
        {"exports.positions=[[0,0,0,0]]", "expected ']' after z", 1},
        {"exports.positions=[[0,0,0],]", "expected '[' to open a position, found ']'", 1},
        {"exports.positions=[[0,0,0]\n", "expected ',' or ']' after a position, found end of file", 2},
        {"exports.positions=[[NaN,0,0]]", "expected a number (position 0), found 'N'", 1},
        {"exports.positions=[[0,0,0],\n[Infinity,0,0]]", "expected a number (position 1)", 2},
        {"exports.positions=[[1e39,0,0]]", "not finite in single precision", 1},
        {"exports.positions=[[1.,0,0]]", "no digit after '.'", 1},
        {"exports.positions=[[.5,0,0]]", "expected a number", 1},
        {"exports.positions=[[1e,0,0]]", "no digit in the exponent", 1},
        {"exports.positions=[[+1,0,0]]", "expected a number", 1},
        {"exports.positions=[[0x10,0,0]]", "malformed number", 1},
        {"exports.positions=[[01,0,0]]", "malformed number", 1},
        {"exports.positions=[[0,0,0]]\nexports.cells=[[0,0,01]]", "leading zero", 2},
        {"exports.positions=[[0,0,0]]\nexports.cells=[[0,-1,0]]", "cell 0: negative index", 2},
        {"exports.positions=[[0,0,0]]\nexports.cells=[[0,1.5,0]]", "not a plain integer", 2},
        {"exports.positions=[[0,0,0]]\nexports.cells=[[0,1e2,0]]", "not a plain integer", 2},
        {"exports.positions=[[0,0,0]]\nexports.cells=[[0,99999999999,0]]", "index too large", 2},
        {"exports.positions=[[0,0,0],[1,0,0],[0,1,0]]\nexports.cells=[[0,1,2],\n[0,1,3]]",
         "cell 1: index 3 out of range (3 positions)", 3},
        /* Cells first: the error names the first offending cell's line. */
        {"exports.cells=[[0,1,2],\n[5,1,2],\n[0,1,9],\n[0,1,7]]\nexports.positions=[[0,0,0],[1,0,0],[0,1,0]]",
         "cell 1: index 5 out of range (3 positions)", 2},
        {"exports.cells=[[0,1,2],\n[2,1,0],\n[0,1,9]]\nexports.positions=[[0,0,0],[1,0,0],[0,1,0],[1,1,1]]",
         "cell 2: index 9 out of range (4 positions)", 3},
        {"exports.positions=[[0,0,0]]\nexports.cells=[\n[0,0]]", "cell 0 has 2 indices; a face needs at least 3", 3},
        {"exports.positions=[[0,0,0]]\nexports.cells=[[0]]", "cell 0 has 1 index", 2},
        {"exports.positions=[[0,0,0]]\nexports.cells=[[]]", "cell 0: expected an index, found ']'", 2},
        {"exports.positions=[[0,0,0]]\nexports.cells=[[0,0,0]] x",
         "expected exports.positions or exports.cells, found 'x'", 2},
        {"exports.positions=[[0,0,0]]\nexports.cells=[[0,0,0]];;",
         "expected exports.positions or exports.cells, found ';'", 2},
        {"exports.positions=[[0,0,0]] /* never\nclosed", "unterminated comment (opened on line 1)", 2},
        {"exports.positions=[[0,0,0]]\n\x01", "found byte 0x01", 2},
        {"exports.positions = {}", "expected '[' to open exports.positions, found '{'", 1},
        {"exports.positions [[0,0,0]]", "expected '=' after exports.positions", 1},
        {"module=[]", "expected '.' after 'module', found '='", 1},
        {"module.positions=[]", "expected exports.positions or exports.cells, found 'positions'", 1},
        {"exports=[]", "expected '.' after 'exports', found '='", 1},
        {"module.\n7", "expected 'exports' after 'module.', found '7'", 2},
        {"exports.positions=[[0,0,0]]\nexports.cells=[[0,0,0]\n,[0,0,0]", "after a cell, found end of file", 3},
        /* Object forms. */
        {"{}", "expected a key (\"positions\" or \"cells\"), found '}'", 1},
        {"{positions: []}", "expected a key (\"positions\" or \"cells\"), found 'p'", 1},
        {"{\"positions\": [[0,0,0]]}", "the object has no cells", 1},
        {"{\"cells\": []}\n", "the object has no positions", 2},
        {"{\"positions\": [], \"normals\": []}", "unexpected key 'normals'", 1},
        {"{\"positions\": [], \"positions\": []}", "duplicate key 'positions'", 1},
        {"{\"positions\" []}", "expected ':' after the key positions", 1},
        {"{\"positions\": [], \"cells\": [],}", "expected a key", 1},
        {"{\"positions\": [], \"cells\": []", "expected ',' or '}' after a member, found end of file", 1},
        {"{\"positions\": [], \"cells\": []} []", "expected the end of the file after the object, found '['", 1},
        {"{\"posi\ntions\": []}", "unterminated string in a key", 1},
        {"{\"pos\\u0069tions\": []}", "escape sequence in a key", 1},
        {"{\"positions", "unterminated string in a key", 1},
        {"module.exports = [[0,0,0]]", "expected '{' to open the object, found '['", 1},
        {"module.exports = {positions: [], cells: []} module.exports = {}",
         "module.exports assigned after exports.positions", 1},
        {"exports.positions=[]\nmodule.exports = {cells: []}", "module.exports assigned after exports.positions", 2},
        {"module.exports = {cells: [[0,0,0]], positions: [[0,0,0]]}\nexports.cells=[]", "exports.cells assigned twice", 2},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        char name[32];
        snprintf(name, sizeof name, "bad_%02zu.js", i);
        const char *p = write_text(name, cases[i].text);
        char want_place[64];
        snprintf(want_place, sizeof want_place, "%s:%u: ", name, cases[i].line);
        rtp_scene s;
        rtp_error e;
        rtp_status st = import_js(p, &s, &e);
        if (st != RTP_ERR_INVALID || !strstr(e.message, cases[i].want) || !strstr(e.message, want_place))
            print_error("case %zu: status %d, message '%s'; want '%s' and '%s'\n", i, st, e.message, want_place,
                        cases[i].want);
        assert_int_equal(st, RTP_ERR_INVALID);
        assert_int_equal(e.code, RTP_ERR_INVALID);
        assert_non_null(strstr(e.message, want_place));
        assert_non_null(strstr(e.message, cases[i].want));
        rtp_scene_free(&s);
    }
    /* A NUL byte inside the file is just another wrong character. */
    const char *p = tpath("nul.js");
    static const char nul_text[] = "exports.positions=[[0,0,\0]]";
    assert_int_equal(rtp_test_write(p, nul_text, sizeof nul_text - 1), 0);
    rtp_scene s;
    rtp_error e;
    assert_int_equal(import_js(p, &s, &e), RTP_ERR_INVALID);
    assert_non_null(strstr(e.message, "nul.js:1: expected a number (position 0), found byte 0x00"));
    rtp_scene_free(&s);
    /* A missing file is an I/O error naming it. */
    assert_int_equal(import_js(tpath("missing.js"), &s, &e), RTP_ERR_IO);
    assert_non_null(strstr(e.message, "missing.js"));
    rtp_scene_free(&s);
}

/* ---- hostile input sweeps --------------------------------------------------- */

static const char g_sweep_text[] =
    "// sweep\n"
    "exports.positions=[[1.5,-2,3e-1],[0,1,0],\n[4,5,6],[7.25,8,9]];\n"
    "/* c */ exports.cells=[[0,1,2],[3,2,1,0]];\n";

/* Every proper prefix fails cleanly, except the ones that already hold the
 * whole second array (only trailing ';', comment-free space may be cut). */
static void test_truncation_sweep(void **state)
{
    (void)state;
    const size_t n = sizeof g_sweep_text - 1;
    const char *full_end = strrchr(g_sweep_text, ']') + 1;
    const size_t complete = (size_t)(full_end - g_sweep_text);
    const char *p = tpath("sweep.js");
    for (size_t len = 0; len <= n; len++) {
        assert_int_equal(rtp_test_write(p, g_sweep_text, len), 0);
        rtp_scene s;
        rtp_error e;
        rtp_status st = import_js(p, &s, &e);
        if (len >= complete) {
            if (st) print_error("length %zu: %s\n", len, e.message);
            assert_int_equal(st, RTP_OK);
            assert_int_equal(s.objects[0].vertex_count, 4);
            assert_int_equal(s.objects[0].triangle_count, 3);
            assert_int_equal(rtp_scene_validate(&s, &e), RTP_OK);
        } else {
            if (st != RTP_ERR_INVALID || !strstr(e.message, "sweep.js:"))
                print_error("length %zu: status %d, '%s'\n", len, st, e.message);
            assert_int_equal(st, RTP_ERR_INVALID);
            assert_non_null(strstr(e.message, "sweep.js:"));
        }
        rtp_scene_free(&s);
    }
}

static void test_json_truncation_sweep(void **state)
{
    (void)state;
    static const char text[] = "{\"positions\":[[0,0,0],[1,0,0],[0,1,0]],\n\"cells\":[[0,1,2]]}\n";
    const size_t n = sizeof text - 1;
    const char *p = tpath("sweep.json");
    for (size_t len = 0; len <= n; len++) {
        assert_int_equal(rtp_test_write(p, text, len), 0);
        rtp_scene s;
        rtp_error e;
        rtp_status st = import_js(p, &s, &e);
        if (len >= n - 1) {
            if (st) print_error("length %zu: %s\n", len, e.message);
            assert_int_equal(st, RTP_OK);
            assert_int_equal(s.objects[0].triangle_count, 1);
        } else {
            if (st != RTP_ERR_INVALID || !strstr(e.message, "sweep.json:"))
                print_error("length %zu: status %d, '%s'\n", len, st, e.message);
            assert_int_equal(st, RTP_ERR_INVALID);
            assert_non_null(strstr(e.message, "sweep.json:"));
        }
        rtp_scene_free(&s);
    }
}

/* Every byte replaced by each of a few troublemakers: a clean failure, or a
 * scene that passes validation. */
static void test_patch_sweep(void **state)
{
    (void)state;
    static const char patches[] = {0, '\n', '[', ']', ',', '9', '-', '.', 'e', '/', '*', ';', 'x', (char)0xff};
    const size_t n = sizeof g_sweep_text - 1;
    char buf[sizeof g_sweep_text];
    const char *p = tpath("patch.js");
    unsigned ok = 0, refused = 0;
    for (size_t i = 0; i < n; i++) {
        for (size_t k = 0; k < sizeof patches; k++) {
            memcpy(buf, g_sweep_text, n);
            buf[i] = patches[k];
            assert_int_equal(rtp_test_write(p, buf, n), 0);
            rtp_scene s;
            rtp_error e;
            rtp_status st = import_js(p, &s, &e);
            if (st == RTP_OK) {
                assert_int_equal(s.object_count, 1);
                assert_int_equal(rtp_scene_validate(&s, &e), RTP_OK);
                ok++;
            } else {
                if (st != RTP_ERR_INVALID || !strstr(e.message, "patch.js:"))
                    print_error("byte %zu = 0x%02x: status %d, '%s'\n", i, (unsigned char)patches[k], st, e.message);
                assert_int_equal(st, RTP_ERR_INVALID);
                assert_non_null(strstr(e.message, "patch.js:"));
                refused++;
            }
            rtp_scene_free(&s);
        }
    }
    assert_true(ok > 0 && refused > 0);
}

/* Deep or long input is handled without recursion or quadratic growth. */
static void test_long_cell(void **state)
{
    (void)state;
    const uint32_t nv = 20000;
    size_t cap = (size_t)nv * 24 + 128;
    char *text = malloc(cap);
    assert_non_null(text);
    size_t len = (size_t)snprintf(text, cap, "exports.positions=[");
    for (uint32_t i = 0; i < nv; i++)
        len += (size_t)snprintf(text + len, cap - len, "%s[%u,%u,0]", i ? "," : "", i % 100, i / 100);
    len += (size_t)snprintf(text + len, cap - len, "]\nexports.cells=[[");
    for (uint32_t i = 0; i < nv; i++) len += (size_t)snprintf(text + len, cap - len, "%s%u", i ? "," : "", i);
    len += (size_t)snprintf(text + len, cap - len, "]]\n");
    assert_true(len < cap);
    const char *p = tpath("long.js");
    assert_int_equal(rtp_test_write(p, text, len), 0);
    free(text);
    rtp_scene s;
    rtp_error e;
    assert_int_equal(import_js(p, &s, &e), RTP_OK);
    assert_int_equal(s.objects[0].vertex_count, nv);
    assert_int_equal(s.objects[0].triangle_count, nv - 2);
    const uint32_t *last = s.objects[0].indices + (size_t)(nv - 3) * 3;
    assert_true(last[0] == 0 && last[1] == nv - 2 && last[2] == nv - 1);
    rtp_scene_free(&s);
}

/* ---- the shared npm bunny ------------------------------------------------------ */

static void test_shared_bunny(void **state)
{
    (void)state;
    const char *p = rtp_test_shared_file("static/bunny-npm/index.js");
    if (!p) skip();
    rtp_scene s;
    rtp_error e;
    rtp_status st = import_js(p, &s, &e);
    if (st) print_error("%s\n", e.message);
    assert_int_equal(st, RTP_OK);
    assert_int_equal(s.object_count, 1);
    const rtp_object *o = &s.objects[0];
    assert_string_equal(o->name, "bunny-npm");
    assert_int_equal(o->vertex_count, 1839);
    assert_int_equal(o->triangle_count, 3674);
    /* First position and last cell of the file. */
    expect_pos(o->positions, 1.301895f, 0.122622f, 2.550061f);
    const uint32_t *t = o->indices + (size_t)(o->triangle_count - 1) * 3;
    assert_true(t[0] == 816 && t[1] == 589 && t[2] == 1838);
    assert_int_equal(s.warning_count, 0);
    assert_int_equal(rtp_scene_validate(&s, &e), RTP_OK);
    rtp_scene_free(&s);
}

int main(void)
{
    const char *d = rtp_test_tmpdir("test_jsmesh");
    if (!d) {
        fprintf(stderr, "cannot create the test directory\n");
        return 1;
    }
    snprintf(g_dir, sizeof g_dir, "%s", d);
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_bunny_shape),
        cmocka_unit_test(test_other_spellings),
        cmocka_unit_test(test_names),
        cmocka_unit_test(test_object_forms),
        cmocka_unit_test(test_malformed),
        cmocka_unit_test(test_truncation_sweep),
        cmocka_unit_test(test_json_truncation_sweep),
        cmocka_unit_test(test_patch_sweep),
        cmocka_unit_test(test_long_cell),
        cmocka_unit_test(test_shared_bunny),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
