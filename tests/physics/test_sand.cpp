// Sand (plugins/sand, with fluid on the same particles) against granular experiments
// (VALIDATION.md, "Granular column collapse").
//
// Column collapse (2D, aspect ratio a = H0 / L0 = 2, a column against the left wall released
// at once): the run-out (L_inf - L0) / L0 lies in the experimental band [2.4, 3.6] at a = 2 —
// Lube et al. 2005 (J. Fluid Mech. 538: 1.2 a below a = 1.8, 1.2 x 2 = 2.4) and Lajeunesse et
// al. 2005 (Phys. Fluids 17: 1.8 a below a = 3, 3.6) — at two resolutions of the same scene.
// L_inf is the tip of the deposit: the farthest particle of the largest group of particles
// within 1.5 spacings of each other (a grain thrown ahead is no deposit), plus half a spacing.
//
// Angle of repose: sand poured from a spout onto the floor heaps up with flanks at 30-35 degrees
// for an angle of internal friction of 32 (dry sand; VALIDATION.md), at two resolutions; for
// another phi the same band about phi, [phi - 2, phi + 3] (a cohesionless Coulomb slope stands at
// most at phi; the heap's rounded skin may lower it a little; the flowing layer's viscosity may
// leave it a little steeper). The flank is the
// least-squares line through the top of each column one spacing wide between 20% and 80% of the
// heap's height (above the toe, below the rounded apex), on either side of the apex.
//
// At rest: sand settled in a silo does not creep — over the second after settling no particle
// moves more than 0.1 spacing.
//
// Rigid regions (rigid_regions 1, Zhu & Bridson 2005): the connected sand that holds takes its
// rigid motion. A held block (2D, 3D) in simple shear v = (g (y - yc), 0) — a rotation at -g/2 plus a
// pure strain — keeps its momentum and angular momentum and turns at exactly -g/2 after one
// step (the analytic split; without the projection it keeps shearing); it then turns as a body,
// its particles' mutual distances unchanged. The column and the silo hold their bands with it.
#include "../support.hpp"
#include "measure.hpp"

#include <usph/standard_names.h>

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <fstream>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

using namespace usph;

