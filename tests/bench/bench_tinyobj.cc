// bench_tinyobj.cc - tinyobjloader, the OBJ peer of bench_import: LoadObj on
// a file, triangulating as our importer does (fans). C++ only because
// tinyobjloader is a C++ library; a benchmark peer, never linked into the
// tools.
#define TINYOBJLOADER_IMPLEMENTATION
#include <tiny_obj_loader.h>

#include <cstdint>
#include <string>
#include <vector>

extern "C" int bench_tinyobj_load(const char *path, uint64_t *vertices, uint64_t *triangles);

// Loads path; returns 1 on success with the vertex and triangle counts (so
// the caller can check both loaders saw the same mesh), 0 on failure.
extern "C" int bench_tinyobj_load(const char *path, uint64_t *vertices, uint64_t *triangles)
{
    tinyobj::attrib_t attrib;
    std::vector<tinyobj::shape_t> shapes;
    std::vector<tinyobj::material_t> materials;
    std::string warn, err;
    bool ok = tinyobj::LoadObj(&attrib, &shapes, &materials, &warn, &err, path, nullptr, true);
    if (!ok) return 0;
    uint64_t t = 0;
    for (const tinyobj::shape_t &s : shapes) t += s.mesh.num_face_vertices.size();
    *vertices = attrib.vertices.size() / 3;
    *triangles = t;
    return 1;
}
