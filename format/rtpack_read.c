/* rtpack_read.c - maps a .rtpack file and validates it once, completely.
 *
 * Every number read from the file is checked before it is used as a size, an
 * offset or an index; checks on ranges use subtraction form (rtp_range_ok).
 * After rtp_pack_open succeeds, the accessors below trust the file.
 *
 * Opening is the player's start-up cost, so the two passes over the bytes
 * (section checksums; structure and indices) run side by side on two threads
 * for files of a few MB and more: a 1M-triangle file (52 MB) opens in about
 * 7 ms instead of 14. */
#include "rtpack_internal.h"
#include "rtp_file.h"

#include <errno.h>
#include <float.h>
#include <math.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <unistd.h>
#include <xxhash.h>

const char *rtp_section_name(uint32_t type)
{
    switch (type) {
    case RTP_SEC_META: return "META";
    case RTP_SEC_STRINGS: return "STRINGS";
    case RTP_SEC_OBJECTS: return "OBJECTS";
    case RTP_SEC_BASE_POSITIONS: return "BASE_POSITIONS";
    case RTP_SEC_HIERARCHY: return "HIERARCHY";
    case RTP_SEC_TRANSFORMS: return "TRANSFORMS";
    case RTP_SEC_FRAME_TABLE: return "FRAME_TABLE";
    case RTP_SEC_FRAME_DATA: return "FRAME_DATA";
    case RTP_SEC_FRAME_BOUNDS: return "FRAME_BOUNDS";
    case RTP_SEC_CAMERAS: return "CAMERAS";
    case RTP_SEC_TOPOLOGY_FRAMES: return "TOPOLOGY_FRAMES";
    case RTP_SEC_NORMALS: return "NORMALS";
    default: return "unknown";
    }
}

#define BAD(...) rtp_fail(err, RTP_ERR_INVALID, __VA_ARGS__)

static int cmp_sec_offset(const void *a, const void *b)
{
    const rtp_section *x = *(const rtp_section *const *)a, *y = *(const rtp_section *const *)b;
    return x->offset < y->offset ? -1 : x->offset > y->offset;
}

/* Index of the first non-zero byte of a[0 .. n), or n. */
static uint64_t first_nonzero(const uint8_t *a, uint64_t n)
{
    for (uint64_t i = 0; i < n; i++)
        if (a[i]) return i;
    return n;
}

static rtp_status check_string(const rtp_pack *p, uint32_t off, const char *name, const char *what, rtp_error *err)
{
    if (off >= p->strings_size) return BAD("%s: %s: string offset %u outside STRINGS (%llu bytes)", name, what, off,
                                           (unsigned long long)p->strings_size);
    return RTP_OK;
}

/* Index of the first a[i] >= limit, or n. The common all-valid case is a
 * branch-free maximum the compiler vectorizes (3M indices of a 1M-triangle
 * hierarchy in well under a millisecond); only a failing array is scanned
 * again for the message. */
static uint64_t first_at_least(const uint32_t *a, uint64_t n, uint64_t limit)
{
    uint32_t m = 0;
    for (uint64_t i = 0; i < n; i++) m = a[i] > m ? a[i] : m;
    if (n == 0 || m < limit) return n;
    uint64_t i = 0;
    while (a[i] < limit) i++;
    return i;
}

/* Node layout of hierarchy h: the shared structural validator
 * (rtp_nodes_validate.c), its message prefixed with the file and the
 * hierarchy. */
static rtp_status validate_nodes(const char *name, uint32_t h, const rtp_hierarchy_rec *r, const uint8_t *nodes,
                                 rtp_error *err)
{
    rtp_error e = {0};
    rtp_status st = r->kind == RTP_HIER_BVH2
                        ? rtp_bvh_check_nodes((const rtp_bvh_node *)nodes, r->node_count, r->triangle_count, &e)
                        : rtp_skd_check_nodes((const rtp_skd_node *)nodes, r->node_count, r->triangle_count, &e);
    return st ? rtp_fail(err, st, "%s: hierarchy %u: %s", name, h, e.message) : RTP_OK;
}

/* Box b (min xyz, max xyz) widened by w, and by 2^-40 of its coordinates'
 * magnitudes for rounding, on every side (FORMAT.md "FRAME_BOUNDS"): the
 * box every check of positions against FRAME_BOUNDS uses. */
static void widen_box(const float b[6], double w, double lo[3], double hi[3])
{
    for (int k = 0; k < 3; k++) {
        const double slack = w + 0x1p-40 * (fabs(b[k]) + fabs(b[k + 3]));
        lo[k] = b[k] - slack;
        hi[k] = b[k + 3] + slack;
    }
}

/* The rule of FORMAT.md "CAMERAS" (the same as rtplay's --camera): NULL when
 * valid, else what is wrong. */
static const char *camera_invalid(const float v[10])
{
    for (int k = 0; k < 10; k++)
        if (!isfinite(v[k])) return "value not finite";
    if (!(v[9] > 0 && v[9] < 180)) return "fov not in (0, 180) degrees";
    const double d[3] = {(double)v[3] - v[0], (double)v[4] - v[1], (double)v[5] - v[2]};
    if (d[0] == 0 && d[1] == 0 && d[2] == 0) return "eye equals target";
    const double c[3] = {d[1] * v[8] - d[2] * v[7], d[2] * v[6] - d[0] * v[8], d[0] * v[7] - d[1] * v[6]};
    if (c[0] == 0 && c[1] == 0 && c[2] == 0) return "up is zero or parallel to the view";
    return NULL;
}

/* Largest |value| a position may take: with every f32 product and partial
 * sum of a transform below 2^127 < FLT_MAX, evaluating it cannot overflow
 * in any order, fused or not. */
#define RTP_POS_LIMIT 0x1p126

/* Values that are cheap to check at open (FORMAT.md "Reader rules", step
 * 5): FRAME_BOUNDS boxes inside META.bounds; BASE_POSITIONS finite and
 * inside frame 0's box; every transform finite, the identity at frame 0,
 * unable to overflow on its object's base vertices, and mapping the
 * object's base box onto its frame's box. Boxes are compared widened by
 * max_error: files written before boxes were the decoded ones hold the
 * source's boxes, which the decoded positions miss by at most that. One
 * pass over BASE_POSITIONS and TRANSFORMS, and one box test per frame and
 * static object; TOPOLOGY_FRAMES positions are checked finite with their
 * records, and decoded frames against their boxes by
 * rtp_pack_check_frame_bounds. */
