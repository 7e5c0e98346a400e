/* md2.c - Quake II MD2 vertex-animated models.
 *
 * Layout (little-endian, id Software's Quake II source, qfiles.h):
 *   header, 17 int32 (68 bytes):
 *     ident "IDP2", version 8, skinwidth, skinheight, framesize,
 *     num_skins, num_xyz, num_st, num_tris, num_glcmds, num_frames,
 *     ofs_skins, ofs_st, ofs_tris, ofs_frames, ofs_glcmds, ofs_end
 *   skins:     num_skins  x 64-byte names
 *   st:        num_st     x (int16 s, int16 t)
 *   triangles: num_tris   x (uint16 index_xyz[3], uint16 index_st[3])
 *   frames:    num_frames x framesize bytes:
 *                float scale[3], float translate[3], char name[16],
 *                num_xyz x (uint8 v[3], uint8 lightnormalindex)
 *   glcmds:    num_glcmds x int32
 * A vertex is v * scale + translate. framesize must be 40 + 4 * num_xyz.
 *
 * Everything is validated before use: counts non-negative, every section's
 * [offset, offset + count * size) inside the file (subtraction form,
 * overflow-checked products), ofs_end not past the end of the file, vertex
 * indices < num_xyz, texture indices < num_st, scale / translate finite.
 *
 * Axes: Quake models are +Z up, facing +X, +Y to their left; the .rtpack
 * frame is +Y up (FORMAT.md), as glTF, whose models face +Z. The import
 * rotates every vertex by (x, y, z) -> (y, z, x): up Z becomes Y, forward
 * X becomes Z, left Y becomes X. That is a cyclic permutation of the axes,
 * a proper rotation (determinant +1, 120 degrees about (1, 1, 1)), so
 * handedness and winding are kept: the file's winding stays (Quake II draws
 * clockwise front faces). Players' automatic views (+Y up, looking from +Z)
 * then show the model standing and facing them. verify --source and
 * rtplay --reference re-import through this same code, so they compare in
 * the rotated frame. No normals (the 162-entry anorms table is not
 * embedded), no skins or texture coordinates.
 *
 * Animations: frame names carry a group name followed by a number
 * ("stand01".."stand40", "run1".."run6"); a group is a run of consecutive
 * frames whose names agree once trailing digits are stripped.
 * opt->animation selects a group by name or by decimal index; NULL takes
 * all frames. opt->frames, when set, resamples the selection to that many
 * frames by linear interpolation between key frames (as MD2 players do).
 * Timing: opt->fps, else 10 fps, the rate of Quake II's server frames that
 * MD2 animations are authored for (one key frame per 0.1 s tick).
 */
#include "rtp_import.h"

#include "rtp_file.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MD2_HEADER_SIZE 68
#define MD2_FRAME_HEADER 40
#define MD2_DEFAULT_FPS 10.0

/* Where source axis k (x, y, z) goes in the output: (x, y, z) -> (y, z, x),
 * i.e. out = (src y, src z, src x); see the header comment. */
static const int md2_axis_dst[3] = {2, 0, 1};

static uint32_t rd_u32(const uint8_t *p) { return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24; }
static uint16_t rd_u16(const uint8_t *p) { return (uint16_t)(p[0] | p[1] << 8); }
static float rd_f32(const uint8_t *p)
{
    uint32_t u = rd_u32(p);
    float f;
    memcpy(&f, &u, sizeof f);
    return f;
}

enum { H_IDENT, H_VERSION, H_SKINW, H_SKINH, H_FRAMESIZE, H_NSKINS, H_NXYZ, H_NST, H_NTRIS, H_NGLCMDS, H_NFRAMES,
       H_OFS_SKINS, H_OFS_ST, H_OFS_TRIS, H_OFS_FRAMES, H_OFS_GLCMDS, H_OFS_END, H_COUNT };

