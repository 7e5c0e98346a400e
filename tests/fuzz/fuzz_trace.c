/* fuzz_trace.c - libFuzzer target behind the checksum gate: every checksum
 * of the (mutated) input is re-sealed (fuzz_reseal) before it is opened, so
 * each mutation meets the structural validation as a hostile but
 * checksum-valid file would; the reader is compiled as in a release build
 * (no fuzzing switch), so whatever this target finds reproduces with
 * `rtpack verify` and rtplay on the re-sealed bytes.
 *
 * A file that opens gets fuzz_sweep (every accessor), then the player's
 * decode-and-trace path, bounded per input: inputs with more than
 * FUZZ_MAX_VERTICES vertices, FUZZ_MAX_TRIANGLES triangles or FUZZ_MAX_NODES
 * nodes in a hierarchy are not traced; at most FUZZ_MAX_FRAMES frames are
 * decoded with the sequential decoder. Per decoded frame and hierarchy kind
 * (BVH2, skd) the hierarchy in force is used as render/player.c does:
 * borrowed from the mapping at its start frame, copied and refitted to the
 * decoded positions after it (rtp_live), the BVH8 re-collapsed from the
 * BVH2 (rtp_live_update_wide). Each structure then traces a 16x16 image
 * four times (make_rays: rays from a common origin, the same with invalid
 * and inactive rays mixed in, parallel rays without a common origin, and
 * rays aimed at triangles): single rays (closest and any hit) and packets
 * of 2x2, 8x8 and 16x16 (closest hit; any hit on the BVH2 and the BVH8;
 * the BVH8's secondary kernel too).
 *
 * RTPACK_FUZZ_STRICT=1 in the environment also aborts when a traversal
 * disagrees with the single-ray closest hit of its structure (rtp_accel.h
 * promises the same answers), when an occlusion query disagrees with the
 * closest hit, or when the BVH8 disagrees with the BVH2.
 * RTPACK_FUZZ_VERBOSE=1 prints what each input that opens traced. */
#include "fuzz_pack.h"
#include "rtp_accel.h"
#include "rtp_live.h"
#include "rtp_skd.h"
#include "rtp_wide.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define FUZZ_MAX_VERTICES 4096u
#define FUZZ_MAX_TRIANGLES 4096u
#define FUZZ_MAX_NODES 8192u
#define FUZZ_MAX_FRAMES 12u
#define FUZZ_MAX_HIERARCHIES 16u
#define IMG 16u
#define NRAYS (IMG * IMG)

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static int strict = -1, verbose;
static uint32_t traced, hit_rays; /* structures traced and single-ray hits, current input */

/* One structure to trace: kind, nodes, triangles, positions, skd region,
 * and the BVH8 when there is one. */
typedef struct target {
    rtp_hier_kind kind;
    const void *nodes;
    const uint32_t *tris;
    const float *pos;
    uint32_t tri_count;
    float bmin[3], bmax[3];
    const rtp_wide *wide;
} target;

static rtp_ray rays[NRAYS];
static uint8_t active[NRAYS];
static rtp_hit ref[NRAYS];
static rtp_ray_packet pk;
static rtp_packet_hits hits;

static void mismatch(const char *what, uint32_t i, float t_ref, uint32_t prim_ref, float t, uint32_t prim)
{
    fprintf(stderr, "fuzz_trace: %s: ray %u: single ray t=%a prim=%u, this t=%a prim=%u\n", what, i, t_ref, prim_ref,
            t, prim);
    abort();
}

static int single(const target *g, int wide, const rtp_ray *r, rtp_hit *h)
{
    h->t = r->tmax, h->u = h->v = 0, h->prim = RTP_NO_HIT;
    if (wide) return rtp_wide_intersect1(g->wide, r, h);
    if (g->kind == RTP_HIER_SKD) return rtp_skd_intersect1(g->nodes, g->bmin, g->bmax, g->pos, g->tris, r, h);
    return rtp_bvh_intersect1(g->nodes, g->pos, g->tris, r, h);
}

static int occluded(const target *g, int wide, const rtp_ray *r)
{
    if (wide) return rtp_wide_occluded1(g->wide, r);
    if (g->kind == RTP_HIER_SKD) return rtp_skd_occluded1(g->nodes, g->bmin, g->bmax, g->pos, g->tris, r);
    return rtp_bvh_occluded1(g->nodes, g->pos, g->tris, r);
}