static rtp_status validate_values(rtp_pack *p, const char *name, rtp_error *err)
{
    const rtp_meta *m = p->meta;
    const uint32_t nf = m->frame_count, nr = m->rigid_count;
    const double w = m->max_error;
    for (uint32_t f = 0; f < nf; f++) {
        const float *b = p->frame_bounds + (size_t)f * 6;
        int zero = 1;
        for (int k = 0; k < 6; k++) zero &= b[k] == 0;
        if (rtp_box_bad_axis(b, b + 3) >= 0)
            return BAD("%s: FRAME_BOUNDS: frame %u: box not finite or min > max", name, f);
        for (int k = 0; k < 3 && !zero; k++)
            if (b[k] < m->bounds[k] || b[k + 3] > m->bounds[k + 3])
                return BAD("%s: FRAME_BOUNDS: frame %u: box outside META.bounds", name, f);
    }
    double b0lo[3], b0hi[3];
    widen_box(p->frame_bounds, w, b0lo, b0hi);
    for (uint32_t i = 0; i < m->object_count; i++) {
        const rtp_object_rec *o = &p->objects[i];
        if (o->cls == RTP_CLASS_TOPOLOGY) continue;
        double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
        const float *v = p->base + (size_t)o->first_vertex * 3;
        int finite = 1;
        for (uint32_t j = 0; j < o->vertex_count; j++)
            for (int k = 0; k < 3; k++) {
                const double x = v[(size_t)j * 3 + k];
                finite &= isfinite(x) != 0;
                lo[k] = x < lo[k] ? x : lo[k];
                hi[k] = x > hi[k] ? x : hi[k];
            }
        for (int k = 0; k < 3 && o->vertex_count; k++) {
            if (!finite || !(lo[k] >= -RTP_POS_LIMIT && hi[k] <= RTP_POS_LIMIT))
                return BAD("%s: BASE_POSITIONS: object %u: a coordinate is not finite or beyond 2^126", name, i);
            if (lo[k] < b0lo[k] || hi[k] > b0hi[k])
                return BAD("%s: BASE_POSITIONS: object %u: outside FRAME_BOUNDS of frame 0", name, i);
        }
        /* A static object is where it is in every frame: inside every
         * frame's box, checked here once per frame rather than vertex by
         * vertex when frames are decoded (rtp_pack_check_frame_bounds). */
        if (o->cls == RTP_CLASS_STATIC && o->vertex_count)
            for (uint32_t f = 1; f < nf; f++) {
                double blo[3], bhi[3];
                widen_box(p->frame_bounds + (size_t)f * 6, w, blo, bhi);
                for (int k = 0; k < 3; k++)
                    if (lo[k] < blo[k] || hi[k] > bhi[k])
                        return BAD("%s: BASE_POSITIONS: static object %u: outside FRAME_BOUNDS of frame %u", name, i, f);
            }
        if (o->cls != RTP_CLASS_RIGID) continue;
        for (uint32_t f = 0; f < nf; f++) {
            const float *x = p->transforms + ((size_t)f * nr + o->slot) * 12;
            const float *b = p->frame_bounds + (size_t)f * 6;
            for (int k = 0; k < 12; k++)
                if (!isfinite(x[k])) return BAD("%s: TRANSFORMS: frame %u: object %u: value not finite", name, f, i);
            if (f == 0)
                for (int k = 0; k < 12; k++)
                    if (x[k] != (k % 5 == 0 ? 1.0f : 0.0f))
                        return BAD("%s: TRANSFORMS: frame 0: object %u: not the identity", name, i);
            for (int r = 0; r < 3 && o->vertex_count; r++) { /* an empty object has no box to move */
                const float *row = x + 4 * r;
                double bound = fabs(row[3]), c = row[3], e = 0;
                for (int k = 0; k < 3; k++) {
                    bound += fabs(row[k]) * fmax(fabs(lo[k]), fabs(hi[k]));
                    c += row[k] * 0.5 * (lo[k] + hi[k]);
                    e += fabs(row[k]) * 0.5 * (hi[k] - lo[k]);
                }
                if (!(bound <= RTP_POS_LIMIT))
                    return BAD("%s: TRANSFORMS: frame %u: object %u: positions could exceed 2^126", name, f, i);
                /* The exact images of the base vertices lie in [c - e, c +
                 * e]; the f32 ones within 2^-21 bound of them, and inside the
                 * frame's box widened by max_error. */
                const double slack = w + 0x1p-21 * bound;
                if (c - e > b[r + 3] + slack || c + e < b[r] - slack)
                    return BAD("%s: TRANSFORMS: frame %u: object %u: moves it outside FRAME_BOUNDS", name, f, i);
            }
        }
    }
    return RTP_OK;
}

/* META frame fields and FRAME_TABLE: every record's type, chain, range and
 * sizes (FORMAT.md "FRAME_TABLE"). Afterwards the decoder follows `ref`
 * without checks and sizes its scratch from max_usize. */
