/* rtpack - compile mesh sequences into .rtpack files; inspect, verify and
 * extract them.
 *
 * Exit codes: 0 success, 1 usage, 2 I/O, 3 invalid input, 4 runtime error,
 * 5 unsupported feature. */
#include "cli_util.h"
#include "rtp_compile.h"
#include "rtp_import.h"
#include "rtp_samples.h"
#include "rtp_skd.h"
#include "rtpack.h"

#include <getopt.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

static const char *TOOL = "rtpack";

static void print_help(void)
{
    printf("rtpack %s - compile animated meshes for fast ray tracing\n\n"
           "Usage:\n"
           "  rtpack compile INPUT... -o OUT.rtpack [options]\n"
           "  rtpack info FILE.rtpack [--json]\n"
           "  rtpack verify FILE.rtpack [--source INPUT... [--layer INPUTS]...]\n"
           "  rtpack extract FILE.rtpack|SOURCE... [--layer INPUTS]... --frame N -o MESH.obj\n"
           "  rtpack sample NAME -o DIR [--frames N]      (NAME: cloth, twist, rigid, hard, skinned, terrain, grid1m)\n\n"
           "Inputs: an OBJ frame sequence (a printf pattern such as frames/f_%%04d.obj, a glob,\n"
           "or a list of files), PLY, BASE.obj|ply + CACHE.pc2|mdd, glTF (.gltf/.glb), Draco .drc,\n"
           "BART .aff, Quake II .md2.\n\n"
           "compile options:\n"
           "  -o, --output FILE       output .rtpack (written to a temporary file, then renamed)\n"
           "  --tolerance T           max vertex error: absolute, 'N%%' or 'Nrel' of the bounding\n"
           "                          diagonal; 0 = lossless (default 1e-4rel)\n"
           "  --builder sah|lbvh      hierarchy builder (default sah)\n"
           "  --accel bvh[,skd]       hierarchies to store (default bvh)\n"
           "  --gop G                 an intra frame at least every G stored frames: seeking\n"
           "                          decodes at most G blocks (default 32)\n"
           "  --rebuild-threshold K   store a rebuilt hierarchy wherever the refitted SAH cost\n"
           "                          would exceed K x a fresh build's; 'never' (default 1.25)\n"
           "  --encoding auto|quantized|lossless|raw   per-frame vertex data (default auto:\n"
           "                          quantized, lossless at --tolerance 0)\n"
           "  --no-zstd               never wrap frame blocks in zstd\n"
           "  --normals recompute|store   store the source's vertex normals (octahedral, 4 bytes\n"
           "                          per vertex: once, plus per frame for deforming objects)\n"
           "                          instead of letting the player recompute them (default\n"
           "                          recompute)\n"
           "  --fps F                 sampling rate for animated sources (default 30)\n"
           "  --frames N              number of frames to sample\n"
           "  --animation NAME|INDEX  glTF animation / MD2 frame group\n"
           "  --scene N               glTF scene (default: the file's default scene)\n"
           "  --allow-outside-uris    follow glTF buffer URIs that lead outside the glTF's folder\n"
           "                          (refused by default, as browsers do; absolute URIs never)\n"
           "  --layer INPUTS          one more layer of the scene (repeatable): its own input, or\n"
           "                          several joined with ':' (BASE.obj:CACHE.pc2); the INPUTs are\n"
           "                          the first layer. A single-frame layer holds for every frame;\n"
           "                          animated layers need the same frame count and rate\n"
           "  --threads T             worker threads (default: all cores)\n"
           "  --json                  machine-readable statistics on stdout (no progress line)\n"
           "  -q, --quiet             no warnings, summary or progress line on stderr\n\n"
           "On a terminal, compile shows its progress on stderr in one line that it rewrites\n"
           "(stage, done of total, rate, time left) and erases at the end.\n\n"
           "Exit codes: 0 ok, 1 usage, 2 I/O, 3 invalid input, 4 runtime error, 5 unsupported.\n",
           RTPACK_VERSION_STRING);
}

enum { OPT_TOL = 256, OPT_BUILDER, OPT_ACCEL, OPT_FPS, OPT_FRAMES, OPT_ANIM, OPT_SCENE, OPT_THREADS, OPT_JSON,
       OPT_FRAME, OPT_SOURCE, OPT_GOP, OPT_REBUILD, OPT_ENCODING, OPT_NO_ZSTD, OPT_NORMALS, OPT_ALLOW_OUTSIDE, OPT_LAYER };

static const struct option long_opts[] = {
    {"output", required_argument, 0, 'o'},   {"tolerance", required_argument, 0, OPT_TOL},
    {"builder", required_argument, 0, OPT_BUILDER}, {"accel", required_argument, 0, OPT_ACCEL},
    {"fps", required_argument, 0, OPT_FPS},  {"frames", required_argument, 0, OPT_FRAMES},
    {"animation", required_argument, 0, OPT_ANIM}, {"scene", required_argument, 0, OPT_SCENE},
    {"threads", required_argument, 0, OPT_THREADS}, {"json", no_argument, 0, OPT_JSON},
    {"frame", required_argument, 0, OPT_FRAME}, {"source", no_argument, 0, OPT_SOURCE},
    {"gop", required_argument, 0, OPT_GOP},  {"rebuild-threshold", required_argument, 0, OPT_REBUILD},
    {"encoding", required_argument, 0, OPT_ENCODING}, {"no-zstd", no_argument, 0, OPT_NO_ZSTD},
    {"normals", required_argument, 0, OPT_NORMALS}, {"allow-outside-uris", no_argument, 0, OPT_ALLOW_OUTSIDE},
    {"layer", required_argument, 0, OPT_LAYER},
    {"quiet", no_argument, 0, 'q'},          {"help", no_argument, 0, 'h'},
    {"version", no_argument, 0, 'V'},        {0, 0, 0, 0}};

typedef struct args {
    const char *output;
    rtp_compile_options co; /* what compile takes, parsed into place */
    rtp_import_options imp;
    int threads;
    int json, quiet, source;
    int have_frame;
    uint32_t frame;
    char **inputs;
    int input_count;
    const char *layers[CLI_MAX_LAYERS];
    char options[2048];
} args;

