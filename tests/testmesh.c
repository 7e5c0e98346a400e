#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include "testmesh.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>



void tm_mesh_free(tm_mesh *m)
{
    free(m->pos);
    free(m->idx);
    memset(m, 0, sizeof *m);
}

uint64_t tm_rng_state;
double tm_rnd(void)
{
    tm_rng_state = tm_rng_state * 6364136223846793005ull + 1442695040888963407ull;
    return (double)(tm_rng_state >> 11) * (1.0 / 9007199254740992.0);
}

void tm_mesh_alloc(tm_mesh *m, uint32_t nv, uint32_t nt)
{
    m->nv = nv;
    m->nt = nt;
    m->pos = calloc((size_t)nv * 3 + 3, sizeof(float));
    m->idx = calloc((size_t)nt * 3 + 3, sizeof(uint32_t));
    assert_non_null(m->pos);
    assert_non_null(m->idx);
}

/* Random small triangles in a cube of side `size` at `org`. */
tm_mesh tm_soup(uint32_t nt, double org, double size, double tri, uint64_t seed)
{
    tm_mesh m;
    tm_rng_state = seed;
    tm_mesh_alloc(&m, 3 * nt, nt);
    for (uint32_t t = 0; t < nt; t++) {
        double c[3] = {org + tm_rnd() * size, org + tm_rnd() * size, org + tm_rnd() * size};
        for (int v = 0; v < 3; v++) {
            for (int a = 0; a < 3; a++) m.pos[9 * (size_t)t + 3 * v + a] = (float)(c[a] + (tm_rnd() - 0.5) * tri);
            m.idx[3 * (size_t)t + v] = 3 * t + v;
        }
    }
    return m;
}

