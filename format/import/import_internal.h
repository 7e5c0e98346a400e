/* import_internal.h - shared by the source readers only. */
#ifndef RTP_IMPORT_INTERNAL_H
#define RTP_IMPORT_INTERNAL_H

#include "rtp_file.h"
#include "rtp_import.h"

/* The common start of a single-frame mesh reader (PLY, JS mesh modules):
 * checks opt->fps (default 30) and that the scene can take a one-frame
 * object, then maps the whole file (rtp_map_file: NUL after the last byte;
 * release with rtp_unmap_file). */
rtp_status rtp_import_begin_single_frame(const char *path, const rtp_import_options *opt, const rtp_scene *scene,
                                         double *fps, rtp_file_map *map, rtp_error *err);

/* rtp_import_obj_sequence with files cut into chunks of about chunk_bytes
 * (0 = the default, 4 MB) for the parallel parse: tests cut small files
 * into many chunks to check that the result does not depend on them. */
rtp_status rtp_import_obj_chunked_(const char *const *paths, uint32_t count, const rtp_import_options *opt,
                                   size_t chunk_bytes, rtp_scene *scene, rtp_error *err);

#endif
