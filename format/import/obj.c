/* obj.c - Wavefront OBJ frame sequences.
 *
 * Each file is one frame. Read: `v` (x y z; a w or vertex colours after them
 * are ignored), `vn`, `f` in every index form (v, v/t, v//n, v/t/n, negative
 * = relative to the vertices read so far), `o` (starts an object). Polygons
 * are triangulated as fans from their first corner. Ignored without error:
 * vt, g, s, usemtl, mtllib, l, p, and every other statement (OBJ has many).
 * Statements may continue over lines with a trailing backslash.
 *
 * Vertex indices are global per file; every object gets its own compact
 * vertex array holding only the vertices its faces use, in first-use order,
 * so the output depends on the face stream only (deterministic). Objects
 * without faces are dropped. Faces before the first `o` (or in a file with no
 * `o`) belong to an object named after the first file's stem with its
 * trailing frame number removed ("cloth_0001.obj" -> "cloth").
 *
 * Per-vertex normals are kept for an object only when every corner of every
 * face names a normal and each position index always comes with the same
 * normal index (then the OBJ normals are per-vertex already); otherwise the
 * object has none. A sequence keeps normals only when every frame has them.
 *
 * Across frames, objects are matched by order. An object whose vertex count
 * or triangle indices differ from frame 0 gets per-frame meshes (frames), so
 * classification marks it topology-changing. When the object lists differ
 * (count or names), every frame is merged into one topology-changing object.
 *
 * Errors: "path:line: what" (RTP_ERR_INVALID) for malformed numbers, index 0,
 * indices out of range, non-finite coordinates and counts beyond uint32.
 * Positive indices may refer forward (checked at the end of the file, the
 * message names the line of the first offending reference).
 *
 * Speed (README.md, tests/bench/bench_import.c). Files of RTP_MAP_MIN bytes
 * or more are mapped, not copied. Numbers go through rtp_decimal_to_float,
 * exact, with strtof behind it for what it declines; indices below ten
 * million are read from one 8-byte load. A sequence of frames of at most
 * one chunk each is one parallel loop over the frames; larger files are cut
 * at line ends into chunks of about 4 MB that are parsed on every thread,
 * each into its own arrays, and joined in file order. Below 1 MB in all,
 * everything stays on the calling thread. The result, errors included, is
 * what one pass from the top gives, whatever the chunks and the thread
 * count (tests/test_obj.c compares the two):
 *  - a chunk starts after a '\n' that does not end a continuation line, so
 *    it starts a statement, on a line known once the chunks before it have
 *    counted theirs;
 *  - a negative index in a chunk after the first is relative to vertices
 *    partly before it: stored relative to the chunk's own and marked in a
 *    bitmap, then moved by the count before the chunk when the chunks are
 *    joined. Whether it is in range depends on that count too, so the chunk
 *    keeps the references that reach further back than any earlier one (the
 *    only candidates for the first one out of range);
 *  - each chunk stops at its first error; the one reported is the earliest
 *    in the file among every chunk's own first error and those references,
 *    ordered by position and, within a face corner, in the order one pass
 *    checks them (syntax, vertex index, normal index).
 */
#include "rtp_import.h"
#include "import_internal.h"
#include "rtp_decimal.h"
#include "rtp_file.h"

#include <math.h>
#include <omp.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#define NO_NORMAL UINT32_MAX
/* Largest vertex/normal count per file: indices are uint32 with UINT32_MAX
 * reserved as "none". */
#define MAX_ELEMS (UINT32_MAX - 1u)
/* Files are cut into chunks of about this size (at least one per thread
 * once a file is larger): small enough to balance two threads on a file
 * whose vertices and faces parse at different speeds, large enough that the
 * per-chunk arrays are few. */
#define OBJ_CHUNK_BYTES ((size_t)4 << 20)
#define OBJ_MAX_CHUNKS 1024
/* Only files below 16 GiB are cut: there a `v` statement takes at least 8
 * bytes, so fewer than 2^31 vertices precede any chunk and a
 * chunk-relative index fits in 32 bits. Larger files parse as one chunk. */
#define OBJ_SPLIT_LIMIT ((uint64_t)16 << 30)
/* Below this many bytes (a sequence, or a batch of frames) the parse stays
 * on the calling thread: waking the other threads costs more than it saves, and
 * far more on a loaded machine, where each parallel region waits for a
 * second thread to be scheduled. */
#define OBJ_PARALLEL_BYTES ((uint64_t)1 << 20)
/* Frames larger than a chunk are parsed in batches of at most this many
 * bytes (all mapped at once) and 4 frames per thread. */
#define OBJ_BATCH_BYTES ((uint64_t)256 << 20)

/* ---- growable arrays ---------------------------------------------------- */

static int grow(void **p, size_t *cap, size_t need, size_t elem) { return rtp_grow(p, cap, need, elem, 1024); }

/* A corner of the face being read; rel says which of its indices are
 * chunk-relative (bit 0: v, bit 1: n). */
typedef struct obj_pcorner {
    uint32_t v, n;
    uint32_t rel;
} obj_pcorner;

typedef struct obj_group {
    char *name;
    size_t begin, end; /* range of corners (3 per triangle) */
} obj_group;

/* One object of one frame, compacted. */
typedef struct obj_mesh {
    char *name;
    uint32_t nv, nt;
    float *pos;    /* nv * 3 */
    float *nrm;    /* nv * 3 or NULL */
    uint32_t *idx; /* nt * 3; NULL when shared_idx */
    int shared_idx;  /* the indices equal frame 0's same object's, freed on reading
                        (see fold_frame) */
    int folded;      /* pos (and nrm when folded_nrm) moved into the sequence's
                        frame-major arrays (obj_fold) */
    int folded_nrm;
} obj_mesh;

typedef struct obj_frame {
    obj_mesh *m;
    uint32_t n;
} obj_frame;

static void free_mesh(obj_mesh *m)
{
    free(m->name);
    free(m->pos);
    free(m->nrm);
    free(m->idx);
    memset(m, 0, sizeof *m);
}

static void free_frame(obj_frame *f)
{
    for (uint32_t i = 0; i < f->n; i++) free_mesh(&f->m[i]);
    free(f->m);
    f->m = NULL;
    f->n = 0;
}

/* A negative reference of a chunk after the first that reaches further
 * back than every earlier one: out of range exactly when the vertices (or
 * normals) before the chunk number fewer than -rel. */
typedef struct obj_reach {
    const char *at;  /* the corner in the text: orders errors */
    uint64_t line;   /* chunk-local (newlines before it in the chunk) */
    int64_t raw;     /* the index as written */
    int64_t rel;     /* count in the chunk so far + raw, < 0 */
    uint64_t count;  /* count in the chunk so far */
} obj_reach;

/* Error phases within one face corner, in the order one pass checks them. */
enum { PH_SYNTAX = 0, PH_VERTEX = 1, PH_NORMAL = 2 };

/* One chunk of one file: [begin, end) starts a statement and, unless it is
 * the file's last, ends just after a '\n'. */
