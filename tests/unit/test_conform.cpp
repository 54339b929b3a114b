// The conformance kit: every faulty plugin fails exactly the check for its fault, every check
// is failed by some faulty plugin, and the in-tree plugins and the guide's examples pass.
#include "blocks.hpp"
#include "conform.hpp"
#include "support.hpp"

#include <doctest/doctest.h>

#include <algorithm>
#include <array>
#include <bit>
#include <map>
#include <memory>
#include <set>
#include <string>

using namespace usph;
using engine::conform::Status;

namespace {

const std::filesystem::path conform_plugin_dir = USPH_TEST_CONFORM_PLUGIN_DIR;

std::filesystem::path library(const std::filesystem::path& folder, const std::string& name) {
  const auto file = folder / ("usph_" + name + ".so");
  REQUIRE(std::filesystem::exists(file));
  return file;
}

engine::conform::Report conform(const std::filesystem::path& file) {
  return engine::conform::check_plugin(file);
}

std::set<std::string> failed_checks(const engine::conform::Report& report) {
  std::set<std::string> failed;
  for (const auto& r : report.results)
    if (r.status == Status::fail) failed.insert(r.check);
  return failed;
}

const engine::conform::CheckResult& result_of(const engine::conform::Report& report, const std::string& check) {
  const auto it = std::find_if(report.results.begin(), report.results.end(),
                               [&](const engine::conform::CheckResult& r) { return r.check == check; });
  REQUIRE(it != report.results.end());
  return *it;
}

struct Fault {
  std::filesystem::path folder;
  std::string plugin;  // file usph_<plugin>.so
  std::string check;   // the one check it must fail
  std::string detail;  // text the failure's detail must hold: the behavior, pass and what is wrong
};

const std::vector<Fault>& faults() {
  static const std::vector<Fault> list = {
      {conform_plugin_dir, "faulty_writes_undeclared_field", "passes.declared_writes",
       "writes_undeclared_field.drag on lattice_2d"},
      {conform_plugin_dir, "faulty_keeps_hidden_state", "passes.hidden_state", "keeps_hidden_state.velocity_change on"},
      {conform_plugin_dir, "faulty_nondeterministic", "determinism.repeat", "nondeterministic.kick on lattice_2d"},
      {conform_plugin_dir, "faulty_depends_on_batches", "determinism.threads", "depends_on_batches.relax on lattice_2d"},
      {conform_plugin_dir, "faulty_produces_nan", "passes.finite", "produces_nan.smooth on isolated_2d"},
      {conform_plugin_dir, "faulty_throws", "robustness.errors_reported",
       "pass 'smooth' of behavior 'throws' (plugin 'throws' 1.0.0) failed on isolated_2d"},
      {conform_plugin_dir, "faulty_breaks_momentum", "symmetry.momentum", "breaks_momentum.crowding on random_cloud_2d"},
      {conform_plugin_dir, "faulty_default_out_of_range", "declarations.defaults_in_range",
       "property 'friction': default 2 is outside its range [0, 1]"},
      {conform_plugin_dir, "faulty_ignores_weight", "weights.zero_has_no_effect", "ignores_weight.blow on lattice_2d"},
      {conform_plugin_dir, "faulty_not_weight_linear", "weights.linear", "not_weight_linear.apply on lattice_2d"},
      {conform_plugin_dir, "faulty_bad_version", "loading.version", "behavior 'bad_version' has version '1.0'"},
      {conform_plugin_dir, "faulty_undocumented", "declarations.units_docs",
       "missing doc of property 'acceleration', doc of pass 'apply'"},
      {conform_plugin_dir, "faulty_reads_unproduced_field", "declarations.fields_produced",
       "pass 'buoyancy' of behavior 'reads_unproduced_field' reads field 'density'"},
      {conform_plugin_dir, "faulty_misused_standard_name", "declarations.standard_names",
       "property 'viscosity' is declared scalar in 'Pa s'; the shared name means scalar in 'm^2/s'"},
      {conform_plugin_dir, "faulty_cell_path_disagrees", "passes.cell_batches_agree",
       "cell_path_disagrees.crowding on lattice_2d (weight 0 on every third particle"},
      {conform_plugin_dir, "faulty_caches_indices", "state.follows_resort",
       "caches_indices on lattice_2d: after the second step 'spread[0]' of particle id"},
      {conform_plugin_dir, "faulty_keeps_state_outside_fields", "state.survives_resume",
       "keeps_state_outside_fields on lattice_2d: after the second step 'displacement[0]' of particle id"},
      {conform_plugin_dir, "faulty_reuses_ids", "lifecycle.unique_ids",
       "reuses_ids.layer: after step 2, particle"},
      {conform_plugin_dir, "faulty_scatters", "passes.writes_own_batch",
       "scatters.mark on lattice_2d (weight 1, 1 thread, batches of at most 24): its batch of particles [0, "},
      {conform_plugin_dir, "faulty_bound_throws", "passes.finite",
       "bound_throws.time_step_bound on lattice_2d (weight 1, 2 threads, batches of at most 64) returned nan (an SDK bound returns NaN when it throws"},
      {conform_plugin_dir, "faulty_place_throws", "passes.finite",
       "place_throws.confines on lattice_2d gave (nan, nan, nan), (nan, nan, nan) (an SDK place is NaN when it throws)"},
      // The loader's refusals (tests/bad_plugins) are reported as their checks.
      {test::bad_plugin_dir, "bad_no_entry", "loading.entry_point", "no exported 'usph_plugin_entry'"},
      {test::bad_plugin_dir, "bad_null_entry", "loading.abi", "returned no plugin"},
      {test::bad_plugin_dir, "bad_abi_major", "loading.abi", "ABI major version 2 (plugin) differs"},
      {test::bad_plugin_dir, "bad_abi_minor", "loading.abi", "newer than this engine"},
      {test::bad_plugin_dir, "bad_duplicate_property", "loading.identifiers", "duplicate property name 'viscosity'"},
      {test::bad_plugin_dir, "bad_duplicate_behavior", "loading.identifiers", "duplicate behavior id 'twin'"},
      {test::bad_plugin_dir, "bad_field_type", "declarations.types", "unknown type 42"},
      {test::bad_plugin_dir, "bad_pass_kind", "declarations.types", "unknown pass kind 9"},
      {test::bad_plugin_dir, "bad_unknown_access", "declarations.types", "unknown access mode 0"},
      {test::bad_plugin_dir, "bad_cluster_field_type", "declarations.types", "cluster field 'body' is a float field"},
      {test::bad_plugin_dir, "bad_time_step_field", "declarations.types", "time-step field 'density' is not a standard field"},
      {test::bad_plugin_dir, "bad_default_range", "declarations.defaults_in_range", "default 5 is outside its range"},
      {test::bad_plugin_dir, "bad_struct_size", "loading.abi", "pass struct_size 64 is smaller than the 72 bytes"},
  };
  return list;
}

}  // namespace

