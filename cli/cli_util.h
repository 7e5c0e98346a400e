/* cli_util.h - what both command-line tools share: error reporting, timing,
 * number parsing, a minimal JSON writer. Only cli/ prints or exits. */
#ifndef RTP_CLI_UTIL_H
#define RTP_CLI_UTIL_H

#include "rtp_scene.h"
#include "rtpack.h"

#include <stdio.h>

/* Prints "tool: message" on stderr and returns the documented exit code. */
int cli_report(const char *tool, const rtp_error *err);
/* Usage error: one line plus a hint, exit code 1. */
int cli_usage_error(const char *tool, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;

double cli_now_ms(void);        /* monotonic */
double cli_since_start_ms(void);/* since process start */
uint64_t cli_peak_rss_bytes(void);

int cli_parse_u32(const char *s, uint32_t *out);
int cli_parse_double(const char *s, double *out);
/* --layer ARG appended to io->layers, which point into the caller's array
 * of CLI_MAX_LAYERS; returns -1, or the usage error's exit code. */
#define CLI_MAX_LAYERS 256
int cli_add_layer(const char *tool, rtp_import_options *io, const char **layers, const char *arg);
/* --tolerance: "0.001" (absolute), "0.1%" or "1e-4rel" (of the bounding
 * diagonal) into value and relative flag; RTP_ERR_USAGE otherwise. */
rtp_status cli_parse_tolerance(const char *s, double *value, int *relative, rtp_error *err);
/* Sets the OpenMP thread count (0 = all cores). */
void cli_set_threads(int threads);
/* Checks that OpenMP's team can be created (libgomp exits with status 1
 * when it cannot); prints one line and returns 4 when it cannot, else -1. */
int cli_check_threads(const char *tool);
/* Starts OpenMP's thread pool now (before a dlopen on another thread holds
 * the loader lock that thread creation needs). */
void cli_start_threads(void);
/* The reader maps .rtpack files, the importers large sources (MAP_PRIVATE):
 * a file truncated while mapped raises SIGBUS on the next access to a lost
 * page. After cli_on_sigbus, that prints one line naming path (the inputs)
 * and exits 3. */
void cli_on_sigbus(const char *tool, const char *path);
/* A library that aborts (OpenImageIO's static constructors and thread pool
 * throw std::system_error under a memory limit, and terminate) prints one
 * line naming `what` and exits 4 instead. */
void cli_on_sigabrt(const char *tool, const char *what);
/* mkdir -p of the directory part of path. */
int cli_make_parent_dirs(const char *path);

/* Fills the import options that io leaves at their defaults (fps, frames,
 * animation, scene, --allow-outside-uris) from options recorded at compile time (META's
 * options_string, e.g. "--frames 8 --accel bvh,skd"), so a source is
 * re-sampled as it was compiled. anim_buf keeps the animation name. */
void cli_recorded_import_options(const char *recorded, rtp_import_options *io, char *anim_buf, size_t anim_size);

/* The progress line of a long command: one line on stderr, rewritten in
 * place ("rtpack: hierarchies 37/60, 41.2/s, 0.6 s left"), at most ten
 * times a second, and only when `enabled` (the caller's rule: stderr is a
 * terminal, no --json, no --quiet). cli_progress_fn is an rtp_progress_fn
 * (user: the cli_progress). cli_progress_clear erases the line; call it
 * before anything else is printed to stderr, and at the end. */
typedef struct cli_progress {
    const char *tool;
    int enabled, shown;
    char stage[64];
    double first_ms, stage_start_ms, last_ms; /* 0: not yet */
} cli_progress;
void cli_progress_init(cli_progress *p, const char *tool, int enabled);
void cli_progress_fn(void *user, const char *stage, uint64_t done, uint64_t total);
void cli_progress_clear(cli_progress *p);

/* Tiny JSON emitter: objects and arrays nest; commas handled. */
typedef struct cli_json {
    FILE *fp;
    int depth;
    int need_comma[32];
} cli_json;
void cj_begin(cli_json *j, FILE *fp);
void cj_obj(cli_json *j, const char *key);   /* key NULL inside arrays / at top */
void cj_arr(cli_json *j, const char *key);
void cj_end_obj(cli_json *j);
void cj_end_arr(cli_json *j);
void cj_str(cli_json *j, const char *key, const char *v);
void cj_num(cli_json *j, const char *key, double v);
void cj_int(cli_json *j, const char *key, long long v);
void cj_bool(cli_json *j, const char *key, int v);
void cj_finish(cli_json *j);

#endif
