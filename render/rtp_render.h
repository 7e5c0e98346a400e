/* rtp_render.h - camera, shading, the per-frame trace loop and image output. */
#ifndef RTP_RENDER_H
#define RTP_RENDER_H

#include "rtp_accel.h"
#include "rtp_skd.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct rtp_view {
    float eye[3], target[3], up[3];
    float fov_y_deg;
} rtp_view;

/* Frames an axis-aligned box (min xyz, max xyz) from a fixed three-quarter
 * direction so the whole box is in view; used once for a whole animation so
 * the camera does not jump between frames. */
void rtp_view_auto(const float bounds[6], float aspect, rtp_view *v);
/* Parses "ex,ey,ez,tx,ty,tz,ux,uy,uz,fov". */
rtp_status rtp_view_parse(const char *s, rtp_view *v, rtp_error *err);

typedef enum rtp_shade {
    RTP_SHADE_EYELIGHT = 0, /* Lambert lit from the eye */
    RTP_SHADE_NORMAL = 1,   /* shading normal mapped to RGB */
    RTP_SHADE_DEPTH = 2,    /* distance, normalised to the scene */
    RTP_SHADE_AO = 3,       /* ambient occlusion: cosine-distributed secondary rays */
    RTP_SHADE_SHADOW = 4,   /* Lambert from a directional light, with a shadow ray */
} rtp_shade;

/* Parses eyelight|normal|depth|ao|shadow; returns -1 when unknown. */
int rtp_shade_parse(const char *s);

typedef struct rtp_image {
    uint32_t width, height;
    float *rgb;      /* width*height*3, display-ready (sRGB-encoded) in [0,1] */
    float *depth;    /* ray distance; +inf on a miss */
    float *normal;   /* geometric normal, xyz */
    uint32_t *prim;  /* leaf-order triangle index or RTP_NO_HIT */
} rtp_image;

/* The planes share one rtp_big_alloc buffer owned by rgb (the others point
 * into it), so planes are not freed or swapped one by one; rtp_image_free
 * releases it (also an image read by rtp_image_read: rgb only). */
rtp_status rtp_image_alloc(rtp_image *img, uint32_t width, uint32_t height, rtp_error *err);
void rtp_image_free(rtp_image *img);

/* Which structure a geometry is traced through (rtp_tracer_select). */
typedef enum rtp_trace_kind {
    RTP_TRACE_NONE = 0, /* nothing to trace (no triangles) */
    RTP_TRACE_BVH2 = 1, /* `nodes` */
    RTP_TRACE_BVH8 = 2, /* `wide`, collapsed from `nodes` */
    RTP_TRACE_SKD = 3,  /* `skd_nodes` */
} rtp_trace_kind;

/* What to trace: a BVH or an skd-tree over leaf-ordered triangles of a
 * position array. */
typedef struct rtp_geometry {
    rtp_trace_kind kind;           /* the structure traced; the pointers below that it
                                      does not name are ignored */
    const rtp_bvh_node *nodes;     /* BVH2 (also the source of `wide`) */
    uint32_t node_count;
    const rtp_skd_node *skd_nodes; /* skd-tree */
    const struct rtp_wide *wide;   /* BVH8 collapsed from `nodes` over `positions` */
    float skd_bmin[3], skd_bmax[3];/* its root region */
    const float *positions;
    const uint32_t *triangles;
    uint32_t triangle_count;
    const float *normals;          /* per vertex (interpolated), or NULL: geometric */
    const struct rtp_geometry *next; /* further geometry traced with this one (the
                                        per-frame topology-changing objects), or NULL;
                                        image primitive ids continue after this one's */
} rtp_geometry;

typedef struct rtp_render_options {
    rtp_shade shade;
    float scene_diagonal;    /* scales AO distance, depth shading and offsets */
    uint32_t ao_samples;     /* rays per pixel for RTP_SHADE_AO; 0 = 8 */
    float light_dir[3];      /* towards the light, RTP_SHADE_SHADOW; 0 = default */
    uint32_t seed;           /* decorrelates AO noise between frames */
    int precise;             /* double-precision intersection (the reference path; BVH only) */
    uint32_t packet;         /* primary rays per packet: 1 (single), 4 (2x2), 64 (8x8), 256 (16x16) */
    int rgb_only;            /* leave the depth, normal and prim planes unwritten (an
                                output format that stores RGB only) */
} rtp_render_options;

