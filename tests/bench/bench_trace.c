/* bench_trace.c - traversal throughput (measured, never asserted).
 *
 * Per mesh (the cloth sample's first frame, the 1M grid of
 * ../shared/BENCH-SCENES.md with its grazing camera, the PLY scans of
 * <shared>/static): three passes over the same tile order.
 *  1. primary rays at WxH (default 1024x1024) from a camera framing the
 *     mesh: single ray on BVH2, wide BVH8 and skd; 2x2, 8x8 and 16x16
 *     packets on BVH2 and skd; 2x2, 8x8 and 16x16 packets on the BVH8
 *     (modes 13, 14, 15); then (modes 16-20, listed last so older mode
 *     numbers stay valid) BVH2 packets of 4x2 and 4x4 rays, and the BVH8
 *     secondary packets (rtp_wide_intersect_secondary) of 2x2, 4x2, 4x4.
 *  2. ambient occlusion: one cosine-distributed ray per primary hit about
 *     the geometric normal, from the hit point moved off the surface with
 *     rtp_offset_ray_origin, tmax infinite, traced with any hit by every
 *     mode but the skd packets (closest hit there): single rays
 *     (occluded1), BVH2 packets (rtp_bvh_occluded_packet), BVH8 packets of
 *     every size (rtp_wide_occluded_packet, runs of 16 rays), Embree
 *     rtcOccluded1/4/8/16 (incoherent context).
 *  3. diffuse bounces: the same kind of rays with other directions,
 *     closest hit, every mode, Embree rtcIntersect1/4/8/16 (incoherent).
 * Every mode's answer is compared ray by ray with the BVH2 single-ray
 * reference (same primitive after mapping leaf order to the input order, t
 * within 1e-6 relative; occlusion bit for any hit); a mismatch count is
 * printed per mode. With RTPACK_WITH_EMBREE Embree 3 (default scene flags,
 * MEDIUM build) runs on the same rays and threads; the ratios rtpack/Embree
 * (primary: best large = the fastest 8x8 / 16x16 mode of the three
 * structures; secondary passes: the best single ray of ours against the
 * single-ray call, the best of all our modes against it and against
 * Embree's best packet call, and pairs of equal sizes) and Embree's hit
 * agreement. Ratios use the CPU-time estimate (cpu-est).
 *
 * Mrays/s = rays / wall time of the best of --reps passes over the image
 * (OpenMP, 16x16 tiles, dynamic schedule, --threads threads).
 *
 *   bench_trace [--threads N] [--size W] [--reps R] [--data DIR]
 *               [--meshes cloth,grid1m,bunny,horse] [--modes i,j,..]
 *               [--passes primary,ao,bounce] [--no-wide] [--no-ao]
 * (--passes without primary still traces its reference mode, unprinted:
 * the secondary rays start from its hits; --no-ao: primary only.)
 */
#include "bench_mesh.h"
#include "rtp_accel.h"
#include "rtp_skd.h"
#include "rtp_wide.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <omp.h>
#ifdef RTPACK_WITH_EMBREE
#include <embree3/rtcore.h>
#endif

static double now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static double cpu_now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

/* CPU seconds of the last run(): with a busy machine, rays per CPU-second
 * times the thread count estimates the uncontended throughput. */
static double g_last_cpu;

/* ---------------------------------------------------------------- scene */

typedef struct scene {
    bench_mesh m;
    rtp_bvh bvh;
    uint32_t *bidx;
    rtp_wide wide;
    rtp_skd skd;
    uint32_t *sidx;
    uint32_t W, H;
    float eye[3], fwd[3], right[3], up[3];
    float tw, th;
#ifdef RTPACK_WITH_EMBREE
    RTCDevice dev;
    RTCScene esc;
#endif
} scene;

