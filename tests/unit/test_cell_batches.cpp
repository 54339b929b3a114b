// Cell batches: the neighbor search's cells and packed candidates against brute force, the
// engine's cell batches against neighbor lists, and the fluid's vector paths against its
// scalar path.
#include "cell_batches.hpp"
#include "neighbor_search.hpp"
#include "support.hpp"

#include "fluid_cells.hpp"  // plugins/fluid, on the include path

#include <doctest/doctest.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <random>
#include <string>
#include <vector>

using namespace usph;
using engine::NeighborSearch;
using engine::PositionArrays;

namespace {

struct Cloud {
  std::vector<float> x, y, z;
  uint32_t size() const { return static_cast<uint32_t>(x.size()); }
  PositionArrays view(unsigned dimension) const { return {x.data(), y.data(), dimension == 3 ? z.data() : nullptr, size()}; }
  Cloud permuted(std::span<const uint32_t> order) const {
    Cloud c;
    for (uint32_t i : order) c.x.push_back(x[i]), c.y.push_back(y[i]), c.z.push_back(z[i]);
    return c;
  }
};

// Uniform in [lo, hi)^d; with clumps, every third particle sits on the previous one.
Cloud random_cloud(uint32_t n, unsigned dimension, float lo, float hi, unsigned seed, bool clumps) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(lo, hi);
  Cloud c;
  for (uint32_t i = 0; i < n; ++i) {
    c.x.push_back(u(rng)), c.y.push_back(u(rng)), c.z.push_back(dimension == 3 ? u(rng) : 0.0f);
    if (clumps && i % 3 == 2) c.x[i] = c.x[i - 1], c.y[i] = c.y[i - 1], c.z[i] = c.z[i - 1];
  }
  return c;
}

struct SimdLevel {
  explicit SimdLevel(const std::string& level) { setenv("USPH_SIMD", level.c_str(), 1); }
  ~SimdLevel() { unsetenv("USPH_SIMD"); }
};

uint32_t bits(float f) { return std::bit_cast<uint32_t>(f); }

// Sorts, permutes, builds cells, then checks every block of cells: slots, padding, packed
// values, ascending candidates, and that each member's neighbors (brute force) are among them.
void check_cells(const Cloud& cloud, unsigned dimension, float radius) {
  NeighborSearch search;
  search.compute_sort_order(cloud.view(dimension), radius, dimension);
  const Cloud sorted = cloud.permuted(search.sort_order());
  search.build_cells(sorted.view(dimension), radius, dimension);
  const uint32_t n = sorted.size(), cells = search.cell_count();
  REQUIRE(search.has_cells());
  CHECK(search.cell_starts()[0] == 0);
  CHECK(search.cell_starts()[cells] == n);
  std::vector<int32_t> ids(n);
  for (uint32_t i = 0; i < n; ++i) ids[i] = static_cast<int32_t>(3 * i + 1);
  NeighborSearch::PackSource sources[3];
  sources[0].data = sorted.x.data();  // like a position: far-away padding
  sources[0].pad_with_value = true;
  sources[0].pad = bits(USPH_PADDING_POSITION);
  sources[1].data = ids.data();  // repeats the last candidate
  sources[2].value = bits(0.5f);  // a uniform weight: 0 on padding
  sources[2].pad_with_value = true;
  const float r2 = radius * radius;
  uint64_t pairs = 0;
  for (uint32_t first = 0; first < cells; first += 7) {
    const uint32_t last = std::min(cells, first + 7);
    const NeighborSearch::PackedCells packed = search.pack(first, last, sources, 3);
    CHECK(packed.slot_begin[0] == 0);
    for (uint32_t c = first; c < last; ++c) {
      const uint32_t begin = packed.slot_begin[c - first], end = packed.slot_begin[c - first + 1];
      const uint32_t real = search.candidate_count(c);
      CHECK(begin % USPH_CANDIDATE_PADDING == 0);
      CHECK(reinterpret_cast<std::uintptr_t>(packed.index + begin) % 64 == 0);
      CHECK(end - begin == search.padded_candidate_count(c));
      REQUIRE(real >= 1);
      const std::vector<uint32_t> candidates(packed.index + begin, packed.index + begin + real);
      CHECK(std::is_sorted(candidates.begin(), candidates.end()));
      CHECK(std::adjacent_find(candidates.begin(), candidates.end()) == candidates.end());
      for (uint32_t k = 0; k < real; ++k) {
        CHECK(packed.columns[0][begin + k] == bits(sorted.x[candidates[k]]));
        CHECK(static_cast<int32_t>(packed.columns[1][begin + k]) == ids[candidates[k]]);
        CHECK(packed.columns[2][begin + k] == bits(0.5f));
      }
      for (uint32_t k = begin + real; k < end; ++k) {
        CHECK(packed.index[k] == candidates.back());
        CHECK(packed.columns[0][k] == bits(USPH_PADDING_POSITION));
        CHECK(static_cast<int32_t>(packed.columns[1][k]) == ids[candidates.back()]);
        CHECK(packed.columns[2][k] == 0u);
      }
      for (uint32_t i = search.cell_starts()[c]; i < search.cell_starts()[c + 1]; ++i)
        for (uint32_t j = 0; j < n; ++j) {
          const float dx = sorted.x[j] - sorted.x[i], dy = sorted.y[j] - sorted.y[i];
          const float dz = dimension == 3 ? sorted.z[j] - sorted.z[i] : 0.0f;
          if (dx * dx + dy * dy + dz * dz >= r2) continue;
          pairs += i != j;
          if (!std::binary_search(candidates.begin(), candidates.end(), j)) {
            FAIL_CHECK("particle " << j << " is a neighbor of " << i << " but no candidate of its cell");
          }
        }
    }
  }
  CHECK(search.mean_neighbors() == doctest::Approx(double(pairs) / n));
}

}  // namespace