typedef struct obj_chunk {
    const char *begin, *end;
    int first;           /* starts the file: negative indices resolve at once */
    uint64_t lines;      /* newlines consumed */

    float *pos;
    size_t npos, cap_pos; /* npos in vertices, cap_pos in floats */
    float *nrm;
    size_t nnrm, cap_nrm;
    /* Corners (3 per triangle): 0-based vertex and normal indices; cn stays
     * NULL (all NO_NORMAL) until a corner names a normal, so files without
     * normals write half the bytes. */
    uint32_t *cv, *cn;
    size_t ncorners, cap_cv, cap_cn;
    uint64_t *relbits[2]; /* per corner: v (0) / n (1) is chunk-relative */
    size_t relwords[2];
    obj_pcorner *poly;   /* the face being read */
    size_t cap_poly;
    obj_group *groups;   /* started by `o` in this chunk; corner ranges local */
    size_t ngroups, cap_groups;
    size_t lead;         /* corners before the chunk's first `o` */
    uint64_t vbase, nbase; /* vertices / normals before the chunk (set by the join) */

    uint64_t max_v, max_v_line; /* largest positive reference (1-based), local line */
    uint64_t max_n, max_n_line;
    obj_reach *reach[2];
    size_t nreach[2], cap_reach[2];

    /* The first error found in the chunk alone (RTP_OK: none). */
    rtp_status st;
    const char *err_at;
    int err_phase;
    uint64_t err_line;
    char err_msg[200];
} obj_chunk;

static void chunk_free(obj_chunk *c)
{
    free(c->pos);
    free(c->nrm);
    free(c->cv);
    free(c->cn);
    free(c->relbits[0]);
    free(c->relbits[1]);
    free(c->poly);
    for (size_t i = 0; i < c->ngroups; i++) free(c->groups[i].name);
    free(c->groups);
    free(c->reach[0]);
    free(c->reach[1]);
}

/* Records the chunk's error; returns 0 so parsers can `return cfail(...)`. */
static int cfail(obj_chunk *c, rtp_status st, const char *at, int phase, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 5, 6)))
#endif
    ;

static int cfail(obj_chunk *c, rtp_status st, const char *at, int phase, const char *fmt, ...)
{
    c->st = st;
    c->err_at = at;
    c->err_phase = phase;
    c->err_line = c->lines;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(c->err_msg, sizeof c->err_msg, fmt, ap);
    va_end(ap);
    return 0;
}

static int perr(obj_chunk *c, const char *at, int phase, const char *what)
{
    return cfail(c, RTP_ERR_INVALID, at, phase, "%s", what);
}

static int nomem(obj_chunk *c, const char *at) { return cfail(c, RTP_ERR_NOMEM, at, PH_SYNTAX, "out of memory"); }

/* ---- lexing -------------------------------------------------------------
 * Within a chunk every scan stops at the '\n' that ends it; the file's
 * buffer ends with a NUL (rtp_map_file), which stops the last chunk's;
 * `end` guards against NULs inside the file. */

static inline int is_blank(char c) { return c == ' ' || c == '\t' || c == '\v' || c == '\f'; }

/* Skips blanks and backslash-newline continuations (counting lines). */
static inline const char *skip_blank(obj_chunk *c, const char *p, const char *end)
{
    for (;;) {
        while (is_blank(*p)) p++;
        if (*p == '\\' && p + 1 < end) {
            if (p[1] == '\n') {
                p += 2;
                c->lines++;
                continue;
            }
            if (p[1] == '\r' && p + 2 < end && p[2] == '\n') {
                p += 3;
                c->lines++;
                continue;
            }
        }
        return p;
    }
}

/* End of the statement: newline, NUL, or a '#' comment; '\r' before '\n'. */
static inline int at_eol(const char *p, const char *end)
{
    return p >= end || *p == '\n' || *p == '#' || (*p == '\r' && (p + 1 >= end || p[1] == '\n')) || *p == 0;
}

/* Moves to the '\n' ending the statement (continuations included): a '\n'
 * ends it unless a backslash at or after p comes right before it (or
 * before its '\r'), exactly the ones a scan from p would step over. */
static inline const char *skip_statement(obj_chunk *c, const char *p, const char *end)
{
    const char *s = p;
    if (p < end && *p == '\n') return p; /* the common case: nothing left */
    for (;;) {
        const char *q = memchr(p, '\n', (size_t)(end - p));
        if (!q) return end;
        if ((q - 1 >= s && q[-1] == '\\') || (q - 2 >= s && q[-1] == '\r' && q[-2] == '\\')) {
            c->lines++;
            p = q + 1;
            continue;
        }
        return q;
    }
}

/* Is this '\n' (at q, within [b, ...)) the end of a line that continues? */
static int continues(const char *b, const char *q)
{
    return (q - 1 >= b && q[-1] == '\\') || (q - 2 >= b && q[-1] == '\r' && q[-2] == '\\');
}

/* A number must end at a blank, the end of the statement, or a
 * continuation. */
static inline int token_ends(const char *p, const char *end) { return is_blank(*p) || at_eol(p, end) || *p == '\\'; }

static inline int parse_coord(obj_chunk *c, const char **pp, const char *end, float *out)
{
    const char *p = skip_blank(c, *pp, end);
    char ch = *p;
    if (at_eol(p, end)) return perr(c, p, PH_SYNTAX, "missing coordinate");
    if (!((ch >= '0' && ch <= '9') || ch == '-' || ch == '+' || ch == '.' || ch == 'n' || ch == 'N' || ch == 'i' ||
          ch == 'I'))
        return perr(c, p, PH_SYNTAX, "malformed number");
    float v;
    const char *e = rtp_decimal_to_float(p, &v);
    if (e && token_ends(e, end)) {
        *out = v;
        *pp = e;
        return 1;
    }
    /* What the exact fast path declines (hex floats, inf/nan, long
     * mantissas, ties, malformed text): strtof decides, as it always did. */
    char *se;
    v = strtof(p, &se);
    if (se == p || !token_ends(se, end)) return perr(c, p, PH_SYNTAX, "malformed number");
    if (!isfinite(v)) return perr(c, p, PH_SYNTAX, "non-finite coordinate (NaN, Inf or beyond float range)");
    *out = v;
    *pp = se;
    return 1;
}

/* Signed decimal integer; magnitudes beyond 2^40 are refused (no file has
 * that many vertices, and it keeps the arithmetic far from overflow).
 * Up to 7 digits (every index below ten million) in one step: 8 bytes
 * loaded (the buffer has 16 to spare at its end, rtp_map_file), the digits
 * counted from the first byte that is not one, and converted together. */
static inline int parse_int(const char **pp, int64_t *out)
{
    const char *p = *pp;
    int neg = 0;
    if (*p == '-' || *p == '+') neg = *p++ == '-';
    if (*p < '0' || *p > '9') return 0;
    int64_t v = 0;
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
    uint64_t x;
    memcpy(&x, p, 8);
    /* high bit set in each byte that is not a digit; carries and borrows
     * only run upwards, so the lowest flagged byte is the first non-digit */
    const uint64_t nd = ((x + 0x4646464646464646ull) | (x - 0x3030303030303030ull)) & 0x8080808080808080ull;
    if (nd) {
        const unsigned len = (unsigned)__builtin_ctzll(nd) >> 3; /* 1..7: *p is a digit */
        uint64_t t = (x - 0x3030303030303030ull) << (64 - 8 * len); /* the digits on top, zeros below */
        t = (t * 10) + (t >> 8);
        t = (((t & 0x000000ff000000ffull) * 0x000f424000000064ull) +
             (((t >> 16) & 0x000000ff000000ffull) * 0x0000271000000001ull)) >> 32;
        *out = neg ? -(int64_t)(uint32_t)t : (int64_t)(uint32_t)t;
        *pp = p + len;
        return 1;
    }
#endif
    while (*p >= '0' && *p <= '9') {
        v = v * 10 + (*p++ - '0');
        if (v > ((int64_t)1 << 40)) return 0;
    }
    *out = neg ? -v : v;
    *pp = p;
    return 1;
}

/* Resolves a 1-based or negative OBJ index against `count` elements read so
 * far in the chunk. Positive references are range-checked at the end of the
 * file; negative ones in a chunk after the first are left chunk-relative
 * (*rel set) and checked when the chunks are joined. */
