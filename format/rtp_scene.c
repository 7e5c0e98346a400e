#include "rtp_scene.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

const char *rtp_class_name(rtp_class c)
{
    switch (c) {
    case RTP_CLASS_STATIC: return "static";
    case RTP_CLASS_RIGID: return "rigid";
    case RTP_CLASS_DEFORMING: return "deforming";
    case RTP_CLASS_TOPOLOGY: return "topology-changing";
    default: return "unclassified";
    }
}

void rtp_scene_init(rtp_scene *s)
{
    memset(s, 0, sizeof *s);
    s->frame_count = 1;
    s->seconds_per_frame = 1.0 / 30.0;
}

static void free_object(rtp_object *o, uint32_t frame_count)
{
    free(o->name);
    free(o->indices);
    free(o->positions);
    free(o->normals);
    free(o->transforms);
    if (o->frames) {
        for (uint32_t f = 0; f < frame_count; f++) {
            free(o->frames[f].positions);
            free(o->frames[f].indices);
        }
        free(o->frames);
    }
}

void rtp_scene_free(rtp_scene *s)
{
    for (uint32_t i = 0; i < s->object_count; i++) free_object(&s->objects[i], s->frame_count);
    free(s->objects);
    for (uint32_t i = 0; i < s->camera_count; i++) {
        rtp_camera *c = &s->cameras[i];
        free(c->name);
        free(c->eye);
        free(c->target);
        free(c->up);
        free(c->fov_y_deg);
    }
    free(s->cameras);
    for (uint32_t i = 0; i < s->warning_count; i++) free(s->warnings[i]);
    free(s->warnings);
    free(s->source);
    rtp_scene_init(s);
}

static char *dup_str(const char *s)
{
    if (!s) s = "";
    size_t n = strlen(s) + 1;
    char *d = malloc(n);
    if (d) memcpy(d, s, n);
    return d;
}

rtp_object *rtp_scene_add_object(rtp_scene *s, const char *name)
{
    rtp_object *grown = realloc(s->objects, (s->object_count + 1) * sizeof *grown);
    if (!grown) return NULL;
    s->objects = grown;
    rtp_object *o = &grown[s->object_count];
    memset(o, 0, sizeof *o);
    o->name = dup_str(name);
    if (!o->name) return NULL;
    s->object_count++;
    return o;
}

rtp_camera *rtp_scene_add_camera(rtp_scene *s, const char *name)
{
    rtp_camera *grown = realloc(s->cameras, (s->camera_count + 1) * sizeof *grown);
    if (!grown) return NULL;
    s->cameras = grown;
    rtp_camera *c = &grown[s->camera_count];
    memset(c, 0, sizeof *c);
    c->name = dup_str(name);
    if (!c->name) return NULL;
    s->camera_count++;
    return c;
}

