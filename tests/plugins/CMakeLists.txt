# Test-only behaviors the engine tests load; built beside the tests, never installed.
if(NOT TARGET usph::sdk)
  find_package(usph 0.1 REQUIRED)
endif()
foreach(name probe thrower)
  usph_add_behavior_plugin(${name} SOURCES ${name}.cpp OUTPUT_DIR ${CMAKE_CURRENT_BINARY_DIR} NO_INSTALL)
endforeach()
