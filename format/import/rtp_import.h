/* rtp_import.h - source-format readers (and a few writers) producing rtp_scene.
 *
 * Each reader appends objects to `scene` (which the caller initialised with
 * rtp_scene_init) and sets frame_count / seconds_per_frame. On failure it
 * returns the error code with err->message naming file and place (line, byte
 * offset, accessor, ...) and the scene may hold partial data: the caller
 * frees it. Readers never print; warnings go to rtp_scene_warn.
 * Hostile input is the normal case: every count and offset from a file is
 * checked before it sizes an allocation or indexes an array.
 */
#ifndef RTP_IMPORT_H
#define RTP_IMPORT_H

#include "rtp_scene.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Dispatch on the inputs' extensions: a list of .obj frames (or one printf
 * pattern like frames/cloth_%04d.obj, or a glob), .ply, a base mesh followed
 * by a .pc2 / .mdd cache, .gltf / .glb, .drc, .aff, .md2, and .js/.json mesh
 * modules ({positions, cells} arrays, as npm mesh packages ship them).
 * opt->layers adds further layers (rtp_import_options); the inputs, when
 * there are any, are the first layer. */
rtp_status rtp_import_files(const char *const *inputs, uint32_t input_count,
                            const rtp_import_options *opt, rtp_scene *scene, rtp_error *err);

/* One layer's inputs: spec split at ':' into parts[0..n) (pointers into
 * the copy *buf); the caller frees *buf and *parts, also on failure. An
 * empty input is RTP_ERR_USAGE. */
rtp_status rtp_split_layer(const char *spec, char **buf, const char ***parts, uint32_t *n, rtp_error *err);

/* Expands a printf pattern (%d, %04d, ...) or a glob into a sorted list of
 * existing paths; a plain path expands to itself. *out is malloc'd, each
 * string too; free with rtp_free_paths. */
rtp_status rtp_expand_inputs(const char *pattern, char ***out, uint32_t *count, rtp_error *err);
void rtp_free_paths(char **paths, uint32_t count);

/* OBJ: each file is one frame; objects split by `o` statements. */
rtp_status rtp_import_obj_sequence(const char *const *paths, uint32_t count,
                                   const rtp_import_options *opt, rtp_scene *scene, rtp_error *err);
rtp_status rtp_import_ply(const char *path, const rtp_import_options *opt,
                          rtp_scene *scene, rtp_error *err);
/* PC2 (little-endian) or MDD (big-endian) cache applied to the single-frame
 * scene already in `scene` (its vertex counts must match, object by object
 * in order, summed). */
rtp_status rtp_import_pointcache(const char *path, const rtp_import_options *opt,
                                 rtp_scene *scene, rtp_error *err);
rtp_status rtp_import_gltf(const char *path, const rtp_import_options *opt,
                           rtp_scene *scene, rtp_error *err);
rtp_status rtp_import_drc(const char *path, const rtp_import_options *opt,
                          rtp_scene *scene, rtp_error *err);
rtp_status rtp_import_aff(const char *path, const rtp_import_options *opt,
                          rtp_scene *scene, rtp_error *err);
rtp_status rtp_import_md2(const char *path, const rtp_import_options *opt,
                          rtp_scene *scene, rtp_error *err);

/* Writers. OBJ of one frame (world-space triangles, one `o` per object);
 * PC2 of all frames of a fixed-topology scene (objects concatenated). Both
 * write to a temporary file and rename it into place. */
rtp_status rtp_write_obj_frame(const char *path, const rtp_scene *scene, uint32_t frame, rtp_error *err);
/* The same, with "frame label_frame of label_count" in the header comment
 * (a one-frame scene holding frame N of a longer sequence). */
rtp_status rtp_write_obj_frame_labelled(const char *path, const rtp_scene *scene, uint32_t frame, uint32_t label_frame,
                                        uint32_t label_count, rtp_error *err);
rtp_status rtp_write_pc2(const char *path, const rtp_scene *scene, rtp_error *err);

#ifdef __cplusplus
}
#endif
#endif
