/* test_render_player.c - the player's frame loop (render/player.c): frames
 * come out in order, each image equal byte for byte to a direct render and
 * write of the same frame (so the writer thread's double buffering never
 * hands over an image being traced), every traversal the selector offers
 * gives the single-ray image, and a write error stops the loop with
 * RTP_ERR_IO and no report for that frame. */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include "testutil.h"

#include "rtp_compile.h"
#include "rtp_live.h"
#include "rtp_player.h"
#include "rtp_render.h"
#include "rtp_samples.h"
#include "rtp_scene.h"
#include "rtpack.h"

#include <omp.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static char *slurp(const char *path, size_t *n)
{
    FILE *fp = fopen(path, "rb");
    if (!fp) return NULL;
    fseek(fp, 0, SEEK_END);
    long len = ftell(fp);
    fseek(fp, 0, SEEK_SET);
    char *b = malloc(len > 0 ? (size_t)len : 1);
    *n = b && fread(b, 1, (size_t)len, fp) == (size_t)len ? (size_t)len : 0;
    fclose(fp);
    return b;
}

static const char *compile_cloth(const char *dir, char *out, size_t size)
{
    rtp_scene s;
    rtp_test_import_sample("cloth", 6, dir, &s);
    snprintf(out, size, "%s/cloth.rtpack", dir);
    rtp_compile_options co = {.tolerance = -1};
    rtp_error err = {0};
    assert_int_equal(rtp_compile(&s, &co, out, NULL, &err), RTP_OK);
    rtp_scene_free(&s);
    return out;
}

typedef struct seen {
    uint32_t frames[16], n;
} seen;

static void on_frame(void *user, const rtp_frame_report *r)
{
    seen *s = user;
    assert_true(s->n < 16);
    assert_true(r->write_ms >= 0 && r->trace_ms >= 0 && r->mrays_per_s >= 0);
    s->frames[s->n++] = r->frame;
}

static rtp_player_options options(const char *pattern, const rtp_meta *m, uint32_t first, uint32_t last)
{
    rtp_player_options o;
    memset(&o, 0, sizeof o);
    o.output = pattern;
    o.first = first;
    o.last = last;
    o.width = 40;
    o.height = 30;
    o.camera = -1;
    rtp_view_auto(m->bounds, 40.0f / 30, &o.view);
    o.render.shade = RTP_SHADE_EYELIGHT;
    o.render.packet = 1;
    o.accel = RTP_HIER_BVH2;
    o.use_keyframes = 1;
    o.threads = 2;
    return o;
}

/* Each frame the player wrote equals the one written by hand: decode,
 * refit a copy of the stored hierarchy, normals, rtp_render, PPM. */
static void test_frames_in_order_and_equal_to_direct(void **state)
{
    (void)state;
    const char *dir = rtp_test_tmpdir("player_order");
    char path[4200], pattern[4300], want[4300];
    compile_cloth(dir, path, sizeof path);
    rtp_pack *p;
    rtp_error err = {0};
    assert_int_equal(rtp_pack_open(path, &p, &err), RTP_OK);
    const rtp_meta *m = rtp_pack_meta(p);
    snprintf(pattern, sizeof pattern, "%s/play_%%02d.ppm", dir);
    rtp_player_options o = options(pattern, m, 1, 5);
    seen s = {{0}, 0};
    rtp_player_summary sum;
    assert_int_equal(rtp_player_run(p, &o, on_frame, &s, &sum, &err), RTP_OK);
    assert_int_equal(s.n, 5);
    for (uint32_t i = 0; i < 5; i++) assert_int_equal(s.frames[i], 1 + i);
    assert_int_equal(sum.frames, 5);
    assert_string_equal(sum.tracer, "bvh2 single");

    /* By hand, frames 1..5: the stored hierarchy refitted each frame. */
    const size_t nv = m->vertex_count;
    float *pos = malloc(nv * 12), *nrm = malloc(nv * 12);
    rtp_frame_decoder *dec;
    assert_int_equal(rtp_frame_decoder_create(p, &dec, &err), RTP_OK);
    rtp_live live;
    memset(&live, 0, sizeof live);
    rtp_hierarchy_view hv = rtp_pack_hierarchy(p, (uint32_t)rtp_pack_find_hierarchy(p, RTP_HIER_BVH2, 1));
    assert_int_equal(rtp_live_load(&live, &hv, &err), RTP_OK);
    rtp_image img;
    assert_int_equal(rtp_image_alloc(&img, 40, 30, &err), RTP_OK);
    rtp_render_options ro = o.render;
    const float *b = m->bounds;
    ro.scene_diagonal = (float)sqrt(((double)b[3] - b[0]) * ((double)b[3] - b[0]) + ((double)b[4] - b[1]) * ((double)b[4] - b[1]) +
                                    ((double)b[5] - b[2]) * ((double)b[5] - b[2]));
    ro.rgb_only = 1;
    for (uint32_t f = 1; f <= 5; f++) {
        assert_int_equal(rtp_frame_decoder_decode(dec, f, pos, &err), RTP_OK);
        rtp_live_refit(&live, pos);
        rtp_geometry g = rtp_live_geometry(&live, pos, nrm);
        rtp_vertex_normals(pos, (uint32_t)nv, g.triangles, g.triangle_count, nrm);
        ro.seed = f;
        rtp_render(&g, &o.view, &ro, &img, NULL);
        snprintf(want, sizeof want, "%s/direct_%02u.ppm", dir, f);
        assert_int_equal(rtp_image_write(want, &img, &err), RTP_OK);
        char got_path[4300];
        snprintf(got_path, sizeof got_path, pattern, f);
        size_t na, nb;
        char *x = slurp(want, &na), *y = slurp(got_path, &nb);
        assert_non_null(x);
        assert_non_null(y);
        assert_int_equal(na, nb);
        assert_memory_equal(x, y, na);
        free(x);
        free(y);
    }
    rtp_image_free(&img);
    rtp_live_free(&live);
    rtp_frame_decoder_free(dec);
    free(pos);
    free(nrm);
    rtp_pack_close(p);
}

