/* bench_mesh.h - the meshes the traversal and collapse benchmarks run on
 * (bench_trace, bench_wide): one flat triangle mesh from frame 0 of a
 * sample or of a PLY scan. */
#ifndef RTP_BENCH_MESH_H
#define RTP_BENCH_MESH_H

#include <stdint.h>

typedef struct bench_mesh {
    char name[64];
    float *pos; /* padded by 4 floats: Embree reads 16 bytes per vertex */
    uint32_t *idx;
    uint32_t nv, nt;
} bench_mesh;

/* "cloth" and "grid1m" (the 1M grid of ../shared/BENCH-SCENES.md, exactly)
 * are the samples; "bunny", "horse" or any other name a PLY file under
 * data (the scans of <shared>/static). Every fixed-topology object of
 * frame 0, in one mesh. 0 when it cannot be loaded (an import error is
 * printed to stderr); m is then empty. */
int bench_mesh_load(bench_mesh *m, const char *what, const char *data);
void bench_mesh_free(bench_mesh *m);
/* The triangles in a builder's order (order[k]: input index of the k-th);
 * malloc'd, NULL when out of memory. */
uint32_t *bench_mesh_permute(const bench_mesh *m, const uint32_t *order);

#endif
