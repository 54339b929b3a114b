// Reading particle fields of one particle set, for the physics checks.
#pragma once

#include "simulation.hpp"

#include <usph/standard_names.h>

#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

namespace usph::test {

struct SetSample {
  std::vector<double> x, y, z, mass, pressure, density, speed;
};

inline int set_index(const engine::Simulation& sim, const std::string& name) {
  const auto& sets = sim.scene().sets;
  for (std::size_t k = 0; k < sets.size(); ++k)
    if (sets[k].name == name) return static_cast<int>(k);
  return -1;
}

// Values of the particles of set `name` (pressure and density only when those fields exist).
inline SetSample sample(const engine::Simulation& sim, const std::string& name) {
  const auto& p = sim.particles();
  const int set = set_index(sim, name);
  const int pos = p.find(USPH_FIELD_POSITION), vel = p.find(USPH_FIELD_VELOCITY), mass = p.find(USPH_FIELD_MASS);
  const int pressure = p.find("pressure"), density = p.find("density");
  const int32_t* sets = p.ints(p.find(USPH_FIELD_SET));
  SetSample s;
  for (uint32_t i = 0; i < p.size(); ++i) {
    if (sets[i] != set) continue;
    s.x.push_back(p.floats(pos, 0)[i]);
    s.y.push_back(p.floats(pos, 1)[i]);
    s.z.push_back(p.floats(pos, 2)[i]);
    s.mass.push_back(p.floats(mass)[i]);
    if (pressure >= 0) s.pressure.push_back(p.floats(pressure)[i]);
    if (density >= 0) s.density.push_back(p.floats(density)[i]);
    double v2 = 0;
    for (int c = 0; c < 3; ++c) v2 += double(p.floats(vel, c)[i]) * p.floats(vel, c)[i];
    s.speed.push_back(std::sqrt(v2));
  }
  return s;
}

// Checks that the fluid on box set `name` still holds exactly the particles spawned for it and
// the mass a fluid of rest density rho0 must have. Each part fails on a real bug, not on a
// recomputed constant: the count against the box's extent over the spacing (a lost particle,
// or a spawn that fills the box wrongly), every id once in one contiguous range (spawn numbers
// a set's particles consecutively; a sort or permutation that drops or doubles a particle), and
// the total mass against rho0 N s^d (a fluid mass from the wrong volume, density or weight).
inline void check_fluid_mass(const engine::Simulation& sim, const std::string& name, double rho0) {
  CAPTURE(name);
  const auto& scene = sim.scene();
  const int set = set_index(sim, name);
  REQUIRE(set >= 0);
  const auto& desc = scene.sets[set];
  REQUIRE(desc.shape == engine::ShapeKind::box);
  const double s = scene.spacing;
  double expected_count = 1;
  for (int c = 0; c < scene.dimension; ++c) expected_count *= std::round((desc.max[c] - desc.min[c]) / s);

  const auto& p = sim.particles();
  const int32_t* sets = p.ints(p.find(USPH_FIELD_SET));
  const int32_t* id = p.ints(p.find(USPH_FIELD_ID));
  const float* mass = p.floats(p.find(USPH_FIELD_MASS));
  std::vector<int32_t> ids;
  double total = 0;
  for (uint32_t i = 0; i < p.size(); ++i)
    if (sets[i] == set) ids.push_back(id[i]), total += mass[i];
  REQUIRE(!ids.empty());
  std::sort(ids.begin(), ids.end());
  CHECK(double(ids.size()) == expected_count);
  CHECK(std::adjacent_find(ids.begin(), ids.end()) == ids.end());  // each id once
  CHECK(ids.back() - ids.front() + 1 == int32_t(ids.size()));      // and none from elsewhere
  // Float masses of rho0 s^d summed in double: rounding ~1e-7 relative.
  CHECK(total == doctest::Approx(rho0 * expected_count * std::pow(s, scene.dimension)).epsilon(1e-6));
}

}  // namespace usph::test
