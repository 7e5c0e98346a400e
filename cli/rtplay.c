/* rtplay - map a .rtpack, decode each frame, refit, trace and write images.
 *
 * Exit codes: 0 success, 1 usage, 2 I/O, 3 invalid input, 4 runtime error,
 * 5 unsupported feature. */
#include "cli_util.h"
#include "rtp_accel.h"
#include "rtp_compile.h"
#include "rtp_import.h"
#include "rtp_rebuild.h"
#include "rtp_live.h"
#include "rtp_render.h"
#include "rtpack.h"

#include <getopt.h>
#include <pthread.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static const char *TOOL = "rtplay";

/* The topology-changing objects of one frame, concatenated. */
typedef struct topo_mesh {
    float *pos, *nrm;
    uint32_t *tris, *leaf;
    uint32_t nv, nt, cap_v, cap_t;
} topo_mesh;

static rtp_status build_topology(const rtp_pack *p, uint32_t f, uint32_t n, topo_mesh *t, rtp_bvh *bvh, int threads,
                                 rtp_error *err)
{
    uint64_t nv = 0, nt = 0;
    for (uint32_t i = 0; i < n; i++) {
        uint32_t v, tr;
        const float *pp;
        const uint32_t *ti;
        rtp_pack_topology_frame(p, i, f, &v, &pp, &tr, &ti);
        nv += v;
        nt += tr;
    }
    if (nv > UINT32_MAX / 4 || nt > UINT32_MAX / 4) return rtp_fail(err, RTP_ERR_RUNTIME, "frame %u: topology too large", f);
    if (nv > t->cap_v || nt > t->cap_t) {
        free(t->pos), free(t->nrm), free(t->tris), free(t->leaf);
        t->pos = malloc(nv * 12 + 16), t->nrm = malloc(nv * 12 + 16);
        t->tris = malloc(nt * 12 + 16), t->leaf = malloc(nt * 12 + 16);
        t->cap_v = (uint32_t)nv, t->cap_t = (uint32_t)nt;
        if (!t->pos || !t->nrm || !t->tris || !t->leaf) {
            t->cap_v = t->cap_t = 0;
            return rtp_fail(err, RTP_ERR_NOMEM, "out of memory for the topology-changing objects");
        }
    }
    uint32_t vb = 0, tb = 0;
    for (uint32_t i = 0; i < n; i++) {
        uint32_t v, tr;
        const float *pp;
        const uint32_t *ti;
        rtp_pack_topology_frame(p, i, f, &v, &pp, &tr, &ti);
        memcpy(t->pos + (size_t)vb * 3, pp, (size_t)v * 12);
        for (uint64_t k = 0; k < (uint64_t)tr * 3; k++) t->tris[(size_t)tb * 3 + k] = ti[k] + vb;
        vb += v;
        tb += tr;
    }
    t->nv = vb;
    t->nt = tb;
    rtp_build_options bo = {RTP_BUILDER_LBVH, 0, threads};
    rtp_status st = rtp_bvh_build(t->pos, vb, t->tris, tb, &bo, bvh, err);
    if (st) return st;
    for (uint32_t k = 0; k < tb; k++) memcpy(t->leaf + (size_t)k * 3, t->tris + (size_t)bvh->prim_order[k] * 3, 12);
    rtp_vertex_normals(t->pos, vb, t->leaf, tb, t->nrm);
    return RTP_OK;
}

static void *preload_images(void *arg)
{
    (void)arg;
    rtp_image_preload();
    return NULL;
}

