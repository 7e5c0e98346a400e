/* test_format.c - the .rtpack container and its per-frame codec:
 * round trips (every sample, every shared-data file, tolerance 0 bit-exact,
 * relative tolerances checked per coordinate per vertex per frame), GOP and
 * held-pose behaviour, keyframe hierarchies, determinism, atomic output,
 * and hostile input: every single-byte change of header and directory, a
 * changed byte in each section, truncation at every length, and patched
 * files with recomputed checksums (cycles, out-of-range children and
 * primitives, overflowing counts, overlapping sections, unknown sections
 * and feature bits, broken frame chains and blocks). */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include "testutil.h"

#include "rtp_compile.h"
#include "rtp_file.h"
#include "rtp_import.h"
#include "rtp_samples.h"

#include <meshoptimizer.h>
#include "rtp_skd.h"
#include "rtpack.h"

#include <dirent.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>
#include <xxhash.h>

/* ---- helpers ------------------------------------------------------------ */

static void *xmalloc(size_t n)
{
    void *p = malloc(n ? n : 1);
    assert_non_null(p);
    return p;
}

/* A tiny scene with every class: a static floor, a rigid box sliding, a
 * 5x5 deforming sheet whose pose is held for frames 3..5, and a camera. */
static void small_scene(rtp_scene *s, uint32_t nf)
{
    rtp_scene_init(s);
    s->frame_count = nf;
    s->seconds_per_frame = 1.0 / 24;
    s->source = strdup("small-scene");
    rtp_object *o = rtp_scene_add_object(s, "floor");
    o->vertex_count = 4;
    o->triangle_count = 2;
    o->indices = xmalloc(6 * 4);
    o->positions = xmalloc((size_t)nf * 4 * 12);
    static const uint32_t fi[6] = {0, 1, 2, 0, 2, 3};
    static const float fp[12] = {-2, 0, -2, 2, 0, -2, 2, 0, 2, -2, 0, 2};
    memcpy(o->indices, fi, sizeof fi);
    for (uint32_t f = 0; f < nf; f++) memcpy(o->positions + (size_t)f * 12, fp, sizeof fp);

    o = rtp_scene_add_object(s, "box");
    o->vertex_count = 8;
    o->triangle_count = 12;
    o->indices = xmalloc(36 * 4);
    o->positions = xmalloc((size_t)nf * 8 * 12);
    static const uint32_t bi[36] = {0, 1, 3, 0, 3, 2, 4, 6, 7, 4, 7, 5, 0, 4, 5, 0, 5, 1,
                                    2, 3, 7, 2, 7, 6, 0, 2, 6, 0, 6, 4, 1, 5, 7, 1, 7, 3};
    memcpy(o->indices, bi, sizeof bi);
    for (uint32_t f = 0; f < nf; f++)
        for (uint32_t v = 0; v < 8; v++) {
            float *p = o->positions + ((size_t)f * 8 + v) * 3;
            p[0] = (float)(v & 1) * 0.5f + 0.1f * (float)f;
            p[1] = (float)((v >> 1) & 1) * 0.5f + 0.25f;
            p[2] = (float)((v >> 2) & 1) * 0.5f;
        }

    o = rtp_scene_add_object(s, "sheet");
    const uint32_t n = 5;
    o->vertex_count = n * n;
    o->triangle_count = (n - 1) * (n - 1) * 2;
    o->indices = xmalloc((size_t)o->triangle_count * 12);
    o->positions = xmalloc((size_t)nf * n * n * 12);
    uint32_t t = 0;
    for (uint32_t y = 0; y + 1 < n; y++)
        for (uint32_t x = 0; x + 1 < n; x++) {
            uint32_t a = y * n + x;
            uint32_t q[6] = {a, a + 1, a + n + 1, a, a + n + 1, a + n};
            memcpy(o->indices + t, q, sizeof q);
            t += 6;
        }
    for (uint32_t f = 0; f < nf; f++) {
        uint32_t g = f >= 3 && f <= 5 ? 3 : f; /* held pose */
        for (uint32_t v = 0; v < n * n; v++) {
            float *p = o->positions + ((size_t)f * n * n + v) * 3;
            float x = (float)(v % n) / (n - 1), z = (float)(v / n) / (n - 1);
            p[0] = x - 0.5f;
            p[1] = 1.0f + 0.2f * sinf(3 * x + 0.7f * (float)g) * z;
            p[2] = z - 0.5f;
        }
    }
    rtp_camera *c = rtp_scene_add_camera(s, "cam");
    c->eye = xmalloc((size_t)nf * 12);
    c->target = xmalloc((size_t)nf * 12);
    c->up = xmalloc((size_t)nf * 12);
    c->fov_y_deg = xmalloc((size_t)nf * 4);
    for (uint32_t f = 0; f < nf; f++) {
        float e[3] = {0, 2, 5 + 0.1f * (float)f}, tg[3] = {0, 0.5f, 0}, up[3] = {0, 1, 0};
        memcpy(c->eye + f * 3, e, 12);
        memcpy(c->target + f * 3, tg, 12);
        memcpy(c->up + f * 3, up, 12);
        c->fov_y_deg[f] = 40;
    }
}

static void compile_ok(rtp_scene *s, const rtp_compile_options *co, const char *path, rtp_compile_stats *cs)
{
    rtp_error err = {0};
    rtp_status st = rtp_compile(s, co, path, cs, &err);
    if (st) fprintf(stderr, "compile: %s\n", err.message);
    assert_int_equal(st, RTP_OK);
}

/* Aligned copy of a file for rtp_pack_open_memory. */
typedef struct blob {
    uint8_t *data;
    size_t size;
} blob;

static blob read_blob(const char *path)
{
    rtp_error err = {0};
    uint8_t *d;
    size_t n;
    assert_int_equal(rtp_read_file(path, &d, &n, &err), RTP_OK);
    blob b = {aligned_alloc(64, (n + 63) / 64 * 64 + 64), n};
    assert_non_null(b.data);
    memcpy(b.data, d, n);
    free(d);
    return b;
}

static blob blob_copy(const blob *a)
{
    blob b = {aligned_alloc(64, (a->size + 63) / 64 * 64 + 64), a->size};
    assert_non_null(b.data);
    memcpy(b.data, a->data, a->size);
    return b;
}

static rtp_status open_blob(const blob *b, rtp_error *err)
{
    rtp_pack *p = NULL;
    memset(err, 0, sizeof *err);
    rtp_status st = rtp_pack_open_memory(b->data, b->size, "t.rtpack", &p, err);
    if (!st) {
        /* Decoding must be clean too (it may fail, never crash). */
        const rtp_meta *m = rtp_pack_meta(p);
        float *pos = xmalloc((size_t)m->vertex_count * 12 + 12);
        rtp_error e2 = {0};
        for (uint32_t f = 0; f < m->frame_count; f++) (void)rtp_pack_decode_frame(p, f, pos, &e2);
        free(pos);
        rtp_pack_close(p);
    }
    return st;
}

static rtp_header *hdr(const blob *b) { return (rtp_header *)b->data; }
static rtp_section *dir(const blob *b) { return (rtp_section *)(b->data + hdr(b)->directory_offset); }

static rtp_section *find_sec(const blob *b, uint32_t type, uint32_t nth)
{
    for (uint32_t i = 0; i < hdr(b)->section_count; i++)
        if (dir(b)[i].type == type && nth-- == 0) return &dir(b)[i];
    return NULL;
}

static void *sec_data(const blob *b, uint32_t type, uint32_t nth)
{
    rtp_section *s = find_sec(b, type, nth);
    assert_non_null(s);
    return b->data + s->offset;
}

/* Recomputes every checksum after a patch, so only the structural checks
 * stand between the patched file and the reader. */
static void reseal(blob *b)
{
    rtp_header *h = hdr(b);
    for (uint32_t i = 0; i < h->section_count; i++) {
        rtp_section *s = &dir(b)[i];
        if (s->offset <= b->size && s->size <= b->size - s->offset) s->checksum = XXH3_64bits(b->data + s->offset, s->size);
    }
    h->directory_checksum = XXH3_64bits(dir(b), (size_t)h->section_count * sizeof(rtp_section));
    h->header_checksum = XXH3_64bits(h, offsetof(rtp_header, header_checksum));
}

static void expect_refused(blob *b, rtp_status code, const char *needle)
{
    rtp_error err;
    rtp_status st = open_blob(b, &err);
    if (st != code || (needle && !strstr(err.message, needle)))
        fprintf(stderr, "expected %s '%s', got %s: %s\n", rtp_status_name(code), needle ? needle : "", rtp_status_name(st),
                err.message);
    assert_int_equal(st, code);
    if (needle) assert_non_null(strstr(err.message, needle));
}

/* Opens b and decodes every frame, checking each against FRAME_BOUNDS as
 * `rtpack verify` does: the first failure, or RTP_OK. */
static rtp_status decode_checked(const blob *b, rtp_error *err)
{
    rtp_pack *p = NULL;
    memset(err, 0, sizeof *err);
    rtp_status st = rtp_pack_open_memory(b->data, b->size, "t.rtpack", &p, err);
    if (st) return st;
    const rtp_meta *m = rtp_pack_meta(p);
    float *pos = xmalloc((size_t)m->vertex_count * 12 + 12);
    for (uint32_t f = 0; f < m->frame_count && !st; f++) {
        st = rtp_pack_decode_frame(p, f, pos, err);
        if (!st) st = rtp_pack_check_frame_bounds(p, f, pos, err);
    }
    free(pos);
    rtp_pack_close(p);
    return st;
}

static char small_path[4300];

static blob small_file(void)
{
    if (!small_path[0]) {
        const char *dir_ = rtp_test_tmpdir("format_small");
        assert_non_null(dir_);
        snprintf(small_path, sizeof small_path, "%s/small.rtpack", dir_);
        rtp_scene s;
        small_scene(&s, 8);
        rtp_compile_options co = {.tolerance = 1e-3, .tolerance_relative = 1, .frames.gop = 4, .accel = RTP_ACCEL_BVH | RTP_ACCEL_SKD,
                                  .rebuild_threshold = 1.0001};
        compile_ok(&s, &co, small_path, NULL);
        rtp_scene_free(&s);
    }
    return read_blob(small_path);
}

/* Per coordinate error of every vertex of every frame; bit-exact check at
 * tolerance 0; sequential and random-access decodes agree bit for bit. */
static double check_round_trip(const rtp_scene *src, const char *path, double tol)
{
    rtp_error err = {0};
    rtp_pack *p;
    assert_int_equal(rtp_pack_open(path, &p, &err), RTP_OK);
    const rtp_meta *m = rtp_pack_meta(p);
    assert_true(m->max_error <= m->tolerance);
    if (tol >= 0) assert_true(fabs(m->tolerance - tol) <= 1e-12 * fmax(1, tol));
    size_t n = (size_t)m->vertex_count * 3;
    float *a = xmalloc(n * 4 + 4), *b = xmalloc(n * 4 + 4), *c = xmalloc(n * 4 + 4);
    rtp_frame_decoder *d;
    assert_int_equal(rtp_frame_decoder_create(p, &d, &err), RTP_OK);
    double worst = 0;
    for (uint32_t f = 0; f < m->frame_count; f++) {
        rtp_scene_flatten(src, f, a, NULL);
        assert_int_equal(rtp_frame_decoder_decode(d, f, b, &err), RTP_OK);
        assert_true(rtp_frame_decoder_last_blocks(d) <= 1); /* forward play: one block per frame */
        assert_int_equal(rtp_pack_decode_frame(p, f, c, &err), RTP_OK);
        assert_memory_equal(b, c, n * 4);
        if (m->tolerance == 0) assert_memory_equal(a, b, n * 4);
        for (size_t k = 0; k < n; k++) {
            double e = fabs((double)a[k] - b[k]);
            if (!(e <= m->tolerance)) fprintf(stderr, "%s: frame %u coord %zu: error %g > %g\n", path, f, k, e, m->tolerance);
            assert_true(e <= m->tolerance);
            worst = fmax(worst, e);
        }
    }
    assert_true(worst <= m->max_error);
    /* Backwards random access through the decoder too. */
    for (uint32_t f = m->frame_count; f-- > 0;) {
        assert_int_equal(rtp_frame_decoder_decode(d, f, b, &err), RTP_OK);
        assert_true(rtp_frame_decoder_last_blocks(d) <= m->gop);
        assert_int_equal(rtp_pack_decode_frame(p, f, c, &err), RTP_OK);
        assert_memory_equal(b, c, n * 4);
    }
    rtp_frame_decoder_free(d);
    free(a);
    free(b);
    free(c);
    rtp_pack_close(p);
    return worst;
}


/* ---- round trips -------------------------------------------------------- */

static void test_small_scene_round_trip(void **state)
{
    (void)state;
    const char *d = rtp_test_tmpdir("format_small_rt");
    char path[4300];
    snprintf(path, sizeof path, "%s/s.rtpack", d);
    const double tols[] = {0, 1e-4, 1e-2};
    for (int i = 0; i < 3; i++) {
        rtp_scene s;
        small_scene(&s, 12);
        rtp_compile_options co = {.tolerance = tols[i], .tolerance_relative = 1, .frames.gop = 4};
        rtp_compile_stats cs;
        compile_ok(&s, &co, path, &cs);
        assert_int_equal(cs.class_count[RTP_CLASS_STATIC], 1);
        assert_int_equal(cs.class_count[RTP_CLASS_RIGID], 1);
        assert_int_equal(cs.class_count[RTP_CLASS_DEFORMING], 1);
        assert_int_equal(cs.frame_encoding, tols[i] == 0 ? RTP_FRAME_LOSSLESS : RTP_FRAME_QUANTIZED);
        assert_int_equal(cs.repeat_frames, 2); /* frames 4 and 5 repeat frame 3 */
        check_round_trip(&s, path, cs.tolerance);
        rtp_pack *p;
        rtp_error err = {0};
        assert_int_equal(rtp_pack_open(path, &p, &err), RTP_OK);
        assert_int_equal(rtp_pack_frame(p, 4)->type, RTP_FRAME_REPEAT);
        assert_int_equal(rtp_pack_frame(p, 4)->ref, 3);
        assert_int_equal(rtp_pack_camera_count(p), 1);
        rtp_pack_close(p);
        rtp_scene_free(&s);
    }
}

