// The solids' reaction to the fluid's boundary term (usph::fluid_boundary_reaction, shared by
// elastic, cloth and rigid): the fluid (plugins/fluid) pushes a solid neighbor's particles away
// with its mirrored pressure and holds them by its laminar friction (Akinci et al. 2012); the
// solid takes minus that force, so the pair exchanges momentum equal and opposite (Newton's
// third law). A fluid block slides (0.5 m/s) and sinks (0.1 m/s) onto a solid at rest, with no
// gravity and no walls: nothing outside acts, so the total momentum sum m v must stay what it
// was, to float rounding, while the fluid gives a part of its own to the solid — by friction
// along the solid (x) and by pressure into it (y). Without the reaction to friction the x sum
// would change by all the fluid lost along x.
#include "../support.hpp"
#include "measure.hpp"

#include <usph/standard_names.h>

#include <fmt/format.h>

#include <array>
#include <cmath>

using namespace usph;

namespace {

struct Momentum {
  std::array<double, 2> total{}, fluid{}, magnitude{};  // sum m v, over the fluid, sum m |v| per axis
};

Momentum momentum(const engine::Simulation& sim) {
  const auto& p = sim.particles();
  const float *m = p.floats(p.find(USPH_FIELD_MASS)), *vx = p.floats(p.find(USPH_FIELD_VELOCITY), 0),
              *vy = p.floats(p.find(USPH_FIELD_VELOCITY), 1);
  const int32_t* set = p.ints(p.find(USPH_FIELD_SET));
  const int fluid = test::set_index(sim, "water");
  Momentum out;
  for (uint32_t i = 0; i < p.size(); ++i) {
    const double v[2] = {vx[i], vy[i]};
    for (int a = 0; a < 2; ++a) {
      out.total[a] += double(m[i]) * v[a];
      out.magnitude[a] += double(m[i]) * std::abs(v[a]);
      if (set[i] == fluid) out.fluid[a] += double(m[i]) * v[a];
    }
  }
  return out;
}

// The solid set "solid" (its shape, then its behavior) under a 0.2 m x 0.06 m block of water.
void check_exchange(const std::string& solid_shape, const std::string& solid_behavior) {
  const std::string text = fmt::format(R"({{ "usph_scene": 1, "dimension": 2, "spacing": 0.01,
  "time": {{ "end": 1, "max_step": 1e-4 }}, "output": {{ "folder": "out/fluid_reaction" }},
  "particle_sets": [ {{ "name": "water", "box": {{ "min": [0, 0.045], "max": [0.2, 0.105] }}, "velocity": [0.5, -0.1] }},
                     {{ "name": "solid", {} }} ],
  "behaviors": [ {{ "type": "fluid", "particles": ["water"], "properties": {{ "speed_of_sound": 20, "viscosity": 0.01,
                                                                           "artificial_viscosity": 0 }} }},
                 {{ "particles": ["solid"], {} }} ] }})",
                                       solid_shape, solid_behavior);
  auto loaded = test::load_scene(test::write_temp("fluid_reaction.json", text));
  engine::Simulation sim(loaded.scene);
  const Momentum before = momentum(sim);
  while (sim.time() < 0.05) sim.step();
  const Momentum after = momentum(sim);
  for (int a = 0; a < 2; ++a) {
    const double lost = before.fluid[a] - after.fluid[a];  // what the fluid gave the solid
    const double imbalance = after.total[a] - before.total[a];
    MESSAGE(fmt::format("{} axis {}: the fluid gave {:.4g} kg m/s of its {:.4g}; total changed by {:.3g}", solid_behavior,
                        a == 0 ? "x" : "y", lost, before.fluid[a], imbalance));
    // The exchange is real (the test can fail): at least 1% of the fluid's momentum on each axis.
    CHECK(std::abs(lost) > 0.01 * std::abs(before.fluid[a]));
    // Equal and opposite, to float rounding: each velocity carries a relative error of about
    // 1e-7 per step (500 steps) against sum m |v|, far below what is exchanged. Without the
    // reaction to the friction the x sum would change by about all the fluid lost along x.
    CHECK(std::abs(imbalance) < 1e-5 * after.magnitude[a]);
    CHECK(std::abs(imbalance) < 1e-3 * std::abs(lost));
  }
}

}  // namespace

TEST_CASE("fluid reaction: fluid and an elastic body exchange momentum equal and opposite") {
  check_exchange(R"("box": { "min": [0, 0], "max": [0.2, 0.04] })",
                 R"("type": "elastic", "properties": { "youngs_modulus": 1e5, "rest_density": 1000 })");
}

TEST_CASE("fluid reaction: fluid and cloth exchange momentum equal and opposite") {
  check_exchange(R"("sheet": { "origin": [0, 0.035], "u": [0.2, 0] })",
                 R"("type": "cloth", "properties": { "stretch_stiffness": 100, "areal_density": 1 })");
}

TEST_CASE("fluid reaction: fluid and a rigid body exchange momentum equal and opposite") {
  check_exchange(R"("box": { "min": [0, 0], "max": [0.2, 0.04] })",
                 R"("type": "rigid", "properties": { "rest_density": 1000 })");
}
