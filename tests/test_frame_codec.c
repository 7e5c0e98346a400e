/* test_frame_codec.c - the frame decoder against FORMAT.md "FRAME_TABLE"
 * written out independently: blocks of every value width (u32, u16, u8),
 * intra and delta, are encoded here straight from the spec (meshopt vertex
 * codec over 12-, 8- or 4-byte vertices, zero pads), decoded by
 * rtp_frame_decoder and compared with the spec's formulas evaluated in
 * scalar code: zigzagged and SIGNED deltas, and WRAPPED u8 blocks whose
 * differences are running sums from wrap_base, and ROWS blocks whose
 * values add the value a row earlier. Vertex counts around the
 * decoder's 4- and 8-vertex SIMD steps check the vector body and the scalar
 * tail; a non-zero pad anywhere is refused.
 * The pack is assembled in memory (rtpack_internal.h), as the writer does,
 * so no file validation is involved. */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include "rtpack_internal.h"

#include <meshoptimizer.h>
#include <stdlib.h>
#include <string.h>

static uint32_t rng(uint32_t *x)
{
    *x = *x * 1664525u + 1013904223u;
    return *x >> 8;
}

static uint32_t zz(uint32_t d) { return (d << 1) ^ (0u - (d >> 31)); }

typedef struct synth {
    rtp_meta meta;
    rtp_object_rec obj[3];
    rtp_frame_rec fr[3];
    uint8_t *data;
    rtp_pack p;
} synth;

/* Appends one block of values v (dv * 3) at value width w to s->data. */
static void put_block(synth *s, size_t *at, uint32_t f, uint32_t type, const uint32_t *v, uint32_t dv, uint32_t w,
                      uint32_t pad_vertex, uint32_t pad_value)
{
    const uint32_t stride = rtp_frame_stride(w);
    uint8_t *raw = calloc((size_t)dv * stride + 1, 1);
    for (uint32_t i = 0; i < dv; i++)
        for (uint32_t k = 0; k < 3; k++) {
            uint32_t x = v[3 * i + k];
            if (w == RTP_FRAME_WIDTH_U32) memcpy(raw + 12 * i + 4 * k, &x, 4);
            else if (w == RTP_FRAME_WIDTH_U16) {
                raw[8 * i + 2 * k] = (uint8_t)x;
                raw[8 * i + 2 * k + 1] = (uint8_t)(x >> 8);
            } else {
                raw[4 * i + k] = (uint8_t)x;
            }
        }
    if (pad_vertex < dv) raw[(size_t)pad_vertex * stride + stride - 1] = (uint8_t)pad_value;
    size_t bound = meshopt_encodeVertexBufferBound(dv, stride);
    size_t n = meshopt_encodeVertexBuffer(s->data + *at, bound, raw, dv, stride);
    assert_true(n > 0);
    free(raw);
    rtp_frame_rec *r = &s->fr[f];
    memset(r, 0, sizeof *r);
    r->offset = *at;
    r->size = r->usize = (uint32_t)n;
    r->type = type;
    r->ref = 0;
    r->flags = w << RTP_FRAME_WIDTH_SHIFT;
    if (n > s->p.max_usize) s->p.max_usize = (uint32_t)n;
    *at += (n + 3) / 4 * 4;
}

/* Two deforming objects (slots split at dv / 3) around a static one. */
static void synth_init(synth *s, uint32_t dv, uint32_t frames)
{
    memset(s, 0, sizeof *s);
    uint32_t a = dv / 3;
    s->meta.frame_count = frames;
    s->meta.object_count = 3;
    s->meta.vertex_count = dv + 1;
    s->meta.deforming_vertex_count = dv;
    s->meta.frame_encoding = RTP_FRAME_QUANTIZED;
    s->meta.grid_origin[0] = -1.5f;
    s->meta.grid_origin[1] = 0.25f;
    s->meta.grid_origin[2] = 3.0f;
    s->meta.grid_step = 0.0007f;
    s->meta.gop = frames;
    s->obj[0] = (rtp_object_rec){.cls = RTP_CLASS_DEFORMING, .first_vertex = 0, .vertex_count = a, .slot = 0};
    s->obj[1] = (rtp_object_rec){.cls = RTP_CLASS_STATIC, .first_vertex = a, .vertex_count = 1};
    s->obj[2] = (rtp_object_rec){.cls = RTP_CLASS_DEFORMING, .first_vertex = a + 1, .vertex_count = dv - a, .slot = a};
    s->data = calloc((size_t)frames * (meshopt_encodeVertexBufferBound(dv, 12) + 4), 1);
    s->p.meta = &s->meta;
    s->p.objects = s->obj;
    s->p.frames = s->fr;
    s->p.frame_data = s->data;
    static const float base_static[3] = {7, 8, 9};
    static float base[3 * 2000];
    memcpy(base + 3 * a, base_static, sizeof base_static);
    s->p.base = base;
}

