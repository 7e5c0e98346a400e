/* bench_format.c - measures the .rtpack per-frame codec and keyframe
 * hierarchies (numbers quoted in format/FORMAT.md):
 *   1. bytes per deforming vertex per frame, decode GB/s (float32 output)
 *      and ms/frame against refit ms/frame, for raw, lossless and quantized
 *      frames at several tolerances, and Draco encoding each frame at the
 *      same maximum error (bench_draco.cc);
 *   2. size against seek time for G in {1, 8, 32, 128};
 *   3. keyframes, hierarchy bytes and refit/fresh SAH ratios per K;
 *   4. time from open to a hierarchy ready to trace, for the cloth sample
 *      and the 1M-triangle static terrain;
 *   5. with --data DIR (../shared/data), table 1's decode against refit on
 *      the real animated meshes there (a skinned glTF character, an MD2
 *      sequence, a morph-target cube): default tolerance, without zstd, raw.
 * Measured, never asserted.
 * ./bench_format [--quick] [--frames N] [--data DIR] [--codec | --gop | --k (table 1, 2 or 3 only)] */
#include "rtp_import.h"
#include "rtp_compile.h"
#include "rtp_samples.h"
#include "rtpack.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

int bench_draco_frame(const float *pos, uint32_t nv, const uint32_t *tris, uint32_t nt, double max_error,
                      int sequential, uint64_t *bytes, double *encode_ms, double *decode_ms, int *bits_out);

static double now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

static void die(const rtp_error *e)
{
    fprintf(stderr, "bench_format: %s\n", e->message);
    exit(4);
}

static char tmp_path[4096];

static void gen(const char *name, uint32_t frames, rtp_scene *s)
{
    rtp_error err = {0};
    if (rtp_sample_generate(name, frames, s, &err)) die(&err);
}

static void compile(const char *name, uint32_t frames, const rtp_compile_options *co, rtp_compile_stats *cs)
{
    rtp_scene s;
    rtp_error err = {0};
    gen(name, frames, &s);
    if (rtp_compile(&s, co, tmp_path, cs, &err)) die(&err);
    rtp_scene_free(&s);
}

static rtp_pack *open_tmp(void)
{
    rtp_pack *p;
    rtp_error err = {0};
    if (rtp_pack_open(tmp_path, &p, &err)) die(&err);
    return p;
}

/* Sequential decode of every frame, repeated for >= 300 ms: ms per frame. */
static double decode_ms_per_frame(rtp_pack *p, float *pos)
{
    const rtp_meta *m = rtp_pack_meta(p);
    rtp_error err = {0};
    double t0 = now_ms(), t;
    uint64_t frames = 0;
    do {
        rtp_frame_decoder *d;
        if (rtp_frame_decoder_create(p, &d, &err)) die(&err);
        for (uint32_t f = 0; f < m->frame_count; f++)
            if (rtp_frame_decoder_decode(d, f, pos, &err)) die(&err);
        rtp_frame_decoder_free(d);
        frames += m->frame_count;
        t = now_ms() - t0;
    } while (t < 300);
    return t / (double)frames;
}

static double refit_ms_per_frame(rtp_pack *p, float *pos)
{
    const rtp_meta *m = rtp_pack_meta(p);
    rtp_error err = {0};
    rtp_hierarchy_view h = rtp_pack_hierarchy(p, 0);
    rtp_bvh_node *nodes = malloc((size_t)h.rec->node_count * sizeof *nodes + 1);
    memcpy(nodes, h.nodes, (size_t)h.rec->node_count * sizeof *nodes);
    double total = 0;
    uint32_t n = 0;
    for (int rep = 0; rep < 3; rep++)
        for (uint32_t f = 0; f < m->frame_count; f++) {
            if (rtp_pack_decode_frame(p, f, pos, &err)) die(&err);
            double t0 = now_ms();
            rtp_bvh_refit(nodes, h.rec->node_count, pos, h.triangles);
            total += now_ms() - t0;
            n++;
        }
    free(nodes);
    return total / n;
}

