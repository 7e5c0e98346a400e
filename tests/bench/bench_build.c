/* bench_build.c - hierarchy build benchmark (measured, never asserted).
 *
 * For generated meshes (noisy UV sphere, shared vertices) of 100k, 1M and 4M
 * triangles and for the scans in <shared>/static (PLY), per builder and
 * structure: build time (best of --reps) and Mtris/s, SAH cost, node count
 * and bytes (skd against BVH), refit ms against rebuild ms after a smooth
 * deformation, and with --mem the peak build memory (growth of VmHWM in a
 * fresh child process that does only that one build, after loading the
 * mesh; the output arrays are included, the input mesh is not). Built with
 * RTPACK_WITH_EMBREE: Embree 3 LOW / MEDIUM / HIGH / REFIT on the same
 * meshes and thread count, and the ratios.
 *
 *   bench_build [--threads N] [--reps R] [--sizes 100000,1000000,4000000]
 *               [--data DIR] [--no-scans] [--mem]
 *   bench_build --mem-one KIND SIZE|PATH   (internal: one measurement)
 */
#include "rtp_accel.h"
#include "rtp_skd.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>
#ifdef _OPENMP
#include <omp.h>
#endif
#ifdef RTPACK_WITH_EMBREE
#include <embree3/rtcore.h>
#endif

typedef struct mesh {
    char name[256];
    float *pos; /* +4 floats of padding: Embree reads 16 bytes per vertex */
    uint32_t *idx;
    uint32_t nv, nt;
} mesh;

static double now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

/* Peak RSS of this process image in kB: VmHWM of /proc/self/status (reset
 * by exec, unlike ru_maxrss, which keeps the parent's peak across fork and
 * exec); getrusage where /proc is missing. */
static long maxrss_kb(void)
{
    FILE *f = fopen("/proc/self/status", "r");
    if (f) {
        char line[256];
        long kb = -1;
        while (fgets(line, sizeof line, f))
            if (sscanf(line, "VmHWM: %ld", &kb) == 1) break;
        fclose(f);
        if (kb >= 0) return kb;
    }
    struct rusage ru;
    getrusage(RUSAGE_SELF, &ru);
    return ru.ru_maxrss;
}

static void mesh_free(mesh *m)
{
    free(m->pos);
    free(m->idx);
    memset(m, 0, sizeof *m);
}

static int mesh_alloc(mesh *m, uint32_t nv, uint32_t nt)
{
    m->nv = nv;
    m->nt = nt;
    m->pos = malloc((size_t)nv * 12 + 16);
    m->idx = malloc((size_t)nt * 12 + 4);
    return m->pos && m->idx;
}

/* Noisy UV sphere with >= n triangles (rows x 2 rows quads). */
static int gen_sphere(mesh *m, uint32_t n)
{
    uint32_t rows = (uint32_t)ceil(sqrt(n / 4.0));
    uint32_t cols = 2 * rows;
    if (!mesh_alloc(m, (rows + 1) * cols, 2 * rows * cols)) return 0;
    snprintf(m->name, sizeof m->name, "sphere-%uk", (unsigned)(m->nt / 1000));
    for (uint32_t i = 0; i <= rows; i++)
        for (uint32_t j = 0; j < cols; j++) {
            double th = M_PI * i / rows, ph = 2 * M_PI * j / cols;
            double r = 1.0 + 0.05 * sin(13 * th) * cos(17 * ph) + 0.02 * sin(57 * th + 3 * ph);
            float *q = m->pos + 3 * ((size_t)i * cols + j);
            q[0] = (float)(r * sin(th) * cos(ph));
            q[1] = (float)(r * sin(th) * sin(ph));
            q[2] = (float)(r * cos(th));
        }
    size_t t = 0;
    for (uint32_t i = 0; i < rows; i++)
        for (uint32_t j = 0; j < cols; j++) {
            uint32_t a = i * cols + j, b = i * cols + (j + 1) % cols, c = a + cols, d = b + cols;
            uint32_t *q = m->idx + 3 * t;
            q[0] = a, q[1] = c, q[2] = b, q[3] = b, q[4] = c, q[5] = d;
            t += 2;
        }
    return 1;
}

