/* test_traverse.c - traversal: equal answers across modes and structures,
 * no cracks, axis-parallel and -0.0 rays, refused rays, self-intersection
 * with the robust origin offset, deep trees. */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include "testmesh.h"
#include "testaccel.h"
#include "testutil.h"

#include "rtp_accel.h"
#include "rtp_skd.h"
#include "rtp_wide.h"

#include <float.h>
#include <math.h>

#include <immintrin.h> /* _mm_getcsr / _mm_setcsr: x86-64 has SSE in every build */
#include <float.h>
#include <math.h>
#include <omp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef tm_mesh mesh;

static uint64_t rng_state;
static double rnd(void)
{
    rng_state = rng_state * 6364136223846793005ull + 1442695040888963407ull;
    return (double)(rng_state >> 11) * (1.0 / 9007199254740992.0);
}

static void mesh_alloc(mesh *m, uint32_t nv, uint32_t nt)
{
    m->nv = nv, m->nt = nt;
    m->pos = calloc((size_t)nv * 3 + 3, sizeof(float));
    m->idx = calloc((size_t)nt * 3 + 3, sizeof(uint32_t));
    assert_non_null(m->pos);
    assert_non_null(m->idx);
}

static void mesh_free(mesh *m)
{
    free(m->pos);
    free(m->idx);
    memset(m, 0, sizeof *m);
}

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

static uint32_t in_bvh(const accel *a, uint32_t p) { return p == RTP_NO_HIT ? p : a->bvh.prim_order[p]; }
static uint32_t in_skd(const accel *a, uint32_t p) { return p == RTP_NO_HIT ? p : a->skd.prim_order[p]; }

/* Reference closest hit, input-order primitive. */
static int ref_hit(const accel *a, const rtp_ray *r, rtp_hit *h)
{
    int got = rtp_bvh_intersect1(a->bvh.nodes, a->m->pos, a->bidx, r, h);
    h->prim = in_bvh(a, h->prim);
    return got;
}

/* Equal within the contract: same input-order primitive and t within 1e-6
 * relative. Between the BVH and the skd, an exact tie in t between two
 * triangles (a ray through a shared edge) may be resolved differently (the
 * tie rule works on leaf order, which differs between the structures):
 * that counts as equal only when t is bit-identical. */
static void expect_same(const char *what, uint32_t ray, uint32_t pa, float ta, uint32_t pb, float tb, int cross,
                        uint64_t *ties)
{
    if (pa == pb && (pa == RTP_NO_HIT || fabsf(ta - tb) <= 1e-6f * fabsf(ta))) return;
    if (cross && pa != RTP_NO_HIT && pb != RTP_NO_HIT && ta == tb) {
        if (getenv("RTP_TEST_VERBOSE")) fprintf(stderr, "tie %s ray %u: %u %u t %.9g\n", what, ray, pa, pb, (double)ta);
        (*ties)++;
        return;
    }
    fail_msg("%s: ray %u: prim %u t %.9g vs prim %u t %.9g", what, ray, pa, (double)ta, pb, (double)tb);
}

/* Traces rays every way and compares ray by ray with the reference. */
static void compare_modes(const accel *a, const rtp_ray *rays, uint32_t n, rtp_packet_stats *st)
{
    rtp_ray_packet *pk = aligned_alloc(64, sizeof *pk);
    rtp_packet_hits *ph = aligned_alloc(64, sizeof *ph);
    assert_non_null(pk);
    assert_non_null(ph);
    uint32_t *rp = malloc(n * 4);
    float *rt = malloc(n * 4);
    uint64_t ties = 0;
    for (uint32_t i = 0; i < n; i++) {
        rtp_hit h, w, s;
        ref_hit(a, &rays[i], &h);
        rp[i] = h.prim, rt[i] = h.t;
        rtp_wide_intersect1(&a->wide, &rays[i], &w);
        expect_same("wide8 single", i, h.prim, h.t, in_bvh(a, w.prim), w.t, 0, &ties);
        rtp_skd_intersect1(a->skd.nodes, a->skd.bmin, a->skd.bmax, a->m->pos, a->sidx, &rays[i], &s);
        expect_same("skd single", i, h.prim, h.t, in_skd(a, s.prim), s.t, 1, &ties);
        int occ = rtp_bvh_occluded1(a->bvh.nodes, a->m->pos, a->bidx, &rays[i]);
        assert_int_equal(occ, h.prim != RTP_NO_HIT);
        assert_int_equal(rtp_wide_occluded1(&a->wide, &rays[i]), occ);
        assert_int_equal(rtp_skd_occluded1(a->skd.nodes, a->skd.bmin, a->skd.bmax, a->m->pos, a->sidx, &rays[i]), occ);
    }
    const uint32_t sizes[3] = {4, 64, 256};
    for (int si = 0; si < 3; si++) {
        const uint32_t ps = sizes[si];
        for (uint32_t b = 0; b < n; b += ps) {
            memset(pk->active, 0, sizeof pk->active);
            pk->size = ps;
            for (uint32_t i = 0; i < ps; i++) {
                rtp_ray r = b + i < n ? rays[b + i] : (rtp_ray){{0, 0, 0}, 0, {1, 0, 0}, INFINITY};
                rtp_packet_set(pk, i, &r);
                if (b + i >= n || (i % 7 == 3 && ps == 64)) pk->active[i >> 5] &= ~(1u << (i & 31)); /* masked lanes */
            }
            for (int structure = 0; structure < 3; structure++) { /* BVH2, skd, BVH8 */
                if (structure == 0) rtp_bvh_intersect_packet(a->bvh.nodes, a->m->pos, a->bidx, pk, ph, st);
                else if (structure == 1)
                    rtp_skd_intersect_packet(a->skd.nodes, a->skd.bmin, a->skd.bmax, a->m->pos, a->sidx, pk, ph, st);
                else rtp_wide_intersect_packet(&a->wide, a->m->pos, a->bidx, pk, ph, NULL);
                for (uint32_t i = 0; i < ps && b + i < n; i++) {
                    const int on = (pk->active[i >> 5] >> (i & 31)) & 1u;
                    uint32_t prim = structure == 1 ? in_skd(a, ph->prim[i]) : in_bvh(a, ph->prim[i]);
                    if (!on) {
                        assert_int_equal(ph->prim[i], RTP_NO_HIT);
                        continue;
                    }
                    char what[64];
                    snprintf(what, sizeof what, "%s %ux%u", structure == 1 ? "skd" : structure ? "wide8" : "bvh2",
                             ps == 4 ? 2 : ps == 64 ? 8 : 16, ps == 4 ? 2 : ps == 64 ? 8 : 16);
                    expect_same(what, b + i, rp[b + i], rt[b + i], prim, ph->t[i], structure == 1, &ties);
                    if (structure == 1 && ps == 4) { /* 2x2 skd packets: the single ray's answer, bit for bit */
                        rtp_hit s1;
                        rtp_skd_intersect1(a->skd.nodes, a->skd.bmin, a->skd.bmax, a->m->pos, a->sidx, &rays[b + i], &s1);
                        assert_int_equal(ph->prim[i], s1.prim);
                        assert_memory_equal(&ph->t[i], &s1.t, sizeof s1.t);
                        assert_memory_equal(&ph->u[i], &s1.u, sizeof s1.u);
                        assert_memory_equal(&ph->v[i], &s1.v, sizeof s1.v);
                    }
                }
            }
        }
    }
    /* Ties are a measure-zero event on these scenes; a handful at most. */
    assert_true(ties <= n / 200 + 4); /* rays through shared edges of the symmetric views */
    free(rp);
    free(rt);
    free(pk);
    free(ph);
}

/* Rays of a w x h image (rows of 16x16 tiles so packets are coherent). */
static rtp_ray *camera_rays(const float eye[3], const float target[3], float fov_deg, uint32_t w, uint32_t h)
{
    rtp_ray *r = malloc(sizeof *r * w * h);
    assert_non_null(r);
    float f[3] = {target[0] - eye[0], target[1] - eye[1], target[2] - eye[2]};
    float l = sqrtf(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]);
    for (int k = 0; k < 3; k++) f[k] /= l;
    float up[3] = {0, 1, 0}, rt[3] = {f[1] * up[2] - f[2] * up[1], f[2] * up[0] - f[0] * up[2], f[0] * up[1] - f[1] * up[0]};
    l = sqrtf(rt[0] * rt[0] + rt[1] * rt[1] + rt[2] * rt[2]);
    for (int k = 0; k < 3; k++) rt[k] /= l;
    float u[3] = {rt[1] * f[2] - rt[2] * f[1], rt[2] * f[0] - rt[0] * f[2], rt[0] * f[1] - rt[1] * f[0]};
    float th = tanf(fov_deg * 0.5f * 3.14159265f / 180.0f);
    uint32_t k = 0;
    for (uint32_t ty = 0; ty < h / 16; ty++)
        for (uint32_t tx = 0; tx < w / 16; tx++)
            for (uint32_t j = 0; j < 16; j++)
                for (uint32_t i = 0; i < 16; i++, k++) {
                    uint32_t x = tx * 16 + i, y = ty * 16 + j;
                    float sx = (2 * (x + 0.5f) / w - 1) * th, sy = (1 - 2 * (y + 0.5f) / h) * th;
                    for (int c = 0; c < 3; c++) r[k].org[c] = eye[c], r[k].dir[c] = f[c] + sx * rt[c] + sy * u[c];
                    r[k].tmin = 0, r[k].tmax = INFINITY;
                }
    return r;
}