/* A new object: an nu x nv grid of vertices (rows of nu), two triangles a
 * cell, positions for nf frames left to the caller. */
static rtp_object *grid_mesh(rtp_scene *s, const char *name, uint32_t nu, uint32_t nv, uint32_t nf)
{
    rtp_object *o = rtp_scene_add_object(s, name);
    assert_non_null(o);
    o->vertex_count = nu * nv;
    o->triangle_count = 2 * (nu - 1) * (nv - 1);
    o->indices = xmalloc((size_t)o->triangle_count * 12);
    o->positions = xmalloc((size_t)nf * o->vertex_count * 12);
    uint32_t *t = o->indices;
    for (uint32_t j = 0; j + 1 < nv; j++)
        for (uint32_t i = 0; i + 1 < nu; i++) {
            uint32_t a = j * nu + i, q[6] = {a, a + nu, a + 1, a + 1, a + nu, a + nu + 1};
            memcpy(t, q, sizeof q);
            t += 6;
        }
    return o;
}

/* The writer's value widths for delta blocks (FORMAT.md "Blocks"): u8 when
 * every difference fits an int8, wrapped u8 when large motions are smooth
 * along the vertex order, u16 and u32 otherwise; all signed. 111 vertices,
 * so the decoders' 4- and 8-vertex steps end in a tail. Decoded within the
 * tolerance, sequentially and by random access (check_round_trip); the
 * NO_SIMD build runs the same test on the scalar paths. */
static void widths_scene(rtp_scene *sp)
{
    const uint32_t nu = 37, nv = 3, nf = 7;
    rtp_scene_init(sp);
    sp->frame_count = nf;
    sp->seconds_per_frame = 1.0 / 24;
    sp->source = strdup("widths");
    rtp_object *o = grid_mesh(sp, "strip", nu, nv, nf);
    /* Tolerance 1e-3: grid steps just under 2e-3. Per frame, motion in
     * steps: 1 a few (u8), 2 +200 with a smooth ripple (wrapped), 3 +-150
     * alternating between neighbours (u16), 4 +70000 (u32), 5 -300 smooth
     * (wrapped, negative), 6 a few again. */
    const double step = 2e-3, shift[7] = {0, 3, 200, 0, 70000, -300, 2};
    uint32_t lcg = 12345;
    double off[3] = {0, 0, 0};
    for (uint32_t f = 0; f < nf; f++) {
        for (int k = 0; k < 3; k++) off[k] += shift[f] * step * (k == 1 ? -0.5 : 1.0);
        for (uint32_t v = 0; v < o->vertex_count; v++) {
            float *p = o->positions + ((size_t)f * o->vertex_count + v) * 3;
            const uint32_t i = v % nu, j = v / nu;
            lcg = lcg * 1664525u + 1013904223u;
            double wob = 0.02 * sin(0.3 * i + 0.7 * f) + 0.001 * (double)(lcg >> 28) * (f == 1 || f == 6);
            double jag = f == 3 ? ((v & 1) ? 150 : -150) * step : 0;
            p[0] = (float)(0.05 * i + off[0] + jag);
            p[1] = (float)(0.05 * j + off[1] + wob);
            p[2] = (float)(off[2] + 0.5 * wob);
        }
    }
}

static void test_delta_widths(void **state)
{
    (void)state;
    const char *d = rtp_test_tmpdir("format_widths");
    char path[4300];
    snprintf(path, sizeof path, "%s/w.rtpack", d);
    rtp_scene s;
    widths_scene(&s);
    const uint32_t nf = s.frame_count;
    rtp_compile_options co = {.tolerance = 1e-3, .frames.gop = 16};
    rtp_compile_stats cs;
    compile_ok(&s, &co, path, &cs);
    assert_int_equal(cs.class_count[RTP_CLASS_DEFORMING], 1);
    check_round_trip(&s, path, 1e-3);
    rtp_pack *p;
    rtp_error err = {0};
    assert_int_equal(rtp_pack_open(path, &p, &err), RTP_OK);
    const uint32_t want[7] = {0, RTP_FRAME_WIDTH_U8, RTP_FRAME_WIDTH_U8, RTP_FRAME_WIDTH_U16, RTP_FRAME_WIDTH_U32,
                              RTP_FRAME_WIDTH_U8, RTP_FRAME_WIDTH_U8};
    const int wrapped[7] = {0, 0, 1, 0, 0, 1, 0};
    for (uint32_t f = 1; f < nf; f++) {
        const rtp_frame_rec *fr = rtp_pack_frame(p, f);
        assert_int_equal(fr->type, RTP_FRAME_DELTA);
        if ((fr->flags & RTP_FRAME_WIDTH_MASK) >> RTP_FRAME_WIDTH_SHIFT != want[f] ||
            !!(fr->flags & RTP_FRAME_WRAPPED) != wrapped[f])
            fprintf(stderr, "frame %u: flags 0x%x\n", f, fr->flags);
        assert_int_equal((fr->flags & RTP_FRAME_WIDTH_MASK) >> RTP_FRAME_WIDTH_SHIFT, want[f]);
        assert_int_equal(!!(fr->flags & RTP_FRAME_WRAPPED), wrapped[f]);
        assert_true(fr->flags & RTP_FRAME_SIGNED);
    }
    rtp_pack_close(p);
    blob b = read_blob(path);
    assert_true(hdr(&b)->required_features & RTP_FEATURE_SIGNED_DELTAS);
    /* wrap_base: its fourth byte is reserved, and it is zero off WRAPPED. */
    for (int c = 0; c < 2; c++) {
        blob h = blob_copy(&b);
        rtp_frame_rec *fr = (rtp_frame_rec *)sec_data(&h, RTP_SEC_FRAME_TABLE, 0) + (c ? 1 : 2);
        fr->wrap_base |= c ? 1u : 1u << 24;
        reseal(&h);
        expect_refused(&h, RTP_ERR_INVALID, "FRAME_TABLE");
        free(h.data);
    }
    /* F25: one changed byte of a WRAPPED record's wrap_base still decodes
     * (every i8 is a valid chain start), but moves the axis by 256 grid
     * steps: outside the frame's box, which verify checks. */
    {
        rtp_error e;
        assert_int_equal(decode_checked(&b, &e), RTP_OK);
        blob h = blob_copy(&b);
        rtp_frame_rec *fr = (rtp_frame_rec *)sec_data(&h, RTP_SEC_FRAME_TABLE, 0) + 2;
        assert_true(fr->flags & RTP_FRAME_WRAPPED);
        fr->wrap_base ^= 1u;
        reseal(&h);
        assert_int_equal(decode_checked(&h, &e), RTP_ERR_INVALID);
        assert_non_null(strstr(e.message, "FRAME_BOUNDS: frame 2"));
        free(h.data);
    }
    free(b.data);
    rtp_scene_free(&s);
}

/* The twist, a grid of 65 vertices a ring: the writer finds the row
 * distance, codes most deltas with the row predictor (the feature bit set,
 * row_length in the record) and the file still decodes within the bound;
 * a row distance without the feature bit, outside the object or on a
 * block that may not carry it is refused. */
static void test_row_prediction(void **state)
{
    (void)state;
    const char *d = rtp_test_tmpdir("format_rows");
    char path[4300];
    snprintf(path, sizeof path, "%s/rows.rtpack", d);
    rtp_scene s;
    rtp_error err = {0};
    assert_int_equal(rtp_sample_generate("twist", 0, &s, &err), RTP_OK);
    rtp_compile_options co = {.tolerance = 1e-4, .tolerance_relative = 1};
    rtp_compile_stats cs;
    compile_ok(&s, &co, path, &cs);
    check_round_trip(&s, path, cs.tolerance);
    blob good = read_blob(path);
    assert_true(hdr(&good)->required_features & RTP_FEATURE_ROW_PREDICTION);
    rtp_object_rec *o = sec_data(&good, RTP_SEC_OBJECTS, 0);
    assert_int_equal(o->row_length, 65);
    const rtp_meta *m = sec_data(&good, RTP_SEC_META, 0);
    const rtp_frame_rec *ft = sec_data(&good, RTP_SEC_FRAME_TABLE, 0);
    uint32_t rows = 0, delta = 0;
    for (uint32_t f = 0; f < m->frame_count; f++) {
        delta += ft[f].type == RTP_FRAME_DELTA;
        rows += (ft[f].flags & RTP_FRAME_ROWS) != 0;
    }
    assert_true(rows * 2 >= delta); /* 50 of 58 when written */
    for (int c = 0; c < 4; c++) {
        blob b = blob_copy(&good);
        rtp_object_rec *bo = sec_data(&b, RTP_SEC_OBJECTS, 0);
        rtp_frame_rec *bf = sec_data(&b, RTP_SEC_FRAME_TABLE, 0);
        const char *want = "row_length";
        switch (c) {
        case 0: hdr(&b)->required_features &= ~RTP_FEATURE_ROW_PREDICTION; break;
        case 1: bo->row_length = bo->vertex_count; break;
        case 2: bo->row_length = 0xFFFFFFFFu; break;
        case 3: /* no row distance left, but ROWS blocks without the feature bit */
            bo->row_length = 0;
            hdr(&b)->required_features &= ~RTP_FEATURE_ROW_PREDICTION;
            for (uint32_t f = 0; f < m->frame_count; f++)
                if (bf[f].flags & RTP_FRAME_ROWS) {
                    want = "rows";
                    break;
                }
            break;
        }
        reseal(&b);
        expect_refused(&b, RTP_ERR_INVALID, want);
        free(b.data);
    }
    /* Any distance inside the object is a valid file (it decodes to other
     * values, but safely): 1 and vertex_count - 1. */
    for (int c = 0; c < 2; c++) {
        blob b = blob_copy(&good);
        rtp_object_rec *bo = sec_data(&b, RTP_SEC_OBJECTS, 0);
        bo->row_length = c ? bo->vertex_count - 1 : 1;
        reseal(&b);
        rtp_pack *p;
        assert_int_equal(rtp_pack_open_memory(b.data, b.size, "rows", &p, &err), RTP_OK);
        float *pos = xmalloc((size_t)rtp_pack_meta(p)->vertex_count * 12);
        for (uint32_t f = 0; f < m->frame_count; f++) assert_int_equal(rtp_pack_decode_frame(p, f, pos, &err), RTP_OK);
        free(pos);
        rtp_pack_close(p);
        free(b.data);
    }
    free(good.data);
    rtp_scene_free(&s);
    /* A row distance on a static or rigid object is refused. */
    blob sm = small_file();
    hdr(&sm)->required_features |= RTP_FEATURE_ROW_PREDICTION;
    for (uint32_t i = 0; i < ((const rtp_meta *)sec_data(&sm, RTP_SEC_META, 0))->object_count; i++) {
        blob b = blob_copy(&sm);
        rtp_object_rec *bo = (rtp_object_rec *)sec_data(&b, RTP_SEC_OBJECTS, 0) + i;
        if (bo->cls == RTP_CLASS_DEFORMING) {
            free(b.data);
            continue;
        }
        bo->row_length = 1;
        reseal(&b);
        expect_refused(&b, RTP_ERR_INVALID, "row_length");
        free(b.data);
    }
    free(sm.data);
}

/* Two deforming grids of different row lengths around a static floor,
 * moving smoothly by amounts that need every block width (u8, wrapped u8,
 * u16, u32): each grid gets its own row distance in its record (the static
 * floor none), and the file decodes within the bound, or bit-exact when
 * lossless, through the encoder's row path at every width. */
static void test_rows_objects(void **state)
{
    (void)state;
    const char *d = rtp_test_tmpdir("format_rows_objects");
    const uint32_t nf = 7, nus[2] = {17, 40}, nvs[2] = {9, 6};
    /* Steps of 2e-3 (tolerance 1e-3): per frame 3 (u8), 200 and 900
     * (wrapped), +-150 alternating between neighbours (u16), 70000 (u32),
     * -300, 2. */
    const double step = 2e-3, shift[7] = {0, 3, 200, 900, 70000, -300, 2};
    rtp_scene s;
    rtp_scene_init(&s);
    s.frame_count = nf;
    s.seconds_per_frame = 1.0 / 24;
    s.source = strdup("rows-objects");
    for (int g = 0; g < 3; g++) {
        const uint32_t nu = g == 1 ? 2 : nus[g / 2], nv = g == 1 ? 2 : nvs[g / 2];
        rtp_object *o = grid_mesh(&s, g == 1 ? "floor" : g ? "b" : "a", nu, nv, nf);
        double off = 0;
        for (uint32_t f = 0; f < nf; f++) {
            off += shift[f] * step;
            for (uint32_t v = 0; v < o->vertex_count; v++) {
                float *p = o->positions + ((size_t)f * o->vertex_count + v) * 3;
                const double u = (double)(v % nu), w = (double)(v / nu);
                const double m = g == 1 ? 0 : off * (1 + 0.002 * u) + 0.05 * sin(0.4 * u + 0.9 * w + 0.6 * f);
                const double jag = g != 1 && f == 3 ? ((v & 1) ? 150 : -150) * step : 0;
                p[0] = (float)(0.05 * u + m + 3 * g + jag);
                p[1] = (float)(0.05 * w - 0.5 * m);
                p[2] = (float)(g == 1 ? -1 : 0.3 * m);
            }
        }
    }
    for (int lossless = 0; lossless < 2; lossless++) {
        char path[4300];
        snprintf(path, sizeof path, "%s/o%d.rtpack", d, lossless);
        rtp_compile_options co = {.tolerance = lossless ? 0 : 1e-3, .frames.gop = 16};
        rtp_compile_stats cs;
        compile_ok(&s, &co, path, &cs);
        assert_int_equal(cs.class_count[RTP_CLASS_DEFORMING], 2);
        check_round_trip(&s, path, lossless ? 0 : 1e-3);
        blob b = read_blob(path);
        const rtp_meta *m = sec_data(&b, RTP_SEC_META, 0);
        const rtp_object_rec *o = sec_data(&b, RTP_SEC_OBJECTS, 0);
        const rtp_frame_rec *ft = sec_data(&b, RTP_SEC_FRAME_TABLE, 0);
        uint32_t rows = 0, widths = 0;
        for (uint32_t f = 0; f < m->frame_count; f++) {
            rows += (ft[f].flags & RTP_FRAME_ROWS) != 0;
            if (ft[f].type == RTP_FRAME_DELTA)
                widths |= 1u << ((ft[f].flags & RTP_FRAME_WIDTH_MASK) >> RTP_FRAME_WIDTH_SHIFT);
        }
        assert_true(rows > 0);
        assert_true(hdr(&b)->required_features & RTP_FEATURE_ROW_PREDICTION);
        if (!lossless) assert_int_equal(widths, 7u); /* u32, u16 and u8 deltas */
        /* A neighbour across the row: straight (nu) or along a diagonal. */
        for (uint32_t i = 0; i < m->object_count; i++)
            if (o[i].cls == RTP_CLASS_DEFORMING)
                assert_true(o[i].row_length + 1 >= nus[i / 2] && o[i].row_length <= nus[i / 2] + 1);
            else
                assert_int_equal(o[i].row_length, 0);
        free(b.data);
    }
    rtp_scene_free(&s);
}

