/* ply.c - Stanford PLY (ascii, binary_little_endian, binary_big_endian).
 *
 * Header: any elements in any order, with scalar properties of every PLY type
 * (char/uchar/short/ushort/int/uint/float/double and the int8..float64
 * spellings) and list properties with any integer-valued count type.
 * Used: `vertex` (x, y, z required; nx, ny, nz kept when all three exist),
 * `face` (a `vertex_indices` or `vertex_index` list of any size, fans),
 * `tristrips` (a `vertex_indices` list; -1 restarts a strip; alternate
 * triangles flip winding; degenerate stitching triangles are dropped). Every
 * other element and property is skipped exactly, lists included, in all three
 * encodings. Faces with fewer than 3 corners are skipped with one warning.
 *
 * One frame, one object named after the file stem.
 *
 * Hostile input: element counts are checked against the bytes that remain
 * before anything is allocated from them (each element takes at least its
 * fixed-size part in binary, at least one byte per value in ascii); every
 * binary read is range-checked in subtraction form; list sizes come from the
 * file and are checked the same way. Face indices are checked against the
 * header's vertex count, so the vertex and face elements may come in either
 * order.
 *
 * Errors: "path:LINE: ..." for the header and the ascii body (LINE is where
 * the element starts), "path: byte OFFSET: face 17: ..." for binary bodies
 * (OFFSET is where the element starts); elements are numbered from 0.
 */
#include "rtp_import.h"
#include "import_internal.h"
#include "rtp_file.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef enum ply_type { T_NONE, T_I8, T_U8, T_I16, T_U16, T_I32, T_U32, T_F32, T_F64 } ply_type;
static const uint32_t type_size[] = {0, 1, 1, 2, 2, 4, 4, 4, 8};

enum { FMT_ASCII, FMT_LE, FMT_BE };

/* Property roles. */
enum { R_SKIP = -1, R_X = 0, R_Y, R_Z, R_NX, R_NY, R_NZ, R_INDICES };

typedef struct ply_prop {
    char *name;
    int is_list;
    ply_type type;       /* scalar type, or list item type */
    ply_type count_type; /* list count type */
    int role;
} ply_prop;

typedef struct ply_elem {
    char *name;
    uint64_t count;
    uint64_t line; /* header line */
    ply_prop *props;
    uint32_t nprops;
    size_t props_cap;
    uint32_t *names;     /* header parsing only: open-addressed set of property index + 1 */
    size_t names_cap;    /* a power of two, at least twice nprops */
    uint64_t fixed_size; /* binary bytes of scalars and list counts */
    int has_list;
} ply_elem;

typedef struct ply_file {
    const char *path;
    rtp_error *err;
    const uint8_t *data;
    size_t size;
    size_t pos;
    int format;
    uint64_t line; /* ascii body: current line */
    ply_elem *elems;
    uint32_t nelems;
    size_t elems_cap;
} ply_file;

/* Growable output. */
typedef struct ply_out {
    uint64_t vcount_header; /* from the header: bounds face indices */
    uint64_t vcount;
    float *pos, *nrm;
    uint32_t *idx;
    size_t nidx, cap_idx;
    uint64_t short_faces;
} ply_out;

static void free_file(ply_file *pf)
{
    for (uint32_t i = 0; i < pf->nelems; i++) {
        for (uint32_t k = 0; k < pf->elems[i].nprops; k++) free(pf->elems[i].props[k].name);
        free(pf->elems[i].props);
        free(pf->elems[i].names);
        free(pf->elems[i].name);
    }
    free(pf->elems);
}

/* FNV-1a: the duplicate-property check is a hash-set lookup, so a header
 * of n properties parses in O(n), not O(n^2). */
static size_t name_hash(const char *s)
{
    uint64_t h = 1469598103934665603ull;
    for (; *s; s++) h = (h ^ (unsigned char)*s) * 1099511628211ull;
    return (size_t)h;
}

/* Returns 1 when el already has a property called name. */
static int has_prop(const ply_elem *el, const char *name)
{
    if (!el->names_cap) return 0;
    for (size_t i = name_hash(name) & (el->names_cap - 1);; i = (i + 1) & (el->names_cap - 1)) {
        uint32_t k = el->names[i];
        if (!k) return 0;
        if (strcmp(el->props[k - 1].name, name) == 0) return 1;
    }
}

