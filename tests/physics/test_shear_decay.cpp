// Shear waves between two walls (scenes/shear_decay.json: a 2 m x 0.2 m channel full of
// fluid, box walls, no gravity). u_x = U sin(k y), k = 2 pi / H, vanishes on both walls: it is
// the no-slip wave, and decays as exp(-nu k² t) when the walls hold the fluid (wall_viscosity =
// the fluid's viscosity). u_x = U cos(k y) has no shear at the walls: the free-slip wave, with
// the same decay between frictionless walls. Both check the keyed viscosity acts as keyed: the
// fluid's laminar term is calibrated on its rest lattice (usph::laminar_factor; uncalibrated,
// its discrete sum gives 65% of the decay rate at h = 2 s), and the walls' friction with it.
#include "../support.hpp"
#include "measure.hpp"

#include <cmath>
#include <numbers>

using namespace usph;

namespace {

constexpr double kHeight = 0.2, kSpeed = 0.05, kViscosity = 0.01;
const double kWave = 2 * std::numbers::pi / kHeight;

// The wave's amplitude: u_x projected on the mode, over the middle metre of the channel (the
// end walls are 0.5 m away; the wave carries no net flow towards them).
template <class Mode>
double amplitude(const engine::Simulation& sim, Mode mode) {
  const auto& p = sim.particles();
  const float* x = p.floats(p.find(USPH_FIELD_POSITION), 0);
  const float* y = p.floats(p.find(USPH_FIELD_POSITION), 1);
  const float* u = p.floats(p.find(USPH_FIELD_VELOCITY), 0);
  double projection = 0, norm = 0;
  for (uint32_t i = 0; i < p.size(); ++i) {
    if (x[i] < 0.5 || x[i] > 1.5) continue;
    const double m = mode(kWave * y[i]);
    projection += u[i] * m, norm += m * m;
  }
  return projection / norm;
}

// What is left of the wave after the scene's 0.05 s.
template <class Mode>
double remaining(Mode mode, double wall_viscosity) {
  auto loaded = test::load_scene(test::scene_dir / "shear_decay.json");
  for (auto& b : loaded.scene.behaviors)
    if (b.type_id == "box_walls") b.properties["wall_viscosity"] = wall_viscosity;
  engine::SceneErrors errors(loaded.scene.file);
  engine::resolve_behaviors(loaded.scene, *loaded.registry, errors);
  REQUIRE(errors.empty());
  engine::Simulation sim(loaded.scene);
  auto& p = sim.particles();
  float* u = p.floats(p.find(USPH_FIELD_VELOCITY), 0);
  const float* y = p.floats(p.find(USPH_FIELD_POSITION), 1);
  for (uint32_t i = 0; i < p.size(); ++i) u[i] = static_cast<float>(kSpeed * mode(kWave * y[i]));
  const double start = amplitude(sim, mode);
  while (sim.time() < loaded.scene.end_time - 1e-9) sim.step();
  return amplitude(sim, mode) / start;
}

}  // namespace

TEST_CASE("shear decay: the viscosity acts as keyed; box walls with wall friction are no-slip") {
  const auto sine = [](double a) { return std::sin(a); };
  const auto cosine = [](double a) { return std::cos(a); };
  auto loaded = test::load_scene(test::scene_dir / "shear_decay.json");
  const double t = loaded.scene.end_time, predicted = std::exp(-kViscosity * kWave * kWave * t);
  const double no_slip = remaining(sine, kViscosity), free_slip = remaining(cosine, 0.0);
  const double sine_frictionless = remaining(sine, 0.0);
  MESSAGE("after " << t << " s: sine with wall friction " << no_slip << ", cosine without " << free_slip
                   << ", sine without " << sine_frictionless << "; exp(-nu k^2 t) = " << predicted);
  const auto rate = [&](double left) { return -std::log(left) / t; };
  // Tolerance: 5% of the decay rate (measured: within 1% for both waves at every SIMD path; the
  // wave's own compressibility at Mach 0.01 is negligible; the uncalibrated term is 35% off).
  CHECK(rate(no_slip) == doctest::Approx(rate(predicted)).epsilon(0.05));
  CHECK(rate(free_slip) == doctest::Approx(rate(predicted)).epsilon(0.05));
  // Without friction the sine wave's walls carry no shear stress: it decays far more slowly.
  CHECK(rate(sine_frictionless) < 0.85 * rate(predicted));
}