/* ---- minimal PLY reader: ascii / binary_little_endian, vertex x y z,
 * face list (polygons fanned). Enough for the shared scans. ---- */
typedef enum ptype { P_NONE, P_I8, P_U8, P_I16, P_U16, P_I32, P_U32, P_F32, P_F64 } ptype;
static ptype ptype_of(const char *s)
{
    if (!strcmp(s, "char") || !strcmp(s, "int8")) return P_I8;
    if (!strcmp(s, "uchar") || !strcmp(s, "uint8")) return P_U8;
    if (!strcmp(s, "short") || !strcmp(s, "int16")) return P_I16;
    if (!strcmp(s, "ushort") || !strcmp(s, "uint16")) return P_U16;
    if (!strcmp(s, "int") || !strcmp(s, "int32")) return P_I32;
    if (!strcmp(s, "uint") || !strcmp(s, "uint32")) return P_U32;
    if (!strcmp(s, "float") || !strcmp(s, "float32")) return P_F32;
    if (!strcmp(s, "double") || !strcmp(s, "float64")) return P_F64;
    return P_NONE;
}
static size_t ptype_size(ptype t)
{
    static const size_t sz[] = {0, 1, 1, 2, 2, 4, 4, 4, 8};
    return sz[t];
}
static double read_bin(const unsigned char *p, ptype t)
{
    switch (t) {
    case P_I8: return (double)(int8_t)p[0];
    case P_U8: return p[0];
    case P_I16: { int16_t v; memcpy(&v, p, 2); return v; }
    case P_U16: { uint16_t v; memcpy(&v, p, 2); return v; }
    case P_I32: { int32_t v; memcpy(&v, p, 4); return v; }
    case P_U32: { uint32_t v; memcpy(&v, p, 4); return v; }
    case P_F32: { float v; memcpy(&v, p, 4); return v; }
    case P_F64: { double v; memcpy(&v, p, 8); return v; }
    default: return 0;
    }
}

