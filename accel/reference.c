/* reference.c - double-precision closest-hit traversal (see rtp_reference.h). */
#include "rtp_reference.h"

#include <math.h>

typedef struct dray {
    double org[3], dir[3], inv[3];
    int kx, ky, kz;
    double sx, sy, sz;
} dray;

static void prepare(const rtp_ray *r, dray *d)
{
    int kz = 0;
    for (int k = 1; k < 3; k++)
        if (fabsf(r->dir[k]) > fabsf(r->dir[kz])) kz = k;
    int kx = (kz + 1) % 3, ky = (kx + 1) % 3;
    if (r->dir[kz] < 0) {
        int t = kx;
        kx = ky;
        ky = t;
    }
    for (int k = 0; k < 3; k++) {
        d->org[k] = r->org[k];
        d->dir[k] = r->dir[k];
        d->inv[k] = 1.0 / r->dir[k];
    }
    d->kx = kx, d->ky = ky, d->kz = kz;
    d->sx = d->dir[kx] / d->dir[kz];
    d->sy = d->dir[ky] / d->dir[kz];
    d->sz = 1.0 / d->dir[kz];
}

static int tri(const dray *d, double tmin, const float *p0, const float *p1, const float *p2, double *t_best,
               double *u, double *v)
{
    const double ax = p0[d->kx] - d->org[d->kx], ay = p0[d->ky] - d->org[d->ky], az = p0[d->kz] - d->org[d->kz];
    const double bx = p1[d->kx] - d->org[d->kx], by = p1[d->ky] - d->org[d->ky], bz = p1[d->kz] - d->org[d->kz];
    const double cx = p2[d->kx] - d->org[d->kx], cy = p2[d->ky] - d->org[d->ky], cz = p2[d->kz] - d->org[d->kz];
    const double Ax = ax - d->sx * az, Ay = ay - d->sy * az;
    const double Bx = bx - d->sx * bz, By = by - d->sy * bz;
    const double Cx = cx - d->sx * cz, Cy = cy - d->sy * cz;
    const double U = Cx * By - Cy * Bx, V = Ax * Cy - Ay * Cx, W = Bx * Ay - By * Ax;
    if ((U < 0 || V < 0 || W < 0) && (U > 0 || V > 0 || W > 0)) return 0;
    const double det = U + V + W;
    if (det == 0) return 0;
    const double T = (U * d->sz * az + V * d->sz * bz + W * d->sz * cz) / det;
    if (!(T >= tmin && T < *t_best)) return 0;
    *t_best = T;
    *u = V / det;
    *v = W / det;
    return 1;
}

static int slab(const dray *d, const rtp_bvh_node *n, double tmin, double tmax)
{
    double t0 = tmin, t1 = tmax;
    for (int k = 0; k < 3; k++) {
        double a = (n->bmin[k] - d->org[k]) * d->inv[k], b = (n->bmax[k] - d->org[k]) * d->inv[k];
        double lo = a < b ? a : b, hi = a < b ? b : a; /* NaN (0*inf): comparisons fail, interval kept */
        if (lo > t0) t0 = lo;
        if (hi < t1) t1 = hi;
    }
    return t0 <= t1 * (1 + 1e-12);
}

int rtp_bvh_intersect1_precise(const rtp_bvh_node *nodes, const float *pos, const uint32_t *idx, const rtp_ray *ray,
                               rtp_hit *hit)
{
    dray d;
    prepare(ray, &d);
    double best = ray->tmax, bu = 0, bv = 0;
    uint32_t prim = RTP_NO_HIT, stack[RTP_MAX_TREE_DEPTH + 2];
    int sp = 0;
    stack[sp++] = 0;
    while (sp) {
        const rtp_bvh_node *n = &nodes[stack[--sp]];
        if (!slab(&d, n, ray->tmin, best)) continue;
        if (n->count) {
            for (uint32_t i = n->offset; i < n->offset + n->count; i++) {
                const uint32_t *t = idx + (size_t)i * 3;
                if (tri(&d, ray->tmin, pos + (size_t)t[0] * 3, pos + (size_t)t[1] * 3, pos + (size_t)t[2] * 3, &best,
                        &bu, &bv))
                    prim = i;
            }
        } else if (sp + 2 <= RTP_MAX_TREE_DEPTH + 2) {
            uint32_t self = (uint32_t)(n - nodes);
            stack[sp++] = n->offset;
            stack[sp++] = self + 1;
        }
    }
    hit->prim = prim;
    hit->t = (float)best;
    hit->u = (float)bu;
    hit->v = (float)bv;
    return prim != RTP_NO_HIT;
}
