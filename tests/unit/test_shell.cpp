// The `shell` particle set shape (engine/core/spawn.cpp): walls `layers` deep around a union of
// boxes and spheres, none in its openings — a mould for a poured fluid (scenes/ducky*.json).
#include "support.hpp"

#include "spawn.hpp"

#include <doctest/doctest.h>

#include <cmath>

using namespace usph;

namespace {

struct Points {
  std::vector<engine::Vec3d> walls, inside;  // the shell's particles, the fluid's
};

Points spawn(const std::string& name, const std::string& text) {
  auto loaded = test::load_scene(test::write_temp(name, text));
  engine::Simulation sim(loaded.scene);
  const auto& p = sim.particles();
  const int x = p.find("position"), set = p.find("set");
  Points out;
  for (uint32_t i = 0; i < p.size(); ++i)
    (p.ints(set)[i] == 0 ? out.walls : out.inside).push_back({p.floats(x, 0)[i], p.floats(x, 1)[i], p.floats(x, 2)[i]});
  return out;
}

}  // namespace

TEST_CASE("shell: two layers around a box, counted by hand, with an opening and a box of fluid inside") {
  // Lattice anchored two spacings below the box: nodes at -0.015, -0.005, 0.005, ... The walls
  // are the 14 x 14 ring around the 10 x 10 box (96 nodes) less its 4 outer corner nodes, which
  // lie 0.015 sqrt(2) > 0.02 from the box; the opening takes the 2 x 2 nodes of the lid at
  // x = 0.045, 0.055.
  const auto points = spawn("shell_box.json", R"({ "dimension": 2, "spacing": 0.01,
    "particle_sets": [ { "name": "mould", "fixed": true,
                         "shell": { "parts": [ { "min": [0, 0], "max": [0.1, 0.1] } ], "layers": 2,
                                    "openings": [ { "min": [0.04, 0.09], "max": [0.06, 0.2] } ] } },
                       { "name": "fill", "box": { "min": [0, 0], "max": [0.1, 0.1] } } ],
    "behaviors": [ { "type": "probe", "particles": ["mould", "fill"] } ] })");
  CHECK(points.walls.size() == 96 - 4 - 4);
  CHECK(points.inside.size() == 100);  // on the same lattice: no overlap with the walls
  for (const auto& p : points.walls) {
    const bool in_box = p[0] > 0 && p[0] < 0.1 && p[1] > 0 && p[1] < 0.1;
    const bool in_opening = p[0] > 0.04 && p[0] < 0.06 && p[1] > 0.09;
    CHECK_FALSE(in_box);
    CHECK_FALSE(in_opening);
  }
}

TEST_CASE("shell: around a union of spheres and a box every wall particle is outside all parts, within its layers of one") {
  const double s = 0.01;
  const int layers = 3;
  const auto points = spawn("shell_union.json", R"({ "dimension": 3, "spacing": 0.01,
    "particle_sets": [ { "name": "mould", "fixed": true,
                         "shell": { "parts": [ { "center": [0, 0, 0], "radius": 0.05 },
                                               { "center": [0.05, 0.04, 0], "radius": 0.03 },
                                               { "min": [0.07, 0.03, -0.01], "max": [0.1, 0.05, 0.01] } ],
                                    "layers": 3 } } ],
    "behaviors": [ { "type": "probe", "particles": ["mould"] } ] })");
  const std::vector<engine::Region> parts = {
      {engine::RegionShape::sphere, {}, {}, {0, 0, 0}, 0.05},
      {engine::RegionShape::sphere, {}, {}, {0.05, 0.04, 0}, 0.03},
      {engine::RegionShape::box, {0.07, 0.03, -0.01}, {0.1, 0.05, 0.01}, {}, 0}};
  std::vector<engine::Region> grown = parts;
  for (auto& r : grown) {
    r.radius += layers * s * (1 + 1e-6);
    for (int c = 0; c < 3; ++c) r.min[c] -= layers * s * (1 + 1e-6), r.max[c] += layers * s * (1 + 1e-6);
  }
  REQUIRE(!points.walls.empty());
  int outside_reach = 0, inside_parts = 0;
  for (const auto& p : points.walls) {
    inside_parts += engine::inside_any(parts, p, 3) ? 1 : 0;
    outside_reach += engine::inside_any(grown, p, 3) ? 0 : 1;  // a box grown by its corners' reach at most
  }
  CHECK(inside_parts == 0);
  CHECK(outside_reach == 0);
  // Closed: about the layers' volume around the big sphere at least (its surface times 3 s).
  CHECK(double(points.walls.size()) > 0.9 * 4 * 3.14159 * 0.05 * 0.05 * layers * s / (s * s * s));
}
