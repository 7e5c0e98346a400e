/* test_skd.c - skd-tree build, refit, SAH cost and validator on ordinary
 * and hard meshes; node and byte counts against the BVH. */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include "testutil.h"
#include "testmesh.h"

#include "rtp_skd.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* Mesh generators: tests/testmesh.c. */

static uint32_t *permute(const tm_mesh *m, const uint32_t *order)
{
    uint32_t *o = malloc((size_t)m->nt * 3 * sizeof *o + 4);
    assert_non_null(o);
    for (uint32_t k = 0; k < m->nt; k++)
        for (int v = 0; v < 3; v++) o[3 * (size_t)k + v] = m->idx[3 * (size_t)order[k] + v];
    return o;
}

static uint32_t skd_depth(const rtp_skd_node *n, uint32_t i, uint32_t d)
{
    uint32_t m = n[i].meta;
    if ((m & 3u) == RTP_SKD_LEAF) return d;
    uint32_t l = skd_depth(n, i + 1, d + 1);
    if ((m & (RTP_SKD_HAS_LEFT | RTP_SKD_HAS_RIGHT)) == (RTP_SKD_HAS_LEFT | RTP_SKD_HAS_RIGHT)) {
        uint32_t r = skd_depth(n, n[i].child, d + 1);
        if (r > l) l = r;
    }
    return l;
}

static rtp_skd build_ok(const tm_mesh *m, int threads, uint32_t **li)
{
    rtp_skd s;
    rtp_error err = {0};
    rtp_build_options opt = {RTP_BUILDER_SAH, 0, threads};
    rtp_status st = rtp_skd_build(m->pos, m->nv, m->idx, m->nt, &opt, &s, &err);
    if (st != RTP_OK) fail_msg("build: %s", err.message);
    assert_int_equal(s.prim_count, m->nt);
    if (m->nt) {
        uint8_t *seen = calloc(m->nt, 1);
        for (uint32_t k = 0; k < m->nt; k++) {
            assert_true(s.prim_order[k] < m->nt);
            assert_int_equal(seen[s.prim_order[k]], 0);
            seen[s.prim_order[k]] = 1;
        }
        free(seen);
    }
    uint32_t *o = permute(m, s.prim_order);
    st = rtp_skd_validate(s.nodes, s.node_count, s.bmin, s.bmax, m->pos, m->nv, o, m->nt, &err);
    if (st != RTP_OK) fail_msg("validate: %s", err.message);
    if (s.node_count) {
        assert_true(skd_depth(s.nodes, 0, 0) <= RTP_SKD_MAX_DEPTH);
        double c = rtp_skd_sah_cost(s.nodes, s.node_count, s.bmin, s.bmax);
        assert_true(isfinite(c) && c > 0.0);
    }
    if (li) *li = o;
    else free(o);
    return s;
}

static void check_mesh(const tm_mesh *m)
{
    rtp_skd s = build_ok(m, 0, NULL);
    rtp_skd_free(&s);
}

static void test_empty_and_one(void **state)
{
    tm_mesh m = {0};
    rtp_skd s;
    rtp_error err = {0};
    assert_int_equal(rtp_skd_build(NULL, 0, NULL, 0, NULL, &s, &err), RTP_OK);
    assert_int_equal(s.node_count, 0);
    assert_null(s.nodes);
    float lo[3] = {0, 0, 0}, hi[3] = {0, 0, 0};
    assert_int_equal(rtp_skd_validate(NULL, 0, lo, hi, NULL, 0, NULL, 0, &err), RTP_OK);
    assert_true(rtp_skd_sah_cost(NULL, 0, lo, hi) == 0.0);
    rtp_skd_refit(NULL, 0, NULL, NULL, lo, hi);
    check_mesh(&m);
    m = tm_soup(1, 0, 1, 0.1, 1);
    s = build_ok(&m, 0, NULL);
    assert_int_equal(s.node_count, 1);
    assert_int_equal(s.nodes[0].meta, RTP_SKD_LEAF | (1u << RTP_SKD_COUNT_SHIFT));
    assert_true(fabs(rtp_skd_sah_cost(s.nodes, s.node_count, s.bmin, s.bmax) - 1.0) < 1e-12);
    rtp_skd_free(&s);
    tm_mesh_free(&m);
}

