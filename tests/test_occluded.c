/* test_occluded.c - every any-hit path (single rays and packets on the
 * BVH2, the BVH8 and the skd; the 2x2, 8- and 16-ray group and large
 * kernels; AVX-512 and AVX2, ctest running this file a second time with
 * RTPACK_SIMD=avx2) against a brute-force reference on incoherent rays,
 * and the BVH8 secondary (incoherent) closest-hit packets against
 * rtp_bvh_intersect1 bit for bit.
 *
 * The convention under test (rtp_accel.h): a ray is occluded iff some
 * triangle's watertight test gives t with tmin <= t <= tmax (both ends
 * closed, as the closest-hit kernels accept hits); a ray refused by
 * rtp_ray_valid is not occluded. The reference runs the public watertight
 * test, rtp_intersect_triangle, on every triangle of the mesh: no
 * hierarchy, no culling. Hard cases: rays through shared vertices and
 * edge midpoints of closed meshes, rays along edges (in the triangles'
 * plane), axis-parallel rays with +-0 components onto lattice edges, rays
 * from vertices, tmin and tmax exactly at a hit and one float either side,
 * zero-area and needle triangles, refused rays. */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include "testmesh.h"
#include "testaccel.h"
#include "testutil.h"

#include "rtp_accel.h"
#include "rtp_import.h"
#include "rtp_skd.h"
#include "rtp_wide.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static uint64_t rng = 1;
static double rnd(void)
{
    rng = rng * 6364136223846793005ull + 1442695040888963407ull;
    return (double)(rng >> 11) * (1.0 / 9007199254740992.0);
}

/* ------------------------------------------------------------ reference */

/* Brute force: is there a triangle whose watertight t lies in [tmin, tmax]?
 * rtp_intersect_triangle accepts t < hit.t, so hit.t starts one float
 * above tmax (t <= tmax exactly; with tmax = inf, t = inf is not a hit,
 * which no mesh here can produce). *closest gets the least such t. */
static int brute(const tm_mesh *m, const rtp_ray *r, float *closest)
{
    *closest = INFINITY;
    if (!rtp_ray_valid(r)) return 0;
    rtp_hit h = {nextafterf(r->tmax, INFINITY), 0, 0, 0};
    int got = 0;
    for (uint32_t i = 0; i < m->nt; i++) {
        const uint32_t *t = m->idx + 3 * (size_t)i;
        got |= rtp_intersect_triangle(r, m->pos + 3 * (size_t)t[0], m->pos + 3 * (size_t)t[1], m->pos + 3 * (size_t)t[2], &h);
    }
    *closest = h.t;
    return got;
}

/* ----------------------------------------------------------------- rays */

typedef struct rayset {
    rtp_ray *r;
    uint32_t n, cap;
} rayset;

static void push(rayset *s, rtp_ray r)
{
    if (s->n == s->cap) {
        s->cap = s->cap ? 2 * s->cap : 1024;
        s->r = realloc(s->r, s->cap * sizeof *s->r);
        assert_non_null(s->r);
    }
    s->r[s->n++] = r;
}

static void box_of(const tm_mesh *m, float lo[3], float hi[3])
{
    for (int k = 0; k < 3; k++) lo[k] = INFINITY, hi[k] = -INFINITY;
    for (uint32_t i = 0; i < m->nv; i++)
        for (int k = 0; k < 3; k++) {
            const float x = m->pos[3 * (size_t)i + k];
            lo[k] = x < lo[k] ? x : lo[k], hi[k] = x > hi[k] ? x : hi[k];
        }
}

static void unit_dir(float d[3])
{
    for (;;) {
        double x = 2 * rnd() - 1, y = 2 * rnd() - 1, z = 2 * rnd() - 1, l = x * x + y * y + z * z;
        if (l > 1e-6 && l <= 1) {
            l = sqrt(l);
            d[0] = (float)(x / l), d[1] = (float)(y / l), d[2] = (float)(z / l);
            return;
        }
    }
}

/* A random tmax: unlimited, a fraction of the box, or short. */
static float random_tmax(float diag)
{
    const double u = rnd();
    return u < 0.4 ? INFINITY : u < 0.8 ? (float)(rnd() * diag) : (float)(rnd() * 0.05 * diag);
}

