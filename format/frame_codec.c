/* frame_codec.c - per-frame vertex data of deforming objects: encoding
 * (writer side) and decoding (rtp_pack_decode_frame, rtp_frame_decoder).
 *
 * The stored values are one uint32 per coordinate, three per vertex, in
 * FRAME_DATA order (deforming objects by `slot`):
 *   QUANTIZED: q = round((p - grid_origin) / grid_step), one grid for the
 *              whole scene, so vertices that coincide in the source coincide
 *              after decoding; decoded p' = rtp_grid_decode(origin, step, q).
 *   LOSSLESS:  the IEEE-754 bit pattern of p (bit-exact round trip).
 * An INTRA block stores the values; a DELTA block stores zigzag(value -
 * previous decoded value) with uint32 wrap-around. Integer arithmetic is
 * exact, so "against the previous decoded frame" and "against the previous
 * source frame" are the same integers: the error of every frame is only its
 * own rounding, it never drifts along a chain. Each block is a meshopt vertex
 * codec stream (12-byte vertices), wrapped in a zstd frame when that made it
 * at least RTP_ZSTD_GAIN smaller. RAW blocks are float32 xyz, uncoded.
 * FORMAT.md specifies all of this; the constants marked "format" must never
 * change. */
#include "rtpack_internal.h"

#include <math.h>
#include <meshoptimizer.h>
#include <stdlib.h>
#include <string.h>
#include <zstd.h>

/* Writer policy (not format): zstd level and the gain required to keep it. */
#define RTP_ZSTD_LEVEL 9
#define RTP_ZSTD_GAIN_NUM 19 /* keep zstd when zsize <= 19/20 of the meshopt size */
#define RTP_ZSTD_GAIN_DEN 20

size_t rtp_frame_block_bound(uint32_t vertex_count)
{
    return meshopt_encodeVertexBufferBound(vertex_count, 12);
}

/* format: zigzag of a wrapped uint32 difference. */
static inline uint32_t zz_enc(uint32_t d) { return (d << 1) ^ (0u - (d >> 31)); }
static inline uint32_t zz_dec(uint32_t z) { return (z >> 1) ^ (0u - (z & 1u)); }

const char *rtp_frame_encoding_name(uint32_t e)
{
    switch (e) {
    case RTP_FRAME_RAW: return "raw";
    case RTP_FRAME_QUANTIZED: return "quantized";
    case RTP_FRAME_LOSSLESS: return "lossless";
    default: return "unknown";
    }
}

/* ---- decoding ------------------------------------------------------------ */

struct rtp_frame_decoder {
    const rtp_pack *p;
    uint32_t *state;   /* values of frame `cur` */
    uint32_t *vals;    /* block scratch */
    uint8_t *zbuf;     /* zstd scratch (max_usize) */
    int64_t cur;       /* non-repeat frame held in state, or -1 */
    uint32_t last_blocks;
};

rtp_status rtp_frame_decoder_create(const rtp_pack *p, rtp_frame_decoder **out, rtp_error *err)
{
    *out = NULL;
    rtp_frame_decoder *d = calloc(1, sizeof *d);
    if (!d) return rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
    size_t n = (size_t)p->meta->deforming_vertex_count * 3;
    d->p = p;
    d->cur = -1;
    if (p->meta->frame_encoding != RTP_FRAME_RAW && n) {
        d->state = malloc(n * 4);
        d->vals = malloc(n * 4);
        d->zbuf = malloc((size_t)p->max_usize + 1);
        if (!d->state || !d->vals || !d->zbuf) {
            rtp_frame_decoder_free(d);
            return rtp_fail(err, RTP_ERR_NOMEM, "out of memory for a frame decoder (%zu coordinates)", n);
        }
    }
    *out = d;
    return RTP_OK;
}

void rtp_frame_decoder_free(rtp_frame_decoder *d)
{
    if (!d) return;
    free(d->state);
    free(d->vals);
    free(d->zbuf);
    free(d);
}

