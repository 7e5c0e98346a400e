/* bench_first_frame.c - the independent Embree harness that rtplay is timed
 * against from outside (measured, never asserted).
 *
 *   bench_first_frame --write-raw IN.rtpack OUT.raw
 *       frame 0 of an .rtpack as a raw binary mesh: u32 vertex count, u32
 *       triangle count, float[3] positions, u32[3] triangles.
 *   bench_first_frame RAW -o OUT [--size WxH] [--threads T] [--frames N]
 *                     [--camera auto|bench] [--packet 1|16x16] [--quality medium|low]
 *       reads the raw mesh (the fastest possible parse), builds an Embree
 *       scene (MEDIUM by default), traces N eye-light frames with
 *       rtcIntersect1 or rtcIntersect16 (16x16 tiles of 4x4 packets) from
 *       rtplay's auto camera or BENCH-SCENES.md's grazing one, and writes
 *       each: a .ppm with plain fwrite, anything else through rtplay's own
 *       writer. OUT may hold a %d for the frame number. Prints JSON: ready_ms
 *       (process start to a committed scene), first_frame_ms (to the first
 *       image written), per-frame trace_ms and Mrays/s, the steady-state
 *       Mrays/s over frames 1.. and the camera as rtplay's --camera string. */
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
/* The camera of ../shared/BENCH-SCENES.md ("bench"): direction (1,1,2),
 * distance (D/2)/sin(22.5 deg), 45 degree vertical field of view; or
 * rtplay's auto framing ("auto"). Either way rtplay is handed the same
 * view as --camera ex,ey,ez,cx,cy,cz,0,1,0,fov. */
static void make_view(const float b[6], int bench_cam, float aspect, rtp_view *view)
{
    if (!bench_cam) {
        rtp_view_auto(b, aspect, view);
        return;
    }
    float c[3] = {(b[0] + b[3]) * 0.5f, (b[1] + b[4]) * 0.5f, (b[2] + b[5]) * 0.5f};
    float e[3] = {b[3] - b[0], b[4] - b[1], b[5] - b[2]};
    float d = sqrtf(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]), vl = sqrtf(6.0f);
    float v[3] = {1 / vl, 1 / vl, 2 / vl}, dist = d / 2 / sinf(22.5f * 3.14159265f / 180.0f);
    for (int k = 0; k < 3; k++) {
        view->target[k] = c[k];
        view->eye[k] = c[k] + v[k] * dist;
        view->up[k] = k == 1;
    }
    view->fov_y_deg = 45.0f;
}

typedef struct cam {
    float eye[3], fwd[3], right[3], up[3], tw, th;
    uint32_t w, h;
} cam;

