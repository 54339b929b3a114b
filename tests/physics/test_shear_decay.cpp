// Shear waves between two walls (scenes/shear_decay.json: a 2 m x 0.2 m channel full of
// fluid, box walls, no gravity). u_x = U sin(k y), k = 2 pi / H, vanishes on both walls: it is
// the no-slip wave, and decays as exp(-nu k² t) when the walls hold the fluid (wall_viscosity =
// the fluid's viscosity). u_x = U cos(k y) has no shear at the walls: the free-slip wave, with
// the same decay between frictionless walls. So the wall friction is right when the sine wave
// with friction decays as the cosine wave without, and both as the bulk viscosity predicts.
//
// The bulk: the fluid's Morris/Monaghan laminar term on a lattice at support radius 2 spacings
// gives 65% of nu k² for this wave in 2D (the discrete sum, computed below from the kernel
// alone, against the continuum's 100%); so the prediction is exp(-c nu k² t) with that c.
#include "../support.hpp"
#include "measure.hpp"

#include <usph/kernels.hpp>

#include <cmath>
#include <numbers>

using namespace usph;

namespace {

constexpr double kHeight = 0.2, kSpeed = 0.05, kViscosity = 0.01;
const double kWave = 2 * std::numbers::pi / kHeight;

// The laminar term's share of the true Laplacian for u = cos(k y) on the square lattice of
// spacing s at support radius h: sum_j 2 (d + 2) F(r) (1 - cos(k y_j)) x_j² / (r² + 0.01 h²) s²,
// over -k² (2D).
double lattice_share(double s, double h) {
  const usph::CubicSplineKernel W(static_cast<float>(h), 2);
  double sum = 0;
  for (int i = -3; i <= 3; ++i)
    for (int j = -3; j <= 3; ++j) {
      const double x = i * s, y = j * s, r2 = x * x + y * y;
      if (r2 == 0 || r2 >= h * h) continue;
      sum += 8 * W.gradient_factor(static_cast<float>(std::sqrt(r2))) * (1 - std::cos(kWave * y)) * x * x /
             (r2 + 0.01 * h * h) * s * s;
    }
  return sum / (-kWave * kWave);
}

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

TEST_CASE("shear decay: box walls with wall friction hold the fluid no-slip") {
  const auto sine = [](double a) { return std::sin(a); };
  const auto cosine = [](double a) { return std::cos(a); };
  auto loaded = test::load_scene(test::scene_dir / "shear_decay.json");
  const double share = lattice_share(loaded.scene.spacing, loaded.scene.support_radius());
  const double t = loaded.scene.end_time, predicted = std::exp(-share * kViscosity * kWave * kWave * t);
  const double no_slip = remaining(sine, kViscosity), free_slip = remaining(cosine, 0.0);
  const double sine_frictionless = remaining(sine, 0.0);
  MESSAGE("after " << t << " s: sine with wall friction " << no_slip << ", cosine without " << free_slip
                   << ", sine without " << sine_frictionless << "; predicted " << predicted << " (lattice share "
                   << share << ")");
  const auto rate = [&](double left) { return -std::log(left) / t; };
  // Tolerance: 5% of the decay rate (the two measured waves agree within 0.5%, and with the
  // lattice prediction within 2%; the wave's own compressibility at Mach 0.01 is negligible).
  CHECK(rate(no_slip) == doctest::Approx(rate(free_slip)).epsilon(0.05));
  CHECK(rate(no_slip) == doctest::Approx(rate(predicted)).epsilon(0.05));
  CHECK(rate(free_slip) == doctest::Approx(rate(predicted)).epsilon(0.05));
  // Without friction the sine wave's walls carry no shear stress: it decays far more slowly.
  CHECK(rate(sine_frictionless) < 0.85 * rate(predicted));
}