static void test_meshes_and_hard_cases(void **state)
{
    tm_mesh ms[] = {tm_soup(20000, -1, 2, 0.02, 7), tm_sphere(100, 1.0), tm_same_centroid(5000), tm_degenerate(6000),
                 tm_duplicates(20000), tm_geometric(700), tm_wide_range(50000), tm_sphere(60, 1.0)};
    tm_offset_mesh(&ms[7], 1e7f);
    for (size_t i = 0; i < sizeof ms / sizeof *ms; i++) {
        check_mesh(&ms[i]);
        tm_mesh_free(&ms[i]);
    }
}

/* Cut-off nodes exist on a tm_mesh with empty space, and skd keeps about twice
 * the BVH's node count in similar bytes (measured, loose bounds). */
static void test_cutoffs_and_counts(void **state)
{
    tm_mesh m = tm_sphere(150, 1.0);
    rtp_skd s = build_ok(&m, 0, NULL);
    uint32_t one_child = 0;
    for (uint32_t i = 0; i < s.node_count; i++) {
        uint32_t meta = s.nodes[i].meta;
        uint32_t has = meta & (RTP_SKD_HAS_LEFT | RTP_SKD_HAS_RIGHT);
        if ((meta & 3u) != RTP_SKD_LEAF && has != (RTP_SKD_HAS_LEFT | RTP_SKD_HAS_RIGHT)) one_child++;
    }
    assert_true(one_child > 0);
    rtp_bvh b;
    rtp_error err = {0};
    assert_int_equal(rtp_bvh_build(m.pos, m.nv, m.idx, m.nt, NULL, &b, &err), RTP_OK);
    print_message("tm_sphere %u tris: skd %u nodes (%u cut-offs) %zu bytes, bvh %u nodes %zu bytes\n",
                  (unsigned)m.nt, (unsigned)s.node_count, (unsigned)one_child, (size_t)s.node_count * 16,
                  (unsigned)b.node_count, (size_t)b.node_count * 32);
    assert_true(s.node_count > b.node_count && s.node_count < 4 * b.node_count);
    rtp_bvh_free(&b);
    rtp_skd_free(&s);
    tm_mesh_free(&m);
}

static void test_thread_independence(void **state)
{
    tm_mesh ms[2] = {tm_soup(150000, -1, 2, 0.01, 3), tm_same_centroid(40000)};
    for (int k = 0; k < 2; k++) {
        uint32_t *li;
        rtp_skd a = build_ok(&ms[k], 1, &li), b = build_ok(&ms[k], 2, NULL);
        assert_int_equal(a.node_count, b.node_count);
        assert_memory_equal(a.nodes, b.nodes, (size_t)a.node_count * sizeof *a.nodes);
        float lo[3], hi[3]; /* the parallel refit path (big tree) reproduces the build */
        rtp_skd_refit(a.nodes, a.node_count, ms[k].pos, li, lo, hi);
        assert_memory_equal(a.nodes, b.nodes, (size_t)a.node_count * sizeof *a.nodes);
        free(li);
        assert_memory_equal(a.prim_order, b.prim_order, (size_t)a.prim_count * 4);
        assert_memory_equal(a.bmin, b.bmin, 12);
        assert_memory_equal(a.bmax, b.bmax, 12);
        rtp_skd_free(&a);
        rtp_skd_free(&b);
        tm_mesh_free(&ms[k]);
    }
}

/* Refit: identity on unchanged positions; after a deformation the planes are
 * consistent again (validator) and restoring the tm_mesh restores the bytes. */
