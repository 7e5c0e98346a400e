/* gltf_write.cc - the test assets of rtp_gltf_write.h, built as a
 * tinygltf::Model and serialized by tinygltf (implementation in gltf.cc;
 * the same namespace rename applies here, see gltf.cc). */
#define tinygltf rtp_tinygltf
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

#include "rtp_file.h"
#include "rtp_gltf_write.h"

#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <map>
#include <new>
#include <string>
#include <vector>

namespace tg = rtp_tinygltf;

namespace {

constexpr double PI = 3.14159265358979323846;

struct Builder {
    tg::Model m;
    std::vector<unsigned char> &buf() { return m.buffers[0].data; }

    Builder()
    {
        m.asset.version = "2.0";
        m.asset.generator = "rtpack rtp_gltf_write_test_asset";
        m.buffers.resize(1);
    }

    int view(const void *data, size_t bytes, int target)
    {
        while (buf().size() % 4) buf().push_back(0);
        tg::BufferView v;
        v.buffer = 0;
        v.byteOffset = buf().size();
        v.byteLength = bytes;
        v.target = target;
        const unsigned char *p = static_cast<const unsigned char *>(data);
        buf().insert(buf().end(), p, p + bytes);
        m.bufferViews.push_back(v);
        return int(m.bufferViews.size() - 1);
    }

    int accessor(int view_index, int ct, int type, size_t count)
    {
        tg::Accessor a;
        a.bufferView = view_index;
        a.componentType = ct;
        a.type = type;
        a.count = count;
        m.accessors.push_back(a);
        return int(m.accessors.size() - 1);
    }

    /* Floats with n components per element; POSITION accessors get min/max. */
    int floats(const std::vector<float> &v, int n, int type, bool bounds, int target = 0)
    {
        int vi = view(v.data(), v.size() * sizeof(float), target);
        int ai = accessor(vi, TINYGLTF_COMPONENT_TYPE_FLOAT, type, v.size() / size_t(n));
        if (bounds) {
            tg::Accessor &a = m.accessors[size_t(ai)];
            a.minValues.assign(size_t(n), 1e300);
            a.maxValues.assign(size_t(n), -1e300);
            for (size_t i = 0; i < v.size(); i++) {
                a.minValues[i % size_t(n)] = std::min(a.minValues[i % size_t(n)], double(v[i]));
                a.maxValues[i % size_t(n)] = std::max(a.maxValues[i % size_t(n)], double(v[i]));
            }
        }
        return ai;
    }

    int indices(const std::vector<uint16_t> &v)
    {
        int vi = view(v.data(), v.size() * 2, TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER);
        return accessor(vi, TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT, TINYGLTF_TYPE_SCALAR, v.size());
    }