static void cross3(const float a[3], const float b[3], float o[3])
{
    o[0] = a[1] * b[2] - a[2] * b[1], o[1] = a[2] * b[0] - a[0] * b[2], o[2] = a[0] * b[1] - a[1] * b[0];
}
static void norm3(float a[3])
{
    float l = sqrtf(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
    if (l > 0) a[0] /= l, a[1] /= l, a[2] /= l;
}

/* The renderer's framing (rtp_view_auto) and primary ray. */
static void camera(scene *s)
{
    float lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (uint32_t i = 0; i < s->m.nv; i++)
        for (int k = 0; k < 3; k++) {
            float x = s->m.pos[3 * (size_t)i + k];
            lo[k] = x < lo[k] ? x : lo[k], hi[k] = x > hi[k] ? x : hi[k];
        }
    float c[3], r = 0;
    for (int k = 0; k < 3; k++) c[k] = 0.5f * (lo[k] + hi[k]), r += (hi[k] - lo[k]) * (hi[k] - lo[k]);
    r = 0.5f * sqrtf(r);
    float dir[3] = {0.45f, 0.35f, 1.0f};
    float half = 20.0f * 3.14159265f / 180.0f, dist = r / sinf(half) * 1.02f;
    if (strcmp(s->m.name, "grid1m") == 0) {
        /* BENCH-SCENES.md's grazing view: direction (1,1,2), 45 degrees,
         * distance (D/2)/sin(22.5 deg), as rtplay --camera gets it. */
        dir[0] = 1, dir[1] = 1, dir[2] = 2;
        half = 22.5f * 3.14159265f / 180.0f;
        dist = r / sinf(half);
    }
    norm3(dir);
    float up0[3] = {0, 1, 0};
    for (int k = 0; k < 3; k++) s->eye[k] = c[k] + dir[k] * dist, s->fwd[k] = -dir[k];
    cross3(s->fwd, up0, s->right);
    norm3(s->right);
    cross3(s->right, s->fwd, s->up);
    s->th = tanf(half);
    s->tw = s->th * (float)s->W / (float)s->H;
}

static inline void primary(const scene *s, uint32_t x, uint32_t y, rtp_ray *r)
{
    float sx = (2 * (x + 0.5f) / s->W - 1) * s->tw, sy = (1 - 2 * (y + 0.5f) / s->H) * s->th;
    for (int k = 0; k < 3; k++) r->org[k] = s->eye[k], r->dir[k] = s->fwd[k] + sx * s->right[k] + sy * s->up[k];
    r->tmin = 0;
    r->tmax = INFINITY;
}

/* ----------------------------------------------------------------- modes */

enum {
    M_BVH1, M_WIDE1, M_SKD1, M_BVH4, M_BVH64, M_BVH256, M_SKD4, M_SKD64, M_SKD256,
    M_E1, M_E4, M_E8, M_E16, M_WIDE4, M_WIDE64, M_WIDE256,
    M_BVH8G, M_BVH16G, M_WIDE4S, M_WIDE8S, M_WIDE16S, M_COUNT
};
static const char *mode_name[M_COUNT] = {"bvh2 single", "wide8 single", "skd single", "bvh2 2x2", "bvh2 8x8",
                                         "bvh2 16x16", "skd 2x2", "skd 8x8", "skd 16x16", "embree rtcIntersect1",
                                         "embree rtcIntersect4 2x2", "embree rtcIntersect8 4x2",
                                         "embree rtcIntersect16 4x4", "wide8 2x2",
                                         "wide8 8x8", "wide8 16x16", "bvh2 4x2", "bvh2 4x4",
                                         "wide8 2x2 secondary", "wide8 4x2 secondary", "wide8 4x4 secondary"};
/* Which modes trace with any hit in the occlusion pass (the others, skd
 * packets, trace closest hits there, as before the any-hit packets). */
static int occ_capable(int m) { return !(m == M_SKD4 || m == M_SKD64 || m == M_SKD256); }
static int is_bvh2_packet(int m) { return m == M_BVH4 || m == M_BVH64 || m == M_BVH256 || m == M_BVH8G || m == M_BVH16G; }
static int is_wide_packet(int m)
{
    return m == M_WIDE4 || m == M_WIDE64 || m == M_WIDE256 || m == M_WIDE4S || m == M_WIDE8S || m == M_WIDE16S;
}

typedef struct rays {
    /* Ray list in tile order: ray k belongs to pixel px[k]; packets take
     * consecutive runs (tiles of 16x16 laid out as 2x2 / 8x8 / 16x16 blocks:
     * k = tile * 256 + morton-free row-major within sub-blocks, see build). */
    rtp_ray *r;
    uint32_t *px;
    uint8_t *valid; /* AO: 0 for pixels without a primary hit */
    uint32_t n;
} rays;

typedef struct result {
    uint32_t *prim; /* input-order triangle index or RTP_NO_HIT */
    float *t;
    uint8_t *occ;
} result;

static uint32_t to_input(const uint32_t *order, uint32_t p) { return p == RTP_NO_HIT ? p : order[p]; }

/* Tile layout: the image is cut into 16x16 tiles; inside a tile, ray
 * k = (by * 2 + bx) ... we simply store each 16x16 tile row-major, and a
 * packet of size 4 / 64 takes a 2x2 / 8x8 sub-block gathered at trace time. */
static void sub_block(uint32_t tile_k0, uint32_t bs, uint32_t b, uint32_t *k_out)
{
    /* b-th bs x bs block of a 16x16 row-major tile. */
    uint32_t per = 16 / bs, bx = b % per, by = b / per;
    for (uint32_t j = 0; j < bs; j++)
        for (uint32_t i = 0; i < bs; i++) k_out[j * bs + i] = tile_k0 + (by * bs + j) * 16 + bx * bs + i;
}

/* occ: any hit (rtp_bvh_occluded_packet / rtp_wide_occluded_packet) into
 * out->occ. The secondary modes (M_WIDE4S/8S/16S) trace closest hits with
 * rtp_wide_intersect_secondary; with occ they are rtp_wide_occluded_packet
 * like the other BVH8 modes. */
static void trace_packet(const scene *s, int mode, int occ, const rays *R, const uint32_t *ks, uint32_t n, result *out,
                         rtp_ray_packet *pk, rtp_packet_hits *ph, rtp_packet_stats *st)
{
    pk->size = n;
    memset(pk->active, 0, sizeof pk->active);
    for (uint32_t i = 0; i < n; i++) {
        uint32_t k = ks[i];
        if (R->valid && !R->valid[k]) {
            /* keep the lane's data finite */
            pk->ox[i] = pk->oy[i] = pk->oz[i] = 0, pk->dx[i] = 1, pk->dy[i] = pk->dz[i] = 0;
            pk->tmin[i] = 0, pk->tmax[i] = INFINITY;
            continue;
        }
        rtp_packet_set(pk, i, &R->r[k]);
    }
    const int wide = is_wide_packet(mode), secondary = mode == M_WIDE4S || mode == M_WIDE8S || mode == M_WIDE16S;
    if (occ && occ_capable(mode)) {
        uint32_t bits[RTP_PACKET_MAX / 32];
        if (wide) rtp_wide_occluded_packet(&s->wide, pk, bits, st);
        else rtp_bvh_occluded_packet(s->bvh.nodes, s->m.pos, s->bidx, pk, bits, st);
        for (uint32_t i = 0; i < n; i++) out->occ[ks[i]] = (uint8_t)(bits[i >> 5] >> (i & 31) & 1u);
        return;
    }
    if (secondary)
        rtp_wide_intersect_secondary(&s->wide, pk, ph, st);
    else if (wide)
        rtp_wide_intersect_packet(&s->wide, s->m.pos, s->bidx, pk, ph, st);
    else if (is_bvh2_packet(mode))
        rtp_bvh_intersect_packet(s->bvh.nodes, s->m.pos, s->bidx, pk, ph, st);
    else
        rtp_skd_intersect_packet(s->skd.nodes, s->skd.bmin, s->skd.bmax, s->m.pos, s->sidx, pk, ph, st);
    const uint32_t *order = wide || is_bvh2_packet(mode) ? s->bvh.prim_order : s->skd.prim_order;
    for (uint32_t i = 0; i < n; i++) {
        uint32_t k = ks[i];
        out->prim[k] = to_input(order, ph->prim[i]);
        out->t[k] = ph->t[i];
    }
}

#ifdef RTPACK_WITH_EMBREE
/* coherent: primary rays (Embree's coherent context flag); occ:
 * rtcOccluded4/8/16 into out->occ. */
static void embree_packet(const scene *s, int w, int coherent, int occ, const rays *R, const uint32_t *ks, result *out)
{
    struct RTCIntersectContext ctx;
    rtcInitIntersectContext(&ctx);
    ctx.flags = coherent ? RTC_INTERSECT_CONTEXT_FLAG_COHERENT : RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT;
    _Alignas(64) int valid[16];
    _Alignas(64) struct RTCRayHit16 rh;
    for (int i = 0; i < w; i++) {
        uint32_t k = ks[i];
        const rtp_ray *r = &R->r[k];
        valid[i] = (R->valid && !R->valid[k]) ? 0 : -1;
        rh.ray.org_x[i] = r->org[0], rh.ray.org_y[i] = r->org[1], rh.ray.org_z[i] = r->org[2];
        rh.ray.dir_x[i] = r->dir[0], rh.ray.dir_y[i] = r->dir[1], rh.ray.dir_z[i] = r->dir[2];
        rh.ray.tnear[i] = r->tmin, rh.ray.tfar[i] = r->tmax;
        rh.ray.mask[i] = 0xFFFFFFFFu, rh.ray.time[i] = 0, rh.ray.flags[i] = 0, rh.ray.id[i] = 0;
        rh.hit.geomID[i] = RTC_INVALID_GEOMETRY_ID;
    }
    /* The RTCRayHitN layouts are arrays of N per field: repack for N < 16. */
    if (occ) { /* an RTCRayN is the ray part of an RTCRayHitN */
        if (w == 16) {
            rtcOccluded16(valid, s->esc, &ctx, &rh.ray);
            for (int i = 0; i < 16; i++) out->occ[ks[i]] = valid[i] && rh.ray.tfar[i] < 0;
            return;
        }
        _Alignas(32) struct RTCRay8 r8;
        _Alignas(16) struct RTCRay4 r4;
#define CP(d, f) memcpy(d.f, rh.ray.f, (size_t)w * sizeof d.f[0])
#define CPALL(d) CP(d, org_x); CP(d, org_y); CP(d, org_z); CP(d, dir_x); CP(d, dir_y); CP(d, dir_z); \
                 CP(d, tnear); CP(d, tfar); CP(d, mask); CP(d, time); CP(d, flags); CP(d, id)
        if (w == 8) {
            CPALL(r8);
            rtcOccluded8(valid, s->esc, &ctx, &r8);
            for (int i = 0; i < 8; i++) out->occ[ks[i]] = valid[i] && r8.tfar[i] < 0;
        } else {
            CPALL(r4);
            rtcOccluded4(valid, s->esc, &ctx, &r4);
            for (int i = 0; i < 4; i++) out->occ[ks[i]] = valid[i] && r4.tfar[i] < 0;
        }
#undef CPALL
#undef CP
        return;
    }
    if (w == 16) {
        rtcIntersect16(valid, s->esc, &ctx, &rh);
        for (int i = 0; i < 16; i++) {
            out->prim[ks[i]] = rh.hit.geomID[i] == RTC_INVALID_GEOMETRY_ID ? RTP_NO_HIT : rh.hit.primID[i];
            out->t[ks[i]] = rh.ray.tfar[i];
        }
        return;
    }
    if (w == 8) {
        _Alignas(32) struct RTCRayHit8 r8;
#define CP(f) memcpy(r8.f, rh.f, 8 * sizeof r8.f[0])
        CP(ray.org_x); CP(ray.org_y); CP(ray.org_z); CP(ray.dir_x); CP(ray.dir_y); CP(ray.dir_z);
        CP(ray.tnear); CP(ray.tfar); CP(ray.mask); CP(ray.time); CP(ray.flags); CP(ray.id); CP(hit.geomID);
#undef CP
        rtcIntersect8(valid, s->esc, &ctx, &r8);
        for (int i = 0; i < 8; i++) {
            out->prim[ks[i]] = r8.hit.geomID[i] == RTC_INVALID_GEOMETRY_ID ? RTP_NO_HIT : r8.hit.primID[i];
            out->t[ks[i]] = r8.ray.tfar[i];
        }
        return;
    }
    _Alignas(16) struct RTCRayHit4 r4;
#define CP(f) memcpy(r4.f, rh.f, 4 * sizeof r4.f[0])
    CP(ray.org_x); CP(ray.org_y); CP(ray.org_z); CP(ray.dir_x); CP(ray.dir_y); CP(ray.dir_z);
    CP(ray.tnear); CP(ray.tfar); CP(ray.mask); CP(ray.time); CP(ray.flags); CP(ray.id); CP(hit.geomID);
#undef CP
    rtcIntersect4(valid, s->esc, &ctx, &r4);
    for (int i = 0; i < 4; i++) {
        out->prim[ks[i]] = r4.hit.geomID[i] == RTC_INVALID_GEOMETRY_ID ? RTP_NO_HIT : r4.hit.primID[i];
        out->t[ks[i]] = r4.ray.tfar[i];
    }
}
#endif

/* Traces every ray of R in mode; occ: any hit instead of closest (every
 * mode but the skd packets). coherent: R are primary rays (Embree's
 * packet context flag). Returns seconds. */
static double run(const scene *s, int mode, int occ, int coherent, const rays *R, result *out, int threads,
                  rtp_packet_stats *stats_out)
{
    const uint32_t tiles = R->n / 256;
    rtp_packet_stats total = {0};
    double t0 = now(), c0 = cpu_now();
#pragma omp parallel num_threads(threads)
    {
        rtp_ray_packet *pk = aligned_alloc(64, sizeof *pk);
        rtp_packet_hits *ph = aligned_alloc(64, sizeof *ph);
        rtp_packet_stats st = {0};
#ifdef RTPACK_WITH_EMBREE
        struct RTCIntersectContext ctx;
        rtcInitIntersectContext(&ctx);
#endif
#pragma omp for schedule(dynamic, 2)
        for (uint32_t tile = 0; tile < tiles; tile++) {
            const uint32_t k0 = tile * 256;
            uint32_t ks[256];
            switch (mode) {
            case M_BVH1:
            case M_WIDE1:
            case M_SKD1:
            case M_E1:
                for (uint32_t k = k0; k < k0 + 256; k++) {
                    if (R->valid && !R->valid[k]) {
                        if (occ) out->occ[k] = 0;
                        else out->prim[k] = RTP_NO_HIT, out->t[k] = INFINITY;
                        continue;
                    }
                    const rtp_ray *r = &R->r[k];
                    rtp_hit h = {0, 0, 0, RTP_NO_HIT};
                    int o = 0;
                    if (mode == M_BVH1) {
                        if (occ) o = rtp_bvh_occluded1(s->bvh.nodes, s->m.pos, s->bidx, r);
                        else rtp_bvh_intersect1(s->bvh.nodes, s->m.pos, s->bidx, r, &h);
                        h.prim = to_input(s->bvh.prim_order, h.prim);
                    } else if (mode == M_WIDE1) {
                        if (occ) o = rtp_wide_occluded1(&s->wide, r);
                        else rtp_wide_intersect1(&s->wide, r, &h);
                        h.prim = to_input(s->bvh.prim_order, h.prim);
                    } else if (mode == M_SKD1) {
                        if (occ) o = rtp_skd_occluded1(s->skd.nodes, s->skd.bmin, s->skd.bmax, s->m.pos, s->sidx, r);
                        else rtp_skd_intersect1(s->skd.nodes, s->skd.bmin, s->skd.bmax, s->m.pos, s->sidx, r, &h);
                        h.prim = to_input(s->skd.prim_order, h.prim);
                    }
#ifdef RTPACK_WITH_EMBREE
                    else {
                        struct RTCRayHit rh;
                        rh.ray.org_x = r->org[0], rh.ray.org_y = r->org[1], rh.ray.org_z = r->org[2];
                        rh.ray.dir_x = r->dir[0], rh.ray.dir_y = r->dir[1], rh.ray.dir_z = r->dir[2];
                        rh.ray.tnear = r->tmin, rh.ray.tfar = r->tmax, rh.ray.mask = 0xFFFFFFFFu;
                        rh.ray.time = 0, rh.ray.flags = 0, rh.ray.id = 0;
                        rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
                        if (occ) {
                            rtcOccluded1(s->esc, &ctx, &rh.ray);
                            o = rh.ray.tfar < 0;
                        } else {
                            rtcIntersect1(s->esc, &ctx, &rh);
                            h.prim = rh.hit.geomID == RTC_INVALID_GEOMETRY_ID ? RTP_NO_HIT : rh.hit.primID;
                            h.t = rh.ray.tfar;
                        }
                    }
#endif
                    if (occ) out->occ[k] = (uint8_t)o;
                    else out->prim[k] = h.prim, out->t[k] = h.t;
                }
                break;
            case M_BVH4:
            case M_SKD4:
            case M_WIDE4:
            case M_WIDE4S:
                for (uint32_t b = 0; b < 64; b++) {
                    sub_block(k0, 2, b, ks);
                    trace_packet(s, mode, occ, R, ks, 4, out, pk, ph, &st);
                }
                break;
            case M_BVH8G: /* 4x2 blocks: two halves of each 4x4, as rtcIntersect8 gets them */
            case M_WIDE8S:
                for (uint32_t b = 0; b < 16; b++) {
                    sub_block(k0, 4, b, ks);
                    trace_packet(s, mode, occ, R, ks, 8, out, pk, ph, &st);
                    trace_packet(s, mode, occ, R, ks + 8, 8, out, pk, ph, &st);
                }
                break;
            case M_BVH16G:
            case M_WIDE16S:
                for (uint32_t b = 0; b < 16; b++) {
                    sub_block(k0, 4, b, ks);
                    trace_packet(s, mode, occ, R, ks, 16, out, pk, ph, &st);
                }
                break;
            case M_BVH64:
            case M_SKD64:
            case M_WIDE64:
                for (uint32_t b = 0; b < 4; b++) {
                    sub_block(k0, 8, b, ks);
                    trace_packet(s, mode, occ, R, ks, 64, out, pk, ph, &st);
                }
                break;
            case M_BVH256:
            case M_SKD256:
            case M_WIDE256:
                sub_block(k0, 16, 0, ks);
                trace_packet(s, mode, occ, R, ks, 256, out, pk, ph, &st);
                break;
#ifdef RTPACK_WITH_EMBREE
            case M_E4:
                for (uint32_t b = 0; b < 64; b++) {
                    sub_block(k0, 2, b, ks);
                    embree_packet(s, 4, coherent, occ, R, ks, out);
                }
                break;
            case M_E8: /* 4x2 blocks: two 2x2 halves of each 4x4 */
                for (uint32_t b = 0; b < 16; b++) {
                    uint32_t k16[16];
                    sub_block(k0, 4, b, k16);
                    embree_packet(s, 8, coherent, occ, R, k16, out);
                    embree_packet(s, 8, coherent, occ, R, k16 + 8, out);
                }
                break;
            case M_E16:
                for (uint32_t b = 0; b < 16; b++) {
                    sub_block(k0, 4, b, ks);
                    embree_packet(s, 16, coherent, occ, R, ks, out);
                }
                break;
#endif
            default:
                break;
            }
        }
#pragma omp critical
        {
            total.packets += st.packets, total.invalid_rays += st.invalid_rays, total.frustum += st.frustum;
            total.no_frustum += st.no_frustum, total.octant_split += st.octant_split;
            total.octant_parts += st.octant_parts, total.small_fallback += st.small_fallback;
            total.frustum_culled += st.frustum_culled;
        }
        free(pk);
        free(ph);
    }
    double dt = now() - t0;
    g_last_cpu = cpu_now() - c0;
    if (stats_out) *stats_out = total;
    return dt;
}

static uint32_t hash32(uint32_t x)
{
    x ^= x >> 16, x *= 0x7feb352dU, x ^= x >> 15, x *= 0x846ca68bU, x ^= x >> 16;
    return x;
}

/* One cosine-distributed ray per primary hit (about the geometric normal
 * facing the eye: ambient-occlusion and diffuse-bounce rays alike), from
 * the hit point moved off the surface, in the same tile order; seed picks
 * the directions (0: the ambient-occlusion rays of earlier versions). */
static void make_secondary(const scene *s, const rays *P, const result *ref, uint32_t seed, rays *A)
{
    A->n = P->n;
    A->r = malloc(sizeof(rtp_ray) * P->n);
    A->px = P->px;
    A->valid = calloc(P->n, 1);
    for (uint32_t k = 0; k < P->n; k++) {
        A->r[k] = P->r[k];
        if (ref->prim[k] == RTP_NO_HIT) continue;
        const rtp_ray *r = &P->r[k];
        const uint32_t *t = s->m.idx + 3 * (size_t)ref->prim[k];
        const float *a = s->m.pos + 3 * (size_t)t[0], *b = s->m.pos + 3 * (size_t)t[1], *c = s->m.pos + 3 * (size_t)t[2];
        float e1[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]}, e2[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]}, n[3];
        cross3(e1, e2, n);
        norm3(n);
        if (n[0] * r->dir[0] + n[1] * r->dir[1] + n[2] * r->dir[2] > 0) n[0] = -n[0], n[1] = -n[1], n[2] = -n[2];
        float p[3], o[3];
        for (int i = 0; i < 3; i++) p[i] = r->org[i] + ref->t[k] * r->dir[i];
        rtp_offset_ray_origin(p, n, o);
        /* Cosine hemisphere around n. */
        float u1 = (hash32((k * 2 + 1) ^ seed) >> 8) * (1.0f / 16777216.0f),
              u2 = (hash32((k * 2 + 2) ^ seed) >> 8) * (1.0f / 16777216.0f);
        float rr = sqrtf(u1), phi = 6.2831853f * u2, lx = rr * cosf(phi), ly = rr * sinf(phi), lz = sqrtf(1 - u1);
        float tx[3], ty[3], h[3] = {fabsf(n[0]) > 0.9f ? 0.0f : 1.0f, fabsf(n[0]) > 0.9f ? 1.0f : 0.0f, 0};
        cross3(n, h, tx);
        norm3(tx);
        cross3(n, tx, ty);
        rtp_ray *q = &A->r[k];
        for (int i = 0; i < 3; i++) q->org[i] = o[i], q->dir[i] = lx * tx[i] + ly * ty[i] + lz * n[i];
        q->tmin = 0;
        q->tmax = INFINITY;
        A->valid[k] = 1;
    }
}