static void codec_table(const char *name, uint32_t frames, int quick)
{
    struct {
        const char *label;
        double tol;
        rtp_frame_mode mode;
        int no_zstd, draco;
    } cfg[] = {
        {"raw float32", 1e-4, RTP_FRAMES_RAW, 0, 0},  {"lossless (tol 0)", 0, RTP_FRAMES_AUTO, 0, 0},
        {"quantized 1e-5rel", 1e-5, RTP_FRAMES_AUTO, 0, 1}, {"quantized 1e-4rel", 1e-4, RTP_FRAMES_AUTO, 0, 1},
        {"  same, no zstd", 1e-4, RTP_FRAMES_AUTO, 1, 0}, {"quantized 1e-3rel", 1e-3, RTP_FRAMES_AUTO, 0, 1},
        {"quantized 1e-2rel", 1e-2, RTP_FRAMES_AUTO, 0, 1},
    };
    printf("\n== %s, %u frames: per-frame data (gop 32) ==\n", name, frames);
    printf("%-20s %10s %9s %9s %8s %8s %7s %9s | %-34s\n", "encoding", "B/v/frame", "vs raw", "dec GB/s", "dec ms/f",
           "refit ms", "dec/ref", "max err", "Draco per frame, same max error");
    for (size_t c = 0; c < sizeof cfg / sizeof cfg[0]; c++) {
        if (quick && c == 2) continue;
        rtp_compile_options co = {.tolerance = cfg[c].tol, .tolerance_relative = 1, .frames.mode = cfg[c].mode,
                                  .frames.no_zstd = cfg[c].no_zstd, .rebuild_threshold = RTP_REBUILD_THRESHOLD_NEVER};
        rtp_compile_stats cs;
        compile(name, frames, &co, &cs);
        rtp_pack *p = open_tmp();
        const rtp_meta *m = rtp_pack_meta(p);
        float *pos = malloc((size_t)m->vertex_count * 12 + 16);
        double dec = decode_ms_per_frame(p, pos), ref = refit_ms_per_frame(p, pos);
        double gbs = (double)m->deforming_vertex_count * 12 / (dec * 1e6);
        printf("%-20s %10.3f %8.1fx %9.2f %8.3f %8.3f %7.2f %9.3g |", cfg[c].label, cs.frame_bytes_per_vertex_frame,
               12.0 / cs.frame_bytes_per_vertex_frame, gbs, dec, ref, dec / ref, m->max_error);
        if (cfg[c].draco && m->max_error > 0) {
            /* Draco: a sample of frames, edgebreaker; the file's achieved
             * error as Draco's bound. */
            rtp_hierarchy_view h = rtp_pack_hierarchy(p, 0);
            uint64_t bytes = 0;
            double dms = 0;
            int bits = 0, n = 0;
            rtp_error err = {0};
            for (uint32_t f = 0; f < m->frame_count; f += quick ? 20 : 6) {
                rtp_scene s;
                gen(name, frames, &s);
                float *src = malloc((size_t)m->vertex_count * 12 + 16);
                rtp_scene_flatten(&s, f, src, NULL);
                uint64_t b;
                double ems, d;
                if (bench_draco_frame(src, m->vertex_count, h.triangles, m->triangle_count, m->max_error, 0, &b, &ems,
                                      &d, &bits) == 0) {
                    bytes += b;
                    dms += d;
                    n++;
                }
                free(src);
                rtp_scene_free(&s);
                (void)err;
            }
            if (n)
                printf(" %6.3f B/v/f (%2d bits), %.2f ms/f, %.2f GB/s", (double)bytes / n / m->vertex_count, bits,
                       dms / n, (double)m->vertex_count * 12 / (dms / n * 1e6));
        }
        printf("\n");
        free(pos);
        rtp_pack_close(p);
    }
}

