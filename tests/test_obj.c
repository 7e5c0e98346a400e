/* test_obj.c - the OBJ importer's parallel parser (format/import/obj.c)
 * against the previous one-pass importer (obj_reference.c): for every input
 * the same scene, bit for bit, or the same error message, whatever the
 * chunks a file is cut into (down to one per line) and the thread count.
 * Edge cases by name (relative indices across chunks, v//vn, CRLF, comments
 * and continuations, no newline at the end, malformed numbers with their
 * line), random files and sequences, and files large enough to be mapped
 * (one whose size is a whole number of pages). */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include "testutil.h"

#include "import_internal.h"
#include "obj_reference.h"
#include "rtp_file.h"
#include "rtp_import.h"

#include <omp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static char g_dir[4096];

static const char *tpath(const char *name) { return rtp_test_join(g_dir, name); }

static const char *write_bytes(const char *name, const char *data, size_t n)
{
    const char *p = tpath(name);
    assert_int_equal(rtp_test_write(p, data, n), 0);
    return p;
}

/* ---- scene comparison --------------------------------------------------- */

static int same_floats(const float *a, const float *b, size_t n)
{
    if (!a || !b) return a == b;
    return memcmp(a, b, n * sizeof(float)) == 0;
}

/* NULL when equal, else what differs. */
static const char *scene_diff(const rtp_scene *a, const rtp_scene *b)
{
    if (a->frame_count != b->frame_count) return "frame count";
    if (a->seconds_per_frame != b->seconds_per_frame) return "seconds per frame";
    if (a->object_count != b->object_count) return "object count";
    if (a->warning_count != b->warning_count) return "warning count";
    for (uint32_t i = 0; i < a->warning_count; i++)
        if (strcmp(a->warnings[i], b->warnings[i])) return "warning text";
    for (uint32_t i = 0; i < a->object_count; i++) {
        const rtp_object *x = &a->objects[i], *y = &b->objects[i];
        if (strcmp(x->name, y->name)) return "object name";
        if (!x->frames != !y->frames) return "per-frame meshes or not";
        if (x->frames) {
            for (uint32_t f = 0; f < a->frame_count; f++) {
                const rtp_frame_mesh *m = &x->frames[f], *n = &y->frames[f];
                if (m->vertex_count != n->vertex_count || m->triangle_count != n->triangle_count) return "frame mesh counts";
                if (!same_floats(m->positions, n->positions, (size_t)m->vertex_count * 3)) return "frame mesh positions";
                if (memcmp(m->indices, n->indices, (size_t)m->triangle_count * 12)) return "frame mesh indices";
            }
            continue;
        }
        if (x->vertex_count != y->vertex_count || x->triangle_count != y->triangle_count) return "counts";
        if (x->single_frame != y->single_frame) return "single_frame";
        const size_t nf = x->single_frame ? 1 : a->frame_count;
        if (!same_floats(x->positions, y->positions, nf * x->vertex_count * 3)) return "positions";
        if (!x->normals != !y->normals) return "normals or not";
        if (x->normals && !same_floats(x->normals, y->normals, nf * x->vertex_count * 3)) return "normals";
        if (memcmp(x->indices, y->indices, (size_t)x->triangle_count * 12)) return "indices";
    }
    return NULL;
}

static size_t g_compared, g_failed_inputs;

/* Imports paths with the reference and with the fast importer at 1 and 2
 * threads and every chunk size in the list; all must agree. */
static void compare_imports(const char *const *paths, uint32_t n, const char *what)
{
    rtp_scene ref;
    rtp_scene_init(&ref);
    rtp_error re = {0};
    const rtp_status rs = rtp_test_obj_reference(paths, n, NULL, &ref, &re);
    g_failed_inputs += rs != RTP_OK;
    /* Chunks of 1 byte cut a file at every line end it may be cut at. Two
     * threads only for a few: on a loaded machine every parallel region of
     * a tiny input waits for a second thread to be scheduled. */
    static const size_t chunkings[] = {0, 1, 2, 5, 13, 64, 1000};
    for (int threads = 1; threads <= 2; threads++) {
        omp_set_num_threads(threads);
        for (size_t c = 0; c < sizeof chunkings / sizeof chunkings[0]; c++) {
            if (threads == 2 && c != 0 && c != 1 && c != 4) continue;
            rtp_scene s;
            rtp_scene_init(&s);
            rtp_error e = {0};
            const rtp_status st = rtp_import_obj_chunked_(paths, n, NULL, chunkings[c], &s, &e);
            const char *diff = st != rs ? "status" : st ? (strcmp(e.message, re.message) ? "message" : NULL) : scene_diff(&ref, &s);
            if (diff)
                print_error("%s (%s, %d threads, chunks of %zu bytes): %s differs\n  reference: %d '%s'\n  fast:      %d '%s'\n",
                            what, paths[0], threads, chunkings[c], diff, rs, re.message, st, e.message);
            assert_null(diff);
            rtp_scene_free(&s);
            g_compared++;
        }
    }
    omp_set_num_threads(2);
    rtp_scene_free(&ref);
}

