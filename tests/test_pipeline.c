/* test_pipeline.c - the walking skeleton end to end: sample -> source files
 * -> import -> classify -> compile -> map -> decode/refit every frame ->
 * render, checked against the source geometry and a golden image. */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include "testutil.h"

#include "rtp_compile.h"
#include "rtp_file.h"
#include "rtp_import.h"
#include "rtp_render.h"
#include "rtp_samples.h"
#include "rtpack.h"

#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>


/* Largest difference between the source's flattened frame f and decode. */
static double frame_error(const rtp_scene *src, rtp_pack *p, uint32_t f, float *a, float *b)
{
    rtp_error err = {0};
    const rtp_meta *m = rtp_pack_meta(p);
    rtp_scene_flatten(src, f, a, NULL);
    assert_int_equal(rtp_pack_decode_frame(p, f, b, &err), RTP_OK);
    double worst = 0;
    for (size_t k = 0; k < (size_t)m->vertex_count * 3; k++) worst = fmax(worst, fabs((double)a[k] - b[k]));
    return worst;
}

static void test_rigid_sample_classes_and_round_trip(void **state)
{
    (void)state;
    const char *dir = rtp_test_tmpdir("pipeline_rigid");
    assert_non_null(dir);
    rtp_scene s;
    rtp_test_import_sample("rigid", 24, dir, &s);
    assert_int_equal(s.frame_count, 24);
    assert_int_equal(s.object_count, 4);

    char out[4200];
    snprintf(out, sizeof out, "%s/rigid.rtpack", dir);
    rtp_compile_options co = {.tolerance = -1};
    rtp_compile_stats cs;
    rtp_error err = {0};
    assert_int_equal(rtp_compile(&s, &co, out, &cs, &err), RTP_OK);
    /* Floor static, every box rigid, through the OBJ text round trip. */
    assert_int_equal(s.objects[0].cls, RTP_CLASS_STATIC);
    for (int i = 1; i < 4; i++) assert_int_equal(s.objects[i].cls, RTP_CLASS_RIGID);
    assert_int_equal(cs.class_count[RTP_CLASS_STATIC], 1);
    assert_int_equal(cs.class_count[RTP_CLASS_RIGID], 3);
    assert_true(cs.max_error <= cs.tolerance);

    rtp_pack *p;
    assert_int_equal(rtp_pack_open(out, &p, &err), RTP_OK);
    const rtp_meta *m = rtp_pack_meta(p);
    assert_int_equal(m->frame_count, 24);
    assert_int_equal(m->rigid_count, 3);
    assert_int_equal(m->deforming_vertex_count, 0); /* nothing stored per frame but transforms */
    float *a = malloc((size_t)m->vertex_count * 12), *b = malloc((size_t)m->vertex_count * 12);
    for (uint32_t f = 0; f < m->frame_count; f++) assert_true(frame_error(&s, p, f, a, b) <= m->tolerance);
    free(a);
    free(b);
    rtp_pack_close(p);
    rtp_scene_free(&s);
}

static void test_deforming_is_exact_at_tolerance_zero(void **state)
{
    (void)state;
    const char *dir = rtp_test_tmpdir("pipeline_twist");
    rtp_scene s;
    rtp_test_import_sample("twist", 12, dir, &s); /* base OBJ + PC2 */
    assert_int_equal(s.frame_count, 12);
    char out[4200];
    snprintf(out, sizeof out, "%s/twist.rtpack", dir);
    rtp_compile_options co = {.tolerance = 0};
    rtp_error err = {0};
    assert_int_equal(rtp_compile(&s, &co, out, NULL, &err), RTP_OK);
    assert_int_equal(s.objects[0].cls, RTP_CLASS_DEFORMING);
    rtp_pack *p;
    assert_int_equal(rtp_pack_open(out, &p, &err), RTP_OK);
    const rtp_meta *m = rtp_pack_meta(p);
    float *a = malloc((size_t)m->vertex_count * 12), *b = malloc((size_t)m->vertex_count * 12);
    for (uint32_t f = 0; f < m->frame_count; f++) {
        rtp_scene_flatten(&s, f, a, NULL);
        assert_int_equal(rtp_pack_decode_frame(p, f, b, &err), RTP_OK);
        assert_memory_equal(a, b, (size_t)m->vertex_count * 12); /* bit-exact */
    }
    free(a);
    free(b);
    rtp_pack_close(p);
    rtp_scene_free(&s);
}