static void result_alloc(result *r, uint32_t n)
{
    r->prim = malloc(n * 4);
    r->t = malloc(n * 4);
    r->occ = calloc(n, 1);
}
static void result_free(result *r)
{
    free(r->prim);
    free(r->t);
    free(r->occ);
}

#ifdef RTPACK_WITH_EMBREE
/* num / den as "%.2f", or "n/a" when either side did not run (0 s). */
static const char *ratio_str(char buf[16], double num, double den)
{
    if (!(num > 0) || !(den > 0)) return "n/a";
    snprintf(buf, 16, "%.2f", num / den);
    return buf;
}

/* The least of secs[modes[i]] over the modes that ran (0 s: did not), or 0. */
static double fastest(const double *secs, const int *modes, int n)
{
    double best = 0;
    for (int i = 0; i < n; i++)
        if (secs[modes[i]] > 0 && (best == 0 || secs[modes[i]] < best)) best = secs[modes[i]];
    return best;
}
#endif

static void compare(const result *ref, const result *got, uint32_t n, const uint8_t *valid, int occ, double *agree,
                    uint64_t *mismatch)
{
    uint64_t same = 0, m = 0, cnt = 0;
    for (uint32_t k = 0; k < n; k++) {
        if (valid && !valid[k]) continue;
        cnt++;
        int eq;
        if (occ) {
            eq = ref->occ[k] == got->occ[k];
        } else {
            eq = ref->prim[k] == got->prim[k];
            same += (uint64_t)eq;
            if (eq && ref->prim[k] != RTP_NO_HIT && fabsf(ref->t[k] - got->t[k]) > 1e-6f * fabsf(ref->t[k])) eq = 0;
        }
        if (occ) same += (uint64_t)eq;
        m += (uint64_t)!eq;
    }
    *agree = cnt ? (double)same / (double)cnt : 1;
    *mismatch = m;
}