static int parse_args(int argc, char **argv, args *a)
{
    memset(a, 0, sizeof *a);
    a->co.tolerance = -1; /* the default bound (RTP_DEFAULT_TOLERANCE_REL) */
    a->imp.scene_index = -1;
    /* Provenance: the options exactly as given, minus the output path (which
     * would make identical compiles to different paths differ), the inputs,
     * and what cannot change the result (--threads, --json, --quiet), so a
     * file is byte-identical whatever the thread count. */
    for (int i = 2; i < argc; i++) {
        const char *o = argv[i];
        if (o[0] != '-') continue;
        int takes_value = 0;
        for (const struct option *lo = long_opts; lo->name; lo++)
            if (o[1] == '-' && strcmp(o + 2, lo->name) == 0) takes_value = lo->has_arg == required_argument;
        if (strcmp(o, "-o") == 0 || strcmp(o, "--output") == 0) {
            i++;
            continue;
        }
        if (strncmp(o, "--output=", 9) == 0 || strncmp(o, "--threads=", 10) == 0) continue;
        if (strcmp(o, "--threads") == 0) {
            i++;
            continue;
        }
        if (strcmp(o, "--json") == 0 || strcmp(o, "--quiet") == 0 || strcmp(o, "-q") == 0) continue;
        size_t len = strlen(a->options);
        snprintf(a->options + len, sizeof a->options - len, "%s%s", len ? " " : "", o);
        if (takes_value && i + 1 < argc) {
            len = strlen(a->options);
            snprintf(a->options + len, sizeof a->options - len, " %s", argv[++i]);
        }
    }
    optind = 2;
    int c;
    while ((c = getopt_long(argc, argv, "o:qhV", long_opts, NULL)) != -1) {
        switch (c) {
        case 'o':
            if (!*optarg) return cli_usage_error(TOOL, "-o: empty output path");
            a->output = optarg;
            break;
        case OPT_TOL: {
            rtp_error e = {0};
            if (cli_parse_tolerance(optarg, &a->co.tolerance, &a->co.tolerance_relative, &e))
                return cli_usage_error(TOOL, "%s", e.message);
            break;
        }
        case OPT_BUILDER:
            if (strcmp(optarg, "sah") == 0) a->co.builder = RTP_BUILDER_SAH;
            else if (strcmp(optarg, "lbvh") == 0) a->co.builder = RTP_BUILDER_LBVH;
            else return cli_usage_error(TOOL, "--builder: '%s' is not sah or lbvh", optarg);
            break;
        case OPT_ACCEL: {
            char buf[256];
            snprintf(buf, sizeof buf, "%s", optarg);
            a->co.accel = 0;
            for (char *tok = strtok(buf, ","); tok; tok = strtok(NULL, ",")) {
                if (strcmp(tok, "bvh") == 0) a->co.accel |= RTP_ACCEL_BVH;
                else if (strcmp(tok, "skd") == 0) a->co.accel |= RTP_ACCEL_SKD;
                else return cli_usage_error(TOOL, "--accel: '%s' is not bvh or skd", tok);
            }
            break;
        }
        case OPT_FPS:
            if (!cli_parse_double(optarg, &a->imp.fps) || !(a->imp.fps > 0))
                return cli_usage_error(TOOL, "--fps: '%s' is not a positive number", optarg);
            break;
        case OPT_FRAMES:
            if (!cli_parse_u32(optarg, &a->imp.frames) || a->imp.frames == 0)
                return cli_usage_error(TOOL, "--frames: '%s' is not a positive integer", optarg);
            break;
        case OPT_ANIM: a->imp.animation = optarg; break;
        case OPT_SCENE: {
            uint32_t v;
            if (!cli_parse_u32(optarg, &v)) return cli_usage_error(TOOL, "--scene: '%s' is not an index", optarg);
            a->imp.scene_index = (int)v;
            break;
        }
        case OPT_THREADS: {
            uint32_t v;
            if (!cli_parse_u32(optarg, &v) || v > 4096)
                return cli_usage_error(TOOL, "--threads: '%s' is not a thread count", optarg);
            a->threads = (int)v;
            break;
        }
        case OPT_JSON: a->json = 1; break;
        case OPT_FRAME:
            if (!cli_parse_u32(optarg, &a->frame)) return cli_usage_error(TOOL, "--frame: '%s' is not a frame number", optarg);
            a->have_frame = 1;
            break;
        case OPT_SOURCE: a->source = 1; break;
        case OPT_GOP:
            if (!cli_parse_u32(optarg, &a->co.frames.gop) || a->co.frames.gop == 0)
                return cli_usage_error(TOOL, "--gop: '%s' is not a positive integer", optarg);
            break;
        case OPT_REBUILD:
            if (strcmp(optarg, "never") == 0 || strcmp(optarg, "off") == 0) a->co.rebuild_threshold = RTP_REBUILD_THRESHOLD_NEVER;
            else if (!cli_parse_double(optarg, &a->co.rebuild_threshold) || !(a->co.rebuild_threshold >= 1))
                return cli_usage_error(TOOL, "--rebuild-threshold: '%s' is not a number >= 1 or 'never'", optarg);
            break;
        case OPT_ENCODING:
            if (strcmp(optarg, "auto") == 0) a->co.frames.mode = RTP_FRAMES_AUTO;
            else if (strcmp(optarg, "quantized") == 0) a->co.frames.mode = RTP_FRAMES_QUANTIZED;
            else if (strcmp(optarg, "lossless") == 0) a->co.frames.mode = RTP_FRAMES_LOSSLESS;
            else if (strcmp(optarg, "raw") == 0) a->co.frames.mode = RTP_FRAMES_RAW;
            else return cli_usage_error(TOOL, "--encoding: '%s' is not auto, quantized, lossless or raw", optarg);
            break;
        case OPT_NO_ZSTD: a->co.frames.no_zstd = 1; break;
        case OPT_NORMALS:
            if (strcmp(optarg, "store") == 0) a->co.frames.store_normals = 1;
            else if (strcmp(optarg, "recompute") == 0) a->co.frames.store_normals = 0;
            else return cli_usage_error(TOOL, "--normals: '%s' is not recompute or store", optarg);
            break;
        case OPT_ALLOW_OUTSIDE: a->imp.allow_outside_uris = 1; break;
        case OPT_LAYER: {
            const int rc = cli_add_layer(TOOL, &a->imp, a->layers, optarg);
            if (rc >= 0) return rc;
            break;
        }
        case 'q': a->quiet = 1; break;
        default: return cli_usage_error(TOOL, "unknown option");
        }
    }
    a->inputs = argv + optind;
    a->input_count = argc - optind;
    return -1;
}