static int load_ply(mesh *m, const char *path)
{
    FILE *f = fopen(path, "rb");
    if (!f) return 0;
    char line[512];
    int binary = 0, in_vertex = 0, in_face = 0;
    uint32_t nv = 0, nf = 0, nprop = 0;
    ptype props[32];
    int xyz[3] = {-1, -1, -1};
    ptype lcount = P_U8, lindex = P_I32;
    int ok = 1;
    while (fgets(line, sizeof line, f)) {
        char a[64], b[64], c[64], d[64], e[64];
        if (!strncmp(line, "end_header", 10)) break;
        if (sscanf(line, "format %63s", a) == 1) binary = strcmp(a, "ascii") != 0;
        if (!strcmp(a, "binary_big_endian")) ok = 0;
        if (sscanf(line, "element %63s %63s", a, b) == 2) {
            in_vertex = !strcmp(a, "vertex");
            in_face = !strcmp(a, "face");
            if (in_vertex) nv = (uint32_t)strtoul(b, NULL, 10);
            if (in_face) nf = (uint32_t)strtoul(b, NULL, 10);
            if (!in_vertex && !in_face && nf == 0) ok = 0; /* unknown element before faces */
        } else if (sscanf(line, "property list %63s %63s %63s", c, d, e) == 3) {
            if (in_face) lcount = ptype_of(c), lindex = ptype_of(d);
        } else if (sscanf(line, "property %63s %63s", a, b) == 2 && in_vertex && nprop < 32) {
            if (!strcmp(b, "x")) xyz[0] = (int)nprop;
            if (!strcmp(b, "y")) xyz[1] = (int)nprop;
            if (!strcmp(b, "z")) xyz[2] = (int)nprop;
            props[nprop++] = ptype_of(a);
        }
    }
    if (!ok || xyz[0] < 0 || xyz[1] < 0 || xyz[2] < 0 || !nv || !nf) {
        fclose(f);
        return 0;
    }
    uint32_t cap = 2 * nf;
    if (!mesh_alloc(m, nv, cap)) {
        fclose(f);
        return 0;
    }
    for (uint32_t v = 0; v < nv && ok; v++) {
        double val[32] = {0};
        for (uint32_t p = 0; p < nprop && ok; p++) {
            if (binary) {
                unsigned char buf[8];
                if (fread(buf, ptype_size(props[p]), 1, f) != 1) ok = 0;
                val[p] = read_bin(buf, props[p]);
            } else if (fscanf(f, "%lf", &val[p]) != 1) {
                ok = 0;
            }
        }
        for (int a = 0; a < 3; a++) m->pos[3 * (size_t)v + a] = (float)val[xyz[a]];
    }
    uint32_t nt = 0;
    for (uint32_t fi = 0; fi < nf && ok; fi++) {
        double cnt;
        uint32_t vs[64];
        if (binary) {
            unsigned char buf[8];
            if (fread(buf, ptype_size(lcount), 1, f) != 1) break;
            cnt = read_bin(buf, lcount);
        } else if (fscanf(f, "%lf", &cnt) != 1) {
            break;
        }
        if (cnt < 0 || cnt > 64) ok = 0;
        for (uint32_t k = 0; k < (uint32_t)cnt && ok; k++) {
            double x;
            if (binary) {
                unsigned char buf[8];
                if (fread(buf, ptype_size(lindex), 1, f) != 1) ok = 0;
                x = read_bin(buf, lindex);
            } else if (fscanf(f, "%lf", &x) != 1) {
                ok = 0;
                x = 0;
            }
            if (x < 0 || x >= nv) ok = 0;
            vs[k] = (uint32_t)x;
        }
        for (uint32_t k = 2; k < (uint32_t)cnt && ok && nt < cap; k++) {
            m->idx[3 * (size_t)nt] = vs[0], m->idx[3 * (size_t)nt + 1] = vs[k - 1], m->idx[3 * (size_t)nt + 2] = vs[k];
            nt++;
        }
    }
    fclose(f);
    m->nt = nt;
    const char *base = strrchr(path, '/');
    snprintf(m->name, sizeof m->name, "%s", base ? base + 1 : path);
    return ok && nt > 0;
}

/* Smooth deformation for refit: a bend and a wave, amplitude ~ 5% of size. */
static void deform(const mesh *m, float *out, float phase)
{
    float lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (size_t i = 0; i < m->nv; i++)
        for (int a = 0; a < 3; a++) {
            float v = m->pos[3 * i + a];
            lo[a] = v < lo[a] ? v : lo[a];
            hi[a] = v > hi[a] ? v : hi[a];
        }
    float size = fmaxf(hi[0] - lo[0], fmaxf(hi[1] - lo[1], hi[2] - lo[2]));
#pragma omp parallel for schedule(static)
    for (size_t i = 0; i < m->nv; i++) {
        const float *p = m->pos + 3 * i;
        float u = (p[1] - lo[1]) / size;
        out[3 * i] = p[0] + 0.05f * size * sinf(6.0f * u + phase);
        out[3 * i + 1] = p[1];
        out[3 * i + 2] = p[2] + 0.05f * size * cosf(4.0f * u + phase);
    }
}

static uint32_t *permute(const mesh *m, const uint32_t *order)
{
    uint32_t *o = malloc((size_t)m->nt * 12 + 4);
    if (!o) return NULL;
    for (size_t k = 0; k < m->nt; k++)
        for (int v = 0; v < 3; v++) o[3 * k + v] = m->idx[3 * (size_t)order[k] + v];
    return o;
}