void rtp_scene_warn(rtp_scene *s, const char *fmt, ...)
{
    char buf[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    char **grown = realloc(s->warnings, (s->warning_count + 1) * sizeof *grown);
    if (!grown) return;
    s->warnings = grown;
    char *w = dup_str(buf);
    if (w) s->warnings[s->warning_count++] = w;
}

/* Whether every float is finite, and whether every index is below nv: one
 * pass without early exit each (the compiler vectorizes them), so a valid
 * mesh, the common case, costs a stream over its arrays; the scalar scans
 * below then find the first offender for the message. */
static int all_finite(const float *p, uint64_t n)
{
    uint32_t bad = 0;
    for (uint64_t i = 0; i < n; i++) {
        uint32_t u;
        memcpy(&u, p + i, 4);
        bad |= (uint32_t)((u & 0x7f800000u) == 0x7f800000u);
    }
    return !bad;
}

static int all_below(const uint32_t *idx, uint64_t n, uint32_t nv)
{
    uint32_t mx = 0;
    for (uint64_t i = 0; i < n; i++) mx = idx[i] > mx ? idx[i] : mx;
    return n == 0 || mx < nv;
}

static rtp_status check_mesh(const char *obj, uint32_t frame, const float *pos, uint32_t nv,
                             const uint32_t *idx, uint32_t nt, rtp_error *err)
{
    if (!all_finite(pos, (uint64_t)nv * 3))
        for (uint64_t i = 0; i < (uint64_t)nv * 3; i++)
            if (!isfinite(pos[i]))
                return rtp_fail(err, RTP_ERR_INVALID, "object '%s': frame %u: vertex %llu has a non-finite coordinate",
                                obj, frame, (unsigned long long)(i / 3));
    if (idx && !all_below(idx, (uint64_t)nt * 3, nv))
        for (uint64_t i = 0; i < (uint64_t)nt * 3; i++)
            if (idx[i] >= nv)
                return rtp_fail(err, RTP_ERR_INVALID, "object '%s': triangle %llu: index %u out of range (%u vertices)",
                                obj, (unsigned long long)(i / 3), idx[i], nv);
    return RTP_OK;
}

rtp_status rtp_scene_validate(const rtp_scene *s, rtp_error *err)
{
    if (s->frame_count == 0) return rtp_fail(err, RTP_ERR_INVALID, "scene has no frames");
    if (!(s->seconds_per_frame > 0) || !isfinite(s->seconds_per_frame))
        return rtp_fail(err, RTP_ERR_INVALID, "scene: seconds per frame must be positive and finite");
    for (uint32_t i = 0; i < s->object_count; i++) {
        const rtp_object *o = &s->objects[i];
        if (o->frames) {
            for (uint32_t f = 0; f < s->frame_count; f++) {
                const rtp_frame_mesh *m = &o->frames[f];
                rtp_status st = check_mesh(o->name, f, m->positions, m->vertex_count, m->indices, m->triangle_count, err);
                if (st) return st;
            }
        } else {
            if (o->vertex_count && !o->positions)
                return rtp_fail(err, RTP_ERR_INVALID, "object '%s': no positions", o->name);
            if (o->triangle_count && !o->indices)
                return rtp_fail(err, RTP_ERR_INVALID, "object '%s': no indices", o->name);
            for (uint32_t f = 0; f < s->frame_count; f++) {
                rtp_status st = check_mesh(o->name, f, rtp_object_frame(s, o, f), o->vertex_count,
                                           f == 0 ? o->indices : NULL, o->triangle_count, err);
                if (st) return st;
                if (o->single_frame && f > 0) break; /* one stored frame: checked */
                if (o->normals && !all_finite(o->normals + (size_t)f * o->vertex_count * 3, (uint64_t)o->vertex_count * 3))
                    for (uint64_t k = 0; k < (uint64_t)o->vertex_count * 3; k++)
                        if (!isfinite(o->normals[(size_t)f * o->vertex_count * 3 + k]))
                            return rtp_fail(err, RTP_ERR_INVALID,
                                            "object '%s': frame %u: normal %llu is not finite", o->name, f,
                                            (unsigned long long)(k / 3));
            }
        }
    }
    return RTP_OK;
}

/* Turns a one-frame scene into an n-frame one that holds its pose: objects
 * are stored once (single_frame; a topology record's only frame becomes
 * the fixed mesh) and cameras repeat. */
static rtp_status hold_pose(rtp_scene *s, uint32_t n, double seconds_per_frame, rtp_error *err)
{
    for (uint32_t i = 0; i < s->camera_count; i++) {
        rtp_camera *c = &s->cameras[i];
        float **rows[3] = {&c->eye, &c->target, &c->up};
        for (int r = 0; r < 3; r++) {
            float *g = realloc(*rows[r], (size_t)n * 3 * sizeof *g);
            if (!g) return rtp_fail(err, RTP_ERR_NOMEM, "out of memory holding camera '%s' for %u frames", c->name, n);
            for (uint32_t f = 1; f < n; f++) memcpy(g + (size_t)f * 3, g, 3 * sizeof *g);
            *rows[r] = g;
        }
        float *g = realloc(c->fov_y_deg, (size_t)n * sizeof *g);
        if (!g) return rtp_fail(err, RTP_ERR_NOMEM, "out of memory holding camera '%s' for %u frames", c->name, n);
        for (uint32_t f = 1; f < n; f++) g[f] = g[0];
        c->fov_y_deg = g;
    }
    for (uint32_t i = 0; i < s->object_count; i++) {
        rtp_object *o = &s->objects[i];
        if (o->frames) {
            o->vertex_count = o->frames[0].vertex_count;
            o->triangle_count = o->frames[0].triangle_count;
            o->positions = o->frames[0].positions;
            o->indices = o->frames[0].indices;
            free(o->frames);
            o->frames = NULL;
        }
        o->single_frame = 1;
    }
    s->frame_count = n;
    s->seconds_per_frame = seconds_per_frame;
    return RTP_OK;
}

/* Appends n elements of size sz from *src to *dst (count *dn), then frees
 * *src's array (not the elements: they move). */
static int move_array(void **dst, uint32_t *dn, void **src, uint32_t *sn, size_t sz)
{
    if (*sn == 0) return 1;
    void *g = realloc(*dst, ((size_t)*dn + *sn) * sz);
    if (!g) return 0;
    memcpy((char *)g + (size_t)*dn * sz, *src, (size_t)*sn * sz);
    *dst = g;
    *dn += *sn;
    free(*src);
    *src = NULL;
    *sn = 0;
    return 1;
}

rtp_status rtp_scene_append(rtp_scene *dst, rtp_scene *src, const char *label, rtp_error *err)
{
    if (!dst->object_count && !dst->camera_count && !dst->warning_count && !dst->source) {
        rtp_scene_free(dst);
        *dst = *src;
        rtp_scene_init(src);
        return RTP_OK;
    }
    if (dst->frame_count > 1 && src->frame_count > 1) {
        if (dst->frame_count != src->frame_count)
            return rtp_fail(err, RTP_ERR_USAGE,
                            "layer %s: %u frames where the layers before it have %u: animated layers need the same "
                            "frame count (a single-frame layer holds for every frame)",
                            label, src->frame_count, dst->frame_count);
        if (!(fabs(src->seconds_per_frame - dst->seconds_per_frame) <= 1e-9 * dst->seconds_per_frame))
            return rtp_fail(err, RTP_ERR_USAGE,
                            "layer %s: a frame every %.9g s where the layers before it have one every %.9g s: "
                            "animated layers need the same rate",
                            label, src->seconds_per_frame, dst->seconds_per_frame);
    }
    rtp_status st = RTP_OK;
    if (dst->frame_count == 1 && src->frame_count > 1)
        st = hold_pose(dst, src->frame_count, src->seconds_per_frame, err);
    else if (src->frame_count == 1 && dst->frame_count > 1)
        st = hold_pose(src, dst->frame_count, dst->seconds_per_frame, err);
    if (st) return st;
    size_t ls = dst->source ? strlen(dst->source) : 0, lr = src->source ? strlen(src->source) : 0;
    char *joined = malloc(ls + lr + 2);
    if (!joined || !move_array((void **)&dst->objects, &dst->object_count, (void **)&src->objects,
                               &src->object_count, sizeof *dst->objects) ||
        !move_array((void **)&dst->cameras, &dst->camera_count, (void **)&src->cameras, &src->camera_count,
                    sizeof *dst->cameras) ||
        !move_array((void **)&dst->warnings, &dst->warning_count, (void **)&src->warnings, &src->warning_count,
                    sizeof *dst->warnings)) {
        free(joined);
        return rtp_fail(err, RTP_ERR_NOMEM, "out of memory adding layer %s", label);
    }
    snprintf(joined, ls + lr + 2, "%s%s%s", ls ? dst->source : "", ls && lr ? " " : "", lr ? src->source : "");
    free(dst->source);
    dst->source = joined;
    return RTP_OK;
}

int rtp_scene_frame_bounds(const rtp_scene *s, uint32_t frame, float bmin[3], float bmax[3])
{
    for (int k = 0; k < 3; k++) {
        bmin[k] = INFINITY;
        bmax[k] = -INFINITY;
    }
    for (uint32_t i = 0; i < s->object_count; i++) {
        const rtp_object *o = &s->objects[i];
        if (o->frames)
            rtp_bounds_grow(bmin, bmax, o->frames[frame].positions, o->frames[frame].vertex_count);
        else
            rtp_bounds_grow(bmin, bmax, rtp_object_frame(s, o, frame), o->vertex_count);
    }
    return bmin[0] <= bmax[0];
}

int rtp_scene_bounds(const rtp_scene *s, float bmin[3], float bmax[3])
{
    int any = 0;
    for (uint32_t f = 0; f < s->frame_count; f++) {
        float a[3], b[3];
        if (!rtp_scene_frame_bounds(s, f, a, b)) continue;
        if (!any) {
            memcpy(bmin, a, sizeof a);
            memcpy(bmax, b, sizeof b);
            any = 1;
        } else
            for (int k = 0; k < 3; k++) {
                bmin[k] = fminf(bmin[k], a[k]);
                bmax[k] = fmaxf(bmax[k], b[k]);
            }
    }
    return any;
}

/* ---- affine fitting ---------------------------------------------------- */

/* Jacobi eigen-decomposition of a symmetric n x n matrix (n <= 4): a is
 * destroyed, eigenvalues in w, eigenvectors in the columns of v. */
static void jacobi_eigen(int n, double a[4][4], double w[4], double v[4][4])
{
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++) v[i][j] = i == j;
    for (int sweep = 0; sweep < 64; sweep++) {
        double off = 0;
        for (int p = 0; p < n; p++)
            for (int q = p + 1; q < n; q++) off += a[p][q] * a[p][q];
        if (off < 1e-300) break;
        for (int p = 0; p < n; p++)
            for (int q = p + 1; q < n; q++) {
                if (fabs(a[p][q]) < 1e-300) continue;
                double theta = (a[q][q] - a[p][p]) / (2 * a[p][q]);
                double t = (theta >= 0 ? 1 : -1) / (fabs(theta) + sqrt(theta * theta + 1));
                double c = 1 / sqrt(t * t + 1), s = t * c;
                for (int k = 0; k < n; k++) {
                    double akp = a[k][p], akq = a[k][q];
                    a[k][p] = c * akp - s * akq;
                    a[k][q] = s * akp + c * akq;
                }
                for (int k = 0; k < n; k++) {
                    double apk = a[p][k], aqk = a[q][k];
                    a[p][k] = c * apk - s * aqk;
                    a[q][k] = s * apk + c * aqk;
                }
                for (int k = 0; k < n; k++) {
                    double vkp = v[k][p], vkq = v[k][q];
                    v[k][p] = c * vkp - s * vkq;
                    v[k][q] = s * vkp + c * vkq;
                }
            }
    }
    for (int i = 0; i < n; i++) w[i] = a[i][i];
}

