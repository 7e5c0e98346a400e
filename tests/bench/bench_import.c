/* bench_import.c - source import speed: our OBJ importer against
 * tinyobjloader on the same files, binary PLY and PC2 point caches against a
 * memcpy of the same bytes. Measured, never asserted.
 *
 *   bench_import [--reps R] [--threads T] [--dir DIR] [--frames N] [--quick] [FILE.obj|PATTERN ...]
 *
 * Without files it writes, into DIR (default $TMPDIR/rtpack_bench_import):
 * the 1M grid (BENCH-SCENES.md, `rtpack sample grid1m`) as OBJ with v and f
 * lines and as OBJ with v, vt, vn and f v/t/n; a 24-frame cloth OBJ
 * sequence (`rtpack sample cloth`); the grid as binary little-endian PLY;
 * and an N-frame PC2 cache of it (default 8 frames). Files given on the
 * command line replace the OBJ set.
 *
 * Every row alternates its contenders (A B C A B C ...) R times (default 7)
 * in one process, files hot in the page cache, every large allocation fresh
 * memory (as in a new process: glibc's mmap threshold is pinned at 256 KB,
 * so a freed buffer is not handed out warm to the next repetition), and
 * prints each one's median
 * MB/s (file bytes over wall time) with the min-max range, and the median
 * of the pair-by-pair ratios. Ours is rtp_import_files, all of it (reading
 * the file, parsing, the per-object vertex compaction, the scene's
 * validation), at T threads (default: all cores) and at 1; tinyobjloader is
 * LoadObj with triangulation, single-threaded as it is written. The memcpy
 * rows copy the file's bytes from a warm buffer into freshly allocated
 * memory (what a loader must write: its output is new memory too) and into
 * a warm buffer (the copy alone). */
#include "rtp_file.h"
#include "rtp_import.h"
#include "rtp_samples.h"

#include <malloc.h>
#include <omp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

#ifdef RTPACK_WITH_TINYOBJ
int bench_tinyobj_load(const char *path, uint64_t *vertices, uint64_t *triangles);
#endif

#define MAX_REPS 64