static int g_threads = 2, g_reps = 3;

typedef struct result {
    double build_ms, cost, refit_ms, refit_cost;
    uint32_t nodes;
    size_t bytes;
} result;

static int run_bvh(const mesh *m, rtp_builder builder, result *r)
{
    rtp_build_options opt = {builder, 0, g_threads};
    rtp_bvh b = {0};
    rtp_error err = {0};
    r->build_ms = INFINITY;
    for (int k = 0; k < g_reps; k++) {
        rtp_bvh_free(&b);
        double t0 = now();
        if (rtp_bvh_build(m->pos, m->nv, m->idx, m->nt, &opt, &b, &err) != RTP_OK) {
            fprintf(stderr, "bvh build: %s\n", err.message);
            return 0;
        }
        double ms = 1e3 * (now() - t0);
        r->build_ms = ms < r->build_ms ? ms : r->build_ms;
    }
    r->cost = rtp_bvh_sah_cost(b.nodes, b.node_count);
    r->nodes = b.node_count;
    r->bytes = (size_t)b.node_count * sizeof *b.nodes;
    uint32_t *li = permute(m, b.prim_order);
    float *moved = malloc((size_t)m->nv * 12 + 16);
    if (li && moved) {
        deform(m, moved, 0.7f);
        r->refit_ms = INFINITY;
        for (int k = 0; k < g_reps; k++) {
            double t0 = now();
            rtp_bvh_refit(b.nodes, b.node_count, moved, li);
            double ms = 1e3 * (now() - t0);
            r->refit_ms = ms < r->refit_ms ? ms : r->refit_ms;
        }
        r->refit_cost = rtp_bvh_sah_cost(b.nodes, b.node_count);
        if (rtp_bvh_validate(b.nodes, b.node_count, moved, m->nv, li, m->nt, &err) != RTP_OK)
            fprintf(stderr, "refit validate: %s\n", err.message);
    }
    free(moved);
    free(li);
    rtp_bvh_free(&b);
    return 1;
}

static int run_skd(const mesh *m, result *r)
{
    rtp_build_options opt = {RTP_BUILDER_SAH, 0, g_threads};
    rtp_skd s = {0};
    rtp_error err = {0};
    r->build_ms = INFINITY;
    for (int k = 0; k < g_reps; k++) {
        rtp_skd_free(&s);
        double t0 = now();
        if (rtp_skd_build(m->pos, m->nv, m->idx, m->nt, &opt, &s, &err) != RTP_OK) {
            fprintf(stderr, "skd build: %s\n", err.message);
            return 0;
        }
        double ms = 1e3 * (now() - t0);
        r->build_ms = ms < r->build_ms ? ms : r->build_ms;
    }
    r->cost = rtp_skd_sah_cost(s.nodes, s.node_count, s.bmin, s.bmax);
    r->nodes = s.node_count;
    r->bytes = (size_t)s.node_count * sizeof *s.nodes;
    uint32_t *li = permute(m, s.prim_order);
    float *moved = malloc((size_t)m->nv * 12 + 16);
    if (li && moved) {
        deform(m, moved, 0.7f);
        r->refit_ms = INFINITY;
        float lo[3], hi[3];
        for (int k = 0; k < g_reps; k++) {
            double t0 = now();
            rtp_skd_refit(s.nodes, s.node_count, moved, li, lo, hi);
            double ms = 1e3 * (now() - t0);
            r->refit_ms = ms < r->refit_ms ? ms : r->refit_ms;
        }
        r->refit_cost = rtp_skd_sah_cost(s.nodes, s.node_count, lo, hi);
        if (rtp_skd_validate(s.nodes, s.node_count, lo, hi, moved, m->nv, li, m->nt, &err) != RTP_OK)
            fprintf(stderr, "skd refit validate: %s\n", err.message);
    }
    free(moved);
    free(li);
    rtp_skd_free(&s);
    return 1;
}

