# Plugins with one deliberate fault each, for the conformance kit's own tests
# (tests/unit/test_conform.cpp): usph conform must fail exactly the check named at the top of
# each source. Built beside the tests, never installed.
if(NOT TARGET usph::sdk)
  find_package(usph 0.1 REQUIRED)
endif()
set(faults
  writes_undeclared_field keeps_hidden_state nondeterministic depends_on_batches produces_nan
  throws breaks_momentum default_out_of_range ignores_weight not_weight_linear bad_version
  undocumented reads_unproduced_field misused_standard_name cell_path_disagrees crashes caches_indices
  keeps_state_outside_fields reuses_ids hangs allocates_without_bound scatters bound_throws place_throws)
set(USPH_FAULTY_PLUGIN_TARGETS "")
foreach(name ${faults})
  usph_add_behavior_plugin(faulty_${name} SOURCES ${name}.cpp OUTPUT_DIR ${CMAKE_CURRENT_BINARY_DIR} NO_INSTALL)
  list(APPEND USPH_FAULTY_PLUGIN_TARGETS faulty_${name})
endforeach()
set(USPH_FAULTY_PLUGIN_TARGETS ${USPH_FAULTY_PLUGIN_TARGETS} PARENT_SCOPE)