/* Refuses (usage error, exit 1) an output that is the same file (st_dev and
 * st_ino, so links and other spellings count) as one of the inputs,
 * patterns and globs expanded: the rename into place would replace it.
 * Returns the exit code, or -1 when the output is none of them. */
static int refuse_output_is_input(const char *tool, const char *output, const char *const *inputs, uint32_t n)
{
    struct stat so;
    if (stat(output, &so) != 0) return -1; /* a new file cannot be an input */
    for (uint32_t i = 0; i < n; i++) {
        char **paths = NULL;
        uint32_t count = 0;
        rtp_error err = {0};
        if (rtp_expand_inputs(inputs[i], &paths, &count, &err) != RTP_OK) continue; /* the reader reports it */
        int same = 0;
        const char *which = inputs[i];
        for (uint32_t k = 0; k < count && !same; k++) {
            struct stat si;
            if (stat(paths[k], &si) == 0 && si.st_dev == so.st_dev && si.st_ino == so.st_ino) {
                same = 1;
                if (count > 1) which = paths[k];
            }
        }
        int code = 0;
        if (same) code = cli_usage_error(tool, "-o %s: is the input %s (it would be replaced)", output, which);
        rtp_free_paths(paths, count);
        if (same) return code;
    }
    return -1;
}

/* refuse_output_is_input over the inputs from the first-th on and every
 * --layer's inputs. */
static int refuse_output_is_source(const args *a, int first)
{
    int rc = refuse_output_is_input(TOOL, a->output, (const char *const *)a->inputs + first,
                                    (uint32_t)(a->input_count - first));
    for (uint32_t i = 0; i < a->imp.layer_count && rc < 0; i++) {
        char *buf = NULL;
        const char **parts = NULL;
        uint32_t n = 0;
        rtp_error err = {0};
        /* an empty part is reported by the import, as any bad input */
        if (rtp_split_layer(a->layers[i], &buf, &parts, &n, &err) == RTP_OK)
            rc = refuse_output_is_input(TOOL, a->output, parts, n);
        free(parts);
        free(buf);
    }
    return rc;
}

/* Prints the scene's warnings from the first-th on. */
static void print_warnings(const rtp_scene *s, uint32_t first, int quiet)
{
    if (quiet) return;
    for (uint32_t i = first; i < s->warning_count; i++) fprintf(stderr, "%s: warning: %s\n", TOOL, s->warnings[i]);
}

static int cmd_compile(args *a)
{
    if (a->input_count < 1 && !a->imp.layer_count) return cli_usage_error(TOOL, "compile: no input files");
    if (!a->output) return cli_usage_error(TOOL, "compile: -o OUT.rtpack is required");
    int rc = refuse_output_is_source(a, 0);
    if (rc >= 0) return rc;
    rtp_error err = {0};
    rtp_compile_options co = a->co;
    co.threads = a->threads;
    co.options_string = a->options;
    /* The progress line: a terminal only, and never beside --json or
     * --quiet. It is erased before anything else reaches stderr. */
    cli_progress prog;
    cli_progress_init(&prog, TOOL, isatty(STDERR_FILENO) && !a->json && !a->quiet);
    a->imp.progress = (rtp_progress_cb){cli_progress_fn, &prog};
    co.progress = a->imp.progress;
    double t0 = cli_now_ms();
    rtp_scene scene;
    rtp_scene_init(&scene);
    rtp_status st = rtp_import_files((const char *const *)a->inputs, (uint32_t)a->input_count, &a->imp, &scene, &err);
    double t_import = cli_now_ms() - t0;
    if (scene.warning_count) cli_progress_clear(&prog);
    print_warnings(&scene, 0, a->quiet);
    const uint32_t import_warnings = scene.warning_count;
    rtp_compile_stats cs;
    memset(&cs, 0, sizeof cs);
    if (!st) st = rtp_compile(&scene, &co, a->output, &cs, &err);
    cli_progress_clear(&prog);
    print_warnings(&scene, import_warnings, a->quiet);
    double t_total = cli_now_ms() - t0;
    rtp_scene_free(&scene);
    if (st) return cli_report(TOOL, &err);
    if (a->json) {
        cli_json j;
        cj_begin(&j, stdout);
        cj_obj(&j, NULL);
        cj_str(&j, "output", a->output);
        cj_int(&j, "objects", cs.objects);
        cj_int(&j, "frames", cs.frames);
        cj_int(&j, "vertices", cs.vertices);
        cj_int(&j, "triangles", cs.triangles);
        cj_obj(&j, "classes");
        for (int c = RTP_CLASS_STATIC; c <= RTP_CLASS_TOPOLOGY; c++) cj_int(&j, rtp_class_name((rtp_class)c), cs.class_count[c]);
        cj_end_obj(&j);
        cj_num(&j, "tolerance", cs.tolerance);
        cj_num(&j, "grid_tolerance", cs.grid_tolerance);
        cj_num(&j, "max_error", cs.max_error);
        cj_int(&j, "file_bytes", (long long)cs.file_bytes);
        cj_num(&j, "bytes_per_vertex_frame", cs.bytes_per_vertex_frame);
        cj_str(&j, "frame_encoding", rtp_frame_encoding_name(cs.frame_encoding));
        cj_int(&j, "deforming_vertices", cs.deforming_vertices);
        cj_int(&j, "frame_data_bytes", (long long)cs.frame_data_bytes);
        cj_num(&j, "frame_bytes_per_vertex_frame", cs.frame_bytes_per_vertex_frame);
        cj_obj(&j, "frame_types");
        cj_int(&j, "intra", cs.intra_frames);
        cj_int(&j, "delta", cs.delta_frames);
        cj_int(&j, "repeat", cs.repeat_frames);
        cj_int(&j, "zstd", cs.zstd_frames);
        cj_int(&j, "row_predicted", cs.row_frames);
        cj_end_obj(&j);
        cj_num(&j, "encode_ms", cs.encode_ms);
        cj_num(&j, "keyframe_ms", cs.keyframe_ms);
        if (isfinite(cs.rebuild_threshold)) cj_num(&j, "rebuild_threshold", cs.rebuild_threshold);
        else cj_str(&j, "rebuild_threshold", "never");
        cj_num(&j, "import_ms", t_import);
        cj_num(&j, "total_ms", t_total);
        cj_arr(&j, "hierarchies");
        for (int k = RTP_HIER_BVH2; k <= RTP_HIER_SKD; k++) {
            if (!cs.node_count[k]) continue;
            cj_obj(&j, NULL);
            cj_str(&j, "kind", k == RTP_HIER_BVH2 ? "bvh" : "skd");
            cj_int(&j, "nodes", cs.node_count[k]);
            cj_num(&j, "build_ms", cs.build_ms[k]);
            cj_num(&j, "sah_cost", cs.sah_cost[k]);
            cj_int(&j, "keyframes", cs.keyframes[k]);
            cj_num(&j, "worst_ratio", cs.worst_ratio[k]);
            cj_end_obj(&j);
        }
        cj_end_arr(&j);
        cj_num(&j, "build_ms", cs.build_ms[RTP_HIER_BVH2] + cs.build_ms[RTP_HIER_SKD]);
        cj_num(&j, "sah_cost", cs.sah_cost[RTP_HIER_BVH2]);
        cj_end_obj(&j);
        cj_finish(&j);
    } else if (!a->quiet) {
        fprintf(stderr, "%s: %s: %u objects (%u static, %u rigid, %u deforming, %u topology-changing), %u frames, "
                        "%u triangles, %llu bytes (%.3g bytes/vertex/frame, %s frames), max error %.3g (tolerance %.3g), "
                        "%u BVH keyframes, %.0f ms\n",
                TOOL, a->output, cs.objects, cs.class_count[1], cs.class_count[2], cs.class_count[3], cs.class_count[4],
                cs.frames, cs.triangles, (unsigned long long)cs.file_bytes, cs.bytes_per_vertex_frame,
                rtp_frame_encoding_name(cs.frame_encoding), cs.max_error, cs.tolerance, cs.keyframes[RTP_HIER_BVH2],
                t_total);
    }
    return 0;
}

