/* testaccel.h - the three structures (BVH2, BVH8, skd-tree) built over one
 * test mesh, for the traversal tests; include after <cmocka.h>. */
#ifndef RTP_TESTACCEL_H
#define RTP_TESTACCEL_H

#include "rtp_accel.h"
#include "rtp_skd.h"
#include "rtp_wide.h"
#include "testmesh.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct accel {
    const tm_mesh *m;
    rtp_bvh bvh;
    uint32_t *bidx; /* the mesh's triangles in BVH2 leaf order */
    rtp_wide wide;
    rtp_skd skd;
    uint32_t *sidx; /* in skd leaf order */
} accel;

static inline uint32_t *accel_permute(const tm_mesh *m, const uint32_t *order)
{
    uint32_t *out = malloc((size_t)m->nt * 12 + 12);
    assert_non_null(out);
    for (uint32_t k = 0; k < m->nt; k++)
        for (int v = 0; v < 3; v++) out[3 * (size_t)k + v] = m->idx[3 * (size_t)order[k] + v];
    return out;
}

/* opt: the BVH2's build options (NULL = defaults); the BVH8 is collapsed
 * from it and checked (rtp_wide_check), the skd built with defaults. */
static inline void accel_build(accel *a, const tm_mesh *m, const rtp_build_options *opt)
{
    memset(a, 0, sizeof *a);
    a->m = m;
    rtp_error err = {0};
    assert_int_equal(rtp_bvh_build(m->pos, m->nv, m->idx, m->nt, opt, &a->bvh, &err), RTP_OK);
    a->bidx = accel_permute(m, a->bvh.prim_order);
    assert_int_equal(rtp_wide_build(a->bvh.nodes, a->bvh.node_count, m->pos, a->bidx, &a->wide, &err), RTP_OK);
    rtp_status st = rtp_wide_check(&a->wide, m->pos, m->nv, a->bidx, m->nt, &err);
    if (st) fprintf(stderr, "%s\n", err.message);
    assert_int_equal(st, RTP_OK);
    assert_int_equal(rtp_skd_build(m->pos, m->nv, m->idx, m->nt, NULL, &a->skd, &err), RTP_OK);
    a->sidx = accel_permute(m, a->skd.prim_order);
}

static inline void accel_free(accel *a)
{
    rtp_bvh_free(&a->bvh);
    rtp_wide_free(&a->wide);
    rtp_skd_free(&a->skd);
    free(a->bidx);
    free(a->sidx);
}

#endif
