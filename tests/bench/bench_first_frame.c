/* bench_first_frame.c - Embree's best case for a first image, to set beside
 * `rtplay FILE.rtpack --frames 0` (measured, never asserted).
 *
 *   bench_first_frame --write-raw IN.rtpack OUT.raw
 *       frame 0 of an .rtpack as a raw binary mesh: u32 vertex count, u32
 *       triangle count, float[3] positions, u32[3] triangles.
 *   bench_first_frame RAW -o OUT.png [--size WxH] [--threads T]
 *       reads the raw mesh (the fastest possible parse), builds an Embree
 *       scene at RTC_BUILD_QUALITY_MEDIUM, traces one eye-light frame with
 *       rtcIntersect1 from the same auto camera rtplay uses, and writes it
 *       through the same image module. Prints JSON: ready_ms (process start
 *       to a committed scene) and first_frame_ms (to the image written),
 *       measured exactly as rtplay measures them. */
#include "cli_util.h"
#include "rtp_render.h"
#include "rtpack.h"

#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifdef RTPACK_WITH_EMBREE
#include <embree3/rtcore.h>
#endif

static int write_raw(const char *in, const char *out)
{
    rtp_error err = {0};
    rtp_pack *p;
    if (rtp_pack_open(in, &p, &err)) return cli_report("bench_first_frame", &err);
    const rtp_meta *m = rtp_pack_meta(p);
    float *pos = malloc((size_t)m->vertex_count * 12 + 16);
    rtp_pack_decode_frame(p, 0, pos, &err);
    rtp_hierarchy_view h = rtp_pack_hierarchy(p, 0);
    FILE *fp = fopen(out, "wb");
    uint32_t head[2] = {m->vertex_count, m->triangle_count};
    int ok = fp && fwrite(head, 4, 2, fp) == 2 && fwrite(pos, 12, m->vertex_count, fp) == m->vertex_count &&
             fwrite(h.triangles, 12, m->triangle_count, fp) == m->triangle_count;
    if (fp) fclose(fp);
    free(pos);
    rtp_pack_close(p);
    return ok ? 0 : 2;
}

#ifdef RTPACK_WITH_EMBREE
static void *preload(void *a)
{
    (void)a;
    rtp_image_preload();
    return NULL;
}

static int embree_first(const char *raw, const char *out, uint32_t w, uint32_t h)
{
    FILE *fp = fopen(raw, "rb");
    uint32_t head[2];
    if (!fp || fread(head, 4, 2, fp) != 2) return 2;
    RTCDevice dev = rtcNewDevice(NULL);
    RTCScene scene = rtcNewScene(dev);
    rtcSetSceneBuildQuality(scene, RTC_BUILD_QUALITY_MEDIUM);
    RTCGeometry geom = rtcNewGeometry(dev, RTC_GEOMETRY_TYPE_TRIANGLE);
    float *v = rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 12, head[0] + 1);
    uint32_t *t = rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 12, head[1]);
    if (fread(v, 12, head[0], fp) != head[0] || fread(t, 12, head[1], fp) != head[1]) return 2;
    fclose(fp);
    rtcCommitGeometry(geom);
    rtcAttachGeometry(scene, geom);
    rtcCommitScene(scene);
    double ready = cli_since_start_ms();
    pthread_t th;
    int pre = pthread_create(&th, NULL, preload, NULL) == 0;
    float b[6] = {INFINITY, INFINITY, INFINITY, -INFINITY, -INFINITY, -INFINITY};
    for (uint32_t i = 0; i < head[0]; i++)
        for (int k = 0; k < 3; k++) {
            b[k] = fminf(b[k], v[i * 3 + k]);
            b[k + 3] = fmaxf(b[k + 3], v[i * 3 + k]);
        }
    rtp_view view;
    rtp_view_auto(b, (float)w / h, &view);
    rtp_image img;
    rtp_error err = {0};
    if (rtp_image_alloc(&img, w, h, &err)) return 4;
    float fwd[3] = {view.target[0] - view.eye[0], view.target[1] - view.eye[1], view.target[2] - view.eye[2]};
    float l = sqrtf(fwd[0] * fwd[0] + fwd[1] * fwd[1] + fwd[2] * fwd[2]);
    for (int k = 0; k < 3; k++) fwd[k] /= l;
    float right[3] = {fwd[1] * view.up[2] - fwd[2] * view.up[1], fwd[2] * view.up[0] - fwd[0] * view.up[2],
                      fwd[0] * view.up[1] - fwd[1] * view.up[0]};
    l = sqrtf(right[0] * right[0] + right[1] * right[1] + right[2] * right[2]);
    for (int k = 0; k < 3; k++) right[k] /= l;
    float up[3] = {right[1] * fwd[2] - right[2] * fwd[1], right[2] * fwd[0] - right[0] * fwd[2],
                   right[0] * fwd[1] - right[1] * fwd[0]};
    float th_ = tanf(view.fov_y_deg * 0.5f * 3.14159265f / 180.0f), tw = th_ * (float)w / h;
