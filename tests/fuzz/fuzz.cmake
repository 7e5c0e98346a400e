# tests/fuzz/fuzz.cmake - the two fuzz targets built with the project's
# compiler and a replay main (replay_main.c), so saved inputs become ctest
# regressions:
#   fuzz_replay        the gate (fuzz_reader.c): the bytes as they are,
#                      checksums enforced as in a release build;
#   fuzz_trace_replay  behind the gate (fuzz_trace.c): checksums re-sealed,
#                      then every frame decoded and every traversal run.
# Both feed every file of tests/fuzz/corpus/ (seeds and fixed crashers)
# whole, truncated at every length and with header bytes flipped. The
# libFuzzer builds are tests/fuzz/run.sh. Neither defines
# FUZZING_BUILD_MODE_UNSAFE_FOR_PRODUCTION: re-sealing reaches what skipping
# the checksums did, with the reader as shipped.
add_executable(fuzz_replay ${PROJECT_SOURCE_DIR}/tests/fuzz/fuzz_reader.c ${PROJECT_SOURCE_DIR}/tests/fuzz/fuzz_pack.c
  ${PROJECT_SOURCE_DIR}/tests/fuzz/replay_main.c)
target_link_libraries(fuzz_replay PRIVATE rtpack_format)
add_test(NAME fuzz_replay COMMAND fuzz_replay ${PROJECT_SOURCE_DIR}/tests/fuzz/corpus)
set_tests_properties(fuzz_replay PROPERTIES TIMEOUT 300)

add_executable(fuzz_trace_replay ${PROJECT_SOURCE_DIR}/tests/fuzz/fuzz_trace.c ${PROJECT_SOURCE_DIR}/tests/fuzz/fuzz_pack.c
  ${PROJECT_SOURCE_DIR}/tests/fuzz/replay_main.c)
target_link_libraries(fuzz_trace_replay PRIVATE rtpack_render rtpack_accel rtpack_format)
add_test(NAME fuzz_trace_replay COMMAND fuzz_trace_replay ${PROJECT_SOURCE_DIR}/tests/fuzz/corpus)
set_tests_properties(fuzz_trace_replay PROPERTIES TIMEOUT 300 ENVIRONMENT "RTPACK_FUZZ_STRICT=1;OMP_NUM_THREADS=1")

# fuzz_reseal IN OUT: a saved fuzz_trace input as the checksum-valid file it
# stands for (to reproduce with rtpack verify / rtplay).
add_executable(fuzz_reseal ${PROJECT_SOURCE_DIR}/tests/fuzz/reseal_main.c ${PROJECT_SOURCE_DIR}/tests/fuzz/fuzz_pack.c)
target_link_libraries(fuzz_reseal PRIVATE rtpack_format)
