/* rtplay - map a .rtpack, decode each frame, refit, trace and write images.
 *
 * Exit codes: 0 success, 1 usage, 2 I/O, 3 invalid input, 4 runtime error,
 * 5 unsupported feature. */
#include "cli_util.h"
#include "rtp_accel.h"
#include "rtp_compile.h"
#include "rtp_import.h"
#include "rtp_rebuild.h"
#include "rtp_player.h"
#include "rtp_render.h"
#include "rtpack.h"

#include <getopt.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static const char *TOOL = "rtplay";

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
           "  --layer INPUTS         one more layer of a source FILE or of the --reference source, as\n"
           "                         rtpack compile --layer takes it (repeatable)\n"
           "  --threads T            worker threads (default: all cores)\n"
           "  --stats                per-frame timings on stderr\n"
           "  --cost-vs-fresh        report each frame's SAH cost against a fresh build of that frame\n"
           "                         (builds one per frame, outside the timings; for benchmarks)\n"
           "  --json                 per-frame timings and a summary as JSON on stdout\n\n"
           "Exit codes: 0 ok, 1 usage, 2 I/O, 3 invalid input, 4 runtime error, 5 unsupported.\n",
           RTPACK_VERSION_STRING);
}

enum { OPT_FRAMES = 256, OPT_SIZE, OPT_CAMERA, OPT_SHADE, OPT_THREADS, OPT_STATS, OPT_JSON, OPT_REBUILD, OPT_REFERENCE,
       OPT_ACCEL, OPT_PACKET, OPT_FRESH, OPT_LAYER };
