# Benchmarks (measured, never asserted). Owned by the hierarchies/traversal work.
# bench_build: build time, SAH cost, node counts, refit vs rebuild, peak memory
# per builder; with -DRTPACK_WITH_EMBREE=ON also Embree 3 LOW/MEDIUM/HIGH/REFIT
# on the same meshes and thread count. Not a ctest: run it by hand,
#   ./build/tests/bench/bench_build --threads 2
add_executable(bench_build bench_build.c)
target_link_libraries(bench_build PRIVATE rtpack_accel rtpack_format m)
target_compile_definitions(bench_build PRIVATE RTPACK_SHARED_DATA_DEFAULT="${RTPACK_SHARED_DATA}")
if(RTPACK_WITH_EMBREE)
  find_package(embree 3 REQUIRED)
  target_link_libraries(bench_build PRIVATE embree)
  target_compile_definitions(bench_build PRIVATE RTPACK_WITH_EMBREE=1)
endif()

# bench_trace: traversal Mrays/s per mode and structure (single, 2x2, 8x8,
# 16x16 on BVH2 / wide BVH8 / skd; primary and ambient-occlusion rays), and
# with -DRTPACK_WITH_EMBREE=ON Embree 3 rtcIntersect1/4/8/16 and rtcOccluded1
# on the same rays, with ratios and hit agreement. Run by hand:
#   ./build-trav/tests/bench/bench_trace --threads 2
add_executable(bench_trace bench_trace.c bench_mesh.c)
target_link_libraries(bench_trace PRIVATE rtpack_accel rtpack_samples rtpack_import rtpack_format OpenMP::OpenMP_C m)
target_compile_definitions(bench_trace PRIVATE RTPACK_SHARED_DATA_DEFAULT="${RTPACK_SHARED_DATA}")
if(RTPACK_WITH_EMBREE)
  find_package(embree 3 REQUIRED)
  target_link_libraries(bench_trace PRIVATE embree)
  target_compile_definitions(bench_trace PRIVATE RTPACK_WITH_EMBREE=1)
endif()

# bench_first_frame: Embree's best case for a first image (raw binary mesh,
# MEDIUM build, one frame) beside `rtplay FILE.rtpack --frames 0`.
add_executable(bench_first_frame bench_first_frame.c ${PROJECT_SOURCE_DIR}/cli/cli_util.c)
target_include_directories(bench_first_frame PRIVATE ${PROJECT_SOURCE_DIR}/cli)
target_link_libraries(bench_first_frame PRIVATE rtpack_render rtpack_format OpenMP::OpenMP_C m)
add_dependencies(bench_first_frame rtpack_oiio)
if(RTPACK_WITH_EMBREE)
  target_link_libraries(bench_first_frame PRIVATE embree)
  target_compile_definitions(bench_first_frame PRIVATE RTPACK_WITH_EMBREE=1)
endif()

# bench_format (the .rtpack frame codec and keyframe hierarchies; owned by
# the format work): bytes per vertex per frame and decode GB/s of raw,
# lossless and quantized frames at several tolerances against Draco per
# frame at the same maximum error, decode vs refit time per frame, size vs
# seek time for G in {1, 8, 32, 128}, keyframe count and SAH ratios per K,
# and open-to-ready time for the cloth sample and a 1M-triangle static
# terrain; with --data DIR the real animated meshes of ../shared/data.
# Run by hand: ./build/tests/bench/bench_format [--quick] [--data DIR]
add_executable(bench_format bench_format.c bench_draco.cc)
target_link_libraries(bench_format PRIVATE rtpack_accel rtpack_samples rtpack_import rtpack_format draco::draco m)

# bench_image (owned by the image output work): bytes and write time of PNG
# per zlib level / strategy / filter choice, and of PPM and PFM, on frames
# rtplay rendered to PFM (the table in README.md's rtplay section). Run by hand:
#   ./build/tests/bench/bench_image /tmp/gi/f_0.pfm
add_executable(bench_image bench_image.c)
target_link_libraries(bench_image PRIVATE rtpack_render rtpack_format PkgConfig::SPNG)

# bench_wide: the BVH2 -> BVH8 collapse (rtp_wide_build) at 1 and 2 threads,
# median of fresh collapses, and a hash of the output that must not depend
# on the thread count (exit 1 when it does). Run by hand:
#   ./build/tests/bench/bench_wide --threads 1,2
add_executable(bench_wide bench_wide.c bench_mesh.c)
target_link_libraries(bench_wide PRIVATE rtpack_accel rtpack_samples rtpack_import rtpack_format OpenMP::OpenMP_C m)
target_compile_definitions(bench_wide PRIVATE RTPACK_SHARED_DATA_DEFAULT="${RTPACK_SHARED_DATA}")

# bench_import: OBJ import MB/s against tinyobjloader (when its header is
# installed: Debian's libtinyobjloader-dev; a peer only, never linked into the
# tools) on the 1M grid as OBJ (v/f and v/vt/vn/f v/t/n) and a cloth OBJ
# sequence, alternating the loaders; binary PLY and a PC2 cache against a
# memcpy of the same bytes. Run by hand:
#   ./build/tests/bench/bench_import [--reps 7] [--threads 2] [--quick]
add_executable(bench_import bench_import.c)
target_link_libraries(bench_import PRIVATE rtpack_samples rtpack_import rtpack_format OpenMP::OpenMP_C m)
find_path(TINYOBJLOADER_INCLUDE tiny_obj_loader.h)
if(TINYOBJLOADER_INCLUDE)
  target_sources(bench_import PRIVATE bench_tinyobj.cc)
  target_include_directories(bench_import SYSTEM PRIVATE ${TINYOBJLOADER_INCLUDE})
  target_compile_definitions(bench_import PRIVATE RTPACK_WITH_TINYOBJ=1)
endif()
