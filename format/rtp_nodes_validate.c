/* rtp_nodes_validate.c - the one structural validator of the node layouts
 * (rtp_nodes.h lists the rules; FORMAT.md "BVH2 node" and "skd node").
 *
 * Both walks carry, for every pending node, the end of the slot range its
 * subtree must fill: node i's first child is i + 1, a second child c splits
 * (i + 1, end) into the first subtree [i + 1, c) and the second [c, end), and
 * a leaf must fill its range exactly. The ranges of the pending nodes are
 * disjoint and the walk pops them in increasing order, so the k-th node
 * visited is node k: each node is visited once, a node that two parents
 * point at (a DAG) fails at the second parent's range check before anything
 * below it is walked, and the work is one step per node whatever the file
 * holds. The stacks hold one pending second child per level: depth + 2. */
#include "rtp_nodes.h"

typedef struct pending {
    uint32_t i, end, depth;
} pending;

#define STACK (RTP_MAX_TREE_DEPTH + 2)

#define FAIL(...) rtp_fail(err, RTP_ERR_INVALID, __VA_ARGS__)

/* What both walks check first; *walk is 0 when there is nothing to walk
 * (no nodes for no triangles). */
static rtp_status check_start(const void *nodes, uint32_t node_count, uint32_t tri_count, int *walk, rtp_error *err)
{
    *walk = 0;
    if (node_count == 0 && tri_count) return FAIL("no nodes for %u triangles", tri_count);
    if (node_count && tri_count == 0) return FAIL("%u nodes for 0 triangles", node_count);
    if (node_count == 0) return RTP_OK;
    if (!nodes) return rtp_fail(err, RTP_ERR_USAGE, "no node array");
    *walk = 1;
    return RTP_OK;
}

/* A leaf [first, +count) at node i filling [i, end); *next: the next triangle. */
static rtp_status check_leaf(uint32_t i, uint32_t end, uint32_t first, uint32_t count, uint32_t tri_count,
                             uint32_t *next, rtp_error *err)
{
    if (end != i + 1) return FAIL("node %u: leaf followed by %u unreachable nodes", i, end - i - 1);
    if (count == 0 || count > RTP_MAX_LEAF_SIZE)
        return FAIL("node %u: leaf of %u triangles (1 to at most %u)", i, count, RTP_MAX_LEAF_SIZE);
    if (first != *next || count > tri_count - *next)
        return FAIL("node %u: leaf triangles [%u, +%u) out of order or range (expected %u of %u triangles)", i, first,
                    count, *next, tri_count);
    *next += count;
    return RTP_OK;
}

rtp_status rtp_bvh_check_nodes(const rtp_bvh_node *nodes, uint32_t node_count, uint32_t tri_count, rtp_error *err)
{
    int walk;
    rtp_status st = check_start(nodes, node_count, tri_count, &walk, err);
    if (st || !walk) return st;
    pending stack[STACK];
    int sp = 0;
    uint32_t next = 0;
    stack[sp++] = (pending){0, node_count, 0};
    while (sp) {
        const pending w = stack[--sp];
        const rtp_bvh_node *n = &nodes[w.i];
        if (n->flags) return FAIL("node %u: reserved flags %u not zero", w.i, n->flags);
        if (n->axis > 2) return FAIL("node %u: axis %u (0..2)", w.i, n->axis);
        /* Finite boxes with min <= max: the BVH8 collapse quantizes them
         * to integers. */
        const int bad = rtp_box_bad_axis(n->bmin, n->bmax);
        if (bad >= 0) return FAIL("node %u: box not a finite box with min <= max on axis %d", w.i, bad);
        if (n->count) {
            if ((st = check_leaf(w.i, w.end, n->offset, n->count, tri_count, &next, err))) return st;
            continue;
        }
        if (w.end - w.i < 3 || n->offset <= w.i + 1 || n->offset >= w.end)
            return FAIL("node %u: child index %u out of range (%u, %u): not the node after its first subtree", w.i,
                        n->offset, w.i + 1, w.end);
        if (w.depth + 1 > RTP_MAX_TREE_DEPTH) return FAIL("node %u: children deeper than %d", w.i, RTP_MAX_TREE_DEPTH);
        /* Second child first, so the first subtree is walked first. */
        stack[sp++] = (pending){n->offset, w.end, w.depth + 1};
        stack[sp++] = (pending){w.i + 1, n->offset, w.depth + 1};
    }
    if (next != tri_count) return FAIL("leaves cover %u of %u triangles", next, tri_count);
    return RTP_OK;
}

rtp_status rtp_skd_check_nodes(const rtp_skd_node *nodes, uint32_t node_count, uint32_t tri_count, rtp_error *err)
{
    int walk;
    rtp_status st = check_start(nodes, node_count, tri_count, &walk, err);
    if (st || !walk) return st;
    pending stack[STACK];
    int sp = 0;
    uint32_t next = 0;
    stack[sp++] = (pending){0, node_count, 0};
    while (sp) {
        const pending w = stack[--sp];
        const rtp_skd_node *n = &nodes[w.i];
        const uint32_t has = n->meta & (RTP_SKD_HAS_LEFT | RTP_SKD_HAS_RIGHT);
        if ((n->meta & 3u) == RTP_SKD_LEAF) {
            if (has) return FAIL("node %u: leaf with child bits (meta bits 2-3 not zero)", w.i);
            if ((st = check_leaf(w.i, w.end, n->child, n->meta >> RTP_SKD_COUNT_SHIFT, tri_count, &next, err)))
                return st;
            continue;
        }
        if (n->meta >> RTP_SKD_COUNT_SHIFT) return FAIL("node %u: inner node with meta bits 4-31 not zero", w.i);
        if (!has) return FAIL("node %u: inner node without children", w.i);
        if (w.depth + 1 > RTP_MAX_TREE_DEPTH) return FAIL("node %u: children deeper than %d", w.i, RTP_MAX_TREE_DEPTH);
        if (w.end - w.i < 2) return FAIL("node %u: child index %u out of range (no room for a child)", w.i, w.i + 1);
        if (has == (RTP_SKD_HAS_LEFT | RTP_SKD_HAS_RIGHT)) {
            if (w.end - w.i < 3 || n->child <= w.i + 1 || n->child >= w.end)
                return FAIL("node %u: child index %u out of range (%u, %u): not the node after its first subtree",
                            w.i, n->child, w.i + 1, w.end);
            stack[sp++] = (pending){n->child, w.end, w.depth + 1};
            stack[sp++] = (pending){w.i + 1, n->child, w.depth + 1};
        } else {
            if (n->child != w.i + 1) return FAIL("node %u: one-child node's child %u is not %u", w.i, n->child, w.i + 1);
            stack[sp++] = (pending){w.i + 1, w.end, w.depth + 1};
        }
    }
    if (next != tri_count) return FAIL("leaves cover %u of %u triangles", next, tri_count);
    return RTP_OK;
}
