/* render.c - camera, eye-light shading and the primary-ray loop. */
#include "rtp_render.h"
#include "rtp_reference.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static double now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

static void sub3(const float a[3], const float b[3], float o[3]) { o[0] = a[0] - b[0], o[1] = a[1] - b[1], o[2] = a[2] - b[2]; }
static void cross3(const float a[3], const float b[3], float o[3])
{
    o[0] = a[1] * b[2] - a[2] * b[1];
    o[1] = a[2] * b[0] - a[0] * b[2];
    o[2] = a[0] * b[1] - a[1] * b[0];
}
static float dot3(const float a[3], const float b[3]) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
static void norm3(float a[3])
{
    float l = sqrtf(dot3(a, a));
    if (l > 0) a[0] /= l, a[1] /= l, a[2] /= l;
}

void rtp_view_auto(const float b[6], float aspect, rtp_view *v)
{
    float c[3] = {(b[0] + b[3]) * 0.5f, (b[1] + b[4]) * 0.5f, (b[2] + b[5]) * 0.5f};
    float e[3] = {b[3] - b[0], b[4] - b[1], b[5] - b[2]};
    float r = 0.5f * sqrtf(dot3(e, e));
    if (!(r > 0)) r = 1;
    float dir[3] = {0.45f, 0.35f, 1.0f};
    norm3(dir);
    v->fov_y_deg = 40.0f;
    float half = v->fov_y_deg * 0.5f * 3.14159265f / 180.0f;
    if (aspect < 1) half = atanf(tanf(half) * aspect); /* narrow images: fit horizontally */
    float dist = r / sinf(half) * 1.02f;
    for (int k = 0; k < 3; k++) {
        v->target[k] = c[k];
        v->eye[k] = c[k] + dir[k] * dist;
        v->up[k] = k == 1;
    }
}

rtp_status rtp_view_parse(const char *s, rtp_view *v, rtp_error *err)
{
    float f[10];
    const char *p = s;
    for (int i = 0; i < 10; i++) {
        char *end;
        f[i] = strtof(p, &end);
        if (end == p || !isfinite(f[i])) return rtp_fail(err, RTP_ERR_USAGE, "--camera: value %d of '%s' is not a number", i + 1, s);
        p = end;
        if (i < 9) {
            if (*p != ',') return rtp_fail(err, RTP_ERR_USAGE, "--camera: expected 10 comma-separated numbers: ex,ey,ez,tx,ty,tz,ux,uy,uz,fov");
            p++;
        }
    }
    if (*p) return rtp_fail(err, RTP_ERR_USAGE, "--camera: trailing text after 10 numbers");
    memcpy(v->eye, f, 12);
    memcpy(v->target, f + 3, 12);
    memcpy(v->up, f + 6, 12);
    v->fov_y_deg = f[9];
    float d[3], x[3];
    sub3(v->target, v->eye, d);
    cross3(d, v->up, x);
    if (dot3(d, d) == 0 || dot3(x, x) == 0 || !(f[9] > 0 && f[9] < 180))
        return rtp_fail(err, RTP_ERR_USAGE, "--camera: eye equals target, up is parallel to the view, or fov outside (0,180)");
    return RTP_OK;
}

rtp_status rtp_image_alloc(rtp_image *img, uint32_t w, uint32_t h, rtp_error *err)
{
    memset(img, 0, sizeof *img);
    size_t n = (size_t)w * h;
    img->width = w;
    img->height = h;
    img->rgb = malloc(n * 3 * sizeof(float) + 1);
    img->depth = malloc(n * sizeof(float) + 1);
    img->normal = malloc(n * 3 * sizeof(float) + 1);
    img->prim = malloc(n * sizeof(uint32_t) + 1);
    if (!img->rgb || !img->depth || !img->normal || !img->prim) {
        rtp_image_free(img);
        return rtp_fail(err, RTP_ERR_NOMEM, "out of memory for a %ux%u image", w, h);
    }
    return RTP_OK;
}

void rtp_image_free(rtp_image *img)
{
    free(img->rgb);
    free(img->depth);
    free(img->normal);
    free(img->prim);
    memset(img, 0, sizeof *img);
}

static float srgb(float x)
{
    x = x < 0 ? 0 : x > 1 ? 1 : x;
    return x <= 0.0031308f ? 12.92f * x : 1.055f * powf(x, 1 / 2.4f) - 0.055f;
}

int rtp_shade_parse(const char *s)
{
    static const char *names[] = {"eyelight", "normal", "depth", "ao", "shadow"};
    for (int i = 0; i < 5; i++)
        if (strcmp(s, names[i]) == 0) return i;
    return -1;
}

