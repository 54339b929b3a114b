// The rest lattice has the rest density everywhere, next to walls too: a fluid that fills a tank
// on the scene's lattice, after one step (no gravity), has rho = rho0 at every particle — next
// to faces, edges and corners — for both kernels, support factors 1.5 to 2.5, in 2D and 3D, with
// every wall model: box_walls, box_walls with a box_obstacle inside, and boundary wall particles.
// Before the fluid's sums were normalized on the lattice and the walls made its continuation,
// the first layer was 3-4% over (corners 5-6%), the interior too at other supports (Wendland
// C2 at 1.5: 17%), a pressure of 10-40 kPa at the first step of the usual scenes.
#include "../support.hpp"
#include "measure.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

using namespace usph;

namespace {

enum class Walls { tank, tank_and_obstacle, particles };

std::string vec(const std::vector<double>& v) {
  std::string out = "[";
  for (std::size_t k = 0; k < v.size(); ++k) out += fmt::format("{}{}", k ? ", " : "", v[k]);
  return out + "]";
}

// The fluid sets that fill [0, L]^d less the obstacle [a, b]^d: slabs along x, then y, then z.
std::string fluid_sets(unsigned d, double L, bool hole, double a, double b, std::vector<std::string>& names) {
  std::vector<std::pair<std::vector<double>, std::vector<double>>> boxes;
  if (!hole) {
    boxes.push_back({std::vector<double>(d, 0.0), std::vector<double>(d, L)});
  } else {
    for (unsigned axis = 0; axis < d; ++axis)
      for (const auto& [lo, hi] : {std::pair{0.0, a}, std::pair{b, L}}) {
        std::vector<double> min(d, 0.0), max(d, L);
        for (unsigned k = 0; k < axis; ++k) min[k] = a, max[k] = b;  // within the obstacle's span
        min[axis] = lo, max[axis] = hi;
        boxes.push_back({min, max});
      }
  }
  std::string out;
  for (std::size_t k = 0; k < boxes.size(); ++k) {
    names.push_back(fmt::format("\"water{}\"", k));
    out += fmt::format("{{ \"name\": \"water{}\", \"box\": {{ \"min\": {}, \"max\": {} }} }},\n", k, vec(boxes[k].first),
                       vec(boxes[k].second));
  }
  return out;
}

std::string scene_text(unsigned d, const char* kernel, double f, Walls walls) {
  // The obstacle at least two support radii wide and clear of the tank's faces.
  const double s = 0.01, L = (d == 2 ? 24 : 16) * s, a = (d == 2 ? 7 : 5) * s, b = L - a;
  std::vector<std::string> names;
  std::string sets = fluid_sets(d, L, walls == Walls::tank_and_obstacle, a, b, names);
  std::string water;
  for (std::size_t k = 0; k < names.size(); ++k) water += (k ? ", " : "") + names[k];
  std::string behaviors = fmt::format(
      "{{ \"name\": \"water\", \"type\": \"fluid\", \"particles\": [{}], \"properties\": {{ \"speed_of_sound\": 20 }} }}",
      water);
  if (walls == Walls::particles) {
    sets += fmt::format("{{ \"name\": \"tank\", \"container\": {{ \"min\": {}, \"max\": {}, \"layers\": 3, "
                        "\"open_top\": false }}, \"fixed\": true }},\n",
                        vec(std::vector<double>(d, 0.0)), vec(std::vector<double>(d, L)));
    behaviors += ",\n{ \"type\": \"boundary\", \"particles\": [\"tank\"] }";
  } else {
    behaviors += fmt::format(",\n{{ \"type\": \"box_walls\", \"particles\": [{}], \"properties\": {{ \"min\": {}, \"max\": {} }} }}",
                             water, vec(std::vector<double>(d, 0.0)), vec(std::vector<double>(d, L)));
    if (walls == Walls::tank_and_obstacle)
      behaviors += fmt::format(
          ",\n{{ \"type\": \"box_obstacle\", \"particles\": [{}], \"properties\": {{ \"min\": {}, \"max\": {} }} }}", water,
          vec(std::vector<double>(d, a)), vec(std::vector<double>(d, b)));
  }
  sets.resize(sets.size() - 2);  // the last ",\n"
  return fmt::format(R"({{ "usph_scene": 1, "dimension": {}, "spacing": {}, "kernel": "{}", "support_factor": {},
  "time": {{ "end": 1e-6, "fixed_step": 1e-6 }}, "output": {{ "folder": "out/rest_density", "frame_rate": 10 }},
  "particle_sets": [ {} ],
  "behaviors": [ {} ] }})",
                     d, s, kernel, f, sets, behaviors);
}

// Largest |rho / rho0 - 1| over the fluid after one step.
double worst_rest_density_error(unsigned d, const char* kernel, double f, Walls walls) {
  const auto file = test::write_temp("rest_density.json", scene_text(d, kernel, f, walls));
  auto loaded = test::load_scene(file);
  engine::Simulation sim(loaded.scene);
  sim.step();
  double worst = 0;
  std::size_t count = 0;
  for (std::size_t set = 0; set < sim.scene().sets.size(); ++set) {
    if (sim.scene().sets[set].name.rfind("water", 0) != 0) continue;
    const auto water = test::sample(sim, sim.scene().sets[set].name);
    for (const double rho : water.density) worst = std::max(worst, std::abs(rho / 1000.0 - 1.0));
    count += water.density.size();
  }
  REQUIRE(count > 100);
  return worst;
}

}  // namespace

TEST_CASE("rest density at walls: the rest lattice has the rest density at faces, edges and corners") {
  const char* names[] = {"box_walls", "box_walls + box_obstacle", "boundary particles"};
  for (const unsigned d : {2u, 3u})
    for (const char* kernel : {"cubic_spline", "wendland_c2"})
      for (const double f : {1.5, 2.0, 2.5})
        for (const Walls walls : {Walls::tank, Walls::tank_and_obstacle, Walls::particles}) {
          const double worst = worst_rest_density_error(d, kernel, f, walls);
          INFO(d << "D, " << std::string(kernel) << ", support " << f << " spacings, "
               << std::string(names[static_cast<int>(walls)])
                 << ": worst |rho / rho0 - 1| = " << worst);
          // The issue's bound is 0.5%; the method is exact on the lattice (tables hold the rest
          // distances as nodes), so what is left is float round-off of the sums.
          CHECK(worst < 1e-4);
        }
}