static const struct option long_opts[] = {
    {"output", required_argument, 0, 'o'},      {"frames", required_argument, 0, OPT_FRAMES},
    {"size", required_argument, 0, OPT_SIZE},   {"camera", required_argument, 0, OPT_CAMERA},
    {"shade", required_argument, 0, OPT_SHADE}, {"threads", required_argument, 0, OPT_THREADS},
    {"stats", no_argument, 0, OPT_STATS},       {"json", no_argument, 0, OPT_JSON},
    {"rebuild", required_argument, 0, OPT_REBUILD}, {"reference", no_argument, 0, OPT_REFERENCE},
    {"accel", required_argument, 0, OPT_ACCEL}, {"packet", required_argument, 0, OPT_PACKET},
    {"cost-vs-fresh", no_argument, 0, OPT_FRESH}, {"layer", required_argument, 0, OPT_LAYER},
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

/* Per-frame output: --stats lines, JSON records, or a progress counter. */
typedef struct report_ctx {
    int json, stats, reference;
    uint32_t packet;
    int progress;
    uint32_t first, last;
    cli_json j;
} report_ctx;

static void report_frame(void *user, const rtp_frame_report *r)
{
    report_ctx *c = user;
    const rtp_render_stats *rs = &r->rs;
    if (c->stats) {
        fprintf(stderr, "frame %u: decode %.2f ms, refit %.2f ms, trace %.2f ms (%.2f Mrays/s, %llu hits, %s), write %.2f ms, SAH ratio %.3f",
                r->frame, r->decode_ms, r->refit_ms, r->trace_ms, r->mrays_per_s, (unsigned long long)rs->hits,
                rs->tracer ? rs->tracer : "none", r->write_ms, r->cost_ratio);
        if (c->reference) fprintf(stderr, ", PSNR %.2f dB, max abs %.4f", r->psnr, r->max_abs);
        fprintf(stderr, "\n");
    } else if (c->progress)
        fprintf(stderr, "\r%s: frame %u/%u", TOOL, r->frame - c->first + 1, c->last - c->first + 1);
    if (!c->json) return;
    cli_json *j = &c->j;
    cj_obj(j, NULL);
    cj_int(j, "frame", r->frame);
    cj_num(j, "load_ms", r->load_ms);
    cj_num(j, "decode_ms", r->decode_ms);
    cj_num(j, "refit_ms", r->refit_ms);
    cj_num(j, "trace_ms", r->trace_ms);
    cj_num(j, "write_ms", r->write_ms);
    cj_num(j, "mrays_per_s", r->mrays_per_s);
    cj_int(j, "hits", (long long)rs->hits);
    cj_int(j, "secondary_rays", (long long)rs->secondary_rays);
    if (c->packet > 1) {
        cj_int(j, "packets", (long long)rs->packets.packets);
        cj_int(j, "frustum_packets", (long long)rs->packets.frustum);
        cj_int(j, "octant_splits", (long long)rs->packets.octant_split);
        cj_int(j, "small_fallbacks", (long long)rs->packets.small_fallback);
    }
    cj_num(j, "sah_cost_ratio", r->cost_ratio);
    if (c->reference) {
        cj_num(j, "psnr_db", r->psnr);
        cj_num(j, "max_abs_diff", r->max_abs);
    }
    cj_end_obj(j);
}

int main(int argc, char **argv)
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
    const char *layers[CLI_MAX_LAYERS];
    rtp_import_options layer_io = {0}; /* only its layers: --layer for the source or --reference */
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
        case OPT_LAYER: {
            const int rc = cli_add_layer(TOOL, &layer_io, layers, optarg);
            if (rc >= 0) return rc;
            break;
        }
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
    if (!*output) return cli_usage_error(TOOL, "-o: empty output path");
    /* A path without a conversion names the one frame rendered (checked
     * once the frame range is known); anything else with a % must be one
     * integer conversion, safe to hand to snprintf. */
    const int output_plain = strchr(output, '%') == NULL;
    if (!output_plain && !pattern_ok(output))
        return cli_usage_error(TOOL, "-o: '%s' needs exactly one integer conversion such as %%04d", output);
    cli_set_threads(threads);
    const char *path = argv[optind];
    const size_t plen = strlen(path);
    const int compiled = plen >= 7 && strcmp(path + plen - 7, ".rtpack") == 0;
    if (layer_io.layer_count && !reference && compiled)
        return cli_usage_error(TOOL, "--layer: %s is compiled already (layers go with a source FILE or --reference)", path);
    /* Worker threads must be startable (cli_check_threads: a clear exit 4
     * instead of libgomp's exit 1 under an address-space limit). OpenMP's
     * pool starts ahead only when the image module (OpenImageIO, for EXR,
     * TIFF, JPEG...) will load on another thread while the first frame is
     * traced: dlopen holds the loader lock that thread creation also takes.
     * Otherwise the pool starts with the first parallel loop, whose first
     * thread gets on with the work while the others start (an empty region
     * here had the main thread wait 5-12 ms for them in this VM). */
    int trc = cli_check_threads(TOOL);
    if (trc >= 0) return trc;
    if (rtp_image_needs_module(output)) {
        cli_on_sigabrt(TOOL, "the image library (OpenImageIO)");
        cli_start_threads();
    }

    rtp_error err = {0};
    rtp_pack *p;
    if (!compiled) {
        /* A source file: parse, classify and build in this process (what
         * the .rtpack saves), through a temporary file that is unlinked as
         * soon as it is mapped. */
        rtp_scene sc;
        rtp_scene_init(&sc);
        rtp_import_options io;
        memset(&io, 0, sizeof io);
        io.scene_index = -1;
        io.layers = layer_io.layers;
        io.layer_count = layer_io.layer_count;
        char tmp[4096];
        const char *dir = getenv("TMPDIR");
        snprintf(tmp, sizeof tmp, "%s/rtplay-%ld.rtpack", dir && *dir ? dir : "/tmp", (long)getpid());
        rtp_compile_options co;
        memset(&co, 0, sizeof co);
        co.tolerance = 0;
        co.threads = threads;
        rtp_status st = rtp_import_files(&path, 1, &io, &sc, &err);
        /* The importer's warnings, as rtpack compile prints them. */
        for (uint32_t i = 0; i < sc.warning_count; i++) fprintf(stderr, "%s: warning: %s\n", TOOL, sc.warnings[i]);
        const uint32_t import_warnings = sc.warning_count;
        if (!st) st = rtp_compile(&sc, &co, tmp, NULL, &err);
        for (uint32_t i = import_warnings; i < sc.warning_count; i++)
            fprintf(stderr, "%s: warning: %s\n", TOOL, sc.warnings[i]);
        rtp_scene_free(&sc);
        if (!st) st = rtp_pack_open(tmp, &p, &err);
        remove(tmp);
        if (st) return cli_report(TOOL, &err);
    } else if (rtp_pack_open(path, &p, &err))
        return cli_report(TOOL, &err);
    cli_on_sigbus(TOOL, path);
    const rtp_meta *m = rtp_pack_meta(p);

    uint32_t first = 0, last = m->frame_count - 1;
    if (strcmp(frames_arg, "all") != 0) {
        /* N or A-B, digits only ("1e3" is not frame 1). */
        uint32_t a = 0, b = 0;
        char head[32];
        const char *dash = strchr(frames_arg, '-');
        int ok = 0;
        if (!dash) ok = cli_parse_u32(frames_arg, &a), b = a;
        else if ((size_t)(dash - frames_arg) < sizeof head) {
            memcpy(head, frames_arg, (size_t)(dash - frames_arg));
            head[dash - frames_arg] = 0;
            ok = cli_parse_u32(head, &a) && cli_parse_u32(dash + 1, &b);
        }
        if (!ok) {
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
                /* One line: the names the file knows. */
                fprintf(stderr, "%s: error: %s: no camera named '%s'; ", TOOL, path, camera);
                const uint32_t nc = rtp_pack_camera_count(p);
                if (!nc) fprintf(stderr, "the file has no cameras (use auto or ex,ey,ez,tx,ty,tz,ux,uy,uz,fov)\n");
                for (uint32_t i = 0; i < nc; i++) {
                    float tmp[10];
                    fprintf(stderr, "%s'%s'%s", i ? ", " : "its cameras: ", rtp_pack_camera(p, i, 0, tmp),
                            i + 1 == nc ? "\n" : "");
                }
                rtp_pack_close(p);
                return 1;
            }
        }
    } else {
        if (!camera && rtp_pack_camera_count(p) > 0) cam_index = 0;
        rtp_view_auto(m->bounds, (float)width / height, &view);
    }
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
        io.layers = layer_io.layers;
        io.layer_count = layer_io.layer_count;
        char anim[256];
        cli_recorded_import_options(rtp_pack_string(p, m->options_string), &io, anim, sizeof anim);
        /* Sampled exactly as compile did: the recorded --fps/--frames (or
         * their defaults), never frames forced to the file's count, which
         * would stretch the step to duration / (frames - 1). A source that
         * does not come out with the file's frame count and step is not
         * this file's source: refused rather than measured. */
        rtp_status st = rtp_import_files((const char *const *)argv + optind + 1, (uint32_t)(argc - optind - 1), &io,
                                         &src, &err);
        if (!st) {
            rtp_scene_flat_counts(&src, &src_nv, NULL);
            if (src.frame_count != m->frame_count || src_nv != m->vertex_count)
                st = rtp_fail(&err, RTP_ERR_USAGE, "--reference: source has %u frames x %u vertices, %s has %u x %u",
                              src.frame_count, src_nv, path, m->frame_count, m->vertex_count);
            else if (m->frame_count > 1 &&
                     !(fabs(src.seconds_per_frame - m->seconds_per_frame) <= 1e-9 * fabs(m->seconds_per_frame)))
                st = rtp_fail(&err, RTP_ERR_USAGE,
                              "--reference: source sampled every %.9g s, %s every %.9g s (META seconds_per_frame)",
                              src.seconds_per_frame, path, m->seconds_per_frame);
        }
        if (st) {
            rtp_scene_free(&src);
            rtp_pack_close(p);
            return cli_report(TOOL, &err);
        }
    }

    /* The camera's name, for --json and --stats. */
    char cam_name[300];
    if (cam_index >= 0) {
        float tmp[10];
        snprintf(cam_name, sizeof cam_name, "%s", rtp_pack_camera(p, (uint32_t)cam_index, 0, tmp));
    } else
        snprintf(cam_name, sizeof cam_name, "%s", camera && strchr(camera, ',') ? "explicit" : "auto");

    rtp_player_options po;
    memset(&po, 0, sizeof po);
    po.output = output;
    po.output_plain = output_plain;
    po.first = first;
    po.last = last;
    po.width = width;
    po.height = height;
    po.view = view;
    po.camera = cam_index;
    po.render.shade = shade;
    po.render.packet = packet;
    po.accel = accel;
    po.wide = wide;
    po.use_keyframes = use_keyframes;
    po.policy = policy;
    po.threads = threads;
    po.want_cost = stats || json;
    po.cost_vs_fresh = cost_vs_fresh;
    po.reference = reference ? &src : NULL;
    po.since_start_ms = cli_since_start_ms;

    report_ctx rc = {json, stats, reference, packet, isatty(2) && !json && !stats, first, last, {0}};
    if (json) {
        cj_begin(&rc.j, stdout);
        cj_obj(&rc.j, NULL);
        cj_str(&rc.j, "file", path);
        cj_str(&rc.j, "camera", cam_name);
        cj_arr(&rc.j, "per_frame");
    }
    if (stats) fprintf(stderr, "%s: camera %s\n", TOOL, cam_name);
    rtp_player_summary sum;
    rtp_status st = rtp_player_run(p, &po, report_frame, &rc, &sum, &err);
    int code = st ? cli_report(TOOL, &err) : 0;
    if (rc.progress) fprintf(stderr, "\n");
    const uint32_t done = sum.frames ? sum.frames : 1;
    if (json) {
        cj_end_arr(&rc.j);
        cj_obj(&rc.j, "summary");
        cj_int(&rc.j, "frames", st ? 0 : sum.frames);
        cj_str(&rc.j, "camera", cam_name);
        cj_str(&rc.j, "traversal", sum.tracer ? sum.tracer : "none");
        cj_num(&rc.j, "ready_ms", sum.ready_ms);
        cj_num(&rc.j, "first_frame_ms", sum.first_frame_ms);
        cj_num(&rc.j, "load_ms", sum.load_ms);
        cj_num(&rc.j, "decode_ms", sum.decode_ms / done);
        cj_num(&rc.j, "refit_ms", sum.refit_ms / done);
        cj_num(&rc.j, "trace_ms", sum.trace_ms / done);
        cj_num(&rc.j, "write_ms", sum.write_ms / done);
        cj_num(&rc.j, "mrays_per_s", sum.trace_ms > 0 ? sum.rays / (sum.trace_ms * 1e3) : 0);
        cj_num(&rc.j, "max_sah_cost_ratio", sum.max_cost_ratio);
        cj_int(&rc.j, "rebuilds", sum.rebuilds);
        if (reference) {
            cj_num(&rc.j, "psnr_db_mean", sum.sum_psnr / done);
            cj_num(&rc.j, "psnr_db_min", sum.worst_psnr);
            cj_num(&rc.j, "max_abs_diff", sum.worst_abs);
        }
        cj_int(&rc.j, "peak_rss_bytes", (long long)cli_peak_rss_bytes());
        cj_int(&rc.j, "file_bytes", (long long)rtp_pack_file_size(p));
        cj_end_obj(&rc.j);
        cj_end_obj(&rc.j);
        cj_finish(&rc.j);
    }
    if (reference && !json && !st)
        fprintf(stderr, "%s: reference: PSNR min %.2f dB, mean %.2f dB, max abs pixel difference %.4f over %u frames\n",
                TOOL, sum.worst_psnr, sum.sum_psnr / done, sum.worst_abs, done);
    rtp_scene_free(&src);
    rtp_pack_close(p);
    return code;
}
