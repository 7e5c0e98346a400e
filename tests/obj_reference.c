/* obj_reference.c - the OBJ importer as it was before the parallel parser
 * (format/import/obj.c up to the h-import branch): one pass from the top of
 * each file, strtof for every number, frames one after the other. Kept as
 * the reference that test_obj.c compares the fast importer with, result for
 * result and error message for error message; not part of the library.
 * Only the entry point's name changed (rtp_test_obj_reference). */
#include "rtp_import.h"
#include "rtp_file.h"
#include "obj_reference.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define NO_NORMAL UINT32_MAX
/* Largest vertex/normal count per file: indices are uint32 with UINT32_MAX
 * reserved as "none". */
#define MAX_ELEMS (UINT32_MAX - 1u)

/* ---- growable arrays ---------------------------------------------------- */

static int grow(void **p, size_t *cap, size_t need, size_t elem) { return rtp_grow(p, cap, need, elem, 1024); }

typedef struct obj_corner {
    uint32_t v, n; /* 0-based global indices; n = NO_NORMAL when absent */
} obj_corner;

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
    uint32_t *idx; /* nt * 3 */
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

/* Parser state for one file. */
typedef struct obj_parser {
    const char *path;
    const char *default_name;
    rtp_error *err;
    uint64_t line;

    float *pos;
    size_t npos, cap_pos; /* npos in vertices, cap_pos in floats */
    float *nrm;
    size_t nnrm, cap_nrm;
    obj_corner *corners;
    size_t ncorners, cap_corners;
    obj_corner *poly; /* the face being read */
    size_t cap_poly;
    obj_group *groups;
    size_t ngroups, cap_groups;

    uint64_t max_v, max_v_line; /* largest positive reference (1-based) */
    uint64_t max_n, max_n_line;
} obj_parser;

static void parser_free(obj_parser *ps)
{
    free(ps->pos);
    free(ps->nrm);
    free(ps->corners);
    free(ps->poly);
    for (size_t i = 0; i < ps->ngroups; i++) free(ps->groups[i].name);
    free(ps->groups);
}

static rtp_status perr(obj_parser *ps, const char *what)
{
    return rtp_fail(ps->err, RTP_ERR_INVALID, "%s:%llu: %s", ps->path, (unsigned long long)ps->line, what);
}

static rtp_status nomem(obj_parser *ps)
{
    return rtp_fail(ps->err, RTP_ERR_NOMEM, "%s:%llu: out of memory", ps->path, (unsigned long long)ps->line);
}

/* ---- lexing -------------------------------------------------------------
 * The buffer ends with a NUL (rtp_read_file), which stops every character
 * class loop; `end` guards against NULs inside the file. */

static inline int is_blank(char c) { return c == ' ' || c == '\t' || c == '\v' || c == '\f'; }

