/* rtp_reference.h - the slow, exact path used to measure the fast one.
 *
 * Same traversal as rtp_bvh_intersect1, but every triangle test runs in
 * double precision (the watertight algorithm evaluated in doubles), so the
 * only differences from the fast path are the ones under test: quantised
 * positions, refitted instead of rebuilt trees, packet modes. */
#ifndef RTP_REFERENCE_H
#define RTP_REFERENCE_H

#include "rtp_accel.h"

#ifdef __cplusplus
extern "C" {
#endif

int rtp_bvh_intersect1_precise(const rtp_bvh_node *nodes, const float *positions, const uint32_t *indices,
                               const rtp_ray *ray, rtp_hit *hit);

#ifdef __cplusplus
}
#endif
#endif