/* Imports text cut one chunk per line (2 threads) and returns the status,
 * with the message in e. */
static rtp_status import_text(const char *name, const char *text, rtp_scene *s, rtp_error *e)
{
    const char *p = write_bytes(name, text, strlen(text));
    compare_imports(&p, 1, name);
    rtp_scene_init(s);
    memset(e, 0, sizeof *e);
    return rtp_import_obj_chunked_(&p, 1, NULL, 1, s, e);
}

/* ---- edge cases by name ------------------------------------------------- */

static void test_obj_relative_indices_across_chunks(void **state)
{
    (void)state;
    /* With a chunk per line every negative index points into earlier
     * chunks; the object must come out as from one pass. */
    rtp_scene s;
    rtp_error e;
    assert_int_equal(import_text("rel.obj",
                                 "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\n"
                                 "f -3//-1 -2//-1 -1//-1\n"
                                 "v 1 1 0\nvn 0 1 0\n"
                                 "f -4//-2 -2//-2 -1//-1\n"
                                 "f 1 -3 4\n",
                                 &s, &e),
                     RTP_OK);
    assert_int_equal(s.object_count, 1);
    assert_int_equal(s.objects[0].triangle_count, 3);
    assert_int_equal(s.objects[0].vertex_count, 4);
    static const uint32_t want[] = {0, 1, 2, 0, 2, 3, 0, 1, 3};
    assert_memory_equal(s.objects[0].indices, want, sizeof want);
    assert_null(s.objects[0].normals); /* vertex 0 comes with two normals, the last face with none */
    rtp_scene_free(&s);
    /* Reaching before the file's start from a later chunk: the message
     * counts the vertices before the reference, in the whole file. */
    assert_int_equal(import_text("rel_bad.obj", "v 0 0 0\nv 1 0 0\n# c\nv 0 1 0\nf -1 -2 -4\nf 1 2 0\n", &s, &e),
                     RTP_ERR_INVALID);
    assert_non_null(strstr(e.message, "rel_bad.obj:5: vertex index -4 out of range (3 vertices so far)"));
    rtp_scene_free(&s);
    /* The earlier error wins: a relative index out of range on line 5
     * before a malformed number on line 6, in another chunk. */
    assert_int_equal(import_text("rel_first.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//-2 2//1 3//1\nv x 0 0\n",
                                 &s, &e),
                     RTP_ERR_INVALID);
    assert_non_null(strstr(e.message, "rel_first.obj:5: normal index -2 out of range (1 normals so far)"));
    rtp_scene_free(&s);
    /* Within one corner, the vertex index is checked before the normal's. */
    assert_int_equal(import_text("rel_order.obj", "v 0 0 0\nvn 0 0 1\nv 1 0 0\nv 0 1 0\nf -9//-9 2//1 3//1\n", &s, &e),
                     RTP_ERR_INVALID);
    assert_non_null(strstr(e.message, "rel_order.obj:5: vertex index -9 out of range (3 vertices so far)"));
    rtp_scene_free(&s);
}

static void test_obj_forms_crlf_comments(void **state)
{
    (void)state;
    rtp_scene s;
    rtp_error e;
    assert_int_equal(import_text("crlf.obj",
                                 "# comment line\r\n"
                                 "v 0 0 0\r\nv 1 0 0\r\nv 0 1 0\r\nv 1 1 0 # trailing\r\n"
                                 "vn 0 0 1\r\nvt 0.5 0.5\r\n"
                                 "\r\n"
                                 "# a comment that continues \\\r\n"
                                 "v 9 9 9 (swallowed by the comment)\r\n"
                                 "f 1//1 2//1 3//1\r\n"
                                 "f 2/1/1 4/1/1 \\\r\n"
                                 "   3/1/1\r\n",
                                 &s, &e),
                     RTP_OK);
    assert_int_equal(s.objects[0].vertex_count, 4);
    assert_int_equal(s.objects[0].triangle_count, 2);
    assert_non_null(s.objects[0].normals);
    rtp_scene_free(&s);
}