static double now_ms(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return 1e3 * (double)t.tv_sec + 1e-6 * (double)t.tv_nsec;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

static double median(const double *v, int n)
{
    double s[MAX_REPS];
    memcpy(s, v, (size_t)n * sizeof *s);
    qsort(s, (size_t)n, sizeof *s, cmp_double);
    return n % 2 ? s[n / 2] : 0.5 * (s[n / 2 - 1] + s[n / 2]);
}

static double vmin(const double *v, int n)
{
    double m = v[0];
    for (int i = 1; i < n; i++) m = v[i] < m ? v[i] : m;
    return m;
}

static double vmax(const double *v, int n)
{
    double m = v[0];
    for (int i = 1; i < n; i++) m = v[i] > m ? v[i] : m;
    return m;
}

static void die(const char *what, const rtp_error *e)
{
    fprintf(stderr, "bench_import: %s: %s\n", what, e ? e->message : "failed");
    exit(1);
}

/* ---- contenders: each returns its wall time in ms ----------------------- */

typedef struct job {
    const char *input;       /* OBJ path or pattern, PLY path, or PC2 path */
    char **paths;            /* expanded OBJ files (tinyobjloader reads each) */
    uint32_t npaths;
    uint64_t bytes;          /* all files */
    int threads;
    uint64_t vertices, triangles; /* what ours saw, for the peer's check */
    const uint8_t *copy_src; /* memcpy rows: the bytes, warm */
    uint8_t *warm_dst;
    const rtp_scene *base;   /* PC2 rows: the base mesh */
} job;

static void count_scene(const rtp_scene *s, uint64_t *nv, uint64_t *nt)
{
    *nv = *nt = 0;
    for (uint32_t i = 0; i < s->object_count; i++) {
        const rtp_object *o = &s->objects[i];
        if (o->frames) {
            for (uint32_t f = 0; f < s->frame_count; f++) {
                *nv += o->frames[f].vertex_count;
                *nt += o->frames[f].triangle_count;
            }
        } else {
            *nv += (uint64_t)o->vertex_count * (o->single_frame ? 1 : s->frame_count);
            *nt += (uint64_t)o->triangle_count * s->frame_count;
        }
    }
}

static double run_ours(job *j)
{
    omp_set_num_threads(j->threads);
    rtp_scene s;
    rtp_scene_init(&s);
    rtp_error e = {0};
    const char *in = j->input;
    double t0 = now_ms();
    rtp_status st = rtp_import_files(&in, 1, NULL, &s, &e);
    double t = now_ms() - t0;
    if (st) die(j->input, &e);
    count_scene(&s, &j->vertices, &j->triangles);
    rtp_scene_free(&s);
    return t;
}

#ifdef RTPACK_WITH_TINYOBJ
static double run_tinyobj(job *j)
{
    uint64_t nv = 0, nt = 0;
    double t0 = now_ms();
    for (uint32_t i = 0; i < j->npaths; i++) {
        uint64_t v, t;
        if (!bench_tinyobj_load(j->paths[i], &v, &t)) die(j->paths[i], NULL);
        nv += v;
        nt += t;
    }
    double t = now_ms() - t0;
    /* tinyobjloader keeps every vertex of the file; ours keeps the ones
     * faces use (all of them in these files), so the counts agree. */
    if (j->triangles && nt != j->triangles) {
        fprintf(stderr, "bench_import: %s: tinyobjloader read %llu triangles, ours %llu\n", j->input,
                (unsigned long long)nt, (unsigned long long)j->triangles);
        exit(1);
    }
    (void)nv;
    return t;
}
#endif

static double run_ply(job *j)
{
    omp_set_num_threads(j->threads);
    rtp_scene s;
    rtp_scene_init(&s);
    rtp_error e = {0};
    double t0 = now_ms();
    rtp_status st = rtp_import_ply(j->input, NULL, &s, &e);
    double t = now_ms() - t0;
    if (st) die(j->input, &e);
    rtp_scene_free(&s);
    return t;
}

/* A copy of the base scene (outside the timing), then the cache on it. */
static double run_pc2(job *j)
{
    omp_set_num_threads(j->threads);
    rtp_scene s;
    rtp_scene_init(&s);
    s.frame_count = 1;
    s.seconds_per_frame = j->base->seconds_per_frame;
    for (uint32_t i = 0; i < j->base->object_count; i++) {
        const rtp_object *b = &j->base->objects[i];
        rtp_object *o = rtp_scene_add_object(&s, b->name);
        if (!o) die("out of memory", NULL);
        o->vertex_count = b->vertex_count;
        o->triangle_count = b->triangle_count;
        o->positions = malloc((size_t)b->vertex_count * 12 + 1);
        o->indices = malloc((size_t)b->triangle_count * 12 + 1);
        if (!o->positions || !o->indices) die("out of memory", NULL);
        memcpy(o->positions, b->positions, (size_t)b->vertex_count * 12);
        memcpy(o->indices, b->indices, (size_t)b->triangle_count * 12);
    }
    rtp_error e = {0};
    double t0 = now_ms();
    rtp_status st = rtp_import_pointcache(j->input, NULL, &s, &e);
    double t = now_ms() - t0;
    if (st) die(j->input, &e);
    rtp_scene_free(&s);
    return t;
}

static volatile uint8_t g_sink;

static double run_memcpy_fresh(job *j)
{
    double t0 = now_ms();
    uint8_t *d = malloc((size_t)j->bytes);
    if (!d) die("out of memory", NULL);
    memcpy(d, j->copy_src, (size_t)j->bytes);
    double t = now_ms() - t0;
    g_sink = d[j->bytes / 2];
    free(d);
    return t;
}

static double run_memcpy_warm(job *j)
{
    double t0 = now_ms();
    memcpy(j->warm_dst, j->copy_src, (size_t)j->bytes);
    double t = now_ms() - t0;
    g_sink = j->warm_dst[j->bytes / 2];
    return t;
}

/* ---- rows --------------------------------------------------------------- */

typedef struct contender {
    const char *name;
    double (*fn)(job *);
    int threads; /* 0: the job's */
} contender;

/* Runs reps rounds of every contender in turn (after one warm-up round)
 * and prints one line per contender: median MB/s (min-max) and, from the
 * second on, the median of the pairwise ratios of the first's speed to its
 * own. */
static void row(const char *label, job *j, const contender *c, int nc, int reps)
{
    double ms[4][MAX_REPS];
    const int threads = j->threads;
    for (int r = -1; r < reps; r++)
        for (int k = 0; k < nc; k++) {
            j->threads = c[k].threads ? c[k].threads : threads;
            double t = c[k].fn(j);
            if (r >= 0) ms[k][r] = t;
        }
    j->threads = threads;
    const double mb = (double)j->bytes / 1e6;
    for (int k = 0; k < nc; k++) {
        double mbs[MAX_REPS], ratio[MAX_REPS];
        for (int r = 0; r < reps; r++) {
            mbs[r] = mb / (ms[k][r] * 1e-3);
            ratio[r] = ms[k][r] / ms[0][r];
        }
        char who[64];
        snprintf(who, sizeof who, c[k].name, c[k].threads ? c[k].threads : threads);
        printf("%-26s %8.1f  %-26s %8.1f %10.1f-%-8.1f %8.1f", k ? "" : label, mb, who, median(mbs, reps),
               vmin(mbs, reps), vmax(mbs, reps), median(ms[k], reps));
        if (k) printf("   rtpack/this %.2fx", median(ratio, reps));
        printf("\n");
    }
}

static void header(void)
{
    printf("%-26s %8s  %-26s %8s %19s %8s\n", "file", "MB", "loader", "MB/s", "(min-max)", "ms");
}

/* ---- test files --------------------------------------------------------- */

static void write_or_die(const char *path, rtp_status st, const rtp_error *e)
{
    if (st) die(path, e);
}

/* The grid with a texture coordinate and a normal per vertex, faces
 * v/t/n: the statements real exports carry. */
static void write_obj_vtn(const char *path, const rtp_scene *s)
{
    FILE *fp = fopen(path, "w");
    if (!fp) die(path, NULL);
    const rtp_object *o = &s->objects[0];
    fprintf(fp, "# grid1m with vt and vn\no grid1m\n");
    for (uint32_t v = 0; v < o->vertex_count; v++) {
        const float *p = o->positions + (size_t)v * 3;
        fprintf(fp, "v %.9g %.9g %.9g\n", p[0], p[1], p[2]);
    }
    for (uint32_t v = 0; v < o->vertex_count; v++) {
        const float *p = o->positions + (size_t)v * 3;
        fprintf(fp, "vt %.6f %.6f\n", 0.5 * (p[0] + 1), 0.5 * (p[1] + 1));
    }
    for (uint32_t v = 0; v < o->vertex_count; v++) {
        const float *p = o->positions + (size_t)v * 3;
        fprintf(fp, "vn %.6f %.6f %.6f\n", -p[2], 0.1 * p[0], 1.0);
    }
    for (uint32_t t = 0; t < o->triangle_count; t++) {
        const uint32_t *i = o->indices + (size_t)t * 3;
        fprintf(fp, "f %u/%u/%u %u/%u/%u %u/%u/%u\n", i[0] + 1, i[0] + 1, i[0] + 1, i[1] + 1, i[1] + 1, i[1] + 1,
                i[2] + 1, i[2] + 1, i[2] + 1);
    }
    if (fclose(fp) != 0) die(path, NULL);
}

/* Binary little-endian PLY: float x y z, faces as uchar-counted int lists
 * (the layout of most scanners' and DCC tools' exports). Written from host
 * memory: a little-endian host. */
static void write_ply(const char *path, const rtp_scene *s)
{
    FILE *fp = fopen(path, "wb");
    if (!fp) die(path, NULL);
    const rtp_object *o = &s->objects[0];
    fprintf(fp, "ply\nformat binary_little_endian 1.0\ncomment bench_import\nelement vertex %u\n"
                "property float x\nproperty float y\nproperty float z\nelement face %u\n"
                "property list uchar int vertex_indices\nend_header\n",
            o->vertex_count, o->triangle_count);
    fwrite(o->positions, 12, o->vertex_count, fp);
    uint8_t rec[13];
    rec[0] = 3;
    for (uint32_t t = 0; t < o->triangle_count; t++) {
        memcpy(rec + 1, o->indices + (size_t)t * 3, 12);
        fwrite(rec, 1, 13, fp);
    }
    if (fclose(fp) != 0) die(path, NULL);
}

/* The machine's load average (1 min), which these shared machines need
 * beside every figure. */
static const char *loadavg(void)
{
    static char buf[32];
    snprintf(buf, sizeof buf, "?");
    FILE *fp = fopen("/proc/loadavg", "r");
    if (fp) {
        if (fscanf(fp, "%31s", buf) != 1) snprintf(buf, sizeof buf, "?");
        fclose(fp);
    }
    return buf;
}

static uint64_t file_size(const char *path)
{
    struct stat sb;
    return stat(path, &sb) == 0 ? (uint64_t)sb.st_size : 0;
}

static void expand(job *j)
{
    rtp_error e = {0};
    if (rtp_expand_inputs(j->input, &j->paths, &j->npaths, &e)) die(j->input, &e);
    j->bytes = 0;
    for (uint32_t i = 0; i < j->npaths; i++) j->bytes += file_size(j->paths[i]);
}

static uint8_t *slurp(const char *path, size_t *size)
{
    uint8_t *d;
    rtp_error e = {0};
    if (rtp_read_file(path, &d, size, &e)) die(path, &e);
    return d;
}

int main(int argc, char **argv)
{
    int reps = 7, threads = omp_get_max_threads(), quick = 0;
    uint32_t frames = 8;
    char dir[4096];
    const char *tmp = getenv("TMPDIR");
    snprintf(dir, sizeof dir, "%s/rtpack_bench_import", tmp && *tmp ? tmp : "/tmp");
    const char *files[64];
    int nfiles = 0;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--reps") && i + 1 < argc) reps = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--threads") && i + 1 < argc) threads = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--dir") && i + 1 < argc) snprintf(dir, sizeof dir, "%s", argv[++i]);
        else if (!strcmp(argv[i], "--frames") && i + 1 < argc) frames = (uint32_t)atoi(argv[++i]);
        else if (!strcmp(argv[i], "--quick")) quick = 1;
        else if (argv[i][0] != '-' && nfiles < 64) files[nfiles++] = argv[i];
        else {
            fprintf(stderr, "usage: bench_import [--reps R] [--threads T] [--dir DIR] [--frames N] [--quick] [FILE.obj ...]\n");
            return 1;
        }
    }
    if (quick && reps == 7) reps = 3;
    /* A fixed threshold also turns off glibc's raising it after a free. */
    mallopt(M_MMAP_THRESHOLD, 256 << 10);
    mallopt(M_TRIM_THRESHOLD, 256 << 10);
    if (reps < 1) reps = 1;
    if (reps > MAX_REPS) reps = MAX_REPS;
    if (threads < 1) threads = 1;
    if (frames < 1) frames = 1;

    rtp_error e = {0};
    if (rtp_make_dirs(dir, &e)) die(dir, &e);
    char grid_obj[4200], grid_vtn[4200], grid_ply[4200], grid_pc2[4200], cloth[4200], cloth_dir[4200];
    snprintf(grid_obj, sizeof grid_obj, "%s/grid1m.obj", dir);
    snprintf(grid_vtn, sizeof grid_vtn, "%s/grid1m_vtn.obj", dir);
    snprintf(grid_ply, sizeof grid_ply, "%s/grid1m.ply", dir);
    snprintf(grid_pc2, sizeof grid_pc2, "%s/grid1m.pc2", dir);
    snprintf(cloth_dir, sizeof cloth_dir, "%s/cloth", dir);
    rtp_scene grid;
    if (rtp_sample_generate("grid1m", frames, &grid, &e)) die("grid1m", &e);
    write_ply(grid_ply, &grid);
    write_or_die(grid_pc2, rtp_write_pc2(grid_pc2, &grid, &e), &e);
    if (!nfiles) {
        write_or_die(grid_obj, rtp_write_obj_frame(grid_obj, &grid, 0, &e), &e);
        if (!quick) write_obj_vtn(grid_vtn, &grid);
        write_or_die(cloth_dir, rtp_sample_write("cloth", 24, cloth_dir, cloth, sizeof cloth, &e), &e);
        files[nfiles++] = grid_obj;
        if (!quick) files[nfiles++] = grid_vtn;
        files[nfiles++] = cloth;
    }

    printf("bench_import: %d repetitions alternating the loaders of each row, %d threads (ours); medians, load %s\n"
           "rtpack/this: the paired ratio of rtpack's speed (first line of the row) to that line's\n\n",
           reps, threads, loadavg());
    header();
    for (int i = 0; i < nfiles; i++) {
        job j;
        memset(&j, 0, sizeof j);
        j.input = files[i];
        j.threads = threads;
        expand(&j);
        contender c[3];
        int nc = 0;
        c[nc++] = (contender){"rtpack (%d threads)", run_ours, 0};
        if (threads > 1) c[nc++] = (contender){"rtpack (%d thread)", run_ours, 1};
#ifdef RTPACK_WITH_TINYOBJ
        c[nc++] = (contender){"tinyobjloader", run_tinyobj, 1};
#endif
        const char *slash = strrchr(files[i], '/');
        char label[64];
        if (j.npaths > 1) snprintf(label, sizeof label, "%s (%u files)", slash ? slash + 1 : files[i], j.npaths);
        else snprintf(label, sizeof label, "%s", slash ? slash + 1 : files[i]);
        row(label, &j, c, nc, reps);
        rtp_free_paths(j.paths, j.npaths);
    }
