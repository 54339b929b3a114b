// box_walls' dummy-lattice tables (plugins/box_walls/lattice_table.hpp) against brute-force
// sums over particles: a particle of the rest lattice next to a tank's faces, edges and corners,
// or around an obstacle, has its own discrete sum plus the walls' equal to the bulk's lattice sum
// (so the fluid has the rest density there), and a uniform pressure is in balance (the gradient
// sums cancel); the tables agree with direct summation between nodes and with their own
// finite differences.
#include "face_friction.hpp"
#include "lattice_table.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <numbers>
#include <random>
#include <type_traits>

using usph_walls::box_wall_sums;
using usph_walls::kInside;
using usph_walls::kOutside;

namespace {

// In units of the spacing (s = 1): the tank [0, 30]^D, the obstacle [10, 20]^D, the rest lattice
// at half-integer coordinates.
constexpr float kLo[3] = {0, 0, 0}, kHi[3] = {30, 30, 30};
constexpr float kBlockLo[3] = {10, 10, 10}, kBlockHi[3] = {20, 20, 20};

// V at x and grad V into g.
template <std::size_t D>
float box_wall_volume(const usph_walls::WallTables<D>& tables, const float* x, const float* lo, const float* hi,
                      float inv_s, float* g) {
  const usph_walls::WallSums sums = box_wall_sums(tables, x, lo, hi, inv_s);
  for (int k = 0; k < 3; ++k) g[k] = sums.gradient[k];
  return sums.volume;
}

bool inside(const float* x, const float* lo, const float* hi, unsigned d) {
  for (unsigned k = 0; k < d; ++k)
    if (x[k] < lo[k] || x[k] > hi[k]) return false;
  return true;
}

// The kernel sum, its gradient and its moment sum grad W (x_j - x)^T (row-major 3 x 3) at x over
// the rest lattice's nodes for which `keep` holds.
template <std::size_t D, class Kernel, class Keep>
double particle_sum(const Kernel& W, float f, const float* x, Keep keep, double* gradient, double* moment = nullptr) {
  const int reach = static_cast<int>(std::ceil(f)) + 1;
  double sum = 0.0;
  for (unsigned k = 0; k < 3; ++k) gradient[k] = 0.0;
  if (moment)
    for (unsigned k = 0; k < 9; ++k) moment[k] = 0.0;
  int lo[3], hi[3];
  for (unsigned k = 0; k < 3; ++k) {
    lo[k] = k < D ? static_cast<int>(std::floor(x[k])) - reach : 0;
    hi[k] = k < D ? static_cast<int>(std::floor(x[k])) + reach : 0;
  }
  for (int i = lo[0]; i <= hi[0]; ++i)
    for (int j = lo[1]; j <= hi[1]; ++j)
      for (int l = lo[2]; l <= hi[2]; ++l) {
        const float y[3] = {i + 0.5f, j + 0.5f, D == 3 ? l + 0.5f : 0.0f};
        if (!keep(y)) continue;
        double r2 = 0.0, dx[3] = {0, 0, 0};
        for (unsigned k = 0; k < D; ++k) dx[k] = x[k] - y[k], r2 += dx[k] * dx[k];
        const float r = static_cast<float>(std::sqrt(r2));
        sum += W.value(r);
        for (unsigned k = 0; k < D; ++k) gradient[k] += W.gradient_factor(r) * dx[k];
        if (moment)
          for (unsigned k = 0; k < D; ++k)
            for (unsigned l = 0; l < D; ++l) moment[3 * k + l] -= W.gradient_factor(r) * dx[k] * dx[l];
      }
  return sum;
}

// Every rest-lattice particle within three spacings of the tank's lower faces, and every one
// within three spacings around the obstacle: fluid sum + wall sum = the bulk's sum, the
// gradients cancel, and the fluid's moment + the walls' = the bulk's (G times the identity).
template <std::size_t D, class Kernel>
void check_rest_lattice(const Kernel& W, float f) {
  const usph_walls::WallTables<D> tank(W, f, kInside), block(W, f, kOutside);
  double bulk_gradient[3];
  const float centre[3] = {15.5f, 15.5f, 15.5f};
  const double bulk = particle_sum<D>(W, f, centre, [](const float*) { return true; }, bulk_gradient);
  double bulk_moment[9];
  particle_sum<D>(W, f, centre, [](const float*) { return true; }, bulk_gradient, bulk_moment);
  double worst_density = 0.0, worst_balance = 0.0, worst_moment = 0.0;
  const auto check = [&](const float* x, bool in_tank) {
    double fluid_gradient[3], fluid_moment[9];
    const double fluid = particle_sum<D>(W, f, x, [&](const float* y) {
      return in_tank ? inside(y, kLo, kHi, D) : !inside(y, kBlockLo, kBlockHi, D);
    }, fluid_gradient, fluid_moment);
    const usph_walls::WallSums w =
        in_tank ? box_wall_sums(tank, x, kLo, kHi, 1.0f) : box_wall_sums(block, x, kBlockLo, kBlockHi, 1.0f);
    worst_density = std::max(worst_density, std::abs(fluid + w.volume - bulk) / bulk);
    for (unsigned k = 0; k < D; ++k) worst_balance = std::max(worst_balance, std::abs(fluid_gradient[k] + w.gradient[k]));
    const int off[3][3] = {{-1, 0, 1}, {0, -1, 2}, {1, 2, -1}};  // xy, xz, yz in WallSums::cross
    for (unsigned k = 0; k < D; ++k)
      for (unsigned l = 0; l < D; ++l) {
        const double wall = k == l ? w.moment[k] : w.cross[off[k][l]];
        worst_moment = std::max(worst_moment, std::abs(fluid_moment[3 * k + l] + wall - bulk_moment[3 * k + l]));
      }
  };
  const int n = D == 3 ? 4 : 6;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j)
      for (int l = 0; l < (D == 3 ? n : 1); ++l) {
        const float corner[3] = {i + 0.5f, j + 0.5f, D == 3 ? l + 0.5f : 0.0f};
        check(corner, true);
        const float face[3] = {i + 0.5f, 15.5f, D == 3 ? l + 0.5f : 0.0f};
        check(face, true);
        // Around the obstacle's lower corner, outside it.
        const float near[3] = {kBlockLo[0] - 2.5f + i, kBlockLo[1] - 2.5f + j, D == 3 ? kBlockLo[2] - 2.5f + l : 0.0f};
        if (!inside(near, kBlockLo, kBlockHi, D)) check(near, false);
      }
  INFO("D = " << D << ", support " << f << " spacings: bulk sum " << bulk);
  CHECK(worst_density < 1e-5);
  // The gradient sums are of order 1 per spacing: they cancel to float round-off.
  CHECK(worst_balance < 1e-5);
  CHECK(worst_moment < 1e-5);
  CHECK(bulk_moment[0] == doctest::Approx(usph::lattice_sums(std::is_same_v<Kernel, usph::CubicSplineKernel>
                                                                 ? USPH_KERNEL_CUBIC_SPLINE
                                                                 : USPH_KERNEL_WENDLAND_C2,
                                                             D, 1.0f, f)
                                              .gradient)
                              .epsilon(1e-5));
}

}  // namespace