static inline int resolve(obj_chunk *c, int64_t raw, size_t count, int kind, const char *at, uint32_t *out,
                          uint32_t *rel)
{
    const int ph = kind ? PH_NORMAL : PH_VERTEX;
    if (raw == 0)
        return perr(c, at, ph, kind ? "normal index 0 (OBJ indices start at 1)" : "vertex index 0 (OBJ indices start at 1)");
    if (raw < 0) {
        const int64_t r = (int64_t)count + raw;
        if (c->first) {
            if (r < 0)
                return cfail(c, RTP_ERR_INVALID, at, ph, "%s index %lld out of range (%llu %s so far)",
                             kind ? "normal" : "vertex", (long long)raw, (unsigned long long)count,
                             kind ? "normals" : "vertices");
            *out = (uint32_t)r;
            return 1;
        }
        const size_t n = c->nreach[kind];
        if (r < (n ? c->reach[kind][n - 1].rel : 0)) {
            if (!rtp_grow((void **)&c->reach[kind], &c->cap_reach[kind], n + 1, sizeof(obj_reach), 16))
                return nomem(c, at);
            c->reach[kind][n] = (obj_reach){at, c->lines, raw, r, count};
            c->nreach[kind] = n + 1;
        }
        *out = (uint32_t)r; /* modulo 2^32: the count before the chunk is added the same way */
        *rel |= 1u << kind;
        return 1;
    }
    if ((uint64_t)raw > MAX_ELEMS) return perr(c, at, ph, kind ? "normal index too large" : "vertex index too large");
    uint64_t *mx = kind ? &c->max_n : &c->max_v;
    uint64_t *ml = kind ? &c->max_n_line : &c->max_v_line;
    if ((uint64_t)raw > *mx) {
        *mx = (uint64_t)raw;
        *ml = c->lines;
    }
    *out = (uint32_t)(raw - 1);
    return 1;
}

static int add_group(obj_group **groups, size_t *n, size_t *cap, const char *name, size_t len, size_t at)
{
    if (!grow((void **)groups, cap, *n + 1, sizeof **groups)) return 0;
    char *s = malloc(len + 1);
    if (!s) return 0;
    memcpy(s, name, len);
    s[len] = 0;
    obj_group *g = &(*groups)[(*n)++];
    g->name = s;
    g->begin = g->end = at;
    return 1;
}

/* Marks corner `corner`'s index `kind` (0 vertex, 1 normal) as
 * chunk-relative. */
static int mark_rel(obj_chunk *c, int kind, size_t corner)
{
    const size_t need = corner / 64 + 1;
    if (need > c->relwords[kind]) {
        size_t words = c->relwords[kind] ? c->relwords[kind] : 64;
        while (words < need) words *= 2;
        uint64_t *b = realloc(c->relbits[kind], words * sizeof *b);
        if (!b) return 0;
        memset(b + c->relwords[kind], 0, (words - c->relwords[kind]) * sizeof *b);
        c->relbits[kind] = b;
        c->relwords[kind] = words;
    }
    c->relbits[kind][corner / 64] |= (uint64_t)1 << (corner % 64);
    return 1;
}

static inline void put_corner(obj_chunk *c, const obj_pcorner *pc, size_t at, int *ok)
{
    c->cv[at] = pc->v;
    if (c->cn) c->cn[at] = pc->n;
    if (pc->rel) {
        if ((pc->rel & 1) && !mark_rel(c, 0, at)) *ok = 0;
        if ((pc->rel & 2) && !mark_rel(c, 1, at)) *ok = 0;
    }
}

static int parse_face(obj_chunk *c, const char **pp, const char *end)
{
    const char *p = *pp;
    size_t k = 0;
    int any_n = 0;
    for (;;) {
        p = skip_blank(c, p, end);
        if (at_eol(p, end)) break;
        const char *at = p;
        int64_t iv, it, in = 0;
        int has_n = 0;
        if (!parse_int(&p, &iv)) return perr(c, at, PH_SYNTAX, "malformed face index");
        if (*p == '/') {
            p++;
            if (*p != '/') {
                if (!parse_int(&p, &it)) return perr(c, at, PH_SYNTAX, "malformed texture index");
                if (it == 0) return perr(c, at, PH_SYNTAX, "texture index 0 (OBJ indices start at 1)");
            }
            if (*p == '/') {
                p++;
                if (!parse_int(&p, &in)) return perr(c, at, PH_SYNTAX, "malformed normal index");
                has_n = 1;
            }
        }
        if (!token_ends(p, end)) return perr(c, at, PH_SYNTAX, "malformed face index");
        if (k >= c->cap_poly && !grow((void **)&c->poly, &c->cap_poly, k + 1, sizeof *c->poly)) return nomem(c, at);
        obj_pcorner *pc = &c->poly[k];
        pc->rel = 0;
        if (!resolve(c, iv, c->npos, 0, at, &pc->v, &pc->rel)) return 0;
        pc->n = NO_NORMAL;
        if (has_n && !resolve(c, in, c->nnrm, 1, at, &pc->n, &pc->rel)) return 0;
        any_n |= has_n;
        k++;
    }
    if (k < 3) return perr(c, p, PH_SYNTAX, "face with fewer than 3 vertices");
    const size_t add = (k - 2) * 3;
    if (c->ncorners + add > c->cap_cv && !grow((void **)&c->cv, &c->cap_cv, c->ncorners + add, sizeof *c->cv))
        return nomem(c, p);
    if (any_n && !c->cn) {
        /* the first normal index of the chunk: the corners before it had none */
        c->cn = malloc(c->cap_cv * sizeof *c->cn);
        if (!c->cn) return nomem(c, p);
        c->cap_cn = c->cap_cv;
        memset(c->cn, 0xff, c->ncorners * sizeof *c->cn);
    }
    if (c->cn && c->cap_cn < c->cap_cv) {
        uint32_t *g = realloc(c->cn, c->cap_cv * sizeof *g);
        if (!g) return nomem(c, p);
        c->cn = g;
        c->cap_cn = c->cap_cv;
    }
    const obj_pcorner *poly = c->poly;
    int ok = 1;
    if (k == 3 && !(poly[0].rel | poly[1].rel | poly[2].rel)) {
        uint32_t *ov = c->cv + c->ncorners;
        ov[0] = poly[0].v, ov[1] = poly[1].v, ov[2] = poly[2].v;
        if (c->cn) {
            uint32_t *on = c->cn + c->ncorners;
            on[0] = poly[0].n, on[1] = poly[1].n, on[2] = poly[2].n;
        }
    } else {
        size_t at = c->ncorners;
        for (size_t i = 1; i + 1 < k; i++) {
            put_corner(c, &poly[0], at++, &ok);
            put_corner(c, &poly[i], at++, &ok);
            put_corner(c, &poly[i + 1], at++, &ok);
        }
    }
    if (!ok) return nomem(c, p);
    c->ncorners += add;
    if (c->ngroups) c->groups[c->ngroups - 1].end = c->ncorners;
    else c->lead = c->ncorners;
    *pp = p;
    return 1;
}

static int parse_vec3(obj_chunk *c, const char **pp, const char *end, float **arr, size_t *n, size_t *cap)
{
    if (*n >= MAX_ELEMS) return perr(c, *pp, PH_SYNTAX, "more than 4294967294 vertices or normals in one file");
    if ((*n + 1) * 3 > *cap && !grow((void **)arr, cap, (*n + 1) * 3, sizeof(float))) return nomem(c, *pp);
    float *d = *arr + *n * 3;
    for (int k = 0; k < 3; k++)
        if (!parse_coord(c, pp, end, &d[k])) return 0;
    (*n)++;
    return 1;
}

