#include "cli_util.h"
#include "rtp_file.h"

#include <errno.h>
#include <math.h>
#include <omp.h>
#include <pthread.h>
#include <signal.h>
#include <unistd.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <time.h>

int cli_report(const char *tool, const rtp_error *err)
{
    fprintf(stderr, "%s: error: %s\n", tool, err->message[0] ? err->message : rtp_status_name(err->code));
    return rtp_status_exit_code(err->code);
}

int cli_usage_error(const char *tool, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    fprintf(stderr, "%s: error: ", tool);
    vfprintf(stderr, fmt, ap);
    fprintf(stderr, "\nTry '%s --help'.\n", tool);
    va_end(ap);
    return 1;
}

double cli_now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

void cli_progress_init(cli_progress *p, const char *tool, int enabled)
{
    memset(p, 0, sizeof *p);
    p->tool = tool;
    p->enabled = enabled;
}

void cli_progress_fn(void *user, const char *stage, uint64_t done, uint64_t total)
{
    cli_progress *p = user;
    if (!p->enabled) return;
    const double now = cli_now_ms();
    if (p->first_ms == 0) p->first_ms = now;
    if (strncmp(p->stage, stage, sizeof p->stage - 1) != 0) {
        snprintf(p->stage, sizeof p->stage, "%s", stage);
        p->stage_start_ms = now;
    }
    /* At most ten times a second, the first time 0.1 s after the first
     * report: a command done sooner shows nothing. */
    if (now - p->first_ms < 100 || (p->last_ms != 0 && now - p->last_ms < 100)) return;
    p->last_ms = now;
    char line[192];
    size_t n = (size_t)snprintf(line, sizeof line, "\r%s: %s", p->tool, stage);
    const double secs = (now - p->stage_start_ms) * 1e-3;
    if (total > 1 && n < sizeof line) {
        n += (size_t)snprintf(line + n, sizeof line - n, " %llu/%llu", (unsigned long long)done,
                              (unsigned long long)total);
        if (done > 0 && done <= total && secs > 0 && n < sizeof line) {
            const double rate = (double)done / secs;
            n += (size_t)snprintf(line + n, sizeof line - n, ", %.3g/s, %.1f s left", rate,
                                  (double)(total - done) / rate);
        }
    }
    if (n < sizeof line) snprintf(line + n, sizeof line - n, "\033[K"); /* erase what a longer line left */
    fputs(line, stderr);
    fflush(stderr);
    p->shown = 1;
}

void cli_progress_clear(cli_progress *p)
{
    if (!p->shown) return;
    fputs("\r\033[K", stderr);
    fflush(stderr);
    p->shown = 0;
}

double cli_since_start_ms(void)
{
    /* Process start, so the figure includes exec and dynamic loading. The
     * kernel's start time (/proc/self/stat field 22) comes in 10 ms clock
     * ticks, too coarse for start-up figures of a few ms; the CPU time the
     * process has used when this is first called (at the top of main) is
     * what exec and loading took, exact when nothing waited. The start is
     * the later of the two (the tick value is rounded down). */
    static double start = -1;
    if (start < 0) {
        FILE *fp = fopen("/proc/self/stat", "r");
        unsigned long long ticks = 0;
        if (fp) {
            char buf[1024];
            size_t n = fread(buf, 1, sizeof buf - 1, fp);
            buf[n] = 0;
            fclose(fp);
            char *p = strrchr(buf, ')');
            for (int field = 2; p && field < 22; field++) p = strchr(p + 1, ' ');
            if (p) ticks = strtoull(p + 1, NULL, 10);
        }
        struct timespec bt, mono;
        clock_gettime(CLOCK_BOOTTIME, &bt);
        clock_gettime(CLOCK_MONOTONIC, &mono);
        double boot_ms = bt.tv_sec * 1e3 + bt.tv_nsec * 1e-6;
        double mono_ms = mono.tv_sec * 1e3 + mono.tv_nsec * 1e-6;
        double started_boot = ticks ? ticks * 1e3 / 100.0 : boot_ms; /* USER_HZ = 100 on Linux */
        start = mono_ms - (boot_ms - started_boot);
        struct timespec cpu;
        if (clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &cpu) == 0) {
            const double by_cpu = mono_ms - (cpu.tv_sec * 1e3 + cpu.tv_nsec * 1e-6);
            if (by_cpu > start) start = by_cpu;
        }
    }
    return cli_now_ms() - start;
}

uint64_t cli_peak_rss_bytes(void)
{
    struct rusage ru;
    getrusage(RUSAGE_SELF, &ru);
    return (uint64_t)ru.ru_maxrss * 1024;
}