static const char *const header_names[H_COUNT] = {
    "ident", "version", "skinwidth", "skinheight", "framesize", "num_skins", "num_xyz", "num_st", "num_tris",
    "num_glcmds", "num_frames", "ofs_skins", "ofs_st", "ofs_tris", "ofs_frames", "ofs_glcmds", "ofs_end"};

/* Group name of a frame: its name up to the NUL (16 bytes at most), minus
 * trailing digits. */
static size_t group_len(const uint8_t *name16)
{
    size_t n = 0;
    while (n < 16 && name16[n]) n++;
    while (n > 0 && name16[n - 1] >= '0' && name16[n - 1] <= '9') n--;
    return n;
}

static int check_section(const char *path, uint64_t ofs, uint64_t count, uint64_t elem, uint64_t limit,
                         const char *what, rtp_error *err)
{
    uint64_t len;
    if (!rtp_mul_ok(count, elem, &len) || !rtp_range_ok(ofs, len, limit)) {
        rtp_fail(err, RTP_ERR_INVALID, "%s: %s section (offset %llu, %llu x %llu bytes) lies outside the %llu bytes of data",
                 path, what, (unsigned long long)ofs, (unsigned long long)count, (unsigned long long)elem,
                 (unsigned long long)limit);
        return 0;
    }
    return 1;
}

static int is_decimal(const char *s)
{
    if (!*s) return 0;
    for (; *s; s++)
        if (*s < '0' || *s > '9') return 0;
    return 1;
}

