// The fluid's cell-batch loops: what they read (plain structs, filled from a usph::Pass by
// fluid.cpp), the shared scalar physics, and one compiled path per SIMD backend
// (fluid_cells.inc included per backend). Header only, internal to the plugin and its tests.
#pragma once

#include <usph/abi.h>
#include <usph/kernels.hpp>
#include <usph/sdk.hpp>
#include <usph/simd.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>

namespace usph_fluid {
namespace {

// 1 / x, or 0 for x <= 0: solid neighbors carry no density, and a massless particle must not
// produce NaNs.
inline float safe_inverse(float x) { return x > 0.0f ? 1.0f / x : 0.0f; }

// Tait: p = B ((rho/rho0)^gamma - 1), B = rho0 c^2 / gamma; clamped at 0 so the free surface
// does not pull particles together (tensile instability).
// Integer exponents (the usual 7) by multiplication: powf costs as much as a particle's
// density sum.
inline float tait_pressure(float rho, float rho0, float c, float gamma) {
  const float b = rho0 * c * c / gamma;
  const float x = rho / rho0;
  float power;
  if (gamma == 7.0f) {
    const float x2 = x * x;
    power = x2 * x2 * x2 * x;
  } else if (gamma == std::floor(gamma) && gamma >= 1.0f && gamma <= 10.0f) {
    power = x;
    for (int k = 1; k < static_cast<int>(gamma); ++k) power *= x;
  } else {
    power = std::pow(x, gamma);
  }
  return std::max(0.0f, b * (power - 1.0f));
}

// ---- pressure extrapolated into the walls ---------------------------------------------------

// Walls extrapolate the particle's pressure along its own gradient, p_b = p + grad p . (x_b - x),
// with grad p = -rho a_p (a_p: the pressure acceleration). Their term then holds
// c M a_p (c = rho0 / (G rho), M the walls' moment), so a_p solves (I - c M) a_p = b, b the
// pressure acceleration with the walls at the particle's own pressure. It restores the share of
// the pressure gradient along a wall that the fluid's one-sided sum misses (without it the
// layer at a side wall sinks, and a tank never comes to rest). The walls' share of the support
// stays below one, so I - c M is well conditioned; c M is still capped at 0.9 (Gershgorin) for a
// particle pressed into a corner. M: xx, yy, zz and xy, xz, yz.
inline void extrapolate_into_walls(float c, const float* diagonal, const float* off, unsigned dimension, float* a) {
  float m[3][3] = {{c * diagonal[0], c * off[0], c * off[1]},
                   {c * off[0], c * diagonal[1], c * off[2]},
                   {c * off[1], c * off[2], c * diagonal[2]}};
  float bound = 0.0f;
  for (unsigned k = 0; k < dimension; ++k) {
    float row = 0.0f;
    for (unsigned l = 0; l < dimension; ++l) row += std::abs(m[k][l]);
    bound = std::max(bound, row);
  }
  const float scale = bound > 0.9f ? 0.9f / bound : 1.0f;
  float A[3][3];
  for (unsigned k = 0; k < 3; ++k)
    for (unsigned l = 0; l < 3; ++l) A[k][l] = (k == l ? 1.0f : 0.0f) - (k < dimension && l < dimension ? scale * m[k][l] : 0.0f);
  // Cramer's rule on the (at most) 3 x 3 system A x = a.
  const float det = A[0][0] * (A[1][1] * A[2][2] - A[1][2] * A[2][1]) - A[0][1] * (A[1][0] * A[2][2] - A[1][2] * A[2][0]) +
                    A[0][2] * (A[1][0] * A[2][1] - A[1][1] * A[2][0]);
  float x[3];
  for (unsigned k = 0; k < 3; ++k) {
    float B[3][3];
    for (unsigned r = 0; r < 3; ++r)
      for (unsigned col = 0; col < 3; ++col) B[r][col] = col == k ? a[r] : A[r][col];
    x[k] = (B[0][0] * (B[1][1] * B[2][2] - B[1][2] * B[2][1]) - B[0][1] * (B[1][0] * B[2][2] - B[1][2] * B[2][0]) +
            B[0][2] * (B[1][0] * B[2][1] - B[1][1] * B[2][0])) /
           det;
  }
  for (unsigned k = 0; k < 3; ++k) a[k] = x[k];
}

// wall_pressure "hydrostatic": the walls carry the fluid's pressure extrapolated with the body
// acceleration g (Adami, Hu & Adams 2012, J. Comput. Phys. 231, 7057, the walls at rest). Adami's
// dummy pressure is a Shepard interpolation of the fluid's pressure at the dummy,
// p_b = sum_j (p_j + rho_j g . (x_b - x_j)) W_bj / sum_j W_bj. With no dummy particles, a particle's
// walls take one value, the interpolation at the particle itself over the neighbors on the walls'
// side of it (wall_side_weight) and the particle: p_w = sum_j (p_j + rho_j g . (x_i - x_j)) W_ij w_j
// / sum_j W_ij w_j. The pair terms of the dummies are then -rho0 (p_i + p_w) / rho_i^2 grad V / G
// (the wall_gradient term) and -c M g, c = rho0 / (G rho) (add_hydrostatic_walls): for a fluid at
// rest p_w = p_i, the mirrored pressure of the other walls. Why not the mirror itself: with
// p_w = p_i a particle's walls push with its own pressure only, a force no energy has, and in a
// narrow or deep column (3D 0.2 m deep, 2D 6 spacings wide) the rows along a side wall trade that
// push back and forth until they run away (within 0.1 s after settling: the normal motion of
// alternate rows grows, with their pressures); interpolated from its neighbors the wall pressure
// averages the alternation out, and the column stays at rest.
//
// The weight of neighbor j: 1 if it is no farther from the walls than i along grad V, fading to 0
// half a spacing farther (inv_width: 1 / that width), so the interpolation sees what a dummy
// behind the wall would; over the whole neighborhood the floor's alternating rows bias it (2D
// shallow layer 2.0% RMS against 1.2%).
inline float wall_side_weight(float farther, float inv_width) {
  return std::clamp(1.0f - farther * inv_width, 0.0f, 1.0f);
}

// The walls' pressure from the interpolation's sums (the particle's own term included, so the sum is
// never 0 for a particle that is on).
inline float wall_side_pressure(float weight_sum, float pressure_sum, float own) {
  return weight_sum > 0.0f ? pressure_sum / weight_sum : own;
}

// The walls' hydrostatic part beyond the wall_gradient term: -c M g.
inline void add_hydrostatic_walls(float c, const float* diagonal, const float* off, const float* g, float* a) {
  a[0] -= c * (diagonal[0] * g[0] + off[0] * g[1] + off[1] * g[2]);
  a[1] -= c * (off[0] * g[0] + diagonal[1] * g[1] + off[2] * g[2]);
  a[2] -= c * (off[1] * g[0] + off[2] * g[1] + diagonal[2] * g[2]);
}

// ---- the pressure force's formulation (property density_formulation) ------------------------

// How a fluid pair's pressure term weighs the pair. Both take the density from the number-density
// sum rho_i = m_i sum_j W_ij. kMass: the symmetric mass form a_i = -sum_j m_j (p_i/rho_i^2 +
// p_j/rho_j^2) grad W. kNumber: Solenthaler & Pajarola 2008, from the number densities
// delta = rho / m: a_i = -(1/m_i) sum_j (p_i/delta_i^2 + p_j/delta_j^2) grad W, which balances a
// uniform pressure across a density jump (the mass form pushes the light side off the heavy
// one by the mass ratio). The two agree where neighbors have one mass.
enum Formulation : int32_t { kMass = 0, kNumber = 1 };

inline bool number_form(usph::PropertyView<int32_t> formulation, uint32_t i) {
  return formulation.data != nullptr && formulation[i] == kNumber;
}

// ---- cell batches: what the vector loops of fluid_cells.inc read ----------------------------

struct CellView {
  uint32_t count;
  const uint32_t* cell_begin;       // count + 1 particle indices
  const uint32_t* candidate_begin;  // count + 1 slots
};

struct DensityCells {
  CellView cells;
  const float *x, *y, *z, *m;                     // own particles
  const float *cx, *cy, *cz, *cvolume, *cweight;  // candidates, by slot
  const float* wall;                              // wall_volume of own particles
  float *rho, *p;
  usph::PropertyView<float> weight, rho0, c, gamma;
  usph_kernel_type kernel;
  float h;
  float inv_lattice_sum;  // 1 / the rest lattice's kernel sum (usph::lattice_sums)
  unsigned dimension;
};

// Non-uniform viscosity, artificial viscosity and speed of sound of a cell's candidates are
// gathered once per cell into buffers of this many slots on the stack (fluid_cells.inc); a
// cell with more slots gathers per particle instead.
constexpr uint32_t kCellSlots = 2048;

struct ForceCells {
  CellView cells;
  const float *x, *y, *z, *vx, *vy, *vz, *rho, *p;  // own particles
  const float *wall_gx, *wall_gy, *wall_gz;        // own wall_gradient
  const float *wall_mxx, *wall_myy, *wall_mzz;     // own wall_moment (diagonal)
  const float *wall_mxy, *wall_mxz, *wall_myz;     // own wall_moment_cross
  const float *cx, *cy, *cz, *cvx, *cvy, *cvz, *cm, *cvolume, *crho, *cp, *cweight;  // candidates
  const uint32_t* cindex;
  float *ax, *ay, *az;
  usph::PropertyView<float> weight, rho0, nu, alpha, c;
  bool uniform;     // nu, alpha and c the same on every particle
  bool artificial;  // alpha > 0 somewhere
  usph_kernel_type kernel;
  // The pressure terms are divided by the rest lattice's gradient sum G (usph::lattice_sums), so
  // a linear pressure field's gradient is exact there; the viscous terms are already calibrated
  // and take G back in their constants: laminar_factor and artificial_h are G times the plain ones.
  float h, eta2, laminar_factor, artificial_h, inv_gradient;
  unsigned dimension;
  uint32_t gather_limit = kCellSlots;  // at most kCellSlots; the tests lower it to reach the fallback
  // The number-density pressure force (Formulation) needs the own particles' masses; without
  // `formulation` every particle takes the mass form.
  const float* m = nullptr;
  usph::PropertyView<int32_t> formulation{};
  // wall_pressure "hydrostatic" (add_hydrostatic_walls, with the own body_acceleration and the
  // walls' pressure interpolated over the neighbors on their side, wall_side_weight: 1 / half a
  // spacing), else along the own gradient (extrapolate_into_walls).
  bool hydrostatic_walls = false;
  const float *body_x = nullptr, *body_y = nullptr, *body_z = nullptr;
  float inv_wall_side = 0.0f;
};

#define USPH_SIMD_PATHS_FILE "fluid_cells.inc"
#include <usph/simd_paths.inc>

struct CellPaths {
  void (*density)(const DensityCells&);
  void (*force)(const ForceCells&);
};

// The paths of an instruction-set level (usph::simd::best_level() for the processor's best).
inline CellPaths cell_paths_for(usph::simd::Level level) {
  return CellPaths{USPH_SIMD_PICK_AT(level, density_cells), USPH_SIMD_PICK_AT(level, force_cells)};
}

}  // namespace
}  // namespace usph_fluid
