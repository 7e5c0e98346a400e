/* test_render_image.c - the direct image writers (PNG via libspng, PPM,
 * PFM): exact bytes, a PNG decoded back, OpenImageIO never loaded for them,
 * every write failure (a file-size limit standing in for a full disk) gives
 * RTP_ERR_IO with neither the target nor a temporary file left, and frames
 * written from several threads at once. */
#define _GNU_SOURCE /* dl_iterate_phdr: which shared objects are loaded */
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <setjmp.h>
#include <cmocka.h>

#include "testutil.h"

#include "rtp_file.h"
#include "rtp_render.h"

#include <dirent.h>
#include <link.h>
#include <math.h>
#include <pthread.h>
#include <signal.h>
#include <spng.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

static char dir[4096];

/* The reference conversion, written as OpenImageIO's convert_type does it
 * (independently of render/'s rtp_unorm8). */
static unsigned char ref8(float x)
{
    float s = roundf(x * 255.0f);
    if (!(s > 0)) return 0;
    return s > 255 ? 255 : (unsigned char)s;
}

/* A w x h image whose values cover the awkward cases first (rounding ties
 * k+0.5, just below them, out of range, NaN, inf), then a smooth shading
 * with some noise (so that a PNG of it does not shrink to nothing). */
static float *make_rgb(uint32_t w, uint32_t h, unsigned seed)
{
    size_t n = (size_t)w * h * 3;
    float *v = malloc(n * sizeof *v);
    assert_non_null(v);
    const float special[] = {0.5f / 255, 2.5f / 255, 0.49999997f / 255, 127.5f / 255, 254.5f / 255,
                             -0.25f,     1.75f,      NAN,               INFINITY,     -INFINITY,
                             0.0f,       1.0f};
    for (size_t i = 0; i < n; i++) {
        size_t px = i / 3, x = px % w, y = px / w;
        v[i] = i < sizeof special / sizeof special[0]
                   ? special[i]
                   : 0.5f + 0.4f * sinf(0.11f * (float)x + 0.07f * (float)(y + seed) + 2.1f * (float)(i % 3)) +
                         0.05f * (float)((i * 2654435761u + seed) >> 7 & 1023) / 1023;
    }
    return v;
}

static int exists(const char *path)
{
    struct stat sb;
    return stat(path, &sb) == 0;
}

/* Number of entries in dir other than . and .. */
static int dir_entries(const char *d)
{
    DIR *dp = opendir(d);
    assert_non_null(dp);
    int n = 0;
    for (struct dirent *e; (e = readdir(dp));)
        if (strcmp(e->d_name, ".") && strcmp(e->d_name, "..")) n++;
    closedir(dp);
    return n;
}

static uint8_t *slurp(const char *path, size_t *size)
{
    uint8_t *data;
    rtp_error err = {0};
    assert_int_equal(rtp_read_file(path, &data, size, &err), RTP_OK);
    return data;
}

static int find_module(struct dl_phdr_info *info, size_t size, void *found)
{
    (void)size;
    if (info->dlpi_name && strstr(info->dlpi_name, "librtpack_oiio")) *(int *)found = 1;
    return 0;
}

static int module_loaded(void)
{
    int found = 0;
    dl_iterate_phdr(find_module, &found);
    return found;
}

static int setup(void **state)
{
    (void)state;
    const char *d = rtp_test_tmpdir("test_render_image");
    if (!d) return -1;
    snprintf(dir, sizeof dir, "%s", d);
    return 0;
}

static void test_needs_module(void **state)
{
    (void)state;
    assert_int_equal(rtp_image_needs_module("a.png"), 0);
    assert_int_equal(rtp_image_needs_module("out/F_0001.PNG"), 0);
    assert_int_equal(rtp_image_needs_module("x.Ppm"), 0);
    assert_int_equal(rtp_image_needs_module("x.pfm"), 0);
    assert_int_equal(rtp_image_needs_module("x.exr"), 1);
    assert_int_equal(rtp_image_needs_module("x.tif"), 1);
    assert_int_equal(rtp_image_needs_module("x.jpg"), 1);
    assert_int_equal(rtp_image_needs_module("x.png.exr"), 1);
    assert_int_equal(rtp_image_needs_module("png"), 1);
    assert_int_equal(rtp_image_needs_module("dir.png/frame"), 1);
}