/* Frame-table and hierarchy summary shared by info's text and JSON forms. */
typedef struct pack_summary {
    uint32_t intra, delta, repeat, zstd, rows;
    uint32_t class_count[5];
    uint32_t keyframes[3];
    double worst_ratio[3];
    uint64_t frame_bytes;
    double frame_bpvf;   /* FRAME_DATA bytes / (deforming vertices x frames) */
} pack_summary;

static void summarise(const rtp_pack *p, pack_summary *ps)
{
    const rtp_meta *m = rtp_pack_meta(p);
    memset(ps, 0, sizeof *ps);
    for (uint32_t f = 0; f < m->frame_count; f++) {
        const rtp_frame_rec *fr = rtp_pack_frame(p, f);
        ps->intra += fr->type == RTP_FRAME_INTRA;
        ps->delta += fr->type == RTP_FRAME_DELTA;
        ps->repeat += fr->type == RTP_FRAME_REPEAT;
        ps->zstd += (fr->flags & RTP_FRAME_ZSTD) != 0;
        ps->rows += (fr->flags & RTP_FRAME_ROWS) != 0;
    }
    for (uint32_t i = 0; i < m->object_count; i++) ps->class_count[rtp_pack_objects(p)[i].cls]++;
    for (uint32_t i = 0; i < rtp_pack_hierarchy_count(p); i++) {
        const rtp_hierarchy_rec *r = rtp_pack_hierarchy(p, i).rec;
        ps->keyframes[r->kind]++;
        if (r->worst_ratio > ps->worst_ratio[r->kind]) ps->worst_ratio[r->kind] = r->worst_ratio;
    }
    ps->frame_bytes = rtp_pack_frame_data_size(p);
    if (m->deforming_vertex_count)
        ps->frame_bpvf = (double)ps->frame_bytes / ((double)m->deforming_vertex_count * m->frame_count);
}

static const char *kind_name(uint32_t k) { return k == RTP_HIER_BVH2 ? "bvh" : "skd"; }

/* Camera i at frame 0 (eye, target, up, vertical fov in degrees) and
 * whether any later frame differs from it. */
static const char *camera_summary(const rtp_pack *p, uint32_t i, float first[10], int *animated)
{
    const char *name = rtp_pack_camera(p, i, 0, first);
    *animated = 0;
    float cur[10];
    for (uint32_t f = 1; f < rtp_pack_meta(p)->frame_count && !*animated; f++) {
        rtp_pack_camera(p, i, f, cur);
        *animated = memcmp(cur, first, sizeof cur) != 0;
    }
    return name;
}