namespace {

struct Point {
  double x, y;
};

std::vector<Point> points_of(const engine::Simulation& sim, const std::string& set) {
  const test::SetSample s = test::sample(sim, set);
  std::vector<Point> out(s.x.size());
  for (std::size_t k = 0; k < s.x.size(); ++k) out[k] = {s.x[k], s.y[k]};
  return out;
}

// The largest group of points each within `reach` of another of the group (flood fill on a grid
// of cells `reach` wide).
std::vector<Point> deposit(const std::vector<Point>& points, double reach) {
  std::map<std::pair<long, long>, std::vector<std::size_t>> cells;
  auto cell_of = [&](const Point& p) { return std::pair{long(std::floor(p.x / reach)), long(std::floor(p.y / reach))}; };
  for (std::size_t k = 0; k < points.size(); ++k) cells[cell_of(points[k])].push_back(k);
  std::vector<int> group(points.size(), -1);
  std::vector<std::size_t> best, members, stack;
  for (std::size_t seed = 0; seed < points.size(); ++seed) {
    if (group[seed] >= 0) continue;
    members.clear();
    stack.assign(1, seed);
    group[seed] = int(seed);
    while (!stack.empty()) {
      const std::size_t k = stack.back();
      stack.pop_back();
      members.push_back(k);
      const auto [cx, cy] = cell_of(points[k]);
      for (long dx = -1; dx <= 1; ++dx)
        for (long dy = -1; dy <= 1; ++dy) {
          const auto it = cells.find({cx + dx, cy + dy});
          if (it == cells.end()) continue;
          for (const std::size_t j : it->second)
            if (group[j] < 0 && std::hypot(points[j].x - points[k].x, points[j].y - points[k].y) < reach)
              group[j] = int(seed), stack.push_back(j);
        }
    }
    if (members.size() > best.size()) best = members;
  }
  std::vector<Point> out;
  for (const std::size_t k : best) out.push_back(points[k]);
  return out;
}

std::string read_text(const std::filesystem::path& file) {
  std::ifstream in(file);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

// scenes/NAME with `from` replaced by `to` (the one place a check changes the scene).
std::filesystem::path scene_variant(const std::string& name, const std::string& from, const std::string& to) {
  std::string text = read_text(test::scene_dir / name);
  const auto at = text.find(from);
  REQUIRE(at != std::string::npos);
  text.replace(at, from.size(), to);
  return test::write_temp("sand_" + to.substr(to.find(':') + 1) + "_" + name, text);
}

double run_out(const std::filesystem::path& file) {
  auto loaded = test::load_scene(file);
  engine::Simulation sim(loaded.scene);
  const double s = sim.scene().spacing;
  const auto& column = sim.scene().sets[test::set_index(sim, "sand")];
  const double L0 = column.max[0] - column.min[0];
  CHECK(column.max[1] - column.min[1] == doctest::Approx(2 * L0));  // a = 2
  double front_before = 0;
  while (sim.time() < sim.scene().end_time - 1e-9) {
    sim.step();
    if (front_before == 0 && sim.time() >= sim.scene().end_time - 0.2) {
      const auto d = deposit(points_of(sim, "sand"), 1.5 * s);
      front_before = std::max_element(d.begin(), d.end(), [](Point a, Point b) { return a.x < b.x; })->x;
    }
  }
  const auto d = deposit(points_of(sim, "sand"), 1.5 * s);
  const double front = std::max_element(d.begin(), d.end(), [](Point a, Point b) { return a.x < b.x; })->x;
  CHECK(double(d.size()) > 0.98 * double(points_of(sim, "sand").size()));  // one deposit
  CHECK(std::abs(front - front_before) < s);  // it has stopped
  const double runout = (front + 0.5 * s - L0) / L0;
  MESSAGE("spacing " << s << ": run-out (L - L0) / L0 = " << runout);
  return runout;
}

// Flank angles (degrees) of the heap of set `set`: left and right of the apex.
std::array<double, 2> flank_angles(const std::vector<Point>& heap, double s) {
  std::map<long, double> top;
  for (const Point& p : heap) {
    const long c = long(std::floor(p.x / s));
    top[c] = top.count(c) ? std::max(top[c], p.y) : p.y;
  }
  const auto apex = std::max_element(top.begin(), top.end(), [](auto a, auto b) { return a.second < b.second; });
  const double H = apex->second;
  std::array<double, 2> angle{};
  for (int side = 0; side < 2; ++side) {
    double n = 0, sx = 0, sy = 0, sxx = 0, sxy = 0;
    for (const auto& [c, y] : top) {
      if ((side == 0 ? c >= apex->first : c <= apex->first) || y < 0.2 * H || y > 0.8 * H) continue;
      const double x = (double(c) + 0.5) * s;
      n += 1, sx += x, sy += y, sxx += x * x, sxy += x * y;
    }
    REQUIRE(n >= 4);
    const double slope = (n * sxy - sx * sy) / (n * sxx - sx * sx);
    angle[side] = std::atan(std::abs(slope)) * 180.0 / 3.14159265358979323846;
  }
  return angle;
}

}  // namespace

TEST_CASE("sand: column collapse a = 2 at spacing 0.005 (scenes/sand_column.json)") {
  const double r = run_out(test::scene_dir / "sand_column.json");
  CHECK(r >= 2.4);
  CHECK(r <= 3.6);
}

TEST_CASE("sand: column collapse a = 2 at spacing 0.004") {
  const double r = run_out(scene_variant("sand_column.json", "\"spacing\": 0.005", "\"spacing\": 0.004"));
  CHECK(r >= 2.4);
  CHECK(r <= 3.6);
}

namespace {

// Pours the heap of `file` and returns its flank angles (left, right) once it has stopped.
std::array<double, 2> poured_heap(const std::filesystem::path& file) {
  auto loaded = test::load_scene(file);
  engine::Simulation sim(loaded.scene);
  const double s = sim.scene().spacing;
  std::vector<Point> before;
  while (sim.time() < sim.scene().end_time - 1e-9) {
    sim.step();
    if (before.empty() && sim.time() >= sim.scene().end_time - 0.3) before = deposit(points_of(sim, "sand"), 1.5 * s);
  }
  const auto heap = deposit(points_of(sim, "sand"), 1.5 * s);
  const auto angle = flank_angles(heap, s), angle_before = flank_angles(before, s);
  MESSAGE("spacing " << s << ": flanks " << angle[0] << " and " << angle[1] << " degrees (0.3 s before: "
                     << angle_before[0] << ", " << angle_before[1] << ")");
  CHECK(double(heap.size()) > 0.97 * double(points_of(sim, "sand").size()));  // one heap, a few grains thrown
  // At rest: the flanks have not moved in the last 0.3 s.
  CHECK(std::abs(angle[0] - angle_before[0]) < 1.0);
  CHECK(std::abs(angle[1] - angle_before[1]) < 1.0);
  return angle;
}

// A cohesionless Coulomb slope stands at most at phi; the issue asks 30-35 degrees for a poured
// heap of phi = 32 (VALIDATION.md), which is [phi - 2, phi + 3]; the same band about phi holds at
// phi = 25. The heap's angle is the mean of its two flanks.
void check_heap_angle(const std::array<double, 2>& angle, double phi) {
  const double mean = 0.5 * (angle[0] + angle[1]);
  CHECK(mean >= phi - 2.0);
  CHECK(mean <= phi + 3.0);
}

}  // namespace

TEST_CASE("sand: a poured heap stands (scenes/sand_pile.json)") {
  check_heap_angle(poured_heap(test::scene_dir / "sand_pile.json"), 32.0);
}

TEST_CASE("sand: a poured heap stands at spacing 0.004") {
  check_heap_angle(poured_heap(scene_variant("sand_pile.json", "\"spacing\": 0.005", "\"spacing\": 0.004")), 32.0);
}

TEST_CASE("sand: a poured heap of friction angle 25 stands") {
  check_heap_angle(poured_heap(scene_variant("sand_pile.json", "\"friction_angle\": 32", "\"friction_angle\": 25")), 25.0);
}

namespace {

// The largest displacement over the second after settling, in spacings, of sand in a silo.
double silo_creep(const std::string& rigid_regions) {
  const std::string scene = fmt::format(R"({{ "usph_scene": 1, "dimension": 2, "spacing": 0.005, "kernel": "cubic_spline",
  "time": {{ "end": 1.2, "cfl": 0.4, "max_step": 0.001, "settle": {{ "duration": 1.0, "sets": ["sand"] }} }},
  "particle_sets": [
    {{ "name": "sand", "box": {{ "min": [0.0, 0.0], "max": [0.1, 0.15] }}, "density": 1600 }},
    {{ "name": "silo", "container": {{ "min": [0.0, 0.0], "max": [0.1, 0.2], "layers": 2, "open_top": true }}, "fixed": true }} ],
  "behaviors": [
    {{ "type": "gravity", "particles": ["sand"], "properties": {{ "acceleration": [0, -9.81] }} }},
    {{ "name": "grains", "type": "fluid", "particles": ["sand"],
      "properties": {{ "rest_density": 1600, "speed_of_sound": 20, "artificial_viscosity": 0.1 }} }},
    {{ "name": "sand", "type": "sand", "particles": ["sand"],
      "properties": {{ "friction_angle": 32, "shear_wave_speed": 10, "rigid_regions": {} }} }},
    {{ "name": "walls", "type": "boundary", "particles": ["silo"] }} ] }})", rigid_regions);
  auto loaded = test::load_scene(test::write_temp("sand_silo_" + rigid_regions + ".json", scene));
  engine::Simulation sim(loaded.scene);
  sim.step();  // settles, then the first step of the clock
  const auto& p = sim.particles();
  const int id = p.find(USPH_FIELD_ID);
  auto positions = [&] {
    std::map<int32_t, Point> out;
    const auto s = test::sample(sim, "sand");
    std::size_t k = 0;
    const int32_t* sets = p.ints(p.find(USPH_FIELD_SET));
    const int set = test::set_index(sim, "sand");
    for (uint32_t i = 0; i < p.size(); ++i)
      if (sets[i] == set) out[p.ints(id)[i]] = {s.x[k], s.y[k]}, ++k;
    return out;
  };
  const auto start = positions();
  const double t0 = sim.time();
  while (sim.time() < t0 + 1.0 - 1e-9) sim.step();
  double moved = 0;
  for (const auto& [particle, x] : positions()) {
    const Point a = start.at(particle);
    moved = std::max(moved, std::hypot(x.x - a.x, x.y - a.y));
  }
  MESSAGE("rigid_regions " << rigid_regions << ": largest displacement over 1 s: " << moved / sim.scene().spacing
                            << " spacings");
  return moved / sim.scene().spacing;
}

}  // namespace

