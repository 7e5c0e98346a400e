/* aff_spline.h - Kochanek-Bartels (TCB) keyframe splines of BART's AFF
 * format: positions / scales (cubic Hermite) and rotations (quaternion
 * squad), evaluated the way BART's own previewer does (kbsplpos.c,
 * kbsplrot.c, quat.c, animation.c of the BART distribution, which in turn
 * come from Dave Eberly's Magic Software). Internal to format/import.
 *
 * Ownership: a spline owns its segment array; free with rtp_aff_*_free.
 * Keys are validated by the caller (>= 4 keys, finite, times non-decreasing)
 * before init; init itself never reads out of bounds for n >= 4.
 */
#ifndef RTP_AFF_SPLINE_H
#define RTP_AFF_SPLINE_H

#include "rtp_base.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct rtp_aff_quat {
    double w, x, y, z;
} rtp_aff_quat;

/* One key of a position or scale track: time, value, tension, continuity, bias. */
typedef struct rtp_aff_pos_key {
    double t, p[3], tension, continuity, bias;
} rtp_aff_pos_key;

/* One key of a rotation track: axis (x,y,z) and angle in radians. */
typedef struct rtp_aff_rot_key {
    double t, axis[3], angle, tension, continuity, bias;
} rtp_aff_rot_key;

typedef struct rtp_aff_pos_seg {
    double c0[3], c1[3], c2[3], c3[3];
    double tmin, tmax, trange;
} rtp_aff_pos_seg;

typedef struct rtp_aff_rot_seg {
    rtp_aff_quat p, a, b, q;
    double tmin, tmax, trange;
} rtp_aff_rot_seg;

/* n keys give n-3 segments spanning [key[1].t, key[n-2].t]; outside it the
 * spline is clamped (BART: the first and last keys only shape tangents). */
typedef struct rtp_aff_pos_spline {
    uint32_t seg_count;
    rtp_aff_pos_seg *seg;
} rtp_aff_pos_spline;

typedef struct rtp_aff_rot_spline {
    uint32_t seg_count;
    rtp_aff_rot_seg *seg;
} rtp_aff_rot_spline;

/* Return 0 when out of memory. n must be >= 4. rot keys are modified in
 * place exactly as BART does (a key is negated when its quaternion is
 * more than 90 degrees from its predecessor's). */
int rtp_aff_pos_init(rtp_aff_pos_spline *s, const rtp_aff_pos_key *keys, uint32_t n);
int rtp_aff_rot_init(rtp_aff_rot_spline *s, rtp_aff_rot_key *keys, uint32_t n);
void rtp_aff_pos_free(rtp_aff_pos_spline *s);
void rtp_aff_rot_free(rtp_aff_rot_spline *s);

void rtp_aff_pos_eval(const rtp_aff_pos_spline *s, double t, double out[3]);
/* Rotation at t as the unit quaternion BART's _GetMatrix builds (squad
 * result -> angle/axis -> quaternion). */
rtp_aff_quat rtp_aff_rot_eval(const rtp_aff_rot_spline *s, double t);

rtp_aff_quat rtp_aff_quat_from_angle_axis(double angle, double x, double y, double z);
/* Row-major 3x4 from rotation, scale and translation: M = T * R * S. Any of
 * r, s, t may be NULL (identity). */
void rtp_aff_trs_matrix(const rtp_aff_quat *r, const double s[3], const double t[3], double m[12]);
/* out = a * b for row-major 3x4 affine matrices (implicit last row 0 0 0 1). */
void rtp_aff_mat_mul(const double a[12], const double b[12], double out[12]);

#ifdef __cplusplus
}
#endif
#endif
