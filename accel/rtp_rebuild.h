/* rtp_rebuild.h - when to rebuild a per-frame hierarchy instead of refitting.
 *
 * A policy is parsed once from text and then stepped once per frame with the
 * SAH cost of the hierarchy as it would be used for that frame (after a
 * refit). Plain data, no allocation, no global state.
 *   "never"    refit forever (only the first frame builds)
 *   "every:N"  rebuild on frames 0, N, 2N, ... (N >= 1; "every:1" rebuilds
 *              every frame)
 *   "auto:K"   rebuild when the refitted cost exceeds K times the cost
 *              measured right after the last rebuild (K > 1, finite)
 * The caller reports the cost right after each rebuild with
 * rtp_rebuild_note_built, which sets the auto:K reference.
 */
#ifndef RTP_REBUILD_H
#define RTP_REBUILD_H

#include "rtp_base.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef enum rtp_rebuild_kind {
    RTP_REBUILD_NEVER = 0,
    RTP_REBUILD_EVERY = 1,
    RTP_REBUILD_AUTO = 2,
} rtp_rebuild_kind;

typedef struct rtp_rebuild_policy {
    rtp_rebuild_kind kind;
    uint32_t every;        /* N of every:N */
    double factor;         /* K of auto:K */
    double built_cost;     /* cost right after the last rebuild; 0 = none yet */
    uint32_t last_build;   /* frame of the last rebuild */
    int built;             /* a build happened (frame 0 always builds) */
} rtp_rebuild_policy;

/* Parses "never", "every:N", "auto:K" (C locale, no surrounding spaces).
 * RTP_ERR_USAGE naming the text on anything else. */
rtp_status rtp_rebuild_parse(const char *text, rtp_rebuild_policy *out, rtp_error *err);

/* Writes the canonical text ("never", "every:4", "auto:1.5") into buf. */
void rtp_rebuild_format(const rtp_rebuild_policy *p, char *buf, size_t size);

/* Should `frame` rebuild? refit_cost is the SAH cost after refitting the
 * current hierarchy to this frame (ignored by never/every; pass 0 when not
 * computed). The first call always says yes; frames must not go backwards
 * (a smaller frame than the last rebuild also says yes: a restart). */
int rtp_rebuild_should(rtp_rebuild_policy *p, uint32_t frame, double refit_cost);

/* Records that `frame` was rebuilt and the cost of the fresh hierarchy. */
void rtp_rebuild_note_built(rtp_rebuild_policy *p, uint32_t frame, double built_cost);

#ifdef __cplusplus
}
#endif
#endif