/* One structure x packet size: the kernels a frame's rays go through,
 * chosen once by rtp_tracer_select (never by which pointer is set). */
typedef struct rtp_tracer {
    const char *name; /* "bvh8 16x16", "skd single"... */
    int (*intersect1)(const rtp_geometry *g, const rtp_ray *r, rtp_hit *hit);
    int (*occluded1)(const rtp_geometry *g, const rtp_ray *r);
    /* Any hit of a packet of incoherent rays (rtp_bvh_occluded_packet,
     * rtp_wide_occluded_packet): what AO and shadow rays go through,
     * whatever the primary packet size; NULL where the structure has none
     * (skd: occluded1 ray by ray). */
    uint32_t (*occluded_packet)(const rtp_geometry *g, const rtp_ray_packet *pk, uint32_t *occluded,
                                rtp_packet_stats *st);
    /* NULL for single rays */
    uint32_t (*packet)(const rtp_geometry *g, const rtp_ray_packet *pk, rtp_packet_hits *hits, rtp_packet_stats *st);
    uint32_t tile; /* packet side: 1, 2, 8 or 16 */
} rtp_tracer;

/* The tracer for a geometry kind and a packet size (1, 4, 64, 256; other
 * values round down to one of these); precise selects the double-precision
 * reference kernel (BVH2 single rays only). */
rtp_tracer rtp_tracer_select(rtp_trace_kind kind, uint32_t packet, int precise);

/* Area-weighted vertex normals of a triangle mesh (out: vertex_count * 3). */
void rtp_vertex_normals(const float *positions, uint32_t vertex_count, const uint32_t *triangles,
                        uint32_t triangle_count, float *out);

typedef struct rtp_render_stats {
    uint64_t rays;           /* primary rays */
    uint64_t hits;
    uint64_t secondary_rays; /* AO and shadow rays */
    double trace_ms;
    rtp_packet_stats packets;/* how packets were traced (packet > 1) */
    const char *tracer;      /* the first geometry's tracer (rtp_tracer.name) */
} rtp_render_stats;

/* Traces one primary ray per pixel (OpenMP over rows) and shades it. */
void rtp_render(const rtp_geometry *g, const rtp_view *v, const rtp_render_options *opt, rtp_image *img,
                rtp_render_stats *stats);

/* Writes img's RGB; the format follows the extension, compared
 * case-insensitively. .png (8-bit RGB, libspng), .ppm (binary P6, 8-bit)
 * and .pfm (float RGB, little-endian, rows bottom to top) are written
 * directly and never load OpenImageIO; 8-bit values are round(clamp(x)*255),
 * the same as OpenImageIO's conversion. Every other extension (EXR, TIFF,
 * JPEG...) goes through the OpenImageIO module, loaded on the first such
 * call; EXR also gets Z, N.xyz and primitive-id channels.
 * Atomic: the bytes go to a temporary file next to path (removed on any
 * failure), renamed into place only after every write, the flush and the
 * close succeeded; a full disk gives RTP_ERR_IO and leaves path as it was.
 * Thread-safe and reentrant for the direct formats (no shared state): a
 * player may write frame N on one thread while it traces frame N+1. */
rtp_status rtp_image_write(const char *path, const rtp_image *img, rtp_error *err);
/* 1 when rtp_image_write(path, ...) would go through the OpenImageIO module
 * (so a player should preload it, see below), 0 for the formats written
 * directly (.png, .ppm, .pfm). Looks only at the extension; thread-safe. */
int rtp_image_needs_module(const char *path);
/* Loads the image module now (a player calls this on a second thread while
 * it decodes and traces its first frame, when rtp_image_needs_module says
 * the output needs it). Thread-safe, idempotent. */
void rtp_image_preload(void);
/* PSNR (dB, peak 1; inf when equal) and largest absolute channel
 * difference of two images' RGB, computed over the float pixels before any
 * 8-bit quantisation of the output file. */
rtp_status rtp_image_compare(const rtp_image *a, const rtp_image *b, double *psnr, double *max_abs, rtp_error *err);
/* Reads RGB of an image file (tests, comparisons) through the OpenImageIO
 * module, whatever the format; allocates img->rgb only. */
rtp_status rtp_image_read(const char *path, rtp_image *img, rtp_error *err);

#ifdef __cplusplus
}
#endif
#endif