/* Every structure x packet size the selector offers renders the frame the
 * BVH2's single rays render (closest hits agree exactly, so do the pixels),
 * with eye-light shading and with the AO and shadow rays, which go through
 * the any-hit packets of each structure (their answers agree exactly too). */
static void test_every_tracer_same_image(void **state)
{
    (void)state;
    const char *dir = rtp_test_tmpdir("player_tracers");
    char path[4200], ref[4300], out[4300];
    compile_cloth(dir, path, sizeof path);
    rtp_pack *p;
    rtp_error err = {0};
    assert_int_equal(rtp_pack_open(path, &p, &err), RTP_OK);
    static const rtp_shade shades[] = {RTP_SHADE_EYELIGHT, RTP_SHADE_AO, RTP_SHADE_SHADOW};
    for (int sh = 0; sh < 3; sh++) {
        snprintf(ref, sizeof ref, "%s/ref%d.pfm", dir, sh);
        rtp_player_options o = options(ref, rtp_pack_meta(p), 3, 3);
        o.output_plain = 1;
        o.render.shade = shades[sh];
        rtp_player_summary sum;
        assert_int_equal(rtp_player_run(p, &o, NULL, NULL, &sum, &err), RTP_OK);
        size_t nr;
        char *want = slurp(ref, &nr);
        assert_non_null(want);
        static const uint32_t packets[] = {1, 4, 64, 256};
        static const char *const names[2][4] = {{"bvh2 single", "bvh2 2x2", "bvh2 8x8", "bvh2 16x16"},
                                                {"bvh8 single", "bvh8 2x2", "bvh8 8x8", "bvh8 16x16"}};
        for (int wide = 0; wide < 2; wide++)
            for (int k = 0; k < 4; k++) {
                snprintf(out, sizeof out, "%s/t%d_%d_%u.pfm", dir, sh, wide, packets[k]);
                o.output = out;
                o.wide = wide;
                o.render.packet = packets[k];
                assert_int_equal(rtp_player_run(p, &o, NULL, NULL, &sum, &err), RTP_OK);
                assert_string_equal(sum.tracer, names[wide][k]);
                size_t n;
                char *got = slurp(out, &n);
                assert_non_null(got);
                assert_int_equal(n, nr);
                assert_memory_equal(got, want, n);
                free(got);
            }
        free(want);
    }
    rtp_pack_close(p);
}

/* A frame that cannot be written stops the loop: RTP_ERR_IO, the frames
 * before it reported, nothing after. */
static void test_write_error_stops(void **state)
{
    (void)state;
    const char *dir = rtp_test_tmpdir("player_error");
    char path[4200], pattern[4300], blocker[4300];
    compile_cloth(dir, path, sizeof path);
    rtp_pack *p;
    rtp_error err = {0};
    assert_int_equal(rtp_pack_open(path, &p, &err), RTP_OK);
    /* Frame 2's directory is a regular file. */
    snprintf(blocker, sizeof blocker, "%s/d2", dir);
    FILE *fp = fopen(blocker, "w");
    assert_non_null(fp);
    fclose(fp);
    snprintf(pattern, sizeof pattern, "%s/d%%d/f.ppm", dir);
    rtp_player_options o = options(pattern, rtp_pack_meta(p), 0, 4);
    seen s = {{0}, 0};
    rtp_player_summary sum;
    memset(&err, 0, sizeof err);
    assert_int_equal(rtp_player_run(p, &o, on_frame, &s, &sum, &err), RTP_ERR_IO);
    assert_int_equal(s.n, 2);
    assert_int_equal(s.frames[0], 0);
    assert_int_equal(s.frames[1], 1);
    assert_non_null(strstr(err.message, "d2"));
    /* Several frames into one plain path are refused before any work. */
    o.output = pattern;
    o.output_plain = 1;
    memset(&err, 0, sizeof err);
    assert_int_equal(rtp_player_run(p, &o, NULL, NULL, &sum, &err), RTP_ERR_USAGE);
    rtp_pack_close(p);
}

/* The player's parallel vertex normals equal the serial ones bit for bit,
 * at any thread count (the 1M grid: above the parallel threshold). */
static void test_parallel_normals_bitwise(void **state)
{
    (void)state;
    rtp_scene s;
    rtp_error err = {0};
    assert_int_equal(rtp_sample_generate("grid1m", 1, &s, &err), RTP_OK);
    const rtp_object *o = &s.objects[0];
    const size_t n = (size_t)o->vertex_count * 3;
    float *want = malloc(n * 4), *got = malloc(n * 4);
    assert_non_null(want);
    assert_non_null(got);
    rtp_normals_compute(o->positions, o->vertex_count, o->indices, o->triangle_count, want);
    for (int threads = 1; threads <= 3; threads++) {
        omp_set_num_threads(threads);
        memset(got, 0xFF, n * 4);
        rtp_vertex_normals(o->positions, o->vertex_count, o->indices, o->triangle_count, got);
        assert_memory_equal(got, want, n * 4);
    }
    free(want);
    free(got);
    rtp_scene_free(&s);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_frames_in_order_and_equal_to_direct),
        cmocka_unit_test(test_every_tracer_same_image),
        cmocka_unit_test(test_write_error_stops),
        cmocka_unit_test(test_parallel_normals_bitwise),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
