/* jsmesh.c - JavaScript mesh modules of the npm "bunny" shape:
 *
 *     exports.positions=[[1.301895,0.122622,2.550061],...]
 *     exports.cells=[[a,b,c],...]
 *
 * This is not a JavaScript interpreter: it accepts exactly that shape (see
 * rtp_jsmesh.h) and refuses everything else with "path:LINE: what", so a
 * module that computes its data, or exports something else, fails cleanly
 * instead of being half-understood.
 *
 * The same data as one object is accepted too, as a .json file or assigned
 * to module.exports (import.c sends both .js and .json here):
 *
 *     {"positions": [[...], ...], "cells": [[...], ...]}
 *     module.exports = {positions: [...], cells: [...]};
 *
 * Grammar (whitespace, // and block comments allowed between any tokens; a
 * UTF-8 byte order mark at the start is skipped):
 *     file       := statement statement | "module" "." "exports" "=" object [";"] | object
 *     statement  := ["module" "."] "exports" "." ("positions" | "cells") "=" array [";"]
 *     object     := "{" key ":" array "," key ":" array "}"    (each key once, either order;
 *                   key is "positions" or "cells" double-quoted, or bare after module.exports =)
 *     positions  := "[" [ "[" num "," num "," num "]" { "," ... } ] "]"
 *     cells      := "[" [ "[" int "," int "," int { "," int } "]" { "," ... } ] "]"
 * num is JSON's number syntax (-?(0|[1-9][0-9]*)(.[0-9]+)?([eE][+-]?[0-9]+)?);
 * int is a plain decimal integer without a leading zero ("012" would be an
 * octal literal in sloppy-mode JavaScript, so it is refused, not guessed).
 * Trailing commas are refused too: the files this reader is for have none.
 *
 * Hostile input: every read is bounded by the buffer's end; counts are
 * limited to uint32 (with UINT32_MAX never used as a vertex index) and every
 * array grows with overflow-checked sizes, so nothing is sized from a number
 * in the file. Each cell index is checked against the position count: at once
 * when the positions came first, otherwise at the end, reporting the line of
 * the first cell in file order that is out of range (found from the running
 * maxima recorded while parsing, see idx_record).
 */
#include "rtp_jsmesh.h"
#include "import_internal.h"
#include "rtp_file.h"

#include <locale.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MAX_VERTICES (UINT32_MAX - 1u)
#define MAX_NUMBER_LEN 64

typedef struct js_parser {
    const char *path;
    rtp_error *err;
    const char *p, *end;
    uint64_t line;
    char dec_point;
} js_parser;

/* A new running maximum of the cell indices, seen on `line`. */
typedef struct idx_record {
    uint32_t value;
    uint64_t line;
    uint64_t cell;
} idx_record;

typedef struct js_mesh {
    float *pos;
    size_t npos, cap_pos;   /* floats */
    uint32_t *idx;
    size_t nidx, cap_idx;   /* corners, 3 per triangle */
    uint32_t *corners;      /* the cell being read */
    size_t ncorners, cap_corners;
    idx_record *rec;
    size_t nrec, cap_rec;
    int have_positions, have_cells;
    int object_form; /* the arrays came as members of an object */
} js_mesh;

static int grow(void **p, size_t *cap, size_t need, size_t elem) { return rtp_grow(p, cap, need, elem, 256); }

