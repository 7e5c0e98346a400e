/* frame_codec.c - per-frame vertex data of deforming objects: encoding
 * (writer side) and decoding (rtp_pack_decode_frame, rtp_frame_decoder).
 *
 * The stored values are one uint32 per coordinate, three per vertex, in
 * FRAME_DATA order (deforming objects by `slot`):
 *   QUANTIZED: q = round((p - grid_origin) / grid_step), one grid for the
 *              whole scene, so vertices that coincide in the source coincide
 *              after decoding; decoded p' = rtp_grid_decode(origin, step, q).
 *   LOSSLESS:  the IEEE-754 bit pattern of p (bit-exact round trip).
 * An INTRA block stores the values; a DELTA block stores the differences
 * value - previous decoded value, with uint32 wrap-around: as two's
 * complement at the block's width, read sign-extended (RTP_FRAME_SIGNED,
 * what this writer stores), or zigzagged (files written before it). Integer
 * arithmetic is exact, so "against the previous decoded frame" and "against
 * the previous source frame" are the same integers: the error of every frame
 * is only its own rounding, it never drifts along a chain. Each block is a
 * meshopt vertex codec stream, wrapped in a zstd frame when that made it at
 * least RTP_ZSTD_GAIN smaller. The stream stores the values at the narrowest
 * width that holds all of them (u32, u16 or u8: 12-, 8- or 4-byte vertices,
 * the narrow ones padded with a zero to the codec's multiple of 4). Deltas
 * of a moving mesh are small, so most blocks are u8 or u16: the vertex codec
 * then decodes a third or two thirds of the bytes, and its streams are
 * smaller before zstd (no all-zero high-byte channels). Two's complement
 * rather than zigzag because the codec predicts each byte from the previous
 * vertex's: the low byte then codes the difference between neighbours'
 * motions exactly, where zigzag scrambles it whenever the sign changes
 * (7% smaller files on the cloth, 24% before zstd). A WRAPPED u8 block holds
 * only the low bytes of 16-bit differences; the decoder recovers the rest
 * along each axis, since neighbouring vertices move alike (unwrap_u8), so
 * differences of a few hundred steps still code at one byte. A ROWS block
 * stores, in each deforming object with a row_length L, every value from
 * the object's L-th vertex on minus the one L vertices earlier (rows_undo
 * adds it back): on meshes whose
 * vertices come in rows the codec's own previous-vertex prediction then
 * completes a 2D one, the second difference of the motion across and along
 * the rows (20% smaller frames on the twist, 16% on the cloth).
 * RAW blocks are float32 xyz, uncoded.
 * FORMAT.md specifies all of this; the constants marked "format" must never
 * change. */
#include "rtpack_internal.h"

#include <math.h>
#include <meshoptimizer.h>
#if defined(__AVX2__) && !defined(RTPACK_NO_SIMD)
#include <immintrin.h>
#define RTP_CODEC_AVX2 1
#endif
#include <stdlib.h>
#include <string.h>
#include <zstd.h>

/* Writer policy (not format): zstd level and the gain required to keep it.
 * zstd's decode adds 19-170% to a frame's decode time (cloth, twist,
 * CesiumMan, sydney in bench_format --data), so it earns its place only
 * where it removes a fifth of the bytes (FORMAT.md "Blocks"). */
#define RTP_ZSTD_LEVEL 9
#define RTP_ZSTD_GAIN_NUM 4 /* keep zstd when zsize <= 4/5 of the meshopt size */
#define RTP_ZSTD_GAIN_DEN 5

size_t rtp_frame_block_bound(uint32_t vertex_count, uint32_t stride)
{
    return stride ? meshopt_encodeVertexBufferBound(vertex_count, stride) : 0;
}

/* How a block's values meet the state: replace it (intra) or add to it
 * (delta, zigzagged or sign-extended from the block's width). */
enum { APPLY_INTRA = 0, APPLY_ZIGZAG = 1, APPLY_SIGNED = 2 };

/* A u32 difference (two's complement) as the signed value it stands for,
 * without implementation-defined conversions. */
static inline int64_t as_signed(uint32_t u) { return (int64_t)u - (u >> 31 ? (int64_t)1 << 32 : 0); }

/* format: zigzag of a wrapped uint32 difference (files without SIGNED). */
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
    uint8_t *vals;     /* block scratch: the meshopt vertices (<= 12 bytes each) */
    uint8_t *zbuf;     /* zstd scratch (max_usize) */
    void *mem;         /* one rtp_big_alloc holding state, vals and zbuf */
    ZSTD_DCtx *zctx;   /* kept: ZSTD_decompress would allocate and set up one per block */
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
        /* One buffer, so a first frame touches one huge page where the
         * system gives them rather than a few hundred small ones (the
         * cloth's intra frame: 2.3 -> 0.x ms, nearly all page faults). */
        const size_t sn = (n * 4 + 63) & ~(size_t)63;
        d->mem = rtp_big_alloc(2 * sn + (size_t)p->max_usize + 1);
        if (d->mem) {
            d->state = d->mem;
            d->vals = (uint8_t *)d->mem + sn;
            d->zbuf = (uint8_t *)d->mem + 2 * sn;
        }
        d->zctx = ZSTD_createDCtx();
        if (!d->mem || !d->zctx) {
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
    rtp_big_free(d->mem);
    ZSTD_freeDCtx(d->zctx);
    free(d);
}

uint32_t rtp_frame_decoder_last_blocks(const rtp_frame_decoder *d) { return d->last_blocks; }