static void print_help(void)
{
    printf("rtplay %s - ray trace the frames of an .rtpack file\n\n"
           "Usage: rtplay FILE.rtpack -o out/frame_%%04d.png [options]\n"
           "       (a source file instead of an .rtpack is parsed and built in-process, losslessly:\n"
           "       the slow path that an .rtpack replaces)\n\n"
           "  -o, --output PATTERN   image path with a printf frame number (PNG, EXR, TIFF, JPEG by extension);\n"
           "                         EXR frames also carry Z, N.X/N.Y/N.Z and primitive id channels\n"
           "  --frames A-B|N|all     frames to render, numbered as in the file (default all)\n"
           "  --size WxH             image size (default 640x480)\n"
           "  --camera auto|NAME|ex,ey,ez,tx,ty,tz,ux,uy,uz,fov\n"
           "                         auto frames the whole animation once (default: the file's first\n"
           "                         camera if it has one, else auto)\n"
           "  --accel bvh|skd|wide   hierarchy to trace (default bvh; skd needs compile --accel bvh,skd;\n"
           "                         wide: a BVH8 with quantized boxes collapsed from the BVH each frame)\n"
           "  --packet 1|2x2|8x8|16x16  primary rays per packet (default 1: single rays)\n"
           "  --shade eyelight|normal|depth|ao|shadow   (default eyelight; ao and shadow trace\n"
           "                         secondary rays)\n"
           "  --rebuild keyframes|never|every:N|auto:K\n"
           "                         hierarchy upkeep: the file's keyframe hierarchies refitted\n"
           "                         between keyframes (default), refit only, or rebuild every N\n"
           "                         frames / when SAH cost exceeds K times the last rebuild's\n"
           "  --reference SOURCE...  also render the frames from the exact source geometry (fresh\n"
           "                         build, double precision) and report PSNR and max pixel error\n"
           "  --threads T            worker threads (default: all cores)\n"
           "  --stats                per-frame timings on stderr\n"
           "  --cost-vs-fresh        report each frame's SAH cost against a fresh build of that frame\n"
           "                         (builds one per frame, outside the timings; for benchmarks)\n"
           "  --json                 per-frame timings and a summary as JSON on stdout\n\n"
           "Exit codes: 0 ok, 1 usage, 2 I/O, 3 invalid input, 4 runtime error, 5 unsupported.\n",
           RTPACK_VERSION_STRING);
}

enum { OPT_FRAMES = 256, OPT_SIZE, OPT_CAMERA, OPT_SHADE, OPT_THREADS, OPT_STATS, OPT_JSON, OPT_REBUILD, OPT_REFERENCE,
       OPT_ACCEL, OPT_PACKET, OPT_FRESH };
static const struct option long_opts[] = {
    {"output", required_argument, 0, 'o'},      {"frames", required_argument, 0, OPT_FRAMES},
    {"size", required_argument, 0, OPT_SIZE},   {"camera", required_argument, 0, OPT_CAMERA},
    {"shade", required_argument, 0, OPT_SHADE}, {"threads", required_argument, 0, OPT_THREADS},
    {"stats", no_argument, 0, OPT_STATS},       {"json", no_argument, 0, OPT_JSON},
    {"rebuild", required_argument, 0, OPT_REBUILD}, {"reference", no_argument, 0, OPT_REFERENCE},
    {"accel", required_argument, 0, OPT_ACCEL}, {"packet", required_argument, 0, OPT_PACKET},
    {"cost-vs-fresh", no_argument, 0, OPT_FRESH},
    {"help", no_argument, 0, 'h'},              {"version", no_argument, 0, 'V'},
    {0, 0, 0, 0}};

/* Checks that pattern has exactly one integer conversion (%d, %04d, %u...)
 * and no other conversions, so it is safe to hand to snprintf. */
static int pattern_ok(const char *p)
{
    int convs = 0;
    for (const char *s = p; *s; s++) {
        if (*s != '%') continue;
        if (s[1] == '%') {
            s++;
            continue;
        }
        s++;
        while (*s == '0' || *s == '-' || *s == '+' || *s == ' ') s++;
        while (*s >= '0' && *s <= '9') s++;
        if (*s != 'd' && *s != 'u' && *s != 'i') return 0;
        convs++;
    }
    return convs == 1;
}

/* The image module's loader thread: every exit path joins it (main below),
 * so exit never runs library destructors while another thread is still in
 * dlopen running the library's constructors. */
static pthread_t preload;
static int preloading;

static int play(int argc, char **argv);

int main(int argc, char **argv)
{
    const int rc = play(argc, argv);
    if (preloading) pthread_join(preload, NULL);
    return rc;
}