/* UV tm_sphere of radius r with n x 2n quads. */
tm_mesh tm_sphere(uint32_t n, double r)
{
    tm_mesh m;
    uint32_t cols = 2 * n;
    tm_mesh_alloc(&m, (n + 1) * cols, 2 * n * cols);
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

/* Closed meshes (the traversal tests: no cracks, any hit): ----------- */

/* Closed UV sphere: poles are single vertices, every edge is shared by
 * exactly two triangles. */
tm_mesh tm_closed_sphere(uint32_t rings, uint32_t cols, double r, const double c[3])
{
    tm_mesh m;
    tm_mesh_alloc(&m, 2 + (rings - 1) * cols, 2 * cols * (rings - 1));
    float *p = m.pos;
    *p++ = (float)c[0], *p++ = (float)c[1], *p++ = (float)(c[2] + r);
    for (uint32_t i = 1; i < rings; i++)
        for (uint32_t j = 0; j < cols; j++) {
            double th = M_PI * i / rings, ph = 2 * M_PI * j / cols;
            *p++ = (float)(c[0] + r * sin(th) * cos(ph));
            *p++ = (float)(c[1] + r * sin(th) * sin(ph));
            *p++ = (float)(c[2] + r * cos(th));
        }
    *p++ = (float)c[0], *p++ = (float)c[1], *p++ = (float)(c[2] - r);
    const uint32_t south = 1 + (rings - 1) * cols;
    uint32_t *t = m.idx;
#define RV(i, j) (1 + ((i) - 1) * cols + ((j) % cols))
    for (uint32_t j = 0; j < cols; j++) *t++ = 0, *t++ = RV(1, j), *t++ = RV(1, j + 1);
    for (uint32_t i = 1; i + 1 < rings; i++)
        for (uint32_t j = 0; j < cols; j++) {
            uint32_t a = RV(i, j), b = RV(i, j + 1), cc = RV(i + 1, j), d = RV(i + 1, j + 1);
            *t++ = a, *t++ = cc, *t++ = b;
            *t++ = b, *t++ = cc, *t++ = d;
        }
    for (uint32_t j = 0; j < cols; j++) *t++ = south, *t++ = RV(rings - 1, j + 1), *t++ = RV(rings - 1, j);
#undef RV
    assert_int_equal((uint32_t)(t - m.idx), 3 * m.nt);
    return m;
}

/* Closed cube [-1,1]^3, n x n quads per face, vertices on the integer
 * lattice scaled by 2/n and shared between faces (lattice-indexed). */
tm_mesh tm_closed_cube(uint32_t n)
{
    tm_mesh m;
    const uint32_t s = n + 1;
    tm_mesh_alloc(&m, s * s * s, 12 * n * n);
    for (uint32_t i = 0; i < s; i++)
        for (uint32_t j = 0; j < s; j++)
            for (uint32_t k = 0; k < s; k++) {
                float *p = m.pos + 3 * ((size_t)(i * s + j) * s + k);
                p[0] = -1.0f + 2.0f * (float)i / (float)n;
                p[1] = -1.0f + 2.0f * (float)j / (float)n;
                p[2] = -1.0f + 2.0f * (float)k / (float)n;
            }
    uint32_t *t = m.idx;
    for (int axis = 0; axis < 3; axis++)
        for (int side = 0; side < 2; side++)
            for (uint32_t a = 0; a < n; a++)
                for (uint32_t b = 0; b < n; b++) {
                    uint32_t q[4][3];
                    const uint32_t ua[4] = {a, a + 1, a, a + 1}, vb[4] = {b, b, b + 1, b + 1};
                    for (int c = 0; c < 4; c++) {
                        q[c][axis] = side ? n : 0;
                        q[c][(axis + 1) % 3] = ua[c];
                        q[c][(axis + 2) % 3] = vb[c];
                    }
                    uint32_t id[4];
                    for (int c = 0; c < 4; c++) id[c] = (q[c][0] * s + q[c][1]) * s + q[c][2];
                    *t++ = id[0], *t++ = id[1], *t++ = id[3];
                    *t++ = id[0], *t++ = id[3], *t++ = id[2];
                }
    return m;
}

/* Hard cases --------------------------------------------------------- */

/* (c + d, c - d, c): vertex mean and box centre both equal c. */
tm_mesh tm_same_centroid(uint32_t nt)
{
    tm_mesh m;
    tm_rng_state = 11;
    tm_mesh_alloc(&m, 3 * nt, nt);
    for (uint32_t t = 0; t < nt; t++) {
        float *p = m.pos + 9 * (size_t)t;
        for (int a = 0; a < 3; a++) {
            float d = (float)(tm_rnd() - 0.5);
            p[a] = 0.25f + d, p[3 + a] = 0.25f - d, p[6 + a] = 0.25f;
        }
        for (int v = 0; v < 3; v++) m.idx[3 * (size_t)t + v] = 3 * t + v;
    }
    return m;
}

/* Zero-area (collinear, or all three vertices equal) and needle triangles. */
tm_mesh tm_degenerate(uint32_t nt)
{
    tm_mesh m;
    tm_rng_state = 5;
    tm_mesh_alloc(&m, 3 * nt, nt);
    for (uint32_t t = 0; t < nt; t++) {
        float *p = m.pos + 9 * (size_t)t;
        float c[3] = {(float)tm_rnd(), (float)tm_rnd(), (float)tm_rnd()};
        float d[3] = {(float)(tm_rnd() - 0.5), (float)(tm_rnd() - 0.5), (float)(tm_rnd() - 0.5)};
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
tm_mesh tm_duplicates(uint32_t nt)
{
    tm_mesh m;
    tm_mesh_alloc(&m, 6, nt);
    float v[18] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 5, 5, 5, 6, 5, 5, 5, 6, 5};
    memcpy(m.pos, v, sizeof v);
    for (uint32_t t = 0; t < nt; t++) {
        uint32_t b = (t % 97 == 0) ? 3 : 0;
        m.idx[3 * (size_t)t] = b, m.idx[3 * (size_t)t + 1] = b + 1, m.idx[3 * (size_t)t + 2] = b + 2;
    }
    return m;
}

/* Triangles at x = 1.25^k: SAH would peel one off per level. */
tm_mesh tm_geometric(uint32_t nt)
{
    tm_mesh m;
    tm_mesh_alloc(&m, 3 * nt, nt);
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

/* Triangle sizes and positions spanning 1e-6 .. 1e6 in one tm_mesh. */
tm_mesh tm_wide_range(uint32_t nt)
{
    tm_mesh m;
    tm_rng_state = 99;
    tm_mesh_alloc(&m, 3 * nt, nt);
    for (uint32_t t = 0; t < nt; t++) {
        double scale = pow(10.0, -6.0 + 12.0 * tm_rnd());
        double c[3] = {(tm_rnd() - 0.5) * scale, (tm_rnd() - 0.5) * scale, (tm_rnd() - 0.5) * scale};
        double sz = scale * 1e-3 > 1e-6 ? scale * 1e-3 : 1e-6;
        float *p = m.pos + 9 * (size_t)t;
        for (int v = 0; v < 3; v++)
            for (int a = 0; a < 3; a++) p[3 * v + a] = (float)(c[a] + (tm_rnd() - 0.5) * sz);
        for (int v = 0; v < 3; v++) m.idx[3 * (size_t)t + v] = 3 * t + v;
    }
    return m;
}

void tm_offset_mesh(tm_mesh *m, float off)
{
    for (size_t i = 0; i < (size_t)m->nv * 3; i++) m->pos[i] += off;
}
