# ABI 1.3 compatibility (README.md here). Three real behaviors that use 1.3's source, confines and neighbor_set_property,
# built unchanged against the frozen 1.3 headers in include/ instead of the SDK's, into plugins/
# under the file names of their current builds.
add_library(usph_sdk_1_3 INTERFACE)
target_include_directories(usph_sdk_1_3 INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_compile_features(usph_sdk_1_3 INTERFACE cxx_std_20)
set(abi_1_3_plugins emitter box_walls control)
foreach(name ${abi_1_3_plugins})
  set(target ${name}_abi_1_3)
  usph_add_behavior_plugin(${target} SOURCES ${PROJECT_SOURCE_DIR}/plugins/${name}/${name}.cpp abi_1_3_check.cpp
    OUTPUT_DIR ${CMAKE_CURRENT_BINARY_DIR}/plugins NO_INSTALL)
  set_property(TARGET ${target} PROPERTY LINK_LIBRARIES usph_sdk_1_3)
  set_target_properties(${target} PROPERTIES OUTPUT_NAME usph_${name})
  add_test(NAME conform_abi_1_3_${name} COMMAND usph conform $<TARGET_FILE:${target}>)
endforeach()
add_test(NAME abi_1_3_same_results COMMAND bash ${PROJECT_SOURCE_DIR}/tests/abi_same_results.sh $<TARGET_FILE:usph>
  ${CMAKE_CURRENT_SOURCE_DIR}/pour.json 1.3 ${CMAKE_CURRENT_BINARY_DIR}/plugins ${USPH_CURRENT_ABI}
  $<TARGET_FILE_DIR:emitter> ${CMAKE_CURRENT_BINARY_DIR}/same_results_work emitter_tally ${abi_1_3_plugins})