static int g_no_ao;          /* --no-ao: primary rays only */
static const char *g_passes; /* --passes: primary,ao,bounce (all when NULL) */
static int pass_on(int pass)
{
    static const char *names[3] = {"primary", "ao", "bounce"};
    if (g_no_ao) return pass == 0;
    if (!g_passes) return 1;
    char buf[256];
    snprintf(buf, sizeof buf, ",%s,", g_passes);
    char key[16];
    snprintf(key, sizeof key, ",%s,", names[pass]);
    return strstr(buf, key) != NULL;
}
static const char *g_modes; /* --modes: comma-separated mode indices to run (all when NULL) */
static int mode_on(int m)
{
    if (!g_modes) return 1;
    char buf[256];
    snprintf(buf, sizeof buf, ",%s,", g_modes);
    char key[16];
    snprintf(key, sizeof key, ",%d,", m);
    return strstr(buf, key) != NULL;
}

static void bench_scene(scene *s, int threads, int reps, int skip_wide)
{
    rtp_error err = {0};
    rtp_build_options opt = {RTP_BUILDER_SAH, 0, threads};
    double tb = now();
    if (rtp_bvh_build(s->m.pos, s->m.nv, s->m.idx, s->m.nt, &opt, &s->bvh, &err) != RTP_OK) {
        fprintf(stderr, "bvh build: %s\n", err.message);
        return;
    }
    s->bidx = bench_mesh_permute(&s->m, s->bvh.prim_order);
    double tw = now();
    if (rtp_wide_build(s->bvh.nodes, s->bvh.node_count, s->m.pos, s->bidx, &s->wide, &err) != RTP_OK) {
        fprintf(stderr, "wide build: %s\n", err.message);
        return;
    }
    double ts = now();
    if (rtp_skd_build(s->m.pos, s->m.nv, s->m.idx, s->m.nt, &opt, &s->skd, &err) != RTP_OK) {
        fprintf(stderr, "skd build: %s\n", err.message);
        return;
    }
    s->sidx = bench_mesh_permute(&s->m, s->skd.prim_order);
    double te = now();
    printf("\n== %s: %u triangles; BVH2 %u nodes (%.0f ms), BVH8 %u nodes (%.0f ms collapse), skd %u nodes (%.0f ms)\n",
           s->m.name, s->m.nt, s->bvh.node_count, (tw - tb) * 1e3, s->wide.node_count, (ts - tw) * 1e3,
           s->skd.node_count, (te - ts) * 1e3);
#ifdef RTPACK_WITH_EMBREE
    s->esc = rtcNewScene(s->dev);
    RTCGeometry g = rtcNewGeometry(s->dev, RTC_GEOMETRY_TYPE_TRIANGLE);
    rtcSetSharedGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, s->m.pos, 0, 12, s->m.nv);
    rtcSetSharedGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, s->m.idx, 0, 12, s->m.nt);
    rtcCommitGeometry(g);
    rtcAttachGeometry(s->esc, g);
    rtcReleaseGeometry(g);
    rtcCommitScene(s->esc);
