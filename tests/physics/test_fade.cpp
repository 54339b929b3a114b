// Fading particles from one fluid instance to another keeps the pressure: the left half of a
// resting tank fades from `water` to `oil` (two instances of the fluid, viscosities 1e-6 and
// 1e-2 m^2/s, artificial viscosities 0.1 and 0.5) over 0.1 s, and the pressure field follows
// the run without the fade within 1% of rho g H throughout. Both runs settle first (time.settle),
// so what differs is the fade alone.
#include "../support.hpp"
#include "measure.hpp"

#include <usph/sdk.hpp>
#include <usph/standard_names.h>

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <string>

using namespace usph;

namespace {

constexpr double kDepth = 0.2, kRho0 = 1000, kG = 9.81;

// A tank of water in two halves; with `fade`, the left half goes from water to oil between 0.2
// and 0.3 s.
std::string scene_text(bool fade) {
  const char* properties = R"("properties": { "speed_of_sound": 20, "viscosity": 1e-6, "artificial_viscosity": 0.1 })";
  const std::string left_weight = fade ? R"("keys": [[0.2, 1], [0.3, 0]])" : R"("weight": 1)";
  const std::string twin = fade ? R"(,
    { "name": "oil", "type": "fluid", "tracks": [ { "particles": ["left"], "keys": [[0.2, 0], [0.3, 1]] } ],
      "properties": { "speed_of_sound": 20, "viscosity": 1e-2, "artificial_viscosity": 0.5 } })"
                                : "";
  return fmt::format(R"({{ "usph_scene": 1, "dimension": 2, "spacing": 0.01, "kernel": "cubic_spline",
  "time": {{ "end": 0.5, "cfl": 0.4, "max_step": 0.001, "settle": {{ "duration": 2 }} }}, "output": {{ "folder": "out/fade", "frame_rate": 10 }},
  "particle_sets": [
    {{ "name": "left", "box": {{ "min": [0, 0], "max": [0.1, {0}] }} }},
    {{ "name": "right", "box": {{ "min": [0.1, 0], "max": [0.2, {0}] }} }} ],
  "behaviors": [
    {{ "type": "gravity", "particles": ["left", "right"], "properties": {{ "acceleration": [0, -9.81] }} }},
    {{ "type": "box_walls", "particles": ["left", "right"], "properties": {{ "min": [0, 0], "max": [0.2, 0.3] }} }},
    {{ "name": "water", "type": "fluid", "tracks": [ {{ "particles": ["left"], {1} }}, {{ "particles": ["right"], "weight": 1 }} ], {2} }}{3} ] }})",
                     kDepth, left_weight, properties, twin);
}

// Pressure by particle id.
std::map<int, double> pressures(const engine::Simulation& sim) {
  const auto& p = sim.particles();
  const float* pressure = p.floats(p.find("pressure"));
  const int32_t* id = p.ints(p.find(USPH_FIELD_ID));
  std::map<int, double> out;
  for (uint32_t i = 0; i < p.size(); ++i) out[id[i]] = pressure[i];
  return out;
}

}  // namespace

TEST_CASE("fade between fluids: the pressure field does not jump") {
  auto reference = test::load_scene(test::write_temp("fade_reference.json", scene_text(false)));
  auto faded = test::load_scene(test::write_temp("fade.json", scene_text(true)));
  engine::Simulation a(reference.scene), b(faded.scene);
  const double p_bottom = kRho0 * kG * kDepth;
  double worst_rms = 0, worst_time = 0;
  while (a.time() < reference.scene.end_time) {
    a.step();
    b.step();
    REQUIRE(a.time() == b.time());
    const auto pa = pressures(a), pb = pressures(b);
    double squared = 0;
    for (const auto& [id, p] : pa) squared += (pb.at(id) - p) * (pb.at(id) - p);
    const double rms = std::sqrt(squared / pa.size()) / p_bottom;
    if (a.time() < 0.2) REQUIRE(rms == 0.0);  // identical until the fade starts
    if (rms > worst_rms) worst_rms = rms, worst_time = a.time();
  }
  MESSAGE("largest RMS pressure difference to the run without the fade: " << 100 * worst_rms << "% of rho g H at t = "
                                                                          << worst_time << " s");
  CHECK(worst_rms < 0.01);
}

