// Settling (time.settle): a water column relaxed before the clock starts is at rest at t = 0,
// with hydrostatic pressure, and stays at rest; started on the lattice it rings. Sets the
// settling does not list are held in place bit for bit, and move again once the clock runs.
#include "../support.hpp"
#include "measure.hpp"

#include <usph/standard_names.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <string>
#include <vector>

using namespace usph;

namespace {

constexpr double kG = 9.81, kDepth = 0.2, kRho = 1000;

// Water 0.2 m wide and `kDepth` deep in a box_walls tank (2D, s = 0.01, c = 20 m/s, Wendland C2:
// with the cubic spline this tank never comes to rest, see README), with an optional settle
// block, extra particle sets and the sets the behaviors act on.
std::string tank_scene(const std::string& settle, const std::string& extra_sets = "",
                       const std::string& fluid_sets = R"("water")") {
  return R"({ "usph_scene": 1, "dimension": 2, "spacing": 0.01, "kernel": "wendland_c2",
  "time": { "end": 0.5, "cfl": 0.4, "max_step": 0.001)" + (settle.empty() ? "" : ", \"settle\": " + settle) + R"( },
  "particle_sets": [ { "name": "water", "box": { "min": [0, 0], "max": [0.2, 0.2] } })" + extra_sets + R"( ],
  "behaviors": [
    { "type": "gravity", "particles": [)" + fluid_sets + R"(], "properties": { "acceleration": [0, -9.81] } },
    { "name": "water", "type": "fluid", "particles": [)" + fluid_sets + R"(],
      "properties": { "speed_of_sound": 20, "artificial_viscosity": 0.1, "viscosity": 0.0001 } },
    { "name": "tank", "type": "box_walls", "particles": [)" + fluid_sets + R"(],
      "properties": { "min": [0, 0], "max": [0.2, 0.3] } } ] })";
}

double max_speed(const engine::Simulation& sim, const char* set) {
  const auto s = test::sample(sim, set);
  return *std::max_element(s.speed.begin(), s.speed.end());
}

// Runs to the scene's end; the largest speed of the water at any step of the run, and at the end.
std::pair<double, double> run_clock(engine::Simulation& sim) {
  double largest = max_speed(sim, "water");
  while (sim.time() < sim.scene().end_time - 1e-9) {
    sim.step();
    largest = std::max(largest, max_speed(sim, "water"));
  }
  return {largest, max_speed(sim, "water")};
}

// RMS of the water's mean pressure per row of height s against rho g (H - y), H the top
// particle plus half a spacing, away from the side walls, two rows above the floor and three
// below the surface (as physics_hydrostatic, at one time rather than averaged over a second).
double hydrostatic_rms(const engine::Simulation& sim) {
  const auto w = test::sample(sim, "water");
  const double s = sim.scene().spacing;
  const double H = *std::max_element(w.y.begin(), w.y.end()) + 0.5 * s;
  std::vector<double> sum(100, 0.0);
  std::vector<int> count(100, 0);
  for (std::size_t i = 0; i < w.y.size(); ++i) {
    const int row = static_cast<int>(w.y[i] / s);
    if (w.x[i] < 2 * s || w.x[i] > 0.2 - 2 * s || row < 0 || row >= 100) continue;
    sum[row] += w.pressure[i];
    ++count[row];
  }
  double squared = 0;
  int rows = 0;
  for (int row = 2; row < 100; ++row) {
    const double y = (row + 0.5) * s;
    if (y > H - 3 * s || count[row] == 0) continue;
    const double error = sum[row] / count[row] - kRho * kG * (H - y);
    squared += error * error;
    ++rows;
  }
  REQUIRE(rows > 10);
  return std::sqrt(squared / rows);
}

// Positions and velocities of a set's particles by id.
std::map<int, std::array<float, 4>> by_id(const engine::Simulation& sim, int set) {
  const auto& p = sim.particles();
  const int pos = p.find(USPH_FIELD_POSITION), vel = p.find(USPH_FIELD_VELOCITY);
  const int32_t* ids = p.ints(p.find(USPH_FIELD_ID));
  const int32_t* sets = p.ints(p.find(USPH_FIELD_SET));
  std::map<int, std::array<float, 4>> out;
  for (uint32_t i = 0; i < p.size(); ++i)
    if (sets[i] == set) out[ids[i]] = {p.floats(pos, 0)[i], p.floats(pos, 1)[i], p.floats(vel, 0)[i], p.floats(vel, 1)[i]};
  return out;
}

}  // namespace

