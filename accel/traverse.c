/* traverse.c - single-ray closest-hit and any-hit traversal of a BVH2. */
#include "rtp_accel_internal.h"

#define STACK_SIZE 128 /* > RTP_BVH_MAX_DEPTH: a depth-first stack needs depth + 1 */

static int traverse(const rtp_bvh_node *nodes, const float *pos, const uint32_t *idx, const rtp_ray *ray,
                    rtp_hit *hit, int any)
{
    rtp_ray_pre p;
    rtp_ray_prepare(ray, &p);
    hit->t = ray->tmax;
    hit->prim = RTP_NO_HIT;
    uint32_t stack[STACK_SIZE];
    int sp = 0;
    uint32_t n = 0;
    float te;
    if (!rtp_slab(&p, nodes[0].bmin, nodes[0].bmax, ray->tmin, hit->t, &te)) return 0;
    for (;;) {
        const rtp_bvh_node *nd = &nodes[n];
        if (nd->count) {
            for (uint32_t i = nd->offset, e = nd->offset + nd->count; i < e; i++) {
                const uint32_t *t = idx + (size_t)i * 3;
                if (rtp_intersect_triangle_pre(&p, ray->tmin, pos + (size_t)t[0] * 3, pos + (size_t)t[1] * 3,
                                               pos + (size_t)t[2] * 3, hit)) {
                    hit->prim = i;
                    if (any) return 1;
                }
            }
        } else {
            uint32_t first = n + 1, second = nd->offset;
            if (p.neg[nd->axis]) {
                uint32_t tmp = first;
                first = second;
                second = tmp;
            }
            float t_first, t_second;
            int h_first = rtp_slab(&p, nodes[first].bmin, nodes[first].bmax, ray->tmin, hit->t, &t_first);
            int h_second = rtp_slab(&p, nodes[second].bmin, nodes[second].bmax, ray->tmin, hit->t, &t_second);
            if (h_first && h_second) {
                if (sp < STACK_SIZE) stack[sp++] = second;
                n = first;
                continue;
            }
            if (h_first) { n = first; continue; }
            if (h_second) { n = second; continue; }
        }
        if (sp == 0) break;
        n = stack[--sp];
    }
    return hit->prim != RTP_NO_HIT;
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