static rtp_status validate_frames(rtp_pack *p, const char *name, rtp_error *err)
{
    const rtp_meta *m = p->meta;
    const uint32_t enc = m->frame_encoding, nf = m->frame_count, dv = m->deforming_vertex_count;
    if (enc > RTP_FRAME_LOSSLESS)
        return rtp_fail(err, RTP_ERR_UNSUPPORTED, "%s: META: frame_encoding %u is not supported", name, enc);
    if (enc == RTP_FRAME_QUANTIZED) {
        if (!(m->grid_step > 0) || !isfinite(m->grid_step))
            return BAD("%s: META: grid_step not a positive number", name);
        for (int k = 0; k < 3; k++)
            if (!isfinite(m->grid_origin[k])) return BAD("%s: META: grid_origin not finite", name);
        /* Every u32 value decodes to a finite f32 (its i32 reading times
         * the step, plus the origin, stays below FLT_MAX). */
        for (int k = 0; k < 3; k++)
            if (fabs((double)m->grid_origin[k]) + (double)m->grid_step * 0x1p31 > (double)FLT_MAX)
                return BAD("%s: META: grid_origin + grid_step x 2^31 exceeds the f32 range", name);
    } else if (m->grid_step != 0 || m->grid_origin[0] != 0 || m->grid_origin[1] != 0 || m->grid_origin[2] != 0) {
        return BAD("%s: META: grid fields set for frame_encoding %s", name, rtp_frame_encoding_name(enc));
    }
    if (m->gop == 0 || (enc == RTP_FRAME_RAW && m->gop != 1))
        return BAD("%s: META: gop %u invalid for frame_encoding %s", name, m->gop, rtp_frame_encoding_name(enc));
    if (!(m->rebuild_threshold >= 0) || !isfinite(m->rebuild_threshold))
        return BAD("%s: META: rebuild_threshold not a non-negative number", name);
    const uint64_t raw = (uint64_t)dv * 12;
    const int narrow_ok = (p->hdr->required_features & RTP_FEATURE_NARROW_FRAMES) != 0;
    const int signed_ok = (p->hdr->required_features & RTP_FEATURE_SIGNED_DELTAS) != 0;
    const int rows_ok = (p->hdr->required_features & RTP_FEATURE_ROW_PREDICTION) != 0;
    uint32_t last_intra = 0, last_stored = 0, chain = 0, max_usize = 0;
    for (uint32_t f = 0; f < nf; f++) {
        const rtp_frame_rec *fr = &p->frames[f];
        if ((fr->wrap_base && !(fr->flags & RTP_FRAME_WRAPPED)) || (fr->wrap_base >> 24) ||
            (fr->flags & ~(RTP_FRAME_ZSTD | RTP_FRAME_WIDTH_MASK | RTP_FRAME_SIGNED | RTP_FRAME_WRAPPED | RTP_FRAME_ROWS)))
            return BAD("%s: FRAME_TABLE: frame %u: reserved bits set", name, f);
        /* Value width: narrow widths need the feature bit and data to code
         * (RAW blocks and empty blocks have none). */
        const uint32_t width = (fr->flags & RTP_FRAME_WIDTH_MASK) >> RTP_FRAME_WIDTH_SHIFT;
        if (width && (!narrow_ok || enc == RTP_FRAME_RAW || dv == 0 || !rtp_frame_stride(width)))
            return BAD("%s: FRAME_TABLE: frame %u: value width %u not allowed", name, f, width);
        if (fr->type > RTP_FRAME_REPEAT) return BAD("%s: FRAME_TABLE: frame %u: type %u invalid", name, f, fr->type);
        /* Signed differences: delta blocks only, with the feature bit;
         * wrapped ones are signed u8 blocks, row-predicted ones signed
         * blocks with their own feature bit. */
        const uint32_t sflags = fr->flags & (RTP_FRAME_SIGNED | RTP_FRAME_WRAPPED | RTP_FRAME_ROWS);
        if (sflags && (!signed_ok || fr->type != RTP_FRAME_DELTA || !(fr->flags & RTP_FRAME_SIGNED) ||
                       ((fr->flags & RTP_FRAME_WRAPPED) && width != RTP_FRAME_WIDTH_U8) ||
                       ((fr->flags & RTP_FRAME_ROWS) && !rows_ok)))
            return BAD("%s: FRAME_TABLE: frame %u: signed/wrapped/rows flags 0x%x not allowed", name, f, sflags);
        if (f == 0 && fr->type != RTP_FRAME_INTRA) return BAD("%s: FRAME_TABLE: frame 0 is not intra", name);
        if (fr->type == RTP_FRAME_REPEAT) {
            if (fr->ref != last_stored || fr->offset || fr->size || fr->usize || fr->flags)
                return BAD("%s: FRAME_TABLE: frame %u: repeat of frame %u, expected %u with no data", name, f, fr->ref,
                           last_stored);
            continue;
        }
        if (fr->type == RTP_FRAME_INTRA) {
            if (fr->ref != f) return BAD("%s: FRAME_TABLE: frame %u: intra frame with ref %u", name, f, fr->ref);
            last_intra = f;
            chain = 1;
        } else {
            if (enc == RTP_FRAME_RAW) return BAD("%s: FRAME_TABLE: frame %u: delta frame in raw encoding", name, f);
            if (fr->ref != last_intra)
                return BAD("%s: FRAME_TABLE: frame %u: delta ref %u, its intra frame is %u", name, f, fr->ref,
                           last_intra);
            if (++chain > m->gop)
                return BAD("%s: FRAME_TABLE: frame %u: chain of %u blocks exceeds META.gop %u", name, f, chain, m->gop);
        }
        last_stored = f;
        int ok;
        const uint64_t bound = dv ? (uint64_t)rtp_frame_block_bound(dv, rtp_frame_stride(width)) : 0;
        if (enc == RTP_FRAME_RAW) ok = !fr->flags && fr->size == raw && fr->usize == fr->size;
        else if (dv == 0) ok = !fr->flags && fr->size == 0 && fr->usize == 0;
        else if (fr->flags & RTP_FRAME_ZSTD) ok = fr->size > 0 && fr->usize > 0 && fr->usize <= bound;
        else ok = fr->size > 0 && fr->usize == fr->size && fr->size <= bound;
        if (!ok)
            return BAD("%s: FRAME_TABLE: frame %u: size %u / usize %u invalid for %u vertices", name, f, fr->size,
                       fr->usize, dv);
        if (fr->offset % 4 || !rtp_range_ok(fr->offset, fr->size, p->frame_data_size))
            return BAD("%s: FRAME_TABLE: frame %u: data [%llu, +%u) outside FRAME_DATA", name, f,
                       (unsigned long long)fr->offset, fr->size);
        if (fr->usize > max_usize) max_usize = fr->usize;
    }
    p->max_usize = max_usize;
    return RTP_OK;
}

/* Section checksums in directory order; `bad` is the first mismatching
 * section, or UINT32_MAX. */
typedef struct sum_job {
    const rtp_pack *p;
    uint32_t bad;
} sum_job;

static void *sum_sections(void *arg)
{
    sum_job *j = arg;
    const rtp_pack *p = j->p;
    for (uint32_t i = 0; i < p->hdr->section_count; i++) {
        const rtp_section *s = &p->dir[i];
        if (XXH3_64bits(p->data + s->offset, s->size) != s->checksum) {
            j->bad = i;
            break;
        }
    }
    return NULL;
}

/* Below this many section bytes a second thread costs more than it saves. */
#define RTP_PARALLEL_CHECK_BYTES (4u << 20)

static rtp_status validate_body(rtp_pack *p, const char *name, const rtp_section *const *one, uint32_t hier,
                                rtp_error *err);

