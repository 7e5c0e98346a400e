/* paths.c - expand an input argument into a list of existing paths.
 *
 * Three forms, tried in this order:
 *   1. A path naming an existing file is taken literally (so a file whose
 *      name happens to contain '%' or '[' still opens).
 *   2. A printf pattern with exactly one integer conversion (%d, %i, %u with
 *      optional '0' / '-' flags and a width, e.g. cloth_%04d.obj; "%%" is a
 *      literal '%'): frame numbers are probed from 0, or from 1 when 0 is
 *      missing, up to the first missing file. The list is in frame order.
 *   3. A glob (the string holds one of * ? [): glob(3), then sorted with a
 *      natural order (digit runs compare by value, ties by byte order) so
 *      frame_9 precedes frame_10 whatever the padding. Deterministic: no
 *      locale, no file-system order.
 * Anything else expands to itself even when it does not exist: the reader
 * then reports the missing file with its own message.
 */
#include "rtp_import.h"

#include <glob.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

/* Longest frame number run probed: the counter is uint32, and a pattern
 * matching more than this many files is not a frame sequence. */
#define RTP_MAX_PATTERN_FRAMES 10000000u

static int file_exists(const char *path)
{
    struct stat st;
    return stat(path, &st) == 0 && !S_ISDIR(st.st_mode);
}

static char *dup_str(const char *s)
{
    size_t n = strlen(s) + 1;
    char *d = malloc(n);
    if (d) memcpy(d, s, n);
    return d;
}

void rtp_free_paths(char **paths, uint32_t count)
{
    if (!paths) return;
    for (uint32_t i = 0; i < count; i++) free(paths[i]);
    free(paths);
}

/* A growing list of owned strings. */
typedef struct path_list {
    char **v;
    uint32_t n, cap;
} path_list;

static int list_push(path_list *l, const char *s)
{
    if (l->n == l->cap) {
        uint32_t cap = l->cap ? l->cap * 2 : 16;
        if (cap < l->cap) return 0;
        char **g = realloc(l->v, (size_t)cap * sizeof *g);
        if (!g) return 0;
        l->v = g;
        l->cap = cap;
    }
    char *d = dup_str(s);
    if (!d) return 0;
    l->v[l->n++] = d;
    return 1;
}

/* ---- printf patterns --------------------------------------------------- */

typedef struct frame_pattern {
    const char *text;  /* the whole pattern */
    size_t conv_begin; /* offset of the '%' of the integer conversion */
    size_t conv_end;   /* one past its conversion letter */
    int zero_pad, left, width;
} frame_pattern;

/* Returns 1 when text holds exactly one integer conversion and otherwise only
 * "%%" escapes; anything else ('%s', two conversions, a stray '%') is not a
 * pattern. */
static int parse_pattern(const char *text, frame_pattern *fp)
{
    int found = 0;
    memset(fp, 0, sizeof *fp);
    fp->text = text;
    for (size_t i = 0; text[i]; i++) {
        if (text[i] != '%') continue;
        if (text[i + 1] == '%') {
            i++;
            continue;
        }
        size_t j = i + 1;
        int zero = 0, left = 0, width = 0;
        for (; text[j] == '0' || text[j] == '-'; j++) {
            if (text[j] == '0') zero = 1;
            else left = 1;
        }
        for (; text[j] >= '0' && text[j] <= '9'; j++) {
            if (width > 64) return 0;
            width = width * 10 + (text[j] - '0');
        }
        if (width > 64) return 0;
        if (text[j] != 'd' && text[j] != 'i' && text[j] != 'u') return 0;
        if (found) return 0;
        found = 1;
        fp->conv_begin = i;
        fp->conv_end = j + 1;
        fp->zero_pad = zero && !left;
        fp->left = left;
        fp->width = width;
        i = j;
    }
    return found;
}

/* Appends text[a, b) to out with "%%" turned into '%'. */
static size_t copy_literal(char *out, size_t pos, size_t cap, const char *text, size_t a, size_t b)
{
    for (size_t i = a; i < b; i++) {
        if (text[i] == '%' && i + 1 < b && text[i + 1] == '%') i++;
        if (pos + 1 < cap) out[pos] = text[i];
        pos++;
    }
    return pos;
}

/* Formats the pattern for one frame number without handing the user's string
 * to printf as a format. Returns 0 when the result does not fit. */
static int format_frame(const frame_pattern *fp, uint32_t frame, char *out, size_t cap)
{
    char num[96];
    if (fp->zero_pad) snprintf(num, sizeof num, "%0*u", fp->width, frame);
    else if (fp->left) snprintf(num, sizeof num, "%-*u", fp->width, frame);
    else snprintf(num, sizeof num, "%*u", fp->width, frame);
    size_t len = strlen(fp->text);
    size_t pos = copy_literal(out, 0, cap, fp->text, 0, fp->conv_begin);
    for (const char *c = num; *c; c++) {
        if (pos + 1 < cap) out[pos] = *c;
        pos++;
    }
    pos = copy_literal(out, pos, cap, fp->text, fp->conv_end, len);
    if (pos >= cap) return 0;
    out[pos] = 0;
    return 1;
}

