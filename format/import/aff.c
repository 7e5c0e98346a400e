/* aff.c - BART's Animated File Format (AFF): NFF plus includes, meshes,
 * keyframed transform hierarchies and animated triangles.
 *
 * Reference: the BART distribution (Lext, Assarsson, Moeller: "A Benchmark
 * for Animated Ray Tracing", IEEE CG&A 2001), whose parse.c documents every
 * directive (vendored in libingzeng/BART-Animations src/bart/parse.c). The
 * spline math lives in aff_spline.c. Written anew for rtpack.
 *
 * Directives (one token each; '#' or '%' starts a comment to end of line):
 *   v  from x y z  at x y z  up x y z  angle deg  [hither h] [resolution w h]
 *   a  start end num_frames          animation time range and frame count
 *   i  detail file                   include, relative to the including file's
 *                                    folder (BART's parser used the top file's
 *                                    folder; the same for every BART scene);
 *                                    nested at most 32 deep, cycles refused
 *   d  detail                        includes with a higher detail are skipped
 *   xs sx sy sz  ax ay az deg  tx ty tz { ... }   static T*R*S
 *   x  name { ... }                  transform animated by "k name"
 *   k  name { transl|rot|scale|visibility n  rows... }
 *   m  vertices n ... [normals n ...] [texturecoords n texname ...]
 *      triangles n  (v0 v1 v2 [n0 n1 n2] [t0 t1 t2])...
 *   p n verts / pp n verts+normals / tt tex 3x(xyz uv) / ttp tex 3x(xyz n uv)
 *   tpa n  (time  3x(xyz normal))...  animated triangle, linear in time
 *   s cx cy cz r / c bx by bz r0 ax ay az r1   tessellated (see below)
 *   l, la, b, f, fm, am              lights, background, materials: ignored
 *
 * Scene model mapping (the classification is computed, never declared):
 *   - geometry outside every animated transform -> one object "static";
 *   - each instance of an `x` node -> one object holding the geometry under
 *     it, including nested `xs` children but not nested `x` nodes (those get
 *     their own object), named after the transform;
 *   - the `tpa` triangles of one transform instance (or of the top level)
 *     -> one object "<name>:tpa" (one object per animated triangle would make
 *     thousands of 1-triangle objects in BART's museum scenes).
 *   Positions are world space at every frame; frame 0 of each object's
 *   array holds its local geometry until the last (in-place) transform, so
 *   there is exactly one copy of the per-frame data.
 *
 * Frames: BART's `a start end n` means n frames with a step of
 * (end - start) / (n - 1) (parse.c, parseAnimParams): kitchen.aff's
 * "a 0.0 20.0 800" gives 800 frames at t = 0, 20/799, ..., 20. opt->frames
 * overrides the count (spread over [start, end]); opt->fps samples at that
 * rate from start (floor((end - start) * fps) + 1 frames, or opt->frames
 * frames when both are set). Without `a`, [0, end of the last keyframe
 * range] is sampled at opt->fps (default 30).
 *
 * Camera: `v` gives the static camera; a keyframe set named "camera" (BART
 * animation.c GetCamera) animates it: the eye is its translation, the view
 * direction the rotation's -z column and up its y column.
 *
 * Numbers are read as float and widened, as BART's fscanf("%f") does, so
 * the spline values equal those of BART's own previewer.
 *
 * Expansion limit: an AFF scene can ask for far more than its bytes pay
 * for: "a 0 1 1048576" over a keyframed sphere and cone is 1.8 GB of
 * positions from 123 bytes, a chain of files each including the next twice doubles
 * the work per file, a 10-byte sphere tessellates to 338 elements. So
 * everything the importer makes is charged in units of about a byte of
 * memory (or a few nanoseconds of work): 12 a vertex or triangle, a node's
 * record, a key's spline segment, and for the frames it samples the
 * positions and transform evaluations of every frame; reading costs a unit
 * a byte plus AFF_LOAD_COST a file opened. The total may not pass
 * AFF_LIMIT_FLOOR + AFF_LIMIT_PER_BYTE units per byte of the distinct files
 * read (a file included again adds no allowance); past it the import fails
 * with RTP_ERR_RUNTIME (exit 4) naming the place. BART's Robots (2.4 MB of
 * files, 836 file loads, 800 frames of 116k moving vertices) takes 0.25 of
 * its limit, the Kitchen 0.02. A frame count the caller gives
 * (opt->frames, `--frames`) is taken as asked: only what the file chooses
 * is bounded by the file.
 */
#include "rtp_import.h"

#include "aff_spline.h"
#include "rtp_file.h"

#include <errno.h>
#include <limits.h>
#include <locale.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define AFF_MAX_INCLUDE_DEPTH 32
#define AFF_MAX_FRAMES (1u << 20)
#define AFF_MAX_TRANSFORM_DEPTH 4096
/* Tessellation of the analytic primitives (part of the importer's output). */
#define AFF_SPHERE_SLICES 16
#define AFF_SPHERE_STACKS 8 /* 114 vertices, 224 triangles per sphere */
#define AFF_CONE_SEGMENTS 16 /* 32 vertices, 32 triangles, no end caps (NFF) */
#define AFF_PI 3.1415926535897932384626433
/* The expansion limit (see the header comment; README "Source files"). */
#define AFF_LIMIT_FLOOR (UINT64_C(64) << 20)
#define AFF_LIMIT_PER_BYTE 2048u
#define AFF_LOAD_COST 4096u

/* ---- growable arrays --------------------------------------------------- */

typedef struct {
    float *v;
    size_t n, cap;
} aff_fbuf;

typedef struct {
    uint32_t *v;
    size_t n, cap;
} aff_ubuf;

static int grow(void **p, size_t *cap, size_t need, size_t elem) { return rtp_grow(p, cap, need, elem, 64); }

static int fbuf_reserve(aff_fbuf *b, size_t extra)
{
    return extra <= SIZE_MAX - b->n && grow((void **)&b->v, &b->cap, b->n + extra, sizeof(float));
}

static int ubuf_reserve(aff_ubuf *b, size_t extra)
{
    return extra <= SIZE_MAX - b->n && grow((void **)&b->v, &b->cap, b->n + extra, sizeof(uint32_t));
}

/* ---- parse state ------------------------------------------------------- */

/* A transform instance: the top level (index 0) or one `x` node. */
typedef struct aff_group {
    char *name;          /* NULL for the top level */
    int32_t parent;      /* -1 for the top level */
    double prefix[12];   /* static transforms from the parent's frame to this node */
    int32_t anim;        /* resolved keyframe set, -1 = none */
    int animated;        /* this node or an ancestor has keyframes */
    aff_fbuf pos;        /* rigid geometry in this node's frame */
    aff_ubuf idx;
    uint32_t tpa_count;  /* animated triangles under this node */
    uint32_t obj_rigid, obj_tpa; /* scene object indices (UINT32_MAX = none) */
} aff_group;

typedef struct aff_anim {
    char *name;
    int has_t, has_r, has_s;
    rtp_aff_pos_spline t, s;
    rtp_aff_rot_spline r;
    double tmin, tmax; /* union of the tracks' valid ranges */
    int used;
    uint64_t origin;   /* file hash and line: a file included twice repeats its `k` */
} aff_anim;

typedef struct aff_tpa {
    int32_t group;
    uint32_t slot;   /* triangle index inside the group's tpa object */
    uint32_t first;  /* first key in tpa_times / tpa_verts */
    uint32_t nkeys;
} aff_tpa;

typedef struct aff_xstack {
    int32_t group;
    double local[12];
    uint32_t line; /* of the '{' */
} aff_xstack;

typedef struct aff_ctx {
    const rtp_import_options *opt;
    rtp_scene *scene;
    rtp_error *err;
    char dec_point;

    aff_group *groups;
    size_t group_count, group_cap;
    aff_anim *anims;
    size_t anim_count, anim_cap;
    aff_tpa *tpas;
    size_t tpa_count, tpa_cap;
    double *tpa_times;
    size_t tpa_key_count, tpa_key_cap;
    aff_fbuf tpa_verts; /* 9 floats per key, in the group's frame */

    aff_xstack *xs;
    size_t xs_depth, xs_cap;
    int32_t cur_group;
    double cur_local[12];

    char *incl[AFF_MAX_INCLUDE_DEPTH + 1]; /* canonical paths of the open files */
    int incl_depth;
    int detail;

    int have_a;
    double a_start, a_end;
    uint32_t a_frames;

    int have_v;
    double v_from[3], v_at[3], v_up[3], v_angle;

    /* Ignored or converted content, for the one summary warning. */
    uint64_t n_files, n_lights, n_materials, n_background, n_ambient, n_spheres, n_cones;
    uint64_t n_normals, n_texcoords, n_detail_skipped, n_visibility, n_hither, n_resolution, n_extra_views, n_dup_anims, n_backwards;
    char backwards_where[600];
    uint64_t origin; /* hash of the open file's canonical path, for duplicate `k` detection */

    /* The expansion limit: units spent, and the bytes of the distinct files
     * read (set of their canonical paths' hashes, 0 = empty slot). */
    uint64_t spent, distinct_bytes, bytes_read;
    uint64_t *seen;
    size_t seen_n, seen_cap;
} aff_ctx;

typedef struct aff_lex {
    const char *path;
    const char *p, *end;
    uint32_t line;     /* line of the cursor */
    uint32_t tok_line; /* line of the last token */
} aff_lex;

static uint64_t hash_str(const char *str);

static const double IDENT12[12] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0};

