# tests/fuzz/fuzz.cmake - the reader fuzz target built with the project's
# compiler and a replay main: ctest fuzz_replay feeds every seed of
# tests/fuzz/corpus/ (and crash files added there) whole, truncated at every
# length and with header bytes flipped. Like the libFuzzer build
# (tests/fuzz/run.sh) it compiles the reader with
# FUZZING_BUILD_MODE_UNSAFE_FOR_PRODUCTION (checksums not enforced) so that
# fuzzer-found inputs reproduce.
add_executable(fuzz_replay
  ${PROJECT_SOURCE_DIR}/tests/fuzz/fuzz_reader.c ${PROJECT_SOURCE_DIR}/tests/fuzz/replay_main.c
  ${PROJECT_SOURCE_DIR}/format/rtpack_read.c ${PROJECT_SOURCE_DIR}/format/frame_codec.c ${PROJECT_SOURCE_DIR}/format/normals.c
  ${PROJECT_SOURCE_DIR}/format/rtp_base.c ${PROJECT_SOURCE_DIR}/format/rtp_nodes_validate.c)
target_include_directories(fuzz_replay PRIVATE ${PROJECT_SOURCE_DIR}/format)
target_compile_definitions(fuzz_replay PRIVATE FUZZING_BUILD_MODE_UNSAFE_FOR_PRODUCTION)
target_link_libraries(fuzz_replay PRIVATE zstd::libzstd_shared PkgConfig::XXHASH meshoptimizer::meshoptimizer Threads::Threads m)
add_test(NAME fuzz_replay COMMAND fuzz_replay ${PROJECT_SOURCE_DIR}/tests/fuzz/corpus)
set_tests_properties(fuzz_replay PROPERTIES TIMEOUT 300)
