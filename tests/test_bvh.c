/* test_bvh.c - BVH builders, refit, SAH cost and validator on ordinary and
 * hard meshes. Every built tree must pass rtp_bvh_validate. */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include "testutil.h"
#include "testmesh.h"

#include "rtp_accel.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* Mesh generators: tests/testmesh.c. */

static uint32_t *permute(const tm_mesh *m, const rtp_bvh *b)
{
    uint32_t *o = malloc((size_t)m->nt * 3 * sizeof *o + 4);
    assert_non_null(o);
    for (uint32_t k = 0; k < m->nt; k++)
        for (int v = 0; v < 3; v++) o[3 * (size_t)k + v] = m->idx[3 * (size_t)b->prim_order[k] + v];
    return o;
}

static uint32_t max_depth(const rtp_bvh_node *n, uint32_t i, uint32_t d)
{
    if (n[i].count) return d;
    uint32_t l = max_depth(n, i + 1, d + 1), r = max_depth(n, n[i].offset, d + 1);
    return l > r ? l : r;
}

/* Builds, checks prim_order is a permutation, validates; returns the tree
 * and the leaf-ordered indices in *li. */
static rtp_bvh build_ok(const tm_mesh *m, rtp_builder builder, int threads, uint32_t **li)
{
    rtp_bvh b;
    rtp_error err = {0};
    rtp_build_options opt = {builder, 0, threads};
    rtp_status s = rtp_bvh_build(m->pos, m->nv, m->idx, m->nt, &opt, &b, &err);
    if (s != RTP_OK) fail_msg("build: %s", err.message);
    assert_int_equal(b.prim_count, m->nt);
    if (m->nt) {
        uint8_t *seen = calloc(m->nt, 1);
        for (uint32_t k = 0; k < m->nt; k++) {
            assert_true(b.prim_order[k] < m->nt);
            assert_int_equal(seen[b.prim_order[k]], 0);
            seen[b.prim_order[k]] = 1;
        }
        free(seen);
    }
    uint32_t *o = permute(m, &b);
    s = rtp_bvh_validate(b.nodes, b.node_count, m->pos, m->nv, o, m->nt, &err);
    if (s != RTP_OK) fail_msg("validate: %s", err.message);
    if (b.node_count) assert_true(max_depth(b.nodes, 0, 0) <= RTP_BVH_MAX_DEPTH);
    if (li) *li = o;
    else free(o);
    return b;
}

#define N_BUILDERS 2

static void check_mesh(const tm_mesh *m)
{
    for (int bi = 0; bi < N_BUILDERS; bi++) {
        rtp_bvh b = build_ok(m, (rtp_builder)bi, 0, NULL);
        if (m->nt) {
            double c = rtp_bvh_sah_cost(b.nodes, b.node_count);
            assert_true(isfinite(c) && c > 0.0);
        }
        rtp_bvh_free(&b);
    }
}

static void test_empty(void **state)
{
    tm_mesh m = {0};
    rtp_bvh b;
    rtp_error err = {0};
    assert_int_equal(rtp_bvh_build(NULL, 0, NULL, 0, NULL, &b, &err), RTP_OK);
    assert_int_equal(b.node_count, 0);
    assert_null(b.nodes);
    assert_int_equal(rtp_bvh_validate(NULL, 0, NULL, 0, NULL, 0, &err), RTP_OK);
    assert_true(rtp_bvh_sah_cost(NULL, 0) == 0.0);
    rtp_bvh_refit(NULL, 0, NULL, NULL);
    rtp_bvh_free(&b);
    check_mesh(&m);
}

static void test_one(void **state)
{
    tm_mesh m = tm_soup(1, 0, 1, 0.1, 1);
    for (int bi = 0; bi < N_BUILDERS; bi++) {
        rtp_bvh b = build_ok(&m, (rtp_builder)bi, 0, NULL);
        assert_int_equal(b.node_count, 1);
        assert_int_equal(b.nodes[0].count, 1);
        assert_true(fabs(rtp_bvh_sah_cost(b.nodes, b.node_count) - 1.0) < 1e-12);
        rtp_bvh_free(&b);
    }
    tm_mesh_free(&m);
}

