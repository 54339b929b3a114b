// The timeline scenes of scenes/: behaviors faded and keyed, checked by their outcome.
#include "../support.hpp"
#include "measure.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>

using namespace usph;

namespace {

double mean(const std::vector<double>& v) { return std::accumulate(v.begin(), v.end(), 0.0) / double(v.size()); }

double front(const engine::Simulation& sim, const std::string& set) {
  const auto s = test::sample(sim, set);
  return *std::max_element(s.x.begin(), s.x.end());
}

engine::BehaviorInstanceDesc& instance(engine::SceneDesc& scene, const std::string& name) {
  for (auto& b : scene.behaviors)
    if (b.name == name) return b;
  FAIL("no instance " << name);
  throw;
}

}  // namespace

TEST_CASE("densities (paper Fig. 5): keyed rest densities make the outer fluids trade places") {
  auto loaded = test::load_scene(test::scene_dir / "densities.json");
  engine::Simulation sim(loaded.scene);
  // At rest before the keys start (t < 0.5 s): heavy below light.
  while (sim.time() < 0.5) sim.step();
  const double bottom_before = mean(test::sample(sim, "bottom").y), top_before = mean(test::sample(sim, "top").y);
  CHECK(bottom_before < top_before);
  while (sim.time() < loaded.scene.end_time) sim.step();
  const double bottom_after = mean(test::sample(sim, "bottom").y), top_after = mean(test::sample(sim, "top").y);
  MESSAGE("centre of mass heights: bottom " << bottom_before << " -> " << bottom_after << " m, top " << top_before
                                            << " -> " << top_after << " m");
  // Rayleigh-Taylor: the fluid made heavy sinks below the one made light.
  CHECK(top_after < bottom_after);
  // The fluid's masses follow the keyed rest density (mass = rest_density x volume).
  const auto top = test::sample(sim, "top");
  CHECK(top.mass[0] == doctest::Approx(1500 * 0.01 * 0.01).epsilon(1e-5));
}

TEST_CASE("water to honey: the front slows once honey dominates") {
  auto faded = test::load_scene(test::scene_dir / "water_to_honey.json");
  auto plain = test::load_scene(test::scene_dir / "water_to_honey.json");
  // The same scene without the fade: water all the way.
  instance(plain.scene, "water").tracks[0].weight = engine::Curve::constant({1, 0, 0});
  instance(plain.scene, "honey").tracks[0].weight = engine::Curve::constant({0, 0, 0});
  engine::Simulation a(faded.scene), b(plain.scene);
  // Front speed over the last 0.2 s of the fade, when honey dominates (weight 0.8 to 1).
  auto front_speed = [](engine::Simulation& sim) {
    while (sim.time() < 0.8) sim.step();
    const double x0 = front(sim, "column"), t0 = sim.time();
    while (sim.time() < 1.0) sim.step();
    return (front(sim, "column") - x0) / (sim.time() - t0);
  };
  const double speed_faded = front_speed(a), speed_plain = front_speed(b);
  MESSAGE("front speed over 0.8..1.0 s: " << speed_faded << " m/s with the fade, " << speed_plain << " m/s water only");
  // Honey (0.05 m^2/s, Reynolds number ~10 at this scale) must at least halve it.
  CHECK(speed_faded < 0.5 * speed_plain);
  CHECK(speed_plain > 0.5);  // the water front is still running then
  // The weights are keyed over time: at 1 s honey is at 1 and water at 0 on every particle.
  const auto& p = a.particles();
  const int honey = p.find("weight_honey"), water = p.find("weight_water"), set = p.find("set");
  for (uint32_t i = 0; i < p.size(); ++i) {
    if (p.ints(set)[i] != 0) continue;
    CHECK(p.floats(honey)[i] == doctest::Approx(1.0).epsilon(1e-5));
    CHECK(p.floats(water)[i] == doctest::Approx(0.0).epsilon(1e-5));
  }
}

TEST_CASE("temperature fade: weights follow each particle's temperature, not time") {
  auto loaded = test::load_scene(test::scene_dir / "temperature_fade.json");
  engine::Simulation sim(loaded.scene);
  while (sim.time() < loaded.scene.end_time) sim.step();
  sim.prepare();  // weights of the current temperatures
  const auto& p = sim.particles();
  const int temperature = p.find("temperature"), runny = p.find("weight_runny"), stiff = p.find("weight_stiff");
  const int set = p.find("set");
  const engine::Curve expected({300, 340}, {{0, 0, 0}, {1, 0, 0}}, engine::Interpolation::linear);
  int hot = 0, cold = 0;
  for (uint32_t i = 0; i < p.size(); ++i) {
    if (p.ints(set)[i] != 0) continue;
    const double T = p.floats(temperature)[i];
    CHECK(p.floats(runny)[i] == doctest::Approx(expected.scalar_at(T)).epsilon(1e-5));
    CHECK(p.floats(stiff)[i] == doctest::Approx(1 - expected.scalar_at(T)).epsilon(1e-5));
    hot += T > 340;
    cold += T < 300;
  }
  MESSAGE(hot << " particles hot (fully runny), " << cold << " cold (fully stiff) at the same time");
  CHECK(hot > 20);
  CHECK(cold > 20);
}