/* Adds property index k (already in el->props) to the set; 0 = no memory. */
static int add_prop_name(ply_elem *el, uint32_t k)
{
    if ((size_t)(el->nprops + 1) * 2 > el->names_cap) {
        size_t cap = el->names_cap ? el->names_cap * 2 : 16;
        uint32_t *t = calloc(cap, sizeof *t);
        if (!t) return 0;
        for (size_t i = 0; i < el->names_cap; i++) {
            uint32_t v = el->names[i];
            if (!v) continue;
            size_t j = name_hash(el->props[v - 1].name) & (cap - 1);
            while (t[j]) j = (j + 1) & (cap - 1);
            t[j] = v;
        }
        free(el->names);
        el->names = t;
        el->names_cap = cap;
    }
    size_t j = name_hash(el->props[k].name) & (el->names_cap - 1);
    while (el->names[j]) j = (j + 1) & (el->names_cap - 1);
    el->names[j] = k + 1;
    return 1;
}

static char *dup_n(const char *s, size_t n)
{
    char *d = malloc(n + 1);
    if (!d) return NULL;
    memcpy(d, s, n);
    d[n] = 0;
    return d;
}

/* ---- header ------------------------------------------------------------- */

static ply_type parse_type(const char *s)
{
    static const struct {
        const char *name;
        ply_type t;
    } names[] = {
        {"char", T_I8},    {"int8", T_I8},     {"uchar", T_U8},    {"uint8", T_U8},     {"short", T_I16},
        {"int16", T_I16},  {"ushort", T_U16},  {"uint16", T_U16},  {"int", T_I32},      {"int32", T_I32},
        {"uint", T_U32},   {"uint32", T_U32},  {"float", T_F32},   {"float32", T_F32},  {"double", T_F64},
        {"float64", T_F64},
    };
    for (size_t i = 0; i < sizeof names / sizeof names[0]; i++)
        if (strcmp(s, names[i].name) == 0) return names[i].t;
    return T_NONE;
}

#define MAX_TOKENS 8
#define MAX_TOKEN 256

static rtp_status herr(ply_file *pf, uint64_t line, const char *what, const char *arg)
{
    return rtp_fail(pf->err, RTP_ERR_INVALID, "%s:%llu: %s%s%s%s", pf->path, (unsigned long long)line, what,
                    arg ? " '" : "", arg ? arg : "", arg ? "'" : "");
}

static rtp_status nomem(ply_file *pf) { return rtp_fail(pf->err, RTP_ERR_NOMEM, "%s: out of memory", pf->path); }

