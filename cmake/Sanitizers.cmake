# Checked builds: USPH_SANITIZE=address,undefined | thread (a list for -fsanitize=, empty: off).
#
# The flags go to every target of the build — engine, CLI, tests, and the plugins, which are
# MODULE libraries the engine dlopens: a sanitizer sees inside a plugin only if the plugin is
# instrumented too, and ASan/TSan must see every allocation and every thread. The executable
# links the runtime, so it is loaded first and a dlopened plugin resolves the runtime's symbols
# from it (GCC also links the shared runtime into each module; clang's static runtime is
# exported by the executable, see usph_sanitize_finish()).
#
# -fno-sanitize-recover=all makes every UBSan finding fatal, so a test that trips one fails.
# Use CMAKE_BUILD_TYPE=RelWithDebInfo: optimized (these builds run the tests) with line numbers.
include_guard(GLOBAL)

set(USPH_SANITIZE "" CACHE STRING "Sanitizers for every target, as for -fsanitize= (address,undefined or thread); empty: none")

if(USPH_SANITIZE)
  string(REPLACE "," ";" _usph_sanitizers "${USPH_SANITIZE}")
  foreach(s IN LISTS _usph_sanitizers)
    if(NOT s MATCHES "^(address|undefined|thread|leak|fuzzer-no-link)$")
      message(FATAL_ERROR "USPH_SANITIZE: unknown or unsupported sanitizer '${s}' (use address, undefined, thread, leak)")
    endif()
  endforeach()
  if("thread" IN_LIST _usph_sanitizers AND ("address" IN_LIST _usph_sanitizers OR "leak" IN_LIST _usph_sanitizers))
    message(FATAL_ERROR "USPH_SANITIZE: thread cannot be combined with address or leak")
  endif()
  message(STATUS "usph: sanitizers ${USPH_SANITIZE} on every target")
  add_compile_options(-fsanitize=${USPH_SANITIZE} -fno-omit-frame-pointer -fno-sanitize-recover=all)
  # Line numbers in reports even in Release builds.
  add_compile_options($<$<NOT:$<CONFIG:Debug,RelWithDebInfo>>:-g1>)
  add_link_options(-fsanitize=${USPH_SANITIZE})
endif()

# Call once at the end of the top-level CMakeLists.txt, after every target exists.
#
# clang links its sanitizer runtime statically into the executable only (GCC links the shared
# runtime into modules as well), so an instrumented plugin has undefined __asan_*/__ubsan_*
# references that the executable provides at dlopen time. usph_add_behavior_plugin() links
# modules with --no-undefined (-z defs); `-z undefs`, appended after it, lifts that for
# sanitized clang builds only. Regular builds keep the check.
function(usph_sanitize_finish)
  if(NOT USPH_SANITIZE OR NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    return()
  endif()
  set(dirs "${PROJECT_SOURCE_DIR}")
  while(dirs)
    list(POP_FRONT dirs dir)
    get_property(subdirs DIRECTORY "${dir}" PROPERTY SUBDIRECTORIES)
    list(APPEND dirs ${subdirs})
    get_property(targets DIRECTORY "${dir}" PROPERTY BUILDSYSTEM_TARGETS)
    foreach(t IN LISTS targets)
      get_target_property(type ${t} TYPE)
      if(type STREQUAL "MODULE_LIBRARY" OR type STREQUAL "SHARED_LIBRARY")
        target_link_options(${t} PRIVATE "LINKER:-z,undefs")
      endif()
    endforeach()
  endwhile()
endfunction()
