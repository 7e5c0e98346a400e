/* bench_wide.c - the BVH2 -> BVH8 collapse (rtp_wide_build): wall time per
 * collapse at each thread count (fresh buffers every time, as the player's
 * first frame pays them; CPU time beside it, as the machines are shared), and a hash of the output, which must not depend on
 * the thread count (the run fails when it does). Run it with
 * OMP_WAIT_POLICY=passive for CPU times without spinning (libgomp reads the
 * variable at load, before main).
 *
 *   bench_wide [--threads 1,2] [--reps R] [--data DIR] [--meshes grid1m,cloth,bunny,horse]
 *
 * Meshes (bench_mesh.c) and BVH2 (SAH) as bench_trace builds them. Measured, never
 * asserted (apart from the determinism check). */
#include "bench_mesh.h"
#include "rtp_accel.h"
#include "rtp_wide.h"

#include <omp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <xxhash.h>

#ifndef RTPACK_SHARED_DATA_DEFAULT
#define RTPACK_SHARED_DATA_DEFAULT "../shared/data"
#endif

static double clock_ms(clockid_t id)
{
    struct timespec t;
    clock_gettime(id, &t);
    return 1e3 * (double)t.tv_sec + 1e-6 * (double)t.tv_nsec;
}

static int cmp_d(const void *a, const void *b)
{
    const double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

static uint64_t wide_hash(const rtp_wide *w)
{
    XXH3_state_t *st = XXH3_createState();
    XXH3_64bits_reset(st);
    XXH3_64bits_update(st, w->nodes, (size_t)w->node_count * sizeof *w->nodes);
    XXH3_64bits_update(st, w->fnodes, (size_t)w->node_count * sizeof *w->fnodes);
    XXH3_64bits_update(st, w->tris, (size_t)w->tri_count * 9 * sizeof(float));
    const uint64_t h = XXH3_64bits_digest(st);
    XXH3_freeState(st);
    return h;
}

int main(int argc, char **argv)
{
    const char *threads = "1,2", *data = RTPACK_SHARED_DATA_DEFAULT, *meshes = "grid1m,cloth,bunny,horse";
    int reps = 7;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--threads") && i + 1 < argc) threads = argv[++i];
        else if (!strcmp(argv[i], "--reps") && i + 1 < argc) reps = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--data") && i + 1 < argc) data = argv[++i];
        else if (!strcmp(argv[i], "--meshes") && i + 1 < argc) meshes = argv[++i];
        else {
            fprintf(stderr, "usage: bench_wide [--threads 1,2] [--reps R] [--data DIR] [--meshes a,b]\n");
            return 1;
        }
    }
    if (reps < 1) reps = 1;
    if (reps > 64) reps = 64;
    int bad = 0;
    char list[512];
    snprintf(list, sizeof list, "%s", meshes);
    for (char *save = NULL, *tok = strtok_r(list, ",", &save); tok; tok = strtok_r(NULL, ",", &save)) {
        bench_mesh m;
        if (!bench_mesh_load(&m, tok, data)) {
            printf("== %s: not available, skipped\n", tok);
            continue;
        }
        rtp_error err = {0};
        rtp_build_options opt = {RTP_BUILDER_SAH, 0, 2};
        rtp_bvh bvh;
        if (rtp_bvh_build(m.pos, m.nv, m.idx, m.nt, &opt, &bvh, &err) != RTP_OK) {
            fprintf(stderr, "bvh build: %s\n", err.message);
            return 1;
        }
        uint32_t *bidx = bench_mesh_permute(&m, bvh.prim_order);
        if (!bidx) {
            fprintf(stderr, "bench_wide: out of memory\n");
            return 1;
        }
        printf("== %s: %u triangles, BVH2 %u nodes\n", tok, m.nt, bvh.node_count);
        uint64_t first_hash = 0;
        int have_hash = 0;
        char tl[128];
        snprintf(tl, sizeof tl, "%s", threads);
        for (char *s2 = NULL, *tt = strtok_r(tl, ",", &s2); tt; tt = strtok_r(NULL, ",", &s2)) {
            const int nt = atoi(tt) > 0 ? atoi(tt) : 1;
            omp_set_num_threads(nt);
            double ms[64], cpu[64];
            rtp_wide w;
            uint64_t h = 0;
            uint32_t nodes = 0;
            for (int r = 0; r < reps; r++) {
                const double t0 = clock_ms(CLOCK_MONOTONIC), c0 = clock_ms(CLOCK_PROCESS_CPUTIME_ID);
                if (rtp_wide_build(bvh.nodes, bvh.node_count, m.pos, bidx, &w, &err) != RTP_OK) {
                    fprintf(stderr, "wide build: %s\n", err.message);
                    return 1;
                }
                ms[r] = clock_ms(CLOCK_MONOTONIC) - t0;
                cpu[r] = clock_ms(CLOCK_PROCESS_CPUTIME_ID) - c0;
                if (r == 0) {
                    h = wide_hash(&w);
                    nodes = w.node_count;
                    if (rtp_wide_check(&w, m.pos, m.nv, bidx, m.nt, &err) != RTP_OK) {
                        printf("   check failed: %s\n", err.message);
                        bad = 1;
                    }
                }
                rtp_wide_free(&w);
            }
            const double first = ms[0];
            qsort(ms, (size_t)reps, sizeof *ms, cmp_d);
            qsort(cpu, (size_t)reps, sizeof *cpu, cmp_d);
            printf("   %d threads: collapse median %.1f ms (min %.1f, max %.1f, first %.1f), CPU median %.1f ms, over %d;"
                   " %u nodes, hash %016llx\n",
                   nt, ms[reps / 2], ms[0], ms[reps - 1], first, cpu[reps / 2], reps, nodes, (unsigned long long)h);
            if (have_hash && h != first_hash) {
                printf("   OUTPUT DIFFERS WITH THE THREAD COUNT\n");
                bad = 1;
            }
            first_hash = h, have_hash = 1;
        }
        free(bidx);
        rtp_bvh_free(&bvh);
        bench_mesh_free(&m);
    }
    return bad;
}
