# The SDK: C ABI header, header-only C++ layer, kernels, and the CMake package third parties use.
add_library(usph_sdk INTERFACE)
add_library(usph::sdk ALIAS usph_sdk)
target_include_directories(usph_sdk INTERFACE
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_compile_features(usph_sdk INTERFACE cxx_std_20)
set_target_properties(usph_sdk PROPERTIES EXPORT_NAME sdk)

# In-tree plugins use the same helper an installed package gives third parties.
include(${PROJECT_SOURCE_DIR}/cmake/UsphPlugin.cmake)

include(CMakePackageConfigHelpers)
set(USPH_CMAKE_DIR "${CMAKE_INSTALL_LIBDIR}/cmake/usph")
install(DIRECTORY include/usph DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
# The plugin template third parties copy (sdk/template/README.md).
install(DIRECTORY template/ DESTINATION ${CMAKE_INSTALL_DATADIR}/usph/template)
install(TARGETS usph_sdk EXPORT usphTargets)
install(EXPORT usphTargets NAMESPACE usph:: DESTINATION ${USPH_CMAKE_DIR})
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/usphConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/usphConfig.cmake
  INSTALL_DESTINATION ${USPH_CMAKE_DIR}
  PATH_VARS USPH_PLUGIN_DIR)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/usphConfigVersion.cmake
  COMPATIBILITY SameMajorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/usphConfig.cmake
  ${CMAKE_CURRENT_BINARY_DIR}/usphConfigVersion.cmake
  ${PROJECT_SOURCE_DIR}/cmake/UsphPlugin.cmake
  DESTINATION ${USPH_CMAKE_DIR})