/* Two unit squares far apart: SAH must separate them; cost by hand. */
static void test_sah_cost_by_hand(void **state)
{
    rtp_bvh_node n[3];
    memset(n, 0, sizeof n);
    float root[6] = {0, 0, 0, 3, 1, 1}, a[6] = {0, 0, 0, 1, 1, 1}, b[6] = {2, 0, 0, 3, 1, 1};
    memcpy(n[0].bmin, root, 12), memcpy(n[0].bmax, root + 3, 12), n[0].offset = 2;
    memcpy(n[1].bmin, a, 12), memcpy(n[1].bmax, a + 3, 12), n[1].count = 2, n[1].offset = 0;
    memcpy(n[2].bmin, b, 12), memcpy(n[2].bmax, b + 3, 12), n[2].count = 1, n[2].offset = 2;
    /* half areas: root 3+3+1 = 7, children 3 each: 1 + (2*3 + 1*3)/7 */
    assert_true(fabs(rtp_bvh_sah_cost(n, 3) - (1.0 + 9.0 / 7.0)) < 1e-12);
}

static void test_soup_and_sphere(void **state)
{
    tm_mesh m = tm_soup(20000, -1, 2, 0.02, 7);
    check_mesh(&m);
    tm_mesh_free(&m);
    m = tm_sphere(100, 1.0);
    check_mesh(&m);
    tm_mesh_free(&m);
}

static void test_hard_cases(void **state)
{
    tm_mesh m = tm_same_centroid(5000);
    check_mesh(&m);
    tm_mesh_free(&m);
    m = tm_degenerate(6000);
    check_mesh(&m);
    tm_mesh_free(&m);
    m = tm_duplicates(20000);
    check_mesh(&m);
    tm_mesh_free(&m);
    m = tm_geometric(600);
    check_mesh(&m);
    tm_mesh_free(&m);
    m = tm_wide_range(50000);
    check_mesh(&m);
    tm_mesh_free(&m);
    m = tm_sphere(60, 1.0);
    tm_offset_mesh(&m, 1e7f);
    check_mesh(&m);
    tm_mesh_free(&m);
}

/* Leaf size: the cap holds even on duplicate clusters; option respected. */
static void test_leaf_sizes(void **state)
{
    tm_mesh m = tm_duplicates(3000);
    for (uint32_t ml = 1; ml <= 300; ml = ml * 3 + 1) {
        rtp_bvh b;
        rtp_error err = {0};
        rtp_build_options opt = {RTP_BUILDER_SAH, ml, 1};
        assert_int_equal(rtp_bvh_build(m.pos, m.nv, m.idx, m.nt, &opt, &b, &err), RTP_OK);
        uint32_t cap = ml < RTP_BVH_MAX_LEAF_SIZE ? ml : RTP_BVH_MAX_LEAF_SIZE;
        for (uint32_t i = 0; i < b.node_count; i++) assert_true(b.nodes[i].count <= cap);
        uint32_t *li = permute(&m, &b);
        assert_int_equal(rtp_bvh_validate(b.nodes, b.node_count, m.pos, m.nv, li, m.nt, &err), RTP_OK);
        free(li);
        rtp_bvh_free(&b);
    }
    tm_mesh_free(&m);
}

/* Depth bound even where SAH alone would make a chain. */
static void test_depth_bound(void **state)
{
    tm_mesh m = tm_geometric(700);
    for (int bi = 0; bi < N_BUILDERS; bi++) {
        rtp_bvh b = build_ok(&m, (rtp_builder)bi, 1, NULL);
        assert_true(max_depth(b.nodes, 0, 0) <= RTP_BVH_MAX_DEPTH);
        rtp_bvh_free(&b);
    }
    tm_mesh_free(&m);
}

/* Byte-identical trees for 1 and 2 threads, on a tm_mesh big enough for the
 * parallel top phase (several partition chunks and tasks); the third mesh
 * is clustered (150,000 of its 300,000 triangles in a 1e-3 corner), so the
 * LBVH's first sort pass leaves a bucket beyond LBVH_BUCKET_MAX that is
 * sorted by a pass of its own. */
static void test_thread_independence(void **state)
{
    tm_mesh ms[3] = {tm_soup(300000, -1, 2, 0.01, 3), tm_same_centroid(40000), tm_soup(300000, 0, 1, 0.001, 9)};
    for (size_t v = 0; v < (size_t)150000 * 9; v++) ms[2].pos[v] *= 1e-3f;
    for (int k = 0; k < 3; k++)
        for (int bi = 0; bi < N_BUILDERS; bi++) {
            uint32_t *li;
            rtp_bvh a = build_ok(&ms[k], (rtp_builder)bi, 1, &li);
            rtp_bvh b = build_ok(&ms[k], (rtp_builder)bi, 2, NULL);
            assert_int_equal(a.node_count, b.node_count);
            assert_memory_equal(a.nodes, b.nodes, (size_t)a.node_count * sizeof *a.nodes);
            assert_memory_equal(a.prim_order, b.prim_order, (size_t)a.prim_count * sizeof *a.prim_order);
            /* the parallel refit path (big tree) reproduces the build */
            rtp_bvh_refit(a.nodes, a.node_count, ms[k].pos, li);
            assert_memory_equal(a.nodes, b.nodes, (size_t)a.node_count * sizeof *a.nodes);
            free(li);
            rtp_bvh_free(&a);
            rtp_bvh_free(&b);
        }
    for (int k = 0; k < 3; k++) tm_mesh_free(&ms[k]);
}