TEST_CASE("cell candidates hold every neighbor, packed by slot with padding") {
  for (const char* level : {"portable", "avx2", "avx512f", "best"}) {
    const SimdLevel simd(level);
    INFO("SIMD " << std::string(level));
    SUBCASE("3D, dense grid") { check_cells(random_cloud(3000, 3, 0.0f, 1.0f, 1, false), 3, 0.1f); }
    SUBCASE("2D") { check_cells(random_cloud(3000, 2, -1.0f, 1.0f, 2, false), 2, 0.05f); }
    SUBCASE("coincident points, many per cell") { check_cells(random_cloud(3000, 3, 0.0f, 1.0f, 3, true), 3, 0.3f); }
    SUBCASE("sparse domain (Morton cells)") { check_cells(random_cloud(500, 3, 0.0f, 100.0f, 4, false), 3, 0.5f); }
    SUBCASE("one particle") { check_cells(random_cloud(1, 3, 0.0f, 1.0f, 5, false), 3, 0.5f); }
  }
}

namespace {

// Periodic axes: every candidate's packed position is its own plus -L, 0 or +L along each
// periodic axis (0 along the others), and every minimum-image neighbor of a member is among its
// cell's candidates at exactly that image.
void check_periodic_cells(const Cloud& cloud, unsigned dimension, float radius, const engine::PeriodicDomain& domain) {
  NeighborSearch search;
  search.set_periodic(domain);
  search.compute_sort_order(cloud.view(dimension), radius, dimension);
  const Cloud sorted = cloud.permuted(search.sort_order());
  search.build_cells(sorted.view(dimension), radius, dimension);
  const std::vector<float>* axes[3] = {&sorted.x, &sorted.y, &sorted.z};
  NeighborSearch::PackSource sources[4];
  for (unsigned a = 0; a < dimension; ++a) {
    sources[a].data = axes[a]->data();
    sources[a].pad_with_value = true;
    sources[a].pad = bits(USPH_PADDING_POSITION);
    sources[a].position_axis = static_cast<int8_t>(a);
  }
  sources[dimension].value = bits(1.0f);
  const float r2 = radius * radius;
  const uint32_t n = sorted.size(), cells = search.cell_count();
  uint64_t pairs = 0, across = 0;
  for (uint32_t first = 0; first < cells; first += 5) {
    const uint32_t last = std::min(cells, first + 5);
    const NeighborSearch::PackedCells packed = search.pack(first, last, sources, dimension + 1);
    for (uint32_t c = first; c < last; ++c) {
      const uint32_t begin = packed.slot_begin[c - first], real = search.candidate_count(c);
      for (uint32_t k = begin; k < begin + real; ++k)
        for (unsigned a = 0; a < dimension; ++a) {
          const float own = (*axes[a])[packed.index[k]], period = domain.max[a] - domain.min[a];
          const float got = std::bit_cast<float>(packed.columns[a][k]);
          const bool image = got == own || (domain.periodic[a] && (got == own + period || got == own - period));
          if (!image) FAIL_CHECK("slot " << k << " axis " << a << ": " << got << " is no image of " << own);
        }
      for (uint32_t i = search.cell_starts()[c]; i < search.cell_starts()[c + 1]; ++i)
        for (uint32_t k = begin; k < begin + real; ++k) {
          const uint32_t j = packed.index[k];
          float delta[3] = {0, 0, 0};
          for (unsigned a = 0; a < dimension; ++a) delta[a] = std::bit_cast<float>(packed.columns[a][k]) - (*axes[a])[i];
          const bool shifted = std::bit_cast<float>(packed.columns[0][k]) != sorted.x[j] ||
                               std::bit_cast<float>(packed.columns[1][k]) != sorted.y[j] ||
                               (dimension == 3 && std::bit_cast<float>(packed.columns[2][k]) != sorted.z[j]);
          const bool close = i != j && delta[0] * delta[0] + delta[1] * delta[1] + delta[2] * delta[2] < r2;
          pairs += close;
          across += close && shifted;
        }
    }
  }
  // The pairs the candidates give equal the minimum-image pairs counted by brute force.
  uint64_t expected = 0;
  for (uint32_t i = 0; i < n; ++i)
    for (uint32_t j = 0; j < n; ++j) {
      if (i == j) continue;
      float d2 = 0;
      for (unsigned a = 0; a < dimension; ++a) {
        const float xj = (*axes[a])[j], xi = (*axes[a])[i], period = domain.max[a] - domain.min[a];
        float dx = std::fabs(xj - xi);  // as the candidates give it: (x_j + shift) - x_i
        if (domain.periodic[a]) dx = std::min({dx, std::fabs((xj + period) - xi), std::fabs((xj - period) - xi)});
        d2 += dx * dx;
      }
      expected += d2 < r2;
    }
  CHECK(pairs == expected);
  CHECK(across > 0);
  CHECK(search.mean_neighbors() == doctest::Approx(double(expected) / n));
}

engine::PeriodicDomain periodic_unit_box(bool px, bool py, bool pz) {
  engine::PeriodicDomain d;
  const bool axes[3] = {px, py, pz};
  for (int a = 0; a < 3; ++a) d.periodic[a] = axes[a], d.min[a] = 0.0f, d.max[a] = 1.0f;
  return d;
}

}  // namespace