/* Secondary rays from the reference hits: origins differ, directions
 * random (covers the no-frustum and small-packet fallbacks). */
static rtp_ray *bounce_rays(const accel *a, const rtp_ray *p, uint32_t n, uint32_t *out_n)
{
    rtp_ray *r = malloc(sizeof *r * n);
    uint32_t k = 0;
    rng_state = 99;
    for (uint32_t i = 0; i < n; i++) {
        rtp_hit h;
        if (!ref_hit(a, &p[i], &h)) continue;
        const uint32_t *t = a->m->idx + 3 * (size_t)h.prim;
        const float *v0 = a->m->pos + 3 * (size_t)t[0], *v1 = a->m->pos + 3 * (size_t)t[1], *v2 = a->m->pos + 3 * (size_t)t[2];
        float e1[3], e2[3], nn[3], x[3];
        for (int c = 0; c < 3; c++) e1[c] = v1[c] - v0[c], e2[c] = v2[c] - v0[c];
        nn[0] = e1[1] * e2[2] - e1[2] * e2[1], nn[1] = e1[2] * e2[0] - e1[0] * e2[2], nn[2] = e1[0] * e2[1] - e1[1] * e2[0];
        float l = sqrtf(nn[0] * nn[0] + nn[1] * nn[1] + nn[2] * nn[2]), dn = 0;
        for (int c = 0; c < 3; c++) nn[c] /= l, dn += nn[c] * p[i].dir[c];
        if (dn > 0)
            for (int c = 0; c < 3; c++) nn[c] = -nn[c];
        for (int c = 0; c < 3; c++) x[c] = p[i].org[c] + h.t * p[i].dir[c];
        rtp_offset_ray_origin(x, nn, r[k].org);
        float d[3] = {(float)(rnd() - 0.5), (float)(rnd() - 0.5), (float)(rnd() - 0.5)}, dd = 0;
        for (int c = 0; c < 3; c++) dd += d[c] * nn[c];
        for (int c = 0; c < 3; c++) r[k].dir[c] = d[c] + (dd < 0 ? -2 * dd : 0) * nn[c];
        r[k].tmin = 0, r[k].tmax = INFINITY;
        k++;
    }
    *out_n = k;
    return r;
}

/* A closed unit sphere and an overlapping triangle soup in one mesh (the
 * parts are returned too, for callers that free them). */
static mesh sphere_and_soup(uint32_t stacks, uint32_t slices, uint32_t soup_tris, uint64_t seed, mesh *sp, mesh *so)
{
    *sp = tm_closed_sphere(stacks, slices, 1.0, (double[3]){0, 0, 0});
    *so = soup(soup_tris, -1.5, 3.0, 0.08, seed);
    mesh m;
    mesh_alloc(&m, sp->nv + so->nv, sp->nt + so->nt);
    memcpy(m.pos, sp->pos, (size_t)sp->nv * 12);
    memcpy(m.pos + (size_t)sp->nv * 3, so->pos, (size_t)so->nv * 12);
    memcpy(m.idx, sp->idx, (size_t)sp->nt * 12);
    for (size_t i = 0; i < (size_t)so->nt * 3; i++) m.idx[(size_t)sp->nt * 3 + i] = so->idx[i] + sp->nv;
    return m;
}

static void test_equal_modes(void **state)
{
    (void)state;
    /* A sphere and an overlapping soup; views from outside and from inside
     * (the inside view spans all eight octants, so skd packets split). */
    mesh sp, so, m = sphere_and_soup(48, 96, 20000, 7, &sp, &so);
    accel a;
    accel_build(&a, &m, NULL);
    rtp_packet_stats st = {0};
    const float eyes[3][3] = {{3.5f, 2.0f, 4.0f}, {0.1f, 0.2f, 0.05f}, {0.0f, 0.0f, 5.0f}};
    for (int e = 0; e < 3; e++) {
        rtp_ray *r = camera_rays(eyes[e], (float[3]){0, 0, 0}, e == 1 ? 120.0f : 50.0f, 128, 128);
        compare_modes(&a, r, 128 * 128, &st);
        uint32_t nb;
        rtp_ray *b = bounce_rays(&a, r, 128 * 128, &nb);
        compare_modes(&a, b, nb, &st);
        free(b);
        free(r);
    }
    /* Tiny triangles seen from far away (a 300x300 heightfield, narrow view
     * from 40 units): the inverse frustum's edge planes must not lose
     * precision (they once cancelled two long vectors here). */
    {
        const uint32_t g = 300;
        mesh hf;
        mesh_alloc(&hf, g * g, 2 * (g - 1) * (g - 1));
        for (uint32_t j = 0; j < g; j++)
            for (uint32_t i = 0; i < g; i++) {
                float *p = hf.pos + 3 * ((size_t)j * g + i);
                const double u = (double)i / (g - 1), v = (double)j / (g - 1);
                p[0] = (float)(2 * u - 1), p[1] = (float)(2 * v - 1);
                p[2] = (float)(0.08 * sin(9 * u + 2 * sin(7 * v)) * cos(5 * v));
            }
        uint32_t *t = hf.idx;
        for (uint32_t j = 0; j + 1 < g; j++)
            for (uint32_t i = 0; i + 1 < g; i++) {
                uint32_t q = j * g + i;
                *t++ = q, *t++ = q + g, *t++ = q + 1, *t++ = q + 1, *t++ = q + g, *t++ = q + g + 1;
            }
        accel ha;
        accel_build(&ha, &hf, NULL);
        rtp_ray *r = camera_rays((float[3]){18.0f, 14.0f, 40.0f}, (float[3]){0.1f, -0.05f, 0}, 4.0f, 128, 128);
        compare_modes(&ha, r, 128 * 128, &st);
        free(r);
        accel_free(&ha);
        mesh_free(&hf);
    }
#ifndef RTPACK_NO_SIMD
    /* Every fallback path ran (the scalar build traces packets as single rays). */
    assert_true(st.frustum > 0);
    assert_true(st.no_frustum > 0);
    assert_true(st.octant_split > 0);
    assert_true(st.small_fallback > 0);
    assert_true(st.frustum_culled > 0);
#endif
    accel_free(&a);
    mesh_free(&m);
    mesh_free(&sp);
    mesh_free(&so);
}

/* Rays from outside aimed exactly at vertices and at points of shared
 * edges of a closed mesh: every one must hit. */
static uint64_t crack_misses(const mesh *m, const float c[3], float R, uint32_t nrays, uint64_t seed)

{
    accel a;
    accel_build(&a, m, NULL);
    rng_state = seed;
    uint64_t miss = 0;
    for (uint32_t i = 0; i < nrays; i++) {
        const uint32_t t = (uint32_t)(rnd() * m->nt) % m->nt, e = (uint32_t)(rnd() * 3) % 3;
        const float *p = m->pos + 3 * (size_t)m->idx[3 * (size_t)t + e];
        const float *q_ = m->pos + 3 * (size_t)m->idx[3 * (size_t)t + (e + 1) % 3];
        const float s = (i & 1) ? (float)rnd() : 0.0f; /* odd rays: on the edge; even: the vertex */
        /* From outside through the target towards an interior point q (the
         * mesh is convex and contains the ball of radius 0.5 around c), so
         * the ray crosses the surface at the target instead of grazing it. */
        float target[3], o[3], dir[3], q[3];
        double u = 2 * rnd() - 1, ph = 2 * M_PI * rnd(), w = sqrt(1 - u * u), rr = 0.5 * cbrt(rnd());
        const double d[3] = {w * cos(ph), w * sin(ph), u};
        for (int k = 0; k < 3; k++) {
            target[k] = p[k] + s * (q_[k] - p[k]);
            q[k] = c[k] + (float)(rr * d[k]);
            o[k] = target[k] + R * (target[k] - q[k]);
            dir[k] = target[k] - o[k];
        }
        rtp_ray r = {{o[0], o[1], o[2]}, 0, {dir[0], dir[1], dir[2]}, INFINITY};
        rtp_hit h;
        miss += !rtp_bvh_intersect1(a.bvh.nodes, m->pos, a.bidx, &r, &h);
        if ((i & 15) == 0) { /* the other structures on a subset */
            miss += !rtp_wide_intersect1(&a.wide, &r, &h);
            miss += !rtp_skd_intersect1(a.skd.nodes, a.skd.bmin, a.skd.bmax, m->pos, a.sidx, &r, &h);
        }
    }
    accel_free(&a);
    return miss;
}

