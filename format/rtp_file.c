#include "rtp_file.h"

#include <dirent.h>
#include <errno.h>
#include <signal.h>
#include <fcntl.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

/* Only regular files are read: a directory would report a bogus size, a
 * FIFO or a device could block forever or never end. O_NONBLOCK keeps open()
 * itself from waiting for a FIFO's writer; the type is checked on the opened
 * descriptor (fstat), so a path swapped after a stat() cannot slip through. */
rtp_status rtp_open_regular(const char *path, int *fd_out, uint64_t *size, rtp_error *err)
{
    *fd_out = -1;
    *size = 0;
    int fd = open(path, O_RDONLY | O_CLOEXEC | O_NONBLOCK | O_NOCTTY);
    if (fd < 0) return rtp_fail(err, RTP_ERR_IO, "%s: cannot open: %s", path, strerror(errno));
    struct stat sb;
    if (fstat(fd, &sb) != 0) {
        int e = errno;
        close(fd);
        return rtp_fail(err, RTP_ERR_IO, "%s: cannot stat: %s", path, strerror(e));
    }
    if (!S_ISREG(sb.st_mode)) {
        close(fd);
        return rtp_fail(err, RTP_ERR_IO, "%s: not a regular file", path);
    }
    int fl = fcntl(fd, F_GETFL);
    if (fl != -1) (void)fcntl(fd, F_SETFL, fl & ~O_NONBLOCK);
    *fd_out = fd;
    *size = (uint64_t)sb.st_size;
    return RTP_OK;
}

/* Reads len bytes of fd into a malloc'd buffer with pad zero bytes after
 * them. */
static rtp_status read_fd(int fd, uint64_t len, size_t pad, const char *path, uint8_t **data, rtp_error *err)
{
    *data = NULL;
    if (len > (uint64_t)PTRDIFF_MAX - pad)
        return rtp_fail(err, RTP_ERR_NOMEM, "%s: out of memory reading %llu bytes", path, (unsigned long long)len);
    uint8_t *buf = malloc((size_t)len + pad);
    if (!buf) return rtp_fail(err, RTP_ERR_NOMEM, "%s: out of memory reading %llu bytes", path, (unsigned long long)len);
    /* Read what fstat announced; a file that shrinks meanwhile is a read
     * error, one that grows is read up to the announced size. */
    size_t got = 0;
    while (got < (size_t)len) {
        ssize_t r = read(fd, buf + got, (size_t)len - got);
        if (r < 0 && errno == EINTR) continue;
        if (r <= 0) {
            int e = r < 0 ? errno : 0;
            free(buf);
            return rtp_fail(err, RTP_ERR_IO, "%s: read error at byte %zu: %s", path, got,
                            e ? strerror(e) : "file shrank while being read");
        }
        got += (size_t)r;
    }
    memset(buf + len, 0, pad);
    *data = buf;
    return RTP_OK;
}

rtp_status rtp_read_file(const char *path, uint8_t **data, size_t *size, rtp_error *err)
{
    *data = NULL;
    *size = 0;
    int fd;
    uint64_t len;
    rtp_status st = rtp_open_regular(path, &fd, &len, err);
    if (st) return st;
    st = read_fd(fd, len, 1, path, data, err);
    close(fd);
    if (st == RTP_OK) *size = (size_t)len;
    return st;
}