void rtp_vertex_normals(const float *pos, uint32_t nv, const uint32_t *tris, uint32_t nt, float *out)
{
    memset(out, 0, (size_t)nv * 12);
    for (uint32_t t = 0; t < nt; t++) {
        const uint32_t *v = tris + (size_t)t * 3;
        float e1[3], e2[3], n[3];
        sub3(pos + (size_t)v[1] * 3, pos + (size_t)v[0] * 3, e1);
        sub3(pos + (size_t)v[2] * 3, pos + (size_t)v[0] * 3, e2);
        cross3(e1, e2, n); /* length = twice the area: area weighting */
        for (int k = 0; k < 3; k++)
            for (int c = 0; c < 3; c++) out[(size_t)v[k] * 3 + c] += n[c];
    }
    for (uint32_t i = 0; i < nv; i++) norm3(out + (size_t)i * 3);
}

/* Moves a hit point off its surface along the normal by a few float ULPs of
 * its own magnitude (Wächter and Binder, Ray Tracing Gems ch. 6), so a
 * secondary ray does not re-hit the triangle it starts on, at any distance
 * from the origin. */
static void offset_origin(const float p[3], const float n[3], float out[3])
{
    const float origin = 1.0f / 32.0f, float_scale = 1.0f / 65536.0f, int_scale = 256.0f;
    for (int k = 0; k < 3; k++) {
        int of = (int)(int_scale * n[k]);
        union { float f; int32_t i; } u = {p[k]};
        u.i += (p[k] < 0) ? -of : of;
        out[k] = fabsf(p[k]) < origin ? p[k] + float_scale * n[k] : u.f;
    }
}

/* A small counter-based hash: deterministic noise for AO directions. */
static uint32_t hash32(uint32_t x)
{
    x ^= x >> 16;
    x *= 0x7feb352dU;
    x ^= x >> 15;
    x *= 0x846ca68bU;
    x ^= x >> 16;
    return x;
}

static int trace(const rtp_geometry *g, int precise, const rtp_ray *r, rtp_hit *hit)
{
    if (!g->node_count) return 0;
    return precise ? rtp_bvh_intersect1_precise(g->nodes, g->positions, g->triangles, r, hit)
                   : rtp_bvh_intersect1(g->nodes, g->positions, g->triangles, r, hit);
}