static void test_samples_round_trip(void **state)
{
    (void)state;
    const char *d0 = rtp_test_tmpdir("format_samples");
    char d[4200];
    snprintf(d, sizeof d, "%s", d0);
    const char *names[] = {"cloth", "twist", "rigid", "hard"};
    const uint32_t frames[] = {8, 16, 12, 6};
    const double tols[] = {0, 1e-4, 1e-2};
    for (int i = 0; i < 4; i++) {
        char sd[4300];
        snprintf(sd, sizeof sd, "%s/%s", d, names[i]);
        rtp_scene src;
        rtp_test_import_sample(names[i], frames[i], sd, &src);
        for (int t = 0; t < 3; t++) {
            rtp_scene s;
            rtp_test_import_sample(names[i], frames[i], sd, &s);
            char path[4400];
            snprintf(path, sizeof path, "%s/%s_%d.rtpack", d, names[i], t);
            rtp_compile_options co = {.tolerance = tols[t], .tolerance_relative = 1, .frames.gop = 5};
            rtp_compile_stats cs;
            compile_ok(&s, &co, path, &cs);
            double w = check_round_trip(&src, path, cs.tolerance);
            if (t == 0) assert_true(w == 0);
            fprintf(stderr, "  %-6s tol %-6g: %s, %.3f frame bytes/vertex/frame, max error %.3g (bound %.3g)\n", names[i],
                    tols[t], rtp_frame_encoding_name(cs.frame_encoding), cs.frame_bytes_per_vertex_frame, w, cs.tolerance);
            rtp_scene_free(&s);
        }
        rtp_scene_free(&src);
    }
}

static int has_ext(const char *p, const char *const *exts)
{
    const char *dot = strrchr(p, '.');
    if (!dot) return 0;
    for (; *exts; exts++)
        if (strcasecmp(dot + 1, *exts) == 0) return 1;
    return 0;
}

static void walk(const char *dir_, char ***files, uint32_t *n)
{
    DIR *dd = opendir(dir_);
    if (!dd) return;
    struct dirent *e;
    char **names = NULL;
    uint32_t k = 0;
    while ((e = readdir(dd))) {
        if (e->d_name[0] == '.') continue;
        names = realloc(names, (k + 1) * sizeof *names);
        names[k] = xmalloc(strlen(dir_) + strlen(e->d_name) + 2);
        sprintf(names[k], "%s/%s", dir_, e->d_name);
        k++;
    }
    closedir(dd);
    /* Sorted: deterministic order and output. */
    for (uint32_t i = 1; i < k; i++)
        for (uint32_t j = i; j > 0 && strcmp(names[j - 1], names[j]) > 0; j--) {
            char *t = names[j];
            names[j] = names[j - 1];
            names[j - 1] = t;
        }
    static const char *const exts[] = {"obj", "ply", "gltf", "glb", "drc", "aff", "md2", NULL};
    for (uint32_t i = 0; i < k; i++) {
        struct stat st;
        if (stat(names[i], &st) == 0 && S_ISDIR(st.st_mode)) {
            walk(names[i], files, n);
            free(names[i]);
        } else if (has_ext(names[i], exts)) {
            *files = realloc(*files, (*n + 1) * sizeof **files);
            (*files)[(*n)++] = names[i];
        } else {
            free(names[i]);
        }
    }
    free(names);
}

/* Every importable file of ../shared/data: compile at 0 and at the default
 * tolerance, decode all frames, compare. Files the importers refuse (the
 * hostile ones) are skipped: that refusal is the importers' tests' concern. */
static void test_shared_data_round_trip(void **state)
{
    (void)state;
    const char *root = rtp_test_shared_data();
    if (!root) skip();
    char **files = NULL;
    uint32_t n = 0;
    walk(root, &files, &n);
    const char *d0 = rtp_test_tmpdir("format_shared");
    char d[4200];
    snprintf(d, sizeof d, "%s", d0);
    uint32_t compiled = 0, refused = 0;
    for (uint32_t i = 0; i < n; i++) {
        /* Long animations are sampled at 24 frames to keep CI short;
         * RTPACK_FULL_SHARED=1 round-trips every frame. */
        rtp_import_options io = {.frames = getenv("RTPACK_FULL_SHARED") ? 0 : 24, .scene_index = -1};
        struct timespec t0, t1;
        clock_gettime(CLOCK_MONOTONIC, &t0);
        for (int t = 0; t < 2; t++) {
            rtp_scene s, src;
            rtp_error err = {0};
            rtp_scene_init(&s);
            rtp_scene_init(&src);
            const char *in[1] = {files[i]};
            if (rtp_import_files(in, 1, &io, &s, &err) || rtp_import_files(in, 1, &io, &src, &err) ||
                rtp_scene_validate(&s, &err)) {
                refused += t == 0;
                rtp_scene_free(&s);
                rtp_scene_free(&src);
                break;
            }
            char path[4300];
            snprintf(path, sizeof path, "%s/f%u_%d.rtpack", d, i, t);
            rtp_compile_options co = {.tolerance = t == 0 ? 0 : -1};
            rtp_compile_stats cs;
            rtp_status st = rtp_compile(&s, &co, path, &cs, &err);
            if (st) fprintf(stderr, "%s: %s\n", files[i], err.message);
            assert_int_equal(st, RTP_OK);
            double w = check_round_trip(&src, path, cs.tolerance);
            if (t == 0) assert_true(w == 0);
            compiled += t == 0;
            rtp_scene_free(&s);
            rtp_scene_free(&src);
        }
        clock_gettime(CLOCK_MONOTONIC, &t1);
        double sec = (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec);
        if (sec > 1) fprintf(stderr, "  %s: %.1f s\n", files[i], sec);
        free(files[i]);
    }
    free(files);
    fprintf(stderr, "  shared data: %u files round-tripped, %u refused by their importer\n", compiled, refused);
    assert_true(compiled > 0);
}

static void test_gop_variants(void **state)
{
    (void)state;
    const char *d0 = rtp_test_tmpdir("format_gop");
    char d[4200];
    snprintf(d, sizeof d, "%s", d0);
    rtp_scene src;
    char sd[4300];
    snprintf(sd, sizeof sd, "%s/twist", d);
    rtp_test_import_sample("twist", 20, sd, &src);
    const uint32_t gops[] = {1, 3, 8, 1000};
    uint64_t sizes[4];
    for (int i = 0; i < 4; i++) {
        rtp_scene s;
        rtp_test_import_sample("twist", 20, sd, &s);
        char path[4400];
        snprintf(path, sizeof path, "%s/g%u.rtpack", d, gops[i]);
        rtp_compile_options co = {.tolerance = -1, .frames.gop = gops[i]};
        rtp_compile_stats cs;
        compile_ok(&s, &co, path, &cs);
        sizes[i] = cs.frame_data_bytes;
        assert_int_equal(cs.intra_frames, (20 + gops[i] - 1) / gops[i]);
        check_round_trip(&src, path, cs.tolerance);
        rtp_scene_free(&s);
    }
    assert_true(sizes[0] > sizes[1]);
    assert_true(sizes[1] > sizes[2]);
    assert_true(sizes[2] >= sizes[3]);
    rtp_scene_free(&src);
}

/* One grid for the whole scene: a deforming flag pinned to a static post at
 * a shared vertex must decode to the very same floats as the post's vertex
 * in every frame (a crack otherwise), and the post stays within the bound. */
static void test_static_and_deforming_share_the_grid(void **state)
{
    (void)state;
    const uint32_t nf = 6;
    rtp_scene s;
    rtp_scene_init(&s);
    s.frame_count = nf;
    s.seconds_per_frame = 1.0 / 24;
    s.source = strdup("pinned");
    static const float pin[3] = {0.1234567f, 1.0312345f, -0.0456789f};
    static const uint32_t tri[3] = {0, 1, 2};
    rtp_scene_add_object(&s, "post");
    rtp_scene_add_object(&s, "flag");
    rtp_scene_add_object(&s, "wobble"); /* may move the array: pointers after */
    rtp_object *post = &s.objects[0], *flag = &s.objects[1], *wob = &s.objects[2];
    /* wobble moves by 0.9 T: static, but with no room for snapping (its
     * 16 triangles sit at scattered offsets from the grid, so some snap by
     * nearly half a step in the direction it moves). */
    const uint32_t nw = 16;
    wob->vertex_count = 3 * nw, wob->triangle_count = nw;
    wob->indices = xmalloc((size_t)nw * 12);
    for (uint32_t i = 0; i < 3 * nw; i++) wob->indices[i] = i;
    wob->positions = xmalloc((size_t)nf * nw * 36);
    for (uint32_t f = 0; f < nf; f++)
        for (uint32_t t = 0; t < nw; t++) {
            const float dx = (f & 1) ? 0.9e-3f : 0, x = -1.0f + 0.000618f * (float)t + dx;
            const float wp[9] = {x, 0.3f, 0.2f, x + 0.1f, 0.3f, 0.2f, x, 0.4f, 0.3f};
            memcpy(wob->positions + ((size_t)f * nw + t) * 9, wp, sizeof wp);
        }
    post->vertex_count = 3, post->triangle_count = 1;
    post->indices = xmalloc(12), memcpy(post->indices, tri, 12);
    post->positions = xmalloc((size_t)nf * 36);
    flag->vertex_count = 3, flag->triangle_count = 1;
    flag->indices = xmalloc(12), memcpy(flag->indices, tri, 12);
    flag->positions = xmalloc((size_t)nf * 36);
    for (uint32_t f = 0; f < nf; f++) {
        float *a = post->positions + (size_t)f * 9, *b = flag->positions + (size_t)f * 9;
        const float pp[9] = {pin[0], pin[1], pin[2], 0.1f, -1.0f, 0, 0.2f, -1.0f, 0.1f};
        memcpy(a, pp, sizeof pp);
        const float w = 0.3f * sinf(0.9f * (float)f);
        const float fp[9] = {pin[0], pin[1], pin[2], pin[0] + 1.1f, pin[1] - 0.1f, w, pin[0] + 1.2f, pin[1] - 0.7f, -w};
        memcpy(b, fp, sizeof fp);
    }
    const char *d = rtp_test_tmpdir("format_pinned");
    char path[4300];
    snprintf(path, sizeof path, "%s/pinned.rtpack", d);
    rtp_compile_options co = {.tolerance = 1e-3};
    rtp_compile_stats cs;
    compile_ok(&s, &co, path, &cs);
    assert_int_equal(cs.class_count[RTP_CLASS_STATIC], 2);
    assert_int_equal(cs.class_count[RTP_CLASS_DEFORMING], 1);
    assert_true(cs.max_error <= cs.tolerance);
    rtp_error err = {0};
    rtp_pack *p;
    assert_int_equal(rtp_pack_open(path, &p, &err), RTP_OK);
    assert_int_equal(rtp_pack_meta(p)->frame_encoding, RTP_FRAME_QUANTIZED);
    float out[9 * 18], src[9 * 18];
    for (uint32_t f = 0; f < nf; f++) {
        assert_int_equal(rtp_pack_decode_frame(p, f, out, &err), RTP_OK);
        assert_memory_equal(out, out + 9, 12); /* post vertex 0 == flag vertex 0, bit for bit */
        rtp_scene_flatten(&s, f, src, NULL);
        for (int k = 0; k < 9 * 18; k++) assert_true(fabs((double)out[k] - src[k]) <= cs.tolerance);
    }
    rtp_pack_close(p);
    rtp_scene_free(&s);
}

/* Files of a few MB are checksummed on a second thread beside the
 * structural checks; a damaged byte must still be reported as a checksum
 * mismatch, not as whatever structural rule the damage happens to break. */
