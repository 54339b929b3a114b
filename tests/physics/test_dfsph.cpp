// dfsph (divergence-free SPH, Bender & Koschier 2015/2017): a hydrostatic column against
// p = rho0 g (H - y), blending by weight, and dam breaks in 2D (wall particles) and 3D (box walls) against Martin &
// Moyce (1952) with the density held within 1% of rest at every step while the steps are at
// least 5x the weakly compressible fluid's; and the same dam breaks with the warm start.
#include "../support.hpp"
#include "measure.hpp"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>

using namespace usph;

namespace {

struct Point {
  double T, Z;
};

// Martin & Moyce (1952), column with height / width = 2 (their Table 2 / Fig. for n^2 = 2), as
// tests/physics/test_dam_break.cpp uses them.
const Point kMartinMoyce[] = {{0.84, 1.22}, {1.43, 1.67}, {1.98, 2.33}, {2.51, 3.00}, {2.98, 3.67}};

// The density error of the water at the start of the step just run (the summation density the
// step's solve began from): the mean compression over rest density — the quantity the solve's
// tolerance bounds (Bender & Koschier's average density error) — and the largest of a particle.
struct DensityError {
  double mean = 0, largest = 0;
};
DensityError density_error(const test::SetSample& water, double rho0) {
  DensityError e;
  for (double rho : water.density) {
    const double over = std::max(rho / rho0 - 1, 0.0);
    e.mean += over;
    e.largest = std::max(e.largest, over);
  }
  e.mean /= double(water.density.size());
  return e;
}

// The weakly compressible fluid's step on the same dam break (scenes/dam_break.json): its first
// step, at rest, is its acoustic bound 0.2 h / c.
double wcsph_step() {
  auto loaded = test::load_scene(test::scene_dir / "dam_break.json");
  engine::Simulation sim(loaded.scene);
  sim.step();
  return sim.last_dt();
}

// Runs a dam break of column width a = 0.2 m (height 2a) to T = t sqrt(2 g / a) = 3.1 and checks
// the front, the density error at every step and the step size. Returns the density solve's
// rounds per step.
// Which path the rounds take: over the density pass's records everywhere, or, where a batch's
// neighbors outnumber the records' pool, over the direct sums for some particles too.
enum class Records { everywhere, partly };
double check_dam_break(const std::filesystem::path& scene, Records records = Records::everywhere) {
  auto loaded = test::load_scene(scene);
  const double a = 0.2, g = 9.81, rho0 = 1000, s = loaded.scene.spacing;
  const double time_scale = std::sqrt(2 * g / a);
  engine::Simulation sim(loaded.scene);
  sim.step();  // masses are set in the first STATE pass

  std::vector<Point> front;
  DensityError worst;
  double step_sum = 0;
  uint64_t steps = 0;
  // The transient start of each particle's records, as each step leaves it (-1: none kept).
  const int record_start = sim.particles().find("dfsph_record_start");
  REQUIRE(record_start >= 0);
  const int water_set = test::set_index(sim, "water");
  std::size_t particle_steps = 0, direct = 0;
  while (sim.time() * time_scale < 3.1) {
    sim.step();
    step_sum += sim.last_dt(), ++steps;
    const int32_t* starts = sim.particles().ints(record_start);
    const int32_t* sets = sim.particles().ints(sim.particles().find(USPH_FIELD_SET));
    for (uint32_t i = 0; i < sim.particles().size(); ++i)
      if (sets[i] == water_set) ++particle_steps, direct += starts[i] < 0 ? 1 : 0;
    const auto water = test::sample(sim, "water");
    const DensityError e = density_error(water, rho0);
    worst.mean = std::max(worst.mean, e.mean);
    worst.largest = std::max(worst.largest, e.largest);
    front.push_back({sim.time() * time_scale, (*std::max_element(water.x.begin(), water.x.end()) + 0.5 * s) / a});
  }

  // Front: as tests/physics/test_dam_break.cpp measures it — after the best time shift dT in
  // [0, 0.4] (Martin & Moyce's gate took time to lift), every point within 5% of Z.
  auto simulated_Z = [&](double T) {
    const auto it = std::lower_bound(front.begin(), front.end(), T, [](const Point& p, double t) { return p.T < t; });
    return it == front.end() ? front.back().Z : it->Z;
  };
  auto worst_error = [&](double shift) {
    double e = 0;
    for (const Point& reference : kMartinMoyce)
      e = std::max(e, std::abs(simulated_Z(reference.T - shift) - reference.Z) / reference.Z);
    return e;
  };
  double best_shift = 0, best_error = worst_error(0);
  for (double shift = 0; shift <= 0.6; shift += 0.01)
    if (worst_error(shift) < best_error) best_error = worst_error(shift), best_shift = shift;
  for (const Point& reference : kMartinMoyce)
    MESSAGE("T = " << reference.T << ": Z = " << simulated_Z(reference.T - best_shift) << " shifted by " << best_shift
                   << " (Martin & Moyce " << reference.Z << ")");
  CHECK(best_shift <= 0.4);
  CHECK(best_error <= 0.05);

  // Density: the issue's 1% at every step for the mean compression (the solve's own measure,
  // tolerance 0.1%); the largest particle's is reported.
  const double mean_step = step_sum / double(steps), wcsph = wcsph_step();
  MESSAGE(steps << " steps, mean " << mean_step << " s = " << mean_step / wcsph << "x WCSPH's " << wcsph
                << " s; worst mean compression " << 100 * worst.mean << "%, worst particle " << 100 * worst.largest << "%");
  CHECK(worst.mean < 0.01);
  CHECK(mean_step >= 5 * wcsph);
  test::check_fluid_mass(sim, "water", rho0);
  MESSAGE("direct sums on " << 100.0 * double(direct) / double(particle_steps) << "% of particle-steps");
  if (records == Records::everywhere) CHECK(direct == 0);
  else CHECK(direct >= particle_steps / 100);
  for (const auto& stats : sim.iteration_stats())
    if (stats.iteration == "density_solve") return double(stats.rounds) / double(stats.steps);
  FAIL("no density solve ran");
  return 0;
}

// The scene (a file of scenes/ with no paths in it) as `edit` changes it, written as `name`.
template <class Edit>
std::filesystem::path edited(const char* scene, const std::string& name, const Edit& edit) {
  std::ifstream in(test::scene_dir / scene);
  nlohmann::json j = nlohmann::json::parse(in);
  edit(j);
  return test::write_temp(name, j.dump());
}

// The scene with dfsph's warm_start set.
std::filesystem::path with_warm_start(const char* scene, double share) {
  return edited(scene, fmt::format("warm_start_{}", scene), [&](nlohmann::json& j) {
    for (auto& behavior : j.at("behaviors"))
      if (behavior.at("type") == "dfsph") behavior["properties"]["warm_start"] = share;
  });
}

}  // namespace