    int node(const char *name)
    {
        tg::Node n;
        n.name = name;
        m.nodes.push_back(n);
        return int(m.nodes.size() - 1);
    }
};

/* The cube of rtp_gltf_write.h: 24 vertices, CCW from outside. */
void cube(std::vector<float> &pos, std::vector<float> &nrm, std::vector<uint16_t> &idx)
{
    for (int axis = 0; axis < 3; axis++)
        for (int sign = -1; sign <= 1; sign += 2) {
            int u = (axis + 1) % 3, v = (axis + 2) % 3;
            uint16_t base = uint16_t(pos.size() / 3);
            const float cu[4] = {-0.5f, 0.5f, 0.5f, -0.5f}, cv[4] = {-0.5f, -0.5f, 0.5f, 0.5f};
            for (int k = 0; k < 4; k++) {
                float p[3], n[3] = {0, 0, 0};
                p[axis] = 0.5f * float(sign);
                p[u] = cu[k];
                p[v] = cv[k];
                n[axis] = float(sign);
                pos.insert(pos.end(), p, p + 3);
                nrm.insert(nrm.end(), n, n + 3);
            }
            /* (u, v, axis) is right-handed, so (0,1,2) is CCW seen from +axis. */
            if (sign > 0)
                idx.insert(idx.end(), {base, uint16_t(base + 1), uint16_t(base + 2), base, uint16_t(base + 2),
                                       uint16_t(base + 3)});
            else
                idx.insert(idx.end(), {base, uint16_t(base + 2), uint16_t(base + 1), base, uint16_t(base + 3),
                                       uint16_t(base + 2)});
        }
}

int add_cube_mesh(Builder &b, const char *name, tg::Primitive *out_prim = nullptr)
{
    std::vector<float> pos, nrm;
    std::vector<uint16_t> idx;
    cube(pos, nrm, idx);
    tg::Primitive p;
    p.mode = TINYGLTF_MODE_TRIANGLES;
    p.attributes["POSITION"] = b.floats(pos, 3, TINYGLTF_TYPE_VEC3, true, TINYGLTF_TARGET_ARRAY_BUFFER);
    p.attributes["NORMAL"] = b.floats(nrm, 3, TINYGLTF_TYPE_VEC3, false, TINYGLTF_TARGET_ARRAY_BUFFER);
    p.indices = b.indices(idx);
    if (out_prim) *out_prim = p;
    tg::Mesh mesh;
    mesh.name = name;
    mesh.primitives.push_back(p);
    b.m.meshes.push_back(mesh);
    return int(b.m.meshes.size() - 1);
}

void quat_axis_angle(double x, double y, double z, double deg, float q[4])
{
    double n = std::sqrt(x * x + y * y + z * z), h = deg * PI / 360.0;
    q[0] = float(x / n * std::sin(h));
    q[1] = float(y / n * std::sin(h));
    q[2] = float(z / n * std::sin(h));
    q[3] = float(std::cos(h));
}

void add_channel(Builder &b, tg::Animation &an, int node, const char *path, const char *interp, int input,
                 const std::vector<float> &values, int comps)
{
    int type = comps == 4 ? TINYGLTF_TYPE_VEC4 : comps == 3 ? TINYGLTF_TYPE_VEC3 : TINYGLTF_TYPE_SCALAR;
    tg::AnimationSampler s;
    s.input = input;
    s.output = b.floats(values, comps, type, false);
    s.interpolation = interp;
    an.samplers.push_back(s);
    tg::AnimationChannel ch;
    ch.sampler = int(an.samplers.size() - 1);
    ch.target_node = node;
    ch.target_path = path;
    an.channels.push_back(ch);
}

void build_box(Builder &b, rtp_gltf_test_kind kind)
{
    int mesh = add_cube_mesh(b, "cube");
    int box = b.node("box"), mirror = b.node("mirror"), viewer = b.node("viewer");
    b.m.nodes[size_t(box)].mesh = mesh;
    b.m.nodes[size_t(mirror)].mesh = mesh;
    b.m.nodes[size_t(mirror)].matrix = {-1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, -3, 0, 1};
    tg::Camera cam;
    cam.type = "perspective";
    cam.name = "cam";
    cam.perspective.yfov = 0.8;
    cam.perspective.znear = 0.1;
    cam.perspective.zfar = 100;
    cam.perspective.aspectRatio = 1.5;
    b.m.cameras.push_back(cam);
    b.m.nodes[size_t(viewer)].camera = 0;
    b.m.nodes[size_t(viewer)].translation = {0, 0, 10};
    tg::Scene sc;
    sc.nodes = {box, mirror, viewer};
    b.m.scenes.push_back(sc);
    b.m.defaultScene = 0;
    if (kind == RTP_GLTF_TEST_STATIC_BOX) {
        b.m.nodes.resize(1);
        b.m.nodes[0].translation = {1, 2, 3};
        b.m.cameras.clear();
        b.m.scenes[0].nodes = {0};
        return;
    }

    const char *interp = kind == RTP_GLTF_TEST_BOX_STEP ? "STEP" : kind == RTP_GLTF_TEST_BOX_LINEAR ? "LINEAR" : "CUBICSPLINE";
    bool cubic = kind == RTP_GLTF_TEST_BOX_CUBIC;
    std::vector<float> times = {0.0f, 0.8f, 2.0f};
    int input = b.floats(times, 1, TINYGLTF_TYPE_SCALAR, true);
    float tv[3][3] = {{0, 0, 0}, {1, 2, -1}, {3, 0, 1}};
    float rv[3][4] = {{0, 0, 0, 1}, {0, 0, 0, 0}, {0, 0, 0, 0}};
    quat_axis_angle(0, 0, 1, 90, rv[1]);
    quat_axis_angle(1, 1, 0, 120, rv[2]);
    float sv[3][3] = {{1, 1, 1}, {2, 0.5f, 1}, {1, 1, 3}};
    std::vector<float> T, R, S;
    for (int k = 0; k < 3; k++) {
        float kf = float(k);
        float ta[3] = {kf + 1, 0, -1}, tb[3] = {0, 2, kf};
        float ra[4] = {0, 0, 0.1f * (kf + 1), 0}, rb[4] = {0.2f, 0, 0, -0.1f * kf};
        float sa[3] = {0.5f, 0, 0}, sb[3] = {0, 0, 0.25f * (kf + 1)};
        if (cubic) {
            T.insert(T.end(), ta, ta + 3);
            R.insert(R.end(), ra, ra + 4);
            S.insert(S.end(), sa, sa + 3);
        }
        T.insert(T.end(), tv[k], tv[k] + 3);
        R.insert(R.end(), rv[k], rv[k] + 4);
        S.insert(S.end(), sv[k], sv[k] + 3);
        if (cubic) {
            T.insert(T.end(), tb, tb + 3);
            R.insert(R.end(), rb, rb + 4);
            S.insert(S.end(), sb, sb + 3);
        }
    }
    tg::Animation an;
    an.name = "move";
    add_channel(b, an, box, "translation", interp, input, T, 3);
    add_channel(b, an, box, "rotation", interp, input, R, 4);
    add_channel(b, an, box, "scale", interp, input, S, 3);
    b.m.animations.push_back(an);
}

void build_cylinder(Builder &b, uint32_t segments, uint32_t rings)
{
    std::vector<float> pos, nrm, wts;
    std::vector<uint16_t> jts;
    std::vector<uint32_t> idx;
    for (uint32_t r = 0; r <= rings; r++)
        for (uint32_t s = 0; s < segments; s++) {
            double a = 2 * PI * s / segments, y = 2.0 * r / rings, h = y / 2;
            pos.insert(pos.end(), {float(0.5 * std::cos(a)), float(y), float(-0.5 * std::sin(a))});
            nrm.insert(nrm.end(), {float(std::cos(a)), 0.0f, float(-std::sin(a))});
            float k = (r % 2) ? 2.0f : 1.0f;
            wts.insert(wts.end(), {float(1 - h) * k, float(h) * k, 0.0f, 0.0f});
            jts.insert(jts.end(), {0, 1, 0, 0});
        }
    for (uint32_t r = 0; r < rings; r++)
        for (uint32_t s = 0; s < segments; s++) {
            uint32_t s1 = (s + 1) % segments;
            uint32_t a = r * segments + s, bb = r * segments + s1, c = (r + 1) * segments + s1,
                     d = (r + 1) * segments + s;
            /* Outward CCW: angle grows towards -Z from +X, i.e. counter-
             * clockwise seen from +Y; (a, b, c) faces outward. */
            idx.insert(idx.end(), {a, bb, c, a, c, d});
        }
    tg::Primitive p;
    p.mode = TINYGLTF_MODE_TRIANGLES;
    p.attributes["POSITION"] = b.floats(pos, 3, TINYGLTF_TYPE_VEC3, true, TINYGLTF_TARGET_ARRAY_BUFFER);
    p.attributes["NORMAL"] = b.floats(nrm, 3, TINYGLTF_TYPE_VEC3, false, TINYGLTF_TARGET_ARRAY_BUFFER);
    p.attributes["WEIGHTS_0"] = b.floats(wts, 4, TINYGLTF_TYPE_VEC4, false, TINYGLTF_TARGET_ARRAY_BUFFER);
    int jv = b.view(jts.data(), jts.size() * 2, TINYGLTF_TARGET_ARRAY_BUFFER);
    p.attributes["JOINTS_0"] = b.accessor(jv, TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT, TINYGLTF_TYPE_VEC4, jts.size() / 4);
    int iv = b.view(idx.data(), idx.size() * 4, TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER);
    p.indices = b.accessor(iv, TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT, TINYGLTF_TYPE_SCALAR, idx.size());
    tg::Mesh mesh;
    mesh.name = "cylinder";
    mesh.primitives.push_back(p);
    b.m.meshes.push_back(mesh);

    /* Ground quad at y = -1, CCW seen from +Y. */
    std::vector<float> gp = {-2, -1, -2, -2, -1, 2, 2, -1, 2, 2, -1, -2};
    std::vector<uint16_t> gi = {0, 1, 2, 0, 2, 3};
    tg::Primitive gpr;
    gpr.mode = TINYGLTF_MODE_TRIANGLES;
    gpr.attributes["POSITION"] = b.floats(gp, 3, TINYGLTF_TYPE_VEC3, true, TINYGLTF_TARGET_ARRAY_BUFFER);
    gpr.indices = b.indices(gi);
    tg::Mesh ground;
    ground.name = "ground";
    ground.primitives.push_back(gpr);
    b.m.meshes.push_back(ground);

    int root = b.node("root"), bone = b.node("bone"), skinned = b.node("skinned"), gnode = b.node("ground");
    b.m.nodes[size_t(root)].children = {bone};
    b.m.nodes[size_t(bone)].translation = {0, 1, 0};
    b.m.nodes[size_t(skinned)].mesh = 0;
    b.m.nodes[size_t(skinned)].skin = 0;
    b.m.nodes[size_t(skinned)].translation = {5, 0, 0};
    b.m.nodes[size_t(gnode)].mesh = 1;
    std::vector<float> ibm = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1,
                              1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, -1, 0, 1};
    tg::Skin sk;
    sk.name = "skeleton";
    sk.joints = {root, bone};
    sk.skeleton = root;
    sk.inverseBindMatrices = b.floats(ibm, 16, TINYGLTF_TYPE_MAT4, false);
    b.m.skins.push_back(sk);
    tg::Scene sc;
    sc.nodes = {root, skinned, gnode};
    b.m.scenes.push_back(sc);
    b.m.defaultScene = 0;