static rtp_status parse_md2(const char *path, const uint8_t *d, size_t size, const rtp_import_options *opt,
                            rtp_scene *scene, rtp_error *err)
{
    if (size < MD2_HEADER_SIZE)
        return rtp_fail(err, RTP_ERR_INVALID, "%s: %zu bytes is too short for an MD2 header (68 bytes)", path, size);
    if (memcmp(d, "IDP2", 4) != 0) return rtp_fail(err, RTP_ERR_INVALID, "%s: not an MD2 file (ident is not \"IDP2\")", path);
    int64_t h[H_COUNT];
    for (int i = 0; i < H_COUNT; i++) h[i] = (int32_t)rd_u32(d + 4 * i);
    if (h[H_VERSION] != 8)
        return rtp_fail(err, RTP_ERR_UNSUPPORTED, "%s: MD2 version %lld (only 8 is defined)", path, (long long)h[H_VERSION]);
    for (int i = H_FRAMESIZE; i < H_COUNT; i++)
        if (h[i] < 0)
            return rtp_fail(err, RTP_ERR_INVALID, "%s: header field %s is negative (%lld)", path, header_names[i],
                            (long long)h[i]);
    uint64_t end = (uint64_t)h[H_OFS_END];
    if (end > size)
        return rtp_fail(err, RTP_ERR_INVALID, "%s: truncated: ofs_end says %llu bytes, the file has %zu", path,
                        (unsigned long long)end, size);
    if (end < MD2_HEADER_SIZE)
        return rtp_fail(err, RTP_ERR_INVALID, "%s: ofs_end %llu is inside the header", path, (unsigned long long)end);
    uint64_t nxyz = (uint64_t)h[H_NXYZ], ntris = (uint64_t)h[H_NTRIS], nframes = (uint64_t)h[H_NFRAMES];
    uint64_t nst = (uint64_t)h[H_NST];
    if (nframes == 0) return rtp_fail(err, RTP_ERR_INVALID, "%s: num_frames is 0", path);
    if (nxyz == 0) return rtp_fail(err, RTP_ERR_INVALID, "%s: num_xyz is 0", path);
    uint64_t fsize = (uint64_t)h[H_FRAMESIZE];
    if (fsize != MD2_FRAME_HEADER + 4 * nxyz)
        return rtp_fail(err, RTP_ERR_INVALID, "%s: framesize %llu does not match num_xyz %llu (expected %llu)", path,
                        (unsigned long long)fsize, (unsigned long long)nxyz,
                        (unsigned long long)(MD2_FRAME_HEADER + 4 * nxyz));
    if (!check_section(path, (uint64_t)h[H_OFS_SKINS], (uint64_t)h[H_NSKINS], 64, end, "skins", err) ||
        !check_section(path, (uint64_t)h[H_OFS_ST], nst, 4, end, "texture coordinate", err) ||
        !check_section(path, (uint64_t)h[H_OFS_TRIS], ntris, 12, end, "triangle", err) ||
        !check_section(path, (uint64_t)h[H_OFS_FRAMES], nframes, fsize, end, "frame", err) ||
        !check_section(path, (uint64_t)h[H_OFS_GLCMDS], (uint64_t)h[H_NGLCMDS], 4, end, "glcmds", err))
        return err ? err->code : RTP_ERR_INVALID;
    /* Both fit in the file, so below 2^32 and the products below fit size_t. */

    const uint8_t *tris = d + h[H_OFS_TRIS];
    for (uint64_t t = 0; t < ntris; t++) {
        for (int k = 0; k < 3; k++) {
            uint16_t vi = rd_u16(tris + t * 12 + 2 * k), si = rd_u16(tris + t * 12 + 6 + 2 * k);
            if (vi >= nxyz)
                return rtp_fail(err, RTP_ERR_INVALID, "%s: triangle %llu: vertex index %u out of range (num_xyz %llu)", path,
                                (unsigned long long)t, vi, (unsigned long long)nxyz);
            if (nst && si >= nst)
                return rtp_fail(err, RTP_ERR_INVALID, "%s: triangle %llu: texture index %u out of range (num_st %llu)", path,
                                (unsigned long long)t, si, (unsigned long long)nst);
        }
    }

    /* Animation groups. */
    const uint8_t *frames = d + h[H_OFS_FRAMES];
    uint64_t sel_first = 0, sel_count = nframes;
    char sel_name[17] = "";
    if (opt && opt->animation) {
        uint64_t want = UINT64_MAX;
        if (is_decimal(opt->animation) && strlen(opt->animation) < 10) want = strtoull(opt->animation, NULL, 10);
        uint64_t gi = 0, found = 0;
        char avail[400] = "";
        for (uint64_t f = 0; f < nframes && !found;) {
            const uint8_t *nm = frames + f * fsize + 24;
            size_t gl = group_len(nm);
            uint64_t g = f + 1;
            while (g < nframes) {
                const uint8_t *nm2 = frames + g * fsize + 24;
                if (group_len(nm2) != gl || memcmp(nm, nm2, gl) != 0) break;
                g++;
            }
            int name_match = strlen(opt->animation) == gl && memcmp(opt->animation, nm, gl) == 0;
            if (name_match || gi == want) {
                found = 1;
                sel_first = f;
                sel_count = g - f;
                memcpy(sel_name, nm, gl);
                sel_name[gl] = 0;
                for (size_t i = 0; i < gl; i++)
                    if ((unsigned char)sel_name[i] < 0x20 || (unsigned char)sel_name[i] >= 0x7f) sel_name[i] = '?';
            } else {
                size_t l = strlen(avail);
                if (l + gl + 4 < sizeof avail) {
                    snprintf(avail + l, sizeof avail - l, "%s%.*s", l ? ", " : "", (int)gl, (const char *)nm);
                    for (size_t i = l; avail[i]; i++)
                        if ((unsigned char)avail[i] < 0x20 || (unsigned char)avail[i] >= 0x7f) avail[i] = '?';
                }
            }
            gi++;
            f = g;
        }
        if (!found)
            return rtp_fail(err, RTP_ERR_USAGE, "%s: no animation '%s' (groups: %s)", path, opt->animation, avail);
    }

    uint64_t out_frames = opt && opt->frames ? opt->frames : sel_count;
    double fps = opt && opt->fps > 0 ? opt->fps : MD2_DEFAULT_FPS;
    uint64_t floats;
    if (!rtp_mul_ok(out_frames, nxyz * 3, &floats) || floats > SIZE_MAX / sizeof(float) || out_frames > UINT32_MAX)
        return rtp_fail(err, RTP_ERR_INVALID, "%s: %llu frames of %llu vertices is too large", path,
                        (unsigned long long)out_frames, (unsigned long long)nxyz);

    /* Object name: the file name without directory and extension. */
    const char *base = strrchr(path, '/');
    base = base ? base + 1 : path;
    size_t bl = strlen(base);
    const char *dot = strrchr(base, '.');
    if (dot && dot != base) bl = (size_t)(dot - base);
    char oname[300];
    snprintf(oname, sizeof oname, "%.*s%s%s", (int)(bl < 200 ? bl : 200), base, sel_name[0] ? ":" : "", sel_name);
    rtp_object *o = rtp_scene_add_object(scene, oname);
    if (!o) return rtp_fail(err, RTP_ERR_NOMEM, "%s: out of memory", path);
    o->vertex_count = (uint32_t)nxyz;
    o->triangle_count = (uint32_t)ntris;
    o->indices = malloc(ntris * 3 * sizeof(uint32_t) + 1);
    o->positions = malloc((size_t)floats * sizeof(float) + 1);
    if (!o->indices || !o->positions) return rtp_fail(err, RTP_ERR_NOMEM, "%s: out of memory", path);
    for (uint64_t t = 0; t < ntris; t++)
        for (int k = 0; k < 3; k++) o->indices[t * 3 + k] = rd_u16(tris + t * 12 + 2 * k);

    for (uint64_t of = 0; of < out_frames; of++) {
        /* Source position: key frame index (possibly fractional when resampling). */
        double src = out_frames > 1 ? (double)of * (double)(sel_count - 1) / (double)(out_frames - 1) : 0.0;
        uint64_t k0 = (uint64_t)src;
        if (k0 >= sel_count) k0 = sel_count - 1;
        uint64_t k1 = k0 + 1 < sel_count ? k0 + 1 : k0;
        double w = src - (double)k0;
        float *dst = o->positions + of * nxyz * 3;
        for (int pass = 0; pass < 2; pass++) {
            uint64_t kf = pass ? k1 : k0;
            const uint8_t *fr = frames + (sel_first + kf) * fsize;
            float scale[3], trans[3];
            for (int k = 0; k < 3; k++) {
                scale[k] = rd_f32(fr + 4 * k);
                trans[k] = rd_f32(fr + 12 + 4 * k);
                if (!isfinite(scale[k]) || !isfinite(trans[k]))
                    return rtp_fail(err, RTP_ERR_INVALID, "%s: frame %llu: scale or translate is not finite", path,
                                    (unsigned long long)(sel_first + kf));
            }
            const uint8_t *vx = fr + MD2_FRAME_HEADER;
            for (uint64_t v = 0; v < nxyz; v++)
                for (int k = 0; k < 3; k++) {
                    float p = (float)vx[v * 4 + k] * scale[k] + trans[k];
                    if (!isfinite(p))
                        return rtp_fail(err, RTP_ERR_INVALID, "%s: frame %llu: vertex %llu decodes to a non-finite position",
                                        path, (unsigned long long)(sel_first + kf), (unsigned long long)v);
                    float *q = dst + v * 3 + md2_axis_dst[k];
                    if (pass == 0)
                        *q = p;
                    else if (w > 0)
                        *q = (float)(*q + (p - *q) * w);
                }
            if (w <= 0) break;
        }
    }
    scene->frame_count = (uint32_t)out_frames;
    double span = (double)(sel_count > 1 ? sel_count - 1 : 1) / fps;
    scene->seconds_per_frame = out_frames > 1 ? span / (double)(out_frames - 1) : 1.0 / fps;
    return RTP_OK;
}

rtp_status rtp_import_md2(const char *path, const rtp_import_options *opt, rtp_scene *scene, rtp_error *err)
{
    uint8_t *data;
    size_t size;
    rtp_status st = rtp_read_file(path, &data, &size, err);
    if (st) return st;
    st = parse_md2(path, data, size, opt, scene, err);
    free(data);
    return st;
}