TEST_CASE("settling: a water column relaxed before t = 0 starts at rest and stays at rest") {
  const double scale = std::sqrt(kG * kDepth);  // the column's gravity-wave speed, 1.4 m/s
  auto settled_scene = test::load_scene(test::write_temp("settle_tank.json", tank_scene(R"({ "duration": 10.0, "tolerance": 0.001 })")));
  engine::Simulation settled(settled_scene.scene);
  const auto report = settled.settle();
  CHECK(settled.time() == 0);
  CHECK(settled.step_count() == 0);
  CHECK(report.steps > 0);
  CHECK(report.converged);  // the tolerance ended it
  CHECK(report.time < 10.0);
  CHECK(report.resets > 0);
  CHECK(max_speed(settled, "water") == 0);  // the clock starts with the settled particles at rest
  CHECK(report.max_speed < 1e-3 * scale);    // and they were at rest before: over the last tenth
  // Reported, not checked: the rest the fluid finds is its own discrete balance, whose pressure
  // is the fluid plugin's accuracy (physics_hydrostatic checks it), not the settling's.
  const double rms = hydrostatic_rms(settled);
  const auto [settled_largest, settled_end] = run_clock(settled);

  auto lattice_scene = test::load_scene(test::write_temp("lattice_tank.json", tank_scene("")));
  engine::Simulation lattice(lattice_scene.scene);
  const auto [lattice_largest, lattice_end] = run_clock(lattice);

  MESSAGE("settled in " << report.steps << " steps, " << report.time << " s, " << report.resets
                        << " kinetic-damping resets; max speed over its last tenth " << report.max_speed
                        << " m/s; pressure RMS error at t = 0: " << 100 * rms / (kRho * kG * kDepth) << "% of rho g H");
  MESSAGE("max speed at t = 0.5 s: settled " << settled_end << " m/s (largest over the run " << settled_largest
                                             << "), from the lattice " << lattice_end << " m/s (largest " << lattice_largest
                                             << "); sqrt(gH) = " << scale << " m/s");
  CHECK(settled_largest < 0.01 * scale);
  CHECK(lattice_end > 0.01 * scale);  // the check above tells the two starts apart
}

// The water settles while a drop above it, of an integrated set the settling does not list,
// is held: its positions do not change by a bit (gravity would pull it 0.2 m down), it starts
// with its scene velocity, and once the clock runs it moves.
TEST_CASE("settling holds the integrated sets it does not list") {
  const std::string drop = R"(, { "name": "drop", "box": { "min": [0.05, 0.24], "max": [0.15, 0.28] }, "velocity": [0.3, 0] })";
  auto loaded = test::load_scene(test::write_temp(
      "settle_hold.json", tank_scene(R"({ "duration": 0.2, "sets": ["water"] })", drop, R"("water", "drop")")));
  engine::Simulation sim(loaded.scene);
  const auto drop_before = by_id(sim, test::set_index(sim, "drop"));
  const auto water_before = by_id(sim, test::set_index(sim, "water"));
  sim.settle();
  const auto drop_after = by_id(sim, test::set_index(sim, "drop"));
  const auto water_after = by_id(sim, test::set_index(sim, "water"));
  REQUIRE(drop_after.size() == drop_before.size());
  int water_moved = 0;
  for (const auto& [id, before] : water_before) water_moved += water_after.at(id)[1] != before[1] ? 1 : 0;
  CHECK(water_moved > int(water_before.size()) / 2);  // the water did settle
  for (const auto& [id, before] : drop_before) {
    const auto& after = drop_after.at(id);
    CHECK(after[0] == before[0]);  // bit for bit
    CHECK(after[1] == before[1]);
    CHECK(after[2] == 0.3f);  // its scene velocity
    CHECK(after[3] == 0.0f);
  }
  sim.step();
  const auto drop_moving = by_id(sim, test::set_index(sim, "drop"));
  for (const auto& [id, before] : drop_before) CHECK(drop_moving.at(id)[0] > before[0]);
}