static void test_obj_no_trailing_newline(void **state)
{
    (void)state;
    rtp_scene s;
    rtp_error e;
    assert_int_equal(import_text("nonl.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3", &s, &e), RTP_OK);
    assert_int_equal(s.objects[0].triangle_count, 1);
    rtp_scene_free(&s);
    /* A backslash ending the file continues onto nothing: in a face it is
     * read as the next index, as it always was. */
    assert_int_equal(import_text("nonl2.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\\", &s, &e), RTP_ERR_INVALID);
    assert_non_null(strstr(e.message, "nonl2.obj:4: malformed face index"));
    rtp_scene_free(&s);
    assert_int_equal(import_text("nonl2b.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3 # end \\", &s, &e), RTP_OK);
    assert_int_equal(s.objects[0].triangle_count, 1);
    rtp_scene_free(&s);
    assert_int_equal(import_text("nonl3.obj", "v 0 0 0\r\nv 1 0 0\r\nv 0 1 0\r\nf 1 2 3\r", &s, &e), RTP_OK);
    rtp_scene_free(&s);
    assert_int_equal(import_text("nonl4.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nv 1", &s, &e), RTP_ERR_INVALID);
    assert_non_null(strstr(e.message, "nonl4.obj:5: missing coordinate"));
    rtp_scene_free(&s);
}

static void test_obj_malformed_numbers_line(void **state)
{
    (void)state;
    static const struct {
        const char *bad, *what;
    } cases[] = {
        {"v 1 2 3x", "malformed number"},   {"v 1 2.5.1 3", "malformed number"}, {"v 1e 2 3", "malformed number"},
        {"v 1 -- 3", "malformed number"},   {"v . 2 3", "malformed number"},     {"v 1 2 nan", "non-finite"},
        {"v 1 1e39 3", "non-finite"},       {"vn 0 0 x", "malformed number"},     {"f 1 2 3.5", "malformed face index"},
        {"f 1 2/x 3", "texture index"},     {"f 1 2 0", "vertex index 0"},        {"f 1//0 2 3", "normal index 0"},
    };
    char text[4096];
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        /* 40 good lines, then the bad one on line 41 */
        size_t n = 0;
        for (int l = 0; l < 40; l++) n += (size_t)snprintf(text + n, sizeof text - n, "v %d 0.%d 1e-%d\n", l, l, l % 9);
        snprintf(text + n, sizeof text - n, "%s\nv 0 0 0\nf 1 2 3\n", cases[i].bad);
        rtp_scene s;
        rtp_error e;
        assert_int_equal(import_text("malformed.obj", text, &s, &e), RTP_ERR_INVALID);
        if (!strstr(e.message, "malformed.obj:41: ") || !strstr(e.message, cases[i].what))
            print_error("case %zu: %s\n", i, e.message);
        assert_non_null(strstr(e.message, "malformed.obj:41: "));
        assert_non_null(strstr(e.message, cases[i].what));
        rtp_scene_free(&s);
    }
}

static void test_obj_numbers_like_strtof(void **state)
{
    (void)state;
    /* Numbers the fast path declines come out as strtof reads them. */
    rtp_scene s;
    rtp_error e;
    assert_int_equal(import_text("nums.obj",
                                 "v 0x1p-2 16777217 1.00000000000000000000001\n"
                                 "v -0 +.5 5.\n"
                                 "v 1e-40 3.4028234e38 0.1234567890123456789012\n"
                                 "f 1 2 3\n",
                                 &s, &e),
                     RTP_OK);
    const float *p = s.objects[0].positions;
    assert_true(p[0] == 0.25f && p[1] == 16777216.0f && p[2] == 1.0f);
    assert_true(p[3] == 0 && p[4] == 0.5f && p[5] == 5.0f);
    assert_true(p[7] == 3.4028234e38f);
    rtp_scene_free(&s);
}

/* ---- random inputs ------------------------------------------------------ */

typedef struct gen {
    uint64_t s;
    char *buf;
    size_t n, cap;
    int chaos;           /* 0: valid files; 1: anything goes */
    int nv, nn;          /* vertices / normals so far */
} gen;