static int cmd_info(args *a)
{
    if (a->input_count != 1) return cli_usage_error(TOOL, "info: expected one .rtpack file");
    rtp_error err = {0};
    rtp_pack *p;
    if (rtp_pack_open(a->inputs[0], &p, &err)) return cli_report(TOOL, &err);
    const rtp_meta *m = rtp_pack_meta(p);
    const rtp_object_rec *objs = rtp_pack_objects(p);
    uint64_t fsize = rtp_pack_file_size(p);
    double bpt = m->triangle_count ? (double)fsize / m->triangle_count : 0;
    double bpvf = m->vertex_count ? (double)fsize / ((double)m->vertex_count * m->frame_count) : 0;
    pack_summary ps;
    summarise(p, &ps);
    if (a->json) {
        cli_json j;
        cj_begin(&j, stdout);
        cj_obj(&j, NULL);
        cj_str(&j, "file", a->inputs[0]);
        cj_int(&j, "file_bytes", (long long)fsize);
        cj_int(&j, "frames", m->frame_count);
        cj_num(&j, "seconds_per_frame", m->seconds_per_frame);
        cj_int(&j, "objects", m->object_count);
        cj_int(&j, "vertices", m->vertex_count);
        cj_int(&j, "triangles", m->triangle_count);
        cj_num(&j, "tolerance", m->tolerance);
        cj_num(&j, "max_error", m->max_error);
        cj_num(&j, "bytes_per_triangle", bpt);
        cj_num(&j, "bytes_per_vertex_frame", bpvf);
        cj_obj(&j, "classes");
        for (int c = RTP_CLASS_STATIC; c <= RTP_CLASS_TOPOLOGY; c++) cj_int(&j, rtp_class_name((rtp_class)c), ps.class_count[c]);
        cj_end_obj(&j);
        cj_obj(&j, "frame_data");
        cj_str(&j, "encoding", rtp_frame_encoding_name(m->frame_encoding));
        cj_int(&j, "deforming_vertices", m->deforming_vertex_count);
        cj_int(&j, "bytes", (long long)ps.frame_bytes);
        cj_num(&j, "bytes_per_vertex_frame", ps.frame_bpvf);
        cj_int(&j, "gop", m->gop);
        cj_num(&j, "grid_step", m->grid_step);
        cj_int(&j, "intra", ps.intra);
        cj_int(&j, "delta", ps.delta);
        cj_int(&j, "repeat", ps.repeat);
        cj_int(&j, "zstd", ps.zstd);
        cj_int(&j, "row_predicted", ps.rows);
        cj_end_obj(&j);
        cj_num(&j, "rebuild_threshold", m->rebuild_threshold);
        cj_str(&j, "source", rtp_pack_string(p, m->source_string));
        cj_str(&j, "options", rtp_pack_string(p, m->options_string));
        cj_str(&j, "tool", rtp_pack_string(p, m->tool_string));
        cj_arr(&j, "sections");
        for (uint32_t i = 0; i < rtp_pack_section_count(p); i++) {
            const rtp_section *s = rtp_pack_section(p, i);
            cj_obj(&j, NULL);
            cj_str(&j, "type", rtp_section_name(s->type));
            cj_int(&j, "offset", (long long)s->offset);
            cj_int(&j, "bytes", (long long)s->size);
            cj_end_obj(&j);
        }
        cj_end_arr(&j);
        cj_arr(&j, "objects");
        for (uint32_t i = 0; i < m->object_count; i++) {
            cj_obj(&j, NULL);
            cj_str(&j, "name", rtp_pack_string(p, objs[i].name_string));
            cj_str(&j, "class", rtp_class_name((rtp_class)objs[i].cls));
            cj_int(&j, "vertices", objs[i].vertex_count);
            cj_int(&j, "triangles", objs[i].triangle_count);
            cj_num(&j, "fit_error", objs[i].fit_error);
            if (objs[i].row_length) cj_int(&j, "row_length", objs[i].row_length);
            cj_end_obj(&j);
        }
        cj_end_arr(&j);
        static const char *const vec_names[3] = {"eye", "target", "up"};
        cj_arr(&j, "cameras");
        for (uint32_t i = 0; i < rtp_pack_camera_count(p); i++) {
            float c[10];
            int animated;
            const char *name = camera_summary(p, i, c, &animated);
            cj_obj(&j, NULL);
            cj_str(&j, "name", name);
            cj_num(&j, "fov_deg", c[9]);
            for (int v = 0; v < 3; v++) {
                cj_arr(&j, vec_names[v]);
                for (int k = 0; k < 3; k++) cj_num(&j, NULL, c[v * 3 + k]);
                cj_end_arr(&j);
            }
            cj_bool(&j, "animated", animated);
            cj_end_obj(&j);
        }
        cj_end_arr(&j);
        cj_arr(&j, "hierarchies");
        for (uint32_t i = 0; i < rtp_pack_hierarchy_count(p); i++) {
            rtp_hierarchy_view h = rtp_pack_hierarchy(p, i);
            cj_obj(&j, NULL);
            cj_str(&j, "kind", kind_name(h.rec->kind));
            cj_int(&j, "start_frame", h.rec->start_frame);
            cj_int(&j, "end_frame", h.rec->end_frame);
            cj_int(&j, "nodes", h.rec->node_count);
            cj_num(&j, "sah_cost", h.rec->sah_cost);
            cj_num(&j, "worst_ratio", h.rec->worst_ratio);
            cj_int(&j, "worst_frame", h.rec->worst_frame);
            cj_end_obj(&j);
        }
        cj_end_arr(&j);
        cj_obj(&j, "keyframes");
        for (int k = RTP_HIER_BVH2; k <= RTP_HIER_SKD; k++) {
            if (!ps.keyframes[k]) continue;
            cj_obj(&j, kind_name((uint32_t)k));
            cj_int(&j, "count", ps.keyframes[k]);
            cj_num(&j, "worst_ratio", ps.worst_ratio[k]);
            cj_end_obj(&j);
        }
        cj_end_obj(&j);
        cj_end_obj(&j);
        cj_finish(&j);
    } else {
        printf("%s: rtpack format %d.%d, %llu bytes\n", a->inputs[0], RTP_VERSION_MAJOR, RTP_VERSION_MINOR,
               (unsigned long long)fsize);
        printf("  source:    %s\n  options:   %s\n  tool:      %s\n", rtp_pack_string(p, m->source_string),
               rtp_pack_string(p, m->options_string), rtp_pack_string(p, m->tool_string));
        printf("  frames:    %u at %.6g s\n  geometry:  %u objects, %u vertices, %u triangles\n", m->frame_count,
               m->seconds_per_frame, m->object_count, m->vertex_count, m->triangle_count);
        printf("  classes:   %u static, %u rigid, %u deforming, %u topology-changing\n", ps.class_count[1],
               ps.class_count[2], ps.class_count[3], ps.class_count[4]);
        printf("  error:     max %.3g, tolerance %.3g (per coordinate)\n", m->max_error, m->tolerance);
        printf("  density:   %.2f bytes/triangle, %.3f bytes/vertex/frame (whole file)\n", bpt, bpvf);
        printf("  frames:    %s, %u deforming vertices, %.3f bytes/vertex/frame, gop %u", rtp_frame_encoding_name(m->frame_encoding),
               m->deforming_vertex_count, ps.frame_bpvf, m->gop);
        if (m->frame_encoding == RTP_FRAME_QUANTIZED) printf(", grid step %.3g", m->grid_step);
        printf("\n             %u intra, %u delta (%u row-predicted), %u repeat (held pose), %u zstd\n", ps.intra,
               ps.delta, ps.rows, ps.repeat, ps.zstd);
        printf("  sections:\n");
        for (uint32_t i = 0; i < rtp_pack_section_count(p); i++) {
            const rtp_section *s = rtp_pack_section(p, i);
            printf("    %-16s %12llu bytes at %llu\n", rtp_section_name(s->type), (unsigned long long)s->size,
                   (unsigned long long)s->offset);
        }
        printf("  objects:\n");
        for (uint32_t i = 0; i < m->object_count; i++) {
            printf("    %-32s %-18s %8u vertices %8u triangles", rtp_pack_string(p, objs[i].name_string),
                   rtp_class_name((rtp_class)objs[i].cls), objs[i].vertex_count, objs[i].triangle_count);
            if (objs[i].row_length) printf("  rows of %u", objs[i].row_length);
            printf("\n");
        }
        if (!rtp_pack_camera_count(p)) printf("  cameras:   none\n");
        else printf("  cameras:\n");
        for (uint32_t i = 0; i < rtp_pack_camera_count(p); i++) {
            float c[10];
            int animated;
            const char *name = camera_summary(p, i, c, &animated);
            printf("    %-32s fov %.4g deg  eye (%.4g, %.4g, %.4g)  target (%.4g, %.4g, %.4g)%s\n", name, c[9], c[0],
                   c[1], c[2], c[3], c[4], c[5], animated ? "  (frame 0; animated)" : "");
        }
        printf("  hierarchies (keyframes, K = %.3g):\n", m->rebuild_threshold);
        for (uint32_t i = 0; i < rtp_pack_hierarchy_count(p); i++) {
            rtp_hierarchy_view h = rtp_pack_hierarchy(p, i);
            printf("    %-4s frames %u-%u %9u nodes  SAH cost %.3f  worst refit/fresh %.3f at frame %u\n",
                   kind_name(h.rec->kind), h.rec->start_frame, h.rec->end_frame - 1, h.rec->node_count,
                   h.rec->sah_cost, h.rec->worst_ratio, h.rec->worst_frame);
        }
        for (int k = RTP_HIER_BVH2; k <= RTP_HIER_SKD; k++)
            if (ps.keyframes[k])
                printf("  keyframes: %s %u, worst cost ratio left between them %.3f\n", kind_name((uint32_t)k),
                       ps.keyframes[k], ps.worst_ratio[k]);
    }
    rtp_pack_close(p);
    return 0;
}