static rtp_status validate(rtp_pack *p, const char *name, rtp_error *err)
{
    const uint64_t size = p->size;
    if (size < sizeof(rtp_header)) return BAD("%s: byte 0: file of %llu bytes is shorter than the header", name,
                                              (unsigned long long)size);
    const rtp_header *h = (const rtp_header *)p->data;
    p->hdr = h;
    static const uint8_t zeros[sizeof(rtp_header)];
    if (memcmp(h, zeros, sizeof zeros) == 0)
        return BAD("%s: byte 0: incomplete file (the header is written last and is missing)", name);
    if (memcmp(h->magic, RTP_MAGIC, 8) != 0) return BAD("%s: byte 0: not an .rtpack file (bad magic)", name);
    if (h->header_checksum != XXH3_64bits(h, offsetof(rtp_header, header_checksum)))
        return BAD("%s: byte 56: header checksum mismatch", name);
    if (h->version_major != RTP_VERSION_MAJOR)
        return rtp_fail(err, RTP_ERR_UNSUPPORTED, "%s: byte 8: format version %u.%u is not supported (this reader: %d.x)",
                        name, h->version_major, h->version_minor, RTP_VERSION_MAJOR);
    if (!(h->flags & RTP_FLAG_COMPLETE)) return BAD("%s: byte 12: incomplete file (complete flag not set)", name);
    if (h->flags & ~RTP_FLAG_COMPLETE) return BAD("%s: byte 12: unknown header flags 0x%x", name, h->flags);
    if (h->required_features & ~RTP_FEATURE_KNOWN)
        return rtp_fail(err, RTP_ERR_UNSUPPORTED, "%s: byte 16: unsupported required features 0x%llx", name,
                        (unsigned long long)(h->required_features & ~RTP_FEATURE_KNOWN));
    if (h->file_size != size)
        return BAD("%s: byte 24: file is %llu bytes, header says %llu (truncated or extended)", name,
                   (unsigned long long)size, (unsigned long long)h->file_size);
    if (h->reserved0) return BAD("%s: byte 44: reserved field not zero", name);
    uint64_t dir_bytes;
    if (!rtp_mul_ok(h->section_count, sizeof(rtp_section), &dir_bytes) || h->directory_offset < sizeof(rtp_header) ||
        !rtp_range_ok(h->directory_offset, dir_bytes, size) || h->directory_offset % 8)
        return BAD("%s: byte 32: directory (%u entries at %llu) outside the file", name, h->section_count,
                   (unsigned long long)h->directory_offset);
    if (XXH3_64bits(p->data + h->directory_offset, dir_bytes) != h->directory_checksum)
        return BAD("%s: byte %llu: directory checksum mismatch", name, (unsigned long long)h->directory_offset);
    p->dir = (const rtp_section *)(p->data + h->directory_offset);

    /* Sections: alignment, ranges, no overlap (checksums below). */
    const rtp_section **sorted = malloc((h->section_count + 1) * sizeof *sorted);
    if (!sorted) return rtp_fail(err, RTP_ERR_NOMEM, "%s: out of memory", name);
    rtp_status st = RTP_OK;
    const rtp_section *one[16] = {0};
    uint32_t hier = 0;
    for (uint32_t i = 0; i < h->section_count && !st; i++) {
        const rtp_section *s = &p->dir[i];
        uint64_t at = h->directory_offset + (uint64_t)i * sizeof *s;
        if (s->offset % RTP_ALIGN || s->offset < sizeof(rtp_header) || !rtp_range_ok(s->offset, s->size, size))
            st = BAD("%s: byte %llu: section %u (%s): range [%llu, +%llu) invalid", name, (unsigned long long)at, i,
                     rtp_section_name(s->type), (unsigned long long)s->offset, (unsigned long long)s->size);
        else if (s->flags & ~RTP_SECTION_REQUIRED)
            st = BAD("%s: byte %llu: section %u (%s): unknown flags 0x%x", name, (unsigned long long)at, i,
                     rtp_section_name(s->type), s->flags);
        else if (s->usize != s->size || s->reserved)
            st = BAD("%s: byte %llu: section %u (%s): size fields inconsistent", name, (unsigned long long)at, i,
                     rtp_section_name(s->type));
        else if (s->type >= RTP_SEC_META && s->type <= RTP_SEC_NORMALS &&
                 (s->flags & RTP_SECTION_REQUIRED) != (s->type == RTP_SEC_CAMERAS || s->type == RTP_SEC_NORMALS ? 0u : RTP_SECTION_REQUIRED))
            /* Known types carry the flag FORMAT.md's table gives them, so a
             * reader that predates a type sees what every writer wrote. */
            st = BAD("%s: byte %llu: section %u (%s): REQUIRED flag %s", name, (unsigned long long)at, i,
                     rtp_section_name(s->type), s->flags & RTP_SECTION_REQUIRED ? "set on an optional type" : "missing");
        else if (s->type == RTP_SEC_HIERARCHY)
            hier++;
        else if (s->type >= RTP_SEC_META && s->type <= RTP_SEC_NORMALS) {
            if (one[s->type]) st = BAD("%s: section %u: second %s section", name, i, rtp_section_name(s->type));
            one[s->type] = s;
        } else if (s->flags & RTP_SECTION_REQUIRED)
            st = rtp_fail(err, RTP_ERR_UNSUPPORTED, "%s: section %u: unknown required section type %u", name, i, s->type);
        /* else: unknown optional section, skipped */
    }
    /* Overlaps and padding over the sections that hold bytes: an empty
     * section occupies nothing (the writer puts it at the next section's
     * offset), so it can overlap nothing, whatever its place in the
     * directory. The directory joins the sorted list as one more range. */
    uint32_t nr = 0;
    rtp_section dir_range;
    memset(&dir_range, 0, sizeof dir_range);
    dir_range.offset = h->directory_offset;
    dir_range.size = dir_bytes;
    for (uint32_t i = 0; i < h->section_count && !st; i++)
        if (p->dir[i].size) sorted[nr++] = &p->dir[i];
    if (!st && dir_bytes) sorted[nr++] = &dir_range;
    if (!st && nr) {
        qsort(sorted, nr, sizeof *sorted, cmp_sec_offset);
        for (uint32_t i = 0; i + 1 < nr && !st; i++)
            if (sorted[i]->size > sorted[i + 1]->offset - sorted[i]->offset)
                st = BAD("%s: byte %llu: %s overlap", name, (unsigned long long)sorted[i + 1]->offset,
                         sorted[i] == &dir_range || sorted[i + 1] == &dir_range ? "a section and the directory"
                                                                                : "sections");
    }
    /* Padding: every byte outside the header, the sections and the
     * directory is zero (FORMAT.md "Conventions"). The ranges are sorted,
     * disjoint and inside the file, so this reads each gap byte once. */
    uint64_t at = sizeof(rtp_header);
    for (uint32_t i = 0; i <= nr && !st; i++) {
        const uint64_t end = i < nr ? sorted[i]->offset : size;
        const uint64_t nz = first_nonzero(p->data + at, end - at);
        if (nz < end - at) st = BAD("%s: byte %llu: padding between sections not zero", name, (unsigned long long)(at + nz));
        if (i < nr) at = sorted[i]->offset + sorted[i]->size;
    }
    free(sorted);
    if (st) return st;

    /* Checksums and the structural checks each stream the whole file once;
     * on a large file they run side by side on two threads (structure
     * checks are safe on any bytes, so they need not wait). A checksum
     * failure is reported in preference to a structural one: the bytes are
     * damaged, whatever else looks wrong. */
    sum_job job = {p, UINT32_MAX};
    uint64_t total = 0;
    for (uint32_t i = 0; i < h->section_count; i++) total += p->dir[i].size;
    pthread_t worker;
    const int threaded = total >= RTP_PARALLEL_CHECK_BYTES && pthread_create(&worker, NULL, sum_sections, &job) == 0;
    if (!threaded) sum_sections(&job);
    /* The structural verdict goes to a local error first: rtp_fail keeps
     * the first message, and a checksum failure must replace it. */
    rtp_error body;
    memset(&body, 0, sizeof body);
    if (threaded || job.bad == UINT32_MAX) st = validate_body(p, name, one, hier, &body);
    if (threaded) pthread_join(worker, NULL);
    if (job.bad != UINT32_MAX) {
        const rtp_section *s = &p->dir[job.bad];
        return BAD("%s: byte %llu: section %u (%s): checksum mismatch", name, (unsigned long long)s->offset, job.bad,
                   rtp_section_name(s->type));
    }
    if (st && err && err->code == RTP_OK) *err = body;
    return st;
}

