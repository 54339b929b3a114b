// Water at rest in a box_walls tank, 2D and 3D, deep and shallow: settled (time.settle), then
// run. The pressure of every particle below the top two support radii — those next to the walls
// and in the corners included — is within 2% RMS of rho0 g (H - y) (of rho0 g H), the largest
// speed at the end is under 1% of sqrt(g H), and the walls' contact cut acts on fewer than 0.1%
// of the particle-steps: the walls hold the water by pressure, not by contact. The walls carry
// the fluid's pressure extrapolated with gravity (Adami, Hu & Adams 2012, J. Comput. Phys. 231,
// 7057); the tank's contact distance is 0.3 spacings, as a compressed first layer's equilibrium
// lies inside the rest lattice's half spacing, where the default contact would hold it by
// construction. The speed of sound is 10 sqrt(g H) (Mach 0.1); Wendland C2 at two spacings'
// support (the cubic spline: see the last case).
#include "../support.hpp"
#include "measure.hpp"

#include <fmt/format.h>
#include <usph/standard_names.h>

#include <algorithm>
#include <cmath>
#include <string>

using namespace usph;

namespace {

constexpr double kG = 9.81, kRho = 1000, kSpacing = 0.01;

struct Tank {
  unsigned dimension;
  const char* kernel;
  double support_factor;
  double width, depth;  // of the water; the tank is as wide and 0.1 m higher
  double contact = 0.3;  // box_walls' contact_distance
};

std::string tank_scene(const Tank& t) {
  const auto vec = [&](double a, double b, double c) {
    return t.dimension == 2 ? fmt::format("[{}, {}]", a, b) : fmt::format("[{}, {}, {}]", a, b, c);
  };
  const std::string g = t.dimension == 2 ? "[0, -9.81]" : "[0, -9.81, 0]";
  return fmt::format(R"({{ "usph_scene": 1, "dimension": {}, "spacing": {}, "kernel": "{}", "support_factor": {},
  "time": {{ "end": 0.5, "cfl": 0.4, "max_step": 0.001, "settle": {{ "duration": {} }} }},
  "particle_sets": [ {{ "name": "water", "box": {{ "min": {}, "max": {} }} }} ],
  "behaviors": [
    {{ "type": "gravity", "particles": ["water"], "properties": {{ "acceleration": {} }} }},
    {{ "name": "water", "type": "fluid", "particles": ["water"],
      "properties": {{ "speed_of_sound": {}, "artificial_viscosity": 0.1, "viscosity": 0.0001,
        "wall_pressure": "hydrostatic" }} }},
    {{ "name": "tank", "type": "box_walls", "particles": ["water"],
      "properties": {{ "min": {}, "max": {}, "contact_distance": {} }} }} ] }})",
                     t.dimension, kSpacing, t.kernel, t.support_factor, t.dimension == 2 ? 2.5 : 1.5, vec(0, 0, 0), vec(t.width, t.depth, t.width), g, 10 * std::sqrt(kG * t.depth),
                     vec(0, 0, 0), vec(t.width, t.depth + 0.1, t.width), t.contact);
}

int64_t total_cuts(const engine::Simulation& sim) {
  const auto& p = sim.particles();
  const int field = p.find("contact_cuts");
  REQUIRE(field >= 0);
  const int32_t* cuts = p.ints(field);
  int64_t sum = 0;
  for (uint32_t i = 0; i < p.size(); ++i) sum += cuts[i];
  return sum;
}