static rtp_status parse_header(ply_file *pf)
{
    size_t p = 0;
    uint64_t line = 0;
    int have_format = 0;
    char tok[MAX_TOKENS][MAX_TOKEN];
    for (;;) {
        line++;
        size_t s = p;
        while (p < pf->size && pf->data[p] != '\n') p++;
        if (p >= pf->size) return herr(pf, line, line == 1 ? "not a PLY file (no header)" : "header has no end_header", NULL);
        size_t e = p;
        p++; /* past '\n': the body starts here after end_header */
        if (e > s && pf->data[e - 1] == '\r') e--;
        /* Tokenise. */
        int nt = 0;
        size_t i = s;
        for (;;) {
            while (i < e && (pf->data[i] == ' ' || pf->data[i] == '\t')) i++;
            if (i >= e) break;
            size_t b = i;
            while (i < e && pf->data[i] != ' ' && pf->data[i] != '\t') i++;
            if (nt == MAX_TOKENS) break;
            size_t len = i - b;
            if (len >= MAX_TOKEN) return herr(pf, line, "header token too long", NULL);
            for (size_t k = 0; k < len; k++)
                if (pf->data[b + k] == 0) return herr(pf, line, "NUL byte in header", NULL);
            memcpy(tok[nt], pf->data + b, len);
            tok[nt][len] = 0;
            nt++;
        }
        if (line == 1) {
            if (nt != 1 || strcmp(tok[0], "ply") != 0) return herr(pf, line, "not a PLY file (first line is not 'ply')", NULL);
            continue;
        }
        if (nt == 0) continue;
        if (strcmp(tok[0], "comment") == 0 || strcmp(tok[0], "obj_info") == 0) continue;
        if (strcmp(tok[0], "format") == 0) {
            if (nt < 3) return herr(pf, line, "malformed format line", NULL);
            if (strcmp(tok[1], "ascii") == 0) pf->format = FMT_ASCII;
            else if (strcmp(tok[1], "binary_little_endian") == 0) pf->format = FMT_LE;
            else if (strcmp(tok[1], "binary_big_endian") == 0) pf->format = FMT_BE;
            else return herr(pf, line, "unknown format", tok[1]);
            if (strncmp(tok[2], "1.", 2) != 0 && strcmp(tok[2], "1") != 0)
                return rtp_fail(pf->err, RTP_ERR_UNSUPPORTED, "%s:%llu: unsupported PLY version '%s'", pf->path,
                                (unsigned long long)line, tok[2]);
            have_format = 1;
            continue;
        }
        if (strcmp(tok[0], "element") == 0) {
            if (nt != 3) return herr(pf, line, "malformed element line", NULL);
            uint64_t count = 0;
            const char *c = tok[2];
            if (!*c) return herr(pf, line, "malformed element count", tok[2]);
            for (; *c; c++) {
                if (*c < '0' || *c > '9') return herr(pf, line, "malformed element count", tok[2]);
                if (count > (UINT64_MAX - 9) / 10) return herr(pf, line, "element count overflows", tok[2]);
                count = count * 10 + (uint64_t)(*c - '0');
            }
            if (pf->nelems == UINT32_MAX) return herr(pf, line, "too many elements", NULL);
            if (!rtp_grow((void **)&pf->elems, &pf->elems_cap, (size_t)pf->nelems + 1, sizeof *pf->elems, 8))
                return nomem(pf);
            ply_elem *el = &pf->elems[pf->nelems];
            memset(el, 0, sizeof *el);
            el->name = dup_n(tok[1], strlen(tok[1]));
            if (!el->name) return nomem(pf);
            pf->nelems++;
            el->count = count;
            el->line = line;
            continue;
        }
        if (strcmp(tok[0], "property") == 0) {
            if (pf->nelems == 0) return herr(pf, line, "property before any element", NULL);
            ply_elem *el = &pf->elems[pf->nelems - 1];
            ply_prop pr;
            memset(&pr, 0, sizeof pr);
            pr.role = R_SKIP;
            const char *name;
            if (nt >= 2 && strcmp(tok[1], "list") == 0) {
                if (nt != 5) return herr(pf, line, "malformed list property line", NULL);
                pr.is_list = 1;
                pr.count_type = parse_type(tok[2]);
                pr.type = parse_type(tok[3]);
                if (pr.count_type == T_NONE) return herr(pf, line, "unknown property type", tok[2]);
                if (pr.type == T_NONE) return herr(pf, line, "unknown property type", tok[3]);
                if (pr.count_type == T_F32 || pr.count_type == T_F64)
                    return herr(pf, line, "list count type must be an integer type, not", tok[2]);
                name = tok[4];
            } else {
                if (nt != 3) return herr(pf, line, "malformed property line", NULL);
                pr.type = parse_type(tok[1]);
                if (pr.type == T_NONE) return herr(pf, line, "unknown property type", tok[1]);
                name = tok[2];
            }
            if (has_prop(el, name)) return herr(pf, line, "duplicate property", name);
            if (el->nprops == UINT32_MAX - 1) return herr(pf, line, "too many properties", NULL);
            pr.name = dup_n(name, strlen(name));
            if (!pr.name) return nomem(pf);
            if (!rtp_grow((void **)&el->props, &el->props_cap, (size_t)el->nprops + 1, sizeof *el->props, 8)) {
                free(pr.name);
                return nomem(pf);
            }
            el->props[el->nprops] = pr;
            if (!add_prop_name(el, el->nprops)) {
                free(pr.name);
                return nomem(pf);
            }
            el->nprops++;
            el->fixed_size += type_size[pr.is_list ? pr.count_type : pr.type];
            el->has_list |= pr.is_list;
            continue;
        }
        if (strcmp(tok[0], "end_header") == 0) {
            if (!have_format) return herr(pf, line, "end_header before any format line", NULL);
            pf->pos = p;
            pf->line = line + 1;
            return RTP_OK;
        }
        return herr(pf, line, "unknown header keyword", tok[0]);
    }
}