static void test_no_cracks(void **state)
{
    (void)state;
    mesh sp = tm_closed_sphere(64, 128, 1.0, (double[3]){0.25, -0.5, 0.125});
    assert_int_equal(crack_misses(&sp, (float[3]){0.25f, -0.5f, 0.125f}, 2.0f, 500000, 11), 0);
    mesh_free(&sp);
    mesh cu = tm_closed_cube(32);
    assert_int_equal(crack_misses(&cu, (float[3]){0, 0, 0}, 2.0f, 500000, 12), 0);
    /* Axis-parallel rays exactly along lattice lines of the cube's faces:
     * through shared edges and vertices, with +0.0 and -0.0 components. */
    accel a;
    accel_build(&a, &cu, NULL);
    uint64_t miss = 0;
    for (uint32_t i = 0; i <= 32; i++)
        for (uint32_t j = 0; j <= 32; j++)
            for (int axis = 0; axis < 3; axis++)
                for (int sgn = 0; sgn < 2; sgn++) {
                    rtp_ray r = {{0, 0, 0}, 0, {0, 0, 0}, INFINITY};
                    r.org[axis] = sgn ? 3.0f : -3.0f;
                    r.org[(axis + 1) % 3] = -1.0f + 2.0f * (float)i / 32.0f;
                    r.org[(axis + 2) % 3] = -1.0f + 2.0f * (float)j / 32.0f;
                    r.dir[axis] = sgn ? -1.0f : 1.0f;
                    r.dir[(axis + 1) % 3] = (i + j) & 1 ? -0.0f : 0.0f;
                    r.dir[(axis + 2) % 3] = (i & 1) ? -0.0f : 0.0f;
                    rtp_hit h;
                    if (!rtp_bvh_intersect1(a.bvh.nodes, cu.pos, a.bidx, &r, &h) || fabsf(h.t - 2.0f) > 1e-6f) miss++;
                    if (!rtp_wide_intersect1(&a.wide, &r, &h) || fabsf(h.t - 2.0f) > 1e-6f) miss++;
                    if (!rtp_skd_intersect1(a.skd.nodes, a.skd.bmin, a.skd.bmax, cu.pos, a.sidx, &r, &h) ||
                        fabsf(h.t - 2.0f) > 1e-6f)
                        miss++;
                }
    assert_int_equal(miss, 0);
    accel_free(&a);
    mesh_free(&cu);
}

/* One triangle in the plane z = 0; rays along the axes with -0.0 and +0.0
 * components, origins on the box planes, every mode. */
static void test_axis_parallel(void **state)
{
    (void)state;
    mesh m;
    mesh_alloc(&m, 6, 2);
    const float v[18] = {0, 0, 0, 1, 0, 0, 0, 1, 0, /* z = 0 */ 0, 0, 0, 0, 0, 1, 0, 1, 0 /* x = 0 */};
    memcpy(m.pos, v, sizeof v);
    for (uint32_t i = 0; i < 6; i++) m.idx[i] = i;
    accel a;
    accel_build(&a, &m, NULL);
    const struct {
        rtp_ray r;
        uint32_t prim;
        float t;
    } cases[] = {
        {{{0.25f, 0.25f, 2}, 0, {0, 0, -1}, INFINITY}, 0, 2},
        {{{0.25f, 0.25f, 2}, 0, {-0.0f, -0.0f, -1}, INFINITY}, 0, 2},
        {{{0.25f, 0.25f, -2}, 0, {0.0f, -0.0f, 1}, INFINITY}, 0, 2},
        {{{-3, 0.25f, 0.25f}, 0, {1, -0.0f, 0.0f}, INFINITY}, 1, 3},
        {{{3, 0.25f, 0.25f}, 0, {-1, 0.0f, -0.0f}, INFINITY}, 1, 3},
        /* origin on the box's x = 0 plane, direction x = -0.0: slab NaN case */
        {{{0, 0.25f, 3}, 0, {-0.0f, 0, -1}, INFINITY}, 0, 3},
        {{{0, 0.25f, -3}, 0, {0.0f, 0, 1}, INFINITY}, 0, 3},
        /* tmax short of the triangle: no hit */
        {{{0.25f, 0.25f, 2}, 0, {0, 0, -1}, 1.5f}, RTP_NO_HIT, 0},
        /* tmin beyond it: no hit */
        {{{0.25f, 0.25f, 2}, 2.5f, {0, 0, -1}, INFINITY}, RTP_NO_HIT, 0},
        /* tmin = tmax = t: inclusive interval */
        {{{0.25f, 0.25f, 2}, 2.0f, {0, 0, -1}, 2.0f}, 0, 2},
    };
    rtp_ray_packet *pk = aligned_alloc(64, sizeof *pk);
    rtp_packet_hits *ph = aligned_alloc(64, sizeof *ph);
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        rtp_hit h;
        ref_hit(&a, &cases[c].r, &h);
        assert_int_equal(h.prim, cases[c].prim);
        if (h.prim != RTP_NO_HIT) assert_float_equal(h.t, cases[c].t, 1e-6);
        rtp_hit w, s;
        rtp_wide_intersect1(&a.wide, &cases[c].r, &w);
        assert_int_equal(in_bvh(&a, w.prim), cases[c].prim);
        rtp_skd_intersect1(a.skd.nodes, a.skd.bmin, a.skd.bmax, m.pos, a.sidx, &cases[c].r, &s);
        assert_int_equal(in_skd(&a, s.prim), cases[c].prim);
        const uint32_t sizes[3] = {4, 64, 256};
        for (int si = 0; si < 3; si++) {
            memset(pk->active, 0, sizeof pk->active);
            pk->size = sizes[si];
            for (uint32_t i = 0; i < sizes[si]; i++) rtp_packet_set(pk, i, &cases[c].r);
            rtp_bvh_intersect_packet(a.bvh.nodes, m.pos, a.bidx, pk, ph, NULL);
            for (uint32_t i = 0; i < sizes[si]; i++) assert_int_equal(in_bvh(&a, ph->prim[i]), cases[c].prim);
            rtp_skd_intersect_packet(a.skd.nodes, a.skd.bmin, a.skd.bmax, m.pos, a.sidx, pk, ph, NULL);
            for (uint32_t i = 0; i < sizes[si]; i++) assert_int_equal(in_skd(&a, ph->prim[i]), cases[c].prim);
            rtp_wide_intersect_packet(&a.wide, m.pos, a.bidx, pk, ph, NULL);
            for (uint32_t i = 0; i < sizes[si]; i++) assert_int_equal(in_bvh(&a, ph->prim[i]), cases[c].prim);
        }
    }
    free(pk);
    free(ph);
    accel_free(&a);
    mesh_free(&m);
}

/* NaN, Inf and zero directions (and bad intervals) are refused, never
 * traversed: no hit, for every entry point. */
static void test_refused(void **state)
{
    (void)state;
    mesh m = tm_closed_sphere(8, 16, 1.0, (double[3]){0, 0, 0});
    accel a;
    accel_build(&a, &m, NULL);
    const rtp_ray bad[] = {
        {{0, 0, 5}, 0, {0, 0, 0}, INFINITY},        {{0, 0, 5}, 0, {-0.0f, 0, -0.0f}, INFINITY},
        {{0, 0, 5}, 0, {NAN, 0, -1}, INFINITY},     {{0, 0, 5}, 0, {0, INFINITY, -1}, INFINITY},
        {{NAN, 0, 5}, 0, {0, 0, -1}, INFINITY},     {{0, 0, 5}, NAN, {0, 0, -1}, INFINITY},
        {{0, 0, 5}, 0, {0, 0, -1}, NAN},            {{0, 0, 5}, -1, {0, 0, -1}, INFINITY},
        {{0, 0, 5}, 3, {0, 0, -1}, 2},
    };
    const rtp_ray good = {{0, 0, 5}, 0, {0, 0, -1}, INFINITY};
    rtp_ray_packet *pk = aligned_alloc(64, sizeof *pk);
    rtp_packet_hits *ph = aligned_alloc(64, sizeof *ph);
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        assert_false(rtp_ray_valid(&bad[i]));
        rtp_hit h;
        assert_false(rtp_bvh_intersect1(a.bvh.nodes, m.pos, a.bidx, &bad[i], &h));
        assert_int_equal(h.prim, RTP_NO_HIT);
        assert_false(rtp_bvh_occluded1(a.bvh.nodes, m.pos, a.bidx, &bad[i]));
        assert_false(rtp_wide_intersect1(&a.wide, &bad[i], &h));
        assert_false(rtp_wide_occluded1(&a.wide, &bad[i]));
        assert_false(rtp_skd_intersect1(a.skd.nodes, a.skd.bmin, a.skd.bmax, m.pos, a.sidx, &bad[i], &h));
        assert_false(rtp_skd_occluded1(a.skd.nodes, a.skd.bmin, a.skd.bmax, m.pos, a.sidx, &bad[i]));
        for (uint32_t size = 4; size <= 64; size += 60) {
            memset(pk->active, 0, sizeof pk->active);
            pk->size = size;
            for (uint32_t k = 0; k < size; k++) rtp_packet_set(pk, k, k == 1 ? &bad[i] : &good);
            rtp_packet_stats st = {0};
            assert_int_equal(rtp_bvh_intersect_packet(a.bvh.nodes, m.pos, a.bidx, pk, ph, &st), size - 1);
            assert_int_equal(ph->prim[1], RTP_NO_HIT);
            assert_int_not_equal(ph->prim[0], RTP_NO_HIT);
            assert_int_equal(st.invalid_rays, 1);
            assert_int_equal(rtp_skd_intersect_packet(a.skd.nodes, a.skd.bmin, a.skd.bmax, m.pos, a.sidx, pk, ph, &st),
                             size - 1);
            assert_int_equal(ph->prim[1], RTP_NO_HIT);
            rtp_packet_stats ws = {0};
            assert_int_equal(rtp_wide_intersect_packet(&a.wide, m.pos, a.bidx, pk, ph, &ws), size - 1);
            assert_int_equal(ph->prim[1], RTP_NO_HIT);
            assert_int_equal(ws.invalid_rays, 1);
            assert_int_equal(ws.packets, 1);
        }
    }
    /* A large skd packet without a common origin is traced as 2x2 chunks;
     * a chunk of only invalid rays must come back as misses (it once copied
     * back another chunk's hits) and each invalid ray counts once. */
    memset(pk->active, 0, sizeof pk->active);
    pk->size = 64;
    for (uint32_t k = 0; k < 64; k++) {
        rtp_ray r = good;
        r.org[0] = 0.001f * (float)k; /* no common origin */
        rtp_packet_set(pk, k, k >= 8 && k < 12 ? &bad[2] : &r);
    }
    for (int pass = 0; pass < 2; pass++) {
        for (uint32_t k = 0; k < 64; k++) ph->prim[k] = 7, ph->t[k] = 1; /* stale data */
        rtp_packet_stats st = {0};
        assert_int_equal(rtp_skd_intersect_packet(a.skd.nodes, a.skd.bmin, a.skd.bmax, m.pos, a.sidx, pk, ph, &st), 60);
        for (uint32_t k = 8; k < 12; k++) assert_int_equal(ph->prim[k], RTP_NO_HIT);
        assert_int_equal(st.invalid_rays, 4);
        if (strcmp(rtp_packet_simd(), "scalar") != 0) assert_int_equal(st.small_fallback, 1); /* scalar: single rays */
    }
    free(pk);
    free(ph);
    accel_free(&a);
    mesh_free(&m);
}