/* Parses the chunk; stops at its first error (c->st). */
static void parse_chunk(obj_chunk *c, const char *default_name)
{
    const char *p = c->begin, *end = c->end;
    while (p < end) {
        p = skip_blank(c, p, end);
        if (p >= end) break;
        char ch = *p;
        if (ch == '\n') {
            p++;
            c->lines++;
            continue;
        }
        if (ch == 'v' && is_blank(p[1])) {
            p += 2;
            if (!parse_vec3(c, &p, end, &c->pos, &c->npos, &c->cap_pos)) return;
        } else if (ch == 'v' && p[1] == 'n' && is_blank(p[2])) {
            p += 3;
            if (!parse_vec3(c, &p, end, &c->nrm, &c->nnrm, &c->cap_nrm)) return;
        } else if (ch == 'f' && is_blank(p[1])) {
            p += 2;
            if (!parse_face(c, &p, end)) return;
        } else if (ch == 'o' && (is_blank(p[1]) || at_eol(p + 1, end))) {
            const char *at = p;
            p = skip_blank(c, p + 1, end);
            const char *s = p;
            while (!at_eol(p, end)) p++;
            const char *e = p;
            while (e > s && (is_blank(e[-1]) || e[-1] == '\r')) e--;
            if (e == s) s = default_name, e = default_name + strlen(default_name);
            if (!add_group(&c->groups, &c->ngroups, &c->cap_groups, s, (size_t)(e - s), c->ncorners)) {
                nomem(c, at);
                return;
            }
        }
        /* Everything else (and whatever follows a `v`'s xyz) is skipped. */
        p = skip_statement(c, p, end);
    }
}

/* ---- one file: chunks, join, compaction --------------------------------- */

typedef struct obj_file {
    const char *path;
    rtp_file_map map;
    obj_chunk *chunks;
    uint32_t nchunks;
    /* After the join: */
    size_t npos, nnrm;       /* in the file */
    size_t *corner_base;     /* nchunks + 1 prefix sums of corner counts */
    obj_group *groups;
    size_t ngroups, cap_groups;
    uint64_t last_line;      /* the line one pass ends on (its out-of-memory messages name it) */
    int parallel;            /* worth other threads */
    rtp_status st;
    rtp_error err;
    obj_frame out;
} obj_file;

/* Cuts the file into chunks: about size / chunk_bytes of them (at least
 * `threads` when there is more than one chunk's worth), each starting after
 * a '\n' that does not end a continuation line. */
static int cut_chunks(obj_file *f, size_t chunk_bytes, int threads)
{
    const char *b = (const char *)f->map.data, *e = b + f->map.size;
    size_t n = 1;
    if (f->map.size > chunk_bytes && (uint64_t)f->map.size < OBJ_SPLIT_LIMIT) {
        n = (f->map.size + chunk_bytes - 1) / chunk_bytes;
        if (n < (size_t)threads) n = (size_t)threads;
        if (n > OBJ_MAX_CHUNKS) n = OBJ_MAX_CHUNKS;
    }
    f->chunks = calloc(n, sizeof *f->chunks);
    if (!f->chunks) return 0;
    const char *start = b;
    uint32_t k = 0;
    for (size_t i = 1; i < n; i++) {
        const char *t = b + (size_t)((double)f->map.size * (double)i / (double)n);
        if (t < start) t = start;
        const char *q = t;
        while ((q = memchr(q, '\n', (size_t)(e - q))) && continues(b, q)) q++;
        if (!q || q + 1 >= e) break;
        f->chunks[k].begin = start;
        f->chunks[k].end = q + 1;
        k++;
        start = q + 1;
    }
    f->chunks[k].begin = start;
    f->chunks[k].end = e;
    k++;
    f->chunks[0].first = 1;
    f->nchunks = k;
    return 1;
}

static rtp_status ferr_at(obj_file *f, uint64_t line, rtp_status st, const char *msg)
{
    return rtp_fail(&f->err, st, "%s:%llu: %s", f->path, (unsigned long long)line, msg);
}

/* The chunk's first error given the counts before it: its own, or a
 * negative reference that reaches before the file's start. Returns the
 * error's key (position, phase) in *at / *phase, or 0 when there is none. */
static int chunk_first_error(const obj_chunk *c, uint64_t vbefore, uint64_t nbefore, const char **at, int *phase,
                             const obj_reach **reach, int *kind)
{
    int found = 0;
    *reach = NULL;
    if (c->st) {
        *at = c->err_at;
        *phase = c->err_phase;
        found = 1;
    }
    const uint64_t before[2] = {vbefore, nbefore};
    for (int k = 0; k < 2; k++)
        for (size_t i = 0; i < c->nreach[k]; i++) {
            const obj_reach *r = &c->reach[k][i];
            if (r->rel + (int64_t)before[k] >= 0) continue;
            const int ph = k ? PH_NORMAL : PH_VERTEX;
            if (!found || r->at < *at || (r->at == *at && ph < *phase)) {
                *at = r->at;
                *phase = ph;
                *reach = r;
                *kind = k;
                found = 1;
            }
            break; /* the first that fails is the earliest of its kind */
        }
    return found;
}

/* Joins the chunks: checks errors in file order, moves chunk-relative
 * indices, concatenates vertices and normals, and joins the object lists.
 * Runs the copies on every thread when called outside a parallel region. */
static rtp_status join_chunks(obj_file *f, const char *default_name)
{
    const uint32_t nc = f->nchunks;
    uint64_t line = 1, vb = 0, nb = 0;
    uint64_t max_v = 0, max_v_line = 0, max_n = 0, max_n_line = 0;
    f->corner_base = malloc(((size_t)nc + 1) * sizeof *f->corner_base);
    if (!f->corner_base) return ferr_at(f, 1, RTP_ERR_NOMEM, "out of memory");
    size_t cb = 0;
    for (uint32_t k = 0; k < nc; k++) {
        const obj_chunk *c = &f->chunks[k];
        const char *at;
        int phase, kind = 0;
        const obj_reach *r;
        if (chunk_first_error(c, vb, nb, &at, &phase, &r, &kind)) {
            if (!r) return ferr_at(f, line + c->err_line, c->st, c->err_msg);
            char msg[200];
            snprintf(msg, sizeof msg, "%s index %lld out of range (%llu %s so far)", kind ? "normal" : "vertex",
                     (long long)r->raw, (unsigned long long)((kind ? nb : vb) + r->count), kind ? "normals" : "vertices");
            return ferr_at(f, line + r->line, RTP_ERR_INVALID, msg);
        }
        f->chunks[k].vbase = vb;
        f->chunks[k].nbase = nb;
        f->corner_base[k] = cb;
        if (c->max_v > max_v) max_v = c->max_v, max_v_line = line + c->max_v_line;
        if (c->max_n > max_n) max_n = c->max_n, max_n_line = line + c->max_n_line;
        line += c->lines;
        vb += c->npos;
        nb += c->nnrm;
        cb += c->ncorners;
    }
    f->corner_base[nc] = cb;
    f->last_line = line;
    if (max_v > vb) {
        char msg[160];
        snprintf(msg, sizeof msg, "vertex index %llu out of range (%llu vertices in the file)",
                 (unsigned long long)max_v, (unsigned long long)vb);
        return ferr_at(f, max_v_line, RTP_ERR_INVALID, msg);
    }
    if (max_n > nb) {
        char msg[160];
        snprintf(msg, sizeof msg, "normal index %llu out of range (%llu normals in the file)",
                 (unsigned long long)max_n, (unsigned long long)nb);
        return ferr_at(f, max_n_line, RTP_ERR_INVALID, msg);
    }

    /* Object lists: a chunk's corners before its first `o` continue the
     * last object (the default one when there is none yet). */
    for (uint32_t k = 0; k < nc; k++) {
        obj_chunk *c = &f->chunks[k];
        const size_t base = f->corner_base[k];
        if (c->lead) {
            if (!f->ngroups &&
                !add_group(&f->groups, &f->ngroups, &f->cap_groups, default_name, strlen(default_name), base))
                return ferr_at(f, line, RTP_ERR_NOMEM, "out of memory");
            f->groups[f->ngroups - 1].end = base + c->lead;
        }
        if (c->ngroups && !grow((void **)&f->groups, &f->cap_groups, f->ngroups + c->ngroups, sizeof *f->groups))
            return ferr_at(f, line, RTP_ERR_NOMEM, "out of memory");
        for (size_t g = 0; g < c->ngroups; g++) {
            obj_group *d = &f->groups[f->ngroups++];
            d->name = c->groups[g].name;
            c->groups[g].name = NULL; /* ownership moves to the file */
            d->begin = c->groups[g].begin + base;
            d->end = c->groups[g].end + base;
        }
    }

    f->npos = vb;
    f->nnrm = nb;
    /* Chunk-relative indices move by the count before their chunk (modulo
     * 2^32, as they were stored). */
    int any_rel = 0;
    for (uint32_t k = 0; k < nc; k++) any_rel |= f->chunks[k].relwords[0] || f->chunks[k].relwords[1];
    if (!any_rel) return RTP_OK;
#pragma omp parallel for schedule(dynamic, 1) if (nc > 1 && f->parallel)
    for (uint32_t k = 0; k < nc; k++) {
        obj_chunk *c = &f->chunks[k];
        for (int kind = 0; kind < 2; kind++) {
            const uint64_t *bits = c->relbits[kind];
            uint32_t *dst = kind ? c->cn : c->cv;
            const uint32_t add = (uint32_t)(kind ? c->nbase : c->vbase);
            for (size_t w = 0; w < c->relwords[kind]; w++)
                for (uint64_t m = bits[w]; m; m &= m - 1) dst[w * 64 + (size_t)__builtin_ctzll(m)] += add;
        }
    }
    return RTP_OK;
}

