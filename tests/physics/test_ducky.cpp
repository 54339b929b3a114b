// The ducky (paper Fig. 7; scenes/ducky_2d.json, the CI-sized 2D variant of scenes/ducky.json):
// red fluid is poured into a mould (a `shell` set of wall particles around a union of discs and a
// box), hardens to a rigid body by a key, is released by a sink keyed on the mould, drops into
// a tank of water, floats, and is keyed back to fluid and melts into the water. (The nozzle sits
// in the mould's opening and slows near the end; a full mould blocks it, and a second sink drains
// drops that splash over the rim into the tank before the fluid hardens, as a drop left on the
// mould would harden into the body.)
//
// The key times and densities are read from the scene (the rigid instance's weight rising and
// falling, the sink's weight rising; rigid rest_density against the fluid's), so the checks
// follow the scene's design, not numbers copied from it:
// - it fills: the fluid inside the mould's parts is the fraction of their capacity (their volume
//   over s^d) the pour delivered, within 3% (what SPH compresses at rest, ~1%, plus a few
//   particles in the filling spout), none spilled (the fluid lies within half a spacing of the
//   parts or in the opening), and every part (the head, the beak too) is at least 90% full, so
//   the mould is filled, not a pool at its bottom;
// - it is rigid while hardened: its particles keep their mutual distances (to 1% of a spacing);
// - it floats at the draft its density implies (Archimedes): the level below which the fraction
//   rho_body / rho_water of its particles lie is the water's level beside it within two spacings,
//   as time means over the second before the melt key (one heave period of the body and more:
//   the oscillation after the drop and the tank's seiche average out). It rides 0.8-1.1 spacings
//   high at spacings 0.0125, 0.01 and 0.008 m: the water pushes on the body's boundary particles,
//   so it displaces a band about half a spacing deep around them more than N s^d;
// - it dissolves after the key: the rigid shape is gone — its particles' mutual distances change
//   by more than 5% of their mean on average (a rigid body's by none: 1e-5 spacings here) — and,
//   as dense as the water now, less than half as much of it stands above the water as did of the
//   floating body.
#include "../support.hpp"
#include "measure.hpp"
#include "spawn.hpp"

#include <usph/standard_names.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>

using namespace usph;

namespace {

const engine::BehaviorInstanceDesc& instance_of_type(const engine::SceneDesc& scene, const std::string& type) {
  for (const auto& b : scene.behaviors)
    if (b.type_id == type) return b;
  FAIL("the ducky scene has no instance of " << type);
  throw;
}

double scalar_property(const engine::BehaviorInstanceDesc& b, const char* name) {
  const int k = b.type->find_property(name);
  REQUIRE(k >= 0);
  return b.values[k].number[0];
}

// The first time after `after` at which the instance's first track's weight is (or is not) positive.
double key_time(const engine::BehaviorInstanceDesc& b, double after, bool positive, double end) {
  for (double t = after; t <= end; t += 1e-4)
    if ((b.tracks[0].weight.scalar_at(t) > 0) == positive) return t;
  FAIL("no key of " << b.name << " after " << after);
  throw;
}

// Positions of the set's particles by id.
std::map<int32_t, engine::Vec3d> positions_by_id(const engine::Simulation& sim, int set) {
  const auto& p = sim.particles();
  const int x = p.find(USPH_FIELD_POSITION);
  const int32_t* sets = p.ints(p.find(USPH_FIELD_SET));
  const int32_t* id = p.ints(p.find(USPH_FIELD_ID));
  std::map<int32_t, engine::Vec3d> out;
  for (uint32_t i = 0; i < p.size(); ++i)
    if (sets[i] == set) out[id[i]] = {p.floats(x, 0)[i], p.floats(x, 1)[i], p.floats(x, 2)[i]};
  return out;
}

int set_named(const engine::SceneDesc& scene, const std::string& name) {
  for (std::size_t k = 0; k < scene.sets.size(); ++k)
    if (scene.sets[k].name == name) return int(k);
  FAIL("the ducky scene has no set " << name);
  throw;
}

double distance(const engine::Vec3d& a, const engine::Vec3d& b) {
  return std::sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) + (a[2] - b[2]) * (a[2] - b[2]));
}

struct ShapeChange {
  double mean, largest, mean_distance;  // of |d_ij - d_ij(reference)|; mean d_ij(reference)
};

