# install_test.cmake - ctest format_install_example (cmake -P): install the
# reader into PREFIX, build the example with find_package and with
# pkg-config, run both on a seed file and check the output. EXTRA_FLAGS:
# the sanitizer flags of an RTPACK_SANITIZE build (its library needs them).
file(REMOVE_RECURSE ${PREFIX})
function(run)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "failed (${rc}): ${ARGN}\n${out}\n${err}")
  endif()
  set(OUT "${out}" PARENT_SCOPE)
endfunction()
run(${CMAKE_COMMAND} --install ${BUILD_DIR} --prefix ${PREFIX} --component rtpack_dev)
run(${CMAKE_COMMAND} -S ${SOURCE_DIR}/format/example -B ${PREFIX}/example-build -G ${GENERATOR}
    -DCMAKE_PREFIX_PATH=${PREFIX} -DCMAKE_C_COMPILER=${C_COMPILER} "-DCMAKE_C_FLAGS=${EXTRA_FLAGS}")
run(${CMAKE_COMMAND} --build ${PREFIX}/example-build)
set(seed ${SOURCE_DIR}/tests/fuzz/corpus/quantized_bvh.rtpack)
run(${PREFIX}/example-build/read_rtpack ${seed})
if(NOT OUT MATCHES "frames: 8\nhierarchy 0 nodes: [0-9]+")
  message(FATAL_ERROR "unexpected output: ${OUT}")
endif()
# pkg-config + the plain C compiler driver (no C++ link step).
file(GLOB pcdir ${PREFIX}/lib*/pkgconfig)
set(ENV{PKG_CONFIG_PATH} "${pcdir}")
run(pkg-config --cflags --libs rtpack)
string(STRIP "${OUT}" flags)
separate_arguments(flags UNIX_COMMAND "${flags}")
separate_arguments(extra UNIX_COMMAND "${EXTRA_FLAGS}")
run(${C_COMPILER} -std=c11 ${extra} ${SOURCE_DIR}/format/example/read_rtpack.c ${flags} -o ${PREFIX}/read_rtpack_pc)
run(${PREFIX}/read_rtpack_pc ${seed})
if(NOT OUT MATCHES "frames: 8")
  message(FATAL_ERROR "unexpected output (pkg-config build): ${OUT}")
endif()
message(STATUS "installed package OK: ${OUT}")