#ifdef RTPACK_WITH_EMBREE
static RTCDevice g_dev;

/* One scene over the mesh at the given quality; returns commit ms. With
 * refit_ms, the geometry is REFIT quality and a second commit after a
 * deformation is timed too. */
static double embree_build(const mesh *m, enum RTCBuildQuality q, float *moved, double *refit_ms)
{
    double best = INFINITY, best_refit = INFINITY;
    for (int k = 0; k < g_reps; k++) {
        RTCScene sc = rtcNewScene(g_dev);
        rtcSetSceneBuildQuality(sc, refit_ms ? RTC_BUILD_QUALITY_LOW : q);
        if (refit_ms) rtcSetSceneFlags(sc, RTC_SCENE_FLAG_DYNAMIC);
        RTCGeometry g = rtcNewGeometry(g_dev, RTC_GEOMETRY_TYPE_TRIANGLE);
        float *vb = refit_ms ? moved : m->pos;
        if (refit_ms) memcpy(vb, m->pos, (size_t)m->nv * 12);
        rtcSetSharedGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, vb, 0, 12, m->nv);
        rtcSetSharedGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, m->idx, 0, 12, m->nt);
        rtcSetGeometryBuildQuality(g, refit_ms ? RTC_BUILD_QUALITY_REFIT : q);
        rtcCommitGeometry(g);
        rtcAttachGeometry(sc, g);
        double t0 = now();
        rtcCommitScene(sc);
        double ms = 1e3 * (now() - t0);
        best = ms < best ? ms : best;
        if (refit_ms) {
            deform(m, vb, 0.7f);
            rtcUpdateGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0);
            rtcCommitGeometry(g);
            t0 = now();
            rtcCommitScene(sc);
            ms = 1e3 * (now() - t0);
            best_refit = ms < best_refit ? ms : best_refit;
        }
        rtcReleaseGeometry(g);
        rtcReleaseScene(sc);
    }
    if (refit_ms) *refit_ms = best_refit;
    return best;
}

static void embree_init(void)
{
    char cfg[64];
    snprintf(cfg, sizeof cfg, "threads=%d", g_threads);
    g_dev = rtcNewDevice(cfg);
}
#endif

/* ---- peak memory: one build in a fresh child process ---- */
static int load_named(mesh *m, const char *what)
{
    char *end;
    unsigned long n = strtoul(what, &end, 10);
    if (*end == '\0' && n > 0) return gen_sphere(m, (uint32_t)n);
    return load_ply(m, what);
}

static int mem_one(const char *kind, const char *what)
{
    mesh m;
    memset(&m, 0, sizeof m);
    if (!load_named(&m, what)) return 1;
    long before = maxrss_kb();
    rtp_build_options opt = {RTP_BUILDER_SAH, 0, g_threads};
    rtp_error err = {0};
    int ok = 1;
    if (!strcmp(kind, "sah") || !strcmp(kind, "lbvh")) {
        rtp_bvh b;
        opt.builder = !strcmp(kind, "lbvh") ? RTP_BUILDER_LBVH : RTP_BUILDER_SAH;
        ok = rtp_bvh_build(m.pos, m.nv, m.idx, m.nt, &opt, &b, &err) == RTP_OK;
        rtp_bvh_free(&b);
    } else if (!strcmp(kind, "skd")) {
        rtp_skd s;
        ok = rtp_skd_build(m.pos, m.nv, m.idx, m.nt, &opt, &s, &err) == RTP_OK;
        rtp_skd_free(&s);
    }
#ifdef RTPACK_WITH_EMBREE
    else if (!strncmp(kind, "embree-", 7)) {
        embree_init();
        enum RTCBuildQuality q = !strcmp(kind + 7, "low")      ? RTC_BUILD_QUALITY_LOW
                                 : !strcmp(kind + 7, "high")   ? RTC_BUILD_QUALITY_HIGH
                                                               : RTC_BUILD_QUALITY_MEDIUM;
        g_reps = 1;
        embree_build(&m, q, NULL, NULL);
        rtcReleaseDevice(g_dev);
    }
#endif
    else {
        ok = 0;
    }
    long after = maxrss_kb();
    printf("%ld\n", ok ? after - before : -1L);
    mesh_free(&m);
    return ok ? 0 : 1;
}