/* Everything after the directory: section contents, counts, indices and
 * hierarchy shapes. `one` holds the single sections by type. */
static rtp_status validate_body(rtp_pack *p, const char *name, const rtp_section *const *one, uint32_t hier,
                                rtp_error *err)
{
    const rtp_header *h = p->hdr;
    rtp_status st = RTP_OK;
    static const uint32_t needed[] = {RTP_SEC_META, RTP_SEC_STRINGS, RTP_SEC_OBJECTS, RTP_SEC_BASE_POSITIONS,
                                      RTP_SEC_FRAME_BOUNDS, RTP_SEC_TRANSFORMS, RTP_SEC_FRAME_TABLE,
                                      RTP_SEC_FRAME_DATA, RTP_SEC_TOPOLOGY_FRAMES};
    for (size_t i = 0; i < sizeof needed / sizeof needed[0]; i++)
        if (!one[needed[i]]) return BAD("%s: missing %s section", name, rtp_section_name(needed[i]));
#define SEC(t) (p->data + one[t]->offset)
#define SECSIZE(t) (one[t]->size)

    if (SECSIZE(RTP_SEC_META) != sizeof(rtp_meta)) return BAD("%s: META: size %llu, expected %zu", name,
                                                              (unsigned long long)SECSIZE(RTP_SEC_META), sizeof(rtp_meta));
    const rtp_meta *m = (const rtp_meta *)SEC(RTP_SEC_META);
    p->meta = m;
    for (int i = 0; i < 10; i++)
        if (m->reserved[i]) return BAD("%s: META: reserved field not zero", name);
    if (m->frame_count == 0) return BAD("%s: META: frame_count is 0", name);
    if (!(m->seconds_per_frame > 0) || !isfinite(m->seconds_per_frame))
        return BAD("%s: META: seconds_per_frame not positive", name);
    /* Tolerance and achieved error: distances in scene units. */
    if (!(m->tolerance >= 0) || !isfinite(m->tolerance))
        return BAD("%s: META: tolerance not a finite number >= 0", name);
    if (!(m->max_error >= 0) || !(m->max_error <= m->tolerance))
        return BAD("%s: META: max_error %g not in [0, tolerance %g]", name, m->max_error, m->tolerance);
    if (rtp_box_bad_axis(m->bounds, m->bounds + 3) >= 0) return BAD("%s: META: bounds not finite or min > max", name);
    if (m->hierarchy_count != hier) return BAD("%s: META: hierarchy_count %u but %u HIERARCHY sections", name,
                                               m->hierarchy_count, hier);

    p->strings = (const char *)SEC(RTP_SEC_STRINGS);
    p->strings_size = SECSIZE(RTP_SEC_STRINGS);
    if (p->strings_size == 0 || p->strings[p->strings_size - 1] != 0)
        return BAD("%s: STRINGS: not NUL-terminated", name);
    if ((st = check_string(p, m->source_string, name, "META.source_string", err)) ||
        (st = check_string(p, m->options_string, name, "META.options_string", err)) ||
        (st = check_string(p, m->tool_string, name, "META.tool_string", err)))
        return st;

    const uint64_t nf = m->frame_count, nv = m->vertex_count;
    uint64_t need;
    if (!rtp_mul_ok(m->object_count, sizeof(rtp_object_rec), &need) || SECSIZE(RTP_SEC_OBJECTS) != need)
        return BAD("%s: OBJECTS: size does not match %u objects", name, m->object_count);
    p->objects = (const rtp_object_rec *)SEC(RTP_SEC_OBJECTS);
    uint64_t vsum = 0, tsum = 0, rigid = 0, dv = 0, topo = 0;
    for (uint32_t i = 0; i < m->object_count; i++) {
        const rtp_object_rec *o = &p->objects[i];
        if ((st = check_string(p, o->name_string, name, "OBJECTS.name_string", err))) return st;
        if (o->cls < RTP_CLASS_STATIC || o->cls > RTP_CLASS_TOPOLOGY)
            return BAD("%s: OBJECTS: object %u: class %u invalid", name, i, o->cls);
        /* A row distance: deforming objects only, inside the object, with
         * the feature bit (FORMAT.md "FRAME_DATA"). */
        if (o->row_length &&
            (o->cls != RTP_CLASS_DEFORMING || o->row_length >= o->vertex_count ||
             !(p->hdr->required_features & RTP_FEATURE_ROW_PREDICTION)))
            return BAD("%s: OBJECTS: object %u: row_length %u not allowed", name, i, o->row_length);
        if (o->cls == RTP_CLASS_TOPOLOGY) {
            if (o->slot != topo || o->vertex_count || o->triangle_count)
                return BAD("%s: OBJECTS: object %u: topology slot %u inconsistent", name, i, o->slot);
            topo++;
            continue;
        }
        if (o->first_vertex != vsum) return BAD("%s: OBJECTS: object %u: first_vertex %u, expected %llu", name, i,
                                                o->first_vertex, (unsigned long long)vsum);
        vsum += o->vertex_count;
        tsum += o->triangle_count;
        if (o->cls == RTP_CLASS_RIGID && o->slot != rigid++)
            return BAD("%s: OBJECTS: object %u: transform slot %u inconsistent", name, i, o->slot);
        if (o->cls == RTP_CLASS_DEFORMING) {
            if (o->slot != dv) return BAD("%s: OBJECTS: object %u: frame-data slot %u inconsistent", name, i, o->slot);
            dv += o->vertex_count;
        }
    }
    if (vsum != nv || tsum != m->triangle_count || rigid != m->rigid_count || dv != m->deforming_vertex_count)
        return BAD("%s: OBJECTS: counts disagree with META", name);

    if (!rtp_mul_ok(nv, 12, &need) || SECSIZE(RTP_SEC_BASE_POSITIONS) != need)
        return BAD("%s: BASE_POSITIONS: size does not match %llu vertices", name, (unsigned long long)nv);
    p->base = (const float *)SEC(RTP_SEC_BASE_POSITIONS);
    if (!rtp_mul_ok(nf, 24, &need) || SECSIZE(RTP_SEC_FRAME_BOUNDS) != need)
        return BAD("%s: FRAME_BOUNDS: size does not match %llu frames", name, (unsigned long long)nf);
    p->frame_bounds = (const float *)SEC(RTP_SEC_FRAME_BOUNDS);
    if (!rtp_mul_ok(nf * 48, rigid, &need) || SECSIZE(RTP_SEC_TRANSFORMS) != need)
        return BAD("%s: TRANSFORMS: size does not match %llu frames x %llu rigid objects", name,
                   (unsigned long long)nf, (unsigned long long)rigid);
    p->transforms = (const float *)SEC(RTP_SEC_TRANSFORMS);
    if ((st = validate_values(p, name, err))) return st;
    if (SECSIZE(RTP_SEC_FRAME_TABLE) != nf * sizeof(rtp_frame_rec))
        return BAD("%s: FRAME_TABLE: size does not match %llu frames", name, (unsigned long long)nf);
    p->frames = (const rtp_frame_rec *)SEC(RTP_SEC_FRAME_TABLE);
    p->frame_data = SEC(RTP_SEC_FRAME_DATA);
    p->frame_data_size = SECSIZE(RTP_SEC_FRAME_DATA);
    if ((st = validate_frames(p, name, err))) return st;

    /* Cameras (optional section): camera_count is 0 exactly when it is
     * absent. */
    if (!one[RTP_SEC_CAMERAS] != !m->camera_count)
        return BAD("%s: META: camera_count %u with%s a CAMERAS section", name, m->camera_count,
                   one[RTP_SEC_CAMERAS] ? "" : "out");
    if (one[RTP_SEC_CAMERAS]) {
        uint64_t csz = SECSIZE(RTP_SEC_CAMERAS);
        if (!rtp_mul_ok(m->camera_count, sizeof(rtp_camera_rec), &need) || need > csz)
            return BAD("%s: CAMERAS: %u records do not fit", name, m->camera_count);
        p->cameras = SEC(RTP_SEC_CAMERAS);
        p->camera_count = m->camera_count;
        for (uint32_t c = 0; c < m->camera_count; c++) {
            rtp_camera_rec r;
            memcpy(&r, p->cameras + (size_t)c * sizeof r, sizeof r);
            if ((st = check_string(p, r.name_string, name, "CAMERAS.name_string", err))) return st;
            if (r.data_offset % 4 || !rtp_range_ok(r.data_offset, nf * 40, csz))
                return BAD("%s: CAMERAS: camera %u: data outside the section", name, c);
            if (r.reserved) return BAD("%s: CAMERAS: camera %u: reserved field not zero", name, c);
            for (uint32_t f = 0; f < nf; f++) {
                float v[10];
                memcpy(v, p->cameras + r.data_offset + (size_t)f * 40, 40);
                const char *why = camera_invalid(v);
                if (why) return BAD("%s: CAMERAS: camera %u: frame %u: %s", name, c, f, why);
            }
        }
    }

    /* Stored normals (optional section). */
    if (one[RTP_SEC_NORMALS]) {
        int usable;
        if ((st = rtp_normals_validate(SEC(RTP_SEC_NORMALS), SECSIZE(RTP_SEC_NORMALS), m, name, &usable, err))) return st;
        if (usable) p->normals = SEC(RTP_SEC_NORMALS);
    }

    /* Topology-changing objects. */
    {
        const uint8_t *t = SEC(RTP_SEC_TOPOLOGY_FRAMES);
        uint64_t tsz = SECSIZE(RTP_SEC_TOPOLOGY_FRAMES);
        uint32_t head[2];
        if (tsz < 8) return BAD("%s: TOPOLOGY_FRAMES: shorter than its head", name);
        memcpy(head, t, 8);
        if (head[0] != topo || head[1] != nf) return BAD("%s: TOPOLOGY_FRAMES: counts disagree with OBJECTS/META", name);
        if (!rtp_mul_ok((uint64_t)topo * nf, 16, &need) || !rtp_range_ok(8, need, tsz))
            return BAD("%s: TOPOLOGY_FRAMES: records outside the section", name);
        for (uint64_t k = 0; k < (uint64_t)topo * nf; k++) {
            uint64_t off;
            uint32_t v, tr;
            memcpy(&off, t + 8 + k * 16, 8);
            memcpy(&v, t + 16 + k * 16, 4);
            memcpy(&tr, t + 20 + k * 16, 4);
            uint64_t bytes = (uint64_t)v * 12 + (uint64_t)tr * 12;
            if (off % 4 || !rtp_range_ok(off, bytes, tsz))
                return BAD("%s: TOPOLOGY_FRAMES: record %llu: data outside the section", name, (unsigned long long)k);
            /* Positions finite, as every other stored coordinate (they are
             * traced as they are, after a per-frame build). */
            const float *tp = (const float *)(t + off);
            for (uint64_t c = 0; c < (uint64_t)v * 3; c++)
                if (!isfinite(tp[c]))
                    return BAD("%s: TOPOLOGY_FRAMES: record %llu: vertex %llu: coordinate not finite", name,
                               (unsigned long long)k, (unsigned long long)(c / 3));
            const uint32_t *idx = (const uint32_t *)(t + off + (uint64_t)v * 12);
            const uint64_t q = first_at_least(idx, (uint64_t)tr * 3, v);
            if (q < (uint64_t)tr * 3)
                return BAD("%s: TOPOLOGY_FRAMES: record %llu: triangle %llu: index %u out of range", name,
                           (unsigned long long)k, (unsigned long long)(q / 3), idx[q]);
        }
        p->topo = t;
        p->topo_count = topo;
    }

    /* Hierarchies. */
    p->hier = calloc(hier ? hier : 1, sizeof *p->hier);
    if (!p->hier) return rtp_fail(err, RTP_ERR_NOMEM, "%s: out of memory", name);
    uint32_t hk = 0;
    int64_t last_start[3] = {-1, -1, -1};
    for (uint32_t i = 0; i < h->section_count; i++) {
        const rtp_section *s = &p->dir[i];
        if (s->type != RTP_SEC_HIERARCHY) continue;
        if (s->size < sizeof(rtp_hierarchy_rec)) return BAD("%s: hierarchy %u: shorter than its head", name, hk);
        const uint8_t *base = p->data + s->offset;
        const rtp_hierarchy_rec *r = (const rtp_hierarchy_rec *)base;
        if (r->kind != RTP_HIER_BVH2 && r->kind != RTP_HIER_SKD)
            return rtp_fail(err, RTP_ERR_UNSUPPORTED, "%s: hierarchy %u: unknown kind %u", name, hk, r->kind);
        if (r->start_frame >= nf) return BAD("%s: hierarchy %u: start_frame %u >= frame_count", name, hk, r->start_frame);
        if ((int64_t)r->start_frame <= last_start[r->kind] || (last_start[r->kind] < 0 && r->start_frame != 0))
            return BAD("%s: hierarchy %u: start frames of one kind must begin at 0 and increase", name, hk);
        last_start[r->kind] = r->start_frame;
        for (int q = 0; q < 12; q++)
            if (r->reserved[q]) return BAD("%s: hierarchy %u: reserved field not zero", name, hk);
        if (r->end_frame <= r->start_frame || r->end_frame > nf)
            return BAD("%s: hierarchy %u: end_frame %u not in (start_frame, frame_count]", name, hk, r->end_frame);
        if (!(r->worst_ratio >= 0) || !isfinite(r->worst_ratio))
            return BAD("%s: hierarchy %u: worst_ratio not a non-negative number", name, hk);
        size_t node_size = r->kind == RTP_HIER_SKD ? sizeof(rtp_skd_node) : sizeof(rtp_bvh_node);
        uint64_t nb, tb;
        if (r->node_offset % RTP_ALIGN || r->triangle_offset % RTP_ALIGN ||
            !rtp_mul_ok(r->node_count, node_size, &nb) || !rtp_range_ok(r->node_offset, nb, s->size) ||
            !rtp_mul_ok(r->triangle_count, 12, &tb) || !rtp_range_ok(r->triangle_offset, tb, s->size) ||
            (r->node_offset < sizeof *r) || (r->triangle_offset < r->node_offset + nb))
            return BAD("%s: hierarchy %u: node or triangle array outside its section", name, hk);
        if (r->triangle_count != m->triangle_count)
            return BAD("%s: hierarchy %u: %u triangles, scene has %u", name, hk, r->triangle_count, m->triangle_count);
        const uint32_t *tri = (const uint32_t *)(base + r->triangle_offset);
        const uint64_t q = first_at_least(tri, (uint64_t)r->triangle_count * 3, nv);
        if (q < (uint64_t)r->triangle_count * 3)
            return BAD("%s: hierarchy %u: triangle %llu: vertex %u out of range (%llu vertices)", name, hk,
                       (unsigned long long)(q / 3), tri[q], (unsigned long long)nv);
        if ((st = validate_nodes(name, hk, r, base + r->node_offset, err))) return st;
        p->hier[hk].rec = r;
        p->hier[hk].nodes = base + r->node_offset;
        p->hier[hk].triangles = tri;
        hk++;
    }
    p->hier_count = hk;
    /* end_frame: the next start_frame of the same kind, or frame_count. */
    for (uint32_t i = 0; i < hk; i++) {
        uint32_t want = (uint32_t)nf;
        for (uint32_t j = i + 1; j < hk; j++)
            if (p->hier[j].rec->kind == p->hier[i].rec->kind) {
                want = p->hier[j].rec->start_frame;
                break;
            }
        if (p->hier[i].rec->end_frame != want)
            return BAD("%s: hierarchy %u: end_frame %u, the next keyframe of its kind is %u", name, i,
                       p->hier[i].rec->end_frame, want);
    }
    return RTP_OK;
#undef SEC
#undef SECSIZE
}