void rtp_render(const rtp_geometry *g, const rtp_view *v, const rtp_render_options *opt, rtp_image *img,
                rtp_render_stats *stats)
{
    const uint32_t w = img->width, h = img->height;
    const float diag = opt->scene_diagonal > 0 ? opt->scene_diagonal : 1.0f;
    const uint32_t ao_n = opt->ao_samples ? opt->ao_samples : 8;
    float light[3] = {opt->light_dir[0], opt->light_dir[1], opt->light_dir[2]};
    if (dot3(light, light) == 0) light[0] = 0.4f, light[1] = 1.0f, light[2] = 0.6f;
    norm3(light);
    float fwd[3], right[3], up[3];
    sub3(v->target, v->eye, fwd);
    norm3(fwd);
    cross3(fwd, v->up, right);
    norm3(right);
    cross3(right, fwd, up);
    const float th = tanf(v->fov_y_deg * 0.5f * 3.14159265f / 180.0f);
    const float tw = th * (float)w / (float)h;
    uint64_t hits = 0, secondary = 0;
    double t0 = now_ms();
#pragma omp parallel for schedule(dynamic, 4) reduction(+ : hits, secondary)
    for (uint32_t y = 0; y < h; y++) {
        for (uint32_t x = 0; x < w; x++) {
            size_t px = (size_t)y * w + x;
            float sx = (2 * (x + 0.5f) / w - 1) * tw, sy = (1 - 2 * (y + 0.5f) / h) * th;
            rtp_ray r;
            for (int k = 0; k < 3; k++) {
                r.org[k] = v->eye[k];
                r.dir[k] = fwd[k] + sx * right[k] + sy * up[k];
            }
            r.tmin = 0;
            r.tmax = INFINITY;
            rtp_hit hit;
            hit.prim = RTP_NO_HIT;
            int got = trace(g, opt->precise, &r, &hit);
            float *c = img->rgb + px * 3;
            float *nrm = img->normal + px * 3;
            if (!got) {
                /* A quiet vertical gradient for the background. */
                float b = 0.10f + 0.08f * (float)y / h;
                c[0] = srgb(b), c[1] = srgb(b), c[2] = srgb(b * 1.2f);
                img->depth[px] = INFINITY;
                img->prim[px] = RTP_NO_HIT;
                nrm[0] = nrm[1] = nrm[2] = 0;
                continue;
            }
            hits++;
            const uint32_t *t = g->triangles + (size_t)hit.prim * 3;
            const float *p0 = g->positions + (size_t)t[0] * 3, *p1 = g->positions + (size_t)t[1] * 3,
                        *p2 = g->positions + (size_t)t[2] * 3;
            float e1[3], e2[3], ng[3], n[3];
            sub3(p1, p0, e1);
            sub3(p2, p0, e2);
            cross3(e1, e2, ng);
            norm3(ng);
            if (dot3(ng, r.dir) > 0) ng[0] = -ng[0], ng[1] = -ng[1], ng[2] = -ng[2]; /* face the viewer */
            memcpy(n, ng, 12);
            if (g->normals) {
                const float *n0 = g->normals + (size_t)t[0] * 3, *n1 = g->normals + (size_t)t[1] * 3,
                            *n2 = g->normals + (size_t)t[2] * 3;
                float w0 = 1 - hit.u - hit.v;
                for (int k = 0; k < 3; k++) n[k] = w0 * n0[k] + hit.u * n1[k] + hit.v * n2[k];
                norm3(n);
                if (dot3(n, ng) < 0) n[0] = -n[0], n[1] = -n[1], n[2] = -n[2];
            }
            float dl = sqrtf(dot3(r.dir, r.dir));
            memcpy(nrm, n, 12);
            img->depth[px] = hit.t * dl;
            img->prim[px] = hit.prim;
            float dirn[3] = {r.dir[0] / dl, r.dir[1] / dl, r.dir[2] / dl};
            float lam = fabsf(dot3(n, dirn));
            float base[3] = {0.80f, 0.74f, 0.62f};
            float hp[3], org[3];
            for (int k = 0; k < 3; k++) hp[k] = r.org[k] + r.dir[k] * hit.t;
            if (opt->shade == RTP_SHADE_NORMAL) {
                for (int k = 0; k < 3; k++) c[k] = srgb(0.5f + 0.5f * n[k]);
            } else if (opt->shade == RTP_SHADE_DEPTH) {
                float d = 1 - hit.t * dl / (2 * diag);
                c[0] = c[1] = c[2] = srgb(d);
            } else if (opt->shade == RTP_SHADE_AO) {
                offset_origin(hp, ng, org);
                /* Orthonormal basis around n (Duff et al. 2017). */
                float sgn = n[2] >= 0 ? 1.0f : -1.0f, a = -1.0f / (sgn + n[2]), b = n[0] * n[1] * a;
                float tx[3] = {1 + sgn * n[0] * n[0] * a, sgn * b, -sgn * n[0]};
                float ty[3] = {b, sgn + n[1] * n[1] * a, -n[1]};
                uint32_t open = 0;
                for (uint32_t sidx = 0; sidx < ao_n; sidx++) {
                    uint32_t hsh = hash32((uint32_t)px * 9781u + sidx * 6271u + opt->seed * 31337u);
                    float u1 = (hsh & 0xFFFF) / 65536.0f, u2 = (hsh >> 16) / 65536.0f;
                    float rr = sqrtf(u1), phi = 6.2831853f * u2; /* cosine-distributed */
                    float lx = rr * cosf(phi), ly = rr * sinf(phi), lz = sqrtf(fmaxf(0.0f, 1 - u1));
                    rtp_ray sr;
                    memcpy(sr.org, org, 12);
                    for (int k = 0; k < 3; k++) sr.dir[k] = lx * tx[k] + ly * ty[k] + lz * n[k];
                    sr.tmin = 0;
                    sr.tmax = 0.25f * diag;
                    if (dot3(sr.dir, ng) <= 0) continue; /* below the geometric surface: occluded */
                    open += !rtp_bvh_occluded1(g->nodes, g->positions, g->triangles, &sr);
                }
                secondary += ao_n;
                float k = (float)open / ao_n;
                for (int q = 0; q < 3; q++) c[q] = srgb(base[q] * (0.1f + 0.9f * k));
            } else if (opt->shade == RTP_SHADE_SHADOW) {
                float nl = dot3(n, light);
                float lit = 0;
                if (nl > 0 && dot3(ng, light) > 0) {
                    rtp_ray sr;
                    offset_origin(hp, ng, sr.org);
                    memcpy(sr.dir, light, 12);
                    sr.tmin = 0;
                    sr.tmax = INFINITY;
                    lit = rtp_bvh_occluded1(g->nodes, g->positions, g->triangles, &sr) ? 0 : nl;
                    secondary++;
                }
                for (int q = 0; q < 3; q++) c[q] = srgb(base[q] * (0.15f + 0.85f * lit));
            } else {
                float k = 0.12f + 0.88f * lam;
                for (int q = 0; q < 3; q++) c[q] = srgb(base[q] * k);
            }
        }
    }
    if (stats) {
        stats->rays = (uint64_t)w * h;
        stats->hits = hits;
        stats->secondary_rays = secondary;
        stats->trace_ms = now_ms() - t0;
    }
}