/* Spec decode of grid values q into the global array (static vertex at a). */
static void expect_positions(const synth *s, const uint32_t *q, float *out)
{
    const uint32_t dv = s->meta.deforming_vertex_count, a = dv / 3;
    for (uint32_t i = 0; i < dv; i++) {
        uint32_t g = i < a ? i : i + 1;
        for (int k = 0; k < 3; k++)
            out[3 * g + k] = (float)((double)s->meta.grid_origin[k] + (double)s->meta.grid_step * (double)(int32_t)q[3 * i + k]);
    }
    out[3 * a] = 7, out[3 * a + 1] = 8, out[3 * a + 2] = 9;
}

/* Random access to frame 1 decodes to the spec's grid values q1. */
static void expect_frame1(const synth *s, const uint32_t *q1)
{
    const uint32_t dv = s->meta.deforming_vertex_count;
    float *got = malloc((dv + 1) * 12), *want = malloc((dv + 1) * 12);
    rtp_error err = {0};
    assert_int_equal(rtp_pack_decode_frame(&s->p, 1, got, &err), RTP_OK);
    expect_positions(s, q1, want);
    assert_memory_equal(got, want, (dv + 1) * 12);
    free(got);
    free(want);
}

/* Delta codings of test_widths_round_trip: zigzag (the flags' absence),
 * SIGNED, and WRAPPED (u8 only). */
enum { DELTA_ZIGZAG, DELTA_SIGNED, DELTA_WRAPPED };

/* Differences d (dv * 3) for a WRAPPED block, per FORMAT.md "Blocks": every
 * d fits 16 bits, the first vertex's is within int8 of 256 h and each later
 * one within int8 of the previous vertex's on its axis; base gets h. */
static void wrapped_deltas(uint32_t *x, uint32_t dv, int32_t *d, uint32_t *base)
{
    *base = 0;
    for (int k = 0; k < 3; k++) {
        const int32_t h = (int32_t)(rng(x) % 201) - 100;
        *base |= (uint32_t)(uint8_t)(int8_t)h << 8 * k;
        int32_t v = 256 * h;
        for (uint32_t i = 0; i < dv; i++) {
            int32_t step = (int32_t)(rng(x) % 256) - 128;
            if (v + step > 32767 || v + step < -32768) step = -step / 2;
            v += step;
            d[3 * i + k] = v;
        }
    }
}

