# format/CMakeLists.install.cmake - installs the .rtpack reader library (C,
# no C++ dependency of its own: meshoptimizer is linked as a shared C ABI
# library) with a CMake package (find_package(rtpack) -> rtpack::format) and
# a pkg-config file (rtpack.pc); adds the tests that build the example
# against the installed package and replay the fuzz corpus.
# Included once at the end of the top-level CMakeLists.txt.
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

# Relocatable include path for the exported target (the build keeps using
# the source folder).
set_property(TARGET rtpack_format PROPERTY INTERFACE_INCLUDE_DIRECTORIES
  "$<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/format>"
  "$<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/rtpack>")
set_target_properties(rtpack_format PROPERTIES EXPORT_NAME format)

set(RTPACK_PUBLIC_HEADERS format/rtpack.h format/rtp_base.h format/rtp_nodes.h format/rtp_scene.h)
install(TARGETS rtpack_format EXPORT rtpackTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT rtpack_dev
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT rtpack_dev)
install(FILES ${RTPACK_PUBLIC_HEADERS} DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/rtpack COMPONENT rtpack_dev)
install(EXPORT rtpackTargets NAMESPACE rtpack:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/rtpack COMPONENT rtpack_dev)
configure_package_config_file(${PROJECT_SOURCE_DIR}/format/rtpackConfig.cmake.in
  ${PROJECT_BINARY_DIR}/rtpackConfig.cmake INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/rtpack)
write_basic_package_version_file(${PROJECT_BINARY_DIR}/rtpackConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMajorVersion)
install(FILES ${PROJECT_BINARY_DIR}/rtpackConfig.cmake ${PROJECT_BINARY_DIR}/rtpackConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/rtpack COMPONENT rtpack_dev)
configure_file(${PROJECT_SOURCE_DIR}/format/rtpack.pc.in ${PROJECT_BINARY_DIR}/rtpack.pc @ONLY)
install(FILES ${PROJECT_BINARY_DIR}/rtpack.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig COMPONENT rtpack_dev)

if(RTPACK_BUILD_TESTS)
  # Installs the rtpack_dev component into a scratch prefix, then builds
  # format/example against it twice: with find_package(rtpack) and with
  # pkg-config and the plain C compiler. A few seconds.
  add_test(NAME format_install_example
    COMMAND ${CMAKE_COMMAND}
      -DBUILD_DIR=${PROJECT_BINARY_DIR}
      -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
      -DPREFIX=${PROJECT_BINARY_DIR}/tests/tmp/install_prefix
      -DC_COMPILER=${CMAKE_C_COMPILER}
      -DGENERATOR=${CMAKE_GENERATOR}
      "-DEXTRA_FLAGS=$<$<BOOL:${RTPACK_SANITIZE}>:-fsanitize=address,undefined>"
      -P ${PROJECT_SOURCE_DIR}/format/example/install_test.cmake)
  set_tests_properties(format_install_example PROPERTIES TIMEOUT 300)
  include(${PROJECT_SOURCE_DIR}/tests/fuzz/fuzz.cmake)
endif()