#pragma omp parallel for schedule(dynamic, 4)
    for (uint32_t y = 0; y < h; y++) {
        struct RTCIntersectContext ctx;
        rtcInitIntersectContext(&ctx);
        for (uint32_t x = 0; x < w; x++) {
            float sx = (2 * (x + 0.5f) / w - 1) * tw, sy = (1 - 2 * (y + 0.5f) / h) * th_;
            struct RTCRayHit rh;
            rh.ray.org_x = view.eye[0], rh.ray.org_y = view.eye[1], rh.ray.org_z = view.eye[2];
            rh.ray.dir_x = fwd[0] + sx * right[0] + sy * up[0];
            rh.ray.dir_y = fwd[1] + sx * right[1] + sy * up[1];
            rh.ray.dir_z = fwd[2] + sx * right[2] + sy * up[2];
            rh.ray.tnear = 0, rh.ray.tfar = INFINITY, rh.ray.mask = ~0u, rh.ray.flags = 0, rh.ray.time = 0;
            rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
            rtcIntersect1(scene, &ctx, &rh);
            float *c = img.rgb + ((size_t)y * w + x) * 3, k = 0.1f;
            if (rh.hit.geomID != RTC_INVALID_GEOMETRY_ID) {
                float nn = sqrtf(rh.hit.Ng_x * rh.hit.Ng_x + rh.hit.Ng_y * rh.hit.Ng_y + rh.hit.Ng_z * rh.hit.Ng_z);
                float dl = sqrtf(rh.ray.dir_x * rh.ray.dir_x + rh.ray.dir_y * rh.ray.dir_y + rh.ray.dir_z * rh.ray.dir_z);
                k = 0.12f + 0.88f * fabsf(rh.hit.Ng_x * rh.ray.dir_x + rh.hit.Ng_y * rh.ray.dir_y + rh.hit.Ng_z * rh.ray.dir_z) / (nn * dl);
            }
            c[0] = c[1] = c[2] = sqrtf(k);
        }
    }
    if (rtp_image_write(out, &img, &err)) return cli_report("bench_first_frame", &err);
    double first = cli_since_start_ms();
    if (pre) pthread_join(th, NULL);
    printf("{\"ready_ms\":%.3f,\"first_frame_ms\":%.3f,\"triangles\":%u,\"peak_rss_bytes\":%llu}\n", ready, first,
           head[1], (unsigned long long)cli_peak_rss_bytes());
    rtp_image_free(&img);
    rtcReleaseScene(scene);
    rtcReleaseDevice(dev);
    return 0;
}
#endif

int main(int argc, char **argv)
{
    cli_since_start_ms();
    if (argc == 4 && strcmp(argv[1], "--write-raw") == 0) return write_raw(argv[2], argv[3]);
#ifdef RTPACK_WITH_EMBREE
    const char *raw = NULL, *out = NULL;
    uint32_t w = 640, h = 480;
    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "-o") == 0 && i + 1 < argc) out = argv[++i];
        else if (strcmp(argv[i], "--size") == 0 && i + 1 < argc) sscanf(argv[++i], "%ux%u", &w, &h);
        else if (strcmp(argv[i], "--threads") == 0 && i + 1 < argc) cli_set_threads(atoi(argv[++i]));
        else raw = argv[i];
    }
    if (raw && out) return embree_first(raw, out, w, h);
#endif
    fprintf(stderr, "usage: bench_first_frame --write-raw IN.rtpack OUT.raw | RAW -o OUT.png [--size WxH]"
                    " (the second form needs -DRTPACK_WITH_EMBREE=ON)\n");
    return 1;
}
