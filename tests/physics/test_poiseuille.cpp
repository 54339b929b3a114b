// Poiseuille flow (Morris, Fox & Zhu 1997; scenes/poiseuille.json): fluid between plates L apart
// (y = 0 and y = L), periodic in x, started from rest by a body force F along x. The transient
// is the series
//   u(y, t) = F/(2ν) y (L - y) - Σ_n 4 F L² / (ν π³ (2n+1)³) sin((2n+1) π y / L) exp(-(2n+1)² π² ν t / L²)
// and the steady profile peaks at u_max = F L² / (8ν). The plates are box walls with the
// fluid's viscosity as wall friction (no-slip). Checked at two resolutions and at a tenfold
// viscosity (and force, so u_max is the same), with every time and the speed of sound scaled
// by the viscous time L²/ν: the same dimensionless flow must come out each time.
#include "../support.hpp"

#include <usph/standard_names.h>

#include <algorithm>

#include <cmath>
#include <numbers>
#include <vector>

using namespace usph;

namespace {

constexpr double kGap = 1e-3;  // L, m

struct Flow {
  double spacing, viscosity, force;
  double speed_of_sound() const { return 2.0 * viscosity / kGap; }  // Mach 0.08 at u_max
  double viscous_time() const { return kGap * kGap / viscosity; }
  double u_max() const { return force * kGap * kGap / (8 * viscosity); }
};

double series(const Flow& f, double y, double t) {
  const double pi = std::numbers::pi;
  double u = f.force / (2 * f.viscosity) * y * (kGap - y);
  for (int n = 0; n < 200; ++n) {
    const double k = 2 * n + 1;
    u -= 4 * f.force * kGap * kGap / (f.viscosity * pi * pi * pi * k * k * k) * std::sin(k * pi * y / kGap) *
         std::exp(-k * k * pi * pi * f.viscosity * t / (kGap * kGap));
  }
  return u;
}

struct Profile {
  std::vector<double> y, u;
};

Profile profile(const engine::Simulation& sim) {
  const auto& p = sim.particles();
  const float* y = p.floats(p.find(USPH_FIELD_POSITION), 1);
  const float* u = p.floats(p.find(USPH_FIELD_VELOCITY), 0);
  Profile out;
  for (uint32_t i = 0; i < p.size(); ++i) out.y.push_back(y[i]), out.u.push_back(u[i]);
  return out;
}

// Largest |u - series| over the particles, in units of u_max.
double profile_error(const Flow& f, const Profile& p, double t) {
  double worst = 0;
  for (std::size_t i = 0; i < p.y.size(); ++i) worst = std::max(worst, std::abs(p.u[i] - series(f, p.y[i], t)));
  return worst / f.u_max();
}

// Mean velocity of the two middle rows over the series' there: the measured u_max's ratio.
double centre_ratio(const Flow& f, const Profile& p, double t) {
  double measured = 0, expected = 0;
  for (std::size_t i = 0; i < p.y.size(); ++i)
    if (std::abs(p.y[i] - kGap / 2) < f.spacing) measured += p.u[i], expected += series(f, p.y[i], t);
  return measured / expected;
}

struct Result {
  std::vector<double> errors;  // at each intermediate time
  double steady_error = 0, steady_ratio = 0;
};

// Runs the scene with `f`, measuring at the dimensionless times tau (t = tau L²/ν) and at its end
// (tau = 0.8: the slowest transient mode is down to 4e-4 of u_max).
Result run(const Flow& f, const std::vector<double>& taus) {
  auto loaded = test::load_scene(test::scene_dir / "poiseuille.json");
  engine::SceneDesc& scene = loaded.scene;
  scene.spacing = f.spacing;
  scene.end_time = 0.8 * f.viscous_time();
  for (auto& b : scene.behaviors) {
    if (b.type_id == "gravity") b.properties["acceleration"] = {f.force, 0.0};
    if (b.type_id == "fluid") b.properties["viscosity"] = f.viscosity, b.properties["speed_of_sound"] = f.speed_of_sound();
    if (b.type_id == "box_walls") b.properties["wall_viscosity"] = f.viscosity;
  }
  engine::SceneErrors errors(scene.file);
  engine::resolve_behaviors(scene, *loaded.registry, errors);
  REQUIRE(errors.empty());
  engine::Simulation sim(scene);
  Result r;
  for (double tau : taus) {
    while (sim.time() < tau * f.viscous_time()) sim.step();
    r.errors.push_back(profile_error(f, profile(sim), sim.time()));
  }
  while (sim.time() < scene.end_time - 1e-12) sim.step();
  const Profile last = profile(sim);
  r.steady_error = profile_error(f, last, sim.time());
  r.steady_ratio = centre_ratio(f, last, sim.time());
  return r;
}

}  // namespace

TEST_CASE("poiseuille flow: transient and steady profile against the series solution") {
  const std::vector<double> taus = {0.05, 0.1, 0.2};
  const Flow flows[] = {
      {5e-5, 1e-6, 2e-4},    // the scene: 20 particles across the gap
      {2.5e-5, 1e-6, 2e-4},  // 40 across
      {5e-5, 1e-5, 2e-3},    // ten times the viscosity and force: ten times faster, same u_max
  };
  for (const Flow& f : flows) {
    const Result r = run(f, taus);
    MESSAGE("s = " << f.spacing << " m, nu = " << f.viscosity << " m^2/s, F = " << f.force << " m/s^2: profile error / u_max "
                   << r.errors[0] << ", " << r.errors[1] << ", " << r.errors[2] << " at t = 0.05, 0.1, 0.2 L^2/nu; steady "
                   << r.steady_error << ", centre u / series " << r.steady_ratio);
    // Tolerances: 3% of u_max for the profile and 2% for the centre (measured: profile 0.6-1.9%
    // at 20 particles across, 0.3-0.7% at 40; centre +1.2%, +0.3%, +1.6% for the three flows).
    // The error halves with the spacing: it is the walls' discretisation, not the transient.
    for (double e : r.errors) CHECK(e < 0.03);
    CHECK(r.steady_error < 0.03);
    CHECK(r.steady_ratio == doctest::Approx(1.0).epsilon(0.02));
  }
}
