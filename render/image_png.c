/* image_png.c - 8-bit RGB PNG through libspng, encoded row by row.
 *
 * One spng context and one converted row per call, both freed before return;
 * the bytes go through a write callback that checks every fwrite. Nothing is
 * shared between calls, so frames may be written from several threads. */
#include "rtp_image_internal.h"

#include <errno.h>
#include <spng.h>
#include <stdint.h>
#include <stdlib.h>
#include <zlib.h>

/* Chosen by measurement (tests/bench/bench_image.c; the table is in
 * README.md's rtplay section): on rendered 1024x1024 frames zlib level 1
 * with Z_RLE and the "up" filter on every row was in the fastest group
 * (~17 ms, against ~7-10 ms for no compression at all, 135-190 ms for
 * level 6 with adaptive filtering) and the smallest of that group: 1.1-1.3x
 * level 6's bytes, a tenth of a PPM. Adaptive filtering (trying all five
 * filters per row) costs 2.5x the time for 10-20% fewer bytes. */
static const rtp_png_options png_default = {.level = 1, .strategy = Z_RLE, .filters = SPNG_FILTER_CHOICE_UP};

typedef struct png_sink {
    FILE *fp;
    int errno_value; /* errno of the failed fwrite, 0 when none failed */
} png_sink;

static int sink_write(spng_ctx *ctx, void *user, void *src, size_t length)
{
    (void)ctx;
    png_sink *s = user;
    if (fwrite(src, 1, length, s->fp) != length) {
        s->errno_value = errno ? errno : EIO;
        return SPNG_IO_ERROR;
    }
    return 0;
}

rtp_status rtp_image_encode_png_with(FILE *fp, const rtp_image *img, const rtp_png_options *o, const char *path,
                                     rtp_error *err)
{
    if (img->width == 0 || img->height == 0)
        return rtp_fail(err, RTP_ERR_USAGE, "%s: empty image (%ux%u)", path, img->width, img->height);
    /* PNG's own limit on each side; also keeps width*3 far from overflow. */
    if (img->width > INT32_MAX || img->height > INT32_MAX)
        return rtp_fail(err, RTP_ERR_USAGE, "%s: image too large for PNG (%ux%u)", path, img->width, img->height);
    const size_t row_bytes = (size_t)img->width * 3;
    unsigned char *row = malloc(row_bytes);
    spng_ctx *ctx = spng_ctx_new(SPNG_CTX_ENCODER);
    if (!row || !ctx) {
        free(row);
        spng_ctx_free(ctx);
        return rtp_fail(err, RTP_ERR_NOMEM, "%s: out of memory", path);
    }
    png_sink sink = {.fp = fp, .errno_value = 0};
    struct spng_ihdr ihdr = {.width = img->width,
                             .height = img->height,
                             .bit_depth = 8,
                             .color_type = SPNG_COLOR_TYPE_TRUECOLOR,
                             .compression_method = 0,
                             .filter_method = 0,
                             .interlace_method = SPNG_INTERLACE_NONE};
    int r = spng_set_png_stream(ctx, sink_write, &sink);
    if (!r) r = spng_set_ihdr(ctx, &ihdr);
    /* The pixels are sRGB-encoded (rtp_image's contract): say so. */
    if (!r) r = spng_set_srgb(ctx, 0);
    if (!r) r = spng_set_option(ctx, SPNG_IMG_COMPRESSION_LEVEL, o->level);
    if (!r) r = spng_set_option(ctx, SPNG_IMG_COMPRESSION_STRATEGY, o->strategy);
    if (!r) r = spng_set_option(ctx, SPNG_FILTER_CHOICE, o->filters);
    if (!r) r = spng_encode_image(ctx, NULL, 0, SPNG_FMT_PNG, SPNG_ENCODE_PROGRESSIVE | SPNG_ENCODE_FINALIZE);
    for (uint32_t y = 0; !r && y < img->height; y++) {
        const float *src = img->rgb + (size_t)y * row_bytes;
        rtp_unorm8_row(src, row, row_bytes);
        r = spng_encode_row(ctx, row, row_bytes);
        /* The last row returns SPNG_EOI once the file is finalized. */
        if (r == SPNG_EOI && y + 1 == img->height) r = 0;
    }
    spng_ctx_free(ctx);
    free(row);
    if (!r) return RTP_OK;
    if (sink.errno_value) return rtp_image_write_failed(err, path, "write error", sink.errno_value);
    return rtp_fail(err, r == SPNG_EMEM ? RTP_ERR_NOMEM : RTP_ERR_IO, "%s: PNG encoder: %s", path, spng_strerror(r));
}

rtp_status rtp_image_encode_png(FILE *fp, const rtp_image *img, const char *path, rtp_error *err)
{
    return rtp_image_encode_png_with(fp, img, &png_default, path, err);
}