/* Rays with no coherence: random origins in and around the box, random
 * directions (a third of them with a zero component, signed), random
 * [tmin, tmax]. */
static void random_rays(const tm_mesh *m, uint32_t n, rayset *s)
{
    float lo[3], hi[3];
    box_of(m, lo, hi);
    const float diag = sqrtf((hi[0] - lo[0]) * (hi[0] - lo[0]) + (hi[1] - lo[1]) * (hi[1] - lo[1]) +
                             (hi[2] - lo[2]) * (hi[2] - lo[2]));
    for (uint32_t i = 0; i < n; i++) {
        rtp_ray r;
        for (int k = 0; k < 3; k++) r.org[k] = lo[k] + (float)((rnd() * 1.4 - 0.2) * (hi[k] - lo[k]));
        unit_dir(r.dir);
        if (rnd() < 0.33) r.dir[(int)(rnd() * 3)] = rnd() < 0.5 ? 0.0f : -0.0f;
        r.tmin = rnd() < 0.7 ? 0.0f : (float)(rnd() * 0.1 * diag);
        r.tmax = random_tmax(diag);
        if (r.tmax < r.tmin) r.tmax = r.tmin + (float)(rnd() * diag);
        push(s, r);
    }
}

static const float *vtx(const tm_mesh *m, uint32_t tri, int v) { return m->pos + 3 * (size_t)m->idx[3 * (size_t)tri + v]; }

/* Rays aimed exactly at vertices and edge midpoints (t = 1 at the target),
 * along edges (in the triangle's plane) and out of vertices, from random
 * origins outside; the stress of the watertight test's edge rules. */
static void hard_rays(const tm_mesh *m, uint32_t n, rayset *s)
{
    float lo[3], hi[3];
    box_of(m, lo, hi);
    for (uint32_t i = 0; i < n; i++) {
        const uint32_t tri = (uint32_t)(rnd() * m->nt) % m->nt;
        const int v = (int)(rnd() * 3) % 3;
        const float *a = vtx(m, tri, v), *b = vtx(m, tri, (v + 1) % 3);
        rtp_ray r;
        float target[3];
        const int kind = (int)(rnd() * 4) % 4;
        for (int k = 0; k < 3; k++) target[k] = kind == 1 ? 0.5f * (a[k] + b[k]) : a[k];
        if (kind <= 1) { /* at a vertex / an edge midpoint from outside */
            for (int k = 0; k < 3; k++) r.org[k] = lo[k] + (float)((rnd() * 3 - 1) * (hi[k] - lo[k]));
            for (int k = 0; k < 3; k++) r.dir[k] = target[k] - r.org[k];
        } else if (kind == 2) { /* along the edge a -> b, from a little before a */
            for (int k = 0; k < 3; k++) r.dir[k] = b[k] - a[k], r.org[k] = a[k] - 0.25f * r.dir[k];
        } else { /* out of a vertex, random direction */
            memcpy(r.org, a, 12);
            unit_dir(r.dir);
        }
        r.tmin = 0;
        r.tmax = rnd() < 0.5 ? INFINITY : (float)(0.5 + rnd());
        if (!(r.dir[0] != 0 || r.dir[1] != 0 || r.dir[2] != 0)) continue; /* a degenerate edge */
        push(s, r);
    }
}

/* Axis-parallel rays (the two other components +0 or -0) through the
 * lattice points of the closed cube: exactly onto its edges and vertices. */
static void lattice_rays(uint32_t lattice_n, rayset *s)
{
    for (uint32_t i = 0; i <= lattice_n; i++)
        for (uint32_t j = 0; j <= lattice_n; j++)
            for (int axis = 0; axis < 3; axis++) {
                rtp_ray r;
                const float u = -1.0f + 2.0f * (float)i / (float)lattice_n, w = -1.0f + 2.0f * (float)j / (float)lattice_n;
                r.org[axis] = (i + j) % 2 ? -3.0f : 3.0f;
                r.org[(axis + 1) % 3] = u, r.org[(axis + 2) % 3] = w;
                r.dir[0] = (i & 1) ? -0.0f : 0.0f, r.dir[1] = (j & 1) ? -0.0f : 0.0f, r.dir[2] = (i & 2) ? -0.0f : 0.0f;
                r.dir[axis] = r.org[axis] > 0 ? -1.0f : 1.0f;
                r.tmin = 0;
                r.tmax = (i + j) % 3 == 0 ? 2.0f : INFINITY; /* 2.0: exactly at the near face */
                push(s, r);
            }
}

