// Reading particle fields of one particle set, for the physics checks.
#pragma once

#include "simulation.hpp"

#include <usph/standard_names.h>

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

}  // namespace usph::test