    std::vector<float> times = {0.0f, 1.0f};
    int input = b.floats(times, 1, TINYGLTF_TYPE_SCALAR, true);
    float q[4];
    quat_axis_angle(0, 0, 1, 90, q);
    tg::Animation an;
    an.name = "bend";
    add_channel(b, an, root, "translation", "LINEAR", input, {0, 0, 0, 1, 0, 0}, 3);
    add_channel(b, an, bone, "rotation", "LINEAR", input, {0, 0, 0, 1, q[0], q[1], q[2], q[3]}, 4);
    b.m.animations.push_back(an);
}

void build_morph(Builder &b)
{
    tg::Primitive p;
    add_cube_mesh(b, "morph", &p);
    std::vector<float> pos, nrm;
    std::vector<uint16_t> idx;
    cube(pos, nrm, idx);
    size_t nv = pos.size() / 3;
    std::vector<float> d0(nv * 3, 0.0f), zero(nv * 3, 0.0f);
    std::vector<uint16_t> sparse_idx;
    std::vector<float> sparse_val;
    for (size_t v = 0; v < nv; v++) {
        if (pos[v * 3] > 0 && pos[v * 3 + 1] > 0) d0[v * 3 + 1] = 0.5f; /* not affine */
        if (pos[v * 3] > 0) {
            sparse_idx.push_back(uint16_t(v));
            sparse_val.insert(sparse_val.end(), {0.3f, 0.0f, 0.0f});
        }
    }
    std::map<std::string, int> t0, t1;
    t0["POSITION"] = b.floats(d0, 3, TINYGLTF_TYPE_VEC3, true, TINYGLTF_TARGET_ARRAY_BUFFER);
    t0["NORMAL"] = b.floats(zero, 3, TINYGLTF_TYPE_VEC3, false, TINYGLTF_TARGET_ARRAY_BUFFER);
    int a1 = b.accessor(-1, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, nv);
    {
        tg::Accessor &a = b.m.accessors[size_t(a1)];
        a.minValues = {0, 0, 0};
        a.maxValues = {0.3, 0, 0};
    }
    int siv = b.view(sparse_idx.data(), sparse_idx.size() * 2, 0);
    int svv = b.view(sparse_val.data(), sparse_val.size() * 4, 0);
    {
        tg::Accessor &a = b.m.accessors[size_t(a1)];
        a.sparse.isSparse = true;
        a.sparse.count = int(sparse_idx.size());
        a.sparse.indices.bufferView = siv;
        a.sparse.indices.byteOffset = 0;
        a.sparse.indices.componentType = TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT;
        a.sparse.values.bufferView = svv;
        a.sparse.values.byteOffset = 0;
    }
    t1["POSITION"] = a1;
    tg::Mesh &mesh = b.m.meshes[0];
    mesh.primitives[0].targets = {t0, t1};
    mesh.weights = {0.5, 0.0};
    int pulse = b.node("pulse"), rest = b.node("rest");
    b.m.nodes[size_t(pulse)].mesh = 0;
    b.m.nodes[size_t(pulse)].translation = {0, 0, 2};
    b.m.nodes[size_t(rest)].mesh = 0;
    b.m.nodes[size_t(rest)].translation = {3, 0, 0};
    tg::Scene sc;
    sc.nodes = {pulse, rest};
    b.m.scenes.push_back(sc);
    b.m.defaultScene = 0;
    std::vector<float> times = {0.0f, 1.0f, 2.0f};
    int input = b.floats(times, 1, TINYGLTF_TYPE_SCALAR, true);
    tg::Animation an;
    an.name = "pulse";
    add_channel(b, an, pulse, "weights", "LINEAR", input, {0, 0, 1, 0.5f, 0.25f, 1}, 1);
    b.m.animations.push_back(an);
}