static rtp_status expand_pattern(const frame_pattern *fp, path_list *l, rtp_error *err)
{
    size_t cap = strlen(fp->text) + 128;
    char *buf = malloc(cap);
    if (!buf) return rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
    uint32_t start = 0;
    if (!format_frame(fp, 0, buf, cap)) goto too_long;
    if (!file_exists(buf)) {
        start = 1;
        if (!format_frame(fp, 1, buf, cap)) goto too_long;
        if (!file_exists(buf)) {
            free(buf);
            return rtp_fail(err, RTP_ERR_IO, "%s: no file matches the pattern (probed frames 0 and 1)", fp->text);
        }
    }
    for (uint32_t f = start;; f++) {
        if (!format_frame(fp, f, buf, cap)) goto too_long;
        if (!file_exists(buf)) break;
        if (l->n >= RTP_MAX_PATTERN_FRAMES) {
            free(buf);
            return rtp_fail(err, RTP_ERR_USAGE, "%s: pattern matches more than %u files", fp->text,
                            RTP_MAX_PATTERN_FRAMES);
        }
        if (!list_push(l, buf)) {
            free(buf);
            return rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
        }
    }
    free(buf);
    return RTP_OK;
too_long:
    free(buf);
    return rtp_fail(err, RTP_ERR_USAGE, "%s: pattern expands to an overlong path", fp->text);
}

/* ---- globs ------------------------------------------------------------- */

/* Natural order: runs of digits compare by numeric value (leading zeros
 * ignored; on equal value the shorter run first), everything else by
 * unsigned byte; full byte order breaks remaining ties. */
static int natural_cmp(const char *a, const char *b)
{
    const unsigned char *p = (const unsigned char *)a, *q = (const unsigned char *)b;
    while (*p && *q) {
        if (*p >= '0' && *p <= '9' && *q >= '0' && *q <= '9') {
            const unsigned char *p0 = p, *q0 = q;
            while (*p == '0') p++;
            while (*q == '0') q++;
            const unsigned char *ps = p, *qs = q;
            while (*p >= '0' && *p <= '9') p++;
            while (*q >= '0' && *q <= '9') q++;
            size_t lp = (size_t)(p - ps), lq = (size_t)(q - qs);
            if (lp != lq) return lp < lq ? -1 : 1;
            int c = memcmp(ps, qs, lp);
            if (c) return c < 0 ? -1 : 1;
            size_t rp = (size_t)(p - p0), rq = (size_t)(q - q0);
            if (rp != rq) return rp < rq ? -1 : 1;
            continue;
        }
        if (*p != *q) return *p < *q ? -1 : 1;
        p++;
        q++;
    }
    if (*p || *q) return *p ? 1 : -1;
    return strcmp(a, b);
}

static int natural_qsort_cmp(const void *x, const void *y)
{
    return natural_cmp(*(char *const *)x, *(char *const *)y);
}

static rtp_status expand_glob(const char *pattern, path_list *l, rtp_error *err)
{
    glob_t g;
    memset(&g, 0, sizeof g);
    int rc = glob(pattern, GLOB_NOSORT, NULL, &g);
    if (rc == GLOB_NOMATCH || (rc == 0 && g.gl_pathc == 0)) {
        globfree(&g);
        return rtp_fail(err, RTP_ERR_IO, "%s: no file matches the pattern", pattern);
    }
    if (rc == GLOB_NOSPACE) {
        globfree(&g);
        return rtp_fail(err, RTP_ERR_NOMEM, "%s: out of memory expanding the pattern", pattern);
    }
    if (rc != 0) {
        globfree(&g);
        return rtp_fail(err, RTP_ERR_IO, "%s: cannot expand the pattern (read error)", pattern);
    }
    rtp_status st = RTP_OK;
    for (size_t i = 0; i < g.gl_pathc; i++) {
        if (!file_exists(g.gl_pathv[i])) continue; /* directories */
        if (l->n >= RTP_MAX_PATTERN_FRAMES) {
            st = rtp_fail(err, RTP_ERR_USAGE, "%s: pattern matches more than %u files", pattern,
                          RTP_MAX_PATTERN_FRAMES);
            break;
        }
        if (!list_push(l, g.gl_pathv[i])) {
            st = rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
            break;
        }
    }
    globfree(&g);
    if (st == RTP_OK && l->n == 0) st = rtp_fail(err, RTP_ERR_IO, "%s: no file matches the pattern", pattern);
    if (st == RTP_OK) qsort(l->v, l->n, sizeof *l->v, natural_qsort_cmp);
    return st;
}

rtp_status rtp_expand_inputs(const char *pattern, char ***out, uint32_t *count, rtp_error *err)
{
    *out = NULL;
    *count = 0;
    if (!pattern || !*pattern) return rtp_fail(err, RTP_ERR_USAGE, "empty input path");
    path_list l = {NULL, 0, 0};
    rtp_status st = RTP_OK;
    frame_pattern fp;
    if (file_exists(pattern)) {
        if (!list_push(&l, pattern)) st = rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
    } else if (parse_pattern(pattern, &fp)) {
        st = expand_pattern(&fp, &l, err);
    } else if (strpbrk(pattern, "*?[")) {
        st = expand_glob(pattern, &l, err);
    } else {
        if (!list_push(&l, pattern)) st = rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
    }
    if (st != RTP_OK) {
        rtp_free_paths(l.v, l.n);
        return st;
    }
    *out = l.v;
    *count = l.n;
    return RTP_OK;
}