TEST_CASE("every faulty plugin fails exactly the check for its fault, naming where") {
  for (const Fault& fault : faults()) {
    CAPTURE(fault.plugin);
    const auto report = conform(library(fault.folder, fault.plugin));
    CHECK_FALSE(report.passed());
    CHECK(failed_checks(report) == std::set<std::string>{fault.check});
    const auto& failure = result_of(report, fault.check);
    CAPTURE(failure.detail);
    CHECK(failure.detail.find(fault.detail) != std::string::npos);
  }
}

TEST_CASE("every check is the one some faulty plugin fails") {
  std::set<std::string> caught;
  for (const Fault& fault : faults()) caught.insert(fault.check);
  // A crash kills the process it happens in: usph conform isolates the checks in a child
  // process, tested from the command line with faulty_crashes (tests/cli/test_conform_cli.sh).
  caught.insert("robustness.no_crash");
  // So do a hang and a runaway allocation: faulty_hangs and faulty_allocates_without_bound
  // (tests/cli/test_robustness.sh).
  caught.insert("robustness.terminates");
  caught.insert("robustness.memory");
  for (const auto& check : engine::conform::checks()) {
    CAPTURE(check.name);
    CHECK(caught.count(check.name) == 1);
  }
}

TEST_CASE("the in-tree plugins and the guide's examples pass every check") {
  const std::vector<std::pair<std::filesystem::path, std::string>> good = {
      {test::plugin_dir, "gravity"},         {test::plugin_dir, "fluid"},           {test::plugin_dir, "boundary"},
      {test::test_plugin_dir, "cohesion"},   {test::test_plugin_dir, "hold_centre"}, {test::test_plugin_dir, "template_drag"},
      {test::test_plugin_dir, "number_density"}, {test::test_plugin_dir, "reference_strain"}, {test::plugin_dir, "emitter"},
      {test::test_plugin_dir, "rest_position"}, {test::test_plugin_dir, "rigid_cluster"}};
  for (const auto& [folder, name] : good) {
    CAPTURE(name);
    const auto report = conform(library(folder, name));
    for (const auto& r : report.results) {
      CAPTURE(r.check);
      CAPTURE(r.detail);
      CHECK(r.status != Status::fail);
    }
    CHECK(report.passed());
  }
}

