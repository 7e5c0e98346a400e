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

int rtp_ray_valid(const rtp_ray *r) { return rtp_ray_valid_i(r); }

void rtp_ray_prepare(const rtp_ray *r, rtp_ray_pre *p) { rtp_ray_prepare_i(r, p); }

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
