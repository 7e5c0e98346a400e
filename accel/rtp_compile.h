/* rtp_compile.h - scene -> .rtpack: classify, build hierarchies, write.
 * The pipeline behind `rtpack compile`, as a library so tests and benchmarks
 * run exactly what the tool runs. */
#ifndef RTP_COMPILE_H
#define RTP_COMPILE_H

#include "rtp_accel.h"
#include "rtpack.h"

#include <math.h>

#ifdef __cplusplus
extern "C" {
#endif

#define RTP_ACCEL_BVH 1u
#define RTP_ACCEL_SKD 2u

typedef struct rtp_compile_options {
    double tolerance;          /* < 0: default (RTP_DEFAULT_TOLERANCE_REL) */
    int tolerance_relative;    /* tolerance is a fraction of the bounding diagonal */
    rtp_builder builder;
    uint32_t accel;            /* RTP_ACCEL_* bits; 0 = BVH */
    int threads;               /* 0 = all */
    const char *options_string;/* provenance, stored verbatim */
    rtp_frame_options frames;  /* frame coding (rtpack.h), handed to the writer as it is */
    /* Keyframe hierarchies: a rebuilt hierarchy is stored wherever the
     * refitted SAH cost would exceed rebuild_threshold x the freshly built
     * cost. 0 = RTP_DEFAULT_REBUILD_THRESHOLD; RTP_REBUILD_THRESHOLD_NEVER = only the
     * first; otherwise >= 1 (anything else is RTP_ERR_USAGE). */
    double rebuild_threshold;
    /* Progress (rtp_base.h), zeroed for none. Stages in order: "classify"
     * (0, 1), "encode" (frame passes: coding, then decoding back, 2 per
     * frame), "hierarchies" (frames refitted, per hierarchy kind), "write"
     * (0, 1). A retry on a finer grid reports "encode, finer grid N" and
     * "hierarchies, finer grid N". On the calling thread only. */
    rtp_progress_cb progress;
} rtp_compile_options;

/* Default K: see FORMAT.md "Choosing K" for the measurement on the cloth
 * and twist samples (tests/bench/bench_format.c). */
#define RTP_DEFAULT_REBUILD_THRESHOLD 1.25
/* rebuild_threshold meaning "never": one spelling, the cost ratio no refit reaches. */
#define RTP_REBUILD_THRESHOLD_NEVER ((double)INFINITY)
/* Refit-vs-fresh ratios are measured with a fresh build every s-th frame,
 * s chosen so that triangles x checked frames stays within this budget
 * (s = 1 for small scenes), and at every frame where the refitted cost
 * exceeds K x the last measured fresh cost (the estimate in between). */
#define RTP_EXACT_KEYFRAME_BUDGET 1000000.0

/* Default error bound: 1e-4 of the scene's bounding diagonal (one part in
 * ten thousand: below a pixel for any view of the whole scene up to 4K). */
#define RTP_DEFAULT_TOLERANCE_REL 1e-4

typedef struct rtp_compile_stats {
    uint32_t objects, frames, vertices, triangles;
    uint32_t class_count[5];   /* by rtp_class */
    double tolerance;          /* absolute, as applied */
    double grid_tolerance;     /* the bound the frames' grid was chosen for: tolerance, or
                                  finer where a coarse grid made keyframes outweigh the frames */
    double max_error;
    uint64_t file_bytes;
    double bytes_per_vertex_frame;
    double build_ms[3];        /* by rtp_hier_kind: the frame-0 build */
    double sah_cost[3];
    uint32_t node_count[3];
    /* Per-frame data. */
    uint32_t frame_encoding;   /* rtp_frame_encoding chosen */
    uint32_t deforming_vertices;
    uint64_t frame_data_bytes; /* FRAME_DATA section */
    double frame_bytes_per_vertex_frame; /* FRAME_DATA / (deforming vertices x frames) */
    uint32_t intra_frames, delta_frames, repeat_frames, zstd_frames;
    uint32_t row_frames;          /* delta blocks with the row predictor (FORMAT.md ROWS) */
    double encode_ms;          /* encode + decode-back + error measurement */
    /* Keyframe hierarchies, by rtp_hier_kind. */
    uint32_t keyframes[3];
    double worst_ratio[3];     /* largest refit / fresh SAH cost left between keyframes */
    double keyframe_ms;        /* refit/rebuild search through the sequence */
    double rebuild_threshold;  /* K applied */
} rtp_compile_stats;

rtp_status rtp_compile(rtp_scene *scene, const rtp_compile_options *opt, const char *out_path,
                       rtp_compile_stats *stats, rtp_error *err);

#ifdef __cplusplus
}
#endif
#endif