int cli_parse_u32(const char *s, uint32_t *out)
{
    char *end;
    errno = 0;
    unsigned long long v = strtoull(s, &end, 10);
    if (end == s || *end || errno || v > UINT32_MAX || *s == '-') return 0;
    *out = (uint32_t)v;
    return 1;
}

int cli_parse_double(const char *s, double *out)
{
    char *end;
    double v = strtod(s, &end);
    if (end == s || *end || !isfinite(v)) return 0;
    *out = v;
    return 1;
}

int cli_add_layer(const char *tool, rtp_import_options *io, const char **layers, const char *arg)
{
    if (!*arg) return cli_usage_error(tool, "--layer: empty input");
    if (io->layer_count == CLI_MAX_LAYERS) return cli_usage_error(tool, "--layer: more than %d layers", CLI_MAX_LAYERS);
    layers[io->layer_count++] = arg;
    io->layers = layers;
    return -1;
}

rtp_status cli_parse_tolerance(const char *s, double *value, int *relative, rtp_error *err)
{
    char *end;
    double v = strtod(s, &end);
    *relative = 0;
    if (end == s || !isfinite(v) || v < 0)
        return rtp_fail(err, RTP_ERR_USAGE, "--tolerance: '%s' is not a non-negative number", s);
    if (strcmp(end, "%") == 0) {
        v /= 100;
        *relative = 1;
    } else if (strcmp(end, "rel") == 0) {
        *relative = 1;
    } else if (*end) {
        return rtp_fail(err, RTP_ERR_USAGE, "--tolerance: '%s': expected a number, N%% or Nrel", s);
    }
    *value = v;
    return RTP_OK;
}

void cli_set_threads(int threads)
{
    if (threads > 0) omp_set_num_threads(threads);
}

/* A probe thread waits until every probe has been created (so they all
 * exist at once, as OpenMP's team will), then ends. */
typedef struct thread_probe {
    pthread_mutex_t mu;
    pthread_cond_t cv;
    int release;
} thread_probe;

static void *probe_main(void *arg)
{
    thread_probe *tp = arg;
    pthread_mutex_lock(&tp->mu);
    while (!tp->release) pthread_cond_wait(&tp->cv, &tp->mu);
    pthread_mutex_unlock(&tp->mu);
    return NULL;
}

int cli_check_threads(const char *tool)
{
    /* libgomp ends the process with exit status 1 and "Thread creation
     * failed" when it cannot start its team (an address-space limit, ulimit
     * -v, leaves no room for the 8 MB stacks), which reads as a usage
     * error. So the team is created here first, with the same default
     * attributes libgomp uses when OMP_STACKSIZE is unset, and a failure is
     * reported as out of memory (exit 4). */
    /* Only an address-space limit makes it fail: without one the probe
     * (thread creation, several ms in some VMs) is skipped. */
    struct rlimit rl;
    if (getrlimit(RLIMIT_AS, &rl) == 0 && rl.rlim_cur == RLIM_INFINITY) return -1;
    int want = omp_get_max_threads() - 1;
    if (want <= 0) return -1;
    if (want > 4096) want = 4096;
    pthread_t *th = malloc((size_t)want * sizeof *th);
    if (!th) {
        fprintf(stderr, "%s: error: out of memory starting %d worker threads\n", tool, want + 1);
        return 4;
    }
    thread_probe tp = {PTHREAD_MUTEX_INITIALIZER, PTHREAD_COND_INITIALIZER, 0};
    int made = 0, e = 0;
    for (; made < want; made++)
        if ((e = pthread_create(&th[made], NULL, probe_main, &tp)) != 0) break;
    pthread_mutex_lock(&tp.mu);
    tp.release = 1;
    pthread_cond_broadcast(&tp.cv);
    pthread_mutex_unlock(&tp.mu);
    for (int i = 0; i < made; i++) pthread_join(th[i], NULL);
    free(th);
    if (made < want) {
        fprintf(stderr,
                "%s: error: out of memory: cannot start %d worker threads (%d started: %s); try --threads %d or a "
                "higher memory limit\n",
                tool, want + 1, made + 1, strerror(e), made > 0 ? made : 1);
        return 4;
    }
    return -1;
}

void cli_start_threads(void)
{
    /* An empty region: libgomp keeps the team's threads for later regions. */
    int n = 0;
#pragma omp parallel reduction(+ : n)
    n += 1;
    (void)n;
}

/* ---- fatal signals turned into one line and an exit code --------------- */

static char sig_bus_line[1200];
static char sig_abrt_line[1200];

static void fatal_signal(int sig)
{
    const char *line = sig == SIGBUS ? sig_bus_line : sig_abrt_line;
    ssize_t w = write(2, line, strlen(line));
    (void)w;
    _exit(sig == SIGBUS ? 3 : 4);
}