TEST_CASE("box walls: a rest-lattice particle at a face, an edge or a corner has the bulk's kernel sum") {
  for (const float f : {1.5f, 2.0f, 2.5f}) {
    check_rest_lattice<2>(usph::CubicSplineKernel(f, 2), f);
    check_rest_lattice<2>(usph::WendlandC2Kernel(f, 2), f);
  }
  check_rest_lattice<3>(usph::CubicSplineKernel(2.5f, 3), 2.5f);
  check_rest_lattice<3>(usph::WendlandC2Kernel(1.5f, 3), 1.5f);
}

TEST_CASE("box walls: the tables agree with direct sums between nodes and with their finite differences") {
  const float f = 2.2f;  // off the usual supports: nodes every 1/16 spacing do not align with it
  const usph::CubicSplineKernel W(f, 3);
  const usph_walls::WallTables<3> tank(W, f, kInside);
  std::mt19937 random(7);
  std::uniform_real_distribution<float> near_face(0.3f, 2.1f), along(3.0f, 27.0f);
  double worst_value[3] = {0, 0, 0}, worst_gradient[3] = {0, 0, 0};  // by the number of faces in reach
  for (int n = 0; n < 300; ++n) {
    // Within reach of one, two or three faces of the tank's lower corner.
    float at[3];
    for (int k = 0; k < 3; ++k) at[k] = n % 3 > k ? along(random) : near_face(random);
    float g[3], unused[3];
    const float v = box_wall_volume(tank, at, kLo, kHi, 1.0f, g);
    double u[3];
    unsigned m = 0;
    for (int k = 0; k < 3; ++k)
      if (at[k] < f) u[m++] = at[k];
    const double exact = usph_walls::dummy_sum<3>(W, f, kInside, u, m).value;
    worst_value[m - 1] = std::max(worst_value[m - 1], std::abs(v - exact));
    const float step = 1e-2f;
    for (int k = 0; k < 3; ++k) {
      float up[3] = {at[0], at[1], at[2]}, down[3] = {at[0], at[1], at[2]};
      up[k] += step, down[k] -= step;
      const double difference =
          (box_wall_volume(tank, up, kLo, kHi, 1.0f, unused) - box_wall_volume(tank, down, kLo, kHi, 1.0f, unused)) /
          (2.0 * step);
      worst_gradient[m - 1] = std::max(worst_gradient[m - 1], std::abs(difference - g[k]));
    }
  }
  // Linear interpolation on nodes every 1/64, 1/32, 1/16 spacing for one, two, three faces:
  // errors of a cell's width squared (value) and of a cell's width (gradient) times V'', which
  // is at most about 0.7 per spacing^2 (cubic spline, f = 2.2; largest at its kink q = 1/2).
  for (int m = 0; m < 3; ++m) {
    const double cell = 1.0 / (64 >> m);
    MESSAGE((m + 1) << " faces: worst table error " << worst_value[m] << ", worst gradient error " << worst_gradient[m]
                  << " per spacing");
    CHECK(worst_value[m] < 0.7 * cell * cell);
    CHECK(worst_gradient[m] < 0.8 * cell);
  }
}