/* Decodes the meshopt stream of frame f's block into dst (deforming_vertex_count
 * vertices of the block's stride). Safe on hostile blocks: zstd and the
 * meshopt decoder check their input; sizes were validated at open. */
static rtp_status decode_block(rtp_frame_decoder *d, uint32_t f, void *dst, rtp_error *err)
{
    const rtp_pack *p = d->p;
    const rtp_frame_rec *fr = &p->frames[f];
    const uint32_t dv = p->meta->deforming_vertex_count;
    const uint32_t stride = rtp_frame_stride((fr->flags & RTP_FRAME_WIDTH_MASK) >> RTP_FRAME_WIDTH_SHIFT);
    const uint8_t *src = p->frame_data + fr->offset;
    size_t n = fr->size;
    if (fr->flags & RTP_FRAME_ZSTD) {
        size_t r = ZSTD_decompressDCtx(d->zctx, d->zbuf, fr->usize, src, n);
        if (ZSTD_isError(r) || r != fr->usize)
            return rtp_fail(err, RTP_ERR_INVALID, "FRAME_DATA: frame %u: zstd block does not decode to %u bytes (%s)", f,
                            fr->usize, ZSTD_isError(r) ? ZSTD_getErrorName(r) : "size mismatch");
        src = d->zbuf;
        n = r;
    }
    if (n < 1 || (src[0] & 0xF0u) != (RTP_MESHOPT_HEADER & 0xF0u))
        return rtp_fail(err, RTP_ERR_INVALID, "FRAME_DATA: frame %u: not a meshopt vertex stream", f);
    if (src[0] != RTP_MESHOPT_HEADER)
        return rtp_fail(err, RTP_ERR_UNSUPPORTED, "FRAME_DATA: frame %u: meshopt vertex codec version %u not supported", f,
                        src[0] & 0x0Fu);
    if (meshopt_decodeVertexBuffer(dst, dv, stride, src, n) != 0)
        return rtp_fail(err, RTP_ERR_INVALID, "FRAME_DATA: frame %u: meshopt vertex stream does not decode", f);
    return RTP_OK;
}

#ifdef RTP_CODEC_AVX2
static inline __m256i zz_dec8(__m256i z)
{
    return _mm256_xor_si256(_mm256_srli_epi32(z, 1), _mm256_sub_epi32(_mm256_setzero_si256(),
                                                                     _mm256_and_si256(z, _mm256_set1_epi32(1))));
}
#endif

/* Quantized grid coordinates q (n values, x y z repeating from x) to floats.
 * The AVX2 path computes exactly rtp_grid_decode: the product step * q is
 * exact in binary64 (|q| < 2^29), so mul + add, fused or not, rounds once,
 * as the scalar expression does; then one rounding to f32. */
static void grid_decode_n(const float org[3], float step, const uint32_t *q, float *dst, size_t n)
{
    size_t k = 0;
#ifdef RTP_CODEC_AVX2
    const __m256d st = _mm256_set1_pd(step);
    const __m256d oa = _mm256_setr_pd(org[0], org[1], org[2], org[0]);
    const __m256d ob = _mm256_setr_pd(org[1], org[2], org[0], org[1]);
    const __m256d oc = _mm256_setr_pd(org[2], org[0], org[1], org[2]);
    for (; k + 12 <= n; k += 12) {
        __m256d a = _mm256_cvtepi32_pd(_mm_loadu_si128((const __m128i *)(q + k)));
        __m256d b = _mm256_cvtepi32_pd(_mm_loadu_si128((const __m128i *)(q + k + 4)));
        __m256d c = _mm256_cvtepi32_pd(_mm_loadu_si128((const __m128i *)(q + k + 8)));
        _mm_storeu_ps(dst + k, _mm256_cvtpd_ps(_mm256_add_pd(_mm256_mul_pd(a, st), oa)));
        _mm_storeu_ps(dst + k + 4, _mm256_cvtpd_ps(_mm256_add_pd(_mm256_mul_pd(b, st), ob)));
        _mm_storeu_ps(dst + k + 8, _mm256_cvtpd_ps(_mm256_add_pd(_mm256_mul_pd(c, st), oc)));
    }
#endif
    for (; k < n; k += 3) {
        dst[k] = rtp_grid_decode(org[0], step, q[k]);
        dst[k + 1] = rtp_grid_decode(org[1], step, q[k + 1]);
        dst[k + 2] = rtp_grid_decode(org[2], step, q[k + 2]);
    }
}

/* Applies a decoded block of narrow vertices (stride 4: u8 x y z pad, 8: u16
 * x y z pad) to the dv * 3 values s: s = value (APPLY_INTRA), s +=
 * zz_dec(value) (APPLY_ZIGZAG) or s += value sign-extended from the width
 * (APPLY_SIGNED); with out (QUANTIZED), also writes the grid-decoded floats of the
 * new values there. Returns the OR of the pad fields, which must be zero (a hostile
 * stream can decode to anything). The AVX2 path takes 8 vertices a step:
 * drops the pads with byte shuffles, widens the 24 values to three vectors
 * of 8 u32 and adds them to 24 consecutive values of s, so no store overlaps
 * a later load (overlapping ones would stall store forwarding every step). */
