/* pointcache.c - PC2 and MDD vertex caches applied to a loaded base mesh.
 *
 * PC2 (3ds Max / Blender "Point Cache 2", little-endian):
 *   offset size type      field
 *   0      12   char[12]  signature "POINTCACHE2\0"
 *   12     4    int32     version, must be 1
 *   16     4    int32     numPoints
 *   20     4    float32   startFrame (not used: the scene starts at frame 0)
 *   24     4    float32   sampleRate: frames between samples (1 = every frame)
 *   28     4    int32     numSamples
 *   32     ...  float32   numSamples * numPoints * xyz
 *   Seconds per frame = sampleRate / fps, as Blender's mesh-cache modifier
 *   reads it (sample = (frame - start) / sampling).
 *
 * MDD (LightWave Motion Designer, big-endian):
 *   0      4    int32     frameCount
 *   4      4    int32     pointCount
 *   8      4*F  float32   time of each frame in seconds
 *   8+4F   ...  float32   frameCount * pointCount * xyz
 *   Seconds per frame from the times when they increase strictly (mean step;
 *   a warning when steps differ by more than 0.1 %), else 1 / fps.
 *
 * The format is chosen by the PC2 signature; a .pc2 file without it is an
 * error, anything else is read as MDD. The base scene must be single-frame
 * with fixed topology; the cache's points are the objects' vertices
 * concatenated in object order, so the counts must match exactly. Base
 * normals are dropped (they no longer match the animated positions).
 * The scene is modified only when the whole cache is valid.
 */
#include "rtp_import.h"
#include "rtp_file.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

static uint32_t le32(const uint8_t *b) { return (uint32_t)b[0] | (uint32_t)b[1] << 8 | (uint32_t)b[2] << 16 | (uint32_t)b[3] << 24; }
static uint32_t be32(const uint8_t *b) { return (uint32_t)b[3] | (uint32_t)b[2] << 8 | (uint32_t)b[1] << 16 | (uint32_t)b[0] << 24; }
static float bits_f32(uint32_t u)
{
    float f;
    memcpy(&f, &u, 4);
    return f;
}

static int ends_with_ci(const char *s, const char *suffix)
{
    size_t a = strlen(s), b = strlen(suffix);
    return a >= b && strcasecmp(s + a - b, suffix) == 0;
}

typedef struct cache_desc {
    uint32_t frames;
    uint64_t points;
    size_t data_offset; /* first float of frame 0 */
    int big_endian;
    double spf;
} cache_desc;

static rtp_status check_body(const char *path, const char *kind, const cache_desc *c, size_t size, rtp_scene *scene,
                             rtp_error *err)
{
    uint64_t stride, need;
    if (!rtp_mul_ok(c->points, 12, &stride) || !rtp_mul_ok(stride, c->frames, &need))
        return rtp_fail(err, RTP_ERR_INVALID, "%s: %s: %u frames of %llu points overflow", path, kind, c->frames,
                        (unsigned long long)c->points);
    if (!rtp_range_ok(c->data_offset, need, size)) {
        uint64_t have = size > c->data_offset ? size - c->data_offset : 0;
        uint64_t frame = stride ? have / stride : 0;
        return rtp_fail(err, RTP_ERR_INVALID,
                        "%s: byte %llu: %s truncated in frame %llu (%u frames of %llu points need %llu bytes, file has %llu)",
                        path, (unsigned long long)(c->data_offset + frame * stride), kind, (unsigned long long)frame,
                        c->frames, (unsigned long long)c->points, (unsigned long long)(c->data_offset + need),
                        (unsigned long long)size);
    }
    if (size - c->data_offset > need)
        rtp_scene_warn(scene, "%s: %llu bytes after the last frame ignored", path,
                       (unsigned long long)(size - c->data_offset - need));
    return RTP_OK;
}