#endif
    camera(s);
    rays P;
    P.n = s->W * s->H;
    P.r = malloc(sizeof(rtp_ray) * P.n);
    P.px = malloc(4 * P.n);
    P.valid = NULL;
    uint32_t tiles_x = s->W / 16;
    for (uint32_t k = 0; k < P.n; k++) {
        uint32_t tile = k / 256, in = k % 256;
        uint32_t x = (tile % tiles_x) * 16 + in % 16, y = (tile / tiles_x) * 16 + in / 16;
        P.px[k] = y * s->W + x;
        primary(s, x, y, &P.r[k]);
    }
    result res[M_COUNT];
    double secs[M_COUNT];
    for (int m = 0; m < M_COUNT; m++) result_alloc(&res[m], P.n);
    result prim_ref;
    result_alloc(&prim_ref, P.n);
    /* Pass 0 primary rays, 1 ambient occlusion (any hit), 2 diffuse bounces
     * (closest hit); the secondary rays start from pass 0's reference hits,
     * so its reference mode always runs. */
    static const char *pass_name[3] = {"primary", "ambient-occlusion (1 per hit, any hit)",
                                       "diffuse bounce (1 per hit, closest hit)"};
    for (int pass = 0; pass < 3; pass++) {
        const int occ = pass == 1, shown = pass_on(pass);
        if (!shown && pass) continue;
        for (int m = 0; m < M_COUNT; m++) secs[m] = 0; /* this pass's times only */
        rays A;
        const rays *R = &P;
        if (pass) {
            make_secondary(s, &P, &prim_ref, pass == 1 ? 0 : 0x9E3779B9u, &A);
            R = &A;
        }
        uint64_t nrays = 0;
        for (uint32_t k = 0; k < R->n; k++) nrays += !R->valid || R->valid[k];
        if (shown) {
            printf("-- %s rays: %llu\n", pass_name[pass], (unsigned long long)nrays);
            printf("   %-30s %9s %9s %8s %10s %12s\n", "mode", "Mrays/s", "cpu-est", "ms", "mismatch", "agree(prim)");
        }
        /* The modes of this pass, each run --reps times, round by round
         * (every mode once, then again): with a load that drifts, each mode
         * gets samples from the whole span instead of a stretch of its own,
         * and best-of compares like with like. */
        int on[M_COUNT];
        double best[M_COUNT], best_cpu[M_COUNT];
        rtp_packet_stats st[M_COUNT];
        for (int m = 0; m < M_COUNT; m++) {
            on[m] = 1;
#ifndef RTPACK_WITH_EMBREE
            if (m >= M_E1 && m <= M_E16) on[m] = 0;
#endif
            if ((m == M_WIDE1 || is_wide_packet(m)) && skip_wide) on[m] = 0;
            if (m != M_BVH1 && (!mode_on(m) || !shown)) on[m] = 0;
            if (occ && m == M_WIDE4S) on[m] = 0; /* the same kernel as wide8 2x2 there */
            best[m] = best_cpu[m] = 1e30;
        }
        for (int r = 0; r < reps; r++)
            for (int m = 0; m < M_COUNT; m++) {
                if (!on[m]) continue;
                double dt = run(s, m, occ && occ_capable(m), pass == 0, R, &res[m], threads, &st[m]);
                best[m] = dt < best[m] ? dt : best[m];
                best_cpu[m] = g_last_cpu < best_cpu[m] ? g_last_cpu : best_cpu[m];
            }
        for (int m = 0; m < M_COUNT; m++) {
            if (!on[m]) continue;
            const int occ_mode = occ && occ_capable(m);
            secs[m] = best_cpu[m] / threads; /* ratios use the CPU-time estimate */
            if (pass == 0 && m == M_BVH1) { /* the secondary rays start from these hits */
                memcpy(prim_ref.prim, res[m].prim, (size_t)P.n * 4);
                memcpy(prim_ref.t, res[m].t, (size_t)P.n * 4);
            }
            if (!shown) continue;
            double agree = 1;
            uint64_t mism = 0;
            if (m != M_BVH1) compare(&res[M_BVH1], &res[m], R->n, R->valid, occ_mode, &agree, &mism);
            char label[64];
            if (occ && m >= M_E1 && m <= M_E16) /* rtcIntersectN -> rtcOccludedN */
                snprintf(label, sizeof label, "embree rtcOccluded%s", mode_name[m] + strlen("embree rtcIntersect"));
            else
                snprintf(label, sizeof label, "%s%s", mode_name[m], occ_mode ? " (occluded)" : occ ? " (closest)" : "");
            printf("   %-30s %9.2f %9.2f %8.1f %10llu %12.6f", label, nrays / best[m] * 1e-6, nrays / secs[m] * 1e-6,
                   best[m] * 1e3, (unsigned long long)mism, agree);
            if ((m >= M_BVH4 && m <= M_SKD256) || m >= M_WIDE4)
                printf("  [packets %llu frustum %llu no_frustum %llu octant_split %llu->%llu small_fallback %llu culled %llu]",
                       (unsigned long long)st[m].packets, (unsigned long long)st[m].frustum,
                       (unsigned long long)st[m].no_frustum, (unsigned long long)st[m].octant_split,
                       (unsigned long long)st[m].octant_parts, (unsigned long long)st[m].small_fallback,
                       (unsigned long long)st[m].frustum_culled);
            printf("\n");
            if (occ && m == M_BVH1) {
                uint64_t o = 0;
                for (uint32_t k = 0; k < R->n; k++) o += R->valid[k] && res[m].occ[k];
                printf("   (%.1f%% of these rays are occluded)\n", nrays ? 100.0 * (double)o / (double)nrays : 0.0);
                /* the skd packets trace closest hits here: the reference's too */
                run(s, m, 0, 0, R, &res[m], threads, NULL);
            }
        }
        if (!shown) continue;
#ifdef RTPACK_WITH_EMBREE
        /* Ratios of CPU-time estimates; "n/a" where a side did not run
         * (secs 0: skipped by --modes or --no-wide). */
        char rb[8][16];
#define RATIO(i, num, den) ratio_str(rb[i], secs[num], (den))
        printf("   ratios rtpack/embree:");
        const int single[] = {M_BVH1, M_WIDE1};
        const double best_single = fastest(secs, single, 2);
        /* Every mode of ours that answers this pass's question. */
        const int ours[] = {M_BVH1, M_WIDE1, M_BVH4, M_BVH8G, M_BVH16G, M_BVH64, M_BVH256,
                            M_WIDE4, M_WIDE4S, M_WIDE8S, M_WIDE16S, M_WIDE64, M_WIDE256};
        int best_m = -1;
        for (size_t i = 0; i < sizeof ours / sizeof ours[0]; i++)
            if (secs[ours[i]] > 0 && (best_m < 0 || secs[ours[i]] < secs[best_m])) best_m = ours[i];
        const double best_ours = best_m >= 0 ? secs[best_m] : 0;
        const int epk[] = {M_E4, M_E8, M_E16};
        const double best_epk = fastest(secs, epk, 3);
        if (pass == 0) {
            const int large[] = {M_BVH64, M_BVH256, M_SKD64, M_SKD256, M_WIDE64, M_WIDE256};
            const double best_large = fastest(secs, large, 6);
            printf(" single(best of bvh2/wide8)/rtcIntersect1 %s  bvh2 2x2/rtcIntersect4 %s  skd 2x2/rtcIntersect4 %s"
                   "  wide8 2x2/rtcIntersect4 %s  best large/rtcIntersect16 %s  best large/rtcIntersect8 %s\n",
                   RATIO(0, M_E1, best_single), RATIO(1, M_E4, secs[M_BVH4]), RATIO(2, M_E4, secs[M_SKD4]),
                   RATIO(3, M_E4, secs[M_WIDE4]), RATIO(4, M_E16, best_large), RATIO(5, M_E8, best_large));
            printf("   wide8 8x8/rtcIntersect16 %s  wide8 16x16/rtcIntersect16 %s  wide8 16x16/bvh2 16x16 %s\n",
                   RATIO(0, M_E16, secs[M_WIDE64]), RATIO(1, M_E16, secs[M_WIDE256]), RATIO(2, M_BVH256, secs[M_WIDE256]));
        } else {
            const char *what = occ ? "rtcOccluded" : "rtcIntersect";
            printf(" %s single(best of bvh2/wide8)/%s1 %s  best of ours (%s)/%s1 %s  best of ours/best %s4|8|16 %s"
                   "  skd single/%s1 %s\n",
                   occ ? "occluded" : "closest", what, RATIO(0, M_E1, best_single), best_m >= 0 ? mode_name[best_m] : "-",
                   what, RATIO(1, M_E1, best_ours), what, ratio_str(rb[2], best_epk, best_ours), what,
                   RATIO(3, M_E1, secs[M_SKD1]));
            printf("   wide8 single/%s1 %s  wide8 2x2/%s4 %s  wide8 4x2 secondary/%s8 %s  wide8 4x4 secondary/%s16 %s"
                   "  bvh2 4x4/%s16 %s\n",
                   what, RATIO(0, M_E1, secs[M_WIDE1]), what, RATIO(1, M_E4, secs[M_WIDE4]), what,
                   RATIO(2, M_E8, secs[M_WIDE8S]), what, RATIO(3, M_E16, secs[M_WIDE16S]), what,
                   RATIO(4, M_E16, secs[M_BVH16G]));
        }
#undef RATIO
#endif
        if (pass) {
            free(A.r);
            free(A.valid);
        }
    }
    for (int m = 0; m < M_COUNT; m++) result_free(&res[m]);
    result_free(&prim_ref);
    free(P.r);
    free(P.px);