static char *dup_n(const char *s, size_t n)
{
    char *d = malloc(n + 1);
    if (d) {
        memcpy(d, s, n);
        d[n] = 0;
    }
    return d;
}

/* Printable excerpt of a token for messages. */
static const char *tok_show(const char *tok, size_t len, char buf[48])
{
    size_t n = len < 40 ? len : 40;
    for (size_t i = 0; i < n; i++) {
        unsigned char c = (unsigned char)tok[i];
        buf[i] = (c >= 0x20 && c < 0x7f) ? (char)c : '?';
    }
    if (len > n) {
        memcpy(buf + n, "...", 4);
    } else {
        buf[n] = 0;
    }
    return buf;
}

static rtp_status lex_fail(aff_ctx *c, const aff_lex *lx, rtp_status code, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;

static rtp_status lex_fail(aff_ctx *c, const aff_lex *lx, rtp_status code, const char *fmt, ...)
{
    char msg[768];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    return rtp_fail(c->err, code, "%s:%u: %s", lx->path, lx->tok_line, msg);
}

static rtp_status nomem(aff_ctx *c, const aff_lex *lx)
{
    if (lx) return lex_fail(c, lx, RTP_ERR_NOMEM, "out of memory");
    return rtp_fail(c->err, RTP_ERR_NOMEM, "out of memory");
}

/* ---- the expansion limit ----------------------------------------------- */

static uint64_t limit_of(const aff_ctx *c) { return AFF_LIMIT_FLOOR + (uint64_t)AFF_LIMIT_PER_BYTE * c->distinct_bytes; }

/* Spends units; 0 when that would pass the limit (nothing is spent then). */
static int charge(aff_ctx *c, uint64_t units)
{
    uint64_t lim = limit_of(c);
    if (c->spent > lim || units > lim - c->spent) return 0;
    c->spent += units;
    return 1;
}

/* The message for a charge that failed; `what` says what asked for it. */
static rtp_status over_limit(aff_ctx *c, const char *where, const char *what)
{
    return rtp_fail(c->err, RTP_ERR_RUNTIME,
                    "%s: %s takes the scene past its expansion limit of %.0f MiB (64 MiB + 2 KiB per byte of the %llu "
                    "bytes of distinct files read)",
                    where, what, (double)limit_of(c) / 1048576.0, (unsigned long long)c->distinct_bytes);
}

static rtp_status lex_over_limit(aff_ctx *c, const aff_lex *lx, const char *what)
{
    char where[4200];
    snprintf(where, sizeof where, "%s:%u", lx->path, lx->tok_line);
    return over_limit(c, where, what);
}

/* Adds a file (by the hash of its canonical path) to the distinct set;
 * returns 1 when it is new, 0 when seen before, -1 out of memory. A hash
 * collision only leaves a file's bytes out of the allowance. */
static int seen_add(aff_ctx *c, uint64_t h)
{
    if (!h) h = 1;
    if (c->seen_n + 1 > c->seen_cap / 2) {
        size_t cap = c->seen_cap ? c->seen_cap * 2 : 64;
        uint64_t *t = calloc(cap, sizeof *t);
        if (!t) return -1;
        for (size_t i = 0; i < c->seen_cap; i++) {
            if (!c->seen[i]) continue;
            size_t j = (size_t)c->seen[i] & (cap - 1);
            while (t[j]) j = (j + 1) & (cap - 1);
            t[j] = c->seen[i];
        }
        free(c->seen);
        c->seen = t;
        c->seen_cap = cap;
    }
    size_t j = (size_t)h & (c->seen_cap - 1);
    while (c->seen[j]) {
        if (c->seen[j] == h) return 0;
        j = (j + 1) & (c->seen_cap - 1);
    }
    c->seen[j] = h;
    c->seen_n++;
    return 1;
}

/* ---- lexer ------------------------------------------------------------- */

static int is_space(char ch) { return ch == ' ' || ch == '\t' || ch == '\n' || ch == '\r' || ch == '\f' || ch == '\v'; }

/* Next token: a brace, or a run of non-space, non-brace bytes. Returns 0 at
 * end of input. */
static int lex_next(aff_lex *lx, const char **tok, size_t *len)
{
    for (;;) {
        while (lx->p < lx->end && is_space(*lx->p)) {
            if (*lx->p == '\n') lx->line++;
            lx->p++;
        }
        if (lx->p >= lx->end) {
            lx->tok_line = lx->line;
            return 0;
        }
        if (*lx->p == '#' || *lx->p == '%') {
            while (lx->p < lx->end && *lx->p != '\n') lx->p++;
            continue;
        }
        break;
    }
    lx->tok_line = lx->line;
    const char *s = lx->p;
    if (*s == '{' || *s == '}') {
        lx->p++;
    } else {
        while (lx->p < lx->end && !is_space(*lx->p) && *lx->p != '{' && *lx->p != '}') lx->p++;
    }
    *tok = s;
    *len = (size_t)(lx->p - s);
    return 1;
}

static int tok_is(const char *tok, size_t len, const char *word)
{
    size_t n = strlen(word);
    return len == n && memcmp(tok, word, n) == 0;
}

/* Strict number: the whole token, finite. Rounded to float like BART. */
static int parse_number(const aff_ctx *c, const char *tok, size_t len, double *out)
{
    char buf[72];
    if (len == 0 || len >= sizeof buf) return 0;
    memcpy(buf, tok, len);
    buf[len] = 0;
    if (c->dec_point != '.')
        for (size_t i = 0; i < len; i++)
            if (buf[i] == '.') buf[i] = c->dec_point;
    char *endp;
    errno = 0;
    double v = strtod(buf, &endp);
    if (endp != buf + len) return 0;
    float f = (float)v;
    if (!isfinite(v) || !isfinite(f)) return 0;
    *out = (double)f;
    return 1;
}

static rtp_status expect_number(aff_ctx *c, aff_lex *lx, double *out, const char *what)
{
    const char *tok;
    size_t len;
    char show[48];
    if (!lex_next(lx, &tok, &len))
        return lex_fail(c, lx, RTP_ERR_INVALID, "unexpected end of file: expected a number (%s)", what);
    if (!parse_number(c, tok, len, out))
        return lex_fail(c, lx, RTP_ERR_INVALID, "expected a finite number (%s), got '%s'", what,
                        tok_show(tok, len, show));
    return RTP_OK;
}

static rtp_status expect_numbers(aff_ctx *c, aff_lex *lx, double *out, int n, const char *what)
{
    for (int i = 0; i < n; i++) {
        rtp_status st = expect_number(c, lx, &out[i], what);
        if (st) return st;
    }
    return RTP_OK;
}

static rtp_status expect_int(aff_ctx *c, aff_lex *lx, int64_t lo, int64_t hi, int64_t *out, const char *what)
{
    const char *tok;
    size_t len;
    char show[48];
    *out = 0;
    if (!lex_next(lx, &tok, &len))
        return lex_fail(c, lx, RTP_ERR_INVALID, "unexpected end of file: expected an integer (%s)", what);
    size_t i = 0;
    int neg = 0;
    if (i < len && (tok[i] == '-' || tok[i] == '+')) neg = tok[i++] == '-';
    if (i == len) goto bad;
    uint64_t v = 0;
    for (; i < len; i++) {
        if (tok[i] < '0' || tok[i] > '9') goto bad;
        if (v > (UINT64_MAX - 9) / 10) goto range;
        v = v * 10 + (uint64_t)(tok[i] - '0');
        if (v > (uint64_t)INT64_MAX) goto range;
    }
    int64_t s = neg ? -(int64_t)v : (int64_t)v;
    if (s < lo || s > hi) goto range;
    *out = s;
    return RTP_OK;
bad:
    return lex_fail(c, lx, RTP_ERR_INVALID, "expected an integer (%s), got '%s'", what, tok_show(tok, len, show));
range:
    return lex_fail(c, lx, RTP_ERR_INVALID, "%s '%s' out of range [%lld, %lld]", what, tok_show(tok, len, show),
                    (long long)lo, (long long)hi);
}

/* A count of items of k numbers each: it must fit in what is left of the
 * file (each number takes at least one byte and one separator), so a
 * hostile count never sizes an allocation. */
static rtp_status expect_count(aff_ctx *c, aff_lex *lx, uint32_t k, uint32_t *out, const char *what)
{
    int64_t v = 0;
    *out = 0;
    rtp_status st = expect_int(c, lx, 0, UINT32_MAX, &v, what);
    if (st) return st;
    size_t remaining = (size_t)(lx->end - lx->p);
    if (k && (uint64_t)v > ((uint64_t)remaining + 1) / (2 * (uint64_t)k))
        return lex_fail(c, lx, RTP_ERR_INVALID, "%s %lld is more than the rest of the file can hold (%zu bytes)", what,
                        (long long)v, remaining);
    *out = (uint32_t)v;
    return RTP_OK;
}

static rtp_status expect_word(aff_ctx *c, aff_lex *lx, const char **tok, size_t *len, const char *what)
{
    if (!lex_next(lx, tok, len)) return lex_fail(c, lx, RTP_ERR_INVALID, "unexpected end of file: expected %s", what);
    if (**tok == '{' || **tok == '}') {
        char show[48];
        return lex_fail(c, lx, RTP_ERR_INVALID, "expected %s, got '%s'", what, tok_show(*tok, *len, show));
    }
    return RTP_OK;
}

static rtp_status expect_open(aff_ctx *c, aff_lex *lx, const char *what)
{
    const char *tok;
    size_t len;
    char show[48];
    if (!lex_next(lx, &tok, &len)) return lex_fail(c, lx, RTP_ERR_INVALID, "unexpected end of file: expected '{' after %s", what);
    if (!tok_is(tok, len, "{"))
        return lex_fail(c, lx, RTP_ERR_INVALID, "expected '{' after %s, got '%s'", what, tok_show(tok, len, show));
    return RTP_OK;
}

/* Peek: is the next token a number? (optional light colours) */
static int next_is_number(const aff_ctx *c, const aff_lex *lx)
{
    aff_lex tmp = *lx;
    const char *tok;
    size_t len;
    double v;
    return lex_next(&tmp, &tok, &len) && parse_number(c, tok, len, &v);
}

/* ---- geometry helpers -------------------------------------------------- */

static void xform(const double m[12], const double p[3], double out[3])
{
    for (int r = 0; r < 3; r++) out[r] = m[r * 4] * p[0] + m[r * 4 + 1] * p[1] + m[r * 4 + 2] * p[2] + m[r * 4 + 3];
}

static aff_group *cur(aff_ctx *c) { return &c->groups[c->cur_group]; }

static rtp_status check_vertex_room(aff_ctx *c, aff_lex *lx, uint64_t add_verts)
{
    uint64_t have = cur(c)->pos.n / 3;
    if (add_verts > UINT32_MAX - have)
        return lex_fail(c, lx, RTP_ERR_INVALID, "more than %u vertices under one transform", UINT32_MAX);
    if (!charge(c, add_verts * 12)) return lex_over_limit(c, lx, "the geometry");
    if (!fbuf_reserve(&cur(c)->pos, (size_t)add_verts * 3)) return nomem(c, lx);
    return RTP_OK;
}

/* Appends a vertex given in the current coordinate system. */
static void push_vertex(aff_ctx *c, const double p[3])
{
    double w[3];
    xform(c->cur_local, p, w);
    aff_fbuf *b = &cur(c)->pos;
    b->v[b->n++] = (float)w[0];
    b->v[b->n++] = (float)w[1];
    b->v[b->n++] = (float)w[2];
}

static rtp_status push_tris(aff_ctx *c, aff_lex *lx, const uint32_t *tri, size_t count3)
{
    if (!charge(c, (uint64_t)count3 * 4)) return lex_over_limit(c, lx, "the geometry");
    if (!ubuf_reserve(&cur(c)->idx, count3)) return nomem(c, lx);
    memcpy(cur(c)->idx.v + cur(c)->idx.n, tri, count3 * sizeof *tri);
    cur(c)->idx.n += count3;
    if (cur(c)->idx.n / 3 > UINT32_MAX)
        return lex_fail(c, lx, RTP_ERR_INVALID, "more than %u triangles under one transform", UINT32_MAX);
    return RTP_OK;
}

/* Fan-triangulated polygon (p / pp / tt / ttp): n vertices of `stride`
 * numbers, xyz first. */
static rtp_status parse_polygon(aff_ctx *c, aff_lex *lx, uint32_t n, int stride, const char *what)
{
    if (n < 3) return lex_fail(c, lx, RTP_ERR_INVALID, "%s needs at least 3 vertices, got %u", what, n);
    rtp_status st = check_vertex_room(c, lx, n);
    if (st) return st;
    if (!ubuf_reserve(&cur(c)->idx, (size_t)(n - 2) * 3)) return nomem(c, lx);
    uint32_t base = (uint32_t)(cur(c)->pos.n / 3);
    for (uint32_t i = 0; i < n; i++) {
        double v[8];
        if ((st = expect_numbers(c, lx, v, stride, what))) return st;
        push_vertex(c, v);
    }
    for (uint32_t i = 1; i + 1 < n; i++) {
        uint32_t t[3] = {base, base + i, base + i + 1};
        if ((st = push_tris(c, lx, t, 3))) return st;
    }
    return RTP_OK;
}

static void basis_for(const double d[3], double u[3], double v[3])
{
    /* Any unit u, v with (u, v, d/|d|) orthonormal. */
    double len = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    double n[3] = {d[0] / len, d[1] / len, d[2] / len};
    double a[3] = {1, 0, 0};
    if (fabs(n[0]) > 0.9) {
        a[0] = 0;
        a[1] = 1;
    }
    u[0] = a[1] * n[2] - a[2] * n[1];
    u[1] = a[2] * n[0] - a[0] * n[2];
    u[2] = a[0] * n[1] - a[1] * n[0];
    double ul = sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
    for (int k = 0; k < 3; k++) u[k] /= ul;
    v[0] = n[1] * u[2] - n[2] * u[1];
    v[1] = n[2] * u[0] - n[0] * u[2];
    v[2] = n[0] * u[1] - n[1] * u[0];
}

static rtp_status parse_sphere(aff_ctx *c, aff_lex *lx)
{
    double s[4];
    rtp_status st = expect_numbers(c, lx, s, 4, "sphere");
    if (st) return st;
    if (s[3] == 0) return lex_fail(c, lx, RTP_ERR_INVALID, "sphere radius is zero");
    const int S = AFF_SPHERE_SLICES, K = AFF_SPHERE_STACKS;
    int inside = s[3] < 0; /* NFF: negative radius = only the inside is visible */
    double r = fabs(s[3]);
    if ((st = check_vertex_room(c, lx, 2 + (uint64_t)(K - 1) * S))) return st;
    uint32_t base = (uint32_t)(cur(c)->pos.n / 3);
    double p[3] = {s[0], s[1] + r, s[2]};
    push_vertex(c, p);
    for (int k = 1; k < K; k++) {
        double th = AFF_PI * k / K;
        for (int j = 0; j < S; j++) {
            double ph = 2 * AFF_PI * j / S;
            double q[3] = {s[0] + r * sin(th) * cos(ph), s[1] + r * cos(th), s[2] - r * sin(th) * sin(ph)};
            push_vertex(c, q);
        }
    }
    double b[3] = {s[0], s[1] - r, s[2]};
    push_vertex(c, b);
    uint32_t bottom = base + 1 + (uint32_t)((K - 1) * S);
    for (int j = 0; j < S; j++) {
        uint32_t j1 = (uint32_t)((j + 1) % S);
        uint32_t t[3] = {base, base + 1 + (uint32_t)j, base + 1 + j1};
        uint32_t lb = base + 1 + (uint32_t)((K - 2) * S);
        uint32_t u[3] = {bottom, lb + j1, lb + (uint32_t)j};
        if (inside) {
            uint32_t x = t[1]; t[1] = t[2]; t[2] = x;
            x = u[1]; u[1] = u[2]; u[2] = x;
        }
        if ((st = push_tris(c, lx, t, 3)) || (st = push_tris(c, lx, u, 3))) return st;
    }
    for (int k = 0; k + 2 < K; k++)
        for (int j = 0; j < S; j++) {
            uint32_t j1 = (uint32_t)((j + 1) % S);
            uint32_t a0 = base + 1 + (uint32_t)(k * S), a1 = a0 + (uint32_t)S;
            uint32_t t[6] = {a0 + (uint32_t)j, a1 + (uint32_t)j, a1 + j1, a0 + (uint32_t)j, a1 + j1, a0 + j1};
            if (inside) {
                uint32_t x = t[1]; t[1] = t[2]; t[2] = x;
                x = t[4]; t[4] = t[5]; t[5] = x;
            }
            if ((st = push_tris(c, lx, t, 6))) return st;
        }
    c->n_spheres++;
    return RTP_OK;
}

static rtp_status parse_cone(aff_ctx *c, aff_lex *lx)
{
    double s[8];
    rtp_status st = expect_numbers(c, lx, s, 8, "cone");
    if (st) return st;
    double d[3] = {s[4] - s[0], s[5] - s[1], s[6] - s[2]};
    if (d[0] == 0 && d[1] == 0 && d[2] == 0) return lex_fail(c, lx, RTP_ERR_INVALID, "cone base and apex coincide");
    int inside = s[3] < 0; /* NFF: both radii negative = inside visible */
    double r0 = fabs(s[3]), r1 = fabs(s[7]);
    double u[3], v[3];
    basis_for(d, u, v);
    const int S = AFF_CONE_SEGMENTS;
    if ((st = check_vertex_room(c, lx, 2 * (uint64_t)S))) return st;
    uint32_t base = (uint32_t)(cur(c)->pos.n / 3);
    for (int ring = 0; ring < 2; ring++) {
        const double *o = ring ? s + 4 : s;
        double r = ring ? r1 : r0;
        for (int j = 0; j < S; j++) {
            double ph = 2 * AFF_PI * j / S, cs = cos(ph), sn = sin(ph);
            double p[3];
            for (int k = 0; k < 3; k++) p[k] = o[k] + r * (cs * u[k] + sn * v[k]);
            push_vertex(c, p);
        }
    }
    for (int j = 0; j < S; j++) {
        uint32_t j1 = (uint32_t)((j + 1) % S), a = base + (uint32_t)j, b = base + j1;
        uint32_t t[6] = {a, b, b + (uint32_t)S, a, b + (uint32_t)S, a + (uint32_t)S};
        if (inside) {
            uint32_t x = t[1]; t[1] = t[2]; t[2] = x;
            x = t[4]; t[4] = t[5]; t[5] = x;
        }
        if ((st = push_tris(c, lx, t, 6))) return st;
    }
    c->n_cones++;
    return RTP_OK;
}

/* m vertices n ... [normals n ...] [texturecoords n name ...] triangles n ... */
static rtp_status parse_mesh(aff_ctx *c, aff_lex *lx)
{
    const char *tok;
    size_t len;
    char show[48];
    uint32_t nv = 0, nn = 0, nt = 0, ntri = 0;
    int have_n = 0, have_t = 0;
    rtp_status st = expect_word(c, lx, &tok, &len, "'vertices' after 'm'");
    if (st) return st;
    if (!tok_is(tok, len, "vertices"))
        return lex_fail(c, lx, RTP_ERR_INVALID, "mesh: expected 'vertices', got '%s'", tok_show(tok, len, show));
    if ((st = expect_count(c, lx, 3, &nv, "mesh vertex count"))) return st;
    if ((st = check_vertex_room(c, lx, nv))) return st;
    uint32_t base = (uint32_t)(cur(c)->pos.n / 3);
    for (uint32_t i = 0; i < nv; i++) {
        double p[3];
        if ((st = expect_numbers(c, lx, p, 3, "mesh vertex"))) return st;
        push_vertex(c, p);
    }
    for (;;) {
        if ((st = expect_word(c, lx, &tok, &len, "'normals', 'texturecoords' or 'triangles' in mesh"))) return st;
        if (tok_is(tok, len, "normals") && !have_n) {
            if ((st = expect_count(c, lx, 3, &nn, "mesh normal count"))) return st;
            for (uint32_t i = 0; i < nn; i++) {
                double p[3];
                if ((st = expect_numbers(c, lx, p, 3, "mesh normal"))) return st;
            }
            have_n = 1;
        } else if (tok_is(tok, len, "texturecoords") && !have_t) {
            if ((st = expect_count(c, lx, 2, &nt, "mesh texture coordinate count"))) return st;
            if ((st = expect_word(c, lx, &tok, &len, "texture name after the texture coordinate count"))) return st;
            for (uint32_t i = 0; i < nt; i++) {
                double p[2];
                if ((st = expect_numbers(c, lx, p, 2, "mesh texture coordinate"))) return st;
            }
            have_t = 1;
        } else if (tok_is(tok, len, "triangles")) {
            break;
        } else {
            return lex_fail(c, lx, RTP_ERR_INVALID, "mesh: expected 'normals', 'texturecoords' or 'triangles', got '%s'",
                            tok_show(tok, len, show));
        }
    }
    uint32_t per = 3u * (1u + (uint32_t)have_n + (uint32_t)have_t);
    if ((st = expect_count(c, lx, per, &ntri, "mesh triangle count"))) return st;
    if (!ubuf_reserve(&cur(c)->idx, (size_t)ntri * 3)) return nomem(c, lx);
    for (uint32_t i = 0; i < ntri; i++) {
        uint32_t tri[3];
        for (int k = 0; k < 3; k++) {
            int64_t v = 0;
            if ((st = expect_int(c, lx, 0, (int64_t)nv - 1, &v, "mesh vertex index"))) return st;
            tri[k] = base + (uint32_t)v;
        }
        for (int k = 0; k < 3 && have_n; k++) {
            int64_t v = 0;
            if ((st = expect_int(c, lx, 0, (int64_t)nn - 1, &v, "mesh normal index"))) return st;
        }
        for (int k = 0; k < 3 && have_t; k++) {
            int64_t v = 0;
            if ((st = expect_int(c, lx, 0, (int64_t)nt - 1, &v, "mesh texture coordinate index"))) return st;
        }
        if ((st = push_tris(c, lx, tri, 3))) return st;
    }
    c->n_normals += have_n;
    c->n_texcoords += have_t;
    return RTP_OK;
}

static rtp_status parse_tpa(aff_ctx *c, aff_lex *lx)
{
    uint32_t n = 0;
    rtp_status st = expect_count(c, lx, 19, &n, "tpa key count");
    if (st) return st;
    if (n < 1) return lex_fail(c, lx, RTP_ERR_INVALID, "tpa needs at least 1 key");
    if (cur(c)->tpa_count == UINT32_MAX / 3) return lex_fail(c, lx, RTP_ERR_INVALID, "too many animated triangles under one transform");
    if (c->tpa_key_count > UINT32_MAX - n) return lex_fail(c, lx, RTP_ERR_INVALID, "too many tpa keys");
    if (!charge(c, sizeof(aff_tpa) + (uint64_t)n * (sizeof(double) + 9 * sizeof(float))))
        return lex_over_limit(c, lx, "the animated triangle");
    if (!grow((void **)&c->tpas, &c->tpa_cap, c->tpa_count + 1, sizeof *c->tpas) ||
        !grow((void **)&c->tpa_times, &c->tpa_key_cap, c->tpa_key_count + n, sizeof *c->tpa_times) ||
        !fbuf_reserve(&c->tpa_verts, (size_t)n * 9))
        return nomem(c, lx);
    uint32_t first = (uint32_t)c->tpa_key_count;
    for (uint32_t q = 0; q < n; q++) {
        double t;
        if ((st = expect_number(c, lx, &t, "tpa key time"))) return st;
        if (q && t < c->tpa_times[first + q - 1])
            return lex_fail(c, lx, RTP_ERR_INVALID, "tpa key times go backwards (%g after %g)", t,
                            c->tpa_times[first + q - 1]);
        c->tpa_times[first + q] = t;
        for (int w = 0; w < 3; w++) {
            double v[6], o[3];
            if ((st = expect_numbers(c, lx, v, 6, "tpa vertex and normal"))) return st;
            xform(c->cur_local, v, o);
            for (int k = 0; k < 3; k++) c->tpa_verts.v[c->tpa_verts.n++] = (float)o[k];
        }
    }
    c->tpa_key_count += n;
    aff_tpa *r = &c->tpas[c->tpa_count++];
    r->group = c->cur_group;
    r->slot = cur(c)->tpa_count++;
    r->first = first;
    r->nkeys = n;
    c->n_normals++;
    return RTP_OK;
}

static rtp_status push_xstack(aff_ctx *c, aff_lex *lx)
{
    if (c->xs_depth >= AFF_MAX_TRANSFORM_DEPTH)
        return lex_fail(c, lx, RTP_ERR_INVALID, "transforms nested deeper than %d", AFF_MAX_TRANSFORM_DEPTH);
    if (!grow((void **)&c->xs, &c->xs_cap, c->xs_depth + 1, sizeof *c->xs)) return nomem(c, lx);
    aff_xstack *e = &c->xs[c->xs_depth++];
    e->group = c->cur_group;
    memcpy(e->local, c->cur_local, sizeof e->local);
    e->line = lx->tok_line;
    return RTP_OK;
}

/* xs sx sy sz  ax ay az deg  tx ty tz {   -> local = local * T * R * S */
static rtp_status parse_static_xform(aff_ctx *c, aff_lex *lx)
{
    double v[10];
    rtp_status st = expect_numbers(c, lx, v, 10, "static transform (xs)");
    if (st) return st;
    if ((st = expect_open(c, lx, "xs"))) return st;
    if ((st = push_xstack(c, lx))) return st;
    /* The axis is normalised (as glRotate does); a zero axis means no rotation. */
    double len = sqrt(v[3] * v[3] + v[4] * v[4] + v[5] * v[5]);
    rtp_aff_quat q = {1, 0, 0, 0};
    if (len > 0) q = rtp_aff_quat_from_angle_axis(v[6] * AFF_PI / 180.0, v[3] / len, v[4] / len, v[5] / len);
    double m[12];
    rtp_aff_trs_matrix(&q, v, v + 7, m);
    rtp_aff_mat_mul(c->cur_local, m, c->cur_local);
    return RTP_OK;
}

static rtp_status parse_anim_xform(aff_ctx *c, aff_lex *lx)
{
    const char *tok;
    size_t len;
    rtp_status st = expect_word(c, lx, &tok, &len, "transform name after 'x'");
    if (st) return st;
    char *name = dup_n(tok, len);
    if (!name) return nomem(c, lx);
    if ((st = expect_open(c, lx, "x"))) {
        free(name);
        return st;
    }
    if ((st = push_xstack(c, lx))) {
        free(name);
        return st;
    }
    /* A node's record and, when the frames are sampled, its world matrix. */
    if (!charge(c, sizeof(aff_group) + 12 * sizeof(double))) {
        free(name);
        return lex_over_limit(c, lx, "the transform");
    }
    if (c->group_count >= INT32_MAX || !grow((void **)&c->groups, &c->group_cap, c->group_count + 1, sizeof *c->groups)) {
        free(name);
        return nomem(c, lx);
    }
    aff_group *g = &c->groups[c->group_count];
    memset(g, 0, sizeof *g);
    g->name = name;
    g->parent = c->cur_group;
    memcpy(g->prefix, c->cur_local, sizeof g->prefix);
    g->anim = -1;
    c->cur_group = (int32_t)c->group_count++;
    memcpy(c->cur_local, IDENT12, sizeof IDENT12);
    return RTP_OK;
}

static void free_anim(aff_anim *a)
{
    free(a->name);
    rtp_aff_pos_free(&a->t);
    rtp_aff_pos_free(&a->s);
    rtp_aff_rot_free(&a->r);
}

/* k name { transl n (t x y z T C B)*n | rot n (t ax ay az deg T C B)*n |
 *          scale n (t x y z T C B)*n | visibility n (t flag)*n }      */
static rtp_status parse_keyframes(aff_ctx *c, aff_lex *lx)
{
    const char *tok;
    size_t len;
    char show[48];
    rtp_status st = expect_word(c, lx, &tok, &len, "keyframe set name after 'k'");
    if (st) return st;
    aff_anim a;
    memset(&a, 0, sizeof a);
    a.name = dup_n(tok, len);
    if (!a.name) return nomem(c, lx);
    a.tmin = INFINITY;
    a.tmax = -INFINITY;
    a.origin = c->origin ^ ((uint64_t)lx->tok_line * 0x9e3779b97f4a7c15ull);
    if ((st = expect_open(c, lx, "k"))) goto fail;
    for (;;) {
        if (!lex_next(lx, &tok, &len)) {
            st = lex_fail(c, lx, RTP_ERR_INVALID, "unexpected end of file in keyframes of '%s': missing '}'", a.name);
            goto fail;
        }
        if (tok_is(tok, len, "}")) break;
        int kind = tok_is(tok, len, "transl") ? 1 : tok_is(tok, len, "rot") ? 2 : tok_is(tok, len, "scale") ? 3
                 : tok_is(tok, len, "visibility") ? 4 : 0;
        if (!kind) {
            st = lex_fail(c, lx, RTP_ERR_INVALID, "keyframes of '%s': unknown track '%s' (transl, rot, scale or visibility)",
                          a.name, tok_show(tok, len, show));
            goto fail;
        }
        const char *kname = kind == 1 ? "transl" : kind == 2 ? "rot" : kind == 3 ? "scale" : "visibility";
        if ((kind == 1 && a.has_t) || (kind == 2 && a.has_r) || (kind == 3 && a.has_s)) {
            st = lex_fail(c, lx, RTP_ERR_INVALID, "keyframes of '%s': second '%s' track", a.name, kname);
            goto fail;
        }
        uint32_t per = kind == 2 ? 8 : kind == 4 ? 2 : 7;
        uint32_t n = 0;
        char what[64];
        snprintf(what, sizeof what, "'%s' key count", kname);
        if ((st = expect_count(c, lx, per, &n, what))) goto fail;
        if (kind != 4 && n < 4) {
            st = lex_fail(c, lx, RTP_ERR_INVALID, "keyframes of '%s': '%s' needs at least 4 keys, got %u", a.name, kname, n);
            goto fail;
        }
        if (kind == 4) {
            for (uint32_t i = 0; i < n; i++) {
                double v[2];
                if ((st = expect_numbers(c, lx, v, 2, "visibility key"))) goto fail;
            }
            c->n_visibility++;
            continue;
        }
        if (!charge(c, (uint64_t)n * (kind == 2 ? sizeof(rtp_aff_rot_seg) : sizeof(rtp_aff_pos_seg)))) {
            st = lex_over_limit(c, lx, "the keyframe track");
            goto fail;
        }
        void *keys = calloc(n, kind == 2 ? sizeof(rtp_aff_rot_key) : sizeof(rtp_aff_pos_key));
        if (!keys) {
            st = nomem(c, lx);
            goto fail;
        }
        double prev = -INFINITY;
        int backwards = 0;
        for (uint32_t i = 0; i < n; i++) {
            double v[8];
            for (uint32_t j = 0; j < per; j++) {
                char w2[96];
                snprintf(w2, sizeof w2, "'%s' key %u of %u of '%s'", kname, i + 1, n, a.name);
                if ((st = expect_number(c, lx, &v[j], w2))) break;
            }
            if (st) break;
            /* Robot1.aff has a 'rot' track whose times restart midway; BART
             * evaluates such tracks without complaint (its segment search
             * never selects a backwards segment), so we do the same and
             * report it once. */
            if (v[0] < prev && !backwards) {
                backwards = 1;
                if (!c->n_backwards++)
                    snprintf(c->backwards_where, sizeof c->backwards_where, "'%s' %s at %s:%u", a.name, kname, lx->path,
                             lx->tok_line);
            }
            prev = v[0];
            if (kind == 2) {
                rtp_aff_rot_key *k = &((rtp_aff_rot_key *)keys)[i];
                k->t = v[0];
                k->axis[0] = v[1];
                k->axis[1] = v[2];
                k->axis[2] = v[3];
                k->angle = v[4] * AFF_PI / 180.0;
                k->tension = v[5];
                k->continuity = v[6];
                k->bias = v[7];
            } else {
                rtp_aff_pos_key *k = &((rtp_aff_pos_key *)keys)[i];
                k->t = v[0];
                k->p[0] = v[1];
                k->p[1] = v[2];
                k->p[2] = v[3];
                k->tension = v[4];
                k->continuity = v[5];
                k->bias = v[6];
            }
        }
        if (st) {
            free(keys);
            goto fail;
        }
        /* Valid range: key 1 .. key n-2 (the outer keys shape the tangents). */
        double t1 = kind == 2 ? ((rtp_aff_rot_key *)keys)[1].t : ((rtp_aff_pos_key *)keys)[1].t;
        double t2 = kind == 2 ? ((rtp_aff_rot_key *)keys)[n - 2].t : ((rtp_aff_pos_key *)keys)[n - 2].t;
        if (t1 < a.tmin) a.tmin = t1;
        if (t2 > a.tmax) a.tmax = t2;
        int ok = kind == 1 ? rtp_aff_pos_init(&a.t, keys, n)
               : kind == 2 ? rtp_aff_rot_init(&a.r, keys, n)
                           : rtp_aff_pos_init(&a.s, keys, n);
        free(keys);
        if (!ok) {
            st = nomem(c, lx);
            goto fail;
        }
        if (kind == 1) a.has_t = 1;
        if (kind == 2) a.has_r = 1;
        if (kind == 3) a.has_s = 1;
    }
    /* BART keeps a list searched from its head, where the newest set was
     * inserted: a later `k` of the same name wins. */
    for (size_t i = 0; i < c->anim_count; i++)
        if (strcmp(c->anims[i].name, a.name) == 0) {
            if (c->anims[i].origin != a.origin) c->n_dup_anims++;
            free_anim(&c->anims[i]);
            c->anims[i] = a;
            return RTP_OK;
        }
    if (!grow((void **)&c->anims, &c->anim_cap, c->anim_count + 1, sizeof *c->anims)) {
        st = nomem(c, lx);
        goto fail;
    }
    c->anims[c->anim_count++] = a;
    return RTP_OK;
fail:
    free_anim(&a);
    return st;
}

static rtp_status parse_view(aff_ctx *c, aff_lex *lx)
{
    int got_from = 0, got_at = 0, got_up = 0, got_angle = 0;
    const uint32_t v_line = lx->tok_line;
    rtp_status st;
    for (;;) {
        aff_lex save = *lx;
        const char *tok;
        size_t len;
        if (!lex_next(lx, &tok, &len)) break;
        if (tok_is(tok, len, "from")) {
            st = expect_numbers(c, lx, c->v_from, 3, "view 'from'");
            got_from = 1;
        } else if (tok_is(tok, len, "at")) {
            st = expect_numbers(c, lx, c->v_at, 3, "view 'at'");
            got_at = 1;
        } else if (tok_is(tok, len, "up")) {
            st = expect_numbers(c, lx, c->v_up, 3, "view 'up'");
            got_up = 1;
        } else if (tok_is(tok, len, "angle")) {
            st = expect_number(c, lx, &c->v_angle, "view 'angle'");
            got_angle = 1;
        } else if (tok_is(tok, len, "hither")) {
            double h;
            st = expect_number(c, lx, &h, "view 'hither'");
            c->n_hither++;
        } else if (tok_is(tok, len, "resolution")) {
            double r[2];
            st = expect_numbers(c, lx, r, 2, "view 'resolution'");
            c->n_resolution++;
        } else {
            *lx = save;
            break;
        }
        if (st) return st;
    }
    if (!got_from || !got_at || !got_up || !got_angle)
        return rtp_fail(c->err, RTP_ERR_INVALID, "%s:%u: view 'v' needs from, at, up and angle", lx->path, v_line);
    if (!(c->v_angle > 0 && c->v_angle < 180))
        return rtp_fail(c->err, RTP_ERR_INVALID, "%s:%u: view angle %g must be in (0, 180) degrees", lx->path, v_line,
                        c->v_angle);
    c->have_v = 1;
    return RTP_OK;
}

static rtp_status parse_file(aff_ctx *c, const char *path, const aff_lex *from);

static rtp_status parse_include(aff_ctx *c, aff_lex *lx)
{
    int64_t level = 0;
    const char *tok;
    size_t len;
    char show[48];
    rtp_status st = expect_int(c, lx, INT32_MIN, INT32_MAX, &level, "include detail level");
    if (st) return st;
    if ((st = expect_word(c, lx, &tok, &len, "file name after 'i'"))) return st;
    if (level > c->detail) {
        c->n_detail_skipped++;
        return RTP_OK;
    }
    char path[4096];
    int n;
    if (tok[0] == '/') {
        n = snprintf(path, sizeof path, "%.*s", (int)len, tok);
    } else {
        const char *slash = strrchr(lx->path, '/');
        int dl = slash ? (int)(slash - lx->path) + 1 : 0;
        n = snprintf(path, sizeof path, "%.*s%.*s", dl, lx->path, (int)len, tok);
    }
    if (n < 0 || (size_t)n >= sizeof path || memchr(tok, 0, len))
        return lex_fail(c, lx, RTP_ERR_INVALID, "include path '%s' is too long or invalid", tok_show(tok, len, show));
    return parse_file(c, path, lx);
}

static rtp_status parse_stream(aff_ctx *c, aff_lex *lx)
{
    const size_t base_depth = c->xs_depth;
    const char *tok;
    size_t len;
    char show[48];
    rtp_status st = RTP_OK;
    while (st == RTP_OK && lex_next(lx, &tok, &len)) {
        double v[12];
        uint32_t n = 0;
        if (tok_is(tok, len, "m")) {
            st = parse_mesh(c, lx);
        } else if (tok_is(tok, len, "xs")) {
            st = parse_static_xform(c, lx);
        } else if (tok_is(tok, len, "x")) {
            st = parse_anim_xform(c, lx);
        } else if (tok_is(tok, len, "}")) {
            if (c->xs_depth <= base_depth) return lex_fail(c, lx, RTP_ERR_INVALID, "'}' without a matching '{'");
            aff_xstack *e = &c->xs[--c->xs_depth];
            c->cur_group = e->group;
            memcpy(c->cur_local, e->local, sizeof c->cur_local);
        } else if (tok_is(tok, len, "i")) {
            st = parse_include(c, lx);
        } else if (tok_is(tok, len, "k")) {
            st = parse_keyframes(c, lx);
        } else if (tok_is(tok, len, "p")) {
            if (!(st = expect_count(c, lx, 3, &n, "polygon vertex count"))) st = parse_polygon(c, lx, n, 3, "polygon (p)");
        } else if (tok_is(tok, len, "pp")) {
            if (!(st = expect_count(c, lx, 6, &n, "patch vertex count"))) st = parse_polygon(c, lx, n, 6, "polygon patch (pp)");
            c->n_normals++;
        } else if (tok_is(tok, len, "tt") || tok_is(tok, len, "ttp")) {
            int patch = len == 3;
            const char *t2;
            size_t l2;
            if (!(st = expect_word(c, lx, &t2, &l2, "texture name"))) st = parse_polygon(c, lx, 3, patch ? 8 : 5, "textured triangle");
            c->n_texcoords++;
            c->n_normals += (uint64_t)patch;
        } else if (tok_is(tok, len, "tpa")) {
            st = parse_tpa(c, lx);
        } else if (tok_is(tok, len, "s")) {
            st = parse_sphere(c, lx);
        } else if (tok_is(tok, len, "c")) {
            st = parse_cone(c, lx);
        } else if (tok_is(tok, len, "v")) {
            if (c->have_v) c->n_extra_views++; /* the last `v` wins */
            st = parse_view(c, lx);
        } else if (tok_is(tok, len, "a")) {
            int64_t nf = 0;
            if ((st = expect_numbers(c, lx, v, 2, "animation start and end time ('a')"))) break;
            if ((st = expect_int(c, lx, 1, INT32_MAX, &nf, "animation frame count ('a')"))) break;
            if (v[1] < v[0]) return lex_fail(c, lx, RTP_ERR_INVALID, "animation ends (%g) before it starts (%g)", v[1], v[0]);
            if (nf > 1 && v[1] == v[0])
                return lex_fail(c, lx, RTP_ERR_INVALID, "animation of %lld frames has an empty time range", (long long)nf);
            c->have_a = 1;
            c->a_start = v[0];
            c->a_end = v[1];
            c->a_frames = (uint32_t)nf;
        } else if (tok_is(tok, len, "d")) {
            int64_t d = 0;
            if (!(st = expect_int(c, lx, INT32_MIN, INT32_MAX, &d, "detail level ('d')"))) c->detail = (int)d;
        } else if (tok_is(tok, len, "l")) {
            if (!(st = expect_numbers(c, lx, v, 3, "light position")) && next_is_number(c, lx))
                st = expect_numbers(c, lx, v, 3, "light colour");
            c->n_lights++;
        } else if (tok_is(tok, len, "la")) {
            const char *t2;
            size_t l2;
            if (!(st = expect_word(c, lx, &t2, &l2, "animated light name")) &&
                !(st = expect_numbers(c, lx, v, 3, "light position")) && next_is_number(c, lx))
                st = expect_numbers(c, lx, v, 3, "light colour");
            c->n_lights++;
        } else if (tok_is(tok, len, "b")) {
            st = expect_numbers(c, lx, v, 3, "background colour");
            c->n_background++;
        } else if (tok_is(tok, len, "am")) {
            st = expect_numbers(c, lx, v, 3, "ambient light");
            c->n_ambient++;
        } else if (tok_is(tok, len, "f")) {
            st = expect_numbers(c, lx, v, 8, "material (f)");
            c->n_materials++;
        } else if (tok_is(tok, len, "fm")) {
            st = expect_numbers(c, lx, v, 12, "material (fm)");
            c->n_materials++;
        } else {
            return lex_fail(c, lx, RTP_ERR_INVALID, "unknown directive '%s'", tok_show(tok, len, show));
        }
    }
    if (st) return st;
    if (c->xs_depth > base_depth) {
        uint32_t line = c->xs[c->xs_depth - 1].line;
        return rtp_fail(c->err, RTP_ERR_INVALID, "%s:%u: '{' is never closed (end of file)", lx->path, line);
    }
    return RTP_OK;
}

/* Reads and parses one file; `from` is the including place (NULL for the
 * top-level file). */
static rtp_status parse_file(aff_ctx *c, const char *path, const aff_lex *from)
{
    char real[PATH_MAX];
    if (!realpath(path, real)) {
        int e = errno;
        if (from)
            return rtp_fail(c->err, RTP_ERR_IO, "%s:%u: cannot open include '%s': %s", from->path, from->tok_line, path,
                            strerror(e));
        return rtp_fail(c->err, RTP_ERR_IO, "%s: cannot open: %s", path, strerror(e));
    }
    for (int i = 0; i < c->incl_depth; i++)
        if (strcmp(c->incl[i], real) == 0)
            return rtp_fail(c->err, RTP_ERR_INVALID, "%s:%u: include cycle: '%s' is already being read", from->path,
                            from->tok_line, path);
    if (c->incl_depth >= AFF_MAX_INCLUDE_DEPTH)
        return rtp_fail(c->err, RTP_ERR_INVALID, "%s:%u: includes nested deeper than %d", from->path, from->tok_line,
                        AFF_MAX_INCLUDE_DEPTH);
    uint8_t *data;
    size_t size;
    rtp_error ioerr;
    memset(&ioerr, 0, sizeof ioerr);
    if (rtp_read_file(path, &data, &size, &ioerr)) {
        if (from)
            return rtp_fail(c->err, ioerr.code, "%s:%u: include: %s", from->path, from->tok_line, ioerr.message);
        return rtp_fail(c->err, ioerr.code, "%s", ioerr.message);
    }
    /* A file read again (an include repeated) adds its bytes to the work
     * but nothing to the allowance. */
    uint64_t h = hash_str(real);
    int fresh = seen_add(c, h);
    if (fresh < 0) {
        free(data);
        return nomem(c, from);
    }
    if (fresh) c->distinct_bytes += size;
    if (!charge(c, (uint64_t)size + AFF_LOAD_COST)) {
        free(data);
        char what[4200];
        snprintf(what, sizeof what, "include '%s' (file load %llu, %llu bytes read)", path,
                 (unsigned long long)c->n_files + 1, (unsigned long long)c->bytes_read + size);
        return from ? lex_over_limit(c, from, what) : over_limit(c, path, what);
    }
    c->bytes_read += size;
    c->incl[c->incl_depth] = dup_n(real, strlen(real));
    if (!c->incl[c->incl_depth]) {
        free(data);
        return nomem(c, from);
    }
    c->incl_depth++;
    c->n_files++;
    aff_lex lx = {path, (const char *)data, (const char *)data + size, 1, 1};
    uint64_t saved_origin = c->origin;
    c->origin = h;
    rtp_status st = parse_stream(c, &lx);
    c->origin = saved_origin;
    free(data);
    free(c->incl[--c->incl_depth]);
    c->incl[c->incl_depth] = NULL;
    return st;
}

/* ---- sampling ---------------------------------------------------------- */

static void anim_matrix(const aff_anim *a, double t, double m[12])
{
    double tr[3] = {0, 0, 0}, sc[3] = {1, 1, 1};
    rtp_aff_quat q = {1, 0, 0, 0};
    if (a->has_r) q = rtp_aff_rot_eval(&a->r, t);
    if (a->has_s) rtp_aff_pos_eval(&a->s, t, sc);
    if (a->has_t) rtp_aff_pos_eval(&a->t, t, tr);
    rtp_aff_trs_matrix(a->has_r ? &q : NULL, a->has_s ? sc : NULL, a->has_t ? tr : NULL, m);
}

static int32_t find_anim(const aff_ctx *c, const char *name)
{
    for (size_t i = 0; i < c->anim_count; i++)
        if (strcmp(c->anims[i].name, name) == 0) return (int32_t)i;
    return -1;
}

/* Object names: the transform's name; later instances of the same name
 * get "#2", "#3", ... (instance_of counts them with a small hash table). */
static uint64_t hash_str(const char *str)
{
    uint64_t h = 1469598103934665603ull;
    for (; *str; str++) h = (h ^ (unsigned char)*str) * 1099511628211ull;
    return h;
}

static rtp_status number_instances(aff_ctx *c, uint32_t *instance)
{
    size_t cap = 16;
    while (cap < c->group_count * 2) cap *= 2;
    size_t *slot = calloc(cap, sizeof *slot); /* group index + 1, 0 = empty */
    uint32_t *count = calloc(c->group_count, sizeof *count);
    if (!slot || !count) {
        free(slot);
        free(count);
        return nomem(c, NULL);
    }
    for (size_t g = 1; g < c->group_count; g++) {
        size_t h = (size_t)hash_str(c->groups[g].name) & (cap - 1);
        while (slot[h] && strcmp(c->groups[slot[h] - 1].name, c->groups[g].name) != 0) h = (h + 1) & (cap - 1);
        if (!slot[h]) slot[h] = g + 1;
        instance[g] = ++count[slot[h] - 1];
    }
    free(slot);
    free(count);
    return RTP_OK;
}

static rtp_object *add_named(rtp_scene *s, const char *name, uint32_t instance, const char *suffix)
{
    char buf[512];
    if (instance > 1)
        snprintf(buf, sizeof buf, "%s#%u%s", name, instance, suffix);
    else
        snprintf(buf, sizeof buf, "%s%s", name, suffix);
    return rtp_scene_add_object(s, buf);
}

/* "N thing" / "N things" appended to a comma-separated list. */
static void list_item(char *buf, size_t size, int *first, uint64_t n, const char *one, const char *many)
{
    if (!n) return;
    size_t l = strlen(buf);
    snprintf(buf + l, size - l, "%s%llu %s", *first ? "" : ", ", (unsigned long long)n, n == 1 ? one : many);
    *first = 0;
}

static rtp_status build_scene(aff_ctx *c, const char *path)
{
    rtp_scene *s = c->scene;
    const rtp_import_options *opt = c->opt;

    /* Resolve transform names to keyframe sets. */
    uint32_t unresolved = 0;
    char missing[256] = "";
    for (size_t g = 1; g < c->group_count; g++) {
        aff_group *gr = &c->groups[g];
        gr->anim = find_anim(c, gr->name);
        if (gr->anim >= 0) {
            c->anims[gr->anim].used = 1;
        } else {
            if (!unresolved++) snprintf(missing, sizeof missing, "'%s'", gr->name);
        }
        gr->animated = gr->anim >= 0 || c->groups[gr->parent].animated;
    }
    int32_t cam = find_anim(c, "camera");
    if (cam >= 0 && !(c->anims[cam].has_t || c->anims[cam].has_r)) cam = -1;
    uint32_t unused = 0;
    char unused_names[256] = "";
    for (size_t i = 0; i < c->anim_count; i++) {
        if (c->anims[i].used || (int32_t)i == cam) continue;
        size_t l = strlen(unused_names);
        if (unused++ < 4) snprintf(unused_names + l, sizeof unused_names - l, "%s'%s'", l ? ", " : "", c->anims[i].name);
    }

    /* Frames (see the header comment for the rule). */
    double start = 0, end = 0;
    int any_anim = 0;
    if (c->have_a) {
        start = c->a_start;
        end = c->a_end;
    } else {
        for (size_t i = 0; i < c->anim_count; i++)
            if (c->anims[i].used || (int32_t)i == cam) {
                if (c->anims[i].tmax > end) end = c->anims[i].tmax;
                any_anim = 1;
            }
    }
    double fps = opt->fps > 0 ? opt->fps : 0;
    uint64_t frames;
    double step;
    if (opt->fps < 0 || !isfinite(opt->fps)) return rtp_fail(c->err, RTP_ERR_USAGE, "fps must be positive");
    if (c->have_a || any_anim) {
        double eff_fps = fps > 0 ? fps : 30.0;
        if (opt->frames) {
            frames = opt->frames;
        } else if (fps > 0 || !c->have_a) {
            double nf = floor((end - start) * eff_fps + 1e-9) + 1;
            frames = nf > (double)AFF_MAX_FRAMES ? (uint64_t)AFF_MAX_FRAMES + 1 : (uint64_t)nf;
        } else {
            frames = c->a_frames;
        }
        if (fps > 0 || (!c->have_a && !opt->frames))
            step = 1.0 / eff_fps;
        else if (frames > 1)
            step = (end - start) / (double)(frames - 1);
        else
            step = 1.0 / eff_fps;
    } else {
        frames = opt->frames ? opt->frames : 1;
        step = 1.0 / (fps > 0 ? fps : 30.0);
    }
    if (frames > AFF_MAX_FRAMES)
        return rtp_fail(c->err, RTP_ERR_INVALID, "%s: %llu frames exceed the limit of %u", path, (unsigned long long)frames,
                        AFF_MAX_FRAMES);
    if (!(step > 0) || !isfinite(step)) step = 1.0 / 30.0;
    s->frame_count = (uint32_t)frames;
    s->seconds_per_frame = step;

    /* The expansion limit on sampling: every frame writes the moving
     * positions and the camera, evaluates every node's world matrix and the
     * used keyframe sets (a segment search each), and interpolates the
     * animated triangles (a key search each). A count the caller gave is
     * taken as asked. */
    if (!opt->frames) {
        uint64_t per = cam >= 0 || c->have_v ? 10 * sizeof(float) : 0;
        for (size_t g = 0; g < c->group_count; g++) {
            const aff_group *gr = &c->groups[g];
            per += 12 * sizeof(double) + (uint64_t)gr->tpa_count * 9 * sizeof(float);
            if (gr->animated) per += (uint64_t)gr->pos.n * sizeof(float);
        }
        per += (uint64_t)(c->tpa_key_count + c->anim_count) * sizeof(double);
        for (size_t i = 0; i < c->anim_count; i++)
            if (c->anims[i].used || (int32_t)i == cam)
                per += 12 * sizeof(double) +
                       sizeof(double) * ((uint64_t)c->anims[i].t.seg_count + c->anims[i].r.seg_count + c->anims[i].s.seg_count);
        uint64_t units;
        if (!rtp_mul_ok(per, frames, &units) || !charge(c, units))
            return rtp_fail(c->err, RTP_ERR_RUNTIME,
                            "%s: sampling %llu frames at %.1f KiB a frame (positions and transform evaluations) takes "
                            "the scene past its expansion limit of %.0f MiB (64 MiB + 2 KiB per byte of the %llu bytes "
                            "of distinct files read); --frames N samples N frames as asked",
                            path, (unsigned long long)frames, (double)per / 1024.0, (double)limit_of(c) / 1048576.0,
                            (unsigned long long)c->distinct_bytes);
    }

    /* Objects. */
    uint32_t *instance = calloc(c->group_count, sizeof *instance);
    if (!instance) return nomem(c, NULL);
    rtp_status st = number_instances(c, instance);
    if (st) {
        free(instance);
        return st;
    }
    for (size_t g = 0; g < c->group_count && st == RTP_OK; g++) {
        aff_group *gr = &c->groups[g];
        gr->obj_rigid = gr->obj_tpa = UINT32_MAX;
        const char *nm = gr->name ? gr->name : "static";
        if (gr->pos.n) {
            uint64_t nv = gr->pos.n / 3, bytes;
            if (!rtp_mul_ok(nv * 3, frames, &bytes) || !rtp_mul_ok(bytes, sizeof(float), &bytes) || bytes > SIZE_MAX) {
                st = rtp_fail(c->err, RTP_ERR_NOMEM, "%s: object '%s' is too large", path, nm);
                break;
            }
            rtp_object *o = add_named(s, nm, instance[g], "");
            if (!o) {
                st = nomem(c, NULL);
                break;
            }
            gr->obj_rigid = s->object_count - 1;
            o->vertex_count = (uint32_t)nv;
            o->triangle_count = (uint32_t)(gr->idx.n / 3);
            o->indices = gr->idx.v ? gr->idx.v : malloc(sizeof(uint32_t));
            gr->idx.v = NULL;
            /* Grow the local geometry into the per-frame array: frame 0 keeps
             * the local positions until the last pass below. Geometry under
             * no animated transform is stored once (single_frame). */
            if (!gr->animated) {
                bytes = nv * 3 * sizeof(float);
                o->single_frame = 1;
            }
            float *pos = o->indices ? realloc(gr->pos.v, (size_t)bytes) : NULL;
            if (!pos) {
                st = rtp_fail(c->err, RTP_ERR_NOMEM, "%s: object '%s': out of memory for %u frames of %llu vertices",
                              path, nm, (unsigned)frames, (unsigned long long)nv);
                break;
            }
            gr->pos.v = NULL;
            gr->pos.cap = 0;
            o->positions = pos;
        }
        if (gr->tpa_count) {
            uint64_t nv = (uint64_t)gr->tpa_count * 3, bytes;
            if (!rtp_mul_ok(nv * 3, frames, &bytes) || !rtp_mul_ok(bytes, sizeof(float), &bytes) || bytes > SIZE_MAX) {
                st = rtp_fail(c->err, RTP_ERR_NOMEM, "%s: object '%s:tpa' is too large", path, nm);
                break;
            }
            rtp_object *o = add_named(s, gr->name ? gr->name : "tpa", instance[g], gr->name ? ":tpa" : "");
            if (!o) {
                st = nomem(c, NULL);
                break;
            }
            gr->obj_tpa = s->object_count - 1;
            o->vertex_count = (uint32_t)nv;
            o->triangle_count = gr->tpa_count;
            o->positions = malloc((size_t)bytes);
            o->indices = malloc((size_t)nv * sizeof(uint32_t));
            if (!o->positions || !o->indices) {
                st = nomem(c, NULL);
                break;
            }
            for (uint32_t i = 0; i < nv; i++) o->indices[i] = i;
        }
    }
    free(instance);
    if (st) return st;

    /* Camera arrays. */
    rtp_camera *camera = NULL;
    if (c->have_v || cam >= 0) {
        camera = rtp_scene_add_camera(s, "camera");
        if (!camera) return nomem(c, NULL);
        camera->eye = malloc((size_t)frames * 3 * sizeof(float));
        camera->target = malloc((size_t)frames * 3 * sizeof(float));
        camera->up = malloc((size_t)frames * 3 * sizeof(float));
        camera->fov_y_deg = malloc((size_t)frames * sizeof(float));
        if (!camera->eye || !camera->target || !camera->up || !camera->fov_y_deg) return nomem(c, NULL);
    }

    double *anim_m = malloc((c->anim_count + 1) * 12 * sizeof(double));
    double *world = malloc(c->group_count * 12 * sizeof(double));
    if (!anim_m || !world) {
        free(anim_m);
        free(world);
        return nomem(c, NULL);
    }
    /* Last frame first: frame 0 of each rigid object is its local geometry
     * until the final pass transforms it in place. */
    for (uint32_t f = (uint32_t)frames; f-- > 0;) {
        double t = start + step * f;
        for (size_t i = 0; i < c->anim_count; i++)
            if (c->anims[i].used || (int32_t)i == cam) anim_matrix(&c->anims[i], t, anim_m + i * 12);
        memcpy(world, IDENT12, sizeof IDENT12);
        for (size_t g = 1; g < c->group_count; g++) {
            const aff_group *gr = &c->groups[g];
            double *w = world + g * 12;
            rtp_aff_mat_mul(world + (size_t)gr->parent * 12, gr->prefix, w);
            if (gr->anim >= 0) rtp_aff_mat_mul(w, anim_m + (size_t)gr->anim * 12, w);
        }
        for (size_t g = 0; g < c->group_count; g++) {
            const aff_group *gr = &c->groups[g];
            if (gr->obj_rigid == UINT32_MAX) continue;
            rtp_object *o = &s->objects[gr->obj_rigid];
            if (!gr->animated) continue; /* stored once (single_frame) */
            size_t nf = (size_t)o->vertex_count * 3;
            float *dst = o->positions + (size_t)f * nf;
            const float *src = o->positions;
            const double *m = world + g * 12;
            for (size_t v = 0; v < nf; v += 3) {
                double p[3] = {src[v], src[v + 1], src[v + 2]}, q[3];
                xform(m, p, q);
                dst[v] = (float)q[0];
                dst[v + 1] = (float)q[1];
                dst[v + 2] = (float)q[2];
            }
        }
        for (size_t r = 0; r < c->tpa_count; r++) {
            const aff_tpa *tp = &c->tpas[r];
            const aff_group *gr = &c->groups[tp->group];
            rtp_object *o = &s->objects[gr->obj_tpa];
            float *dst = o->positions + ((size_t)f * o->vertex_count + (size_t)tp->slot * 3) * 3;
            const double *times = c->tpa_times + tp->first;
            const float *kv = c->tpa_verts.v + (size_t)tp->first * 9;
            /* BART: clamp before the first / after the last key, linear between. */
            uint32_t k = 0;
            double w = 0;
            if (t <= times[0] || tp->nkeys == 1) {
                k = 0;
            } else if (t >= times[tp->nkeys - 1]) {
                k = tp->nkeys - 1;
            } else {
                while (k + 1 < tp->nkeys && times[k + 1] < t) k++;
                double span = times[k + 1] - times[k];
                w = span > 0 ? (t - times[k]) / span : 0;
            }
            const double *m = world + (size_t)tp->group * 12;
            for (int vtx = 0; vtx < 3; vtx++) {
                double p[3], q[3];
                for (int a = 0; a < 3; a++) {
                    double v0 = kv[(size_t)k * 9 + vtx * 3 + a];
                    double v1 = w > 0 ? kv[(size_t)(k + 1) * 9 + vtx * 3 + a] : v0;
                    p[a] = v0 + (v1 - v0) * w;
                }
                xform(m, p, q);
                for (int a = 0; a < 3; a++) dst[vtx * 3 + a] = (float)q[a];
            }
        }
        if (camera) {
            double eye[3] = {0, 0, 0}, dir[3] = {0, 0, -1}, up[3] = {0, 1, 0};
            if (c->have_v)
                for (int k = 0; k < 3; k++) {
                    eye[k] = c->v_from[k];
                    dir[k] = c->v_at[k] - c->v_from[k];
                    up[k] = c->v_up[k];
                }
            if (cam >= 0) {
                const aff_anim *a = &c->anims[cam];
                const double *m = anim_m + (size_t)cam * 12;
                if (a->has_t)
                    for (int k = 0; k < 3; k++) eye[k] = m[k * 4 + 3];
                if (a->has_r)
                    for (int k = 0; k < 3; k++) {
                        dir[k] = -m[k * 4 + 2]; /* the viewer looks along -z ... */
                        up[k] = m[k * 4 + 1];   /* ... with y up (animation.c GetCamera) */
                    }
            }
            for (int k = 0; k < 3; k++) {
                camera->eye[(size_t)f * 3 + k] = (float)eye[k];
                camera->target[(size_t)f * 3 + k] = (float)(eye[k] + dir[k]);
                camera->up[(size_t)f * 3 + k] = (float)up[k];
            }
            camera->fov_y_deg[f] = (float)(c->have_v ? c->v_angle : 45.0);
        }
    }
    free(anim_m);
    free(world);

    /* One summary line of what was not turned into geometry. */
    char buf[900];
    int first = 1;
    snprintf(buf, sizeof buf, "%s: %llu file%s read; ignored: ", path, (unsigned long long)c->n_files,
             c->n_files == 1 ? "" : "s");
    list_item(buf, sizeof buf, &first, c->n_lights, "light", "lights");
    list_item(buf, sizeof buf, &first, c->n_materials, "material", "materials");
    list_item(buf, sizeof buf, &first, c->n_background, "background colour", "background colours");
    list_item(buf, sizeof buf, &first, c->n_ambient, "ambient light", "ambient lights");
    list_item(buf, sizeof buf, &first, c->n_normals, "per-vertex normal set", "per-vertex normal sets");
    list_item(buf, sizeof buf, &first, c->n_texcoords, "texture coordinate set", "texture coordinate sets");
    list_item(buf, sizeof buf, &first, c->n_visibility, "visibility track", "visibility tracks");
    list_item(buf, sizeof buf, &first, c->n_detail_skipped, "include skipped by detail level",
              "includes skipped by detail level");
    list_item(buf, sizeof buf, &first, c->n_hither, "view hither distance", "view hither distances");
    list_item(buf, sizeof buf, &first, c->n_resolution, "view resolution", "view resolutions");
    list_item(buf, sizeof buf, &first, c->n_extra_views, "earlier view (the last 'v' is used)",
              "earlier views (the last 'v' is used)");
    if (first) {
        size_t l = strlen(buf);
        snprintf(buf + l, sizeof buf - l, "nothing");
    }
    size_t l = strlen(buf);
    snprintf(buf + l, sizeof buf - l,
             "; spheres tessellated: %llu (%dx%d, 224 triangles each); cones tessellated: %llu (%d segments, 32 "
             "triangles each, no caps)",
             (unsigned long long)c->n_spheres, AFF_SPHERE_SLICES, AFF_SPHERE_STACKS, (unsigned long long)c->n_cones,
             AFF_CONE_SEGMENTS);
    rtp_scene_warn(s, "%s", buf);
    if (unresolved)
        rtp_scene_warn(s, "%s: %u animated transform%s without keyframes (e.g. %s), held at identity", path, unresolved,
                       unresolved == 1 ? "" : "s", missing);
    if (unused) rtp_scene_warn(s, "%s: %u keyframe set%s not used by any transform: %s%s", path, unused, unused == 1 ? "" : "s", unused_names, unused > 4 ? ", ..." : "");
    if (c->n_backwards)
        rtp_scene_warn(s, "%s: %llu keyframe track%s with times going backwards (first: %s); evaluated as BART does", path,
                       (unsigned long long)c->n_backwards, c->n_backwards == 1 ? "" : "s", c->backwards_where);
    if (c->n_dup_anims)
        rtp_scene_warn(s, "%s: %llu keyframe set%s defined again elsewhere; the later definition wins", path,
                       (unsigned long long)c->n_dup_anims, c->n_dup_anims == 1 ? "" : "s");
    if (!c->have_a && any_anim)
        rtp_scene_warn(s, "%s: no 'a' directive: sampled 0..%g s at %g fps", path, end, fps > 0 ? fps : 30.0);
    if (cam >= 0 && !c->have_v) rtp_scene_warn(s, "%s: animated camera without 'v': field of view 45 degrees", path);
    return RTP_OK;
}

static void ctx_free(aff_ctx *c)
{
    for (size_t g = 0; g < c->group_count; g++) {
        free(c->groups[g].name);
        free(c->groups[g].pos.v);
        free(c->groups[g].idx.v);
    }
    free(c->groups);
    for (size_t i = 0; i < c->anim_count; i++) free_anim(&c->anims[i]);
    free(c->anims);
    free(c->tpas);
    free(c->tpa_times);
    free(c->tpa_verts.v);
    free(c->xs);
    free(c->seen);
    for (int i = 0; i < c->incl_depth; i++) free(c->incl[i]);
}

rtp_status rtp_import_aff(const char *path, const rtp_import_options *opt, rtp_scene *scene, rtp_error *err)
{
    rtp_import_options defaults;
    memset(&defaults, 0, sizeof defaults);
    defaults.scene_index = -1;
    aff_ctx c;
    memset(&c, 0, sizeof c);
    c.opt = opt ? opt : &defaults;
    c.scene = scene;
    c.err = err;
    const struct lconv *lc = localeconv();
    c.dec_point = (lc && lc->decimal_point && lc->decimal_point[0]) ? lc->decimal_point[0] : '.';
    memcpy(c.cur_local, IDENT12, sizeof IDENT12);
    rtp_status st = RTP_OK;
    c.groups = calloc(1, sizeof *c.groups);
    if (!c.groups) st = nomem(&c, NULL);
    if (st == RTP_OK) {
        c.group_count = c.group_cap = 1;
        c.groups[0].parent = -1;
        c.groups[0].anim = -1;
        memcpy(c.groups[0].prefix, IDENT12, sizeof IDENT12);
        st = parse_file(&c, path, NULL);
    }
    if (st == RTP_OK) st = build_scene(&c, path);
    ctx_free(&c);
    return st;
}
