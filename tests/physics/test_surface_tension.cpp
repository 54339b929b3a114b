// Surface and interface tension (plugins/surface_tension, plugins/interface_tension) against the
// Young–Laplace law: at rest the pressure inside a drop of radius R exceeds the pressure outside
// by sigma / R in 2D. Drops in weakly compressible SPH (rest density 1, speed of sound 30 m/s:
// pressures of a few pascals compress them by < 1.5%) come to rest under viscosity; the inner
// pressure is the mean over the particles within R/2 of the drop's centre, averaged over the last
// third of the run; outside, a free drop's is 0 and a drop in a bath is compared with the bath's
// mean at 1.5 R to 2.5 R.
//
// Tolerance 10% (the issue's). What it must absorb: the curvature and the colour band are a
// support of the tension's kernel wide (4 spacings, H / R = 0.16–0.24 here); the extrapolation of
// the curvature to the surface (csf.hpp) removes the first-order part of that (without it a free
// drop reads sigma / (R - H / 2): +13% at R = 17 spacings), what remains is the extrapolation's
// own error (Newton's step on the colour) and the compression, by which the rest-volume colour
// over-counts. Measured at two spacings, two radii and two tensions, so no one setting is tuned.
//
// The square drop is PySPH's (examples/surface_tension/square_droplet.py, after Morris 2000 and
// Adami, Hu & Adams 2010): a 0.3 m square, sigma = 1 N/m, rest density 1, relaxes to a circle of
// the same area, R = sqrt(0.09 / pi) = 0.1693 m. Round: the outer layer (farthest particle per 5
// degree sector, plus half a spacing) within 5% of R, where a square's corners lie 25% beyond it
// and its edges 11% inside; and its pressure sigma / R within 10%.
#include "../support.hpp"
#include "measure.hpp"

#include <usph/standard_names.h>

#include <fmt/format.h>

#include <algorithm>
#include <filesystem>
#include <vector>
#include <cmath>
#include <numbers>
#include <string>

using namespace usph;

namespace {

constexpr double kRestDensity = 1.0, kSound = 30.0;

struct Drop {
  double pressure = 0;       // mean over the particles within R/2 of the centre, time-averaged
  double outside = 0;        // the surrounding fluid's, at 1.5 R to 2.5 R (interface tension)
  double radius_min = 0, radius_max = 0;  // of the outer layer, plus half a spacing
  double max_speed = 0;
};

std::string fluid_behavior(const std::string& name, const std::string& sets, double viscosity) {
  return fmt::format(R"({{ "name": "{}", "type": "fluid", "particles": [{}],
      "properties": {{ "rest_density": {}, "speed_of_sound": {}, "viscosity": {} }} }})",
                     name, sets, kRestDensity, kSound, viscosity);
}

// Half the fluid's viscous bound 0.125 (h/2)^2 / nu (h = 2 s): at the bound itself the calibrated
// laminar term of a viscosity this high (a drop at rest density 1 needs it to come to rest) grows
// at the particle scale.
double viscous_step(double spacing, double viscosity) { return 0.0625 * spacing * spacing / viscosity; }

// A drop (`shape`: a sphere or box object) with a free surface under surface tension.
std::string free_drop_scene(double spacing, const std::string& shape, double sigma, double end, double viscosity) {
  return fmt::format(R"({{ "usph_scene": 1, "dimension": 2, "spacing": {0},
      "time": {{ "end": {1}, "max_step": {6} }},
      "particle_sets": [ {{ "name": "drop", {2}, "density": {3} }} ],
      "behaviors": [ {4},
        {{ "type": "surface_tension", "particles": ["drop"], "properties": {{ "surface_tension": {5} }} }} ] }})",
                     spacing, end, shape, kRestDensity, fluid_behavior("liquid", R"("drop")", viscosity), sigma,
                     viscous_step(spacing, viscosity));
}