static uint32_t apply_narrow(uint32_t *s, const uint8_t *v, uint32_t dv, uint32_t stride, int mode,
                             const float org[3], float step, float *out)
{
    uint32_t pad = 0;
    size_t i = 0;
#ifdef RTP_CODEC_AVX2
    __m128i pads = _mm_setzero_si128();
    __m128i w[3];
    /* With out: the 24 new values of a step are also grid-decoded (as
     * grid_decode_n does) while in registers, saving the player a pass over
     * the state. Value 3i + 8k + j (i a multiple of 8) has axis (8k + j) % 3. */
    __m256d od[3][2];
    const __m256d sd = _mm256_set1_pd(step);
    if (out)
        for (int k = 0; k < 3; k++)
            for (int h = 0; h < 2; h++)
                od[k][h] = _mm256_setr_pd(org[(8 * k + 4 * h) % 3], org[(8 * k + 4 * h + 1) % 3],
                                          org[(8 * k + 4 * h + 2) % 3], org[(8 * k + 4 * h + 3) % 3]);
#define RTP_EMIT(x, k)                                                                                              \
    do {                                                                                                         \
        if (out) {                                                                                               \
            float *o_ = out + 3 * i + 8 * (k);                                                                   \
            __m256d a_ = _mm256_cvtepi32_pd(_mm256_castsi256_si128(x));                                          \
            __m256d b_ = _mm256_cvtepi32_pd(_mm256_extracti128_si256((x), 1));                                   \
            _mm_storeu_ps(o_, _mm256_cvtpd_ps(_mm256_add_pd(_mm256_mul_pd(a_, sd), od[k][0])));                 \
            _mm_storeu_ps(o_ + 4, _mm256_cvtpd_ps(_mm256_add_pd(_mm256_mul_pd(b_, sd), od[k][1])));             \
        }                                                                                                        \
    } while (0)
    if (stride == 4) {
        /* Two registers of 4 vertices: bytes 4k+3 are pads. */
        const __m128i pmask = _mm_set1_epi32((int)0xFF000000u);
        const __m128i s0 = _mm_setr_epi8(0, 1, 2, 4, 5, 6, 8, 9, -1, -1, -1, -1, -1, -1, -1, -1);
        const __m128i s1a = _mm_setr_epi8(10, 12, 13, 14, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1);
        const __m128i s1b = _mm_setr_epi8(-1, -1, -1, -1, 0, 1, 2, 4, -1, -1, -1, -1, -1, -1, -1, -1);
        const __m128i s2 = _mm_setr_epi8(5, 6, 8, 9, 10, 12, 13, 14, -1, -1, -1, -1, -1, -1, -1, -1);
        for (; i + 8 <= dv; i += 8) {
            __m128i lo = _mm_loadu_si128((const __m128i *)(v + 4 * i));
            __m128i hi = _mm_loadu_si128((const __m128i *)(v + 4 * i + 16));
            pads = _mm_or_si128(pads, _mm_and_si128(_mm_or_si128(lo, hi), pmask));
            w[0] = _mm_shuffle_epi8(lo, s0);
            w[1] = _mm_or_si128(_mm_shuffle_epi8(lo, s1a), _mm_shuffle_epi8(hi, s1b));
            w[2] = _mm_shuffle_epi8(hi, s2);
            for (int k = 0; k < 3; k++) {
                __m256i x = mode == APPLY_SIGNED ? _mm256_cvtepi8_epi32(w[k]) : _mm256_cvtepu8_epi32(w[k]);
                __m256i *at = (__m256i *)(s + 3 * i + 8 * k);
                if (mode) x = _mm256_add_epi32(_mm256_loadu_si256(at), mode == APPLY_ZIGZAG ? zz_dec8(x) : x);
                _mm256_storeu_si256(at, x);
                RTP_EMIT(x, k);
            }
        }
    } else {
        /* Four registers of 2 vertices: u16 words 3 and 7 are pads. */
        const __m128i pmask = _mm_setr_epi16(0, 0, 0, -1, 0, 0, 0, -1);
        const __m128i cm = _mm_setr_epi8(0, 1, 2, 3, 4, 5, 8, 9, 10, 11, 12, 13, -1, -1, -1, -1);
        for (; i + 8 <= dv; i += 8) {
            __m128i c[4];
            for (int k = 0; k < 4; k++) {
                __m128i r = _mm_loadu_si128((const __m128i *)(v + 8 * i + 16 * k));
                pads = _mm_or_si128(pads, _mm_and_si128(r, pmask));
                c[k] = _mm_shuffle_epi8(r, cm); /* 6 values, words 6-7 zero */
            }
            w[0] = _mm_or_si128(c[0], _mm_slli_si128(c[1], 12));
            w[1] = _mm_or_si128(_mm_srli_si128(c[1], 4), _mm_slli_si128(c[2], 8));
            w[2] = _mm_or_si128(_mm_srli_si128(c[2], 8), _mm_slli_si128(c[3], 4));
            for (int k = 0; k < 3; k++) {
                __m256i x = mode == APPLY_SIGNED ? _mm256_cvtepi16_epi32(w[k]) : _mm256_cvtepu16_epi32(w[k]);
                __m256i *at = (__m256i *)(s + 3 * i + 8 * k);
                if (mode) x = _mm256_add_epi32(_mm256_loadu_si256(at), mode == APPLY_ZIGZAG ? zz_dec8(x) : x);
                _mm256_storeu_si256(at, x);
                RTP_EMIT(x, k);
            }
        }
    }
    pad = (uint32_t)!_mm_testz_si128(pads, pads);
#undef RTP_EMIT
#endif
    for (; i < dv; i++) {
        uint32_t x[4];
        if (stride == 4) {
            for (int k = 0; k < 4; k++) x[k] = v[4 * i + k];
        } else {
            for (int k = 0; k < 4; k++) x[k] = (uint32_t)v[8 * i + 2 * k] | (uint32_t)v[8 * i + 2 * k + 1] << 8;
        }
        pad |= x[3];
        for (int k = 0; k < 3; k++) {
            const uint32_t sx = stride == 4 ? (x[k] ^ 0x80u) - 0x80u : (x[k] ^ 0x8000u) - 0x8000u; /* sign-extend */
            s[3 * i + k] = mode == APPLY_INTRA ? x[k] : s[3 * i + k] + (mode == APPLY_ZIGZAG ? zz_dec(x[k]) : sx);
        }
        if (out) grid_decode_n(org, step, s + 3 * i, out + 3 * i, 3);
    }
    return pad;
}