TEST_CASE("the guide's examples exercise the checks their flags ask for") {
  // Neither check may pass vacuously: each example has something to judge.
  const auto cohesion = conform(library(test::test_plugin_dir, "cohesion"));
  CHECK(result_of(cohesion, "symmetry.momentum").status == Status::pass);
  CHECK(result_of(cohesion, "weights.linear").status == Status::pass);
  const auto drag = conform(library(test::test_plugin_dir, "template_drag"));
  CHECK(result_of(drag, "weights.linear").status == Status::pass);
  CHECK(result_of(drag, "declarations.standard_names").status == Status::pass);
  const auto fluid = conform(library(test::plugin_dir, "fluid"));
  CHECK(result_of(fluid, "symmetry.momentum").status == Status::pass);
  // The cell-batch passes are run both ways, and only those.
  CHECK(result_of(fluid, "passes.cell_batches_agree").status == Status::pass);
  CHECK(result_of(conform(library(test::plugin_dir, "boundary")), "passes.cell_batches_agree").status == Status::pass);
  CHECK(result_of(conform(library(test::test_plugin_dir, "number_density")), "passes.cell_batches_agree").status == Status::pass);
  CHECK(result_of(drag, "passes.cell_batches_agree").status == Status::skip);
  // The per-particle state checks judge behaviors with state fields, and only those.
  const auto strain = conform(library(test::test_plugin_dir, "reference_strain"));
  CHECK(result_of(strain, "state.follows_resort").status == Status::pass);
  CHECK(result_of(strain, "state.survives_resume").status == Status::pass);
  CHECK(result_of(drag, "state.follows_resort").status == Status::skip);
  // The emitter's ids are judged on particles it really created.
  CHECK(result_of(conform(library(test::plugin_dir, "emitter")), "lifecycle.unique_ids").status == Status::pass);
}

TEST_CASE("thrower: its error is reported with plugin, behavior and pass, and every other check still runs") {
  const auto report = conform(library(test::test_plugin_dir, "thrower"));
  CHECK(failed_checks(report) == std::set<std::string>{"robustness.errors_reported"});
  const std::string detail = result_of(report, "robustness.errors_reported").detail;
  CHECK(detail.find("pass 'fail' of behavior 'thrower' (plugin 'thrower' 1.0.0)") != std::string::npos);
  CHECK(detail.find("deliberate failure") != std::string::npos);
  CHECK(result_of(report, "determinism.threads").status == Status::pass);
}

TEST_CASE("probe, the engine tests' instrument, passes every check") {
  const auto report = conform(library(test::test_plugin_dir, "probe"));
  CHECK(failed_checks(report).empty());
}

