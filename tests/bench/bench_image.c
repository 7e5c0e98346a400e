/* bench_image.c - PNG encoder settings measured on rendered frames: bytes
 * and write time per zlib level, strategy and PNG filter choice, beside
 * the PPM and PFM writers: render/'s encoders, written as rtp_image_write
 * does (a temporary file, checked writes, rename). Frames come in as PFM, which
 * rtplay writes directly:
 *
 *   build/rtplay scene.rtpack -o /tmp/gi/f_%d.pfm --size 1024x1024 --frames 0
 *   build/tests/bench/bench_image [--reps N] /tmp/gi/f_0.pfm ...
 *
 * Prints one CSV row per (frame, setting): the bytes, and the fastest and
 * the median of N writes (default 9; on a shared machine the minimum is
 * the steadier number). The files go to $TMPDIR (default /tmp). */
#include "rtp_image_internal.h"
#include "rtp_file.h"

#include <spng.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <zlib.h>

static double now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec / 1e6;
}

/* PFM as rtp_image_encode_pfm writes it (bench input, trusted). */
static int read_pfm(const char *path, rtp_image *img)
{
    uint8_t *data;
    size_t size;
    rtp_error err = {0};
    if (rtp_read_file(path, &data, &size, &err)) return fprintf(stderr, "%s\n", err.message), -1;
    unsigned w, h;
    float scale;
    int off = 0;
    if (sscanf((const char *)data, "PF\n%u %u\n%f\n%n", &w, &h, &scale, &off) != 3 || off == 0 || scale >= 0 ||
        size - (size_t)off != (size_t)w * h * 12)
        return fprintf(stderr, "%s: not a little-endian RGB PFM\n", path), free(data), -1;
    memset(img, 0, sizeof *img);
    if (rtp_image_alloc(img, w, h, &err)) return fprintf(stderr, "%s\n", err.message), free(data), -1;
    for (unsigned y = 0; y < h; y++) /* bottom row first; host is little-endian */
        memcpy(img->rgb + (size_t)(h - 1 - y) * w * 3, data + off + (size_t)y * w * 12, (size_t)w * 12);
    free(data);
    return 0;
}

typedef struct setting {
    const char *name;
    rtp_png_options o;
} setting;

static const setting settings[] = {
    {"level0 store, no filter", {0, Z_DEFAULT_STRATEGY, 0}},
    {"level1 default, no filter", {1, Z_DEFAULT_STRATEGY, 0}},
    {"level1 default, up", {1, Z_DEFAULT_STRATEGY, SPNG_FILTER_CHOICE_UP}},
    {"level1 default, sub", {1, Z_DEFAULT_STRATEGY, SPNG_FILTER_CHOICE_SUB}},
    {"level1 default, paeth", {1, Z_DEFAULT_STRATEGY, SPNG_FILTER_CHOICE_PAETH}},
    {"level1 default, all", {1, Z_DEFAULT_STRATEGY, SPNG_FILTER_CHOICE_ALL}},
    {"level1 rle, up", {1, Z_RLE, SPNG_FILTER_CHOICE_UP}},
    {"level1 rle, sub", {1, Z_RLE, SPNG_FILTER_CHOICE_SUB}},
    {"level1 rle, paeth", {1, Z_RLE, SPNG_FILTER_CHOICE_PAETH}},
    {"level1 rle, all", {1, Z_RLE, SPNG_FILTER_CHOICE_ALL}},
    {"level1 huffman, up", {1, Z_HUFFMAN_ONLY, SPNG_FILTER_CHOICE_UP}},
    {"level1 huffman, paeth", {1, Z_HUFFMAN_ONLY, SPNG_FILTER_CHOICE_PAETH}},
    {"level3 default, up", {3, Z_DEFAULT_STRATEGY, SPNG_FILTER_CHOICE_UP}},
    {"level3 filtered, all", {3, Z_FILTERED, SPNG_FILTER_CHOICE_ALL}},
    {"level6 default, all (libpng-like)", {6, Z_DEFAULT_STRATEGY, SPNG_FILTER_CHOICE_ALL}},
    {"level6 filtered, all (spng default)", {6, Z_FILTERED, SPNG_FILTER_CHOICE_ALL}},
    {"level9 default, all", {9, Z_DEFAULT_STRATEGY, SPNG_FILTER_CHOICE_ALL}},
};