/* A WRAPPED u8 block (stride 4) to the u16 block of its 16-bit differences
 * (stride 8, at out): t_k = t_(k-3) + sext8(b_k - b_(k-3)) mod 2^16 along
 * each axis, starting from t = 256 h (h the record's wrap_base bytes) and
 * b = 0 before the first vertex (FORMAT.md "FRAME_DATA"). The pad lane
 * follows the same rule from 0: its low byte is the pad byte, and it is zero
 * everywhere when every pad byte is, so apply_narrow's check of the u16
 * pads refuses exactly the blocks with a non-zero pad byte. The AVX2 path takes 4 vertices a
 * step: byte differences to the previous vertex, widened to 16 bits, then a
 * prefix sum over the 4 vertices (8 bytes each) plus the running carry. */
static void unwrap_u8(const uint8_t *v, uint32_t dv, uint32_t base, uint8_t *out)
{
    size_t i = 0;
    uint16_t t[4];
    uint8_t b[4] = {0, 0, 0, 0};
    for (int k = 0; k < 4; k++) t[k] = (uint16_t)(((base >> 8 * k) & 0xFFu) << 8);
#ifdef RTP_CODEC_AVX2
    if (dv >= 4) {
        const __m256i zero = _mm256_setzero_si256();
        __m128i prev = _mm_setzero_si128();
        uint64_t t64 = 0;
        for (int k = 0; k < 4; k++) t64 |= (uint64_t)t[k] << 16 * k;
        __m256i carry = _mm256_set1_epi64x((long long)t64);
        for (; i + 4 <= dv; i += 4) {
            const __m128i cur = _mm_loadu_si128((const __m128i *)(v + 4 * i));
            __m256i x = _mm256_cvtepi8_epi16(_mm_sub_epi8(cur, _mm_alignr_epi8(cur, prev, 12)));
            prev = cur;
            x = _mm256_add_epi16(x, _mm256_slli_si256(x, 8)); /* [v0, v0+v1 | v2, v2+v3] */
            x = _mm256_add_epi16(x, _mm256_blend_epi32(_mm256_permute4x64_epi64(x, 0x50), zero, 0x0F));
            x = _mm256_add_epi16(x, carry);
            carry = _mm256_permute4x64_epi64(x, 0xFF);
            _mm256_storeu_si256((__m256i *)(out + 8 * i), x);
        }
        memcpy(b, v + 4 * (i - 1), 4);
        for (int k = 0; k < 4; k++) t[k] = (uint16_t)(out[8 * (i - 1) + 2 * k] | out[8 * (i - 1) + 2 * k + 1] << 8);
    }
#endif
    for (; i < dv; i++)
        for (int k = 0; k < 4; k++) {
            const uint32_t d8 = (uint8_t)(v[4 * i + k] - b[k]);
            t[k] = (uint16_t)(t[k] + ((d8 ^ 0x80u) - 0x80u));
            b[k] = v[4 * i + k];
            out[8 * i + 2 * k] = (uint8_t)t[k];
            out[8 * i + 2 * k + 1] = (uint8_t)(t[k] >> 8);
        }
}

/* Undoes the row predictor of an RTP_FRAME_ROWS block in place: over n
 * vertices of `stride` bytes whose values are lanes of w bytes (1, 2 or 4;
 * pads included), x_i += x_(i-L) for i >= L, modulo 2^(8w), in increasing
 * i. A pad lane stays zero everywhere exactly when every stored pad is
 * zero (the first non-zero one adds to a zero), so the appliers' pad check
 * still refuses the same blocks. Once L rows of bytes span a vector, the
 * vector step reads only finished bytes: 32 at a time. */
static void rows_undo(uint8_t *v, uint32_t n, uint32_t row, uint32_t stride, uint32_t w)
{
    const size_t lag = (size_t)row * stride, end = (size_t)n * stride;
    size_t k = lag;
#ifdef RTP_CODEC_AVX2
    if (lag >= 32)
        for (; k + 32 <= end; k += 32) {
            const __m256i a = _mm256_loadu_si256((const __m256i *)(v + k));
            const __m256i b = _mm256_loadu_si256((const __m256i *)(v + k - lag));
            const __m256i x = w == 1 ? _mm256_add_epi8(a, b) : w == 2 ? _mm256_add_epi16(a, b) : _mm256_add_epi32(a, b);
            _mm256_storeu_si256((__m256i *)(v + k), x);
        }
#endif
    if (w == 1)
        for (; k < end; k++) v[k] = (uint8_t)(v[k] + v[k - lag]);
    else
        for (; k < end; k += w) {
            uint32_t a = 0, b = 0;
            memcpy(&a, v + k, w);
            memcpy(&b, v + k - lag, w);
            a += b;
            memcpy(v + k, &a, w); /* little-endian: the low w bytes */
        }
}

/* Decodes block f into d->vals and hands out its values as the appliers
 * read them: a WRAPPED u8 block comes back as its u16 block, written behind
 * the u8 one (vals holds 12 bytes per vertex: 4 + 8); a ROWS block with
 * its row predictor undone. */