/* Structure beyond what open checks: every frame decodes, and every
 * hierarchy's boxes contain its triangles at its start frame. */
static rtp_status verify_deep(rtp_pack *p, const char *path, rtp_error *err)
{
    const rtp_meta *m = rtp_pack_meta(p);
    rtp_error e = {0};
    float *pos = malloc((size_t)m->vertex_count * 12 + 16);
    rtp_frame_decoder *d = NULL;
    rtp_status st = pos ? rtp_frame_decoder_create(p, &d, &e) : rtp_fail(&e, RTP_ERR_NOMEM, "out of memory");
    if (st) st = rtp_fail(err, st, "%s: %s", path, e.message);
    for (uint32_t f = 0; f < m->frame_count && !st; f++) {
        /* Decoded geometry inside the frame's stored box: a hostile
         * record (a changed wrap_base moves a whole axis by multiples of
         * 256 grid steps) decodes without error, but not inside it. */
        if ((st = rtp_frame_decoder_decode_checked(d, f, pos, &e))) {
            st = rtp_fail(err, st, "%s: %s", path, e.message);
            break;
        }
        for (uint32_t i = 0; i < rtp_pack_hierarchy_count(p) && !st; i++) {
            rtp_hierarchy_view h = rtp_pack_hierarchy(p, i);
            if (h.rec->start_frame != f) continue;
            if (h.rec->kind == RTP_HIER_BVH2)
                st = rtp_bvh_validate(h.nodes, h.rec->node_count, pos, m->vertex_count, h.triangles,
                                      h.rec->triangle_count, &e);
            else
                st = rtp_skd_validate(h.nodes, h.rec->node_count, h.rec->bounds, h.rec->bounds + 3, pos,
                                      m->vertex_count, h.triangles, h.rec->triangle_count, &e);
            if (st) st = rtp_fail(err, st, "%s: hierarchy %u (frame %u): %s", path, i, f, e.message);
        }
        /* Stored normals: every block must decode (NORMALS is optional, but
         * a player that finds it uses it). */
        if (!st && rtp_pack_has_normals(p) && (st = rtp_pack_decode_normals(p, f, pos, &e)))
            st = rtp_fail(err, st, "%s: %s", path, e.message);
    }
    rtp_frame_decoder_free(d);
    free(pos);
    return st;
}