static const rtp_png_options *bench_options; /* bench only: the encoder under test */

static rtp_status encode_bench(FILE *fp, const rtp_image *img, const char *path, rtp_error *err)
{
    return rtp_image_encode_png_with(fp, img, bench_options, path, err);
}

/* Writes like rtp_image_write (temporary file, checked, renamed). */
static int write_one(const char *path, const rtp_image *img, rtp_image_encode_fn enc, double *ms, long *bytes)
{
    rtp_error err = {0};
    char tmp[4200];
    rtp_temp_path_for(path, tmp, sizeof tmp);
    double t0 = now_ms();
    FILE *fp = fopen(tmp, "wb");
    rtp_status st = fp ? enc(fp, img, path, &err) : RTP_ERR_IO;
    if (fp && (fflush(fp) != 0 || ferror(fp))) st = RTP_ERR_IO;
    if (fp && fclose(fp) != 0) st = RTP_ERR_IO;
    if (!st) st = rtp_rename_into_place(tmp, path, &err);
    *ms = now_ms() - t0;
    if (st) return fprintf(stderr, "%s: write failed: %s\n", path, err.message), -1;
    FILE *r = fopen(path, "rb");
    fseek(r, 0, SEEK_END);
    *bytes = ftell(r);
    fclose(r);
    return 0;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static int measure(const char *frame, const char *name, const char *out, const rtp_image *img,
                   rtp_image_encode_fn enc, int reps)
{
    double t[64];
    long bytes = 0;
    for (int r = 0; r < reps; r++)
        if (write_one(out, img, enc, &t[r], &bytes)) return -1;
    qsort(t, (size_t)reps, sizeof t[0], cmp_double);
    printf("%s,%ux%u,\"%s\",%ld,%.2f,%.2f\n", frame, img->width, img->height, name, bytes, t[0], t[reps / 2]);
    fflush(stdout);
    remove(out);
    return 0;
}

int main(int argc, char **argv)
{
    int reps = 9, first = 1;
    if (argc > 2 && strcmp(argv[1], "--reps") == 0) {
        reps = atoi(argv[2]);
        first = 3;
    }
    if (reps < 1 || reps > 64 || first >= argc) {
        fprintf(stderr, "usage: bench_image [--reps N (1-64)] FRAME.pfm...\n");
        return 1;
    }
    const char *tmpdir = getenv("TMPDIR") ? getenv("TMPDIR") : "/tmp";
    char png[4096], ppm[4096], pfm[4096];
    snprintf(png, sizeof png, "%s/bench_image.png", tmpdir);
    snprintf(ppm, sizeof ppm, "%s/bench_image.ppm", tmpdir);
    snprintf(pfm, sizeof pfm, "%s/bench_image.pfm", tmpdir);
    printf("frame,size,setting,bytes,min_ms,median_ms\n");
    for (int i = first; i < argc; i++) {
        rtp_image img;
        if (read_pfm(argv[i], &img)) return 2;
        const char *base = strrchr(argv[i], '/') ? strrchr(argv[i], '/') + 1 : argv[i];
        for (size_t s = 0; s < sizeof settings / sizeof settings[0]; s++) {
            bench_options = &settings[s].o;
            if (measure(base, settings[s].name, png, &img, encode_bench, reps)) return 2;
        }
        if (measure(base, "rtp_image_write default PNG", png, &img, rtp_image_encode_png, reps)) return 2;
        if (measure(base, "PPM", ppm, &img, rtp_image_encode_ppm, reps)) return 2;
        if (measure(base, "PFM", pfm, &img, rtp_image_encode_pfm, reps)) return 2;
        rtp_image_free(&img);
    }
    return 0;
}
