/* rtp_base.h - error vocabulary and checked arithmetic shared by every rtpack module.
 *
 * Library code never prints or exits: it fills an rtp_error and returns its code.
 * Only cli/ turns an rtp_error into a line on stderr and an exit code.
 */
#ifndef RTP_BASE_H
#define RTP_BASE_H

#include <float.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* X-macro: name, value, exit code of the CLI. Values are stable. */
#define RTP_STATUS_LIST(X)            \
    X(RTP_OK, 0, 0)                   \
    X(RTP_ERR_USAGE, 1, 1)            \
    X(RTP_ERR_IO, 2, 2)               \
    X(RTP_ERR_INVALID, 3, 3)          \
    X(RTP_ERR_RUNTIME, 4, 4)          \
    X(RTP_ERR_UNSUPPORTED, 5, 5)      \
    X(RTP_ERR_NOMEM, 6, 4)

typedef enum rtp_status {
#define RTP_X_ENUM(name, value, exitcode) name = value,
    RTP_STATUS_LIST(RTP_X_ENUM)
#undef RTP_X_ENUM
} rtp_status;

/* One error record: code plus a single human-readable line that already names
 * the file and the place ("cloth_0003.obj:17: face index 9 out of range"). */
typedef struct rtp_error {
    rtp_status code;
    char message[1024];
} rtp_error;

const char *rtp_status_name(rtp_status s);
int rtp_status_exit_code(rtp_status s);

/* Sets err (when err is non-NULL and still RTP_OK: the first error wins) and
 * returns code, so callers can write `return rtp_fail(err, ...)`. */
rtp_status rtp_fail(rtp_error *err, rtp_status code, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;
rtp_status rtp_failv(rtp_error *err, rtp_status code, const char *fmt, va_list ap);

/* Progress of a long operation, for a caller that shows it (the CLI's
 * progress line: the library never prints). fn is called with a stage name
 * ("import", "classify", "encode", "hierarchies", "write"), the units done
 * and the total, only on the thread that called into the library, never
 * from worker threads; within a stage done never decreases and the stage's
 * last call has done == total. A zeroed rtp_progress_cb reports nothing. */
typedef void (*rtp_progress_fn)(void *user, const char *stage, uint64_t done, uint64_t total);
typedef struct rtp_progress_cb {
    rtp_progress_fn fn;
    void *user;
} rtp_progress_cb;

static inline void rtp_progress(const rtp_progress_cb *cb, const char *stage, uint64_t done, uint64_t total)
{
    if (cb && cb->fn) cb->fn(cb->user, stage, done, total);
}

/* Checked arithmetic on counts that come from files. Return 0 on overflow. */
static inline int rtp_mul_ok(uint64_t a, uint64_t b, uint64_t *out)
{
    if (a != 0 && b > UINT64_MAX / a) return 0;
    *out = a * b;
    return 1;
}
static inline int rtp_add_ok(uint64_t a, uint64_t b, uint64_t *out)
{
    if (b > UINT64_MAX - a) return 0;
    *out = a + b;
    return 1;
}
/* Is [offset, offset+len) inside [0, size)? Written in subtraction form. */
static inline int rtp_range_ok(uint64_t offset, uint64_t len, uint64_t size)
{
    return offset <= size && len <= size - offset;
}

/* A box read from a file: the first axis (0..2) on which [lo, hi] is not
 * finite with lo <= hi (NaN fails every comparison), or -1 when it is. */
static inline int rtp_box_bad_axis(const float lo[3], const float hi[3])
{
    for (int k = 0; k < 3; k++)
        if (!(lo[k] <= hi[k] && lo[k] >= -FLT_MAX && hi[k] <= FLT_MAX)) return k;
    return -1;
}

/* Grows *p (an array of *cap elements of elem bytes) to hold at least need
 * elements, doubling from `first`; returns 0 on overflow or no memory, with
 * *p and *cap unchanged. */
int rtp_grow(void **p, size_t *cap, size_t need, size_t elem, size_t first);

/* Large buffers that are written soon after allocation (decoder state,
 * decoded positions, hierarchy copies, images). A first frame pays for
 * every fresh page it touches: about 2.3 ms per MB of 4 KB pages in a VM,
 * 0.15 ms per 2 MB huge page (measured on the EPYC). On Linux, requests of
 * at least RTP_BIG_MIN bytes are mmapped 2 MB-aligned with MADV_HUGEPAGE,
 * honoured when transparent huge pages are "madvise" or "always"; the rest,
 * and other systems, use malloc. A huge page holds up to 2 MB more than was
 * asked for, so this is for a few large buffers only. The memory is
 * 64-byte aligned and not zeroed; NULL when out of memory. */
#define RTP_BIG_MIN ((size_t)256 << 10)
void *rtp_big_alloc(size_t n);
void rtp_big_free(void *p);

/* Fresh memory that is about to be written whole (an importer's output
 * arrays): its pages are mapped in one call (MADV_POPULATE_WRITE) instead of
 * one fault each as the writes reach them, 4.2 -> 1.9 ms for 18 MB in this
 * VM, where every fault traps. Only for buffers of at least
 * RTP_PREFAULT_MIN bytes that will be written entirely; a no-op elsewhere
 * and on kernels before 5.14. */
#define RTP_PREFAULT_MIN ((size_t)1 << 20)
void rtp_prefault(void *p, size_t n);

#ifdef __cplusplus
}
#endif
#endif