static void test_ppm_bytes(void **state)
{
    (void)state;
    const uint32_t w = 5, h = 3;
    float *v = make_rgb(w, h, 0);
    rtp_image img = {.width = w, .height = h, .rgb = v};
    const char *path = rtp_test_join(dir, "exact.ppm");
    rtp_error err = {0};
    assert_int_equal(rtp_image_write(path, &img, &err), RTP_OK);
    size_t size;
    uint8_t *got = slurp(path, &size);
    const char head[] = "P6\n5 3\n255\n";
    const size_t hl = sizeof head - 1;
    assert_int_equal(size, hl + (size_t)w * h * 3);
    assert_memory_equal(got, head, hl);
    for (size_t i = 0; i < (size_t)w * h * 3; i++) assert_int_equal(got[hl + i], ref8(v[i]));
    /* The awkward values spelled out: ties round up, out of range clamps,
     * NaN is 0, inf 255, -inf 0. */
    const uint8_t first[] = {1, 3, 0, 128, 255, 0, 255, 0, 255, 0, 0, 255};
    assert_memory_equal(got + hl, first, sizeof first);
    free(got);
    free(v);
}

static void test_pfm_bytes(void **state)
{
    (void)state;
    const uint32_t w = 4, h = 3;
    float *v = make_rgb(w, h, 1);
    rtp_image img = {.width = w, .height = h, .rgb = v};
    const char *path = rtp_test_join(dir, "exact.pfm");
    rtp_error err = {0};
    assert_int_equal(rtp_image_write(path, &img, &err), RTP_OK);
    size_t size;
    uint8_t *got = slurp(path, &size);
    const char head[] = "PF\n4 3\n-1.0\n";
    const size_t hl = sizeof head - 1;
    assert_int_equal(size, hl + (size_t)w * h * 12);
    assert_memory_equal(got, head, hl);
    /* Rows bottom to top, each float little-endian, bit for bit (NaN too). */
    const uint8_t *p = got + hl;
    for (uint32_t y = h; y-- > 0;)
        for (size_t i = 0; i < (size_t)w * 3; i++, p += 4) {
            uint32_t want;
            memcpy(&want, &v[(size_t)y * w * 3 + i], 4);
            uint32_t le = (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
            assert_int_equal(le, want);
        }
    free(got);
    free(v);
}

/* Decodes a PNG with libspng into 8-bit RGB; checks its header. */
static uint8_t *decode_png(const char *path, uint32_t w, uint32_t h)
{
    size_t size;
    uint8_t *data = slurp(path, &size);
    spng_ctx *ctx = spng_ctx_new(0);
    assert_non_null(ctx);
    assert_int_equal(spng_set_png_buffer(ctx, data, size), 0);
    struct spng_ihdr ihdr;
    assert_int_equal(spng_get_ihdr(ctx, &ihdr), 0);
    assert_int_equal(ihdr.width, w);
    assert_int_equal(ihdr.height, h);
    assert_int_equal(ihdr.bit_depth, 8);
    assert_int_equal(ihdr.color_type, SPNG_COLOR_TYPE_TRUECOLOR);
    uint8_t intent = 9;
    assert_int_equal(spng_get_srgb(ctx, &intent), 0);
    assert_int_equal(intent, 0);
    size_t len;
    assert_int_equal(spng_decoded_image_size(ctx, SPNG_FMT_RGB8, &len), 0);
    assert_int_equal(len, (size_t)w * h * 3);
    uint8_t *px = malloc(len);
    assert_non_null(px);
    assert_int_equal(spng_decode_image(ctx, px, len, SPNG_FMT_RGB8, 0), 0);
    spng_ctx_free(ctx);
    free(data);
    return px;
}

static void test_png_round_trip(void **state)
{
    (void)state;
    const uint32_t w = 61, h = 37;
    float *v = make_rgb(w, h, 2);
    rtp_image img = {.width = w, .height = h, .rgb = v};
    rtp_error err = {0};
    const char *path = rtp_test_join(dir, "round.png");
    assert_int_equal(rtp_image_write(path, &img, &err), RTP_OK);
    uint8_t *px = decode_png(path, w, h);
    for (size_t i = 0; i < (size_t)w * h * 3; i++) assert_int_equal(px[i], ref8(v[i]));
    free(px);
    /* Upper-case extension: same writer. */
    const char *upper = rtp_test_join(dir, "ROUND.PNG");
    assert_int_equal(rtp_image_write(upper, &img, &err), RTP_OK);
    size_t a_size, b_size;
    uint8_t *a = slurp(path, &a_size), *b = slurp(upper, &b_size);
    assert_int_equal(a_size, b_size);
    assert_memory_equal(a, b, a_size);
    free(a);
    free(b);
    free(v);
}

/* Runs after the writes above: none of them loaded OpenImageIO. */
static void test_direct_formats_do_not_load_module(void **state)
{
    (void)state;
    float v[12] = {0.1f, 0.2f, 0.3f, 0.4f, 0.5f, 0.6f, 0.7f, 0.8f, 0.9f, 1, 0, 0.5f};
    rtp_image img = {.width = 2, .height = 2, .rgb = v};
    rtp_error err = {0};
    assert_int_equal(rtp_image_write(rtp_test_join(dir, "m.png"), &img, &err), RTP_OK);
    assert_int_equal(rtp_image_write(rtp_test_join(dir, "m.ppm"), &img, &err), RTP_OK);
    assert_int_equal(rtp_image_write(rtp_test_join(dir, "m.pfm"), &img, &err), RTP_OK);
    assert_int_equal(module_loaded(), 0);
}

/* In a child process: limit files to `limit` bytes (SIGXFSZ ignored, so a
 * write past it fails with EFBIG, as on a full disk with ENOSPC) and write;
 * the exit status is the rtp_status. */
static int write_limited(const char *path, const rtp_image *img, rlim_t limit)
{
    fflush(NULL);
    pid_t pid = fork();
    assert_true(pid >= 0);
    if (pid == 0) {
        struct rlimit rl = {.rlim_cur = limit, .rlim_max = limit};
        signal(SIGXFSZ, SIG_IGN);
        if (setrlimit(RLIMIT_FSIZE, &rl) != 0) _exit(100);
        rtp_error err = {0};
        rtp_status st = rtp_image_write(path, img, &err);
        if (st != RTP_OK && (err.code != st || !strstr(err.message, path))) _exit(101);
        _exit((int)st);
    }
    int status;
    assert_int_equal(waitpid(pid, &status, 0), pid);
    assert_true(WIFEXITED(status));
    return WEXITSTATUS(status);
}

static void full_disk_case(const char *ext)
{
    const uint32_t w = 64, h = 48;
    float *v = make_rgb(w, h, 3);
    rtp_image img = {.width = w, .height = h, .rgb = v};
    rtp_error err = {0};
    char sub[4200], name[64];
    snprintf(sub, sizeof sub, "%s/full_%s", dir, ext);
    assert_int_equal(mkdir(sub, 0777), 0);
    snprintf(name, sizeof name, "frame.%s", ext);
    char path[4300];
    snprintf(path, sizeof path, "%s/%s", sub, name);

    /* The size of the complete file, written without a limit elsewhere. */
    char ref_path[4300];
    snprintf(ref_path, sizeof ref_path, "%s/ref.%s", dir, ext);
    assert_int_equal(rtp_image_write(ref_path, &img, &err), RTP_OK);
    size_t full;
    uint8_t *ref = slurp(ref_path, &full);
    assert_true(full > 4097);

    /* Every limit short of the full size fails cleanly: nothing left. */
    const rlim_t limits[] = {0, 1, 8, 11, 12, 13, 33, 100, 4095, 4096, 4097, full / 2, full - 2, full - 1};
    for (size_t i = 0; i < sizeof limits / sizeof limits[0]; i++) {
        assert_int_equal(write_limited(path, &img, limits[i]), RTP_ERR_IO);
        assert_false(exists(path));
        assert_int_equal(dir_entries(sub), 0);
    }
    /* Exactly enough room: written, byte for byte the unlimited file. */
    assert_int_equal(write_limited(path, &img, full), RTP_OK);
    size_t got_size;
    uint8_t *got = slurp(path, &got_size);
    assert_int_equal(got_size, full);
    assert_memory_equal(got, ref, full);
    free(got);
    assert_int_equal(dir_entries(sub), 1);

    /* A failed rewrite leaves the previous frame as it was. */
    for (size_t k = 0; k < (size_t)w * h * 3; k++) v[k] = 1.0f - v[k];
    assert_int_equal(write_limited(path, &img, full / 2), RTP_ERR_IO);
    got = slurp(path, &got_size);
    assert_int_equal(got_size, full);
    assert_memory_equal(got, ref, full);
    free(got);
    assert_int_equal(dir_entries(sub), 1);
    free(ref);
    free(v);
}

static void test_full_disk_png(void **state)
{
    (void)state;
    full_disk_case("png");
}
static void test_full_disk_ppm(void **state)
{
    (void)state;
    full_disk_case("ppm");
}
static void test_full_disk_pfm(void **state)
{
    (void)state;
    full_disk_case("pfm");
}

static void test_unwritable_dir(void **state)
{
    (void)state;
    float v[3] = {0.5f, 0.5f, 0.5f};
    rtp_image img = {.width = 1, .height = 1, .rgb = v};
    rtp_error err = {0};
    assert_int_equal(rtp_image_write(rtp_test_join(dir, "no/such/dir/f.png"), &img, &err), RTP_ERR_IO);
    assert_non_null(strstr(err.message, "f.png"));
    rtp_error err2 = {0};
    rtp_image empty = {.width = 0, .height = 4, .rgb = v};
    assert_int_equal(rtp_image_write(rtp_test_join(dir, "empty.ppm"), &empty, &err2), RTP_ERR_USAGE);
    assert_false(exists(rtp_test_join(dir, "empty.ppm")));
}

/* Four threads, each writing its own frames of all three formats and the
 * same shared path: every private file is exactly what one thread writes
 * alone, and the shared one is one of the complete versions. */
#define THREADS 4
#define ROUNDS 6
typedef struct job {
    int id;
    rtp_status st;
} job;

static void *writer(void *arg)
{
    job *j = arg;
    const uint32_t w = 96, h = 64;
    float *v = make_rgb(w, h, (unsigned)j->id * 17);
    rtp_image img = {.width = w, .height = h, .rgb = v};
    static const char *const ext[] = {"png", "ppm", "pfm"};
    j->st = RTP_OK;
    for (int r = 0; r < ROUNDS && !j->st; r++) {
        char p[4300];
        rtp_error err = {0};
        snprintf(p, sizeof p, "%s/t%d_%d.%s", dir, j->id, r, ext[r % 3]);
        j->st = rtp_image_write(p, &img, &err);
        snprintf(p, sizeof p, "%s/shared.png", dir);
        if (!j->st) j->st = rtp_image_write(p, &img, &err);
    }
    free(v);
    return NULL;
}

static void test_threads(void **state)
{
    (void)state;
    pthread_t t[THREADS];
    job jobs[THREADS];
    for (int i = 0; i < THREADS; i++) {
        jobs[i].id = i;
        assert_int_equal(pthread_create(&t[i], NULL, writer, &jobs[i]), 0);
    }
    for (int i = 0; i < THREADS; i++) {
        assert_int_equal(pthread_join(t[i], NULL), 0);
        assert_int_equal(jobs[i].st, RTP_OK);
    }
    const uint32_t w = 96, h = 64;
    int shared_matches = 0;
    uint8_t *shared = decode_png(rtp_test_join(dir, "shared.png"), w, h);
    for (int i = 0; i < THREADS; i++) {
        float *v = make_rgb(w, h, (unsigned)i * 17);
        char p[4300];
        snprintf(p, sizeof p, "%s/t%d_0.png", dir, i);
        uint8_t *px = decode_png(p, w, h);
        for (size_t k = 0; k < (size_t)w * h * 3; k++) assert_int_equal(px[k], ref8(v[k]));
        if (memcmp(px, shared, (size_t)w * h * 3) == 0) shared_matches++;
        free(px);
        snprintf(p, sizeof p, "%s/t%d_1.ppm", dir, i);
        size_t size;
        uint8_t *ppm = slurp(p, &size);
        const size_t hl = sizeof "P6\n96 64\n255\n" - 1;
        assert_int_equal(size, hl + (size_t)w * h * 3);
        for (size_t k = 0; k < (size_t)w * h * 3; k++) assert_int_equal(ppm[hl + k], ref8(v[k]));
        free(ppm);
        free(v);
    }
    free(shared);
    assert_int_equal(shared_matches, 1);
    /* No temporary file survived. */
    DIR *dp = opendir(dir);
    assert_non_null(dp);
    for (struct dirent *e; (e = readdir(dp));) assert_null(strstr(e->d_name, ".tmp."));
    closedir(dp);
}

/* Last: other formats still go through OpenImageIO, loaded only now; its
 * reader sees the direct writers' PNG and PFM as written. */
static void test_other_formats_use_module(void **state)
{
    (void)state;
    assert_int_equal(module_loaded(), 0);
    const uint32_t w = 16, h = 8;
    float *v = make_rgb(w, h, 4);
    for (size_t i = 0; i < 12; i++) v[i] = 0.25f; /* OIIO's reader need not agree on NaN */
    rtp_image img = {.width = w, .height = h, .rgb = v};
    rtp_error err = {0};
    const char *tif = rtp_test_join(dir, "oiio.tif");
    assert_int_equal(rtp_image_write(tif, &img, &err), RTP_OK);
    assert_int_equal(module_loaded(), 1);
    const char *png = rtp_test_join(dir, "direct.png");
    const char *pfm = rtp_test_join(dir, "direct.pfm");
    assert_int_equal(rtp_image_write(png, &img, &err), RTP_OK);
    assert_int_equal(rtp_image_write(pfm, &img, &err), RTP_OK);
    rtp_image a, b, c;
    assert_int_equal(rtp_image_read(tif, &a, &err), RTP_OK);
    assert_int_equal(rtp_image_read(png, &b, &err), RTP_OK);
    assert_int_equal(rtp_image_read(pfm, &c, &err), RTP_OK);
    assert_int_equal(b.width, w);
    assert_int_equal(b.height, h);
    assert_int_equal(c.width, w);
    assert_int_equal(c.height, h);
    /* The 8-bit TIFF (OIIO's conversion) and the direct PNG agree exactly;
     * the PFM is the floats themselves, top row first once read. */
    assert_memory_equal(a.rgb, b.rgb, (size_t)w * h * 3 * sizeof(float));
    assert_memory_equal(c.rgb, v, (size_t)w * h * 3 * sizeof(float));
    rtp_image_free(&a);
    rtp_image_free(&b);
    rtp_image_free(&c);
    free(v);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_needs_module),
        cmocka_unit_test(test_ppm_bytes),
        cmocka_unit_test(test_pfm_bytes),
        cmocka_unit_test(test_png_round_trip),
        cmocka_unit_test(test_direct_formats_do_not_load_module),
        cmocka_unit_test(test_full_disk_png),
        cmocka_unit_test(test_full_disk_ppm),
        cmocka_unit_test(test_full_disk_pfm),
        cmocka_unit_test(test_unwritable_dir),
        cmocka_unit_test(test_threads),
        cmocka_unit_test(test_other_formats_use_module),
    };
    return cmocka_run_group_tests(tests, setup, NULL);
}