static rtp_status parse_pc2(const char *path, const uint8_t *d, size_t size, double fps, rtp_scene *scene,
                            cache_desc *c, rtp_error *err)
{
    if (size < 32)
        return rtp_fail(err, RTP_ERR_INVALID, "%s: byte %llu: PC2 header truncated (32 bytes needed)", path,
                        (unsigned long long)size);
    int32_t version = (int32_t)le32(d + 12);
    int32_t points = (int32_t)le32(d + 16);
    float rate = bits_f32(le32(d + 24));
    int32_t samples = (int32_t)le32(d + 28);
    if (version != 1)
        return rtp_fail(err, RTP_ERR_UNSUPPORTED, "%s: byte 12: PC2 version %d (only 1 is known)", path, version);
    if (points < 0) return rtp_fail(err, RTP_ERR_INVALID, "%s: byte 16: negative point count %d", path, points);
    if (samples <= 0) return rtp_fail(err, RTP_ERR_INVALID, "%s: byte 28: sample count %d must be positive", path, samples);
    c->frames = (uint32_t)samples;
    c->points = (uint64_t)points;
    c->data_offset = 32;
    c->big_endian = 0;
    if (isfinite(rate) && rate > 0) {
        c->spf = (double)rate / fps;
    } else {
        rtp_scene_warn(scene, "%s: sample rate %g is not positive: using 1 frame per sample", path, (double)rate);
        c->spf = 1.0 / fps;
    }
    return RTP_OK;
}

static rtp_status parse_mdd(const char *path, const uint8_t *d, size_t size, double fps, rtp_scene *scene,
                            cache_desc *c, rtp_error *err)
{
    if (size < 8)
        return rtp_fail(err, RTP_ERR_INVALID, "%s: byte %llu: MDD header truncated (8 bytes needed)", path,
                        (unsigned long long)size);
    int32_t frames = (int32_t)be32(d);
    int32_t points = (int32_t)be32(d + 4);
    if (frames <= 0) return rtp_fail(err, RTP_ERR_INVALID, "%s: byte 0: frame count %d must be positive", path, frames);
    if (points < 0) return rtp_fail(err, RTP_ERR_INVALID, "%s: byte 4: negative point count %d", path, points);
    uint64_t tbytes = (uint64_t)frames * 4;
    if (!rtp_range_ok(8, tbytes, size))
        return rtp_fail(err, RTP_ERR_INVALID, "%s: byte %llu: MDD frame times truncated (%d times need %llu bytes, file has %llu)",
                        path, (unsigned long long)(8 + (size - 8) / 4 * 4), frames, (unsigned long long)(8 + tbytes),
                        (unsigned long long)size);
    c->frames = (uint32_t)frames;
    c->points = (uint64_t)points;
    c->data_offset = (size_t)(8 + tbytes);
    c->big_endian = 1;
    c->spf = 1.0 / fps;
    if (frames >= 2) {
        const uint8_t *t = d + 8;
        double t0 = bits_f32(be32(t)), tl = bits_f32(be32(t + 4 * (size_t)(frames - 1)));
        int increasing = isfinite(t0) && isfinite(tl);
        for (int32_t i = 1; i < frames && increasing; i++)
            increasing = bits_f32(be32(t + 4 * (size_t)i)) > bits_f32(be32(t + 4 * (size_t)(i - 1)));
        if (increasing && tl > t0) {
            double mean = (tl - t0) / (frames - 1);
            double worst = 0;
            for (int32_t i = 1; i < frames; i++) {
                double step = (double)bits_f32(be32(t + 4 * (size_t)i)) - bits_f32(be32(t + 4 * (size_t)(i - 1)));
                if (fabs(step - mean) > worst) worst = fabs(step - mean);
            }
            if (worst > mean * 1e-3)
                rtp_scene_warn(scene, "%s: frame times are not evenly spaced: resampled at their mean step %g s", path,
                               mean);
            c->spf = mean;
        } else {
            rtp_scene_warn(scene, "%s: frame times do not increase: using %g frames per second", path, fps);
        }
    }
    return RTP_OK;
}

