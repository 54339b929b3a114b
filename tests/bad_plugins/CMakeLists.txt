# Plugins made to be refused by the loader (the first line of each source says why).
# Built beside the tests, never installed.
if(NOT TARGET usph::sdk)
  find_package(usph 0.1 REQUIRED)
endif()
set(USPH_BAD_PLUGIN_TARGETS
    bad_abi_major bad_abi_minor bad_no_entry bad_null_entry bad_default_range
    bad_duplicate_property bad_duplicate_behavior bad_field_type bad_pass_kind
    bad_unknown_access bad_shared_field_type bad_struct_size bad_cluster_field_type
    bad_neighbor_set_without_radius bad_neighbor_set_type bad_time_step_field
    bad_connect_field_type bad_connect_undeclared bad_connect_not_cluster bad_field_flags)
set(USPH_BAD_PLUGIN_TARGETS ${USPH_BAD_PLUGIN_TARGETS} PARENT_SCOPE)  # the unit tests depend on them
foreach(name ${USPH_BAD_PLUGIN_TARGETS})
  usph_add_behavior_plugin(${name} SOURCES ${name}.cpp OUTPUT_DIR ${CMAKE_CURRENT_BINARY_DIR} NO_INSTALL)
endforeach()
