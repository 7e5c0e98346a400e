/* image_pnm.c - binary PPM (P6, 8-bit) and PFM (float RGB) writers.
 *
 * Both convert row by row into a one-row heap buffer freed before return:
 * no global state, so two threads may write two images at once. */
#include "rtp_image_internal.h"

#include <errno.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

static rtp_status put(FILE *fp, const void *data, size_t n, const char *path, rtp_error *err)
{
    if (n && fwrite(data, 1, n, fp) != n) return rtp_image_write_failed(err, path, "write error", errno);
    return RTP_OK;
}

static rtp_status header(FILE *fp, const char *magic, const rtp_image *img, const char *scale, const char *path,
                         rtp_error *err)
{
    char h[96];
    int n = snprintf(h, sizeof h, "%s\n%u %u\n%s\n", magic, img->width, img->height, scale);
    return put(fp, h, (size_t)n, path, err);
}

static rtp_status check_size(const rtp_image *img, size_t px_bytes, const char *path, rtp_error *err)
{
    if (img->width == 0 || img->height == 0)
        return rtp_fail(err, RTP_ERR_USAGE, "%s: empty image (%ux%u)", path, img->width, img->height);
    if ((uint64_t)img->width > SIZE_MAX / px_bytes)
        return rtp_fail(err, RTP_ERR_USAGE, "%s: image too wide (%u)", path, img->width);
    return RTP_OK;
}

/* P6: "P6\n<w> <h>\n255\n", then rows top to bottom, RGB bytes. */
rtp_status rtp_image_encode_ppm(FILE *fp, const rtp_image *img, const char *path, rtp_error *err)
{
    rtp_status st = check_size(img, 3, path, err);
    if (st) return st;
    const size_t row_bytes = (size_t)img->width * 3;
    unsigned char *row = malloc(row_bytes);
    if (!row) return rtp_fail(err, RTP_ERR_NOMEM, "%s: out of memory", path);
    st = header(fp, "P6", img, "255", path, err);
    for (uint32_t y = 0; !st && y < img->height; y++) {
        const float *src = img->rgb + (size_t)y * row_bytes;
        rtp_unorm8_row(src, row, row_bytes);
        st = put(fp, row, row_bytes, path, err);
    }
    free(row);
    return st;
}

/* PFM: "PF\n<w> <h>\n-1.0\n" (a negative scale means little-endian), then
 * rows bottom to top, three IEEE-754 binary32 per pixel. The bytes are
 * assembled explicitly, so the file is the same on a big-endian host. */
rtp_status rtp_image_encode_pfm(FILE *fp, const rtp_image *img, const char *path, rtp_error *err)
{
    rtp_status st = check_size(img, 12, path, err);
    if (st) return st;
    const size_t row_floats = (size_t)img->width * 3;
    unsigned char *row = malloc(row_floats * 4);
    if (!row) return rtp_fail(err, RTP_ERR_NOMEM, "%s: out of memory", path);
    st = header(fp, "PF", img, "-1.0", path, err);
    for (uint32_t y = img->height; !st && y-- > 0;) {
        const float *src = img->rgb + (size_t)y * row_floats;
        for (size_t i = 0; i < row_floats; i++) {
            uint32_t u;
            memcpy(&u, &src[i], 4);
            row[4 * i + 0] = (unsigned char)u;
            row[4 * i + 1] = (unsigned char)(u >> 8);
            row[4 * i + 2] = (unsigned char)(u >> 16);
            row[4 * i + 3] = (unsigned char)(u >> 24);
        }
        st = put(fp, row, row_floats * 4, path, err);
    }
    free(row);
    return st;
}
