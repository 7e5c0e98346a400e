/* aff_spline.c - BART's Kochanek-Bartels splines (see aff_spline.h).
 *
 * The math follows the BART distribution (Lext, Assarsson, Moeller 2001;
 * files kbsplpos.c, kbsplrot.c, quat.c, animation.c as vendored in
 * libingzeng/BART-Animations src/bart/), itself after Dave Eberly's Magic
 * Software code. Written anew for rtpack; the formulas are transcribed so
 * that our frames reproduce what BART's previewer renders:
 *
 *  - Position / scale: per segment [P1,P2] with neighbours P0,P3,
 *      DP   = P2 - P1
 *      adj0 = 2 (t2 - t1) / (t2 - t0),  adj1 = 2 (t2 - t1) / (t3 - t1)
 *      Tout = 0.5 adj0 (1-T1)[(1-C1)(1-B1) DP + (1+C1)(1+B1)(P1-P0)]
 *      Tin  = 0.5 adj1 (1-T2)[(1+C2)(1-B2)(P3-P2) + (1-C2)(1+B2) DP]
 *      P(u) = P1 + u Tout + u^2 (3 DP - 2 Tout - Tin) + u^3 (Tout + Tin - 2 DP)
 *    with u = (t - t1) / (t2 - t1), clamped to the first / last segment.
 *  - Rotation: keys are axis + angle (degrees in the file, radians here),
 *    turned into q = (cos a/2, sin a/2 * axis) without normalising the axis
 *    (as BART does). A key whose quaternion has a negative dot product with
 *    its predecessor's is negated and written back into the key array, so
 *    the flip propagates to later segments. The tangents are the same TCB
 *    blend of log(q0^-1 q1) and log(q1^-1 q2) / log(q2^-1 q3), and each
 *    segment is a squad between p = q1, a = q1 exp((Tout - L)/2),
 *    b = q2 exp((L - Tin)/2), q = q2 (L = log(q1^-1 q2)). The result goes
 *    through angle/axis and back, as BART's _GetMatrix does.
 *
 * Deviations, only where BART would produce NaN: acos arguments are
 * clamped to [-1, 1], and a zero time span in an adj denominator (three
 * keys at one time) gives a zero tangent instead of 0/0.
 */
#include "aff_spline.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* Cut-off for sin(angle) near zero: quat.c's g_dEpsilon. */
#define AFF_QUAT_EPS 1e-3

static double clamp1(double v) { return v < -1.0 ? -1.0 : (v > 1.0 ? 1.0 : v); }

rtp_aff_quat rtp_aff_quat_from_angle_axis(double angle, double x, double y, double z)
{
    double h = 0.5 * angle, sn = sin(h);
    rtp_aff_quat q = {cos(h), sn * x, sn * y, sn * z};
    return q;
}

static void quat_to_angle_axis(const rtp_aff_quat *q, double *angle, double axis[3])
{
    double len2 = q->x * q->x + q->y * q->y + q->z * q->z;
    if (len2 > 0.0) {
        *angle = 2.0 * acos(clamp1(q->w));
        double inv = 1.0 / sqrt(len2);
        axis[0] = q->x * inv;
        axis[1] = q->y * inv;
        axis[2] = q->z * inv;
    } else {
        *angle = 0;
        axis[0] = 1;
        axis[1] = 0;
        axis[2] = 0;
    }
}

static rtp_aff_quat quat_mul(rtp_aff_quat a, rtp_aff_quat b)
{
    rtp_aff_quat r;
    r.w = a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z;
    r.x = a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y;
    r.y = a.w * b.y + a.y * b.w + a.z * b.x - a.x * b.z;
    r.z = a.w * b.z + a.z * b.w + a.x * b.y - a.y * b.x;
    return r;
}

static rtp_aff_quat quat_conj(rtp_aff_quat a)
{
    rtp_aff_quat r = {a.w, -a.x, -a.y, -a.z};
    return r;
}

static double quat_dot(rtp_aff_quat a, rtp_aff_quat b) { return a.w * b.w + a.x * b.x + a.y * b.y + a.z * b.z; }