static rtp_status perr(js_parser *ps, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;
static rtp_status perr(js_parser *ps, const char *fmt, ...)
{
    char msg[512];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    return rtp_fail(ps->err, RTP_ERR_INVALID, "%s:%llu: %s", ps->path, (unsigned long long)ps->line, msg);
}

static rtp_status nomem(js_parser *ps) { return rtp_fail(ps->err, RTP_ERR_NOMEM, "%s: out of memory", ps->path); }

/* What the parser found instead of what it wanted, for messages. */
static const char *show_here(const js_parser *ps, char buf[16])
{
    if (ps->p >= ps->end) return "end of file";
    unsigned char c = (unsigned char)*ps->p;
    if (c > ' ' && c < 0x7f) snprintf(buf, 16, "'%c'", c);
    else snprintf(buf, 16, "byte 0x%02x", c);
    return buf;
}

static rtp_status skip_space(js_parser *ps)
{
    while (ps->p < ps->end) {
        char c = *ps->p;
        if (c == '\n') {
            ps->line++;
            ps->p++;
        } else if (c == ' ' || c == '\t' || c == '\r') {
            ps->p++;
        } else if (c == '/' && ps->end - ps->p >= 2 && ps->p[1] == '/') {
            while (ps->p < ps->end && *ps->p != '\n') ps->p++;
        } else if (c == '/' && ps->end - ps->p >= 2 && ps->p[1] == '*') {
            uint64_t opened = ps->line;
            ps->p += 2;
            for (;;) {
                if (ps->p >= ps->end)
                    return perr(ps, "unterminated comment (opened on line %llu)", (unsigned long long)opened);
                if (*ps->p == '\n') ps->line++;
                if (*ps->p == '*' && ps->end - ps->p >= 2 && ps->p[1] == '/') {
                    ps->p += 2;
                    break;
                }
                ps->p++;
            }
        } else {
            break;
        }
    }
    return RTP_OK;
}

/* Skips space, then consumes `c` or fails naming `what`. */
static rtp_status expect_char(js_parser *ps, char c, const char *what)
{
    rtp_status st = skip_space(ps);
    if (st) return st;
    if (ps->p < ps->end && *ps->p == c) {
        ps->p++;
        return RTP_OK;
    }
    char b[16];
    return perr(ps, "expected '%c' %s, found %s", c, what, show_here(ps, b));
}

/* Skips space; 1 and consumes it when the next character is c. */
static int accept_char(js_parser *ps, char c, rtp_status *st)
{
    *st = skip_space(ps);
    if (*st == RTP_OK && ps->p < ps->end && *ps->p == c) {
        ps->p++;
        return 1;
    }
    return 0;
}

static int is_ident_start(char c) { return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || c == '_' || c == '$'; }
static int is_digit(char c) { return c >= '0' && c <= '9'; }

/* Reads an identifier into buf (truncated for messages; len is the full length). */
static rtp_status read_ident(js_parser *ps, char buf[32], size_t *len, const char *what)
{
    rtp_status st = skip_space(ps);
    if (st) return st;
    if (ps->p >= ps->end || !is_ident_start(*ps->p)) {
        char b[16];
        return perr(ps, "expected %s, found %s", what, show_here(ps, b));
    }
    const char *s = ps->p;
    while (ps->p < ps->end && (is_ident_start(*ps->p) || is_digit(*ps->p))) ps->p++;
    *len = (size_t)(ps->p - s);
    size_t n = *len < 31 ? *len : 31;
    memcpy(buf, s, n);
    buf[n] = 0;
    return RTP_OK;
}

static int ident_is(const char *buf, size_t len, const char *word)
{
    return len == strlen(word) && strcmp(buf, word) == 0;
}

static rtp_status parse_number(js_parser *ps, float *out, const char *what)
{
    rtp_status st = skip_space(ps);
    if (st) return st;
    const char *s = ps->p, *q = ps->p, *e = ps->end;
    if (q < e && *q == '-') q++;
    if (q >= e || !is_digit(*q)) {
        char b[16];
        return perr(ps, "expected a number (%s), found %s", what, show_here(ps, b));
    }
    if (*q == '0') q++;
    else
        while (q < e && is_digit(*q)) q++;
    if (q < e && *q == '.') {
        q++;
        if (q >= e || !is_digit(*q)) return perr(ps, "malformed number (%s): no digit after '.'", what);
        while (q < e && is_digit(*q)) q++;
    }
    if (q < e && (*q == 'e' || *q == 'E')) {
        q++;
        if (q < e && (*q == '+' || *q == '-')) q++;
        if (q >= e || !is_digit(*q)) return perr(ps, "malformed number (%s): no digit in the exponent", what);
        while (q < e && is_digit(*q)) q++;
    }
    if (q < e && (is_ident_start(*q) || is_digit(*q) || *q == '.'))
        return perr(ps, "malformed number (%s)", what);
    size_t len = (size_t)(q - s);
    if (len > MAX_NUMBER_LEN) return perr(ps, "number longer than %d characters (%s)", MAX_NUMBER_LEN, what);
    char buf[MAX_NUMBER_LEN + 1];
    memcpy(buf, s, len);
    buf[len] = 0;
    /* strtod follows the C locale's decimal point; the file's is always '.'. */
    if (ps->dec_point != '.')
        for (size_t i = 0; i < len; i++)
            if (buf[i] == '.') buf[i] = ps->dec_point;
    char *endp;
    double v = strtod(buf, &endp);
    if (endp != buf + len) return perr(ps, "malformed number (%s)", what);
    float f = (float)v;
    if (!isfinite(v) || !isfinite(f)) return perr(ps, "number %s is not finite in single precision (%s)", buf, what);
    *out = f;
    ps->p = q;
    return RTP_OK;
}

static rtp_status parse_index(js_parser *ps, uint32_t *out, uint64_t cell)
{
    rtp_status st = skip_space(ps);
    if (st) return st;
    const char *q = ps->p, *e = ps->end;
    if (q < e && *q == '-') return perr(ps, "cell %llu: negative index", (unsigned long long)cell);
    if (q >= e || !is_digit(*q)) {
        char b[16];
        return perr(ps, "cell %llu: expected an index, found %s", (unsigned long long)cell, show_here(ps, b));
    }
    if (*q == '0' && q + 1 < e && is_digit(q[1]))
        return perr(ps, "cell %llu: index with a leading zero (an octal literal in JavaScript)",
                    (unsigned long long)cell);
    uint64_t v = 0;
    while (q < e && is_digit(*q)) {
        v = v * 10 + (uint64_t)(*q - '0');
        if (v > MAX_VERTICES) return perr(ps, "cell %llu: index too large", (unsigned long long)cell);
        q++;
    }
    if (q < e && (*q == '.' || *q == 'e' || *q == 'E'))
        return perr(ps, "cell %llu: index is not a plain integer", (unsigned long long)cell);
    if (q < e && (is_ident_start(*q) || is_digit(*q)))
        return perr(ps, "cell %llu: malformed index", (unsigned long long)cell);
    ps->p = q;
    *out = (uint32_t)v;
    return RTP_OK;
}

static rtp_status parse_positions(js_parser *ps, js_mesh *m)
{
    rtp_status st = expect_char(ps, '[', "to open exports.positions");
    if (st) return st;
    if (accept_char(ps, ']', &st)) return RTP_OK;
    if (st) return st;
    for (uint64_t n = 0;; n++) {
        if (n >= MAX_VERTICES) return perr(ps, "more than %u positions", MAX_VERTICES);
        char what[48];
        snprintf(what, sizeof what, "position %llu", (unsigned long long)n);
        if ((st = expect_char(ps, '[', "to open a position"))) return st;
        if (!grow((void **)&m->pos, &m->cap_pos, m->npos + 3, sizeof *m->pos)) return nomem(ps);
        for (int k = 0; k < 3; k++) {
            if (k && (st = expect_char(ps, ',', "between coordinates (a position is [x, y, z])"))) return st;
            if ((st = parse_number(ps, &m->pos[m->npos + (size_t)k], what))) return st;
        }
        if ((st = expect_char(ps, ']', "after z (a position is [x, y, z])"))) return st;
        m->npos += 3;
        if (accept_char(ps, ']', &st)) return RTP_OK;
        if (st) return st;
        if ((st = expect_char(ps, ',', "or ']' after a position"))) return st;
    }
}

/* Remembers a new running maximum of the indices (for the deferred check). */
static rtp_status note_index(js_parser *ps, js_mesh *m, uint32_t v, uint64_t cell)
{
    if (m->have_positions) {
        uint64_t nv = m->npos / 3;
        if (v >= nv)
            return perr(ps, "cell %llu: index %u out of range (%llu positions)", (unsigned long long)cell, v,
                        (unsigned long long)nv);
        return RTP_OK;
    }
    if (m->nrec && m->rec[m->nrec - 1].value >= v) return RTP_OK;
    if (!grow((void **)&m->rec, &m->cap_rec, m->nrec + 1, sizeof *m->rec)) return nomem(ps);
    m->rec[m->nrec++] = (idx_record){v, ps->line, cell};
    return RTP_OK;
}

static rtp_status parse_cells(js_parser *ps, js_mesh *m)
{
    rtp_status st = expect_char(ps, '[', "to open exports.cells");
    if (st) return st;
    if (accept_char(ps, ']', &st)) return RTP_OK;
    if (st) return st;
    for (uint64_t cell = 0;; cell++) {
        if ((st = expect_char(ps, '[', "to open a cell"))) return st;
        uint64_t line = ps->line;
        m->ncorners = 0;
        for (;;) {
            if (!grow((void **)&m->corners, &m->cap_corners, m->ncorners + 1, sizeof *m->corners)) return nomem(ps);
            uint32_t v = 0;
            if ((st = parse_index(ps, &v, cell))) return st;
            if ((st = note_index(ps, m, v, cell))) return st;
            m->corners[m->ncorners++] = v;
            if (accept_char(ps, ']', &st)) break;
            if (st) return st;
            if ((st = expect_char(ps, ',', "or ']' after a cell index"))) return st;
        }
        if (m->ncorners < 3) {
            ps->line = line;
            return perr(ps, "cell %llu has %zu %s; a face needs at least 3", (unsigned long long)cell, m->ncorners,
                        m->ncorners == 1 ? "index" : "indices");
        }
        size_t add = (m->ncorners - 2) * 3;
        if (add > (size_t)UINT32_MAX * 3 - m->nidx) return perr(ps, "more than %u triangles", UINT32_MAX);
        if (!grow((void **)&m->idx, &m->cap_idx, m->nidx + add, sizeof *m->idx)) return nomem(ps);
        for (size_t k = 1; k + 1 < m->ncorners; k++) {
            m->idx[m->nidx++] = m->corners[0];
            m->idx[m->nidx++] = m->corners[k];
            m->idx[m->nidx++] = m->corners[k + 1];
        }
        if (accept_char(ps, ']', &st)) return RTP_OK;
        if (st) return st;
        if ((st = expect_char(ps, ',', "or ']' after a cell"))) return st;
    }
}

static rtp_status parse_array_of(js_parser *ps, js_mesh *m, int is_pos)
{
    rtp_status st;
    if (is_pos) {
        if ((st = parse_positions(ps, m))) return st;
        m->have_positions = 1;
    } else {
        if ((st = parse_cells(ps, m))) return st;
        m->have_cells = 1;
    }
    return RTP_OK;
}

/* { "positions": [...], "cells": [...] } in either order. JSON keys are
 * double-quoted (no escapes: neither name needs one); after
 * `module.exports =` bare identifiers are accepted too. */
static rtp_status parse_object(js_parser *ps, js_mesh *m, int bare_keys)
{
    rtp_status st = expect_char(ps, '{', "to open the object");
    if (st) return st;
    m->object_form = 1;
    for (;;) {
        char key[32] = "";
        size_t len = 0;
        if ((st = skip_space(ps))) return st;
        if (ps->p < ps->end && *ps->p == '"') {
            const char *s = ++ps->p;
            while (ps->p < ps->end && *ps->p != '"' && *ps->p != '\\' && *ps->p != '\n') ps->p++;
            if (ps->p >= ps->end || *ps->p != '"')
                return perr(ps, "%s in a key",
                            ps->p < ps->end && *ps->p == '\\' ? "escape sequence" : "unterminated string");
            len = (size_t)(ps->p - s);
            size_t n = len < 31 ? len : 31;
            memcpy(key, s, n);
            key[n] = 0;
            ps->p++;
        } else if (bare_keys && ps->p < ps->end && is_ident_start(*ps->p)) {
            if ((st = read_ident(ps, key, &len, "a key"))) return st;
        } else {
            char b[16];
            return perr(ps, "expected %s, found %s",
                        bare_keys ? "a key (positions or cells)" : "a key (\"positions\" or \"cells\")",
                        show_here(ps, b));
        }
        int is_pos = ident_is(key, len, "positions");
        if (!is_pos && !ident_is(key, len, "cells"))
            return perr(ps, "unexpected key '%s%s' (only positions and cells)", key, len > 31 ? "..." : "");
        if (is_pos ? m->have_positions : m->have_cells) return perr(ps, "duplicate key '%s'", key);
        if ((st = expect_char(ps, ':', is_pos ? "after the key positions" : "after the key cells"))) return st;
        if ((st = parse_array_of(ps, m, is_pos))) return st;
        if (accept_char(ps, '}', &st)) return RTP_OK;
        if (st) return st;
        if ((st = expect_char(ps, ',', "or '}' after a member"))) return st;
    }
}

static rtp_status parse_statement(js_parser *ps, js_mesh *m)
{
    char id[32] = "";
    size_t len = 0;
    const char *want = "exports.positions or exports.cells";
    rtp_status st = read_ident(ps, id, &len, want);
    if (st) return st;
    if (ident_is(id, len, "module")) {
        if ((st = expect_char(ps, '.', "after 'module'"))) return st;
        if ((st = read_ident(ps, id, &len, "'exports' after 'module.'"))) return st;
        if (ident_is(id, len, "exports") && accept_char(ps, '=', &st)) {
            if (m->have_positions || m->have_cells)
                return perr(ps, "module.exports assigned after exports.%s", m->have_positions ? "positions" : "cells");
            if ((st = parse_object(ps, m, 1))) return st;
            if (accept_char(ps, ';', &st)) return RTP_OK;
            return st;
        }
        if (st) return st;
    }
    if (!ident_is(id, len, "exports")) return perr(ps, "expected %s, found '%s'", want, id);
    if ((st = expect_char(ps, '.', "after 'exports'"))) return st;
    if ((st = read_ident(ps, id, &len, "positions or cells after 'exports.'"))) return st;
    int is_pos = ident_is(id, len, "positions");
    if (!is_pos && !ident_is(id, len, "cells"))
        return perr(ps, "unexpected export '%s%s' (only positions and cells)", id, len > 31 ? "..." : "");
    if (is_pos ? m->have_positions : m->have_cells) return perr(ps, "exports.%s assigned twice", id);
    if ((st = expect_char(ps, '=', is_pos ? "after exports.positions" : "after exports.cells"))) return st;
    if ((st = parse_array_of(ps, m, is_pos))) return st;
    if (accept_char(ps, ';', &st)) return RTP_OK;
    return st;
}

/* "dir/bunny-npm/index.js" -> "bunny-npm"; "dir/horse.js" -> "horse". */
static char *object_name(const char *path)
{
    const char *base = strrchr(path, '/');
    base = base ? base + 1 : path;
    const char *dot = strrchr(base, '.');
    size_t n = dot && dot > base ? (size_t)(dot - base) : strlen(base);
    const char *s = base;
    if (n == 5 && memcmp(base, "index", 5) == 0 && base > path) {
        /* The folder before base (skipping repeated slashes). */
        const char *e = base - 1;
        while (e > path && e[-1] == '/') e--;
        const char *b = e;
        while (b > path && b[-1] != '/') b--;
        if (e > b && !(e - b == 1 && b[0] == '.') && !(e - b == 2 && b[0] == '.' && b[1] == '.')) {
            s = b;
            n = (size_t)(e - b);
        }
    }
    char *name = malloc(n + 1);
    if (!name) return NULL;
    memcpy(name, s, n);
    name[n] = 0;
    return name;
}

static void mesh_free(js_mesh *m)
{
    free(m->pos);
    free(m->idx);
    free(m->corners);
    free(m->rec);
}

rtp_status rtp_import_jsmesh(const char *path, const rtp_import_options *opt, rtp_scene *scene, rtp_error *err)
{
    double fps;
    rtp_file_map map;
    rtp_status st = rtp_import_begin_single_frame(path, opt, scene, &fps, &map, err);
    if (st) return st;
    const uint8_t *data = map.data;
    const size_t size = map.size;
    js_parser ps;
    memset(&ps, 0, sizeof ps);
    ps.path = path;
    ps.err = err;
    ps.p = (const char *)data;
    ps.end = ps.p + size;
    ps.line = 1;
    const struct lconv *lc = localeconv();
    ps.dec_point = (lc && lc->decimal_point && lc->decimal_point[0]) ? lc->decimal_point[0] : '.';
    if (size >= 3 && data[0] == 0xEF && data[1] == 0xBB && data[2] == 0xBF) ps.p += 3;
    js_mesh m;
    memset(&m, 0, sizeof m);

    st = skip_space(&ps);
    if (st == RTP_OK && ps.p < ps.end && *ps.p == '{') {
        /* A JSON document: one object, then nothing. */
        if ((st = parse_object(&ps, &m, 0)) == RTP_OK && (st = skip_space(&ps)) == RTP_OK && ps.p < ps.end) {
            char b[16];
            st = perr(&ps, "expected the end of the file after the object, found %s", show_here(&ps, b));
        }
    } else {
        while (st == RTP_OK && ps.p < ps.end) {
            if ((st = parse_statement(&ps, &m))) break;
            st = skip_space(&ps);
        }
    }
    if (st == RTP_OK && (!m.have_positions || !m.have_cells)) {
        const char *miss = m.have_positions ? "cells" : "positions";
        st = m.object_form ? perr(&ps, "the object has no %s", miss)
                           : perr(&ps, "end of file without exports.%s", miss);
    }
    if (st == RTP_OK) {
        /* Cells read before the positions: the first record at or above the
         * position count is the first out-of-range index in file order. */
        uint64_t nv = m.npos / 3;
        for (size_t i = 0; i < m.nrec; i++)
            if (m.rec[i].value >= nv) {
                ps.line = m.rec[i].line;
                st = perr(&ps, "cell %llu: index %u out of range (%llu positions)", (unsigned long long)m.rec[i].cell,
                          m.rec[i].value, (unsigned long long)nv);
                break;
            }
    }
    char *name = NULL;
    rtp_object *o = NULL;
    if (st == RTP_OK && !(name = object_name(path))) st = nomem(&ps);
    if (st == RTP_OK && !(o = rtp_scene_add_object(scene, name))) st = nomem(&ps);
    if (st == RTP_OK) {
        scene->frame_count = 1;
        scene->seconds_per_frame = 1.0 / fps;
        o->vertex_count = (uint32_t)(m.npos / 3);
        o->triangle_count = (uint32_t)(m.nidx / 3);
        o->positions = m.pos ? m.pos : malloc(sizeof(float));
        o->indices = m.idx ? m.idx : malloc(sizeof(uint32_t));
        m.pos = NULL;
        m.idx = NULL;
        if (!o->positions || !o->indices) st = nomem(&ps);
        if (st == RTP_OK && o->triangle_count == 0) rtp_scene_warn(scene, "%s: no triangles", path);
    }
    free(name);
    mesh_free(&m);
    rtp_unmap_file(&map);
    return st;
}