#ifdef RTPACK_WITH_EMBREE
    rtcReleaseScene(s->esc);
#endif
    rtp_bvh_free(&s->bvh);
    rtp_wide_free(&s->wide);
    rtp_skd_free(&s->skd);
    free(s->bidx);
    free(s->sidx);
}

int main(int argc, char **argv)
{
    int threads = 2, reps = 3, skip_wide = 0;
    uint32_t size = 1024;
    const char *data = RTPACK_SHARED_DATA_DEFAULT;
    const char *meshes = "cloth,grid1m,bunny,horse";
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--threads") && i + 1 < argc) threads = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--reps") && i + 1 < argc) reps = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--size") && i + 1 < argc) size = (uint32_t)atoi(argv[++i]);
        else if (!strcmp(argv[i], "--data") && i + 1 < argc) data = argv[++i];
        else if (!strcmp(argv[i], "--meshes") && i + 1 < argc) meshes = argv[++i];
        else if (!strcmp(argv[i], "--no-wide")) skip_wide = 1;
        else if (!strcmp(argv[i], "--no-ao")) g_no_ao = 1;
        else if (!strcmp(argv[i], "--passes") && i + 1 < argc) g_passes = argv[++i];
        else if (!strcmp(argv[i], "--modes") && i + 1 < argc) g_modes = argv[++i];
        else {
            fprintf(stderr, "usage: bench_trace [--threads N] [--size W] [--reps R] [--data DIR] [--meshes a,b] [--modes i,j] [--passes primary,ao,bounce] [--no-wide] [--no-ao]\n");
            return 1;
        }
    }
    setenv("OMP_WAIT_POLICY", "passive", 0); /* idle threads must not burn the CPU time we measure */
    if (size < 16) size = 16;
    size &= ~15u;
    if (threads < 1) threads = 1;
    if (reps < 1) reps = 1;
    printf("bench_trace: %ux%u, %d threads, best of %d\n", size, size, threads, reps);
#ifdef RTPACK_WITH_EMBREE
    char cfg[64];
    snprintf(cfg, sizeof cfg, "threads=%d", threads);
    RTCDevice dev = rtcNewDevice(cfg);
#endif
    char list[512];
    snprintf(list, sizeof list, "%s", meshes);
    for (char *tok = strtok(list, ","); tok; tok = strtok(NULL, ",")) {
        scene *s = calloc(1, sizeof *s);
        s->W = s->H = size;
#ifdef RTPACK_WITH_EMBREE
        s->dev = dev;
#endif
        if (!bench_mesh_load(&s->m, tok, data)) {
            printf("\n== %s: not available, skipped\n", tok);
            free(s);
            continue;
        }
        bench_scene(s, threads, reps, skip_wide);
        bench_mesh_free(&s->m);
        free(s);
    }
#ifdef RTPACK_WITH_EMBREE
    rtcReleaseDevice(dev);
#endif
    return 0;
}