// How the distances of particle pairs (each with the one half the set further on in id order)
// changed since `reference`.
ShapeChange shape_change(const std::map<int32_t, engine::Vec3d>& reference,
                                       const std::map<int32_t, engine::Vec3d>& now) {
  std::vector<engine::Vec3d> a, b;
  for (const auto& [id, x] : reference) {
    const auto it = now.find(id);
    REQUIRE(it != now.end());
    a.push_back(x), b.push_back(it->second);
  }
  const std::size_t n = a.size(), half = n / 2;
  double sum = 0, largest = 0, distances = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const std::size_t j = (i + half) % n;
    const double change = std::fabs(distance(b[i], b[j]) - distance(a[i], a[j]));
    sum += change, largest = std::max(largest, change), distances += distance(a[i], a[j]);
  }
  return {sum / double(n), largest, distances / double(n)};
}

// The region's volume over s^d: how many particles of the rest lattice it holds (sampled at s/8).
double capacity(const std::vector<engine::Region>& regions, const engine::ParticleSetDesc& mould, double s, int dim) {
  const double h = s / 8;
  long count = 0;
  const long nx = long((mould.max[0] - mould.min[0]) / h) + 1, ny = long((mould.max[1] - mould.min[1]) / h) + 1;
  const long nz = dim == 3 ? long((mould.max[2] - mould.min[2]) / h) + 1 : 1;
  for (long k = 0; k < nz; ++k)
    for (long j = 0; j < ny; ++j)
      for (long i = 0; i < nx; ++i) {
        const engine::Vec3d p{mould.min[0] + (i + 0.5) * h, mould.min[1] + (j + 0.5) * h,
                              dim == 3 ? mould.min[2] + (k + 0.5) * h : 0.0};
        count += engine::inside_any(regions, p, dim) ? 1 : 0;
      }
  return double(count) * std::pow(h / s, dim);
}

// The water's level beside the body: its top particles plus half a spacing, in bands five
// spacings wide on both sides in x (in 3D, over the body's extent in z), the median of their
// columns' tops.
double water_level(const engine::Simulation& sim, int body, int water, double s) {
  const auto bx = test::sample(sim, sim.scene().sets[body].name);
  const double left = *std::min_element(bx.x.begin(), bx.x.end()), right = *std::max_element(bx.x.begin(), bx.x.end());
  const double front = *std::min_element(bx.z.begin(), bx.z.end()), back = *std::max_element(bx.z.begin(), bx.z.end());
  const auto w = test::sample(sim, sim.scene().sets[water].name);
  std::map<std::pair<long, long>, double> column_top;
  for (std::size_t i = 0; i < w.x.size(); ++i) {
    const bool beside = (w.x[i] > left - 6 * s && w.x[i] < left - s) || (w.x[i] > right + s && w.x[i] < right + 6 * s);
    if (!beside || w.z[i] < front || w.z[i] > back) continue;
    const std::pair<long, long> column{long(std::floor(w.x[i] / s)), long(std::floor(w.z[i] / s))};
    const auto it = column_top.find(column);
    column_top[column] = it == column_top.end() ? w.y[i] : std::max(it->second, w.y[i]);
  }
  REQUIRE(column_top.size() >= 3);
  std::vector<double> tops;
  for (const auto& [column, top] : column_top) tops.push_back(top);
  std::sort(tops.begin(), tops.end());
  return tops[tops.size() / 2] + 0.5 * s;
}

// The level below which the fraction `submerged` of the body's particles lie, minus the water's.
double draft_error(const engine::Simulation& sim, int body, int water, double submerged, double s) {
  std::vector<double> heights = test::sample(sim, sim.scene().sets[body].name).y;
  std::sort(heights.begin(), heights.end());
  return heights[std::size_t(submerged * double(heights.size()))] - water_level(sim, body, water, s);
}

// The fraction of the body's particles above the water's level.
double above_water(const engine::Simulation& sim, int body, int water, double s) {
  const double level = water_level(sim, body, water, s);
  const auto heights = test::sample(sim, sim.scene().sets[body].name).y;
  return double(std::count_if(heights.begin(), heights.end(), [&](double y) { return y > level; })) / double(heights.size());
}

}  // namespace