static rtp_aff_quat quat_scale(rtp_aff_quat a, double c)
{
    rtp_aff_quat r = {a.w * c, a.x * c, a.y * c, a.z * c};
    return r;
}

static rtp_aff_quat quat_add(rtp_aff_quat a, rtp_aff_quat b)
{
    rtp_aff_quat r = {a.w + b.w, a.x + b.x, a.y + b.y, a.z + b.z};
    return r;
}

static rtp_aff_quat quat_sub(rtp_aff_quat a, rtp_aff_quat b)
{
    rtp_aff_quat r = {a.w - b.w, a.x - b.x, a.y - b.y, a.z - b.z};
    return r;
}

/* log(q) = A (x,y,z) for q = cos A + sin A (x,y,z); sin A ~ 0 keeps xyz. */
static rtp_aff_quat quat_log(rtp_aff_quat q)
{
    rtp_aff_quat r = {0.0, q.x, q.y, q.z};
    if (fabs(q.w) < 1.0) {
        double angle = acos(q.w), sn = sin(angle);
        if (fabs(sn) >= AFF_QUAT_EPS) {
            double c = angle / sn;
            r.x = c * q.x;
            r.y = c * q.y;
            r.z = c * q.z;
        }
    }
    return r;
}

static rtp_aff_quat quat_exp(rtp_aff_quat q)
{
    double angle = sqrt(q.x * q.x + q.y * q.y + q.z * q.z), sn = sin(angle);
    rtp_aff_quat r = {cos(angle), q.x, q.y, q.z};
    if (fabs(sn) >= AFF_QUAT_EPS) {
        double c = sn / angle;
        r.x = c * q.x;
        r.y = c * q.y;
        r.z = c * q.z;
    }
    return r;
}

static rtp_aff_quat quat_slerp(double t, rtp_aff_quat p, rtp_aff_quat q)
{
    double c = clamp1(quat_dot(p, q));
    double angle = acos(c), sn = sin(angle);
    if (sn < AFF_QUAT_EPS) return p;
    double inv = 1.0 / sn;
    double c0 = sin((1.0 - t) * angle) * inv, c1 = sin(t * angle) * inv;
    rtp_aff_quat r = {c0 * p.w + c1 * q.w, c0 * p.x + c1 * q.x, c0 * p.y + c1 * q.y, c0 * p.z + c1 * q.z};
    return r;
}

static rtp_aff_quat quat_squad(double t, rtp_aff_quat p, rtp_aff_quat a, rtp_aff_quat b, rtp_aff_quat q)
{
    return quat_slerp(2 * t * (1 - t), quat_slerp(t, p, q), quat_slerp(t, a, b));
}

/* 2 (t2 - t1) / (tb - ta), with a zero span giving 0 (BART: 0/0 = NaN). */
static double adj(double t1, double t2, double ta, double tb)
{
    double den = tb - ta;
    return den != 0.0 ? 2 * (t2 - t1) / den : 0.0;
}

int rtp_aff_pos_init(rtp_aff_pos_spline *s, const rtp_aff_pos_key *key, uint32_t n)
{
    s->seg_count = 0;
    s->seg = NULL;
    if (n < 4) return 1;
    s->seg = calloc(n - 3, sizeof *s->seg);
    if (!s->seg) return 0;
    s->seg_count = n - 3;
    for (uint32_t i0 = 0; i0 + 3 < n; i0++) {
        const rtp_aff_pos_key *k0 = &key[i0], *k1 = &key[i0 + 1], *k2 = &key[i0 + 2], *k3 = &key[i0 + 3];
        double a0 = adj(k1->t, k2->t, k0->t, k2->t);
        double out0 = 0.5 * a0 * (1 - k1->tension) * (1 + k1->continuity) * (1 + k1->bias);
        double out1 = 0.5 * a0 * (1 - k1->tension) * (1 - k1->continuity) * (1 - k1->bias);
        double a1 = adj(k1->t, k2->t, k1->t, k3->t);
        double in0 = 0.5 * a1 * (1 - k2->tension) * (1 - k2->continuity) * (1 + k2->bias);
        double in1 = 0.5 * a1 * (1 - k2->tension) * (1 + k2->continuity) * (1 - k2->bias);
        rtp_aff_pos_seg *g = &s->seg[i0];
        for (int c = 0; c < 3; c++) {
            double dp = k2->p[c] - k1->p[c];
            double tout = out1 * dp + out0 * (k1->p[c] - k0->p[c]);
            double tin = in1 * (k3->p[c] - k2->p[c]) + in0 * dp;
            g->c0[c] = k1->p[c];
            g->c1[c] = tout;
            g->c2[c] = 3 * dp - 2 * tout - tin;
            g->c3[c] = -2 * dp + tout + tin;
        }
        g->tmin = k1->t;
        g->tmax = k2->t;
        g->trange = g->tmax - g->tmin;
    }
    return 1;
}