TEST_CASE("a refused plugin: the checks the loader got past pass, the rest are skipped with the reason") {
  const auto report = conform(library(conform_plugin_dir, "faulty_default_out_of_range"));
  CHECK(result_of(report, "loading.entry_point").status == Status::pass);
  CHECK(result_of(report, "loading.abi").status == Status::pass);
  CHECK(result_of(report, "passes.finite").status == Status::skip);
  CHECK(result_of(report, "passes.finite").detail.find("refused at load (declarations.defaults_in_range)") != std::string::npos);
  CHECK(report.results.size() == engine::conform::checks().size());
}

TEST_CASE("a missing file fails loading.entry_point") {
  const auto report = conform(test::bad_plugin_dir / "usph_does_not_exist.so");
  CHECK(failed_checks(report) == std::set<std::string>{"loading.entry_point"});
  CHECK(result_of(report, "loading.entry_point").detail.find("cannot load library") != std::string::npos);
}

TEST_CASE("the report: one line per check and a summary; JSON with the same results") {
  const auto report = conform(library(test::plugin_dir, "gravity"));
  const std::string text = report.text();
  CHECK(std::count(text.begin(), text.end(), '\n') == int(report.results.size()) + 2);
  CHECK(text.find("PASS  passes.finite") != std::string::npos);
  const auto line = text.find("SKIP  symmetry.momentum ");
  REQUIRE(line != std::string::npos);
  CHECK(text.find("gravity: no pass declares USPH_PASS_ANTISYMMETRIC\n", line) != std::string::npos);
  const auto json = report.json();
  CHECK(json["passed"] == true);
  CHECK(json["checks"].size() == report.results.size());
  CHECK(json["checks"][0]["check"] == "loading.entry_point");
  CHECK(json["counts"]["fail"] == 0);
}

TEST_CASE("--behavior picks one behavior; an unknown one is an error naming the choices") {
  engine::conform::Options options;
  options.behavior = "gravity";
  const auto report = engine::conform::check_plugin(library(test::plugin_dir, "gravity"), options);
  CHECK(report.passed());
  options.behavior = "gravty";
  CHECK_THROWS_WITH(engine::conform::check_plugin(library(test::plugin_dir, "gravity"), options),
                    doctest::Contains("has no behavior 'gravty'; it has: gravity"));
}

namespace {

// The bench the kit runs a behavior on, for one standard block.
struct BenchOf {
  engine::Registry registry;
  std::unique_ptr<engine::conform::Bench> bench;
  BenchOf(const std::filesystem::path& file, const std::string& block_name) {
    REQUIRE(registry.load_file(file));
    const engine::BehaviorType& type = *registry.behaviors().front();
    for (const auto& block : engine::conform::standard_blocks())
      if (block.name == block_name)
        bench = std::make_unique<engine::conform::Bench>(type, type.fields, engine::conform::default_scene(type, registry), block);
    REQUIRE(bench != nullptr);
  }
  float value(const engine::conform::Trace& trace, int state, const char* field, int component, uint32_t i) const {
    return std::bit_cast<float>(trace.states[state][bench->column(field, component)][i]);
  }
};

}  // namespace

TEST_CASE("the standard blocks: lattice, random cloud, isolated, single and empty, in 2D and 3D") {
  std::vector<std::string> names;
  for (const auto& block : engine::conform::standard_blocks()) {
    names.push_back(block.name + ":" + std::to_string(block.positions.size()));
    for (const auto& x : block.positions)
      if (block.dimension == 2) CHECK(x[2] == 0.0f);
  }
  CHECK(names == std::vector<std::string>{"lattice_2d:144", "random_cloud_2d:144", "isolated_2d:9", "single_2d:1",
                                          "empty_2d:0", "lattice_3d:216", "random_cloud_3d:216", "isolated_3d:8",
                                          "single_3d:1", "empty_3d:0"});
}

