find_package(cmocka REQUIRED)
# Every tests/test_*.c is one cmocka executable and one ctest test.
file(GLOB TEST_SRC CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.c)
add_library(rtpack_testutil STATIC testutil.c testmesh.c)
target_include_directories(rtpack_testutil PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(rtpack_testutil PUBLIC rtpack_render rtpack_accel rtpack_samples rtpack_import rtpack_format ${CMOCKA_LIBRARIES})
target_compile_definitions(rtpack_testutil PUBLIC
  RTPACK_SHARED_DATA_DEFAULT="${RTPACK_SHARED_DATA}"
  RTPACK_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  RTPACK_BINARY_DIR="${PROJECT_BINARY_DIR}")
foreach(src ${TEST_SRC})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE rtpack_testutil)
  add_test(NAME ${name} COMMAND ${name} WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
  set_tests_properties(${name} PROPERTIES TIMEOUT 600 ENVIRONMENT "RTPACK_BIN_DIR=${PROJECT_BINARY_DIR}")
endforeach()
# The previous OBJ importer, the reference the parallel one is compared with.
target_sources(test_obj PRIVATE obj_reference.c)
# Decodes the PNGs it writes with libspng, independently of render/.
target_link_libraries(test_render_image PRIVATE PkgConfig::SPNG)
add_dependencies(test_render_image rtpack_oiio)
# The packet kernels (closest and any hit) again with the AVX-512 dispatch
# turned off, so an AVX-512 machine tests both paths.
add_test(NAME test_traverse_avx2 COMMAND test_traverse WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(test_traverse_avx2 PROPERTIES TIMEOUT 600 ENVIRONMENT "RTPACK_BIN_DIR=${PROJECT_BINARY_DIR};RTPACK_SIMD=avx2")
add_test(NAME test_occluded_avx2 COMMAND test_occluded WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(test_occluded_avx2 PROPERTIES TIMEOUT 600 ENVIRONMENT "RTPACK_BIN_DIR=${PROJECT_BINARY_DIR};RTPACK_SIMD=avx2")
file(GLOB TEST_SH CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cli_*.sh)
foreach(sh ${TEST_SH})
  get_filename_component(name ${sh} NAME_WE)
  add_test(NAME ${name} COMMAND bash ${sh} $<TARGET_FILE:rtpack> $<TARGET_FILE:rtplay> ${RTPACK_SHARED_DATA})
  set_tests_properties(${name} PROPERTIES TIMEOUT 600)
endforeach()
add_subdirectory(bench)