static void test_widths_round_trip(void **state)
{
    (void)state;
    const uint32_t counts[] = {1, 3, 4, 5, 7, 8, 9, 16, 23, 24, 37, 1000};
    const uint32_t limit[3] = {1u << 29, 1u << 16, 1u << 8};
    for (size_t c = 0; c < sizeof counts / sizeof counts[0]; c++)
        for (uint32_t wi = 0; wi < 3; wi++)
            for (uint32_t wd = 0; wd < 3; wd++)
                for (int coding = DELTA_ZIGZAG; coding <= DELTA_WRAPPED; coding++) {
                if (coding == DELTA_WRAPPED && wd != RTP_FRAME_WIDTH_U8) continue;
                const uint32_t dv = counts[c];
                synth s;
                synth_init(&s, dv, 3);
                uint32_t x = 99 + dv * 7 + wi * 3 + wd, *q0 = malloc(dv * 12), *q1 = malloc(dv * 12), *z = malloc(dv * 12);
                /* Intra values below the width's limit; deltas whose zigzag
                 * is below it (wrapping below zero is allowed by the spec). */
                for (uint32_t i = 0; i < dv * 3; i++) q0[i] = rng(&x) % limit[wi];
                uint32_t base = 0;
                if (coding == DELTA_WRAPPED) {
                    int32_t *dd = malloc(dv * 12);
                    wrapped_deltas(&x, dv, dd, &base);
                    for (uint32_t i = 0; i < dv * 3; i++) {
                        z[i] = (uint32_t)dd[i]; /* put_block stores the low byte */
                        q1[i] = q0[i] + (uint32_t)dd[i];
                    }
                    free(dd);
                }
                for (uint32_t i = 0; i < dv * 3 && coding != DELTA_WRAPPED; i++) {
                    uint32_t zv = rng(&x) % limit[wd];
                    if (coding == DELTA_SIGNED) {
                        /* Two's complement at the width: -limit/2 <= d < limit/2. */
                        const uint32_t d = zv - limit[wd] / 2; /* u32 wrap-around */
                        z[i] = d;
                        q1[i] = q0[i] + d;
                        continue;
                    }
                    z[i] = zv;
                    q1[i] = q0[i] + ((zv >> 1) ^ (0u - (zv & 1u)));
                    assert_int_equal(zz(q1[i] - q0[i]), zv);
                }
                size_t at = 0;
                put_block(&s, &at, 0, RTP_FRAME_INTRA, q0, dv, wi, UINT32_MAX, 0);
                put_block(&s, &at, 1, RTP_FRAME_DELTA, z, dv, wd, UINT32_MAX, 0);
                if (coding != DELTA_ZIGZAG) s.fr[1].flags |= RTP_FRAME_SIGNED;
                if (coding == DELTA_WRAPPED) {
                    s.fr[1].flags |= RTP_FRAME_WRAPPED;
                    s.fr[1].wrap_base = base;
                }
                s.fr[2] = (rtp_frame_rec){.type = RTP_FRAME_REPEAT, .ref = 1};
                s.p.frame_data_size = at;
                float *got = malloc((dv + 1) * 12), *want = malloc((dv + 1) * 12);
                rtp_frame_decoder *d;
                rtp_error err = {0};
                assert_int_equal(rtp_frame_decoder_create(&s.p, &d, &err), RTP_OK);
                for (uint32_t f = 0; f < 3; f++) {
                    assert_int_equal(rtp_frame_decoder_decode(d, f, got, &err), RTP_OK);
                    expect_positions(&s, f ? q1 : q0, want);
                    assert_memory_equal(got, want, (dv + 1) * 12);
                }
                /* Random access (restart from the intra) agrees. */
                assert_int_equal(rtp_pack_decode_frame(&s.p, 1, got, &err), RTP_OK);
                assert_memory_equal(got, want, (dv + 1) * 12);
                rtp_frame_decoder_free(d);
                free(got);
                free(want);
                free(q0);
                free(q1);
                free(z);
                free(s.data);
                }
}

/* A non-zero pad in a narrow block (first, SIMD-body and tail vertex; intra
 * and delta) is refused as invalid, never decoded into other values. */
static void test_nonzero_pad_refused(void **state)
{
    (void)state;
    const uint32_t dv = 37, where[] = {0, 9, 36};
    for (uint32_t w = RTP_FRAME_WIDTH_U16; w <= RTP_FRAME_WIDTH_U8 + 1; w++) /* U8 + 1: WRAPPED u8 */
        for (int delta = 0; delta < 3; delta++) /* 2: a ROWS delta, whose sums must not hide a pad */
            for (size_t k = 0; k < 3; k++) {
                const int wrapped = w > RTP_FRAME_WIDTH_U8;
                if (wrapped && !delta) continue;
                synth s;
                synth_init(&s, dv, 2);
                uint32_t v[37 * 3];
                for (uint32_t i = 0; i < dv * 3; i++) v[i] = i % 200;
                size_t at = 0;
                const uint32_t bw = wrapped ? RTP_FRAME_WIDTH_U8 : w;
                put_block(&s, &at, 0, RTP_FRAME_INTRA, v, dv, bw, delta ? UINT32_MAX : where[k], 1);
                put_block(&s, &at, 1, RTP_FRAME_DELTA, v, dv, bw, delta ? where[k] : UINT32_MAX, wrapped ? 1 : 0x80);
                if (wrapped) s.fr[1].flags |= RTP_FRAME_SIGNED | RTP_FRAME_WRAPPED;
                if (delta == 2) {
                    s.fr[1].flags |= RTP_FRAME_SIGNED | RTP_FRAME_ROWS;
                    s.obj[0].row_length = 3;
                    s.obj[2].row_length = 11;
                }
                s.p.frame_data_size = at;
                float out[38 * 3];
                rtp_error err = {0};
                assert_int_equal(rtp_pack_decode_frame(&s.p, 0, out, &err), delta ? RTP_OK : RTP_ERR_INVALID);
                assert_int_equal(rtp_pack_decode_frame(&s.p, 1, out, &err), RTP_ERR_INVALID);
                assert_non_null(strstr(err.message, "pad"));
                /* The sequential decoder recovers on the next good frame. */
                rtp_frame_decoder *d;
                assert_int_equal(rtp_frame_decoder_create(&s.p, &d, &err), RTP_OK);
                assert_int_equal(rtp_frame_decoder_decode(d, 1, out, &err), RTP_ERR_INVALID);
                assert_int_equal(rtp_frame_decoder_decode(d, 0, out, &err), delta ? RTP_OK : RTP_ERR_INVALID);
                rtp_frame_decoder_free(d);
                free(s.data);
            }
}