TEST_CASE("the bench runs a behavior's passes in stage order, on realistic standard fields") {
  BenchOf fluid(library(test::plugin_dir, "fluid"), "lattice_2d");
  const auto& bench = *fluid.bench;
  std::vector<std::string> order;
  for (const auto* pass : bench.passes()) order.push_back(pass->name);
  CHECK(order == std::vector<std::string>{"mass", "density", "pressure_viscosity"});
  const auto trace = fluid.bench->run(engine::conform::RunSettings{});
  REQUIRE(trace.states.size() == 4);
  CHECK(trace.failures.empty());
  CHECK(trace.time_step_bound > 0);
  const uint32_t centre = [&] {  // an interior particle: a full neighborhood
    for (uint32_t i = 0; i < bench.size(); ++i)
      if (bench.id(i) == 6 * 12 + 6) return i;
    return 0u;
  }();
  CHECK(fluid.value(trace, 0, "mass", 0, centre) == doctest::Approx(0.1));  // 1000 kg/m^3 * (0.01 m)^2
  CHECK(std::abs(fluid.value(trace, 0, "velocity", 0, centre)) <= 0.1f);
  // density read by pressure_viscosity was produced by the density pass before it ran
  CHECK(fluid.value(trace, 2, "density", 0, centre) == doctest::Approx(1000).epsilon(0.05));
  CHECK(fluid.value(trace, 1, "density", 0, centre) == 0.0f);
}

TEST_CASE("a cell-batch run hands the pass whole cells with the particle itself among its candidates") {
  BenchOf density(library(test::test_plugin_dir, "number_density"), "isolated_2d");
  engine::conform::RunSettings cells;
  cells.cells = true;
  cells.holes = true;
  const auto with_cells = density.bench->run(cells);
  cells.cells = false;
  const auto with_lists = density.bench->run(cells);
  CHECK(with_cells.failures.empty());
  // Alone within the radius, a particle's number density is W(0) on either path; weight 0: untouched.
  for (uint32_t i = 0; i < density.bench->size(); ++i) {
    CAPTURE(density.bench->id(i));
    const float value = density.value(with_cells, 1, "number_density", 0, i);
    CHECK(value == doctest::Approx(density.value(with_lists, 1, "number_density", 0, i)));
    CHECK((value == 0.0f) == density.bench->has_zero_weight(i, cells));
  }
}

TEST_CASE("a cluster pass runs once per cluster of the kit's clusters: hold_centre stops every body's centre") {
  BenchOf hold(library(test::test_plugin_dir, "hold_centre"), "random_cloud_3d");
  const auto& bench = *hold.bench;
  const auto trace = hold.bench->run(engine::conform::RunSettings{});
  const int body = bench.column("body");
  std::map<int32_t, std::array<double, 4>> momentum;  // per body: m v, and m
  int loose = 0;
  for (uint32_t i = 0; i < bench.size(); ++i) {
    const int32_t b = static_cast<int32_t>(trace.states[1][body][i]);
    if (b < 0) {
      ++loose;
      CHECK(hold.value(trace, 1, "velocity", 0, i) == hold.value(trace, 0, "velocity", 0, i));
      continue;
    }
    const double m = hold.value(trace, 1, "mass", 0, i);
    for (int c = 0; c < 3; ++c) momentum[b][c] += m * hold.value(trace, 1, "velocity", c, i);
    momentum[b][3] += m;
  }
  CHECK(loose > 0);
  CHECK(momentum.size() == 4);
  for (const auto& [id, p] : momentum)
    for (int c = 0; c < 3; ++c) CHECK(std::abs(p[c] / p[3]) < 1e-6);
}

