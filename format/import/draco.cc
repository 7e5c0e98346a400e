/* draco.cc - standalone Draco (.drc) meshes through draco::Decoder.
 *
 * One object named after the file (without directory and extension), one
 * frame; positions (and normals when the stream has them) converted to float
 * by Draco's own dequantization. Point clouds are refused: there is nothing
 * to trace without faces. Every face index is checked against the point
 * count before it reaches the scene.
 */
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wshadow"
#include <draco/compression/decode.h>
#include <draco/core/decoder_buffer.h>
#pragma GCC diagnostic pop

#include "rtp_file.h"
#include "rtp_import.h"

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <new>
#include <string>

namespace {

std::string object_name(const char *path)
{
    std::string s = path;
    size_t slash = s.find_last_of('/');
    if (slash != std::string::npos) s = s.substr(slash + 1);
    size_t dot = s.find_last_of('.');
    if (dot != std::string::npos && dot > 0) s = s.substr(0, dot);
    return s;
}

/* Copies a 3-component attribute to float, point by point. */
rtp_status copy_attribute(const char *path, const char *what, const draco::Mesh &mesh,
                          const draco::PointAttribute *att, float *out, rtp_error *err)
{
    if (att->num_components() < 3)
        return rtp_fail(err, RTP_ERR_INVALID, "%s: Draco %s attribute has %d components, expected 3", path, what,
                        att->num_components());
    for (uint32_t i = 0; i < mesh.num_points(); i++) {
        float v[3];
        if (!att->ConvertValue<float>(att->mapped_index(draco::PointIndex(i)), 3, v))
            return rtp_fail(err, RTP_ERR_INVALID, "%s: Draco %s of point %u cannot be converted", path, what, i);
        for (int k = 0; k < 3; k++) {
            if (!std::isfinite(v[k]))
                return rtp_fail(err, RTP_ERR_INVALID, "%s: Draco %s of point %u is not finite", path, what, i);
            out[size_t(i) * 3 + size_t(k)] = v[k];
        }
    }
    return RTP_OK;
}

rtp_status import_drc(const char *path, rtp_scene *scene, rtp_error *err)
{
    uint8_t *data = nullptr;
    size_t size = 0;
    rtp_status st = rtp_read_file(path, &data, &size, err);
    if (st) return st;
    draco::DecoderBuffer buf;
    buf.Init(reinterpret_cast<const char *>(data), size);
    auto type = draco::Decoder::GetEncodedGeometryType(&buf);
    if (!type.ok()) {
        free(data);
        return rtp_fail(err, RTP_ERR_INVALID, "%s: not a Draco stream: %s", path, type.status().error_msg());
    }
    if (type.value() == draco::POINT_CLOUD) {
        free(data);
        return rtp_fail(err, RTP_ERR_UNSUPPORTED, "%s: Draco point cloud: no faces to compile", path);
    }
    if (type.value() != draco::TRIANGULAR_MESH) {
        free(data);
        return rtp_fail(err, RTP_ERR_UNSUPPORTED, "%s: unknown Draco geometry type %d", path, int(type.value()));
    }
    draco::Decoder decoder;
    auto res = decoder.DecodeMeshFromBuffer(&buf);
    free(data);
    if (!res.ok()) return rtp_fail(err, RTP_ERR_INVALID, "%s: Draco decoding failed: %s", path, res.status().error_msg());
    std::unique_ptr<draco::Mesh> mesh = std::move(res).value();
    uint32_t nv = mesh->num_points(), nt = mesh->num_faces();
    if (nt == 0) return rtp_fail(err, RTP_ERR_UNSUPPORTED, "%s: Draco mesh has no faces", path);
    if (nv > UINT32_MAX / 4 || nt > UINT32_MAX / 4)
        return rtp_fail(err, RTP_ERR_INVALID, "%s: Draco mesh too large (%u points, %u faces)", path, nv, nt);
    const draco::PointAttribute *pos = mesh->GetNamedAttribute(draco::GeometryAttribute::POSITION);
    if (!pos) return rtp_fail(err, RTP_ERR_INVALID, "%s: Draco mesh has no POSITION attribute", path);
    const draco::PointAttribute *nrm = mesh->GetNamedAttribute(draco::GeometryAttribute::NORMAL);

    std::string name = object_name(path);
    rtp_object *o = rtp_scene_add_object(scene, name.c_str());
    if (!o) return rtp_fail(err, RTP_ERR_NOMEM, "%s: out of memory", path);
    o->vertex_count = nv;
    o->triangle_count = nt;
    o->indices = static_cast<uint32_t *>(malloc(size_t(nt) * 3 * sizeof(uint32_t)));
    o->positions = static_cast<float *>(malloc(size_t(nv) * 3 * sizeof(float) + 1));
    if (nrm && nrm->num_components() >= 3) o->normals = static_cast<float *>(malloc(size_t(nv) * 3 * sizeof(float) + 1));
    if (!o->indices || !o->positions || (nrm && nrm->num_components() >= 3 && !o->normals))
        return rtp_fail(err, RTP_ERR_NOMEM, "%s: out of memory", path);
    for (draco::FaceIndex f(0); f < nt; ++f) {
        const draco::Mesh::Face &face = mesh->face(f);
        for (int k = 0; k < 3; k++) {
            uint32_t v = face[k].value();
            if (v >= nv)
                return rtp_fail(err, RTP_ERR_INVALID, "%s: Draco face %u references point %u of %u", path, f.value(),
                                v, nv);
            o->indices[size_t(f.value()) * 3 + size_t(k)] = v;
        }
    }
    st = copy_attribute(path, "POSITION", *mesh, pos, o->positions, err);
    if (st == RTP_OK && o->normals) st = copy_attribute(path, "NORMAL", *mesh, nrm, o->normals, err);
    if (st) return st;
    scene->frame_count = 1;
    return RTP_OK;
}

}  // namespace

extern "C" rtp_status rtp_import_drc(const char *path, const rtp_import_options *opt, rtp_scene *scene,
                                     rtp_error *err)
{
    (void)opt;
    try {
        return import_drc(path, scene, err);
    } catch (const std::bad_alloc &) {
        return rtp_fail(err, RTP_ERR_NOMEM, "%s: out of memory", path);
    } catch (const std::exception &e) {
        return rtp_fail(err, RTP_ERR_RUNTIME, "%s: %s", path, e.what());
    } catch (...) {
        return rtp_fail(err, RTP_ERR_RUNTIME, "%s: unexpected error", path);
    }
}