uint32_t rtp_frame_decoder_last_blocks(const rtp_frame_decoder *d) { return d->last_blocks; }

/* Decodes the block of frame f into dst (deforming_vertex_count * 3 values).
 * Safe on hostile blocks: zstd and the meshopt decoder check their input;
 * sizes were validated at open. */
static rtp_status decode_block(const rtp_pack *p, uint32_t f, uint32_t *dst, uint8_t *zbuf, rtp_error *err)
{
    const rtp_frame_rec *fr = &p->frames[f];
    const uint32_t dv = p->meta->deforming_vertex_count;
    const uint8_t *src = p->frame_data + fr->offset;
    size_t n = fr->size;
    if (fr->flags & RTP_FRAME_ZSTD) {
        size_t r = ZSTD_decompress(zbuf, fr->usize, src, n);
        if (ZSTD_isError(r) || r != fr->usize)
            return rtp_fail(err, RTP_ERR_INVALID, "FRAME_DATA: frame %u: zstd block does not decode to %u bytes (%s)", f,
                            fr->usize, ZSTD_isError(r) ? ZSTD_getErrorName(r) : "size mismatch");
        src = zbuf;
        n = r;
    }
    if (n < 1 || (src[0] & 0xF0u) != (RTP_MESHOPT_HEADER & 0xF0u))
        return rtp_fail(err, RTP_ERR_INVALID, "FRAME_DATA: frame %u: not a meshopt vertex stream", f);
    if (src[0] != RTP_MESHOPT_HEADER)
        return rtp_fail(err, RTP_ERR_UNSUPPORTED, "FRAME_DATA: frame %u: meshopt vertex codec version %u not supported", f,
                        src[0] & 0x0Fu);
    if (meshopt_decodeVertexBuffer(dst, dv, 12, src, n) != 0)
        return rtp_fail(err, RTP_ERR_INVALID, "FRAME_DATA: frame %u: meshopt vertex stream does not decode", f);
    return RTP_OK;
}

static void compose(const rtp_pack *p, uint32_t frame, const void *deform, float *out)
{
    const rtp_meta *m = p->meta;
    const float o0 = m->grid_origin[0], o1 = m->grid_origin[1], o2 = m->grid_origin[2], s = m->grid_step;
    for (uint32_t i = 0; i < m->object_count; i++) {
        const rtp_object_rec *o = &p->objects[i];
        float *dst = out + (size_t)o->first_vertex * 3;
        const float *src = p->base + (size_t)o->first_vertex * 3;
        switch (o->cls) {
        case RTP_CLASS_STATIC:
            memcpy(dst, src, (size_t)o->vertex_count * 12);
            break;
        case RTP_CLASS_RIGID: {
            const float *x = p->transforms + ((size_t)frame * m->rigid_count + o->slot) * 12;
            for (uint32_t v = 0; v < o->vertex_count; v++) rtp_xform_point(x, src + (size_t)v * 3, dst + (size_t)v * 3);
            break;
        }
        case RTP_CLASS_DEFORMING: {
            size_t n = (size_t)o->vertex_count * 3;
            if (m->frame_encoding == RTP_FRAME_QUANTIZED) {
                const uint32_t *q = (const uint32_t *)deform + (size_t)o->slot * 3;
                for (size_t k = 0; k < n; k += 3) {
                    dst[k] = rtp_grid_decode(o0, s, q[k]);
                    dst[k + 1] = rtp_grid_decode(o1, s, q[k + 1]);
                    dst[k + 2] = rtp_grid_decode(o2, s, q[k + 2]);
                }
            } else {
                /* RAW floats and LOSSLESS bit patterns are the same bytes. */
                memcpy(dst, (const uint8_t *)deform + (size_t)o->slot * 12, n * 4);
            }
            break;
        }
        default:
            break;
        }
    }
}

