#include "rtp_base.h"

#include <stdio.h>
#include <stdlib.h>
#if defined(__linux__)
#include <sys/mman.h>
#include <unistd.h>
#endif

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

/* Under AddressSanitizer big buffers are plain 64-byte aligned heap blocks
 * of exactly the size asked: mapped memory has no redzones, and the header
 * below would leave slack, so overruns would go unseen. */
#if defined(__SANITIZE_ADDRESS__)
#define RTP_BIG_PLAIN 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define RTP_BIG_PLAIN 1
#endif
#endif

#ifdef RTP_BIG_PLAIN
void *rtp_big_alloc(size_t n)
{
    void *p = NULL;
    return posix_memalign(&p, 64, n ? n : 1) == 0 ? p : NULL;
}

void rtp_big_free(void *p) { free(p); }
#else
/* The 64 bytes before a big buffer: how it was allocated. */
typedef struct big_head {
    void *base;  /* malloc'd block, or the mapping */
    size_t len;  /* mapping length; 0 for malloc */
} big_head;
#define BIG_HEAD 64
#define BIG_PAGE ((size_t)2 << 20)

void *rtp_big_alloc(size_t n)
{
    if (n > SIZE_MAX - 2 * BIG_PAGE) return NULL;
#if defined(__linux__) && defined(MADV_HUGEPAGE)
    if (n >= RTP_BIG_MIN) {
        /* Map one huge page more than needed and use the 2 MB-aligned part.
         * The slack is address space only (never touched), so it is not
         * trimmed: memory-map calls are slow and jittery in some VMs (1-3 ms
         * each seen here), so a buffer costs two of them. */
        const size_t len = (n + BIG_HEAD + BIG_PAGE - 1) & ~(BIG_PAGE - 1);
        uint8_t *m = mmap(NULL, len + BIG_PAGE, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
        if (m != MAP_FAILED) {
            uint8_t *a = (uint8_t *)(((uintptr_t)m + BIG_PAGE - 1) & ~(uintptr_t)(BIG_PAGE - 1));
            (void)madvise(a, len, MADV_HUGEPAGE); /* advice: ignored where huge pages are off */
            big_head *h = (big_head *)a;
            h->base = m;
            h->len = len + BIG_PAGE;
            return a + BIG_HEAD;
        }
    }
#endif
    uint8_t *m = malloc(n + 2 * BIG_HEAD);
    if (!m) return NULL;
    uint8_t *a = (uint8_t *)(((uintptr_t)m + 2 * BIG_HEAD - 1) & ~(uintptr_t)(BIG_HEAD - 1));
    big_head *h = (big_head *)(a - BIG_HEAD);
    h->base = m;
    h->len = 0;
    return a;
}

void rtp_big_free(void *p)
{
    if (!p) return;
    big_head *h = (big_head *)((uint8_t *)p - BIG_HEAD);
#if defined(__linux__) && defined(MADV_HUGEPAGE)
    if (h->len) {
        munmap(h->base, h->len);
        return;
    }
#endif
    free(h->base);
}
#endif

/* MADV_POPULATE_WRITE is Linux 5.14; older kernels refuse it (EINVAL), and
 * the pages then fault one by one as before. */
#if defined(__linux__) && !defined(MADV_POPULATE_WRITE)
#define MADV_POPULATE_WRITE 23
#endif

void rtp_prefault(void *p, size_t n)
{
#if defined(__linux__)
    if (!p || n < RTP_PREFAULT_MIN) return;
    const long ps = sysconf(_SC_PAGESIZE);
    if (ps <= 0) return;
    const uintptr_t page = (uintptr_t)ps;
    const uintptr_t lo = ((uintptr_t)p + page - 1) & ~(page - 1), hi = ((uintptr_t)p + n) & ~(page - 1);
    if (hi > lo) (void)madvise((void *)lo, hi - lo, MADV_POPULATE_WRITE);
#else
    (void)p, (void)n;
#endif
}