/* Copies every object's stretch of every frame into fresh (object-major,
 * as in the file within a frame) at memory-copy speed: stretches of up to
 * 1M floats, each copied (byte-swapped for MDD) and checked finite in one
 * pass, on the calling thread (the output is prefaulted, so the copy is
 * bound by memory; ply.c says why not on more threads). The error named is
 * the first non-finite value in object, frame, value order, as a loop over
 * them would find it. */
#define CACHE_TASK_FLOATS ((size_t)1 << 20)

typedef struct cache_task {
    const uint8_t *src;
    float *dst;
    size_t n;        /* floats */
    size_t bad;      /* first non-finite float, or n */
    uint32_t object, frame;
    size_t first;    /* of the object's floats in the frame */
} cache_task;

static void copy_floats(cache_task *t, int big_endian)
{
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
    const int swap = big_endian;
#else
    const int swap = !big_endian;
#endif
    uint32_t *dst = (uint32_t *)t->dst;
    /* Copy and check in one vectorizable pass (a second pass would read the
     * output back from memory); the position only when something is wrong. */
    uint32_t bad = 0;
    if (swap)
        for (size_t k = 0; k < t->n; k++) {
            uint32_t u;
            memcpy(&u, t->src + 4 * k, 4);
            u = __builtin_bswap32(u);
            dst[k] = u;
            bad |= (uint32_t)((u & 0x7f800000u) == 0x7f800000u);
        }
    else
        for (size_t k = 0; k < t->n; k++) {
            uint32_t u;
            memcpy(&u, t->src + 4 * k, 4);
            dst[k] = u;
            bad |= (uint32_t)((u & 0x7f800000u) == 0x7f800000u);
        }
    t->bad = t->n;
    if (bad)
        for (size_t k = 0; k < t->n; k++)
            if ((dst[k] & 0x7f800000u) == 0x7f800000u) {
                t->bad = k;
                break;
            }
}

static rtp_status decode_frames(const char *path, const uint8_t *d, const cache_desc *c, const rtp_scene *scene,
                                float **fresh, rtp_error *err)
{
    size_t ntasks = 0;
    for (uint32_t i = 0; i < scene->object_count; i++) {
        const size_t per = (size_t)scene->objects[i].vertex_count * 3;
        ntasks += (size_t)c->frames * ((per + CACHE_TASK_FLOATS - 1) / CACHE_TASK_FLOATS);
    }
    cache_task *tasks = malloc((ntasks ? ntasks : 1) * sizeof *tasks);
    if (!tasks) return rtp_fail(err, RTP_ERR_NOMEM, "%s: out of memory", path);
    size_t t = 0;
    uint64_t base = 0;
    for (uint32_t i = 0; i < scene->object_count; i++) {
        const size_t per = (size_t)scene->objects[i].vertex_count * 3;
        for (uint32_t f = 0; f < c->frames; f++)
            for (size_t k = 0; k < per; k += CACHE_TASK_FLOATS) {
                cache_task *q = &tasks[t++];
                q->src = d + c->data_offset + ((size_t)f * (size_t)c->points + (size_t)base) * 12 + k * 4;
                q->dst = fresh[i] + (size_t)f * per + k;
                q->n = per - k < CACHE_TASK_FLOATS ? per - k : CACHE_TASK_FLOATS;
                q->object = i;
                q->frame = f;
                q->first = k;
            }
        base += scene->objects[i].vertex_count;
    }
    rtp_status st = RTP_OK;
    size_t copied = 0;
    for (; copied < ntasks; copied++) { /* stop at the first stretch with a non-finite value */
        copy_floats(&tasks[copied], c->big_endian);
        if (tasks[copied].bad != tasks[copied].n) {
            copied++;
            break;
        }
    }
    base = 0;
    uint32_t obj = 0;
    for (size_t k = 0; k < copied; k++) {
        const cache_task *q = &tasks[k];
        while (obj < q->object) base += scene->objects[obj++].vertex_count;
        if (q->bad == q->n) continue;
        const size_t at = q->first + q->bad; /* float of the object in the frame */
        const uint64_t off = (uint64_t)(q->src - d) + 4 * (uint64_t)q->bad;
        st = rtp_fail(err, RTP_ERR_INVALID, "%s: byte %llu: frame %u: point %llu: non-finite coordinate", path,
                      (unsigned long long)off, q->frame, (unsigned long long)(base + at / 3));
        break;
    }
    free(tasks);
    return st;
}