static void test_compile_is_deterministic(void **state)
{
    (void)state;
    const char *dir = rtp_test_tmpdir("pipeline_determinism");
    char d[4200], o1[4300], o2[4300];
    snprintf(d, sizeof d, "%s", dir);
    rtp_scene s1, s2;
    rtp_test_import_sample("rigid", 8, d, &s1);
    rtp_test_import_sample("rigid", 8, d, &s2);
    snprintf(o1, sizeof o1, "%s/a.rtpack", d);
    snprintf(o2, sizeof o2, "%s/b.rtpack", d);
    rtp_compile_options co = {.tolerance = -1, .threads = 1};
    rtp_error err = {0};
    assert_int_equal(rtp_compile(&s1, &co, o1, NULL, &err), RTP_OK);
    co.threads = 2;
    assert_int_equal(rtp_compile(&s2, &co, o2, NULL, &err), RTP_OK);
    uint8_t *b1, *b2;
    size_t n1, n2;
    assert_int_equal(rtp_read_file(o1, &b1, &n1, &err), RTP_OK);
    assert_int_equal(rtp_read_file(o2, &b2, &n2, &err), RTP_OK);
    assert_int_equal(n1, n2);
    assert_memory_equal(b1, b2, n1);
    free(b1);
    free(b2);
    rtp_scene_free(&s1);
    rtp_scene_free(&s2);
}

/* Renders frame `f` of an .rtpack the way rtplay does: decode, refit, trace. */
static void render_frame(rtp_pack *p, uint32_t f, uint32_t w, uint32_t h, rtp_image *img, rtp_render_stats *rs)
{
    rtp_error err = {0};
    const rtp_meta *m = rtp_pack_meta(p);
    rtp_hierarchy_view hv = rtp_pack_hierarchy(p, (uint32_t)rtp_pack_find_hierarchy(p, RTP_HIER_BVH2, f));
    rtp_bvh_node *nodes = malloc((size_t)hv.rec->node_count * sizeof *nodes);
    float *pos = malloc((size_t)m->vertex_count * 12);
    memcpy(nodes, hv.nodes, (size_t)hv.rec->node_count * sizeof *nodes);
    assert_int_equal(rtp_pack_decode_frame(p, f, pos, &err), RTP_OK);
    rtp_bvh_refit(nodes, hv.rec->node_count, pos, hv.triangles);
    assert_int_equal(rtp_bvh_validate(nodes, hv.rec->node_count, pos, m->vertex_count, hv.triangles,
                                      hv.rec->triangle_count, &err),
                     RTP_OK);
    rtp_view v;
    rtp_view_auto(m->bounds, (float)w / h, &v);
    assert_int_equal(rtp_image_alloc(img, w, h, &err), RTP_OK);
    rtp_geometry g = {.kind = RTP_TRACE_BVH2, .nodes = nodes, .node_count = hv.rec->node_count, .positions = pos,
                      .triangles = hv.triangles, .triangle_count = hv.rec->triangle_count};
    rtp_render_options ro = {.shade = RTP_SHADE_EYELIGHT, .scene_diagonal = 1.0f};
    rtp_render(&g, &v, &ro, img, rs);
    free(nodes);
    free(pos);
}

static void test_cloth_renders_like_golden(void **state)
{
    (void)state;
    const char *dir = rtp_test_tmpdir("pipeline_cloth");
    char d[4200];
    snprintf(d, sizeof d, "%s", dir);
    rtp_scene s;
    rtp_test_import_sample("cloth", 10, d, &s);
    char out[4300];
    snprintf(out, sizeof out, "%s/cloth.rtpack", d);
    /* Lossless, so the golden image pins the renderer, not the codec (whose
     * error is measured against --reference elsewhere). */
    rtp_compile_options co = {.tolerance = 0};
    rtp_error err = {0};
    assert_int_equal(rtp_compile(&s, &co, out, NULL, &err), RTP_OK);
    rtp_scene_free(&s);
    rtp_pack *p;
    assert_int_equal(rtp_pack_open(out, &p, &err), RTP_OK);

    rtp_image img;
    rtp_render_stats rs;
    render_frame(p, 9, 96, 72, &img, &rs);
    /* The sheet fills the centre of an auto-framed view. */
    assert_true(rs.hits > 96 * 72 / 4);
    assert_true(rs.hits < 96 * 72);
    assert_int_not_equal(img.prim[36 * 96 + 48], RTP_NO_HIT);

    char png[4300];
    snprintf(png, sizeof png, "%s/frame9.png", d);
    assert_int_equal(rtp_image_write(png, &img, &err), RTP_OK);
    /* Golden image from tests/golden (regenerate: RTPACK_UPDATE_GOLDEN=1). */
    char golden[4300];
    snprintf(golden, sizeof golden, "%s/tests/golden/cloth_frame9_96x72.png", RTPACK_SOURCE_DIR);
    if (getenv("RTPACK_UPDATE_GOLDEN")) assert_int_equal(rtp_image_write(golden, &img, &err), RTP_OK);
    rtp_image ref, got;
    assert_int_equal(rtp_image_read(golden, &ref, &err), RTP_OK);
    assert_int_equal(rtp_image_read(png, &got, &err), RTP_OK);
    assert_int_equal(ref.width, 96);
    assert_int_equal(ref.height, 72);
    /* Tolerance: 8-bit quantisation plus a few silhouette pixels that may
     * flip between compilers' float contraction: at most 1% of pixels
     * differ by more than 2/255, none of the rest by more. */
    size_t differ = 0;
    for (size_t i = 0; i < (size_t)96 * 72 * 3; i++)
        if (fabsf(ref.rgb[i] - got.rgb[i]) > 2.0f / 255) differ++;
    assert_true(differ <= 96 * 72 * 3 / 100);
    rtp_image_free(&ref);
    rtp_image_free(&got);
    rtp_image_free(&img);
    rtp_pack_close(p);
}