/* Ambient-occlusion style: from points on triangles (moved off with
 * rtp_offset_ray_origin), cosine-ish directions about the normal. */
static void surface_rays(const tm_mesh *m, uint32_t n, rayset *s)
{
    float lo[3], hi[3];
    box_of(m, lo, hi);
    const float diag = sqrtf((hi[0] - lo[0]) * (hi[0] - lo[0]) + (hi[1] - lo[1]) * (hi[1] - lo[1]) +
                             (hi[2] - lo[2]) * (hi[2] - lo[2]));
    for (uint32_t i = 0; i < n; i++) {
        const uint32_t tri = (uint32_t)(rnd() * m->nt) % m->nt;
        const float *a = vtx(m, tri, 0), *b = vtx(m, tri, 1), *c = vtx(m, tri, 2);
        const float e1[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]}, e2[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
        float nn[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]};
        const float l = sqrtf(nn[0] * nn[0] + nn[1] * nn[1] + nn[2] * nn[2]);
        if (!(l > 0)) continue;
        for (int k = 0; k < 3; k++) nn[k] /= l;
        if (rnd() < 0.5)
            for (int k = 0; k < 3; k++) nn[k] = -nn[k];
        double u = rnd(), v = rnd();
        if (u + v > 1) u = 1 - u, v = 1 - v;
        float p[3];
        for (int k = 0; k < 3; k++) p[k] = (float)(a[k] + u * e1[k] + v * e2[k]);
        rtp_ray r;
        rtp_offset_ray_origin(p, nn, r.org);
        unit_dir(r.dir);
        float dn = r.dir[0] * nn[0] + r.dir[1] * nn[1] + r.dir[2] * nn[2];
        for (int k = 0; k < 3; k++) r.dir[k] += (dn < 0 ? -2 * dn : 0) * nn[k] + 0.3f * nn[k];
        r.tmin = 0;
        r.tmax = random_tmax(diag);
        push(s, r);
    }
}

/* For every ray that hits, copies with the interval's ends exactly at the
 * closest hit and one float either side. */
static void boundary_rays(const tm_mesh *m, rayset *s)
{
    const uint32_t n = s->n;
    for (uint32_t i = 0; i < n; i++) {
        const rtp_ray r = s->r[i];
        float t;
        if (!brute(m, &r, &t) || !(t > 0)) continue;
        rtp_ray q = r;
        q.tmax = t; /* tmax exactly at the hit: occluded */
        push(s, q);
        q.tmax = nextafterf(t, 0); /* just before it */
        push(s, q);
        q = r;
        q.tmin = t, q.tmax = t; /* a zero-length interval at the hit */
        push(s, q);
        q.tmin = nextafterf(t, INFINITY), q.tmax = INFINITY; /* from just after it */
        push(s, q);
    }
}

/* Refused rays: never occluded, nothing read. */
static void refused_rays(rayset *s)
{
    const rtp_ray bad[] = {
        {{NAN, 0, 0}, 0, {1, 0, 0}, INFINITY},    {{0, 0, 0}, 0, {0, 0, 0}, INFINITY},
        {{0, 0, 0}, 0, {-0.0f, 0, -0.0f}, 1.0f},  {{0, 0, 0}, 1.0f, {1, 0, 0}, 0.5f},
        {{0, 0, 0}, -1.0f, {1, 0, 0}, INFINITY}, {{0, 0, 0}, 0, {INFINITY, 0, 0}, INFINITY},
        {{0, 0, 0}, 0, {1, 0, 0}, NAN},           {{0, INFINITY, 0}, 0, {0, 1, 0}, INFINITY},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) push(s, bad[i]);
}

/* --------------------------------------------------------------- checks */

static void shuffle(rayset *s)
{
    for (uint32_t i = s->n; i > 1; i--) {
        const uint32_t j = (uint32_t)(rnd() * i) % i;
        const rtp_ray t = s->r[i - 1];
        s->r[i - 1] = s->r[j], s->r[j] = t;
    }
}