static rtp_status block_values(rtp_frame_decoder *d, uint32_t f, const uint8_t **vals, uint32_t *stride,
                               rtp_error *err)
{
    const rtp_pack *p = d->p;
    const rtp_frame_rec *fr = &p->frames[f];
    const uint32_t dv = p->meta->deforming_vertex_count;
    uint32_t vs = rtp_frame_stride((fr->flags & RTP_FRAME_WIDTH_MASK) >> RTP_FRAME_WIDTH_SHIFT);
    rtp_status st = decode_block(d, f, d->vals, err);
    if (st) return st;
    uint8_t *v = d->vals;
    if (fr->flags & RTP_FRAME_WRAPPED) { /* validated at open: SIGNED, u8 */
        v = d->vals + (size_t)dv * 4;
        unwrap_u8(d->vals, dv, fr->wrap_base, v);
        vs = 8;
    }
    if (fr->flags & RTP_FRAME_ROWS) /* validated at open: SIGNED; row_length < vertex_count */
        for (uint32_t i = 0; i < p->meta->object_count; i++) {
            const rtp_object_rec *o = &p->objects[i];
            if (o->cls == RTP_CLASS_DEFORMING && o->row_length)
                rows_undo(v + (size_t)o->slot * vs, o->vertex_count, o->row_length, vs, vs == 4 ? 1 : vs == 8 ? 2 : 4);
        }
    *vals = v;
    *stride = vs;
    return RTP_OK;
}

static int apply_mode(const rtp_frame_rec *fr, int delta)
{
    return !delta ? APPLY_INTRA : (fr->flags & RTP_FRAME_SIGNED) ? APPLY_SIGNED : APPLY_ZIGZAG;
}

/* Decodes block f and applies it to d->state (intra: replaces, delta: adds). */
static rtp_status apply_block(rtp_frame_decoder *d, uint32_t f, int delta, rtp_error *err)
{
    const rtp_frame_rec *fr = &d->p->frames[f];
    const uint32_t dv = d->p->meta->deforming_vertex_count;
    uint32_t stride = rtp_frame_stride((fr->flags & RTP_FRAME_WIDTH_MASK) >> RTP_FRAME_WIDTH_SHIFT);
    uint32_t *s = d->state;
    if (stride == 12 && !delta) return decode_block(d, f, s, err);
    const uint8_t *vals;
    rtp_status st = block_values(d, f, &vals, &stride, err);
    if (st) return st;
    const int mode = apply_mode(fr, delta);
    if (stride == 12) {
        const uint32_t *v = (const uint32_t *)vals;
        const size_t n = (size_t)dv * 3;
        if (mode == APPLY_SIGNED)
            for (size_t i = 0; i < n; i++) s[i] += v[i];
        else
            for (size_t i = 0; i < n; i++) s[i] += zz_dec(v[i]);
        return RTP_OK;
    }
    if (apply_narrow(s, vals, dv, stride, mode, NULL, 0, NULL))
        return rtp_fail(err, RTP_ERR_INVALID, "FRAME_DATA: frame %u: non-zero vertex pad", f);
    return RTP_OK;
}

static rtp_status frame_decode(rtp_frame_decoder *d, uint32_t frame, float *out, rtp_error *err);

/* Writes frame `frame` of the global vertex array to out. deform: the
 * deforming values (RAW: the block itself). With vals (a narrow block not
 * yet applied to deform, which is then the decoder state), each deforming
 * object's part of the block is applied first, fused with its grid decode
 * for QUANTIZED. Returns the OR of the block's pads (0 = valid). */
static uint32_t compose(const rtp_pack *p, uint32_t frame, const void *deform, const uint8_t *vals, uint32_t stride,
                        int mode, float *out)
{
    const rtp_meta *m = p->meta;
    uint32_t pad = 0;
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
            const int quant = m->frame_encoding == RTP_FRAME_QUANTIZED;
            if (vals) {
                /* Slots partition [0, deforming_vertex_count) (validated at
                 * open), so every value is applied exactly once. */
                uint32_t *st = (uint32_t *)deform + (size_t)o->slot * 3;
                pad |= apply_narrow(st, vals + (size_t)o->slot * stride, o->vertex_count, stride, mode, m->grid_origin,
                                    m->grid_step, quant ? dst : NULL);
                if (quant) break;
            }
            if (quant)
                grid_decode_n(m->grid_origin, m->grid_step, (const uint32_t *)deform + (size_t)o->slot * 3, dst, n);
            else /* RAW floats and LOSSLESS bit patterns are the same bytes. */
                memcpy(dst, (const uint8_t *)deform + (size_t)o->slot * 12, n * 4);
            break;
        }
        default:
            break;
        }
    }
    return pad;
}

/* Decodes the last block f of a decode (intra or delta) and composes the
 * frame: a narrow block is applied inside compose, fused with the grid
 * decode (one pass over the state instead of two). */
static rtp_status apply_last(rtp_frame_decoder *d, uint32_t f, int delta, uint32_t frame, float *out, rtp_error *err)
{
    const rtp_frame_rec *fr = &d->p->frames[f];
    const uint32_t stride = rtp_frame_stride((fr->flags & RTP_FRAME_WIDTH_MASK) >> RTP_FRAME_WIDTH_SHIFT);
    rtp_status st;
    if (stride == 12) {
        st = apply_block(d, f, delta, err);
        if (!st) compose(d->p, frame, d->state, NULL, 0, 0, out);
        return st;
    }
    const uint8_t *vals;
    uint32_t vs;
    if ((st = block_values(d, f, &vals, &vs, err))) return st;
    if (compose(d->p, frame, d->state, vals, vs, apply_mode(fr, delta), out))
        return rtp_fail(err, RTP_ERR_INVALID, "FRAME_DATA: frame %u: non-zero vertex pad", f);
    return RTP_OK;
}