/* Assigns property roles; checks that the elements we use are usable. */
static rtp_status assign_roles(ply_file *pf, ply_elem **vertex)
{
    *vertex = NULL;
    for (uint32_t i = 0; i < pf->nelems; i++) {
        ply_elem *el = &pf->elems[i];
        if (strcmp(el->name, "vertex") == 0) {
            if (*vertex) return herr(pf, el->line, "second vertex element", NULL);
            *vertex = el;
            static const char *names[6] = {"x", "y", "z", "nx", "ny", "nz"};
            int seen[6] = {0};
            for (uint32_t k = 0; k < el->nprops; k++)
                for (int r = 0; r < 6; r++)
                    if (strcmp(el->props[k].name, names[r]) == 0) {
                        if (el->props[k].is_list) return herr(pf, el->line, "vertex property is a list:", names[r]);
                        el->props[k].role = r;
                        seen[r] = 1;
                    }
            if (!seen[0] || !seen[1] || !seen[2]) return herr(pf, el->line, "vertex element lacks x, y or z", NULL);
            if (!(seen[3] && seen[4] && seen[5]))
                for (uint32_t k = 0; k < el->nprops; k++)
                    if (el->props[k].role >= R_NX) el->props[k].role = R_SKIP;
            if (el->count > UINT32_MAX) return herr(pf, el->line, "more than 4294967295 vertices", NULL);
        } else if (strcmp(el->name, "face") == 0 || strcmp(el->name, "tristrips") == 0) {
            int face = el->name[0] == 'f';
            int found = 0;
            for (uint32_t k = 0; k < el->nprops && !found; k++) {
                ply_prop *pr = &el->props[k];
                if (strcmp(pr->name, "vertex_indices") == 0 || (face && strcmp(pr->name, "vertex_index") == 0)) {
                    if (!pr->is_list) return herr(pf, el->line, "vertex index property is not a list in element", el->name);
                    if (pr->type == T_F32 || pr->type == T_F64)
                        return herr(pf, el->line, "vertex indices must have an integer type in element", el->name);
                    pr->role = R_INDICES;
                    found = 1;
                }
            }
            if (!found && el->count > 0)
                return herr(pf, el->line, "element has no vertex_indices list:", el->name);
        }
    }
    if (!*vertex) return rtp_fail(pf->err, RTP_ERR_INVALID, "%s: no vertex element", pf->path);
    return RTP_OK;
}

/* ---- body values -------------------------------------------------------- */

static inline uint64_t load_bits(const uint8_t *b, uint32_t n, int be)
{
    uint64_t u = 0;
    if (be)
        for (uint32_t i = 0; i < n; i++) u = (u << 8) | b[i];
    else
        for (uint32_t i = 0; i < n; i++) u |= (uint64_t)b[i] << (8 * i);
    return u;
}

static inline double bits_to_value(uint64_t u, ply_type t)
{
    switch (t) {
    case T_I8: return (double)(int8_t)(uint8_t)u;
    case T_U8: return (double)(uint8_t)u;
    case T_I16: return (double)(int16_t)(uint16_t)u;
    case T_U16: return (double)(uint16_t)u;
    case T_I32: return (double)(int32_t)(uint32_t)u;
    case T_U32: return (double)(uint32_t)u;
    case T_F32: {
        uint32_t w = (uint32_t)u;
        float f;
        memcpy(&f, &w, 4);
        return (double)f;
    }
    case T_F64: {
        double d;
        memcpy(&d, &u, 8);
        return d;
    }
    default: return 0;
    }
}

static void skip_ascii_space(ply_file *pf)
{
    const char *d = (const char *)pf->data;
    size_t p = pf->pos;
    while (p < pf->size && (d[p] == ' ' || d[p] == '\t' || d[p] == '\r' || d[p] == '\n')) {
        if (d[p] == '\n') pf->line++;
        p++;
    }
    pf->pos = p;
}

/* Reads one value. Returns 0 at the end of the data (binary) or on a missing
 * or malformed token (ascii); *bad tells which for ascii. */
static int read_value(ply_file *pf, ply_type t, double *out, int *malformed)
{
    *malformed = 0;
    if (pf->format != FMT_ASCII) {
        uint32_t n = type_size[t];
        if (pf->pos > pf->size || n > pf->size - pf->pos) return 0;
        *out = bits_to_value(load_bits(pf->data + pf->pos, n, pf->format == FMT_BE), t);
        pf->pos += n;
        return 1;
    }
    skip_ascii_space(pf);
    const char *d = (const char *)pf->data;
    size_t p = pf->pos;
    if (p >= pf->size) return 0;
    char c = d[p];
    if (!((c >= '0' && c <= '9') || c == '-' || c == '+' || c == '.' || c == 'n' || c == 'N' || c == 'i' || c == 'I')) {
        *malformed = 1;
        return 0;
    }
    /* The buffer has a NUL after its end, so strtod stops in bounds. */
    char *e;
    double v = strtod(d + p, &e);
    size_t q = (size_t)(e - d);
    if (e == d + p || q > pf->size ||
        (q < pf->size && d[q] != ' ' && d[q] != '\t' && d[q] != '\r' && d[q] != '\n')) {
        *malformed = 1;
        return 0;
    }
    if (t != T_F32 && t != T_F64 && v != floor(v)) {
        *malformed = 1;
        return 0;
    }
    pf->pos = q;
    *out = v;
    return 1;
}