// Statistics of set `name` about its centre of mass, over the particles within `inner` of it
// (pressure) and of the outer layer (radii).
struct Snapshot {
  double inner_pressure = 0, ring_pressure = 0, radius_min = 1e9, radius_max = 0, max_speed = 0;
};
Snapshot snapshot(const engine::Simulation& sim, const std::string& name, double radius,
                  const std::vector<std::string>& around = {}) {
  const auto drop = test::sample(sim, name);
  double cx = 0, cy = 0;
  for (std::size_t i = 0; i < drop.x.size(); ++i) cx += drop.x[i], cy += drop.y[i];
  cx /= drop.x.size(), cy /= drop.y.size();
  const double s = sim.scene().spacing;
  Snapshot out;
  double inner = 0;
  int inner_count = 0;
  std::vector<double> r(drop.x.size());
  for (std::size_t i = 0; i < drop.x.size(); ++i) {
    r[i] = std::hypot(drop.x[i] - cx, drop.y[i] - cy);
    if (r[i] < 0.5 * radius) inner += drop.pressure[i], ++inner_count;
    out.max_speed = std::max(out.max_speed, drop.speed[i]);
  }
  out.inner_pressure = inner / std::max(1, inner_count);
  // The outer layer: per angular sector, the farthest particle.
  constexpr int kSectors = 72;
  std::vector<double> farthest(kSectors, 0.0);
  for (std::size_t i = 0; i < drop.x.size(); ++i) {
    const double angle = std::atan2(drop.y[i] - cy, drop.x[i] - cx) + std::numbers::pi;
    const int k = std::min(kSectors - 1, int(angle / (2 * std::numbers::pi) * kSectors));
    farthest[k] = std::max(farthest[k], r[i]);
  }
  for (double f : farthest) out.radius_min = std::min(out.radius_min, f + 0.5 * s), out.radius_max = std::max(out.radius_max, f + 0.5 * s);
  double sum = 0;
  int count = 0;
  for (const std::string& set : around) {
    const auto bath = test::sample(sim, set);
    for (std::size_t i = 0; i < bath.x.size(); ++i) {
      const double rb = std::hypot(bath.x[i] - cx, bath.y[i] - cy);
      if (rb > 1.5 * radius && rb < 2.5 * radius) sum += bath.pressure[i], ++count;
      out.max_speed = std::max(out.max_speed, bath.speed[i]);
    }
  }
  out.ring_pressure = sum / std::max(1, count);
  return out;
}

Drop relax_file(const std::filesystem::path& file, double radius, const std::vector<std::string>& around = {}) {
  auto loaded = test::load_scene(file);
  engine::Simulation sim(loaded.scene);
  const double end = loaded.scene.end_time, average_from = end * 2.0 / 3.0;
  Drop d;
  int samples = 0;
  while (sim.time() < end - 1e-9) {
    sim.step();
    if (sim.time() < average_from || sim.step_count() % 10 != 0) continue;
    const Snapshot s = snapshot(sim, "drop", radius, around);
    d.pressure += s.inner_pressure, d.outside += s.ring_pressure, ++samples;
  }
  REQUIRE(samples > 0);
  d.pressure /= samples, d.outside /= samples;
  const Snapshot last = snapshot(sim, "drop", radius, around);
  d.radius_min = last.radius_min, d.radius_max = last.radius_max, d.max_speed = last.max_speed;
  return d;
}

Drop relax(const std::string& scene_text, const std::string& name, double radius, const std::vector<std::string>& around = {}) {
  return relax_file(test::write_temp(name, scene_text), radius, around);
}


constexpr double kViscosity = 0.05;  // m^2/s: the drops come to rest within 0.3 s

// The square of PySPH's case: side 0.3 m centred at (0.5, 0.5); a circle of its area.
const std::string kSquare = R"("box": { "min": [0.35, 0.35], "max": [0.65, 0.65] })";
const double kSquareRadius = std::sqrt(0.09 / std::numbers::pi);  // 0.1693 m

void check_laplace(const Drop& d, double sigma, double radius, double tolerance) {
  const double expected = sigma / radius, error = (d.pressure - d.outside) / expected - 1;
  MESSAGE("inner pressure " << d.pressure << " Pa, outside " << d.outside << " Pa, sigma / R " << expected << " Pa: "
                            << error * 100 << "%; outer layer at " << d.radius_min << ".." << d.radius_max
                            << " m; largest speed " << d.max_speed << " m/s");
  CHECK(std::abs(error) < tolerance);
}