static int cmd_verify(args *a)
{
    if (a->input_count < 1) return cli_usage_error(TOOL, "verify: expected FILE.rtpack");
    rtp_error err = {0};
    rtp_pack *p;
    if (rtp_pack_open(a->inputs[0], &p, &err)) return cli_report(TOOL, &err);
    if (verify_deep(p, a->inputs[0], &err)) {
        rtp_pack_close(p);
        return cli_report(TOOL, &err);
    }
    const rtp_meta *m = rtp_pack_meta(p);
    int rc = 0;
    if (a->source || a->input_count > 1 || a->imp.layer_count) {
        if (a->input_count < 2 && !a->imp.layer_count) {
            rtp_pack_close(p);
            return cli_usage_error(TOOL, "verify: --source needs the source inputs after the file");
        }
        rtp_scene s;
        rtp_scene_init(&s);
        /* Sample the source as it was compiled (options recorded in META),
         * unless the command line says otherwise. */
        char anim[256];
        cli_recorded_import_options(rtp_pack_string(p, m->options_string), &a->imp, anim, sizeof anim);
        rtp_status st = rtp_import_files((const char *const *)a->inputs + 1, (uint32_t)a->input_count - 1, &a->imp, &s, &err);
        uint32_t nv = 0;
        if (!st) {
            rtp_scene_flat_counts(&s, &nv, NULL);
            if (nv != m->vertex_count || s.frame_count != m->frame_count)
                st = rtp_fail(&err, RTP_ERR_INVALID, "%s: source has %u vertices x %u frames, file has %u x %u",
                              a->inputs[0], nv, s.frame_count, m->vertex_count, m->frame_count);
        }
        float *ref = NULL, *dec = NULL;
        rtp_frame_decoder *d = NULL;
        if (!st) {
            ref = malloc((size_t)nv * 12 + 16);
            dec = malloc((size_t)nv * 12 + 16);
            st = ref && dec ? rtp_frame_decoder_create(p, &d, &err) : rtp_fail(&err, RTP_ERR_NOMEM, "out of memory");
        }
        /* The bound is per coordinate (FORMAT.md, META.max_error). */
        double worst = 0, sum_sq = 0;
        uint32_t worst_frame = 0, worst_vertex = 0;
        for (uint32_t f = 0; f < m->frame_count && !st; f++) {
            rtp_scene_flatten(&s, f, ref, NULL);
            if ((st = rtp_frame_decoder_decode(d, f, dec, &err))) break;
            for (size_t k = 0; k < (size_t)nv * 3; k++) {
                double e = fabs((double)ref[k] - dec[k]);
                sum_sq += e * e;
                if (!(e <= worst)) {
                    worst = e == e ? e : INFINITY;
                    worst_frame = f;
                    worst_vertex = (uint32_t)(k / 3);
                }
            }
        }
        rtp_frame_decoder_free(d);
        free(ref);
        free(dec);
        rtp_scene_free(&s);
        if (st) {
            rtp_pack_close(p);
            return cli_report(TOOL, &err);
        }
        double rms = nv ? sqrt(sum_sq / ((double)nv * 3 * m->frame_count)) : 0;
        if (a->json) {
            cli_json j;
            cj_begin(&j, stdout);
            cj_obj(&j, NULL);
            cj_str(&j, "file", a->inputs[0]);
            cj_int(&j, "frames", m->frame_count);
            cj_num(&j, "max_error", worst);
            cj_num(&j, "rms_error", rms);
            cj_int(&j, "worst_frame", worst_frame);
            cj_int(&j, "worst_vertex", worst_vertex);
            cj_num(&j, "tolerance", m->tolerance);
            cj_num(&j, "recorded_max_error", m->max_error);
            cj_str(&j, "result", worst <= m->tolerance && worst <= m->max_error ? "ok" : "bound broken");
            cj_end_obj(&j);
            cj_finish(&j);
        } else
            printf("%s: ok: structure, checksums, %u frames decoded; worst vertex error %.3g (vertex %u, frame %u), "
                   "RMS %.3g, bound %.3g, recorded max_error %.3g\n",
                   a->inputs[0], m->frame_count, worst, worst_vertex, worst_frame, rms, m->tolerance, m->max_error);
        if (!(worst <= m->tolerance)) {
            fprintf(stderr, "%s: error: %s: frame %u vertex %u: error %.3g exceeds the file's bound %.3g\n", TOOL,
                    a->inputs[0], worst_frame, worst_vertex, worst, m->tolerance);
            rc = 3;
        } else if (!(worst <= m->max_error)) {
            fprintf(stderr, "%s: error: %s: frame %u vertex %u: error %.3g exceeds the recorded max_error %.3g\n", TOOL,
                    a->inputs[0], worst_frame, worst_vertex, worst, m->max_error);
            rc = 3;
        }
    } else {
        printf("%s: ok: structure, checksums, %u frames decoded, %u hierarchies valid (%u sections)\n", a->inputs[0],
               m->frame_count, rtp_pack_hierarchy_count(p), rtp_pack_section_count(p));
    }
    rtp_pack_close(p);
    return rc;
}

static int ends_with(const char *s, const char *suf)
{
    size_t a = strlen(s), b = strlen(suf);
    return a >= b && strcmp(s + a - b, suf) == 0;
}