/* Single rays: the three structures against the reference, and the
 * closest-hit kernel's "hit or not" (the same convention). */
static void check_single(const accel *a, const rtp_ray *r, const uint8_t *ref, uint32_t n, const char *what)
{
    for (uint32_t i = 0; i < n; i++) {
        rtp_hit h;
        const int bvh = rtp_bvh_occluded1(a->bvh.nodes, a->m->pos, a->bidx, &r[i]);
        const int wide = rtp_wide_occluded1(&a->wide, &r[i]);
        const int skd = rtp_skd_occluded1(a->skd.nodes, a->skd.bmin, a->skd.bmax, a->m->pos, a->sidx, &r[i]);
        const int closest = rtp_bvh_intersect1(a->bvh.nodes, a->m->pos, a->bidx, &r[i], &h);
        if (bvh != ref[i] || wide != ref[i] || skd != ref[i] || closest != ref[i])
            fail_msg("%s ray %u (org %.9g %.9g %.9g dir %.9g %.9g %.9g [%.9g, %.9g]): reference %d, bvh2 %d wide8 %d skd %d "
                     "closest hit %d",
                     what, i, (double)r[i].org[0], (double)r[i].org[1], (double)r[i].org[2], (double)r[i].dir[0],
                     (double)r[i].dir[1], (double)r[i].dir[2], (double)r[i].tmin, (double)r[i].tmax, ref[i], bvh, wide, skd,
                     closest);
    }
}

/* Packets of every size class over consecutive rays, about a tenth of the
 * lanes masked off: the BVH2 and BVH8 any-hit packets against the
 * reference bit by bit, every occlusion word written (lanes past the size
 * and inactive lanes 0), the count returned; and the BVH8 secondary
 * closest hits against rtp_bvh_intersect1 bit for bit (t, u, v, leaf-order
 * primitive), inactive lanes RTP_NO_HIT at their tmax, lanes past the size
 * untouched. */
static void check_packets(const accel *a, const rtp_ray *r, const uint8_t *ref, uint32_t n, const char *what)
{
    static const uint32_t sizes[] = {1, 3, 4, 5, 8, 12, 16, 17, 24, 32, 40, 64, 100, 136, 256};
    rtp_ray_packet *pk = aligned_alloc(64, sizeof *pk);
    rtp_packet_hits *ph = aligned_alloc(64, sizeof *ph);
    assert_non_null(pk);
    assert_non_null(ph);
    rtp_packet_stats st;
    memset(&st, 0, sizeof st);
    for (size_t si = 0; si < sizeof sizes / sizeof sizes[0]; si++) {
        const uint32_t ps = sizes[si];
        for (uint32_t b = 0; b < n; b += ps) {
            memset(pk, 0, sizeof *pk);
            pk->size = ps;
            for (uint32_t i = 0; i < ps; i++) {
                /* past the end of the rays: a wild, inactive lane */
                const rtp_ray x = b + i < n ? r[b + i] : (rtp_ray){{NAN, 1e30f, 0}, 0, {0, 0, 0}, -1};
                rtp_packet_set(pk, i, &x);
                if (b + i >= n || rnd() < 0.1) pk->active[i >> 5] &= ~(1u << (i & 31));
            }
            for (int structure = 0; structure < 2; structure++) {
                uint32_t occ[RTP_PACKET_MAX / 32];
                memset(occ, 0xAB, sizeof occ);
                const uint32_t cnt = structure ? rtp_wide_occluded_packet(&a->wide, pk, occ, &st)
                                               : rtp_bvh_occluded_packet(a->bvh.nodes, a->m->pos, a->bidx, pk, occ, &st);
                uint32_t expect = 0;
                for (uint32_t i = 0; i < RTP_PACKET_MAX; i++) {
                    const int on = i < ps && ((pk->active[i >> 5] >> (i & 31)) & 1u);
                    const int want = on ? ref[b + i] : 0, got = (occ[i >> 5] >> (i & 31)) & 1u;
                    expect += (uint32_t)want;
                    if (got != want)
                        fail_msg("%s: %s occluded packet of %u (%s) ray %u: reference %d, packet %d", what,
                                 structure ? "wide8" : "bvh2", ps, rtp_packet_simd(), b + i, want, got);
                }
                assert_int_equal(cnt, expect);
            }
            memset(ph, 0xAB, sizeof *ph);
            rtp_wide_intersect_secondary(&a->wide, pk, ph, &st);
            for (uint32_t i = ps; i < RTP_PACKET_MAX; i++) assert_int_equal(ph->prim[i], 0xABABABABu);
            for (uint32_t i = 0; i < ps; i++) {
                if (!((pk->active[i >> 5] >> (i & 31)) & 1u)) {
                    assert_int_equal(ph->prim[i], RTP_NO_HIT);
                    continue;
                }
                rtp_hit h;
                rtp_bvh_intersect1(a->bvh.nodes, a->m->pos, a->bidx, &r[b + i], &h);
                if (h.prim != ph->prim[i] || memcmp(&h.t, &ph->t[i], 4) || memcmp(&h.u, &ph->u[i], 4) ||
                    memcmp(&h.v, &ph->v[i], 4))
                    fail_msg("%s: wide8 secondary packet of %u ray %u: bvh2 prim %u t %.9g, packet prim %u t %.9g", what, ps,
                             b + i, h.prim, (double)h.t, ph->prim[i], (double)ph->t[i]);
            }
        }
    }
    assert_true(st.packets > 0);
    free(pk);
    free(ph);
}

