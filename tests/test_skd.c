/* test_skd.c - skd-tree build, refit, SAH cost and validator on ordinary
 * and hard meshes; node and byte counts against the BVH. */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include "testutil.h"

#include "rtp_skd.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* Mesh generators: the same as test_bvh.c. */
typedef struct mesh {
    float *pos;
    uint32_t *idx;
    uint32_t nv, nt;
} mesh;

static void mesh_free(mesh *m)
{
    free(m->pos);
    free(m->idx);
    memset(m, 0, sizeof *m);
}

static uint64_t rng_state;
static double rnd(void)
{
    rng_state = rng_state * 6364136223846793005ull + 1442695040888963407ull;
    return (double)(rng_state >> 11) * (1.0 / 9007199254740992.0);
}

static void mesh_alloc(mesh *m, uint32_t nv, uint32_t nt)
{
    m->nv = nv;
    m->nt = nt;
    m->pos = calloc((size_t)nv * 3 + 3, sizeof(float));
    m->idx = calloc((size_t)nt * 3 + 3, sizeof(uint32_t));
    assert_non_null(m->pos);
    assert_non_null(m->idx);
}

/* Random small triangles in a cube of side `size` at `org`. */
static mesh soup(uint32_t nt, double org, double size, double tri, uint64_t seed)
{
    mesh m;
    rng_state = seed;
    mesh_alloc(&m, 3 * nt, nt);
    for (uint32_t t = 0; t < nt; t++) {
        double c[3] = {org + rnd() * size, org + rnd() * size, org + rnd() * size};
        for (int v = 0; v < 3; v++) {
            for (int a = 0; a < 3; a++) m.pos[9 * (size_t)t + 3 * v + a] = (float)(c[a] + (rnd() - 0.5) * tri);
            m.idx[3 * (size_t)t + v] = 3 * t + v;
        }
    }
    return m;
}

/* UV sphere of radius r with n x 2n quads. */
static mesh sphere(uint32_t n, double r)
{
    mesh m;
    uint32_t cols = 2 * n;
    mesh_alloc(&m, (n + 1) * cols, 2 * n * cols);
    for (uint32_t i = 0; i <= n; i++)
        for (uint32_t j = 0; j < cols; j++) {
            double th = M_PI * i / n, ph = 2 * M_PI * j / cols;
            float *p = m.pos + 3 * ((size_t)i * cols + j);
            p[0] = (float)(r * sin(th) * cos(ph));
            p[1] = (float)(r * sin(th) * sin(ph));
            p[2] = (float)(r * cos(th));
        }
    uint32_t t = 0;
    for (uint32_t i = 0; i < n; i++)
        for (uint32_t j = 0; j < cols; j++) {
            uint32_t a = i * cols + j, b = i * cols + (j + 1) % cols, c = a + cols, d = b + cols;
            uint32_t *q = m.idx + 3 * (size_t)t;
            q[0] = a, q[1] = c, q[2] = b, q[3] = b, q[4] = c, q[5] = d;
            t += 2;
        }
    return m;
}

/* Hard cases --------------------------------------------------------- */

/* (c + d, c - d, c): vertex mean and box centre both equal c. */
static mesh same_centroid(uint32_t nt)
{
    mesh m;
    rng_state = 11;
    mesh_alloc(&m, 3 * nt, nt);
    for (uint32_t t = 0; t < nt; t++) {
        float *p = m.pos + 9 * (size_t)t;
        for (int a = 0; a < 3; a++) {
            float d = (float)(rnd() - 0.5);
            p[a] = 0.25f + d, p[3 + a] = 0.25f - d, p[6 + a] = 0.25f;
        }
        for (int v = 0; v < 3; v++) m.idx[3 * (size_t)t + v] = 3 * t + v;
    }
    return m;
}

/* Zero-area (collinear, or all three vertices equal) and needle triangles. */
static mesh degenerate(uint32_t nt)
{
    mesh m;
    rng_state = 5;
    mesh_alloc(&m, 3 * nt, nt);
    for (uint32_t t = 0; t < nt; t++) {
        float *p = m.pos + 9 * (size_t)t;
        float c[3] = {(float)rnd(), (float)rnd(), (float)rnd()};
        float d[3] = {(float)(rnd() - 0.5), (float)(rnd() - 0.5), (float)(rnd() - 0.5)};
        for (int a = 0; a < 3; a++) {
            switch (t % 3) {
            case 0: p[a] = c[a], p[3 + a] = c[a] + d[a], p[6 + a] = c[a] + 2 * d[a]; break; /* collinear */
            case 1: p[a] = p[3 + a] = p[6 + a] = c[a]; break;                          /* a point */
            default: /* needle: long along d, 1e-7 wide */
                p[a] = c[a], p[3 + a] = c[a] + d[a], p[6 + a] = c[a] + d[a] + (a == 0 ? 1e-7f : 0.0f);
            }
        }
        for (int v = 0; v < 3; v++) m.idx[3 * (size_t)t + v] = 3 * t + v;
    }
    return m;
}