/* Error helpers naming the element. */
static rtp_status berr(ply_file *pf, size_t start, uint64_t start_line, const char *el, uint64_t i, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 6, 7)))
#endif
    ;

static rtp_status berr(ply_file *pf, size_t start, uint64_t start_line, const char *el, uint64_t i, const char *fmt, ...)
{
    char detail[512];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(detail, sizeof detail, fmt, ap);
    va_end(ap);
    if (pf->format == FMT_ASCII)
        return rtp_fail(pf->err, RTP_ERR_INVALID, "%s:%llu: %s %llu: %s", pf->path, (unsigned long long)start_line, el,
                        (unsigned long long)i, detail);
    return rtp_fail(pf->err, RTP_ERR_INVALID, "%s: byte %llu: %s %llu: %s", pf->path, (unsigned long long)start, el,
                    (unsigned long long)i, detail);
}

static rtp_status value_err(ply_file *pf, size_t start, uint64_t line, const ply_elem *el, uint64_t i,
                            const ply_prop *pr, int malformed)
{
    if (malformed)
        return berr(pf, start, line, el->name, i, "property '%s': malformed number", pr->name);
    return berr(pf, start, line, el->name, i, "property '%s': file truncated (%llu bytes)", pr->name,
                (unsigned long long)pf->size);
}

static rtp_status push_tri(ply_file *pf, ply_out *out, uint32_t a, uint32_t b, uint32_t c)
{
    if (out->nidx + 3 > out->cap_idx) {
        size_t cap = out->cap_idx ? out->cap_idx * 2 : 3 * 4096;
        if (cap / 3 > UINT32_MAX) cap = (size_t)UINT32_MAX * 3;
        if (out->nidx + 3 > cap)
            return rtp_fail(pf->err, RTP_ERR_INVALID, "%s: more than 4294967295 triangles", pf->path);
        uint32_t *g = realloc(out->idx, cap * sizeof *g);
        if (!g) return nomem(pf);
        out->idx = g;
        out->cap_idx = cap;
    }
    out->idx[out->nidx++] = a;
    out->idx[out->nidx++] = b;
    out->idx[out->nidx++] = c;
    return RTP_OK;
}

/* Checks that `count` elements of at least `min_bytes` each can fit in what
 * is left of the body. */
static rtp_status check_count(ply_file *pf, const ply_elem *el)
{
    uint64_t left = pf->pos <= pf->size ? pf->size - pf->pos : 0;
    uint64_t per = pf->format == FMT_ASCII ? el->nprops : el->fixed_size;
    uint64_t need;
    if (per == 0) return RTP_OK;
    if (!rtp_mul_ok(el->count, per, &need) || need > left)
        return rtp_fail(pf->err, RTP_ERR_INVALID,
                        "%s:%llu: element '%s' count %llu does not fit in the %llu bytes left in the file", pf->path,
                        (unsigned long long)el->line, el->name, (unsigned long long)el->count,
                        (unsigned long long)left);
    return RTP_OK;
}

/* ---- binary fast paths --------------------------------------------------
 * The layouts nearly every binary file has, read in bulk on every thread:
 * all-scalar vertices with float32 coordinates (and normals), and faces that
 * are a uchar-counted int/uint list alone. Each returns how many elements it
 * read, stopping at the first it cannot take as is (a face that is not a
 * triangle, an index out of range, a non-finite coordinate): the general
 * loop reads on from there, so warnings and error messages are its own. */

/* Elements per block: a block is copied and checked in one pass, and
 * scanned again only to find the first element it cannot take. One thread:
 * with the output prefaulted (rtp_prefault) the copies are bound by memory,
 * a few ms for the 1M grid; a second thread saved about half of that on an
 * idle machine and cost a scheduler time slice (3x slower, measured) when
 * another process held its core, as it often does on these shared
 * machines. */
#define PLY_BLOCK 65536

static inline uint32_t load32(const uint8_t *b, int be)
{
    uint32_t u;
    memcpy(&u, b, 4);
    return be ? __builtin_bswap32(u) : u;
}