/* Every check on one mesh and its ray sets, with two BVH2 builds (SAH
 * default leaves, LBVH one-triangle leaves) and SAH leaves of up to 16
 * (BVH8 leaves of several blocks). */
static void check_mesh(const tm_mesh *m, const char *what, uint32_t nrand, uint32_t lattice_n)
{
    rayset s = {0};
    random_rays(m, nrand, &s);
    hard_rays(m, nrand / 2, &s);
    surface_rays(m, nrand / 2, &s);
    if (lattice_n) lattice_rays(lattice_n, &s);
    boundary_rays(m, &s);
    refused_rays(&s);
    shuffle(&s); /* neighbouring rays share nothing, as in a secondary packet */
    uint8_t *ref = malloc(s.n);
    assert_non_null(ref);
    uint32_t occluded = 0;
    for (uint32_t i = 0; i < s.n; i++) {
        float t;
        ref[i] = (uint8_t)brute(m, &s.r[i], &t);
        occluded += ref[i];
    }
    /* Both answers must be well represented for the test to mean anything. */
    assert_true(occluded > s.n / 10 && occluded < s.n - s.n / 10);
    const struct { rtp_builder b; uint32_t leaf; } builds[] = {{RTP_BUILDER_SAH, 0}, {RTP_BUILDER_LBVH, 0}, {RTP_BUILDER_SAH, 16}};
    for (size_t k = 0; k < sizeof builds / sizeof builds[0]; k++) {
        accel a;
        const rtp_build_options opt = {builds[k].b, builds[k].leaf, 0};
        accel_build(&a, m, &opt);
        char name[96];
        snprintf(name, sizeof name, "%s (%s, leaves %u)", what, builds[k].b == RTP_BUILDER_SAH ? "sah" : "lbvh", builds[k].leaf);
        check_single(&a, s.r, ref, s.n, name);
        check_packets(&a, s.r, ref, s.n, name);
        accel_free(&a);
    }
    free(ref);
    free(s.r);
}

static void test_closed_cube(void **state)
{
    (void)state;
    rng = 11;
    tm_mesh m = tm_closed_cube(6);
    check_mesh(&m, "closed cube", 1500, 6);
    tm_mesh_free(&m);
}

static void test_closed_sphere(void **state)
{
    (void)state;
    rng = 12;
    tm_mesh m = tm_closed_sphere(24, 48, 1.0, (double[3]){0.25, -0.5, 0.125});
    check_mesh(&m, "closed sphere", 1500, 0);
    tm_mesh_free(&m);
}

/* A UV sphere whose pole rows are zero-area triangles, a soup, and
 * degenerate and needle triangles, in one mesh. */
