# A usph behavior plugin, built against an installed usph and nothing else:
#   cmake -S . -B build -DCMAKE_PREFIX_PATH=<usph prefix> && cmake --build build
cmake_minimum_required(VERSION 3.25)
project(my_usph_plugin VERSION 1.0.0 LANGUAGES CXX)

find_package(usph 0.1 REQUIRED)  # the SDK target usph::sdk and usph_add_behavior_plugin()

# Builds build/usph_drag.so: C++20, hidden visibility with only usph_plugin_entry exported, no
# undefined symbols, headers checked against the package's ABI major. `cmake --install` puts it
# in <prefix>/lib/usph/plugins; add INSTALL_DIR ${USPH_INSTALLED_PLUGIN_DIR} to install it
# beside usph's own plugins, where usph finds it without --plugin-path.
usph_add_behavior_plugin(drag SOURCES drag.cpp)