namespace {

void check_ducky(const std::filesystem::path& file) {
  auto loaded = test::load_scene(file);
  const engine::SceneDesc& scene = loaded.scene;
  const double s = scene.spacing, end = scene.end_time;
  const int dim = scene.dimension;
  const auto& rigid = instance_of_type(scene, "rigid");
  const auto& fluid = instance_of_type(scene, "fluid");
  const auto& sink = instance_of_type(scene, "sink");
  const double harden = key_time(rigid, 0, true, end), melt = key_time(rigid, harden, false, end);
  const double release = key_time(sink, 0, true, end);
  const double submerged = scalar_property(rigid, USPH_PROP_REST_DENSITY) / scalar_property(fluid, USPH_PROP_REST_DENSITY);
  REQUIRE(harden < release);
  REQUIRE(release + 1.5 < melt);
  REQUIRE(melt + 0.5 <= end);
  REQUIRE(submerged < 1);
  const int duck = set_named(scene, "duck"), mould = set_named(scene, "mould"),
            water = set_named(scene, "water");
  const engine::ParticleSetDesc& shell = scene.sets[mould];
  REQUIRE(shell.shape == engine::ShapeKind::shell);

  engine::Simulation sim(scene);
  while (sim.time() < harden - 1e-3) sim.step();

  // It fills.
  const auto poured = positions_by_id(sim, duck);
  const double full = capacity(shell.parts, shell, s, dim);
  std::size_t inside = 0;
  for (const auto& [id, x] : poured) inside += engine::inside_any(shell.parts, x, dim) ? 1 : 0;
  // Fluid against a wall lies up to half a spacing beyond the parts' faces, between wall particles.
  std::vector<engine::Region> reach = shell.parts;
  reach.insert(reach.end(), shell.openings.begin(), shell.openings.end());
  for (engine::Region& r : reach) {
    r.radius += 0.5 * s;
    for (int c = 0; c < dim; ++c) r.min[c] -= 0.5 * s, r.max[c] += 0.5 * s;
  }
  std::size_t spilled = 0;  // neither in the mould nor in its filling spout
  for (const auto& [id, x] : poured) spilled += engine::inside_any(reach, x, dim) ? 0 : 1;
  const double expected = std::min(1.0, double(poured.size()) / full), filled = double(inside) / full;
  MESSAGE("poured " << poured.size() << " particles into a mould of " << full << " (expected fraction " << expected
                    << "), " << inside << " inside: fraction " << filled << "; " << spilled << " spilled");
  CHECK(expected > 0.95);  // the scene pours what fills the mould
  CHECK(filled > expected - 0.03);
  CHECK(spilled == 0);
  for (std::size_t k = 0; k < shell.parts.size(); ++k) {
    std::size_t in_part = 0;
    for (const auto& [id, x] : poured) in_part += engine::inside_any({reach[k]}, x, dim) ? 1 : 0;
    CAPTURE(k);
    CHECK(double(in_part) > 0.9 * capacity({shell.parts[k]}, shell, s, dim));
  }

  // Hardened, released: the mould is gone and the body falls, keeping its shape.
  while (sim.time() < harden + 1e-3) sim.step();
  const auto hardened = positions_by_id(sim, duck);
  while (sim.time() < release + 0.05) sim.step();
  CHECK(test::sample(sim, shell.name).x.empty());

  // It floats at its draft.
  double error_sum = 0;
  int samples = 0;
  double next_sample = melt - 1.0;
  while (sim.time() < melt - 1e-3) {
    sim.step();
    if (sim.time() >= next_sample) {
      error_sum += draft_error(sim, duck, water, submerged, s);
      ++samples;
      next_sample += 0.02;
    }
  }
  const double mean_error = error_sum / samples;
  const ShapeChange rigid_change = shape_change(hardened, positions_by_id(sim, duck));
  const auto floating = test::sample(sim, scene.sets[duck].name);
  const double above_floating = above_water(sim, duck, water, s);
  MESSAGE("floating: the level implied by density ratio " << submerged << " is " << mean_error / s
                                                          << " spacings from the water's (mean of " << samples
                                                          << " samples); pair distances changed by at most "
                                                          << rigid_change.largest / s << " spacings");
  CHECK(std::fabs(mean_error) <= 2 * s);
  CHECK(rigid_change.largest < 0.01 * s);
  CHECK(*std::min_element(floating.y.begin(), floating.y.end()) > 3 * s);  // off the floor: floating, not sunk

  // Keyed back to fluid, it melts.
  while (sim.time() < end) sim.step();
  const ShapeChange melted = shape_change(hardened, positions_by_id(sim, duck));
  const double above_melted = above_water(sim, duck, water, s);
  MESSAGE((end - melt) << " s after the melt key: pair distances changed by " << melted.mean / melted.mean_distance
                     << " of their mean on average, at most " << melted.largest / s << " spacings; above the water: "
                     << above_floating << " of the body floating, " << above_melted << " melted");
  CHECK(melted.mean > 0.05 * melted.mean_distance);
  CHECK(above_melted < 0.5 * above_floating);  // as dense as the water now: it no longer stands above it
}

}  // namespace

TEST_CASE("ducky (paper Fig. 7): poured into a mould, it fills, hardens, floats at its draft and melts") {
  check_ducky(test::scene_dir / "ducky_2d.json");
}

// scenes/ducky_3d_ci.json: scenes/ducky.json itself (its mould, keys and properties) at spacing
// 0.025 m instead of 0.015 m.
TEST_CASE("ducky 3D (paper Fig. 7): the 3D scene at a coarser spacing fills, hardens, floats at its draft and melts") {
  check_ducky(test::scene_dir / "ducky_3d_ci.json");
}