TEST_CASE("box walls: a tank and an obstacle of the same box are one lattice") {
  const float f = 2.0f;
  const usph::WendlandC2Kernel W(f, 3);
  const usph_walls::WallTables<3> tank(W, f, kInside), block(W, f, kOutside);
  const double bulk = usph::lattice_sums(USPH_KERNEL_WENDLAND_C2, 3, 1.0f, f).density;
  float g[3], h[3];
  for (const float x : {0.5f, 1.5f, 2.5f, 7.5f})
    for (const float y : {0.5f, 1.5f, 12.5f})
      for (const float z : {0.5f, 29.5f}) {
        const float at[3] = {x, y, z};
        const double sum = box_wall_volume(tank, at, kLo, kHi, 1.0f, g) + box_wall_volume(block, at, kLo, kHi, 1.0f, h);
        INFO(x << ", " << y << ", " << z);
        CHECK(sum == doctest::Approx(bulk).epsilon(1e-5));
        for (int k = 0; k < 3; ++k) CHECK(g[k] + h[k] == doctest::Approx(0.0).scale(1e-5));
      }
}

namespace {

// sum over a fine lattice of wall points beyond a face at distance f (the continuum limit the
// table holds), with h = 1: F(r) u² / (r² + η²) and F(r) v² / (r² + η²) times the cell volume.
template <std::size_t D, class Kernel>
void lattice_friction(const Kernel& W, double f, double& normal, double& tangential) {
  const int n = 80;  // points per unit length
  const double step = 1.0 / n;
  normal = tangential = 0.0;
  for (int i = -n; i < n; ++i)
    for (int j = -n; j < n; ++j)
      for (int k = D == 3 ? -n : 0; k < (D == 3 ? n : 1); ++k) {
        const double u = (i + 0.5) * step, v = (j + 0.5) * step, w = D == 3 ? (k + 0.5) * step : 0.0;
        if (u <= f) continue;
        const double r2 = u * u + v * v + w * w;
        if (r2 >= 1.0) continue;
        const double g = W.gradient_factor(float(std::sqrt(r2))) / (r2 + 0.01) * std::pow(step, D);
        normal += g * u * u, tangential += g * v * v;
      }
}

template <std::size_t D, class Kernel>
void check_friction(const Kernel& W) {
  const usph_walls::FaceFriction<D> table(W);
  for (float f : {-0.5f, 0.0f, 0.25f, 0.5f}) {
    double normal, tangential;
    lattice_friction<D>(W, f, normal, tangential);
    float tn, tt;
    table.at(f, tn, tt);
    INFO("D = " << D << ", f = " << f << ": table " << tn << ", " << tt << "; lattice " << normal << ", " << tangential);
    CHECK(tn < 0.0f);  // friction opposes the motion
    CHECK(tt < 0.0f);
    CHECK(tn == doctest::Approx(normal).epsilon(0.01));
    CHECK(tt == doctest::Approx(tangential).epsilon(0.01));
  }
  float tn, tt;
  table.at(1.0f, tn, tt);  // beyond reach
  CHECK(tn == 0.0f);
  CHECK(tt == 0.0f);
}

}  // namespace

TEST_CASE("box walls: the friction tensor of a face is the continuum of Akinci's laminar sum") {
  check_friction<3>(usph::CubicSplineKernel(1.0f, 3));
  check_friction<2>(usph::CubicSplineKernel(1.0f, 2));
  check_friction<3>(usph::WendlandC2Kernel(1.0f, 3));
}