static inline int finite_bits(uint32_t u) { return (u & 0x7f800000u) != 0x7f800000u; }

static uint64_t fast_vertices(ply_file *pf, const ply_elem *el, ply_out *out)
{
    if (el->has_list) return 0;
    int64_t off[6] = {-1, -1, -1, -1, -1, -1};
    uint64_t o = 0;
    for (uint32_t k = 0; k < el->nprops; k++) {
        const ply_prop *pr = &el->props[k];
        if (pr->role >= R_X && pr->role <= R_NZ) {
            if (pr->type != T_F32) return 0;
            off[pr->role] = (int64_t)o;
        }
        o += type_size[pr->type];
    }
    const int has_n = out->nrm != NULL;
    const size_t stride = (size_t)el->fixed_size, n = (size_t)el->count; /* in range: check_count */
    const int be = pf->format == FMT_BE;
    const uint8_t *base = pf->data + pf->pos;
    uint64_t first_bad = n;
    const size_t blocks = (n + PLY_BLOCK - 1) / PLY_BLOCK;
    for (size_t b = 0; b < blocks && first_bad == n; b++) {
        const size_t lo = b * PLY_BLOCK, hi = lo + PLY_BLOCK < n ? lo + PLY_BLOCK : n;
        uint32_t *dp = (uint32_t *)out->pos + lo * 3, *dn = has_n ? (uint32_t *)out->nrm + lo * 3 : NULL;
        if (!be && stride == 12 && off[0] == 0 && off[1] == 4 && off[2] == 8) {
            /* xyz and nothing else: copied and checked in one pass */
            const uint8_t *src = base + lo * 12;
            uint32_t all = 0;
            for (size_t k = 0; k < (hi - lo) * 3; k++) {
                uint32_t u;
                memcpy(&u, src + 4 * k, 4);
                dp[k] = u;
                all |= (uint32_t)!finite_bits(u);
            }
            if (all)
                for (size_t k = 0; k < (hi - lo) * 3; k++)
                    if (!finite_bits(dp[k])) {
                        first_bad = lo + k / 3;
                        break;
                    }
            continue;
        }
        for (size_t i = lo; i < hi; i++) {
            const uint8_t *r = base + i * stride;
            uint32_t x = load32(r + off[0], be), y = load32(r + off[1], be), z = load32(r + off[2], be);
            if (!(finite_bits(x) & finite_bits(y) & finite_bits(z))) {
                first_bad = i;
                break;
            }
            dp[0] = x, dp[1] = y, dp[2] = z, dp += 3;
            if (dn) {
                x = load32(r + off[3], be), y = load32(r + off[4], be), z = load32(r + off[5], be);
                if (!(finite_bits(x) & finite_bits(y) & finite_bits(z))) {
                    first_bad = i;
                    break;
                }
                dn[0] = x, dn[1] = y, dn[2] = z, dn += 3;
            }
        }
    }
    pf->pos += first_bad * stride;
    return first_bad;
}

static uint64_t fast_faces(ply_file *pf, const ply_elem *el, ply_out *out)
{
    const ply_prop *pr = &el->props[0];
    if (el->nprops != 1 || pr->role != R_INDICES || pr->count_type != T_U8 || (pr->type != T_I32 && pr->type != T_U32))
        return 0;
    /* Triangles only: 13 bytes each, so face i starts at 13 i. */
    const uint64_t n = el->count, left = pf->size - pf->pos;
    if (n == 0 || n > left / 13 || n > (uint64_t)UINT32_MAX - out->nidx / 3) return 0;
    const size_t need = out->nidx + (size_t)n * 3;
    if (out->cap_idx < need) {
        uint32_t *g = realloc(out->idx, need * sizeof *g);
        if (!g) return 0; /* the general loop reports it */
        out->idx = g;
        out->cap_idx = need;
    }
    rtp_prefault(out->idx + out->nidx, (size_t)n * 3 * sizeof *out->idx);
    const int be = pf->format == FMT_BE;
    /* int32 indices: a negative one reads as 2^31 or more */
    uint64_t vmax = out->vcount_header;
    if (pr->type == T_I32 && vmax > ((uint64_t)1 << 31)) vmax = (uint64_t)1 << 31;
    const uint8_t *base = pf->data + pf->pos;
    uint32_t *idx = out->idx + out->nidx;
    uint64_t first_bad = n;
    const size_t blocks = ((size_t)n + PLY_BLOCK - 1) / PLY_BLOCK;
    for (size_t b = 0; b < blocks && first_bad == n; b++) {
        const size_t lo = b * PLY_BLOCK, hi = lo + PLY_BLOCK < (size_t)n ? lo + PLY_BLOCK : (size_t)n;
        for (size_t i = lo; i < hi; i++) {
            const uint8_t *r = base + i * 13;
            const uint32_t a = load32(r + 1, be), c = load32(r + 5, be), d = load32(r + 9, be);
            if (r[0] != 3 || a >= vmax || c >= vmax || d >= vmax) {
                first_bad = i;
                break;
            }
            idx[i * 3] = a, idx[i * 3 + 1] = c, idx[i * 3 + 2] = d;
        }
    }
    out->nidx += (size_t)first_bad * 3;
    pf->pos += (size_t)first_bad * 13;
    return first_bad;
}