TEST_CASE("a column with one value packs as that constant, with the same bits in every slot") {
  const unsigned dimension = 3;
  const float radius = 0.12f;
  const Cloud cloud = random_cloud(3000, dimension, 0.0f, 1.0f, 11, false);
  NeighborSearch search;
  search.compute_sort_order(cloud.view(dimension), radius, dimension);
  const Cloud sorted = cloud.permuted(search.sort_order());
  search.build_cells(sorted.view(dimension), radius, dimension);
  const uint32_t n = sorted.size(), cells = search.cell_count();
  std::vector<float> volume(n, 0.25f), weight(n, 1.0f);
  std::vector<int32_t> ids(n);
  for (uint32_t i = 0; i < n; ++i) ids[i] = static_cast<int32_t>(i);
  std::vector<NeighborSearch::PackSource> from_arrays(4);
  from_arrays[0].data = sorted.x.data();
  from_arrays[0].pad_with_value = true;
  from_arrays[0].pad = bits(USPH_PADDING_POSITION);
  from_arrays[0].position_axis = 0;
  from_arrays[1].data = volume.data();
  from_arrays[2].data = ids.data();
  from_arrays[3].data = weight.data();  // a weight: 0 on padding
  from_arrays[3].pad_with_value = true;
  std::vector<const void*> arrays;
  for (const auto& source : from_arrays) arrays.push_back(source.data);
  // Every slot of cells [first, last) packed from `sources`, column by column.
  const auto pack_all = [&](const std::vector<NeighborSearch::PackSource>& sources) {
    std::vector<std::vector<uint32_t>> columns(sources.size());
    for (uint32_t first = 0; first < cells; first += 5) {
      const uint32_t last = std::min(cells, first + 5);
      const NeighborSearch::PackedCells packed = search.pack(first, last, sources.data(), 4);
      for (std::size_t s = 0; s < sources.size(); ++s)
        columns[s].insert(columns[s].end(), packed.columns[s], packed.columns[s] + packed.slots);
    }
    return columns;
  };
  std::vector<NeighborSearch::PackSource> sources = from_arrays;
  engine::pack_uniform_as_constants(sources, arrays, n);
  CHECK(sources[0].data == sorted.x.data());  // positions are always packed
  CHECK(sources[1].data == nullptr);
  CHECK(sources[1].value == bits(0.25f));
  CHECK(sources[2].data == ids.data());
  CHECK(sources[3].data == nullptr);
  CHECK(sources[3].value == bits(1.0f));
  CHECK(pack_all(sources) == pack_all(from_arrays));
  // Written since: the column is packed from its array again.
  volume[n / 2] = 0.5f;
  engine::pack_uniform_as_constants(sources, arrays, n);
  CHECK(sources[1].data == volume.data());
  CHECK(sources[3].data == nullptr);
  CHECK(pack_all(sources) == pack_all(from_arrays));
}

TEST_CASE("periodic cell candidates are minimum images, packed at their shifted positions") {
  for (const char* level : {"portable", "avx2", "avx512f", "best"}) {
    const SimdLevel simd(level);
    INFO("SIMD " << std::string(level));
    SUBCASE("2D, periodic x") { check_periodic_cells(random_cloud(1500, 2, 0.0f, 1.0f, 11, false), 2, 0.07f, periodic_unit_box(true, false, false)); }
    SUBCASE("2D, periodic x and y") { check_periodic_cells(random_cloud(1500, 2, 0.0f, 1.0f, 12, false), 2, 0.1f, periodic_unit_box(true, true, false)); }
    SUBCASE("3D, periodic x and z") { check_periodic_cells(random_cloud(2000, 3, 0.0f, 1.0f, 13, false), 3, 0.15f, periodic_unit_box(true, false, true)); }
    SUBCASE("3D, all periodic, three cells") { check_periodic_cells(random_cloud(1500, 3, 0.0f, 1.0f, 14, false), 3, 0.3f, periodic_unit_box(true, true, true)); }
    SUBCASE("3D, two cells per period") { check_periodic_cells(random_cloud(800, 3, 0.0f, 1.0f, 15, true), 3, 0.45f, periodic_unit_box(true, true, false)); }
  }
}

TEST_CASE("build_cells refuses storage not sorted at its radius") {
  const Cloud cloud = random_cloud(2000, 3, 0.0f, 1.0f, 6, false);
  NeighborSearch search;
  search.compute_sort_order(cloud.view(3), 0.1f, 3);
  CHECK_THROWS_AS(search.build_cells(cloud.view(3), 0.1f, 3), std::logic_error);
}