#ifndef RTPACK_WITH_TINYOBJ
    printf("(tinyobjloader not found at build time: no peer row)\n");
#endif

    /* Binary inputs against a memcpy of their bytes. */
    {
        job j;
        memset(&j, 0, sizeof j);
        j.threads = threads;
        size_t n;
        const char *ins[2] = {grid_ply, grid_pc2};
        for (int k = 0; k < 2; k++) {
            j.input = ins[k];
            uint8_t *src = slurp(ins[k], &n);
            j.bytes = n;
            j.copy_src = src;
            j.warm_dst = malloc(n + 1);
            if (!j.warm_dst) die("out of memory", NULL);
            memset(j.warm_dst, 1, n);
            j.base = &grid;
            /* The PC2 base: the grid's first frame as a one-frame scene. */
            rtp_scene base;
            rtp_scene_init(&base);
            if (k == 1) {
                base.frame_count = 1;
                base.seconds_per_frame = grid.seconds_per_frame;
                rtp_object *o = rtp_scene_add_object(&base, "grid1m");
                if (!o) die("out of memory", NULL);
                o->vertex_count = grid.objects[0].vertex_count;
                o->triangle_count = grid.objects[0].triangle_count;
                o->positions = grid.objects[0].positions; /* borrowed: copied by run_pc2 */
                o->indices = grid.objects[0].indices;
                j.base = &base;
            }
            contender c[3] = {{k ? "rtpack PC2" : "rtpack PLY", k ? run_pc2 : run_ply, 0},
                              {"memcpy to fresh memory", run_memcpy_fresh, 1},
                              {"memcpy to warm memory", run_memcpy_warm, 1}};
            char label[64];
            if (k) snprintf(label, sizeof label, "grid1m.pc2 (%u frames)", frames);
            else snprintf(label, sizeof label, "grid1m.ply (binary)");
            row(label, &j, c, 3, reps);
            if (k) {
                base.objects[0].positions = NULL;
                base.objects[0].indices = NULL;
                rtp_scene_free(&base);
            }
            free(src);
            free(j.warm_dst);
        }
    }
    rtp_scene_free(&grid);
    printf("\nload at the end %s\n", loadavg());
    return 0;
}
