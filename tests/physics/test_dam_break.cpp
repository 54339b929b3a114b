// The dam break of scenes/dam_break.json against Martin & Moyce (1952): a water column a wide
// and 2a high collapses; the surge front Z = x / a over T = t sqrt(2 g / a).
#include "../support.hpp"
#include "measure.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>

using namespace usph;

namespace {

struct Point {
  double T, Z;
};

// Martin & Moyce (1952), column with height / width = 2 (their Table 2 / Fig. for n^2 = 2).
const Point kMartinMoyce[] = {{0.84, 1.22}, {1.43, 1.67}, {1.98, 2.33}, {2.51, 3.00}, {2.98, 3.67}};

}  // namespace

TEST_CASE("dam break: surge front follows Martin & Moyce; mass kept; nothing leaves the tank") {
  auto loaded = test::load_scene(test::scene_dir / "dam_break.json");
  const double a = 0.2, g = 9.81, s = loaded.scene.spacing;
  const double time_scale = std::sqrt(2 * g / a);
  engine::Simulation sim(loaded.scene);
  sim.step();  // the fluid sets its masses (rest density x volume) in its first STATE pass

  std::vector<Point> front;  // simulated (T, Z)
  const double end_T = 3.1;
  while (sim.time() * time_scale < end_T) {
    sim.step();
    const auto water = test::sample(sim, "water");
    front.push_back({sim.time() * time_scale, (*std::max_element(water.x.begin(), water.x.end()) + 0.5 * s) / a});
  }

  // Simulated fronts lead Martin & Moyce's: their gate took time to lift, so their clock starts
  // early (numerical studies report leads of 0.2-0.4 in T). So the check is on the front's
  // motion after the best time shift dT: dT must lie in [0, 0.4], and then every point must
  // agree within 5% of Z (about one particle spacing at the tip, and the scatter of the data).
  auto simulated_Z = [&](double T) {
    const auto it = std::lower_bound(front.begin(), front.end(), T, [](const Point& p, double t) { return p.T < t; });
    return it == front.end() ? front.back().Z : it->Z;
  };
  auto worst_error = [&](double shift) {
    double worst = 0;
    for (const Point& reference : kMartinMoyce)
      worst = std::max(worst, std::abs(simulated_Z(reference.T - shift) - reference.Z) / reference.Z);
    return worst;
  };
  double best_shift = 0, best_error = worst_error(0);
  for (double shift = 0; shift <= 0.6; shift += 0.01)
    if (worst_error(shift) < best_error) best_error = worst_error(shift), best_shift = shift;
  for (const Point& reference : kMartinMoyce)
    MESSAGE("T = " << reference.T << ": Z = " << simulated_Z(reference.T) << ", shifted by " << best_shift << ": "
                   << simulated_Z(reference.T - best_shift) << " (Martin & Moyce " << reference.Z << ")");
  CHECK(best_shift <= 0.4);
  CHECK(best_error <= 0.05);

  const auto water = test::sample(sim, "water");
  test::check_fluid_mass(sim, "water", 1000);
  for (std::size_t i = 0; i < water.x.size(); ++i) {
    CHECK(water.x[i] > -0.5 * s);
    CHECK(water.x[i] < 1.0 + 0.5 * s);
    CHECK(water.y[i] > -0.5 * s);
  }
}
