# The scene-loader fuzz target (libFuzzer), with clang 16 (.ci/setup --checked). A build of its own:
#   CC=clang-16 CXX=clang++-16 cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
#     -DUSPH_FUZZ=ON -DUSPH_BUILD_TESTS=OFF -DUSPH_SANITIZE=address,undefined
#   cmake --build build-fuzz -j2 --target fuzz_scene
#   tests/fuzz/run_fuzz.sh build-fuzz 60
# Only the engine library, the in-tree plugins it loads and the target are built. Or, as .ci/run
# does, inside a clang ASan + UBSan tree with the tests (USPH_BUILD_TESTS on): the tests then run
# on an engine that also carries the coverage instrumentation. Inputs that once failed go in
# regressions/ (run_fuzz.sh runs each first).
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "USPH_FUZZ needs clang (libFuzzer): configure with CC=clang-16 CXX=clang++-16")
endif()
if(NOT USPH_SANITIZE MATCHES "address")
  message(WARNING "USPH_FUZZ without USPH_SANITIZE=address,undefined finds crashes only, not memory errors")
endif()

# Coverage feedback from the engine (the code under test); the plugins only declare.
target_compile_options(usph_engine PRIVATE -fsanitize=fuzzer-no-link)

add_executable(fuzz_scene fuzz_scene.cpp)
target_link_libraries(fuzz_scene PRIVATE usph_engine)
target_compile_options(fuzz_scene PRIVATE -fsanitize=fuzzer)
target_link_options(fuzz_scene PRIVATE -fsanitize=fuzzer)
target_compile_definitions(fuzz_scene PRIVATE USPH_FUZZ_PLUGIN_DIR="${USPH_PLUGIN_OUTPUT_DIR}")
add_dependencies(fuzz_scene gravity fluid boundary heat_source)

# Seed corpus: the project's scenes, bench scenes and bad scenes, copied at build time into
# <build>/tests/fuzz/seeds (prefixed by their folder, so names never clash).
file(GLOB scenes CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/scenes/*.json)
file(GLOB bench CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/scenes/bench/*.json)
file(GLOB bad CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/tests/bad_scenes/*.json)
set(seed_dir ${CMAKE_CURRENT_BINARY_DIR}/seeds)
set(seeds "")
foreach(group scenes bench bad)
  foreach(src IN LISTS ${group})
    get_filename_component(name ${src} NAME)
    set(dst ${seed_dir}/${group}_${name})
    add_custom_command(OUTPUT ${dst} COMMAND ${CMAKE_COMMAND} -E copy ${src} ${dst} DEPENDS ${src} VERBATIM)
    list(APPEND seeds ${dst})
  endforeach()
endforeach()
add_custom_target(fuzz_scene_seeds DEPENDS ${seeds})
add_dependencies(fuzz_scene fuzz_scene_seeds)