/* Packets of w x w pixels (w = 2, 8, 16) over the image. */
static void packets(const target *g, int wide, uint32_t w)
{
    for (uint32_t py = 0; py < IMG; py += w)
        for (uint32_t px = 0; px < IMG; px += w) {
            memset(pk.active, 0, sizeof pk.active);
            pk.size = w * w;
            for (uint32_t y = 0; y < w; y++)
                for (uint32_t x = 0; x < w; x++) {
                    uint32_t i = (py + y) * IMG + px + x, k = y * w + x;
                    rtp_packet_set(&pk, k, &rays[i]);
                    if (!active[i]) pk.active[k >> 5] &= ~(1u << (k & 31));
                }
            uint32_t n;
            if (wide) n = rtp_wide_intersect_packet(g->wide, g->pos, g->tris, &pk, &hits, NULL);
            else if (g->kind == RTP_HIER_SKD)
                n = rtp_skd_intersect_packet(g->nodes, g->bmin, g->bmax, g->pos, g->tris, &pk, &hits, NULL);
            else n = rtp_bvh_intersect_packet(g->nodes, g->pos, g->tris, &pk, &hits, NULL);
            fuzz_sink(n);
            for (uint32_t y = 0; y < w; y++)
                for (uint32_t x = 0; x < w; x++) {
                    uint32_t i = (py + y) * IMG + px + x, k = y * w + x;
                    fuzz_sink(hits.prim[k]);
                    if (!strict) continue;
                    uint32_t want = active[i] ? ref[i].prim : RTP_NO_HIT;
                    if (hits.prim[k] != want || (want != RTP_NO_HIT && fuzz_fbits(hits.t[k]) != fuzz_fbits(ref[i].t)))
                        mismatch(wide ? "BVH8 packet" : g->kind == RTP_HIER_SKD ? "skd packet" : "BVH2 packet", i,
                                 ref[i].t, want, hits.t[k], hits.prim[k]);
                }
            if (g->kind == RTP_HIER_SKD && !wide) continue; /* no any-hit or secondary packets on the skd */
            /* Any hit of the same packet (occluded iff the closest hit hits),
             * and on the BVH8 the secondary closest-hit kernel. */
            uint32_t occ[RTP_PACKET_MAX / 32];
            n = wide ? rtp_wide_occluded_packet(g->wide, &pk, occ, NULL)
                     : rtp_bvh_occluded_packet(g->nodes, g->pos, g->tris, &pk, occ, NULL);
            fuzz_sink(n);
            if (wide) fuzz_sink(rtp_wide_intersect_secondary(g->wide, &pk, &hits, NULL));
            for (uint32_t y = 0; y < w; y++)
                for (uint32_t x = 0; x < w; x++) {
                    uint32_t i = (py + y) * IMG + px + x, k = y * w + x;
                    const uint32_t o = (occ[k >> 5] >> (k & 31)) & 1u;
                    fuzz_sink(o);
                    if (wide) fuzz_sink(hits.prim[k]);
                    if (!strict) continue;
                    uint32_t want = active[i] ? ref[i].prim : RTP_NO_HIT;
                    if (o != (want != RTP_NO_HIT))
                        mismatch(wide ? "BVH8 occluded packet" : "BVH2 occluded packet", i, ref[i].t, want, (float)o, o);
                    if (wide && (hits.prim[k] != want || (want != RTP_NO_HIT && fuzz_fbits(hits.t[k]) != fuzz_fbits(ref[i].t))))
                        mismatch("BVH8 secondary packet", i, ref[i].t, want, hits.t[k], hits.prim[k]);
                }
        }
}

/* Every traversal of one structure over the current rays; ref holds the
 * BVH2's single-ray answers when wide is set (the BVH8 must match them). */