static int cmd_extract(args *a)
{
    if (a->input_count < 1 && !a->imp.layer_count)
        return cli_usage_error(TOOL, "extract: expected FILE.rtpack or source inputs");
    if (!a->output) return cli_usage_error(TOOL, "extract: -o MESH.obj is required");
    if (!a->have_frame) return cli_usage_error(TOOL, "extract: --frame N is required");
    int rc = refuse_output_is_source(a, 0);
    if (rc >= 0) return rc;
    rtp_error err = {0};
    rtp_scene s;
    rtp_scene_init(&s);
    rtp_status st;
    if (a->input_count == 1 && !a->imp.layer_count && ends_with(a->inputs[0], ".rtpack")) {
        /* Rebuild a one-frame scene from the decoded file: one object per
         * stored object, world-space positions of frame N. */
        rtp_pack *p;
        if (rtp_pack_open(a->inputs[0], &p, &err)) return cli_report(TOOL, &err);
        const rtp_meta *m = rtp_pack_meta(p);
        const uint32_t file_frames = m->frame_count;
        if (a->frame >= m->frame_count) {
            uint32_t nf = m->frame_count;
            rtp_pack_close(p);
            return cli_usage_error(TOOL, "extract: --frame %u out of range (file has %u frames)", a->frame, nf);
        }
        float *pos = malloc((size_t)m->vertex_count * 12 + 16);
        st = pos ? rtp_pack_decode_frame(p, a->frame, pos, &err) : rtp_fail(&err, RTP_ERR_NOMEM, "out of memory");
        rtp_hierarchy_view h = rtp_pack_hierarchy_count(p) ? rtp_pack_hierarchy(p, 0) : (rtp_hierarchy_view){0};
        const rtp_object_rec *objs = rtp_pack_objects(p);
        for (uint32_t i = 0; i < m->object_count && !st; i++) {
            const rtp_object_rec *o = &objs[i];
            if (o->cls == RTP_CLASS_TOPOLOGY) {
                uint32_t nv, nt;
                const float *tp;
                const uint32_t *tt;
                rtp_pack_topology_frame(p, o->slot, a->frame, &nv, &tp, &nt, &tt);
                rtp_object *d = rtp_scene_add_object(&s, rtp_pack_string(p, o->name_string));
                if (!d) { st = rtp_fail(&err, RTP_ERR_NOMEM, "out of memory"); break; }
                d->vertex_count = nv;
                d->triangle_count = nt;
                d->positions = malloc((size_t)nv * 12 + 1);
                d->indices = malloc((size_t)nt * 12 + 1);
                if (!d->positions || !d->indices) { st = rtp_fail(&err, RTP_ERR_NOMEM, "out of memory"); break; }
                memcpy(d->positions, tp, (size_t)nv * 12);
                memcpy(d->indices, tt, (size_t)nt * 12);
                continue;
            }
            rtp_object *d = rtp_scene_add_object(&s, rtp_pack_string(p, o->name_string));
            if (!d) { st = rtp_fail(&err, RTP_ERR_NOMEM, "out of memory"); break; }
            d->vertex_count = o->vertex_count;
            d->positions = malloc((size_t)o->vertex_count * 12 + 1);
            d->indices = malloc((size_t)o->triangle_count * 12 + 1);
            if (!d->positions || !d->indices) { st = rtp_fail(&err, RTP_ERR_NOMEM, "out of memory"); break; }
            memcpy(d->positions, pos + (size_t)o->first_vertex * 3, (size_t)o->vertex_count * 12);
            /* Triangles of this object from the leaf-ordered array. */
            uint32_t nt = 0;
            for (uint32_t t = 0; t < (h.rec ? h.rec->triangle_count : 0); t++) {
                const uint32_t *tv = h.triangles + (size_t)t * 3;
                if (tv[0] >= o->first_vertex && tv[0] - o->first_vertex < o->vertex_count && nt < o->triangle_count) {
                    for (int k = 0; k < 3; k++) d->indices[nt * 3 + k] = tv[k] - o->first_vertex;
                    nt++;
                }
            }
            d->triangle_count = nt;
        }
        free(pos);
        rtp_pack_close(p);
        if (!st) st = rtp_write_obj_frame_labelled(a->output, &s, 0, a->frame, file_frames, &err);
    } else {
        st = rtp_import_files((const char *const *)a->inputs, (uint32_t)a->input_count, &a->imp, &s, &err);
        print_warnings(&s, 0, a->quiet);
        if (!st && a->frame >= s.frame_count)
            st = rtp_fail(&err, RTP_ERR_USAGE, "extract: --frame %u out of range (source has %u frames)", a->frame, s.frame_count);
        if (!st) st = rtp_write_obj_frame(a->output, &s, a->frame, &err);
    }
    rtp_scene_free(&s);
    if (st) return cli_report(TOOL, &err);
    return 0;
}

static int cmd_sample(args *a)
{
    if (a->input_count != 1) return cli_usage_error(TOOL, "sample: expected one NAME (cloth, twist, rigid, hard, skinned, terrain, grid1m)");
    if (!a->output) return cli_usage_error(TOOL, "sample: -o DIR is required");
    rtp_error err = {0};
    char input[8192];
    if (rtp_sample_write(a->inputs[0], a->imp.frames, a->output, input, sizeof input, &err)) return cli_report(TOOL, &err);
    printf("%s\n", input);
    return 0;
}

int main(int argc, char **argv)
{
    if (argc < 2) return cli_usage_error(TOOL, "missing command (compile, info, verify, extract, sample)");
    const char *cmd = argv[1];
    if (strcmp(cmd, "--help") == 0 || strcmp(cmd, "-h") == 0 || strcmp(cmd, "help") == 0) {
        print_help();
        return 0;
    }
    if (strcmp(cmd, "--version") == 0 || strcmp(cmd, "-V") == 0) {
        printf("rtpack %s (format %d.%d)\n", RTPACK_VERSION_STRING, RTP_VERSION_MAJOR, RTP_VERSION_MINOR);
        return 0;
    }
    args a;
    int rc = parse_args(argc, argv, &a);
    if (rc >= 0) return rc;
    for (int i = 2; i < argc; i++)
        if (strcmp(argv[i], "--help") == 0) {
            print_help();
            return 0;
        }
    cli_set_threads(a.threads);
    /* .rtpack files and large sources are mapped (rtp_map_file): one that
     * another process truncates meanwhile is reported by name, not a crash. */
    if (a.input_count > 0) {
        char names[1024];
        size_t n = 0;
        names[0] = 0;
        for (int i = 0; i < a.input_count && n < sizeof names; i++)
            n += (size_t)snprintf(names + n, sizeof names - n, "%s%s", i ? " " : "", a.inputs[i]);
        cli_on_sigbus(TOOL, names);
    }
    if (strcmp(cmd, "info") != 0) {
        rc = cli_check_threads(TOOL);
        if (rc >= 0) return rc;
    }
    if (strcmp(cmd, "compile") == 0) return cmd_compile(&a);
    if (strcmp(cmd, "info") == 0) return cmd_info(&a);
    if (strcmp(cmd, "verify") == 0) return cmd_verify(&a);
    if (strcmp(cmd, "extract") == 0) return cmd_extract(&a);
    if (strcmp(cmd, "sample") == 0) return cmd_sample(&a);
    return cli_usage_error(TOOL, "unknown command '%s' (compile, info, verify, extract, sample)", cmd);
}
