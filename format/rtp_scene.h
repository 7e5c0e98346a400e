/* rtp_scene.h - the in-memory scene model every importer produces and the
 * compiler consumes.
 *
 * A scene is a list of objects sampled at frame_count frames spaced
 * seconds_per_frame apart. Each object owns its arrays (malloc'd); a scene is
 * released with one rtp_scene_free. The object's class is never declared by an
 * importer: rtp_scene_classify computes it from the data.
 */
#ifndef RTP_SCENE_H
#define RTP_SCENE_H

#include "rtp_base.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef enum rtp_class {
    RTP_CLASS_UNCLASSIFIED = 0,
    RTP_CLASS_STATIC = 1,   /* every frame equals frame 0 (within tolerance) */
    RTP_CLASS_RIGID = 2,    /* one affine 3x4 transform per frame reproduces it */
    RTP_CLASS_DEFORMING = 3,/* fixed topology, anything else */
    RTP_CLASS_TOPOLOGY = 4, /* triangle count or indices change across frames */
} rtp_class;

const char *rtp_class_name(rtp_class c);

/* One frame of a topology-changing object: its own vertices and triangles. */
typedef struct rtp_frame_mesh {
    uint32_t vertex_count;
    uint32_t triangle_count;
    float *positions;   /* vertex_count * 3 */
    uint32_t *indices;  /* triangle_count * 3, each < vertex_count */
} rtp_frame_mesh;

typedef struct rtp_object {
    char *name;              /* never NULL after rtp_scene_add_object */

    /* Fixed topology (frames == NULL): */
    uint32_t vertex_count;
    uint32_t triangle_count;
    uint32_t *indices;       /* triangle_count * 3, shared by all frames */
    float *positions;        /* frame_count * vertex_count * 3, frame-major
                                (one frame when single_frame is set) */
    float *normals;          /* NULL, or the same shape as positions */
    int single_frame;        /* positions/normals hold one frame that stands for
                                every frame: an importer that knows an object
                                never moves stores it once (it classifies static) */

    /* Topology-changing objects set frames (frame_count entries) instead and
     * leave indices/positions NULL. Importers may also fill frames for objects
     * whose topology happens to be fixed: rtp_scene_classify folds those back. */
    rtp_frame_mesh *frames;

    /* Filled by rtp_scene_classify. */
    rtp_class cls;
    float *transforms;       /* RIGID only: frame_count * 12, row-major 3x4
                                mapping frame-0 positions to frame f */
    double fit_error;        /* largest position error of the chosen model */
} rtp_object;

/* A camera at every frame (animated cameras repeat; static ones too). */
typedef struct rtp_camera {
    char *name;
    float *eye, *target, *up;   /* frame_count * 3 each */
    float *fov_y_deg;           /* frame_count */
} rtp_camera;

typedef struct rtp_scene {
    uint32_t frame_count;       /* >= 1 */
    double seconds_per_frame;   /* > 0 */
    uint32_t object_count;
    rtp_object *objects;
    uint32_t camera_count;
    rtp_camera *cameras;
    /* Non-fatal diagnostics from import (the CLI prints them). */
    uint32_t warning_count;
    char **warnings;
    char *source;               /* provenance: the input paths, space separated */
} rtp_scene;

/* Options shared by importers; zero-initialised means defaults. */
typedef struct rtp_import_options {
    double fps;               /* sampling rate for animated sources; 0 = 30 */
    uint32_t frames;          /* 0 = derive from fps and the animation's range */
    const char *animation;    /* name or decimal index; NULL = the first */
    int scene_index;          /* glTF scene; -1 = the default scene */
    int allow_outside_uris;   /* glTF: follow buffer URIs outside the file's folder (0 = refuse) */
    /* More layers of the same scene (`rtpack compile --layer`): each string is
     * one layer's inputs, several joined with ':' (BASE.obj:CACHE.pc2),
     * imported on its own and added with rtp_scene_append. */
    const char *const *layers;
    uint32_t layer_count;
    rtp_progress_cb progress; /* "import": frames read of the sequence (OBJ); zeroed = none */
} rtp_import_options;