/* BART's ComputeIAndU: the segment holding t and the parameter in it,
 * clamped to the spline's range. A zero-length segment is never chosen for
 * an interior t (the one before it already ends there); the range test only
 * guards the clamped ends of hostile key lists. */
#define AFF_FIND_SEGMENT(segs, count, t, seg_out, u_out)                                  \
    do {                                                                                  \
        if ((segs)[0].tmin < (t)) {                                                       \
            if ((t) < (segs)[(count) - 1].tmax) {                                         \
                uint32_t i_ = 0;                                                          \
                while (i_ + 1 < (count) && !((t) < (segs)[i_].tmax)) i_++;                \
                (seg_out) = i_;                                                           \
                (u_out) = (segs)[i_].trange != 0.0 ? ((t) - (segs)[i_].tmin) / (segs)[i_].trange : 0.0; \
            } else {                                                                      \
                (seg_out) = (count) - 1;                                                  \
                (u_out) = 1.0;                                                            \
            }                                                                             \
        } else {                                                                          \
            (seg_out) = 0;                                                                \
            (u_out) = 0.0;                                                                \
        }                                                                                 \
    } while (0)

void rtp_aff_pos_eval(const rtp_aff_pos_spline *s, double t, double out[3])
{
    if (s->seg_count == 0) {
        out[0] = out[1] = out[2] = 0;
        return;
    }
    uint32_t i;
    double u;
    AFF_FIND_SEGMENT(s->seg, s->seg_count, t, i, u);
    const rtp_aff_pos_seg *g = &s->seg[i];
    for (int c = 0; c < 3; c++) out[c] = g->c0[c] + u * (g->c1[c] + u * (g->c2[c] + u * g->c3[c]));
}

void rtp_aff_pos_free(rtp_aff_pos_spline *s)
{
    free(s->seg);
    s->seg = NULL;
    s->seg_count = 0;
}

static rtp_aff_quat key_quat(const rtp_aff_rot_key *k)
{
    return rtp_aff_quat_from_angle_axis(k->angle, k->axis[0], k->axis[1], k->axis[2]);
}

