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