rtp_status rtp_frame_decoder_decode(rtp_frame_decoder *d, uint32_t frame, float *out, rtp_error *err)
{
    const rtp_pack *p = d->p;
    const rtp_meta *m = p->meta;
    if (frame >= m->frame_count)
        return rtp_fail(err, RTP_ERR_USAGE, "frame %u out of range (%u frames)", frame, m->frame_count);
    const rtp_frame_rec *fr = &p->frames[frame];
    /* Validated at open: a repeat's ref is a non-repeat frame before it; a
     * delta's ref is the intra frame its chain starts from. */
    uint32_t e = fr->type == RTP_FRAME_REPEAT ? fr->ref : frame;
    d->last_blocks = 0;
    if (m->frame_encoding == RTP_FRAME_RAW || !m->deforming_vertex_count) {
        d->last_blocks = m->deforming_vertex_count ? 1 : 0;
        compose(p, frame, p->frame_data + p->frames[e].offset, out);
        return RTP_OK;
    }
    uint32_t key = p->frames[e].type == RTP_FRAME_INTRA ? e : p->frames[e].ref;
    uint32_t start;
    if (d->cur >= 0 && (uint32_t)d->cur <= e &&
        (p->frames[d->cur].type == RTP_FRAME_INTRA ? (uint32_t)d->cur : p->frames[d->cur].ref) == key) {
        start = (uint32_t)d->cur + 1;
    } else {
        d->cur = -1;
        rtp_status st = decode_block(p, key, d->state, d->zbuf, err);
        if (st) return st;
        d->last_blocks++;
        start = key + 1;
    }
    const size_t n = (size_t)m->deforming_vertex_count * 3;
    for (uint32_t k = start; k <= e; k++) {
        if (p->frames[k].type != RTP_FRAME_DELTA) continue;
        rtp_status st = decode_block(p, k, d->vals, d->zbuf, err);
        if (st) {
            d->cur = -1;
            return st;
        }
        d->last_blocks++;
        uint32_t *s = d->state;
        const uint32_t *v = d->vals;
        for (size_t i = 0; i < n; i++) s[i] += zz_dec(v[i]);
    }
    d->cur = e;
    compose(p, frame, d->state, out);
    return RTP_OK;
}

rtp_status rtp_pack_decode_frame(const rtp_pack *p, uint32_t frame, float *out, rtp_error *err)
{
    rtp_frame_decoder *d;
    rtp_status st = rtp_frame_decoder_create(p, &d, err);
    if (st) return st;
    st = rtp_frame_decoder_decode(d, frame, out, err);
    rtp_frame_decoder_free(d);
    return st;
}

/* ---- encoding ------------------------------------------------------------ */

typedef struct obuf {
    uint8_t *data;
    size_t size, cap;
} obuf;

static int obuf_put(obuf *b, const void *src, size_t n, size_t align)
{
    size_t pad = (align - b->size % align) % align;
    size_t need = b->size + pad + n;
    if (need > b->cap) {
        size_t cap = b->cap ? b->cap : 4096;
        while (cap < need) cap *= 2;
        uint8_t *d = realloc(b->data, cap);
        if (!d) return 0;
        b->data = d;
        b->cap = cap;
    }
    if (pad) memset(b->data + b->size, 0, pad);
    if (n) memcpy(b->data + b->size + pad, src, n);
    b->size = need;
    return 1;
}

