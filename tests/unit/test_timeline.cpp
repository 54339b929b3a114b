// Keyframed curves, tracks and blending: the timeline as a scene author writes it.
#include "support.hpp"

#include <doctest/doctest.h>
#include <fmt/format.h>
#include <usph/standard_names.h>

using namespace usph;
using engine::Curve;
using engine::Interpolation;

namespace {

Curve scalar_curve(std::vector<double> x, std::vector<double> v, Interpolation i) {
  std::vector<std::array<double, 3>> values;
  for (double y : v) values.push_back({y, 0, 0});
  return Curve(std::move(x), std::move(values), i);
}

// A 2D scene of two boxes `a` (4 particles) and `b` (4 particles) with the given behaviors.
std::string two_sets(const std::string& behaviors) {
  return R"({ "dimension": 2, "spacing": 0.1,
    "particle_sets": [ { "name": "a", "box": { "min": [0, 0], "max": [0.2, 0.2] } },
                       { "name": "b", "box": { "min": [1, 0], "max": [1.2, 0.2] } } ],
    "behaviors": [ )" + behaviors + "] }";
}

float field_of_set(const engine::Simulation& sim, const char* field, int set) {
  const auto& p = sim.particles();
  const int f = p.find(field), s = p.find("set");
  REQUIRE(f >= 0);
  for (uint32_t i = 0; i < p.size(); ++i)
    if (p.ints(s)[i] == set) return p.info(f).type == USPH_FIELD_INT ? float(p.ints(f)[i]) : p.floats(f)[i];
  FAIL("no particle in set");
  return 0;
}

}  // namespace

TEST_CASE("curves: linear, step and smooth; before the first and after the last key") {
  const Curve linear = scalar_curve({1, 3}, {0, 1}, Interpolation::linear);
  CHECK(linear.scalar_at(0) == 0);
  CHECK(linear.scalar_at(1) == 0);
  CHECK(linear.scalar_at(2) == doctest::Approx(0.5));
  CHECK(linear.scalar_at(2.5) == doctest::Approx(0.75));
  CHECK(linear.scalar_at(3) == 1);
  CHECK(linear.scalar_at(10) == 1);
  const Curve falling = scalar_curve({300, 340}, {1, 0}, Interpolation::linear);
  CHECK(falling.scalar_at(290) == 1);
  CHECK(falling.scalar_at(310) == doctest::Approx(0.75));  // 1 - 10/40
  CHECK(falling.scalar_at(350) == 0);
  const Curve step = scalar_curve({1, 3}, {0.2, 0.8}, Interpolation::step);
  CHECK(step.scalar_at(0) == doctest::Approx(0.2));
  CHECK(step.scalar_at(1) == doctest::Approx(0.2));
  CHECK(step.scalar_at(2.99) == doctest::Approx(0.2));
  CHECK(step.scalar_at(3) == doctest::Approx(0.8));
  CHECK(step.scalar_at(7) == doctest::Approx(0.8));
  const Curve smooth = scalar_curve({0, 1}, {0, 1}, Interpolation::smooth);
  CHECK(smooth.scalar_at(-1) == 0);
  CHECK(smooth.scalar_at(0.25) == doctest::Approx(0.15625));  // 3u^2 - 2u^3
  CHECK(smooth.scalar_at(0.5) == doctest::Approx(0.5));
  CHECK(smooth.scalar_at(0.75) == doctest::Approx(0.84375));
  CHECK(smooth.scalar_at(2) == 1);
  // Between keys of other values: v0 + (v1 - v0) s(u), u = (x - x0) / (x1 - x0); at x = 3,
  // u = 1/4: 2 + 4 x 0.15625.
  const Curve smooth_wide = scalar_curve({2, 6}, {2, 6}, Interpolation::smooth);
  CHECK(smooth_wide.scalar_at(3) == doctest::Approx(2.625));
  CHECK(smooth_wide.scalar_at(5) == doctest::Approx(5.375));  // u = 3/4: 2 + 4 x 0.84375
  const Curve single = scalar_curve({5}, {0.3}, Interpolation::linear);
  CHECK(single.scalar_at(-100) == doctest::Approx(0.3));
  CHECK(single.scalar_at(100) == doctest::Approx(0.3));
  const Curve three = scalar_curve({0, 1, 2}, {0, 1, 0}, Interpolation::linear);
  CHECK(three.scalar_at(1.5) == doctest::Approx(0.5));
  CHECK_FALSE(three.is_zero());
  CHECK(scalar_curve({0, 1}, {0, 0}, Interpolation::smooth).is_zero());
  CHECK_FALSE(single.is_zero());
}