static uint64_t rnd(gen *g)
{
    uint64_t z = (g->s += 0x9e3779b97f4a7c15ull);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return z ^ (z >> 31);
}

static int pick(gen *g, int n) { return (int)(rnd(g) % (uint64_t)n); }

static void put(gen *g, const char *fmt, ...)
{
    char tmp[256];
    va_list ap;
    va_start(ap, fmt);
    int k = vsnprintf(tmp, sizeof tmp, fmt, ap);
    va_end(ap);
    if (g->n + (size_t)k + 1 > g->cap) {
        g->cap = (g->n + (size_t)k + 1) * 2;
        g->buf = realloc(g->buf, g->cap);
        assert_non_null(g->buf);
    }
    memcpy(g->buf + g->n, tmp, (size_t)k);
    g->n += (size_t)k;
}

/* Between tokens: a blank, sometimes more, a tab, or a continuation. */
static void sep(gen *g)
{
    const int r = pick(g, 40);
    if (r < 32) put(g, " ");
    else if (r < 35) put(g, "\t ");
    else if (r < 37) put(g, "  ");
    else if (r < 38) put(g, " \\\n ");
    else if (r < 39) put(g, "\\\r\n");
    else put(g, "\v");
}

static void number(gen *g)
{
    const int r = pick(g, 100);
    const double x = (double)(rnd(g) >> 11) * 0x1p-53 * 200 - 100;
    if (r < 55) put(g, "%.9g", (double)(float)x);
    else if (r < 65) put(g, "%d", pick(g, 2001) - 1000);
    else if (r < 72) put(g, "%.6f", x);
    else if (r < 76) put(g, "%.3e", x);
    else if (r < 79) put(g, "%.25f", x / 7);
    else if (r < 81) put(g, "%s", (const char *[]){"-0", "+.5", ".5", "5.", "0.0", "1E2"}[pick(g, 6)]);
    else if (r < 83) put(g, "%s", (const char *[]){"16777217", "0x1p-3", "1e-40", "33554434", "0x10"}[pick(g, 5)]);
    else if (!g->chaos) put(g, "%.7g", x);
    else if (r < 90) put(g, "%s", (const char *[]){"1.2.3", "abc", "1e", "--1", "+", ".", "1x", "1e+", "0x"}[pick(g, 9)]);
    else if (r < 94) put(g, "%s", (const char *[]){"nan", "inf", "1e39", "-infinity", "NaN(1)"}[pick(g, 5)]);
    else put(g, "%.9g", x);
}

static void index_ref(gen *g, int count, int dangerous)
{
    const int r = pick(g, 100);
    if (count <= 0) count = 1;
    if (!dangerous || r < 80) {
        if (r & 1) put(g, "%d", 1 + pick(g, count));
        else put(g, "-%d", 1 + pick(g, count));
        return;
    }
    if (r < 86) put(g, "%d", count + 1 + pick(g, 3)); /* forward or out of range */
    else if (r < 92) put(g, "-%d", count + 1 + pick(g, 3));
    else if (r < 95) put(g, "0");
    else if (r < 97) put(g, "+%d", 1 + pick(g, count));
    else if (r < 98) put(g, "99999999999999");
    else put(g, "x");
}

static void face(gen *g)
{
    put(g, "f");
    const int k = g->chaos && pick(g, 20) == 0 ? pick(g, 3) : 3 + (pick(g, 4) == 0 ? pick(g, 3) : 0);
    const int form = pick(g, 4); /* v, v/t, v//n, v/t/n (mixed now and then) */
    for (int i = 0; i < k; i++) {
        sep(g);
        const int fm = pick(g, 10) == 0 ? pick(g, 4) : form;
        index_ref(g, g->nv, g->chaos);
        if (fm == 1) put(g, "/%d", 1 + pick(g, 3));
        if (fm == 2 || fm == 3) {
            if (fm == 3) put(g, "/%d", 1 + pick(g, 3));
            else put(g, "/");
            put(g, "/");
            if (g->nn <= 0 && !g->chaos) { /* a forward reference: a vn follows */
                put(g, "1");
                if (g->nn == 0) g->nn = -1;
            } else {
                index_ref(g, g->nn > 0 ? g->nn : 1, g->chaos);
            }
        }
    }
}

