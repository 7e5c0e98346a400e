/* image.c - image output: PNG, PPM and PFM written here (image_png.c,
 * image_pnm.c), every other format through the OpenImageIO module, loaded
 * on the first image that needs it.
 *
 * The module is searched in order: $RTPACK_OIIO_MODULE (a path), the
 * executable's directory and its ../lib, the build tree (RTPACK_MODULE_DIR,
 * for tests), the install libdir, then the dynamic linker's default path.
 * The module loader's state is the only global here (a pthread_once and what
 * it found); the direct writers use none. */
#include "rtp_image_internal.h"

#include "rtp_file.h"

#include <dlfcn.h>
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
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

rtp_status rtp_image_write_failed(rtp_error *err, const char *path, const char *what, int e)
{
    char msg[256] = "";
    /* XSI strerror_r: strerror may use a static buffer. */
    if (e && strerror_r(e, msg, sizeof msg) != 0) snprintf(msg, sizeof msg, "error %d", e);
    if (!e) return rtp_fail(err, RTP_ERR_IO, "%s: %s", path, what);
    return rtp_fail(err, RTP_ERR_IO, "%s: %s: %s", path, what, msg);
}

/* The direct writers by extension (compared case-insensitively), or NULL
 * when the format goes through OpenImageIO. */
static rtp_image_encode_fn direct_encoder(const char *path)
{
    const char *dot = strrchr(path, '.');
    const char *slash = strrchr(path, '/');
    if (!dot || (slash && dot < slash)) return NULL;
    if (strcasecmp(dot, ".png") == 0) return rtp_image_encode_png;
    if (strcasecmp(dot, ".ppm") == 0) return rtp_image_encode_ppm;
    if (strcasecmp(dot, ".pfm") == 0) return rtp_image_encode_pfm;
    return NULL;
}

int rtp_image_needs_module(const char *path) { return direct_encoder(path) == NULL; }

/* Creates the temporary file "<path>.tmp.<pid>" (O_EXCL; ".<k>" appended
 * while the name is taken, so two threads writing the same path never share
 * a temporary file) with the permissions a plain fopen would give. */
static rtp_status create_temp(const char *path, char *tmp, size_t tmp_size, FILE **out, rtp_error *err)
{
    *out = NULL;
    for (unsigned k = 0; k < 64; k++) {
        int n = k ? snprintf(tmp, tmp_size, "%s.tmp.%ld.%u", path, (long)getpid(), k)
                  : snprintf(tmp, tmp_size, "%s.tmp.%ld", path, (long)getpid());
        if (n < 0 || (size_t)n >= tmp_size) return rtp_fail(err, RTP_ERR_USAGE, "%s: path too long", path);
        int fd = open(tmp, O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
        if (fd < 0 && errno == EEXIST) continue;
        if (fd < 0) return rtp_image_write_failed(err, path, "cannot create", errno);
        *out = fdopen(fd, "wb");
        if (!*out) {
            int e = errno;
            close(fd);
            remove(tmp);
            return rtp_image_write_failed(err, path, "cannot create", e);
        }
        return RTP_OK;
    }
    return rtp_fail(err, RTP_ERR_IO, "%s: cannot create a temporary file: all names in use", path);
}

/* Encodes into the temporary file, then checks the stream's error flag, the
 * flush and the close (where a delayed ENOSPC or EDQUOT, or a network file
 * system's write-back error, shows up), and only then renames into place.
 * On any failure the temporary file is removed and `path` is untouched.
 * No fsync: a frame is cheap to render again after a crash, and a flush to
 * the disk per frame would cost more than the encoding. */
static rtp_status write_direct(const char *path, const rtp_image *img, rtp_image_encode_fn encode, rtp_error *err)
{
    char tmp[4200];
    FILE *fp;
    rtp_status st = create_temp(path, tmp, sizeof tmp, &fp, err);
    if (st) return st;
    st = encode(fp, img, path, err);
    if (!st && ferror(fp)) st = rtp_image_write_failed(err, path, "write error", 0);
    if (!st && fflush(fp) != 0) st = rtp_image_write_failed(err, path, "write error", errno);
    if (fclose(fp) != 0 && !st) st = rtp_image_write_failed(err, path, "write error", errno);
    if (st) {
        remove(tmp);
        return st;
    }
    return rtp_rename_into_place(tmp, path, err);
}

rtp_status rtp_image_write(const char *path, const rtp_image *img, rtp_error *err)
{
    rtp_image_encode_fn encode = direct_encoder(path);
    if (encode) return write_direct(path, img, encode, err);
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