rtp_status rtp_map_file(const char *path, rtp_file_map *m, rtp_error *err)
{
    memset(m, 0, sizeof *m);
    int fd;
    uint64_t len;
    rtp_status st = rtp_open_regular(path, &fd, &len, err);
    if (st) return st;
#if defined(__linux__) && defined(MAP_POPULATE)
    const long page = sysconf(_SC_PAGESIZE);
    if (len >= RTP_MAP_MIN && page > 0 && len <= (uint64_t)PTRDIFF_MAX - 2 * (uint64_t)page) {
        /* Reserve the file's pages plus one more, anonymous and zero, then
         * map the file over the front: the bytes after the file are zeros
         * either way (the rest of a partial last page is zero-filled by the
         * kernel, a full one is followed by the anonymous page), at least a
         * page of them, so text readers get their NUL terminator and
         * padding without a copy. */
        const size_t flen = ((size_t)len + (size_t)page - 1) & ~((size_t)page - 1);
        const size_t total = flen + (size_t)page;
        void *base = mmap(NULL, total, PROT_READ, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
        if (base != MAP_FAILED) {
            void *f = mmap(base, (size_t)len, PROT_READ, MAP_PRIVATE | MAP_FIXED | MAP_POPULATE, fd, 0);
            if (f == base) {
                close(fd);
                m->data = base;
                m->size = (size_t)len;
                m->map_base = base;
                m->map_len = total;
                return RTP_OK;
            }
            munmap(base, total);
        }
        /* No mapping (an address-space limit, a file system without mmap):
         * read it instead. */
    }
#endif
    uint8_t *buf;
    st = read_fd(fd, len, RTP_MAP_PAD, path, &buf, err);
    close(fd);
    if (st) return st;
    m->data = buf;
    m->size = (size_t)len;
    m->heap = buf;
    return RTP_OK;
}

void rtp_unmap_file(rtp_file_map *m)
{
#if defined(__linux__) && defined(MAP_POPULATE)
    if (m->map_base) munmap(m->map_base, m->map_len);
#endif
    free(m->heap);
    memset(m, 0, sizeof *m);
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

/* A writer killed between creating its temporary and renaming it (SIGKILL,
 * a power cut) leaves "<path>.tmp.<pid>" behind. The next write of the same
 * path removes those whose process no longer exists (kill(pid, 0) fails with
 * ESRCH); a live process's temporary, and any other name, is left alone.
 * The PID test is only meaningful on one machine: a folder shared between
 * hosts (NFS) could see another host's live temporary as stale. */
static void remove_stale_temps(const char *path)
{
    const char *slash = strrchr(path, '/');
    char dir[4096];
    const char *base = slash ? slash + 1 : path;
    if (slash) {
        size_t n = (size_t)(slash - path);
        if (n >= sizeof dir) return;
        memcpy(dir, path, n);
        dir[n ? n : 1] = 0;
        if (!n) dir[0] = '/';
    } else {
        snprintf(dir, sizeof dir, ".");
    }
    size_t blen = strlen(base);
    if (!blen) return;
    DIR *d = opendir(dir);
    if (!d) return;
    for (struct dirent *e; (e = readdir(d)) != NULL;) {
        const char *nm = e->d_name;
        if (strncmp(nm, base, blen) != 0 || strncmp(nm + blen, ".tmp.", 5) != 0) continue;
        const char *digits = nm + blen + 5;
        if (!*digits || strlen(digits) > 9) continue;
        long pid = 0;
        const char *c = digits;
        for (; *c >= '0' && *c <= '9'; c++) pid = pid * 10 + (*c - '0');
        if (*c || pid <= 0 || pid == (long)getpid()) continue;
        if (kill((pid_t)pid, 0) == 0 || errno != ESRCH) continue;
        char full[8192];
        snprintf(full, sizeof full, "%s/%s", dir, nm);
        struct stat sb;
        if (lstat(full, &sb) == 0 && S_ISREG(sb.st_mode)) unlink(full);
    }
    closedir(d);
}

rtp_status rtp_atomic_open(rtp_atomic_file *f, const char *path, rtp_error *err)
{
    memset(f, 0, sizeof *f);
    if (strlen(path) + 32 >= sizeof f->tmp_path)
        return rtp_fail(err, RTP_ERR_USAGE, "%s: path too long", path);
    snprintf(f->final_path, sizeof f->final_path, "%s", path);
    rtp_temp_path_for(path, f->tmp_path, sizeof f->tmp_path);
    remove_stale_temps(path);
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