static double max_residual(const float *src, const float *dst, uint32_t n, const float m[12])
{
    double worst = 0;
    for (uint32_t i = 0; i < n; i++) {
        float q[3];
        rtp_xform_point(m, src + (size_t)i * 3, q);
        for (int k = 0; k < 3; k++) {
            double d = fabs((double)q[k] - dst[(size_t)i * 3 + k]);
            if (d > worst || d != d) worst = d != d ? INFINITY : d;
        }
    }
    return worst;
}

/* Similarity (rotation, uniform scale, translation) by Horn's quaternion
 * method: robust when the source is planar or collinear, where the affine
 * normal equations are singular. */
static void fit_similarity(const double cs[3], const double cd[3], const double sxy[3][3], double var_s,
                           float out[12])
{
    double N[4][4] = {
        {sxy[0][0] + sxy[1][1] + sxy[2][2], sxy[1][2] - sxy[2][1], sxy[2][0] - sxy[0][2], sxy[0][1] - sxy[1][0]},
        {0, sxy[0][0] - sxy[1][1] - sxy[2][2], sxy[0][1] + sxy[1][0], sxy[2][0] + sxy[0][2]},
        {0, 0, -sxy[0][0] + sxy[1][1] - sxy[2][2], sxy[1][2] + sxy[2][1]},
        {0, 0, 0, -sxy[0][0] - sxy[1][1] + sxy[2][2]},
    };
    for (int i = 0; i < 4; i++)
        for (int j = 0; j < i; j++) N[i][j] = N[j][i];
    double w[4], v[4][4];
    jacobi_eigen(4, N, w, v);
    int best = 0;
    for (int i = 1; i < 4; i++)
        if (w[i] > w[best]) best = i;
    double qw = v[0][best], qx = v[1][best], qy = v[2][best], qz = v[3][best];
    double R[3][3] = {
        {1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy)},
        {2 * (qx * qy + qw * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qw * qx)},
        {2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx * qx + qy * qy)},
    };
    /* scale = trace(R^T Sxy) / var_s (sxy[a][b] = sum src_a * dst_b). */
    double tr = 0;
    for (int a = 0; a < 3; a++)
        for (int b = 0; b < 3; b++) tr += R[b][a] * sxy[a][b];
    double scale = var_s > 0 ? tr / var_s : 1.0;
    for (int r = 0; r < 3; r++) {
        double t = cd[r];
        for (int c = 0; c < 3; c++) {
            out[r * 4 + c] = (float)(scale * R[r][c]);
            t -= scale * R[r][c] * cs[c];
        }
        out[r * 4 + 3] = (float)t;
    }
}