void rtp_scene_init(rtp_scene *s);
void rtp_scene_free(rtp_scene *s);

/* Appends a zeroed object with a copy of name; returns it or NULL (no memory).
 * The pointer is valid until the next add. */
rtp_object *rtp_scene_add_object(rtp_scene *s, const char *name);
rtp_camera *rtp_scene_add_camera(rtp_scene *s, const char *name);

void rtp_scene_warn(rtp_scene *s, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;

/* Adds src's objects, cameras and warnings to dst (composition of layers:
 * `rtpack compile --layer`); src is left empty (rtp_scene_free it). A side
 * with one frame holds that pose for every frame of the other (its objects
 * become single_frame, its cameras repeat); two animated sides must have the
 * same frame count and step (within 1e-9 relative), else RTP_ERR_USAGE
 * naming `label` (the layer as given). dst may be empty (a fresh scene): it
 * then takes src as it is. */
rtp_status rtp_scene_append(rtp_scene *dst, rtp_scene *src, const char *label, rtp_error *err);

/* Checks the scene's invariants: counts, indices < vertex_count, every
 * coordinate finite. Names the object and the element on failure. */
rtp_status rtp_scene_validate(const rtp_scene *s, rtp_error *err);

/* Computes each object's class. tolerance is absolute (scene units): a frame
 * counts as equal / rigid when no vertex moves more than tolerance from what
 * the model predicts. tolerance 0 demands bit-exact floats (static) and
 * makes rigid classification exact in float arithmetic only when it is. */
rtp_status rtp_scene_classify(rtp_scene *s, double tolerance, rtp_error *err);

/* Positions of object o at frame f (fixed topology only). */
static inline const float *rtp_object_frame(const rtp_scene *s, const rtp_object *o, uint32_t f)
{
    (void)s;
    return o->positions + (o->single_frame ? 0 : (size_t)f * o->vertex_count * 3);
}

/* Axis-aligned bounds of every vertex of every frame; returns 0 when empty. */
int rtp_scene_bounds(const rtp_scene *s, float bmin[3], float bmax[3]);
/* Bounds of one frame across all objects. */
int rtp_scene_frame_bounds(const rtp_scene *s, uint32_t frame, float bmin[3], float bmax[3]);

/* Fits an affine 3x4 (row-major) mapping src to dst (n points, xyz) in double
 * precision; returns the largest residual. Falls back to a similarity
 * transform when src is planar, collinear or a point. */
double rtp_fit_affine(const float *src, const float *dst, uint32_t n, float out[12]);

/* Area-weighted vertex normals of an indexed mesh (unit length; zero for
 * vertices of no or only degenerate triangles). */
void rtp_normals_compute(const float *positions, uint32_t vertex_count, const uint32_t *triangles,
                         uint32_t triangle_count, float *out);
/* The same for vertices [lo, hi) only (out is written there alone): every
 * triangle is walked in order and adds to the vertices it owns, so any split
 * into ranges gives the bits of the whole (threads may own disjoint ranges). */
void rtp_normals_compute_range(const float *positions, uint32_t lo, uint32_t hi, const uint32_t *triangles,
                               uint32_t triangle_count, float *out);

/* Grows the box [bmin, bmax] by n points (xyz); a NaN coordinate is
 * skipped (no comparison with it holds). */
static inline void rtp_bounds_grow(float bmin[3], float bmax[3], const float *p, uint64_t n)
{
    for (uint64_t i = 0; i < n; i++)
        for (int k = 0; k < 3; k++) {
            const float v = p[i * 3 + k];
            bmin[k] = v < bmin[k] ? v : bmin[k];
            bmax[k] = v > bmax[k] ? v : bmax[k];
        }
}

static inline void rtp_xform_point(const float m[12], const float p[3], float out[3])
{
    float x = p[0], y = p[1], z = p[2];
    out[0] = m[0] * x + m[1] * y + m[2] * z + m[3];
    out[1] = m[4] * x + m[5] * y + m[6] * z + m[7];
    out[2] = m[8] * x + m[9] * y + m[10] * z + m[11];
}

#ifdef __cplusplus
}
#endif
#endif