rtp_status rtp_pack_open_memory(const void *data, size_t size, const char *name, rtp_pack **out, rtp_error *err)
{
    *out = NULL;
    if ((uintptr_t)data % RTP_ALIGN) return rtp_fail(err, RTP_ERR_USAGE, "%s: buffer not 64-byte aligned", name);
    rtp_pack *p = calloc(1, sizeof *p);
    if (!p) return rtp_fail(err, RTP_ERR_NOMEM, "%s: out of memory", name);
    p->data = data;
    p->size = size;
    rtp_status st = validate(p, name, err);
    if (st) {
        rtp_pack_close(p);
        return st;
    }
    *out = p;
    return RTP_OK;
}

rtp_status rtp_pack_open(const char *path, rtp_pack **out, rtp_error *err)
{
    *out = NULL;
    /* The shared gate: only a regular file, and never a block on a FIFO. */
    int fd;
    uint64_t fsize;
    rtp_status ost = rtp_open_regular(path, &fd, &fsize, err);
    if (ost) return ost;
    if (fsize > SIZE_MAX) {
        close(fd);
        return rtp_fail(err, RTP_ERR_NOMEM, "%s: %llu bytes cannot be mapped", path, (unsigned long long)fsize);
    }
    size_t size = (size_t)fsize;
    if (size == 0) {
        close(fd);
        return rtp_fail(err, RTP_ERR_INVALID, "%s: byte 0: empty file", path);
    }
    /* MAP_POPULATE: validation reads every byte (checksums), so the page
     * tables are filled in one call instead of fault by fault (the 1M grid's
     * 50 MB: 27 ms to open instead of 30 in a fresh process here). read()
     * into huge pages opened in 17 ms and traces with fewer TLB misses, but
     * its first 50 MB of huge pages after a while idle took 89 ms (the
     * kernel compacting memory), and the copy is not evictable page cache:
     * not worth it. */
    void *map = mmap(NULL, size, PROT_READ, MAP_PRIVATE | MAP_POPULATE, fd, 0);
    close(fd);
    if (map == MAP_FAILED) return rtp_fail(err, RTP_ERR_IO, "%s: cannot map: %s", path, strerror(errno));
    rtp_status st = rtp_pack_open_memory(map, size, path, out, err);
    if (st) {
        munmap(map, size);
        return st;
    }
    (*out)->mapped = 1;
    return RTP_OK;
}