/* Refit: on unchanged positions it reproduces the build bit for bit; after a
 * deformation the tree validates and the cost is a finite number; moving the
 * tm_mesh back restores the original cost exactly. */
static void test_refit(void **state)
{
    tm_mesh m = tm_sphere(150, 1.0);
    for (int bi = 0; bi < N_BUILDERS; bi++) {
        uint32_t *li;
        rtp_bvh b = build_ok(&m, (rtp_builder)bi, 0, &li);
        size_t bytes = (size_t)b.node_count * sizeof *b.nodes;
        rtp_bvh_node *copy = malloc(bytes);
        memcpy(copy, b.nodes, bytes);
        double c0 = rtp_bvh_sah_cost(b.nodes, b.node_count);
        rtp_bvh_refit(b.nodes, b.node_count, m.pos, li);
        assert_memory_equal(copy, b.nodes, bytes);
        float *saved = malloc((size_t)m.nv * 12);
        memcpy(saved, m.pos, (size_t)m.nv * 12);
        for (uint32_t v = 0; v < m.nv; v++) { /* twist and stretch */
            float *p = m.pos + 3 * (size_t)v;
            float x = p[0], y = p[1], ang = 2.0f * p[2];
            p[0] = x * cosf(ang) - y * sinf(ang);
            p[1] = x * sinf(ang) + y * cosf(ang);
            p[2] *= 3.0f;
        }
        rtp_bvh_refit(b.nodes, b.node_count, m.pos, li);
        rtp_error err = {0};
        assert_int_equal(rtp_bvh_validate(b.nodes, b.node_count, m.pos, m.nv, li, m.nt, &err), RTP_OK);
        double c1 = rtp_bvh_sah_cost(b.nodes, b.node_count);
        assert_true(isfinite(c1) && c1 > 0.0);
        /* the old boxes no longer bound the moved triangles */
        assert_int_equal(rtp_bvh_validate(copy, b.node_count, m.pos, m.nv, li, m.nt, &err), RTP_ERR_INVALID);
        memcpy(m.pos, saved, (size_t)m.nv * 12);
        rtp_bvh_refit(b.nodes, b.node_count, m.pos, li);
        assert_true(rtp_bvh_sah_cost(b.nodes, b.node_count) == c0);
        assert_memory_equal(copy, b.nodes, bytes);
        free(saved);
        free(copy);
        free(li);
        rtp_bvh_free(&b);
    }
    tm_mesh_free(&m);
}

/* The validator rejects each kind of corruption, naming the node. */
static void test_validator_rejects(void **state)
{
    tm_mesh m = tm_soup(500, 0, 1, 0.05, 21);
    uint32_t *li;
    rtp_bvh b = build_ok(&m, RTP_BUILDER_SAH, 1, &li);
    size_t bytes = (size_t)b.node_count * sizeof *b.nodes;
    rtp_bvh_node *n = malloc(bytes);
    uint32_t inner = 0, leaf = 0;
    while (b.nodes[inner].count) inner++;
    while (!b.nodes[leaf].count) leaf++;
    for (int k = 0; k < 10; k++) {
        memcpy(n, b.nodes, bytes);
        switch (k) {
        case 0: n[inner].offset = inner; break;              /* cycle / backwards */
        case 1: n[inner].offset = b.node_count; break;       /* out of range */
        case 2: n[0].flags = 1; break;                        /* reserved */
        case 3: n[leaf].bmax[0] = n[leaf].bmin[0] - 1; break; /* inverted box */
        case 4: n[leaf].bmin[1] = NAN; break;
        case 5: n[leaf].offset += 1; break;                   /* a triangle twice / skipped */
        case 6: n[leaf].count = 300; break;
        case 7: n[inner].axis = 3; break;
        case 8: n[1].bmax[2] = n[0].bmax[2] + 1; break;       /* child outside parent */
        default: n[leaf].bmax[0] = n[leaf].bmin[0]; n[leaf].bmin[0] -= 0.0f; break; /* too small */
        }
        rtp_error err = {0};
        rtp_status s = rtp_bvh_validate(n, b.node_count, m.pos, m.nv, li, m.nt, &err);
        if (k == 9 && s == RTP_OK) continue; /* possible if the leaf triangle is flat in x */
        assert_int_equal(s, RTP_ERR_INVALID);
        assert_non_null(strstr(err.message, "bvh"));
    }
    rtp_error err = {0};
    assert_int_equal(rtp_bvh_validate(b.nodes, b.node_count, m.pos, m.nv, li, m.nt + 1, &err), RTP_ERR_INVALID);
    assert_int_equal(rtp_bvh_validate(b.nodes, 0, m.pos, m.nv, li, m.nt, &err), RTP_ERR_INVALID);
    li[0] = m.nv;
    err.code = RTP_OK;
    assert_int_equal(rtp_bvh_validate(b.nodes, b.node_count, m.pos, m.nv, li, m.nt, &err), RTP_ERR_INVALID);
    free(n);
    free(li);
    rtp_bvh_free(&b);
    tm_mesh_free(&m);
}

