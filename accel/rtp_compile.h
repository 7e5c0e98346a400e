/* rtp_compile.h - scene -> .rtpack: classify, build hierarchies, write.
 * The pipeline behind `rtpack compile`, as a library so tests and benchmarks
 * run exactly what the tool runs. */
#ifndef RTP_COMPILE_H
#define RTP_COMPILE_H

#include "rtp_accel.h"
#include "rtpack.h"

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
} rtp_compile_options;

/* Default error bound: 1e-4 of the scene's bounding diagonal (one part in
 * ten thousand: below a pixel for any view of the whole scene up to 4K). */
#define RTP_DEFAULT_TOLERANCE_REL 1e-4

typedef struct rtp_compile_stats {
    uint32_t objects, frames, vertices, triangles;
    uint32_t class_count[5];   /* by rtp_class */
    double tolerance;          /* absolute, as applied */
    double max_error;
    uint64_t file_bytes;
    double bytes_per_vertex_frame;
    double build_ms[3];        /* by rtp_hier_kind */
    double sah_cost[3];
    uint32_t node_count[3];
} rtp_compile_stats;

/* Parses "0.001", "0.1%" or "1e-4rel" into value and relative flag. */
rtp_status rtp_parse_tolerance(const char *s, double *value, int *relative, rtp_error *err);

rtp_status rtp_compile(rtp_scene *scene, const rtp_compile_options *opt, const char *out_path,
                       rtp_compile_stats *stats, rtp_error *err);

#ifdef __cplusplus
}
#endif
#endif