void rtp_pack_close(rtp_pack *p)
{
    if (!p) return;
    if (p->mapped) munmap((void *)p->data, p->size);
    free(p->hier);
    free(p);
}

const rtp_meta *rtp_pack_meta(const rtp_pack *p) { return p->meta; }
const rtp_object_rec *rtp_pack_objects(const rtp_pack *p) { return p->objects; }
const char *rtp_pack_string(const rtp_pack *p, uint32_t off) { return off < p->strings_size ? p->strings + off : ""; }
const float *rtp_pack_base_positions(const rtp_pack *p) { return p->base; }
const float *rtp_pack_frame_bounds(const rtp_pack *p, uint32_t f) { return p->frame_bounds + (size_t)f * 6; }
uint32_t rtp_pack_hierarchy_count(const rtp_pack *p) { return p->hier_count; }
rtp_hierarchy_view rtp_pack_hierarchy(const rtp_pack *p, uint32_t i) { return p->hier[i]; }
uint32_t rtp_pack_section_count(const rtp_pack *p) { return p->hdr ? p->hdr->section_count : 0; }
const rtp_section *rtp_pack_section(const rtp_pack *p, uint32_t i) { return &p->dir[i]; }
uint64_t rtp_pack_file_size(const rtp_pack *p) { return p->size; }
uint32_t rtp_pack_camera_count(const rtp_pack *p) { return p->camera_count; }
uint32_t rtp_pack_topology_object_count(const rtp_pack *p) { return p->topo_count; }