// A drop of fluid "drop" in a periodic bath of fluid "bath" (0.6 m square, the drop PySPH's square),
// both at rest density 1, under interface tension. The bath is four boxes around the drop (sets
// cannot overlap), joined into one fluid by the `fluid` property.
std::string bath_scene(double spacing, double sigma, double end) {
  const std::string bath_sets = R"("bath_bottom", "bath_top", "bath_left", "bath_right")";
  return fmt::format(R"({{ "usph_scene": 1, "dimension": 2, "spacing": {0}, "periodic": [true, true],
      "domain": {{ "min": [0.2, 0.2], "max": [0.8, 0.8] }},
      "time": {{ "end": {1}, "max_step": {2} }},
      "particle_sets": [ {{ "name": "drop", {3}, "density": {4} }},
        {{ "name": "bath_bottom", "box": {{ "min": [0.2, 0.2], "max": [0.8, 0.35] }}, "density": {4} }},
        {{ "name": "bath_top", "box": {{ "min": [0.2, 0.65], "max": [0.8, 0.8] }}, "density": {4} }},
        {{ "name": "bath_left", "box": {{ "min": [0.2, 0.35], "max": [0.35, 0.65] }}, "density": {4} }},
        {{ "name": "bath_right", "box": {{ "min": [0.65, 0.35], "max": [0.8, 0.65] }}, "density": {4} }} ],
      "behaviors": [ {5},
        {{ "name": "drop_tension", "type": "interface_tension", "particles": ["drop"],
           "properties": {{ "interface_tension": {6} }} }},
        {{ "name": "bath_tension", "type": "interface_tension", "particles": [{7}],
           "properties": {{ "interface_tension": {6}, "fluid": "bath_bottom" }} }} ] }})",
                     spacing, end, viscous_step(spacing, kViscosity), kSquare, kRestDensity,
                     fluid_behavior("liquid", std::string(R"("drop", )") + bath_sets, kViscosity), sigma, bath_sets);
}

}  // namespace

// R = 0.1693 m, sigma = 1 N/m at two spacings (R = 17 and 25 spacings), each a test of its own.
void check_circular_drop(double spacing, double viscosity, double end) {
  const std::string shape = fmt::format(R"("sphere": {{ "center": [0.5, 0.5], "radius": {} }})", kSquareRadius);
  const Drop d = relax(free_drop_scene(spacing, shape, 1.0, end, viscosity), "laplace_drop.json", kSquareRadius);
  check_laplace(d, 1.0, kSquareRadius, 0.10);
}

TEST_CASE("surface tension: Laplace pressure sigma / R of a circular drop at spacing 0.01 m") {
  check_circular_drop(0.01, kViscosity, 0.3);
}

TEST_CASE("surface tension: Laplace pressure sigma / R of a circular drop at spacing 0.0067 m") {
  check_circular_drop(0.00666667, 0.03, 0.35);  // less viscous: its stable step is then the acoustic one
}

// Another radius and tension: R = 0.25 m, sigma = 0.5 N/m (sigma / R = 2 Pa against 5.9 Pa).
TEST_CASE("surface tension: Laplace pressure at another radius and tension") {
  const double radius = 0.25, sigma = 0.5;
  const std::string shape = fmt::format(R"("sphere": {{ "center": [0.5, 0.5], "radius": {} }})", radius);
  const Drop d = relax(free_drop_scene(0.01, shape, sigma, 0.4, kViscosity), "laplace_drop_wide.json", radius);
  check_laplace(d, sigma, radius, 0.10);
}

// PySPH's square drop with a free surface (scenes/droplet.json: s = 0.01 m, rest density 1, speed of
// sound 30 m/s, viscosity 0.05 m^2/s): round within 5% of R = 0.1693 m (a square's corners
// lie 25% beyond it), with the Laplace pressure within 10%.
TEST_CASE("surface tension: a square drop relaxes to a circle of its area (scenes/droplet.json)") {
  const Drop d = relax_file(test::scene_dir / "droplet.json", kSquareRadius);
  check_laplace(d, 1.0, kSquareRadius, 0.10);
  CHECK(d.radius_min > 0.95 * kSquareRadius);
  CHECK(d.radius_max < 1.05 * kSquareRadius);
  CHECK(d.max_speed < 0.05);  // at rest: the capillary speed sqrt(sigma / (rho R)) is 2.4 m/s
}