static int play(int argc, char **argv)
{
    cli_since_start_ms();
    const char *output = NULL, *frames_arg = "all", *camera = NULL;
    uint32_t width = 640, height = 480;
    rtp_shade shade = RTP_SHADE_EYELIGHT;
    int threads = 0, stats = 0, json = 0, c, use_keyframes = 1, reference = 0;
    rtp_rebuild_policy policy;
    memset(&policy, 0, sizeof policy);
    rtp_hier_kind accel = RTP_HIER_BVH2;
    uint32_t packet = 1;
    int cost_vs_fresh = 0, wide = 0;
    while ((c = getopt_long(argc, argv, "o:hV", long_opts, NULL)) != -1) {
        switch (c) {
        case 'o': output = optarg; break;
        case OPT_FRAMES: frames_arg = optarg; break;
        case OPT_SIZE: {
            unsigned w, h;
            char tail;
            if (sscanf(optarg, "%ux%u%c", &w, &h, &tail) != 2 || w == 0 || h == 0 || w > 16384 || h > 16384)
                return cli_usage_error(TOOL, "--size: '%s' is not WxH (1..16384)", optarg);
            width = w;
            height = h;
            break;
        }
        case OPT_CAMERA: camera = optarg; break;
        case OPT_SHADE: {
            int sh = rtp_shade_parse(optarg);
            if (sh < 0) return cli_usage_error(TOOL, "--shade: '%s' is not eyelight, normal, depth, ao or shadow", optarg);
            shade = (rtp_shade)sh;
            break;
        }
        case OPT_REBUILD:
            if (strcmp(optarg, "keyframes") == 0) use_keyframes = 1;
            else {
                rtp_error perr = {0};
                if (rtp_rebuild_parse(optarg, &policy, &perr)) return cli_usage_error(TOOL, "--rebuild: %s", perr.message);
                use_keyframes = 0;
            }
            break;
        case OPT_REFERENCE: reference = 1; break;
        case OPT_FRESH: cost_vs_fresh = 1; break;
        case OPT_ACCEL:
            if (strcmp(optarg, "bvh") == 0) accel = RTP_HIER_BVH2;
            else if (strcmp(optarg, "skd") == 0) accel = RTP_HIER_SKD;
            else if (strcmp(optarg, "wide") == 0) accel = RTP_HIER_BVH2, wide = 1;
            else return cli_usage_error(TOOL, "--accel: '%s' is not bvh, skd or wide", optarg);
            break;
        case OPT_PACKET:
            if (strcmp(optarg, "1") == 0) packet = 1;
            else if (strcmp(optarg, "2x2") == 0) packet = 4;
            else if (strcmp(optarg, "8x8") == 0) packet = 64;
            else if (strcmp(optarg, "16x16") == 0) packet = 256;
            else return cli_usage_error(TOOL, "--packet: '%s' is not 1, 2x2, 8x8 or 16x16", optarg);
            break;
        case OPT_THREADS: {
            uint32_t v;
            if (!cli_parse_u32(optarg, &v) || v > 4096) return cli_usage_error(TOOL, "--threads: '%s' is not a thread count", optarg);
            threads = (int)v;
            break;
        }
        case OPT_STATS: stats = 1; break;
        case OPT_JSON: json = 1; break;
        case 'h': print_help(); return 0;
        case 'V': printf("rtplay %s (format %d.%d)\n", RTPACK_VERSION_STRING, RTP_VERSION_MAJOR, RTP_VERSION_MINOR); return 0;
        default: return cli_usage_error(TOOL, "unknown option");
        }
    }
    /* FILE [--reference SOURCE...]: sources follow the file. */
    if (optind >= argc) return cli_usage_error(TOOL, "expected one FILE.rtpack");
    if (!reference && optind != argc - 1) return cli_usage_error(TOOL, "expected one FILE.rtpack");
    if (reference && optind == argc - 1) return cli_usage_error(TOOL, "--reference needs the source inputs after the file");
    if (!output) return cli_usage_error(TOOL, "-o out/frame_%%04d.png is required");
    if (!pattern_ok(output)) return cli_usage_error(TOOL, "-o: '%s' needs exactly one integer conversion such as %%04d", output);
    cli_set_threads(threads);
    const char *path = argv[optind];
    /* The image writer (OpenImageIO, ~200 ms of dynamic loading) loads on a
     * second thread from the start, so it overlaps mapping, decoding and the
     * first trace instead of following them. dlopen holds the loader lock
     * that thread creation also takes, so OpenMP's pool is started first
     * (created later, the first frame's team would wait for the whole load)
     * and, for a .rtpack, the load starts only once the first frame is ready
     * to trace (below). A source input starts it before
     * the import: parsing and building usually outlast the load, and if not,
     * the reader's thread waits for the load the first image needs anyway. */
    cli_start_threads();

    rtp_error err = {0};
    rtp_pack *p;
    size_t plen = strlen(path);
    if (plen < 7 || strcmp(path + plen - 7, ".rtpack") != 0) {
        /* A source file: parse, classify and build in this process (what
         * the .rtpack saves), through a temporary file that is unlinked as
         * soon as it is mapped. */
        rtp_scene sc;
        rtp_scene_init(&sc);
        rtp_import_options io;
        memset(&io, 0, sizeof io);
        io.scene_index = -1;
        char tmp[4096];
        const char *dir = getenv("TMPDIR");
        snprintf(tmp, sizeof tmp, "%s/rtplay-%ld.rtpack", dir && *dir ? dir : "/tmp", (long)getpid());
        rtp_compile_options co;
        memset(&co, 0, sizeof co);
        co.tolerance = 0;
        co.threads = threads;
        preloading = pthread_create(&preload, NULL, preload_images, NULL) == 0;
        rtp_status st = rtp_import_files(&path, 1, &io, &sc, &err);
        if (!st) st = rtp_compile(&sc, &co, tmp, NULL, &err);
        rtp_scene_free(&sc);
        if (!st) st = rtp_pack_open(tmp, &p, &err);
        remove(tmp);
        if (st) return cli_report(TOOL, &err);
    } else if (rtp_pack_open(path, &p, &err))
        return cli_report(TOOL, &err);
    const rtp_meta *m = rtp_pack_meta(p);

    uint32_t first = 0, last = m->frame_count - 1;
    if (strcmp(frames_arg, "all") != 0) {
        unsigned a, b;
        char tail;
        int n = sscanf(frames_arg, "%u-%u%c", &a, &b, &tail);
        if (n == 1 && strchr(frames_arg, '-') == NULL) b = a;
        else if (n != 2) {
            rtp_pack_close(p);
            return cli_usage_error(TOOL, "--frames: '%s' is not A-B, N or all", frames_arg);
        }
        if (a > b || b >= m->frame_count) {
            uint32_t nf = m->frame_count;
            rtp_pack_close(p);
            return cli_usage_error(TOOL, "--frames: %u-%u outside the file's frames 0-%u", a, b, nf - 1);
        }
        first = a;
        last = b;
    }

    /* Camera: explicit vector, a stored camera by name, or auto. */
    rtp_view view;
    int cam_index = -1;
    if (camera && strcmp(camera, "auto") != 0) {
        if (strchr(camera, ',')) {
            if (rtp_view_parse(camera, &view, &err)) {
                rtp_pack_close(p);
                return cli_report(TOOL, &err);
            }
        } else {
            for (uint32_t i = 0; i < rtp_pack_camera_count(p); i++) {
                float tmp[10];
                if (strcmp(rtp_pack_camera(p, i, 0, tmp), camera) == 0) cam_index = (int)i;
            }
            if (cam_index < 0) {
                fprintf(stderr, "%s: error: %s: no camera named '%s' (the file has %u cameras)\n", TOOL, path, camera,
                        rtp_pack_camera_count(p));
                rtp_pack_close(p);
                return 1;
            }
        }
    } else {
        if (!camera && rtp_pack_camera_count(p) > 0) cam_index = 0;
        rtp_view_auto(m->bounds, (float)width / height, &view);
    }
    const float *b = m->bounds;
    float diag = sqrtf((b[3] - b[0]) * (b[3] - b[0]) + (b[4] - b[1]) * (b[4] - b[1]) + (b[5] - b[2]) * (b[5] - b[2]));

    if (rtp_pack_find_hierarchy(p, accel, first) < 0 && m->triangle_count) {
        fprintf(stderr, "%s: error: %s: no %s stored (compile with --accel %s)\n", TOOL, path,
                accel == RTP_HIER_SKD ? "skd-tree" : "BVH", accel == RTP_HIER_SKD ? "bvh,skd" : "bvh");
        rtp_pack_close(p);
        return 5;
    }

    /* The reference: the exact source, imported once. */
    rtp_scene src;
    rtp_scene_init(&src);
    uint32_t src_nv = 0;
    if (reference) {
        rtp_import_options io;
        memset(&io, 0, sizeof io);
        io.scene_index = -1;
        char anim[256];
        cli_recorded_import_options(rtp_pack_string(p, m->options_string), &io, anim, sizeof anim);
        if (!io.frames) io.frames = m->frame_count;
        rtp_status st = rtp_import_files((const char *const *)argv + optind + 1, (uint32_t)(argc - optind - 1), &io,
                                         &src, &err);
        if (!st) {
            rtp_scene_flat_counts(&src, &src_nv, NULL);
            if (src.frame_count != m->frame_count || src_nv != m->vertex_count)
                st = rtp_fail(&err, RTP_ERR_USAGE, "--reference: source has %u frames x %u vertices, %s has %u x %u",
                              src.frame_count, src_nv, path, m->frame_count, m->vertex_count);
        }
        if (st) {
            rtp_scene_free(&src);
            rtp_pack_close(p);
            return cli_report(TOOL, &err);
        }
    }

    /* Static scenes trace the mapped nodes, triangles and positions in place;
     * animated ones refit a working copy of the nodes over decoded positions
     * (and own their triangle order once they rebuild). */
    int animated = 0;
    for (uint32_t i = 0; i < m->object_count; i++)
        animated |= rtp_pack_objects(p)[i].cls == RTP_CLASS_RIGID || rtp_pack_objects(p)[i].cls == RTP_CLASS_DEFORMING;
    const size_t nv = m->vertex_count, nt = m->triangle_count;
    /* The frame's positions and normals: written at once by frame 0, so
     * huge pages where the system gives them (rtp_big_alloc). */
    float *pos = NULL, *normals = rtp_big_alloc(nv * 12 + 16), *ref_pos = NULL, *ref_nrm = NULL;
    uint32_t *ref_tris = NULL;
    rtp_frame_decoder *dec = NULL;
    if (animated) {
        pos = rtp_big_alloc(nv * 12 + 16);
        if (rtp_frame_decoder_create(p, &dec, &err)) {
            rtp_pack_close(p);
            return cli_report(TOOL, &err);
        }
    }
    if (reference) {
        ref_pos = malloc(nv * 12 + 16);
        ref_nrm = malloc(nv * 12 + 16);
        ref_tris = malloc(nt * 12 + 16);
    }
    rtp_image img, ref_img;
    memset(&ref_img, 0, sizeof ref_img);
    int oom = !normals || (animated && !pos) || (reference && (!ref_pos || !ref_nrm || !ref_tris));
    if (oom || rtp_image_alloc(&img, width, height, &err) || (reference && rtp_image_alloc(&ref_img, width, height, &err))) {
        if (oom) rtp_fail(&err, RTP_ERR_NOMEM, "out of memory for %zu vertices", nv);
        rtp_frame_decoder_free(dec);
        rtp_pack_close(p);
        return cli_report(TOOL, &err);
    }
    if (reference) rtp_scene_flatten(&src, 0, NULL, ref_tris);

    cli_json j;
    if (json) {
        cj_begin(&j, stdout);
        cj_obj(&j, NULL);
        cj_str(&j, "file", path);
        cj_arr(&j, "per_frame");
    }
    double sum_load = 0, sum_decode = 0, sum_refit = 0, sum_trace = 0, sum_write = 0, ready_ms = -1, first_frame_ms = -1;
    double worst_psnr = INFINITY, worst_abs = 0, sum_psnr = 0, max_cost_ratio = 0;
    uint64_t rays = 0;
    uint32_t rebuilds = 0;
    int rc = 0, tty = isatty(2), cur_h = -1;
    rtp_render_options ro;
    memset(&ro, 0, sizeof ro);
    ro.shade = shade;
    ro.scene_diagonal = diag;
    ro.packet = packet;
    rtp_live live;
    memset(&live, 0, sizeof live);
    live.want_wide = wide;
    const uint32_t topo_n = rtp_pack_topology_object_count(p);
    topo_mesh topo;
    memset(&topo, 0, sizeof topo);
    int borrowed = 0; /* live is the mapped hierarchy cur_h, at its start frame */
    for (uint32_t f = first; f <= last; f++) {
        double t0 = cli_now_ms(), t_load = 0, t_dec = 0, t_ref = 0, cost_ratio = 1;
        int hf = rtp_pack_find_hierarchy(p, accel, f);
        /* At its start frame a stored hierarchy is exact as it is (the
         * compiler built it on that frame's decoded positions), so it is
         * traced from the mapping; the copy that later frames refit is made
         * when the next frame needs it. That copy costs first-touch page
         * faults on both sides (the cloth's 2.2 MB: ~10 ms in a VM), which
         * a first frame would otherwise wait for. */
        int copy = borrowed; /* the frame after a borrowed start frame */
        if (hf >= 0 && hf != cur_h && (use_keyframes || cur_h < 0)) {
            /* A keyframe hierarchy starts here (or this is the first frame). */
            cur_h = hf;
            rtp_hierarchy_view hv = rtp_pack_hierarchy(p, (uint32_t)hf);
            copy = animated && f != hv.rec->start_frame;
            if (!copy) rtp_live_borrow(&live, &hv);
        }
        borrowed = animated && cur_h >= 0 && !copy && live.nodes == NULL; /* traced from the mapping this frame */
        if (copy) {
            rtp_hierarchy_view hv = rtp_pack_hierarchy(p, (uint32_t)cur_h);
            if (rtp_live_load(&live, &hv, &err)) {
                rc = cli_report(TOOL, &err);
                break;
            }
        }
        { /* the hierarchy's load, reported apart from the frame's decode */
            const double tl = cli_now_ms();
            t_load = tl - t0;
            t0 = tl;
        }
        const float *fpos = rtp_pack_base_positions(p);
        if (animated) {
            /* Sequential decoder: one block per frame when playing forward
             * (rtp_pack_decode_frame would re-decode from the last intra). */
            if (rtp_frame_decoder_decode(dec, f, pos, &err)) {
                rc = cli_report(TOOL, &err);
                break;
            }
            double t1 = cli_now_ms();
            t_dec = t1 - t0;
            if (!borrowed) rtp_live_refit(&live, pos);
            if (!use_keyframes) {
                double cost = policy.kind == RTP_REBUILD_AUTO ? rtp_live_cost(&live) : 0;
                if (f == first) rtp_rebuild_note_built(&policy, f, live.built_cost);
                else if (rtp_rebuild_should(&policy, f, cost)) {
                    if (rtp_live_rebuild(&live, pos, (uint32_t)nv, threads, &err)) {
                        rc = cli_report(TOOL, &err);
                        break;
                    }
                    rebuilds++;
                    rtp_rebuild_note_built(&policy, f, live.built_cost);
                }
            }
            if (wide && rtp_live_update_wide(&live, pos, &err)) {
                rc = cli_report(TOOL, &err);
                break;
            }
            t_ref = cli_now_ms() - t1;
            fpos = pos;
        } else if (wide && !live.wide.nodes && rtp_live_update_wide(&live, fpos, &err)) {
            rc = cli_report(TOOL, &err);
            break;
        }
        rtp_geometry g = rtp_live_geometry(&live, fpos, normals);
        if (ready_ms < 0) {
            ready_ms = cli_since_start_ms();
            /* For a .rtpack the image module starts loading here, once the
             * first frame is ready to trace: loading beside the open and the
             * first decode, its page faults and mmap lock stretched them by
             * 5-40 ms (ready_ms 20-80 ms). It still overlaps the first trace. */
            if (!preloading) preloading = pthread_create(&preload, NULL, preload_images, NULL) == 0;
        }
        if (stats || json) {
            double cost = rtp_live_cost(&live), ref_cost = live.built_cost;
            if (cost_vs_fresh && animated) {
                rtp_live fresh;
                memset(&fresh, 0, sizeof fresh);
                rtp_hierarchy_view hv = rtp_pack_hierarchy(p, (uint32_t)cur_h);
                if (rtp_live_load(&fresh, &hv, &err) == RTP_OK &&
                    rtp_live_rebuild(&fresh, fpos, (uint32_t)nv, threads, &err) == RTP_OK)
                    ref_cost = fresh.built_cost;
                rtp_live_free(&fresh);
            }
            cost_ratio = ref_cost > 0 ? cost / ref_cost : 1;
            if (cost_ratio > max_cost_ratio) max_cost_ratio = cost_ratio;
        }
        /* Normals follow the geometry: every frame when it moves, once
         * otherwise; stored ones (--normals store) are decoded instead. */
        if (animated || f == first) {
            if (!rtp_pack_has_normals(p)) {
                rtp_vertex_normals(g.positions, (uint32_t)nv, g.triangles, (uint32_t)nt, normals);
            } else if (rtp_pack_decode_normals(p, f, normals, &err)) {
                rc = cli_report(TOOL, &err);
                break;
            }
        }
        /* Topology-changing objects: their own meshes for this frame, a
         * fresh LBVH every frame (refit cannot follow a changing topology),
         * traced together with the main hierarchy. */
        rtp_geometry tg;
        rtp_bvh tbvh;
        memset(&tbvh, 0, sizeof tbvh);
        if (topo_n) {
            double tt0 = cli_now_ms();
            if (build_topology(p, f, topo_n, &topo, &tbvh, threads, &err)) {
                rc = cli_report(TOOL, &err);
                break;
            }
            memset(&tg, 0, sizeof tg);
            tg.nodes = tbvh.nodes;
            tg.node_count = tbvh.node_count;
            tg.positions = topo.pos;
            tg.triangles = topo.leaf;
            tg.triangle_count = topo.nt;
            tg.normals = topo.nrm;
            g.next = &tg;
            t_ref += cli_now_ms() - tt0;
        }
        if (cam_index >= 0) {
            float cv[10];
            rtp_pack_camera(p, (uint32_t)cam_index, f, cv);
            memcpy(view.eye, cv, 12);
            memcpy(view.target, cv + 3, 12);
            memcpy(view.up, cv + 6, 12);
            view.fov_y_deg = cv[9];
        }
        ro.seed = f;
        rtp_render_stats rs;
        rtp_render(&g, &view, &ro, &img, &rs);
        rtp_bvh_free(&tbvh);
        char out[4096];
        snprintf(out, sizeof out, output, f);
        double t3 = cli_now_ms();
        rtp_status st = cli_make_parent_dirs(out) == 0 ? RTP_OK
                                                        : rtp_fail(&err, RTP_ERR_IO, "%s: cannot create its directory", out);
        if (!st) st = rtp_image_write(out, &img, &err);
        double t_write = cli_now_ms() - t3;
        double psnr = INFINITY, max_abs = 0;
        if (!st && reference) {
            /* The exact path: source positions, a fresh SAH build, doubles. */
            rtp_scene_flatten(&src, f, ref_pos, NULL);
            rtp_bvh rb;
            rtp_build_options bo = {RTP_BUILDER_SAH, 0, threads};
            st = rtp_bvh_build(ref_pos, (uint32_t)nv, ref_tris, (uint32_t)nt, &bo, &rb, &err);
            if (!st) {
                uint32_t *rt = malloc(nt * 12 + 16);
                if (!rt) st = rtp_fail(&err, RTP_ERR_NOMEM, "out of memory");
                else {
                    for (size_t k = 0; k < nt; k++) memcpy(rt + k * 3, ref_tris + (size_t)rb.prim_order[k] * 3, 12);
                    rtp_vertex_normals(ref_pos, (uint32_t)nv, rt, (uint32_t)nt, ref_nrm);
                    rtp_geometry rg = {.nodes = rb.nodes, .node_count = rb.node_count, .positions = ref_pos,
                                       .triangles = rt, .triangle_count = (uint32_t)nt, .normals = ref_nrm};
                    rtp_render_options rro = ro;
                    rro.precise = 1;
                    rtp_render(&rg, &view, &rro, &ref_img, NULL);
                    st = rtp_image_compare(&img, &ref_img, &psnr, &max_abs, &err);
                    free(rt);
                }
                rtp_bvh_free(&rb);
            }
            if (!st) {
                if (psnr < worst_psnr) worst_psnr = psnr;
                if (max_abs > worst_abs) worst_abs = max_abs;
                sum_psnr += isfinite(psnr) ? psnr : 100;
            }
        }
        if (st) {
            rc = cli_report(TOOL, &err);
            break;
        }
        if (first_frame_ms < 0) first_frame_ms = cli_since_start_ms();
        sum_decode += t_dec;
        sum_load += t_load;
        sum_refit += t_ref;
        sum_trace += rs.trace_ms;
        sum_write += t_write;
        rays += rs.rays;
        double mrays = rs.trace_ms > 0 ? rs.rays / (rs.trace_ms * 1e3) : 0;
        if (stats) {
            fprintf(stderr, "frame %u: decode %.2f ms, refit %.2f ms, trace %.2f ms (%.2f Mrays/s, %llu hits), write %.2f ms, SAH ratio %.3f",
                    f, t_dec, t_ref, rs.trace_ms, mrays, (unsigned long long)rs.hits, t_write, cost_ratio);
            if (reference) fprintf(stderr, ", PSNR %.2f dB, max abs %.4f", psnr, max_abs);
            fprintf(stderr, "\n");
        } else if (tty && !json)
            fprintf(stderr, "\r%s: frame %u/%u", TOOL, f - first + 1, last - first + 1);
        if (json) {
            cj_obj(&j, NULL);
            cj_int(&j, "frame", f);
            cj_num(&j, "load_ms", t_load);
            cj_num(&j, "decode_ms", t_dec);
            cj_num(&j, "refit_ms", t_ref);
            cj_num(&j, "trace_ms", rs.trace_ms);
            cj_num(&j, "write_ms", t_write);
            cj_num(&j, "mrays_per_s", mrays);
            cj_int(&j, "hits", (long long)rs.hits);
            cj_int(&j, "secondary_rays", (long long)rs.secondary_rays);
            if (packet > 1) {
                cj_int(&j, "packets", (long long)rs.packets.packets);
                cj_int(&j, "frustum_packets", (long long)rs.packets.frustum);
                cj_int(&j, "octant_splits", (long long)rs.packets.octant_split);
                cj_int(&j, "small_fallbacks", (long long)rs.packets.small_fallback);
            }
            cj_num(&j, "sah_cost_ratio", cost_ratio);
            if (reference) {
                cj_num(&j, "psnr_db", psnr);
                cj_num(&j, "max_abs_diff", max_abs);
            }
            cj_end_obj(&j);
        }
    }
    if (tty && !json && !stats) fprintf(stderr, "\n");
    uint32_t done = last - first + 1;
    if (json) {
        cj_end_arr(&j);
        cj_obj(&j, "summary");
        cj_int(&j, "frames", rc ? 0 : done);
        cj_num(&j, "ready_ms", ready_ms);
        cj_num(&j, "first_frame_ms", first_frame_ms);
        cj_num(&j, "load_ms", sum_load);
        cj_num(&j, "decode_ms", sum_decode / done);
        cj_num(&j, "refit_ms", sum_refit / done);
        cj_num(&j, "trace_ms", sum_trace / done);
        cj_num(&j, "write_ms", sum_write / done);
        cj_num(&j, "mrays_per_s", sum_trace > 0 ? rays / (sum_trace * 1e3) : 0);
        cj_num(&j, "max_sah_cost_ratio", max_cost_ratio);
        cj_int(&j, "rebuilds", rebuilds);
        if (reference) {
            cj_num(&j, "psnr_db_mean", sum_psnr / done);
            cj_num(&j, "psnr_db_min", worst_psnr);
            cj_num(&j, "max_abs_diff", worst_abs);
        }
        cj_int(&j, "peak_rss_bytes", (long long)cli_peak_rss_bytes());
        cj_int(&j, "file_bytes", (long long)rtp_pack_file_size(p));
        cj_end_obj(&j);
        cj_end_obj(&j);
        cj_finish(&j);
    }
    if (reference && !json && !rc)
        fprintf(stderr, "%s: reference: PSNR min %.2f dB, mean %.2f dB, max abs pixel difference %.4f over %u frames\n",
                TOOL, worst_psnr, sum_psnr / done, worst_abs, done);
    rtp_image_free(&img);
    rtp_image_free(&ref_img);
    rtp_live_free(&live);
    rtp_frame_decoder_free(dec);
    free(topo.pos);
    free(topo.tris);
    free(topo.leaf);
    free(topo.nrm);
    rtp_big_free(pos);
    rtp_big_free(normals);
    free(ref_pos);
    free(ref_nrm);
    free(ref_tris);
    rtp_scene_free(&src);
    rtp_pack_close(p);
    return rc;
}
