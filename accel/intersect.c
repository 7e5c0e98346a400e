/* intersect.c - watertight ray/triangle intersection (Woop, Benthin, Wald,
 * "Watertight Ray/Triangle Intersection", JCGT 2013).
 *
 * The ray is sheared so it runs along +z from the origin; the triangle's 2D
 * edge functions U, V, W are then evaluated exactly the same way for a shared
 * edge from both sides, so a ray through an edge or vertex hits at least one
 * of the triangles that share it. When an edge function is exactly zero the
 * paper recomputes all three in double precision, which resolves the sign
 * consistently; we do the same. */
#include "rtp_accel_internal.h"

#include <math.h>

int rtp_ray_valid(const rtp_ray *r)
{
    for (int k = 0; k < 3; k++)
        if (!isfinite(r->org[k]) || !isfinite(r->dir[k])) return 0;
    if (r->dir[0] == 0 && r->dir[1] == 0 && r->dir[2] == 0) return 0;
    if (isnan(r->tmin) || isnan(r->tmax) || r->tmin < 0 || r->tmax < r->tmin) return 0;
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
    p->sx = d[kx] / d[kz];
    p->sy = d[ky] / d[kz];
    p->sz = 1.0f / d[kz];
    for (int k = 0; k < 3; k++) {
        p->org[k] = r->org[k];
        p->inv[k] = 1.0f / d[k]; /* +-inf for +-0: the slab test handles it */
        p->neg[k] = p->inv[k] < 0;
    }
}

int rtp_intersect_triangle_pre(const rtp_ray_pre *p, float tmin, const float *p0, const float *p1,
                               const float *p2, rtp_hit *hit)
{
    const int kx = p->kx, ky = p->ky, kz = p->kz;
    const float ax = p0[kx] - p->org[kx], ay = p0[ky] - p->org[ky], az = p0[kz] - p->org[kz];
    const float bx = p1[kx] - p->org[kx], by = p1[ky] - p->org[ky], bz = p1[kz] - p->org[kz];
    const float cx = p2[kx] - p->org[kx], cy = p2[ky] - p->org[ky], cz = p2[kz] - p->org[kz];
    const float Ax = ax - p->sx * az, Ay = ay - p->sy * az;
    const float Bx = bx - p->sx * bz, By = by - p->sy * bz;
    const float Cx = cx - p->sx * cz, Cy = cy - p->sy * cz;
    float U = Cx * By - Cy * Bx;
    float V = Ax * Cy - Ay * Cx;
    float W = Bx * Ay - By * Ax;
    if (U == 0.0f || V == 0.0f || W == 0.0f) {
        /* The paper's fallback: the products rounded to zero, so decide the
         * sign in double precision, where these 2x2 determinants are exact. */
        U = (float)((double)Cx * By - (double)Cy * Bx);
        V = (float)((double)Ax * Cy - (double)Ay * Cx);
        W = (float)((double)Bx * Ay - (double)By * Ax);
    }
    if ((U < 0 || V < 0 || W < 0) && (U > 0 || V > 0 || W > 0)) return 0;
    const float det = U + V + W;
    if (det == 0.0f) return 0;
    const float Az = p->sz * az, Bz = p->sz * bz, Cz = p->sz * cz;
    const float T = U * Az + V * Bz + W * Cz;
    if (det > 0) {
        if (T < tmin * det || T > hit->t * det) return 0;
    } else {
        if (T > tmin * det || T < hit->t * det) return 0;
    }
    const float rcp = 1.0f / det;
    const float t = T * rcp;
    if (!(t < hit->t) || t < tmin) return 0;
    hit->t = t;
    hit->u = V * rcp;
    hit->v = W * rcp;
    return 1;
}

int rtp_intersect_triangle(const rtp_ray *ray, const float *p0, const float *p1, const float *p2, rtp_hit *hit)
{
    rtp_ray_pre p;
    rtp_ray_prepare(ray, &p);
    return rtp_intersect_triangle_pre(&p, ray->tmin, p0, p1, p2, hit);
}