static void test_bad_input(void **state)
{
    tm_mesh m = tm_soup(10, 0, 1, 0.1, 2);
    rtp_bvh b;
    for (int bi = 0; bi < N_BUILDERS; bi++) {
        rtp_build_options opt = {(rtp_builder)bi, 0, 0};
        rtp_error err = {0};
        m.idx[7] = m.nv;
        assert_int_equal(rtp_bvh_build(m.pos, m.nv, m.idx, m.nt, &opt, &b, &err), RTP_ERR_INVALID);
        assert_null(b.nodes);
        m.idx[7] = 0;
        m.pos[4] = NAN;
        err.code = RTP_OK;
        assert_int_equal(rtp_bvh_build(m.pos, m.nv, m.idx, m.nt, &opt, &b, &err), RTP_ERR_INVALID);
        m.pos[4] = INFINITY;
        err.code = RTP_OK;
        assert_int_equal(rtp_bvh_build(m.pos, m.nv, m.idx, m.nt, &opt, &b, &err), RTP_ERR_INVALID);
        m.pos[4] = 0.5f;
    }
    rtp_build_options bad = {(rtp_builder)7, 0, 0};
    rtp_error err = {0};
    assert_int_equal(rtp_bvh_build(m.pos, m.nv, m.idx, m.nt, &bad, &b, &err), RTP_ERR_USAGE);
    tm_mesh_free(&m);
}

/* The 4M-triangle stress tests run by default (about 4 s in a release
 * build). Sanitizer builds skip them unless RTPACK_STRESS=1 (40 s or more
 * there on shared cores); RTPACK_STRESS=0 skips them everywhere. */
static int stress_enabled(void)
{
    const char *e = getenv("RTPACK_STRESS");
    if (e && *e) return strcmp(e, "0") != 0;
#if defined(__SANITIZE_ADDRESS__)
    return 0;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
    return 0;
#endif
#endif
    return 1;
}

/* 4M triangles: builds, validates, bounded depth. Not timed. About 4 s in
 * a release build, 8 s under ASan (both builders); RTPACK_STRESS=0 skips. */
static void test_stress_4m(void **state)
{
    if (!stress_enabled()) skip();
    tm_mesh m = tm_sphere(1000, 1.0); /* 4M triangles */
    assert_int_equal(m.nt, 4000000);
    check_mesh(&m);
    tm_mesh_free(&m);
}

/* ---- rebuild policy ---- */
#include "rtp_rebuild.h"

