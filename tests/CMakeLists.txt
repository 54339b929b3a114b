find_package(doctest REQUIRED)

# Unit tests: one doctest binary; each file tests one engine part.
add_executable(usph_unit_tests
  unit/main.cpp
  unit/test_neighbor_search.cpp
  unit/test_kernels.cpp
  unit/test_particles.cpp
  unit/test_ply_writer.cpp
  unit/test_registry.cpp
  unit/test_bad_scenes.cpp
  unit/test_pass_graph.cpp
)
target_link_libraries(usph_unit_tests PRIVATE usph_engine doctest::doctest)

# Where the tests find plugins, scenes and bad inputs.
set(USPH_TEST_DEFINITIONS
  USPH_TEST_PLUGIN_DIR="${USPH_PLUGIN_OUTPUT_DIR}"
  USPH_TEST_EXTRA_PLUGIN_DIR="${CMAKE_CURRENT_BINARY_DIR}/plugins"
  USPH_TEST_BAD_PLUGIN_DIR="${CMAKE_CURRENT_BINARY_DIR}/bad_plugins"
  USPH_TEST_SCENE_DIR="${PROJECT_SOURCE_DIR}/scenes"
  USPH_TEST_BAD_SCENE_DIR="${CMAKE_CURRENT_SOURCE_DIR}/bad_scenes")
target_compile_definitions(usph_unit_tests PRIVATE ${USPH_TEST_DEFINITIONS})
target_include_directories(usph_unit_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
add_dependencies(usph_unit_tests gravity fluid boundary probe thrower)
add_test(NAME unit COMMAND usph_unit_tests)

# Physics checks against analytic and experimental results; one CTest entry per case so
# they run in parallel.
add_executable(usph_physics_tests physics/main.cpp physics/test_hydrostatic.cpp physics/test_dam_break.cpp)
target_link_libraries(usph_physics_tests PRIVATE usph_engine doctest::doctest)
target_compile_definitions(usph_physics_tests PRIVATE ${USPH_TEST_DEFINITIONS})
target_include_directories(usph_physics_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
add_dependencies(usph_physics_tests gravity fluid boundary)
foreach(case "hydrostatic column*" "dam break*")
  string(REGEX REPLACE "[^a-z]+" "_" name "${case}")
  add_test(NAME physics_${name} COMMAND usph_physics_tests "--test-case=${case}")
endforeach()

# Plugins the tests load: ones made to be refused, and test-only behaviors.
add_subdirectory(bad_plugins)
add_subdirectory(plugins)