rtp_status rtp_frame_not_finite(rtp_error *err, uint32_t frame, uint32_t object, uint64_t vertex)
{
    return rtp_fail(err, RTP_ERR_INVALID, "FRAME_DATA: frame %u: object %u: vertex %llu: coordinate not finite", frame,
                    object, (unsigned long long)vertex);
}

/* RAW floats and LOSSLESS bit patterns can hold NaN or infinity (a
 * QUANTIZED grid decodes to finite values only, checked at open): the
 * deforming coordinates of a decoded frame must be finite (FORMAT.md
 * "Values"). One branch-free pass per object; a failure is scanned again
 * for the message. */
static rtp_status check_finite(const rtp_pack *p, uint32_t frame, const float *out, rtp_error *err)
{
    for (uint32_t i = 0; i < p->meta->object_count; i++) {
        const rtp_object_rec *o = &p->objects[i];
        if (o->cls != RTP_CLASS_DEFORMING) continue;
        const uint32_t *u = (const uint32_t *)(const void *)(out + (size_t)o->first_vertex * 3);
        const size_t n = (size_t)o->vertex_count * 3;
        uint32_t bad = 0;
        for (size_t k = 0; k < n; k++) bad |= (u[k] & 0x7F800000u) == 0x7F800000u;
        if (!bad) continue;
        size_t k = 0;
        while ((u[k] & 0x7F800000u) != 0x7F800000u) k++;
        return rtp_frame_not_finite(err, frame, i, k / 3);
    }
    return RTP_OK;
}

rtp_status rtp_frame_decoder_decode(rtp_frame_decoder *d, uint32_t frame, float *out, rtp_error *err)
{
    rtp_status st = frame_decode(d, frame, out, err);
    if (!st && d->p->meta->frame_encoding != RTP_FRAME_QUANTIZED) st = check_finite(d->p, frame, out, err);
    return st;
}

/* The box check finds every non-finite coordinate too (no comparison with
 * NaN or infinity holds) and names a deforming one as check_finite does,
 * so its one pass replaces check_finite's. */
rtp_status rtp_frame_decoder_decode_checked(rtp_frame_decoder *d, uint32_t frame, float *out, rtp_error *err)
{
    rtp_status st = frame_decode(d, frame, out, err);
    return st ? st : rtp_pack_check_frame_bounds(d->p, frame, out, err);
}

static rtp_status frame_decode(rtp_frame_decoder *d, uint32_t frame, float *out, rtp_error *err)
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
        compose(p, frame, p->frame_data + p->frames[e].offset, NULL, 0, 0, out);
        return RTP_OK;
    }
    uint32_t key = p->frames[e].type == RTP_FRAME_INTRA ? e : p->frames[e].ref;
    uint32_t start;
    if (d->cur >= 0 && (uint32_t)d->cur <= e &&
        (p->frames[d->cur].type == RTP_FRAME_INTRA ? (uint32_t)d->cur : p->frames[d->cur].ref) == key) {
        start = (uint32_t)d->cur + 1;
    } else {
        start = key;
    }
    /* Blocks start .. e: an intra at start (key) when not continuing, the
     * deltas after it; the last one (e itself, or nothing when e is held)
     * is applied while composing. */
    d->cur = -1; /* until the state is complete again */
    rtp_status st = RTP_OK;
    for (uint32_t k = start; k < e && !st; k++) {
        if (k == key) st = apply_block(d, k, 0, err);
        else if (p->frames[k].type == RTP_FRAME_DELTA) st = apply_block(d, k, 1, err);
        else continue;
        d->last_blocks++;
    }
    if (st) return st;
    if (start <= e) {
        if ((st = apply_last(d, e, e != key, frame, out, err))) return st;
        d->last_blocks++;
    } else {
        compose(p, frame, d->state, NULL, 0, 0, out);
    }
    d->cur = e;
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

/* One coded block: meshopt over the values at width w (narrow ones packed
 * into zero-padded 4- or 8-byte vertices), zstd on top when that made it
 * at least RTP_ZSTD_GAIN smaller. mbuf/zbuf hold the result. */
typedef struct coded {
    uint8_t *mbuf, *zbuf;
    const uint8_t *block;
    size_t bsize, usize;
    uint32_t flags; /* width, SIGNED, WRAPPED, ROWS, ZSTD */
    uint32_t wrap_base;
} coded;