static void test_rebuild_policy(void **state)
{
    rtp_rebuild_policy p;
    rtp_error err = {0};
    char buf[64];
    const char *bad[] = {"", "Never", "every", "every:", "every:0", "every:-1", "every:1x", "every: 2",
                         "every:99999999999", "auto:", "auto:1", "auto:0.5", "auto:abc", "auto:1.5.1",
                         "auto:.5", "auto:inf", "auto:nan", "sometimes", "auto:1,5"};
    for (size_t i = 0; i < sizeof bad / sizeof *bad; i++) {
        err.code = RTP_OK;
        assert_int_equal(rtp_rebuild_parse(bad[i], &p, &err), RTP_ERR_USAGE);
    }
    assert_int_equal(rtp_rebuild_parse(NULL, &p, &err), RTP_ERR_USAGE);

    assert_int_equal(rtp_rebuild_parse("never", &p, &err), RTP_OK);
    rtp_rebuild_format(&p, buf, sizeof buf);
    assert_string_equal(buf, "never");
    assert_true(rtp_rebuild_should(&p, 0, 0));
    rtp_rebuild_note_built(&p, 0, 10.0);
    for (uint32_t f = 1; f < 100; f++) assert_false(rtp_rebuild_should(&p, f, 1e9));

    assert_int_equal(rtp_rebuild_parse("every:3", &p, &err), RTP_OK);
    rtp_rebuild_format(&p, buf, sizeof buf);
    assert_string_equal(buf, "every:3");
    int pattern[10];
    for (uint32_t f = 0; f < 10; f++) {
        pattern[f] = rtp_rebuild_should(&p, f, 0);
        if (pattern[f]) rtp_rebuild_note_built(&p, f, 1.0);
    }
    int want[10] = {1, 0, 0, 1, 0, 0, 1, 0, 0, 1};
    assert_memory_equal(pattern, want, sizeof want);
    assert_int_equal(rtp_rebuild_parse("every:1", &p, &err), RTP_OK);
    for (uint32_t f = 0; f < 5; f++) {
        assert_true(rtp_rebuild_should(&p, f, 0));
        rtp_rebuild_note_built(&p, f, 1.0);
    }

    assert_int_equal(rtp_rebuild_parse("auto:1.5", &p, &err), RTP_OK);
    assert_true(p.factor == 1.5);
    rtp_rebuild_format(&p, buf, sizeof buf);
    assert_string_equal(buf, "auto:1.5");
    assert_true(rtp_rebuild_should(&p, 0, 0));
    rtp_rebuild_note_built(&p, 0, 10.0);
    assert_false(rtp_rebuild_should(&p, 1, 12.0));
    assert_false(rtp_rebuild_should(&p, 2, 15.0)); /* exactly K times: not exceeded */
    assert_true(rtp_rebuild_should(&p, 3, 15.01));
    rtp_rebuild_note_built(&p, 3, 11.0);
    assert_false(rtp_rebuild_should(&p, 4, 16.0));
    assert_true(rtp_rebuild_should(&p, 5, 16.6));
    assert_true(rtp_rebuild_should(&p, 6, NAN));
    assert_true(rtp_rebuild_should(&p, 1, 0.0)); /* frame went backwards: restart */
    assert_int_equal(rtp_rebuild_parse("auto:12", &p, &err), RTP_OK);
    assert_true(p.factor == 12.0);

    /* auto:K on a real refit: a tree refitted to a scrambled tm_mesh degrades. */
    tm_mesh m = tm_sphere(80, 1.0);
    uint32_t *li;
    rtp_bvh b = build_ok(&m, RTP_BUILDER_SAH, 0, &li);
    assert_int_equal(rtp_rebuild_parse("auto:2", &p, &err), RTP_OK);
    assert_true(rtp_rebuild_should(&p, 0, 0));
    rtp_rebuild_note_built(&p, 0, rtp_bvh_sah_cost(b.nodes, b.node_count));
    rtp_bvh_refit(b.nodes, b.node_count, m.pos, li);
    assert_false(rtp_rebuild_should(&p, 1, rtp_bvh_sah_cost(b.nodes, b.node_count)));
    tm_rng_state = 4;
    for (uint32_t v = 0; v < m.nv; v++) /* vertices swap places at random */
        for (int a = 0; a < 3; a++) m.pos[3 * (size_t)v + a] = (float)(tm_rnd() * 2 - 1);
    rtp_bvh_refit(b.nodes, b.node_count, m.pos, li);
    assert_true(rtp_rebuild_should(&p, 2, rtp_bvh_sah_cost(b.nodes, b.node_count)));
    free(li);
    rtp_bvh_free(&b);
    tm_mesh_free(&m);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_empty),
        cmocka_unit_test(test_one),
        cmocka_unit_test(test_sah_cost_by_hand),
        cmocka_unit_test(test_soup_and_sphere),
        cmocka_unit_test(test_hard_cases),
        cmocka_unit_test(test_leaf_sizes),
        cmocka_unit_test(test_depth_bound),
        cmocka_unit_test(test_thread_independence),
        cmocka_unit_test(test_refit),
        cmocka_unit_test(test_validator_rejects),
        cmocka_unit_test(test_bad_input),
        cmocka_unit_test(test_stress_4m),
        cmocka_unit_test(test_rebuild_policy),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
