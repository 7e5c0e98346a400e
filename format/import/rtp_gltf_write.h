/* rtp_gltf_write.h - writes small, exactly known glTF 2.0 assets (through
 * tinygltf) for tests and benchmarks. C API over a C++ implementation
 * (gltf_write.cc); no C++ type crosses it.
 *
 * Every asset below is fully specified here, so a test can compute expected
 * positions in closed form. All keyframe times and values are written as
 * 32-bit floats: compare against the float-rounded numbers.
 *
 * BOX_STEP / BOX_LINEAR / BOX_CUBIC
 *   mesh 0 "cube": the axis-aligned cube [-0.5, 0.5]^3, 24 vertices (4 per
 *   face, outward NORMALs), 12 triangles, counter-clockwise seen from outside.
 *   node 0 "box"   : mesh 0, animated (see below).
 *   node 1 "mirror": mesh 0 again (one mesh, two instances), never animated,
 *                    matrix = translate(0, -3, 0) * scale(-1, 1, 1), a
 *                    negative determinant: the importer must flip winding.
 *   node 2 "viewer": no mesh; a perspective camera "cam" (yfov 0.8 rad)
 *                    at translation (0, 0, 10), never animated.
 *   scene 0 = [0, 1, 2]. Animation 0 "move", three channels on node 0, all
 *   with the kind's interpolation, key times {0, 0.8, 2.0}:
 *     translation v = (0,0,0), (1,2,-1), (3,0,1)
 *     rotation    v = identity, 90 deg about +Z, 120 deg about
 *                     normalize(1,1,0)       (quaternions x, y, z, w)
 *     scale       v = (1,1,1), (2,0.5,1), (1,1,3)
 *   CUBICSPLINE tangents (in a_k, out b_k; key k = 0, 1, 2):
 *     translation a_k = (k+1, 0, -1),        b_k = (0, 2, k)
 *     rotation    a_k = (0, 0, 0.1*(k+1), 0), b_k = (0.2, 0, 0, -0.1*k)
 *     scale       a_k = (0.5, 0, 0),         b_k = (0, 0, 0.25*(k+1))
 *
 * SKINNED_CYLINDER (segments >= 3, rings >= 1; 0 = 16 and 8)
 *   mesh 0 "cylinder": radius 0.5 around +Y from y = 0 to y = 2, no caps;
 *   (rings+1) rows of `segments` vertices: vertex (r, s) has index
 *   r*segments + s at (0.5 cos a, 2 r / rings, -0.5 sin a), a = 2 pi s /
 *   segments, NORMAL (cos a, 0, -sin a); 2*rings*segments triangles.
 *   JOINTS_0 (UNSIGNED_SHORT) = (0, 1, 0, 0); WEIGHTS_0 (FLOAT) =
 *   ((1-h), h, 0, 0) * (r odd ? 2 : 1) with h = y / 2: odd rows deliberately
 *   do not sum to one and must be renormalized.
 *   node 0 "root" : joint 0, animated translation.
 *   node 1 "bone" : joint 1, child of node 0, translation (0, 1, 0),
 *                   animated rotation.
 *   node 2 "skinned": mesh 0, skin 0, translation (5, 0, 0) (which the spec
 *                   says a skinned mesh ignores).
 *   node 3 "ground": mesh 1 "ground", a 2-triangle quad at y = -1
 *                   (x, z in [-2, 2]), never animated.
 *   skin 0: joints [0, 1], inverseBindMatrices = identity, translate(0,-1,0).
 *   scene 0 = [0, 2, 3]. Animation 0 "bend", LINEAR, times {0, 1}:
 *     node 0 translation (0,0,0) -> (1,0,0)
 *     node 1 rotation identity -> 90 deg about +Z
 *
 * MORPH_CUBE
 *   mesh 0 "morph": the cube of BOX_*, two morph targets, mesh weights
 *   [0.5, 0]:
 *     target 0 POSITION: (0, 0.5, 0) for vertices with x > 0 and y > 0, else
 *              0 (the top +X edge: not an affine change of the cube);
 *              NORMAL:   0 (explicit zero accessor).
 *     target 1 POSITION: a SPARSE accessor (no bufferView): (0.3, 0, 0) for
 *              vertices with x > 0, all others 0.
 *   node 0 "pulse": mesh 0, translation (0, 0, 2), weights animated.
 *   node 1 "rest" : mesh 0, translation (3, 0, 0), not animated: the mesh's
 *                   default weights [0.5, 0] apply.
 *   scene 0 = [0, 1]. Animation 0 "pulse", LINEAR on node 0 weights, times
 *   {0, 1, 2}: [0, 0], [1, 0.5], [0.25, 1].
 *
 * STATIC_BOX
 *   the cube of BOX_* on node 0 "box" at translation (1, 2, 3); no animation.
 *
 * Output: ".glb" paths give a binary file; otherwise .gltf with the buffer
 * embedded as a data URI, or, with external_buffer, in "<stem>.bin" next to
 * it. Written to a temporary name and renamed into place.
 */
#ifndef RTP_GLTF_WRITE_H
#define RTP_GLTF_WRITE_H

#include "rtp_base.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef enum rtp_gltf_test_kind {
    RTP_GLTF_TEST_BOX_STEP = 0,
    RTP_GLTF_TEST_BOX_LINEAR = 1,
    RTP_GLTF_TEST_BOX_CUBIC = 2,
    RTP_GLTF_TEST_SKINNED_CYLINDER = 3,
    RTP_GLTF_TEST_MORPH_CUBE = 4,
    RTP_GLTF_TEST_STATIC_BOX = 5,
} rtp_gltf_test_kind;

typedef struct rtp_gltf_test_params {
    uint32_t segments;   /* SKINNED_CYLINDER: around the axis; 0 = 16 */
    uint32_t rings;      /* SKINNED_CYLINDER: along the axis; 0 = 8 */
    int external_buffer; /* .gltf only: write the buffer to "<stem>.bin" */
} rtp_gltf_test_params;

/* params may be NULL (defaults). Returns RTP_OK or fills err. */
rtp_status rtp_gltf_write_test_asset(const char *path, rtp_gltf_test_kind kind,
                                     const rtp_gltf_test_params *params, rtp_error *err);

#ifdef __cplusplus
}
#endif
#endif
