find_package(TBB REQUIRED)
find_package(Boost 1.74 REQUIRED COMPONENTS filesystem)
find_package(spdlog REQUIRED)
find_package(fmt REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(tinyobjloader REQUIRED)  # OBJ frames of animations (Debian: libtinyobjloader-dev)
find_package(assimp REQUIRED)  # PLY frames of animations, meshes and points, ASCII and binary (Debian: libassimp-dev)

# The engine as a library, so tests drive the same code the CLI does.
add_library(usph_engine STATIC
  core/particles.cpp
  core/places.cpp
  core/neighbor_search.cpp
  core/neighbor_kernels_portable.cpp
  core/neighbor_kernels_avx2.cpp
  core/neighbor_kernels_avx512.cpp
  core/ply_writer.cpp
  core/ply_reader.cpp
  core/animation.cpp
  core/channel.cpp
  core/animated_sets.cpp
  core/own_radius.cpp
  core/own_lists.cpp
  core/registry.cpp
  core/plugin_report.cpp
  core/scene.cpp
  core/spawn.cpp
  core/timeline.cpp
  core/blending.cpp
  core/pass_graph.cpp
  core/cell_batches.cpp
  core/cluster_passes.cpp
  core/connected_pieces.cpp
  core/simulation.cpp
  core/settle.cpp
  core/lifecycle.cpp
  core/runner.cpp
  core/checkpoint.cpp
  core/in_flight.cpp
  conform/blocks.cpp
  conform/conform.cpp
  conform/child.cpp
)
# Compiled as a few combined sources: each engine file includes the same heavy headers (fmt,
# spdlog, nlohmann/json, TBB, Eigen), and parsing and instantiating them once per batch halves
# the library's build (194 -> 89 s of CPU at -O3), in each of CI's three builds. Off for
# incremental work on one engine file. File-local names must therefore be unique in the engine.
option(USPH_ENGINE_UNITY_BUILD "Build the engine library as combined sources (faster full builds)" ON)
set_target_properties(usph_engine PROPERTIES UNITY_BUILD ${USPH_ENGINE_UNITY_BUILD} UNITY_BUILD_BATCH_SIZE 8)
target_include_directories(usph_engine PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/core ${CMAKE_CURRENT_SOURCE_DIR}/conform)
target_link_libraries(usph_engine PUBLIC usph::sdk TBB::tbb Boost::filesystem spdlog::spdlog
  fmt::fmt nlohmann_json::nlohmann_json Eigen3::Eigen ${CMAKE_DL_LIBS})
target_link_libraries(usph_engine PRIVATE tinyobjloader::tinyobjloader assimp::assimp)
target_compile_definitions(usph_engine PUBLIC USPH_VERSION="${PROJECT_VERSION}"
  USPH_PLUGIN_DIR_RELATIVE="${USPH_PLUGIN_DIR}" USPH_BIN_DIR_RELATIVE="${CMAKE_INSTALL_BINDIR}")

add_subdirectory(render)

add_executable(usph cli/main.cpp cli/progress.cpp cli/render_command.cpp cli/surface_command.cpp)
# usph::usph in the package too, so a plugin's own tests run `usph conform` through the target.
add_executable(usph::usph ALIAS usph)
target_link_libraries(usph PRIVATE usph_engine usph_render CLI11::CLI11)
if(USPH_WITH_SURFACE)
  add_subdirectory(surface)
  target_link_libraries(usph PRIVATE usph_surface)
  target_compile_definitions(usph PRIVATE USPH_WITH_SURFACE=1)
endif()
install(TARGETS usph EXPORT usphTargets RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
