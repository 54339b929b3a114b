// A water column in a tank (scenes/hydrostatic.json, with wall particles; the same with
// box_walls), settled before the clock starts (time.settle), stays at rest with the hydrostatic
// pressure p = rho0 g (H - y); every particle and its mass is kept and no particle leaves the
// tank (wall particles) or needs the walls' contact cut more than on 0.1% of particle-steps
// (box walls, whose contact pass would otherwise hold particles inside by construction).
#include "../support.hpp"
#include "measure.hpp"

#include <usph/standard_names.h>

#include <algorithm>
#include <cmath>
#include <numeric>

using namespace usph;

namespace {

// Velocity cuts of box_walls' contact pass so far, summed over the water (per axis and step):
// of the particles in the floor's first layer (y < s), and of all the others.
struct Cuts {
  double floor_layer = 0, others = 0;
  std::size_t floor_count = 0, other_count = 0;
};
Cuts contact_cuts(const engine::Simulation& sim) {
  const auto& p = sim.particles();
  const int field = p.find("contact_cuts");
  REQUIRE(field >= 0);
  const int32_t* cuts = p.ints(field);
  const int32_t* set = p.ints(p.find(USPH_FIELD_SET));
  const float* y = p.floats(p.find(USPH_FIELD_POSITION), 1);
  const int water = test::set_index(sim, "water");
  const double s = sim.scene().spacing;
  Cuts out;
  for (uint32_t i = 0; i < p.size(); ++i) {
    if (set[i] != water) continue;
    if (y[i] < s) out.floor_layer += cuts[i], ++out.floor_count;
    else out.others += cuts[i], ++out.other_count;
  }
  return out;
}

// The column of `scene` (water 0.2 m wide, in a tank whose inner faces are x = 0, 0.2, y = 0).
enum class Walls { particles, box_walls };
void check_hydrostatic(const char* scene, Walls walls) {
  auto loaded = test::load_scene(test::scene_dir / scene);
  engine::Simulation sim(loaded.scene);
  sim.step();  // settles, then the fluid sets its masses (rest density x volume) in its first STATE pass
  const double s = loaded.scene.spacing, width = 0.2, g = 9.81, rho0 = 1000;
  const Cuts cuts_at_start = walls == Walls::box_walls ? contact_cuts(sim) : Cuts{};  // those of settling left out
  const uint64_t steps_at_start = sim.step_count();

  // Settled, the column is at rest; the pressure is still averaged per height bin over the
  // second half of the run, which smooths the particles' disorder.
  const double average_from = 0.5 * loaded.scene.end_time;
  std::vector<double> bin_pressure(200, 0.0);
  std::vector<int> bin_count(200, 0);
  double surface_sum = 0;
  int samples = 0;
  while (sim.time() < loaded.scene.end_time) {
    sim.step();
    if (sim.time() < average_from) continue;
    const auto water = test::sample(sim, "water");
    surface_sum += *std::max_element(water.y.begin(), water.y.end()) + 0.5 * s;
    ++samples;
    for (std::size_t i = 0; i < water.y.size(); ++i) {
      if (water.x[i] < 2 * s || water.x[i] > width - 2 * s) continue;  // away from the side walls
      const int bin = static_cast<int>(water.y[i] / s);
      if (bin < 0 || bin >= 200) continue;
      bin_pressure[bin] += water.pressure[i];
      ++bin_count[bin];
    }
  }
  const auto after = test::sample(sim, "water");

  // Mass: every particle spawned is still there, once, with its share of rho0 x volume.
  test::check_fluid_mass(sim, "water", rho0);

  if (walls == Walls::particles) {
    // Nothing leaves the tank (inner extent 0.2 x 0.5 m; half a spacing of slack for the
    // particle radius).
    for (std::size_t i = 0; i < after.x.size(); ++i) {
      CHECK(after.x[i] > -0.5 * s);
      CHECK(after.x[i] < width + 0.5 * s);
      CHECK(after.y[i] > -0.5 * s);
    }
  } else {
    // The walls' contact cut keeps particles inside by construction, so how often it acts is
    // what tells whether the walls hold the water by pressure: on fewer than 0.1% of the
    // particle-steps (the bound), in the first layer as above it. The scene's contact
    // distance is 0.3 spacings: a compressed first layer rests just inside the rest lattice's
    // half spacing, on the walls' hydrostatic pressure (Adami et al. 2012).
    const Cuts end = contact_cuts(sim);
    const double steps = double(sim.step_count() - steps_at_start);
    const double others = (end.others - cuts_at_start.others) / (end.other_count * steps);
    const double floor_layer = (end.floor_layer - cuts_at_start.floor_layer) / (end.floor_count * steps);
    MESSAGE("contact cuts on " << 100 * others << "% of particle-steps above the first layer, " << 100 * floor_layer
                               << "% in it");
    CHECK(others < 1e-3);
    CHECK(floor_layer < 1e-3);
  }
  // At rest: with box walls the largest speed is under 1% of sqrt(g H) at the end. Wall
  // particles do not yet extrapolate the pressure along the wall (box walls do, through their
  // moment), so the layer at their side walls still slides: 5% of sqrt(g H) is their bound.
  const double H0 = *std::max_element(after.y.begin(), after.y.end()) + 0.5 * s;
  const double largest = *std::max_element(after.speed.begin(), after.speed.end());
  MESSAGE("largest speed " << largest << " m/s = " << 100 * largest / std::sqrt(g * H0) << "% of sqrt(g H)");
  CHECK(largest < (walls == Walls::box_walls ? 0.01 : 0.05) * std::sqrt(g * H0));

  // Time-averaged pressure against rho0 g (H - y), H the mean free surface height.
  // Tolerance: RMS 5% of the bottom pressure rho0 g H over the interior bins, and the slope
  // dp/dy within 5% of -rho0 g. Two layers at the bottom wall and three below the surface are
  // left out: there the kernel is truncated (Akinci walls, free surface) and the pressure is
  // known to deviate. WCSPH at c = 20 m/s adds density noise of ~1%.
  const double H = surface_sum / samples;
  const double p_bottom = rho0 * g * H;
  double squared_error = 0, sy = 0, sp = 0, syy = 0, syp = 0;
  int bins = 0;
  for (int b = 2; b < 200; ++b) {
    const double y = (b + 0.5) * s;
    if (y > H - 3 * s || bin_count[b] == 0) continue;
    const double p = bin_pressure[b] / bin_count[b];
    const double expected = rho0 * g * (H - y);
    squared_error += (p - expected) * (p - expected);
    sy += y, sp += p, syy += y * y, syp += y * p;
    ++bins;
  }
  REQUIRE(bins > 20);
  const double rms = std::sqrt(squared_error / bins);
  const double slope = (bins * syp - sy * sp) / (bins * syy - sy * sy);
  MESSAGE("H = " << H << " m, RMS error " << rms << " Pa = " << 100 * rms / p_bottom << "% of rho g H; dp/dy = "
                 << slope << " Pa/m (expected " << -rho0 * g << ")");
  CHECK(rms < 0.05 * p_bottom);
  CHECK(slope == doctest::Approx(-rho0 * g).epsilon(0.05));
}

}  // namespace