/* Secondary rays from hit points, origin moved with rtp_offset_ray_origin,
 * leaving into the normal's hemisphere: none may hit its own triangle.
 * Scenes: a sphere and a soup offset by 1e6 from the origin, and a scene of
 * size ~1 whose sphere of triangles is 1e-6 of that. */
static uint64_t self_hits(const mesh *m, const float eye[3], const float target[3], float fov, uint64_t *secondary)
{
    accel a;
    accel_build(&a, m, NULL);
    rtp_ray *r = camera_rays(eye, target, fov, 128, 128);
    uint64_t self = 0, n2 = 0;
    rng_state = 5;
    for (uint32_t i = 0; i < 128 * 128; i++) {
        rtp_hit h;
        if (!ref_hit(&a, &r[i], &h)) continue;
        const uint32_t *t = m->idx + 3 * (size_t)h.prim;
        const float *v0 = m->pos + 3 * (size_t)t[0], *v1 = m->pos + 3 * (size_t)t[1], *v2 = m->pos + 3 * (size_t)t[2];
        double e1[3], e2[3], nn[3], l = 0, dn = 0;
        for (int c = 0; c < 3; c++) e1[c] = (double)v1[c] - v0[c], e2[c] = (double)v2[c] - v0[c];
        nn[0] = e1[1] * e2[2] - e1[2] * e2[1], nn[1] = e1[2] * e2[0] - e1[0] * e2[2], nn[2] = e1[0] * e2[1] - e1[1] * e2[0];
        for (int c = 0; c < 3; c++) l += nn[c] * nn[c];
        l = sqrt(l);
        float n[3], x[3];
        for (int c = 0; c < 3; c++) n[c] = (float)(nn[c] / l), dn += n[c] * r[i].dir[c];
        if (dn > 0)
            for (int c = 0; c < 3; c++) n[c] = -n[c];
        /* the hit point from barycentrics (as a shader would) */
        const float w0 = 1 - h.u - h.v;
        for (int c = 0; c < 3; c++) x[c] = w0 * v0[c] + h.u * v1[c] + h.v * v2[c];
        rtp_ray s;
        rtp_offset_ray_origin(x, n, s.org);
        for (int k = 0; k < 4; k++) {
            float d[3] = {(float)(rnd() - 0.5), (float)(rnd() - 0.5), (float)(rnd() - 0.5)}, dd = 0;
            for (int c = 0; c < 3; c++) dd += d[c] * n[c];
            /* into the hemisphere, and never closer than ~3 degrees to the surface */
            for (int c = 0; c < 3; c++) s.dir[c] = d[c] + (dd < 0 ? -2 * dd : 0) * n[c] + 0.05f * n[c];
            s.tmin = 0, s.tmax = INFINITY;
            rtp_hit h2, w2, k2;
            ref_hit(&a, &s, &h2);
            self += h2.prim == h.prim;
            rtp_wide_intersect1(&a.wide, &s, &w2);
            self += in_bvh(&a, w2.prim) == h.prim;
            rtp_skd_intersect1(a.skd.nodes, a.skd.bmin, a.skd.bmax, m->pos, a.sidx, &s, &k2);
            self += in_skd(&a, k2.prim) == h.prim;
            n2++;
        }
    }
    free(r);
    accel_free(&a);
    *secondary = n2;
    return self;
}

static void test_self_intersection(void **state)
{
    (void)state;
    uint64_t n2;
    /* 1e6 from the origin */
    mesh sp = tm_closed_sphere(64, 128, 1.0, (double[3]){1e6, 1e6, 1e6});
    assert_int_equal(self_hits(&sp, (float[3]){1e6f + 2.5f, 1e6f + 1.5f, 1e6f + 2.0f}, (float[3]){1e6f, 1e6f, 1e6f},
                               40, &n2),
                     0);
    assert_true(n2 > 10000);
    mesh_free(&sp);
    mesh so = soup(20000, 1e6 - 1, 2.0, 0.05, 3);
    assert_int_equal(self_hits(&so, (float[3]){1e6f + 2.5f, 1e6f + 1.5f, 1e6f + 2.0f}, (float[3]){1e6f, 1e6f, 1e6f},
                               40, &n2),
                     0);
    mesh_free(&so);
    /* triangles of 1e-6 of the scene's size: a sphere of radius 1e-6 next to
     * a unit-sized soup, seen from close by */
    mesh tiny = tm_closed_sphere(16, 32, 1e-6, (double[3]){0.3, 0.2, 0.1});
    mesh big = soup(2000, -1.0, 2.0, 0.05, 4);
    mesh m;
    mesh_alloc(&m, tiny.nv + big.nv, tiny.nt + big.nt);
    memcpy(m.pos, tiny.pos, (size_t)tiny.nv * 12);
    memcpy(m.pos + (size_t)tiny.nv * 3, big.pos, (size_t)big.nv * 12);
    memcpy(m.idx, tiny.idx, (size_t)tiny.nt * 12);
    for (size_t i = 0; i < (size_t)big.nt * 3; i++) m.idx[(size_t)tiny.nt * 3 + i] = big.idx[i] + tiny.nv;
    assert_int_equal(self_hits(&m, (float[3]){0.3f + 3e-6f, 0.2f + 2e-6f, 0.1f + 2.5e-6f}, (float[3]){0.3f, 0.2f, 0.1f},
                               40, &n2),
                     0);
    assert_true(n2 > 1000);
    mesh_free(&m);
    mesh_free(&tiny);
    mesh_free(&big);
}

/* A degenerate chain: each inner node has a one-triangle leaf and the rest
 * of the chain, `depth` levels; triangles along z so that rays along -z and
 * +z push at every level. Hand-built in the on-disk layout. */
static void chain(uint32_t depth, rtp_bvh_node **out_nodes, uint32_t *out_count, mesh *m)
{
    const uint32_t nt = depth + 1, nn = 2 * depth + 1;
    mesh_alloc(m, 3 * nt, nt);
    for (uint32_t t = 0; t < nt; t++) {
        const float z = (float)t;
        const float v[9] = {-1, -1, z, 1, -1, z, 0, 1, z};
        memcpy(m->pos + 9 * (size_t)t, v, sizeof v);
        for (int k = 0; k < 3; k++) m->idx[3 * t + k] = 3 * t + k;
    }
    rtp_bvh_node *n = calloc(nn, sizeof *n);
    /* node 2d: inner (depth d), left = 2d+1: leaf with triangle d; right = 2d+2: the rest. */
    for (uint32_t d = 0; d < depth; d++) {
        rtp_bvh_node *in = &n[2 * d], *lf = &n[2 * d + 1];
        in->bmin[0] = -1, in->bmin[1] = -1, in->bmin[2] = (float)d;
        in->bmax[0] = 1, in->bmax[1] = 1, in->bmax[2] = (float)depth;
        in->offset = 2 * d + 2;
        in->axis = 2;
        lf->bmin[0] = -1, lf->bmin[1] = -1, lf->bmin[2] = (float)d;
        lf->bmax[0] = 1, lf->bmax[1] = 1, lf->bmax[2] = (float)d;
        lf->offset = d, lf->count = 1;
    }
    rtp_bvh_node *last = &n[2 * depth];
    last->bmin[0] = -1, last->bmin[1] = -1, last->bmin[2] = (float)depth;
    last->bmax[0] = 1, last->bmax[1] = 1, last->bmax[2] = (float)depth;
    last->offset = depth, last->count = 1;
    *out_nodes = n;
    *out_count = nn;
}