double rtp_fit_affine(const float *src, const float *dst, uint32_t n, float out[12])
{
    double cs[3] = {0, 0, 0}, cd[3] = {0, 0, 0};
    for (uint32_t i = 0; i < n; i++)
        for (int k = 0; k < 3; k++) {
            cs[k] += src[(size_t)i * 3 + k];
            cd[k] += dst[(size_t)i * 3 + k];
        }
    for (int k = 0; k < 3; k++) {
        cs[k] /= n ? n : 1;
        cd[k] /= n ? n : 1;
    }
    /* Centred second moments. */
    double sxx[3][3] = {{0}}, sxy[3][3] = {{0}};
    for (uint32_t i = 0; i < n; i++) {
        double a[3], b[3];
        for (int k = 0; k < 3; k++) {
            a[k] = src[(size_t)i * 3 + k] - cs[k];
            b[k] = dst[(size_t)i * 3 + k] - cd[k];
        }
        for (int r = 0; r < 3; r++)
            for (int c = 0; c < 3; c++) {
                sxx[r][c] += a[r] * a[c];
                sxy[r][c] += a[r] * b[c];
            }
    }
    double A[4][4] = {{0}}, w[4], V[4][4];
    for (int r = 0; r < 3; r++)
        for (int c = 0; c < 3; c++) A[r][c] = sxx[r][c];
    jacobi_eigen(3, A, w, V);
    double wmax = fmax(w[0], fmax(w[1], w[2]));
    double wmin = fmin(w[0], fmin(w[1], w[2]));
    float m[12];
    if (n >= 4 && wmax > 0 && wmin > wmax * 1e-10) {
        /* M = Sxy^T Sxx^-1 via the eigen-decomposition (Sxx symmetric). */
        double inv[3][3];
        for (int r = 0; r < 3; r++)
            for (int c = 0; c < 3; c++) {
                double acc = 0;
                for (int k = 0; k < 3; k++) acc += V[r][k] * V[c][k] / w[k];
                inv[r][c] = acc;
            }
        for (int r = 0; r < 3; r++) {
            double t = cd[r];
            for (int c = 0; c < 3; c++) {
                double acc = 0;
                for (int k = 0; k < 3; k++) acc += sxy[k][r] * inv[k][c];
                m[r * 4 + c] = (float)acc;
                t -= acc * cs[c];
            }
            m[r * 4 + 3] = (float)t;
        }
    } else {
        fit_similarity(cs, cd, sxy, sxx[0][0] + sxx[1][1] + sxx[2][2], m);
    }
    double res = max_residual(src, dst, n, m);
    /* When an exact identity or pure translation reproduces the data better
     * than the least-squares matrix (rounding), prefer it. */
    float t[12] = {1, 0, 0, (float)(cd[0] - cs[0]), 0, 1, 0, (float)(cd[1] - cs[1]), 0, 0, 1, (float)(cd[2] - cs[2])};
    double rt = max_residual(src, dst, n, t);
    if (rt <= res) {
        memcpy(m, t, sizeof t);
        res = rt;
    }
    memcpy(out, m, sizeof m);
    return res;
}

