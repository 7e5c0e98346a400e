/* fuzz_pack.c - see fuzz_pack.h. */
#include "fuzz_pack.h"

#include <stdlib.h>
#include <string.h>
#include <xxhash.h>

static volatile uint32_t sink;

void fuzz_sink(uint32_t v) { sink += v; }

/* A float's bits: converting an out-of-range float to an integer is UB. */
uint32_t fuzz_fbits(float x)
{
    uint32_t b;
    memcpy(&b, &x, 4);
    return b;
}

uint8_t *fuzz_aligned_copy(const uint8_t *data, size_t size)
{
    size_t cap = (size + 63) / 64 * 64 + 64;
    uint8_t *buf = aligned_alloc(64, cap);
    if (!buf) return NULL;
    memset(buf, 0, cap);
    if (size) memcpy(buf, data, size);
    return buf;
}

void fuzz_reseal(uint8_t *buf, size_t size)
{
    rtp_header h;
    if (size < sizeof h) return;
    memcpy(&h, buf, sizeof h);
    h.file_size = size;
    /* The directory: subtraction-form bounds on file-controlled numbers.
     * Entries are copied out and back (the offset may be any multiple of
     * 1; the reader refuses unaligned ones later). */
    const uint64_t dir = h.directory_offset, n = h.section_count;
    if (dir >= sizeof h && dir <= size && n <= (size - dir) / sizeof(rtp_section)) {
        for (uint64_t i = 0; i < n; i++) {
            rtp_section s;
            memcpy(&s, buf + dir + i * sizeof s, sizeof s);
            if (s.offset > size || s.size > size - s.offset) continue;
            s.checksum = XXH3_64bits(buf + s.offset, (size_t)s.size);
            memcpy(buf + dir + i * sizeof s + offsetof(rtp_section, checksum), &s.checksum, 8);
        }
        h.directory_checksum = XXH3_64bits(buf + dir, (size_t)(n * sizeof(rtp_section)));
    }
    memcpy(buf, &h, sizeof h);
    h.header_checksum = XXH3_64bits(buf, offsetof(rtp_header, header_checksum));
    memcpy(buf + offsetof(rtp_header, header_checksum), &h.header_checksum, 8);
}

void fuzz_sweep(rtp_pack *p)
{
    rtp_error err = {0};
    const rtp_meta *m = rtp_pack_meta(p);
    float *pos = malloc((size_t)m->vertex_count * 12 + 16);
    rtp_frame_decoder *d = NULL;
    if (pos && rtp_frame_decoder_create(p, &d, &err) == RTP_OK) {
        for (uint32_t f = 0; f < m->frame_count; f++) {
            rtp_error e = {0};
            if (rtp_frame_decoder_decode(d, f, pos, &e) == RTP_OK && m->vertex_count) {
                uint32_t bits;
                memcpy(&bits, pos + (size_t)(f % m->vertex_count) * 3, 4);
                fuzz_sink(bits);
            }
        }
        /* Seeks backwards restart chains. */
        for (uint32_t f = m->frame_count; f-- > 0 && f + 4 > m->frame_count;) {
            rtp_error e = {0};
            (void)rtp_frame_decoder_decode(d, f, pos, &e);
            (void)rtp_pack_decode_frame(p, f, pos, &e);
        }
    }
    rtp_frame_decoder_free(d);
    if (pos && rtp_pack_has_normals(p))
        for (uint32_t f = 0; f < m->frame_count; f++) {
            rtp_error e = {0};
            if (rtp_pack_decode_normals(p, f, pos, &e) == RTP_OK && m->vertex_count) fuzz_sink(fuzz_fbits(pos[0]));
        }
    free(pos);
    for (uint32_t i = 0; i < rtp_pack_hierarchy_count(p); i++) {
        rtp_hierarchy_view h = rtp_pack_hierarchy(p, i);
        size_t ns = h.rec->kind == RTP_HIER_SKD ? sizeof(rtp_skd_node) : sizeof(rtp_bvh_node);
        const uint8_t *nb = h.nodes;
        for (size_t k = 0; k < (size_t)h.rec->node_count * ns; k += 7) fuzz_sink(nb[k]);
        for (size_t k = 0; k < (size_t)h.rec->triangle_count * 3; k++) fuzz_sink(h.triangles[k]);
        fuzz_sink((uint32_t)rtp_pack_find_hierarchy(p, (rtp_hier_kind)h.rec->kind, h.rec->start_frame));
    }
    for (uint32_t c = 0; c < rtp_pack_camera_count(p); c++) {
        float cv[10];
        for (uint32_t f = 0; f < m->frame_count; f++) fuzz_sink(fuzz_fbits(rtp_pack_camera(p, c, f, cv)[0]));
    }
    for (uint32_t o = 0; o < rtp_pack_topology_object_count(p); o++)
        for (uint32_t f = 0; f < m->frame_count; f++) {
            uint32_t nv, nt;
            const float *tp;
            const uint32_t *tt;
            rtp_pack_topology_frame(p, o, f, &nv, &tp, &nt, &tt);
            for (uint32_t k = 0; k < nt * 3; k++) fuzz_sink(tt[k]);
            if (nv) fuzz_sink(fuzz_fbits(tp[0]));
        }
    for (uint32_t i = 0; i < m->object_count; i++)
        fuzz_sink((uint32_t)rtp_pack_string(p, rtp_pack_objects(p)[i].name_string)[0]);
}