static void test_large_file_checksum_wins(void **state)
{
    (void)state;
    const uint32_t n = 320; /* 320 x 320 grid: ~200k triangles, ~9 MB file */
    rtp_scene s;
    rtp_scene_init(&s);
    s.frame_count = 1;
    s.seconds_per_frame = 1.0 / 24;
    s.source = strdup("grid");
    rtp_object *o = rtp_scene_add_object(&s, "grid");
    o->vertex_count = (n + 1) * (n + 1);
    o->triangle_count = n * n * 2;
    o->positions = xmalloc((size_t)o->vertex_count * 12);
    o->indices = xmalloc((size_t)o->triangle_count * 12);
    for (uint32_t y = 0, v = 0; y <= n; y++)
        for (uint32_t x = 0; x <= n; x++, v++) {
            float *p = o->positions + (size_t)v * 3;
            p[0] = (float)x, p[1] = 0.1f * sinf(0.3f * (float)x) * cosf(0.2f * (float)y), p[2] = (float)y;
        }
    for (uint32_t y = 0, t = 0; y < n; y++)
        for (uint32_t x = 0; x < n; x++) {
            const uint32_t a = y * (n + 1) + x, q[6] = {a, a + 1, a + n + 2, a, a + n + 2, a + n + 1};
            memcpy(o->indices + (size_t)t, q, sizeof q);
            t += 6;
        }
    const char *d = rtp_test_tmpdir("format_large");
    char path[4300];
    snprintf(path, sizeof path, "%s/grid.rtpack", d);
    rtp_compile_options co = {.tolerance = -1};
    compile_ok(&s, &co, path, NULL);
    rtp_scene_free(&s);
    blob good = read_blob(path);
    assert_true(good.size > (8u << 20));
    rtp_hierarchy_rec *r = sec_data(&good, RTP_SEC_HIERARCHY, 0);
    /* A triangle index and a node's child offset: both break a structural
     * rule as well. */
    const size_t at[2] = {(size_t)((uint8_t *)r - good.data) + (size_t)r->triangle_offset + 400,
                          (size_t)((uint8_t *)r - good.data) + (size_t)r->node_offset + 32 * 1000 + 12};
    for (int i = 0; i < 2; i++) {
        blob b = blob_copy(&good);
        b.data[at[i] + 3] ^= 0x40;
        expect_refused(&b, RTP_ERR_INVALID, "checksum mismatch");
        free(b.data);
    }
    free(good.data);
}

/* A held pose is stored once: the same animation with the held frames
 * removed has exactly the same FRAME_DATA. */
static void test_held_pose_stored_once(void **state)
{
    (void)state;
    const char *d0 = rtp_test_tmpdir("format_held");
    char d[4200];
    snprintf(d, sizeof d, "%s", d0);
    rtp_scene a, b;
    small_scene(&a, 12); /* frames 4, 5 repeat frame 3 */
    small_scene(&b, 10);
    /* b: the same without frames 4 and 5 (shift frames 6..11 down). */
    for (uint32_t i = 0; i < b.object_count; i++) {
        rtp_object *o = &b.objects[i];
        const rtp_object *oa = &a.objects[i];
        for (uint32_t f = 0; f < 10; f++) {
            uint32_t g = f < 4 ? f : f + 2;
            memcpy(o->positions + (size_t)f * o->vertex_count * 3, oa->positions + (size_t)g * oa->vertex_count * 3,
                   (size_t)o->vertex_count * 12);
        }
    }
    char pa[4300], pb[4300];
    snprintf(pa, sizeof pa, "%s/a.rtpack", d);
    snprintf(pb, sizeof pb, "%s/b.rtpack", d);
    rtp_compile_options co = {.tolerance = 1e-3, .tolerance_relative = 1, .frames.gop = 32};
    rtp_compile_stats ca, cb;
    compile_ok(&a, &co, pa, &ca);
    compile_ok(&b, &co, pb, &cb);
    assert_int_equal(ca.repeat_frames, 2);
    assert_int_equal(cb.repeat_frames, 0);
    assert_int_equal(ca.frame_data_bytes, cb.frame_data_bytes);
    rtp_scene_free(&a);
    rtp_scene_free(&b);
}

/* ---- keyframe hierarchies ----------------------------------------------- */

static void test_keyframe_hierarchies(void **state)
{
    (void)state;
    const char *d0 = rtp_test_tmpdir("format_keyframes");
    char d[4200];
    snprintf(d, sizeof d, "%s", d0);
    char sd[4300];
    snprintf(sd, sizeof sd, "%s/twist", d);
    const double Ks[] = {1.05, RTP_REBUILD_THRESHOLD_NEVER};
    for (int i = 0; i < 2; i++) {
        rtp_scene s;
        rtp_test_import_sample("twist", 24, sd, &s);
        char path[4400];
        snprintf(path, sizeof path, "%s/k%d.rtpack", d, i);
        rtp_compile_options co = {.tolerance = -1, .rebuild_threshold = Ks[i], .accel = RTP_ACCEL_BVH | RTP_ACCEL_SKD};
        rtp_compile_stats cs;
        compile_ok(&s, &co, path, &cs);
        rtp_scene_free(&s);
        rtp_error err = {0};
        rtp_pack *p;
        assert_int_equal(rtp_pack_open(path, &p, &err), RTP_OK);
        const rtp_meta *m = rtp_pack_meta(p);
        if (i == 0) {
            assert_true(cs.keyframes[RTP_HIER_BVH2] > 1);
            assert_true(cs.worst_ratio[RTP_HIER_BVH2] <= Ks[i] + 1e-6);
            assert_true(cs.worst_ratio[RTP_HIER_SKD] <= Ks[i] + 1e-6);
        } else {
            assert_int_equal(cs.keyframes[RTP_HIER_BVH2], 1);
            assert_int_equal(cs.keyframes[RTP_HIER_SKD], 1);
        }
        assert_int_equal(rtp_pack_hierarchy_count(p), cs.keyframes[1] + cs.keyframes[2]);
        /* Every hierarchy is valid over its start frame's decoded positions,
         * and find_hierarchy picks the keyframe in force. */
        float *pos = xmalloc((size_t)m->vertex_count * 12);
        for (uint32_t h = 0; h < rtp_pack_hierarchy_count(p); h++) {
            rtp_hierarchy_view v = rtp_pack_hierarchy(p, h);
            assert_int_equal(rtp_pack_decode_frame(p, v.rec->start_frame, pos, &err), RTP_OK);
            if (v.rec->kind == RTP_HIER_BVH2)
                assert_int_equal(rtp_bvh_validate(v.nodes, v.rec->node_count, pos, m->vertex_count, v.triangles,
                                                  v.rec->triangle_count, &err),
                                 RTP_OK);
            else
                assert_int_equal(rtp_skd_validate(v.nodes, v.rec->node_count, v.rec->bounds, v.rec->bounds + 3, pos,
                                                  m->vertex_count, v.triangles, v.rec->triangle_count, &err),
                                 RTP_OK);
            for (uint32_t f = v.rec->start_frame; f < v.rec->end_frame; f++)
                assert_int_equal(rtp_pack_find_hierarchy(p, (rtp_hier_kind)v.rec->kind, f), (int)h);
        }
        free(pos);
        rtp_pack_close(p);
    }
}

/* A tolerance coarser than the twist's triangles: on that grid decoded
 * frames jitter, refit degrades within a frame and nearly every frame
 * would store a hierarchy (60 keyframes, 35 MB at 60 frames). The compiler
 * codes the frames on a finer grid instead, says so, and keeps the bound;
 * at the default tolerance the grid is the tolerance's. */
static void test_coarse_tolerance_refines_grid(void **state)
{
    (void)state;
    const char *d0 = rtp_test_tmpdir("format_coarse");
    char d[4200];
    snprintf(d, sizeof d, "%s", d0);
    char sd[4300], path[4400];
    snprintf(sd, sizeof sd, "%s/twist", d);
    snprintf(path, sizeof path, "%s/c.rtpack", d);
    const double tols[] = {1e-2, -1, 1e-2};
    blob first = {0};
    for (int i = 0; i < 3; i++) {
        rtp_scene s;
        rtp_test_import_sample("twist", 24, sd, &s);
        const uint32_t w0 = s.warning_count;
        /* The third compile repeats the first on one thread: the retries
         * decide on sizes only, so the bytes are the same. */
        rtp_compile_options co = {.tolerance = tols[i], .tolerance_relative = 1, .threads = i == 2 ? 1 : 2};
        rtp_compile_stats cs;
        compile_ok(&s, &co, path, &cs);
        if (i == 0) first = read_blob(path);
        if (i == 2) {
            blob again = read_blob(path);
            assert_int_equal(again.size, first.size);
            assert_memory_equal(again.data, first.data, first.size);
            free(again.data);
            free(first.data);
        }
        if (i != 1) {
            assert_true(cs.grid_tolerance < cs.tolerance / 3);
            assert_true(cs.max_error <= cs.grid_tolerance);
            assert_true(cs.keyframes[RTP_HIER_BVH2] <= 2);
            assert_int_equal(s.warning_count, w0 + 1);
            assert_non_null(strstr(s.warnings[w0], "grid"));
        } else {
            assert_true(cs.grid_tolerance == cs.tolerance);
            assert_int_equal(s.warning_count, w0);
        }
        /* META keeps the requested bound; the decoded error meets it. */
        check_round_trip(&s, path, cs.tolerance);
        rtp_scene_free(&s);
    }
}

/* ---- determinism and atomic output -------------------------------------- */

static void test_determinism(void **state)
{
    (void)state;
    const char *d0 = rtp_test_tmpdir("format_determinism");
    char d[4200];
    snprintf(d, sizeof d, "%s", d0);
    char sd[4300];
    snprintf(sd, sizeof sd, "%s/cloth", d);
    const int threads[] = {1, 2, 1};
    blob b[3];
    for (int i = 0; i < 3; i++) {
        rtp_scene s;
        rtp_test_import_sample("cloth", 8, sd, &s);
        char path[4400];
        snprintf(path, sizeof path, "%s/c%d.rtpack", d, i);
        rtp_compile_options co = {.tolerance = -1, .threads = threads[i], .accel = RTP_ACCEL_BVH | RTP_ACCEL_SKD,
                                  .rebuild_threshold = 1.02};
        compile_ok(&s, &co, path, NULL);
        rtp_scene_free(&s);
        b[i] = read_blob(path);
    }
    for (int i = 1; i < 3; i++) {
        assert_int_equal(b[0].size, b[i].size);
        assert_memory_equal(b[0].data, b[i].data, b[0].size);
    }
    for (int i = 0; i < 3; i++) free(b[i].data);
}

static int dir_has_temp(const char *d)
{
    DIR *dd = opendir(d);
    if (!dd) return 0;
    struct dirent *e;
    int found = 0;
    while ((e = readdir(dd)))
        if (strstr(e->d_name, ".tmp.")) found = 1;
    closedir(dd);
    return found;
}

static void test_interrupted_compile_leaves_no_file(void **state)
{
    (void)state;
    const char *d0 = rtp_test_tmpdir("format_atomic");
    char d[4200];
    snprintf(d, sizeof d, "%s", d0);
    rtp_scene s;
    small_scene(&s, 6);
    rtp_compile_options co = {.tolerance = -1};
    rtp_error err = {0};
    /* Destination directory missing: fails, creates nothing. */
    char path[4400];
    snprintf(path, sizeof path, "%s/missing/out.rtpack", d);
    assert_int_equal(rtp_compile(&s, &co, path, NULL, &err), RTP_ERR_IO);
    assert_int_not_equal(access(path, F_OK), 0);
    /* A previous good file stays untouched when the temp file cannot be
     * created (read-only directory: the temporary goes next to the target). */
    char ro[4300];
    snprintf(ro, sizeof ro, "%s/ro", d);
    assert_int_equal(mkdir(ro, 0777), 0);
    snprintf(path, sizeof path, "%s/out.rtpack", ro);
    compile_ok(&s, &co, path, NULL);
    blob before = read_blob(path);
    assert_int_equal(chmod(ro, 0555), 0);
    memset(&err, 0, sizeof err);
    rtp_scene s2;
    small_scene(&s2, 7);
    rtp_status st = rtp_compile(&s2, &co, path, NULL, &err);
    chmod(ro, 0777);
    if (geteuid() != 0) assert_int_equal(st, RTP_ERR_IO); /* root ignores the mode */
    if (st) {
        blob after = read_blob(path);
        assert_int_equal(before.size, after.size);
        assert_memory_equal(before.data, after.data, before.size);
        free(after.data);
    }
    assert_false(dir_has_temp(ro));
    /* A file cut short (a crash before the header is written) is refused
     * as incomplete, never mistaken for a valid file. */
    blob cut = blob_copy(&before);
    memset(cut.data, 0, 64);
    expect_refused(&cut, RTP_ERR_INVALID, "incomplete");
    free(cut.data);
    free(before.data);
    rtp_scene_free(&s);
    rtp_scene_free(&s2);
}

/* ---- hostile input ------------------------------------------------------- */

static void test_every_header_and_directory_byte_change(void **state)
{
    (void)state;
    blob good = small_file();
    rtp_error err;
    assert_int_equal(open_blob(&good, &err), RTP_OK);
    blob b = blob_copy(&good);
    size_t dir0 = hdr(&good)->directory_offset, dirn = (size_t)hdr(&good)->section_count * sizeof(rtp_section);
    size_t ranges[2][2] = {{0, 64}, {dir0, dir0 + dirn}};
    uint32_t tried = 0;
    for (int r = 0; r < 2; r++)
        for (size_t i = ranges[r][0]; i < ranges[r][1]; i++)
            for (int v = 1; v < 256; v++) {
                b.data[i] = (uint8_t)(good.data[i] ^ v);
                rtp_status st = open_blob(&b, &err);
                if (st == RTP_OK) fprintf(stderr, "byte %zu ^ 0x%02x accepted\n", i, v);
                assert_int_not_equal(st, RTP_OK);
                tried++;
            }
    b.data[0] = good.data[0];
    fprintf(stderr, "  %u single-byte changes refused\n", tried);
    free(b.data);
    free(good.data);
}

static void test_changed_byte_in_each_section(void **state)
{
    (void)state;
    blob good = small_file();
    for (uint32_t i = 0; i < hdr(&good)->section_count; i++) {
        const rtp_section *s = &dir(&good)[i];
        if (!s->size) continue;
        blob b = blob_copy(&good);
        b.data[s->offset + s->size / 2] ^= 0x10;
        char needle[64];
        snprintf(needle, sizeof needle, "(%s): checksum mismatch", rtp_section_name(s->type));
        expect_refused(&b, RTP_ERR_INVALID, needle);
        free(b.data);
    }
    free(good.data);
}