static void test_soup_degenerate(void **state)
{
    (void)state;
    rng = 13;
    tm_mesh parts[3] = {tm_sphere(12, 0.8), tm_soup(1500, -1.0, 2.0, 0.15, 5), tm_degenerate(400)};
    uint32_t nv = 0, nt = 0;
    for (int i = 0; i < 3; i++) nv += parts[i].nv, nt += parts[i].nt;
    tm_mesh m;
    tm_mesh_alloc(&m, nv, nt);
    uint32_t vb = 0, tb = 0;
    for (int i = 0; i < 3; i++) {
        memcpy(m.pos + 3 * (size_t)vb, parts[i].pos, (size_t)parts[i].nv * 12);
        for (size_t j = 0; j < (size_t)parts[i].nt * 3; j++) m.idx[3 * (size_t)tb + j] = parts[i].idx[j] + vb;
        vb += parts[i].nv, tb += parts[i].nt;
        tm_mesh_free(&parts[i]);
    }
    check_mesh(&m, "soup and degenerate", 1500, 0);
    tm_mesh_free(&m);
}

/* A heightfield on an exact lattice (as grid1m, small): long shared
 * edges along the axes and rays grazing it. */
static void test_heightfield(void **state)
{
    (void)state;
    rng = 14;
    const uint32_t s = 49;
    tm_mesh m;
    tm_mesh_alloc(&m, s * s, 2 * (s - 1) * (s - 1));
    for (uint32_t j = 0; j < s; j++)
        for (uint32_t i = 0; i < s; i++) {
            float *p = m.pos + 3 * ((size_t)j * s + i);
            p[0] = -1.0f + 2.0f * (float)i / (float)(s - 1), p[1] = -1.0f + 2.0f * (float)j / (float)(s - 1);
            p[2] = i < s / 3 ? 0.0f : 0.1f * sinf(6 * p[0]) * cosf(5 * p[1]); /* a flat third: in-plane rays */
        }
    uint32_t *t = m.idx;
    for (uint32_t j = 0; j + 1 < s; j++)
        for (uint32_t i = 0; i + 1 < s; i++) {
            const uint32_t a = j * s + i, b = a + 1, c = a + s, d = c + 1;
            *t++ = a, *t++ = b, *t++ = d, *t++ = a, *t++ = d, *t++ = c;
        }
    check_mesh(&m, "heightfield", 2000, 0);
    tm_mesh_free(&m);
}

/* The Stanford bunny when the shared data is there (a real scan: open
 * borders, holes, sliver triangles). */
static void test_bunny(void **state)
{
    (void)state;
    const char *path = rtp_test_shared_file("static/stanford-bunny/bun_zipper.ply");
    if (!path) skip();
    rtp_scene sc;
    rtp_scene_init(&sc);
    rtp_error err = {0};
    assert_int_equal(rtp_import_ply(path, NULL, &sc, &err), RTP_OK);
    assert_true(sc.object_count >= 1);
    const rtp_object *ob = &sc.objects[0];
    tm_mesh m;
    tm_mesh_alloc(&m, ob->vertex_count, ob->triangle_count);
    memcpy(m.pos, rtp_object_frame(&sc, ob, 0), (size_t)ob->vertex_count * 12);
    memcpy(m.idx, ob->indices, (size_t)ob->triangle_count * 12);
    rtp_scene_free(&sc);
    rng = 15;
    check_mesh(&m, "bunny", 400, 0);
    tm_mesh_free(&m);
}

/* The kernels the dispatch picked must be the ones this CPU allows: an
 * AVX-512 machine runs the 16-lane BVH2 kernel unless RTPACK_SIMD=avx2
 * (ctest's test_occluded_avx2) turned it off. */
static void test_dispatch(void **state)
{
    (void)state;
    const char *e = getenv("RTPACK_SIMD");
#ifndef RTPACK_NO_SIMD
    const int has512 = __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vl") &&
                       __builtin_cpu_supports("avx512bw") && __builtin_cpu_supports("avx512dq");
    const char *want = has512 && !(e && !strcmp(e, "avx2")) ? "avx512" : "avx2";
    assert_string_equal(rtp_packet_simd(), want);
#else
    (void)e;
    assert_string_equal(rtp_packet_simd(), "scalar");
#endif
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_dispatch),        cmocka_unit_test(test_closed_cube),
        cmocka_unit_test(test_closed_sphere),   cmocka_unit_test(test_soup_degenerate),
        cmocka_unit_test(test_heightfield),     cmocka_unit_test(test_bunny),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
