// The scheduler: passes ordered by stage and declared fields, fused where no neighbor read
// depends on a pass of the same group, and rebuilt only for active behaviors.
#include "support.hpp"

#include <doctest/doctest.h>
#include <tbb/global_control.h>

#include <algorithm>

using namespace usph;

namespace {

std::string name_of(const engine::PassGraph& g, int node) {
  return g.nodes()[node].type->id + "." + g.nodes()[node].pass->name;
}

std::vector<std::string> group_names(const engine::PassGraph& g, std::size_t group) {
  std::vector<std::string> names;
  for (int n : g.groups()[group].nodes) names.push_back(name_of(g, n));
  return names;
}

bool has_edge(const engine::PassGraph& g, const std::string& from, const std::string& to, const std::string& field,
              bool barrier) {
  for (const auto& e : g.edges())
    if (name_of(g, e.from) == from && name_of(g, e.to) == to && e.field == field && e.barrier == barrier) return true;
  return false;
}

}  // namespace

TEST_CASE("dam break graph: volumes and masses fused, then density, then fused forces") {
  auto loaded = test::load_scene(test::scene_dir / "dam_break.json");
  engine::Simulation sim(loaded.scene);
  const auto& g = sim.graph();
  INFO(g.text());
  REQUIRE(g.groups().size() == 3);
  // fluid.mass reads only its own particle's volume: it runs fused after boundary.volume.
  CHECK(group_names(g, 0) == std::vector<std::string>{"boundary.volume", "fluid.mass"});
  CHECK(group_names(g, 1) == std::vector<std::string>{"fluid.density"});
  CHECK(group_names(g, 2) == std::vector<std::string>{"gravity.apply", "fluid.pressure_viscosity"});
  CHECK(g.groups()[2].stage == USPH_STAGE_FORCE);
  // density reads the walls' volumes of neighbors: it needs the volume pass done everywhere.
  CHECK(has_edge(g, "boundary.volume", "fluid.density", "volume", true));
  CHECK(has_edge(g, "boundary.volume", "fluid.mass", "volume", false));
  CHECK(has_edge(g, "fluid.density", "fluid.pressure_viscosity", "pressure", true));
  CHECK(g.max_radius_factor() == 1.0f);
  CHECK(g.dot().find("digraph usph_passes") == 0);
}

TEST_CASE("USPH_NO_FUSING=1: every pass a group of its own, same results as fused") {
  auto run = [](bool fused) {
    if (!fused) setenv("USPH_NO_FUSING", "1", 1);
    auto loaded = test::load_scene(test::scene_dir / "dam_break.json");
    engine::Simulation sim(loaded.scene);
    unsetenv("USPH_NO_FUSING");
    for (int k = 0; k < 10; ++k) sim.step();
    const auto& p = sim.particles();
    const int pos = p.find("position");
    return std::make_pair(sim.graph().groups().size(), std::vector<float>(p.floats(pos, 0), p.floats(pos, 0) + p.size()));
  };
  const auto [fused_groups, fused_x] = run(true);
  const auto [unfused_groups, unfused_x] = run(false);
  CHECK(fused_groups == 3);
  CHECK(unfused_groups == 5);
  CHECK(fused_x == unfused_x);  // passes write only their batch's particles: order within a group does not matter
}

TEST_CASE("a behavior acts only on the particle sets it is laid on") {
  const auto file = test::write_temp("inactive.json", R"({
    "dimension": 2, "spacing": 0.05,
    "particle_sets": [ { "name": "a", "box": { "min": [0, 0], "max": [0.5, 0.5] } },
                       { "name": "b", "box": { "min": [2, 0], "max": [2.5, 0.5] } } ],
    "behaviors": [ { "type": "gravity", "particles": ["a"] },
                   { "type": "probe", "particles": ["b"], "properties": { "scale": 0 } } ] })");
  auto loaded = test::load_scene(file);
  engine::Simulation sim(loaded.scene);
  // gravity.apply, probe.record_weight, probe.cluster_mean; the cluster pass runs alone.
  CHECK(sim.graph().nodes().size() == 3);
  bool cluster_group = false;
  for (const auto& group : sim.graph().groups()) cluster_group |= group.cluster;
  CHECK(cluster_group);
  sim.step();
  const int probe = sim.particles().find("probe_value");
  REQUIRE(probe >= 0);
  const int32_t* set = sim.particles().ints(sim.particles().find("set"));
  for (uint32_t i = 0; i < sim.particles().size(); ++i)
    CHECK(sim.particles().floats(probe)[i] == (set[i] == 1 ? 1.0f : -1.0f));  // -1: never written
}

