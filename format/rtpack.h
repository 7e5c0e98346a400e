/* rtpack.h - the .rtpack container: writer and memory-mapped reader.
 *
 * The byte layout is specified in format/FORMAT.md; the structs below are that
 * layout (little-endian, no padding, no pointers) and are read in place from
 * the mapping. Every struct carries size/offset static asserts.
 *
 * Reader contract: rtp_pack_open maps the file and validates everything a
 * later access depends on (header, directory, checksums, section sizes,
 * every node child and triangle range, every vertex index, frame table
 * entries: type, chain, sizes and ranges). After it returns RTP_OK,
 * accessors do no checks and never read outside the mapping; they return
 * pointers into it (no copies of nodes, indices or base positions). Frame
 * blocks are decoded on demand by decoders that check their input (zstd,
 * meshopt), so a hostile block fails that frame's decode cleanly. A handle
 * is immutable and may be shared by threads.
 */
#ifndef RTPACK_H
#define RTPACK_H

#include "rtp_base.h"
#include "rtp_nodes.h"
#include "rtp_scene.h"

#ifdef __cplusplus
extern "C" {
#endif

#define RTP_VERSION_MAJOR 1
#define RTP_VERSION_MINOR 0
#define RTP_ALIGN 64

/* 0x89 'R' 'T' 'P' CR LF ^Z LF, as PNG: catches text-mode and 7-bit damage. */
#define RTP_MAGIC "\x89RTP\r\n\x1a\n"

#define RTP_FLAG_COMPLETE 1u

typedef struct rtp_header {
    uint8_t magic[8];
    uint16_t version_major;
    uint16_t version_minor;
    uint32_t flags;               /* RTP_FLAG_COMPLETE; other bits zero */
    uint64_t required_features;   /* RTP_FEATURE_*; unknown bits: refuse */
    uint64_t file_size;
    uint64_t directory_offset;
    uint32_t section_count;
    uint32_t reserved0;           /* zero */
    uint64_t directory_checksum;  /* XXH3-64 of the directory bytes */
    uint64_t header_checksum;     /* XXH3-64 of bytes 0..55 */
} rtp_header;
RTP_STATIC_ASSERT(sizeof(rtp_header) == 64, "header is 64 bytes");
RTP_STATIC_ASSERT(offsetof(rtp_header, directory_offset) == 32, "layout");
RTP_STATIC_ASSERT(offsetof(rtp_header, header_checksum) == 56, "layout");

/* Feature bits a reader must understand to use the file. */
/* required_features bit 0: FRAME_TABLE records may use narrow value widths
 * (rtp_frame_rec.flags RTP_FRAME_WIDTH_*, FORMAT.md "FRAME_TABLE"); a reader
 * without it would refuse those records, so the writer sets it whenever one
 * block is narrow and an older reader names the feature instead. */
#define RTP_FEATURE_NARROW_FRAMES 1ull
/* required_features bit 1: DELTA records may set RTP_FRAME_SIGNED and
 * RTP_FRAME_WRAPPED (FORMAT.md "FRAME_DATA"); set whenever one block does. */
#define RTP_FEATURE_SIGNED_DELTAS 2ull
/* required_features bit 2: OBJECTS records may give a row_length and DELTA
 * records may set RTP_FRAME_ROWS (FORMAT.md "FRAME_DATA"); set whenever one
 * block does. */
#define RTP_FEATURE_ROW_PREDICTION 4ull
#define RTP_FEATURE_KNOWN (RTP_FEATURE_NARROW_FRAMES | RTP_FEATURE_SIGNED_DELTAS | RTP_FEATURE_ROW_PREDICTION)

typedef enum rtp_section_type {
    RTP_SEC_META = 1,         /* rtp_meta */
    RTP_SEC_STRINGS = 2,      /* NUL-terminated UTF-8 strings */
    RTP_SEC_OBJECTS = 3,      /* rtp_object_rec[object_count] */
    RTP_SEC_BASE_POSITIONS = 4, /* float[vertex_count][3], frame 0 */
    RTP_SEC_HIERARCHY = 5,    /* rtp_hierarchy_rec + nodes + triangles */
    RTP_SEC_TRANSFORMS = 6,   /* float[frame_count][rigid_count][12] */
    RTP_SEC_FRAME_TABLE = 7,  /* rtp_frame_rec[frame_count] */
    RTP_SEC_FRAME_DATA = 8,   /* per-frame vertex data of deforming objects */
    RTP_SEC_FRAME_BOUNDS = 9, /* float[frame_count][6]: min xyz, max xyz */
    RTP_SEC_CAMERAS = 10,     /* rtp_camera_rec[camera_count] + float data */
    RTP_SEC_TOPOLOGY_FRAMES = 11, /* per-frame meshes of topology-changing objects */
    RTP_SEC_NORMALS = 12,     /* optional: stored vertex normals (--normals store) */
} rtp_section_type;

#define RTP_SECTION_REQUIRED 1u  /* a reader that does not know the type must refuse */

typedef struct rtp_section {
    uint32_t type;
    uint32_t flags;
    uint64_t offset;      /* multiple of 64 */
    uint64_t size;        /* stored bytes */
    uint64_t usize;       /* bytes after decoding (== size when stored raw) */
    uint64_t checksum;    /* XXH3-64 of the stored bytes */
    uint64_t reserved;    /* zero */
} rtp_section;
RTP_STATIC_ASSERT(sizeof(rtp_section) == 48, "directory entry is 48 bytes");

typedef struct rtp_meta {
    uint32_t frame_count;
    uint32_t object_count;
    uint32_t vertex_count;        /* all fixed-topology objects */
    uint32_t triangle_count;      /* all fixed-topology objects */
    double seconds_per_frame;
    double tolerance;             /* requested bound, scene units, per coordinate */
    double max_error;             /* achieved: largest per-coordinate error of any decoded vertex */
    uint32_t rigid_count;
    uint32_t deforming_vertex_count; /* vertices stored per frame in FRAME_DATA */
    uint32_t camera_count;
    uint32_t hierarchy_count;
    float bounds[6];              /* over all frames */
    uint32_t source_string;       /* offset in STRINGS */
    uint32_t options_string;
    uint32_t tool_string;
    uint32_t frame_encoding;      /* rtp_frame_encoding of every FRAME_DATA block */
    float grid_origin[3];         /* QUANTIZED: the scene-wide grid; else zero */
    float grid_step;              /* QUANTIZED: > 0; else zero */
    uint32_t gop;                 /* >= 1: longest decode chain (intra + deltas) */
    float rebuild_threshold;      /* K the keyframe hierarchies were chosen with; 0 = none searched */
    uint32_t reserved[10];        /* zero */
} rtp_meta;
RTP_STATIC_ASSERT(sizeof(rtp_meta) == 160, "meta is 160 bytes");
RTP_STATIC_ASSERT(offsetof(rtp_meta, frame_encoding) == 92, "layout");
RTP_STATIC_ASSERT(offsetof(rtp_meta, gop) == 112, "layout");

typedef struct rtp_object_rec {
    uint32_t cls;             /* rtp_class */
    uint32_t name_string;     /* offset in STRINGS */
    uint32_t first_vertex;    /* in the global vertex array */
    uint32_t vertex_count;
    uint32_t triangle_count;
    uint32_t slot;            /* RIGID: transform index; DEFORMING: first vertex in a
                                 frame's FRAME_DATA; TOPOLOGY: index among those */
    float fit_error;
    uint32_t row_length;      /* DEFORMING: the distance (vertices) RTP_FRAME_ROWS blocks
                                 predict from, 1..vertex_count-1, or 0 = none; else 0 */
} rtp_object_rec;
RTP_STATIC_ASSERT(sizeof(rtp_object_rec) == 32, "object record is 32 bytes");

typedef enum rtp_hier_kind { RTP_HIER_BVH2 = 1, RTP_HIER_SKD = 2 } rtp_hier_kind;

/* Head of a HIERARCHY section; nodes follow at node_offset, the leaf-ordered
 * triangles (uint32[3] of global vertex indices) at triangle_offset, both
 * relative to the section start and 64-byte aligned. */
typedef struct rtp_hierarchy_rec {
    uint32_t kind;            /* rtp_hier_kind */
    uint32_t start_frame;     /* first frame this hierarchy is used for */
    uint32_t node_count;
    uint32_t triangle_count;
    uint64_t node_offset;
    uint64_t triangle_offset;
    float bounds[6];          /* root box at start_frame */
    float sah_cost;           /* at start_frame, as built */
    uint32_t builder;         /* rtp_builder used */
    uint32_t end_frame;       /* one past the last frame it serves (next keyframe or frame_count) */
    float worst_ratio;        /* largest refit / fresh-build SAH cost over [start, end); 0 = not measured */
    uint32_t worst_frame;     /* where worst_ratio was reached */
    float worst_refit_cost;   /* SAH cost of the refitted tree at worst_frame */
    uint32_t reserved[12];    /* zero */
} rtp_hierarchy_rec;
RTP_STATIC_ASSERT(sizeof(rtp_hierarchy_rec) == 128, "hierarchy head is 128 bytes");
RTP_STATIC_ASSERT(offsetof(rtp_hierarchy_rec, end_frame) == 64, "layout");

typedef enum rtp_frame_encoding {
    RTP_FRAME_RAW = 0,        /* float32 xyz of every deforming vertex, every frame intra */
    RTP_FRAME_QUANTIZED = 1,  /* scene grid integers, meshopt vertex codec, optional zstd */
    RTP_FRAME_LOSSLESS = 2,   /* float bit patterns, meshopt vertex codec, optional zstd */
} rtp_frame_encoding;

typedef enum rtp_frame_type {
    RTP_FRAME_INTRA = 0,      /* decodable alone */
    RTP_FRAME_DELTA = 1,      /* value - previous decoded value per coordinate (zigzag or RTP_FRAME_SIGNED) */
    RTP_FRAME_REPEAT = 2,     /* no data: same as frame `ref` (a held pose) */
} rtp_frame_type;

#define RTP_FRAME_ZSTD 1u     /* rtp_frame_rec.flags: block is a zstd frame of usize bytes */
/* rtp_frame_rec.flags bits 1-2: bytes per stored value in the meshopt stream
 * (needs RTP_FEATURE_NARROW_FRAMES): 0 = u32 (12-byte vertices), 1 = u16
 * (8-byte vertices x, y, z, 0), 2 = u8 (4-byte vertices x, y, z, 0); 3 invalid. */
#define RTP_FRAME_WIDTH_SHIFT 1
#define RTP_FRAME_WIDTH_MASK (3u << RTP_FRAME_WIDTH_SHIFT)
#define RTP_FRAME_WIDTH_U32 0u
#define RTP_FRAME_WIDTH_U16 1u
#define RTP_FRAME_WIDTH_U8 2u
/* rtp_frame_rec.flags bit 3 (DELTA only, needs RTP_FEATURE_SIGNED_DELTAS):
 * the differences are stored as two's complement at the block's width and
 * read sign-extended, instead of zigzagged. Bit 4 (with SIGNED and u8 only):
 * the u8 values are the low bytes of 16-bit differences, recovered along
 * each axis from the previous vertex's, starting from wrap_base
 * (FORMAT.md "FRAME_DATA"). Bit 5 (with SIGNED, needs
 * RTP_FEATURE_ROW_PREDICTION): in each deforming object with a row_length L,
 * the value of its vertex i >= L is stored minus that of vertex i - L (at
 * the block's width, after the unwrapping of a WRAPPED block). */
#define RTP_FRAME_SIGNED 8u
#define RTP_FRAME_WRAPPED 16u
#define RTP_FRAME_ROWS 32u

typedef struct rtp_frame_rec {
    uint64_t offset;          /* in FRAME_DATA, multiple of 4 */
    uint32_t size;            /* stored bytes */
    uint32_t usize;           /* bytes after zstd (== size without RTP_FRAME_ZSTD) */
    uint32_t type;            /* rtp_frame_type */
    uint32_t ref;             /* INTRA: itself; DELTA: its intra frame; REPEAT: the frame repeated */
    uint32_t flags;           /* RTP_FRAME_ZSTD | width << RTP_FRAME_WIDTH_SHIFT | SIGNED | WRAPPED | ROWS */
    uint32_t wrap_base;       /* WRAPPED: bytes 0-2 int8 h per axis, the chain starts at 256 h; else zero */
} rtp_frame_rec;
RTP_STATIC_ASSERT(sizeof(rtp_frame_rec) == 32, "frame record is 32 bytes");

typedef struct rtp_camera_rec {
    uint32_t name_string;
    uint32_t reserved;        /* zero */
    uint64_t data_offset;     /* in CAMERAS section: float[frame_count][10]
                                 eye xyz, target xyz, up xyz, vertical fov deg */
} rtp_camera_rec;
RTP_STATIC_ASSERT(sizeof(rtp_camera_rec) == 16, "camera record is 16 bytes");

/* ---- writer ----------------------------------------------------------- */

typedef struct rtp_pack rtp_pack;

/* One hierarchy to store. nodes/triangles are borrowed. */
typedef struct rtp_pack_hierarchy {
    rtp_hier_kind kind;
    uint32_t start_frame;
    const void *nodes;        /* rtp_bvh_node or rtp_skd_node */
    uint32_t node_count;
    const uint32_t *triangles; /* leaf order, global vertex indices */
    uint32_t triangle_count;
    float bounds[6];
    float sah_cost;
    uint32_t builder;
    /* Measured by the compiler over the frames it serves (0 = not measured);
     * end_frame is derived by the writer from the next start_frame. */
    float worst_ratio;
    uint32_t worst_frame;
    float worst_refit_cost;
} rtp_pack_hier_in;

/* How per-frame vertex data is stored (rtp_frame_options.mode). */
typedef enum rtp_frame_mode {
    RTP_FRAMES_AUTO = 0,      /* QUANTIZED when tolerance > 0, else LOSSLESS */
    RTP_FRAMES_RAW = 1,       /* float32, uncompressed (benchmarks, debugging) */
    RTP_FRAMES_QUANTIZED = 2,
    RTP_FRAMES_LOSSLESS = 3,
} rtp_frame_mode;

/* Default distance between intra frames (rtpack compile --gop); see
 * FORMAT.md "Choosing G" for the measurement behind it. */
#define RTP_DEFAULT_GOP 32u

/* How the frames are coded: the compile options' part the writer takes, as
 * one value (rtp_compile_options.frames is passed on as it is). Zero means
 * defaults. */
typedef struct rtp_frame_options {
    rtp_frame_mode mode;
    uint32_t gop;             /* 0 = RTP_DEFAULT_GOP */
    int no_zstd;              /* never wrap blocks in zstd */
    int store_normals;        /* write a NORMALS section (source normals, or
                                 area-weighted ones where the source has none) */
} rtp_frame_options;

typedef struct rtp_pack_input {
    const rtp_scene *scene;   /* classified (rtp_scene_classify) */
    double tolerance;         /* absolute, per coordinate; 0 = lossless */
    const char *options;      /* provenance: the options as given */
    uint32_t hierarchy_count;
    const rtp_pack_hier_in *hierarchies;
    rtp_frame_options frames; /* frame coding */
    float rebuild_threshold;  /* recorded in META (0: none) */
    double grid_tolerance;    /* QUANTIZED grid chosen for this finer bound (0 or
                                 >= tolerance: for tolerance); META keeps tolerance */
    /* rtp_pack_prepare reports stage progress_stage (NULL: "encode") in
     * frame passes, 2 per frame: coding each frame, then decoding it back
     * to measure the error. Zeroed: none. */
    rtp_progress_cb progress;
    const char *progress_stage;
} rtp_pack_input;

/* Writes the file atomically (temporary file, then rename). The global vertex
 * array is the fixed-topology objects' vertices in object order (see
 * rtp_scene_flatten); hierarchies index into it. Byte-identical output for
 * identical input: no timestamps, zeroed padding. max_error: the largest
 * per-coordinate error of the decoded file against the scene, measured by
 * decoding the written frames with the reader's own decoder.
 * Equivalent to rtp_pack_prepare + rtp_pack_write_prepared. */
rtp_status rtp_pack_write(const char *path, const rtp_pack_input *in, double *max_error, uint64_t *file_bytes,
                          rtp_error *err);

/* Two-step writing for compilers that need the decoded frames (what the
 * player will see) to build hierarchies: rtp_pack_prepare encodes every
 * section except the hierarchies (in->hierarchies is ignored) and measures
 * max_error; rtp_pack_prepared_view is a reader handle over those in-memory
 * sections (rtp_pack_meta, rtp_pack_decode_frame, rtp_frame_decoder work on
 * it; it has no hierarchies) valid until rtp_pack_prepared_free. The scene
 * must outlive the prepared data. */
typedef struct rtp_pack_prepared rtp_pack_prepared;
rtp_status rtp_pack_prepare(const rtp_pack_input *in, rtp_pack_prepared **out, rtp_error *err);
const rtp_pack *rtp_pack_prepared_view(const rtp_pack_prepared *prep);
rtp_status rtp_pack_write_prepared(const char *path, const rtp_pack_prepared *prep, uint32_t hierarchy_count,
                                   const rtp_pack_hier_in *hierarchies, uint64_t *file_bytes, rtp_error *err);
void rtp_pack_prepared_free(rtp_pack_prepared *prep);

/* The global vertex and triangle layout shared by compiler and reader:
 * fixed-topology objects (classes other than TOPOLOGY) in order. Counts. */
void rtp_scene_flat_counts(const rtp_scene *s, uint32_t *vertex_count, uint32_t *triangle_count);
/* Positions of frame f into out (vertex_count * 3); triangles (global indices)
 * into tris when non-NULL. */
void rtp_scene_flatten(const rtp_scene *s, uint32_t frame, float *out, uint32_t *tris);

/* ---- reader ----------------------------------------------------------- */

typedef struct rtp_hierarchy_view {
    const rtp_hierarchy_rec *rec;
    const void *nodes;        /* in the mapping */
    const uint32_t *triangles;
} rtp_hierarchy_view;

rtp_status rtp_pack_open(const char *path, rtp_pack **out, rtp_error *err);
/* Same validation on a caller-owned buffer (fuzzing, embedding); the buffer
 * must outlive the handle and be 64-byte aligned. */
rtp_status rtp_pack_open_memory(const void *data, size_t size, const char *name, rtp_pack **out, rtp_error *err);
void rtp_pack_close(rtp_pack *p);

const rtp_meta *rtp_pack_meta(const rtp_pack *p);
const rtp_object_rec *rtp_pack_objects(const rtp_pack *p);
const char *rtp_pack_string(const rtp_pack *p, uint32_t offset);
const float *rtp_pack_base_positions(const rtp_pack *p);
const float *rtp_pack_frame_bounds(const rtp_pack *p, uint32_t frame);
uint32_t rtp_pack_hierarchy_count(const rtp_pack *p);
rtp_hierarchy_view rtp_pack_hierarchy(const rtp_pack *p, uint32_t i);
/* The hierarchy of `kind` in force at `frame` (largest start_frame <= frame);
 * returns its index or -1. */
int rtp_pack_find_hierarchy(const rtp_pack *p, rtp_hier_kind kind, uint32_t frame);
uint32_t rtp_pack_section_count(const rtp_pack *p);
const rtp_section *rtp_pack_section(const rtp_pack *p, uint32_t i);
uint64_t rtp_pack_file_size(const rtp_pack *p);
/* Camera i at frame: eye, target, up (3 each), fov; name. */
const char *rtp_pack_camera(const rtp_pack *p, uint32_t i, uint32_t frame, float out[10]);
uint32_t rtp_pack_camera_count(const rtp_pack *p);

/* Decodes frame f: world-space positions of every global vertex into out
 * (meta->vertex_count * 3 floats). Reentrant: threads may decode different
 * frames into different buffers. Random access: decodes from the intra
 * frame at or before f (at most META.gop blocks); players that step through
 * frames should use an rtp_frame_decoder, which costs one block per frame.
 * Fails with RTP_ERR_INVALID when a block does not decode (the checksums
 * make that a hostile file, not damage). */
rtp_status rtp_pack_decode_frame(const rtp_pack *p, uint32_t frame, float *out, rtp_error *err);

/* Checks decoded frame f (positions as rtp_pack_decode_frame writes them)
 * against FRAME_BOUNDS: every vertex of a rigid or deforming object and
 * every vertex of the frame's TOPOLOGY_FRAMES records must be finite and
 * inside the frame's box widened by META.max_error (FORMAT.md
 * "FRAME_BOUNDS"; static objects were checked against every frame's box at
 * open). RTP_ERR_INVALID names the frame, object and vertex; a deforming
 * vertex with a coordinate that is not finite gets the decoder's message
 * ("FRAME_DATA: frame F: object O: vertex V: coordinate not finite").
 * Linear in the frame's moving vertices; `rtpack verify` and rtplay run it
 * on every frame, through rtp_frame_decoder_decode_checked. */
rtp_status rtp_pack_check_frame_bounds(const rtp_pack *p, uint32_t frame, const float *positions, rtp_error *err);

/* Stored normals (a NORMALS section, `rtpack compile --normals store`):
 * unit normals of every fixed-topology vertex at `frame` into out
 * (vertex_count * 3), in the layout of rtp_pack_decode_frame. Without the
 * section a player computes normals from the positions itself. */
int rtp_pack_has_normals(const rtp_pack *p);
rtp_status rtp_pack_decode_normals(const rtp_pack *p, uint32_t frame, float *out, rtp_error *err);

/* Sequential decoder: keeps the last decoded frame's integers, so decoding
 * frame f after f - 1 (or any later frame of the same chain) costs only the
 * blocks in between; any other frame restarts from its intra frame. One per
 * thread; the pack must outlive it. */
typedef struct rtp_frame_decoder rtp_frame_decoder;
rtp_status rtp_frame_decoder_create(const rtp_pack *p, rtp_frame_decoder **out, rtp_error *err);
rtp_status rtp_frame_decoder_decode(rtp_frame_decoder *d, uint32_t frame, float *out, rtp_error *err);
/* rtp_frame_decoder_decode and rtp_pack_check_frame_bounds in one: the box
 * check's pass over the moving vertices also catches what the decoder's
 * finite check would (with its message), so RAW and LOSSLESS frames are
 * scanned once, not twice. */
rtp_status rtp_frame_decoder_decode_checked(rtp_frame_decoder *d, uint32_t frame, float *out, rtp_error *err);
/* Blocks decoded by the last rtp_frame_decoder_decode call (0 for a repeat
 * of the current state): the cost model players and benchmarks report. */
uint32_t rtp_frame_decoder_last_blocks(const rtp_frame_decoder *d);
void rtp_frame_decoder_free(rtp_frame_decoder *d);

/* The frame table record of frame f (f < frame_count). */
const rtp_frame_rec *rtp_pack_frame(const rtp_pack *p, uint32_t frame);
/* Bytes of FRAME_DATA (all frames). */
uint64_t rtp_pack_frame_data_size(const rtp_pack *p);

/* Topology-changing objects at frame f: vertex/triangle counts and pointers
 * into the mapping (positions world space, triangles local). */
uint32_t rtp_pack_topology_object_count(const rtp_pack *p);
void rtp_pack_topology_frame(const rtp_pack *p, uint32_t object, uint32_t frame, uint32_t *vertex_count,
                             const float **positions, uint32_t *triangle_count, const uint32_t **triangles);

/* Name of a section type for messages and `rtpack info`. */
const char *rtp_section_name(uint32_t type);
/* "raw", "quantized", "lossless" (or "unknown"). */
const char *rtp_frame_encoding_name(uint32_t encoding);

#ifdef __cplusplus
}
#endif
#endif
