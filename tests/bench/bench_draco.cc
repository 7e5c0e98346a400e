// bench_draco.cc - the Draco comparison of bench_format: each frame encoded
// independently by draco::Encoder (Draco has no temporal coding) with the
// fewest position quantization bits whose bound meets the same per-coordinate
// maximum error as the .rtpack file. C++ only because Draco is a C++ library.
#include <draco/compression/decode.h>
#include <draco/compression/encode.h>
#include <draco/mesh/mesh.h>

#include <chrono>
#include <cmath>
#include <cstdint>

extern "C" int bench_draco_frame(const float *pos, uint32_t nv, const uint32_t *tris, uint32_t nt, double max_error,
                                 int sequential, uint64_t *bytes, double *encode_ms, double *decode_ms, int *bits_out);

extern "C" int bench_draco_frame(const float *pos, uint32_t nv, const uint32_t *tris, uint32_t nt, double max_error,
                                 int sequential, uint64_t *bytes, double *encode_ms, double *decode_ms, int *bits_out)
{
    draco::Mesh mesh;
    draco::GeometryAttribute ga;
    ga.Init(draco::GeometryAttribute::POSITION, nullptr, 3, draco::DT_FLOAT32, false, sizeof(float) * 3, 0);
    int att = mesh.AddAttribute(ga, true, nv);
    mesh.set_num_points(nv);
    float lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (uint32_t i = 0; i < nv; i++) {
        mesh.attribute(att)->SetAttributeValue(draco::AttributeValueIndex(i), pos + 3 * (size_t)i);
        for (int k = 0; k < 3; k++) {
            lo[k] = std::fmin(lo[k], pos[3 * (size_t)i + k]);
            hi[k] = std::fmax(hi[k], pos[3 * (size_t)i + k]);
        }
    }
    for (uint32_t t = 0; t < nt; t++) {
        draco::Mesh::Face f;
        for (int k = 0; k < 3; k++) f[k] = draco::PointIndex(tris[3 * (size_t)t + k]);
        mesh.AddFace(f);
    }
    // Draco's position quantization: one range (the largest extent) split
    // into 2^bits - 1 steps, error <= step / 2 per coordinate.
    double range = 0;
    for (int k = 0; k < 3; k++) range = std::fmax(range, (double)hi[k] - lo[k]);
    int bits = 1;
    while (bits < 30 && range / (std::ldexp(1.0, bits) - 1) / 2 > max_error) bits++;
    *bits_out = bits;
    draco::Encoder enc;
    enc.SetAttributeQuantization(draco::GeometryAttribute::POSITION, bits);
    enc.SetSpeedOptions(5, 5);
    if (sequential) enc.SetEncodingMethod(draco::MESH_SEQUENTIAL_ENCODING);
    draco::EncoderBuffer eb;
    auto t0 = std::chrono::steady_clock::now();
    if (!enc.EncodeMeshToBuffer(mesh, &eb).ok()) return -1;
    auto t1 = std::chrono::steady_clock::now();
    draco::DecoderBuffer db;
    db.Init(eb.data(), eb.size());
    draco::Decoder dec;
    auto res = dec.DecodeMeshFromBuffer(&db);
    auto t2 = std::chrono::steady_clock::now();
    if (!res.ok()) return -1;
    *bytes = eb.size();
    *encode_ms = std::chrono::duration<double, std::milli>(t1 - t0).count();
    *decode_ms = std::chrono::duration<double, std::milli>(t2 - t1).count();
    return 0;
}