/* The chunk holding global element i (vertex, kind 0, or normal, kind 1),
 * searched from *hint: compaction visits vertices mostly in file order. */
static inline const float *element(const obj_file *f, int kind, uint64_t i, uint32_t *hint)
{
    const obj_chunk *c = &f->chunks[*hint];
    uint64_t b = kind ? c->nbase : c->vbase, n = kind ? c->nnrm : c->npos;
    if (i - b >= n) { /* unsigned: also i < b */
        uint32_t lo = 0, hi = f->nchunks - 1; /* the last chunk whose base is <= i */
        while (lo < hi) {
            const uint32_t mid = (lo + hi + 1) / 2;
            if ((kind ? f->chunks[mid].nbase : f->chunks[mid].vbase) <= i) lo = mid;
            else hi = mid - 1;
        }
        /* chunks without elements share their base with the next: take the last */
        *hint = lo;
        c = &f->chunks[lo];
        b = kind ? c->nbase : c->vbase;
    }
    return (kind ? c->nrm : c->pos) + (size_t)(i - b) * 3;
}

/* Compacts each object into an obj_mesh (first-use vertex order). */
static rtp_status build_meshes(obj_file *f)
{
    obj_frame *out = &f->out;
    size_t live = 0, last_live = 0;
    for (size_t g = 0; g < f->ngroups; g++)
        if (f->groups[g].end > f->groups[g].begin) live++, last_live = g;
    out->m = calloc(live ? live : 1, sizeof *out->m);
    if (!out->m) return ferr_at(f, f->last_line, RTP_ERR_NOMEM, "out of memory");
    int any_cn = 0; /* normal indices anywhere: else no object has normals */
    for (uint32_t k = 0; k < f->nchunks; k++) any_cn |= f->chunks[k].cn != NULL;
    uint32_t *remap = malloc((f->npos ? f->npos : 1) * sizeof *remap);
    uint32_t *used = NULL, *nof = NULL;
    if (!remap) return ferr_at(f, f->last_line, RTP_ERR_NOMEM, "out of memory");
    memset(remap, 0xff, f->npos * sizeof *remap);
    rtp_status st = RTP_OK;
    uint32_t k = 0; /* the chunk holding the group's first corner */
    for (size_t g = 0; g < f->ngroups && st == RTP_OK; g++) {
        obj_group *gr = &f->groups[g];
        if (gr->end == gr->begin) continue;
        size_t nc = gr->end - gr->begin;
        if (nc / 3 > UINT32_MAX) {
            st = rtp_fail(&f->err, RTP_ERR_INVALID, "%s: object '%s': more than 4294967295 triangles", f->path,
                          gr->name);
            break;
        }
        obj_mesh *m = &out->m[out->n++];
        m->name = gr->name;
        gr->name = NULL; /* ownership moves to the mesh */
        m->nt = (uint32_t)(nc / 3);
        m->idx = malloc(nc * sizeof *m->idx);
        /* At most min(nc, npos) distinct vertices; positions are copied as
         * each is first used, the array trimmed after. `used` (to reset
         * remap) only when another object follows, `nof` only when there
         * are normals to keep. */
        const size_t maxv = nc < f->npos ? nc : f->npos;
        const int more = g < last_live;
        m->pos = malloc((maxv * 3 + 1) * sizeof(float));
        /* written whole (positions: up to the vertices used, all of them in
         * any file whose faces use its vertices) */
        rtp_prefault(m->idx, nc * sizeof *m->idx);
        rtp_prefault(m->pos, maxv * 3 * sizeof(float));
        if (!used && more) used = malloc((f->npos ? f->npos : 1) * sizeof *used);
        if (!nof && any_cn) nof = malloc((f->npos ? f->npos : 1) * sizeof *nof);
        if (!m->idx || !m->pos || (more && !used) || (any_cn && !nof)) {
            st = ferr_at(f, f->last_line, RTP_ERR_NOMEM, "out of memory");
            break;
        }
        uint32_t nv = 0, hint = 0;
        int normals_ok = any_cn;
        uint32_t *idx = m->idx;
        float *mp = m->pos;
        /* The group's corners, chunk by chunk. */
        size_t i = gr->begin;
        while (k + 1 < f->nchunks && f->corner_base[k + 1] <= i) k++;
        while (i < gr->end) {
            const size_t cb = f->corner_base[k], ce = f->corner_base[k + 1] < gr->end ? f->corner_base[k + 1] : gr->end;
            const uint32_t *cv = f->chunks[k].cv + (i - cb);
            const uint32_t *cn = f->chunks[k].cn ? f->chunks[k].cn + (i - cb) : NULL;
            const size_t n = ce - i;
            if (!cn && n) normals_ok = 0; /* a stretch without normal indices */
            for (size_t j = 0; j < n; j++) {
                const uint32_t v = cv[j];
                uint32_t l = remap[v];
                if (l == UINT32_MAX) {
                    l = remap[v] = nv;
                    memcpy(mp + (size_t)nv * 3, element(f, 0, v, &hint), 12);
                    if (more) used[nv] = v;
                    if (nof) nof[nv] = cn ? cn[j] : NO_NORMAL;
                    nv++;
                }
                if (cn) normals_ok &= cn[j] != NO_NORMAL && nof[l] == cn[j];
                idx[j] = l;
            }
            idx += n;
            i = ce;
            if (i == f->corner_base[k + 1]) k++;
        }
        m->nv = nv;
        if (nv < maxv) {
            float *t = realloc(m->pos, ((size_t)nv * 3 + 1) * sizeof(float));
            if (t) m->pos = t;
        }
        if (normals_ok) {
            m->nrm = malloc(((size_t)nv * 3 + 1) * sizeof(float));
            if (!m->nrm) st = ferr_at(f, f->last_line, RTP_ERR_NOMEM, "out of memory");
            hint = 0;
            for (uint32_t q = 0; q < nv && m->nrm; q++)
                memcpy(m->nrm + (size_t)q * 3, element(f, 1, nof[q], &hint), 12);
        }
        if (more)
            for (uint32_t q = 0; q < nv; q++) remap[used[q]] = UINT32_MAX;
    }
    free(remap);
    free(used);
    free(nof);
    return st;
}