rtp_status rtp_frames_encode(const rtp_frame_params *prm, uint32_t frame_count, uint32_t dv,
                             void (*get)(void *ctx, uint32_t frame, float *out), void *ctx, rtp_frame_rec *table,
                             uint8_t **data_out, uint64_t *data_size, uint32_t *max_usize, rtp_error *err)
{
    const size_t n = (size_t)dv * 3;
    const size_t bound = rtp_frame_block_bound(dv);
    const size_t zbound = ZSTD_compressBound(bound);
    float *pos = malloc(n * 4 + 16);
    uint32_t *cur = malloc(n * 4 + 16), *prev = malloc(n * 4 + 16), *vals = malloc(n * 4 + 16);
    uint8_t *mbuf = malloc(bound + 16), *zbuf = malloc(zbound + 16);
    ZSTD_CCtx *zc = ZSTD_createCCtx();
    obuf out = {0};
    rtp_status st = RTP_OK;
    *data_out = NULL;
    *data_size = 0;
    *max_usize = 0;
    if (!pos || !cur || !prev || !vals || !mbuf || !zbuf || !zc) st = rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
    const uint32_t gop = prm->gop ? prm->gop : 1;
    uint32_t chain = 0, last_intra = 0, last_stored = 0;
    int have_prev = 0;
    for (uint32_t f = 0; f < frame_count && !st; f++) {
        rtp_frame_rec *fr = &table[f];
        memset(fr, 0, sizeof *fr);
        get(ctx, f, pos);
        if (prm->encoding == RTP_FRAME_QUANTIZED) {
            for (size_t i = 0; i < n; i++) {
                double x = floor(((double)pos[i] - prm->origin[i % 3]) / prm->step + 0.5);
                cur[i] = x <= 0 ? 0u : x >= RTP_GRID_MAX ? RTP_GRID_MAX : (uint32_t)x;
            }
        } else {
            memcpy(cur, pos, n * 4);
        }
        if (have_prev && memcmp(cur, prev, n * 4) == 0) {
            fr->type = RTP_FRAME_REPEAT;
            fr->ref = last_stored;
            continue;
        }
        int intra = !have_prev || chain >= gop || prm->encoding == RTP_FRAME_RAW;
        const uint8_t *block = NULL;
        size_t bsize = 0, usize = 0;
        if (prm->encoding == RTP_FRAME_RAW) {
            block = (const uint8_t *)cur;
            bsize = usize = n * 4;
        } else if (n) {
            if (intra) memcpy(vals, cur, n * 4);
            else
                for (size_t i = 0; i < n; i++) vals[i] = zz_enc(cur[i] - prev[i]);
            usize = meshopt_encodeVertexBuffer(mbuf, bound, vals, dv, 12);
            if (!usize) {
                st = rtp_fail(err, RTP_ERR_RUNTIME, "frame %u: meshopt vertex encoding failed", f);
                break;
            }
            block = mbuf;
            bsize = usize;
            if (!prm->no_zstd) {
                size_t z = ZSTD_compressCCtx(zc, zbuf, zbound, mbuf, usize, RTP_ZSTD_LEVEL);
                if (!ZSTD_isError(z) && z * RTP_ZSTD_GAIN_DEN <= usize * RTP_ZSTD_GAIN_NUM) {
                    block = zbuf;
                    bsize = z;
                    fr->flags = RTP_FRAME_ZSTD;
                }
            }
        }
        if (bsize > UINT32_MAX || usize > UINT32_MAX) {
            st = rtp_fail(err, RTP_ERR_UNSUPPORTED, "frame %u: block of %zu bytes exceeds 4 GiB", f, bsize);
            break;
        }
        if (!obuf_put(&out, block, bsize, 4)) {
            st = rtp_fail(err, RTP_ERR_NOMEM, "out of memory for frame data");
            break;
        }
        fr->offset = out.size - bsize;
        fr->size = (uint32_t)bsize;
        fr->usize = (uint32_t)usize;
        if (usize > *max_usize) *max_usize = (uint32_t)usize;
        if (intra) {
            fr->type = RTP_FRAME_INTRA;
            fr->ref = f;
            last_intra = f;
            chain = 1;
        } else {
            fr->type = RTP_FRAME_DELTA;
            fr->ref = last_intra;
            chain++;
        }
        last_stored = f;
        uint32_t *t = prev;
        prev = cur;
        cur = t;
        have_prev = 1;
    }
    free(pos);
    free(cur);
    free(prev);
    free(vals);
    free(mbuf);
    free(zbuf);
    ZSTD_freeCCtx(zc);
    if (st) {
        free(out.data);
        return st;
    }
    *data_out = out.data;
    *data_size = out.size;
    return RTP_OK;
}