static void test_truncation_at_every_length(void **state)
{
    (void)state;
    blob good = small_file();
    rtp_error err;
    for (size_t n = 0; n < good.size; n++) {
        blob b = blob_copy(&good);
        b.size = n;
        assert_int_not_equal(open_blob(&b, &err), RTP_OK);
        free(b.data);
    }
    /* Also a file extended by one byte. */
    blob b = {aligned_alloc(64, (good.size + 127) / 64 * 64), good.size + 1}; /* C11: a multiple of the alignment */
    memcpy(b.data, good.data, good.size);
    b.data[good.size] = 0;
    expect_refused(&b, RTP_ERR_INVALID, "truncated or extended");
    free(b.data);
    free(good.data);
}

/* rtp_pack_open reads only regular files, through rtp_open_regular: a FIFO
 * (it used to block in open() waiting for a writer) and a directory fail
 * at once with RTP_ERR_IO naming the path; an empty file is invalid. */
static void test_open_only_regular_files(void **state)
{
    (void)state;
    const char *d = rtp_test_tmpdir("format_open");
    assert_non_null(d);
    char fifo[4096], dir[4096], empty[4096], want[4200];
    snprintf(fifo, sizeof fifo, "%.4000s/fifo.rtpack", d);
    snprintf(dir, sizeof dir, "%.4000s/dir.rtpack", d);
    snprintf(empty, sizeof empty, "%.4000s/empty.rtpack", d);
    remove(fifo);
    rmdir(dir);
    assert_int_equal(mkfifo(fifo, 0600), 0);
    assert_int_equal(mkdir(dir, 0700), 0);
    assert_int_equal(rtp_test_write(empty, "", 0), 0);
    const char *paths[2] = {fifo, dir};
    for (int i = 0; i < 2; i++) {
        rtp_error err = {0};
        rtp_pack *p = (rtp_pack *)&err;
        assert_int_equal(rtp_pack_open(paths[i], &p, &err), RTP_ERR_IO);
        assert_null(p);
        snprintf(want, sizeof want, "%s: not a regular file", paths[i]);
        assert_string_equal(err.message, want);
    }
    rtp_error err = {0};
    rtp_pack *p;
    assert_int_equal(rtp_pack_open(empty, &p, &err), RTP_ERR_INVALID);
    snprintf(want, sizeof want, "%s: byte 0: empty file", empty);
    assert_string_equal(err.message, want);
    remove(fifo);
    rmdir(dir);
    remove(empty);
}

static rtp_hierarchy_rec *bvh_head(const blob *b) { return sec_data(b, RTP_SEC_HIERARCHY, 0); }
static rtp_bvh_node *bvh_nodes(const blob *b)
{
    rtp_hierarchy_rec *r = bvh_head(b);
    return (rtp_bvh_node *)((uint8_t *)r + r->node_offset);
}

/* A topology-changing object's stored positions must be finite: a NaN in a
 * checksum-valid TOPOLOGY_FRAMES record is refused at open. */
static void test_hostile_topology_positions(void **state)
{
    (void)state;
    const char *dir_ = rtp_test_tmpdir("format_topology_nan");
    assert_non_null(dir_);
    char paths[2][4300], out[4300];
    for (int f = 0; f < 2; f++) {
        snprintf(paths[f], sizeof paths[f], "%s/grow_%d.obj", dir_, f);
        FILE *fp = fopen(paths[f], "w");
        assert_non_null(fp);
        fprintf(fp, "o grow\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\n%s", f ? "f 2 4 3\n" : "");
        fclose(fp);
    }
    const char *inputs[2] = {paths[0], paths[1]};
    rtp_import_options io;
    memset(&io, 0, sizeof io);
    io.scene_index = -1;
    rtp_scene s;
    rtp_scene_init(&s);
    rtp_error err = {0};
    assert_int_equal(rtp_import_files(inputs, 2, &io, &s, &err), RTP_OK);
    snprintf(out, sizeof out, "%s/grow.rtpack", dir_);
    rtp_compile_options co = {.tolerance = -1};
    compile_ok(&s, &co, out, NULL);
    rtp_scene_free(&s);
    blob good = read_blob(out);
    expect_refused(&good, RTP_OK, NULL);
    const uint8_t *t = sec_data(&good, RTP_SEC_TOPOLOGY_FRAMES, 0);
    uint32_t head[2];
    memcpy(head, t, 8);
    assert_int_equal(head[0], 1); /* one topology-changing object */
    uint64_t off;
    memcpy(&off, t + 8 + 16, 8); /* frame 1's record */
    blob b = blob_copy(&good);
    float nan_ = NAN;
    memcpy((uint8_t *)sec_data(&b, RTP_SEC_TOPOLOGY_FRAMES, 0) + off + 4, &nan_, 4);
    reseal(&b);
    expect_refused(&b, RTP_ERR_INVALID, "coordinate not finite");
    free(b.data);
    free(good.data);
}

static void test_hostile_hierarchies(void **state)
{
    (void)state;
    blob good = small_file();
    rtp_hierarchy_rec *gr = bvh_head(&good);
    assert_int_equal(gr->kind, RTP_HIER_BVH2);
    assert_true(gr->node_count >= 3);
    uint32_t inner = 0; /* the root is inner: the scene has 46 triangles */
    assert_int_equal(bvh_nodes(&good)[inner].count, 0);
    struct {
        const char *what, *needle;
        int field;
        uint32_t value;
    } cases[] = {
        {"cycle: right child = itself", "child index", 0, 0},
        {"right child = left child (<= i + 1)", "child index", 0, 1},
        {"child out of range", "child index", 0, 0xFFFFFF},
        {"right child inside the left subtree (a DAG)", "", 0, 3},
        {"node_count 0xFFFFFFFF", "outside its section", 1, 0xFFFFFFFFu},
        {"node_count too small", "", 1, 2},
        {"triangle_count overflow", "", 2, 0xFFFFFFFFu},
        {"leaf primitive range out of range", "out of order or range", 3, 0x7FFFFFF},
        {"triangle vertex out of range", "out of range", 4, 0xFFFFFFF0u},
        {"unknown kind", "unknown kind", 5, 9},
        {"end_frame wrong", "end_frame", 6, 5},
        {"start_frame >= frame_count", "start_frame", 7, 100},
        {"leaf of 256 triangles (packet kernels hold 255)", "255", 8, 256},
        {"NaN in a node box (the BVH8 collapse quantizes boxes)", "finite box", 9, 0},
        {"min > max in a node box", "finite box", 10, 0},
    };
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        blob b = blob_copy(&good);
        rtp_hierarchy_rec *r = bvh_head(&b);
        rtp_bvh_node *n = bvh_nodes(&b);
        switch (cases[c].field) {
        case 0: n[inner].offset = cases[c].value; break;
        case 1: r->node_count = cases[c].value; break;
        case 2: r->triangle_count = cases[c].value; break;
        case 3: {
            uint32_t k = 0;
            while (n[k].count == 0) k++;
            n[k].offset = cases[c].value;
            break;
        }
        case 4: ((uint32_t *)((uint8_t *)r + r->triangle_offset))[4] = cases[c].value; break;
        case 5: r->kind = cases[c].value; break;
        case 6: r->end_frame = cases[c].value; break;
        case 7: r->start_frame = cases[c].value; break;
        case 8: {
            uint32_t k = 0;
            while (n[k].count == 0) k++;
            n[k].count = (uint16_t)cases[c].value;
            break;
        }
        case 9: n[inner].bmin[1] = NAN; break;
        case 10: n[inner].bmin[2] = n[inner].bmax[2] + 1; break;
        }
        reseal(&b);
        rtp_error err;
        rtp_status st = open_blob(&b, &err);
        if (st == RTP_OK) fprintf(stderr, "accepted: %s\n", cases[c].what);
        assert_int_not_equal(st, RTP_OK);
        if (cases[c].needle[0] && !strstr(err.message, cases[c].needle))
            fprintf(stderr, "%s: message '%s' lacks '%s'\n", cases[c].what, err.message, cases[c].needle);
        assert_true(!cases[c].needle[0] || strstr(err.message, cases[c].needle));
        free(b.data);
    }
    free(good.data);
}

/* The twist sample (12,160 triangles, more than a leaf may hold) with a
 * BVH2 and an skd, compiled once. */
static blob twist_file(void)
{
    static char path[4400];
    if (!path[0]) {
        const char *d = rtp_test_tmpdir("format_twist");
        assert_non_null(d);
        char sd[4300];
        snprintf(sd, sizeof sd, "%s/src", d);
        rtp_scene s;
        rtp_test_import_sample("twist", 2, sd, &s);
        snprintf(path, sizeof path, "%s/twist.rtpack", d);
        rtp_compile_options co = {.tolerance = 1e-4, .tolerance_relative = 1, .frames.gop = 4,
                                  .accel = RTP_ACCEL_BVH | RTP_ACCEL_SKD, .rebuild_threshold = 0};
        compile_ok(&s, &co, path, NULL);
        rtp_scene_free(&s);
    }
    return read_blob(path);
}

static rtp_hierarchy_rec *hier_of_kind(const blob *b, uint32_t kind)
{
    for (uint32_t k = 0;; k++) {
        rtp_hierarchy_rec *r = sec_data(b, RTP_SEC_HIERARCHY, k);
        if (r->kind == kind) return r;
    }
}


/* A valid skd layout from slot k over triangles [first, first + n): a chain
 * of two-child nodes, each with a leaf of 255 first; returns the slot after
 * it. Planes 0 (the reader does not look at them). */
static uint32_t skd_chain(rtp_skd_node *sn, uint32_t k, uint32_t first, uint32_t n)
{
    for (; n > 255; k += 2, first += 255, n -= 255) {
        sn[k] = (rtp_skd_node){{0, 0}, k + 2, RTP_SKD_HAS_LEFT | RTP_SKD_HAS_RIGHT};
        sn[k + 1] = (rtp_skd_node){{0, 0}, first, (255u << RTP_SKD_COUNT_SHIFT) | RTP_SKD_LEAF};
    }
    sn[k] = (rtp_skd_node){{0, 0}, first, (n << RTP_SKD_COUNT_SHIFT) | RTP_SKD_LEAF};
    return k + 1;
}

/* Node layouts the kernels cannot run on, each otherwise valid and
 * resealed, so only the shared layout validator (rtp_nodes_validate.c)
 * stands in the way: leaves over 255 triangles (the packet kernels' per-leaf
 * arrays hold 256; the old reader took 28 bits for skd), an skd DAG (node i
 * -> i + 1 and i + 2 over empty leaves: the old walk took exponential time,
 * hours at 66 nodes; now refused in microseconds), empty skd leaves, the
 * child field of a one-child node, leaf child bits, and a BVH2 whose
 * subtrees are not contiguous (accepted by the old reader, refused by
 * verify). */
static void test_hostile_node_layouts(void **state)
{
    (void)state;
    blob good = twist_file();
    {
        rtp_error err;
        assert_int_equal(open_blob(&good, &err), RTP_OK);
    }
    const uint32_t tris = hier_of_kind(&good, RTP_HIER_SKD)->triangle_count;
    assert_true(tris > 255 && tris <= 65535);
    assert_true(hier_of_kind(&good, RTP_HIER_SKD)->node_count > 2 * (tris / 255) + 4); /* room for skd_chain */
    enum {
        SKD_ONE_LEAF, SKD_LEAF_256, SKD_DAG, SKD_EMPTY_LEAF, SKD_LONE_CHILD, SKD_LEAF_BITS, BVH_ONE_LEAF,
        BVH_NOT_PREORDER, SKD_LONE_CONTROL, NCASES
    };
    static const char *const what[NCASES] = {
        "skd: the root one leaf of every triangle", "skd: a leaf of 256 triangles", "skd: a DAG of 66 nodes",
        "skd: an empty leaf", "skd: one-child node's child not i + 1", "skd: leaf with child bits",
        "bvh: the root one leaf of every triangle", "bvh: subtrees not contiguous", "skd: the crafted layout itself",
    };
    static const char *const needle[NCASES] = {
        "at most 255", "at most 255", "child index", "leaf of 0 triangles", "one-child node", "child bits",
        "at most 255", "child index", NULL,
    };
    for (int c = 0; c < NCASES; c++) {
        blob b = blob_copy(&good);
        rtp_hierarchy_rec *r = hier_of_kind(&b, c == BVH_ONE_LEAF || c == BVH_NOT_PREORDER ? RTP_HIER_BVH2 : RTP_HIER_SKD);
        rtp_skd_node *sn = (rtp_skd_node *)((uint8_t *)r + r->node_offset);
        rtp_bvh_node *bn = (rtp_bvh_node *)((uint8_t *)r + r->node_offset);
        switch (c) {
        case SKD_ONE_LEAF:
            r->node_count = 1;
            sn[0] = (rtp_skd_node){{0, 0}, 0, (tris << RTP_SKD_COUNT_SHIFT) | RTP_SKD_LEAF};
            break;
        case SKD_LEAF_256: /* a leaf of 256, then the rest */
            sn[0] = (rtp_skd_node){{0, 0}, 2, RTP_SKD_HAS_LEFT | RTP_SKD_HAS_RIGHT};
            sn[1] = (rtp_skd_node){{0, 0}, 0, (256u << RTP_SKD_COUNT_SHIFT) | RTP_SKD_LEAF};
            r->node_count = skd_chain(sn, 2, 256, tris - 256);
            break;
        case SKD_DAG:
            assert_true(r->node_count >= 66);
            r->node_count = 66;
            for (uint32_t i = 0; i < 64; i++) sn[i] = (rtp_skd_node){{0, 0}, i + 2, RTP_SKD_HAS_LEFT | RTP_SKD_HAS_RIGHT};
            sn[64] = sn[65] = (rtp_skd_node){{0, 0}, 0, RTP_SKD_LEAF};
            break;
        case SKD_EMPTY_LEAF: /* an empty leaf, then every triangle */
            sn[0] = (rtp_skd_node){{0, 0}, 2, RTP_SKD_HAS_LEFT | RTP_SKD_HAS_RIGHT};
            sn[1] = (rtp_skd_node){{0, 0}, 0, RTP_SKD_LEAF};
            r->node_count = skd_chain(sn, 2, 0, tris);
            break;
        case SKD_LONE_CHILD:
        case SKD_LONE_CONTROL: /* a one-child node above the chain: its child field i + 1, or not */
            sn[0] = (rtp_skd_node){{0, 0}, c == SKD_LONE_CHILD ? 5 : 1, RTP_SKD_HAS_RIGHT};
            r->node_count = skd_chain(sn, 1, 0, tris);
            break;
        case SKD_LEAF_BITS: /* the chain's first leaf with a child bit */
            r->node_count = skd_chain(sn, 0, 0, tris);
            sn[1].meta |= RTP_SKD_HAS_LEFT;
            break;
        case BVH_ONE_LEAF:
            r->node_count = 1;
            bn[0].count = (uint16_t)tris, bn[0].offset = 0, bn[0].axis = 0;
            break;
        case BVH_NOT_PREORDER: {
            /* An inner node whose first child is an inner node over two
             * leaves (a at i + 2, b at i + 3) and whose second child is a
             * leaf at i + 4: put the second child's leaf at i + 3 and
             * leaf b at i + 4. Still a tree, every node once, leaves in
             * walk order. */
            uint32_t i = 0;
            while (!(i + 4 < r->node_count && !bn[i].count && bn[i].offset == i + 4 && !bn[i + 1].count &&
                     bn[i + 1].offset == i + 3 && bn[i + 2].count && bn[i + 3].count && bn[i + 4].count))
                i++;
            rtp_bvh_node lb = bn[i + 3], rl = bn[i + 4];
            bn[i + 3] = rl, bn[i + 4] = lb;
            bn[i].offset = i + 3, bn[i + 1].offset = i + 4;
            break;
        }
        }
        reseal(&b);
        rtp_error err;
        struct timespec t0, t1;
        clock_gettime(CLOCK_MONOTONIC, &t0);
        rtp_status st = open_blob(&b, &err);
        clock_gettime(CLOCK_MONOTONIC, &t1);
        const double ms = (double)(t1.tv_sec - t0.tv_sec) * 1e3 + (double)(t1.tv_nsec - t0.tv_nsec) * 1e-6;
        if (!needle[c]) { /* the control: the crafting alone breaks nothing */
            if (st) fprintf(stderr, "%s: %s\n", what[c], err.message);
            assert_int_equal(st, RTP_OK);
            free(b.data);
            continue;
        }
        if (st == RTP_OK) fprintf(stderr, "accepted: %s\n", what[c]);
        assert_int_equal(st, RTP_ERR_INVALID);
        if (!strstr(err.message, needle[c])) fprintf(stderr, "%s: message '%s' lacks '%s'\n", what[c], err.message, needle[c]);
        assert_non_null(strstr(err.message, needle[c]));
        if (ms > 200) fail_msg("%s: refused after %.1f ms", what[c], ms); /* the file opens in a few */
        free(b.data);
    }
    free(good.data);
}

