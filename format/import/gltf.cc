/* gltf.cc - glTF 2.0 reader (.gltf with external or data-URI buffers, .glb,
 * KHR_draco_mesh_compression) producing world-space frames sampled from one
 * animation: rigid node animation, skins and morph targets.
 *
 * This is the one translation unit that compiles tinygltf's implementation.
 * tinygltf parses the JSON, loads and size-checks the buffers; everything it
 * does not validate is checked here: every accessor is read by our own code
 * (component types, normalized, byteStride, byteOffset, sparse) with each
 * range written in subtraction form, and min/max are never trusted.
 *
 * Why tinygltf's own Draco path (TINYGLTF_ENABLE_DRACO) is switched off in
 * this TU and Draco primitives are decoded below instead: in tinygltf 2.7.0
 * ParseDracoExtension indexes bufferViews/buffers with unchecked numbers from
 * the file, dereferences a NULL attribute when an attribute id is unknown,
 * ignores its own failure (the accessors then silently read as zeros), and
 * writes Draco's stride into the new bufferView while packing the data with
 * the accessor's component size (wrong for any non-float attribute). Its
 * mesh-level check "indices accessor must have a bufferView" would reject
 * Draco primitives when the decoder is off, so before handing the JSON to
 * tinygltf we move a Draco primitive's "indices" into its extension object
 * (key "rtp_indices"); the decoded faces replace it.
 *
 * The namespace is renamed (tinygltf -> rtp_tinygltf) because CMake's
 * TinyGLTF::TinyGLTF target also links Debian's libtinygltf.so, which was
 * built without Draco: identical mangled names from two builds of the header
 * would otherwise interpose on each other at run time.
 *
 * Sampling rules (documented for rtp_import_gltf's callers):
 *   frames = opt->frames if nonzero, else round(duration * fps) + 1, fps =
 *   opt->fps or 30; without an animation (or one of zero duration) 1 frame.
 *   Frame f is sampled at t0 + f * seconds_per_frame, where [t0, t1] is the
 *   range of the animation's sampler inputs and seconds_per_frame = 1 / fps,
 *   or (t1 - t0) / (frames - 1) when opt->frames is given.
 */
#define tinygltf rtp_tinygltf
#define TINYGLTF_IMPLEMENTATION
#define TINYGLTF_NO_STB_IMAGE
#define TINYGLTF_NO_STB_IMAGE_WRITE
#define TINYGLTF_NO_EXTERNAL_IMAGE
#undef TINYGLTF_ENABLE_DRACO
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wshadow"
#pragma GCC diagnostic ignored "-Wextra"
#pragma GCC diagnostic ignored "-Wall"
#include <tiny_gltf.h>
#pragma GCC diagnostic pop

#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wshadow"
#include <draco/compression/decode.h>
#include <draco/core/decoder_buffer.h>
#pragma GCC diagnostic pop

#include "rtp_file.h"
#include "rtp_import.h"

#include <algorithm>
#include <cerrno>
#include <climits>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <new>
#include <string>
#include <vector>

namespace tg = rtp_tinygltf;

