/* rtp_wide.h - wide BVH (BVH8 with quantized child boxes), collapsed from a
 * BVH2, and its single-ray traversal (AVX2: one node's eight child boxes are
 * tested at once on the eight lanes, and so are up to eight triangles).
 *
 * The wide tree keeps the BVH2's leaf order of triangles: a leaf child is a
 * range [first, first + count) of it. Collapse: starting from a BVH2 inner
 * node's two children, the inner child of largest surface area is replaced
 * by its two children until eight slots are used or only leaves remain
 * (Wald et al. 2008 / Ylitie et al. 2017's greedy variant). A BVH2 subtree
 * of at most RTP_WIDE_BLOCK triangles counts as a leaf (its BVH2 box, its
 * triangles' whole contiguous range): testing them is one block test.
 *
 * Triangle blocks (rtp_wide.tris, memory only): the vertices of every
 * triangle, 36 bytes each, copied out of the indexed mesh so a leaf needs
 * no index or vertex gathers. A leaf's triangles are cut into blocks of
 * RTP_WIDE_BLOCK consecutive triangles (the last one shorter); the block
 * starting at triangle s with m triangles sits at tris + 9 * s and stores
 * row r = 3 * vertex + axis, lane j (triangle s + j) at [r * m + j], so
 * every row is one load and the array has no padding (9 * tri_count floats:
 * 36 MB for grid1m's 1M triangles, while merging the small subtrees shrinks
 * its nodes from 27.8 to 4.8 MB). Blocks copy positions: after a refit the
 * tree must be rebuilt (rtp_wide_build is the cheap collapse plus this
 * copy).
 *
 * Proposed on-disk node (not yet in format/rtp_nodes.h; 128 bytes, two cache
 * lines, little-endian, no padding), stored depth-first: every child node
 * index is greater than its parent's, the first inner child of node i is
 * i + 1, so the validator's cycle check and a reverse-sweep refit carry over
 * from the BVH2.
 *
 *   offset size  field        meaning / valid range
 *   0      12    origin[3]    float; the node box's lower corner
 *   12     12    scale[3]     float; a power of two (2^-126 .. 2^127)
 *   24     32    child[8]     uint32; inner child: node index (> own index);
 *                             leaf child: first triangle (leaf order)
 *   56     8     count[8]     uint8; 0 = inner child, 1..255 = leaf triangles
 *   64     24    qlo[3][8]    uint8; child box lower bound, axis-major
 *   88     24    qhi[3][8]    uint8; child box upper bound, qlo <= qhi
 *   112    1     nchild       uint8; slots in use (1..8); unused slots zero
 *   113    15    reserved     must be zero
 *
 * Decoding: bound = fmaf((float)q, scale, origin), one rounding. The
 * encoder rounds lo down and hi up and then checks with exactly this
 * expression that every decoded child box contains the BVH2 child box
 * (bumping q where a rounding went the wrong way), so traversal is at least
 * as conservative as on the BVH2. Thread safety: traversal is reentrant and
 * read-only. */
#ifndef RTP_WIDE_H
#define RTP_WIDE_H

#include "rtp_accel.h"

