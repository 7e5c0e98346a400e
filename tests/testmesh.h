/* testmesh.h - generated meshes shared by the hierarchy and traversal tests:
 * random soups, spheres and the hard cases (shared centroids, degenerate,
 * duplicate, geometric and wide-range coordinates). Deterministic. */
#ifndef RTP_TESTMESH_H
#define RTP_TESTMESH_H

#include <stdint.h>

typedef struct tm_mesh {
    float *pos;
    uint32_t *idx;
    uint32_t nv, nt;
} tm_mesh;

void tm_mesh_free(tm_mesh *m);
double tm_rnd(void);
void tm_mesh_alloc(tm_mesh *m, uint32_t nv, uint32_t nt);
tm_mesh tm_soup(uint32_t nt, double org, double size, double tri, uint64_t seed);
tm_mesh tm_sphere(uint32_t n, double r);
/* Closed UV sphere (poles single vertices, every edge in exactly two
 * triangles) of radius r about c, and the closed cube [-1,1]^3 with n x n
 * quads a face on a shared lattice (vertices at exact multiples of 2/n). */
tm_mesh tm_closed_sphere(uint32_t rings, uint32_t cols, double r, const double c[3]);
tm_mesh tm_closed_cube(uint32_t n);
tm_mesh tm_same_centroid(uint32_t nt);
tm_mesh tm_degenerate(uint32_t nt);
tm_mesh tm_duplicates(uint32_t nt);
tm_mesh tm_geometric(uint32_t nt);
tm_mesh tm_wide_range(uint32_t nt);
void tm_offset_mesh(tm_mesh *m, float off);
extern uint64_t tm_rng_state;

#endif