TEST_CASE("hydrostatic column: pressure follows rho g (H - y)") {
  check_hydrostatic("hydrostatic.json", Walls::particles);
}

// The same column held by box_walls (volume maps, no wall particles).
TEST_CASE("hydrostatic column with box walls: pressure follows rho g (H - y)") {
  check_hydrostatic("hydrostatic_box_walls.json", Walls::box_walls);
}

// Water at rest around a solid block (scenes/hydrostatic_obstacle.json: box_obstacle
// [0.15, 0.25]² in a box_walls tank 0.4 m wide, four particle sets around it): the pressure is
// hydrostatic beside, above and below the block alike, and no particle comes closer to the
// block than the walls' contact distance.
TEST_CASE("hydrostatic column around a box obstacle: pressure follows rho g (H - y) beside, above and below") {
  auto loaded = test::load_scene(test::scene_dir / "hydrostatic_obstacle.json");
  engine::Simulation sim(loaded.scene);
  const double s = loaded.scene.spacing, g = 9.81, rho0 = 1000, radius = 0.5 * s;
  const char* sets[] = {"below", "left", "right", "above"};
  const auto gather = [&] {
    test::SetSample all;
    for (const char* set : sets) {
      const auto part = test::sample(sim, set);
      all.x.insert(all.x.end(), part.x.begin(), part.x.end());
      all.y.insert(all.y.end(), part.y.begin(), part.y.end());
      all.pressure.insert(all.pressure.end(), part.pressure.begin(), part.pressure.end());
    }
    return all;
  };
  // Columns (x ranges, and the heights to leave out: within two spacings of a face).
  struct Column {
    std::string name;
    double x0, x1;
    std::vector<double> pressure = std::vector<double>(100, 0.0);
    std::vector<int> count = std::vector<int>(100, 0);
  };
  Column columns[] = {{"beside", 2 * s, 0.15 - 2 * s}, {"over and under", 0.15 + s, 0.25 - s}};
  double surface_sum = 0, closest = 1e9;
  int samples = 0;
  while (sim.time() < loaded.scene.end_time) {
    sim.step();
    if (sim.time() < 0.5 * loaded.scene.end_time) continue;
    const auto water = gather();
    surface_sum += *std::max_element(water.y.begin(), water.y.end()) + 0.5 * s;
    ++samples;
    for (std::size_t i = 0; i < water.y.size(); ++i) {
      const double dx = std::max({0.15 - water.x[i], 0.0, water.x[i] - 0.25});
      const double dy = std::max({0.15 - water.y[i], 0.0, water.y[i] - 0.25});
      closest = std::min(closest, std::sqrt(dx * dx + dy * dy));  // 0 inside the block
      for (Column& c : columns) {
        if (water.x[i] < c.x0 || water.x[i] > c.x1) continue;
        const int bin = static_cast<int>(water.y[i] / s);
        if (bin < 0 || bin >= 100) continue;
        c.pressure[bin] += water.pressure[i];
        ++c.count[bin];
      }
    }
  }
  CHECK(closest > radius * (1 - 1e-3));
  const double H = surface_sum / samples;
  for (Column& c : columns) {
    double squared_error = 0;
    int bins = 0;
    for (int b = 2; b < 100; ++b) {
      const double y = (b + 0.5) * s;
      const bool near_block = y > 0.15 - 2 * s && y < 0.25 + 2 * s && c.x0 > 0.15;
      if (y > H - 3 * s || c.count[b] == 0 || near_block) continue;
      const double p = c.pressure[b] / c.count[b], expected = rho0 * g * (H - y);
      squared_error += (p - expected) * (p - expected);
      ++bins;
    }
    REQUIRE(bins > 15);
    const double rms = std::sqrt(squared_error / bins);
    MESSAGE(c.name << " the block: RMS error " << rms << " Pa = " << 100 * rms / (rho0 * g * H) << "% of rho g H over "
                   << bins << " heights; closest to the block " << closest << " m");
    CHECK(rms < 0.05 * rho0 * g * H);  // as for the open column
  }
}