/* Progress: the importer and the compiler report stages in order, each
 * stage's counts never decrease and end at its total, and every call comes
 * from the calling thread (the CLI's progress line relies on all three). */
typedef struct progress_event {
    char stage[64];
    uint64_t done, total;
} progress_event;

typedef struct progress_log {
    progress_event ev[4096];
    size_t n;
    pthread_t thread;
    int other_thread;
} progress_log;

static void log_progress(void *user, const char *stage, uint64_t done, uint64_t total)
{
    progress_log *l = user;
    if (!pthread_equal(pthread_self(), l->thread)) l->other_thread = 1;
    if (l->n < sizeof l->ev / sizeof l->ev[0]) {
        progress_event *e = &l->ev[l->n++];
        snprintf(e->stage, sizeof e->stage, "%s", stage);
        e->done = done;
        e->total = total;
    }
}

static void test_compile_progress(void **state)
{
    (void)state;
    const char *dir = rtp_test_tmpdir("pipeline_progress");
    char input[4200], out[4200];
    rtp_error err = {0};
    assert_int_equal(rtp_sample_write("cloth", 12, dir, input, sizeof input, &err), RTP_OK);
    static progress_log l;
    memset(&l, 0, sizeof l);
    l.thread = pthread_self();
    rtp_import_options io;
    memset(&io, 0, sizeof io);
    io.scene_index = -1;
    io.progress = (rtp_progress_cb){log_progress, &l};
    rtp_scene s;
    rtp_scene_init(&s);
    const char *in = input;
    assert_int_equal(rtp_import_files(&in, 1, &io, &s, &err), RTP_OK);
    snprintf(out, sizeof out, "%s/cloth.rtpack", dir);
    rtp_compile_options co = {.tolerance = -1, .accel = RTP_ACCEL_BVH | RTP_ACCEL_SKD};
    co.progress = io.progress;
    rtp_compile_stats cs;
    assert_int_equal(rtp_compile(&s, &co, out, &cs, &err), RTP_OK);
    rtp_scene_free(&s);
    assert_false(l.other_thread);
    assert_true(l.n < sizeof l.ev / sizeof l.ev[0]);
    /* Stages in runs: each one contiguous, monotone, ending at its total. */
    static const char *const want[] = {"import", "classify", "encode", "hierarchies"};
    size_t next = 0, runs = 0;
    const char *last_stage = NULL;
    for (size_t i = 0; i < l.n; i++) {
        const progress_event *e = &l.ev[i];
        const int starts = i == 0 || strcmp(e->stage, l.ev[i - 1].stage) != 0;
        if (starts) {
            if (i) { /* the previous stage ended at its total */
                assert_int_equal(l.ev[i - 1].done, l.ev[i - 1].total);
            }
            for (size_t k = 0; k < i; k++) assert_string_not_equal(l.ev[k].stage, e->stage); /* never again */
            if (next < 4) assert_string_equal(e->stage, want[next++]);
            runs++;
            last_stage = e->stage;
        } else {
            assert_true(e->done >= l.ev[i - 1].done);
            assert_int_equal(e->total, l.ev[i - 1].total);
        }
        assert_true(e->done <= e->total);
    }
    assert_int_equal(next, 4);
    assert_string_equal(last_stage, "write");
    assert_int_equal(l.ev[l.n - 1].done, 1);
    assert_int_equal(l.ev[l.n - 1].total, 1);
    /* the counts: frames of the import, 2 passes a frame to encode, a
     * frame per hierarchy kind */
    for (size_t i = 0; i < l.n; i++) {
        if (!strcmp(l.ev[i].stage, "import")) assert_int_equal(l.ev[i].total, 12);
        if (!strcmp(l.ev[i].stage, "encode")) assert_int_equal(l.ev[i].total, 24);
        if (!strcmp(l.ev[i].stage, "hierarchies")) assert_int_equal(l.ev[i].total, 24);
    }
    print_message("%zu progress calls in %zu stages\n", l.n, runs);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_rigid_sample_classes_and_round_trip),
        cmocka_unit_test(test_deforming_is_exact_at_tolerance_zero),
        cmocka_unit_test(test_compile_is_deterministic),
        cmocka_unit_test(test_cloth_renders_like_golden),
        cmocka_unit_test(test_compile_progress),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