static void line_end(gen *g)
{
    const int r = pick(g, 50);
    if (r < 2) put(g, " # trailing %d", r);
    const int e = pick(g, 50);
    if (e < 40) put(g, "\n");
    else if (e < 48) put(g, "\r\n");
    else if (e < 49 && g->chaos) put(g, "\r \n");
    else put(g, "\n\n");
}

static void random_file(gen *g, int lines)
{
    g->n = 0;
    g->nv = g->nn = 0;
    for (int l = 0; l < lines; l++) {
        if (pick(g, 10) == 0) put(g, "%s", (const char *[]){" ", "\t", "  "}[pick(g, 3)]);
        const int r = pick(g, 100);
        if (r < 40 || g->nv < 3) {
            put(g, "v");
            for (int k = 0; k < 3; k++) sep(g), number(g);
            if (pick(g, 15) == 0) sep(g), number(g);
            g->nv++;
        } else if (r < 48 || g->nn < 0) {
            put(g, "vn");
            for (int k = 0; k < 3; k++) sep(g), number(g);
            g->nn = g->nn < 0 ? 1 : g->nn + 1;
        } else if (r < 52) {
            put(g, "vt 0.5 0.25");
        } else if (r < 80) {
            face(g);
        } else if (r < 84) {
            const int o = pick(g, 5);
            put(g, "%s", (const char *[]){"o part", "o", "o  spaced name  ", "o Alpha", "o part"}[o]);
        } else if (r < 90) {
            put(g, "%s", (const char *[]){"# comment", "g grp", "s off", "usemtl m", "mtllib a.mtl", "l 1 2"}[pick(g, 6)]);
        } else if (r < 93) {
            put(g, "# comment that continues \\");
        } else if (r < 95 && g->chaos) {
            put(g, "%s", (const char *[]){"v\\", "vx 1 2 3", "f", "o\\", "\\", "x"}[pick(g, 6)]);
        } else if (r < 96 && g->chaos) {
            put(g, "v 1 2 3");
            put(g, "%c", 0); /* a NUL inside the file */
        } else {
            put(g, "v 0 0 0");
            g->nv++;
        }
        if (l + 1 < lines || pick(g, 3)) line_end(g);
    }
    if (g->nn < 0) put(g, "vn 0 0 1\n"); /* the forward normal reference */
}

static void test_obj_random_files(void **state)
{
    (void)state;
    gen g = {12345, NULL, 0, 0, 0, 0, 0};
    char name[64];
    const size_t before = g_failed_inputs;
    for (int i = 0; i < 1000; i++) {
        g.chaos = i % 3 == 2;
        random_file(&g, 1 + pick(&g, 60));
        snprintf(name, sizeof name, "random_%d.obj", i % 7);
        const char *p = write_bytes(name, g.buf, g.n);
        compare_imports(&p, 1, "random file");
    }
    /* both outcomes must be well represented */
    const size_t failed = g_failed_inputs - before;
    print_message("1000 random files: %zu refused, %zu imports compared\n", failed, g_compared);
    assert_true(failed > 150 && failed < 850);
    free(g.buf);
}

static void test_obj_random_sequences(void **state)
{
    (void)state;
    gen g = {777, NULL, 0, 0, 0, 0, 0};
    for (int i = 0; i < 120; i++) {
        const uint32_t frames = 2 + (uint32_t)pick(&g, 4);
        const char *paths[8];
        char names[8][64];
        const uint64_t seed = rnd(&g);
        for (uint32_t f = 0; f < frames; f++) {
            /* frames alike in structure most of the time, a bad one now and then */
            gen h = {pick(&g, 3) ? seed : rnd(&g), NULL, 0, 0, pick(&g, 6) == 0, 0, 0};
            random_file(&h, 20);
            snprintf(names[f], sizeof names[f], "seq%d_%04u.obj", i % 3, f);
            paths[f] = strcpy(malloc(4096), write_bytes(names[f], h.buf, h.n));
            free(h.buf);
        }
        compare_imports(paths, frames, "random sequence");
        for (uint32_t f = 0; f < frames; f++) free((void *)paths[f]);
    }
    free(g.buf);
}

/* ---- mapped files ------------------------------------------------------- */

