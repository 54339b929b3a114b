find_package(doctest REQUIRED)

# Unit tests: one doctest binary; each file tests one engine part.
add_executable(usph_unit_tests
  unit/main.cpp
  unit/test_neighbor_search.cpp
  unit/test_kernels.cpp
  unit/test_particles.cpp
  unit/test_ply_writer.cpp
  unit/test_registry.cpp
  unit/test_bad_scenes.cpp
  unit/test_pass_graph.cpp unit/test_xsph.cpp
  unit/test_timeline.cpp unit/test_sheet.cpp
  unit/test_box_walls.cpp
  unit/test_periodic_scene.cpp
  unit/test_lifecycle.cpp
  unit/test_places.cpp
  unit/test_connected_pieces.cpp
  unit/test_context.cpp
  unit/test_rigid_cluster.cpp
  unit/test_rigid.cpp
  unit/test_robustness.cpp
  unit/test_field_clash.cpp
  unit/test_own_lists.cpp
  unit/test_inertia.cpp
)
target_link_libraries(usph_unit_tests PRIVATE usph_engine doctest::doctest)

# Where the tests find plugins, scenes and bad inputs.
set(USPH_TEST_DEFINITIONS
  USPH_TEST_PLUGIN_DIR="${USPH_PLUGIN_OUTPUT_DIR}"
  USPH_TEST_EXTRA_PLUGIN_DIR="${CMAKE_CURRENT_BINARY_DIR}/plugins"
  USPH_TEST_BAD_PLUGIN_DIR="${CMAKE_CURRENT_BINARY_DIR}/bad_plugins"
  USPH_TEST_SCENE_DIR="${PROJECT_SOURCE_DIR}/scenes"
  USPH_TEST_BAD_SCENE_DIR="${CMAKE_CURRENT_SOURCE_DIR}/bad_scenes"
  USPH_TEST_ABI_1_0_PLUGIN_DIR="${CMAKE_CURRENT_BINARY_DIR}/abi_1_0/plugins"
  USPH_TEST_ABI_1_0_HANDMADE_DIR="${CMAKE_CURRENT_BINARY_DIR}/abi_1_0/handmade"
  USPH_TEST_ABI_1_1_PLUGIN_DIR="${CMAKE_CURRENT_BINARY_DIR}/abi_1_1/plugins"
  USPH_TEST_ABI_1_1_HANDMADE_DIR="${CMAKE_CURRENT_BINARY_DIR}/abi_1_1/handmade"
  USPH_TEST_ABI_1_4_HANDMADE_DIR="${CMAKE_CURRENT_BINARY_DIR}/abi_1_4/handmade"
  USPH_TEST_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_compile_definitions(usph_unit_tests PRIVATE ${USPH_TEST_DEFINITIONS})
# test_cell_batches.cpp compiles the fluid's cell loops (fluid_cells.hpp and the loop file it names),
# test_box_walls.cpp the box walls' kernel integrals.
target_include_directories(usph_unit_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/plugins/fluid
  ${PROJECT_SOURCE_DIR}/plugins/box_walls)
add_dependencies(usph_unit_tests gravity fluid boundary heat_source probe thrower nan_source rest_position emitter nested_parallel
  rigid_cluster grams_density box_walls implicit_diffusion xsph order_conflict rigid elastic surface_tension interface_tension
  cloth pin sand)  # the last three: bad_scenes' property checks
add_test(NAME unit COMMAND usph_unit_tests)

# Physics checks against analytic and experimental results; one CTest entry per case so
# they run in parallel.
add_executable(usph_physics_tests physics/main.cpp physics/test_hydrostatic.cpp physics/test_dam_break.cpp
  physics/test_dam_break_3d.cpp physics/test_shear_decay.cpp physics/test_timeline_scenes.cpp
  physics/test_rest_density.cpp physics/test_settle.cpp physics/test_fade.cpp physics/test_poiseuille.cpp
  physics/test_dam_break_convergence.cpp physics/test_emitter.cpp physics/test_reference_strain.cpp
  physics/test_implicit_diffusion.cpp physics/test_rigid.cpp physics/test_elastic.cpp physics/test_surface_tension.cpp
  physics/test_cloth.cpp physics/test_hydrostatic_walls.cpp physics/test_dfsph.cpp physics/test_control.cpp
  physics/test_animation.cpp)
target_link_libraries(usph_physics_tests PRIVATE usph_engine doctest::doctest)
target_compile_definitions(usph_physics_tests PRIVATE ${USPH_TEST_DEFINITIONS})
target_include_directories(usph_physics_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
add_dependencies(usph_physics_tests gravity fluid boundary box_walls heat_source emitter reference_strain implicit_diffusion
  rigid elastic surface_tension interface_tension cloth pin dfsph control)
add_test(NAME physics_hydrostatic COMMAND usph_physics_tests "--test-case=hydrostatic column:*")
add_test(NAME physics_hydrostatic_box_walls COMMAND usph_physics_tests "--test-case=hydrostatic column with box walls*")
add_test(NAME physics_hydrostatic_obstacle COMMAND usph_physics_tests "--test-case=hydrostatic column around*")
add_test(NAME physics_hydrostatic_walls_2d COMMAND usph_physics_tests "--test-case=hydrostatic walls: 2D*")
add_test(NAME physics_hydrostatic_walls_3d COMMAND usph_physics_tests "--test-case=hydrostatic walls: 3D")
add_test(NAME physics_hydrostatic_walls_3d_deep COMMAND usph_physics_tests "--test-case=hydrostatic walls: 3D deep column")
add_test(NAME physics_dam_break COMMAND usph_physics_tests "--test-case=dam break:*")
add_test(NAME physics_dam_break_convergence COMMAND usph_physics_tests "--test-case=dam break convergence: box walls")
add_test(NAME physics_dam_break_convergence_particles COMMAND usph_physics_tests
  "--test-case=dam break convergence: wall particles")
add_test(NAME physics_dam_break_3d COMMAND usph_physics_tests "--test-case=dam break 3D*")
add_test(NAME physics_shear_decay COMMAND usph_physics_tests "--test-case=shear decay*")
add_test(NAME physics_rest_density COMMAND usph_physics_tests "--test-case=rest density at walls*")
add_test(NAME physics_fade COMMAND usph_physics_tests "--test-case=fade between fluids*")
add_test(NAME physics_settle COMMAND usph_physics_tests "--test-case=settling: *")
add_test(NAME physics_settle_holds COMMAND usph_physics_tests "--test-case=settling holds*")
add_test(NAME physics_poiseuille COMMAND usph_physics_tests "--test-case=poiseuille*")
add_test(NAME physics_emitter_flux COMMAND usph_physics_tests "--test-case=emitter:*")
add_test(NAME physics_animation COMMAND usph_physics_tests "--test-case=animation:*")
add_test(NAME physics_control_volume COMMAND usph_physics_tests "--test-case=control: control particles take up no volume*")
add_test(NAME physics_control_off COMMAND usph_physics_tests "--test-case=control: attraction_strength 0*")
add_test(NAME physics_control_circle COMMAND usph_physics_tests "--test-case=control: a fluid blob follows*")
# The paper's horse, CI-sized (scenes/horse_ci.json): the material follows the galloping control particles.
target_sources(usph_physics_tests PRIVATE physics/test_horse.cpp)
add_test(NAME scene_horse COMMAND usph_physics_tests "--test-case=horse:*")
add_test(NAME physics_reference_strain COMMAND usph_physics_tests "--test-case=reference_strain:*")
add_test(NAME scene_densities COMMAND usph_physics_tests "--test-case=densities*")
add_test(NAME scene_water_to_honey COMMAND usph_physics_tests "--test-case=water to honey*")
add_test(NAME scene_temperature_fade COMMAND usph_physics_tests "--test-case=temperature fade*")
add_test(NAME physics_implicit_diffusion COMMAND usph_physics_tests "--test-case=implicit diffusion:*")
add_test(NAME physics_rigid_float COMMAND usph_physics_tests "--test-case=rigid floating box: rho 500 at spacing 0.02*")
add_test(NAME physics_rigid_float_fine COMMAND usph_physics_tests "--test-case=rigid floating box: rho 500 at spacing 0.0133*")
add_test(NAME physics_rigid_float_700 COMMAND usph_physics_tests "--test-case=rigid floating box: rho 700*")
add_test(NAME physics_rigid_sink COMMAND usph_physics_tests "--test-case=rigid sinking box*")
add_test(NAME physics_rigid_free_flight COMMAND usph_physics_tests "--test-case=rigid free flight*")
add_test(NAME scene_rigid_float COMMAND usph_physics_tests "--test-case=rigid_float scene*")
add_test(NAME physics_elastic_plate COMMAND usph_physics_tests "--test-case=elastic: oscillating plate*")
add_test(NAME physics_elastic_damping COMMAND usph_physics_tests "--test-case=elastic: the plate's amplitude*")
add_test(NAME physics_elastic_cantilever COMMAND usph_physics_tests "--test-case=elastic: cantilever*")
add_test(NAME physics_elastic_rotation COMMAND usph_physics_tests "--test-case=elastic: a spinning cube*")
add_test(NAME physics_elastic_plasticity COMMAND usph_physics_tests "--test-case=elastic: a bar bent*")
add_test(NAME physics_elastic_floating COMMAND usph_physics_tests "--test-case=elastic: a box of half*")
add_test(NAME physics_elastic_fracture COMMAND usph_physics_tests "--test-case=elastic: bonds stretched*")
add_test(NAME physics_elastic_lone_particle COMMAND usph_physics_tests "--test-case=elastic: a particle without bonds*")
add_test(NAME scene_elastic_ball COMMAND usph_physics_tests "--test-case=elastic: the ball scene*")
add_test(NAME physics_elastic_melt_freeze COMMAND usph_physics_tests "--test-case=elastic: a block melts*")
add_test(NAME physics_elastic_mutual_bonds COMMAND usph_physics_tests "--test-case=elastic: a particle whose weight rises later*")
add_test(NAME physics_laplace COMMAND usph_physics_tests "--test-case=surface tension: Laplace pressure * at spacing 0.01 m")
add_test(NAME physics_laplace_fine COMMAND usph_physics_tests "--test-case=surface tension: Laplace pressure * at spacing 0.0067 m")
add_test(NAME physics_laplace_radius COMMAND usph_physics_tests "--test-case=surface tension: Laplace pressure at*")
add_test(NAME physics_square_drop COMMAND usph_physics_tests "--test-case=surface tension: a square drop*")
add_test(NAME physics_square_drop_in_bath COMMAND usph_physics_tests "--test-case=interface tension: a square drop*")
add_test(NAME interface_tension_unknown_fluid COMMAND usph_physics_tests "--test-case=interface tension: a fluid naming*")
# The capillary time step (Brackbill, Kothe & Zemach 1992) of surface and interface tension.
add_test(NAME physics_capillary_step COMMAND usph_physics_tests "--test-case=*the capillary step*,*above the capillary step*,*deprecated liquid_density*")

# Heat conduction (plugins/heat) and its scenes.
add_dependencies(usph_unit_tests heat)
target_sources(usph_physics_tests PRIVATE physics/test_heat.cpp physics/test_candle.cpp)
add_dependencies(usph_physics_tests heat)
add_test(NAME physics_heat COMMAND usph_physics_tests "--test-case=heat:*")
add_test(NAME scene_candle COMMAND usph_physics_tests "--test-case=candle:*")

add_test(NAME physics_cloth COMMAND usph_physics_tests "--test-case=cloth:*")

# Solids' reaction to the fluid (usph::fluid_boundary_reaction): momentum exchanged equal and opposite.
target_sources(usph_physics_tests PRIVATE physics/test_fluid_reaction.cpp)
add_test(NAME physics_fluid_reaction COMMAND usph_physics_tests "--test-case=fluid reaction:*")

# The ducky (paper Fig. 7): scenes/ducky_2d.json, a `shell` mould, emitter, rigid, sink.
target_sources(usph_unit_tests PRIVATE unit/test_shell.cpp)
target_sources(usph_physics_tests PRIVATE physics/test_ducky.cpp)
add_test(NAME scene_ducky COMMAND usph_physics_tests "--test-case=ducky (paper*")
# The 3D scene (scenes/ducky.json) at spacing 0.025 m: scenes/ducky_3d_ci.json.
add_test(NAME scene_ducky_3d COMMAND usph_physics_tests "--test-case=ducky 3D*")

# Plugins the tests load: ones made to be refused, and test-only behaviors.
add_subdirectory(bad_plugins)
add_dependencies(usph_unit_tests ${USPH_BAD_PLUGIN_TARGETS})
add_subdirectory(plugins)
# Plugins of ABI 1.0 (frozen headers, and declarations of the 1.0 sizes made by hand), and of
# ABI 1.1, 1.2 and 1.3 (frozen headers); the current ABI, as the frames of their builds against it say it.
file(STRINGS ${PROJECT_SOURCE_DIR}/sdk/include/usph/abi.h abi_defines REGEX "^#define USPH_ABI_M(AJOR|INOR) ")
string(REGEX REPLACE ".*USPH_ABI_MAJOR ([0-9]+)u.*USPH_ABI_MINOR ([0-9]+)u.*" "\\1.\\2" USPH_CURRENT_ABI "${abi_defines}")
add_subdirectory(abi_1_0)
add_subdirectory(abi_1_1)
add_subdirectory(abi_1_2)
add_subdirectory(abi_1_3)
add_subdirectory(abi_1_4)
add_dependencies(usph_unit_tests cohesion_abi_1_0 number_density_abi_1_0 sized_1_0 reference_strain_abi_1_1 padding_1_1 padding_1_2
  flags_1_4 flags_1_5)
# docs/scene-format.md against the scene reader's keys.
target_sources(usph_unit_tests PRIVATE unit/test_scene_format.cpp)

# The command line and the installed tree, as a user meets them.
add_test(NAME cli COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/test_cli.sh $<TARGET_FILE:usph>
  ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/bad_plugins ${CMAKE_CURRENT_BINARY_DIR}/cli_work)
add_test(NAME install COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/install/test_install.sh ${CMAKE_BINARY_DIR}
  ${CMAKE_CURRENT_BINARY_DIR}/install_work)

# The conformance kit: faulty plugins (one fault each) it must catch, its unit tests, and
# `usph conform` on every in-tree plugin and on the plugin guide's worked examples.
add_subdirectory(conform_plugins)
target_sources(usph_unit_tests PRIVATE unit/test_conform.cpp)
target_compile_definitions(usph_unit_tests PRIVATE
  USPH_TEST_CONFORM_PLUGIN_DIR="${CMAKE_CURRENT_BINARY_DIR}/conform_plugins")
add_dependencies(usph_unit_tests ${USPH_FAULTY_PLUGIN_TARGETS} cohesion cohesion_cells number_density hold_centre
  template_drag rigid_cluster compression grams_density reference_strain context_probe)
get_property(usph_plugin_folders DIRECTORY ${PROJECT_SOURCE_DIR}/plugins PROPERTY SUBDIRECTORIES)
foreach(folder ${usph_plugin_folders})
  get_property(usph_folder_targets DIRECTORY ${folder} PROPERTY BUILDSYSTEM_TARGETS)
  foreach(plugin ${usph_folder_targets})
    add_test(NAME conform_${plugin} COMMAND usph conform $<TARGET_FILE:${plugin}>)
  endforeach()
endforeach()
foreach(plugin cohesion number_density hold_centre rigid_cluster template_drag rest_position reference_strain
  implicit_diffusion)
  add_test(NAME conform_example_${plugin} COMMAND usph conform $<TARGET_FILE:${plugin}>)
endforeach()
# A plugin in plain C (tests/plugins/buoyancy.c: usph/abi.h only): conform, and Archimedes.
add_test(NAME conform_c_buoyancy COMMAND usph conform $<TARGET_FILE:buoyancy>)
target_sources(usph_unit_tests PRIVATE unit/test_buoyancy.cpp)
add_dependencies(usph_unit_tests buoyancy)
# compression reads fluid's density: checked with fluid loaded; tests/cli/test_conform_cli.sh
# runs it alone (fails, naming --with fluid), with fluid's file, and grams_density with fluid (refused).
add_test(NAME conform_example_compression_with_fluid COMMAND usph conform $<TARGET_FILE:compression> --with fluid
  --plugin-path ${USPH_PLUGIN_OUTPUT_DIR})
# xsph reads fluid's density and filters velocities through previous values.
add_test(NAME conform_example_xsph_with_fluid COMMAND usph conform $<TARGET_FILE:xsph> --with fluid
  --plugin-path ${USPH_PLUGIN_OUTPUT_DIR})
# rigid pushes fluids and takes the reaction of their pressure: checked with fluid loaded too.
add_test(NAME conform_rigid_with_fluid COMMAND usph conform $<TARGET_FILE:rigid> --with fluid
  --plugin-path ${USPH_PLUGIN_OUTPUT_DIR})
# The benchmark's cell-batch cohesion (scenes/bench/dam_break_100k_extra_neighbor_passes.json).
add_test(NAME conform_cohesion_cells COMMAND usph conform $<TARGET_FILE:cohesion_cells>)
# Passes that do nothing at the defaults, checked with property values that switch them on.
add_test(NAME conform_box_walls_friction COMMAND usph conform $<TARGET_FILE:box_walls> --set wall_viscosity=0.01)
# elastic: damping, plastic flow and fracture switched on, and fluid pressure on its neighbors.
add_test(NAME conform_elastic_plastic COMMAND usph conform $<TARGET_FILE:elastic> --set damping=2
  --set elastic_limit=0.0001 --set plastic_limit=0.001 --field density=1000 --field pressure=200 --field kinematic_viscosity=0.001)
add_test(NAME conform_cloth_bending COMMAND usph conform $<TARGET_FILE:cloth> --set bending_stiffness=0.1 --set drag=1)

# docs/behaviors.md is what `usph plugins --markdown` prints, and the plugin guide's code is
# the examples' code.
add_test(NAME docs COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/docs/check_docs.sh $<TARGET_FILE:usph>
  ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/docs_work)

# A third party's whole path: install, copy the template, build it against the installed
# package, list it, conform it, run its scene.
add_test(NAME install_template COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/install/test_template.sh ${CMAKE_BINARY_DIR}
  ${CMAKE_CURRENT_BINARY_DIR}/template_work ${CMAKE_COMMAND} ${CMAKE_GENERATOR} ${CMAKE_CXX_COMPILER} ${CMAKE_C_COMPILER}
  ${PROJECT_SOURCE_DIR})
add_test(NAME conform_cli COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/test_conform_cli.sh $<TARGET_FILE:usph>
  ${USPH_PLUGIN_OUTPUT_DIR} ${CMAKE_CURRENT_BINARY_DIR}/conform_plugins ${CMAKE_CURRENT_BINARY_DIR}/conform_cli_work
  ${CMAKE_CURRENT_BINARY_DIR}/plugins)
# Plugins that misbehave at run time: hanging (watchdog, interrupts), scattering (--debug), a
# throwing time-step bound, and usph conform's time and memory limits.
add_test(NAME robustness COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/test_robustness.sh $<TARGET_FILE:usph>
  ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/conform_plugins ${USPH_PLUGIN_OUTPUT_DIR} ${CMAKE_CURRENT_BINARY_DIR}/robustness_work)
add_test(NAME resume COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/test_resume.sh $<TARGET_FILE:usph>
  ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/resume_work)
# The longest test in the sanitized runs (several scenes one after another): CTest starts it first,
# so the others run beside it instead of after it (a fresh clone has no timings of its own yet).
set_tests_properties(resume PROPERTIES COST 1000)

# Checked builds (README, "Checked builds"): `usph_checked` builds what .ci/run runs under the
# sanitizers — the unit tests, the CLI and every plugin anywhere in the tree (they are loaded
# by the tests) — but not the physics tests, which are too slow instrumented.
add_custom_target(usph_checked)
add_dependencies(usph_checked usph usph_unit_tests)
set(usph_dirs ${PROJECT_SOURCE_DIR})
while(usph_dirs)
  list(POP_FRONT usph_dirs usph_dir)
  get_property(usph_subdirs DIRECTORY ${usph_dir} PROPERTY SUBDIRECTORIES)
  list(APPEND usph_dirs ${usph_subdirs})
  get_property(usph_dir_targets DIRECTORY ${usph_dir} PROPERTY BUILDSYSTEM_TARGETS)
  foreach(usph_target ${usph_dir_targets})
    get_target_property(usph_target_type ${usph_target} TYPE)
    if(usph_target_type STREQUAL "MODULE_LIBRARY")
      add_dependencies(usph_checked ${usph_target})
    endif()
  endforeach()
endwhile()

# Preview images (usph render): frames read back, pixels against particles' colours, bad
# input. Their own binary, outside usph_unit_tests, which .ci/run runs under ThreadSanitizer:
# Embree is not instrumented.
add_executable(usph_render_tests unit/main.cpp unit/test_render.cpp)
target_link_libraries(usph_render_tests PRIVATE usph_render doctest::doctest)
add_test(NAME render_unit COMMAND usph_render_tests)
add_test(NAME cli_render COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/test_render.sh $<TARGET_FILE:usph>
  ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/render_work)
# ASan + UBSan run them (.ci/run): they hold there, leaks checked, with Embree uninstrumented.
add_dependencies(usph_checked usph_render_tests)
# dfsph (divergence-free SPH): hydrostatic pressure, dam breaks in 2D and 3D; its bad tolerances (bad_scenes).
add_dependencies(usph_unit_tests dfsph)
add_test(NAME physics_dfsph_hydrostatic COMMAND usph_physics_tests "--test-case=dfsph hydrostatic*")
add_test(NAME physics_dfsph_dam_break_2d COMMAND usph_physics_tests "--test-case=dfsph dam break 2D*")
add_test(NAME physics_dfsph_dam_break_3d COMMAND usph_physics_tests "--test-case=dfsph dam break 3D*")
add_test(NAME physics_dfsph_blending COMMAND usph_physics_tests "--test-case=dfsph blending*")
add_test(NAME physics_dfsph_warm_start COMMAND usph_physics_tests "--test-case=dfsph warm start*")

# Sand (plugins/sand) with fluid: column collapse at two resolutions, angle of repose, no creep;
# its conformance with a pressure and density on its particles (the yield grows with the pressure;
# with fluid loaded instead, the fluid's rounding, amplified by the sand's stiffness, exceeds
# state.follows_resort's tolerance of 1e-6).
target_sources(usph_physics_tests PRIVATE physics/test_sand.cpp)
add_dependencies(usph_physics_tests sand)
add_test(NAME physics_sand_column COMMAND usph_physics_tests "--test-case=sand: column collapse a = 2 at spacing 0.005*")
add_test(NAME physics_sand_column_fine COMMAND usph_physics_tests "--test-case=sand: column collapse a = 2 at spacing 0.004")
add_test(NAME physics_sand_heap COMMAND usph_physics_tests "--test-case=sand: a poured heap stands (scenes*")
add_test(NAME physics_sand_heap_fine COMMAND usph_physics_tests "--test-case=sand: a poured heap stands at spacing 0.004")
add_test(NAME physics_sand_heap_phi25 COMMAND usph_physics_tests "--test-case=sand: a poured heap of friction angle 25*")
add_test(NAME physics_sand_silo COMMAND usph_physics_tests "--test-case=sand: a settled silo does not creep")
add_test(NAME physics_sand_silo_rigid COMMAND usph_physics_tests "--test-case=sand: a settled silo with rigid regions*")
add_test(NAME physics_sand_column_rigid COMMAND usph_physics_tests "--test-case=sand: column collapse a = 2 with rigid regions")
add_test(NAME physics_sand_rigid_regions COMMAND usph_physics_tests "--test-case=sand: a held block*,sand: without rigid regions*")
add_test(NAME conform_sand_pressure COMMAND usph conform $<TARGET_FILE:sand> --set cohesion=100
  --field density=1600 --field pressure=500)
add_test(NAME conform_sand_rigid_regions COMMAND usph conform $<TARGET_FILE:sand> --set cohesion=100 --set rigid_regions=1)

# Surface meshes and viewer formats (usph surface, usph export; engine/surface, OpenVDB):
# their own binary, outside usph_unit_tests (ThreadSanitizer): OpenVDB is not instrumented.
if(USPH_WITH_SURFACE)
  add_executable(usph_surface_tests unit/main.cpp unit/test_surface.cpp unit/test_viewer_files.cpp)
  find_package(Imath CONFIG REQUIRED)  # OpenVDB's headers, to read the points back
  target_include_directories(usph_surface_tests SYSTEM PRIVATE ${OPENVDB_INCLUDE_DIR})
  target_link_libraries(usph_surface_tests PRIVATE usph_surface doctest::doctest ${OPENVDB_LIBRARY} Imath::Imath)
  add_test(NAME surface_unit COMMAND usph_surface_tests)
  add_test(NAME cli_surface COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/test_surface.sh $<TARGET_FILE:usph>
    ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/surface_work)
else()
  # Built without them (the checked builds): the commands and the scene key are refused, named.
  add_test(NAME cli_without_surface COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/test_without_surface.sh
    $<TARGET_FILE:usph> ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/without_surface_work)
endif()
# Sharp density contrasts (plugins/fluid, density_formulation "number"): layering, a 1:10 jump
# at rest, Rayleigh-Taylor (He, Chen & Zhang 1999).
target_sources(usph_physics_tests PRIVATE physics/test_densities.cpp)
add_test(NAME physics_density_jump COMMAND usph_physics_tests "--test-case=density contrast: a 1:10 jump*")
add_test(NAME physics_layering COMMAND usph_physics_tests "--test-case=density contrast: three fluids*")
add_test(NAME physics_rayleigh_taylor COMMAND usph_physics_tests "--test-case=rayleigh taylor: bubble and spike*")
# The paper's dress (Figure 8, scenes/dress_ci.json): cloth on an animated dancer carrying control
# particles that steer paint, emitted over the dress's surface (plugins/emitter, shape "surface").
target_sources(usph_physics_tests PRIVATE physics/test_dress.cpp)
add_test(NAME scene_dress COMMAND usph_physics_tests "--test-case=dress: the dress follows*")
add_test(NAME physics_emitter_surface COMMAND usph_physics_tests "--test-case=dress emitter:*,dress cloth:*")

# The physics tests run one TBB thread each (tests/physics/main.cpp): CTest runs two at a time,
# so two threads each would contend for the two cores. The two that compare thread counts keep
# their own. Deferred to the end of this file, so it sees every physics test added above.
function(usph_physics_tests_one_thread)
  get_property(names DIRECTORY PROPERTY TESTS)
  foreach(name ${names})
    if(name MATCHES "^(physics|scene)_" AND NOT name MATCHES "^physics_(heat|implicit_diffusion)$")
      set_property(TEST ${name} APPEND PROPERTY ENVIRONMENT USPH_TEST_THREADS=1)
    endif()
  endforeach()
endfunction()
cmake_language(DEFER CALL usph_physics_tests_one_thread)

# Every test above that runs doctest cases by filter selects at least one (doctest passes on none).
find_program(USPH_PYTHON3 python3)
if(USPH_PYTHON3)
  add_test(NAME test_filters COMMAND ${USPH_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/check_filters.py ${CMAKE_CTEST_COMMAND} ${CMAKE_BINARY_DIR})
else()
  message(STATUS "python3 not found: the test_filters check is not registered")
endif()