namespace {

/* Elements of an accessor that has no bufferView (zeros, possibly sparse):
 * the only accessor size not bounded by the bytes of the file. */
constexpr size_t MAX_VIRTUAL_ELEMENTS = size_t(1) << 26;
constexpr uint32_t MAX_FRAMES = 1000000;

struct Fail {
    rtp_status code;
    std::string msg;
};

[[noreturn]] __attribute__((format(printf, 2, 3))) void fail(rtp_status code, const char *fmt, ...)
{
    char buf[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    throw Fail{code, buf};
}

/* ---- small linear algebra (column-major 4x4, as glTF stores matrices) --- */

struct Mat4 {
    double m[16];
};

Mat4 identity()
{
    Mat4 r{};
    r.m[0] = r.m[5] = r.m[10] = r.m[15] = 1;
    return r;
}

Mat4 mul(const Mat4 &a, const Mat4 &b)
{
    Mat4 r{};
    for (int c = 0; c < 4; c++)
        for (int rr = 0; rr < 4; rr++) {
            double s = 0;
            for (int k = 0; k < 4; k++) s += a.m[k * 4 + rr] * b.m[c * 4 + k];
            r.m[c * 4 + rr] = s;
        }
    return r;
}

Mat4 trs(const double t[3], const double q[4], const double s[3])
{
    double x = q[0], y = q[1], z = q[2], w = q[3];
    Mat4 r{};
    r.m[0] = (1 - 2 * (y * y + z * z)) * s[0];
    r.m[1] = (2 * (x * y + z * w)) * s[0];
    r.m[2] = (2 * (x * z - y * w)) * s[0];
    r.m[4] = (2 * (x * y - z * w)) * s[1];
    r.m[5] = (1 - 2 * (x * x + z * z)) * s[1];
    r.m[6] = (2 * (y * z + x * w)) * s[1];
    r.m[8] = (2 * (x * z + y * w)) * s[2];
    r.m[9] = (2 * (y * z - x * w)) * s[2];
    r.m[10] = (1 - 2 * (x * x + y * y)) * s[2];
    r.m[12] = t[0];
    r.m[13] = t[1];
    r.m[14] = t[2];
    r.m[15] = 1;
    return r;
}

double det3(const double *m)
{
    return m[0] * (m[5] * m[10] - m[6] * m[9]) - m[4] * (m[1] * m[10] - m[2] * m[9]) +
           m[8] * (m[1] * m[6] - m[2] * m[5]);
}

/* Normal matrix: the cofactor matrix of the upper 3x3 (= det * inverse
 * transpose), signed so that it points like the inverse transpose. Defined
 * for singular matrices too (zero scale), where the inverse is not. Output
 * row-major 3x3. */
void normal_matrix(const double *m, double out[9])
{
    auto a = [&](int r, int c) { return m[c * 4 + r]; };
    double c00 = a(1, 1) * a(2, 2) - a(1, 2) * a(2, 1);
    double c01 = a(1, 2) * a(2, 0) - a(1, 0) * a(2, 2);
    double c02 = a(1, 0) * a(2, 1) - a(1, 1) * a(2, 0);
    double c10 = a(0, 2) * a(2, 1) - a(0, 1) * a(2, 2);
    double c11 = a(0, 0) * a(2, 2) - a(0, 2) * a(2, 0);
    double c12 = a(0, 1) * a(2, 0) - a(0, 0) * a(2, 1);
    double c20 = a(0, 1) * a(1, 2) - a(0, 2) * a(1, 1);
    double c21 = a(0, 2) * a(1, 0) - a(0, 0) * a(1, 2);
    double c22 = a(0, 0) * a(1, 1) - a(0, 1) * a(1, 0);
    double sg = det3(m) < 0 ? -1.0 : 1.0;
    double r[9] = {c00, c01, c02, c10, c11, c12, c20, c21, c22};
    for (int i = 0; i < 9; i++) out[i] = sg * r[i];
}

void quat_normalize(double q[4])
{
    double n = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    if (n > 0)
        for (int i = 0; i < 4; i++) q[i] /= n;
    else {
        q[0] = q[1] = q[2] = 0;
        q[3] = 1;
    }
}

/* Shortest-path spherical interpolation of unit quaternions (x, y, z, w). */
void slerp(const double *a0, const double *b0, double s, double out[4])
{
    double a[4] = {a0[0], a0[1], a0[2], a0[3]}, b[4] = {b0[0], b0[1], b0[2], b0[3]};
    quat_normalize(a);
    quat_normalize(b);
    double d = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3];
    if (d < 0) {
        d = -d;
        for (int i = 0; i < 4; i++) b[i] = -b[i];
    }
    double ka, kb;
    if (d > 0.9999995) {
        ka = 1 - s;
        kb = s;
    } else {
        double th = std::acos(d), st = std::sin(th);
        ka = std::sin((1 - s) * th) / st;
        kb = std::sin(s * th) / st;
    }
    for (int i = 0; i < 4; i++) out[i] = ka * a[i] + kb * b[i];
    quat_normalize(out);
}

/* ---- the import context -------------------------------------------------- */

struct Attr {
    std::vector<float> v;  // count * comps
    int comps = 0;
    size_t count = 0;
};

struct Ctx {
    const char *path;
    tg::Model model;
    rtp_scene *scene;
    const rtp_import_options *opt;
    uint64_t input_bytes = 0; /* the .gltf/.glb and its buffers: bounds virtual accessors */
};

int type_comps(int type, int *cols)
{
    *cols = 1;
    switch (type) {
    case TINYGLTF_TYPE_SCALAR: return 1;
    case TINYGLTF_TYPE_VEC2: return 2;
    case TINYGLTF_TYPE_VEC3: return 3;
    case TINYGLTF_TYPE_VEC4: return 4;
    case TINYGLTF_TYPE_MAT2: *cols = 2; return 4;
    case TINYGLTF_TYPE_MAT3: *cols = 3; return 9;
    case TINYGLTF_TYPE_MAT4: *cols = 4; return 16;
    default: return 0;
    }
}

int component_size(int ct)
{
    switch (ct) {
    case TINYGLTF_COMPONENT_TYPE_BYTE:
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return 1;
    case TINYGLTF_COMPONENT_TYPE_SHORT:
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: return 2;
    case TINYGLTF_COMPONENT_TYPE_INT:
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT:
    case TINYGLTF_COMPONENT_TYPE_FLOAT: return 4;
    default: return 0;
    }
}

/* One component, with the spec's normalization rules for integers. */
double read_component(const uint8_t *p, int ct, bool normalized)
{
    switch (ct) {
    case TINYGLTF_COMPONENT_TYPE_BYTE: {
        int8_t v;
        memcpy(&v, p, 1);
        return normalized ? std::max(v / 127.0, -1.0) : v;
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return normalized ? p[0] / 255.0 : p[0];
    case TINYGLTF_COMPONENT_TYPE_SHORT: {
        int16_t v;
        memcpy(&v, p, 2);
        return normalized ? std::max(v / 32767.0, -1.0) : v;
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
        uint16_t v;
        memcpy(&v, p, 2);
        return normalized ? v / 65535.0 : v;
    }
    case TINYGLTF_COMPONENT_TYPE_INT: {
        int32_t v;
        memcpy(&v, p, 4);
        return normalized ? std::max(v / 2147483647.0, -1.0) : v;
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: {
        uint32_t v;
        memcpy(&v, p, 4);
        return normalized ? v / 4294967295.0 : v;
    }
    default: {
        float v;
        memcpy(&v, p, 4);
        return v;
    }
    }
}

/* Byte layout of one element: matrices of 1- and 2-byte components pad each
 * column to 4 bytes (glTF 2.0, "Data Alignment"). */
struct Layout {
    int comps, cols, rows, cs;
    size_t col_bytes, elem_bytes;
};

Layout layout_of(const Ctx &c, const tg::Accessor &a, int ai, const std::string &where)
{
    Layout l{};
    l.comps = type_comps(a.type, &l.cols);
    l.cs = component_size(a.componentType);
    if (l.comps == 0) fail(RTP_ERR_INVALID, "%s: %s: accessor %d: invalid type %d", c.path, where.c_str(), ai, a.type);
    if (l.cs == 0)
        fail(RTP_ERR_INVALID, "%s: %s: accessor %d: invalid componentType %d", c.path, where.c_str(), ai,
             a.componentType);
    l.rows = l.comps / l.cols;
    l.col_bytes = size_t(l.rows) * l.cs;
    if (l.cols > 1) l.col_bytes = (l.col_bytes + 3) & ~size_t(3);
    l.elem_bytes = l.col_bytes * l.cols;
    return l;
}

/* Resolves [offset, offset + need) of a bufferView to a pointer, checking the
 * view against its buffer and the range against the view. */
const uint8_t *view_range(const Ctx &c, int vi, size_t offset, uint64_t need, int ai, const std::string &where,
                          size_t *stride_out)
{
    const tg::Model &m = c.model;
    if (vi < 0 || size_t(vi) >= m.bufferViews.size())
        fail(RTP_ERR_INVALID, "%s: %s: accessor %d: bufferView %d does not exist (%zu bufferViews)", c.path,
             where.c_str(), ai, vi, m.bufferViews.size());
    const tg::BufferView &v = m.bufferViews[size_t(vi)];
    if (v.buffer < 0 || size_t(v.buffer) >= m.buffers.size())
        fail(RTP_ERR_INVALID, "%s: %s: accessor %d: bufferView %d: buffer %d does not exist (%zu buffers)", c.path,
             where.c_str(), ai, vi, v.buffer, m.buffers.size());
    const tg::Buffer &b = m.buffers[size_t(v.buffer)];
    if (!rtp_range_ok(v.byteOffset, v.byteLength, b.data.size()))
        fail(RTP_ERR_INVALID,
             "%s: %s: accessor %d: bufferView %d (byteOffset %zu, byteLength %zu) lies outside buffer %d (%zu bytes)",
             c.path, where.c_str(), ai, vi, v.byteOffset, v.byteLength, v.buffer, b.data.size());
    if (!rtp_range_ok(offset, need, v.byteLength))
        fail(RTP_ERR_INVALID,
             "%s: %s: accessor %d: %llu bytes at byteOffset %zu lie outside bufferView %d (byteLength %zu)", c.path,
             where.c_str(), ai, (unsigned long long)need, offset, vi, v.byteLength);
    if (stride_out) *stride_out = v.byteStride;
    return b.data.data() + v.byteOffset + offset;
}

/* Visits every element of accessor ai (dense part, then sparse
 * substitutions): store(element, component, raw pointer). Elements with
 * neither bufferView nor sparse entry are left to the caller's zeros. */
/* The dense part of an accessor with a bufferView: checks stride, count and
 * range against the view (before anything is sized by count) and returns
 * its first element. */
const uint8_t *dense_range(const Ctx &c, const tg::Accessor &a, int ai, const std::string &where, const Layout &l,
                           size_t *stride_out)
{
    size_t stride = 0;
    view_range(c, a.bufferView, 0, 0, ai, where, &stride);
    if (stride == 0) stride = l.elem_bytes;
    if (stride < l.elem_bytes)
        fail(RTP_ERR_INVALID, "%s: %s: accessor %d: byteStride %zu is smaller than the element (%zu bytes)", c.path,
             where.c_str(), ai, stride, l.elem_bytes);
    uint64_t need;
    if (!rtp_mul_ok(stride, a.count - 1, &need) || !rtp_add_ok(need, l.elem_bytes, &need))
        fail(RTP_ERR_INVALID, "%s: %s: accessor %d: count %zu overflows", c.path, where.c_str(), ai, a.count);
    *stride_out = stride;
    return view_range(c, a.bufferView, a.byteOffset, need, ai, where, nullptr);
}

/* Called before an accessor's output is allocated: a count that its
 * bufferView cannot hold fails here as invalid input, not later as out of
 * memory. */
void check_accessor_size(const Ctx &c, const tg::Accessor &a, int ai, const std::string &where, const Layout &l)
{
    size_t stride;
    if (a.bufferView >= 0 && a.count > 0) (void)dense_range(c, a, ai, where, l, &stride);
}

template <class F>
void visit_accessor(const Ctx &c, int ai, const std::string &where, const Layout &l, F &&store)
{
    const tg::Accessor &a = c.model.accessors[size_t(ai)];
    if (a.bufferView >= 0 && a.count > 0) {
        size_t stride = 0;
        const uint8_t *base = dense_range(c, a, ai, where, l, &stride);
        for (size_t e = 0; e < a.count; e++) {
            const uint8_t *p = base + e * stride;
            for (int col = 0; col < l.cols; col++)
                for (int r = 0; r < l.rows; r++) store(e, col * l.rows + r, p + col * l.col_bytes + size_t(r) * l.cs);
        }
    }
    if (a.sparse.isSparse) {
        int n = a.sparse.count;
        if (n < 1 || size_t(n) > a.count)
            fail(RTP_ERR_INVALID, "%s: %s: accessor %d: sparse count %d outside [1, %zu]", c.path, where.c_str(), ai, n,
                 a.count);
        int ict = a.sparse.indices.componentType;
        int ics = component_size(ict);
        if (ict != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE && ict != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
            ict != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT)
            fail(RTP_ERR_INVALID, "%s: %s: accessor %d: sparse indices componentType %d is not unsigned", c.path,
                 where.c_str(), ai, ict);
        if (a.sparse.indices.byteOffset < 0 || a.sparse.values.byteOffset < 0)
            fail(RTP_ERR_INVALID, "%s: %s: accessor %d: negative sparse byteOffset", c.path, where.c_str(), ai);
        std::string w = where + " (sparse indices)";
        const uint8_t *ip = view_range(c, a.sparse.indices.bufferView, size_t(a.sparse.indices.byteOffset),
                                       uint64_t(n) * ics, ai, w, nullptr);
        w = where + " (sparse values)";
        const uint8_t *vp = view_range(c, a.sparse.values.bufferView, size_t(a.sparse.values.byteOffset),
                                       uint64_t(n) * l.elem_bytes, ai, w, nullptr);
        for (int i = 0; i < n; i++) {
            uint64_t idx = uint64_t(read_component(ip + size_t(i) * ics, ict, false));
            if (idx >= a.count)
                fail(RTP_ERR_INVALID, "%s: %s: accessor %d: sparse index %llu at entry %d >= count %zu", c.path,
                     where.c_str(), ai, (unsigned long long)idx, i, a.count);
            const uint8_t *p = vp + size_t(i) * l.elem_bytes;
            for (int col = 0; col < l.cols; col++)
                for (int r = 0; r < l.rows; r++)
                    store(size_t(idx), col * l.rows + r, p + col * l.col_bytes + size_t(r) * l.cs);
        }
    }
}

const tg::Accessor &get_accessor(const Ctx &c, int ai, const std::string &where)
{
    if (ai < 0 || size_t(ai) >= c.model.accessors.size())
        fail(RTP_ERR_INVALID, "%s: %s: accessor %d does not exist (%zu accessors)", c.path, where.c_str(), ai,
             c.model.accessors.size());
    const tg::Accessor &a = c.model.accessors[size_t(ai)];
    /* Without a bufferView the elements are zeros (plus sparse entries): the
     * only count the file's bytes do not bound, so it is bounded by them
     * here (one element per input byte is far beyond any real use), and by
     * MAX_VIRTUAL_ELEMENTS. */
    uint64_t virt = std::min<uint64_t>(MAX_VIRTUAL_ELEMENTS, c.input_bytes);
    if (a.bufferView < 0 && a.count > virt)
        fail(RTP_ERR_INVALID, "%s: %s: accessor %d: count %zu without a bufferView (at most %llu: one per byte of the input)",
             c.path, where.c_str(), ai, a.count, (unsigned long long)virt);
    return a;
}

/* Reads accessor ai as floats. want_comps (0 = any) must match its type;
 * every value must be finite. */
Attr read_float(const Ctx &c, int ai, const std::string &where, int want_comps)
{
    const tg::Accessor &a = get_accessor(c, ai, where);
    Layout l = layout_of(c, a, ai, where);
    if (want_comps && l.comps != want_comps)
        fail(RTP_ERR_INVALID, "%s: %s: accessor %d has %d components per element, expected %d", c.path,
             where.c_str(), ai, l.comps, want_comps);
    check_accessor_size(c, a, ai, where, l);
    Attr out;
    out.comps = l.comps;
    out.count = a.count;
    out.v.assign(a.count * size_t(l.comps), 0.0f);
    int ct = a.componentType;
    bool norm = a.normalized;
    visit_accessor(c, ai, where, l, [&](size_t e, int k, const uint8_t *p) {
        out.v[e * size_t(l.comps) + size_t(k)] = float(read_component(p, ct, norm));
    });
    for (size_t i = 0; i < out.v.size(); i++)
        if (!std::isfinite(out.v[i]))
            fail(RTP_ERR_INVALID, "%s: %s: accessor %d: element %zu has a non-finite value", c.path, where.c_str(), ai,
                 i / size_t(l.comps));
    return out;
}

/* Reads an unsigned integer accessor (indices, joints). */
std::vector<uint32_t> read_uint(const Ctx &c, int ai, const std::string &where, int want_comps)
{
    const tg::Accessor &a = get_accessor(c, ai, where);
    Layout l = layout_of(c, a, ai, where);
    int ct = a.componentType;
    if (ct != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE && ct != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
        ct != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT)
        fail(RTP_ERR_INVALID, "%s: %s: accessor %d: componentType %d is not an unsigned integer type", c.path,
             where.c_str(), ai, ct);
    if (l.comps != want_comps)
        fail(RTP_ERR_INVALID, "%s: %s: accessor %d has %d components per element, expected %d", c.path,
             where.c_str(), ai, l.comps, want_comps);
    check_accessor_size(c, a, ai, where, l);
    std::vector<uint32_t> out(a.count * size_t(l.comps), 0);
    visit_accessor(c, ai, where, l, [&](size_t e, int k, const uint8_t *p) {
        out[e * size_t(l.comps) + size_t(k)] = uint32_t(read_component(p, ct, false));
    });
    return out;
}

/* ---- Draco primitives ---------------------------------------------------- */

struct DracoData {
    bool present = false;
    std::vector<uint32_t> indices;
    uint32_t num_points = 0;
    std::map<std::string, Attr> attrs;
};

double draco_normalize(double v, int ct)
{
    switch (ct) {
    case TINYGLTF_COMPONENT_TYPE_BYTE: return std::max(v / 127.0, -1.0);
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return v / 255.0;
    case TINYGLTF_COMPONENT_TYPE_SHORT: return std::max(v / 32767.0, -1.0);
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: return v / 65535.0;
    default: return v;
    }
}

DracoData decode_draco(const Ctx &c, const tg::Primitive &prim, const std::string &where)
{
    DracoData d;
    auto it = prim.extensions.find("KHR_draco_mesh_compression");
    if (it == prim.extensions.end()) return d;
    d.present = true;
    const tg::Value &ext = it->second;
    std::string w = where + ": KHR_draco_mesh_compression";
    if (!ext.IsObject() || !ext.Has("bufferView") || !ext.Get("bufferView").IsInt() || !ext.Has("attributes") ||
        !ext.Get("attributes").IsObject())
        fail(RTP_ERR_INVALID, "%s: %s: needs an integer bufferView and an attributes object", c.path, w.c_str());
    int vi = ext.Get("bufferView").Get<int>();
    if (vi < 0 || size_t(vi) >= c.model.bufferViews.size())
        fail(RTP_ERR_INVALID, "%s: %s: bufferView %d does not exist", c.path, w.c_str(), vi);
    const tg::BufferView &bv = c.model.bufferViews[size_t(vi)];
    if (bv.buffer < 0 || size_t(bv.buffer) >= c.model.buffers.size() ||
        !rtp_range_ok(bv.byteOffset, bv.byteLength, c.model.buffers[size_t(bv.buffer)].data.size()))
        fail(RTP_ERR_INVALID, "%s: %s: bufferView %d (buffer %d, byteOffset %zu, byteLength %zu) lies outside its buffer",
             c.path, w.c_str(), vi, bv.buffer, bv.byteOffset, bv.byteLength);
    const uint8_t *bytes = c.model.buffers[size_t(bv.buffer)].data.data() + bv.byteOffset;

    draco::DecoderBuffer buf;
    buf.Init(reinterpret_cast<const char *>(bytes), bv.byteLength);
    draco::Decoder decoder;
    auto res = decoder.DecodeMeshFromBuffer(&buf);
    if (!res.ok())
        fail(RTP_ERR_INVALID, "%s: %s: Draco decoding failed: %s", c.path, w.c_str(), res.status().error_msg());
    std::unique_ptr<draco::Mesh> mesh = std::move(res).value();
    if (mesh->num_points() > UINT32_MAX / 4)
        fail(RTP_ERR_INVALID, "%s: %s: %u points", c.path, w.c_str(), mesh->num_points());
    d.num_points = mesh->num_points();
    d.indices.resize(size_t(mesh->num_faces()) * 3);
    for (draco::FaceIndex f(0); f < mesh->num_faces(); ++f) {
        const draco::Mesh::Face &face = mesh->face(f);
        for (int k = 0; k < 3; k++) {
            uint32_t v = face[k].value();
            if (v >= d.num_points)
                fail(RTP_ERR_INVALID, "%s: %s: face %u references point %u of %u", c.path, w.c_str(), f.value(), v,
                     d.num_points);
            d.indices[size_t(f.value()) * 3 + size_t(k)] = v;
        }
    }
    const tg::Value &attrs = ext.Get("attributes");
    for (const std::string &name : attrs.Keys()) {
        const tg::Value &idv = attrs.Get(name);
        if (!idv.IsInt()) fail(RTP_ERR_INVALID, "%s: %s: attribute %s: id is not an integer", c.path, w.c_str(), name.c_str());
        auto pa = prim.attributes.find(name);
        if (pa == prim.attributes.end())
            fail(RTP_ERR_INVALID, "%s: %s: attribute %s is not an attribute of the primitive", c.path, w.c_str(),
                 name.c_str());
        std::string aw = where + ": " + name;
        const tg::Accessor &acc = get_accessor(c, pa->second, aw);
        int cols;
        int comps = type_comps(acc.type, &cols);
        if (comps < 1 || comps > 4)
            fail(RTP_ERR_INVALID, "%s: %s: accessor %d: type %d cannot be Draco-compressed", c.path, aw.c_str(),
                 pa->second, acc.type);
        const draco::PointAttribute *att = mesh->GetAttributeByUniqueId(uint32_t(idv.Get<int>()));
        if (!att)
            fail(RTP_ERR_INVALID, "%s: %s: attribute %s: Draco attribute id %d not found", c.path, w.c_str(),
                 name.c_str(), idv.Get<int>());
        bool int_src = att->data_type() != draco::DT_FLOAT32 && att->data_type() != draco::DT_FLOAT64;
        bool renorm = acc.normalized && int_src && !att->normalized();
        Attr out;
        out.comps = comps;
        out.count = d.num_points;
        out.v.resize(size_t(d.num_points) * size_t(comps));
        for (uint32_t i = 0; i < d.num_points; i++) {
            double vals[4] = {0, 0, 0, 0};
            if (!att->ConvertValue<double>(att->mapped_index(draco::PointIndex(i)), int8_t(comps), vals))
                fail(RTP_ERR_INVALID, "%s: %s: attribute %s: point %u cannot be converted", c.path, w.c_str(),
                     name.c_str(), i);
            for (int k = 0; k < comps; k++) {
                double v = renorm ? draco_normalize(vals[k], acc.componentType) : vals[k];
                float fv = float(v);
                if (!std::isfinite(fv))
                    fail(RTP_ERR_INVALID, "%s: %s: attribute %s: point %u has a non-finite value", c.path, w.c_str(),
                         name.c_str(), i);
                out.v[size_t(i) * size_t(comps) + size_t(k)] = fv;
            }
        }
        d.attrs[name] = std::move(out);
    }
    return d;
}

/* ---- meshes: geometry in mesh space -------------------------------------- */

struct Prim {
    uint32_t nv = 0;
    std::vector<float> pos, nrm;          // nv*3; nrm empty when absent
    std::vector<uint32_t> tris;           // local indices
    int sets = 0;                         // JOINTS_n/WEIGHTS_n pairs
    std::vector<uint32_t> joints;         // nv * 4 * sets
    std::vector<float> weights;           // nv * 4 * sets, renormalized
    std::vector<int> joint_accessors;     // for messages
    std::vector<std::vector<float>> dpos, dnrm;  // per target, empty if absent
};

struct MeshGeom {
    bool loaded = false;
    std::vector<Prim> prims;  // triangle primitives only
    std::vector<int> prim_index;
    uint32_t nv = 0, nt = 0;
    bool normals = true;
    size_t targets = 0;
    bool skinnable = false;
};

struct Warnings {
    uint32_t skipped_modes = 0;
    uint32_t renormalized = 0;
    uint32_t zero_weights = 0;
};

void build_triangles(const Ctx &c, int mode, const std::vector<uint32_t> &idx, std::vector<uint32_t> &tris,
                     const std::string &where)
{
    size_t n = idx.size();
    if (mode == TINYGLTF_MODE_TRIANGLES) {
        if (n % 3)
            rtp_scene_warn(c.scene, "%s: %s: %zu indices is not a multiple of 3; the last %zu ignored", c.path,
                           where.c_str(), n, n % 3);
        for (size_t i = 0; i + 2 < n; i += 3) tris.insert(tris.end(), {idx[i], idx[i + 1], idx[i + 2]});
    } else if (mode == TINYGLTF_MODE_TRIANGLE_STRIP) {
        /* glTF 2.0 3.7.2.1: p_i = {v_i, v_{i+(1+i%2)}, v_{i+(2-i%2)}} */
        for (size_t i = 0; i + 2 < n; i++) {
            size_t o = i % 2;
            tris.insert(tris.end(), {idx[i], idx[i + 1 + o], idx[i + 2 - o]});
        }
    } else {
        /* TRIANGLE_FAN: p_i = {v_{i+1}, v_{i+2}, v_0} */
        for (size_t i = 0; i + 2 < n; i++) tris.insert(tris.end(), {idx[i + 1], idx[i + 2], idx[0]});
    }
}

MeshGeom &load_mesh(Ctx &c, std::vector<MeshGeom> &cache, int mi, Warnings &wn)
{
    MeshGeom &g = cache[size_t(mi)];
    if (g.loaded) return g;
    g.loaded = true;
    const tg::Mesh &mesh = c.model.meshes[size_t(mi)];
    for (size_t pi = 0; pi < mesh.primitives.size(); pi++) {
        const tg::Primitive &prim = mesh.primitives[pi];
        char wb[600];
        snprintf(wb, sizeof wb, "mesh %d '%s' primitive %zu", mi, mesh.name.c_str(), pi);
        std::string where = wb;
        int mode = prim.mode;
        if (mode == TINYGLTF_MODE_POINTS || mode == TINYGLTF_MODE_LINE || mode == TINYGLTF_MODE_LINE_LOOP ||
            mode == TINYGLTF_MODE_LINE_STRIP) {
            wn.skipped_modes++;
            continue;
        }
        if (mode != TINYGLTF_MODE_TRIANGLES && mode != TINYGLTF_MODE_TRIANGLE_STRIP &&
            mode != TINYGLTF_MODE_TRIANGLE_FAN)
            fail(RTP_ERR_INVALID, "%s: %s: invalid mode %d", c.path, where.c_str(), mode);
        DracoData dr = decode_draco(c, prim, where);
        auto attr = [&](const std::string &name, int comps, bool required, Attr *out) -> bool {
            auto di = dr.attrs.find(name);
            if (di != dr.attrs.end()) {
                if (di->second.comps != comps)
                    fail(RTP_ERR_INVALID, "%s: %s: %s has %d components, expected %d", c.path, where.c_str(),
                         name.c_str(), di->second.comps, comps);
                *out = di->second;
                return true;
            }
            auto it = prim.attributes.find(name);
            if (it == prim.attributes.end()) {
                if (required) fail(RTP_ERR_INVALID, "%s: %s: no %s attribute", c.path, where.c_str(), name.c_str());
                return false;
            }
            *out = read_float(c, it->second, where + ": " + name, comps);
            return true;
        };
        Prim p;
        Attr pos;
        attr("POSITION", 3, true, &pos);
        if (pos.count > UINT32_MAX / 4)
            fail(RTP_ERR_INVALID, "%s: %s: %zu vertices", c.path, where.c_str(), pos.count);
        p.nv = uint32_t(pos.count);
        if (dr.present && dr.num_points != p.nv)
            fail(RTP_ERR_INVALID, "%s: %s: Draco POSITION has %u points, decoded %u", c.path, where.c_str(), p.nv,
                 dr.num_points);
        p.pos = std::move(pos.v);
        auto check_count = [&](const Attr &a, const char *name) {
            if (a.count != p.nv)
                fail(RTP_ERR_INVALID, "%s: %s: %s has %zu elements, POSITION has %u", c.path, where.c_str(), name,
                     a.count, p.nv);
        };
        Attr nrm;
        if (attr("NORMAL", 3, false, &nrm)) {
            check_count(nrm, "NORMAL");
            p.nrm = std::move(nrm.v);
        }
        /* Indices. */
        std::vector<uint32_t> idx;
        int index_accessor = prim.indices;
        if (dr.present) {
            idx = dr.indices;
            if (mode != TINYGLTF_MODE_TRIANGLES)
                fail(RTP_ERR_UNSUPPORTED, "%s: %s: Draco primitive with mode %d", c.path, where.c_str(), mode);
        } else if (index_accessor >= 0) {
            idx = read_uint(c, index_accessor, where + ": indices", 1);
            for (size_t i = 0; i < idx.size(); i++)
                if (idx[i] >= p.nv)
                    fail(RTP_ERR_INVALID, "%s: %s: indices accessor %d: index %u at element %zu >= vertex count %u",
                         c.path, where.c_str(), index_accessor, idx[i], i, p.nv);
        } else {
            idx.resize(p.nv);
            for (uint32_t i = 0; i < p.nv; i++) idx[i] = i;
        }
        build_triangles(c, mode, idx, p.tris, where);
        if (p.tris.empty()) {
            rtp_scene_warn(c.scene, "%s: %s: no triangles (%zu indices, mode %d); skipped", c.path, where.c_str(),
                           idx.size(), mode);
            continue;
        }
        /* Skin influences: every JOINTS_n / WEIGHTS_n pair. */
        for (int s = 0;; s++) {
            std::string jn = "JOINTS_" + std::to_string(s), wn_ = "WEIGHTS_" + std::to_string(s);
            bool hj = prim.attributes.count(jn) != 0, hw = prim.attributes.count(wn_) != 0;
            if (!hj && !hw) break;
            if (hj != hw)
                fail(RTP_ERR_INVALID, "%s: %s: %s without %s", c.path, where.c_str(), hj ? jn.c_str() : wn_.c_str(),
                     hj ? wn_.c_str() : jn.c_str());
            std::vector<uint32_t> j;
            auto dj = dr.attrs.find(jn);
            if (dj != dr.attrs.end()) {
                for (float v : dj->second.v) j.push_back(v >= 0 && v < 4294967295.0f ? uint32_t(v) : UINT32_MAX);
                if (dj->second.comps != 4) fail(RTP_ERR_INVALID, "%s: %s: %s is not VEC4", c.path, where.c_str(), jn.c_str());
            } else {
                j = read_uint(c, prim.attributes.at(jn), where + ": " + jn, 4);
            }
            Attr w;
            attr(wn_, 4, true, &w);
            check_count(w, wn_.c_str());
            if (j.size() != size_t(p.nv) * 4)
                fail(RTP_ERR_INVALID, "%s: %s: %s has %zu elements, POSITION has %u", c.path, where.c_str(),
                     jn.c_str(), j.size() / 4, p.nv);
            p.joints.resize(size_t(p.nv) * 4 * size_t(s + 1));
            p.weights.resize(size_t(p.nv) * 4 * size_t(s + 1));
            /* Interleave per vertex: [v][set][4]. Re-pack earlier sets. */
            std::vector<uint32_t> nj(size_t(p.nv) * 4 * size_t(s + 1));
            std::vector<float> nw(nj.size());
            for (uint32_t v = 0; v < p.nv; v++) {
                for (int k = 0; k < 4 * s; k++) {
                    nj[size_t(v) * 4 * size_t(s + 1) + size_t(k)] = p.joints[size_t(v) * 4 * size_t(s) + size_t(k)];
                    nw[size_t(v) * 4 * size_t(s + 1) + size_t(k)] = p.weights[size_t(v) * 4 * size_t(s) + size_t(k)];
                }
                for (int k = 0; k < 4; k++) {
                    nj[size_t(v) * 4 * size_t(s + 1) + 4 * size_t(s) + size_t(k)] = j[size_t(v) * 4 + size_t(k)];
                    nw[size_t(v) * 4 * size_t(s + 1) + 4 * size_t(s) + size_t(k)] = w.v[size_t(v) * 4 + size_t(k)];
                }
            }
            p.joints.swap(nj);
            p.weights.swap(nw);
            p.joint_accessors.push_back(dj != dr.attrs.end() ? -1 : prim.attributes.at(jn));
            p.sets = s + 1;
        }
        if (p.sets) {
            size_t k = size_t(p.sets) * 4;
            for (uint32_t v = 0; v < p.nv; v++) {
                float *w = &p.weights[size_t(v) * k];
                double sum = 0;
                for (size_t i = 0; i < k; i++) sum += w[i];
                if (!(sum > 0)) {
                    wn.zero_weights++;
                    continue;
                }
                if (std::fabs(sum - 1.0) > 1e-3) wn.renormalized++;
                for (size_t i = 0; i < k; i++) w[i] = float(w[i] / sum);
            }
        }
        /* Morph targets. */
        for (size_t ti = 0; ti < prim.targets.size(); ti++) {
            const auto &t = prim.targets[ti];
            std::vector<float> dp, dn;
            auto ip = t.find("POSITION");
            if (ip != t.end()) {
                Attr a = read_float(c, ip->second, where + ": target " + std::to_string(ti) + " POSITION", 3);
                check_count(a, "morph target POSITION");
                dp = std::move(a.v);
            }
            auto in = t.find("NORMAL");
            if (in != t.end() && !p.nrm.empty()) {
                Attr a = read_float(c, in->second, where + ": target " + std::to_string(ti) + " NORMAL", 3);
                check_count(a, "morph target NORMAL");
                dn = std::move(a.v);
            }
            p.dpos.push_back(std::move(dp));
            p.dnrm.push_back(std::move(dn));
        }
        g.targets = std::max(g.targets, prim.targets.size());
        uint64_t nv_total = uint64_t(g.nv) + p.nv, nt_total = uint64_t(g.nt) + p.tris.size() / 3;
        if (nv_total > UINT32_MAX / 4 || nt_total > UINT32_MAX / 4)
            fail(RTP_ERR_INVALID, "%s: mesh %d: too many vertices or triangles", c.path, mi);
        g.nv = uint32_t(nv_total);
        g.nt = uint32_t(nt_total);
        if (p.nrm.empty()) g.normals = false;
        if (p.sets) g.skinnable = true;
        g.prims.push_back(std::move(p));
        g.prim_index.push_back(int(pi));
    }
    return g;
}

/* ---- animation ----------------------------------------------------------- */

enum Path { P_T, P_R, P_S, P_W };
enum Interp { I_LINEAR, I_STEP, I_CUBIC };

struct Channel {
    int node;
    Path path;
    Interp interp;
    std::vector<float> times;
    std::vector<float> values;  // keys * (3 if cubic) * k
    int k;                      // components per key
};

/* Samples a channel at time t into out[k] (spec 3.11 / Appendix C). */
void sample_channel(const Channel &ch, double t, double *out)
{
    const size_t n = ch.times.size();
    const int k = ch.k;
    const bool cubic = ch.interp == I_CUBIC;
    auto val = [&](size_t key, int comp) -> double {
        return cubic ? ch.values[(key * 3 + 1) * size_t(k) + size_t(comp)] : ch.values[key * size_t(k) + size_t(comp)];
    };
    size_t i;
    if (n == 1 || t <= ch.times[0]) {
        for (int c = 0; c < k; c++) out[c] = val(0, c);
        i = SIZE_MAX;
    } else if (t >= ch.times[n - 1]) {
        for (int c = 0; c < k; c++) out[c] = val(n - 1, c);
        i = SIZE_MAX;
    } else {
        i = size_t(std::upper_bound(ch.times.begin(), ch.times.end(), float(t)) - ch.times.begin());
        /* times[i-1] <= t < times[i] in float; re-check in double. */
        if (i == 0) i = 1;
        if (i >= n) i = n - 1;
        while (i > 1 && t < double(ch.times[i - 1])) i--;
        while (i + 1 < n && t >= double(ch.times[i])) i++;
        i -= 1;
    }
    if (i != SIZE_MAX) {
        double t0 = ch.times[i], t1 = ch.times[i + 1], td = t1 - t0;
        double s = td > 0 ? (t - t0) / td : 1.0;
        if (ch.interp == I_STEP) {
            for (int c = 0; c < k; c++) out[c] = val(i, c);
        } else if (ch.interp == I_LINEAR) {
            if (ch.path == P_R) {
                double a[4], b[4];
                for (int c = 0; c < 4; c++) {
                    a[c] = val(i, c);
                    b[c] = val(i + 1, c);
                }
                slerp(a, b, s, out);
            } else
                for (int c = 0; c < k; c++) out[c] = val(i, c) + s * (val(i + 1, c) - val(i, c));
        } else {
            /* Hermite: p = h00 v_i + h10 td b_i + h01 v_{i+1} + h11 td a_{i+1},
             * b_i the out-tangent of key i, a_{i+1} the in-tangent of key i+1. */
            double s2 = s * s, s3 = s2 * s;
            double h00 = 2 * s3 - 3 * s2 + 1, h10 = s3 - 2 * s2 + s, h01 = -2 * s3 + 3 * s2, h11 = s3 - s2;
            for (int c = 0; c < k; c++) {
                double v0 = ch.values[(i * 3 + 1) * size_t(k) + size_t(c)];
                double b0 = ch.values[(i * 3 + 2) * size_t(k) + size_t(c)];
                double a1 = ch.values[((i + 1) * 3 + 0) * size_t(k) + size_t(c)];
                double v1 = ch.values[((i + 1) * 3 + 1) * size_t(k) + size_t(c)];
                out[c] = h00 * v0 + h10 * td * b0 + h01 * v1 + h11 * td * a1;
            }
        }
    }
    if (ch.path == P_R) quat_normalize(out);
}

int find_animation(const Ctx &c)
{
    const auto &anims = c.model.animations;
    const char *want = c.opt->animation;
    if (!want || !*want) return anims.empty() ? -1 : 0;
    for (size_t i = 0; i < anims.size(); i++)
        if (anims[i].name == want) return int(i);
    char *end;
    long v = strtol(want, &end, 10);
    if (*end == 0 && end != want && v >= 0 && size_t(v) < anims.size()) return int(v);
    std::string names;
    for (size_t i = 0; i < anims.size() && i < 20; i++) {
        names += i ? ", " : "";
        names += std::to_string(i) + " '" + anims[i].name + "'";
    }
    fail(RTP_ERR_USAGE, "%s: no animation '%s' (the file has %zu%s%s)", c.path, want, anims.size(),
         anims.empty() ? "" : ": ", names.c_str());
}

std::vector<Channel> load_animation(const Ctx &c, int ai, const std::vector<size_t> &mesh_targets)
{
    std::vector<Channel> out;
    if (ai < 0) return out;
    const tg::Animation &an = c.model.animations[size_t(ai)];
    for (size_t ci = 0; ci < an.channels.size(); ci++) {
        const tg::AnimationChannel &ch = an.channels[ci];
        char wb[600];
        snprintf(wb, sizeof wb, "animation %d '%s' channel %zu", ai, an.name.c_str(), ci);
        std::string where = wb;
        if (ch.target_node < 0) {
            rtp_scene_warn(c.scene, "%s: %s: no target node; ignored", c.path, where.c_str());
            continue;
        }
        if (size_t(ch.target_node) >= c.model.nodes.size())
            fail(RTP_ERR_INVALID, "%s: %s: target node %d does not exist", c.path, where.c_str(), ch.target_node);
        if (ch.sampler < 0 || size_t(ch.sampler) >= an.samplers.size())
            fail(RTP_ERR_INVALID, "%s: %s: sampler %d does not exist", c.path, where.c_str(), ch.sampler);
        const tg::AnimationSampler &s = an.samplers[size_t(ch.sampler)];
        Channel o;
        o.node = ch.target_node;
        const tg::Node &node = c.model.nodes[size_t(o.node)];
        if (ch.target_path == "translation") o.path = P_T, o.k = 3;
        else if (ch.target_path == "rotation") o.path = P_R, o.k = 4;
        else if (ch.target_path == "scale") o.path = P_S, o.k = 3;
        else if (ch.target_path == "weights") {
            o.path = P_W;
            size_t nt = node.mesh >= 0 && size_t(node.mesh) < mesh_targets.size() ? mesh_targets[size_t(node.mesh)] : 0;
            if (nt == 0) {
                rtp_scene_warn(c.scene, "%s: %s: weights of node %d, which has no morph targets; ignored", c.path,
                               where.c_str(), o.node);
                continue;
            }
            o.k = int(nt);
        } else {
            rtp_scene_warn(c.scene, "%s: %s: unsupported path '%s'; ignored", c.path, where.c_str(),
                           ch.target_path.c_str());
            continue;
        }
        if (o.path != P_W && node.matrix.size() == 16) {
            rtp_scene_warn(c.scene, "%s: %s: node %d has a matrix, which may not be animated; channel ignored", c.path,
                           where.c_str(), o.node);
            continue;
        }
        if (s.interpolation == "LINEAR" || s.interpolation.empty()) o.interp = I_LINEAR;
        else if (s.interpolation == "STEP") o.interp = I_STEP;
        else if (s.interpolation == "CUBICSPLINE") o.interp = I_CUBIC;
        else
            fail(RTP_ERR_INVALID, "%s: %s: unknown interpolation '%s'", c.path, where.c_str(), s.interpolation.c_str());
        Attr in = read_float(c, s.input, where + ": sampler input", 1);
        if (in.count == 0) fail(RTP_ERR_INVALID, "%s: %s: sampler input accessor %d is empty", c.path, where.c_str(), s.input);
        for (size_t i = 0; i < in.count; i++) {
            if (in.v[i] < 0)
                fail(RTP_ERR_INVALID, "%s: %s: sampler input accessor %d: time %g at key %zu is negative", c.path,
                     where.c_str(), s.input, double(in.v[i]), i);
            if (i && !(in.v[i] > in.v[i - 1]))
                fail(RTP_ERR_INVALID,
                     "%s: %s: sampler input accessor %d: time %g at key %zu is not greater than the previous (%g)",
                     c.path, where.c_str(), s.input, double(in.v[i]), i, double(in.v[i - 1]));
        }
        Attr outv = read_float(c, s.output, where + ": sampler output", o.path == P_W ? 1 : o.k);
        uint64_t expect = uint64_t(in.count) * (o.interp == I_CUBIC ? 3 : 1) * uint64_t(o.path == P_W ? o.k : 1);
        if (outv.count != expect)
            fail(RTP_ERR_INVALID, "%s: %s: sampler output accessor %d has %zu elements, expected %llu", c.path,
                 where.c_str(), s.output, outv.count, (unsigned long long)expect);
        o.times = std::move(in.v);
        o.values = std::move(outv.v);
        out.push_back(std::move(o));
    }
    return out;
}

/* ---- the node graph ------------------------------------------------------ */

struct NodeState {
    double t[3], r[4], s[3];
    bool has_matrix;
    Mat4 matrix;
    std::vector<double> weights;  // morph weights (node, else mesh, else 0)
};

void check_finite_values(const Ctx &c, const std::vector<double> &v, int ni, const char *what)
{
    for (double x : v)
        if (!std::isfinite(x)) fail(RTP_ERR_INVALID, "%s: node %d: %s has a non-finite value", c.path, ni, what);
}

std::vector<NodeState> rest_states(const Ctx &c, const std::vector<size_t> &mesh_targets)
{
    const auto &nodes = c.model.nodes;
    std::vector<NodeState> st(nodes.size());
    for (size_t i = 0; i < nodes.size(); i++) {
        const tg::Node &n = nodes[i];
        NodeState &s = st[i];
        int ni = int(i);
        check_finite_values(c, n.translation, ni, "translation");
        check_finite_values(c, n.rotation, ni, "rotation");
        check_finite_values(c, n.scale, ni, "scale");
        check_finite_values(c, n.matrix, ni, "matrix");
        check_finite_values(c, n.weights, ni, "weights");
        s.t[0] = s.t[1] = s.t[2] = 0;
        s.r[0] = s.r[1] = s.r[2] = 0;
        s.r[3] = 1;
        s.s[0] = s.s[1] = s.s[2] = 1;
        if (n.translation.size() == 3) std::copy(n.translation.begin(), n.translation.end(), s.t);
        if (n.rotation.size() == 4) {
            std::copy(n.rotation.begin(), n.rotation.end(), s.r);
            quat_normalize(s.r);
        }
        if (n.scale.size() == 3) std::copy(n.scale.begin(), n.scale.end(), s.s);
        s.has_matrix = n.matrix.size() == 16;
        if (s.has_matrix) std::copy(n.matrix.begin(), n.matrix.end(), s.matrix.m);
        if (n.mesh >= 0 && size_t(n.mesh) < mesh_targets.size()) {
            size_t nt = mesh_targets[size_t(n.mesh)];
            const std::vector<double> &mw = c.model.meshes[size_t(n.mesh)].weights;
            check_finite_values(c, mw, ni, "mesh weights");
            const std::vector<double> &src = !n.weights.empty() ? n.weights : mw;
            if (!src.empty() && src.size() != nt)
                rtp_scene_warn(c.scene, "%s: node %d: %zu morph weights for %zu targets; missing ones are 0", c.path,
                               ni, src.size(), nt);
            s.weights.assign(nt, 0.0);
            for (size_t k = 0; k < nt && k < src.size(); k++) s.weights[k] = src[k];
        }
    }
    return st;
}

/* Parents of every node; rejects out-of-range children, several parents
 * and cycles. Returns nodes in an order where parents precede children. */
std::vector<int> node_order(const Ctx &c, std::vector<int> &parent)
{
    const auto &nodes = c.model.nodes;
    parent.assign(nodes.size(), -1);
    for (size_t i = 0; i < nodes.size(); i++)
        for (int ch : nodes[i].children) {
            if (ch < 0 || size_t(ch) >= nodes.size())
                fail(RTP_ERR_INVALID, "%s: node %zu: child %d does not exist (%zu nodes)", c.path, i, ch, nodes.size());
            if (size_t(ch) == i) fail(RTP_ERR_INVALID, "%s: node %zu is its own child", c.path, i);
            if (parent[size_t(ch)] >= 0)
                fail(RTP_ERR_INVALID, "%s: node %d has two parents (%d and %zu)", c.path, ch, parent[size_t(ch)], i);
            parent[size_t(ch)] = int(i);
        }
    std::vector<int> order;
    order.reserve(nodes.size());
    for (size_t i = 0; i < nodes.size(); i++)
        if (parent[i] < 0) order.push_back(int(i));
    for (size_t k = 0; k < order.size(); k++)
        for (int ch : nodes[size_t(order[k])].children) order.push_back(ch);
    if (order.size() != nodes.size()) {
        std::vector<char> seen(nodes.size(), 0);
        for (int n : order) seen[size_t(n)] = 1;
        size_t bad = 0;
        while (seen[bad]) bad++;
        fail(RTP_ERR_INVALID, "%s: node %zu is part of a cycle in the node hierarchy", c.path, bad);
    }
    return order;
}

/* ---- output -------------------------------------------------------------- */

struct Instance {
    int node, mesh, skin;
    uint32_t obj_index;  // objects are re-fetched by index (the array grows)
    bool flip;
};

std::string node_label(const tg::Model &m, int ni)
{
    const std::string &n = m.nodes[size_t(ni)].name;
    return n.empty() ? "node" + std::to_string(ni) : n;
}

/* External buffer files, as tinygltf's file-system callbacks. Browsers and
 * the glTF validator resolve a URI relative to the file and never leave its
 * folder; tinygltf would also try the working directory, expand '~' and
 * '$VAR' (wordexp) and open absolute paths and devices. Here a URI names a
 * file only when it is JoinPath(dir, uri), it is not absolute, its realpath
 * lies inside the realpath of the glTF's folder (symbolic links are
 * followed, then checked) unless allow_outside is set, and it is a regular
 * file. The first refusal
 * is kept for the error message. */
struct UriFs {
    const char *path;
    std::string dir, real_dir;
    bool allow_outside;
    std::string refused;
    std::string read_error;
    rtp_status read_code = RTP_OK;
};

std::string uri_expand(const std::string &p, void *) { return p; }

/* The part of candidate after "dir/", or false when candidate is not under
 * dir (tinygltf's second guess, "./" + uri). */
bool uri_relative(const UriFs &u, const std::string &candidate, std::string *rel)
{
    std::string prefix = u.dir.empty() ? std::string() : (u.dir.back() == '/' ? u.dir : u.dir + "/");
    if (candidate.compare(0, prefix.size(), prefix) != 0) return false;
    *rel = candidate.substr(prefix.size());
    return true;
}

bool uri_inside(UriFs &u, const std::string &candidate, std::string *resolved)
{
    std::string rel;
    if (!uri_relative(u, candidate, &rel)) return false;
    if (!rel.empty() && rel[0] == '/') { /* an absolute URI: never a file */
        if (u.refused.empty()) u.refused = rel;
        return false;
    }
    char real[PATH_MAX];
    if (!realpath(candidate.c_str(), real)) return false; /* missing: "File not found" */
    std::string r = real;
    bool inside = r.size() > u.real_dir.size() && r.compare(0, u.real_dir.size(), u.real_dir) == 0 &&
                  (r[u.real_dir.size()] == '/' || u.real_dir == "/");
    if (!inside && !u.allow_outside) {
        if (u.refused.empty()) u.refused = rel;
        return false;
    }
    *resolved = r;
    return true;
}

bool uri_file_exists(const std::string &candidate, void *user)
{
    UriFs &u = *static_cast<UriFs *>(user);
    std::string resolved;
    return uri_inside(u, candidate, &resolved);
}

bool uri_read(std::vector<unsigned char> *out, std::string *err, const std::string &candidate, void *user)
{
    UriFs &u = *static_cast<UriFs *>(user);
    std::string resolved;
    if (!uri_inside(u, candidate, &resolved)) {
        if (err) *err = "refused";
        return false;
    }
    uint8_t *data = nullptr;
    size_t size = 0;
    rtp_error rerr;
    rerr.code = RTP_OK;
    rerr.message[0] = 0;
    if (rtp_read_file(resolved.c_str(), &data, &size, &rerr) != RTP_OK) {
        if (u.read_error.empty()) {
            u.read_error = std::string("buffer: ") + rerr.message;
            u.read_code = rerr.code;
        }
        if (err) *err = rerr.message;
        return false;
    }
    out->assign(data, data + size);
    free(data);
    return true;
}

/* tinygltf reads a negative or fractional byteOffset, byteLength,
 * byteStride or count as 0 (or wraps it) instead of failing; glTF requires
 * non-negative integers there, so they are checked on the JSON itself.
 * Syntax errors are left to tinygltf's message. */
void check_json_integers(const Ctx &c, const char *jb, size_t json_len)
{
    nlohmann::json j = nlohmann::json::parse(jb, jb + json_len, nullptr, false);
    if (!j.is_object()) return;
    auto check = [&](const nlohmann::json &o, const char *what, size_t i, const char *key) {
        if (!o.is_object() || !o.contains(key)) return;
        const nlohmann::json &v = o[key];
        if (!v.is_number_unsigned())
            fail(RTP_ERR_INVALID, "%s: %s %zu: %s %s is not a non-negative integer", c.path, what, i, key,
                 v.dump().substr(0, 40).c_str());
    };
    if (j.contains("accessors") && j["accessors"].is_array()) {
        size_t i = 0;
        for (const auto &a : j["accessors"]) {
            check(a, "accessor", i, "byteOffset");
            check(a, "accessor", i, "count");
            if (a.is_object() && a.contains("sparse") && a["sparse"].is_object()) {
                const auto &sp = a["sparse"];
                check(sp, "accessor (sparse)", i, "count");
                if (sp.contains("indices")) check(sp["indices"], "accessor (sparse indices)", i, "byteOffset");
                if (sp.contains("values")) check(sp["values"], "accessor (sparse values)", i, "byteOffset");
            }
            i++;
        }
    }
    if (j.contains("bufferViews") && j["bufferViews"].is_array()) {
        size_t i = 0;
        for (const auto &v : j["bufferViews"]) {
            check(v, "bufferView", i, "byteOffset");
            check(v, "bufferView", i, "byteLength");
            check(v, "bufferView", i, "byteStride");
            i++;
        }
    }
    if (j.contains("buffers") && j["buffers"].is_array()) {
        size_t i = 0;
        for (const auto &b : j["buffers"]) check(b, "buffer", i++, "byteLength");
    }
}

void load_model(Ctx &c, const std::string &dir)
{
    uint8_t *data = nullptr;
    size_t size = 0;
    rtp_error rerr;
    rerr.code = RTP_OK;
    rerr.message[0] = 0;
    if (rtp_read_file(c.path, &data, &size, &rerr) != RTP_OK) throw Fail{rerr.code, rerr.message};
    std::vector<uint8_t> bytes(data, data + size);
    free(data);
    if (size > 0x7fffffffu) fail(RTP_ERR_UNSUPPORTED, "%s: file larger than 2 GiB", c.path);
    bool glb = size >= 4 && memcmp(bytes.data(), "glTF", 4) == 0;

    /* Locate the JSON text; rewrite Draco primitives' "indices" (see top). */
    size_t json_off = 0, json_len = size;
    if (glb) {
        if (size < 20) fail(RTP_ERR_INVALID, "%s: GLB shorter than its 20-byte header", c.path);
        uint32_t len, ctype;
        memcpy(&len, &bytes[12], 4);
        memcpy(&ctype, &bytes[16], 4);
        if (ctype != 0x4E4F534Au) fail(RTP_ERR_INVALID, "%s: GLB: first chunk is not JSON", c.path);
        if (!rtp_range_ok(20, len, size))
            fail(RTP_ERR_INVALID, "%s: GLB: JSON chunk of %u bytes exceeds the file (%zu bytes)", c.path, len, size);
        json_off = 20;
        json_len = len;
    }
    static const char draco_name[] = "KHR_draco_mesh_compression";
    const char *jb = reinterpret_cast<const char *>(bytes.data()) + json_off;
    check_json_integers(c, jb, json_len);
    if (std::search(jb, jb + json_len, draco_name, draco_name + sizeof draco_name - 1) != jb + json_len) {
        nlohmann::json j = nlohmann::json::parse(jb, jb + json_len, nullptr, false);
        bool changed = false;
        if (j.is_object() && j.contains("meshes") && j["meshes"].is_array())
            for (auto &mesh : j["meshes"])
                if (mesh.is_object() && mesh.contains("primitives") && mesh["primitives"].is_array())
                    for (auto &prim : mesh["primitives"]) {
                        if (!prim.is_object() || !prim.contains("extensions") || !prim["extensions"].is_object())
                            continue;
                        auto &exts = prim["extensions"];
                        if (!exts.contains(draco_name) || !exts[draco_name].is_object()) continue;
                        if (prim.contains("indices")) {
                            exts[draco_name]["rtp_indices"] = prim["indices"];
                            prim.erase("indices");
                            changed = true;
                        }
                    }
        if (changed) {
            std::string text = j.dump();
            if (glb) {
                while (text.size() % 4) text.push_back(' ');
                std::vector<uint8_t> nb(20);
                size_t tail = json_off + json_len;
                uint32_t total = uint32_t(20 + text.size() + (size - tail)), jl = uint32_t(text.size());
                memcpy(nb.data(), bytes.data(), 8);
                memcpy(&nb[8], &total, 4);
                memcpy(&nb[12], &jl, 4);
                memcpy(&nb[16], &bytes[16], 4);
                nb.insert(nb.end(), text.begin(), text.end());
                nb.insert(nb.end(), bytes.begin() + long(tail), bytes.end());
                bytes.swap(nb);
            } else {
                bytes.assign(text.begin(), text.end());
            }
        }
    }

    tg::TinyGLTF loader;
    UriFs ufs;
    ufs.path = c.path;
    ufs.dir = dir;
    ufs.allow_outside = c.opt->allow_outside_uris != 0;
    char real_dir[PATH_MAX];
    if (!realpath(dir.c_str(), real_dir))
        fail(RTP_ERR_IO, "%s: cannot resolve the file's folder '%s': %s", c.path, dir.c_str(), strerror(errno));
    ufs.real_dir = real_dir;
    tg::FsCallbacks fsc;
    fsc.FileExists = uri_file_exists;
    fsc.ExpandFilePath = uri_expand;
    fsc.ReadWholeFile = uri_read;
    fsc.WriteWholeFile = nullptr;
    fsc.user_data = &ufs;
    loader.SetFsCallbacks(fsc);
    loader.SetImageLoader(
        [](tg::Image *, const int, std::string *, std::string *, int, int, const unsigned char *, int, void *) {
            return true;
        },
        nullptr);
    std::string err, warn;
    bool ok = glb ? loader.LoadBinaryFromMemory(&c.model, &err, &warn, bytes.data(), unsigned(bytes.size()), dir)
                  : loader.LoadASCIIFromString(&c.model, &err, &warn, reinterpret_cast<const char *>(bytes.data()),
                                               unsigned(bytes.size()), dir);
    if (!ufs.refused.empty())
        fail(RTP_ERR_INVALID,
             "%s: buffer URI '%s' lies outside the glTF's folder %s (absolute URIs are never followed; "
             "--allow-outside-uris follows relative ones)", c.path,
             ufs.refused.c_str(), dir.c_str());
    if (!ufs.read_error.empty()) fail(ufs.read_code, "%s: %s", c.path, ufs.read_error.c_str());
    if (!ok) {
        while (!err.empty() && (err.back() == '\n' || err.back() == ' ')) err.pop_back();
        for (char &ch : err)
            if (ch == '\n') ch = ';';
        bool io = err.find("File not found") != std::string::npos || err.find("File read error") != std::string::npos ||
                  err.find("File is empty") != std::string::npos || err.find("File size mismatch") != std::string::npos;
        fail(io ? RTP_ERR_IO : RTP_ERR_INVALID, "%s: %s", c.path, err.empty() ? "not a valid glTF file" : err.c_str());
    }
    c.input_bytes = bytes.size();
    for (const tg::Buffer &b : c.model.buffers) c.input_bytes += b.data.size();
}

/* Required extensions that do not change geometry are accepted; anything
 * else (meshopt compression, GPU instancing, ...) would silently give wrong
 * shapes, so it is refused. */
void check_extensions(const Ctx &c)
{
    for (const std::string &e : c.model.extensionsRequired) {
        if (e == "KHR_draco_mesh_compression" || e == "KHR_mesh_quantization" || e == "KHR_lights_punctual" ||
            e.rfind("KHR_materials_", 0) == 0 || e.rfind("KHR_texture_", 0) == 0 || e == "EXT_texture_webp" ||
            e == "EXT_texture_avif")
            continue;
        fail(RTP_ERR_UNSUPPORTED, "%s: required extension %s is not supported", c.path, e.c_str());
    }
}

void import(Ctx &c)
{
    std::string spath = c.path;
    size_t slash = spath.find_last_of('/');
    std::string dir = slash == std::string::npos ? "." : spath.substr(0, slash);
    load_model(c, dir);
    check_extensions(c);
    const tg::Model &m = c.model;

    /* Scene and reachable nodes. */
    std::vector<int> parent;
    std::vector<int> order = node_order(c, parent);
    std::vector<int> roots;
    int si = c.opt->scene_index;
    if (si >= 0) {
        if (size_t(si) >= m.scenes.size())
            fail(RTP_ERR_USAGE, "%s: scene %d does not exist (the file has %zu)", c.path, si, m.scenes.size());
    } else if (m.defaultScene >= 0) {
        if (size_t(m.defaultScene) >= m.scenes.size())
            fail(RTP_ERR_INVALID, "%s: default scene %d does not exist (%zu scenes)", c.path, m.defaultScene,
                 m.scenes.size());
        si = m.defaultScene;
    } else if (!m.scenes.empty())
        si = 0;
    if (si >= 0) {
        for (int n : m.scenes[size_t(si)].nodes) {
            if (n < 0 || size_t(n) >= m.nodes.size())
                fail(RTP_ERR_INVALID, "%s: scene %d: node %d does not exist", c.path, si, n);
            roots.push_back(n);
        }
    } else {
        for (size_t i = 0; i < m.nodes.size(); i++)
            if (parent[i] < 0) roots.push_back(int(i));
    }
    std::vector<char> in_scene(m.nodes.size(), 0);
    std::vector<int> stack(roots.begin(), roots.end());
    std::vector<int> visit;
    while (!stack.empty()) {
        int n = stack.back();
        stack.pop_back();
        if (in_scene[size_t(n)]) continue;
        in_scene[size_t(n)] = 1;
        visit.push_back(n);
        for (auto it = m.nodes[size_t(n)].children.rbegin(); it != m.nodes[size_t(n)].children.rend(); ++it)
            stack.push_back(*it);
    }
    std::sort(visit.begin(), visit.end());

    /* Meshes used by the scene; morph target counts for weights. */
    Warnings wn;
    std::vector<MeshGeom> meshes(m.meshes.size());
    std::vector<size_t> mesh_targets(m.meshes.size(), 0);
    for (size_t i = 0; i < m.meshes.size(); i++)
        for (const auto &pr : m.meshes[i].primitives) mesh_targets[i] = std::max(mesh_targets[i], pr.targets.size());

    std::vector<Instance> inst;
    for (int n : visit) {
        const tg::Node &node = m.nodes[size_t(n)];
        if (node.mesh < 0) continue;
        if (size_t(node.mesh) >= m.meshes.size())
            fail(RTP_ERR_INVALID, "%s: node %d: mesh %d does not exist", c.path, n, node.mesh);
        MeshGeom &g = load_mesh(c, meshes, node.mesh, wn);
        if (g.nt == 0) continue;
        int skin = -1;
        if (node.skin >= 0) {
            if (size_t(node.skin) >= m.skins.size())
                fail(RTP_ERR_INVALID, "%s: node %d: skin %d does not exist", c.path, n, node.skin);
            if (!g.skinnable)
                rtp_scene_warn(c.scene, "%s: node %d: skin %d on mesh %d without JOINTS_0/WEIGHTS_0; not skinned",
                               c.path, n, node.skin, node.mesh);
            else
                skin = node.skin;
        }
        inst.push_back(Instance{n, node.mesh, skin, 0, false});
    }

    /* Skins used by instances: joints, inverse bind matrices, joint ranges. */
    std::vector<std::vector<Mat4>> ibms(m.skins.size());
    for (const Instance &in : inst) {
        if (in.skin < 0 || !ibms[size_t(in.skin)].empty()) continue;
        const tg::Skin &sk = m.skins[size_t(in.skin)];
        std::string where = "skin " + std::to_string(in.skin) + " '" + sk.name + "'";
        if (sk.joints.empty()) fail(RTP_ERR_INVALID, "%s: %s has no joints", c.path, where.c_str());
        for (int j : sk.joints)
            if (j < 0 || size_t(j) >= m.nodes.size())
                fail(RTP_ERR_INVALID, "%s: %s: joint node %d does not exist", c.path, where.c_str(), j);
        std::vector<Mat4> ib(sk.joints.size(), identity());
        if (sk.inverseBindMatrices >= 0) {
            Attr a = read_float(c, sk.inverseBindMatrices, where + ": inverseBindMatrices", 16);
            if (a.count < sk.joints.size())
                fail(RTP_ERR_INVALID, "%s: %s: inverseBindMatrices accessor %d has %zu matrices for %zu joints", c.path,
                     where.c_str(), sk.inverseBindMatrices, a.count, sk.joints.size());
            for (size_t j = 0; j < sk.joints.size(); j++)
                for (int k = 0; k < 16; k++) ib[j].m[k] = a.v[j * 16 + size_t(k)];
        }
        ibms[size_t(in.skin)] = std::move(ib);
    }
    for (const Instance &in : inst) {
        if (in.skin < 0) continue;
        const MeshGeom &g = meshes[size_t(in.mesh)];
        size_t nj = m.skins[size_t(in.skin)].joints.size();
        for (size_t pi = 0; pi < g.prims.size(); pi++) {
            const Prim &p = g.prims[pi];
            size_t k = size_t(p.sets) * 4;
            for (uint32_t v = 0; v < p.nv; v++)
                for (size_t i = 0; i < k; i++)
                    if (p.weights[size_t(v) * k + i] != 0 && p.joints[size_t(v) * k + i] >= nj)
                        fail(RTP_ERR_INVALID,
                             "%s: mesh %d '%s' primitive %d: accessor %d (JOINTS_%zu): joint %u at vertex %u exceeds "
                             "skin %d's %zu joints",
                             c.path, in.mesh, m.meshes[size_t(in.mesh)].name.c_str(), g.prim_index[pi],
                             p.joint_accessors[i / 4], i / 4, p.joints[size_t(v) * k + i], v, in.skin, nj);
        }
    }
    if (wn.skipped_modes)
        rtp_scene_warn(c.scene, "%s: %u POINTS/LINES primitive(s) skipped (only triangles are compiled)", c.path,
                       wn.skipped_modes);
    if (wn.renormalized)
        rtp_scene_warn(c.scene, "%s: %u skinned vertices had weights not summing to 1; renormalized", c.path,
                       wn.renormalized);
    if (wn.zero_weights)
        rtp_scene_warn(c.scene, "%s: %u skinned vertices have all weights 0; left in bind pose", c.path,
                       wn.zero_weights);

    /* Animation and frames. */
    int ai = find_animation(c);
    std::vector<Channel> chans = load_animation(c, ai, mesh_targets);
    double t0 = 0, t1 = 0;
    bool any = false;
    for (const Channel &ch : chans) {
        double a = ch.times.front(), b = ch.times.back();
        t0 = any ? std::min(t0, a) : a;
        t1 = any ? std::max(t1, b) : b;
        any = true;
    }
    double fps = c.opt->fps > 0 ? c.opt->fps : 30.0;
    if (!std::isfinite(fps)) fail(RTP_ERR_USAGE, "%s: invalid fps", c.path);
    double duration = t1 - t0;
    uint32_t frames;
    double spf = 1.0 / fps;
    if (c.opt->frames) {
        frames = c.opt->frames;
        if (frames > 1 && duration > 0) spf = duration / (frames - 1);
    } else {
        double f = std::floor(duration * fps + 0.5) + 1;
        if (!(f <= MAX_FRAMES))
            fail(RTP_ERR_INVALID, "%s: animation of %g s at %g fps is %g frames (limit %u)", c.path, duration, fps, f,
                 MAX_FRAMES);
        frames = uint32_t(f);
    }
    if (frames > MAX_FRAMES) fail(RTP_ERR_USAGE, "%s: %u frames (limit %u)", c.path, frames, MAX_FRAMES);
    /* The expansion limit on sampling (as the AFF importer's, README "Source
     * files"): the frames an animation's key times ask for, times what a
     * frame stores and evaluates, within 64 MiB + 2 KiB per byte of the
     * glTF and its buffers. A 5.8 KB file keying 200 vertices at t = 33000 s
     * asked for 2.4 GB. A count the caller gave is taken as asked. */
    if (!c.opt->frames) {
        uint64_t per = uint64_t(m.nodes.size()) * 128 + uint64_t(chans.size()) * 16;
        for (const Instance &in : inst) {
            const MeshGeom &g = meshes[size_t(in.mesh)];
            per += uint64_t(g.nv) * 12 * (g.normals ? 2 : 1);
        }
        const uint64_t limit = (UINT64_C(64) << 20) + UINT64_C(2048) * c.input_bytes;
        if (per * frames > limit)
            fail(RTP_ERR_RUNTIME,
                 "%s: sampling %u frames (%g s at %g fps) at %.1f KiB a frame takes the scene past its expansion "
                 "limit of %.0f MiB (64 MiB + 2 KiB per byte of the %llu bytes of glTF and buffers); --frames N "
                 "samples N frames as asked",
                 c.path, frames, duration, fps, double(per) / 1024.0, double(limit) / 1048576.0,
                 (unsigned long long)c.input_bytes);
    }
    c.scene->frame_count = frames;
    c.scene->seconds_per_frame = spf;

    /* Objects. */
    for (Instance &in : inst) {
        const MeshGeom &g = meshes[size_t(in.mesh)];
        const std::string &mn = m.meshes[size_t(in.mesh)].name;
        std::string name = node_label(m, in.node) + "/" + (mn.empty() ? "mesh" + std::to_string(in.mesh) : mn);
        rtp_object *o = rtp_scene_add_object(c.scene, name.c_str());
        if (!o) throw std::bad_alloc();
        in.obj_index = c.scene->object_count - 1;
        o->vertex_count = g.nv;
        o->triangle_count = g.nt;
        size_t per = size_t(g.nv) * 3;
        o->indices = static_cast<uint32_t *>(malloc(size_t(g.nt) * 3 * sizeof(uint32_t) + 1));
        o->positions = static_cast<float *>(malloc(per * frames * sizeof(float) + 1));
        if (g.normals) o->normals = static_cast<float *>(malloc(per * frames * sizeof(float) + 1));
        if (!o->indices || !o->positions || (g.normals && !o->normals)) throw std::bad_alloc();
    }
    std::vector<Mat4> world(m.nodes.size());
    std::vector<NodeState> rest = rest_states(c, mesh_targets);
    std::vector<int> cam_nodes;
    for (int n : visit) {
        int ci = m.nodes[size_t(n)].camera;
        if (ci < 0) continue;
        if (size_t(ci) >= m.cameras.size()) fail(RTP_ERR_INVALID, "%s: node %d: camera %d does not exist", c.path, n, ci);
        if (m.cameras[size_t(ci)].type != "perspective") {
            rtp_scene_warn(c.scene, "%s: node %d: camera %d is %s; only perspective cameras are imported", c.path, n,
                           ci, m.cameras[size_t(ci)].type.c_str());
            continue;
        }
        cam_nodes.push_back(n);
    }
    std::vector<uint32_t> cam_index;
    for (int n : cam_nodes) {
        int ci = m.nodes[size_t(n)].camera;
        std::string cn = m.cameras[size_t(ci)].name;
        if (cn.empty()) cn = node_label(m, n);
        rtp_camera *cam = rtp_scene_add_camera(c.scene, cn.c_str());
        if (!cam) throw std::bad_alloc();
        cam->eye = static_cast<float *>(malloc(size_t(frames) * 3 * sizeof(float)));
        cam->target = static_cast<float *>(malloc(size_t(frames) * 3 * sizeof(float)));
        cam->up = static_cast<float *>(malloc(size_t(frames) * 3 * sizeof(float)));
        cam->fov_y_deg = static_cast<float *>(malloc(size_t(frames) * sizeof(float)));
        if (!cam->eye || !cam->target || !cam->up || !cam->fov_y_deg) throw std::bad_alloc();
        cam_index.push_back(c.scene->camera_count - 1);
    }

    std::vector<double> pos_tmp, nrm_tmp;
    for (uint32_t f = 0; f < frames; f++) {
        double t = t0 + f * spf;
        std::vector<NodeState> st = rest;
        for (const Channel &ch : chans) {
            double v[64];
            std::vector<double> big;
            double *out = v;
            if (ch.k > 64) {
                big.resize(size_t(ch.k));
                out = big.data();
            }
            sample_channel(ch, t, out);
            NodeState &s = st[size_t(ch.node)];
            switch (ch.path) {
            case P_T: std::copy(out, out + 3, s.t); break;
            case P_R: std::copy(out, out + 4, s.r); break;
            case P_S: std::copy(out, out + 3, s.s); break;
            case P_W:
                for (size_t k = 0; k < s.weights.size() && k < size_t(ch.k); k++) s.weights[k] = out[k];
                break;
            }
        }
        for (int n : order) {
            const NodeState &s = st[size_t(n)];
            Mat4 local = s.has_matrix ? s.matrix : trs(s.t, s.r, s.s);
            world[size_t(n)] = parent[size_t(n)] >= 0 ? mul(world[size_t(parent[size_t(n)])], local) : local;
        }
        for (Instance &in : inst) {
            const MeshGeom &g = meshes[size_t(in.mesh)];
            rtp_object *o = &c.scene->objects[in.obj_index];
            const NodeState &ns = st[size_t(in.node)];
            std::vector<Mat4> jm;
            if (in.skin >= 0) {
                const tg::Skin &sk = m.skins[size_t(in.skin)];
                jm.resize(sk.joints.size());
                for (size_t j = 0; j < sk.joints.size(); j++)
                    jm[j] = mul(world[size_t(sk.joints[j])], ibms[size_t(in.skin)][j]);
            }
            const Mat4 &W = world[size_t(in.node)];
            double nm[9];
            normal_matrix(W.m, nm);
            if (f == 0 && in.skin < 0) in.flip = det3(W.m) < 0;
            uint32_t base = 0, tbase = 0;
            float *P = o->positions + size_t(f) * g.nv * 3;
            float *N = o->normals ? o->normals + size_t(f) * g.nv * 3 : nullptr;
            for (const Prim &p : g.prims) {
                if (f == 0) {
                    for (size_t i = 0; i < p.tris.size(); i += 3) {
                        uint32_t *T = o->indices + (size_t(tbase) + i);
                        T[0] = base + p.tris[i];
                        T[1] = base + (in.flip ? p.tris[i + 2] : p.tris[i + 1]);
                        T[2] = base + (in.flip ? p.tris[i + 1] : p.tris[i + 2]);
                    }
                }
                /* Morph in mesh space. */
                pos_tmp.assign(p.pos.begin(), p.pos.end());
                bool has_n = N != nullptr;
                if (has_n) nrm_tmp.assign(p.nrm.begin(), p.nrm.end());
                for (size_t ti = 0; ti < p.dpos.size() && ti < ns.weights.size(); ti++) {
                    double w = ns.weights[ti];
                    if (w == 0) continue;
                    if (!p.dpos[ti].empty())
                        for (size_t i = 0; i < pos_tmp.size(); i++) pos_tmp[i] += w * p.dpos[ti][i];
                    if (has_n && !p.dnrm[ti].empty())
                        for (size_t i = 0; i < nrm_tmp.size(); i++) nrm_tmp[i] += w * p.dnrm[ti][i];
                }
                size_t K = size_t(p.sets) * 4;
                for (uint32_t v = 0; v < p.nv; v++) {
                    const double *x = &pos_tmp[size_t(v) * 3];
                    Mat4 M;
                    const Mat4 *Mp = &W;
                    const double *nmp = nm;
                    double snm[9];
                    if (in.skin >= 0) {
                        double wsum = 0;
                        for (int k = 0; k < 16; k++) M.m[k] = 0;
                        for (size_t i = 0; i < K; i++) {
                            double w = p.weights[size_t(v) * K + i];
                            if (w == 0) continue;
                            const Mat4 &J = jm[p.joints[size_t(v) * K + i]];
                            for (int k = 0; k < 16; k++) M.m[k] += w * J.m[k];
                            wsum += w;
                        }
                        if (!(wsum > 0)) M = identity();
                        Mp = &M;
                        if (has_n) {
                            normal_matrix(M.m, snm);
                            nmp = snm;
                        }
                    }
                    const double *a = Mp->m;
                    for (int r = 0; r < 3; r++) {
                        double y = a[r] * x[0] + a[4 + r] * x[1] + a[8 + r] * x[2] + a[12 + r];
                        float fy = float(y);
                        if (!std::isfinite(fy))
                            fail(RTP_ERR_INVALID, "%s: object '%s': frame %u: vertex %u is not finite", c.path, o->name,
                                 f, base + v);
                        P[(size_t(base) + v) * 3 + size_t(r)] = fy;
                    }
                    if (has_n) {
                        const double *nn = &nrm_tmp[size_t(v) * 3];
                        double y[3];
                        for (int r = 0; r < 3; r++) y[r] = nmp[r * 3] * nn[0] + nmp[r * 3 + 1] * nn[1] + nmp[r * 3 + 2] * nn[2];
                        double len = std::sqrt(y[0] * y[0] + y[1] * y[1] + y[2] * y[2]);
                        for (int r = 0; r < 3; r++) {
                            float fy = float(len > 1e-30 ? y[r] / len : 0.0);
                            if (!std::isfinite(fy))
                                fail(RTP_ERR_INVALID, "%s: object '%s': frame %u: normal %u is not finite", c.path,
                                     o->name, f, base + v);
                            N[(size_t(base) + v) * 3 + size_t(r)] = fy;
                        }
                    }
                }
                base += p.nv;
                tbase += uint32_t(p.tris.size());
            }
        }
        for (size_t ci = 0; ci < cam_nodes.size(); ci++) {
            const Mat4 &W = world[size_t(cam_nodes[ci])];
            rtp_camera *cam = &c.scene->cameras[cam_index[ci]];
            const tg::Camera &gc = m.cameras[size_t(m.nodes[size_t(cam_nodes[ci])].camera)];
            double fwd[3] = {-W.m[8], -W.m[9], -W.m[10]}, up[3] = {W.m[4], W.m[5], W.m[6]};
            double lf = std::sqrt(fwd[0] * fwd[0] + fwd[1] * fwd[1] + fwd[2] * fwd[2]);
            double lu = std::sqrt(up[0] * up[0] + up[1] * up[1] + up[2] * up[2]);
            if (!(lf > 0) || !(lu > 0) || !std::isfinite(lf) || !std::isfinite(lu))
                fail(RTP_ERR_INVALID, "%s: camera node %d: degenerate transform at frame %u", c.path, cam_nodes[ci], f);
            for (int r = 0; r < 3; r++) {
                cam->eye[size_t(f) * 3 + size_t(r)] = float(W.m[12 + r]);
                cam->target[size_t(f) * 3 + size_t(r)] = float(W.m[12 + r] + fwd[r] / lf);
                cam->up[size_t(f) * 3 + size_t(r)] = float(up[r] / lu);
            }
            double fov = gc.perspective.yfov * (180.0 / 3.14159265358979323846);
            if (!(fov > 0 && fov < 180))
                fail(RTP_ERR_INVALID, "%s: camera %d: yfov %g is outside (0, pi)", c.path,
                     m.nodes[size_t(cam_nodes[ci])].camera, gc.perspective.yfov);
            cam->fov_y_deg[f] = float(fov);
        }
    }
}

}  // namespace

extern "C" rtp_status rtp_import_gltf(const char *path, const rtp_import_options *opt, rtp_scene *scene,
                                      rtp_error *err)
{
    rtp_import_options defaults;
    memset(&defaults, 0, sizeof defaults);
    defaults.scene_index = -1;
    if (!opt) opt = &defaults;
    try {
        Ctx c{path, tg::Model(), scene, opt};
        import(c);
        return RTP_OK;
    } catch (const Fail &f) {
        return rtp_fail(err, f.code, "%s", f.msg.c_str());
    } catch (const std::bad_alloc &) {
        return rtp_fail(err, RTP_ERR_NOMEM, "%s: out of memory", path);
    } catch (const std::exception &e) {
        return rtp_fail(err, RTP_ERR_RUNTIME, "%s: %s", path, e.what());
    } catch (...) {
        return rtp_fail(err, RTP_ERR_RUNTIME, "%s: unexpected error", path);
    }
}
