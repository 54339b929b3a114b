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
  const std::string message = test::first_step_error(file);
  CHECK(message.find("pass 'fail' of behavior 'thrower'") != std::string::npos);
  CHECK(message.find("deliberate failure") != std::string::npos);
  CHECK(message.find("usph_thrower.so") != std::string::npos);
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
    const std::string message = test::first_step_error(file, debug);
    CAPTURE(message);
    CHECK(message.find("step 0 at t = 0 s") != std::string::npos);
    CHECK(message.find("particle 0 of set 'a'") != std::string::npos);
    CHECK(message.find("bad (nan_source) at weight 1") != std::string::npos);
    CHECK((message.find("pass 'poison' of behavior 'nan_source'") != std::string::npos) == debug);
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

// ---- declared order (`after`), previous values and iterations, on handmade declarations -------

namespace {

uint32_t no_op(const usph_pass_context*, const usph_batch*, usph_message*) { return USPH_OK; }

// Behavior types built by hand, as the registry would store them, over the standard fields
// and a float field "heat".
struct Handmade {
  std::vector<std::unique_ptr<engine::BehaviorType>> types;
  engine::ParticleStore store;

  Handmade() {
    for (const auto& f : engine::standard_fields()) store.add_field(f);
    engine::FieldInfo heat;
    heat.name = "heat";
    store.add_field(heat);
  }
  engine::BehaviorType& type(const std::string& id) {
    for (auto& t : types)
      if (t->id == id) return *t;
    types.push_back(std::make_unique<engine::BehaviorType>());
    types.back()->id = id;
    return *types.back();
  }
  // "behavior.pass" with its accesses ("w:velocity", "r:heat", "n:position", "p:velocity").
  engine::PassDecl& pass(const std::string& name, usph_stage stage, std::vector<std::string> accesses,
                         std::vector<std::string> after = {}) {
    const std::size_t dot = name.find('.');
    engine::PassDecl p;
    p.name = name.substr(dot + 1);
    p.stage = stage;
    p.kind = USPH_PASS_NEIGHBOR;
    p.run = no_op;
    p.after = std::move(after);
    for (const std::string& a : accesses) {
      const char mode = a[0];
      p.accesses.push_back({a.substr(2), mode == 'w'   ? USPH_WRITE
                                         : mode == 'r' ? USPH_READ
                                         : mode == 'n' ? USPH_READ_NEIGHBORS
                                                       : USPH_READ_PREVIOUS_WRITE});
    }
    auto& passes = type(name.substr(0, dot)).passes;
    passes.push_back(std::move(p));
    return passes.back();
  }
  engine::PassGraph build() const {
    std::vector<const engine::BehaviorType*> active;
    for (const auto& t : types) active.push_back(t.get());
    return engine::PassGraph::build(active, store);
  }
};

std::vector<std::string> order(const engine::PassGraph& g) {
  std::vector<std::string> names;
  for (std::size_t k = 0; k < g.groups().size(); ++k)
    for (const auto& n : group_names(g, k)) names.push_back(n);
  return names;
}

bool has_declared_edge(const engine::PassGraph& g, const std::string& from, const std::string& to) {
  for (const auto& e : g.edges())
    if (e.declared && name_of(g, e.from) == from && name_of(g, e.to) == to) return true;
  return false;
}

std::string refusal(const Handmade& h) {
  try {
    h.build();
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST_CASE("after: two writers of a field run in scene order unless one declares it runs after the other") {
  Handmade h;
  h.pass("a.push", USPH_STAGE_UPDATE, {"w:velocity"});
  h.pass("b.pull", USPH_STAGE_UPDATE, {"w:velocity"});
  CHECK(order(h.build()) == std::vector<std::string>{"a.push", "b.pull"});
  h.types[0]->passes[0].after = {"b"};
  const auto g = h.build();
  CHECK(order(g) == std::vector<std::string>{"b.pull", "a.push"});
  CHECK(has_declared_edge(g, "b.pull", "a.push"));
  CHECK(has_edge(g, "b.pull", "a.push", "velocity", false));  // the writers' order, as it runs
  CHECK(g.text().find("b.pull -> a.push  [declared after]") != std::string::npos);
  CHECK(g.dot().find("style=dashed") != std::string::npos);
  // A pass name narrows the target; behaviors and passes not in the scene are ignored.
  h.types[0]->passes[0].after = {"b.pull", "absent", "b.absent"};
  CHECK(order(h.build()) == std::vector<std::string>{"b.pull", "a.push"});
}

TEST_CASE("after: an order declared against a pass of another stage adds nothing") {
  Handmade h;
  h.pass("a.push", USPH_STAGE_FORCE, {"w:heat"}, {"b"});
  h.pass("b.pull", USPH_STAGE_STATE, {"r:heat"});
  const auto g = h.build();
  CHECK(order(g) == std::vector<std::string>{"b.pull", "a.push"});
  for (const auto& e : g.edges()) CHECK_FALSE(e.declared);
}

TEST_CASE("after: the order that pushes a later writer ahead moves what depends on it too") {
  Handmade h;
  h.pass("a.push", USPH_STAGE_UPDATE, {"w:velocity"}, {"c"});
  h.pass("b.look", USPH_STAGE_UPDATE, {"n:velocity", "w:heat"});
  h.pass("c.pull", USPH_STAGE_UPDATE, {"w:velocity"});
  // c before a (declared); b reads the velocity both write, so after both.
  CHECK(order(h.build()) == std::vector<std::string>{"c.pull", "a.push", "b.look"});
}

TEST_CASE("after: contradictory declarations are refused, naming both passes") {
  Handmade h;
  h.pass("a.push", USPH_STAGE_UPDATE, {"w:velocity"}, {"b"});
  h.pass("b.pull", USPH_STAGE_UPDATE, {"w:velocity"}, {"a.push"});
  const std::string message = refusal(h);
  CAPTURE(message);
  CHECK(message.find("the order of the UPDATE passes contradicts itself") != std::string::npos);
  CHECK(message.find("'a.push' runs after 'b.pull' (it declares after 'b')") != std::string::npos);
  CHECK(message.find("'b.pull' runs after 'a.push' (it declares after 'a.push')") != std::string::npos);
}

TEST_CASE("after: a declaration against the order the fields imply is refused, naming both passes") {
  Handmade h;
  h.pass("a.make", USPH_STAGE_STATE, {"w:heat"}, {"b"});
  h.pass("b.use", USPH_STAGE_STATE, {"r:heat"});
  const std::string message = refusal(h);
  CAPTURE(message);
  CHECK(message.find("'a.make' runs after 'b.use' (it declares after 'b')") != std::string::npos);
  CHECK(message.find("'b.use' runs after 'a.make' (it reads 'heat', which 'a.make' writes)") != std::string::npos);
}

TEST_CASE("previous values: no barrier against the pass's own writes, one after earlier writers and before readers") {
  Handmade h;
  h.pass("a.push", USPH_STAGE_UPDATE, {"w:velocity"});
  h.pass("x.filter", USPH_STAGE_UPDATE, {"n:position", "p:velocity"});
  h.pass("b.look", USPH_STAGE_UPDATE, {"n:velocity", "w:heat"});
  const auto g = h.build();
  INFO(g.text());
  REQUIRE(g.groups().size() == 3);
  CHECK(group_names(g, 1) == std::vector<std::string>{"x.filter"});
  const int velocity = h.store.find("velocity");
  CHECK(g.groups()[1].previous_fields == std::vector<int>{velocity});
  CHECK(g.groups()[0].previous_fields.empty());
  CHECK(g.previous_fields() == std::vector<int>{velocity});
  CHECK(has_edge(g, "a.push", "x.filter", "velocity", false));  // writers, in order
  CHECK(has_edge(g, "x.filter", "b.look", "velocity", true));   // a writer for the others
  CHECK(g.text().find("previous velocity") != std::string::npos);
  // Alone, the filter fuses with a pass that does not touch the field.
  Handmade alone;
  alone.pass("x.filter", USPH_STAGE_UPDATE, {"n:position", "p:velocity"});
  alone.pass("c.heat", USPH_STAGE_UPDATE, {"w:heat"});
  CHECK(alone.build().groups().size() == 1);
}

TEST_CASE("iterations: their passes run as groups of their own, in the iteration's order, after what they read") {
  Handmade h;
  h.pass("s.start", USPH_STAGE_STATE, {"w:heat"});
  h.pass("t.after", USPH_STAGE_STATE, {"n:mass"});
  h.pass("s.relax", USPH_STAGE_STATE, {"r:heat", "p:mass"});
  h.pass("s.check", USPH_STAGE_STATE, {"n:mass", "w:volume"});
  engine::IterationDecl it;
  it.name = "solve";
  it.passes = {"relax", "check"};
  h.type("s").iterations.push_back(it);
  const auto g = h.build();
  INFO(g.text());
  REQUIRE(g.iterations().size() == 1);
  const auto& iteration = g.iterations()[0];
  CHECK(order(g) == std::vector<std::string>{"s.start", "s.relax", "s.check", "t.after"});
  // relax writes mass, which check reads from neighbors: a barrier inside the iteration.
  CHECK(iteration.end_group - iteration.first_group == 2);
  for (std::size_t k = 0; k < g.groups().size(); ++k)
    CHECK((g.groups()[k].iteration == 0) == (k >= iteration.first_group && k < iteration.end_group));
  CHECK(g.text().find("s.solve: relax, check in groups 1..2, 1 to 100 rounds") != std::string::npos);
  CHECK(g.text().find("iteration s.solve") != std::string::npos);
  CHECK(g.dot().find("next round (s.solve)") != std::string::npos);
}

TEST_CASE("iterations: a pass that both feeds the iteration and reads from it is refused") {
  Handmade h;
  h.pass("s.relax", USPH_STAGE_STATE, {"w:heat"});
  h.pass("t.between", USPH_STAGE_STATE, {"r:heat", "w:mass"});
  h.pass("s.check", USPH_STAGE_STATE, {"r:mass", "w:volume"});
  engine::IterationDecl it;
  it.name = "solve";
  it.passes = {"relax", "check"};
  h.type("s").iterations.push_back(it);
  const std::string message = refusal(h);
  CAPTURE(message);
  CHECK(message.find("'t.between' runs after 's.relax' (it reads 'heat', which 's.relax' writes)") != std::string::npos);
  CHECK(message.find("'s.check' runs after 't.between' (it reads 'mass', which 't.between' writes)") != std::string::npos);
}