TEST_CASE("sand: a settled silo does not creep") { CHECK(silo_creep("0") < 0.1); }

TEST_CASE("sand: a settled silo with rigid regions does not creep") { CHECK(silo_creep("1") < 0.1); }

TEST_CASE("sand: column collapse a = 2 with rigid regions") {
  const double r = run_out(scene_variant("sand_column.json", "\"cohesion\": 0,", "\"cohesion\": 0, \"rigid_regions\": 1,"));
  CHECK(r >= 2.4);
  CHECK(r <= 3.6);
}

namespace {

struct HeldBlock {
  std::vector<double> x, y, vx, vy, vz, m;
  std::vector<int32_t> id;
};

HeldBlock held_block(const engine::Simulation& sim) {
  const auto& p = sim.particles();
  const int x = p.find(USPH_FIELD_POSITION), v = p.find(USPH_FIELD_VELOCITY), m = p.find(USPH_FIELD_MASS);
  const int id = p.find(USPH_FIELD_ID);
  HeldBlock b;
  for (uint32_t i = 0; i < p.size(); ++i) {
    b.x.push_back(p.floats(x, 0)[i]), b.y.push_back(p.floats(x, 1)[i]);
    b.vx.push_back(p.floats(v, 0)[i]), b.vy.push_back(p.floats(v, 1)[i]), b.vz.push_back(p.floats(v, 2)[i]);
    b.m.push_back(p.floats(m)[i]), b.id.push_back(p.ints(id)[i]);
  }
  return b;
}

// Momentum, angular momentum about the centre of mass, the centre and the mass.
std::array<double, 6> momenta(const HeldBlock& b) {
  double M = 0, cx = 0, cy = 0, px = 0, py = 0, L = 0;
  for (std::size_t k = 0; k < b.m.size(); ++k) M += b.m[k], cx += b.m[k] * b.x[k], cy += b.m[k] * b.y[k];
  cx /= M, cy /= M;
  for (std::size_t k = 0; k < b.m.size(); ++k) {
    px += b.m[k] * b.vx[k], py += b.m[k] * b.vy[k];
    L += b.m[k] * ((b.x[k] - cx) * b.vy[k] - (b.y[k] - cy) * b.vx[k]);
  }
  return {px, py, L, cx, cy, M};
}

// A square (a cube in 3D) of cohesive sand alone (no gravity, no walls) set shearing at g = 1/s
// about its centre.
std::unique_ptr<engine::Simulation> shearing_block(test::Loaded& loaded, const std::string& rigid_regions, double spacing,
                                                   int dimension = 2) {
  const char* corners = dimension == 2 ? R"("min": [0.4, 0.4], "max": [0.5, 0.5])" : R"("min": [0.4, 0.4, 0.4], "max": [0.5, 0.5, 0.5])";
  const std::string scene = fmt::format(R"({{ "usph_scene": 1, "dimension": {}, "spacing": {}, "kernel": "cubic_spline",
    "time": {{ "end": 1.0, "fixed_step": 1e-4 }},
    "particle_sets": [ {{ "name": "block", "box": {{ {} }}, "density": 1600 }} ],
    "behaviors": [ {{ "name": "sand", "type": "sand", "particles": ["block"],
      "properties": {{ "friction_angle": 32, "cohesion": 1e4, "shear_wave_speed": 1, "rigid_regions": {} }} }} ] }})",
                                        dimension, spacing, corners, rigid_regions);
  loaded = test::load_scene(
      test::write_temp(fmt::format("sand_held_block_{}_{}_{}d.json", rigid_regions, spacing, dimension), scene));
  auto sim = std::make_unique<engine::Simulation>(loaded.scene);
  auto& p = sim->particles();
  const int x = p.find(USPH_FIELD_POSITION), v = p.find(USPH_FIELD_VELOCITY);
  for (uint32_t i = 0; i < p.size(); ++i) p.floats(v, 0)[i] = 1.0f * (p.floats(x, 1)[i] - 0.45f);
  return sim;
}