/* One triangle repeated (shared vertices), plus a few others. */
static mesh duplicates(uint32_t nt)
{
    mesh m;
    mesh_alloc(&m, 6, nt);
    float v[18] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 5, 5, 5, 6, 5, 5, 5, 6, 5};
    memcpy(m.pos, v, sizeof v);
    for (uint32_t t = 0; t < nt; t++) {
        uint32_t b = (t % 97 == 0) ? 3 : 0;
        m.idx[3 * (size_t)t] = b, m.idx[3 * (size_t)t + 1] = b + 1, m.idx[3 * (size_t)t + 2] = b + 2;
    }
    return m;
}

/* Triangles at x = 1.25^k: SAH would peel one off per level. */
static mesh geometric(uint32_t nt)
{
    mesh m;
    mesh_alloc(&m, 3 * nt, nt);
    double x = 1e-30;
    for (uint32_t t = 0; t < nt; t++, x *= 1.25) {
        float *p = m.pos + 9 * (size_t)t;
        float fx = (float)x, w = (float)(x * 0.1);
        float q[9] = {fx, 0, 0, fx + w, 0, 0, fx, w, w};
        memcpy(p, q, sizeof q);
        for (int v = 0; v < 3; v++) m.idx[3 * (size_t)t + v] = 3 * t + v;
    }
    return m;
}

/* Triangle sizes and positions spanning 1e-6 .. 1e6 in one mesh. */
static mesh wide_range(uint32_t nt)
{
    mesh m;
    rng_state = 99;
    mesh_alloc(&m, 3 * nt, nt);
    for (uint32_t t = 0; t < nt; t++) {
        double scale = pow(10.0, -6.0 + 12.0 * rnd());
        double c[3] = {(rnd() - 0.5) * scale, (rnd() - 0.5) * scale, (rnd() - 0.5) * scale};
        double sz = scale * 1e-3 > 1e-6 ? scale * 1e-3 : 1e-6;
        float *p = m.pos + 9 * (size_t)t;
        for (int v = 0; v < 3; v++)
            for (int a = 0; a < 3; a++) p[3 * v + a] = (float)(c[a] + (rnd() - 0.5) * sz);
        for (int v = 0; v < 3; v++) m.idx[3 * (size_t)t + v] = 3 * t + v;
    }
    return m;
}

static void offset_mesh(mesh *m, float off)
{
    for (size_t i = 0; i < (size_t)m->nv * 3; i++) m->pos[i] += off;
}

static uint32_t *permute(const mesh *m, const uint32_t *order)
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

static rtp_skd build_ok(const mesh *m, int threads, uint32_t **li)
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

static void check_mesh(const mesh *m)
{
    rtp_skd s = build_ok(m, 0, NULL);
    rtp_skd_free(&s);
}

static void test_empty_and_one(void **state)
{
    mesh m = {0};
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
    m = soup(1, 0, 1, 0.1, 1);
    s = build_ok(&m, 0, NULL);
    assert_int_equal(s.node_count, 1);
    assert_int_equal(s.nodes[0].meta, RTP_SKD_LEAF | (1u << RTP_SKD_COUNT_SHIFT));
    assert_true(fabs(rtp_skd_sah_cost(s.nodes, s.node_count, s.bmin, s.bmax) - 1.0) < 1e-12);
    rtp_skd_free(&s);
    mesh_free(&m);
}

static void test_meshes_and_hard_cases(void **state)
{
    mesh ms[] = {soup(20000, -1, 2, 0.02, 7), sphere(100, 1.0), same_centroid(5000), degenerate(6000),
                 duplicates(20000), geometric(700), wide_range(50000), sphere(60, 1.0)};
    offset_mesh(&ms[7], 1e7f);
    for (size_t i = 0; i < sizeof ms / sizeof *ms; i++) {
        check_mesh(&ms[i]);
        mesh_free(&ms[i]);
    }
}

/* Cut-off nodes exist on a mesh with empty space, and skd keeps about twice
 * the BVH's node count in similar bytes (measured, loose bounds). */
static void test_cutoffs_and_counts(void **state)
{
    mesh m = sphere(150, 1.0);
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
    print_message("sphere %u tris: skd %u nodes (%u cut-offs) %zu bytes, bvh %u nodes %zu bytes\n",
                  (unsigned)m.nt, (unsigned)s.node_count, (unsigned)one_child, (size_t)s.node_count * 16,
                  (unsigned)b.node_count, (size_t)b.node_count * 32);
    assert_true(s.node_count > b.node_count && s.node_count < 4 * b.node_count);
    rtp_bvh_free(&b);
    rtp_skd_free(&s);
    mesh_free(&m);
}

static void test_thread_independence(void **state)
{
    mesh ms[2] = {soup(150000, -1, 2, 0.01, 3), same_centroid(40000)};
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
        mesh_free(&ms[k]);
    }
}

/* Refit: identity on unchanged positions; after a deformation the planes are
 * consistent again (validator) and restoring the mesh restores the bytes. */
static void test_refit(void **state)
{
    mesh m = sphere(150, 1.0);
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
    mesh_free(&m);
}

static void test_validator_rejects(void **state)
{
    mesh m = soup(2000, 0, 1, 0.05, 21);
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
    mesh_free(&m);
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
    mesh m = sphere(1000, 1.0);
    check_mesh(&m);
    mesh_free(&m);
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
