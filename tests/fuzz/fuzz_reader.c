/* fuzz_reader.c - libFuzzer target for the .rtpack reader: the bytes are
 * copied into a 64-byte aligned buffer (the reader's contract), opened with
 * rtp_pack_open_memory, and when they pass validation every accessor a
 * player uses is exercised: every frame decoded (sequentially, plus a few
 * random seeks), stored normals decoded, every hierarchy's nodes and
 * triangles touched, cameras and topology frames read. Built by
 * tests/fuzz/run.sh (clang, libFuzzer, ASan, UBSan) and, with replay_main.c,
 * as the ctest fuzz_replay (any compiler). */
#include "rtpack.h"

#include <stdint.h>
#include <stdlib.h>
#include <string.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static volatile uint32_t sink;

/* A float's bits: converting an out-of-range float to an integer is UB. */
static uint32_t fbits(float x)
{
    uint32_t b;
    memcpy(&b, &x, 4);
    return b;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    size_t cap = (size + 63) / 64 * 64 + 64;
    uint8_t *buf = aligned_alloc(64, cap);
    if (!buf) return 0;
    if (size) memcpy(buf, data, size);
    rtp_pack *p = NULL;
    rtp_error err = {0};
    if (rtp_pack_open_memory(buf, size, "fuzz", &p, &err) == RTP_OK) {
        const rtp_meta *m = rtp_pack_meta(p);
        float *pos = malloc((size_t)m->vertex_count * 12 + 16);
        rtp_frame_decoder *d = NULL;
        if (pos && rtp_frame_decoder_create(p, &d, &err) == RTP_OK) {
            for (uint32_t f = 0; f < m->frame_count; f++) {
                rtp_error e = {0};
                if (rtp_frame_decoder_decode(d, f, pos, &e) == RTP_OK && m->vertex_count) {
                    uint32_t bits;
                    memcpy(&bits, pos + (size_t)(f % m->vertex_count) * 3, 4);
                    sink += bits;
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
                if (rtp_pack_decode_normals(p, f, pos, &e) == RTP_OK && m->vertex_count) sink += fbits(pos[0]);
            }
        free(pos);
        for (uint32_t i = 0; i < rtp_pack_hierarchy_count(p); i++) {
            rtp_hierarchy_view h = rtp_pack_hierarchy(p, i);
            size_t ns = h.rec->kind == RTP_HIER_SKD ? sizeof(rtp_skd_node) : sizeof(rtp_bvh_node);
            const uint8_t *nb = h.nodes;
            for (size_t k = 0; k < (size_t)h.rec->node_count * ns; k += 7) sink += nb[k];
            for (size_t k = 0; k < (size_t)h.rec->triangle_count * 3; k++) sink += h.triangles[k];
            sink += (uint32_t)rtp_pack_find_hierarchy(p, (rtp_hier_kind)h.rec->kind, h.rec->start_frame);
        }
        for (uint32_t c = 0; c < rtp_pack_camera_count(p); c++) {
            float cv[10];
            for (uint32_t f = 0; f < m->frame_count; f++) sink += fbits(rtp_pack_camera(p, c, f, cv)[0]);
        }
        for (uint32_t o = 0; o < rtp_pack_topology_object_count(p); o++)
            for (uint32_t f = 0; f < m->frame_count; f++) {
                uint32_t nv, nt;
                const float *tp;
                const uint32_t *tt;
                rtp_pack_topology_frame(p, o, f, &nv, &tp, &nt, &tt);
                for (uint32_t k = 0; k < nt * 3; k++) sink += tt[k];
                if (nv) sink += fbits(tp[0]);
            }
        for (uint32_t i = 0; i < m->object_count; i++) sink += (uint32_t)rtp_pack_string(p, rtp_pack_objects(p)[i].name_string)[0];
        rtp_pack_close(p);
    }
    free(buf);
    return 0;
}