/* WRAPPED blocks of arbitrary bytes (not only ones a writer would make):
 * the decoder follows the spec's running sum mod 2^16 wherever it wraps,
 * for every wrap_base including h = -128 and 127, at counts around the
 * 4-vertex step. The model is the FORMAT.md formula, per vertex and axis. */
static void test_wrapped_spec_model(void **state)
{
    (void)state;
    const uint32_t counts[] = {1, 2, 3, 4, 5, 8, 13, 64, 301};
    const uint8_t hs[] = {0x80, 0x7F, 0x00, 0xFF, 0x01};
    uint32_t x = 4242;
    for (size_t c = 0; c < sizeof counts / sizeof counts[0]; c++)
        for (size_t hi = 0; hi < sizeof hs; hi++) {
            const uint32_t dv = counts[c];
            synth s;
            synth_init(&s, dv, 2);
            uint32_t *q0 = malloc(dv * 12), *b = malloc(dv * 12), *q1 = malloc(dv * 12);
            const uint32_t base = hs[hi] | (uint32_t)hs[(hi + 1) % sizeof hs] << 8 | (uint32_t)hs[(hi + 2) % sizeof hs] << 16;
            for (uint32_t i = 0; i < dv * 3; i++) {
                q0[i] = rng(&x) % (1u << 20);
                b[i] = rng(&x) & 0xFFu;
            }
            for (int a = 0; a < 3; a++) {
                uint32_t d = ((base >> 8 * a) & 0xFFu) << 8, prev = 0; /* d[-1] = 256 h (mod 2^16), b[-1] = 0 */
                for (uint32_t i = 0; i < dv; i++) {
                    const uint32_t db = (b[3 * i + a] - prev) & 0xFFu;
                    d = (d + (db < 128 ? db : db + 0xFF00u)) & 0xFFFFu; /* + sext8, mod 2^16 */
                    prev = b[3 * i + a];
                    q1[3 * i + a] = q0[3 * i + a] + (d < 32768 ? d : d + 0xFFFF0000u); /* + sext16 */
                }
            }
            size_t at = 0;
            put_block(&s, &at, 0, RTP_FRAME_INTRA, q0, dv, RTP_FRAME_WIDTH_U32, UINT32_MAX, 0);
            put_block(&s, &at, 1, RTP_FRAME_DELTA, b, dv, RTP_FRAME_WIDTH_U8, UINT32_MAX, 0);
            s.fr[1].flags |= RTP_FRAME_SIGNED | RTP_FRAME_WRAPPED;
            s.fr[1].wrap_base = base;
            s.p.frame_data_size = at;
            expect_frame1(&s, q1);
            free(q0);
            free(b);
            free(q1);
            free(s.data);
        }
}

/* ROWS blocks of arbitrary stored values at every width (u8, wrapped u8,
 * u16, u32) and row distances from 1 to an object's vertex count - 1, on
 * both sides of the decoder's 32-byte vector step: the decoder follows
 * FORMAT.md "FRAME_DATA" evaluated here per vertex and axis (the unwrap
 * first for a wrapped block, then in each deforming object x_i += x_(i-L)
 * modulo the width, in increasing i, then the sign extension). */