static double mem_child(const char *self, const char *kind, const char *what)
{
    int fd[2];
    if (pipe(fd) != 0) return -1;
    pid_t pid = fork();
    if (pid == 0) {
        dup2(fd[1], 1);
        close(fd[0]);
        char th[16];
        snprintf(th, sizeof th, "%d", g_threads);
        execl(self, self, "--threads", th, "--mem-one", kind, what, (char *)NULL);
        _exit(127);
    }
    close(fd[1]);
    char buf[64] = {0};
    ssize_t n = read(fd[0], buf, sizeof buf - 1);
    close(fd[0]);
    int st;
    waitpid(pid, &st, 0);
    if (n <= 0) return -1;
    return atof(buf) / 1024.0;
}

static void bench_mesh(const mesh *m, const char *self, const char *what, int mem)
{
    printf("\n== %s: %u triangles, %u vertices, %d threads ==\n", m->name, (unsigned)m->nt, (unsigned)m->nv,
           g_threads);
    result sah = {0}, lb = {0}, skd = {0};
    if (!run_bvh(m, RTP_BUILDER_SAH, &sah) || !run_bvh(m, RTP_BUILDER_LBVH, &lb) || !run_skd(m, &skd)) return;
    double mt = m->nt * 1e-6;
    printf("%-10s %9s %8s %9s %10s %9s %9s %11s\n", "builder", "build ms", "Mtris/s", "SAH cost", "nodes", "MB",
           "refit ms", "refit cost");
    const char *names[3] = {"bvh-sah", "bvh-lbvh", "skd-sah"};
    result *rs[3] = {&sah, &lb, &skd};
    for (int k = 0; k < 3; k++)
        printf("%-10s %9.1f %8.2f %9.2f %10u %9.2f %9.2f %11.2f\n", names[k], rs[k]->build_ms,
               mt / (rs[k]->build_ms * 1e-3), rs[k]->cost, (unsigned)rs[k]->nodes, rs[k]->bytes / 1048576.0,
               rs[k]->refit_ms, rs[k]->refit_cost);
    printf("skd/bvh-sah: nodes x%.2f, bytes x%.2f | lbvh speed-up over sah x%.2f | refit/rebuild: bvh %.3f skd %.3f\n",
           (double)skd.nodes / sah.nodes, (double)skd.bytes / sah.bytes, sah.build_ms / lb.build_ms,
           sah.refit_ms / sah.build_ms, skd.refit_ms / skd.build_ms);
#ifdef RTPACK_WITH_EMBREE
    float *moved = malloc((size_t)m->nv * 12 + 16);
    double low = embree_build(m, RTC_BUILD_QUALITY_LOW, NULL, NULL);
    double med = embree_build(m, RTC_BUILD_QUALITY_MEDIUM, NULL, NULL);
    double high = embree_build(m, RTC_BUILD_QUALITY_HIGH, NULL, NULL);
    double erefit = 0;
    double edyn = embree_build(m, RTC_BUILD_QUALITY_REFIT, moved, &erefit);
    free(moved);
    printf("embree     LOW %.1f ms  MEDIUM %.1f ms  HIGH %.1f ms  (dynamic build %.1f ms) REFIT %.2f ms\n", low,
           med, high, edyn, erefit);
    printf("ratios     sah/MEDIUM %.2f  lbvh/LOW %.2f  skd/MEDIUM %.2f  bvh-refit/REFIT %.2f  skd-refit/REFIT %.2f\n",
           sah.build_ms / med, lb.build_ms / low, skd.build_ms / med, sah.refit_ms / erefit,
           skd.refit_ms / erefit);
#endif
    if (mem && what) {
        printf("peak build MB (fresh process):");
        const char *kinds[] = {"sah", "lbvh", "skd",
#ifdef RTPACK_WITH_EMBREE
                               "embree-low", "embree-medium", "embree-high",
#endif
        };
        double mb[8] = {0};
        for (size_t k = 0; k < sizeof kinds / sizeof *kinds; k++) {
            mb[k] = mem_child(self, kinds[k], what);
            printf(" %s %.1f", kinds[k], mb[k]);
        }
#ifdef RTPACK_WITH_EMBREE
        printf(" | sah/MEDIUM x%.2f", mb[0] / mb[4]);
#endif
        printf("\n");
    }
    fflush(stdout);
}

