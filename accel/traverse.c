/* traverse.c - single-ray closest-hit and any-hit traversal of a BVH2: the
 * scalar reference every other mode is compared against.
 *
 * Children are visited in the order of the ray's direction along the node's
 * split axis (left first when the direction is positive); the far child goes
 * on the stack with its entry distance, so an entry farther than the
 * closest hit found since its push is dropped on pop without touching the
 * node. Invalid rays (NaN/Inf, zero direction, bad interval) are refused
 * here, before any node is read. */
#include "rtp_accel_internal.h"

typedef struct stack_entry {
    uint32_t node;
    float t;
} stack_entry;

static int traverse(const rtp_bvh_node *nodes, const float *pos, const uint32_t *idx, const rtp_ray *ray,
                    rtp_hit *hit, int any)
{
    hit->t = ray->tmax;
    hit->u = hit->v = 0;
    hit->prim = RTP_NO_HIT;
    if (!nodes || !rtp_ray_valid_i(ray)) return 0;
    rtp_ray_pre p;
    rtp_ray_prepare_i(ray, &p);
    const float tmin = ray->tmin, tbox = tmin * RTP_TMIN_SCALE;
    stack_entry stack[RTP_STACK_SIZE];
    int sp = 0;
    uint32_t n = 0;
    float te;
    /* The root with the same margin as every other box (and as the packet
     * and wide kernels): see RTP_CULL_SCALE. */
    if (!rtp_slab(&p, nodes[0].bmin, nodes[0].bmax, tbox, hit->t * RTP_CULL_SCALE, &te)) return 0;
    for (;;) {
        const rtp_bvh_node *nd = &nodes[n];
        if (nd->count) {
            for (uint32_t i = nd->offset, e = nd->offset + nd->count; i < e; i++)
                if (rtp_tri_update(&p, tmin, pos, idx, i, hit) && any) return 1;
        } else {
            uint32_t first = n + 1, second = nd->offset;
            if (p.neg[nd->axis]) {
                uint32_t tmp = first;
                first = second;
                second = tmp;
            }
            float t_first, t_second;
            const float tcull = hit->t * RTP_CULL_SCALE;
            int h_first = rtp_slab(&p, nodes[first].bmin, nodes[first].bmax, tbox, tcull, &t_first);
            int h_second = rtp_slab(&p, nodes[second].bmin, nodes[second].bmax, tbox, tcull, &t_second);
            if (h_first && h_second) {
                if (sp < RTP_STACK_SIZE) stack[sp++] = (stack_entry){second, t_second};
                n = first;
                continue;
            }
            if (h_first) {
                n = first;
                continue;
            }
            if (h_second) {
                n = second;
                continue;
            }
        }
        for (;;) {
            if (sp == 0) return hit->prim != RTP_NO_HIT;
            --sp;
            if (stack[sp].t <= hit->t * RTP_CULL_SCALE) break; /* else: entered beyond the closest hit */
        }
        n = stack[sp].node;
    }
}

int rtp_bvh_intersect1(const rtp_bvh_node *nodes, const float *positions, const uint32_t *indices,
                       const rtp_ray *ray, rtp_hit *hit)
{
    return traverse(nodes, positions, indices, ray, hit, 0);
}

int rtp_bvh_occluded1(const rtp_bvh_node *nodes, const float *positions, const uint32_t *indices,
                      const rtp_ray *ray)
{
    rtp_hit h;
    return traverse(nodes, positions, indices, ray, &h, 1);
}