static void test_rows_spec_model(void **state)
{
    (void)state;
    const uint32_t counts[] = {2, 5, 13, 40, 301};
    uint32_t x = 777;
    for (size_t c = 0; c < sizeof counts / sizeof counts[0]; c++)
        for (uint32_t kind = 0; kind < 4; kind++) /* u32, u16, u8, wrapped u8 */
            for (int rc = 0; rc < 5; rc++) {
                const uint32_t dv = counts[c], w = kind < 3 ? kind : RTP_FRAME_WIDTH_U8;
                synth s;
                synth_init(&s, dv, 2);
                /* Row distances: 1, 2, 3, 9, count - 1 (0 when the object is too small). */
                const uint32_t pick[5] = {1, 2, 3, 9, UINT32_MAX};
                for (int o = 0; o < 3; o += 2) {
                    const uint32_t n = s.obj[o].vertex_count, r = pick[(rc + o) % 5];
                    s.obj[o].row_length = n < 2 ? 0 : r >= n ? n - 1 : r;
                }
                uint32_t *q0 = malloc(dv * 12), *b = malloc(dv * 12), *lane = malloc(dv * 12), *q1 = malloc(dv * 12);
                const uint32_t base = rng(&x) & 0xFFFFFFu;
                for (uint32_t i = 0; i < dv * 3; i++) {
                    q0[i] = rng(&x) % (1u << 20);
                    b[i] = rng(&x) ^ rng(&x) << 16;
                }
                /* Lane values of width lw bytes before the row step. */
                const uint32_t lw = kind == 3 ? 2 : w == RTP_FRAME_WIDTH_U8 ? 1 : w == RTP_FRAME_WIDTH_U16 ? 2 : 4;
                const uint32_t mask = lw == 4 ? 0xFFFFFFFFu : (1u << 8 * lw) - 1;
                for (int a = 0; a < 3; a++) {
                    uint32_t d = ((base >> 8 * a) & 0xFFu) << 8, prev = 0;
                    for (uint32_t i = 0; i < dv; i++) {
                        if (kind == 3) {
                            const uint32_t db = (b[3 * i + a] - prev) & 0xFFu;
                            d = (d + (db < 128 ? db : db + 0xFF00u)) & 0xFFFFu;
                            prev = b[3 * i + a] & 0xFFu;
                            lane[3 * i + a] = d;
                        } else {
                            lane[3 * i + a] = b[3 * i + a] & mask;
                        }
                    }
                }
                for (int o = 0; o < 3; o += 2) {
                    const uint32_t first = s.obj[o].slot, n = s.obj[o].vertex_count, L = s.obj[o].row_length;
                    for (uint32_t i = L; L && i < n; i++)
                        for (int a = 0; a < 3; a++)
                            lane[3 * (first + i) + a] = (lane[3 * (first + i) + a] + lane[3 * (first + i - L) + a]) & mask;
                }
                for (uint32_t i = 0; i < dv * 3; i++) {
                    const uint32_t v = lane[i], sign = lw == 4 ? 0 : 1u << (8 * lw - 1);
                    q1[i] = q0[i] + (lw == 4 ? v : (v ^ sign) - sign); /* + sext, u32 wrap-around */
                }
                size_t at = 0;
                put_block(&s, &at, 0, RTP_FRAME_INTRA, q0, dv, RTP_FRAME_WIDTH_U32, UINT32_MAX, 0);
                put_block(&s, &at, 1, RTP_FRAME_DELTA, b, dv, w, UINT32_MAX, 0);
                s.fr[1].flags |= RTP_FRAME_SIGNED | RTP_FRAME_ROWS;
                if (kind == 3) {
                    s.fr[1].flags |= RTP_FRAME_WRAPPED;
                    s.fr[1].wrap_base = base;
                }
                s.p.frame_data_size = at;
                expect_frame1(&s, q1);
                free(q0);
                free(b);
                free(lane);
                free(q1);
                free(s.data);
            }
}

/* rtp_big_alloc: 64-byte aligned, the whole request usable, both sides of
 * RTP_BIG_MIN (malloc, and the 2 MB-aligned map), NULL freed quietly. */
static void test_big_alloc(void **state)
{
    (void)state;
    const size_t sizes[] = {1, 100, RTP_BIG_MIN - 1, RTP_BIG_MIN, ((size_t)2 << 20) - 64, (size_t)2 << 20, (size_t)5 << 20};
    for (size_t i = 0; i < sizeof sizes / sizeof sizes[0]; i++) {
        uint8_t *p = rtp_big_alloc(sizes[i]);
        assert_non_null(p);
        assert_int_equal((uintptr_t)p % 64, 0);
        memset(p, 0xA5, sizes[i]);
        assert_int_equal(p[0], 0xA5);
        assert_int_equal(p[sizes[i] - 1], 0xA5);
        rtp_big_free(p);
    }
    rtp_big_free(NULL);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_big_alloc),
        cmocka_unit_test(test_wrapped_spec_model),
        cmocka_unit_test(test_rows_spec_model),
        cmocka_unit_test(test_widths_round_trip),
        cmocka_unit_test(test_nonzero_pad_refused),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
