#include "rtp_file.h"

#include <errno.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

rtp_status rtp_read_file(const char *path, uint8_t **data, size_t *size, rtp_error *err)
{
    *data = NULL;
    *size = 0;
    FILE *fp = fopen(path, "rb");
    if (!fp) return rtp_fail(err, RTP_ERR_IO, "%s: cannot open: %s", path, strerror(errno));
    if (fseek(fp, 0, SEEK_END) != 0) {
        fclose(fp);
        return rtp_fail(err, RTP_ERR_IO, "%s: cannot seek: %s", path, strerror(errno));
    }
    long len = ftell(fp);
    if (len < 0) {
        fclose(fp);
        return rtp_fail(err, RTP_ERR_IO, "%s: not a regular file", path);
    }
    rewind(fp);
    uint8_t *buf = malloc((size_t)len + 1);
    if (!buf) {
        fclose(fp);
        return rtp_fail(err, RTP_ERR_NOMEM, "%s: out of memory reading %ld bytes", path, len);
    }
    size_t got = fread(buf, 1, (size_t)len, fp);
    int bad = ferror(fp);
    fclose(fp);
    if (bad || got != (size_t)len) {
        free(buf);
        return rtp_fail(err, RTP_ERR_IO, "%s: read error", path);
    }
    buf[len] = 0;
    *data = buf;
    *size = (size_t)len;
    return RTP_OK;
}

void rtp_temp_path_for(const char *path, char *out, size_t out_size)
{
    snprintf(out, out_size, "%s.tmp.%ld", path, (long)getpid());
}

rtp_status rtp_rename_into_place(const char *tmp, const char *path, rtp_error *err)
{
    if (rename(tmp, path) != 0) {
        int e = errno;
        remove(tmp);
        return rtp_fail(err, RTP_ERR_IO, "%s: cannot rename temporary file into place: %s", path, strerror(e));
    }
    return RTP_OK;
}

rtp_status rtp_atomic_open(rtp_atomic_file *f, const char *path, rtp_error *err)
{
    memset(f, 0, sizeof *f);
    if (strlen(path) + 32 >= sizeof f->tmp_path)
        return rtp_fail(err, RTP_ERR_USAGE, "%s: path too long", path);
    snprintf(f->final_path, sizeof f->final_path, "%s", path);
    rtp_temp_path_for(path, f->tmp_path, sizeof f->tmp_path);
    f->fp = fopen(f->tmp_path, "wb");
    if (!f->fp) return rtp_fail(err, RTP_ERR_IO, "%s: cannot create: %s", path, strerror(errno));
    return RTP_OK;
}

rtp_status rtp_atomic_commit(rtp_atomic_file *f, rtp_error *err)
{
    int bad = ferror(f->fp);
    if (fflush(f->fp) != 0) bad = 1;
    if (!bad && fsync(fileno(f->fp)) != 0 && errno != EINVAL) bad = 1;
    if (fclose(f->fp) != 0) bad = 1;
    f->fp = NULL;
    if (bad) {
        remove(f->tmp_path);
        return rtp_fail(err, RTP_ERR_IO, "%s: write error", f->final_path);
    }
    return rtp_rename_into_place(f->tmp_path, f->final_path, err);
}

void rtp_atomic_abort(rtp_atomic_file *f)
{
    if (f->fp) fclose(f->fp);
    f->fp = NULL;
    if (f->tmp_path[0]) remove(f->tmp_path);
}

rtp_status rtp_make_dirs(const char *dir, rtp_error *err)
{
    char buf[4096];
    if (strlen(dir) >= sizeof buf) return rtp_fail(err, RTP_ERR_USAGE, "%s: path too long", dir);
    snprintf(buf, sizeof buf, "%s", dir);
    for (char *p = buf + 1;; p++) {
        if (*p != '/' && *p != 0) continue;
        char c = *p;
        *p = 0;
        if (mkdir(buf, 0777) != 0 && errno != EEXIST)
            return rtp_fail(err, RTP_ERR_IO, "%s: cannot create directory: %s", buf, strerror(errno));
        *p = c;
        if (!c) break;
    }
    return RTP_OK;
}