int rtp_pack_find_hierarchy(const rtp_pack *p, rtp_hier_kind kind, uint32_t frame)
{
    int best = -1;
    for (uint32_t i = 0; i < p->hier_count; i++)
        if (p->hier[i].rec->kind == (uint32_t)kind && p->hier[i].rec->start_frame <= frame)
            if (best < 0 || p->hier[i].rec->start_frame >= p->hier[best].rec->start_frame) best = (int)i;
    return best;
}

const char *rtp_pack_camera(const rtp_pack *p, uint32_t i, uint32_t frame, float out[10])
{
    rtp_camera_rec r;
    memcpy(&r, p->cameras + (size_t)i * sizeof r, sizeof r);
    memcpy(out, p->cameras + r.data_offset + (size_t)frame * 40, 40);
    return rtp_pack_string(p, r.name_string);
}

void rtp_pack_topology_frame(const rtp_pack *p, uint32_t object, uint32_t frame, uint32_t *vertex_count,
                             const float **positions, uint32_t *triangle_count, const uint32_t **triangles)
{
    const uint8_t *rec = p->topo + 8 + ((size_t)object * p->meta->frame_count + frame) * 16;
    uint64_t off;
    memcpy(&off, rec, 8);
    memcpy(vertex_count, rec + 8, 4);
    memcpy(triangle_count, rec + 12, 4);
    *positions = (const float *)(p->topo + off);
    *triangles = (const uint32_t *)(p->topo + off + (size_t)*vertex_count * 12);
}

const rtp_frame_rec *rtp_pack_frame(const rtp_pack *p, uint32_t f) { return &p->frames[f]; }
uint64_t rtp_pack_frame_data_size(const rtp_pack *p) { return p->frame_data_size; }

/* Index of the first vertex of v[0 .. n) outside box b widened by w on
 * every side (or not finite), or n. */
static uint64_t first_outside(const float *v, uint64_t n, const float b[6], double w)
{
    double lo[3], hi[3];
    widen_box(b, w, lo, hi);
    for (uint64_t i = 0; i < n; i++)
        for (int k = 0; k < 3; k++)
            if (!(v[i * 3 + k] >= lo[k] && v[i * 3 + k] <= hi[k])) return i;
    return n;
}

rtp_status rtp_pack_check_frame_bounds(const rtp_pack *p, uint32_t frame, const float *positions, rtp_error *err)
{
    const rtp_meta *m = p->meta;
    const float *b = p->frame_bounds + (size_t)frame * 6;
    for (uint32_t i = 0; i < m->object_count; i++) {
        const rtp_object_rec *o = &p->objects[i];
        if (o->cls == RTP_CLASS_STATIC) continue; /* checked against every frame's box at open */
        uint32_t n = o->vertex_count, tr;
        const float *v;
        const uint32_t *t;
        if (o->cls == RTP_CLASS_TOPOLOGY) rtp_pack_topology_frame(p, o->slot, frame, &n, &v, &tr, &t);
        else v = positions + (size_t)o->first_vertex * 3;
        const uint64_t q = first_outside(v, n, b, m->max_error);
        if (q < n && o->cls == RTP_CLASS_DEFORMING &&
            !(isfinite(v[q * 3]) && isfinite(v[q * 3 + 1]) && isfinite(v[q * 3 + 2])))
            return rtp_frame_not_finite(err, frame, i, q);
        if (q < n)
            return rtp_fail(err, RTP_ERR_INVALID,
                            "FRAME_BOUNDS: frame %u: object %u: vertex %llu (%g, %g, %g) outside the frame's box "
                            "[%g %g %g, %g %g %g] widened by max_error %g",
                            frame, i, (unsigned long long)q, v[q * 3], v[q * 3 + 1], v[q * 3 + 2], b[0], b[1], b[2], b[3],
                            b[4], b[5], m->max_error);
    }
    return RTP_OK;
}
