/* image.c - image output through the OpenImageIO module, loaded on first use.
 *
 * The module is searched in order: $RTPACK_OIIO_MODULE (a path), the
 * executable's directory and its ../lib, the build tree (RTPACK_MODULE_DIR,
 * for tests), the install libdir, then the dynamic linker's default path. */
#include "rtp_render.h"

#include <dlfcn.h>
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#define MODULE_NAME "librtpack_oiio.so"

typedef rtp_status (*write_fn)(const char *, const rtp_image *, rtp_error *);
typedef rtp_status (*read_fn)(const char *, rtp_image *, rtp_error *);

static pthread_once_t once = PTHREAD_ONCE_INIT;
static write_fn fn_write;
static read_fn fn_read;
static char load_error[1024];

static void *try_open(const char *path)
{
    void *h = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!h && !load_error[0]) snprintf(load_error, sizeof load_error, "%s", dlerror());
    return h;
}

static void load_module(void)
{
    void *h = NULL;
    const char *env = getenv("RTPACK_OIIO_MODULE");
    if (env && *env) h = try_open(env);
    char exe[4096], path[4200];
    ssize_t n = readlink("/proc/self/exe", exe, sizeof exe - 1);
    if (!h && n > 0) {
        exe[n] = 0;
        char *slash = strrchr(exe, '/');
        if (slash) *slash = 0;
        snprintf(path, sizeof path, "%s/" MODULE_NAME, exe);
        if (access(path, R_OK) == 0) h = try_open(path);
        snprintf(path, sizeof path, "%s/../lib/" MODULE_NAME, exe);
        if (!h && access(path, R_OK) == 0) h = try_open(path);
    }
#ifdef RTPACK_MODULE_DIR
    if (!h && access(RTPACK_MODULE_DIR "/" MODULE_NAME, R_OK) == 0) h = try_open(RTPACK_MODULE_DIR "/" MODULE_NAME);
#endif
#ifdef RTPACK_INSTALL_LIBDIR
    if (!h && access(RTPACK_INSTALL_LIBDIR "/" MODULE_NAME, R_OK) == 0) h = try_open(RTPACK_INSTALL_LIBDIR "/" MODULE_NAME);
#endif
    if (!h) h = try_open(MODULE_NAME);
    if (!h) return;
    fn_write = (write_fn)(uintptr_t)dlsym(h, "rtp_oiio_write");
    fn_read = (read_fn)(uintptr_t)dlsym(h, "rtp_oiio_read");
    if (!fn_write || !fn_read) snprintf(load_error, sizeof load_error, "%s: missing symbols", MODULE_NAME);
}

static rtp_status need_module(const char *path, rtp_error *err)
{
    pthread_once(&once, load_module);
    if (fn_write && fn_read) return RTP_OK;
    return rtp_fail(err, RTP_ERR_RUNTIME, "%s: cannot load the image module " MODULE_NAME ": %s", path,
                    load_error[0] ? load_error : "not found");
}

rtp_status rtp_image_write(const char *path, const rtp_image *img, rtp_error *err)
{
    rtp_status st = need_module(path, err);
    return st ? st : fn_write(path, img, err);
}

rtp_status rtp_image_read(const char *path, rtp_image *img, rtp_error *err)
{
    memset(img, 0, sizeof *img);
    rtp_status st = need_module(path, err);
    return st ? st : fn_read(path, img, err);
}

void rtp_image_preload(void) { pthread_once(&once, load_module); }

/* PSNR over RGB with peak 1 (values as written: sRGB-encoded in [0,1]). */
rtp_status rtp_image_compare(const rtp_image *a, const rtp_image *b, double *psnr, double *max_abs, rtp_error *err)
{
    if (a->width != b->width || a->height != b->height)
        return rtp_fail(err, RTP_ERR_USAGE, "image compare: sizes differ (%ux%u vs %ux%u)", a->width, a->height,
                        b->width, b->height);
    size_t n = (size_t)a->width * a->height * 3;
    double se = 0, worst = 0;
    for (size_t i = 0; i < n; i++) {
        double d = fabs((double)a->rgb[i] - b->rgb[i]);
        se += d * d;
        if (d > worst) worst = d;
    }
    double mse = n ? se / n : 0;
    *psnr = mse > 0 ? 10 * log10(1.0 / mse) : INFINITY;
    *max_abs = worst;
    return RTP_OK;
}
