// The plain-C plugin (tests/plugins/buoyancy.c) through the engine: with gravity g on the same
// particles, Archimedes gives a particle of density rho, a fraction f of it in an ambient fluid
// of density rho_a, the constant acceleration a = g (1 - f rho_a / rho); symplectic Euler turns a
// constant acceleration into v = a t exactly but for float rounding.
#include "support.hpp"

#include <usph/standard_names.h>

#include <doctest/doctest.h>

#include <cmath>

using namespace usph;

TEST_CASE("buoyancy (a plugin in C): a body lighter than the ambient fluid rises, a half-submerged one floats") {
  const auto scene = test::write_temp("buoyancy.json", R"({ "usph_scene": 1, "dimension": 2, "spacing": 0.1,
      "time": { "end": 0.1, "fixed_step": 0.001 },
      "particle_sets": [
        { "name": "light", "box": { "min": [0, 0], "max": [0.2, 0.2] }, "density": 500 },
        { "name": "floating", "box": { "min": [1, 0], "max": [1.2, 0.2] }, "density": 500, "fields": { "submerged": 0.5 } },
        { "name": "heavy", "box": { "min": [2, 0], "max": [2.2, 0.2] }, "density": 2000 } ],
      "behaviors": [
        { "type": "gravity", "particles": ["light", "floating", "heavy"], "properties": { "acceleration": [0, -9.81] } },
        { "type": "buoyancy", "particles": ["light", "floating", "heavy"],
          "properties": { "ambient_density": 1000, "gravity": [0, -9.81] } } ] })");
  test::Loaded loaded = test::load_scene(scene);
  engine::Simulation sim(loaded.scene);
  while (sim.time() < loaded.scene.end_time - 1e-9) sim.step();
  const double t = sim.time();
  REQUIRE(t == doctest::Approx(0.1));
  const double expected[3] = {9.81 * t, 0.0, -9.81 * 0.5 * t};  // light, floating, heavy: g (1 - f rho_a / rho) t
  const auto& p = sim.particles();
  const int set = p.find(USPH_FIELD_SET), upthrust = p.find("upthrust");
  const float* vx = p.floats(p.find(USPH_FIELD_VELOCITY), 0);
  const float* vy = p.floats(p.find(USPH_FIELD_VELOCITY), 1);
  const double ratio[3] = {2.0, 1.0, 0.5};  // f rho_a / rho: upthrust over weight
  REQUIRE(p.size() > 0);
  for (uint32_t i = 0; i < p.size(); ++i) {
    const int s = p.ints(set)[i];
    CAPTURE(s);
    CHECK(vx[i] == 0.0f);
    CHECK(vy[i] == doctest::Approx(expected[s]).epsilon(1e-4).scale(1.0));
    CHECK(p.floats(upthrust)[i] == doctest::Approx(ratio[s]).epsilon(1e-6));
  }
}