namespace {

// Runs a scene for a few steps, once with cell batches and once with neighbor lists forced.
std::vector<engine::ParticleStore> run_both_ways(const char* scene, int steps) {
  std::vector<engine::ParticleStore> out;
  for (const bool lists : {false, true}) {
    if (lists) setenv("USPH_NEIGHBOR_LISTS", "1", 1);
    auto loaded = test::load_scene(test::scene_dir / scene);
    engine::Simulation sim(loaded.scene);
    for (int k = 0; k < steps; ++k) sim.step();
    unsetenv("USPH_NEIGHBOR_LISTS");
    out.push_back(sim.particles());
  }
  return out;
}

// Largest difference of a float field between two runs, relative to its largest magnitude,
// matching particles by id.
double relative_difference(const engine::ParticleStore& a, const engine::ParticleStore& b, const char* field,
                           int component = 0) {
  const int fa = a.find(field), fb = b.find(field);
  const int32_t* ida = a.ints(a.find(USPH_FIELD_ID));
  const int32_t* idb = b.ints(b.find(USPH_FIELD_ID));
  std::vector<uint32_t> at(a.size());
  for (uint32_t i = 0; i < b.size(); ++i) at[idb[i]] = i;
  double scale = 0, diff = 0;
  for (uint32_t i = 0; i < a.size(); ++i) {
    const float va = a.floats(fa, component)[i], vb = b.floats(fb, component)[at[ida[i]]];
    scale = std::max(scale, double(std::abs(va)));
    diff = std::max(diff, double(std::abs(va - vb)));
  }
  return scale > 0 ? diff / scale : diff;
}

// The same for a vec3 field, relative to its largest norm: a component that is nearly 0
// everywhere (the horizontal acceleration of water at rest) is compared at the field's scale.
double relative_vector_difference(const engine::ParticleStore& a, const engine::ParticleStore& b, const char* field) {
  double worst = 0, scale = 0;
  for (int c = 0; c < 3; ++c) {
    const float* va = a.floats(a.find(field), c);
    for (uint32_t i = 0; i < a.size(); ++i) scale = std::max(scale, double(std::abs(va[i])));
  }
  for (int c = 0; c < 3; ++c) {
    const float* va = a.floats(a.find(field), c);
    double component_scale = 0;
    for (uint32_t i = 0; i < a.size(); ++i) component_scale = std::max(component_scale, double(std::abs(va[i])));
    worst = std::max(worst, relative_difference(a, b, field, c) * component_scale / std::max(scale, 1e-30));
  }
  return worst;
}

}  // namespace

TEST_CASE("cell batches give the neighbor lists' results within round-off") {
  for (const char* scene : {"dam_break.json", "bench/dam_break_25k.json"}) {
    INFO(scene);
    const auto runs = run_both_ways(scene, 2);
    CHECK(relative_difference(runs[0], runs[1], "density") < 1e-5);
    CHECK(relative_difference(runs[0], runs[1], USPH_FIELD_VOLUME) < 1e-5);
    // One ulp of a density sum (6e-5 kg/m^3 at 1000) moves the Tait pressure by c^2 of it and an
    // acceleration by about c^2 ulp / (rho0 s): 0.01 m/s^2, 1e-3 of g, at c = 30 m/s and s = 5 mm. A
    // wrong path (a candidate dropped or counted twice) is off by percents.
    CHECK(relative_vector_difference(runs[0], runs[1], USPH_FIELD_ACCELERATION) < 5e-3);
  }
}