int main(int argc, char **argv)
{
    const char *sizes = "100000,1000000,4000000";
    const char *data = getenv("RTPACK_SHARED_DATA");
    if (!data || !*data) data = RTPACK_SHARED_DATA_DEFAULT;
    int scans = 1, mem = 0;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--threads") && i + 1 < argc) g_threads = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--reps") && i + 1 < argc) g_reps = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--sizes") && i + 1 < argc) sizes = argv[++i];
        else if (!strcmp(argv[i], "--data") && i + 1 < argc) data = argv[++i];
        else if (!strcmp(argv[i], "--no-scans")) scans = 0;
        else if (!strcmp(argv[i], "--mem")) mem = 1;
        else if (!strcmp(argv[i], "--mem-one") && i + 2 < argc) {
            if (g_threads < 1) g_threads = 1;
#ifdef _OPENMP
            omp_set_num_threads(g_threads);
#endif
            return mem_one(argv[i + 1], argv[i + 2]);
        } else {
            fprintf(stderr, "usage: %s [--threads N] [--reps R] [--sizes a,b,c] [--data DIR] [--no-scans] [--mem]\n",
                    argv[0]);
            return 1;
        }
    }
    if (g_threads < 1) g_threads = 1;
    if (g_reps < 1) g_reps = 1;
#ifdef _OPENMP
    omp_set_num_threads(g_threads); /* refit uses the default team */
#endif
#ifdef RTPACK_WITH_EMBREE
    embree_init();
#endif
    char self[4096];
    ssize_t sl = readlink("/proc/self/exe", self, sizeof self - 1);
    self[sl > 0 ? sl : 0] = '\0';
    printf("bench_build: %d threads, best of %d; time from the build call to its return\n", g_threads, g_reps);
    char list[256];
    snprintf(list, sizeof list, "%s", sizes);
    for (char *tok = strtok(list, ","); tok; tok = strtok(NULL, ",")) {
        mesh m;
        memset(&m, 0, sizeof m);
        if (!gen_sphere(&m, (uint32_t)strtoul(tok, NULL, 10))) continue;
        bench_mesh(&m, self, tok, mem);
        mesh_free(&m);
    }
    if (scans) {
        const char *rel[] = {"static/stanford-bunny/bun_zipper.ply", "static/cyberware-horse/horse.ply"};
        for (size_t k = 0; k < sizeof rel / sizeof *rel; k++) {
            char path[4096];
            snprintf(path, sizeof path, "%s/%s", data, rel[k]);
            mesh m;
            memset(&m, 0, sizeof m);
            if (!load_ply(&m, path)) {
                printf("\n(skipping %s: not readable)\n", path);
                mesh_free(&m);
                continue;
            }
            bench_mesh(&m, self, path, mem);
            mesh_free(&m);
        }
    }
#ifdef RTPACK_WITH_EMBREE
    rtcReleaseDevice(g_dev);
#endif
    return 0;
}
