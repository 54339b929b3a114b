// A periodic scene through the engine: a block that fills a fully periodic domain has the bulk
// density on every particle (the same block without periodic axes thins out at its faces), and
// a uniform drift carries particles out through one face and back in at the other.
#include "support.hpp"

#include <usph/standard_names.h>

#include <doctest/doctest.h>
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <map>

using namespace usph;

namespace {

constexpr double kDrift[3] = {0.3, -0.2, 0.1};  // m/s

std::string block_scene(unsigned dimension, bool periodic) {
  const std::string zeros = dimension == 3 ? "[0, 0, 0]" : "[0, 0]", ones = dimension == 3 ? "[1, 1, 1]" : "[1, 1]";
  const std::string flags = periodic ? (dimension == 3 ? "[true, true, true]" : "[true, true]")
                                     : (dimension == 3 ? "[false, false, false]" : "[false, false]");
  const std::string drift = dimension == 3 ? fmt::format("[{}, {}, {}]", kDrift[0], kDrift[1], kDrift[2])
                                           : fmt::format("[{}, {}]", kDrift[0], kDrift[1]);
  return fmt::format(R"({{ "usph_scene": 1, "dimension": {0}, "spacing": 0.1, "periodic": {1},
      "domain": {{ "min": {2}, "max": {3} }}, "time": {{ "end": 0.5, "fixed_step": 0.004 }},
      "particle_sets": [ {{ "name": "water", "box": {{ "min": {2}, "max": {3} }}, "velocity": {4} }} ],
      "behaviors": [ {{ "type": "fluid", "particles": ["water"], "properties": {{ "speed_of_sound": 10 }} }} ] }})",
                     dimension, flags, zeros, ones, drift);
}

engine::Simulation make(unsigned dimension, bool periodic, test::Loaded& loaded) {
  loaded = test::load_scene(test::write_temp(fmt::format("periodic_block_{}d_{}.json", dimension, periodic),
                                             block_scene(dimension, periodic)));
  return engine::Simulation(loaded.scene);
}

// Smallest and largest density over the particles.
std::pair<float, float> density_range(const engine::Simulation& sim) {
  const auto& p = sim.particles();
  const float* rho = p.floats(p.find("density"));
  const auto [lo, hi] = std::minmax_element(rho, rho + p.size());
  return {*lo, *hi};
}

}  // namespace

TEST_CASE("a periodic block has the bulk density everywhere and wraps as it drifts") {
  for (unsigned dimension : {2u, 3u}) {
    INFO(dimension << "D");
    test::Loaded loaded;
    engine::Simulation sim = make(dimension, true, loaded);
    const auto& p = sim.particles();
    const int position = p.find(USPH_FIELD_POSITION), id = p.find(USPH_FIELD_ID);
    std::map<int32_t, std::array<double, 3>> start;
    for (uint32_t i = 0; i < p.size(); ++i)
      start[p.ints(id)[i]] = {p.floats(position, 0)[i], p.floats(position, 1)[i], p.floats(position, 2)[i]};
    while (sim.time() < loaded.scene.end_time - 1e-9) sim.step();

    const auto [lo, hi] = density_range(sim);
    CHECK(lo > 0.0f);
    CHECK(hi / lo - 1.0f < 1e-4f);  // the sums differ only in their order
    uint32_t crossed = 0;
    for (uint32_t i = 0; i < p.size(); ++i)
      for (unsigned a = 0; a < dimension; ++a) {
        const float x = p.floats(position, a)[i];
        CHECK((x >= 0.0f && x < 1.0f));
        const double moved = start[p.ints(id)[i]][a] + kDrift[a] * sim.time();
        crossed += moved < 0.0 || moved >= 1.0;
        const double off = x - moved, off_period = off - std::round(off);  // 0.99999994 is as good as 0
        CHECK(std::abs(off_period) < 1e-4);
      }
    CHECK(crossed > 0);

    test::Loaded closed_scene;
    engine::Simulation closed = make(dimension, false, closed_scene);
    closed.step();
    const auto [closed_lo, closed_hi] = density_range(closed);
    CHECK(closed_lo < 0.8f * closed_hi);  // without images the faces miss neighbors
  }
}