static int code_block(coded *c, const uint32_t *vals, uint32_t dv, uint8_t *narrow, size_t bound, size_t zbound,
                      ZSTD_CCtx *zc, int no_zstd)
{
    const uint32_t width = (c->flags & RTP_FRAME_WIDTH_MASK) >> RTP_FRAME_WIDTH_SHIFT;
    const uint32_t stride = rtp_frame_stride(width);
    const void *vin = vals;
    if (stride == 4) {
        for (size_t i = 0; i < dv; i++) {
            for (int k = 0; k < 3; k++) narrow[4 * i + k] = (uint8_t)vals[3 * i + k];
            narrow[4 * i + 3] = 0;
        }
        vin = narrow;
    } else if (stride == 8) {
        for (size_t i = 0; i < dv; i++) {
            for (int k = 0; k < 3; k++) {
                narrow[8 * i + 2 * k] = (uint8_t)vals[3 * i + k];
                narrow[8 * i + 2 * k + 1] = (uint8_t)(vals[3 * i + k] >> 8);
            }
            narrow[8 * i + 6] = narrow[8 * i + 7] = 0;
        }
        vin = narrow;
    }
    meshopt_encodeVertexVersion(0); /* the stream version readers accept (0xA0); newer libraries default higher */
    c->usize = meshopt_encodeVertexBuffer(c->mbuf, bound, vin, dv, stride);
    if (!c->usize) return 0;
    c->block = c->mbuf;
    c->bsize = c->usize;
    if (!no_zstd) {
        size_t z = ZSTD_compressCCtx(zc, c->zbuf, zbound, c->mbuf, c->usize, RTP_ZSTD_LEVEL);
        if (!ZSTD_isError(z) && z * RTP_ZSTD_GAIN_DEN <= c->usize * RTP_ZSTD_GAIN_NUM) {
            c->block = c->zbuf;
            c->bsize = z;
            c->flags |= RTP_FRAME_ZSTD;
        }
    }
    return 1;
}

/* The stored values seq of a delta block from its differences t (n =
 * dv * 3 u32, wrapping): t itself, or with rows the row predictor's
 * t_i - t_(i-L) inside each span from its L-th vertex on. Returns the
 * block's flags: the narrowest width that holds every difference (FORMAT.md
 * "FRAME_TABLE" flags bits 1-2), signed; wrapped u8 when the differences
 * fit 16 bits and each stored value differs from the previous vertex's on
 * its axis by an int8 (the decoder's unwrap_u8 then recovers them
 * exactly), with the chain's start in *wrap_base. The stored bytes are the
 * low ones: modulo the width, adding back the value L vertices earlier
 * restores every difference. */
static uint32_t delta_values(const uint32_t *t, size_t n, const rtp_frame_params *prm, int rows, uint32_t *seq,
                             uint32_t *wrap_base)
{
    memcpy(seq, t, n * 4);
    if (rows)
        for (uint32_t j = 0; j < prm->span_count; j++) {
            const struct rtp_row_span *sp = &prm->spans[j];
            for (size_t i = (size_t)sp->first + sp->row; sp->row && i < (size_t)sp->first + sp->count; i++)
                for (int k = 0; k < 3; k++) seq[3 * i + k] = t[3 * i + k] - t[3 * (i - sp->row) + k];
        }
    int fit8 = 1, fit16 = 1, step8 = 1;
    int64_t start[3] = {0, 0, 0};
    for (int k = 0; k < 3 && k < (int)n; k++) {
        /* The chain's start 256 h nearest the first value, h an
         * int8: h = floor((d + 128) / 256), clamped. */
        const int64_t x = as_signed(seq[k]) + 128;
        const int64_t h = x >= 0 ? x / 256 : -((-x + 255) / 256);
        start[k] = 256 * (h < -128 ? -128 : h > 127 ? 127 : h);
    }
    for (size_t i = 0; i < n; i++) {
        const int64_t d = as_signed(t[i]), c = as_signed(seq[i]) - (i >= 3 ? as_signed(seq[i - 3]) : start[i]);
        fit8 &= d >= -128 && d <= 127;
        fit16 &= d >= -32768 && d <= 32767;
        step8 &= c >= -128 && c <= 127;
    }
    const uint32_t width = fit8 || (fit16 && step8) ? RTP_FRAME_WIDTH_U8 : fit16 ? RTP_FRAME_WIDTH_U16 : RTP_FRAME_WIDTH_U32;
    uint32_t flags = width << RTP_FRAME_WIDTH_SHIFT | RTP_FRAME_SIGNED | (rows ? RTP_FRAME_ROWS : 0);
    *wrap_base = 0;
    if (!fit8 && width == RTP_FRAME_WIDTH_U8) {
        flags |= RTP_FRAME_WRAPPED;
        for (int k = 0; k < 3; k++) *wrap_base |= (uint32_t)(uint8_t)(int8_t)(start[k] / 256) << 8 * k;
    }
    return flags;
}

uint32_t rtp_row_length_choose(const uint32_t *tri, uint32_t tc, const float *positions, uint32_t vc, uint32_t frames)
{
    if (vc < 4 || !tc || frames < 2) return 0;
    uint32_t *count = calloc(vc, sizeof *count);
    if (!count) return 0; /* no predictor: still a valid file */
    for (size_t t = 0; t < (size_t)tc * 3; t += 3)
        for (int e = 0; e < 3; e++) {
            const uint32_t a = tri[t + e], b = tri[t + (e + 1) % 3], d = a > b ? a - b : b - a;
            if (d >= 2 && d < vc) count[d]++;
        }
    /* Up to four candidates, each the difference of at least a quarter as
     * many edges as there are vertices (a regular pattern, such as the row
     * of a grid and its diagonal); ties to the smaller distance. */
    enum { NCAND = 4 };
    uint32_t cand[NCAND], nc = 0;
    for (int c = 0; c < NCAND; c++) {
        uint32_t best = 0;
        for (uint32_t d = 2; d < vc; d++)
            if (count[d] > count[best]) best = d;
        if (!best || count[best] < vc / 4) break;
        cand[nc++] = best;
        count[best] = 0;
    }
    free(count);
    /* Each candidate's L1 residual over the motion of four sampled frames,
     * against the previous-vertex prediction the vertex codec makes alone:
     * with the row predictor the codec codes m_i - m_(i-1) - m_(i-L) +
     * m_(i-L-1), m the motion of a vertex. */
    uint32_t best = 0;
    double best_cost = 0;
    for (uint32_t c = 0; c <= nc; c++) {
        const uint32_t L = c ? cand[c - 1] : 0;
        double cost = 0;
        uint32_t last = 0;
        for (int q = 1; q <= 4; q++) {
            const uint32_t f = (uint32_t)((uint64_t)(frames - 1) * q / 4);
            if (f == 0 || f == last) continue;
            last = f;
            const float *p1 = positions + (size_t)f * vc * 3, *p0 = p1 - (size_t)vc * 3;
            for (size_t i = 1; i < vc; i++)
                for (int k = 0; k < 3; k++) {
                    const size_t x = 3 * i + k;
                    double r = ((double)p1[x] - p0[x]) - ((double)p1[x - 3] - p0[x - 3]);
                    if (L && i > L)
                        r -= ((double)p1[x - 3 * L] - p0[x - 3 * L]) - ((double)p1[x - 3 * L - 3] - p0[x - 3 * L - 3]);
                    cost += fabs(r);
                }
        }
        if (!c || cost < best_cost) {
            best = L;
            best_cost = cost;
        }
    }
    return best;
}