TEST_CASE("the fluid's vector paths agree with its scalar path") {
  // A jittered block of fluid on a floor of solids, sorted and packed by the engine's search.
  const float s = 0.02f, h = 2 * s;
  Cloud cloud;
  std::vector<float> weight, volume, mass, vx, vy, vz;
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> jitter(-0.1f * s, 0.1f * s), speed(-0.5f, 0.5f);
  for (int k = 0; k < 16; ++k)
    for (int j = -2; j < 16; ++j)
      for (int i = 0; i < 16; ++i) {
        const bool solid = j < 0;
        cloud.x.push_back(i * s + jitter(rng)), cloud.y.push_back(j * s + (solid ? 0.0f : jitter(rng)));
        cloud.z.push_back(k * s + jitter(rng));
        weight.push_back(solid ? 0.0f : 1.0f), volume.push_back(s * s * s * (solid ? 0.9f : 1.0f));
        mass.push_back(1000.0f * s * s * s), vx.push_back(speed(rng)), vy.push_back(speed(rng)), vz.push_back(speed(rng));
      }
  NeighborSearch search;
  search.compute_sort_order(cloud.view(3), h, 3);
  const auto order = search.sort_order();
  const auto gather = [&](const std::vector<float>& v) {
    std::vector<float> out;
    for (uint32_t i : order) out.push_back(v[i]);
    return out;
  };
  const Cloud p = cloud.permuted(order);
  const auto w = gather(weight), V = gather(volume), m = gather(mass), u = gather(vx), v = gather(vy), q = gather(vz);
  search.build_cells(p.view(3), h, 3);
  const uint32_t n = p.size();
  const float rho0 = 1000, c = 20, gamma = 7, nu = 1e-3f, alpha = 0.05f;
  const usph::PropertyView<float> weights{w.data(), 1}, rest{&rho0, 0}, sound{&c, 0}, exponent{&gamma, 0},
      viscosity{&nu, 0}, artificial{&alpha, 0};

  struct Result {
    std::vector<float> rho, pressure, ax, ay, az;
  };
  // Per-particle properties (stride 1): the same values as the uniform ones, or varied.
  std::vector<float> nu_each(n, nu), alpha_each(n, alpha), c_each(n, c), nu_varied(n), alpha_varied(n), c_varied(n);
  for (uint32_t i = 0; i < n; ++i) {
    nu_varied[i] = nu * (1.0f + float(i % 7) / 7.0f);
    alpha_varied[i] = alpha * (1.0f + float(i % 5) / 5.0f);
    c_varied[i] = c * (1.0f + float(i % 3) / 6.0f);
  }
  // Walls without particles (wall_volume and its gradient), nonzero on some particles.
  // Walls without particles (wall_volume, its gradient and the walls' moment), nonzero on some
  // particles, so the wall-extrapolated pressure path runs too.
  std::vector<float> wall(n, 0.0f), wall_gx(n, 0.0f), wall_gy(n, 0.0f), wall_gz(n, 0.0f);
  std::vector<float> wall_m[6];
  for (auto& m : wall_m) m.assign(n, 0.0f);
  for (uint32_t i = 0; i < n; i += 3) {
    wall[i] = 0.1f * float(i % 4);
    wall_gx[i] = 3.0f, wall_gy[i] = -20.0f * float(i % 2), wall_gz[i] = 1.5f;
    const float moment[6] = {0.2f, 0.3f * float(i % 2), 0.1f, 0.05f, -0.02f, 0.01f};
    for (int k = 0; k < 6; ++k) wall_m[k][i] = moment[k];
  }
  enum class Props { uniform, per_particle_equal, per_particle_varied };
  // A 1:10 mixture for the number-density pressure force: every third particle ten times heavier.
  std::vector<float> mass_mixed(m);
  for (uint32_t i = 0; i < n; i += 3) mass_mixed[i] *= 10.0f;
  const int32_t number = usph_fluid::kNumber;
  // All fluid: the floor is fluid too, by one uniform weight (the loops then leave out the solid
  // terms) or by a weight per particle.
  enum class AllFluid { no, uniform, per_particle };
  const float one = 1.0f;
  const std::vector<float> ones(n, 1.0f);
  std::vector<float> body_x(n), body_y(n), body_z(n);
  const auto run = [&](usph::simd::Level level, Props props = Props::uniform,
                       uint32_t gather_limit = usph_fluid::kCellSlots, bool number_form = false, bool mixed = false,
                       const float* body = nullptr, AllFluid all_fluid = AllFluid::no) {
    const usph::PropertyView<float> weights_used = all_fluid == AllFluid::no        ? weights
                                                   : all_fluid == AllFluid::uniform ? usph::PropertyView<float>{&one, 0}
                                                                                    : usph::PropertyView<float>{ones.data(), 1};
    const std::vector<float>& w_used = all_fluid == AllFluid::no ? w : ones;
    const std::vector<float>& m_used = mixed ? mass_mixed : m;
    const usph_fluid::CellPaths paths = usph_fluid::cell_paths_for(level);
    const bool varied = props == Props::per_particle_varied, uniform = props == Props::uniform;
    const usph::PropertyView<float> nu_view = uniform ? viscosity : usph::PropertyView<float>{(varied ? nu_varied : nu_each).data(), 1};
    const usph::PropertyView<float> alpha_view =
        uniform ? artificial : usph::PropertyView<float>{(varied ? alpha_varied : alpha_each).data(), 1};
    const usph::PropertyView<float> c_view = uniform ? sound : usph::PropertyView<float>{(varied ? c_varied : c_each).data(), 1};
    Result r{std::vector<float>(n, 0), std::vector<float>(n, 0), std::vector<float>(n, 0), std::vector<float>(n, 0),
             std::vector<float>(n, 0)};
    const auto pos = [&](const float* data, bool position) {
      NeighborSearch::PackSource src;
      src.data = data;
      src.pad_with_value = position;
      src.pad = bits(USPH_PADDING_POSITION);
      return src;
    };
    for (uint32_t first = 0; first < search.cell_count(); first += 8) {
      const uint32_t last = std::min(search.cell_count(), first + 8);
      NeighborSearch::PackSource weight_source = pos(w_used.data(), true);
      weight_source.pad = 0;
      [[maybe_unused]] const auto& m = m_used;
      const NeighborSearch::PackSource density_sources[] = {pos(p.x.data(), true), pos(p.y.data(), true),
                                                            pos(p.z.data(), true), pos(V.data(), false), weight_source};
      auto k = search.pack(first, last, density_sources, 5);
      const auto col = [&](int s) { return reinterpret_cast<const float*>(k.columns[s]); };
      const usph_fluid::CellView cells{last - first, search.cell_starts() + first, k.slot_begin};
      paths.density(usph_fluid::DensityCells{cells, p.x.data(), p.y.data(), p.z.data(), m.data(), col(0), col(1), col(2),
                                             col(3), col(4), wall.data(), r.rho.data(), r.pressure.data(), weights_used, rest,
                                             sound, exponent, USPH_KERNEL_CUBIC_SPLINE, h, 1.0f, 3});
    }
    for (uint32_t first = 0; first < search.cell_count(); first += 8) {
      const uint32_t last = std::min(search.cell_count(), first + 8);
      NeighborSearch::PackSource weight_source = pos(w_used.data(), true);
      weight_source.pad = 0;
      const auto& m = m_used;
      const NeighborSearch::PackSource force_sources[] = {
          pos(p.x.data(), true), pos(p.y.data(), true), pos(p.z.data(), true), pos(u.data(), false),
          pos(v.data(), false),  pos(q.data(), false),  pos(m.data(), false),  pos(V.data(), false),
          pos(r.rho.data(), false), pos(r.pressure.data(), false), weight_source};
      auto k = search.pack(first, last, force_sources, 11);
      const auto col = [&](int s) { return reinterpret_cast<const float*>(k.columns[s]); };
      const usph_fluid::CellView cells{last - first, search.cell_starts() + first, k.slot_begin};
      usph_fluid::ForceCells force{cells, p.x.data(), p.y.data(), p.z.data(), u.data(), v.data(), q.data(),
                                         r.rho.data(), r.pressure.data(), wall_gx.data(), wall_gy.data(), wall_gz.data(), wall_m[0].data(),
                                         wall_m[1].data(), wall_m[2].data(), wall_m[3].data(), wall_m[4].data(),
                                         wall_m[5].data(), col(0), col(1), col(2), col(3), col(4), col(5),
                                         col(6), col(7), col(8), col(9), col(10), k.index, r.ax.data(), r.ay.data(),
                                         r.az.data(), weights_used, rest, nu_view, alpha_view, c_view, uniform, true,
                                         USPH_KERNEL_CUBIC_SPLINE, h, 0.01f * h * h, 10.0f, h, 1.0f, 3, gather_limit};
      force.m = m.data();
      if (number_form) force.formulation = usph::PropertyView<int32_t>{&number, 0};
      if (body != nullptr) {  // wall_pressure "hydrostatic", the body acceleration the same on every particle
        std::fill(body_x.begin(), body_x.end(), body[0]);
        std::fill(body_y.begin(), body_y.end(), body[1]);
        std::fill(body_z.begin(), body_z.end(), body[2]);
        force.hydrostatic_walls = true;
        force.body_x = body_x.data(), force.body_y = body_y.data(), force.body_z = body_z.data();
        force.inv_wall_side = 2.0f / s;
      }
      paths.force(force);
    }
    return r;
  };
  const auto max_relative = [](const std::vector<float>& a, const std::vector<float>& b) {
    double scale = 0, diff = 0;
    for (std::size_t i = 0; i < a.size(); ++i) {
      scale = std::max(scale, double(std::abs(a[i])));
      diff = std::max(diff, double(std::abs(a[i] - b[i])));
    }
    return diff / std::max(scale, 1e-30);
  };
  const Result reference = run(usph::simd::Level::portable);
  CHECK(*std::max_element(reference.rho.begin(), reference.rho.end()) > 500.0f);  // the loops did run
  unsetenv("USPH_SIMD");
  const usph::simd::Level best = usph::simd::best_level();
  // Every particle fluid by one weight (no solid terms in the loops) or by one per particle (solid
  // terms selected away): the same sums on every path, within the round-off of the compiler fusing
  // multiply-adds differently in the two instantiations.
  for (usph::simd::Level level : {usph::simd::Level::portable, usph::simd::Level::avx2, usph::simd::Level::avx512}) {
    if (static_cast<int>(level) > static_cast<int>(best)) continue;
    INFO("all fluid, path " << usph::simd::level_name(level));
    const auto all = [&](AllFluid how) {
      return run(level, Props::uniform, usph_fluid::kCellSlots, false, false, nullptr, how);
    };
    const Result by_one = all(AllFluid::uniform), by_each = all(AllFluid::per_particle);
    CHECK(max_relative(by_each.ax, by_one.ax) < 1e-6);
    CHECK(max_relative(by_each.ay, by_one.ay) < 1e-6);
    CHECK(max_relative(by_each.az, by_one.az) < 1e-6);
    CHECK(max_relative(reference.ay, by_one.ay) > 1e-3);  // the floor's terms did change
  }
  for (usph::simd::Level level : {usph::simd::Level::avx2, usph::simd::Level::avx512}) {
    if (static_cast<int>(level) > static_cast<int>(best)) continue;
    INFO("path " << usph::simd::level_name(level));
    const Result r = run(level);
    CHECK(max_relative(reference.rho, r.rho) < 2e-6);
    CHECK(max_relative(reference.pressure, r.pressure) < 5e-5);
    CHECK(max_relative(reference.ax, r.ax) < 1e-4);
    CHECK(max_relative(reference.ay, r.ay) < 1e-4);
    CHECK(max_relative(reference.az, r.az) < 1e-4);
  }
  // Per-particle properties (gathered once per cell, or per particle in cells of very many
  // candidates): equal values give the uniform path's results within round-off (the compiler
  // may fuse multiply-adds differently in the two instantiations), varied ones agree across
  // paths like the uniform ones.
  const Result varied_reference = run(usph::simd::Level::portable, Props::per_particle_varied);
  CHECK(max_relative(reference.ax, varied_reference.ax) > 1e-3);  // the variation matters
  for (usph::simd::Level level : {usph::simd::Level::portable, usph::simd::Level::avx2, usph::simd::Level::avx512}) {
    if (static_cast<int>(level) > static_cast<int>(best)) continue;
    INFO("path " << usph::simd::level_name(level));
    const Result equal = run(level, Props::per_particle_equal), same = run(level);
    CHECK(max_relative(same.ax, equal.ax) < 1e-6);
    CHECK(max_relative(same.ay, equal.ay) < 1e-6);
    CHECK(max_relative(same.az, equal.az) < 1e-6);
    const Result r = run(level, Props::per_particle_varied);
    CHECK(max_relative(varied_reference.ax, r.ax) < 1e-4);
    CHECK(max_relative(varied_reference.az, r.az) < 1e-4);
    // Cells of more slots than the gather buffer take the per-particle gathers: every cell
    // here has more than 16.
    const Result fallback = run(level, Props::per_particle_varied, 16);
    CHECK(max_relative(varied_reference.ax, fallback.ax) < 1e-4);
    CHECK(max_relative(varied_reference.ay, fallback.ay) < 1e-4);
    CHECK(max_relative(varied_reference.az, fallback.az) < 1e-4);
  }
  // The number-density pressure force (density_formulation "number"): where every particle has
  // one mass it is the mass form's within round-off; with a 1:10 mixture of masses it differs,
  // and agrees across the paths.
  const Result number_mixed = run(usph::simd::Level::portable, Props::uniform, usph_fluid::kCellSlots, true, true);
  const Result mass_mixed_result = run(usph::simd::Level::portable, Props::uniform, usph_fluid::kCellSlots, false, true);
  CHECK(max_relative(number_mixed.ay, mass_mixed_result.ay) > 1e-2);
  for (usph::simd::Level level : {usph::simd::Level::portable, usph::simd::Level::avx2, usph::simd::Level::avx512}) {
    if (static_cast<int>(level) > static_cast<int>(best)) continue;
    INFO("path " << usph::simd::level_name(level) << ", number form");
    const Result same_mass = run(level, Props::uniform, usph_fluid::kCellSlots, true), plain = run(level);
    CHECK(max_relative(plain.ax, same_mass.ax) < 1e-5);
    CHECK(max_relative(plain.ay, same_mass.ay) < 1e-5);
    CHECK(max_relative(plain.az, same_mass.az) < 1e-5);
    const Result r = run(level, Props::per_particle_varied, usph_fluid::kCellSlots, true, true);
    const Result reference_r = run(usph::simd::Level::portable, Props::per_particle_varied, usph_fluid::kCellSlots, true, true);
    CHECK(max_relative(reference_r.ax, r.ax) < 1e-4);
    CHECK(max_relative(reference_r.ay, r.ay) < 1e-4);
    CHECK(max_relative(reference_r.az, r.az) < 1e-4);
  }
  // wall_pressure "hydrostatic" (Adami et al. 2012): on the particles with walls in reach and
  // nowhere else, the walls add -w rho0 / (G rho) M g to what they give at g = 0, and their
  // pressure, interpolated from the fluid neighbors on their side (weights W_ij, 1 up to the own
  // distance from the walls along grad V, 0 from half a spacing farther), takes the neighbors'
  // pressures carried to the particle by g: -w rho0 (p_w(g) - p_w(0)) / rho^2 grad V more (G = 1
  // here), p_w computed here by brute force over every fluid particle.
  const float g[3] = {0.5f, -9.81f, 0.25f}, none[3] = {0.0f, 0.0f, 0.0f};
  const usph::CubicSplineKernel kernel(h, 3);
  const auto wall_pressure = [&](const Result& r, uint32_t i, const float* body) {
    const double gradient_norm = std::sqrt(double(wall_gx[i]) * wall_gx[i] + double(wall_gy[i]) * wall_gy[i] +
                                           double(wall_gz[i]) * wall_gz[i]);
    const double normal[3] = {wall_gx[i] / gradient_norm, wall_gy[i] / gradient_norm, wall_gz[i] / gradient_norm};
    double weights = 0, sum = 0;
    for (uint32_t j = 0; j < n; ++j) {
      if (w[j] == 0.0f) continue;
      const double d[3] = {double(p.x[i]) - p.x[j], double(p.y[i]) - p.y[j], double(p.z[i]) - p.z[j]};
      const double distance = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
      if (distance >= h) continue;
      const double farther = normal[0] * d[0] + normal[1] * d[1] + normal[2] * d[2];
      const double weight = kernel.value(float(distance)) * std::clamp(1.0 - farther * 2.0 / s, 0.0, 1.0);
      weights += weight;
      sum += weight * (r.pressure[j] + r.rho[j] * (body[0] * d[0] + body[1] * d[1] + body[2] * d[2]));
    }
    return sum / weights;
  };
  for (usph::simd::Level level : {usph::simd::Level::portable, usph::simd::Level::avx2, usph::simd::Level::avx512}) {
    if (static_cast<int>(level) > static_cast<int>(best)) continue;
    INFO("path " << usph::simd::level_name(level) << ", hydrostatic walls");
    const Result at_rest = run(level, Props::uniform, usph_fluid::kCellSlots, false, false, none);
    const Result with_g = run(level, Props::uniform, usph_fluid::kCellSlots, false, false, g);
    double worst = 0, largest = 0, largest_carried = 0, scale = 0;  // scale: the accelerations' (round-off)
    for (uint32_t i = 0; i < n; ++i) {
      const double xx = wall_m[0][i], yy = wall_m[1][i], zz = wall_m[2][i], xy = wall_m[3][i], xz = wall_m[4][i],
                   yz = wall_m[5][i];
      const double rho = with_g.rho[i], c = w[i] * rho0 / rho;
      const bool walls = xx + yy + zz > 0.0;
      const double carried = walls ? -w[i] * rho0 * (wall_pressure(with_g, i, g) - wall_pressure(at_rest, i, none)) / (rho * rho) : 0.0;
      const double expected[3] = {-c * (xx * g[0] + xy * g[1] + xz * g[2]) + carried * wall_gx[i],
                                  -c * (xy * g[0] + yy * g[1] + yz * g[2]) + carried * wall_gy[i],
                                  -c * (xz * g[0] + yz * g[1] + zz * g[2]) + carried * wall_gz[i]};
      const double got[3] = {with_g.ax[i] - at_rest.ax[i], with_g.ay[i] - at_rest.ay[i], with_g.az[i] - at_rest.az[i]};
      for (int k = 0; k < 3; ++k) {
        worst = std::max(worst, std::abs(got[k] - expected[k]));
        largest = std::max(largest, std::abs(expected[k]));
      }
      scale = std::max({scale, double(std::abs(with_g.ax[i])), double(std::abs(with_g.ay[i])), double(std::abs(with_g.az[i]))});
      largest_carried = std::max(largest_carried, std::abs(carried * wall_gy[i]));
    }
    CHECK(largest > 1.0);          // walls in reach on some particles
    CHECK(largest_carried > 0.1);  // and the carried pressures matter
    MESSAGE("hydrostatic walls: worst " << worst << ", largest " << largest << ", carried " << largest_carried
                                        << ", accelerations " << scale);
    CHECK(worst < 1e-4 * largest + 1e-6 * scale + 1e-3);
  }
}