TEST_CASE("dfsph dam break 2D: Martin & Moyce front, density within 1%, steps 5x WCSPH's") {
  check_dam_break(test::scene_dir / "dam_break_dfsph.json");
}

TEST_CASE("dfsph dam break 3D: Martin & Moyce front, density within 1%, steps 5x WCSPH's") {
  check_dam_break(test::scene_dir / "dam_break_3d_dfsph.json");
}

// At 2.5 spacings of support a 3D particle in the bulk has about 80 neighbors, more than the
// records' pool holds (48 a particle on its batch's average): where the block is whole, its
// particles take the direct sums over their lists, the path the records stand in for; where it
// has spread, records again. The same physics must come out of the mix.
TEST_CASE("dfsph dam break 3D at 2.5 spacings of support: records and direct sums") {
  check_dam_break(edited("dam_break_3d_dfsph.json", "support_2_5_dam_break_3d_dfsph.json",
                         [](nlohmann::json& j) { j["support_factor"] = 2.5; }),
                  Records::partly);
}

// warm_start 0.4 (the density solve's first round applies 0.4 of the last step's pressure): the
// same front, density and step checks in 2D and 3D; in the 2D dam break, whose solve takes ten
// rounds a step, at most 85% of the rounds (measured: 7.4 against 10.1). The 3D one takes three
// rounds either way (the warm round is one of them); the 97k-particle bench goes from 8.2 to 5.9.
TEST_CASE("dfsph warm start: the same dam breaks in fewer rounds where the solve takes many") {
  const double cold = check_dam_break(test::scene_dir / "dam_break_dfsph.json");
  const double warm = check_dam_break(with_warm_start("dam_break_dfsph.json", 0.4));
  MESSAGE("2D: density solve " << warm << " rounds per step with warm_start 0.4, " << cold << " without");
  CHECK(warm <= 0.85 * cold);
  const double warm_3d = check_dam_break(with_warm_start("dam_break_3d_dfsph.json", 0.4));
  MESSAGE("3D: density solve " << warm_3d << " rounds per step with warm_start 0.4");
}

