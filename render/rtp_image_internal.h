/* rtp_image_internal.h - shared by the render/image*.c translation units only.
 *
 * rtp_image_write (image.c) owns the file: it creates the temporary file,
 * hands an open FILE to one of the encoders below, checks the stream's
 * error state, flushes, closes and renames. An encoder only writes bytes and
 * reports the first failed fwrite or library call; it keeps no state
 * between calls (the player writes frames on a worker thread). */
#ifndef RTP_IMAGE_INTERNAL_H
#define RTP_IMAGE_INTERNAL_H

#include "rtp_render.h"

#include <stdio.h>

/* Writes img to fp; `path` is the final path, for messages only. */
typedef rtp_status (*rtp_image_encode_fn)(FILE *fp, const rtp_image *img, const char *path, rtp_error *err);

rtp_status rtp_image_encode_png(FILE *fp, const rtp_image *img, const char *path, rtp_error *err);
rtp_status rtp_image_encode_ppm(FILE *fp, const rtp_image *img, const char *path, rtp_error *err);
rtp_status rtp_image_encode_pfm(FILE *fp, const rtp_image *img, const char *path, rtp_error *err);

/* PNG encoder settings (the measured default is RTP_PNG_DEFAULT; see
 * tests/bench/bench_image.c and README.md's rtplay section). */
typedef struct rtp_png_options {
    int level;    /* zlib level 0-9 */
    int strategy; /* zlib strategy: Z_DEFAULT_STRATEGY, Z_FILTERED, Z_HUFFMAN_ONLY, Z_RLE */
    int filters;  /* SPNG_FILTER_CHOICE_* bits, 0 = no filtering */
} rtp_png_options;

rtp_status rtp_image_encode_png_with(FILE *fp, const rtp_image *img, const rtp_png_options *o, const char *path,
                                     rtp_error *err);

/* Float to 8 bits exactly as the OpenImageIO path converted: its
 * convert_type<float, uint8> computes clamp(roundf(x * 255), 0, 255), with
 * roundf halving away from zero (checked against its PNG output at every
 * k + 0.5 tie). s + 0.5 truncated equals roundf(s) for s >= 0.5 only: below,
 * 0.49999997 + 0.5 rounds up to 1.0 in float, hence the lower clamp at 0.5.
 * Equal to the roundf form for all 2^32 bit patterns (checked exhaustively;
 * NaN fails both comparisons' true side and becomes 0, as in OpenImageIO).
 * Written as two selects so that the row loop below vectorizes (with
 * -fno-trapping-math, set for the encoders' files in CMakeLists.txt). */
static inline unsigned char rtp_unorm8(float x)
{
    float s = x * 255.0f;
    s = s >= 0.5f ? s : 0.0f;
    s = s < 254.5f ? s : 254.5f;
    return (unsigned char)(int)(s + 0.5f);
}

/* One row (or any run) of floats to 8 bits; a loop of its own with
 * restrict pointers, so that it vectorizes (same bytes as the scalar
 * rtp_unorm8, checked for all 2^32 floats). */
static inline void rtp_unorm8_row(const float *restrict src, unsigned char *restrict dst, size_t n)
{
    for (size_t i = 0; i < n; i++) dst[i] = rtp_unorm8(src[i]);
}

/* One message for a failed write of path; e is the errno value (0: none). */
rtp_status rtp_image_write_failed(rtp_error *err, const char *path, const char *what, int e);

#endif