static void on_fatal(int sig)
{
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = fatal_signal;
    sigemptyset(&sa.sa_mask);
    sigaction(sig, &sa, NULL);
}

void cli_on_sigbus(const char *tool, const char *path)
{
    snprintf(sig_bus_line, sizeof sig_bus_line,
             "%s: error: %s: the file was truncated or replaced in place while mapped (SIGBUS); rtpack writes through "
             "a rename, so only other writers do this\n",
             tool, path);
    on_fatal(SIGBUS);
}

void cli_on_sigabrt(const char *tool, const char *what)
{
    snprintf(sig_abrt_line, sizeof sig_abrt_line, "%s: error: %s aborted (out of memory or threads, e.g. under ulimit -v)\n",
             tool, what);
    on_fatal(SIGABRT);
}

int cli_make_parent_dirs(const char *path)
{
    char buf[4096];
    snprintf(buf, sizeof buf, "%s", path);
    char *slash = strrchr(buf, '/');
    if (!slash || slash == buf) return 0;
    *slash = 0;
    rtp_error err = {0};
    return rtp_make_dirs(buf, &err) == RTP_OK ? 0 : -1;
}

void cli_recorded_import_options(const char *recorded, rtp_import_options *io, char *anim_buf, size_t anim_size)
{
    char buf[4096];
    snprintf(buf, sizeof buf, "%s", recorded ? recorded : "");
    char *tok[256];
    int n = 0;
    for (char *t = strtok(buf, " "); t && n < 256; t = strtok(NULL, " ")) tok[n++] = t;
    for (int i = 0; i < n; i++) {
        char *key = tok[i], *val = NULL, *eq = strchr(key, '=');
        if (eq) *eq = 0, val = eq + 1;
        else if (i + 1 < n) val = tok[i + 1];
        if (strcmp(key, "--allow-outside-uris") == 0) io->allow_outside_uris = 1;
        if (!val) continue;
        uint32_t u;
        double d;
        if (strcmp(key, "--fps") == 0 && io->fps == 0 && cli_parse_double(val, &d) && d > 0) io->fps = d;
        else if (strcmp(key, "--frames") == 0 && io->frames == 0 && cli_parse_u32(val, &u)) io->frames = u;
        else if (strcmp(key, "--scene") == 0 && io->scene_index < 0 && cli_parse_u32(val, &u)) io->scene_index = (int)u;
        else if (strcmp(key, "--animation") == 0 && !io->animation) {
            snprintf(anim_buf, anim_size, "%s", val);
            io->animation = anim_buf;
        }
    }
}

static void cj_sep(cli_json *j, const char *key)
{
    if (j->need_comma[j->depth]) fputc(',', j->fp);
    j->need_comma[j->depth] = 1;
    if (key) {
        fputc('"', j->fp);
        for (const char *p = key; *p; p++) fputc(*p, j->fp);
        fputs("\":", j->fp);
    }
}

void cj_begin(cli_json *j, FILE *fp)
{
    memset(j, 0, sizeof *j);
    j->fp = fp;
}
void cj_obj(cli_json *j, const char *key)
{
    cj_sep(j, key);
    fputc('{', j->fp);
    j->need_comma[++j->depth] = 0;
}
void cj_arr(cli_json *j, const char *key)
{
    cj_sep(j, key);
    fputc('[', j->fp);
    j->need_comma[++j->depth] = 0;
}
void cj_end_obj(cli_json *j)
{
    fputc('}', j->fp);
    j->depth--;
}
void cj_end_arr(cli_json *j)
{
    fputc(']', j->fp);
    j->depth--;
}
void cj_str(cli_json *j, const char *key, const char *v)
{
    cj_sep(j, key);
    fputc('"', j->fp);
    for (const unsigned char *p = (const unsigned char *)(v ? v : ""); *p; p++) {
        if (*p == '"' || *p == '\\') fprintf(j->fp, "\\%c", *p);
        else if (*p < 0x20) fprintf(j->fp, "\\u%04x", *p);
        else fputc(*p, j->fp);
    }
    fputc('"', j->fp);
}
void cj_num(cli_json *j, const char *key, double v)
{
    cj_sep(j, key);
    if (isfinite(v)) fprintf(j->fp, "%.6g", v);
    else fputs("null", j->fp);
}
void cj_int(cli_json *j, const char *key, long long v)
{
    cj_sep(j, key);
    fprintf(j->fp, "%lld", v);
}
void cj_bool(cli_json *j, const char *key, int v)
{
    cj_sep(j, key);
    fputs(v ? "true" : "false", j->fp);
}
void cj_finish(cli_json *j) { fputc('\n', j->fp); }