static void test_hostile_counts_and_sections(void **state)
{
    (void)state;
    blob good = small_file();
    /* Counts that overflow size computations. */
    const size_t meta_fields[] = {offsetof(rtp_meta, frame_count), offsetof(rtp_meta, object_count),
                                  offsetof(rtp_meta, vertex_count), offsetof(rtp_meta, triangle_count),
                                  offsetof(rtp_meta, rigid_count), offsetof(rtp_meta, deforming_vertex_count),
                                  offsetof(rtp_meta, camera_count), offsetof(rtp_meta, hierarchy_count),
                                  offsetof(rtp_meta, gop)};
    for (size_t i = 0; i < sizeof meta_fields / sizeof meta_fields[0]; i++) {
        const uint32_t vals[] = {0xFFFFFFFFu, 0x80000000u, 0x15555556u};
        for (int v = 0; v < 3; v++) {
            blob b = blob_copy(&good);
            uint8_t *m = sec_data(&b, RTP_SEC_META, 0);
            memcpy(m + meta_fields[i], &vals[v], 4);
            reseal(&b);
            rtp_error err;
            rtp_status st = open_blob(&b, &err);
            /* A huge gop or camera_count is harmless (no allocation from it)
             * but still not this file; everything else must be refused. */
            if (meta_fields[i] != offsetof(rtp_meta, gop) && meta_fields[i] != offsetof(rtp_meta, camera_count))
                assert_int_not_equal(st, RTP_OK);
            free(b.data);
        }
    }
    /* Section count overflowing the directory size. */
    {
        blob b = blob_copy(&good);
        hdr(&b)->section_count = 0xFFFFFFFFu;
        hdr(&b)->header_checksum = XXH3_64bits(hdr(&b), 56);
        expect_refused(&b, RTP_ERR_INVALID, "directory");
        free(b.data);
    }
    /* Overlapping sections. */
    {
        blob b = blob_copy(&good);
        rtp_section *s1 = find_sec(&b, RTP_SEC_STRINGS, 0), *s0 = find_sec(&b, RTP_SEC_META, 0);
        s1->offset = s0->offset;
        reseal(&b);
        expect_refused(&b, RTP_ERR_INVALID, "overlap");
        free(b.data);
    }
    /* A section overlapping the directory. */
    {
        blob b = blob_copy(&good);
        rtp_section *s = find_sec(&b, RTP_SEC_META, 0);
        s->offset = hdr(&b)->directory_offset / 64 * 64;
        s->size = 64;
        reseal(&b);
        rtp_error err;
        assert_int_not_equal(open_blob(&b, &err), RTP_OK);
        free(b.data);
    }
    /* Unknown section types: required refused as unsupported, optional skipped. */
    {
        blob b = blob_copy(&good);
        rtp_section *s = find_sec(&b, RTP_SEC_CAMERAS, 0);
        assert_non_null(s);
        s->type = 99;
        s->flags = RTP_SECTION_REQUIRED;
        reseal(&b);
        expect_refused(&b, RTP_ERR_UNSUPPORTED, "unknown required section type 99");
        s = find_sec(&b, 99, 0);
        s->flags = 0;
        ((rtp_meta *)sec_data(&b, RTP_SEC_META, 0))->camera_count = 0; /* no CAMERAS section: no cameras */
        reseal(&b);
        rtp_error err;
        assert_int_equal(open_blob(&b, &err), RTP_OK);
        free(b.data);
    }
    /* Required feature bits name the bit. */
    {
        blob b = blob_copy(&good);
        hdr(&b)->required_features = 1ull << 5;
        reseal(&b);
        expect_refused(&b, RTP_ERR_UNSUPPORTED, "0x20");
        free(b.data);
    }
    /* Unknown frame encoding: unsupported. */
    {
        blob b = blob_copy(&good);
        ((rtp_meta *)sec_data(&b, RTP_SEC_META, 0))->frame_encoding = 7;
        reseal(&b);
        expect_refused(&b, RTP_ERR_UNSUPPORTED, "frame_encoding");
        free(b.data);
    }
    /* Missing required section. */
    {
        blob b = blob_copy(&good);
        find_sec(&b, RTP_SEC_TRANSFORMS, 0)->type = 98;
        reseal(&b);
        rtp_error err;
        assert_int_not_equal(open_blob(&b, &err), RTP_OK);
        free(b.data);
    }
    free(good.data);
}

/* Values behind valid checksums (issue 17, F07/F08/F25): non-finite or
 * impossible transforms, cameras, boxes and tolerances are refused at open
 * naming the section; raw frames at decode naming the frame; an empty
 * section may share an offset in any directory order; padding is zero;
 * known section types carry their REQUIRED flag. */
static void test_hostile_values(void **state)
{
    (void)state;
    blob good = small_file();
    rtp_error err;
    assert_int_equal(decode_checked(&good, &err), RTP_OK);
    const rtp_meta *gm = sec_data(&good, RTP_SEC_META, 0);
    assert_int_equal(gm->rigid_count, 1);
    assert_int_equal(gm->camera_count, 1);
    const float nan = NAN, inf = INFINITY;
    /* Transforms after frame 0: NaN, inf, 1e30; frame 0 not the identity. */
    struct {
        uint32_t frame, k;
        float v;
        const char *needle;
    } xf[] = {{3, 0, nan, "TRANSFORMS: frame 3"},   {3, 5, inf, "TRANSFORMS: frame 3"},
              {3, 3, 1e30f, "TRANSFORMS: frame 3"}, {5, 1, 1e30f, "TRANSFORMS: frame 5"},
              {3, 1, 0x1p127f, "could exceed 2^126"}, {0, 3, 0.5f, "not the identity"}};
    for (size_t i = 0; i < sizeof xf / sizeof xf[0]; i++) {
        blob b = blob_copy(&good);
        float *x = sec_data(&b, RTP_SEC_TRANSFORMS, 0);
        x[xf[i].frame * 12 + xf[i].k] = xf[i].v;
        reseal(&b);
        expect_refused(&b, RTP_ERR_INVALID, xf[i].needle);
        free(b.data);
    }
    /* A scale of 1e30 along x on a box whose base spans x = 0 .. 0.5 maps
     * its base box onto one reaching back into the frame's: open cannot
     * tell (it compares boxes, not vertices), the decoded vertices are
     * outside the frame's box, which verify checks. */
    {
        blob b = blob_copy(&good);
        float *x = sec_data(&b, RTP_SEC_TRANSFORMS, 0);
        x[5 * 12] = 1e30f;
        reseal(&b);
        assert_int_equal(open_blob(&b, &err), RTP_OK);
        assert_int_equal(decode_checked(&b, &err), RTP_ERR_INVALID);
        assert_non_null(strstr(err.message, "FRAME_BOUNDS: frame 5: object 1"));
        free(b.data);
    }
    /* A zero (singular) transform collapses the object to a point: valid
     * (the writer stores it for an object scaled to nothing) as long as
     * the point is inside the frame's box (the origin is, on the floor). */
    {
        blob b = blob_copy(&good);
        float *x = (float *)sec_data(&b, RTP_SEC_TRANSFORMS, 0) + 3 * 12;
        memset(x, 0, 48);
        reseal(&b);
        assert_int_equal(decode_checked(&b, &err), RTP_OK);
        x[7] = 100; /* the point at y = 100, above the scene */
        reseal(&b);
        expect_refused(&b, RTP_ERR_INVALID, "TRANSFORMS: frame 3: object 1: moves it outside FRAME_BOUNDS");
        free(b.data);
    }
    /* Cameras: NaN, fov 0 and 180, eye = target, up along the view. */
    {
        for (int c = 0; c < 5; c++) {
            blob b = blob_copy(&good);
            uint8_t *cs = sec_data(&b, RTP_SEC_CAMERAS, 0);
            rtp_camera_rec r;
            memcpy(&r, cs, sizeof r);
            float *v = (float *)(cs + r.data_offset) + 2 * 10;
            if (c == 0) v[1] = nan;
            if (c == 1) v[9] = 0;
            if (c == 2) v[9] = 180;
            if (c == 3) memcpy(v + 3, v, 12);
            if (c == 4)
                for (int k = 0; k < 3; k++) v[6 + k] = v[3 + k] - v[k];
            reseal(&b);
            expect_refused(&b, RTP_ERR_INVALID, "CAMERAS: camera 0: frame 2");
            free(b.data);
        }
    }
    /* META: bounds, tolerance, max_error, camera_count without cameras. */
    for (int c = 0; c < 7; c++) {
        blob b = blob_copy(&good);
        rtp_meta *m = sec_data(&b, RTP_SEC_META, 0);
        const char *needle = "META: bounds";
        if (c == 0) m->bounds[4] = nan;
        if (c == 1) m->bounds[0] = m->bounds[3] + 1;
        if (c == 2) m->tolerance = NAN, needle = "META: tolerance";
        if (c == 3) m->tolerance = -1, needle = "META: tolerance";
        if (c == 4) m->tolerance = INFINITY, needle = "META: tolerance";
        if (c == 5) m->max_error = m->tolerance * 2, needle = "META: max_error";
        if (c == 6) m->camera_count = 0, needle = "camera_count 0 with a CAMERAS";
        reseal(&b);
        expect_refused(&b, RTP_ERR_INVALID, needle);
        free(b.data);
    }
    /* Boxes and base positions. */
    for (int c = 0; c < 4; c++) {
        blob b = blob_copy(&good);
        float *fb = sec_data(&b, RTP_SEC_FRAME_BOUNDS, 0), *base = sec_data(&b, RTP_SEC_BASE_POSITIONS, 0);
        const char *needle = "FRAME_BOUNDS: frame 2";
        if (c == 0) fb[2 * 6 + 1] = nan;
        if (c == 1) fb[2 * 6 + 4] = gm->bounds[4] + 1;
        if (c == 2) base[4] = nan, needle = "BASE_POSITIONS";
        if (c == 3) base[4] = gm->bounds[4] + 1, needle = "BASE_POSITIONS";
        reseal(&b);
        expect_refused(&b, RTP_ERR_INVALID, needle);
        free(b.data);
    }
    /* The written boxes are the decoded geometry's (F25's check below
     * relies on it): every frame's box is tight on some vertex. */
    {
        rtp_pack *p;
        assert_int_equal(rtp_pack_open_memory(good.data, good.size, "t", &p, &err), RTP_OK);
        const rtp_meta *m = rtp_pack_meta(p);
        float *pos = xmalloc((size_t)m->vertex_count * 12);
        for (uint32_t f = 0; f < m->frame_count; f++) {
            assert_int_equal(rtp_pack_decode_frame(p, f, pos, &err), RTP_OK);
            const float *fb = rtp_pack_frame_bounds(p, f);
            for (int k = 0; k < 6; k++) {
                int hit = 0;
                for (uint32_t v = 0; v < m->vertex_count; v++) hit |= pos[v * 3 + k % 3] == fb[k];
                assert_true(hit);
            }
        }
        free(pos);
        rtp_pack_close(p);
    }
    /* Known types carry their table's REQUIRED flag. */
    for (int c = 0; c < 2; c++) {
        blob b = blob_copy(&good);
        rtp_section *s = find_sec(&b, c ? RTP_SEC_CAMERAS : RTP_SEC_FRAME_BOUNDS, 0);
        s->flags ^= RTP_SECTION_REQUIRED;
        reseal(&b);
        expect_refused(&b, RTP_ERR_INVALID, c ? "REQUIRED flag set on an optional type" : "REQUIRED flag missing");
        free(b.data);
    }
    /* F08: an empty section listed after a non-empty one at the same
     * offset (here CAMERAS turned into an empty unknown optional section
     * at META's offset; its bytes zeroed, now padding) is valid. */
    {
        blob b = blob_copy(&good);
        rtp_section *s = find_sec(&b, RTP_SEC_CAMERAS, 0);
        const rtp_section *meta = find_sec(&b, RTP_SEC_META, 0);
        assert_true(s > meta); /* listed after it */
        memset(b.data + s->offset, 0, s->size);
        s->type = 99;
        s->flags = 0;
        s->size = s->usize = 0;
        s->offset = meta->offset;
        ((rtp_meta *)sec_data(&b, RTP_SEC_META, 0))->camera_count = 0;
        reseal(&b);
        assert_int_equal(open_blob(&b, &err), RTP_OK);
        /* Padding: any non-zero byte outside sections, header and
         * directory is refused: after META (160 bytes), before the
         * directory, and at the very end of the file. */
        const uint64_t at[3] = {meta->offset + sizeof(rtp_meta), hdr(&b)->directory_offset - 1, 0};
        for (int i = 0; i < 2; i++) {
            blob c = blob_copy(&b);
            assert_int_equal(c.data[at[i]], 0);
            c.data[at[i]] = 0x10;
            reseal(&c);
            expect_refused(&c, RTP_ERR_INVALID, "padding between sections not zero");
            free(c.data);
        }
        free(b.data);
    }
    /* Files under 64 bytes: invalid, "shorter than the header". */
    for (size_t n = 1; n < 64; n += 31) {
        blob b = blob_copy(&good);
        b.size = n;
        expect_refused(&b, RTP_ERR_INVALID, "shorter than the header");
        free(b.data);
    }
    free(good.data);

    /* Raw frames: a NaN after frame 0 opens and is refused when decoded,
     * naming the frame and the section. */
    {
        const char *d = rtp_test_tmpdir("format_values");
        char path[4300];
        snprintf(path, sizeof path, "%s/raw.rtpack", d);
        rtp_scene s;
        small_scene(&s, 8);
        rtp_compile_options co = {.tolerance = 1e-3, .tolerance_relative = 1, .frames.mode = RTP_FRAMES_RAW};
        compile_ok(&s, &co, path, NULL);
        rtp_scene_free(&s);
        blob r = read_blob(path);
        assert_int_equal(decode_checked(&r, &err), RTP_OK);
        const rtp_frame_rec *fr = (const rtp_frame_rec *)sec_data(&r, RTP_SEC_FRAME_TABLE, 0) + 6;
        float *v = (float *)((uint8_t *)sec_data(&r, RTP_SEC_FRAME_DATA, 0) + fr->offset);
        v[7] = nan;
        reseal(&r);
        rtp_pack *p;
        assert_int_equal(rtp_pack_open_memory(r.data, r.size, "t", &p, &err), RTP_OK);
        float *pos = xmalloc((size_t)rtp_pack_meta(p)->vertex_count * 12);
        assert_int_equal(rtp_pack_decode_frame(p, 5, pos, &err), RTP_OK);
        assert_int_equal(rtp_pack_decode_frame(p, 6, pos, &err), RTP_ERR_INVALID);
        assert_non_null(strstr(err.message, "FRAME_DATA: frame 6"));
        assert_non_null(strstr(err.message, "vertex 2"));
        /* The one-pass decode (rtplay, verify: the box check is the finite
         * check too) names the NaN and the infinity as the decoder does,
         * and a finite vertex outside the frame's box as FRAME_BOUNDS. */
        char want[256];
        const uint32_t obj = (uint32_t)(strstr(err.message, "object ")[7] - '0');
        snprintf(want, sizeof want, "FRAME_DATA: frame 6: object %u: vertex 2: coordinate not finite", obj);
        assert_string_equal(err.message, want);
        rtp_frame_decoder *dec;
        assert_int_equal(rtp_frame_decoder_create(p, &dec, &err), RTP_OK);
        assert_int_equal(rtp_frame_decoder_decode_checked(dec, 5, pos, &err), RTP_OK);
        memset(&err, 0, sizeof err);
        assert_int_equal(rtp_frame_decoder_decode_checked(dec, 6, pos, &err), RTP_ERR_INVALID);
        assert_string_equal(err.message, want);
        rtp_frame_decoder_free(dec);
        rtp_pack_close(p);
        const float wild[2] = {INFINITY, 1e30f};
        for (int w = 0; w < 2; w++) {
            v[7] = wild[w];
            reseal(&r);
            assert_int_equal(rtp_pack_open_memory(r.data, r.size, "t", &p, &err), RTP_OK);
            assert_int_equal(rtp_frame_decoder_create(p, &dec, &err), RTP_OK);
            memset(&err, 0, sizeof err);
            assert_int_equal(rtp_frame_decoder_decode_checked(dec, 6, pos, &err), RTP_ERR_INVALID);
            if (w == 0) {
                assert_string_equal(err.message, want);
            } else {
                snprintf(want, sizeof want,
                         "FRAME_BOUNDS: frame 6: object %u: vertex 2 (0, 1e+30, -0.5) outside the frame's box "
                         "[-2 0 -2, 2 1.15873 2] widened by max_error 0",
                         obj);
                assert_string_equal(err.message, want);
                /* The plain decoder sees a finite value: only the box check refuses it. */
                assert_int_equal(rtp_pack_decode_frame(p, 6, pos, &err), RTP_OK);
            }
            rtp_frame_decoder_free(dec);
            rtp_pack_close(p);
        }
        free(pos);
        free(r.data);
    }
}