static void trace_all(const target *g, int wide)
{
    for (uint32_t i = 0; i < NRAYS; i++) {
        rtp_hit h;
        int hit = single(g, wide, &rays[i], &h);
        hit_rays += (uint32_t)hit;
        fuzz_sink(h.prim);
        if (strict && wide && (h.prim != ref[i].prim || (hit && fuzz_fbits(h.t) != fuzz_fbits(ref[i].t))))
            mismatch("BVH8 single ray", i, ref[i].t, ref[i].prim, h.t, h.prim);
        if (!wide) ref[i] = h;
        int occ = occluded(g, wide, &rays[i]);
        fuzz_sink((uint32_t)occ);
        if (strict && occ != hit) mismatch("occluded1", i, h.t, h.prim, (float)occ, (uint32_t)occ);
    }
    static const uint32_t widths[] = {2, 8, 16};
    for (int k = 0; k < 3; k++) packets(g, wide, widths[k]);
}

static int finite_box(const float lo[3], const float hi[3])
{
    for (int k = 0; k < 3; k++)
        if (!isfinite(lo[k]) || !isfinite(hi[k]) || lo[k] > hi[k] || hi[k] - lo[k] > 1e30f) return 0;
    return 1;
}

/* The ray sets over the box (a unit box when it is not finite): 0 a
 * pinhole camera outside the box looking at its centre, 1 the same with
 * invalid rays (NaN, zero direction, tmin > tmax) and inactive ones mixed
 * in, 2 parallel rays from a plane in front of the box, 3 rays from the
 * same eye through the centroids of triangles spread over the leaf order
 * (hits however the geometry sits in its box: the "hard" sample's two
 * clusters 1e6 apart). tmax is finite (rtp_wide.h: the one documented
 * difference needs tmax = inf). */
#define RAY_SETS 4
static void make_rays(int set, const target *g, const float lo_[3], const float hi_[3])
{
    float lo[3] = {-1, -1, -1}, hi[3] = {1, 1, 1};
    if (finite_box(lo_, hi_)) memcpy(lo, lo_, 12), memcpy(hi, hi_, 12);
    float c[3], r = 0;
    for (int k = 0; k < 3; k++) c[k] = 0.5f * (lo[k] + hi[k]), r = fmaxf(r, 0.5f * (hi[k] - lo[k]));
    if (!(r > 0)) r = 1;
    const float eye[3] = {c[0] + 1.3f * r, c[1] + 0.7f * r, c[2] + 2.6f * r};
    for (uint32_t y = 0; y < IMG; y++)
        for (uint32_t x = 0; x < IMG; x++) {
            uint32_t i = y * IMG + x;
            rtp_ray *ray = &rays[i];
            float s = ((float)x + 0.5f) / IMG * 2 - 1, t = ((float)y + 0.5f) / IMG * 2 - 1;
            float target_pt[3] = {c[0] + s * r, c[1] + t * r, c[2]};
            active[i] = 1;
            ray->tmin = 0;
            ray->tmax = 16 * r;
            if (set == 2) {
                const float o[3] = {c[0] + s * r * 1.1f, c[1] + t * r * 1.1f, c[2] + 3 * r};
                memcpy(ray->org, o, 12);
                ray->dir[0] = 0.01f * s, ray->dir[1] = -0.02f, ray->dir[2] = -1;
                continue;
            }
            memcpy(ray->org, eye, 12);
            if (set == 3 && g->tri_count) {
                const uint32_t *t3 = g->tris + (size_t)((uint64_t)i * g->tri_count / NRAYS) * 3;
                for (int k = 0; k < 3; k++)
                    target_pt[k] = (g->pos[(size_t)t3[0] * 3 + k] + g->pos[(size_t)t3[1] * 3 + k] +
                                    g->pos[(size_t)t3[2] * 3 + k]) / 3;
            }
            for (int k = 0; k < 3; k++) ray->dir[k] = target_pt[k] - eye[k];
            if (set == 1) {
                switch (i % 11) {
                case 3: ray->dir[0] = NAN; break;
                case 5: ray->dir[0] = ray->dir[1] = ray->dir[2] = 0; break;
                case 7: ray->tmin = ray->tmax + 1; break;
                case 9: active[i] = 0; break;
                default: break;
                }
            }
        }
}

static void trace_target(target *g)
{
    float lo[3], hi[3];
    if (g->kind == RTP_HIER_SKD) memcpy(lo, g->bmin, 12), memcpy(hi, g->bmax, 12);
    else {
        const rtp_bvh_node *root = g->nodes;
        memcpy(lo, root->bmin, 12), memcpy(hi, root->bmax, 12);
    }
    traced++;
    for (int set = 0; set < RAY_SETS; set++) {
        make_rays(set, g, lo, hi);
        trace_all(g, 0);
        if (g->wide && g->wide->nodes) trace_all(g, 1);
    }
}