TEST_CASE("--with: a behavior that reads another plugin's field is checked with that plugin's passes") {
  const auto compression = library(test::test_plugin_dir, "compression");
  engine::conform::Options alone;
  alone.plugin_path = {test::plugin_dir};
  const auto refused = engine::conform::check_plugin(compression, alone);
  CHECK(failed_checks(refused) == std::set<std::string>{"declarations.fields_produced"});
  // Every in-tree behavior declaring 'density' is named (fluid; elastic and cloth, which read the fluid's).
  CHECK(result_of(refused, "declarations.fields_produced").detail.find(
            "reads field 'density', which neither the engine nor any behavior of the scene declares; load the plugins "
            "that declare what it reads ('density' is declared on the plugin path by: ") != std::string::npos);
  CHECK(result_of(refused, "declarations.fields_produced").detail.find("--with fluid") != std::string::npos);
  for (const std::string with : {std::string("fluid"), library(test::plugin_dir, "fluid").string()}) {
    CAPTURE(with);
    engine::conform::Options options = alone;
    options.with = {with};
    const auto report = engine::conform::check_plugin(compression, options);
    for (const auto& r : report.results) {
      CAPTURE(r.detail);
      CHECK(r.status != Status::fail);
      CHECK((r.behavior.empty() || r.behavior == "compression"));  // the dependency is run, not judged
    }
    CHECK(result_of(report, "declarations.fields_produced").detail.find("fluid.density -> measure") != std::string::npos);
  }
  engine::conform::Options unknown = alone;
  unknown.with = {"no_such_behavior"};
  CHECK_THROWS_WITH_AS(engine::conform::check_plugin(compression, unknown),
                       doctest::Contains("--with no_such_behavior: no behavior 'no_such_behavior' on the plugin path"),
                       std::invalid_argument);
}

TEST_CASE("--with: a field declared with another unit by the dependency is refused, naming both plugins") {
  engine::conform::Options options;
  options.with = {library(test::plugin_dir, "fluid").string()};
  const std::string expected = "field 'density' is declared as float in 'g/cm^3' by behavior 'grams_density' (plugin 'grams_density', " +
                               library(test::test_plugin_dir, "grams_density").string() +
                               ") and as float in 'kg/m^3' by behavior 'fluid' (plugin 'fluid', " +
                               library(test::plugin_dir, "fluid").string() + ")";
  CHECK_THROWS_WITH_AS(engine::conform::check_plugin(library(test::test_plugin_dir, "grams_density"), options),
                       doctest::Contains(expected.c_str()), std::invalid_argument);
}

TEST_CASE("--field: every particle starts with the value, and the dependency's passes run before the checked one") {
  engine::Registry registry;
  REQUIRE(registry.load_file(library(test::test_plugin_dir, "compression")));
  REQUIRE(registry.load_file(library(test::plugin_dir, "fluid")));
  const engine::BehaviorType& type = *registry.find("compression");
  const engine::BehaviorType* fluid = registry.find("fluid");
  std::vector<engine::FieldInfo> fields = type.fields;
  fields.insert(fields.end(), fluid->fields.begin(), fluid->fields.end());
  const auto block = engine::conform::standard_blocks().front();
  engine::conform::Bench bench(type, fields, engine::conform::default_scene(type, registry, nlohmann::json::object(), {fluid}),
                               block, {fluid}, nlohmann::json{{"velocity", {0.25, 0, 0}}, {"compression", 7}});
  const auto trace = bench.run(engine::conform::RunSettings{});
  int measure = -1;
  for (int k = 0; k < static_cast<int>(bench.passes().size()); ++k)
    if (bench.under_test(k)) measure = k;
  REQUIRE(measure > 0);
  CHECK(bench.type_of(measure - 1).id == "fluid");
  CHECK(bench.passes()[measure - 1]->name == "density");
  const auto at = [&](int state, const char* field, int component, uint32_t i) {
    return std::bit_cast<float>(trace.states[state][bench.column(field, component)][i]);
  };
  for (uint32_t i = 0; i < bench.size(); ++i) {
    CHECK(at(0, "velocity", 0, i) == 0.25f);
    CHECK(at(0, "velocity", 1, i) == 0.0f);
    CHECK(at(0, "compression", 0, i) == 7.0f);
    CHECK(at(measure + 1, "compression", 0, i) == at(measure, "density", 0, i) / 1000.0f - 1.0f);
    CHECK(at(0, "density", 0, i) == 0.0f);  // its initial value, until fluid's density pass ...
    CHECK(at(measure, "density", 0, i) > 500.0f);  // ... sums the neighbors' masses
  }
}