namespace {

// Water with two more neighbor passes that read what the fluid's read: number_density (state
// stage, neighbors' positions, on the set "left" only, so blocks at its edge are on part of
// their cells) and cohesion_cells (force stage, positions and masses).
constexpr const char* kSharedScene = R"({ "usph_scene": 1, "dimension": 3, "spacing": 0.05,
  "time": { "end": 1, "fixed_step": 0.001 },
  "particle_sets": [ { "name": "left", "box": { "min": [0, 0, 0], "max": [0.4, 0.6, 0.5] } },
                     { "name": "right", "box": { "min": [0.4, 0, 0], "max": [0.8, 0.6, 0.5] } } ],
  "behaviors": [ { "type": "gravity", "particles": ["left", "right"] },
                 { "type": "box_walls", "particles": ["left", "right"],
                   "properties": { "min": [0, 0, 0], "max": [1.5, 1, 0.5] } },
                 { "type": "fluid", "particles": ["left", "right"], "properties": { "speed_of_sound": 20 } },
                 { "type": "number_density", "particles": ["left"] },
                 { "type": "cohesion_cells", "particles": ["left", "right"], "properties": { "strength": 5 } } ] })";

engine::ParticleStore run_shared(bool shared, int steps) {
  if (!shared) setenv("USPH_NO_SHARED_PACKING", "1", 1);
  auto loaded = test::load_scene(test::write_temp("shared_packing.json", kSharedScene));
  engine::Simulation sim(loaded.scene);
  unsetenv("USPH_NO_SHARED_PACKING");
  for (int k = 0; k < steps; ++k) sim.step();
  if (shared) {
    // Each source once per group. State: density's x, y, z, volume and weight (1 everywhere,
    // handed over uniform), number_density's x, y, z and its own weight: 6 instead of 9. Force:
    // pressure_viscosity's 11 (x, v, mass, volume, density, pressure, weight), cohesion_cells'
    // x, mass and weight (the fluid's, 1): 11 instead of 16.
    const auto& groups = sim.graph().groups();
    REQUIRE(groups.size() == 3);
    CHECK(sim.shared_candidates().source_count(0) == 6);
    CHECK(sim.shared_candidates().source_count(1) == 11);
  }
  return sim.particles();
}

}  // namespace