static void make_cam(const rtp_view *view, uint32_t w, uint32_t h, cam *c)
{
    float l;
    for (int k = 0; k < 3; k++) c->eye[k] = view->eye[k], c->fwd[k] = view->target[k] - view->eye[k];
    l = sqrtf(c->fwd[0] * c->fwd[0] + c->fwd[1] * c->fwd[1] + c->fwd[2] * c->fwd[2]);
    for (int k = 0; k < 3; k++) c->fwd[k] /= l;
    const float *u = view->up, *f = c->fwd;
    float r[3] = {f[1] * u[2] - f[2] * u[1], f[2] * u[0] - f[0] * u[2], f[0] * u[1] - f[1] * u[0]};
    l = sqrtf(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
    for (int k = 0; k < 3; k++) c->right[k] = r[k] / l;
    r[0] = c->right[1] * f[2] - c->right[2] * f[1];
    r[1] = c->right[2] * f[0] - c->right[0] * f[2];
    r[2] = c->right[0] * f[1] - c->right[1] * f[0];
    memcpy(c->up, r, 12);
    c->th = tanf(view->fov_y_deg * 0.5f * 3.14159265f / 180.0f);
    c->tw = c->th * (float)w / h;
    c->w = w, c->h = h;
}

static void ray_dir(const cam *c, uint32_t x, uint32_t y, float d[3])
{
    float sx = (2 * (x + 0.5f) / c->w - 1) * c->tw, sy = (1 - 2 * (y + 0.5f) / c->h) * c->th;
    for (int k = 0; k < 3; k++) d[k] = c->fwd[k] + sx * c->right[k] + sy * c->up[k];
}

static uint8_t eyelight(float ngx, float ngy, float ngz, const float d[3])
{
    float nn = sqrtf(ngx * ngx + ngy * ngy + ngz * ngz), dl = sqrtf(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    float k = 0.12f + 0.88f * fabsf(ngx * d[0] + ngy * d[1] + ngz * d[2]) / (nn * dl);
    return (uint8_t)(sqrtf(k) * 255 + 0.5f);
}

/* One frame: eye-light shading into an 8-bit RGB buffer; returns hits. */
static uint64_t embree_frame(RTCScene scene, const cam *c, int packet, uint8_t *rgb)
{
    const uint32_t w = c->w, h = c->h;
    uint64_t hits = 0;
    if (packet == 1) {
        /* 8x8 tiles, a row of tiles per task: the order rtplay traces
         * single rays in (neighbouring rays share nodes in cache). */
#pragma omp parallel for schedule(dynamic, 1) reduction(+ : hits)
        for (uint32_t ty = 0; ty < (h + 7) / 8; ty++) {
            struct RTCIntersectContext ctx;
            rtcInitIntersectContext(&ctx);
            for (uint32_t q = 0; q < (w + 7) / 8 * 64; q++) {
                const uint32_t x = q / 64 * 8 + q % 8, y = ty * 8 + q % 64 / 8;
                if (x >= w || y >= h) continue;
                float d[3];
                ray_dir(c, x, y, d);
                struct RTCRayHit rh;
                rh.ray.org_x = c->eye[0], rh.ray.org_y = c->eye[1], rh.ray.org_z = c->eye[2];
                rh.ray.dir_x = d[0], rh.ray.dir_y = d[1], rh.ray.dir_z = d[2];
                rh.ray.tnear = 0, rh.ray.tfar = INFINITY, rh.ray.mask = ~0u, rh.ray.flags = 0, rh.ray.time = 0;
                rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
                rtcIntersect1(scene, &ctx, &rh);
                uint8_t *o = rgb + ((size_t)y * w + x) * 3, k = 81;
                if (rh.hit.geomID != RTC_INVALID_GEOMETRY_ID) k = eyelight(rh.hit.Ng_x, rh.hit.Ng_y, rh.hit.Ng_z, d), hits++;
                o[0] = o[1] = o[2] = k;
            }
        }
        return hits;
    }
    /* 16x16 tiles of sixteen 4x4 rtcIntersect16 packets, as rtplay tiles. */
    const uint32_t tx_n = (w + 15) / 16, ty_n = (h + 15) / 16;
#pragma omp parallel for schedule(dynamic, 1) reduction(+ : hits)
    for (uint32_t t = 0; t < tx_n * ty_n; t++) {
        struct RTCIntersectContext ctx;
        rtcInitIntersectContext(&ctx);
        const uint32_t x0 = t % tx_n * 16, y0 = t / tx_n * 16;
        for (uint32_t q = 0; q < 16; q++) {
            struct RTCRayHit16 rh __attribute__((aligned(64)));
            int valid[16] __attribute__((aligned(64)));
            const uint32_t qx = x0 + q % 4 * 4, qy = y0 + q / 4 * 4;
            for (uint32_t i = 0; i < 16; i++) {
                uint32_t x = qx + i % 4, y = qy + i / 4;
                valid[i] = x < w && y < h ? -1 : 0;
                float d[3];
                ray_dir(c, x < w ? x : w - 1, y < h ? y : h - 1, d);
                rh.ray.org_x[i] = c->eye[0], rh.ray.org_y[i] = c->eye[1], rh.ray.org_z[i] = c->eye[2];
                rh.ray.dir_x[i] = d[0], rh.ray.dir_y[i] = d[1], rh.ray.dir_z[i] = d[2];
                rh.ray.tnear[i] = 0, rh.ray.tfar[i] = INFINITY, rh.ray.mask[i] = ~0u, rh.ray.flags[i] = 0;
                rh.ray.time[i] = 0;
                rh.hit.geomID[i] = RTC_INVALID_GEOMETRY_ID;
            }
            rtcIntersect16(valid, scene, &ctx, &rh);
            for (uint32_t i = 0; i < 16; i++) {
                if (!valid[i]) continue;
                uint32_t x = qx + i % 4, y = qy + i / 4;
                float d[3] = {rh.ray.dir_x[i], rh.ray.dir_y[i], rh.ray.dir_z[i]};
                uint8_t *o = rgb + ((size_t)y * w + x) * 3, k = 81;
                if (rh.hit.geomID[i] != RTC_INVALID_GEOMETRY_ID)
                    k = eyelight(rh.hit.Ng_x[i], rh.hit.Ng_y[i], rh.hit.Ng_z[i], d), hits++;
                o[0] = o[1] = o[2] = k;
            }
        }
    }
    return hits;
}

/* Embree's best case: PPM with plain fwrite (a temporary file renamed, as
 * rtplay writes), or PNG through the same writer rtplay uses. */
static int write_frame(const char *out, const uint8_t *rgb, uint32_t w, uint32_t h)
{
    size_t n = strlen(out);
    if (n > 4 && strcmp(out + n - 4, ".ppm") == 0) {
        char tmp[4200];
        snprintf(tmp, sizeof tmp, "%s.tmp", out);
        FILE *fp = fopen(tmp, "wb");
        if (!fp) return 2;
        int ok = fprintf(fp, "P6\n%u %u\n255\n", w, h) > 0 && fwrite(rgb, 3, (size_t)w * h, fp) == (size_t)w * h;
        ok = fclose(fp) == 0 && ok;
        return ok && rename(tmp, out) == 0 ? 0 : 2;
    }
    rtp_image img;
    rtp_error err = {0};
    if (rtp_image_alloc(&img, w, h, &err)) return 4;
    for (size_t i = 0; i < (size_t)w * h * 3; i++) img.rgb[i] = rgb[i] / 255.0f;
    for (size_t i = 0; i < (size_t)w * h; i++) img.depth[i] = INFINITY, img.prim[i] = 0;
    memset(img.normal, 0, (size_t)w * h * 12);
    int rc = rtp_image_write(out, &img, &err) ? cli_report("bench_first_frame", &err) : 0;
    rtp_image_free(&img);
    return rc;
}

static int embree_run(const char *raw, const char *out, uint32_t w, uint32_t h, int bench_cam, int packet,
                      uint32_t frames, int low)
{
    FILE *fp = fopen(raw, "rb");
    uint32_t head[2];
    if (!fp || fread(head, 4, 2, fp) != 2) return 2;
    RTCDevice dev = rtcNewDevice(NULL);
    RTCScene scene = rtcNewScene(dev);
    rtcSetSceneBuildQuality(scene, low ? RTC_BUILD_QUALITY_LOW : RTC_BUILD_QUALITY_MEDIUM);
    RTCGeometry geom = rtcNewGeometry(dev, RTC_GEOMETRY_TYPE_TRIANGLE);
    float *v = rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 12, head[0] + 1);
    uint32_t *t = rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 12, head[1]);
    if (fread(v, 12, head[0], fp) != head[0] || fread(t, 12, head[1], fp) != head[1]) return 2;
    fclose(fp);
    rtcCommitGeometry(geom);
    rtcAttachGeometry(scene, geom);
    const double tb = cli_now_ms();
    rtcCommitScene(scene); /* the build, first-touch costs included (as rtpack compile's build_ms) */
    const double build_ms = cli_now_ms() - tb;
    double ready = cli_since_start_ms();
    float b[6] = {INFINITY, INFINITY, INFINITY, -INFINITY, -INFINITY, -INFINITY};
    for (uint32_t i = 0; i < head[0]; i++)
        for (int k = 0; k < 3; k++) {
            b[k] = fminf(b[k], v[i * 3 + k]);
            b[k + 3] = fmaxf(b[k + 3], v[i * 3 + k]);
        }
    rtp_view view;
    make_view(b, bench_cam, (float)w / h, &view);
    cam c;
    make_cam(&view, w, h, &c);
    uint8_t *rgb = malloc((size_t)w * h * 3);
    if (!rgb) return 4;
    printf("{\"ready_ms\":%.3f,\"build_ms\":%.3f,", ready, build_ms);
    printf("\"camera\":\"%.9g,%.9g,%.9g,%.9g,%.9g,%.9g,0,1,0,%.9g\",", view.eye[0], view.eye[1], view.eye[2],
           view.target[0], view.target[1], view.target[2], view.fov_y_deg);
    printf("\"per_frame\":[");
    double first = 0, steady_ms = 0;
    uint64_t hits = 0;
    for (uint32_t f = 0; f < frames; f++) {
        double t0 = cli_now_ms();
        hits = embree_frame(scene, &c, packet, rgb);
        double tr = cli_now_ms() - t0;
        char path[4096];
        snprintf(path, sizeof path, out, f);
        int rc = write_frame(path, rgb, w, h);
        if (rc) return rc;
        if (f == 0) first = cli_since_start_ms();
        else steady_ms += tr;
        printf("%s{\"frame\":%u,\"trace_ms\":%.3f,\"mrays_per_s\":%.3f,\"hits\":%llu}", f ? "," : "", f, tr,
               (double)w * h / (tr * 1e3), (unsigned long long)hits);
    }
    printf("],\"first_frame_ms\":%.3f,\"triangles\":%u,\"steady_mrays_per_s\":%.3f,\"peak_rss_bytes\":%llu}\n", first,
           head[1], frames > 1 ? (double)w * h * (frames - 1) / (steady_ms * 1e3) : 0,
           (unsigned long long)cli_peak_rss_bytes());
    free(rgb);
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
    uint32_t w = 640, h = 480, frames = 1;
    int bench_cam = 0, packet = 1, low = 0;
    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "-o") == 0 && i + 1 < argc) out = argv[++i];
        else if (strcmp(argv[i], "--size") == 0 && i + 1 < argc) sscanf(argv[++i], "%ux%u", &w, &h);
        else if (strcmp(argv[i], "--threads") == 0 && i + 1 < argc) cli_set_threads(atoi(argv[++i]));
        else if (strcmp(argv[i], "--frames") == 0 && i + 1 < argc) frames = (uint32_t)atoi(argv[++i]);
        else if (strcmp(argv[i], "--camera") == 0 && i + 1 < argc) bench_cam = strcmp(argv[++i], "bench") == 0;
        else if (strcmp(argv[i], "--packet") == 0 && i + 1 < argc) packet = strcmp(argv[++i], "16x16") == 0 ? 16 : 1;
        else if (strcmp(argv[i], "--quality") == 0 && i + 1 < argc) low = strcmp(argv[++i], "low") == 0;
        else raw = argv[i];
    }
    if (raw && out && frames > 0) return embree_run(raw, out, w, h, bench_cam, packet, frames, low);
#endif
    fprintf(stderr, "usage: bench_first_frame --write-raw IN.rtpack OUT.raw\n"
                    "       bench_first_frame RAW -o OUT.ppm|OUT_%%d.png [--size WxH] [--threads T] [--frames N]\n"
                    "                         [--camera auto|bench] [--packet 1|16x16] [--quality medium|low]\n"
                    "       (the second form needs -DRTPACK_WITH_EMBREE=ON)\n");
    return 1;
}