/* Within the per-input bounds? */
static int small_enough(const rtp_pack *p)
{
    const rtp_meta *m = rtp_pack_meta(p);
    if (!m->vertex_count || m->vertex_count > FUZZ_MAX_VERTICES) return 0;
    if (rtp_pack_hierarchy_count(p) > FUZZ_MAX_HIERARCHIES) return 0;
    for (uint32_t i = 0; i < rtp_pack_hierarchy_count(p); i++) {
        rtp_hierarchy_view h = rtp_pack_hierarchy(p, i);
        if (h.rec->node_count > FUZZ_MAX_NODES || h.rec->triangle_count > FUZZ_MAX_TRIANGLES) return 0;
    }
    return 1;
}

/* The player's path (render/player.c stage_decode and stage_maintain),
 * with every traversal instead of the renderer. */
static void decode_and_trace(rtp_pack *p)
{
    if (!small_enough(p)) return;
    const rtp_meta *m = rtp_pack_meta(p);
    const uint32_t nv = m->vertex_count, frames = m->frame_count < FUZZ_MAX_FRAMES ? m->frame_count : FUZZ_MAX_FRAMES;
    float *pos = aligned_alloc(64, ((size_t)nv * 12 + 16 + 63) / 64 * 64);
    rtp_frame_decoder *d = NULL;
    rtp_error err = {0};
    static const rtp_hier_kind kinds[2] = {RTP_HIER_BVH2, RTP_HIER_SKD};
    rtp_live live[2];
    int cur[2] = {-1, -1};
    memset(live, 0, sizeof live);
    live[0].want_wide = 1;
    if (!pos || rtp_frame_decoder_create(p, &d, &err) != RTP_OK) goto done;
    for (uint32_t f = 0; f < frames; f++) {
        if (rtp_frame_decoder_decode(d, f, pos, &err) != RTP_OK) break;
        for (int k = 0; k < 2; k++) {
            int hf = rtp_pack_find_hierarchy(p, kinds[k], f);
            if (hf < 0) continue;
            rtp_hierarchy_view hv = rtp_pack_hierarchy(p, (uint32_t)hf);
            if (!hv.rec->node_count) continue;
            if (hf != cur[k]) {
                cur[k] = hf;
                rtp_live_borrow(&live[k], &hv);
            }
            /* After its start frame the player refits a copy. */
            if (f != hv.rec->start_frame && !live[k].nodes && rtp_live_load(&live[k], &hv, &err) != RTP_OK) continue;
            rtp_live_refit(&live[k], pos);
            if (rtp_live_update_wide(&live[k], pos, &err) != RTP_OK) rtp_wide_free(&live[k].wide);
            target g = {.kind = live[k].kind, .nodes = live[k].view_nodes, .tris = live[k].view_triangles, .pos = pos,
                        .tri_count = live[k].triangle_count, .wide = live[k].wide.nodes ? &live[k].wide : NULL};
            memcpy(g.bmin, live[k].bmin, 12), memcpy(g.bmax, live[k].bmax, 12);
            trace_target(&g);
        }
    }
done:
    if (verbose) fprintf(stderr, "fuzz_trace: %u frames of %u, %u structures traced, %u single-ray hits\n", frames, m->frame_count,
                         traced, hit_rays);
    rtp_live_free(&live[0]);
    rtp_live_free(&live[1]);
    rtp_frame_decoder_free(d);
    free(pos);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (strict < 0) {
        const char *e = getenv("RTPACK_FUZZ_STRICT");
        strict = e && *e && strcmp(e, "0") != 0;
        verbose = getenv("RTPACK_FUZZ_VERBOSE") != NULL;
    }
    traced = hit_rays = 0;
    uint8_t *buf = fuzz_aligned_copy(data, size);
    if (!buf) return 0;
    fuzz_reseal(buf, size);
    rtp_pack *p = NULL;
    rtp_error err = {0};
    if (rtp_pack_open_memory(buf, size, "fuzz", &p, &err) == RTP_OK) {
        fuzz_sweep(p);
        decode_and_trace(p);
        rtp_pack_close(p);
    }
    free(buf);
    return 0;
}
