/* import.c - choose a reader from the inputs' file extensions. */
#include "rtp_import.h"
#include "import_internal.h"
#include "rtp_jsmesh.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

static const char *ext_of(const char *path)
{
    const char *slash = strrchr(path, '/');
    const char *dot = strrchr(path, '.');
    return (dot && (!slash || dot > slash)) ? dot + 1 : "";
}

static int has_ext(const char *path, const char *ext) { return strcasecmp(ext_of(path), ext) == 0; }

static rtp_status set_source(rtp_scene *scene, const char *const *inputs, uint32_t n, rtp_error *err)
{
    size_t len = 1;
    for (uint32_t i = 0; i < n; i++) len += strlen(inputs[i]) + 1;
    char *s = malloc(len);
    if (!s) return rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
    s[0] = 0;
    for (uint32_t i = 0; i < n; i++) {
        if (i) strcat(s, " ");
        strcat(s, inputs[i]);
    }
    free(scene->source);
    scene->source = s;
    return RTP_OK;
}

static rtp_status import_single(const char *path, const rtp_import_options *opt, rtp_scene *scene, rtp_error *err)
{
    if (has_ext(path, "ply")) return rtp_import_ply(path, opt, scene, err);
    if (has_ext(path, "gltf") || has_ext(path, "glb")) return rtp_import_gltf(path, opt, scene, err);
    if (has_ext(path, "drc")) return rtp_import_drc(path, opt, scene, err);
    if (has_ext(path, "aff")) return rtp_import_aff(path, opt, scene, err);
    if (has_ext(path, "md2")) return rtp_import_md2(path, opt, scene, err);
    if (has_ext(path, "obj")) return rtp_import_obj_sequence(&path, 1, opt, scene, err);
    if (has_ext(path, "js") || has_ext(path, "json")) return rtp_import_jsmesh(path, opt, scene, err);
    return rtp_fail(err, RTP_ERR_UNSUPPORTED, "%s: unknown input format '.%s'", path, ext_of(path));
}

/* One layer: its inputs' paths expanded and dispatched on their extensions. */
static rtp_status import_layer(const char *const *inputs, uint32_t input_count, const rtp_import_options *opt,
                               rtp_scene *scene, rtp_error *err)
{
    if (input_count == 0) return rtp_fail(err, RTP_ERR_USAGE, "no input files");

    /* Expand patterns and globs into one flat list. */
    char **all = NULL;
    uint32_t total = 0;
    rtp_status st = RTP_OK;
    for (uint32_t i = 0; i < input_count && st == RTP_OK; i++) {
        char **paths;
        uint32_t n;
        st = rtp_expand_inputs(inputs[i], &paths, &n, err);
        if (st) break;
        char **grown = realloc(all, (total + n) * sizeof *grown);
        if (!grown) {
            rtp_free_paths(paths, n);
            st = rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
            break;
        }
        all = grown;
        memcpy(all + total, paths, n * sizeof *paths);
        total += n;
        free(paths);
    }
    if (st == RTP_OK) {
        const char *const *p = (const char *const *)all;
        uint32_t caches = 0;
        for (uint32_t i = 0; i < total; i++) caches += has_ext(p[i], "pc2") || has_ext(p[i], "mdd");
        int all_obj = 1;
        for (uint32_t i = 0; i < total; i++) all_obj &= has_ext(p[i], "obj");
        if (caches) {
            if (caches != 1 || total != 2 || !(has_ext(p[1], "pc2") || has_ext(p[1], "mdd")))
                st = rtp_fail(err, RTP_ERR_USAGE, "a point cache takes exactly one base mesh before it: BASE.obj|BASE.ply CACHE.pc2|CACHE.mdd");
            else if (!(has_ext(p[0], "obj") || has_ext(p[0], "ply")))
                st = rtp_fail(err, RTP_ERR_USAGE, "%s: a point cache's base mesh must be .obj or .ply", p[0]);
            else if ((st = import_single(p[0], opt, scene, err)) == RTP_OK)
                st = rtp_import_pointcache(p[1], opt, scene, err);
        } else if (all_obj) {
            st = rtp_import_obj_sequence(p, total, opt, scene, err);
        } else if (total != 1) {
            st = rtp_fail(err, RTP_ERR_USAGE, "several inputs are only taken as an OBJ frame sequence or BASE + point cache");
        } else {
            st = import_single(p[0], opt, scene, err);
        }
        if (st == RTP_OK) st = set_source(scene, inputs, input_count, err);
        if (st == RTP_OK) st = rtp_scene_validate(scene, err);
    }
    rtp_free_paths(all, total);
    return st;
}

rtp_status rtp_split_layer(const char *spec, char **buf, const char ***parts, uint32_t *n, rtp_error *err)
{
    size_t len = strlen(spec);
    uint32_t count = 1;
    for (size_t i = 0; i < len; i++) count += spec[i] == ':';
    *buf = malloc(len + 1);
    *parts = malloc(count * sizeof **parts);
    if (!*buf || !*parts) return rtp_fail(err, RTP_ERR_NOMEM, "out of memory");
    memcpy(*buf, spec, len + 1);
    *n = 0;
    for (char *p = *buf, *q;; p = q + 1) {
        q = strchr(p, ':');
        if (q) *q = 0;
        if (!*p) return rtp_fail(err, RTP_ERR_USAGE, "--layer '%s': empty input", spec);
        (*parts)[(*n)++] = p;
        if (!q) break;
    }
    return RTP_OK;
}

rtp_status rtp_import_files(const char *const *inputs, uint32_t input_count, const rtp_import_options *opt,
                            rtp_scene *scene, rtp_error *err)
{
    rtp_import_options one;
    memset(&one, 0, sizeof one);
    one.scene_index = -1;
    if (opt) one = *opt;
    one.layers = NULL;
    one.layer_count = 0;
    const uint32_t layers = opt ? opt->layer_count : 0;
    if (input_count == 0 && layers == 0) return rtp_fail(err, RTP_ERR_USAGE, "no input files");
    rtp_status st = input_count ? import_layer(inputs, input_count, &one, scene, err) : RTP_OK;
    for (uint32_t i = 0; i < layers && st == RTP_OK; i++) {
        char *buf = NULL;
        const char **parts = NULL;
        uint32_t n = 0;
        rtp_scene layer;
        rtp_scene_init(&layer);
        st = rtp_split_layer(opt->layers[i], &buf, &parts, &n, err);
        if (!st) st = import_layer(parts, n, &one, &layer, err);
        if (!st) st = rtp_scene_append(scene, &layer, opt->layers[i], err);
        rtp_scene_free(&layer);
        free(parts);
        free(buf);
    }
    return st;
}

rtp_status rtp_import_begin_single_frame(const char *path, const rtp_import_options *opt, const rtp_scene *scene,
                                         double *fps, rtp_file_map *map, rtp_error *err)
{
    *fps = opt && opt->fps != 0 ? opt->fps : 30.0;
    if (!(*fps > 0) || !isfinite(*fps)) return rtp_fail(err, RTP_ERR_USAGE, "fps must be positive (got %g)", *fps);
    if (scene->object_count > 0 && scene->frame_count != 1)
        return rtp_fail(err, RTP_ERR_USAGE, "%s: cannot add a single-frame mesh to a scene of %u frames", path,
                        scene->frame_count);
    return rtp_map_file(path, map, err);
}