static rtp_status read_element(ply_file *pf, ply_elem *el, ply_out *out)
{
    rtp_status st = check_count(pf, el);
    if (st) return st;
    if (el->nprops == 0) return RTP_OK;
    const int is_vertex = strcmp(el->name, "vertex") == 0;
    const int is_face = strcmp(el->name, "face") == 0;
    const int is_strip = strcmp(el->name, "tristrips") == 0;
    const int used = is_vertex || is_face || is_strip;

    /* Unused all-scalar elements in binary: one range check, one jump. */
    if (!used && !el->has_list && pf->format != FMT_ASCII) {
        uint64_t bytes;
        if (!rtp_mul_ok(el->count, el->fixed_size, &bytes) || !rtp_range_ok(pf->pos, bytes, pf->size))
            return berr(pf, pf->pos, 0, el->name, 0, "file truncated (%llu bytes)", (unsigned long long)pf->size);
        pf->pos += (size_t)bytes;
        return RTP_OK;
    }
    if (is_vertex) {
        out->vcount = el->count;
        size_t n = (size_t)el->count * 3 + 1;
        out->pos = malloc(n * sizeof(float));
        if (!out->pos) return nomem(pf);
        int has_n = 0;
        for (uint32_t k = 0; k < el->nprops; k++) has_n |= el->props[k].role == R_NX;
        if (has_n && !(out->nrm = malloc(n * sizeof(float)))) return nomem(pf);
        /* every vertex is written (or the file refused) */
        rtp_prefault(out->pos, n * sizeof(float));
        if (has_n) rtp_prefault(out->nrm, n * sizeof(float));
    }
    uint64_t done = 0;
    if (pf->format != FMT_ASCII && is_vertex) done = fast_vertices(pf, el, out);
    if (pf->format != FMT_ASCII && is_face) done = fast_faces(pf, el, out);
    for (uint64_t i = done; i < el->count; i++) {
        if (pf->format == FMT_ASCII) skip_ascii_space(pf); /* so start_line is the element's own line */
        size_t start = pf->pos;
        uint64_t start_line = pf->line;
        for (uint32_t k = 0; k < el->nprops; k++) {
            const ply_prop *pr = &el->props[k];
            double v;
            int bad;
            if (!pr->is_list) {
                if (!read_value(pf, pr->type, &v, &bad)) return value_err(pf, start, start_line, el, i, pr, bad);
                if (pr->role >= R_X && pr->role <= R_Z) {
                    float f = (float)v;
                    if (!isfinite(f))
                        return berr(pf, start, start_line, el->name, i, "property '%s': non-finite coordinate",
                                    pr->name);
                    out->pos[i * 3 + (size_t)pr->role] = f;
                } else if (pr->role >= R_NX && pr->role <= R_NZ) {
                    float f = (float)v;
                    if (!isfinite(f))
                        return berr(pf, start, start_line, el->name, i, "property '%s': non-finite normal", pr->name);
                    out->nrm[i * 3 + (size_t)(pr->role - R_NX)] = f;
                }
                continue;
            }
            if (!read_value(pf, pr->count_type, &v, &bad)) return value_err(pf, start, start_line, el, i, pr, bad);
            if (!(v >= 0 && v <= 4294967295.0))
                return berr(pf, start, start_line, el->name, i, "property '%s': list size %.0f out of range", pr->name, v);
            uint64_t n = (uint64_t)v; /* integral (checked by read_value) */
            if (pr->role != R_INDICES) {
                if (pf->format != FMT_ASCII) {
                    uint64_t bytes = n * type_size[pr->type];
                    if (!rtp_range_ok(pf->pos, bytes, pf->size))
                        return berr(pf, start, start_line, el->name, i,
                                    "property '%s': list of %llu items runs past the end of the file", pr->name,
                                    (unsigned long long)n);
                    pf->pos += (size_t)bytes;
                } else {
                    for (uint64_t j = 0; j < n; j++)
                        if (!read_value(pf, pr->type, &v, &bad))
                            return value_err(pf, start, start_line, el, i, pr, bad);
                }
                continue;
            }
            /* Vertex indices. */
            if (pf->format != FMT_ASCII && !rtp_range_ok(pf->pos, n * type_size[pr->type], pf->size))
                return berr(pf, start, start_line, el->name, i,
                            "list of %llu indices runs past the end of the file", (unsigned long long)n);
            if (is_face && n < 3) out->short_faces++;
            uint32_t first = 0, prev = 0, a = 0, b = 0;
            uint64_t in_strip = 0;
            for (uint64_t j = 0; j < n; j++) {
                if (!read_value(pf, pr->type, &v, &bad)) return value_err(pf, start, start_line, el, i, pr, bad);
                if (is_strip && v == -1) {
                    in_strip = 0;
                    continue;
                }
                if (!(v >= 0 && v < (double)out->vcount_header))
                    return berr(pf, start, start_line, el->name, i, "index %.0f out of range (%llu vertices)", v,
                                (unsigned long long)out->vcount_header);
                uint32_t x = (uint32_t)v;
                if (is_face) {
                    if (j == 0) first = x;
                    else if (j >= 2 && (st = push_tri(pf, out, first, prev, x))) return st;
                    prev = x;
                } else {
                    if (in_strip >= 2 && a != b && b != x && a != x) {
                        if (in_strip % 2 == 0) st = push_tri(pf, out, a, b, x);
                        else st = push_tri(pf, out, b, a, x);
                        if (st) return st;
                    }
                    a = b;
                    b = x;
                    in_strip++;
                }
            }
        }
    }
    return RTP_OK;
}