/* Everything parsing left behind but the frame's meshes. */
static void file_release(obj_file *f)
{
    for (uint32_t k = 0; k < f->nchunks; k++) chunk_free(&f->chunks[k]);
    free(f->chunks);
    f->chunks = NULL;
    f->nchunks = 0;
    free(f->corner_base);
    f->corner_base = NULL;
    for (size_t g = 0; g < f->ngroups; g++) free(f->groups[g].name);
    free(f->groups);
    f->groups = NULL;
    f->ngroups = f->cap_groups = 0;
    rtp_unmap_file(&f->map);
}

static uint64_t file_size_hint(const char *path)
{
    struct stat sb;
    return stat(path, &sb) == 0 ? (uint64_t)sb.st_size : 0;
}

typedef struct obj_task {
    obj_file *file;
    obj_chunk *chunk;
} obj_task;

/* Reads frames [first, first + n) of paths into out: maps the files, cuts
 * them, parses every chunk of every file on every thread, then joins and
 * compacts each file (files on every thread; a lone file's copies on every
 * thread). On failure returns the error of the first frame (in order) that
 * failed; out then holds whatever frames were read. */
static rtp_status read_frames(const char *const *paths, uint32_t n, const char *default_name, size_t chunk_bytes,
                              int parallel, obj_frame *out, rtp_error *err)
{
    obj_file *files = calloc(n, sizeof *files);
    if (!files) return rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
    const int threads = parallel ? omp_get_max_threads() : 1;
#pragma omp parallel for schedule(dynamic, 1) if (n > 1 && parallel)
    for (uint32_t i = 0; i < n; i++) {
        obj_file *f = &files[i];
        f->path = paths[i];
        f->parallel = parallel;
        f->st = rtp_map_file(f->path, &f->map, &f->err);
        if (!f->st && !cut_chunks(f, chunk_bytes, threads)) f->st = rtp_fail(&f->err, RTP_ERR_NOMEM, "%s: out of memory", f->path);
    }
    size_t ntasks = 0;
    for (uint32_t i = 0; i < n; i++) ntasks += files[i].st ? 0 : files[i].nchunks;
    obj_task *tasks = malloc((ntasks ? ntasks : 1) * sizeof *tasks);
    rtp_status st = RTP_OK;
    if (!tasks) st = rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
    if (!st) {
        size_t t = 0;
        for (uint32_t i = 0; i < n; i++)
            for (uint32_t k = 0; !files[i].st && k < files[i].nchunks; k++) tasks[t++] = (obj_task){&files[i], &files[i].chunks[k]};
#pragma omp parallel for schedule(dynamic, 1) if (ntasks > 1 && parallel)
        for (size_t t2 = 0; t2 < ntasks; t2++) parse_chunk(tasks[t2].chunk, default_name);
#pragma omp parallel for schedule(dynamic, 1) if (n > 1 && parallel)
        for (uint32_t i = 0; i < n; i++) {
            obj_file *f = &files[i];
            if (!f->st) f->st = join_chunks(f, default_name);
            if (!f->st) f->st = build_meshes(f);
            /* the meshes move out even on failure: the caller frees them */
            out[i] = f->out;
            memset(&f->out, 0, sizeof f->out);
            file_release(f);
        }
        for (uint32_t i = 0; i < n && !st; i++)
            if (files[i].st) st = rtp_fail(err, files[i].st, "%s", files[i].err.message);
    } else {
        for (uint32_t i = 0; i < n; i++) file_release(&files[i]);
    }
    free(tasks);
    free(files);
    return st;
}
/* One file on the calling thread alone: map, cut, parse, join, compact. */
static rtp_status read_alone(const char *path, const char *default_name, size_t chunk_bytes, obj_frame *out,
                             rtp_error *err)
{
    obj_file f;
    memset(&f, 0, sizeof f);
    f.path = path;
    f.st = rtp_map_file(path, &f.map, &f.err);
    if (!f.st && !cut_chunks(&f, chunk_bytes, 1)) f.st = rtp_fail(&f.err, RTP_ERR_NOMEM, "%s: out of memory", path);
    for (uint32_t k = 0; !f.st && k < f.nchunks; k++) parse_chunk(&f.chunks[k], default_name);
    if (!f.st) f.st = join_chunks(&f, default_name);
    if (!f.st) f.st = build_meshes(&f);
    *out = f.out;
    file_release(&f);
    if (f.st) *err = f.err;
    return f.st;
}

/* A sequence of a fixed mesh is folded as it is read: frame f's indices,
 * when they equal frame 0's same object's (same name, counts and indices),
 * are freed (shared_idx), and its positions (and normals) are copied into
 * the object's frame-major array, which becomes rtp_object.positions, and
 * freed. The cloth at 100 frames: a 122 MB heap peak, 61 MB of it per-frame
 * copies of the same indices and 31 MB a second copy of the positions,
 * becomes the positions once. Frame 0 is read first and stays as read. */
typedef struct obj_fold {
    uint32_t count, n;  /* frames; objects of frame 0 */
    float **pos, **nrm; /* per object: count * nv * 3 floats, or NULL (not folded) */
} obj_fold;

static void fold_free(obj_fold *a)
{
    for (uint32_t i = 0; i < a->n; i++) {
        if (a->pos) free(a->pos[i]);
        if (a->nrm) free(a->nrm[i]);
    }
    free(a->pos);
    free(a->nrm);
    memset(a, 0, sizeof *a);
}

/* The arrays for frame 0's objects; without memory nothing is folded (the
 * frames are then assembled after reading, as before). */
static void fold_begin(obj_fold *a, const obj_frame *f0, uint32_t count)
{
    memset(a, 0, sizeof *a);
    if (count < 2 || f0->n == 0) return;
    a->count = count;
    a->n = f0->n;
    a->pos = calloc(f0->n, sizeof *a->pos);
    a->nrm = calloc(f0->n, sizeof *a->nrm);
    if (!a->pos || !a->nrm) {
        fold_free(a);
        return;
    }
    for (uint32_t i = 0; i < f0->n; i++) {
        const obj_mesh *m0 = &f0->m[i];
        uint64_t floats;
        if (!rtp_mul_ok((uint64_t)m0->nv * 3, count, &floats) || floats > SIZE_MAX / sizeof(float) - 1) continue;
        a->pos[i] = malloc((size_t)(floats + 1) * sizeof(float));
        if (m0->nrm && a->pos[i]) a->nrm[i] = malloc((size_t)(floats + 1) * sizeof(float));
    }
}

/* Frame b's object has frame 0's object a's counts and indices (shared_idx:
 * found so when b was read). */
static int same_topology(const obj_mesh *a, const obj_mesh *b)
{
    return b->shared_idx ||
           (a->nv == b->nv && a->nt == b->nt && memcmp(a->idx, b->idx, (size_t)a->nt * 3 * sizeof(uint32_t)) == 0);
}

