cmake_minimum_required(VERSION 3.25)
project(usph VERSION 0.1.0 DESCRIPTION "Unified SPH with run-time behavior plugins" LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(USPH_BUILD_TESTS "Build the test suite" ON)
# OpenVDB's templates take most of a build's compile time; the checked builds (.ci/run) leave
# them out. OFF: `usph surface`, `usph export` and a scene's output.surface are refused.
option(USPH_WITH_SURFACE "Build surface meshes and viewer exports (usph surface, usph export; OpenVDB)" ON)
option(USPH_FUZZ "Build the scene-loader fuzz target (clang and libFuzzer; see tests/fuzz/)" OFF)
# USPH_SANITIZE=address,undefined | thread: checked builds (README, "Checked builds").
include(cmake/Sanitizers.cmake)

include(GNUInstallDirs)
# The build tree mirrors the install tree, so `build/bin/usph` finds `build/lib/usph/plugins`
# exactly as an installed `bin/usph` finds `lib/usph/plugins`.
set(USPH_PLUGIN_DIR "${CMAKE_INSTALL_LIBDIR}/usph/plugins")
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY "${CMAKE_BINARY_DIR}/${CMAKE_INSTALL_BINDIR}")
set(USPH_PLUGIN_OUTPUT_DIR "${CMAKE_BINARY_DIR}/${USPH_PLUGIN_DIR}")

add_subdirectory(sdk)
add_subdirectory(engine)
add_subdirectory(plugins)
if(USPH_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
  # Cell batches and the fluid's vector paths (the speed work); to move into tests/CMakeLists.txt.
  target_sources(usph_unit_tests PRIVATE tests/unit/test_cell_batches.cpp)
endif()
if(USPH_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
usph_sanitize_finish()

install(DIRECTORY scenes/ DESTINATION ${CMAKE_INSTALL_DATADIR}/usph/scenes)
# The references for plugin and scene authors, beside the template (share/doc/usph).
install(FILES docs/plugin-guide.md docs/behaviors.md docs/scene-format.md DESTINATION ${CMAKE_INSTALL_DOCDIR})
