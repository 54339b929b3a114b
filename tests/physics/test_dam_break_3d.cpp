// The speed issue's 3D dam break (scenes/bench/dam_break_100k.json: 97,336 particles, a 1 m
// block in a 4 x 3 x 1.5 m tank of box walls) at 0.5 s: the stability it asks of a fast step —
// every particle in the tank and the density within 4% of rest — after the spreading block
// has hit the side wall.
#include "../support.hpp"
#include "measure.hpp"

#include <algorithm>
#include <numeric>

using namespace usph;

TEST_CASE("dam break 3D with box walls: in the tank and within 4% of rest density at 0.5 s") {
  auto loaded = test::load_scene(test::scene_dir / "bench" / "dam_break_100k.json");
  engine::Simulation sim(loaded.scene);
  sim.step();  // masses are set in the first STATE pass
  while (sim.time() < 0.5 - 1e-9) sim.step();
  const auto after = test::sample(sim, "water");
  const double rho0 = 1000, radius = 0.5 * loaded.scene.spacing;

  test::check_fluid_mass(sim, "water", rho0);

  // The flow is under way: the front has run past 2 m (Martin & Moyce's surge at this time is
  // 2.5 m from the back wall), the block has spread over to the side wall at z = 1.5 m and hit
  // it (at 0.3 s), and the front is fast.
  CHECK(*std::max_element(after.x.begin(), after.x.end()) > 2.0);
  CHECK(*std::max_element(after.z.begin(), after.z.end()) > 1.5 - 2 * radius);
  CHECK(*std::max_element(after.speed.begin(), after.speed.end()) > 2.0);

  // In the tank, and never closer to a face than the walls' contact distance (one radius;
  // 1e-4 of it for round-off).
  const double extent[3] = {4.0, 3.0, 1.5}, slack = 1e-4 * radius;
  double closest = 1e9;
  for (std::size_t i = 0; i < after.x.size(); ++i) {
    const double at[3] = {after.x[i], after.y[i], after.z[i]};
    for (int k = 0; k < 3; ++k) closest = std::min({closest, at[k], extent[k] - at[k]});
  }
  CHECK(closest > radius - slack);

  // Density over rest: the 4% for the maximum (3.1% measured; 2.9–3.3% across the
  // SIMD paths and neighbor lists); the 99.9th percentile (2.1% measured) under 3%, close to
  // the 2.6% that the hydrostatic pressure of a metre of water alone makes at this stiffness.
  std::vector<double> density = after.density;
  std::sort(density.begin(), density.end());
  const double maximum = density.back() / rho0 - 1, percentile = density[density.size() * 999 / 1000] / rho0 - 1;
  MESSAGE("density over rest at 0.5 s: max " << 100 * maximum << "%, 99.9th percentile " << 100 * percentile
                                             << "%; closest to a face " << closest << " m");
  CHECK(maximum < 0.04);
  CHECK(percentile < 0.03);
}