rtp_status rtp_import_pointcache(const char *path, const rtp_import_options *opt, rtp_scene *scene, rtp_error *err)
{
    double fps = opt && opt->fps != 0 ? opt->fps : 30.0;
    if (!(fps > 0) || !isfinite(fps)) return rtp_fail(err, RTP_ERR_USAGE, "fps must be positive (got %g)", fps);
    if (scene->frame_count != 1)
        return rtp_fail(err, RTP_ERR_USAGE, "%s: a point cache needs a single-frame base mesh (it has %u frames)", path,
                        scene->frame_count);
    uint64_t total = 0;
    for (uint32_t i = 0; i < scene->object_count; i++) {
        const rtp_object *o = &scene->objects[i];
        if (o->frames || (o->vertex_count && !o->positions))
            return rtp_fail(err, RTP_ERR_USAGE, "%s: base object '%s' has no fixed topology", path, o->name);
        total += o->vertex_count;
    }

    rtp_file_map map;
    rtp_status st = rtp_map_file(path, &map, err);
    if (st) return st;
    const uint8_t *d = map.data;
    const size_t size = map.size;
    cache_desc c;
    memset(&c, 0, sizeof c);
    const char *kind;
    if (size >= 12 && memcmp(d, "POINTCACHE2\0", 12) == 0) {
        kind = "PC2";
        st = parse_pc2(path, d, size, fps, scene, &c, err);
    } else if (ends_with_ci(path, ".pc2")) {
        st = rtp_fail(err, RTP_ERR_INVALID, "%s: byte 0: not a PC2 file (no POINTCACHE2 signature)", path);
        kind = "PC2";
    } else {
        kind = "MDD";
        st = parse_mdd(path, d, size, fps, scene, &c, err);
    }
    if (st == RTP_OK && c.points != total)
        st = rtp_fail(err, RTP_ERR_INVALID, "%s: the cache has %llu points but the base mesh has %llu vertices", path,
                      (unsigned long long)c.points, (unsigned long long)total);
    if (st == RTP_OK) st = check_body(path, kind, &c, size, scene, err);

    /* Decode into new arrays; the scene changes only once all are valid. */
    float **fresh = NULL;
    if (st == RTP_OK && scene->object_count) {
        fresh = calloc(scene->object_count, sizeof *fresh);
        if (!fresh) st = rtp_fail(err, RTP_ERR_NOMEM, "%s: out of memory", path);
    }
    for (uint32_t i = 0; i < scene->object_count && st == RTP_OK; i++) {
        const rtp_object *o = &scene->objects[i];
        const size_t bytes = ((size_t)c.frames * o->vertex_count * 3 + 1) * sizeof(float);
        fresh[i] = malloc(bytes);
        if (!fresh[i]) st = rtp_fail(err, RTP_ERR_NOMEM, "%s: out of memory for object '%s'", path, o->name);
        else rtp_prefault(fresh[i], bytes); /* written whole below */
    }
    if (st == RTP_OK) st = decode_frames(path, d, &c, scene, fresh, err);
    if (st == RTP_OK) {
        for (uint32_t i = 0; i < scene->object_count; i++) {
            rtp_object *o = &scene->objects[i];
            free(o->positions);
            o->positions = fresh[i];
            free(o->normals);
            o->normals = NULL;
            free(o->transforms);
            o->transforms = NULL;
            o->cls = RTP_CLASS_UNCLASSIFIED;
            o->fit_error = 0;
        }
        scene->frame_count = c.frames;
        scene->seconds_per_frame = c.spf;
    } else if (fresh) {
        for (uint32_t i = 0; i < scene->object_count; i++) free(fresh[i]);
    }
    free(fresh);
    rtp_unmap_file(&map);
    return st;
}