/* ---- classification ---------------------------------------------------- */

static int same_topology(const rtp_frame_mesh *a, const rtp_frame_mesh *b)
{
    return a->vertex_count == b->vertex_count && a->triangle_count == b->triangle_count &&
           memcmp(a->indices, b->indices, (size_t)a->triangle_count * 3 * sizeof(uint32_t)) == 0;
}

/* Objects whose importer filled per-frame meshes with a fixed topology are
 * folded into the fixed-topology representation. */
static rtp_status fold_frames(rtp_scene *s, rtp_object *o, rtp_error *err)
{
    for (uint32_t f = 1; f < s->frame_count; f++)
        if (!same_topology(&o->frames[0], &o->frames[f])) return RTP_OK;
    uint32_t nv = o->frames[0].vertex_count;
    float *pos = malloc((size_t)s->frame_count * nv * 3 * sizeof(float) + 1);
    if (!pos) return rtp_fail(err, RTP_ERR_NOMEM, "object '%s': out of memory", o->name);
    for (uint32_t f = 0; f < s->frame_count; f++) {
        if (nv) memcpy(pos + (size_t)f * nv * 3, o->frames[f].positions, (size_t)nv * 3 * sizeof(float)); /* empty frames hold NULL */
        free(o->frames[f].positions);
        if (f) free(o->frames[f].indices);
    }
    o->vertex_count = nv;
    o->triangle_count = o->frames[0].triangle_count;
    o->indices = o->frames[0].indices;
    o->positions = pos;
    free(o->frames);
    o->frames = NULL;
    return RTP_OK;
}

