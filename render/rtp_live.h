/* rtp_live.h - a hierarchy kept current frame by frame: the player's working
 * copy of a stored BVH or skd-tree, refitted to decoded positions, rebuilt
 * when a policy says so, and handed to the renderer as an rtp_geometry.
 *
 * A static scene never needs a copy: rtp_live_borrow uses the mapped nodes
 * and triangles in place. */
#ifndef RTP_LIVE_H
#define RTP_LIVE_H

#include "rtp_render.h"
#include "rtp_wide.h"
#include "rtpack.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct rtp_live {
    rtp_hier_kind kind;
    void *nodes;              /* owned copy (rtp_bvh_node or rtp_skd_node), or NULL when borrowed */
    const void *view_nodes;   /* what is traced: the copy or the mapping */
    uint32_t node_count;
    uint32_t *triangles;      /* owned leaf-order copy, or NULL when borrowed */
    const uint32_t *view_triangles;
    uint32_t triangle_count;
    float bmin[3], bmax[3];   /* skd root region */
    double built_cost;        /* SAH cost right after load or rebuild */
    int refitted;             /* refitted since: rtp_live_cost walks the nodes */
    int want_wide;            /* keep a BVH8 collapsed from the BVH2 current */
    rtp_wide wide;
} rtp_live;

/* Copies the stored hierarchy (to be refitted). */
rtp_status rtp_live_load(rtp_live *l, const rtp_hierarchy_view *h, rtp_error *err);
/* Uses the stored hierarchy in place (static scenes, and an animated one at
 * its start frame, which it was built for); frees a copy l held before. */
void rtp_live_borrow(rtp_live *l, const rtp_hierarchy_view *h);
void rtp_live_free(rtp_live *l);

void rtp_live_refit(rtp_live *l, const float *positions);
/* SAH cost of the nodes as they are: built_cost while nothing was refitted
 * since the load, borrow or rebuild (no walk: a 1M-node tree costs 3-5 ms). */
double rtp_live_cost(const rtp_live *l);
/* A fresh build over positions (the kind's SAH builder); keeps the object
 * on failure. */
rtp_status rtp_live_rebuild(rtp_live *l, const float *positions, uint32_t vertex_count, int threads, rtp_error *err);

/* Re-collapses the BVH8 from the current BVH2 (after a refit or rebuild)
 * and copies the triangles over positions (the ones to be traced) into its
 * blocks, when want_wide is set. */
rtp_status rtp_live_update_wide(rtp_live *l, const float *positions, rtp_error *err);

/* The geometry to trace with these positions and normals. */
rtp_geometry rtp_live_geometry(const rtp_live *l, const float *positions, const float *normals);

#ifdef __cplusplus
}
#endif
#endif