/* Folds frame f (>= 1) into a; thread-safe for distinct f. */
static void fold_frame(obj_fold *a, const obj_frame *f0, obj_frame *fr, uint32_t f)
{
    for (uint32_t i = 0; i < fr->n && i < f0->n; i++) {
        obj_mesh *m = &fr->m[i];
        const obj_mesh *m0 = &f0->m[i];
        if (!m->idx || !m0->idx || strcmp(m->name, m0->name) != 0 || !same_topology(m0, m)) continue;
        free(m->idx);
        m->idx = NULL;
        m->shared_idx = 1;
        if (!a->n || !a->pos[i]) continue;
        const size_t per = (size_t)m->nv * 3;
        memcpy(a->pos[i] + per * f, m->pos, per * sizeof(float));
        free(m->pos);
        m->pos = NULL;
        m->folded = 1;
        if (a->nrm[i] && m->nrm) {
            memcpy(a->nrm[i] + per * f, m->nrm, per * sizeof(float));
            free(m->nrm);
            m->nrm = NULL;
            m->folded_nrm = 1;
        }
    }
}

/* Frame f's positions of object i, folded or not. */
static const float *frame_pos(const obj_fold *a, const obj_frame *frames, uint32_t f, uint32_t i)
{
    const obj_mesh *m = &frames[f].m[i];
    return m->folded ? a->pos[i] + (size_t)m->nv * 3 * f : m->pos;
}

/* A sequence of frames that each fit one chunk: one parallel loop over the
 * frames, each read alone, with no wait between stages (on a loaded
 * machine every wait is for a thread to be scheduled), and at most one file
 * per thread mapped at a time. Frames after one known to fail are skipped;
 * the error reported is the first frame's that fails, as in order. Progress
 * comes from the calling thread (the team's first) as it finishes its
 * frames. */
static rtp_status read_sequence(const char *const *paths, uint32_t count, const char *default_name, size_t chunk_bytes,
                                int parallel, const rtp_progress_cb *progress, obj_frame *out, obj_fold *fold,
                                rtp_error *err)
{
    uint32_t done = 1, failed = UINT32_MAX;
    rtp_error first = {0};
    /* Frame 0 first: the others are folded into its layout as they are read. */
    if (read_alone(paths[0], default_name, chunk_bytes, &out[0], err) != RTP_OK) return err->code;
    fold_begin(fold, &out[0], count);
    rtp_progress(progress, "import", 1, count);
#pragma omp parallel for schedule(dynamic, 1) if (parallel)
    for (uint32_t f = 1; f < count; f++) {
        uint32_t known;
#pragma omp atomic read
        known = failed;
        if (f > known) continue;
        rtp_error e = {0};
        if (read_alone(paths[f], default_name, chunk_bytes, &out[f], &e) == RTP_OK) {
            fold_frame(fold, &out[0], &out[f], f);
        } else {
#pragma omp critical(obj_sequence_error)
            if (f < failed) {
                failed = f;
                first = e;
            }
        }
        uint32_t d;
#pragma omp atomic capture
        d = ++done;
        if (omp_get_thread_num() == 0) rtp_progress(progress, "import", d, count);
    }
    if (failed != UINT32_MAX) return rtp_fail(err, first.code, "%s", first.message);
    rtp_progress(progress, "import", count, count);
    return RTP_OK;
}

/* ---- sequence assembly -------------------------------------------------- */

/* The file stem with a trailing frame number (and the separator before it)
 * removed; the whole stem when nothing would remain. */
static char *stem_name(const char *path)
{
    const char *slash = strrchr(path, '/');
    const char *b = slash ? slash + 1 : path;
    const char *dot = strrchr(b, '.');
    size_t len = dot && dot > b ? (size_t)(dot - b) : strlen(b);
    size_t cut = len;
    while (cut > 0 && b[cut - 1] >= '0' && b[cut - 1] <= '9') cut--;
    if (cut < len)
        while (cut > 0 && (b[cut - 1] == '_' || b[cut - 1] == '-' || b[cut - 1] == '.' || b[cut - 1] == ' ')) cut--;
    if (cut == 0) cut = len;
    if (len == 0) {
        b = "object";
        cut = 6;
    }
    char *s = malloc(cut + 1);
    if (!s) return NULL;
    memcpy(s, b, cut);
    s[cut] = 0;
    return s;
}

static int same_list(const obj_frame *a, const obj_frame *b)
{
    if (a->n != b->n) return 0;
    for (uint32_t i = 0; i < a->n; i++)
        if (strcmp(a->m[i].name, b->m[i].name) != 0) return 0;
    return 1;
}


/* Moves mesh data into a per-frame mesh. */
static void move_to_frame_mesh(obj_mesh *m, rtp_frame_mesh *fm)
{
    fm->vertex_count = m->nv;
    fm->triangle_count = m->nt;
    fm->positions = m->pos;
    fm->indices = m->idx;
    m->pos = NULL;
    m->idx = NULL;
}

static rtp_status add_fixed(rtp_scene *scene, obj_frame *frames, uint32_t count, uint32_t oi, obj_fold *fold,
                            rtp_error *err)
{
    obj_mesh *m0 = &frames[0].m[oi];
    uint64_t floats;
    if (!rtp_mul_ok((uint64_t)m0->nv * 3, count, &floats) || floats > SIZE_MAX / sizeof(float) - 1)
        return rtp_fail(err, RTP_ERR_NOMEM, "object '%s': %u frames of %u vertices do not fit in memory", m0->name,
                        count, m0->nv);
    int normals = 1;
    for (uint32_t f = 0; f < count; f++) normals &= frames[f].m[oi].nrm != NULL || frames[f].m[oi].folded_nrm;
    /* One frame: its arrays are the object's (nv * 3 + 1 floats each). A
     * folded sequence's arrays are taken over (frame 0 copied in). */
    const int folded = count > 1 && fold->n && fold->pos[oi];
    float *pos = count == 1 ? m0->pos : folded ? fold->pos[oi] : malloc((size_t)(floats + 1) * sizeof(float));
    float *nrm = !normals ? NULL
                 : count == 1 ? m0->nrm
                 : folded && fold->nrm[oi] ? fold->nrm[oi]
                              : malloc((size_t)(floats + 1) * sizeof(float));
    if (count == 1) m0->pos = m0->nrm = NULL;
    if (folded) {
        fold->pos[oi] = NULL;
        if (nrm == fold->nrm[oi]) fold->nrm[oi] = NULL;
    }
    if (!pos || (normals && !nrm)) {
        free(pos);
        free(nrm);
        return rtp_fail(err, RTP_ERR_NOMEM, "object '%s': out of memory", m0->name);
    }
    size_t per = (size_t)m0->nv * 3;
    for (uint32_t f = 0; f < count && count > 1; f++) {
        obj_mesh *m = &frames[f].m[oi];
        if (!m->folded) memcpy(pos + per * f, m->pos, per * sizeof(float));
        if (nrm && !m->folded_nrm) memcpy(nrm + per * f, m->nrm, per * sizeof(float));
        if (f) free_mesh(m);
    }
    rtp_object *o = rtp_scene_add_object(scene, m0->name);
    if (!o) {
        free(pos);
        free(nrm);
        return rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
    }
    o->vertex_count = m0->nv;
    o->triangle_count = m0->nt;
    o->indices = m0->idx;
    m0->idx = NULL;
    o->positions = pos;
    o->normals = nrm;
    free_mesh(m0);
    return RTP_OK;
}