// PySPH's case itself: the square drop in another fluid of the same density (periodic box). Both
// sides carry the force, so the band straddles the interface and the jump is sigma / R to
// O((h / R)^2); 10% as for the free surface.
TEST_CASE("interface tension: a square drop in another fluid relaxes to a circle with the Laplace jump") {
  const Drop d = relax(bath_scene(0.01, 1.0, 0.4), "square_drop_in_bath.json", kSquareRadius,
                       {"bath_bottom", "bath_top", "bath_left", "bath_right"});
  check_laplace(d, 1.0, kSquareRadius, 0.10);
  CHECK(d.radius_min > 0.95 * kSquareRadius);
  CHECK(d.radius_max < 1.05 * kSquareRadius);
}

// Bad input that only the first step can see: a `fluid` that names no particle set. The error
// names the pass, the scene's instances of the behavior (file and JSON pointer) and the sets.
TEST_CASE("interface tension: a fluid naming no particle set is refused with its place") {
  const auto file = test::write_temp("unknown_fluid.json", R"({ "dimension": 2, "spacing": 0.01,
    "particle_sets": [ { "name": "drop", "sphere": { "center": [0.5, 0.5], "radius": 0.05 } },
                       { "name": "bath", "box": { "min": [0.6, 0.4], "max": [0.7, 0.6] } } ],
    "behaviors": [ { "type": "fluid", "particles": ["drop", "bath"] },
                   { "type": "interface_tension", "particles": ["bath"], "properties": { "fluid": "bsth" } } ] })");
  const std::string message = test::first_step_error(file);
  CAPTURE(message);
  CHECK(message.find("pass 'identify' of behavior 'interface_tension'") != std::string::npos);
  CHECK(message.find(file.string() + ":/behaviors/1") != std::string::npos);
  CHECK(message.find("property 'fluid' is 'bsth', which names no particle set of the scene (sets: drop, bath)") !=
        std::string::npos);
}

// ---- the capillary time step (Brackbill, Kothe & Zemach 1992, eq. 61) ------------------------

namespace {

// dt <= sqrt(rho_avg s^3 / (2 pi sigma)): a free surface's rho_avg is half the liquid's (its
// vapour weighs nothing), an interface's the mean of its two fluids'.
double capillary_bound(double rho_avg, double spacing, double sigma) {
  return std::sqrt(rho_avg * spacing * spacing * spacing / (2 * std::numbers::pi * sigma));
}

// A drop of rest density 1 at s = 0.01 m under tension sigma (more properties of the tension in
// `extra`); the fluid's own bound is the acoustic 0.2 h / c = 1.33e-4 s (its viscous one 2.5e-3 s).
// The capillary bound takes the density from the particles (mass / volume).
std::string capillary_drop_scene(double sigma, const std::string& step, const std::string& extra = "") {
  return fmt::format(R"({{ "usph_scene": 1, "dimension": 2, "spacing": 0.01, "time": {{ "end": 0.01, {0} }},
      "particle_sets": [ {{ "name": "drop", "sphere": {{ "center": [0.5, 0.5], "radius": 0.1 }}, "density": 1 }} ],
      "behaviors": [ {{ "name": "liquid", "type": "fluid", "particles": ["drop"],
                       "properties": {{ "rest_density": 1, "speed_of_sound": 30, "viscosity": 0.005 }} }},
        {{ "name": "tension", "type": "surface_tension", "particles": ["drop"],
           "properties": {{ "surface_tension": {1}{2} }} }} ] }})",
                     step, sigma, extra);
}

double first_step(const std::string& scene, const std::string& name) {
  auto loaded = test::load_scene(test::write_temp(name, scene));
  engine::Simulation sim(loaded.scene);
  sim.step();
  return sim.last_dt();
}

}  // namespace

