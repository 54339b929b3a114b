// box_walls' kernel integrals (plugins/box_walls/octant_table.hpp) against independent
// quadrature and exact values: the share of the support beyond a face, an edge or a corner.
#include "face_friction.hpp"
#include "octant_table.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <numbers>
#include <random>

using usph_walls::box_wall_volume;
using usph_walls::OctantTable;

namespace {

// The integral of a unit-support kernel over the half space beyond a plane at distance d in
// [0, 1], by nested Simpson rules in double (the plane integral at u, then over u).
template <class Kernel>
double half_space(const Kernel& W, unsigned dimension, double d) {
  const auto simpson = [](auto f, double a, double b, int n) {
    const double step = (b - a) / n;
    double sum = f(a) + f(b);
    for (int k = 1; k < n; ++k) sum += f(a + k * step) * (k % 2 ? 4 : 2);
    return sum * step / 3;
  };
  const auto plane = [&](double u) {
    const double reach = std::sqrt(std::max(0.0, 1 - u * u));
    const auto w = [&](double s) { return double(W.value(float(std::sqrt(u * u + s * s)))); };
    if (dimension == 2) return 2 * simpson(w, 0, reach, 2000);
    return 2 * std::numbers::pi * simpson([&](double s) { return w(s) * s; }, 0, reach, 2000);
  };
  return simpson(plane, d, 1, 2000);
}

template <std::size_t D, class Kernel>
void check_table(const Kernel& W) {
  const OctantTable<D> table(W);
  std::array<float, D> zero{}, derivative;
  // The 2^D octants at the origin make the whole support: the kernel's normalization.
  CHECK(std::pow(2.0, D) * table.octant(zero) == doctest::Approx(1.0).epsilon(2e-4));
  // A flat face: O(d, -1, ...) is the half space beyond d.
  for (float d : {0.0f, 0.1f, 0.25f, 0.5f, 0.8f}) {
    std::array<float, D> e;
    e.fill(-1.0f);
    e[0] = d;
    INFO("d = " << d);
    CHECK(usph_walls::octant(table, e, derivative) == doctest::Approx(half_space(W, D, d)).epsilon(1e-3).scale(1));
    e[0] = -d;  // the particle beyond the face: the rest of the support
    CHECK(usph_walls::octant(table, e, derivative) == doctest::Approx(1 - half_space(W, D, d)).epsilon(1e-3).scale(1));
  }
}

// A 1 m box, support radius 0.1 m, with x (3D) near its faces, edges and corners.
constexpr float kLo[3] = {0, 0, 0}, kHi[3] = {1, 1, 1}, kInvH = 10.0f;

}  // namespace

TEST_CASE("box walls: the octant table holds the kernel's integrals over half spaces") {
  check_table<3>(usph::CubicSplineKernel(1.0f, 3));
  check_table<2>(usph::CubicSplineKernel(1.0f, 2));
  check_table<3>(usph::WendlandC2Kernel(1.0f, 3));
  check_table<2>(usph::WendlandC2Kernel(1.0f, 2));
}

TEST_CASE("box walls: exact shares on a face, an edge and a corner, deep inside and far outside") {
  const usph_walls::WallTables<3> table(usph::CubicSplineKernel(1.0f, 3));
  float g[3];
  const auto tank = [&](float x, float y, float z) {
    const float at[3] = {x, y, z};
    return box_wall_volume(table, at, kLo, kHi, usph_walls::kInside, kInvH, g);
  };
  const auto obstacle = [&](float x, float y, float z) {
    const float at[3] = {x, y, z};
    return box_wall_volume(table, at, kLo, kHi, usph_walls::kOutside, kInvH, g);
  };
  CHECK(tank(0.5f, 0.5f, 0.5f) == 0.0f);
  CHECK(g[0] == 0.0f);
  CHECK(tank(0.5f, 0.0f, 0.5f) == doctest::Approx(0.5).epsilon(1e-4));  // on the floor
  CHECK(tank(0.0f, 0.0f, 0.5f) == doctest::Approx(0.75).epsilon(1e-4));  // on an edge
  CHECK(tank(0.0f, 0.0f, 0.0f) == doctest::Approx(0.875).epsilon(1e-4));  // in a corner
  CHECK(tank(1.0f, 1.0f, 1.0f) == doctest::Approx(0.875).epsilon(1e-4));  // the opposite one
  CHECK(obstacle(0.0f, 0.0f, 0.0f) == doctest::Approx(0.125).epsilon(1e-4));
  CHECK(obstacle(0.5f, 0.5f, 0.5f) == doctest::Approx(1.0).epsilon(1e-4));
  CHECK(obstacle(-0.2f, 0.5f, 0.5f) == 0.0f);
  // On the floor the gradient points down, into the wall, with the plane integral at 0.
  tank(0.5f, 0.0f, 0.5f);
  CHECK(g[0] == doctest::Approx(0.0).scale(1));
  CHECK(g[1] == doctest::Approx(-1.4 * kInvH).epsilon(2e-3));  // cubic spline: P(0) = 1.4 / h
  CHECK(g[2] == doctest::Approx(0.0).scale(1));
}

TEST_CASE("box walls: tank and obstacle shares add to one, gradients match finite differences") {
  const usph_walls::WallTables<3> table(usph::CubicSplineKernel(1.0f, 3));
  std::mt19937 random(7);
  std::uniform_real_distribution<float> near_face(-0.12f, 0.12f), along(0.0f, 1.0f);
  float g[3], unused[3];
  double worst_sum = 0, worst_gradient = 0;
  for (int n = 0; n < 2000; ++n) {
    // Points within reach of one, two or three faces around the lower corner or the upper one.
    float at[3];
    for (int k = 0; k < 3; ++k) {
      const float u = near_face(random);
      at[k] = n % 3 > k ? along(random) : (n % 2 ? u : 1.0f + u);
    }
    const float tank = box_wall_volume(table, at, kLo, kHi, usph_walls::kInside, kInvH, g);
    const float solid = box_wall_volume(table, at, kLo, kHi, usph_walls::kOutside, kInvH, unused);
    worst_sum = std::max(worst_sum, std::abs(double(tank) + solid - 1.0));
    const float step = 0.002f;  // a fiftieth of h
    for (int k = 0; k < 3; ++k) {
      float up[3] = {at[0], at[1], at[2]}, down[3] = {at[0], at[1], at[2]};
      up[k] += step, down[k] -= step;
      const double difference = (box_wall_volume(table, up, kLo, kHi, usph_walls::kInside, kInvH, unused) -
                                 box_wall_volume(table, down, kLo, kHi, usph_walls::kInside, kInvH, unused)) /
                                (2.0 * step);
      worst_gradient = std::max(worst_gradient, std::abs(difference - g[k]));
    }
  }
  MESSAGE("worst |V_tank + V_obstacle - 1| = " << worst_sum << ", worst gradient error " << worst_gradient << " 1/m");
  CHECK(worst_sum < 1e-4);
  // The gradient peaks at 1.4 / h = 14 /m; the difference of the interpolated table is off by
  // the interpolation's slope error, of order the table's cell (h / 64) times the curvature.
  CHECK(worst_gradient < 0.005 * 14.0);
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