// The largest difference of a particle's velocity from the rigid rotation at `omega` about c.
double off_rotation(const HeldBlock& b, double omega, double cx, double cy) {
  double worst = 0;
  for (std::size_t k = 0; k < b.m.size(); ++k)
    worst = std::max(worst, std::hypot(b.vx[k] + omega * (b.y[k] - cy), b.vy[k] - omega * (b.x[k] - cx), b.vz[k]));
  return worst;
}

}  // namespace

TEST_CASE("sand: a held block in simple shear takes its rigid motion with rigid regions (2D and 3D)") {
  for (const auto [dimension, spacing] : {std::pair{2, 0.01}, std::pair{2, 0.005}, std::pair{3, 0.02}}) {
    test::Loaded loaded;
    auto block = shearing_block(loaded, "1", spacing, dimension);
    engine::Simulation& sim = *block;
    const HeldBlock before = held_block(sim);
    const auto m0 = momenta(before);
    const double speed = 0.05;  // g times the half height: the fastest shear velocity
    sim.step();
    const HeldBlock after = held_block(sim);
    const auto m1 = momenta(after);
    const int32_t* holds = sim.particles().ints(sim.particles().find("sand_holds"));
    CHECK(std::all_of(holds, holds + sim.particles().size(), [](int32_t h) { return h == 1; }));
    CHECK(std::abs(m1[0]) < 1e-5 * speed * m1[5]);  // momentum stays 0
    CHECK(std::abs(m1[1]) < 1e-5 * speed * m1[5]);
    CHECK(m1[2] == doctest::Approx(m0[2]).epsilon(1e-3));
    const double off = off_rotation(after, -0.5, m1[3], m1[4]);
    MESSAGE(dimension << "D, spacing " << spacing << ": after one step the velocity is off the rotation at -g/2 by " << off / speed
                       << " of the shear speed; angular momentum " << m0[2] << " -> " << m1[2]);
    CHECK(off < 0.01 * speed);

    // Then it turns as a body: a quarter of a second at -1/2 rad/s, mutual distances kept.
    while (sim.time() < 0.25 - 1e-9) sim.step();
    const HeldBlock later = held_block(sim);
    std::map<int32_t, std::size_t> at;
    for (std::size_t k = 0; k < later.id.size(); ++k) at[later.id[k]] = k;
    double stretch = 0;
    for (std::size_t a = 0; a < before.id.size(); a += 7)
      for (std::size_t b = a + 1; b < before.id.size(); b += 11) {
        const std::size_t la = at.at(before.id[a]), lb = at.at(before.id[b]);
        const double d0 = std::hypot(before.x[a] - before.x[b], before.y[a] - before.y[b]);
        const double d1 = std::hypot(later.x[la] - later.x[lb], later.y[la] - later.y[lb]);
        stretch = std::max(stretch, std::abs(d1 - d0));
      }
    MESSAGE(dimension << "D, spacing " << spacing << ": mutual distances changed by at most " << stretch / spacing
                       << " spacings over 0.25 s");
    CHECK(stretch < 0.02 * spacing);  // shearing on, they would move by g t / 2 times the size: 1-3 spacings
    CHECK(off_rotation(later, -0.5, momenta(later)[3], momenta(later)[4]) < 0.01 * speed);
  }
}

TEST_CASE("sand: without rigid regions the held block keeps shearing") {
  test::Loaded loaded;
  auto block = shearing_block(loaded, "0", 0.01);
  engine::Simulation& sim = *block;
  sim.step();
  const HeldBlock after = held_block(sim);
  const auto m1 = momenta(after);
  CHECK(off_rotation(after, -0.5, m1[3], m1[4]) > 0.3 * 0.05);
}
