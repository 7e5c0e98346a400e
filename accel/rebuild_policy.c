/* rebuild_policy.c - parse and step the refit/rebuild policy (rtp_rebuild.h). */
#include "rtp_rebuild.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* Strict decimal parsers: digits only (no sign, spaces or hex), C locale. */
static int parse_u32(const char *s, uint32_t *out)
{
    if (!*s) return 0;
    uint64_t v = 0;
    for (; *s; s++) {
        if (*s < '0' || *s > '9') return 0;
        v = v * 10 + (uint64_t)(*s - '0');
        if (v > UINT32_MAX) return 0;
    }
    *out = (uint32_t)v;
    return 1;
}

static int parse_factor(const char *s, double *out)
{
    /* [0-9]+(.[0-9]+)? : locale-independent by construction */
    double v = 0.0, scale = 1.0;
    int digits = 0, frac = 0;
    for (; *s; s++) {
        if (*s == '.' && !frac) {
            if (!digits) return 0;
            frac = 1;
            digits = 0;
            continue;
        }
        if (*s < '0' || *s > '9') return 0;
        if (frac) {
            scale /= 10.0;
            v += (*s - '0') * scale;
        } else {
            v = v * 10.0 + (*s - '0');
        }
        digits++;
        if (digits > 12) return 0;
    }
    if (!digits) return 0;
    *out = v;
    return 1;
}

rtp_status rtp_rebuild_parse(const char *text, rtp_rebuild_policy *out, rtp_error *err)
{
    memset(out, 0, sizeof *out);
    if (!text) return rtp_fail(err, RTP_ERR_USAGE, "rebuild policy: missing (never, every:N or auto:K)");
    if (strcmp(text, "never") == 0) {
        out->kind = RTP_REBUILD_NEVER;
        return RTP_OK;
    }
    if (strncmp(text, "every:", 6) == 0) {
        uint32_t n;
        if (!parse_u32(text + 6, &n) || n == 0)
            return rtp_fail(err, RTP_ERR_USAGE, "rebuild policy '%.100s': N of every:N must be an integer >= 1", text);
        out->kind = RTP_REBUILD_EVERY;
        out->every = n;
        return RTP_OK;
    }
    if (strncmp(text, "auto:", 5) == 0) {
        double k;
        if (!parse_factor(text + 5, &k) || !(k > 1.0) || !isfinite(k))
            return rtp_fail(err, RTP_ERR_USAGE, "rebuild policy '%.100s': K of auto:K must be a number > 1", text);
        out->kind = RTP_REBUILD_AUTO;
        out->factor = k;
        return RTP_OK;
    }
    return rtp_fail(err, RTP_ERR_USAGE, "rebuild policy '%.100s': expected never, every:N or auto:K", text);
}

void rtp_rebuild_format(const rtp_rebuild_policy *p, char *buf, size_t size)
{
    if (!size) return;
    switch (p->kind) {
    case RTP_REBUILD_EVERY: snprintf(buf, size, "every:%u", (unsigned)p->every); break;
    case RTP_REBUILD_AUTO: snprintf(buf, size, "auto:%g", p->factor); break;
    default: snprintf(buf, size, "never"); break;
    }
}

int rtp_rebuild_should(rtp_rebuild_policy *p, uint32_t frame, double refit_cost)
{
    if (!p->built || frame < p->last_build) return 1;
    switch (p->kind) {
    case RTP_REBUILD_EVERY: return (frame - p->last_build) >= p->every;
    case RTP_REBUILD_AUTO:
        /* NaN cost (degenerate frame) counts as degraded. */
        return !(refit_cost <= p->factor * p->built_cost);
    default: return 0;
    }
}

void rtp_rebuild_note_built(rtp_rebuild_policy *p, uint32_t frame, double built_cost)
{
    p->built = 1;
    p->last_build = frame;
    p->built_cost = built_cost;
}
