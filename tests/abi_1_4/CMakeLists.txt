# ABI 1.4 compatibility (README.md here). A real behavior that uses 1.4's connect_field (sand's
# rigid regions), built unchanged against the frozen 1.4 headers in include/ instead of the SDK's,
# into plugins/ under the file name of its current build.
add_library(usph_sdk_1_4 INTERFACE)
target_include_directories(usph_sdk_1_4 INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_compile_features(usph_sdk_1_4 INTERFACE cxx_std_20)
set(abi_1_4_plugins sand)
foreach(name ${abi_1_4_plugins})
  set(target ${name}_abi_1_4)
  usph_add_behavior_plugin(${target} SOURCES ${PROJECT_SOURCE_DIR}/plugins/${name}/${name}.cpp abi_1_4_check.cpp
    OUTPUT_DIR ${CMAKE_CURRENT_BINARY_DIR}/plugins NO_INSTALL)
  set_property(TARGET ${target} PROPERTY LINK_LIBRARIES usph_sdk_1_4)
  set_target_properties(${target} PROPERTIES OUTPUT_NAME usph_${name})
  add_test(NAME conform_abi_1_4_${name} COMMAND usph conform $<TARGET_FILE:${target}>)
endforeach()
add_test(NAME abi_1_4_same_results COMMAND bash ${PROJECT_SOURCE_DIR}/tests/abi_same_results.sh $<TARGET_FILE:usph>
  ${CMAKE_CURRENT_SOURCE_DIR}/sand_block.json 1.4 ${CMAKE_CURRENT_BINARY_DIR}/plugins ${USPH_CURRENT_ABI}
  $<TARGET_FILE_DIR:sand> ${CMAKE_CURRENT_BINARY_DIR}/same_results_work sand_holds ${abi_1_4_plugins})

# The 1.5 member usph_field_decl.flags: read from a 1.5 plugin only.
foreach(minor 4 5)
  usph_add_behavior_plugin(flags_1_${minor} SOURCES handmade_flags.cpp OUTPUT_DIR ${CMAKE_CURRENT_BINARY_DIR}/handmade NO_INSTALL)
  target_compile_definitions(flags_1_${minor} PRIVATE DECLARED_MINOR=${minor})
  target_include_directories(flags_1_${minor} PRIVATE ${PROJECT_SOURCE_DIR}/tests/bad_plugins)
endforeach()
