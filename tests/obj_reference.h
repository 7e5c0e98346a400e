/* obj_reference.h - the previous OBJ importer, the reference of test_obj.c
 * (see obj_reference.c). */
#ifndef RTP_OBJ_REFERENCE_H
#define RTP_OBJ_REFERENCE_H

#include "rtp_import.h"

rtp_status rtp_test_obj_reference(const char *const *paths, uint32_t count, const rtp_import_options *opt,
                                  rtp_scene *scene, rtp_error *err);

#endif