#ifdef __cplusplus
extern "C" {
#endif

#define RTP_WIDE_WIDTH 8
#define RTP_WIDE_BLOCK 8 /* triangles per block: the AVX2 lanes */

typedef struct rtp_wide_node {
    float origin[3];
    float scale[3];
    uint32_t child[RTP_WIDE_WIDTH];
    uint8_t count[RTP_WIDE_WIDTH];
    uint8_t qlo[3][RTP_WIDE_WIDTH];
    uint8_t qhi[3][RTP_WIDE_WIDTH];
    uint8_t nchild;
    uint8_t reserved[15];
} rtp_wide_node;

RTP_STATIC_ASSERT(sizeof(rtp_wide_node) == 128, "wide node is 128 bytes");
RTP_STATIC_ASSERT(offsetof(rtp_wide_node, child) == 24, "layout");
RTP_STATIC_ASSERT(offsetof(rtp_wide_node, count) == 56, "layout");
RTP_STATIC_ASSERT(offsetof(rtp_wide_node, qlo) == 64, "layout");
RTP_STATIC_ASSERT(offsetof(rtp_wide_node, qhi) == 88, "layout");
RTP_STATIC_ASSERT(offsetof(rtp_wide_node, nchild) == 112, "layout");

/* The same node with decoded boxes (rtp_wide.fnodes, memory only; 256
 * bytes, four cache lines, 64-byte aligned), fnodes[i] for nodes[i]: rows
 * lo[k] / hi[k] hold slot j's bounds in lane j, each the decoding
 * expression above bit for bit; unused slots hold the empty box lo = +inf,
 * hi = -inf and zero child and count, nchild is the quantized node's
 * (traversals still mask hits with it: rtp_wide_used), and leaves has bit
 * j set for every leaf slot (a traversal sorts the slots a test hits into
 * leaves and inner nodes with one AND, no branch per slot). Every traversal (single rays and
 * packets) reads these: no widening, conversion or FMA per row, and one
 * node is four adjacent lines where the quantized node's two lines plus
 * decoding cost more on the cloth (12%) and no less on grid1m; 256 bytes
 * per node (grid1m: 9.6 MB beside 4.8 MB of quantized nodes and 36 MB of
 * blocks). The quantized nodes remain the compact form (and the proposed
 * on-disk one) from which these are made. */
#ifdef __cplusplus
#define RTP_ALIGN64 alignas(64)
#else
#define RTP_ALIGN64 _Alignas(64)
#endif
typedef struct rtp_wide_fnode {
    RTP_ALIGN64 float lo[3][RTP_WIDE_WIDTH]; /* rows are read with aligned 32-byte loads */
    float hi[3][RTP_WIDE_WIDTH];
    uint32_t child[RTP_WIDE_WIDTH];
    uint8_t count[RTP_WIDE_WIDTH];
    uint8_t nchild;
    uint8_t leaves; /* bit j: slot j is a leaf child (count[j] > 0) */
    uint8_t reserved[22];
} rtp_wide_fnode;

RTP_STATIC_ASSERT(sizeof(rtp_wide_fnode) == 256, "float wide node is 256 bytes");

/* Bits of a node's used slots. Every slab test's hits are masked with it:
 * under denormals-are-zero (Embree asks callers for it) a huge direction's
 * 1 / d reads as 0, an empty box's slab products are NaN and the test keeps
 * [tmin, tmax], so an unused slot would "hit" (and push node 0, forever). */
static inline unsigned rtp_wide_used(const rtp_wide_fnode *n) { return (1u << n->nchild) - 1; }

typedef struct rtp_wide {
    rtp_wide_node *nodes; /* 64-byte aligned; free with rtp_wide_free */
    uint32_t node_count;
    float *tris;          /* triangle blocks (above), 9 * tri_count floats and 8 zero floats
                             after them (the block test reads whole 8-float rows) */
    uint32_t tri_count;
    rtp_wide_fnode *fnodes; /* the nodes with decoded boxes (above), node_count of them */
} rtp_wide;

/* Collapses a validated BVH2 (node_count > 0; rtp_bvh_check_nodes) into a
 * BVH8 and copies the triangles (indices: the BVH2's leaf-ordered
 * triangles over positions) into blocks. Whatever the nodes hold, a leaf
 * of more than RTP_MAX_LEAF_SIZE triangles (which a byte cannot count) or
 * a child index that breaks the depth-first layout gives RTP_ERR_INVALID,
 * never a wrong tree or a hang (leaf triangle ranges are trusted: indices
 * must hold them). On failure *out is zeroed. */
rtp_status rtp_wide_build(const rtp_bvh_node *nodes, uint32_t node_count, const float *positions,
                          const uint32_t *indices, rtp_wide *out, rtp_error *err);
void rtp_wide_free(rtp_wide *w);

/* Closest hit / any hit, same answers as rtp_bvh_intersect1 on the BVH2 and
 * positions the tree was built from (same leaf order, same tie rule; hit
 * prim is the leaf-order index). Reads only the tree and its blocks. The
 * one exception is not a real hit: with tmax = inf, a triangle so
 * degenerate under the ray's shear that its t overflows to inf lies in no
 * box, and the wide tree's larger boxes may test it where the BVH2 does
 * not (so did the tree before blocks). */
int rtp_wide_intersect1(const rtp_wide *w, const rtp_ray *ray, rtp_hit *hit);
int rtp_wide_occluded1(const rtp_wide *w, const rtp_ray *ray);

/* Closest hits of a packet (rtp_accel.h) on the wide tree, the same
 * answers as rtp_bvh_intersect_packet (bit for bit those of
 * rtp_bvh_intersect1 on the BVH2). Up to four rays (2x2): each node's
 * fetch is shared by the four rays. Larger packets (8x8, 16x16): the rays
 * in groups of eight AVX2 lanes with the BVH2 packet kernel's ranges of
 * active groups, each node's eight children loaded once and culled at once
 * by the packet's frustum (common origin only). Triangles always come from
 * the tree's blocks (so, as for single rays, rebuild the tree after a
 * refit); positions and indices are not read (traverse_packet.c documents
 * the kernels). The scalar build traces single rays. */
uint32_t rtp_wide_intersect_packet(const rtp_wide *w, const float *positions, const uint32_t *indices,
                                   const rtp_ray_packet *pk, rtp_packet_hits *hits, rtp_packet_stats *stats);

/* Secondary (incoherent) packets on the wide tree: rays with no common
 * origin or direction (ambient occlusion, shadows, diffuse bounces), in
 * runs of up to RTP_SECONDARY_MAX consecutive rays of the packet (a 2x2,
 * 4x2 or 4x4 block of pixels' secondary rays, or one pixel's samples).
 * Each node a run reaches is fetched once and tested by each ray of the
 * run that reached it, one child per lane (the single-ray node test), and
 * leaves are tested ray by ray with the single-ray block test, so a ray
 * pays only for the nodes it reaches itself, not for its neighbours' lanes
 * as in a group kernel.
 *  - rtp_wide_intersect_secondary: closest hits, as rtp_wide_intersect_packet
 *    (the same answers bit for bit, inactive or refused rays RTP_NO_HIT at
 *    their tmax, lanes past size untouched; hits 32-byte aligned).
 *  - rtp_wide_occluded_packet: any hit (rtp_accel.h's convention; the
 *    answers of rtp_wide_occluded1): bit i of occluded (RTP_PACKET_MAX / 32
 *    words, every word written) set iff ray i is active, valid and
 *    occluded; returns the number set. A ray is dropped from the run as
 *    soon as it is occluded, and the run ends when all its rays are.
 * Packets of up to RTP_PACKET_MAX rays; the rays in active; the packet may
 * live in any memory. Reentrant and read-only on the tree (stats: one per
 * thread). The scalar build traces single rays. */
#define RTP_SECONDARY_MAX 16
uint32_t rtp_wide_intersect_secondary(const rtp_wide *w, const rtp_ray_packet *pk, rtp_packet_hits *hits,
                                      rtp_packet_stats *stats);
uint32_t rtp_wide_occluded_packet(const rtp_wide *w, const rtp_ray_packet *pk, uint32_t occluded[RTP_PACKET_MAX / 32],
                                  rtp_packet_stats *stats);

/* Checks a wide tree: child indices greater than the parent's and in
 * range, leaf children covering every triangle exactly once, every leaf
 * child's decoded box containing its triangles' vertices and its blocks
 * holding exactly those vertices (bit for bit), every inner child's decoded
 * box containing the decoded boxes of that child's own children, counts and
 * reserved bytes as documented. For tests (indices: leaf-ordered
 * triangles; not hardened against hostile input beyond index ranges). */
rtp_status rtp_wide_check(const rtp_wide *w, const float *positions, uint32_t vertex_count, const uint32_t *indices,
                          uint32_t tri_count, rtp_error *err);

#ifdef __cplusplus
}
#endif
#endif
