# ABI 1.0 compatibility (README.md here). Real test plugins built unchanged against the frozen
# 1.0 headers in include/ instead of the SDK's, into plugins/ under the file names of their
# current builds in tests/plugins; and 1.0-sized declarations made by hand, in handmade/.
add_library(usph_sdk_1_0 INTERFACE)
target_include_directories(usph_sdk_1_0 INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_compile_features(usph_sdk_1_0 INTERFACE cxx_std_20)
foreach(name cohesion number_density)
  set(target ${name}_abi_1_0)
  usph_add_behavior_plugin(${target} SOURCES ${PROJECT_SOURCE_DIR}/tests/plugins/${name}.cpp abi_1_0_check.cpp
    OUTPUT_DIR ${CMAKE_CURRENT_BINARY_DIR}/plugins NO_INSTALL)
  # The 1.0 SDK replaces the current one; tests/plugins holds number_density's cell loop file.
  set_property(TARGET ${target} PROPERTY LINK_LIBRARIES usph_sdk_1_0)
  set_target_properties(${target} PROPERTIES OUTPUT_NAME usph_${name})
  target_include_directories(${target} PRIVATE ${PROJECT_SOURCE_DIR}/tests/plugins)
  add_test(NAME conform_abi_1_0_${name} COMMAND usph conform $<TARGET_FILE:${target}>)
endforeach()
# droplet.json (fluid, gravity, walls, and the test plugins cohesion and number_density), once with
# each build of the two test plugins.
add_test(NAME abi_1_0_same_results COMMAND bash ${PROJECT_SOURCE_DIR}/tests/abi_same_results.sh $<TARGET_FILE:usph>
  ${CMAKE_CURRENT_SOURCE_DIR}/droplet.json 1.0 ${CMAKE_CURRENT_BINARY_DIR}/plugins ${USPH_CURRENT_ABI}
  $<TARGET_FILE_DIR:cohesion> ${CMAKE_CURRENT_BINARY_DIR}/same_results_work number_density cohesion number_density)

# Declarations of the 1.0 sizes made by hand (tests/bad_plugins/handmade.hpp), with poison where
# 1.1 members would be: they load with every 1.1 member at its default, and run.
usph_add_behavior_plugin(sized_1_0 SOURCES handmade_1_0_sizes.cpp OUTPUT_DIR ${CMAKE_CURRENT_BINARY_DIR}/handmade NO_INSTALL)
target_include_directories(sized_1_0 PRIVATE ${PROJECT_SOURCE_DIR}/tests/bad_plugins)
add_test(NAME conform_abi_1_0_sized COMMAND usph conform $<TARGET_FILE:sized_1_0>)
