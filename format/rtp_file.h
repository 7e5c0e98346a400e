/* rtp_file.h - small file helpers shared by the writers and readers. */
#ifndef RTP_FILE_H
#define RTP_FILE_H

#include "rtp_base.h"
#include <stdio.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Every file rtpack reads (sources, includes, buffers, the .rtpack reader's
 * mapping) is opened through this: only regular files are read (a
 * directory, FIFO or device fails with RTP_ERR_IO "PATH: not a regular
 * file", without blocking on a FIFO). Returns an open read-only descriptor
 * (close it) and the size fstat reported on it. */
rtp_status rtp_open_regular(const char *path, int *fd, uint64_t *size, rtp_error *err);

/* Reads a whole regular file into a malloc'd buffer (+1 NUL byte, not
 * counted). */
rtp_status rtp_read_file(const char *path, uint8_t **data, size_t *size, rtp_error *err);

/* A whole regular file, read-only, followed by at least RTP_MAP_PAD zero
 * bytes (not counted in size: a NUL terminator, and room for readers that
 * load 8 bytes at a time). Files of at least RTP_MAP_MIN bytes are memory-mapped
 * with MAP_POPULATE on Linux (no copy: the 42 MB OBJ of the 1M grid maps in
 * ~2 ms where read() into fresh memory takes ~18 ms here), smaller ones,
 * and any the system will not map, are read into a malloc'd buffer. A mapped
 * file that another process truncates meanwhile raises SIGBUS on the next
 * access to a lost page, as the .rtpack reader's mapping does (the CLI
 * reports it, cli_on_sigbus). Release with rtp_unmap_file. */
#define RTP_MAP_MIN ((size_t)1 << 20)
#define RTP_MAP_PAD 16
typedef struct rtp_file_map {
    const uint8_t *data;
    size_t size;
    void *map_base; /* the mapping, or NULL */
    size_t map_len;
    uint8_t *heap;  /* the malloc'd copy, or NULL */
} rtp_file_map;
rtp_status rtp_map_file(const char *path, rtp_file_map *m, rtp_error *err);
void rtp_unmap_file(rtp_file_map *m);

/* Atomic output: rtp_atomic_open creates "<path>.tmp.<pid>" next to path;
 * rtp_atomic_commit flushes, fsyncs, closes and renames it into place;
 * rtp_atomic_abort closes and removes it. Never leaves a partial `path`.
 * rtp_atomic_open also removes "<path>.tmp.<pid>" files left by writers of
 * the same path that were killed (their pid no longer exists). */
typedef struct rtp_atomic_file {
    FILE *fp;
    char tmp_path[4096];
    char final_path[4096];
} rtp_atomic_file;

rtp_status rtp_atomic_open(rtp_atomic_file *f, const char *path, rtp_error *err);
rtp_status rtp_atomic_commit(rtp_atomic_file *f, rtp_error *err);
void rtp_atomic_abort(rtp_atomic_file *f);

/* Temp path for writers that use another library's file API (OIIO): same
 * naming rule; rename with rtp_rename_into_place. */
void rtp_temp_path_for(const char *path, char *out, size_t out_size);
rtp_status rtp_rename_into_place(const char *tmp, const char *path, rtp_error *err);

/* mkdir -p: creates dir and its missing parents. */
rtp_status rtp_make_dirs(const char *dir, rtp_error *err);

#ifdef __cplusplus
}
#endif
#endif