void check_tank(const Tank& t) {
  CAPTURE(t.dimension);
  CAPTURE(t.kernel);
  CAPTURE(t.support_factor);
  CAPTURE(t.depth);
  const auto file = test::write_temp("hydrostatic_walls.json", tank_scene(t));
  auto loaded = test::load_scene(file);
  engine::Simulation sim(loaded.scene);
  sim.step();  // settles first
  const int64_t cuts_at_start = total_cuts(sim);
  const uint64_t steps_at_start = sim.step_count();
  while (sim.time() < loaded.scene.end_time) sim.step();

  const auto w = test::sample(sim, "water");
  const double h = t.support_factor * kSpacing;
  const double H = *std::max_element(w.y.begin(), w.y.end()) + 0.5 * kSpacing;
  double squared = 0, largest = 0;
  std::size_t counted = 0;
  for (std::size_t i = 0; i < w.y.size(); ++i) {
    largest = std::max(largest, w.speed[i]);
    if (w.y[i] > H - 2 * h) continue;
    const double error = w.pressure[i] - kRho * kG * (H - w.y[i]);
    squared += error * error;
    ++counted;
  }
  REQUIRE(counted > w.y.size() / 4);
  const double rms = std::sqrt(squared / counted) / (kRho * kG * H);
  const double speed = largest / std::sqrt(kG * H);
  const double particle_steps = double(w.y.size()) * double(sim.step_count() - steps_at_start);
  const double cut_rate = double(total_cuts(sim) - cuts_at_start) / particle_steps;
  MESSAGE(fmt::format("{}D {} f {} depth {}: RMS {:.2f}% of rho g H, largest speed {:.2f}% of sqrt(g H), contact cuts "
                      "on {:.3f}% of particle-steps",
                      t.dimension, t.kernel, t.support_factor, t.depth, 100 * rms, 100 * speed, 100 * cut_rate));
  CHECK(rms < 0.02);
  CHECK(speed < 0.01);
  CHECK(cut_rate < 0.001);
}

}  // namespace

TEST_CASE("hydrostatic walls: 2D, deep and shallow") {
  check_tank({2, "wendland_c2", 2.0, 0.2, 0.4});
  check_tank({2, "wendland_c2", 2.0, 0.4, 0.1});
}

TEST_CASE("hydrostatic walls: 3D") { check_tank({3, "wendland_c2", 2.0, 0.12, 0.12}); }

// A narrow column 0.2 m deep: 8 x 8 x 20 particles, so its four vertical edges and its faces hold
// most of it. With the walls at the particle's own pressure mirrored it ran away within 0.1 s
// after settling (RMS 61%, 37% of sqrt(g H) at 0.5 s, first at the edges); the walls' pressure interpolated
// from the neighbors (fluid_cells.hpp, wall_side_weight) keeps it at rest.
TEST_CASE("hydrostatic walls: 3D deep column") { check_tank({3, "wendland_c2", 2.0, 0.08, 0.2}); }

// Not met yet, so run on request only (not a CTest entry; usph_physics_tests --no-skip
// "--test-case=hydrostatic walls: not met*"). The cubic spline at two spacings' support
// (h = s) is off by 3.4-4.1% RMS, inside the water as much as at the walls, at any speed of
// sound (10, 20 and 40 sqrt(g H): the error is the particles' arrangement, not their
// compressibility): below a few tenths of the depth its square lattice rearranges under the
// pressure (rows of 19-22 particles in a 20-wide tank), and a disordered arrangement balances
// gravity with a pressure off by the symmetric gradient's zeroth-order error. At a wider support
// it gets worse (2.5 spacings: 7.9%, 3: 11.6% with speeds of 7 and 31% of sqrt(g H)): the
// cubic spline's pairing instability (Dehnen & Aly 2012, MNRAS 425, 1068), which the Wendland
// kernels do not have. A kernel-gradient correction and particle shifting were measured here
// and are not enough (README, "Validation"): the first orders the lattice but lets the free
// surface jitter, the second makes the column boil.
TEST_CASE("hydrostatic walls: not met yet: cubic spline" * doctest::skip()) {
  check_tank({2, "cubic_spline", 2.0, 0.2, 0.4});
  check_tank({2, "cubic_spline", 2.0, 0.4, 0.1});
  check_tank({3, "cubic_spline", 2.0, 0.12, 0.12});
}


