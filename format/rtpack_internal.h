/* rtpack_internal.h - the reader handle's layout, shared by the reader
 * (rtpack_read.c, which fills it from a validated mapping), the writer
 * (rtpack_write.c, which fills it over its in-memory sections so the compiler
 * decodes exactly what a player will) and the frame codec (frame_codec.c).
 * Not installed; not part of the API. */
#ifndef RTPACK_INTERNAL_H
#define RTPACK_INTERNAL_H

#include "rtpack.h"

#include <math.h>

struct rtp_pack {
    const uint8_t *data;
    size_t size;
    int mapped;
    const rtp_header *hdr;
    const rtp_section *dir;
    const rtp_meta *meta;
    const char *strings;
    uint64_t strings_size;
    const rtp_object_rec *objects;
    const float *base;
    const float *frame_bounds;
    const float *transforms;
    const rtp_frame_rec *frames;
    const uint8_t *frame_data;
    uint64_t frame_data_size;
    const uint8_t *cameras;
    uint32_t camera_count;
    const uint8_t *topo;
    uint32_t topo_count;
    uint32_t hier_count;
    rtp_hierarchy_view *hier;
    uint32_t max_usize;       /* largest frame block usize: decoder scratch size */
    const uint8_t *normals;   /* NORMALS section, or NULL */
};

/* The meshopt vertex codec stream's first byte: tag 0xA, version 0. A reader
 * refuses other versions (RTP_ERR_UNSUPPORTED) rather than misdecode. */
#define RTP_MESHOPT_HEADER 0xA0u
/* Largest grid coordinate of QUANTIZED frames: |q| < 2^29 keeps
 * step * q exact in binary64 (24 + 29 bits), so decoding is bit-identical
 * with or without FMA contraction, on every IEEE-754 machine. */
#define RTP_GRID_MAX 0x1FFFFFFFu

/* Decoding of a grid coordinate: part of the format, never change. */
static inline float rtp_grid_decode(float origin, float step, uint32_t q)
{
    return (float)((double)origin + (double)step * (double)(int32_t)q);
}

/* The QUANTIZED grid of a scene, as META stores it. One owner makes it
 * (grid_choose in rtpack_write.c) and it travels by value; every
 * quantization, the frame codec's and the static objects' snap alike, is
 * rtp_grid_quantize. */
typedef struct rtp_grid {
    float origin[3];
    float step; /* > 0 */
} rtp_grid;

static inline uint32_t rtp_grid_quantize(rtp_grid g, int axis, float p)
{
    const double x = floor(((double)p - (double)g.origin[axis]) / (double)g.step + 0.5);
    return x <= 0 ? 0u : x >= RTP_GRID_MAX ? RTP_GRID_MAX : (uint32_t)x;
}

/* Bytes per meshopt vertex of a QUANTIZED/LOSSLESS block of value width
 * code w (rtp_frame_rec.flags bits 1-2): 12 (u32 x, y, z), 8 (u16 x, y, z,
 * zero u16), 4 (u8 x, y, z, zero u8). The vertex codec needs multiples of 4,
 * hence the zero pad; w = 3 is invalid (0 returned). */
static inline uint32_t rtp_frame_stride(uint32_t w) { return w == 0 ? 12u : w == 1 ? 8u : w == 2 ? 4u : 0u; }

/* Upper bound of a frame block's meshopt stream (deforming_vertex_count
 * vertices of `stride` bytes); frame records claiming more are refused at
 * open. */
size_t rtp_frame_block_bound(uint32_t vertex_count, uint32_t stride);

/* Writer side of frame_codec.c: encodes frame_count frames of dv deforming
 * vertices (get() fills dv * 3 floats of frame f) into table (frame_count
 * records) and a malloc'd FRAME_DATA buffer. Deterministic. */
typedef struct rtp_frame_params {
    uint32_t encoding;        /* rtp_frame_encoding */
    rtp_grid grid;            /* QUANTIZED only */
    uint32_t gop;             /* >= 1 */
    int no_zstd;
    /* Deforming objects in slot order: their vertex span in the frame data
     * and the row distance RTP_FRAME_ROWS blocks would predict from (0 =
     * none); delta blocks are coded with and without it, the smaller kept. */
    uint32_t span_count;
    const struct rtp_row_span { uint32_t first, count, row; } *spans;
} rtp_frame_params;
/* The row distance worth trying for an object (0 = none): among the most
 * frequent index differences of its triangles' edges, the one that best
 * predicts the motion of a few sampled frames (the 2D predictor of
 * FORMAT.md "FRAME_DATA"); positions frame-major, vc vertices a frame. */
uint32_t rtp_row_length_choose(const uint32_t *tri, uint32_t tc, const float *positions, uint32_t vc, uint32_t frames);
rtp_status rtp_frames_encode(const rtp_frame_params *prm, uint32_t frame_count, uint32_t dv,
                             void (*get)(void *ctx, uint32_t frame, float *out), void *ctx, rtp_frame_rec *table,
                             uint8_t **data, uint64_t *data_size, uint32_t *max_usize, rtp_error *err);

/* frame_codec.c: the error of a decoded coordinate that is not finite
 * (RAW or LOSSLESS frames), one text for the decoder's own check and for
 * rtp_pack_check_frame_bounds, which finds it in the same pass as a
 * vertex outside the box. */
rtp_status rtp_frame_not_finite(rtp_error *err, uint32_t frame, uint32_t object, uint64_t vertex);

/* normals.c: the NORMALS section's bytes for a classified scene (nv
 * fixed-topology vertices, dv of them deforming), and its validation. */
rtp_status rtp_normals_encode(const rtp_scene *s, uint32_t nv, uint32_t dv, int no_zstd, uint8_t **data,
                              uint64_t *size, rtp_error *err);
rtp_status rtp_normals_validate(const uint8_t *sec, uint64_t size, const rtp_meta *m, const char *name,
                                int *usable, rtp_error *err);

#endif