TEST_CASE("shared candidate packing changes no bit of the results") {
  // Shared: one packing per block for the passes with weight on all its cells, positions,
  // volumes and weights kept from the state group to the force group; not shared: each pass
  // packs its own, as the conformance kit checks plugins.
  const engine::ParticleStore shared = run_shared(true, 5), own = run_shared(false, 5);
  REQUIRE(shared.size() == own.size());
  for (const char* field : {USPH_FIELD_POSITION, USPH_FIELD_VELOCITY, USPH_FIELD_ACCELERATION})
    for (int c = 0; c < 3; ++c) {
      INFO(field << " " << c);
      const float* a = shared.floats(shared.find(field), c);
      const float* b = own.floats(own.find(field), c);
      CHECK(std::memcmp(a, b, shared.size() * sizeof(float)) == 0);
    }
  for (const char* field : {"density", "number_density"}) {
    INFO(field);
    const float* a = shared.floats(shared.find(field));
    const float* b = own.floats(own.find(field));
    CHECK(std::memcmp(a, b, shared.size() * sizeof(float)) == 0);
  }
  // The scene does what it is for: number_density on the left set only, cohesion pulling.
  const float* n = shared.floats(shared.find("number_density"));
  CHECK(std::count_if(n, n + shared.size(), [](float x) { return x > 0; }) > 0);
  CHECK(std::count(n, n + shared.size(), 0.0f) > 0);
}
