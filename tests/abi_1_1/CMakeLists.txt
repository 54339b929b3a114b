# ABI 1.1 compatibility (README.md here). Real test plugins that use 1.1's facilities, built
# unchanged against the frozen 1.1 headers in include/ instead of the SDK's, into plugins/ under
# the file names of their current builds in tests/plugins.
add_library(usph_sdk_1_1 INTERFACE)
target_include_directories(usph_sdk_1_1 INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_compile_features(usph_sdk_1_1 INTERFACE cxx_std_20)
# LIST and FLOATS state (reference_strain), cluster reductions and state (rigid_cluster),
# previous values (xsph), iterations (implicit_diffusion).
set(abi_1_1_plugins reference_strain rigid_cluster xsph implicit_diffusion)
foreach(name ${abi_1_1_plugins})
  set(target ${name}_abi_1_1)
  usph_add_behavior_plugin(${target} SOURCES ${PROJECT_SOURCE_DIR}/tests/plugins/${name}.cpp abi_1_1_check.cpp
    OUTPUT_DIR ${CMAKE_CURRENT_BINARY_DIR}/plugins NO_INSTALL)
  set_property(TARGET ${target} PROPERTY LINK_LIBRARIES usph_sdk_1_1)
  set_target_properties(${target} PROPERTIES OUTPUT_NAME usph_${name})
  # xsph reads the fluid's density: checked with fluid loaded, as its current build is.
  set(with "")
  if(name STREQUAL "xsph")
    set(with --with fluid --plugin-path ${USPH_PLUGIN_OUTPUT_DIR})
  endif()
  add_test(NAME conform_abi_1_1_${name} COMMAND usph conform $<TARGET_FILE:${target}> ${with})
endforeach()
# mixed.json: a fluid drop with xsph, reference_strain and implicit_diffusion and a rigid block
# (rigid_cluster) in a tank, once with each build of the four test plugins.
add_test(NAME abi_1_1_same_results COMMAND bash ${PROJECT_SOURCE_DIR}/tests/abi_same_results.sh $<TARGET_FILE:usph>
  ${CMAKE_CURRENT_SOURCE_DIR}/mixed.json 1.1 ${CMAKE_CURRENT_BINARY_DIR}/plugins ${USPH_CURRENT_ABI}
  $<TARGET_FILE_DIR:xsph> ${CMAKE_CURRENT_BINARY_DIR}/same_results_work green_strain ${abi_1_1_plugins})

# A 1.2 member where a 1.1 struct has tail padding: read from a 1.2 plugin only.
foreach(minor 1 2)
  usph_add_behavior_plugin(padding_1_${minor} SOURCES handmade_padding.cpp OUTPUT_DIR ${CMAKE_CURRENT_BINARY_DIR}/handmade NO_INSTALL)
  target_compile_definitions(padding_1_${minor} PRIVATE DECLARED_MINOR=${minor})
  target_include_directories(padding_1_${minor} PRIVATE ${PROJECT_SOURCE_DIR}/tests/bad_plugins)
endforeach()