static void test_deep_tree(void **state)
{
    (void)state;
    const uint32_t depths[] = {64, 100, 127};
    rtp_ray_packet *pk = aligned_alloc(64, sizeof *pk);
    rtp_packet_hits *ph = aligned_alloc(64, sizeof *ph);
    for (size_t di = 0; di < 3; di++) {
        const uint32_t depth = depths[di];
        rtp_bvh_node *nodes;
        uint32_t nn;
        mesh m;
        chain(depth, &nodes, &nn, &m);
        rtp_error err = {0};
        rtp_status vs = rtp_bvh_validate(nodes, nn, m.pos, m.nv, m.idx, m.nt, &err);
        assert_int_equal(vs, depth <= RTP_BVH_MAX_DEPTH ? RTP_OK : RTP_ERR_INVALID);
        rtp_wide wide;
        assert_int_equal(rtp_wide_build(nodes, nn, m.pos, m.idx, &wide, &err), RTP_OK);
        assert_int_equal(rtp_wide_check(&wide, m.pos, m.nv, m.idx, m.nt, &err), RTP_OK);
        /* from below (+z): the nearest triangle is 0, the leaf at depth 1; from
         * above (-z) the nearest is `depth`, the deepest leaf, and every level
         * pushes its near... both orders covered. */
        const rtp_ray up = {{0.1f, -0.2f, -5}, 0, {0, 0, 1}, INFINITY};
        const rtp_ray down = {{0.1f, -0.2f, (float)depth + 5}, 0, {-0.0f, 0, -1}, INFINITY};
        rtp_hit h;
        assert_true(rtp_bvh_intersect1(nodes, m.pos, m.idx, &up, &h));
        assert_int_equal(h.prim, 0);
        assert_true(rtp_bvh_intersect1(nodes, m.pos, m.idx, &down, &h));
        assert_int_equal(h.prim, depth);
        assert_true(rtp_wide_intersect1(&wide, &up, &h));
        assert_int_equal(h.prim, 0);
        assert_true(rtp_wide_intersect1(&wide, &down, &h));
        assert_int_equal(h.prim, depth);
        /* any-hit for a ray that only the deepest leaf stops (tmin beyond the others) */
        const rtp_ray deep = {{0.1f, -0.2f, -5}, (float)depth + 4.5f, {0, 0, 1}, INFINITY};
        assert_true(rtp_bvh_occluded1(nodes, m.pos, m.idx, &deep));
        assert_true(rtp_wide_occluded1(&wide, &deep));
        for (uint32_t size = 4; size <= 256; size *= 4) {
            memset(pk->active, 0, sizeof pk->active);
            pk->size = size;
            for (uint32_t i = 0; i < size; i++) rtp_packet_set(pk, i, i & 1 ? &up : &down);
            rtp_bvh_intersect_packet(nodes, m.pos, m.idx, pk, ph, NULL);
            for (uint32_t i = 0; i < size; i++) assert_int_equal(ph->prim[i], i & 1 ? 0 : depth);
        }
        rtp_wide_free(&wide);
        free(nodes);
        mesh_free(&m);
    }
    free(pk);
    free(ph);
}

/* Packets of every size class (one lane, a partial 2x2, odd group counts
 * that leave half of a 16-lane group empty, full 16x16), with lanes masked
 * off at random, against single rays lane by lane on the BVH2 and the skd. */
static void compare_sizes(const accel *a, const rtp_ray *rays, uint32_t n)
{
    static const uint32_t sizes[] = {1, 3, 4, 5, 8, 12, 24, 40, 64, 72, 100, 136, 200, 256};
    rtp_ray_packet *pk = aligned_alloc(64, sizeof *pk);
    rtp_packet_hits *ph = aligned_alloc(64, sizeof *ph);
    assert_non_null(pk);
    assert_non_null(ph);
    uint64_t ties = 0;
    rng_state = 5;
    for (size_t si = 0; si < sizeof sizes / sizeof sizes[0]; si++) {
        const uint32_t ps = sizes[si];
        for (uint32_t b = 0; b + ps <= n; b += ps * 3) { /* every third block keeps the run short */
            memset(pk, 0, sizeof *pk);
            pk->size = ps;
            for (uint32_t i = 0; i < ps; i++) {
                rtp_packet_set(pk, i, &rays[b + i]);
                if (rnd() < 0.1) pk->active[i >> 5] &= ~(1u << (i & 31));
            }
            for (int structure = 0; structure < 3; structure++) { /* BVH2, skd, BVH8 */
                memset(ph, 0xAB, sizeof *ph); /* lanes past size must stay untouched */
                if (structure == 0) rtp_bvh_intersect_packet(a->bvh.nodes, a->m->pos, a->bidx, pk, ph, NULL);
                else if (structure == 1)
                    rtp_skd_intersect_packet(a->skd.nodes, a->skd.bmin, a->skd.bmax, a->m->pos, a->sidx, pk, ph, NULL);
                else rtp_wide_intersect_packet(&a->wide, a->m->pos, a->bidx, pk, ph, NULL);
                for (uint32_t i = ps; i < RTP_PACKET_MAX; i++) assert_int_equal(ph->prim[i], 0xABABABABu);
                for (uint32_t i = 0; i < ps; i++) {
                    if (!((pk->active[i >> 5] >> (i & 31)) & 1u)) {
                        assert_int_equal(ph->prim[i], RTP_NO_HIT);
                        continue;
                    }
                    rtp_hit h;
                    ref_hit(a, &rays[b + i], &h);
                    char what[64];
                    snprintf(what, sizeof what, "%s size %u (%s)", structure == 1 ? "skd" : structure ? "wide8" : "bvh2", ps,
                             rtp_packet_simd());
                    const uint32_t prim = structure == 1 ? in_skd(a, ph->prim[i]) : in_bvh(a, ph->prim[i]);
                    expect_same(what, b + i, h.prim, h.t, prim, ph->t[i], structure == 1, &ties);
                    /* on the BVH2's triangle order, bit for bit the single ray */
                    if (structure != 1 && memcmp(&h.t, &ph->t[i], 4) != 0)
                        fail_msg("%s: ray %u: t %.9g vs %.9g", what, b + i, (double)h.t, (double)ph->t[i]);
                }
            }
        }
    }
    assert_true(ties <= n / 200 + 4);
    free(pk);
    free(ph);
}

/* The kernel the dispatch picked (AVX-512 on a machine that has it; ctest
 * also runs this file with RTPACK_SIMD=avx2) on every packet size, for
 * camera views from outside and inside and for bounced rays without a
 * common origin. */
static void test_packet_sizes(void **state)
{
    (void)state;
    mesh sp, so, m = sphere_and_soup(32, 64, 8000, 11, &sp, &so);
    accel a;
    accel_build(&a, &m, NULL);
    const float eyes[2][3] = {{3.5f, 2.0f, 4.0f}, {0.1f, 0.2f, 0.05f}};
    for (int e = 0; e < 2; e++) {
        rtp_ray *r = camera_rays(eyes[e], (float[3]){0, 0, 0}, e == 1 ? 120.0f : 50.0f, 64, 64);
        compare_sizes(&a, r, 64 * 64);
        uint32_t nb;
        rtp_ray *bo = bounce_rays(&a, r, 64 * 64, &nb);
        compare_sizes(&a, bo, nb);
        free(bo);
        free(r);
    }
    accel_free(&a);
    mesh_free(&m);
    mesh_free(&sp);
    mesh_free(&so);
}

/* The AVX-512 kernel itself, when this CPU has it and it was not turned
 * off: the sizes above must have run on it. */
static void test_packet_avx512(void **state)
{
    (void)state;
    const char *e = getenv("RTPACK_SIMD");
    if (strcmp(rtp_packet_simd(), "avx512") != 0) {
        if (!(e && !strcmp(e, "avx2")) && __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vl") &&
            __builtin_cpu_supports("avx512bw") && __builtin_cpu_supports("avx512dq")) {
#ifndef RTPACK_NO_SIMD
            fail_msg("the CPU has AVX-512 but packets run on %s", rtp_packet_simd());
#endif
        }
        skip();
    }
    test_packet_sizes(state);
}

/* Large packets on the BVH8 (their own kernel: ranged groups, the
 * frustum culling eight children at once, per-lane block tests or tri8 per
 * triangle): every active lane against rtp_bvh_intersect1 bit for bit (t,
 * u, v, leaf-order prim), masked lanes reported as misses at their tmax,
 * lanes past the size untouched. Runs of rays with a common origin (the
 * frustum path) and without one (per-lane tests only). */