static void test_refit(void **state)
{
    tm_mesh m = tm_sphere(150, 1.0);
    uint32_t *li;
    rtp_skd s = build_ok(&m, 0, &li);
    size_t bytes = (size_t)s.node_count * sizeof *s.nodes;
    rtp_skd_node *copy = malloc(bytes);
    memcpy(copy, s.nodes, bytes);
    float lo[3], hi[3];
    rtp_skd_refit(s.nodes, s.node_count, m.pos, li, lo, hi);
    assert_memory_equal(copy, s.nodes, bytes);
    assert_memory_equal(lo, s.bmin, 12);
    assert_memory_equal(hi, s.bmax, 12);
    float *saved = malloc((size_t)m.nv * 12);
    memcpy(saved, m.pos, (size_t)m.nv * 12);
    for (uint32_t v = 0; v < m.nv; v++) {
        float *p = m.pos + 3 * (size_t)v;
        float x = p[0], y = p[1], ang = 2.0f * p[2];
        p[0] = x * cosf(ang) - y * sinf(ang);
        p[1] = x * sinf(ang) + y * cosf(ang);
        p[2] *= 3.0f;
    }
    rtp_error err = {0};
    assert_int_equal(rtp_skd_validate(s.nodes, s.node_count, s.bmin, s.bmax, m.pos, m.nv, li, m.nt, &err),
                     RTP_ERR_INVALID);
    rtp_skd_refit(s.nodes, s.node_count, m.pos, li, lo, hi);
    err.code = RTP_OK;
    assert_int_equal(rtp_skd_validate(s.nodes, s.node_count, lo, hi, m.pos, m.nv, li, m.nt, &err), RTP_OK);
    double c = rtp_skd_sah_cost(s.nodes, s.node_count, lo, hi);
    assert_true(isfinite(c) && c > 0.0);
    memcpy(m.pos, saved, (size_t)m.nv * 12);
    rtp_skd_refit(s.nodes, s.node_count, m.pos, li, lo, hi);
    assert_memory_equal(copy, s.nodes, bytes);
    free(saved);
    free(copy);
    free(li);
    rtp_skd_free(&s);
    tm_mesh_free(&m);
}

static void test_validator_rejects(void **state)
{
    tm_mesh m = tm_soup(2000, 0, 1, 0.05, 21);
    uint32_t *li;
    rtp_skd s = build_ok(&m, 1, &li);
    size_t bytes = (size_t)s.node_count * sizeof *s.nodes;
    rtp_skd_node *n = malloc(bytes);
    uint32_t two = 0, leaf = 0;
    while ((s.nodes[two].meta & 3u) == RTP_SKD_LEAF ||
           (s.nodes[two].meta & 12u) != (RTP_SKD_HAS_LEFT | RTP_SKD_HAS_RIGHT))
        two++;
    while ((s.nodes[leaf].meta & 3u) != RTP_SKD_LEAF) leaf++;
    for (int k = 0; k < 9; k++) {
        memcpy(n, s.nodes, bytes);
        switch (k) {
        case 0: n[two].child = two; break;
        case 1: n[two].child = s.node_count; break;
        case 2: n[two].plane[0] = -1e30f; break; /* left region empty: its triangles fall outside */
        case 3: n[two].plane[1] = 1e30f; break;
        case 4: n[two].plane[0] = NAN; break;
        case 5: n[leaf].child += 1; break;
        case 6: n[leaf].meta = RTP_SKD_LEAF; break; /* count 0 */
        case 7: n[leaf].meta |= RTP_SKD_HAS_LEFT; break;
        default: n[two].meta &= ~RTP_SKD_HAS_RIGHT; break; /* structure no longer matches */
        }
        rtp_error err = {0};
        assert_int_equal(rtp_skd_validate(n, s.node_count, s.bmin, s.bmax, m.pos, m.nv, li, m.nt, &err),
                         RTP_ERR_INVALID);
        assert_non_null(strstr(err.message, "skd"));
    }
    float shrunk[3] = {s.bmax[0] * 0.5f, s.bmax[1], s.bmax[2]};
    rtp_error err = {0};
    assert_int_equal(rtp_skd_validate(s.nodes, s.node_count, s.bmin, shrunk, m.pos, m.nv, li, m.nt, &err),
                     RTP_ERR_INVALID);
    free(n);
    free(li);
    rtp_skd_free(&s);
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

/* 4M triangles: builds, validates, bounded depth; RTPACK_STRESS=0 skips. */
static void test_stress_4m(void **state)
{
    if (!stress_enabled()) skip();
    tm_mesh m = tm_sphere(1000, 1.0);
    check_mesh(&m);
    tm_mesh_free(&m);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_empty_and_one),
        cmocka_unit_test(test_meshes_and_hard_cases),
        cmocka_unit_test(test_cutoffs_and_counts),
        cmocka_unit_test(test_thread_independence),
        cmocka_unit_test(test_refit),
        cmocka_unit_test(test_validator_rejects),
        cmocka_unit_test(test_stress_4m),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