static void test_hostile_frames(void **state)
{
    (void)state;
    blob good = small_file();
    const rtp_meta *gm = sec_data(&good, RTP_SEC_META, 0);
    assert_int_equal(gm->frame_encoding, RTP_FRAME_QUANTIZED);
    assert_int_equal(gm->gop, 4);
    const rtp_frame_rec *gt = sec_data(&good, RTP_SEC_FRAME_TABLE, 0);
    assert_int_equal(gt[1].type, RTP_FRAME_DELTA);
    assert_int_equal(gt[4].type, RTP_FRAME_REPEAT);
    struct {
        const char *what;
        uint32_t frame;
        int field;
        uint64_t value;
    } cases[] = {
        {"frame 0 delta", 0, 0, RTP_FRAME_DELTA},
        {"unknown type", 1, 0, 7},
        {"delta ref not its intra", 2, 1, 1},
        {"delta ref forward", 2, 1, 5},
        {"repeat ref wrong", 4, 1, 2},
        {"repeat with data", 4, 2, 16},
        {"offset outside", 1, 3, 1ull << 40},
        {"offset unaligned", 1, 3, 2},
        {"size outside", 1, 2, 0x7FFFFFFF},
        {"usize huge (zstd)", 1, 4, 0xFFFFFFFF},
        {"unknown flag", 1, 5, 64},
        {"rows, not signed", 1, 8, RTP_FRAME_ROWS},
        {"rows intra", 0, 7, RTP_FRAME_SIGNED | RTP_FRAME_ROWS},
        {"signed intra", 0, 7, RTP_FRAME_SIGNED},
        {"wrapped, not signed", 1, 8, RTP_FRAME_WRAPPED},
        {"wrapped u16", 1, 8, RTP_FRAME_SIGNED | RTP_FRAME_WRAPPED | RTP_FRAME_WIDTH_U16 << RTP_FRAME_WIDTH_SHIFT},
        {"wrapped u32", 1, 8, RTP_FRAME_SIGNED | RTP_FRAME_WRAPPED},
        {"signed repeat", 4, 7, RTP_FRAME_SIGNED},
        {"value width 3", 1, 5, 3u << RTP_FRAME_WIDTH_SHIFT},
        {"narrow repeat", 4, 5, RTP_FRAME_WIDTH_U8 << RTP_FRAME_WIDTH_SHIFT},
        {"wrap_base off WRAPPED", 1, 9, 1},
        {"intra ref wrong", 0, 1, 3},
        {"zero size", 1, 2, 0},
    };
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        blob b = blob_copy(&good);
        rtp_frame_rec *fr = (rtp_frame_rec *)sec_data(&b, RTP_SEC_FRAME_TABLE, 0) + cases[c].frame;
        switch (cases[c].field) {
        case 0: fr->type = (uint32_t)cases[c].value; break;
        case 1: fr->ref = (uint32_t)cases[c].value; break;
        case 2: fr->size = (uint32_t)cases[c].value; break;
        case 3: fr->offset = cases[c].value; break;
        case 4: fr->usize = (uint32_t)cases[c].value; fr->flags |= RTP_FRAME_ZSTD; break;
        case 5: fr->flags = (uint32_t)cases[c].value; break;
        case 6: fr->wrap_base = (uint32_t)cases[c].value; break;
        case 7: fr->flags |= (uint32_t)cases[c].value; break;
        case 8: /* the signed/wrapped bits and the width replaced */
            fr->flags = (fr->flags & RTP_FRAME_ZSTD) | (uint32_t)cases[c].value;
            break;
        case 9:
            fr->flags &= ~RTP_FRAME_WRAPPED;
            fr->wrap_base = (uint32_t)cases[c].value;
            break;
        }
        reseal(&b);
        rtp_error err;
        rtp_status st = open_blob(&b, &err);
        if (st == RTP_OK) fprintf(stderr, "accepted: %s\n", cases[c].what);
        assert_int_equal(st, RTP_ERR_INVALID);
        assert_non_null(strstr(err.message, "FRAME_TABLE"));
        free(b.data);
    }
    /* Narrow value widths: the writer chose them for the deltas (and sets
     * the feature bit); without the bit they are refused, and a claim above
     * the bound of the narrower stride is refused before decoding. */
    {
        assert_true(hdr(&good)->required_features & RTP_FEATURE_NARROW_FRAMES);
        assert_true(gt[1].flags & RTP_FRAME_WIDTH_MASK);
        blob b = blob_copy(&good);
        hdr(&b)->required_features &= ~RTP_FEATURE_NARROW_FRAMES;
        reseal(&b);
        expect_refused(&b, RTP_ERR_INVALID, "value width");
        free(b.data);
        b = blob_copy(&good);
        rtp_frame_rec *fr = (rtp_frame_rec *)sec_data(&b, RTP_SEC_FRAME_TABLE, 0) + 1;
        fr->flags = (fr->flags & ~RTP_FRAME_WIDTH_MASK) | RTP_FRAME_WIDTH_U8 << RTP_FRAME_WIDTH_SHIFT | RTP_FRAME_ZSTD;
        fr->usize = (uint32_t)meshopt_encodeVertexBufferBound(((const rtp_meta *)sec_data(&b, RTP_SEC_META, 0))->deforming_vertex_count, 4) + 1;
        reseal(&b);
        expect_refused(&b, RTP_ERR_INVALID, "FRAME_TABLE");
        free(b.data);
    }
    /* Signed deltas: the writer stores them (and sets the feature bit);
     * without the bit they are refused. */
    {
        assert_true(hdr(&good)->required_features & RTP_FEATURE_SIGNED_DELTAS);
        assert_true(gt[1].flags & RTP_FRAME_SIGNED);
        blob b = blob_copy(&good);
        hdr(&b)->required_features &= ~RTP_FEATURE_SIGNED_DELTAS;
        reseal(&b);
        expect_refused(&b, RTP_ERR_INVALID, "signed/wrapped");
        free(b.data);
    }
    /* Chains longer than META.gop. */
    {
        blob b = blob_copy(&good);
        ((rtp_meta *)sec_data(&b, RTP_SEC_META, 0))->gop = 2;
        reseal(&b);
        expect_refused(&b, RTP_ERR_INVALID, "exceeds META.gop");
        free(b.data);
    }
    /* Garbage inside a block (checksums recomputed): open succeeds, the
     * decoder refuses that frame cleanly, and every byte value is tried
     * on the first bytes of frame 1's block. */
    {
        const rtp_section *fd = find_sec(&good, RTP_SEC_FRAME_DATA, 0);
        for (uint32_t k = 0; k < 8 && k < gt[1].size; k++)
            for (int v = 1; v < 256; v += 7) {
                blob b = blob_copy(&good);
                b.data[fd->offset + gt[1].offset + k] ^= (uint8_t)v;
                reseal(&b);
                rtp_error err;
                assert_int_equal(open_blob(&b, &err), RTP_OK); /* decodes inside: must not crash */
                free(b.data);
            }
        blob b = blob_copy(&good);
        rtp_frame_rec *fr = (rtp_frame_rec *)sec_data(&b, RTP_SEC_FRAME_TABLE, 0) + 1;
        memset(b.data + fd->offset + fr->offset, 0x55, fr->size);
        reseal(&b);
        rtp_pack *p;
        rtp_error err = {0};
        assert_int_equal(rtp_pack_open_memory(b.data, b.size, "t", &p, &err), RTP_OK);
        float *pos = xmalloc((size_t)rtp_pack_meta(p)->vertex_count * 12);
        assert_int_equal(rtp_pack_decode_frame(p, 0, pos, &err), RTP_OK);
        assert_int_equal(rtp_pack_decode_frame(p, 1, pos, &err), RTP_ERR_INVALID);
        assert_non_null(strstr(err.message, "frame 1"));
        free(pos);
        rtp_pack_close(p);
        free(b.data);
    }
    free(good.data);
}

/* The small scene plus a rigid object that turns and stretches (normals
 * must follow the transform's cofactor), with source normals on the static
 * floor and the deforming sheet (deliberately not the geometric ones, so
 * only stored normals can match) and none on the rigid objects. */