static void wide_match(const char *what, const rtp_bvh_node *nodes, const rtp_wide *w, const float *pos,
                       const uint32_t *bidx, const rtp_ray *rays, uint32_t n, const uint32_t *sizes, size_t nsizes,
                       rtp_packet_stats *st)
{
    rtp_ray_packet *pk = aligned_alloc(64, sizeof *pk);
    rtp_packet_hits *ph = aligned_alloc(64, sizeof *ph);
    assert_non_null(pk);
    assert_non_null(ph);
    rng_state = 17;
    for (size_t si = 0; si < nsizes; si++) {
        const uint32_t ps = sizes[si];
        for (uint32_t b = 0; b + ps <= n; b += ps) {
            memset(pk, 0, sizeof *pk);
            pk->size = ps;
            for (uint32_t i = 0; i < ps; i++) {
                rtp_packet_set(pk, i, &rays[b + i]);
                if (rnd() < 0.1) pk->active[i >> 5] &= ~(1u << (i & 31));
            }
            memset(ph, 0xAB, sizeof *ph);
            uint32_t hits = rtp_wide_intersect_packet(w, pos, bidx, pk, ph, st), ref_hits = 0;
            for (uint32_t i = ps; i < RTP_PACKET_MAX; i++) assert_int_equal(ph->prim[i], 0xABABABABu);
            for (uint32_t i = 0; i < ps; i++) {
                if (!((pk->active[i >> 5] >> (i & 31)) & 1u)) {
                    assert_int_equal(ph->prim[i], RTP_NO_HIT);
#ifndef RTPACK_NO_SIMD /* as on the BVH2 (the scalar build's single rays report t = 0) */
                    assert_true(ph->t[i] == rays[b + i].tmax && ph->u[i] == 0 && ph->v[i] == 0);
#endif
                    continue;
                }
                rtp_hit h;
                ref_hits += (uint32_t)rtp_bvh_intersect1(nodes, pos, bidx, &rays[b + i], &h);
                if (h.prim != ph->prim[i] || memcmp(&h.t, &ph->t[i], 4) || memcmp(&h.u, &ph->u[i], 4) ||
                    memcmp(&h.v, &ph->v[i], 4))
                    fail_msg("%s: wide8 size %u ray %u: bvh2 prim %u t %.9g u %.9g v %.9g, packet prim %u t %.9g u %.9g v %.9g",
                             what, ps, b + i, h.prim, (double)h.t, (double)h.u, (double)h.v, ph->prim[i], (double)ph->t[i],
                             (double)ph->u[i], (double)ph->v[i]);
            }
            assert_int_equal(hits, ref_hits);
        }
    }
    free(pk);
    free(ph);
}

static void wide_packets_match(const accel *a, const rtp_ray *rays, uint32_t n, rtp_packet_stats *st)
{
    static const uint32_t sizes[] = {256, 64, 100, 24};
    wide_match("sphere and soup", a->bvh.nodes, &a->wide, a->m->pos, a->bidx, rays, n, sizes, 4, st);
}

static void test_wide_packets(void **state)
{
    (void)state;
    mesh sp, so, m = sphere_and_soup(32, 64, 8000, 23, &sp, &so);
    accel a;
    accel_build(&a, &m, NULL);
    rtp_packet_stats fr = {0}, nf = {0};
    /* pinhole views (16x16 tiles: a packet is a tile or a run of rows of
     * one) from outside, close up, and from inside over all octants */
    const float eyes[3][3] = {{3.5f, 2.0f, 4.0f}, {0.4f, 0.3f, 2.0f}, {0.1f, 0.2f, 0.05f}};
    for (int e = 0; e < 3; e++) {
        rtp_ray *r = camera_rays(eyes[e], (float[3]){0, 0, 0}, e == 2 ? 120.0f : 50.0f, 128, 128);
        wide_packets_match(&a, r, 128 * 128, &fr);
        uint32_t nb;
        rtp_ray *bo = bounce_rays(&a, r, 128 * 128, &nb); /* origins differ: no frustum */
        wide_packets_match(&a, bo, nb, &nf);
        free(bo);
        free(r);
    }
    accel_free(&a);
    mesh_free(&m);
    mesh_free(&sp);
    mesh_free(&so);
    /* A flat integer lattice, every triangle twice, seen from a common
     * integer origin through its vertices and edge midpoints: the shear is
     * exact, so edge functions are exactly zero (the double-precision
     * fallback decides, in both leaf paths) and duplicates tie exactly
     * (the smaller leaf-order index must win). */
    const uint32_t G = 24;
    mesh lat;
    mesh_alloc(&lat, (G + 1) * (G + 1), 4 * G * G);
    for (uint32_t j = 0; j <= G; j++)
        for (uint32_t i = 0; i <= G; i++) {
            float *v = lat.pos + 3 * (size_t)(j * (G + 1) + i);
            v[0] = (float)i, v[1] = (float)j, v[2] = 0;
        }
    uint32_t t = 0;
    for (int copy = 0; copy < 2; copy++)
        for (uint32_t j = 0; j < G; j++)
            for (uint32_t i = 0; i < G; i++, t += 2) {
                const uint32_t q = j * (G + 1) + i, q6[6] = {q, q + 1, q + G + 2, q, q + G + 2, q + G + 1};
                memcpy(lat.idx + 3 * (size_t)t, q6, sizeof q6);
            }
    accel_build(&a, &lat, NULL);
    const uint32_t nr = 16 * 16 * 4;
    rtp_ray *r = malloc(nr * sizeof *r);
    assert_non_null(r);
    for (uint32_t k = 0; k < nr; k++) {
        const uint32_t tile = k / 256, i = k % 16, j = (k / 16) % 16;
        const float step = 1.0f / (float)(1u << tile), x0 = tile & 1 ? 4.0f : 2.0f; /* dense steps: tri8 per triangle */
        r[k] = (rtp_ray){{12, 12, 4}, 0, {x0 + step * (float)i - 12, x0 + step * (float)j - 12, -4}, INFINITY};
    }
    rtp_packet_stats zl = {0};
    wide_packets_match(&a, r, nr, &zl);
    free(r);
    accel_free(&a);
    mesh_free(&lat);
#ifndef RTPACK_NO_SIMD
    /* the kernel ran (2x2 packets never count a frustum) on both paths */
    assert_true(fr.frustum > 0 && fr.frustum_culled > 0);
    assert_true(nf.no_frustum > 0 && nf.frustum == 0);
    assert_true(zl.frustum > 0);
#endif
}

/* The wide BVH's triangle blocks, ray by ray against the BVH2, bit for bit
 * (t, u, v, prim, occlusion): leaves of every block size and of several
 * blocks (max_leaf_size up to 40), lattice rays through shared vertices
 * and edges (edge functions exactly zero: those lanes take the scalar
 * path), every triangle twice (exact ties: the smaller index must win
 * inside one block as across blocks), and a cluster so small that the
 * float edge functions underflow to zero where the double ones do not. */