static rtp_status add_changing(rtp_scene *scene, obj_frame *frames, uint32_t count, uint32_t oi, const obj_fold *fold,
                               rtp_error *err)
{
    rtp_frame_mesh *fm = calloc(count, sizeof *fm);
    if (!fm) return rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
    rtp_object *o = rtp_scene_add_object(scene, frames[0].m[oi].name);
    if (!o) {
        free(fm);
        return rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
    }
    rtp_status st = RTP_OK;
    for (uint32_t f = 0; f < count; f++) {
        const int shared = frames[f].m[oi].shared_idx, folded = frames[f].m[oi].folded;
        move_to_frame_mesh(&frames[f].m[oi], &fm[f]);
        free_mesh(&frames[f].m[oi]);
        if (shared) { /* frame 0's indices (moved to fm[0] already), copied back */
            const size_t bytes = (size_t)fm[f].triangle_count * 3 * sizeof(uint32_t);
            if ((fm[f].indices = malloc(bytes + 1))) memcpy(fm[f].indices, fm[0].indices, bytes);
            else st = rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
        }
        if (folded) { /* and its positions out of the folded array */
            const size_t per = (size_t)fm[f].vertex_count * 3;
            if ((fm[f].positions = malloc((per + 1) * sizeof(float))))
                memcpy(fm[f].positions, fold->pos[oi] + per * f, per * sizeof(float));
            else st = rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
        }
    }
    o->frames = fm; /* freed with the scene, complete or not */
    return st;
}

/* Concatenates all objects of every frame into one topology-changing
 * object. */
static rtp_status add_merged(rtp_scene *scene, obj_frame *frames, uint32_t count, const char *name,
                             const obj_fold *fold, rtp_error *err)
{
    rtp_frame_mesh *fm = calloc(count, sizeof *fm);
    if (!fm) return rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
    rtp_status st = RTP_OK;
    for (uint32_t f = 0; f < count && st == RTP_OK; f++) {
        uint64_t nv = 0, nt = 0;
        for (uint32_t i = 0; i < frames[f].n; i++) {
            nv += frames[f].m[i].nv;
            nt += frames[f].m[i].nt;
        }
        if (nv > UINT32_MAX || nt > UINT32_MAX) {
            st = rtp_fail(err, RTP_ERR_INVALID, "frame %u: more than 4294967295 vertices or triangles", f);
            break;
        }
        fm[f].vertex_count = (uint32_t)nv;
        fm[f].triangle_count = (uint32_t)nt;
        fm[f].positions = malloc(((size_t)nv * 3 + 1) * sizeof(float));
        fm[f].indices = malloc(((size_t)nt * 3 + 1) * sizeof(uint32_t));
        if (!fm[f].positions || !fm[f].indices) {
            st = rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
            break;
        }
        uint32_t vbase = 0;
        size_t tpos = 0;
        for (uint32_t i = 0; i < frames[f].n; i++) {
            obj_mesh *m = &frames[f].m[i];
            memcpy(fm[f].positions + (size_t)vbase * 3, frame_pos(fold, frames, f, i), (size_t)m->nv * 3 * sizeof(float));
            const uint32_t *idx = m->shared_idx ? frames[0].m[i].idx : m->idx;
            for (size_t k = 0; k < (size_t)m->nt * 3; k++) fm[f].indices[tpos++] = idx[k] + vbase;
            vbase += m->nv;
        }
        if (f) free_frame(&frames[f]); /* frame 0 last: later frames may share its indices */
    }
    free_frame(&frames[0]);
    rtp_object *o = st == RTP_OK ? rtp_scene_add_object(scene, name) : NULL;
    if (st == RTP_OK && !o) st = rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
    if (st != RTP_OK) {
        for (uint32_t f = 0; f < count; f++) {
            free(fm[f].positions);
            free(fm[f].indices);
        }
        free(fm);
        return st;
    }
    o->frames = fm;
    return RTP_OK;
}

rtp_status rtp_import_obj_chunked_(const char *const *paths, uint32_t count, const rtp_import_options *opt,
                                   size_t chunk_bytes, rtp_scene *scene, rtp_error *err)
{
    if (count == 0) return rtp_fail(err, RTP_ERR_USAGE, "no OBJ files");
    double fps = opt && opt->fps != 0 ? opt->fps : 30.0;
    if (!(fps > 0) || !isfinite(fps)) return rtp_fail(err, RTP_ERR_USAGE, "fps must be positive (got %g)", fps);
    if (scene->object_count > 0 && scene->frame_count != count)
        return rtp_fail(err, RTP_ERR_USAGE, "%s: cannot add %u frames to a scene of %u frames", paths[0], count,
                        scene->frame_count);
    if (chunk_bytes == 0) chunk_bytes = OBJ_CHUNK_BYTES;
    char *name = stem_name(paths[0]);
    obj_frame *frames = calloc(count, sizeof *frames);
    if (!name || !frames) {
        free(name);
        free(frames);
        return rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
    }
    rtp_status st = RTP_OK;
    obj_fold fold;
    memset(&fold, 0, sizeof fold);
    const rtp_progress_cb *progress = opt ? &opt->progress : NULL;
    rtp_progress(progress, "import", 0, count);
    /* tests cut tiny files into tiny chunks: those go parallel too */
    const uint64_t par_min = 2 * (uint64_t)chunk_bytes < OBJ_PARALLEL_BYTES ? 2 * (uint64_t)chunk_bytes : OBJ_PARALLEL_BYTES;
    uint64_t total = 0;
    int small = 1;
    for (uint32_t f = 0; f < count; f++) {
        const uint64_t b = file_size_hint(paths[f]);
        total += b;
        small &= b <= chunk_bytes;
    }
    if (count > 1 && small) {
        st = read_sequence(paths, count, name, chunk_bytes, total >= par_min, progress, frames, &fold, err);
    } else {
        /* Large files: in batches (a bounded number mapped at once) whose
         * chunks are parsed on every thread, in order: the first frame
         * that fails is the one reported, as when they were read one by
         * one. */
        const uint32_t per_batch = 4 * (uint32_t)omp_get_max_threads();
        for (uint32_t f = 0; f < count && st == RTP_OK;) {
            uint32_t n = 0;
            uint64_t bytes = 0;
            while (f + n < count && n < per_batch && (n == 0 || bytes < OBJ_BATCH_BYTES)) {
                bytes += file_size_hint(paths[f + n]);
                n++;
            }
            st = read_frames(paths + f, n, name, chunk_bytes, bytes >= par_min, frames + f, err);
            if (f == 0 && st == RTP_OK) fold_begin(&fold, &frames[0], count);
            for (uint32_t g = f == 0 ? 1 : f; g < f + n && st == RTP_OK; g++) fold_frame(&fold, &frames[0], &frames[g], g);
            f += n;
            if (st == RTP_OK) rtp_progress(progress, "import", f, count);
        }
    }

    if (st == RTP_OK) {
        int lists_match = 1;
        for (uint32_t f = 1; f < count; f++) lists_match &= same_list(&frames[0], &frames[f]);
        /* Empty frames are not a frame count mismatch to worry about: the
         * scene then has no objects at all. */
        scene->frame_count = count;
        scene->seconds_per_frame = 1.0 / fps;
        if (!lists_match) {
            rtp_scene_warn(scene, "%s: the object list changes across the %u frames: merged into one topology-changing object '%s'",
                           paths[0], count, name);
            st = add_merged(scene, frames, count, name, &fold, err);
        } else {
            for (uint32_t i = 0; i < frames[0].n && st == RTP_OK; i++) {
                int fixed = 1;
                for (uint32_t f = 1; f < count && fixed; f++) fixed = same_topology(&frames[0].m[i], &frames[f].m[i]);
                st = fixed ? add_fixed(scene, frames, count, i, &fold, err)
                           : add_changing(scene, frames, count, i, &fold, err);
            }
        }
        if (st == RTP_OK && scene->object_count == 0) rtp_scene_warn(scene, "%s: no faces", paths[0]);
    }
    for (uint32_t f = 0; f < count; f++) free_frame(&frames[f]);
    fold_free(&fold);
    free(frames);
    free(name);
    return st;
}

rtp_status rtp_import_obj_sequence(const char *const *paths, uint32_t count, const rtp_import_options *opt,
                                   rtp_scene *scene, rtp_error *err)
{
    return rtp_import_obj_chunked_(paths, count, opt, 0, scene, err);
}