TEST_CASE("tracks: weights over time, per set, and as the product of several tracks") {
  auto loaded = test::load_scene(test::write_temp("tracks.json", two_sets(R"(
    { "name": "p", "type": "probe", "tracks": [
        { "particles": ["a"], "keys": [[0, 0.2], [1, 1]] },
        { "particles": ["a", "b"], "weight": 0.5 } ] })")));
  engine::Simulation sim(loaded.scene);
  sim.prepare_at(0.5);
  CHECK(field_of_set(sim, "weight_p", 0) == doctest::Approx(0.6 * 0.5));  // both tracks select a
  CHECK(field_of_set(sim, "weight_p", 1) == doctest::Approx(0.5));        // only the second
}

TEST_CASE("tracks: region and range bounds compare exactly, as doubles, with the float positions") {
  // Set a's particles sit at x = 0.05 and 0.15 as floats; float(0.15) is just above 0.15, so a
  // region ending at 0.15 leaves them out while one ending at float(0.15) takes them in.
  const double above = static_cast<double>(0.15f);
  auto loaded = test::load_scene(test::write_temp("bounds.json", two_sets(fmt::format(R"(
    {{ "name": "short", "type": "gravity", "tracks": [ {{ "region": {{ "min": [-1, -1], "max": [0.15, 1] }} }} ] }},
    {{ "name": "exact", "type": "probe", "tracks": [ {{ "region": {{ "min": [-1, -1], "max": [{:.17g}, 1] }} }} ] }})", above))));
  engine::Simulation sim(loaded.scene);
  sim.prepare();
  const auto& p = sim.particles();
  const int x = p.find("position"), set = p.find("set"), short_weight = p.find("weight_short"), exact = p.find("weight_exact");
  int checked = 0;
  for (uint32_t i = 0; i < p.size(); ++i) {
    if (p.ints(set)[i] != 0 || p.floats(x, 0)[i] != 0.15f) continue;
    CHECK(p.floats(short_weight)[i] == 0.0f);
    CHECK(p.floats(exact)[i] == 1.0f);
    ++checked;
  }
  CHECK(checked == 2);
}

TEST_CASE("tracks: a sphere region selects the particles at most its radius from its centre, every step") {
  // Set a's particles sit at (0.05 | 0.15, 0.05 | 0.15); a disc of radius 0.1 about (0.05, 0.05)
  // holds (0.05, 0.05), (0.15, 0.05) and (0.05, 0.15) — the last two exactly on its rim, as
  // doubles of the float positions — but not (0.15, 0.15), 0.141 away.
  const double rim = static_cast<double>(0.15f) - static_cast<double>(0.05f);
  auto loaded = test::load_scene(test::write_temp("sphere_region.json", two_sets(fmt::format(R"(
    {{ "name": "flame", "type": "probe", "tracks": [ {{ "region": {{ "center": [{:.17g}, {:.17g}], "radius": {:.17g} }} }} ] }})",
                                                                                        double(0.05f), double(0.05f), rim))));
  engine::Simulation sim(loaded.scene);
  sim.prepare();
  auto& p = sim.particles();
  const int x = p.find("position"), weight = p.find("weight_flame");
  int inside = 0;
  for (uint32_t i = 0; i < p.size(); ++i) {
    const bool far_corner = p.floats(x, 0)[i] == 0.15f && p.floats(x, 1)[i] == 0.15f;
    const bool in_a = p.floats(x, 0)[i] < 0.5f;
    CHECK(p.floats(weight)[i] == (in_a && !far_corner ? 1.0f : 0.0f));
    inside += p.floats(weight)[i] == 1.0f;
  }
  CHECK(inside == 3);
  // Evaluated on current positions: the particles of b moved into the disc are selected.
  for (uint32_t i = 0; i < p.size(); ++i)
    if (p.floats(x, 0)[i] > 0.5f) p.floats(x, 0)[i] = 0.05f, p.floats(x, 1)[i] = 0.05f;
  sim.prepare();
  for (uint32_t i = 0; i < p.size(); ++i)
    if (p.floats(x, 0)[i] == 0.05f && p.floats(x, 1)[i] == 0.05f) CHECK(p.floats(weight)[i] == 1.0f);
}

TEST_CASE("tracks: keys over a particle field, a region, a field range") {
  auto loaded = test::load_scene(test::write_temp("dimension.json", two_sets(R"(
    { "name": "hot", "type": "probe", "tracks": [ { "over": "probe_scale", "keys": [[0, 0], [10, 1]] } ] },
    { "name": "left", "type": "gravity", "tracks": [ { "region": { "min": [-1, -1], "max": [0.5, 1] } } ] },
    { "name": "ranged", "type": "boundary", "tracks": [ { "where": { "field": "probe_scale", "min": 2, "max": 3 },
                                                           "may_start_empty": true } ] })")));
  engine::Simulation sim(loaded.scene);
  auto& p = sim.particles();
  const int scale = p.find("probe_scale"), set = p.find("set");
  for (uint32_t i = 0; i < p.size(); ++i) p.floats(scale)[i] = p.ints(set)[i] == 0 ? 2.5f : 7.5f;
  sim.prepare();
  CHECK(field_of_set(sim, "weight_hot", 0) == doctest::Approx(0.25));
  CHECK(field_of_set(sim, "weight_hot", 1) == doctest::Approx(0.75));
  CHECK(field_of_set(sim, "weight_left", 0) == 1.0f);
  CHECK(field_of_set(sim, "weight_left", 1) == 0.0f);
  CHECK(field_of_set(sim, "weight_ranged", 0) == 1.0f);
  CHECK(field_of_set(sim, "weight_ranged", 1) == 0.0f);
}

TEST_CASE("blending: weighted mean, max, sum, dominant; one active instance; weights below 1") {
  auto loaded = test::load_scene(test::write_temp("blend.json", two_sets(R"(
    { "name": "one", "type": "probe", "tracks": [ { "particles": ["a", "b"], "weight": 0.2 } ],
      "properties": { "scale": 1, "peak": 1, "total": 1, "mode": "first" } },
    { "name": "two", "type": "probe", "tracks": [ { "particles": ["a"], "weight": 0.6 } ],
      "properties": { "scale": 5, "peak": 4, "total": 2, "mode": "third" } })")));
  engine::Simulation sim(loaded.scene);
  sim.step();
  // Set a: both instances, weights 0.2 and 0.6; the type's weight is their sum.
  CHECK(field_of_set(sim, "probe_value", 0) == doctest::Approx(0.8));
  CHECK(field_of_set(sim, "probe_scale", 0) == doctest::Approx((0.2 * 1 + 0.6 * 5) / 0.8));
  CHECK(field_of_set(sim, "probe_peak", 0) == doctest::Approx(4));
  CHECK(field_of_set(sim, "probe_total", 0) == doctest::Approx(0.2 * 1 + 0.6 * 2));
  CHECK(field_of_set(sim, "probe_mode", 0) == 2);
  // Set b: only `one` is on it: its values exactly, at its weight 0.2 (the rest is no behavior).
  CHECK(field_of_set(sim, "probe_value", 1) == doctest::Approx(0.2));
  CHECK(field_of_set(sim, "probe_scale", 1) == doctest::Approx(1));
  CHECK(field_of_set(sim, "probe_peak", 1) == doctest::Approx(1));
  CHECK(field_of_set(sim, "probe_mode", 1) == 0);
}

TEST_CASE("blending: weights by set give one value per set, uniform when equal on every set the type is on") {
  auto loaded = test::load_scene(test::write_temp("by_set.json", two_sets(R"(
    { "name": "water", "type": "probe", "tracks": [ { "particles": ["a"], "weight": 0.5 } ],
      "properties": { "scale": 1, "peak": 1 } },
    { "name": "honey", "type": "probe", "tracks": [ { "particles": ["a"], "weight": 0.5 },
                                                    { "particles": ["b"], "weight": 0.25 } ],
      "properties": { "scale": 3, "peak": 1 } })")));
  engine::Simulation sim(loaded.scene);
  sim.step();
  const engine::Blender& blender = sim.blender();
  const auto& views = blender.property_views(0);
  const auto view = [&](const char* name) {
    for (const auto& v : views)
      if (std::string(v.name) == name) return v;
    FAIL("no property view");
    return views.front();
  };
  // scale: 2 on a (the mean), 3 on b (honey alone): one value per particle, by set.
  CHECK(view("scale").stride == 1);
  CHECK(field_of_set(sim, "probe_scale", 0) == doctest::Approx(2));
  CHECK(field_of_set(sim, "probe_scale", 1) == doctest::Approx(3));
  // peak: 1 wherever the type is on: handed over as one value, nothing per particle.
  CHECK(view("peak").stride == 0);
  CHECK(field_of_set(sim, "probe_peak", 1) == doctest::Approx(1));
}

TEST_CASE("blending: a set the type is not on does not make a property per particle") {
  auto loaded = test::load_scene(test::write_temp("off_set.json", two_sets(R"(
    { "name": "water", "type": "probe", "tracks": [ { "particles": ["a"], "weight": 0.5 } ],
      "properties": { "scale": 1 } },
    { "name": "honey", "type": "probe", "tracks": [ { "particles": ["a"], "weight": 0.5 } ],
      "properties": { "scale": 3 } })")));
  engine::Simulation sim(loaded.scene);
  sim.step();
  for (const auto& v : sim.blender().property_views(0))
    if (std::string(v.name) == "scale") {
      CHECK(v.stride == 0);  // 2 on a; b has neither instance, so its value is never used
      CHECK(static_cast<const float*>(v.data)[0] == doctest::Approx(2));
    }
  CHECK(field_of_set(sim, "probe_scale", 0) == doctest::Approx(2));
  CHECK(field_of_set(sim, "probe_value", 1) == -1.0f);  // the probe never ran on b
}

TEST_CASE("blending: a shared property name blends across behavior types") {
  auto loaded = test::load_scene(test::write_temp("shared.json", two_sets(R"(
    { "name": "liquid", "type": "fluid", "tracks": [ { "particles": ["a"], "weight": 0.25 } ],
      "properties": { "rest_density": 800 } },
    { "name": "p", "type": "probe", "tracks": [ { "particles": ["a", "b"], "weight": 0.75 } ],
      "properties": { "rest_density": 1200 } })")));
  engine::Simulation sim(loaded.scene);
  sim.step();
  CHECK(field_of_set(sim, "probe_rest_density", 0) == doctest::Approx((0.25 * 800 + 0.75 * 1200) / 1.0));
  CHECK(field_of_set(sim, "probe_rest_density", 1) == doctest::Approx(1200));
  // The fluid's mass follows its blended rest density on set a: 1100 x volume.
  CHECK(field_of_set(sim, "mass", 0) == doctest::Approx(1100 * 0.01));
}

TEST_CASE("a property keyed over time") {
  auto loaded = test::load_scene(test::write_temp("keyed.json", two_sets(R"(
    { "name": "p", "type": "probe", "particles": ["a"],
      "properties": { "scale": { "over": "time", "interpolation": "linear", "keys": [[0, 2], [1, 4]] } } })")));
  engine::Simulation sim(loaded.scene);
  sim.prepare_at(0.25);
  sim.step();
  CHECK(field_of_set(sim, "probe_scale", 0) == doctest::Approx(2.5));
}

TEST_CASE("scheduling: an instance at weight 0 everywhere has no pass and is never called") {
  auto loaded = test::load_scene(test::write_temp("inactive.json", two_sets(R"(
    { "type": "gravity", "particles": ["a", "b"] },
    { "name": "late", "type": "probe", "tracks": [ { "particles": ["b"], "interpolation": "step",
        "keys": [[0, 0], [0.05, 1], [0.1, 0]] } ] })")));
  loaded.scene.fixed_step = 0.01;
  engine::Simulation sim(loaded.scene);
  auto probe_passes = [&] {
    int n = 0;
    for (const auto& node : sim.graph().nodes()) n += node.type->id == "probe";
    return n;
  };
  CHECK(probe_passes() == 0);
  CHECK(sim.graph_builds() == 1);
  const auto& particles = sim.particles();
  const int late_weight = particles.find("weight_late"), probe_value = particles.find("probe_value");
  for (int k = 0; k < 4; ++k) sim.step();  // t < 0.05: inactive
  CHECK(field_of_set(sim, "probe_value", 1) == -1.0f);  // never written: never called
  CHECK(sim.graph_builds() == 1);
  // Nothing of the inactive instance is written or moved by the sort: it costs nothing.
  CHECK(particles.at_initial(late_weight));
  CHECK(particles.at_initial(probe_value));
  while (sim.time() < 0.075) sim.step();
  CHECK(probe_passes() == 2);  // the key made it active: the graph was rebuilt once
  CHECK(sim.graph_builds() == 2);
  CHECK(field_of_set(sim, "probe_value", 1) == 1.0f);
  CHECK_FALSE(particles.at_initial(late_weight));
  while (sim.time() < 0.15) sim.step();
  CHECK(probe_passes() == 0);
  CHECK(sim.graph_builds() == 3);
  CHECK(particles.at_initial(late_weight));  // back at 0 everywhere: free again
  CHECK(field_of_set(sim, "weight_late", 1) == 0.0f);
  CHECK(field_of_set(sim, "probe_value", 1) == 1.0f);  // what the pass wrote stays, sorted along
}

TEST_CASE("statistics: a graph rebuilt by a key keeps its passes' earlier time and counts its own steps") {
  auto loaded = test::load_scene(test::write_temp("rebuilt_stats.json", two_sets(R"(
    { "type": "gravity", "particles": ["a", "b"] },
    { "name": "late", "type": "probe", "tracks": [ { "particles": ["b"], "interpolation": "step",
        "keys": [[0, 0], [0.205, 1], [0.235, 0]] } ] })")));
  loaded.scene.fixed_step = 0.01;
  engine::Simulation sim(loaded.scene);
  const auto gravity_seconds = [&] {
    for (std::size_t n = 0; n < sim.graph().nodes().size(); ++n)
      if (sim.graph().nodes()[n].type->id == "gravity") return sim.pass_seconds(n);
    return -1.0;
  };
  while (sim.time() < 0.205) sim.step();  // 21 steps with gravity alone
  CHECK(sim.graph_builds() == 1);
  CHECK(sim.graph_steps() == 21);
  const double before = gravity_seconds();
  REQUIRE(before > 0.0);
  sim.step();
  sim.step();
  CHECK(sim.graph_builds() == 2);  // the probe's key came: a new graph
  // gravity's time runs on across the rebuild (it used to restart from 0 with the new graph, so
  // a long run's --stats showed only the last graph's share, divided by every step) ...
  CHECK(gravity_seconds() >= before);
  // ... while the groups, which are the new graph's, count the steps it ran.
  CHECK(sim.graph_steps() == 2);
  CHECK(sim.retired_pass_seconds().empty());
  // The probe's key ends: its passes leave the graph, and their time is reported as retired.
  const double with_probe = gravity_seconds();
  sim.step();
  sim.step();
  CHECK(sim.graph_builds() == 3);
  CHECK(gravity_seconds() >= with_probe);
  const auto retired = sim.retired_pass_seconds();
  CHECK(retired.size() == 2);  // the probe's two passes
  for (const auto& [name, seconds] : retired) {
    CHECK(name.first == "probe");
    CHECK(seconds > 0.0);
  }
  sim.reset_timings();
  CHECK(sim.retired_pass_seconds().empty());
  CHECK(gravity_seconds() == 0.0);
  CHECK(sim.graph_steps() == 0);
}

TEST_CASE("scheduling: walls keyed out leave no wall volume behind (shared fields go back to 0)") {
  // Box walls around set a (x, y in [0, 0.5]; h = 0.2), keyed from 1 to 0 at t = 0.05: while
  // on, the particles at the faces see a wall share; once the walls have no pass, none.
  auto loaded = test::load_scene(test::write_temp("walls_out.json", two_sets(R"(
    { "name": "walls", "type": "box_walls", "properties": { "min": [0, 0], "max": [0.5, 0.5] },
      "tracks": [ { "particles": ["a"], "interpolation": "step", "keys": [[0, 1], [0.05, 0]] } ] })")));
  loaded.scene.fixed_step = 0.01;
  engine::Simulation sim(loaded.scene);
  const auto& particles = sim.particles();
  const int wall = particles.find(USPH_FIELD_WALL_VOLUME);
  REQUIRE(wall >= 0);
  sim.step();
  CHECK(field_of_set(sim, USPH_FIELD_WALL_VOLUME, 0) > 0.1f);  // a's first particle sits by two faces
  CHECK_FALSE(particles.at_initial(wall));
  while (sim.time() < 0.075) sim.step();
  CHECK(particles.at_initial(wall));
  CHECK(field_of_set(sim, USPH_FIELD_WALL_VOLUME, 0) == 0.0f);
}

// time.settle as read: the defaults (kinetic damping, no tolerance, every set not fixed) and
// the values given.
TEST_CASE("settle: defaults settle every integrated set with kinetic damping; given values are kept") {
  const std::string sets = R"("particle_sets": [ { "name": "water", "box": { "min": [0, 0], "max": [0.2, 0.2] } },
    { "name": "ball", "sphere": { "center": [1, 1], "radius": 0.1 } },
    { "name": "tank", "container": { "min": [2, 0], "max": [2.2, 0.2] }, "fixed": true } ],
    "behaviors": [] })";
  engine::SceneErrors errors("settle.json");
  const auto defaults = engine::read_scene_text(
      R"({ "dimension": 2, "spacing": 0.05, "time": { "settle": { "duration": 2 } }, )" + sets, "settle.json", errors);
  INFO(errors.joined());
  REQUIRE(errors.empty());
  CHECK(defaults.settle.enabled());
  CHECK(defaults.settle.duration == 2);
  CHECK(defaults.settle.damping_rate == 0);
  CHECK(defaults.settle.tolerance == 0);
  CHECK(defaults.settle.sets == std::vector<bool>{true, true, false});
  const auto given = engine::read_scene_text(
      R"({ "dimension": 2, "spacing": 0.05, "time": { "settle": { "duration": 1, "damping": 30, "tolerance": 0.002, "sets": ["ball"] } }, )" + sets,
      "settle.json", errors);
  REQUIRE(errors.empty());
  CHECK(given.settle.damping_rate == 30);
  CHECK(given.settle.tolerance == 0.002);
  CHECK(given.settle.sets == std::vector<bool>{false, true, false});
  const auto none = engine::read_scene_text(R"({ "dimension": 2, "spacing": 0.05, )" + sets, "settle.json", errors);
  REQUIRE(errors.empty());
  CHECK(!none.settle.enabled());
}

TEST_CASE("particle sets: a cylinder stands on its base, its particles the lattice points within its radius") {
  const double radius = 0.05, height = 0.1, s = 0.01;
  auto loaded = test::load_scene(test::write_temp("cylinder.json", R"({ "dimension": 3, "spacing": 0.01,
    "particle_sets": [ { "name": "wax", "cylinder": { "base": [0, 0.02, 0], "radius": 0.05, "height": 0.1 } } ],
    "behaviors": [ { "type": "probe", "particles": ["wax"] } ] })"));
  engine::Simulation sim(loaded.scene);
  const auto& p = sim.particles();
  const int x = p.find("position");
  // The bounding box's lattice (nodes at (k + 1/2) s from its corner), counted by hand.
  uint32_t expected = 0;
  for (int i = 0; i < 10; ++i)
    for (int k = 0; k < 10; ++k) {
      const double dx = -radius + (i + 0.5) * s, dz = -radius + (k + 0.5) * s;
      if (dx * dx + dz * dz <= radius * radius) expected += 10;  // 10 layers in y
    }
  CHECK(p.size() == expected);
  CHECK(double(p.size()) == doctest::Approx(3.14159 * radius * radius * height / (s * s * s)).epsilon(0.05));
  for (uint32_t i = 0; i < p.size(); ++i) {
    const double dx = p.floats(x, 0)[i], y = p.floats(x, 1)[i], dz = p.floats(x, 2)[i];
    CHECK(dx * dx + dz * dz <= radius * radius * (1 + 1e-6));
    CHECK(y > 0.02);
    CHECK(y < 0.02 + height);
  }
}