namespace {

// Two halves of a tank compressed alike (rest volume 1.1 s^2, so the summation density is 10%
// over rest and the pressure uniform), no gravity; the left half's fluid weight is `left`.
std::string compressed_halves(double left) {
  return fmt::format(R"({{ "usph_scene": 1, "dimension": 2, "spacing": 0.01, "kernel": "cubic_spline",
  "time": {{ "end": 1e-5, "fixed_step": 1e-5 }}, "output": {{ "folder": "out/fade", "frame_rate": 10 }},
  "particle_sets": [
    {{ "name": "left", "box": {{ "min": [0, 0], "max": [0.1, 0.2] }}, "fields": {{ "volume": 1.1e-4 }} }},
    {{ "name": "right", "box": {{ "min": [0.1, 0], "max": [0.2, 0.2] }}, "fields": {{ "volume": 1.1e-4 }} }} ],
  "behaviors": [
    {{ "type": "box_walls", "particles": ["left", "right"], "properties": {{ "min": [0, 0], "max": [0.2, 0.2] }} }},
    {{ "name": "water", "type": "fluid", "tracks": [ {{ "particles": ["left"], "weight": {} }},
      {{ "particles": ["right"], "weight": 1 }} ], "properties": {{ "speed_of_sound": 20 }} }} ] }})",
                     left);
}

// Accelerations after one step, by id, of the right half's particles more than a support radius
// from the walls (where the pressure is uniform: the walls' dummies are at rest volume).
std::map<int, usph::Vec3> right_accelerations(double left) {
  auto loaded = test::load_scene(test::write_temp("halves.json", compressed_halves(left)));
  engine::Simulation sim(loaded.scene);
  sim.step();
  const auto& p = sim.particles();
  const int a = p.find(USPH_FIELD_ACCELERATION);
  const int32_t* id = p.ints(p.find(USPH_FIELD_ID));
  const int32_t* set = p.ints(p.find(USPH_FIELD_SET));
  const float* x = p.floats(p.find(USPH_FIELD_POSITION), 0);
  const float* y = p.floats(p.find(USPH_FIELD_POSITION), 1);
  const int right = test::set_index(sim, "right");
  const float h = 0.02f;
  std::map<int, usph::Vec3> out;
  for (uint32_t i = 0; i < p.size(); ++i)
    if (set[i] == right && x[i] < 0.2f - h && y[i] > h && y[i] < 0.2f - h)
      out[id[i]] = usph::Vec3(p.floats(a, 0)[i], p.floats(a, 1)[i], p.floats(a, 2)[i]);
  return out;
}

}  // namespace

// A neighbor whose fluid weight goes to 0 turns from a fluid neighbor into a solid one; at a
// uniform pressure the right half must feel no jump: the solid pushes with the mirrored
// pressure, as the fluid neighbor did. (With Akinci's unmirrored term, half the push, the
// right half's layer at the border is accelerated towards the left by p / (2 rho s).)
TEST_CASE("fade between fluids: a neighbor leaving the fluid pushes as before") {
  const auto fluid = right_accelerations(1e-6), solid = right_accelerations(0.0);
  const double rho = 1100.0, p = 1000.0 * 20.0 * 20.0 / 7.0 * (std::pow(1.1, 7) - 1.0);
  const double scale = p / (rho * 0.01);  // a one-sided push at this pressure
  double worst = 0;
  for (const auto& [id, a] : fluid) worst = std::max(worst, double((solid.at(id) - a).norm()));
  MESSAGE("largest change of the right half's acceleration: " << worst / scale << " of p / (rho s)");
  CHECK(worst < 0.01 * scale);
}
