#include "rtp_base.h"

#include <stdio.h>
#include <stdlib.h>

const char *rtp_status_name(rtp_status s)
{
    switch (s) {
#define RTP_X_NAME(name, value, exitcode) case name: return #name;
        RTP_STATUS_LIST(RTP_X_NAME)
#undef RTP_X_NAME
    }
    return "RTP_ERR_UNKNOWN";
}

int rtp_status_exit_code(rtp_status s)
{
    switch (s) {
#define RTP_X_EXIT(name, value, exitcode) case name: return exitcode;
        RTP_STATUS_LIST(RTP_X_EXIT)
#undef RTP_X_EXIT
    }
    return 4;
}

rtp_status rtp_failv(rtp_error *err, rtp_status code, const char *fmt, va_list ap)
{
    if (err && err->code == RTP_OK) {
        err->code = code;
        vsnprintf(err->message, sizeof err->message, fmt, ap);
    }
    return code;
}

rtp_status rtp_fail(rtp_error *err, rtp_status code, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    rtp_failv(err, code, fmt, ap);
    va_end(ap);
    return code;
}

int rtp_grow(void **p, size_t *cap, size_t need, size_t elem, size_t first)
{
    if (need <= *cap) return 1;
    size_t c = *cap ? *cap : first;
    while (c < need) {
        if (c > SIZE_MAX / 2 / elem) return 0;
        c *= 2;
    }
    void *g = realloc(*p, c * elem);
    if (!g) return 0;
    *p = g;
    *cap = c;
    return 1;
}
