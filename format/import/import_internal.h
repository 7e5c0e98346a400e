/* import_internal.h - shared by the source readers only. */
#ifndef RTP_IMPORT_INTERNAL_H
#define RTP_IMPORT_INTERNAL_H

#include "rtp_file.h"
#include "rtp_import.h"

/* The common start of a single-frame mesh reader (PLY, JS mesh modules):
 * checks opt->fps (default 30) and that the scene can take a one-frame
 * object, then reads the whole file (free *data). */
rtp_status rtp_import_begin_single_frame(const char *path, const rtp_import_options *opt, const rtp_scene *scene,
                                         double *fps, uint8_t **data, size_t *size, rtp_error *err);

#endif