// A column (scenes/hydrostatic_dfsph.json: 0.2 m wide, 0.4 m of water, box walls, started on the
// rest lattice, which is at rest density) keeps p = rho0 g (H - y) with the tolerances of
// tests/physics/test_hydrostatic.cpp (time-averaged over the second half: RMS 5% of rho0 g H over
// the interior bins, slope within 5%; two layers at the floor and three below the surface left
// out), its height within half a spacing of 0.4 m (incompressible: a WCSPH column sinks by its
// compression), and the mean compression under 1% at every step. Its residual motion is reported.
TEST_CASE("dfsph hydrostatic column: pressure rho0 g (H - y)") {
  auto loaded = test::load_scene(test::scene_dir / "hydrostatic_dfsph.json");
  engine::Simulation sim(loaded.scene);
  sim.step();
  const double s = loaded.scene.spacing, width = 0.2, g = 9.81, rho0 = 1000;
  std::vector<double> bin_pressure(100, 0.0);
  std::vector<int> bin_count(100, 0);
  double surface_sum = 0, worst_mean = 0;
  int samples = 0;
  while (sim.time() < loaded.scene.end_time) {
    sim.step();
    const auto water = test::sample(sim, "water");
    worst_mean = std::max(worst_mean, density_error(water, rho0).mean);
    if (sim.time() < 0.5 * loaded.scene.end_time) continue;
    surface_sum += *std::max_element(water.y.begin(), water.y.end()) + 0.5 * s;
    ++samples;
    for (std::size_t i = 0; i < water.y.size(); ++i) {
      if (water.x[i] < 2 * s || water.x[i] > width - 2 * s) continue;
      const int bin = static_cast<int>(water.y[i] / s);
      if (bin < 0 || bin >= 100) continue;
      bin_pressure[bin] += water.pressure[i];
      ++bin_count[bin];
    }
  }
  test::check_fluid_mass(sim, "water", rho0);
  const auto after = test::sample(sim, "water");
  const double H = surface_sum / samples, p_bottom = rho0 * g * H;
  const double largest = *std::max_element(after.speed.begin(), after.speed.end());
  double squared_error = 0, sy = 0, sp = 0, syy = 0, syp = 0;
  int bins = 0;
  for (int b = 2; b < 100; ++b) {
    const double y = (b + 0.5) * s;
    if (y > H - 3 * s || bin_count[b] == 0) continue;
    const double p = bin_pressure[b] / bin_count[b], expected = rho0 * g * (H - y);
    squared_error += (p - expected) * (p - expected);
    sy += y, sp += p, syy += y * y, syp += y * p;
    ++bins;
  }
  REQUIRE(bins > 20);
  const double rms = std::sqrt(squared_error / bins), slope = (bins * syp - sy * sp) / (bins * syy - sy * sy);
  MESSAGE("H = " << H << " m, largest speed " << 100 * largest / std::sqrt(g * H) << "% of sqrt(g H), step " << sim.last_dt() << " s, RMS error " << 100 * rms / p_bottom
                 << "% of rho g H, dp/dy = " << slope << " Pa/m, largest speed " << largest
                 << " m/s, worst mean compression " << 100 * worst_mean << "%");
  CHECK(rms < 0.05 * p_bottom);
  CHECK(slope == doctest::Approx(-rho0 * g).epsilon(0.05));
  CHECK(std::abs(H - 0.4) < 0.5 * s);
  CHECK(worst_mean < 0.01);
}

// Blending: at weight w the solve gives a particle w times the velocity change (the pressure
// acceleration) it gives at weight 1. One step from rest (no divergence to correct yet) of a
// block on the floor of a tank of wall particles (box walls' contact pass would add its own cut),
// at weight 1 and at 0.5: the change beyond gravity's must be exactly half, to float rounding.
TEST_CASE("dfsph blending: half the weight, half the pressure acceleration") {
  auto velocity_change = [](double weight) {
    const auto file = usph::test::scratch_dir() / ("dfsph_blend_" + std::to_string(weight) + ".json");
    std::ofstream(file) << R"({ "usph_scene": 1, "dimension": 2, "spacing": 0.01,
      "time": { "end": 1, "max_step": 0.002 },
      "particle_sets": [ { "name": "water", "box": { "min": [0, 0], "max": [0.1, 0.1] } },
        { "name": "tank", "container": { "min": [0, 0], "max": [0.1, 0.3], "layers": 2 }, "fixed": true } ],
      "behaviors": [
        { "type": "gravity", "particles": ["water"], "properties": { "acceleration": [0, -10] } },
        { "type": "dfsph", "tracks": [ { "particles": ["water"], "weight": )"
                        << weight << R"( } ] },
        { "type": "boundary", "particles": ["tank"] } ] })";
    auto loaded = test::load_scene(file);
    engine::Simulation sim(loaded.scene);
    sim.step();
    std::filesystem::remove(file);
    const auto& p = sim.particles();
    const int vy = p.find(USPH_FIELD_VELOCITY), id = p.find(USPH_FIELD_ID);
    const int set = p.find(USPH_FIELD_SET), water = test::set_index(sim, "water");
    std::vector<double> change(p.size(), 0.0);
    for (uint32_t i = 0; i < p.size(); ++i)
      if (p.ints(set)[i] == water) change[p.ints(id)[i]] = p.floats(vy, 1)[i] + 10.0 * sim.last_dt();  // beyond gravity's
    return change;
  };
  const auto full = velocity_change(1.0), half = velocity_change(0.5);
  REQUIRE(full.size() == half.size());
  double largest = 0, worst = 0;
  for (std::size_t i = 0; i < full.size(); ++i) {
    largest = std::max(largest, std::abs(full[i]));
    worst = std::max(worst, std::abs(half[i] - 0.5 * full[i]));
  }
  MESSAGE("largest pressure velocity change " << largest << " m/s; weight 0.5 off by at most " << worst);
  CHECK(largest > 0.1 * 10.0 * 0.002);  // the floor holds the block: the solve acts
  CHECK(worst <= 1e-5 * largest);
}