TEST_CASE("a pass that throws is reported with plugin, behavior and pass; nothing crashes") {
  const auto file = test::write_temp("thrower.json", R"({
    "dimension": 2, "spacing": 0.05,
    "particle_sets": [ { "name": "a", "box": { "min": [0, 0], "max": [0.5, 0.5] } } ],
    "behaviors": [ { "type": "thrower", "particles": ["a"] } ] })");
  auto loaded = test::load_scene(file);
  engine::Simulation sim(loaded.scene);
  try {
    sim.step();
    FAIL("the step should have failed");
  } catch (const engine::SimulationError& e) {
    const std::string message = e.what();
    CHECK(message.find("pass 'fail' of behavior 'thrower'") != std::string::npos);
    CHECK(message.find("deliberate failure") != std::string::npos);
    CHECK(message.find("usph_thrower.so") != std::string::npos);
  }
}

TEST_CASE("cluster passes get one cluster's members per batch") {
  const auto file = test::write_temp("clusters.json", R"({
    "dimension": 2, "spacing": 0.1,
    "particle_sets": [ { "name": "left", "box": { "min": [0, 0], "max": [0.4, 0.4] }, "fields": { "cluster": 0 } },
                       { "name": "right", "box": { "min": [1, 0], "max": [1.2, 0.2] }, "fields": { "cluster": 1 } },
                       { "name": "loose", "box": { "min": [3, 0], "max": [3.1, 0.1] } } ],
    "behaviors": [ { "type": "probe", "particles": ["left", "right", "loose"] } ] })");
  auto loaded = test::load_scene(file);
  engine::Simulation sim(loaded.scene);
  sim.step();
  const auto& p = sim.particles();
  const int center = p.find("cluster_center"), cluster = p.find("cluster");
  for (uint32_t i = 0; i < p.size(); ++i) {
    const int32_t c = p.ints(cluster)[i];
    if (c == 0) CHECK(p.floats(center, 0)[i] == doctest::Approx(0.2));
    if (c == 1) CHECK(p.floats(center, 0)[i] == doctest::Approx(1.1));
    if (c < 0) CHECK(p.floats(center, 0)[i] == 0.0f);  // in no cluster: untouched
  }
}

TEST_CASE("results do not depend on the thread count") {
  auto run = [](int threads) {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, std::size_t(threads));
    auto loaded = test::load_scene(test::scene_dir / "dam_break.json");
    engine::Simulation sim(loaded.scene);
    for (int k = 0; k < 30; ++k) sim.step();
    const auto& p = sim.particles();
    std::vector<float> state;
    const int pos = p.find("position"), id = p.find("id");
    std::vector<std::pair<int32_t, float>> by_id;
    for (uint32_t i = 0; i < p.size(); ++i) by_id.emplace_back(p.ints(id)[i], p.floats(pos, 0)[i] + 7 * p.floats(pos, 1)[i]);
    std::sort(by_id.begin(), by_id.end());
    for (auto& [i, v] : by_id) state.push_back(v);
    return state;
  };
  CHECK(run(1) == run(2));
}

TEST_CASE("a NaN is caught: the step, the particle and its behaviors are named; --debug names the pass") {
  const auto file = test::write_temp("nan.json", R"({
    "dimension": 2, "spacing": 0.05,
    "particle_sets": [ { "name": "a", "box": { "min": [0, 0], "max": [0.5, 0.5] } } ],
    "behaviors": [ { "type": "gravity", "particles": ["a"] }, { "name": "bad", "type": "nan_source", "particles": ["a"] } ] })");
  for (const bool debug : {false, true}) {
    auto loaded = test::load_scene(file);
    engine::Simulation sim(loaded.scene);
    sim.set_debug(debug);
    try {
      sim.step();
      FAIL("the step should have failed");
    } catch (const engine::SimulationError& e) {
      const std::string message = e.what();
      CAPTURE(message);
      CHECK(message.find("step 0 at t = 0 s") != std::string::npos);
      CHECK(message.find("particle 0 of set 'a'") != std::string::npos);
      CHECK(message.find("bad (nan_source) at weight 1") != std::string::npos);
      CHECK((message.find("pass 'poison' of behavior 'nan_source'") != std::string::npos) == debug);
    }
  }
}

TEST_CASE("a runaway velocity stops the run with the particle named") {
  const auto file = test::write_temp("runaway.json", R"({
    "dimension": 2, "spacing": 0.05, "time": { "fixed_step": 0.01 },
    "particle_sets": [ { "name": "a", "box": { "min": [0, 0], "max": [0.5, 0.5] } } ],
    "behaviors": [ { "type": "gravity", "particles": ["a"], "properties": { "acceleration": [1000, 0] } } ] })");
  auto loaded = test::load_scene(file);
  engine::Simulation sim(loaded.scene);
  std::string message;
  try {
    for (int k = 0; k < 100; ++k) sim.step();
  } catch (const engine::SimulationError& e) {
    message = e.what();
  }
  CHECK(message.find("runaway velocity") != std::string::npos);
  CHECK(message.find("more than the support radius") != std::string::npos);
}