static void gop_table(const char *name, uint32_t frames)
{
    const uint32_t gops[] = {1, 8, 32, 128};
    printf("\n== %s, %u frames, default tolerance: size against seek time ==\n", name, frames);
    printf("%6s %10s %12s %14s %14s %12s\n", "G", "B/v/frame", "play ms/f", "seek mean ms", "seek max ms", "blocks/seek");
    for (int g = 0; g < 4; g++) {
        rtp_compile_options co = {.tolerance = -1, .frames.gop = gops[g], .rebuild_threshold = RTP_REBUILD_THRESHOLD_NEVER};
        rtp_compile_stats cs;
        compile(name, frames, &co, &cs);
        rtp_pack *p = open_tmp();
        const rtp_meta *m = rtp_pack_meta(p);
        float *pos = malloc((size_t)m->vertex_count * 12 + 16);
        double play = decode_ms_per_frame(p, pos);
        /* Random seeks: a fixed pseudo-random sequence of frames, one
         * decoder (a seek outside the current chain restarts at its intra). */
        rtp_frame_decoder *d;
        rtp_error err = {0};
        if (rtp_frame_decoder_create(p, &d, &err)) die(&err);
        uint32_t x = 12345, seeks = 400;
        double sum = 0, worst = 0;
        uint64_t blocks = 0;
        for (uint32_t i = 0; i < seeks; i++) {
            x = x * 1664525u + 1013904223u;
            uint32_t f = (x >> 8) % m->frame_count;
            double t0 = now_ms();
            if (rtp_frame_decoder_decode(d, f, pos, &err)) die(&err);
            double t = now_ms() - t0;
            sum += t;
            worst = fmax(worst, t);
            blocks += rtp_frame_decoder_last_blocks(d);
        }
        rtp_frame_decoder_free(d);
        printf("%6u %10.3f %12.3f %14.3f %14.3f %12.1f\n", gops[g], cs.frame_bytes_per_vertex_frame, play, sum / seeks,
               worst, (double)blocks / seeks);
        free(pos);
        rtp_pack_close(p);
    }
}

/* SAH cost of a fresh build at every decoded frame (for K's mean ratio). */
static double *fresh_costs(const char *name, uint32_t frames)
{
    rtp_compile_options co = {.tolerance = -1, .rebuild_threshold = RTP_REBUILD_THRESHOLD_NEVER};
    rtp_compile_stats cs;
    compile(name, frames, &co, &cs);
    rtp_pack *p = open_tmp();
    const rtp_meta *m = rtp_pack_meta(p);
    float *pos = malloc((size_t)m->vertex_count * 12 + 16);
    rtp_hierarchy_view h0 = rtp_pack_hierarchy(p, 0);
    double *c = malloc(sizeof *c * m->frame_count);
    rtp_error err = {0};
    /* Fresh builds over the scene's triangles in source order, as the
     * compiler builds them (the binned builder's result depends a little
     * on triangle order); the leaf order of frame 0 is reported beside. */
    rtp_scene s;
    gen(name, frames, &s);
    uint32_t *tris = malloc((size_t)m->triangle_count * 12 + 12);
    rtp_scene_flatten(&s, 0, NULL, tris);
    rtp_scene_free(&s);
    double alt_sum = 0, sum = 0;
    for (uint32_t f = 0; f < m->frame_count; f++) {
        if (rtp_pack_decode_frame(p, f, pos, &err)) die(&err);
        rtp_bvh b;
        if (rtp_bvh_build(pos, m->vertex_count, tris, m->triangle_count, NULL, &b, &err)) die(&err);
        c[f] = rtp_bvh_sah_cost(b.nodes, b.node_count);
        rtp_bvh_free(&b);
        if (rtp_bvh_build(pos, m->vertex_count, h0.triangles, m->triangle_count, NULL, &b, &err)) die(&err);
        alt_sum += rtp_bvh_sah_cost(b.nodes, b.node_count);
        sum += c[f];
        rtp_bvh_free(&b);
    }
    printf("(fresh SAH cost, mean over frames: %.3f from source triangle order, %.3f from frame-0 leaf order)\n",
           sum / m->frame_count, alt_sum / m->frame_count);
    free(tris);
    free(pos);
    rtp_pack_close(p);
    return c;
}

