// The timeline scenes of scenes/: behaviors faded and keyed, checked by their outcome.
#include "../support.hpp"
#include "measure.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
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

// Three fluids 3000 / 2000 / 1000 layered in a tank (number-density pressure force), settled;
// from 0.5 s to 1.5 s the bottom's rest density is keyed down to 1000 and the top's up to 3000,
// and Rayleigh-Taylor fingers carry them past each other and past the middle one.
TEST_CASE("densities (paper Fig. 5): keyed rest densities make the outer fluids trade places") {
  auto loaded = test::load_scene(test::scene_dir / "densities.json");
  engine::Simulation sim(loaded.scene);
  // At rest before the keys start (t < 0.5 s): in order, speeds of millimetres per second.
  while (sim.time() < 0.5) sim.step();
  const auto heights = [&] {
    return std::array<double, 3>{mean(test::sample(sim, "bottom").y), mean(test::sample(sim, "middle").y),
                                 mean(test::sample(sim, "top").y)};
  };
  const auto before = heights();
  CHECK(before[0] < before[1]);
  CHECK(before[1] < before[2]);
  double speed = 0;
  for (const char* set : {"bottom", "middle", "top"}) {
    const auto s = test::sample(sim, set);
    speed = std::max(speed, *std::max_element(s.speed.begin(), s.speed.end()));
  }
  CHECK(speed < 0.01 * std::sqrt(9.81 * 0.3));
  while (sim.time() < loaded.scene.end_time) sim.step();
  const auto after = heights();
  MESSAGE("centre of mass heights: bottom " << before[0] << " -> " << after[0] << " m, middle " << before[1] << " -> "
                                            << after[1] << " m, top " << before[2] << " -> " << after[2] << " m; speed "
                                            << speed << " m/s at 0.5 s");
  // Rayleigh-Taylor: the fluid made heavy sinks below the middle one, the one made light rises above it.
  CHECK(after[2] < after[1]);
  CHECK(after[1] < after[0]);
  // The fluid's masses follow the keyed rest density (mass = rest_density x volume).
  const auto top = test::sample(sim, "top");
  CHECK(top.mass[0] == doctest::Approx(3000 * 0.01 * 0.01).epsilon(1e-5));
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

// A block in the middle of a wide tank, its left half heated past 340 K within 0.05 s, its
// right half left at 293 K (scenes/temperature_fade.json). Each particle fades by its own
// temperature, so at the same time the hot side must run as water does and the cold side hold
// as honey does. References: the same scene all runny (water, nu = 1e-6) and all stiff (nu =
// 0.05). By symmetry the middle of either reference block is a wall for each half, as the held
// cold half is for the hot one, so the hot half's front should run as the water block's does
// (down to 0.7 of it: it turns runny only after 0.05 s); the cold half has no more head than
// the stiff block's half (up to 1.5 of its front). Water's front runs at ~2 sqrt(g H) (Ritter),
// honey's at Reynolds ~4 spreads as a viscous current (Huppert 1982: x ~ (g A^3 t / 3 nu)^(1/5),
// ~0.1 m in 0.3 s against ~0.5 m), so the cold front must stay under half the hot one.
TEST_CASE("temperature fade: the hot side runs like water while the cold side holds like honey") {
  auto fade = test::load_scene(test::scene_dir / "temperature_fade.json");
  auto runny = test::load_scene(test::scene_dir / "temperature_fade.json");
  auto stiff = test::load_scene(test::scene_dir / "temperature_fade.json");
  instance(runny.scene, "stiff").tracks[0].weight = engine::Curve::constant({0, 0, 0});
  instance(runny.scene, "runny").tracks[0].weight = engine::Curve::constant({1, 0, 0});
  instance(stiff.scene, "stiff").tracks[0].weight = engine::Curve::constant({1, 0, 0});
  instance(stiff.scene, "runny").tracks[0].weight = engine::Curve::constant({0, 0, 0});

  // Positions by id at the start and the end, and the end temperatures.
  struct Run {
    std::vector<double> x0, x, T;
  };
  const auto run = [](engine::SceneDesc& scene, const std::function<void(engine::Simulation&)>& at_check) {
    engine::Simulation sim(scene);
    Run r;
    const auto by_id = [&](const char* field, std::vector<double>& out) {
      const auto& p = sim.particles();
      const int f = p.find(field), id = p.find(USPH_FIELD_ID);
      REQUIRE(f >= 0);
      out.assign(p.size(), 0.0);
      for (uint32_t i = 0; i < p.size(); ++i) out[p.ints(id)[i]] = p.floats(f, 0)[i];
    };
    by_id(USPH_FIELD_POSITION, r.x0);
    bool checked = false;
    while (sim.time() < scene.end_time - 1e-9) {
      sim.step();
      // Once while the heated particles are between the keys (293 K + 1000 K/s x 0.03 s).
      if (!checked && sim.time() >= 0.03) at_check(sim), checked = true;
    }
    by_id(USPH_FIELD_POSITION, r.x);
    by_id("temperature", r.T);
    at_check(sim);
    return r;
  };
  // Every weight is the key curve at the particle's temperature, by hand: runny rises linearly
  // from 0 at 300 K to 1 at 340 K and holds beyond, stiff falls from 1 to 0.
  int between = 0;
  const auto check_weights = [&](engine::Simulation& sim) {
    sim.prepare();  // weights of the current temperatures
    const auto& p = sim.particles();
    const int temperature = p.find("temperature"), w_runny = p.find("weight_runny"), w_stiff = p.find("weight_stiff");
    const int set = p.find("set");
    for (uint32_t i = 0; i < p.size(); ++i) {
      if (p.ints(set)[i] != 0) continue;
      const double T = p.floats(temperature)[i];
      const double rising = T <= 300 ? 0.0 : T >= 340 ? 1.0 : (T - 300) / 40;
      const double falling = T <= 300 ? 1.0 : T >= 340 ? 0.0 : (340 - T) / 40;
      CAPTURE(T);
      CHECK(p.floats(w_runny)[i] == doctest::Approx(rising).epsilon(1e-5));
      CHECK(p.floats(w_stiff)[i] == doctest::Approx(falling).epsilon(1e-5));
      between += T > 300 && T < 340;
    }
  };
  const auto nothing = [](engine::Simulation&) {};
  const Run a = run(fade.scene, check_weights), water = run(runny.scene, nothing), honey = run(stiff.scene, nothing);

  // The fade's hot (fully runny, T > 340 K) and cold (fully stiff, T < 300 K) particles of the
  // block (set 0: ids 0..count-1).
  std::vector<int> hot, cold;
  const auto& block = fade.scene.sets[0];
  const double s = fade.scene.spacing;
  const int count = int(std::round((block.max[0] - block.min[0]) / s) * std::round((block.max[1] - block.min[1]) / s));
  for (int i = 0; i < count; ++i) {
    if (a.T[i] > 340) hot.push_back(i);
    if (a.T[i] < 300) cold.push_back(i);
  }
  // How far a group's outermost particle has gone past where the group's outermost began:
  // leftwards for the hot (left) half, rightwards for the cold one.
  const auto left_front = [](const Run& r, const std::vector<int>& ids) {
    double start = 1e9, now = 1e9;
    for (int i : ids) start = std::min(start, r.x0[i]), now = std::min(now, r.x[i]);
    return start - now;
  };
  const auto right_front = [](const Run& r, const std::vector<int>& ids) {
    double start = -1e9, now = -1e9;
    for (int i : ids) start = std::max(start, r.x0[i]), now = std::max(now, r.x[i]);
    return now - start;
  };
  const double hot_front = left_front(a, hot), cold_front = right_front(a, cold);
  const double water_front = left_front(water, hot), honey_front = right_front(honey, cold);
  MESSAGE(hot.size() << " hot, " << cold.size() << " cold particles at " << fade.scene.end_time << " s; fronts: hot "
                     << hot_front << " m (all water " << water_front << "), cold " << cold_front << " m (all honey "
                     << honey_front << ", all water " << right_front(water, cold) << ")");
  REQUIRE(hot.size() > 100);
  REQUIRE(cold.size() > 100);
  CHECK(honey_front < 0.5 * water_front);  // the references differ: the viscosities matter
  CHECK(hot_front > 0.7 * water_front);    // the hot side runs as water
  CHECK(cold_front < 1.5 * honey_front);   // the cold side holds as honey
  CHECK(cold_front < 0.5 * hot_front);     // at the same time
  MESSAGE(between << " particles weighed between the keys");
  CHECK(between > 100);
}
