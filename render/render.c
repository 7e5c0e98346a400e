/* render.c - camera, eye-light shading and the primary-ray loop. */
#include "rtp_render.h"
#include "rtp_reference.h"
#include "rtp_wide.h"
#include "rtp_scene.h"

#include <math.h>
#include <omp.h>
#include <pthread.h>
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
    /* Written by the first frame's trace: one buffer in huge pages where the
     * system gives them saves it the page faults (640x480: 9.8 MB, ~20 ms in
     * a VM). rgb owns it; the other planes follow, 64-byte aligned. */
    const size_t p3 = (n * 12 + 63) & ~(size_t)63, p1 = (n * 4 + 63) & ~(size_t)63;
    uint8_t *mem = n <= SIZE_MAX / 64 ? rtp_big_alloc(2 * p3 + 2 * p1) : NULL;
    if (!mem) {
        memset(img, 0, sizeof *img);
        return rtp_fail(err, RTP_ERR_NOMEM, "out of memory for a %ux%u image", w, h);
    }
    img->rgb = (float *)mem;
    img->normal = (float *)(mem + p3);
    img->depth = (float *)(mem + 2 * p3);
    img->prim = (uint32_t *)(mem + 2 * p3 + p1);
    return RTP_OK;
}

void rtp_image_free(rtp_image *img)
{
    rtp_big_free(img->rgb); /* the planes' one buffer (rtp_image_alloc) */
    memset(img, 0, sizeof *img);
}

/* sRGB encoding through a table of the exact curve at 1/4096 steps,
 * interpolated: within 2e-5 of the formula everywhere (the curve bends most
 * near 0.003), far below an 8-bit step (3.9e-3), and a tenth of powf's cost,
 * which at three calls a pixel had been a fifth of a 1M-pixel frame. */
#define SRGB_STEPS 4096
static float srgb_table[SRGB_STEPS + 2];
static pthread_once_t srgb_once = PTHREAD_ONCE_INIT;

static void srgb_init(void)
{
    for (int i = 0; i <= SRGB_STEPS; i++) {
        const double x = (double)i / SRGB_STEPS;
        srgb_table[i] = (float)(x <= 0.0031308 ? 12.92 * x : 1.055 * pow(x, 1 / 2.4) - 0.055);
    }
    srgb_table[SRGB_STEPS + 1] = srgb_table[SRGB_STEPS];
}

static inline float srgb(float x)
{
    x = x > 0 ? x : 0; /* NaN to 0 too */
    x = x < 1 ? x : 1;
    const float f = x * SRGB_STEPS;
    const int i = (int)f;
    return srgb_table[i] + (f - (float)i) * (srgb_table[i + 1] - srgb_table[i]);
}

int rtp_shade_parse(const char *s)
{
    static const char *names[] = {"eyelight", "normal", "depth", "ao", "shadow"};
    for (int i = 0; i < 5; i++)
        if (strcmp(s, names[i]) == 0) return i;
    return -1;
}

/* Area-weighted vertex normals on every thread, bit for bit the serial
 * ones: thread k owns a contiguous range of vertices
 * (rtp_normals_compute_range walks all triangles in order and adds only to
 * the vertices it owns). Below ~64k triangles the serial loop wins. */