static void k_table(const char *name, uint32_t frames)
{
    const double Ks[] = {1.05, 1.1, 1.25, 1.5, 2, 3, RTP_REBUILD_THRESHOLD_NEVER};
    double *fresh = fresh_costs(name, frames);
    printf("\n== %s, %u frames: keyframe hierarchies per K (BVH, SAH builder) ==\n", name, frames);
    printf("%6s %9s %12s %10s %10s %12s %10s %12s\n", "K", "keyframes", "hier bytes", "worst", "mean", "compile worst",
           "file B/v/f", "search ms");
    for (int k = 0; k < 7; k++) {
        rtp_compile_options co = {.tolerance = -1, .rebuild_threshold = Ks[k]};
        rtp_compile_stats cs;
        compile(name, frames, &co, &cs);
        rtp_pack *p = open_tmp();
        const rtp_meta *m = rtp_pack_meta(p);
        uint64_t hb = 0;
        for (uint32_t i = 0; i < rtp_pack_section_count(p); i++)
            if (rtp_pack_section(p, i)->type == RTP_SEC_HIERARCHY) hb += rtp_pack_section(p, i)->size;
        /* Mean and worst refit/fresh ratio the player sees, every frame. */
        float *pos = malloc((size_t)m->vertex_count * 12 + 16);
        rtp_error err = {0};
        double sum = 0, worst = 0;
        rtp_bvh_node *work = NULL;
        for (uint32_t f = 0; f < m->frame_count; f++) {
            rtp_hierarchy_view h = rtp_pack_hierarchy(p, (uint32_t)rtp_pack_find_hierarchy(p, RTP_HIER_BVH2, f));
            work = realloc(work, (size_t)h.rec->node_count * sizeof *work);
            memcpy(work, h.nodes, (size_t)h.rec->node_count * sizeof *work);
            if (rtp_pack_decode_frame(p, f, pos, &err)) die(&err);
            rtp_bvh_refit(work, h.rec->node_count, pos, h.triangles);
            double r = rtp_bvh_sah_cost(work, h.rec->node_count) / fresh[f];
            sum += r;
            worst = fmax(worst, r);
        }
        free(work);
        free(pos);
        char kl[16];
        snprintf(kl, sizeof kl, isinf(Ks[k]) ? "never" : "%.2f", Ks[k]);
        printf("%6s %9u %12llu %10.3f %10.3f %12.3f %10.3f %12.0f\n", kl, cs.keyframes[RTP_HIER_BVH2],
               (unsigned long long)hb, worst, sum / m->frame_count, cs.worst_ratio[RTP_HIER_BVH2],
               cs.bytes_per_vertex_frame, cs.keyframe_ms);
        rtp_pack_close(p);
    }
    free(fresh);
}

/* Table 5: real animated meshes, imported from dir (skipped when absent). */
static void data_table(const char *dir)
{
    static const char *files[] = {"skinned/CesiumMan/glTF_Binary/CesiumMan.glb", "sequences/md2-sydney/sydney.md2",
                                  "morph/AnimatedMorphCube/glTF/AnimatedMorphCube.gltf"};
    struct {
        const char *label;
        rtp_frame_mode mode;
        int no_zstd;
    } cfg[] = {{"default", RTP_FRAMES_AUTO, 0}, {"no zstd", RTP_FRAMES_AUTO, 1}, {"raw", RTP_FRAMES_RAW, 0}};
    printf("\n== shared data: per-frame decode against refit (default tolerance 1e-4rel, gop 32) ==\n");
    printf("%-16s %7s %7s %6s | %-27s | %-27s | %-27s\n", "scene", "verts", "tris", "frames", "default: B/v/f dec ms d/r",
           "no zstd: B/v/f dec ms d/r", "raw: B/v/f dec ms d/r");
    for (size_t i = 0; i < sizeof files / sizeof files[0]; i++) {
        char path[4200];
        snprintf(path, sizeof path, "%s/%s", dir, files[i]);
        const char *name = strrchr(files[i], '/') + 1;
        if (access(path, R_OK) != 0) {
            printf("%-16s skipped (%s absent)\n", name, path);
            continue;
        }
        for (size_t c = 0; c < sizeof cfg / sizeof cfg[0]; c++) {
            rtp_scene s;
            rtp_error err = {0};
            const char *in[1] = {path};
            rtp_import_options io = {.scene_index = -1};
            if (rtp_import_files(in, 1, &io, &s, &err)) die(&err);
            rtp_compile_options co = {.tolerance = 1e-4, .tolerance_relative = 1, .frames.mode = cfg[c].mode,
                                      .frames.no_zstd = cfg[c].no_zstd, .rebuild_threshold = RTP_REBUILD_THRESHOLD_NEVER};
            rtp_compile_stats cs;
            if (rtp_compile(&s, &co, tmp_path, &cs, &err)) die(&err);
            rtp_scene_free(&s);
            rtp_pack *p = open_tmp();
            const rtp_meta *m = rtp_pack_meta(p);
            float *pos = malloc((size_t)m->vertex_count * 12 + 16);
            const double dec = decode_ms_per_frame(p, pos), ref = refit_ms_per_frame(p, pos);
            if (!c) printf("%-16.16s %7u %7u %6u", name, m->deforming_vertex_count, m->triangle_count, m->frame_count);
            printf(" | %7.3f %8.4f %8.2fx", cs.frame_bytes_per_vertex_frame, dec, dec / ref);
            free(pos);
            rtp_pack_close(p);
        }
        printf("\n");
    }
}

