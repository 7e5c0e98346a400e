/* traverse_skd.c - single-ray closest-hit and any-hit traversal of the
 * spatial kd-tree (rtp_skd.h: two planes per node, children may overlap).
 *
 * Each stack entry carries the ray's parametric interval [t0, t1] inside
 * the child's region. For a node splitting axis a with planes p0 (upper
 * bound of the left region) and p1 (lower bound of the right region), and
 * d = the ray's direction on a:
 *   d positive (sign bit clear): left  = [t0, min(t1, (p0 - o) / d)]
 *                                right = [max(t0, (p1 - o) / d), t1]
 *   d negative (sign bit set):   left  = [max(t0, (p0 - o) / d), t1]
 *                                right = [t0, min(t1, (p1 - o) / d)]
 * The near child (left for positive d) is visited first. Because the regions
 * overlap, a hit in the near child does not end the traversal (no early
 * exit as in a classic kd-tree); entries whose t0 lies beyond the closest
 * hit are dropped on pop instead. For d = +-0 the plane distance is +-inf
 * (the child is fully in or fully out) or NaN when the origin lies on the
 * plane; the min/max below keep the current bound on NaN, i.e. the origin
 * on a plane counts as inside the closed region. Plane distances are
 * widened by 2 gamma(3) (upper bounds up, lower bounds down) as the BVH's
 * slab test widens its far distance. */
#include "rtp_accel_internal.h"
#include "rtp_skd.h"

typedef struct skd_entry {
    uint32_t node;
    float t0, t1;
} skd_entry;

static inline float min_keep(float cur, float t) { return t < cur ? t : cur; } /* NaN: keeps cur */
static inline float max_keep(float cur, float t) { return t > cur ? t : cur; }

/* Conservative parametric interval of the ray in the root box. */
int rtp_skd_root_interval(const rtp_ray_pre *p, const float bmin[3], const float bmax[3], float tmin, float tmax,
                          float *t0, float *t1)
{
    float a = tmin, b = tmax;
    for (int k = 0; k < 3; k++) {
        float tn = ((p->neg[k] ? bmax[k] : bmin[k]) - p->org[k]) * p->inv[k];
        float tf = ((p->neg[k] ? bmin[k] : bmax[k]) - p->org[k]) * p->inv[k] * RTP_FAR_SCALE;
        a = max_keep(a, tn);
        b = min_keep(b, tf);
    }
    *t0 = a;
    *t1 = b;
    return a <= b;
}

static int traverse(const rtp_skd_node *nodes, const float bmin[3], const float bmax[3], const float *pos,
                    const uint32_t *idx, const rtp_ray *ray, rtp_hit *hit, int any)
{
    hit->t = ray->tmax;
    hit->u = hit->v = 0;
    hit->prim = RTP_NO_HIT;
    if (!nodes || !rtp_ray_valid_i(ray)) return 0;
    rtp_ray_pre p;
    rtp_ray_prepare_i(ray, &p);
    const float tmin = ray->tmin;
    float t0, t1;
    /* The interval's ends with the BVH's margins (RTP_TMIN_SCALE,
     * RTP_CULL_SCALE). Far end: a
     * triangle on the root region's face (a closed mesh's outermost faces
     * are) meets it at the same true distance, and its computed t may lie
     * below the region's computed entry; without the margin a ray whose
     * tmax is exactly that t was refused here, where the BVH's root test
     * lets it through (and so, from then on, does every child interval,
     * which inherits this end). */
    if (!rtp_skd_root_interval(&p, bmin, bmax, tmin * RTP_TMIN_SCALE, hit->t * RTP_CULL_SCALE, &t0, &t1)) return 0;
    skd_entry stack[RTP_STACK_SIZE];
    int sp = 0;
    uint32_t n = 0;
    for (;;) {
        const rtp_skd_node *nd = &nodes[n];
        const uint32_t axis = nd->meta & 3u;
        if (axis == RTP_SKD_LEAF) {
            for (uint32_t i = nd->child, e = nd->child + (nd->meta >> RTP_SKD_COUNT_SHIFT); i < e; i++)
                if (rtp_tri_update(&p, tmin, pos, idx, i, hit) && any) return 1;
        } else {
            const float o = p.org[axis], inv = p.inv[axis];
            const float tl = (nd->plane[0] - o) * inv, tr = (nd->plane[1] - o) * inv;
            const int has_l = (nd->meta & RTP_SKD_HAS_LEFT) != 0, has_r = (nd->meta & RTP_SKD_HAS_RIGHT) != 0;
            const uint32_t left = n + 1, right = has_l ? nd->child : n + 1;
            float l0, l1, r0, r1;
            if (!p.neg[axis]) {
                l0 = t0, l1 = min_keep(t1, tl * RTP_FAR_SCALE);
                r0 = max_keep(t0, tr * RTP_NEAR_SCALE), r1 = t1;
            } else {
                l0 = max_keep(t0, tl * RTP_NEAR_SCALE), l1 = t1;
                r0 = t0, r1 = min_keep(t1, tr * RTP_FAR_SCALE);
            }
            int go_l = has_l && l0 <= l1, go_r = has_r && r0 <= r1;
            if (go_l && go_r) {
                /* near first: left for a positive direction */
                if (!p.neg[axis]) {
                    if (sp < RTP_STACK_SIZE) stack[sp++] = (skd_entry){right, r0, r1};
                    n = left, t0 = l0, t1 = l1;
                } else {
                    if (sp < RTP_STACK_SIZE) stack[sp++] = (skd_entry){left, l0, l1};
                    n = right, t0 = r0, t1 = r1;
                }
                continue;
            }
            if (go_l) {
                n = left, t0 = l0, t1 = l1;
                continue;
            }
            if (go_r) {
                n = right, t0 = r0, t1 = r1;
                continue;
            }
        }
        for (;;) {
            if (sp == 0) return hit->prim != RTP_NO_HIT;
            --sp;
            if (stack[sp].t0 <= hit->t * RTP_CULL_SCALE) break;
        }
        n = stack[sp].node;
        t0 = stack[sp].t0;
        t1 = min_keep(stack[sp].t1, hit->t * RTP_CULL_SCALE);
    }
}

int rtp_skd_intersect1(const rtp_skd_node *nodes, const float bmin[3], const float bmax[3], const float *positions,
                       const uint32_t *indices, const rtp_ray *ray, rtp_hit *hit)
{
    return traverse(nodes, bmin, bmax, positions, indices, ray, hit, 0);
}

int rtp_skd_occluded1(const rtp_skd_node *nodes, const float bmin[3], const float bmax[3], const float *positions,
                      const uint32_t *indices, const rtp_ray *ray)
{
    rtp_hit h;
    return traverse(nodes, bmin, bmax, positions, indices, ray, &h, 1);
}
