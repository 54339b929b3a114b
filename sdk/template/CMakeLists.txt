# A usph behavior plugin, built against an installed usph and nothing else:
#   cmake -S . -B build -DCMAKE_PREFIX_PATH=<usph prefix> && cmake --build build
cmake_minimum_required(VERSION 3.25)
project(my_usph_plugin VERSION 1.0.0 LANGUAGES CXX)
# Plugins run in the engine's inner loops: optimized unless a build type is asked for.
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# The SDK target usph::sdk, the usph executable usph::usph and usph_add_behavior_plugin().
find_package(usph 0.1 REQUIRED)

# Builds build/usph_drag.so: C++20, hidden visibility with only usph_plugin_entry exported, no
# undefined symbols, headers checked against the package's ABI major. `cmake --install` puts it
# in <prefix>/lib/usph/plugins; add INSTALL_DIR ${USPH_INSTALLED_PLUGIN_DIR} to install it
# beside usph's own plugins, where usph finds it without --plugin-path.
usph_add_behavior_plugin(drag SOURCES drag.cpp)

# `ctest --test-dir build`: the conformance kit of the usph it is built against checks the plugin.
enable_testing()
add_test(NAME conform_drag COMMAND usph::usph conform $<TARGET_FILE:drag>)