/* Open (map + validate) to a hierarchy ready to trace frame 0: static scenes
 * trace the mapping in place; animated ones decode frame 0 and refit a copy. */
static void open_to_ready(const char *name, uint32_t frames)
{
    rtp_compile_options co = {.tolerance = -1};
    rtp_compile_stats cs;
    compile(name, frames, &co, &cs);
    double best_open = 1e30, best_ready = 1e30;
    for (int rep = 0; rep < 5; rep++) {
        rtp_error err = {0};
        double t0 = now_ms();
        rtp_pack *p;
        if (rtp_pack_open(tmp_path, &p, &err)) die(&err);
        double t1 = now_ms();
        const rtp_meta *m = rtp_pack_meta(p);
        rtp_hierarchy_view h = rtp_pack_hierarchy(p, (uint32_t)rtp_pack_find_hierarchy(p, RTP_HIER_BVH2, 0));
        volatile float sink = 0;
        if (m->rigid_count || m->deforming_vertex_count) {
            float *pos = malloc((size_t)m->vertex_count * 12 + 16);
            rtp_bvh_node *nodes = malloc((size_t)h.rec->node_count * sizeof *nodes);
            if (rtp_pack_decode_frame(p, 0, pos, &err)) die(&err);
            memcpy(nodes, h.nodes, (size_t)h.rec->node_count * sizeof *nodes);
            rtp_bvh_refit(nodes, h.rec->node_count, pos, h.triangles);
            sink += nodes[0].bmax[0];
            free(pos);
            free(nodes);
        } else {
            sink += ((const rtp_bvh_node *)h.nodes)[0].bmax[0] + rtp_pack_base_positions(p)[0];
        }
        double t2 = now_ms();
        (void)sink;
        best_open = fmin(best_open, t1 - t0);
        best_ready = fmin(best_ready, t2 - t0);
        rtp_pack_close(p);
    }
    printf("%-8s %9u triangles %12llu bytes: open+validate %8.2f ms, ready to trace %8.2f ms (best of 5, warm cache)\n",
           name, cs.triangles, (unsigned long long)cs.file_bytes, best_open, best_ready);
}

int main(int argc, char **argv)
{
    int quick = 0;
    uint32_t frames = 60;
    const char *data = NULL;
    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--quick") == 0) quick = 1;
        else if (strcmp(argv[i], "--frames") == 0 && i + 1 < argc) frames = (uint32_t)atoi(argv[++i]);
        else if (strcmp(argv[i], "--data") == 0 && i + 1 < argc) data = argv[++i];
    }
    const char *tmp = getenv("TMPDIR");
    snprintf(tmp_path, sizeof tmp_path, "%s/bench_format_%ld.rtpack", tmp && *tmp ? tmp : "/tmp", (long)getpid());
    const char *samples[] = {"cloth", "twist"};
    int only_k = 0, only_codec = 0, only_gop = 0;
    for (int i = 1; i < argc; i++) {
        only_k |= strcmp(argv[i], "--k") == 0;
        only_codec |= strcmp(argv[i], "--codec") == 0;
        only_gop |= strcmp(argv[i], "--gop") == 0;
    }
    for (int s = 0; s < 2 && !only_k && !only_gop; s++) codec_table(samples[s], frames, quick);
    if (data && !only_k && !only_gop) data_table(data);
    for (int s = 0; s < 2 && only_gop; s++) gop_table(samples[s], frames);
    if (only_codec || only_gop) {
        remove(tmp_path);
        return 0;
    }
    for (int s = 0; s < 2 && !only_k; s++) gop_table(samples[s], frames);
    for (int s = 0; s < 2; s++) k_table(samples[s], frames);
    printf("\n== open to ready ==\n");
    open_to_ready("cloth", frames);
    open_to_ready("terrain", 1);
    remove(tmp_path);
    return 0;
}