static void test_wide_blocks(void **state)
{
    (void)state;
    /* heap: one lattice triangle 20 more times (one centroid, so a leaf of
     * 20 where leaves may hold 40: a wide leaf of three blocks, 8 + 8 + 4,
     * all ties broken by the primitive index) */
    const uint32_t G = 24, lat = 2 * G * G, tiny = 64, heap = 20;
    mesh m;
    mesh_alloc(&m, (G + 1) * (G + 1) + 3 * tiny, 2 * lat + tiny + heap);
    for (uint32_t j = 0; j <= G; j++)
        for (uint32_t i = 0; i <= G; i++) {
            float *v = m.pos + 3 * (size_t)(j * (G + 1) + i);
            v[0] = (float)i, v[1] = (float)j, v[2] = (float)((i * 7 + j * 3) % 5) * 0.25f;
        }
    uint32_t t = 0;
    for (int copy = 0; copy < 2; copy++)
        for (uint32_t j = 0; j < G; j++)
            for (uint32_t i = 0; i < G; i++) {
                const uint32_t a = j * (G + 1) + i, b = a + 1, c = a + G + 1, d = c + 1;
                const uint32_t q[6] = {a, b, d, a, d, c};
                memcpy(m.idx + 3 * (size_t)t, q, sizeof q);
                t += 2;
            }
    rng_state = 5;
    const uint32_t vt = (G + 1) * (G + 1);
    for (uint32_t k = 0; k < tiny; k++, t++)
        for (int v = 0; v < 3; v++) {
            float *p = m.pos + 3 * (size_t)(vt + 3 * k + v);
            for (int a = 0; a < 3; a++) p[a] = (float)((rnd() - 0.5) * 1e-22) + (a == 2 ? -40.0f : 0.0f);
            m.idx[3 * (size_t)t + v] = vt + 3 * k + v;
        }
    for (uint32_t k = 0; k < heap; k++, t++) {
        const uint32_t a = 5 * (G + 1) + 5, q[3] = {a, a + 1, a + G + 2};
        memcpy(m.idx + 3 * (size_t)t, q, sizeof q);
    }
    assert_int_equal(t, m.nt);
    const uint32_t nr = 6000;
    rtp_ray *rays = malloc(nr * sizeof *rays);
    assert_non_null(rays);
    for (uint32_t r = 0; r < nr; r++) {
        rtp_ray *y = &rays[r];
        y->tmin = 0;
        y->tmax = INFINITY;
        const float li = (float)(r % (G + 1)), lj = (float)((r / (G + 1)) % (G + 1));
        switch (r % 4) {
        case 0: /* straight down through a lattice vertex or edge midpoint */
            y->org[0] = li + (r & 8 ? 0.5f : 0.0f), y->org[1] = lj, y->org[2] = 5;
            y->dir[0] = r & 16 ? -0.0f : 0.0f, y->dir[1] = 0, y->dir[2] = -1;
            break;
        case 1: {
            if (r & 4) { /* at a point of a diagonal edge, from anywhere: the float edge
                          * function rounds to zero where the double one does not */
                const float f = (float)rnd(), px = li + f, py = lj + f;
                y->org[0] = (float)(rnd() * G), y->org[1] = (float)(rnd() * G), y->org[2] = 3 + (float)rnd();
                y->dir[0] = px - y->org[0], y->dir[1] = py - y->org[1], y->dir[2] = (float)rnd() * 0.5f - y->org[2];
                break;
            }
            /* oblique through a lattice vertex: dyadic steps, so the origin is
             * exact and the ray passes exactly through the vertex */
            const float dx = (float)((int)(r % 5) - 2) * 0.125f, dy = (float)((int)(r % 3) - 1) * 0.25f;
            const float h = 4.0f;
            y->org[0] = li - dx * h, y->org[1] = lj - dy * h, y->org[2] = h;
            y->dir[0] = dx, y->dir[1] = dy, y->dir[2] = -1;
            break;
        }
        case 2: /* at the tiny cluster; a finite tmax, as a triangle this
                 * degenerate under the shear computes t = inf (det
                 * underflows), a "hit" at infinity that lies in no box, so
                 * whether it is found depends on which boxes a tree
                 * happens to enter */
            y->tmax = 100;
            y->org[0] = (float)((rnd() - 0.5) * 1e-22), y->org[1] = (float)((rnd() - 0.5) * 1e-22), y->org[2] = -45;
            y->dir[0] = (float)((rnd() - 0.5) * 1e-23), y->dir[1] = (float)((rnd() - 0.5) * 1e-23), y->dir[2] = 1;
            break;
        default: /* anywhere, some starting inside the terrain's slab */
            y->org[0] = (float)(rnd() * G), y->org[1] = (float)(rnd() * G), y->org[2] = (float)(rnd() * 3 - 0.5);
            y->dir[0] = (float)(rnd() - 0.5), y->dir[1] = (float)(rnd() - 0.5), y->dir[2] = (float)(rnd() - 0.5);
            y->tmin = (float)(rnd() * 0.1);
            break;
        }
    }
    const uint32_t leaf[4] = {1, 4, 13, 40};
    for (int li = 0; li < 4; li++) {
        rtp_build_options opt = {RTP_BUILDER_SAH, leaf[li], 1};
        rtp_bvh bvh;
        rtp_error err = {0};
        assert_int_equal(rtp_bvh_build(m.pos, m.nv, m.idx, m.nt, &opt, &bvh, &err), RTP_OK);
        uint32_t *bidx = accel_permute(&m, bvh.prim_order);
        rtp_wide w;
        assert_int_equal(rtp_wide_build(bvh.nodes, bvh.node_count, m.pos, bidx, &w, &err), RTP_OK);
        rtp_status st = rtp_wide_check(&w, m.pos, m.nv, bidx, m.nt, &err);
        if (st) fprintf(stderr, "%s\n", err.message);
        assert_int_equal(st, RTP_OK);
        uint64_t hits = 0;
        for (uint32_t r = 0; r < nr; r++) {
            rtp_hit h, g;
            const int hb = rtp_bvh_intersect1(bvh.nodes, m.pos, bidx, &rays[r], &h);
            const int hw = rtp_wide_intersect1(&w, &rays[r], &g);
            if (hb != hw || h.prim != g.prim || memcmp(&h.t, &g.t, 4) || memcmp(&h.u, &g.u, 4) || memcmp(&h.v, &g.v, 4))
                fail_msg("leaf %u ray %u: bvh2 %d prim %u t %.9g u %.9g v %.9g, wide %d prim %u t %.9g u %.9g v %.9g",
                         leaf[li], r, hb, h.prim, (double)h.t, (double)h.u, (double)h.v, hw, g.prim, (double)g.t,
                         (double)g.u, (double)g.v);
            assert_int_equal(rtp_wide_occluded1(&w, &rays[r]), rtp_bvh_occluded1(bvh.nodes, m.pos, bidx, &rays[r]));
            hits += (uint64_t)hb;
        }
        assert_true(hits > nr / 2);
        /* the leaves of several blocks exist where leaves may be large */
        uint32_t most = 0;
        for (uint32_t n = 0; n < w.node_count; n++)
            for (int j = 0; j < w.nodes[n].nchild; j++) most = w.nodes[n].count[j] > most ? w.nodes[n].count[j] : most;
        if (leaf[li] >= heap) assert_true(most > RTP_WIDE_BLOCK);
        /* packets of every kernel on the same rays, bit for bit */
        static const uint32_t psz[] = {256, 64, 100, 13, 4};
        char what[32];
        snprintf(what, sizeof what, "leaf %u", leaf[li]);
        wide_match(what, bvh.nodes, &w, m.pos, bidx, rays, nr, psz, 5, NULL);
        /* a copy that disagrees with the mesh must be caught */
        w.tris[9 * (size_t)(m.nt / 2) + 1] += 1.0f;
        assert_int_equal(rtp_wide_check(&w, m.pos, m.nv, bidx, m.nt, &err), RTP_ERR_INVALID);
        rtp_wide_free(&w);
        rtp_bvh_free(&bvh);
        free(bidx);
    }
    free(rays);
    mesh_free(&m);
}

/* BVH2 leaf counts the BVH8 cannot hold (a byte per leaf child): the
 * collapse used to truncate them, so a leaf of 256 became an inner child
 * pointing at node 0 (traversal looped forever; at the end of the array it
 * read past it) and a leaf of 12,160 became 128 triangles (the rest of the
 * object vanished). Reader and validator refuse such leaves; trees made at
 * run time reach rtp_wide_build directly, which must refuse them too. */
static void test_wide_leaf_counts(void **state)
{
    (void)state;
    mesh m = tm_closed_sphere(96, 64, 1.0, (double[3]){0, 0, 0}); /* 12,160 triangles */
    assert_int_equal(m.nt, 12160);
    float lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (uint32_t v = 0; v < m.nv; v++)
        for (int k = 0; k < 3; k++) {
            lo[k] = fminf(lo[k], m.pos[3 * v + k]);
            hi[k] = fmaxf(hi[k], m.pos[3 * v + k]);
        }
    /* Trees by hand: one leaf, or an inner root over two leaves (counts
     * a, b); every box the whole mesh's. */
    static const struct {
        uint32_t a, b; /* b == 0: the root is the leaf */
        rtp_status want;
    } cases[] = {
        {256, 0, RTP_ERR_INVALID},   {12160, 0, RTP_ERR_INVALID}, {1, 256, RTP_ERR_INVALID},
        {256, 1, RTP_ERR_INVALID},   {9000, 3160, RTP_ERR_INVALID}, {255, 200, RTP_OK}, {255, 0, RTP_OK},
    };
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        rtp_bvh_node n[3];
        memset(n, 0, sizeof n);
        for (int i = 0; i < 3; i++) memcpy(n[i].bmin, lo, 12), memcpy(n[i].bmax, hi, 12);
        uint32_t nn = 1, nt = cases[c].a;
        if (cases[c].b) {
            n[0].offset = 2;
            n[1].offset = 0, n[1].count = (uint16_t)cases[c].a;
            n[2].offset = cases[c].a, n[2].count = (uint16_t)cases[c].b;
            nn = 3, nt += cases[c].b;
        } else {
            n[0].count = (uint16_t)cases[c].a;
        }
        rtp_error err = {0};
        /* the shared layout validator agrees */
        assert_int_equal(rtp_bvh_check_nodes(n, nn, nt, &err), cases[c].want);
        err.code = RTP_OK;
        rtp_wide w;
        rtp_status st = rtp_wide_build(n, nn, m.pos, m.idx, &w, &err);
        if (st != cases[c].want) fprintf(stderr, "leaves %u + %u: %s\n", cases[c].a, cases[c].b, err.message);
        assert_int_equal(st, cases[c].want);
        if (st) {
            assert_null(w.nodes);
            continue;
        }
        assert_int_equal(rtp_wide_check(&w, m.pos, m.nv, m.idx, nt, &err), RTP_OK);
        for (int r = 0; r < 64; r++) { /* rays at the sphere: the BVH2's answers */
            const double th = M_PI * rnd(), ph = 2 * M_PI * rnd();
            rtp_ray y = {{(float)(3 * sin(th) * cos(ph)), (float)(3 * sin(th) * sin(ph)), (float)(3 * cos(th))},
                         0,
                         {0, 0, 0},
                         INFINITY};
            for (int k = 0; k < 3; k++) y.dir[k] = -y.org[k] + (float)(0.2 * (rnd() - 0.5));
            rtp_hit h, g;
            const int hb = rtp_bvh_intersect1(n, m.pos, m.idx, &y, &h), hw = rtp_wide_intersect1(&w, &y, &g);
            assert_int_equal(hb, hw);
            assert_int_equal(h.prim, g.prim);
        }
        rtp_wide_free(&w);
    }
    mesh_free(&m);
}

/* A BVH2 made at run time reaches rtp_wide_build unchecked: a child box that
 * is not finite is refused (it used to be converted to an integer: garbage
 * boxes, undefined behaviour), and nothing is returned. */
