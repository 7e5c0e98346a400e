/* intersect.c - watertight ray/triangle intersection (Woop, Benthin, Wald,
 * "Watertight Ray/Triangle Intersection", JCGT 2013), ray validation and
 * per-ray precomputation.
 *
 * The ray is sheared so it runs along +z from the origin; the triangle's 2D
 * edge functions U, V, W are then evaluated exactly the same way for a shared
 * edge from both sides, so a ray through an edge or vertex hits at least one
 * of the triangles that share it. When an edge function is exactly zero the
 * paper recomputes all three in double precision, which resolves the sign
 * consistently; we do the same. The test itself is rtp_tri_test in
 * rtp_accel_internal.h (inlined into every traversal). */
#include "rtp_accel_internal.h"

#if !defined(RTPACK_NO_SIMD) && defined(__AVX__)
#define PREP_AVX 1
#include <immintrin.h>
#endif

int rtp_ray_valid(const rtp_ray *r)
{
    for (int k = 0; k < 3; k++)
        if (!isfinite(r->org[k]) || !isfinite(r->dir[k])) return 0;
    if (r->dir[0] == 0 && r->dir[1] == 0 && r->dir[2] == 0) return 0;
    /* tmax may be +inf (the usual "no limit"); tmin must be finite. */
    if (!isfinite(r->tmin) || isnan(r->tmax) || r->tmin < 0 || r->tmax < r->tmin) return 0;
    return 1;
}

void rtp_ray_prepare(const rtp_ray *r, rtp_ray_pre *p)
{
    const float *d = r->dir;
    int kz = 0;
    if (fabsf(d[1]) > fabsf(d[kz])) kz = 1;
    if (fabsf(d[2]) > fabsf(d[kz])) kz = 2;
    int kx = kz == 2 ? 0 : kz + 1;
    int ky = kx == 2 ? 0 : kx + 1;
    if (d[kz] < 0) {
        int t = kx;
        kx = ky;
        ky = t;
    }
    p->kx = kx;
    p->ky = ky;
    p->kz = kz;
#ifdef PREP_AVX
    /* The six divisions as one vector division: IEEE division is correctly
     * rounded either way, so these are the scalar quotients' bits, and a
     * single ray (the wide BVH's) cannot hide six serial divides. */
    float q[8];
    _mm256_storeu_ps(q, _mm256_div_ps(_mm256_setr_ps(1.0f, 1.0f, 1.0f, d[kx], d[ky], 1.0f, 1.0f, 1.0f),
                                      _mm256_setr_ps(d[0], d[1], d[2], d[kz], d[kz], d[kz], 1.0f, 1.0f)));
    p->sx = q[3];
    p->sy = q[4];
    p->sz = q[5];
    for (int k = 0; k < 3; k++) {
        p->org[k] = r->org[k];
        p->inv[k] = q[k]; /* +-inf for +-0: the slab test handles it */
        p->neg[k] = signbit(d[k]) != 0;
    }
#else
    p->sx = d[kx] / d[kz];
    p->sy = d[ky] / d[kz];
    p->sz = 1.0f / d[kz];
    for (int k = 0; k < 3; k++) {
        p->org[k] = r->org[k];
        p->inv[k] = 1.0f / d[k]; /* +-inf for +-0: the slab test handles it */
        p->neg[k] = signbit(d[k]) != 0;
    }
#endif
}

void rtp_edge_double(float Ax, float Ay, float Bx, float By, float Cx, float Cy, float *U, float *V, float *W)
{
    /* The float products rounded to zero, so decide the sign in double
     * precision, where these 2x2 determinants of floats are exact. */
    *U = (float)((double)Cx * By - (double)Cy * Bx);
    *V = (float)((double)Ax * Cy - (double)Ay * Cx);
    *W = (float)((double)Bx * Ay - (double)By * Ax);
}

int rtp_intersect_triangle(const rtp_ray *ray, const float *p0, const float *p1, const float *p2, rtp_hit *hit)
{
    rtp_ray_pre p;
    rtp_ray_prepare(ray, &p);
    float t, u, v;
    if (!rtp_tri_test(&p, ray->tmin, hit->t, p0, p1, p2, &t, &u, &v) || !(t < hit->t)) return 0;
    hit->t = t;
    hit->u = u;
    hit->v = v;
    return 1;
}
