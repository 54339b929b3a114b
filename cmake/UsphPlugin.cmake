# usph_add_behavior_plugin(<name> SOURCES <files>... [INSTALL_DIR <dir>] [OUTPUT_DIR <dir>] [NO_INSTALL])
#
# Builds a behavior plugin the way the engine expects: a MODULE library named usph_<name>,
# C++20 (or C from .c sources: usph/abi.h alone is C11), hidden visibility (only
# usph_plugin_entry is exported), no undefined symbols, linked against the SDK target only,
# installed into <prefix>/lib/usph/plugins (or INSTALL_DIR; pass INSTALL_DIR
# ${USPH_INSTALLED_PLUGIN_DIR} to install beside usph's own plugins). The plugin's source folder
# is on its include path, so <usph/simd_paths.inc> finds the loop file it is given
# (USPH_SIMD_PATHS_FILE) there.
include_guard(GLOBAL)

function(usph_add_behavior_plugin name)
  cmake_parse_arguments(ARG "NO_INSTALL" "INSTALL_DIR;OUTPUT_DIR" "SOURCES" ${ARGN})
  if(NOT ARG_SOURCES)
    message(FATAL_ERROR "usph_add_behavior_plugin(${name}): SOURCES is required")
  endif()
  add_library(${name} MODULE ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE usph::sdk)
  target_include_directories(${name} PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}")
  target_compile_features(${name} PRIVATE cxx_std_20)
  set_target_properties(${name} PROPERTIES
    PREFIX ""
    OUTPUT_NAME "usph_${name}"
    C_VISIBILITY_PRESET hidden
    CXX_VISIBILITY_PRESET hidden
    VISIBILITY_INLINES_HIDDEN ON)
  if(ARG_OUTPUT_DIR)
    set_target_properties(${name} PROPERTIES LIBRARY_OUTPUT_DIRECTORY "${ARG_OUTPUT_DIR}")
  elseif(USPH_PLUGIN_OUTPUT_DIR)
    set_target_properties(${name} PROPERTIES LIBRARY_OUTPUT_DIRECTORY "${USPH_PLUGIN_OUTPUT_DIR}")
  endif()
  if(NOT APPLE AND NOT WIN32)
    # Export the entry point only: hidden visibility alone leaves libstdc++ template members
    # (std::deque's, from the SDK layer) exported.
    set(map "${CMAKE_CURRENT_BINARY_DIR}/usph_plugin_exports.map")
    if(NOT EXISTS "${map}")
      file(WRITE "${map}" "{ global: usph_plugin_entry; local: *; };\n")
    endif()
    target_link_options(${name} PRIVATE "LINKER:--no-undefined" "LINKER:--version-script=${map}")
    set_property(TARGET ${name} APPEND PROPERTY LINK_DEPENDS "${map}")
  endif()
  # The ABI check at build time: the headers must be those of the package's ABI major.
  if(DEFINED USPH_ABI_MAJOR_OF_PACKAGE)
    target_compile_definitions(${name} PRIVATE USPH_EXPECTED_ABI_MAJOR=${USPH_ABI_MAJOR_OF_PACKAGE})
  endif()
  if(ARG_NO_INSTALL)
    return()
  endif()
  if(ARG_INSTALL_DIR)
    set(dir "${ARG_INSTALL_DIR}")
  elseif(USPH_PLUGIN_DIR)
    set(dir "${USPH_PLUGIN_DIR}")
  else()
    set(dir "lib/usph/plugins")
  endif()
  install(TARGETS ${name} LIBRARY DESTINATION "${dir}")
endfunction()