static void test_wide_non_finite_boxes(void **state)
{
    (void)state;
    mesh m = tm_closed_sphere(96, 64, 1.0, (double[3]){0, 0, 0});
    const float bad[3] = {NAN, INFINITY, -INFINITY};
    for (int b = 0; b < 3; b++)
        for (int node = 1; node < 3; node++) {
            rtp_bvh_node n[3];
            memset(n, 0, sizeof n);
            for (int i = 0; i < 3; i++)
                for (int k = 0; k < 3; k++) n[i].bmin[k] = -1.0f, n[i].bmax[k] = 1.0f;
            n[0].offset = 2;
            n[1].offset = 0, n[1].count = 255;
            n[2].offset = 255, n[2].count = 200;
            if (b == 2) n[node].bmin[node] = bad[b];
            else n[node].bmax[node] = bad[b];
            rtp_wide w;
            rtp_error err = {0};
            assert_int_equal(rtp_wide_build(n, 3, m.pos, m.idx, &w, &err), RTP_ERR_INVALID);
            assert_string_equal(err.message, "wide BVH: cannot quantize a box that is not finite");
            assert_null(w.nodes);
        }
    mesh_free(&m);
}

/* With denormals-are-zero (callers of Embree are told to set it) the
 * reciprocal of a huge direction reads as 0, every slab product is NaN and
 * the slab test keeps its interval: an unused BVH8 slot (an empty box) then
 * "hit" and pushed the root again, forever. Every traversal must end, and
 * agree, on such rays. */
static void test_wide_daz(void **state)
{
    (void)state;
    const float pos[] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 5, 5, 5, 6, 5, 5, 5, 6, 5, -5, -5, -5, -4, -5, -5, -5, -4, -5};
    const uint32_t idx[] = {0, 1, 2, 3, 4, 5, 6, 7, 8};
    rtp_build_options opt = {RTP_BUILDER_SAH, 1, 1};
    rtp_bvh bvh;
    rtp_error err = {0};
    assert_int_equal(rtp_bvh_build(pos, 9, idx, 3, &opt, &bvh, &err), RTP_OK);
    uint32_t bidx[9];
    for (uint32_t i = 0; i < 3; i++) memcpy(bidx + 3 * i, idx + 3 * bvh.prim_order[i], 12);
    rtp_wide w;
    assert_int_equal(rtp_wide_build(bvh.nodes, bvh.node_count, pos, bidx, &w, &err), RTP_OK);
    assert_true(w.nodes[0].nchild < RTP_WIDE_WIDTH); /* unused slots exist */
    rtp_ray_packet *pk = aligned_alloc(64, sizeof *pk);
    rtp_packet_hits *ph = aligned_alloc(64, sizeof *ph);
    assert_non_null(pk);
    assert_non_null(ph);
    const rtp_ray rays[3] = {
        {{-3e38f, -3e38f, -3e38f}, 0, {1e38f, 1e38f, 1e38f}, INFINITY},
        {{0.2f, 0.2f, 3e38f}, 0, {2e38f, 3e38f, -3e38f}, INFINITY},
        {{0.25f, 0.25f, 1}, 0, {0, 0, -1}, INFINITY},
    };
    const unsigned csr = _mm_getcsr();
    _mm_setcsr(csr | 0x8040u); /* FTZ | DAZ */
    for (int r = 0; r < 3; r++) {
        rtp_hit h, g;
        const int hb = rtp_bvh_intersect1(bvh.nodes, pos, bidx, &rays[r], &h);
        assert_int_equal(rtp_wide_intersect1(&w, &rays[r], &g), hb);
        assert_int_equal(g.prim, h.prim);
        assert_int_equal(rtp_wide_occluded1(&w, &rays[r]), rtp_bvh_occluded1(bvh.nodes, pos, bidx, &rays[r]));
        for (uint32_t size = 4; size <= 64; size += 60) {
            memset(pk, 0, sizeof *pk);
            pk->size = size;
            for (uint32_t i = 0; i < size; i++) rtp_packet_set(pk, i, &rays[r]);
            rtp_wide_intersect_packet(&w, pos, bidx, pk, ph, NULL);
            for (uint32_t i = 0; i < size; i++) assert_int_equal(ph->prim[i], h.prim);
        }
    }
    _mm_setcsr(csr);
    free(pk);
    free(ph);
    rtp_wide_free(&w);
    rtp_bvh_free(&bvh);
}

/* The collapse runs in parallel over subtrees on large trees (a BVH2 of
 * 2^18 nodes or more): its output must be the same bytes at any thread count
 * and pass the checker; out-of-range child offsets anywhere in the BVH2 are
 * refused without reading out of bounds. */
static void test_wide_threads(void **state)
{
    (void)state;
    mesh m = soup(300000, -1, 2, 0.01, 11);
    rtp_error err = {0};
    rtp_bvh bvh;
    assert_int_equal(rtp_bvh_build(m.pos, m.nv, m.idx, m.nt, NULL, &bvh, &err), RTP_OK);
    assert_true(bvh.node_count >= 1u << 18);
    uint32_t *bidx = accel_permute(&m, bvh.prim_order);
    const int saved = omp_get_max_threads();
    rtp_wide ref = {0};
    for (int t = 1; t <= 4; t++) {
        omp_set_num_threads(t);
        rtp_wide w;
        assert_int_equal(rtp_wide_build(bvh.nodes, bvh.node_count, m.pos, bidx, &w, &err), RTP_OK);
        if (t == 1) {
            assert_int_equal(rtp_wide_check(&w, m.pos, m.nv, bidx, m.nt, &err), RTP_OK);
            ref = w;
            continue;
        }
        assert_int_equal(w.node_count, ref.node_count);
        assert_int_equal(w.tri_count, ref.tri_count);
        assert_memory_equal(w.nodes, ref.nodes, (size_t)w.node_count * sizeof *w.nodes);
        assert_memory_equal(w.fnodes, ref.fnodes, (size_t)w.node_count * sizeof *w.fnodes);
        assert_memory_equal(w.tris, ref.tris, (size_t)w.tri_count * 9 * sizeof(float));
        rtp_wide_free(&w);
    }
    rtp_wide_free(&ref);
    /* Broken child offsets: near the root (the serial top), in the middle
     * and near the end (inside the parallel subtrees). */
    rtp_bvh_node *copy = malloc((size_t)bvh.node_count * sizeof *copy);
    assert_non_null(copy);
    const uint32_t at[] = {0, 1, bvh.node_count / 3, bvh.node_count / 2, bvh.node_count - 40};
    const uint32_t bad[] = {0, 1, 2, UINT32_MAX};
    for (size_t i = 0; i < sizeof at / sizeof *at; i++) {
        uint32_t n = at[i];
        while (bvh.nodes[n].count) n++; /* the next inner node */
        for (size_t j = 0; j < sizeof bad / sizeof *bad; j++) {
            memcpy(copy, bvh.nodes, (size_t)bvh.node_count * sizeof *copy);
            copy[n].offset = bad[j] == 2 ? n + 1 : bad[j] == UINT32_MAX ? bvh.node_count : bad[j];
            omp_set_num_threads(2);
            rtp_wide w;
            assert_int_equal(rtp_wide_build(copy, bvh.node_count, m.pos, bidx, &w, &err), RTP_ERR_INVALID);
            assert_null(w.nodes);
        }
    }
    omp_set_num_threads(saved);
    free(copy);
    free(bidx);
    rtp_bvh_free(&bvh);
    mesh_free(&m);
}

/* F06 (issue 17): normals of huge or degenerate triangles (+-3e38
 * geometry: the cross product overflows, NaN after normalising) reach the
 * origin offset; no undefined conversion (UBSan), and the point stays put
 * or moves a finite step. A unit normal moves it as before. */
static void test_offset_hostile_normals(void **state)
{
    (void)state;
    const float nan = NAN, inf = INFINITY;
    const float pts[4][3] = {{3e38f, -3e38f, 1}, {FLT_MAX, -FLT_MAX, 0.01f}, {1, 2, 3}, {0, 0, 0}};
    const float nrm[5][3] = {{nan, nan, nan}, {inf, -inf, 0}, {1e30f, -1e30f, 3e38f}, {0, 0, 0}, {0, 1, 0}};
    for (int i = 0; i < 4; i++)
        for (int j = 0; j < 5; j++) {
            float o[3];
            rtp_offset_ray_origin(pts[i], nrm[j], o);
            for (int k = 0; k < 3; k++) assert_true(isfinite(o[k]));
            if (j == 0)
                for (int k = 0; k < 3; k++) assert_true(o[k] == pts[i][k]);
        }
    float o[3];
    rtp_offset_ray_origin(pts[2], nrm[4], o);
    assert_true(o[1] > pts[2][1] && o[0] == pts[2][0]);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_equal_modes),   cmocka_unit_test(test_no_cracks),
        cmocka_unit_test(test_axis_parallel), cmocka_unit_test(test_refused),
        cmocka_unit_test(test_self_intersection), cmocka_unit_test(test_deep_tree),
        cmocka_unit_test(test_packet_sizes), cmocka_unit_test(test_packet_avx512),
        cmocka_unit_test(test_wide_blocks), cmocka_unit_test(test_wide_packets),
        cmocka_unit_test(test_wide_daz), cmocka_unit_test(test_wide_threads),
        cmocka_unit_test(test_wide_leaf_counts),
        cmocka_unit_test(test_wide_non_finite_boxes),
        cmocka_unit_test(test_offset_hostile_normals),
    };
    /* RTP_TEST_FILTER=test_packet_sizes (a cmocka pattern) runs a subset */
    if (getenv("RTP_TEST_FILTER")) cmocka_set_test_filter(getenv("RTP_TEST_FILTER"));
    return cmocka_run_group_tests(tests, NULL, NULL);
}