static char *stem_of(const char *path)
{
    const char *slash = strrchr(path, '/');
    const char *b = slash ? slash + 1 : path;
    const char *dot = strrchr(b, '.');
    size_t len = dot && dot > b ? (size_t)(dot - b) : strlen(b);
    if (len == 0) return dup_n("object", 6);
    return dup_n(b, len);
}

rtp_status rtp_import_ply(const char *path, const rtp_import_options *opt, rtp_scene *scene, rtp_error *err)
{
    double fps;
    rtp_file_map map;
    rtp_status st = rtp_import_begin_single_frame(path, opt, scene, &fps, &map, err);
    if (st) return st;
    ply_file pf;
    memset(&pf, 0, sizeof pf);
    pf.path = path;
    pf.err = err;
    pf.data = map.data;
    pf.size = map.size;
    ply_out out;
    memset(&out, 0, sizeof out);
    ply_elem *vertex = NULL;
    st = parse_header(&pf);
    if (st == RTP_OK) st = assign_roles(&pf, &vertex);
    if (st == RTP_OK) {
        out.vcount_header = vertex->count;
        for (uint32_t i = 0; i < pf.nelems && st == RTP_OK; i++) st = read_element(&pf, &pf.elems[i], &out);
    }
    char *name = NULL;
    if (st == RTP_OK && !(name = stem_of(path))) st = nomem(&pf);
    rtp_object *o = NULL;
    if (st == RTP_OK && !(o = rtp_scene_add_object(scene, name))) st = nomem(&pf);
    if (st == RTP_OK) {
        scene->frame_count = 1;
        scene->seconds_per_frame = 1.0 / fps;
        o->vertex_count = (uint32_t)out.vcount;
        o->triangle_count = (uint32_t)(out.nidx / 3);
        o->positions = out.pos;
        o->normals = out.nrm;
        o->indices = out.idx;
        if (!o->indices) o->indices = malloc(sizeof(uint32_t));
        out.pos = out.nrm = NULL;
        out.idx = NULL;
        if (!o->indices) st = nomem(&pf);
        if (out.short_faces)
            rtp_scene_warn(scene, "%s: %llu faces with fewer than 3 vertices skipped", path,
                           (unsigned long long)out.short_faces);
        if (st == RTP_OK && o->triangle_count == 0) rtp_scene_warn(scene, "%s: no triangles", path);
    }
    free(name);
    free(out.pos);
    free(out.nrm);
    free(out.idx);
    free_file(&pf);
    rtp_unmap_file(&map);
    return st;
}