int rtp_aff_rot_init(rtp_aff_rot_spline *s, rtp_aff_rot_key *key, uint32_t n)
{
    s->seg_count = 0;
    s->seg = NULL;
    if (n < 4) return 1;
    s->seg = calloc(n - 3, sizeof *s->seg);
    if (!s->seg) return 0;
    s->seg_count = n - 3;
    for (uint32_t i0 = 0; i0 + 3 < n; i0++) {
        rtp_aff_rot_key *k0 = &key[i0], *k1 = &key[i0 + 1], *k2 = &key[i0 + 2], *k3 = &key[i0 + 3];
        rtp_aff_quat q0 = key_quat(k0), q1 = key_quat(k1), q2 = key_quat(k2), q3 = key_quat(k3);
        /* Consecutive quaternions at an acute angle; the flipped key is
         * written back so the next segment starts from it (kbsplrot.c). */
        if (quat_dot(q1, q2) < 0.0) {
            q2 = quat_scale(q2, -1.0);
            quat_to_angle_axis(&q2, &k2->angle, k2->axis);
        }
        rtp_aff_quat logdq = quat_log(quat_mul(quat_conj(q1), q2));

        double a0 = adj(k1->t, k2->t, k0->t, k2->t);
        double out0 = 0.5 * a0 * (1 - k1->tension) * (1 + k1->continuity) * (1 + k1->bias);
        double out1 = 0.5 * a0 * (1 - k1->tension) * (1 - k1->continuity) * (1 - k1->bias);
        rtp_aff_quat tout =
            quat_add(quat_scale(logdq, out1), quat_scale(quat_log(quat_mul(quat_conj(q0), q1)), out0));

        double a1 = adj(k1->t, k2->t, k1->t, k3->t);
        double in0 = 0.5 * a1 * (1 - k2->tension) * (1 - k2->continuity) * (1 + k2->bias);
        double in1 = 0.5 * a1 * (1 - k2->tension) * (1 + k2->continuity) * (1 - k2->bias);
        rtp_aff_quat tin = quat_add(quat_scale(logdq, in0), quat_scale(quat_log(quat_mul(quat_conj(q2), q3)), in1));

        rtp_aff_rot_seg *g = &s->seg[i0];
        g->p = q1;
        g->q = q2;
        g->a = quat_mul(q1, quat_exp(quat_scale(quat_sub(tout, logdq), 0.5)));
        g->b = quat_mul(q2, quat_exp(quat_scale(quat_sub(logdq, tin), 0.5)));
        g->tmin = k1->t;
        g->tmax = k2->t;
        g->trange = g->tmax - g->tmin;
    }
    return 1;
}

rtp_aff_quat rtp_aff_rot_eval(const rtp_aff_rot_spline *s, double t)
{
    rtp_aff_quat id = {1, 0, 0, 0};
    if (s->seg_count == 0) return id;
    uint32_t i;
    double u;
    AFF_FIND_SEGMENT(s->seg, s->seg_count, t, i, u);
    const rtp_aff_rot_seg *g = &s->seg[i];
    rtp_aff_quat sq = quat_squad(u, g->p, g->a, g->b, g->q);
    /* KB_InterpolateSingle returns angle/axis; _GetMatrix rebuilds the quaternion. */
    double angle, axis[3];
    quat_to_angle_axis(&sq, &angle, axis);
    return rtp_aff_quat_from_angle_axis(angle, axis[0], axis[1], axis[2]);
}

void rtp_aff_rot_free(rtp_aff_rot_spline *s)
{
    free(s->seg);
    s->seg = NULL;
    s->seg_count = 0;
}

void rtp_aff_trs_matrix(const rtp_aff_quat *r, const double s[3], const double t[3], double m[12])
{
    double R[3][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
    if (r) {
        /* quat.c QuatToMatrix */
        double x2 = r->x + r->x, y2 = r->y + r->y, z2 = r->z + r->z;
        double xx = r->x * x2, xy = r->x * y2, xz = r->x * z2;
        double yy = r->y * y2, yz = r->y * z2, zz = r->z * z2;
        double wx = r->w * x2, wy = r->w * y2, wz = r->w * z2;
        R[0][0] = 1.0 - (yy + zz);
        R[0][1] = xy - wz;
        R[0][2] = xz + wy;
        R[1][0] = xy + wz;
        R[1][1] = 1.0 - (xx + zz);
        R[1][2] = yz - wx;
        R[2][0] = xz - wy;
        R[2][1] = yz + wx;
        R[2][2] = 1.0 - (xx + yy);
    }
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j < 3; j++) m[i * 4 + j] = R[i][j] * (s ? s[j] : 1.0);
        m[i * 4 + 3] = t ? t[i] : 0.0;
    }
}

void rtp_aff_mat_mul(const double a[12], const double b[12], double out[12])
{
    double r[12];
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j < 4; j++)
            r[i * 4 + j] = a[i * 4 + 0] * b[0 * 4 + j] + a[i * 4 + 1] * b[1 * 4 + j] + a[i * 4 + 2] * b[2 * 4 + j];
        r[i * 4 + 3] += a[i * 4 + 3];
    }
    memcpy(out, r, sizeof r);
}