void rtp_vertex_normals(const float *pos, uint32_t nv, const uint32_t *tris, uint32_t nt, float *out)
{
    if (nt < (1u << 16)) {
        rtp_normals_compute(pos, nv, tris, nt, out);
        return;
    }
#pragma omp parallel
    {
        const uint64_t parts = (uint64_t)omp_get_num_threads(), k = (uint64_t)omp_get_thread_num();
        rtp_normals_compute_range(pos, (uint32_t)(nv * k / parts), (uint32_t)(nv * (k + 1) / parts), tris, nt, out);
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

static int bvh2_1(const rtp_geometry *g, const rtp_ray *r, rtp_hit *h)
{
    return rtp_bvh_intersect1(g->nodes, g->positions, g->triangles, r, h);
}
static int bvh2_precise_1(const rtp_geometry *g, const rtp_ray *r, rtp_hit *h)
{
    return rtp_bvh_intersect1_precise(g->nodes, g->positions, g->triangles, r, h);
}
static int bvh2_occ(const rtp_geometry *g, const rtp_ray *r)
{
    return rtp_bvh_occluded1(g->nodes, g->positions, g->triangles, r);
}
static uint32_t bvh2_occ_pk(const rtp_geometry *g, const rtp_ray_packet *pk, uint32_t *occ, rtp_packet_stats *st)
{
    return rtp_bvh_occluded_packet(g->nodes, g->positions, g->triangles, pk, occ, st);
}
static uint32_t bvh2_pk(const rtp_geometry *g, const rtp_ray_packet *pk, rtp_packet_hits *h, rtp_packet_stats *st)
{
    return rtp_bvh_intersect_packet(g->nodes, g->positions, g->triangles, pk, h, st);
}
static int bvh8_1(const rtp_geometry *g, const rtp_ray *r, rtp_hit *h) { return rtp_wide_intersect1(g->wide, r, h); }
static int bvh8_occ(const rtp_geometry *g, const rtp_ray *r) { return rtp_wide_occluded1(g->wide, r); }
static uint32_t bvh8_occ_pk(const rtp_geometry *g, const rtp_ray_packet *pk, uint32_t *occ, rtp_packet_stats *st)
{
    /* runs of 16 rays on the secondary kernel */
    return rtp_wide_occluded_packet(g->wide, pk, occ, st);
}
static uint32_t bvh8_pk(const rtp_geometry *g, const rtp_ray_packet *pk, rtp_packet_hits *h, rtp_packet_stats *st)
{
    /* 2x2: one node fetch per packet; 8x8 / 16x16: the BVH8 group kernel */
    return rtp_wide_intersect_packet(g->wide, g->positions, g->triangles, pk, h, st);
}
static int skd_1(const rtp_geometry *g, const rtp_ray *r, rtp_hit *h)
{
    return rtp_skd_intersect1(g->skd_nodes, g->skd_bmin, g->skd_bmax, g->positions, g->triangles, r, h);
}
static int skd_occ(const rtp_geometry *g, const rtp_ray *r)
{
    return rtp_skd_occluded1(g->skd_nodes, g->skd_bmin, g->skd_bmax, g->positions, g->triangles, r);
}
static uint32_t skd_pk(const rtp_geometry *g, const rtp_ray_packet *pk, rtp_packet_hits *h, rtp_packet_stats *st)
{
    return rtp_skd_intersect_packet(g->skd_nodes, g->skd_bmin, g->skd_bmax, g->positions, g->triangles, pk, h, st);
}
static int none_1(const rtp_geometry *g, const rtp_ray *r, rtp_hit *h)
{
    (void)g, (void)r, (void)h;
    return 0;
}
static int none_occ(const rtp_geometry *g, const rtp_ray *r)
{
    (void)g, (void)r;
    return 0;
}

rtp_tracer rtp_tracer_select(rtp_trace_kind kind, uint32_t packet, int precise)
{
    static const char *const names[4][4] = {{"none", "none", "none", "none"},
                                            {"bvh2 single", "bvh2 2x2", "bvh2 8x8", "bvh2 16x16"},
                                            {"bvh8 single", "bvh8 2x2", "bvh8 8x8", "bvh8 16x16"},
                                            {"skd single", "skd 2x2", "skd 8x8", "skd 16x16"}};
    rtp_tracer t;
    memset(&t, 0, sizeof t);
    const int size = packet >= 256 ? 3 : packet >= 64 ? 2 : packet >= 4 ? 1 : 0;
    t.tile = size == 3 ? 16 : size == 2 ? 8 : size == 1 ? 2 : 1;
    if (kind > RTP_TRACE_SKD) kind = RTP_TRACE_NONE;
    switch (kind) {
    case RTP_TRACE_BVH2:
        t.intersect1 = precise ? bvh2_precise_1 : bvh2_1, t.occluded1 = bvh2_occ, t.packet = bvh2_pk;
        t.occluded_packet = bvh2_occ_pk;
        break;
    case RTP_TRACE_BVH8: t.intersect1 = bvh8_1, t.occluded1 = bvh8_occ, t.packet = bvh8_pk, t.occluded_packet = bvh8_occ_pk; break;
    case RTP_TRACE_SKD: t.intersect1 = skd_1, t.occluded1 = skd_occ, t.packet = skd_pk; break;
    default: t.intersect1 = none_1, t.occluded1 = none_occ; break;
    }
    /* Packets have no double-precision kernel; an empty geometry none. */
    if (size == 0 || precise || kind == RTP_TRACE_NONE) t.packet = NULL, t.tile = 1;
    t.name = names[kind][t.packet ? size : 0];
    return t;
}

#define RTP_MAX_TILE 16 /* the largest packet's side */

/* A tile's traced rays, shaded together. */
typedef struct tile_hits {
    uint32_t n;
    uint32_t px[RTP_PACKET_MAX];                 /* ray index in the tile */
    rtp_hit hit[RTP_PACKET_MAX];                 /* prim RTP_NO_HIT: a miss */
    const struct rtp_geometry *geom[RTP_PACKET_MAX];
    uint32_t base[RTP_PACKET_MAX];
} tile_hits;

typedef struct frame_ctx {
    const rtp_geometry *g;
    const rtp_tracer *tr; /* one per geometry of the list, chosen once a frame */
    uint32_t geom_count;
    const rtp_render_options *opt;
    rtp_image *img;
    float eye[3], fwd[3], right[3], up[3], light[3];
    float tw, th, diag;
    uint32_t ao_n;
} frame_ctx;

/* Closest hit over the geometry list; *hg is the geometry hit and *base the
 * number of triangles before it (so image primitive ids are unique). */
static int trace(const frame_ctx *c, const rtp_ray *r, rtp_hit *hit, const rtp_geometry **hg, uint32_t *base)
{
    if (c->geom_count == 1) { /* the common case: no list walk */
        *hg = c->g;
        *base = 0;
        return c->tr[0].intersect1(c->g, r, hit);
    }
    int got = 0;
    uint32_t b = 0, i = 0;
    rtp_ray rr = *r;
    *hg = c->g;
    *base = 0;
    for (const rtp_geometry *x = c->g; x; b += x->triangle_count, x = x->next, i++) {
        rtp_hit h;
        h.prim = RTP_NO_HIT;
        if (c->tr[i].intersect1(x, &rr, &h)) {
            *hit = h;
            *hg = x;
            *base = b;
            rr.tmax = h.t;
            got = 1;
        }
    }
    return got;
}

/* A tile's secondary rays (AO, shadows): gathered while its pixels are
 * shaded, traced as any-hit packets of incoherent rays
 * (rtp_tracer.occluded_packet; the BVH8's secondary kernel takes runs of 16
 * rays: two pixels' eight AO samples, one origin each) once a packet is
 * full and when the tile is done. The pixels they shade wait in pend, and
 * sec_finish writes their colour from the count of rays that reached
 * nothing: the same answers as one occluded1 call per ray (the packets
 * answer ray by ray what occluded1 does), so the same images. */
typedef struct sec_pixel {
    float *col;
    float lit;     /* shadow: n.l, the light's weight when its ray is open */
    uint32_t open; /* rays that reached nothing */
    int ao;        /* 1: AO (colour from open / ao_n), 0: shadow */
} sec_pixel;

typedef struct sec_batch {
    rtp_ray_packet pk;
    uint16_t owner[RTP_PACKET_MAX]; /* the pend index of each ray */
    sec_pixel pend[RTP_MAX_TILE * RTP_MAX_TILE];
    uint32_t np;
} sec_batch;

static const float base_rgb[3] = {0.80f, 0.74f, 0.62f};

/* Traces the gathered rays through the geometry list: a ray is occluded
 * when any geometry occludes it, and one occluded leaves the packet before
 * the next geometry. */
static void sec_trace(const frame_ctx *c, sec_batch *b)
{
    rtp_ray_packet *pk = &b->pk;
    const uint32_t n = pk->size;
    if (!n) return;
    uint32_t occ[RTP_PACKET_MAX / 32] = {0};
    uint32_t i = 0;
    for (const rtp_geometry *x = c->g; x && i < c->geom_count; x = x->next, i++) {
        uint32_t o[RTP_PACKET_MAX / 32] = {0};
        if (c->tr[i].occluded_packet) {
            c->tr[i].occluded_packet(x, pk, o, NULL);
        } else {
            for (uint32_t k = 0; k < n; k++) {
                if (!(pk->active[k >> 5] >> (k & 31) & 1u)) continue;
                const rtp_ray r = rtp_packet_get(pk, k);
                if (c->tr[i].occluded1(x, &r)) o[k >> 5] |= 1u << (k & 31);
            }
        }
        uint32_t left = 0;
        for (uint32_t w = 0; w < RTP_PACKET_MAX / 32; w++) occ[w] |= o[w], pk->active[w] &= ~o[w], left |= pk->active[w];
        if (!left) break;
    }
    for (uint32_t k = 0; k < n; k++)
        if (!(occ[k >> 5] >> (k & 31) & 1u)) b->pend[b->owner[k]].open++;
    pk->size = 0;
    memset(pk->active, 0, sizeof pk->active);
}

static void sec_add(const frame_ctx *c, sec_batch *b, const rtp_ray *r, uint32_t owner)
{
    if (b->pk.size == RTP_PACKET_MAX) sec_trace(c, b);
    b->owner[b->pk.size] = (uint16_t)owner;
    rtp_packet_set(&b->pk, b->pk.size++, r);
}

/* The rest of the tile's rays, then the waiting pixels' colours. */
static void sec_finish(const frame_ctx *c, sec_batch *b)
{
    sec_trace(c, b);
    for (uint32_t i = 0; i < b->np; i++) {
        const sec_pixel *p = &b->pend[i];
        const float k = p->ao ? 0.1f + 0.9f * ((float)p->open / c->ao_n) : 0.15f + 0.85f * (p->open ? p->lit : 0);
        for (int q = 0; q < 3; q++) p->col[q] = srgb(base_rgb[q] * k);
    }
    b->np = 0;
}

static inline void background(uint32_t y, uint32_t h, float col[3])
{
    const float b = 0.10f + 0.08f * (float)y / h;
    col[0] = srgb(b), col[1] = srgb(b), col[2] = srgb(b * 1.2f);
}

/* Shades pixel (x, y) from its primary ray and hit; returns secondary rays
 * (AO and shadow pixels are finished by sec_finish, their rays in sb). */
static uint32_t shade(const frame_ctx *c, uint32_t x, uint32_t y, const rtp_ray *r, const rtp_hit *hit, int got,
                      const rtp_geometry *hg, uint32_t prim_base, sec_batch *sb)
{
    const rtp_geometry *g = hg;
    const rtp_render_options *opt = c->opt;
    rtp_image *img = c->img;
    const uint32_t w = img->width, h = img->height;
    size_t px = (size_t)y * w + x;
    float *col = img->rgb + px * 3;
    const int aovs = !opt->rgb_only;
    if (!got) {
        /* A quiet vertical gradient for the background (one row's colour:
         * the tile loop caches it, most pixels of a view miss). */
        background(y, h, col);
        if (aovs) {
            float *nrm = img->normal + px * 3;
            img->depth[px] = INFINITY;
            img->prim[px] = RTP_NO_HIT;
            nrm[0] = nrm[1] = nrm[2] = 0;
        }
        return 0;
    }
    uint32_t secondary = 0;
    const uint32_t *t = g->triangles + (size_t)hit->prim * 3;
    const float *p0 = g->positions + (size_t)t[0] * 3, *p1 = g->positions + (size_t)t[1] * 3,
                *p2 = g->positions + (size_t)t[2] * 3;
    float e1[3], e2[3], ng[3], n[3];
    sub3(p1, p0, e1);
    sub3(p2, p0, e2);
    cross3(e1, e2, ng);
    norm3(ng);
    if (dot3(ng, r->dir) > 0) ng[0] = -ng[0], ng[1] = -ng[1], ng[2] = -ng[2]; /* face the viewer */
    memcpy(n, ng, 12);
    if (g->normals) {
        const float *n0 = g->normals + (size_t)t[0] * 3, *n1 = g->normals + (size_t)t[1] * 3,
                    *n2 = g->normals + (size_t)t[2] * 3;
        float w0 = 1 - hit->u - hit->v;
        for (int k = 0; k < 3; k++) n[k] = w0 * n0[k] + hit->u * n1[k] + hit->v * n2[k];
        norm3(n);
        if (dot3(n, ng) < 0) n[0] = -n[0], n[1] = -n[1], n[2] = -n[2];
    }
    float dl = sqrtf(dot3(r->dir, r->dir));
    if (aovs) {
        memcpy(img->normal + px * 3, n, 12);
        img->depth[px] = hit->t * dl;
        img->prim[px] = prim_base + hit->prim;
    }
    float dirn[3] = {r->dir[0] / dl, r->dir[1] / dl, r->dir[2] / dl};
    float lam = fabsf(dot3(n, dirn));
    const float *base = base_rgb;
    float hp[3], org[3];
    for (int k = 0; k < 3; k++) hp[k] = r->org[k] + r->dir[k] * hit->t;
    if (opt->shade == RTP_SHADE_NORMAL) {
        for (int k = 0; k < 3; k++) col[k] = srgb(0.5f + 0.5f * n[k]);
    } else if (opt->shade == RTP_SHADE_DEPTH) {
        float d = 1 - hit->t * dl / (2 * c->diag);
        col[0] = col[1] = col[2] = srgb(d);
    } else if (opt->shade == RTP_SHADE_AO) {
        rtp_offset_ray_origin(hp, ng, org);
        /* Orthonormal basis around n (Duff et al. 2017). */
        float sgn = n[2] >= 0 ? 1.0f : -1.0f, a = -1.0f / (sgn + n[2]), b = n[0] * n[1] * a;
        float tx[3] = {1 + sgn * n[0] * n[0] * a, sgn * b, -sgn * n[0]};
        float ty[3] = {b, sgn + n[1] * n[1] * a, -n[1]};
        const uint32_t me = sb->np++;
        sb->pend[me] = (sec_pixel){col, 0, 0, 1};
        for (uint32_t sidx = 0; sidx < c->ao_n; sidx++) {
            uint32_t hsh = hash32((uint32_t)px * 9781u + sidx * 6271u + opt->seed * 31337u);
            float u1 = (hsh & 0xFFFF) / 65536.0f, u2 = (hsh >> 16) / 65536.0f;
            float rr = sqrtf(u1), phi = 6.2831853f * u2; /* cosine-distributed */
            float lx = rr * cosf(phi), ly = rr * sinf(phi), lz = sqrtf(fmaxf(0.0f, 1 - u1));
            rtp_ray sr;
            memcpy(sr.org, org, 12);
            for (int k = 0; k < 3; k++) sr.dir[k] = lx * tx[k] + ly * ty[k] + lz * n[k];
            sr.tmin = 0;
            sr.tmax = 0.25f * c->diag;
            if (dot3(sr.dir, ng) <= 0) continue; /* below the geometric surface: occluded */
            sec_add(c, sb, &sr, me);
        }
        secondary += c->ao_n;
    } else if (opt->shade == RTP_SHADE_SHADOW) {
        float nl = dot3(n, c->light);
        if (nl > 0 && dot3(ng, c->light) > 0) {
            rtp_ray sr;
            rtp_offset_ray_origin(hp, ng, sr.org);
            memcpy(sr.dir, c->light, 12);
            sr.tmin = 0;
            sr.tmax = INFINITY;
            const uint32_t me = sb->np++;
            sb->pend[me] = (sec_pixel){col, nl, 0, 0};
            sec_add(c, sb, &sr, me);
            secondary++;
        } else {
            for (int q = 0; q < 3; q++) col[q] = srgb(base[q] * 0.15f);
        }
    } else {
        float k = 0.12f + 0.88f * lam;
        for (int q = 0; q < 3; q++) col[q] = srgb(base[q] * k);
    }
    return secondary;
}

static void add_packet_stats(rtp_packet_stats *a, const rtp_packet_stats *b)
{
    a->packets += b->packets;
    a->invalid_rays += b->invalid_rays;
    a->frustum += b->frustum;
    a->no_frustum += b->no_frustum;
    a->octant_split += b->octant_split;
    a->octant_parts += b->octant_parts;
    a->small_fallback += b->small_fallback;
    a->frustum_culled += b->frustum_culled;
}

void rtp_render(const rtp_geometry *g, const rtp_view *v, const rtp_render_options *opt, rtp_image *img,
                rtp_render_stats *stats)
{
    pthread_once(&srgb_once, srgb_init);
    frame_ctx c;
    memset(&c, 0, sizeof c);
    c.g = g;
    c.opt = opt;
    c.img = img;
    const uint32_t w = img->width, h = img->height;
    c.diag = opt->scene_diagonal > 0 ? opt->scene_diagonal : 1.0f;
    c.ao_n = opt->ao_samples ? opt->ao_samples : 8;
    memcpy(c.light, opt->light_dir, 12);
    if (dot3(c.light, c.light) == 0) c.light[0] = 0.4f, c.light[1] = 1.0f, c.light[2] = 0.6f;
    norm3(c.light);
    memcpy(c.eye, v->eye, 12);
    sub3(v->target, v->eye, c.fwd);
    norm3(c.fwd);
    cross3(c.fwd, v->up, c.right);
    norm3(c.right);
    cross3(c.right, c.fwd, c.up);
    c.th = tanf(v->fov_y_deg * 0.5f * 3.14159265f / 180.0f);
    c.tw = c.th * (float)w / (float)h;
    /* The tracers, once: one per geometry of the list. Packets trace a lone
     * geometry; with further ones (the per-frame topology-changing objects)
     * every ray goes through the list as a single ray. */
    for (const rtp_geometry *x = g; x; x = x->next) c.geom_count++;
    rtp_tracer one[1], *tr = c.geom_count > 1 ? malloc(c.geom_count * sizeof *tr) : one;
    if (!tr) { /* out of memory for a few pointers: trace the first geometry alone */
        tr = one;
        c.geom_count = 1;
    }
    uint32_t gi = 0;
    for (const rtp_geometry *x = g; x && gi < c.geom_count; x = x->next, gi++)
        tr[gi] = rtp_tracer_select(x->kind, c.geom_count == 1 ? opt->packet : 1, opt->precise);
    c.tr = tr;
    const rtp_tracer *t0r = &tr[0];
    const int use_packets = t0r->packet != NULL;
    /* Single rays go tile by tile too (8x8): neighbouring rays visit the
     * same nodes, so a tile's rays find them in cache where a row's do not,
     * and a tile's hits are shaded together (below). */
    const uint32_t tile = use_packets ? t0r->tile : 8;
    const uint32_t tiles_x = (w + tile - 1) / tile, tiles_y = (h + tile - 1) / tile;
    uint64_t hits = 0, secondary = 0;
    rtp_packet_stats total;
    memset(&total, 0, sizeof total);
    double t0 = now_ms();
#pragma omp parallel reduction(+ : hits, secondary)
    {
        rtp_packet_stats local;
        memset(&local, 0, sizeof local);
        /* Per thread, on its stack (36 KB): the tile's rays, hits and what
         * the shading passes gather, and its secondary rays. */
        rtp_ray_packet pkb;
        rtp_packet_hits phb;
        tile_hits thb;
        sec_batch sbb;
        sbb.np = 0;
        sbb.pk.size = 0;
        memset(sbb.pk.active, 0, sizeof sbb.pk.active);
        rtp_ray_packet *pk = &pkb;
        rtp_packet_hits *ph = &phb;
        tile_hits *th = &thb;
#pragma omp for schedule(dynamic, 1)
        for (uint32_t ty = 0; ty < tiles_y; ty++) {
            for (uint32_t tx = 0; tx < tiles_x; tx++) {
                /* The tile's rays: ray i is pixel (i % tile, i / tile);
                 * pixels outside the image are inactive fillers. The
                 * screen coordinates are computed once per column and row
                 * of the tile. */
                float sxs[RTP_MAX_TILE], sys[RTP_MAX_TILE];
                for (uint32_t k = 0; k < tile; k++) {
                    const uint32_t x = tx * tile + k < w ? tx * tile + k : tx * tile;
                    const uint32_t y = ty * tile + k < h ? ty * tile + k : ty * tile;
                    sxs[k] = (2 * (x + 0.5f) / w - 1) * c.tw;
                    sys[k] = (1 - 2 * (y + 0.5f) / h) * c.th;
                }
                memset(pk->active, 0, sizeof pk->active);
                pk->size = tile * tile;
                for (uint32_t i = 0; i < tile * tile; i++) {
                    const uint32_t x = tx * tile + i % tile, y = ty * tile + i / tile;
                    const float sx = x < w && y < h ? sxs[i % tile] : sxs[0], sy = x < w && y < h ? sys[i / tile] : sys[0];
                    pk->ox[i] = c.eye[0], pk->oy[i] = c.eye[1], pk->oz[i] = c.eye[2];
                    pk->dx[i] = c.fwd[0] + sx * c.right[0] + sy * c.up[0];
                    pk->dy[i] = c.fwd[1] + sx * c.right[1] + sy * c.up[1];
                    pk->dz[i] = c.fwd[2] + sx * c.right[2] + sy * c.up[2];
                    pk->tmin[i] = 0;
                    pk->tmax[i] = INFINITY;
                    if (x < w && y < h) pk->active[i >> 5] |= 1u << (i & 31);
                }
                /* Trace: one packet, or the tile's rays one by one. */
                th->n = 0;
                if (use_packets) {
                    t0r->packet(g, pk, ph, &local);
                    for (uint32_t i = 0; i < tile * tile; i++) {
                        if (!(pk->active[i / 32] >> (i % 32) & 1)) continue;
                        th->px[th->n] = i;
                        th->hit[th->n] = (rtp_hit){ph->t[i], ph->u[i], ph->v[i], ph->prim[i]};
                        th->geom[th->n] = g;
                        th->base[th->n++] = 0;
                    }
                } else {
                    for (uint32_t i = 0; i < tile * tile; i++) {
                        if (!(pk->active[i / 32] >> (i % 32) & 1)) continue;
                        const rtp_ray r = rtp_packet_get(pk, i);
                        rtp_hit hit;
                        hit.prim = RTP_NO_HIT;
                        const rtp_geometry *hg;
                        uint32_t base;
                        if (!trace(&c, &r, &hit, &hg, &base)) hit.prim = RTP_NO_HIT;
                        th->px[th->n] = i;
                        th->hit[th->n] = hit;
                        th->geom[th->n] = hg;
                        th->base[th->n++] = base;
                    }
                }
                /* Shade in three passes: what the hits read (triangle
                 * indices, then their vertices and normals) is fetched for
                 * the whole tile first, so the cache misses overlap instead
                 * of following one another pixel by pixel (they had been a
                 * quarter of a 1M-triangle frame). */
                for (uint32_t k = 0; k < th->n; k++)
                    if (th->hit[k].prim != RTP_NO_HIT)
                        __builtin_prefetch(th->geom[k]->triangles + (size_t)th->hit[k].prim * 3);
                for (uint32_t k = 0; k < th->n; k++) {
                    if (th->hit[k].prim == RTP_NO_HIT) continue;
                    const rtp_geometry *hg = th->geom[k];
                    const uint32_t *t = hg->triangles + (size_t)th->hit[k].prim * 3;
                    for (int q = 0; q < 3; q++) {
                        __builtin_prefetch(hg->positions + (size_t)t[q] * 3);
                        if (hg->normals) __builtin_prefetch(hg->normals + (size_t)t[q] * 3);
                    }
                }
                float bg[RTP_MAX_TILE][3];
                for (uint32_t k = 0; k < tile && ty * tile + k < h; k++) background(ty * tile + k, h, bg[k]);
                for (uint32_t k = 0; k < th->n; k++) {
                    const uint32_t i = th->px[k], x = tx * tile + i % tile, y = ty * tile + i / tile;
                    const int got = th->hit[k].prim != RTP_NO_HIT;
                    if (!got && opt->rgb_only) {
                        memcpy(img->rgb + ((size_t)y * w + x) * 3, bg[i / tile], 12);
                        continue;
                    }
                    const rtp_ray r = rtp_packet_get(pk, i);
                    hits += got;
                    secondary += shade(&c, x, y, &r, &th->hit[k], got, th->geom[k], th->base[k], &sbb);
                }
                sec_finish(&c, &sbb);
            }
        }
#pragma omp critical
        add_packet_stats(&total, &local);
    }
    const char *tracer_name = t0r->name;
    if (tr != one) free(tr);
    if (stats) {
        stats->rays = (uint64_t)w * h;
        stats->hits = hits;
        stats->secondary_rays = secondary;
        stats->trace_ms = now_ms() - t0;
        stats->packets = total;
        stats->tracer = tracer_name;
    }
}
