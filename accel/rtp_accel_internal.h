/* rtp_accel_internal.h - shared by accel/ translation units only. */
#ifndef RTP_ACCEL_INTERNAL_H
#define RTP_ACCEL_INTERNAL_H

#include "rtp_accel.h"

/* Per-ray precomputation: the shear of the watertight test and the
 * reciprocal direction of the slab test. */
typedef struct rtp_ray_pre {
    float org[3];
    float inv[3];
    int neg[3];
    int kx, ky, kz;
    float sx, sy, sz;
} rtp_ray_pre;

void rtp_ray_prepare(const rtp_ray *r, rtp_ray_pre *p);
int rtp_intersect_triangle_pre(const rtp_ray_pre *p, float tmin, const float *p0, const float *p1,
                               const float *p2, rtp_hit *hit);

/* Conservative slab test (Ize 2013; pbrt-v4's 1 + 2*gamma(3) on the far
 * distance). A NaN from 0 * inf (origin on a slab plane, direction 0 on that
 * axis) fails every comparison and so leaves the interval unchanged, which is
 * the conservative answer. Returns 1 and the entry distance when the box
 * overlaps [tmin, tmax]. */
static inline int rtp_slab(const rtp_ray_pre *p, const float bmin[3], const float bmax[3], float tmin, float tmax,
                           float *t_enter)
{
    const float far_scale = 1.0f + 2.0f * (3.0f * 0x1p-24f / (1.0f - 3.0f * 0x1p-24f));
    float t0 = tmin, t1 = tmax;
    for (int k = 0; k < 3; k++) {
        float tn = ((p->neg[k] ? bmax[k] : bmin[k]) - p->org[k]) * p->inv[k];
        float tf = ((p->neg[k] ? bmin[k] : bmax[k]) - p->org[k]) * p->inv[k];
        tf *= far_scale;
        t0 = tn > t0 ? tn : t0;
        t1 = tf < t1 ? tf : t1;
    }
    *t_enter = t0;
    return t0 <= t1;
}

#endif