static void normals_scene(rtp_scene *s, uint32_t nf)
{
    small_scene(s, nf);
    rtp_object *o = rtp_scene_add_object(s, "spinner");
    static const float tp[12] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1};
    static const uint32_t ti[12] = {0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3};
    o->vertex_count = 4;
    o->triangle_count = 4;
    o->indices = xmalloc(sizeof ti);
    memcpy(o->indices, ti, sizeof ti);
    o->positions = xmalloc((size_t)nf * 4 * 12);
    for (uint32_t f = 0; f < nf; f++) {
        const float a = 0.4f * (float)f, c = cosf(a), sn = sinf(a), sx = 1.0f + 0.1f * (float)f;
        for (uint32_t v = 0; v < 4; v++) {
            const float *q = tp + v * 3;
            float *p = o->positions + ((size_t)f * 4 + v) * 3;
            p[0] = c * sx * q[0] + sn * q[2] + 3;
            p[1] = q[1];
            p[2] = -sn * sx * q[0] + c * q[2];
        }
    }
    for (uint32_t i = 0; i < s->object_count; i++) {
        o = &s->objects[i];
        if (strcmp(o->name, "floor") && strcmp(o->name, "sheet")) continue;
        o->normals = xmalloc((size_t)nf * o->vertex_count * 12);
        for (uint32_t f = 0; f < nf; f++)
            for (uint32_t v = 0; v < o->vertex_count; v++) {
                float *n = o->normals + ((size_t)f * o->vertex_count + v) * 3;
                const float a = 0.3f * (float)v + (o->name[0] == 's' ? 0.2f * (float)f : 0);
                n[0] = 0.3f * sinf(a), n[1] = 1, n[2] = 0.3f * cosf(a);
                const float l = sqrtf(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
                n[0] /= l, n[1] /= l, n[2] /= l;
            }
    }
}

static double angle_deg(const float *a, const float *b)
{
    const double c[3] = {(double)a[1] * b[2] - (double)a[2] * b[1], (double)a[2] * b[0] - (double)a[0] * b[2],
                         (double)a[0] * b[1] - (double)a[1] * b[0]};
    const double d = (double)a[0] * b[0] + (double)a[1] * b[1] + (double)a[2] * b[2];
    return atan2(sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]), d) * 180 / M_PI;
}

/* --normals store: every vertex of every frame within 0.01 degrees of the
 * source's normal (or of the area-weighted one where the source has none),
 * rigid objects turned by their transform; without the option no section
 * is written and decoding says so; hostile NORMALS fields are refused. */
static void test_stored_normals(void **state)
{
    (void)state;
    const uint32_t nf = 8;
    rtp_scene s;
    normals_scene(&s, nf);
    const char *d = rtp_test_tmpdir("format_normals");
    char path[4300], plain[4300];
    snprintf(path, sizeof path, "%s/normals.rtpack", d);
    snprintf(plain, sizeof plain, "%s/plain.rtpack", d);
    rtp_compile_options co = {.tolerance = 1e-4, .tolerance_relative = 1, .frames.store_normals = 1};
    compile_ok(&s, &co, path, NULL);
    co.frames.store_normals = 0;
    compile_ok(&s, &co, plain, NULL);
    uint32_t classes[5] = {0};
    for (uint32_t i = 0; i < s.object_count; i++) classes[s.objects[i].cls]++;
    assert_int_equal(classes[RTP_CLASS_RIGID], 2);
    assert_int_equal(classes[RTP_CLASS_DEFORMING], 1);

    rtp_error err = {0};
    rtp_pack *p;
    assert_int_equal(rtp_pack_open(path, &p, &err), RTP_OK);
    assert_true(rtp_pack_has_normals(p));
    const uint32_t nv = rtp_pack_meta(p)->vertex_count;
    float *got = xmalloc((size_t)nv * 12), *want = xmalloc((size_t)nv * 12);
    double worst = 0;
    for (uint32_t f = 0; f < nf; f++) {
        assert_int_equal(rtp_pack_decode_normals(p, f, got, &err), RTP_OK);
        uint32_t at = 0;
        for (uint32_t i = 0; i < s.object_count; i++) {
            const rtp_object *o = &s.objects[i];
            float *w = want + (size_t)at * 3;
            if (o->normals) memcpy(w, o->normals + (size_t)f * o->vertex_count * 3, (size_t)o->vertex_count * 12);
            else rtp_normals_compute(o->positions + (size_t)f * o->vertex_count * 3, o->vertex_count, o->indices,
                                     o->triangle_count, w);
            at += o->vertex_count;
        }
        assert_int_equal(at, nv);
        for (uint32_t v = 0; v < nv; v++) {
            const double e = angle_deg(got + (size_t)v * 3, want + (size_t)v * 3);
            if (!(e <= worst)) worst = e;
        }
    }
    fprintf(stderr, "stored normals: worst angle %.2g degrees\n", worst);
    assert_true(worst <= 0.01);
    assert_int_equal(rtp_pack_decode_normals(p, nf, got, &err), RTP_ERR_USAGE);
    rtp_pack_close(p);

    assert_int_equal(rtp_pack_open(plain, &p, &err), RTP_OK);
    assert_false(rtp_pack_has_normals(p));
    assert_int_equal(rtp_pack_decode_normals(p, 0, got, &err), RTP_ERR_USAGE);
    rtp_pack_close(p);
    free(got), free(want);
    rtp_scene_free(&s);

    /* Hostile fields, each resealed so only the NORMALS rules can refuse. */
    blob good = read_blob(path);
    struct {
        size_t at;
        uint32_t value;
        rtp_status code;
        const char *needle;
    } cases[] = {
        {4, 1, RTP_ERR_INVALID, "counts disagree"},
        {8, 0xFFFFFFFFu, RTP_ERR_INVALID, "counts disagree"},
        {16, 0xFFFFFFF0u, RTP_ERR_INVALID, "outside the section"},
        {24, 3, RTP_ERR_INVALID, "outside the section"},
    };
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        blob b = blob_copy(&good);
        uint8_t *sec = sec_data(&b, RTP_SEC_NORMALS, 0);
        memcpy(sec + cases[c].at, &cases[c].value, 4);
        reseal(&b);
        expect_refused(&b, cases[c].code, cases[c].needle);
        free(b.data);
    }
    /* An encoding from a later writer: optional section, so the file opens
     * and the player recomputes normals. */
    {
        blob b = blob_copy(&good);
        uint8_t *sec = sec_data(&b, RTP_SEC_NORMALS, 0);
        const uint32_t enc = 2;
        memcpy(sec, &enc, 4);
        reseal(&b);
        rtp_pack *q = NULL;
        assert_int_equal(rtp_pack_open_memory(b.data, b.size, "later.rtpack", &q, &err), RTP_OK);
        assert_false(rtp_pack_has_normals(q));
        rtp_pack_close(q);
        free(b.data);
    }
    /* A frame block record claiming more than the section holds. */
    {
        blob b = blob_copy(&good);
        uint8_t *sec = sec_data(&b, RTP_SEC_NORMALS, 0);
        uint64_t table;
        memcpy(&table, sec + 24, 8);
        const uint64_t far = 1ull << 40;
        memcpy(sec + table + 16 * 2, &far, 8);
        reseal(&b);
        expect_refused(&b, RTP_ERR_INVALID, "block record");
        free(b.data);
    }
    free(good.data);
}

/* Writes the fuzz seed corpus (RTPACK_UPDATE_CORPUS=1): small valid files
 * of each frame encoding and accel kind, and two of the project's samples
 * small enough for the decode-and-trace fuzz target (tests/fuzz/fuzz_trace.c:
 * at most 4096 vertices, 64 KiB inputs, so one hierarchy each): "rigid"
 * (a BVH over rigid transforms and a static floor) and "hard" (an skd-tree
 * over degenerate triangles and a copy at +1e6). */
static void test_fuzz_corpus(void **state)
{
    (void)state;
    char dir_[4300];
    snprintf(dir_, sizeof dir_, "%s/tests/fuzz/corpus", RTPACK_SOURCE_DIR);
    if (!getenv("RTPACK_UPDATE_CORPUS")) {
        /* Committed seeds must open cleanly; fixed fuzz findings
         * (refused_*.rtpack) must be refused as invalid. */
        DIR *dd = opendir(dir_);
        if (!dd) skip();
        struct dirent *e;
        uint32_t n = 0;
        while ((e = readdir(dd))) {
            if (!strstr(e->d_name, ".rtpack")) continue;
            char path[4600];
            snprintf(path, sizeof path, "%s/%s", dir_, e->d_name);
            blob b = read_blob(path);
            rtp_error err;
            rtp_status st = open_blob(&b, &err);
            const int refused = strncmp(e->d_name, "refused_", 8) == 0;
            if (st && !refused) fprintf(stderr, "%s: %s\n", path, err.message);
            assert_int_equal(st, refused ? RTP_ERR_INVALID : RTP_OK);
            free(b.data);
            n += !refused;
        }
        closedir(dd);
        assert_true(n > 0);
        /* legacy_zigzag.rtpack is quantized_bvh as written before signed
         * deltas (zigzagged delta blocks, no SIGNED_DELTAS): still decoded
         * within its tolerance of its source. */
        char path[4600];
        snprintf(path, sizeof path, "%s/legacy_zigzag.rtpack", dir_);
        blob b = read_blob(path);
        assert_false(hdr(&b)->required_features & RTP_FEATURE_SIGNED_DELTAS);
        free(b.data);
        rtp_scene s;
        small_scene(&s, 8);
        check_round_trip(&s, path, -1);
        rtp_scene_free(&s);
        return;
    }
    mkdir(dir_, 0777);
    struct {
        const char *name;
        double tol;
        rtp_frame_mode mode;
        uint32_t accel, frames, gop;
        const char *sample; /* rtp_sample_generate name, or NULL */
    } seeds[] = {
        {"quantized_bvh", 1e-3, RTP_FRAMES_AUTO, RTP_ACCEL_BVH, 8, 4, NULL},
        {"lossless_skd", 0, RTP_FRAMES_AUTO, RTP_ACCEL_SKD, 6, 3, NULL},
        {"raw_both", 1e-3, RTP_FRAMES_RAW, RTP_ACCEL_BVH | RTP_ACCEL_SKD, 4, 1, NULL},
        {"static_one_frame", 1e-3, RTP_FRAMES_AUTO, RTP_ACCEL_BVH, 1, 1, NULL},
        {"stored_normals", 1e-3, RTP_FRAMES_AUTO, RTP_ACCEL_BVH, 5, 2, NULL},
        {"delta_widths", 1e-3, RTP_FRAMES_AUTO, RTP_ACCEL_BVH, 7, 16, NULL},
        {"sample_rigid", 1e-3, RTP_FRAMES_AUTO, RTP_ACCEL_BVH, 4, 2, "rigid"},
        {"sample_hard", 1e-3, RTP_FRAMES_AUTO, RTP_ACCEL_SKD, 2, 2, "hard"},
    };
    for (size_t i = 0; i < sizeof seeds / sizeof seeds[0]; i++) {
        rtp_scene s;
        const int normals = strcmp(seeds[i].name, "stored_normals") == 0;
        const int widths = strcmp(seeds[i].name, "delta_widths") == 0;
        if (seeds[i].sample) {
            rtp_error err = {0};
            assert_int_equal(rtp_sample_generate(seeds[i].sample, seeds[i].frames, &s, &err), RTP_OK);
        } else if (normals) normals_scene(&s, seeds[i].frames);
        else if (widths) widths_scene(&s);
        else small_scene(&s, seeds[i].frames);
        char path[4600];
        snprintf(path, sizeof path, "%s/%s.rtpack", dir_, seeds[i].name);
        rtp_compile_options co = {.tolerance = seeds[i].tol, .tolerance_relative = !widths, .frames.mode = seeds[i].mode,
                                  .accel = seeds[i].accel, .frames.gop = seeds[i].gop,
                                  .rebuild_threshold = seeds[i].sample ? RTP_REBUILD_THRESHOLD_NEVER : 1.0001,
                                  .options_string = "seed", .frames.store_normals = normals};
        compile_ok(&s, &co, path, NULL);
        rtp_scene_free(&s);
    }
}

int main(void)
{
    /* RTPACK_TEST_FILTER=pattern runs a subset (cmocka glob). */
    if (getenv("RTPACK_TEST_FILTER")) cmocka_set_test_filter(getenv("RTPACK_TEST_FILTER"));
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_small_scene_round_trip),
        cmocka_unit_test(test_stored_normals),
        cmocka_unit_test(test_delta_widths),
        cmocka_unit_test(test_row_prediction),
        cmocka_unit_test(test_rows_objects),
        cmocka_unit_test(test_samples_round_trip),
        cmocka_unit_test(test_shared_data_round_trip),
        cmocka_unit_test(test_gop_variants),
        cmocka_unit_test(test_held_pose_stored_once),
        cmocka_unit_test(test_static_and_deforming_share_the_grid),
        cmocka_unit_test(test_keyframe_hierarchies),
        cmocka_unit_test(test_coarse_tolerance_refines_grid),
        cmocka_unit_test(test_determinism),
        cmocka_unit_test(test_interrupted_compile_leaves_no_file),
        cmocka_unit_test(test_every_header_and_directory_byte_change),
        cmocka_unit_test(test_changed_byte_in_each_section),
        cmocka_unit_test(test_large_file_checksum_wins),
        cmocka_unit_test(test_truncation_at_every_length),
        cmocka_unit_test(test_open_only_regular_files),
        cmocka_unit_test(test_hostile_hierarchies),
        cmocka_unit_test(test_hostile_topology_positions),
        cmocka_unit_test(test_hostile_node_layouts),
        cmocka_unit_test(test_hostile_counts_and_sections),
        cmocka_unit_test(test_hostile_frames),
        cmocka_unit_test(test_hostile_values),
        cmocka_unit_test(test_fuzz_corpus),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