static void test_obj_mapped_files(void **state)
{
    (void)state;
    /* Above RTP_MAP_MIN the file is mapped, not read: one exactly a whole
     * number of pages long (its NUL is the page after it) ending without a
     * newline, one with relative indices cut into default-sized chunks. */
    const long page = sysconf(_SC_PAGESIZE);
    const size_t size = ((RTP_MAP_MIN + 4096) / (size_t)page + 1) * (size_t)page;
    char *text = malloc(size + 64);
    assert_non_null(text);
    size_t n = 0;
    int nv = 0;
    while (n + 200 < size) {
        n += (size_t)snprintf(text + n, 200, "v %d.5 %d.25 -%d.125\n", nv % 1000, nv % 77, nv % 13);
        nv++;
        if (nv >= 3 && nv % 2) n += (size_t)snprintf(text + n, 200, "f -1 -2 %d\n", nv - 2);
    }
    /* pad with a comment to the exact size, then a face without newline */
    const char *tail = "\nf 1 2 3";
    memset(text + n, '#', size - n - strlen(tail));
    memcpy(text + size - strlen(tail), tail, strlen(tail));
    const char *p = write_bytes("mapped.obj", text, size);
    rtp_file_map m;
    rtp_error e = {0};
    assert_int_equal(rtp_map_file(p, &m, &e), RTP_OK);
    assert_int_equal(m.size, size);
    assert_non_null(m.map_base); /* mapped, not read */
    assert_int_equal(m.data[size], 0);
    rtp_unmap_file(&m);
    compare_imports(&p, 1, "mapped file");
    /* A 9 MB file (three default chunks) of relative faces. */
    const size_t big = 9u << 20;
    char *t2 = malloc(big + 256);
    assert_non_null(t2);
    n = 0;
    nv = 0;
    while (n < big) {
        n += (size_t)snprintf(t2 + n, 256, "v %.9g %.9g %.9g\nv %d 1 2\n", nv * 0.001, nv * 0.5, -nv * 0.25, nv);
        nv += 2;
        if (nv > 8) n += (size_t)snprintf(t2 + n, 256, "f -1 -5 -8/1/1 -3//1\n");
        if (nv == 40) n += (size_t)snprintf(t2 + n, 256, "vn 0 0 1\n");
    }
    p = write_bytes("big.obj", t2, n);
    compare_imports(&p, 1, "big file");
    free(t2);
    free(text);
}

/* ---- progress ----------------------------------------------------------- */

typedef struct progress_log {
    uint64_t last_done, total, calls;
    int monotone, same_total;
} progress_log;

static void on_progress(void *user, const char *stage, uint64_t done, uint64_t total)
{
    progress_log *l = user;
    assert_string_equal(stage, "import");
    if (l->calls && (done < l->last_done || total != l->total)) l->monotone = 0;
    l->last_done = done;
    l->total = total;
    l->calls++;
}

static void test_obj_progress(void **state)
{
    (void)state;
    const char *paths[40];
    char name[64];
    for (int f = 0; f < 40; f++) {
        snprintf(name, sizeof name, "prog_%04d.obj", f);
        char text[128];
        snprintf(text, sizeof text, "v 0 0 0\nv 1 0 %d\nv 0 1 0\nf 1 2 3\n", f);
        paths[f] = strcpy(malloc(4096), write_bytes(name, text, strlen(text)));
    }
    progress_log l = {0, 0, 0, 1, 1};
    rtp_import_options opt;
    memset(&opt, 0, sizeof opt);
    opt.progress.fn = on_progress;
    opt.progress.user = &l;
    rtp_scene s;
    rtp_scene_init(&s);
    rtp_error e = {0};
    assert_int_equal(rtp_import_obj_sequence(paths, 40, &opt, &s, &e), RTP_OK);
    assert_true(l.monotone);
    assert_true(l.calls >= 2);
    assert_int_equal(l.total, 40);
    assert_int_equal(l.last_done, 40);
    rtp_scene_free(&s);
    for (int f = 0; f < 40; f++) free((void *)paths[f]);
}

int main(void)
{
    snprintf(g_dir, sizeof g_dir, "%s", rtp_test_tmpdir("test_obj"));
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_obj_relative_indices_across_chunks),
        cmocka_unit_test(test_obj_forms_crlf_comments),
        cmocka_unit_test(test_obj_no_trailing_newline),
        cmocka_unit_test(test_obj_malformed_numbers_line),
        cmocka_unit_test(test_obj_numbers_like_strtof),
        cmocka_unit_test(test_obj_random_files),
        cmocka_unit_test(test_obj_random_sequences),
        cmocka_unit_test(test_obj_mapped_files),
        cmocka_unit_test(test_obj_progress),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