/* Skips blanks and backslash-newline continuations (counting lines). */
static inline const char *skip_blank(obj_parser *ps, const char *p, const char *end)
{
    for (;;) {
        while (is_blank(*p)) p++;
        if (*p == '\\' && p + 1 < end) {
            if (p[1] == '\n') {
                p += 2;
                ps->line++;
                continue;
            }
            if (p[1] == '\r' && p + 2 < end && p[2] == '\n') {
                p += 3;
                ps->line++;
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

/* Moves to the '\n' ending the statement (continuations included). */
static const char *skip_statement(obj_parser *ps, const char *p, const char *end)
{
    while (p < end && *p != '\n') {
        if (*p == '\\' && p + 1 < end && (p[1] == '\n' || (p[1] == '\r' && p + 2 < end && p[2] == '\n'))) {
            p += p[1] == '\n' ? 2 : 3;
            ps->line++;
            continue;
        }
        p++;
    }
    return p;
}

/* A number must end at a blank, the end of the statement, or a
 * continuation. */
static inline int token_ends(const char *p, const char *end) { return is_blank(*p) || at_eol(p, end) || *p == '\\'; }

static rtp_status parse_coord(obj_parser *ps, const char **pp, const char *end, float *out)
{
    const char *p = skip_blank(ps, *pp, end);
    char c = *p;
    if (at_eol(p, end)) return perr(ps, "missing coordinate");
    if (!((c >= '0' && c <= '9') || c == '-' || c == '+' || c == '.' || c == 'n' || c == 'N' || c == 'i' ||
          c == 'I'))
        return perr(ps, "malformed number");
    char *e;
    float v = strtof(p, &e);
    if (e == p || !token_ends(e, end)) return perr(ps, "malformed number");
    if (!isfinite(v)) return perr(ps, "non-finite coordinate (NaN, Inf or beyond float range)");
    *out = v;
    *pp = e;
    return RTP_OK;
}

/* Signed decimal integer; magnitudes beyond 2^40 are refused (no file has
 * that many vertices, and it keeps the arithmetic far from overflow). */
static int parse_int(const char **pp, int64_t *out)
{
    const char *p = *pp;
    int neg = 0;
    if (*p == '-' || *p == '+') neg = *p++ == '-';
    if (*p < '0' || *p > '9') return 0;
    int64_t v = 0;
    while (*p >= '0' && *p <= '9') {
        v = v * 10 + (*p++ - '0');
        if (v > ((int64_t)1 << 40)) return 0;
    }
    *out = neg ? -v : v;
    *pp = p;
    return 1;
}

/* Resolves a 1-based or negative OBJ index against `count` elements read so
 * far. Positive references are range-checked at the end of the file. */
static rtp_status resolve(obj_parser *ps, int64_t raw, size_t count, int is_normal, uint32_t *out)
{
    char msg[160];
    if (raw == 0) return perr(ps, is_normal ? "normal index 0 (OBJ indices start at 1)" : "vertex index 0 (OBJ indices start at 1)");
    if (raw < 0) {
        if ((uint64_t)(-raw) > count) {
            snprintf(msg, sizeof msg, "%s index %lld out of range (%llu %s so far)", is_normal ? "normal" : "vertex",
                     (long long)raw, (unsigned long long)count, is_normal ? "normals" : "vertices");
            return perr(ps, msg);
        }
        *out = (uint32_t)(count - (uint64_t)(-raw));
        return RTP_OK;
    }
    if ((uint64_t)raw > MAX_ELEMS) return perr(ps, is_normal ? "normal index too large" : "vertex index too large");
    uint64_t *mx = is_normal ? &ps->max_n : &ps->max_v;
    uint64_t *ml = is_normal ? &ps->max_n_line : &ps->max_v_line;
    if ((uint64_t)raw > *mx) {
        *mx = (uint64_t)raw;
        *ml = ps->line;
    }
    *out = (uint32_t)(raw - 1);
    return RTP_OK;
}

static rtp_status start_group(obj_parser *ps, const char *name, size_t len)
{
    if (!grow((void **)&ps->groups, &ps->cap_groups, ps->ngroups + 1, sizeof *ps->groups)) return nomem(ps);
    char *s = malloc(len + 1);
    if (!s) return nomem(ps);
    memcpy(s, name, len);
    s[len] = 0;
    obj_group *g = &ps->groups[ps->ngroups++];
    g->name = s;
    g->begin = g->end = ps->ncorners;
    return RTP_OK;
}

static rtp_status parse_face(obj_parser *ps, const char **pp, const char *end)
{
    const char *p = *pp;
    size_t k = 0;
    rtp_status st;
    for (;;) {
        p = skip_blank(ps, p, end);
        if (at_eol(p, end)) break;
        int64_t iv, it, in = 0;
        int has_n = 0;
        if (!parse_int(&p, &iv)) return perr(ps, "malformed face index");
        if (*p == '/') {
            p++;
            if (*p != '/') {
                if (!parse_int(&p, &it)) return perr(ps, "malformed texture index");
                if (it == 0) return perr(ps, "texture index 0 (OBJ indices start at 1)");
            }
            if (*p == '/') {
                p++;
                if (!parse_int(&p, &in)) return perr(ps, "malformed normal index");
                has_n = 1;
            }
        }
        if (!token_ends(p, end)) return perr(ps, "malformed face index");
        if (!grow((void **)&ps->poly, &ps->cap_poly, k + 1, sizeof *ps->poly)) return nomem(ps);
        obj_corner c;
        if ((st = resolve(ps, iv, ps->npos, 0, &c.v))) return st;
        c.n = NO_NORMAL;
        if (has_n && (st = resolve(ps, in, ps->nnrm, 1, &c.n))) return st;
        ps->poly[k++] = c;
    }
    if (k < 3) return perr(ps, "face with fewer than 3 vertices");
    if (ps->ngroups == 0 && (st = start_group(ps, ps->default_name, strlen(ps->default_name)))) return st;
    size_t add = (k - 2) * 3;
    if (!grow((void **)&ps->corners, &ps->cap_corners, ps->ncorners + add, sizeof *ps->corners)) return nomem(ps);
    obj_corner *out = ps->corners + ps->ncorners;
    for (size_t i = 1; i + 1 < k; i++) {
        *out++ = ps->poly[0];
        *out++ = ps->poly[i];
        *out++ = ps->poly[i + 1];
    }
    ps->ncorners += add;
    ps->groups[ps->ngroups - 1].end = ps->ncorners;
    *pp = p;
    return RTP_OK;
}

static rtp_status parse_vec3(obj_parser *ps, const char **pp, const char *end, float **arr, size_t *n, size_t *cap)
{
    if (*n >= MAX_ELEMS) return perr(ps, "more than 4294967294 vertices or normals in one file");
    if (!grow((void **)arr, cap, (*n + 1) * 3, sizeof(float))) return nomem(ps);
    float *d = *arr + *n * 3;
    rtp_status st;
    for (int k = 0; k < 3; k++)
        if ((st = parse_coord(ps, pp, end, &d[k]))) return st;
    (*n)++;
    return RTP_OK;
}

static rtp_status parse_buffer(obj_parser *ps, const char *buf, size_t size)
{
    const char *p = buf, *end = buf + size;
    rtp_status st;
    ps->line = 1;
    while (p < end) {
        p = skip_blank(ps, p, end);
        if (p >= end) break;
        char c = *p;
        if (c == '\n') {
            p++;
            ps->line++;
            continue;
        }
        if (c == 'v' && is_blank(p[1])) {
            p += 2;
            if ((st = parse_vec3(ps, &p, end, &ps->pos, &ps->npos, &ps->cap_pos))) return st;
        } else if (c == 'v' && p[1] == 'n' && is_blank(p[2])) {
            p += 3;
            if ((st = parse_vec3(ps, &p, end, &ps->nrm, &ps->nnrm, &ps->cap_nrm))) return st;
        } else if (c == 'f' && is_blank(p[1])) {
            p += 2;
            if ((st = parse_face(ps, &p, end))) return st;
        } else if (c == 'o' && (is_blank(p[1]) || at_eol(p + 1, end))) {
            p = skip_blank(ps, p + 1, end);
            const char *s = p;
            while (!at_eol(p, end)) p++;
            const char *e = p;
            while (e > s && (is_blank(e[-1]) || e[-1] == '\r')) e--;
            if (e == s) {
                if ((st = start_group(ps, ps->default_name, strlen(ps->default_name)))) return st;
            } else if ((st = start_group(ps, s, (size_t)(e - s)))) {
                return st;
            }
        }
        /* Everything else (and whatever follows a `v`'s xyz) is skipped. */
        p = skip_statement(ps, p, end);
    }
    if (ps->max_v > ps->npos) {
        ps->line = ps->max_v_line;
        char msg[160];
        snprintf(msg, sizeof msg, "vertex index %llu out of range (%llu vertices in the file)",
                 (unsigned long long)ps->max_v, (unsigned long long)ps->npos);
        return perr(ps, msg);
    }
    if (ps->max_n > ps->nnrm) {
        ps->line = ps->max_n_line;
        char msg[160];
        snprintf(msg, sizeof msg, "normal index %llu out of range (%llu normals in the file)",
                 (unsigned long long)ps->max_n, (unsigned long long)ps->nnrm);
        return perr(ps, msg);
    }
    return RTP_OK;
}

/* Compacts each group into an obj_mesh (first-use vertex order). */
static rtp_status build_meshes(obj_parser *ps, obj_frame *out)
{
    size_t live = 0;
    for (size_t g = 0; g < ps->ngroups; g++) live += ps->groups[g].end > ps->groups[g].begin;
    out->m = calloc(live ? live : 1, sizeof *out->m);
    if (!out->m) return nomem(ps);
    uint32_t *remap = malloc((ps->npos ? ps->npos : 1) * sizeof *remap);
    uint32_t *used = NULL, *nof = NULL;
    if (!remap) return nomem(ps);
    for (size_t i = 0; i < ps->npos; i++) remap[i] = UINT32_MAX;
    rtp_status st = RTP_OK;
    for (size_t g = 0; g < ps->ngroups && st == RTP_OK; g++) {
        obj_group *gr = &ps->groups[g];
        if (gr->end == gr->begin) continue;
        size_t nc = gr->end - gr->begin;
        if (nc / 3 > UINT32_MAX) {
            st = rtp_fail(ps->err, RTP_ERR_INVALID, "%s: object '%s': more than 4294967295 triangles", ps->path,
                          gr->name);
            break;
        }
        obj_mesh *m = &out->m[out->n++];
        m->name = gr->name;
        gr->name = NULL; /* ownership moves to the mesh */
        m->nt = (uint32_t)(nc / 3);
        m->idx = malloc(nc * sizeof *m->idx);
        /* At most min(nc, npos) distinct vertices. */
        size_t maxv = nc < ps->npos ? nc : ps->npos;
        free(used);
        free(nof);
        used = malloc(maxv * sizeof *used);
        nof = malloc(maxv * sizeof *nof);
        if (!m->idx || !used || !nof) {
            st = nomem(ps);
            break;
        }
        const obj_corner *c = ps->corners + gr->begin;
        uint32_t nv = 0;
        int normals_ok = 1;
        for (size_t i = 0; i < nc; i++) {
            uint32_t v = c[i].v;
            uint32_t l = remap[v];
            if (l == UINT32_MAX) {
                l = remap[v] = nv;
                used[nv] = v;
                nof[nv] = c[i].n;
                nv++;
            }
            if (c[i].n == NO_NORMAL || nof[l] != c[i].n) normals_ok = 0;
            m->idx[i] = l;
        }
        m->nv = nv;
        m->pos = malloc(((size_t)nv * 3 + 1) * sizeof(float));
        if (!m->pos) {
            st = nomem(ps);
        } else {
            for (uint32_t i = 0; i < nv; i++) memcpy(m->pos + (size_t)i * 3, ps->pos + (size_t)used[i] * 3, 12);
            if (normals_ok) {
                m->nrm = malloc(((size_t)nv * 3 + 1) * sizeof(float));
                if (!m->nrm) st = nomem(ps);
                else
                    for (uint32_t i = 0; i < nv; i++) memcpy(m->nrm + (size_t)i * 3, ps->nrm + (size_t)nof[i] * 3, 12);
            }
        }
        for (uint32_t i = 0; i < nv; i++) remap[used[i]] = UINT32_MAX;
    }
    free(remap);
    free(used);
    free(nof);
    return st;
}

static rtp_status read_frame(const char *path, const char *default_name, obj_frame *out, rtp_error *err)
{
    uint8_t *data;
    size_t size;
    rtp_status st = rtp_read_file(path, &data, &size, err);
    if (st) return st;
    obj_parser ps;
    memset(&ps, 0, sizeof ps);
    ps.path = path;
    ps.default_name = default_name;
    ps.err = err;
    st = parse_buffer(&ps, (const char *)data, size);
    free(data);
    if (st == RTP_OK) st = build_meshes(&ps, out);
    parser_free(&ps);
    return st;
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

static int same_topology(const obj_mesh *a, const obj_mesh *b)
{
    return a->nv == b->nv && a->nt == b->nt && memcmp(a->idx, b->idx, (size_t)a->nt * 3 * sizeof(uint32_t)) == 0;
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

static rtp_status add_fixed(rtp_scene *scene, obj_frame *frames, uint32_t count, uint32_t oi, rtp_error *err)
{
    obj_mesh *m0 = &frames[0].m[oi];
    uint64_t floats;
    if (!rtp_mul_ok((uint64_t)m0->nv * 3, count, &floats) || floats > SIZE_MAX / sizeof(float) - 1)
        return rtp_fail(err, RTP_ERR_NOMEM, "object '%s': %u frames of %u vertices do not fit in memory", m0->name,
                        count, m0->nv);
    int normals = 1;
    for (uint32_t f = 0; f < count; f++) normals &= frames[f].m[oi].nrm != NULL;
    float *pos = malloc((size_t)(floats + 1) * sizeof(float));
    float *nrm = normals ? malloc((size_t)(floats + 1) * sizeof(float)) : NULL;
    if (!pos || (normals && !nrm)) {
        free(pos);
        free(nrm);
        return rtp_fail(err, RTP_ERR_NOMEM, "object '%s': out of memory", m0->name);
    }
    size_t per = (size_t)m0->nv * 3;
    for (uint32_t f = 0; f < count; f++) {
        obj_mesh *m = &frames[f].m[oi];
        memcpy(pos + per * f, m->pos, per * sizeof(float));
        if (nrm) memcpy(nrm + per * f, m->nrm, per * sizeof(float));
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

static rtp_status add_changing(rtp_scene *scene, obj_frame *frames, uint32_t count, uint32_t oi, rtp_error *err)
{
    rtp_frame_mesh *fm = calloc(count, sizeof *fm);
    if (!fm) return rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
    rtp_object *o = rtp_scene_add_object(scene, frames[0].m[oi].name);
    if (!o) {
        free(fm);
        return rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
    }
    for (uint32_t f = 0; f < count; f++) {
        move_to_frame_mesh(&frames[f].m[oi], &fm[f]);
        free_mesh(&frames[f].m[oi]);
    }
    o->frames = fm;
    return RTP_OK;
}

/* Concatenates all objects of every frame into one topology-changing
 * object. */
static rtp_status add_merged(rtp_scene *scene, obj_frame *frames, uint32_t count, const char *name, rtp_error *err)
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
            memcpy(fm[f].positions + (size_t)vbase * 3, m->pos, (size_t)m->nv * 3 * sizeof(float));
            for (size_t k = 0; k < (size_t)m->nt * 3; k++) fm[f].indices[tpos++] = m->idx[k] + vbase;
            vbase += m->nv;
        }
        free_frame(&frames[f]);
    }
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

rtp_status rtp_test_obj_reference(const char *const *paths, uint32_t count, const rtp_import_options *opt,
                                  rtp_scene *scene, rtp_error *err)
{
    if (count == 0) return rtp_fail(err, RTP_ERR_USAGE, "no OBJ files");
    double fps = opt && opt->fps != 0 ? opt->fps : 30.0;
    if (!(fps > 0) || !isfinite(fps)) return rtp_fail(err, RTP_ERR_USAGE, "fps must be positive (got %g)", fps);
    if (scene->object_count > 0 && scene->frame_count != count)
        return rtp_fail(err, RTP_ERR_USAGE, "%s: cannot add %u frames to a scene of %u frames", paths[0], count,
                        scene->frame_count);
    char *name = stem_name(paths[0]);
    obj_frame *frames = calloc(count, sizeof *frames);
    if (!name || !frames) {
        free(name);
        free(frames);
        return rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
    }
    rtp_status st = RTP_OK;
    for (uint32_t f = 0; f < count && st == RTP_OK; f++) st = read_frame(paths[f], name, &frames[f], err);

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
            st = add_merged(scene, frames, count, name, err);
        } else {
            for (uint32_t i = 0; i < frames[0].n && st == RTP_OK; i++) {
                int fixed = 1;
                for (uint32_t f = 1; f < count && fixed; f++) fixed = same_topology(&frames[0].m[i], &frames[f].m[i]);
                st = fixed ? add_fixed(scene, frames, count, i, err) : add_changing(scene, frames, count, i, err);
            }
        }
        if (st == RTP_OK && scene->object_count == 0) rtp_scene_warn(scene, "%s: no faces", paths[0]);
    }
    for (uint32_t f = 0; f < count; f++) free_frame(&frames[f]);
    free(frames);
    free(name);
    return st;
}
