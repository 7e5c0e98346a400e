cmake_minimum_required(VERSION 3.25)
project(rtpack VERSION 0.1.0 LANGUAGES C CXX)

option(RTPACK_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(RTPACK_WERROR "Treat warnings as errors" ON)
option(RTPACK_NO_SIMD "Force the scalar paths (no AVX2/FMA code generation)" OFF)
option(RTPACK_WITH_EMBREE "Build the Embree side-by-side benchmarks (bench only)" OFF)
option(RTPACK_BUILD_TESTS "Build the cmocka tests" ON)
set(RTPACK_SHARED_DATA "${CMAKE_CURRENT_SOURCE_DIR}/../shared/data" CACHE PATH
    "Third-party test scenes; tests that need them skip when absent")

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_C_STANDARD 11)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)

find_package(PkgConfig REQUIRED)
find_package(OpenMP REQUIRED COMPONENTS C)
find_package(Threads REQUIRED)
find_package(zstd REQUIRED)
pkg_check_modules(XXHASH REQUIRED IMPORTED_TARGET libxxhash)
find_package(meshoptimizer REQUIRED)
find_package(draco REQUIRED)
find_package(TinyGLTF REQUIRED)
find_package(nlohmann_json REQUIRED)
# Debian 12's OpenImageIO CMake config insists on the openimageio-tools binaries;
# the pkg-config file needs only the library.
pkg_check_modules(OIIO REQUIRED IMPORTED_TARGET OpenImageIO)
# PNG frames are written directly (render/image_png.c), not through OIIO.
pkg_check_modules(SPNG REQUIRED IMPORTED_TARGET spng)

set(RTPACK_WARN -Wall -Wextra -Wshadow -Wno-unused-parameter)
if(RTPACK_WERROR)
  list(APPEND RTPACK_WARN -Werror)
endif()
set(RTPACK_ARCH "")
if(NOT RTPACK_NO_SIMD)
  # Baseline: any AVX2+FMA x86-64. Wider SIMD only behind runtime dispatch.
  set(RTPACK_ARCH -mavx2 -mfma -mf16c -mbmi2 -mlzcnt -mpopcnt)
endif()
add_compile_options(${RTPACK_WARN} ${RTPACK_ARCH} -D_POSIX_C_SOURCE=200809L -D_DEFAULT_SOURCE)
if(RTPACK_NO_SIMD)
  add_compile_definitions(RTPACK_NO_SIMD=1)
endif()
if(RTPACK_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()
add_compile_definitions(RTPACK_VERSION_STRING="${PROJECT_VERSION}")

# Folder graph = dependency graph. Each folder is one library; sources are
# globbed so a new file is one new translation unit, nothing else to edit.
file(GLOB FORMAT_SRC CONFIGURE_DEPENDS format/*.c)
add_library(rtpack_format STATIC ${FORMAT_SRC})
target_include_directories(rtpack_format PUBLIC format)
target_link_libraries(rtpack_format PUBLIC zstd::libzstd_shared PkgConfig::XXHASH meshoptimizer::meshoptimizer Threads::Threads m)

file(GLOB IMPORT_SRC CONFIGURE_DEPENDS format/import/*.c format/import/*.cc)
add_library(rtpack_import STATIC ${IMPORT_SRC})
target_include_directories(rtpack_import PUBLIC format/import)
# tinygltf is used header-only (its implementation is compiled in gltf.cc);
# Debian's libtinygltf.so is built without Draco and is not linked.
# OpenMP: OBJ files and sequences are parsed on every thread (obj.c).
target_link_libraries(rtpack_import PUBLIC rtpack_format OpenMP::OpenMP_C PRIVATE draco::draco nlohmann_json::nlohmann_json)
get_target_property(TINYGLTF_INCLUDE TinyGLTF::TinyGLTF INTERFACE_INCLUDE_DIRECTORIES)
target_include_directories(rtpack_import PRIVATE ${TINYGLTF_INCLUDE})

file(GLOB ACCEL_SRC CONFIGURE_DEPENDS accel/*.c)
add_library(rtpack_accel STATIC ${ACCEL_SRC})
if(NOT RTPACK_NO_SIMD)
  # The one unit with AVX-512 code; traverse_packet.c enters it only after
  # checking the CPU at run time.
  set_source_files_properties(accel/traverse_packet_avx512.c PROPERTIES
    COMPILE_OPTIONS "-mavx512f;-mavx512vl;-mavx512bw;-mavx512dq")
  target_compile_definitions(rtpack_accel PRIVATE RTPACK_AVX512=1)
endif()
target_include_directories(rtpack_accel PUBLIC accel)
target_link_libraries(rtpack_accel PUBLIC rtpack_format OpenMP::OpenMP_C m)

file(GLOB RENDER_SRC CONFIGURE_DEPENDS render/*.c)
add_library(rtpack_render STATIC ${RENDER_SRC})
target_include_directories(rtpack_render PUBLIC render)
# The float-to-8-bit row loop (rtp_unorm8_row) vectorizes only when GCC may
# drop the FP-exception side effects of its compares: 2.5 -> 0.7 ms per
# 1024x1024 frame. Same results (checked for all 2^32 floats).
set_source_files_properties(render/image_png.c render/image_pnm.c PROPERTIES COMPILE_OPTIONS -fno-trapping-math)
target_link_libraries(rtpack_render PUBLIC rtpack_accel rtpack_format OpenMP::OpenMP_C ${CMAKE_DL_LIBS} Threads::Threads
  PRIVATE PkgConfig::SPNG)
include(GNUInstallDirs)
target_compile_definitions(rtpack_render PRIVATE RTPACK_MODULE_DIR="${PROJECT_BINARY_DIR}"
  RTPACK_INSTALL_LIBDIR="${CMAKE_INSTALL_FULL_LIBDIR}")
# OpenImageIO lives in a module loaded on the first image write in a format
# other than PNG, PPM or PFM (render/image.c writes those itself), so the
# players' start-up does not pay for loading its ~250 shared libraries.
add_library(rtpack_oiio MODULE render/image_oiio.cc)
target_include_directories(rtpack_oiio PRIVATE render accel format)
target_link_libraries(rtpack_oiio PRIVATE rtpack_format PkgConfig::OIIO)
set_target_properties(rtpack_oiio PROPERTIES PREFIX "lib" CXX_VISIBILITY_PRESET hidden)

file(GLOB SAMPLES_SRC CONFIGURE_DEPENDS samples/*.c)
add_library(rtpack_samples STATIC ${SAMPLES_SRC})
target_include_directories(rtpack_samples PUBLIC samples)
target_link_libraries(rtpack_samples PUBLIC rtpack_import rtpack_format m)

add_executable(rtpack cli/rtpack.c cli/cli_util.c)
target_link_libraries(rtpack PRIVATE rtpack_import rtpack_render rtpack_accel rtpack_samples rtpack_format)
add_executable(rtplay cli/rtplay.c cli/cli_util.c)
target_link_libraries(rtplay PRIVATE rtpack_import rtpack_render rtpack_accel rtpack_format)
add_dependencies(rtplay rtpack_oiio)
add_dependencies(rtpack rtpack_oiio)

if(RTPACK_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
include(format/CMakeLists.install.cmake)