TEST_CASE("surface tension: the capillary step bounds the time step where it is below the fluid's") {
  const double acoustic = 0.2 * 0.02 / 30;
  // sigma = 10 N/m: the capillary step 8.9e-5 s is below the acoustic one; the engine takes it.
  const double strong = capillary_bound(0.5, 0.01, 10);
  REQUIRE(strong < 0.9 * acoustic);
  const double dt = first_step(capillary_drop_scene(10, R"("max_step": 0.001)"), "capillary_strong.json");
  MESSAGE("sigma 10 N/m: step " << dt << " s, capillary bound " << strong << " s, acoustic " << acoustic << " s");
  CHECK(dt == doctest::Approx(strong).epsilon(1e-5));
  // sigma = 0.1 N/m: the capillary step 8.9e-4 s is above the acoustic one, which stays the step.
  REQUIRE(capillary_bound(0.5, 0.01, 0.1) > acoustic);
  CHECK(first_step(capillary_drop_scene(0.1, R"("max_step": 0.001)"), "capillary_weak.json") ==
        doctest::Approx(acoustic).epsilon(1e-5));
}

// Scenes written for surface_tension 1.1 gave the liquid's density as `liquid_density`: still
// accepted, no longer used (the particles' own density bounds the step, whatever it says).
TEST_CASE("surface tension: the deprecated liquid_density loads and does not change the step") {
  const double strong = capillary_bound(0.5, 0.01, 10);
  const double dt = first_step(capillary_drop_scene(10, R"("max_step": 0.001)", R"(, "liquid_density": 1000)"),
                               "capillary_deprecated.json");
  CHECK(dt == doctest::Approx(strong).epsilon(1e-5));
}

TEST_CASE("surface tension: a fixed step above the capillary step is refused, naming it") {
  // 1e-4 s: within the fluid's acoustic step (1.33e-4 s), above the capillary one (8.9e-5 s).
  const auto file = test::write_temp("capillary_fixed.json", capillary_drop_scene(10, R"("fixed_step": 0.0001)"));
  auto loaded = test::load_scene(file);
  engine::Simulation sim(loaded.scene);
  const auto message = sim.unstable_fixed_step();
  REQUIRE(message);
  CAPTURE(*message);
  const double bound = std::floor(capillary_bound(0.5, 0.01, 10) * 1e7) / 1e7;  // the message's three digits
  CHECK(message->find(fmt::format("{}:/time/fixed_step: 0.0001 s is above the stable step {:.3g} s of behavior "
                                  "'tension' (surface_tension, /behaviors/1)",
                                  file.string(), bound)) != std::string::npos);
  CHECK_THROWS_AS(sim.step(), engine::SimulationError);
}

// Interface tension: each particle's own density and tension; the smallest holds for every
// interface ((rho_a + rho_b) / (sigma_a + sigma_b) is at least the smaller of the two ratios).
TEST_CASE("interface tension: the capillary step of the lighter fluid bounds the time step") {
  const auto scene = R"({ "usph_scene": 1, "dimension": 2, "spacing": 0.01, "time": { "end": 0.01, "max_step": 0.001 },
      "particle_sets": [ { "name": "drop", "sphere": { "center": [0.5, 0.5], "radius": 0.1 }, "density": 1 },
                         { "name": "bath", "box": { "min": [0.2, 0.2], "max": [0.35, 0.8] }, "density": 3 } ],
      "behaviors": [ { "name": "light", "type": "fluid", "particles": ["drop"],
                       "properties": { "rest_density": 1, "speed_of_sound": 30, "viscosity": 0.005 } },
        { "name": "heavy", "type": "fluid", "particles": ["bath"],
          "properties": { "rest_density": 3, "speed_of_sound": 30, "viscosity": 0.005 } },
        { "name": "light_tension", "type": "interface_tension", "particles": ["drop"],
          "properties": { "interface_tension": 10 } },
        { "name": "heavy_tension", "type": "interface_tension", "particles": ["bath"],
          "properties": { "interface_tension": 10 } } ] })";
  const double expected = capillary_bound(1, 0.01, 10);  // 1.26e-4 s, below the acoustic 1.33e-4 s
  REQUIRE(expected < 0.2 * 0.02 / 30);
  CHECK(first_step(scene, "capillary_interface.json") == doctest::Approx(expected).epsilon(1e-5));
}