rtp_status rtp_scene_classify(rtp_scene *s, double tolerance, rtp_error *err)
{
    for (uint32_t i = 0; i < s->object_count; i++) {
        rtp_object *o = &s->objects[i];
        free(o->transforms);
        o->transforms = NULL;
        o->fit_error = 0;
        if (o->frames) {
            rtp_status st = fold_frames(s, o, err);
            if (st) return st;
            if (o->frames) {
                o->cls = RTP_CLASS_TOPOLOGY;
                continue;
            }
        }
        if (o->single_frame) {
            o->cls = RTP_CLASS_STATIC;
            continue;
        }
        const uint64_t nf = (uint64_t)o->vertex_count * 3;
        const float *base = o->positions;
        /* Static: no vertex of any frame further than tolerance from frame 0. */
        double worst_static = 0;
        for (uint32_t f = 1; f < s->frame_count && worst_static <= tolerance; f++) {
            const float *p = rtp_object_frame(s, o, f);
            if (tolerance == 0) {
                if (memcmp(p, base, nf * sizeof(float)) != 0) worst_static = INFINITY;
                continue;
            }
            for (uint64_t k = 0; k < nf; k++) {
                double d = fabs((double)p[k] - base[k]);
                if (d > worst_static) worst_static = d;
            }
        }
        if (worst_static <= tolerance) {
            o->cls = RTP_CLASS_STATIC;
            o->fit_error = worst_static;
            continue;
        }
        /* Rigid: an affine transform per frame within tolerance. */
        float *xf = malloc((size_t)s->frame_count * 12 * sizeof(float));
        if (!xf) return rtp_fail(err, RTP_ERR_NOMEM, "object '%s': out of memory", o->name);
        static const float ident[12] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0};
        memcpy(xf, ident, sizeof ident);
        double worst = 0;
        int rigid = o->vertex_count > 0;
        for (uint32_t f = 1; f < s->frame_count && rigid; f++) {
            double r = rtp_fit_affine(base, rtp_object_frame(s, o, f), o->vertex_count, xf + (size_t)f * 12);
            if (!(r <= tolerance)) rigid = 0;
            if (r > worst) worst = r;
        }
        if (rigid) {
            o->cls = RTP_CLASS_RIGID;
            o->transforms = xf;
            o->fit_error = worst;
        } else {
            free(xf);
            o->cls = RTP_CLASS_DEFORMING;
        }
    }
    return RTP_OK;
}