rtp_status rtp_frames_encode(const rtp_frame_params *prm, uint32_t frame_count, uint32_t dv,
                             void (*get)(void *ctx, uint32_t frame, float *out), void *ctx, rtp_frame_rec *table,
                             uint8_t **data_out, uint64_t *data_size, uint32_t *max_usize, rtp_error *err)
{
    const size_t n = (size_t)dv * 3;
    const size_t bound = rtp_frame_block_bound(dv, 12); /* the widest stride bounds all */
    const size_t zbound = ZSTD_compressBound(bound);
    float *pos = malloc(n * 4 + 16);
    uint32_t *cur = malloc(n * 4 + 16), *prev = malloc(n * 4 + 16), *vals = malloc(n * 4 + 16);
    uint32_t *diff = malloc(n * 4 + 16);
    uint8_t *narrow = malloc((size_t)dv * 8 + 16);
    uint8_t *mbuf = malloc(bound + 16), *zbuf = malloc(zbound + 16);
    int rows = 0;
    for (uint32_t j = 0; j < prm->span_count; j++) rows |= prm->spans[j].row != 0;
    uint8_t *mbuf2 = rows ? malloc(bound + 16) : NULL, *zbuf2 = rows ? malloc(zbound + 16) : NULL;
    ZSTD_CCtx *zc = ZSTD_createCCtx();
    obuf out = {0};
    rtp_status st = RTP_OK;
    *data_out = NULL;
    *data_size = 0;
    *max_usize = 0;
    if (!pos || !cur || !prev || !vals || !diff || !narrow || !mbuf || !zbuf || (rows && (!mbuf2 || !zbuf2)) || !zc)
        st = rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
    const uint32_t gop = prm->gop ? prm->gop : 1;
    uint32_t chain = 0, last_intra = 0, last_stored = 0;
    int have_prev = 0;
    for (uint32_t f = 0; f < frame_count && !st; f++) {
        rtp_frame_rec *fr = &table[f];
        memset(fr, 0, sizeof *fr);
        get(ctx, f, pos);
        if (prm->encoding == RTP_FRAME_QUANTIZED) {
            for (size_t i = 0; i < n; i++) cur[i] = rtp_grid_quantize(prm->grid, (int)(i % 3), pos[i]);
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
            /* Intra values unsigned at the narrowest width that holds them;
             * delta differences as delta_values lays them out, with the
             * row predictor and without when an object has a row distance:
             * the smaller block is kept (the plain one on a tie). */
            coded c[2] = {{mbuf, zbuf, NULL, 0, 0, 0, 0}, {mbuf2, zbuf2, NULL, 0, 0, 0, 0}};
            int tries = 1, ok = 1;
            if (intra) {
                uint32_t all = 0;
                for (size_t i = 0; i < n; i++) all |= cur[i];
                c[0].flags = (all < 0x100u ? RTP_FRAME_WIDTH_U8 : all < 0x10000u ? RTP_FRAME_WIDTH_U16 : RTP_FRAME_WIDTH_U32)
                             << RTP_FRAME_WIDTH_SHIFT;
                ok = code_block(&c[0], cur, dv, narrow, bound, zbound, zc, prm->no_zstd);
            } else {
                for (size_t i = 0; i < n; i++) diff[i] = cur[i] - prev[i];
                tries = 1 + rows;
                for (int r = 0; r < tries && ok; r++) {
                    c[r].flags = delta_values(diff, n, prm, r, vals, &c[r].wrap_base);
                    ok = code_block(&c[r], vals, dv, narrow, bound, zbound, zc, prm->no_zstd);
                }
            }
            if (!ok) {
                st = rtp_fail(err, RTP_ERR_RUNTIME, "frame %u: meshopt vertex encoding failed", f);
                break;
            }
            const coded *k = tries == 2 && c[1].bsize < c[0].bsize ? &c[1] : &c[0];
            fr->flags = k->flags;
            fr->wrap_base = k->wrap_base;
            block = k->block;
            bsize = k->bsize;
            usize = k->usize;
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
    free(diff);
    free(narrow);
    free(mbuf);
    free(zbuf);
    free(mbuf2);
    free(zbuf2);
    ZSTD_freeCCtx(zc);
    if (st) {
        free(out.data);
        return st;
    }
    *data_out = out.data;
    *data_size = out.size;
    return RTP_OK;
}