bool ends_with(const std::string &s, const char *suffix)
{
    size_t n = strlen(suffix);
    if (s.size() < n) return false;
    for (size_t i = 0; i < n; i++)
        if (tolower(static_cast<unsigned char>(s[s.size() - n + i])) != suffix[i]) return false;
    return true;
}

rtp_status write_asset(const char *path, rtp_gltf_test_kind kind, const rtp_gltf_test_params *params, rtp_error *err)
{
    rtp_gltf_test_params prm;
    memset(&prm, 0, sizeof prm);
    if (params) prm = *params;
    if (!prm.segments) prm.segments = 16;
    if (!prm.rings) prm.rings = 8;
    if (prm.segments < 3 || prm.rings < 1 || uint64_t(prm.segments) * (prm.rings + 1) > 50000000u)
        return rtp_fail(err, RTP_ERR_USAGE, "%s: cylinder needs segments >= 3, rings >= 1 (got %u, %u)", path,
                        prm.segments, prm.rings);
    Builder b;
    switch (kind) {
    case RTP_GLTF_TEST_BOX_STEP:
    case RTP_GLTF_TEST_BOX_LINEAR:
    case RTP_GLTF_TEST_BOX_CUBIC:
    case RTP_GLTF_TEST_STATIC_BOX: build_box(b, kind); break;
    case RTP_GLTF_TEST_SKINNED_CYLINDER: build_cylinder(b, prm.segments, prm.rings); break;
    case RTP_GLTF_TEST_MORPH_CUBE: build_morph(b); break;
    default: return rtp_fail(err, RTP_ERR_USAGE, "%s: unknown test asset kind %d", path, int(kind));
    }
    std::string p = path;
    bool glb = ends_with(p, ".glb");
    bool external = !glb && prm.external_buffer;
    if (external) {
        std::string stem = p.substr(p.find_last_of('/') == std::string::npos ? 0 : p.find_last_of('/') + 1);
        size_t dot = stem.find_last_of('.');
        if (dot != std::string::npos) stem = stem.substr(0, dot);
        b.m.buffers[0].uri = stem + ".bin";
    }
    char tmp[4096];
    rtp_temp_path_for(path, tmp, sizeof tmp);
    tg::TinyGLTF writer;
    if (!writer.WriteGltfSceneToFile(&b.m, tmp, false, !external, true, glb)) {
        remove(tmp);
        return rtp_fail(err, RTP_ERR_IO, "%s: tinygltf could not write the file", path);
    }
    return rtp_rename_into_place(tmp, path, err);
}

}  // namespace

extern "C" rtp_status rtp_gltf_write_test_asset(const char *path, rtp_gltf_test_kind kind,
                                                const rtp_gltf_test_params *params, rtp_error *err)
{
    try {
        return write_asset(path, kind, params, err);
    } catch (const std::bad_alloc &) {
        return rtp_fail(err, RTP_ERR_NOMEM, "%s: out of memory", path);
    } catch (const std::exception &e) {
        return rtp_fail(err, RTP_ERR_RUNTIME, "%s: %s", path, e.what());
    } catch (...) {
        return rtp_fail(err, RTP_ERR_RUNTIME, "%s: unexpected error", path);
    }
}
