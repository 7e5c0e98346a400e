/* rtp_player.h - the frame loop of a player: for each frame of a mapped
 * .rtpack, four stages in order:
 *   decode    the frame's vertex data (sequential decoder: one block a frame
 *             when playing forward);
 *   maintain  the hierarchy: the file's keyframe hierarchy traced from the
 *             mapping at its start frame, a copy refitted after it, or a
 *             policy's rebuilds; the BVH8 collapsed when asked; the
 *             topology-changing objects built;
 *   trace     primary rays through the one tracer rtp_tracer_select picks
 *             for (structure, packet size), then shading;
 *   write     the image, on a writer thread: frame N is written while frame
 *             N+1 is decoded and traced, so a sequence costs about
 *             max(trace, write) a frame rather than their sum.
 * The caller (a CLI) parses options and prints; the player never prints. */
#ifndef RTP_PLAYER_H
#define RTP_PLAYER_H

#include "rtp_rebuild.h"
#include "rtp_render.h"
#include "rtp_scene.h"
#include "rtpack.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct rtp_player_options {
    const char *output;        /* image path: a printf pattern with one integer conversion
                                  (the frame number), or, with output_plain, the path itself */
    int output_plain;          /* output has no conversion: valid when first == last */
    uint32_t first, last;      /* frames to render, inclusive, as numbered in the file */
    uint32_t width, height;
    rtp_view view;             /* the camera when camera < 0 */
    int camera;                /* a stored camera's index (follows its animation), or -1 */
    rtp_render_options render; /* shade, packet, ao_samples...; the player sets
                                  scene_diagonal, seed and rgb_only */
    rtp_hier_kind accel;       /* RTP_HIER_BVH2 or RTP_HIER_SKD */
    int wide;                  /* trace a BVH8 collapsed from the BVH2 */
    int use_keyframes;         /* 1: the file's keyframe hierarchies; 0: `policy` */
    rtp_rebuild_policy policy;
    int threads;               /* 0 = all cores */
    int want_cost;             /* report each frame's SAH cost ratio */
    int cost_vs_fresh;         /* ... against a fresh build of the frame (slow; benchmarks) */
    rtp_scene *reference;      /* exact source geometry: per-frame PSNR against it, or NULL */
    double (*since_start_ms)(void); /* the clock of ready_ms / first_frame_ms (process start) */
} rtp_player_options;

/* One frame, reported once its image is written. */
typedef struct rtp_frame_report {
    uint32_t frame;
    double load_ms;   /* a keyframe hierarchy copied out of the mapping */
    double decode_ms;
    double refit_ms;  /* all hierarchy maintenance: refit, rebuild, BVH8, topology builds */
    double trace_ms;  /* primary and secondary rays with shading */
    double write_ms;  /* on the writer thread */
    double mrays_per_s;
    double cost_ratio; /* SAH cost against the last build (or a fresh one); 1 when not asked */
    double psnr, max_abs; /* against the reference; inf and 0 without one */
    rtp_render_stats rs;
} rtp_frame_report;

typedef struct rtp_player_summary {
    uint32_t frames;        /* frames written */
    double ready_ms;        /* process start to the first frame's hierarchy ready to trace */
    double first_frame_ms;  /* process start to the first image written */
    double load_ms, decode_ms, refit_ms, trace_ms, write_ms; /* totals */
    uint64_t rays;
    uint32_t rebuilds;
    double max_cost_ratio;
    double worst_psnr, sum_psnr, worst_abs;
    const char *tracer;     /* rtp_tracer.name of the frames' main geometry */
} rtp_player_summary;

typedef void (*rtp_player_report_fn)(void *user, const rtp_frame_report *r);

/* Plays frames o->first..o->last of p. report (may be NULL) is called on the
 * calling thread for each frame in order, once its image is written. Stops
 * at the first error (a frame that failed is not reported); *sum holds
 * what was done either way. */
rtp_status rtp_player_run(rtp_pack *p, const rtp_player_options *o, rtp_player_report_fn report, void *user,
                          rtp_player_summary *sum, rtp_error *err);

#ifdef __cplusplus
}
#endif
#endif
