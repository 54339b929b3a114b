// The emitter (plugins/emitter) delivers the mass flux rho * v * A of its nozzle, at the rest
// spacing, in 2D and 3D.
//
// No forces act, so the layers fly at the nozzle's speed and the count is kinematics: a layer
// leaves at the first step starting after the last one has moved one spacing, so after time T
// there are v T / s layers, give or take one (the first leaves at t = 0, the last one due may
// wait for the next step, and float positions landing just short of a spacing delay a layer by
// a step, which its placement absorbs). Tolerance: one layer, rho * s * A, whatever T — the
// discreteness of layers, not a modelling error; the check fails for an emitter that doubles or
// skips layers.
#include "support.hpp"

#include <usph/standard_names.h>

#include <fmt/format.h>

#include <cmath>
#include <set>

using namespace usph;

namespace {

struct Jet {
  int dimension;
  double spacing, speed, area;  // area: m^2 (3D) or m (2D, per unit depth)
  std::string nozzle;           // the emitter's properties
};

void check_flux(const Jet& jet, int steps, double dt) {
  const std::string text = fmt::format(R"({{
    "dimension": {}, "spacing": {}, "time": {{ "fixed_step": {}, "end": 10 }},
    "particle_sets": [ {{ "name": "jet", "empty": true, "density": 1000 }} ],
    "behaviors": [ {{ "type": "emitter", "particles": ["jet"], "properties": {} }} ] }})",
                                       jet.dimension, jet.spacing, dt, jet.nozzle);
  auto loaded = test::load_scene(test::write_temp(fmt::format("emitter_{}d.json", jet.dimension), text));
  engine::Simulation sim(loaded.scene);
  for (int k = 0; k < steps; ++k) sim.step();
  const auto& p = sim.particles();
  const double rho = 1000, s = jet.spacing, T = sim.time();
  double mass = 0;
  for (uint32_t i = 0; i < p.size(); ++i) mass += p.floats(p.find(USPH_FIELD_MASS))[i];
  const double expected = rho * jet.speed * jet.area * T, layer = rho * s * jet.area;
  CAPTURE(jet.dimension);
  CAPTURE(p.size());
  MESSAGE(fmt::format("{}D: {} kg emitted in {} s, rho v A T = {} kg, one layer {} kg", jet.dimension, mass, T, expected, layer));
  CHECK(mass >= expected - layer * (1 + 1e-6));
  CHECK(mass <= expected + layer * (1 + 1e-6));

  // Rest spacing: the distinct x of the layers are one spacing apart (float positions: 1e-4 s).
  const int x = p.find(USPH_FIELD_POSITION);
  std::set<float> layers(p.floats(x, 0), p.floats(x, 0) + p.size());
  REQUIRE(layers.size() >= 10);
  float previous = *layers.begin();
  for (auto it = std::next(layers.begin()); it != layers.end(); previous = *it, ++it)
    CHECK(std::fabs((*it - previous) - s) < 1e-4 * s + 1e-6);
  // Every particle moves at the nozzle's speed along x.
  const int v = p.find(USPH_FIELD_VELOCITY);
  for (uint32_t i = 0; i < p.size(); ++i) REQUIRE(p.floats(v, 0)[i] == static_cast<float>(jet.speed));
}

}  // namespace

TEST_CASE("emitter: mass flux rho v A and rest spacing of a 2D segment nozzle") {
  check_flux({2, 0.01, 1.5, 0.1, R"({ "centre": [0, 0.5], "direction": [1, 0], "speed": 1.5, "width": 0.1 })"}, 200, 0.001);
}

TEST_CASE("emitter: mass flux rho v A and rest spacing of a 3D rectangular nozzle") {
  check_flux({3, 0.02, 2.0, 0.1 * 0.06,
              R"({ "centre": [0, 0.5, 0.5], "direction": [1, 0, 0], "speed": 2, "width": 0.1, "height": 0.06 })"},
             150, 0.001);
}

TEST_CASE("emitter: weight 0 over time emits nothing; emission resumes with the weight") {
  const std::string text = R"({
    "dimension": 2, "spacing": 0.01, "time": { "fixed_step": 0.001, "end": 10 },
    "particle_sets": [ { "name": "jet", "empty": true } ],
    "behaviors": [ { "type": "emitter", "tracks": [ { "particles": ["jet"], "interpolation": "step",
                     "keys": [[0, 1], [0.0495, 0], [0.0995, 1]] } ],
                     "properties": { "centre": [0, 0.5], "direction": [1, 0], "speed": 1, "width": 0.1 } } ] })";
  auto loaded = test::load_scene(test::write_temp("emitter_paused.json", text));
  engine::Simulation sim(loaded.scene);
  uint64_t at_pause = 0;
  for (int k = 0; k < 150; ++k) {
    sim.step();
    if (k == 55) at_pause = sim.created_particles();
    if (k > 55 && sim.time() < 0.0995) CHECK(sim.created_particles() == at_pause);
  }
  CHECK(at_pause > 0);
  CHECK(sim.created_particles() > at_pause);
}

TEST_CASE("emitter: two instances of the type are two nozzles, each with its own properties") {
  auto created = [](const std::string& behaviors) {
    const std::string text = R"({
      "dimension": 2, "spacing": 0.01, "time": { "fixed_step": 0.001, "end": 10 },
      "particle_sets": [ { "name": "jet", "empty": true } ],
      "behaviors": [ )" + behaviors + "] }";
    auto loaded = test::load_scene(test::write_temp("emitter_two.json", text));
    engine::Simulation sim(loaded.scene);
    for (int k = 0; k < 100; ++k) sim.step();
    return sim.created_particles();
  };
  const std::string low = R"({ "name": "low", "type": "emitter", "particles": ["jet"],
      "properties": { "centre": [0, 0.3], "direction": [1, 0], "speed": 1, "width": 0.1 } })";
  const std::string high = R"({ "name": "high", "type": "emitter", "particles": ["jet"],
      "properties": { "centre": [0, 0.7], "direction": [1, 0], "speed": 3, "width": 0.05 } })";
  const uint64_t one = created(low), other = created(high), both = created(low + ", " + high);
  CHECK(one > 0);
  CHECK(other > 0);
  CHECK(one != other);  // their own speeds and widths
  CHECK(both == one + other);
}
