// dfsph's vector sums over cell batches: what they read (plain structs, filled from a usph::Pass
// by dfsph.cpp) and one compiled path per SIMD backend (dfsph_cells.inc included per backend),
// as plugins/fluid's fluid_cells.hpp. Header only, internal to the plugin.
#pragma once

#include <usph/abi.h>
#include <usph/kernels.hpp>
#include <usph/simd.hpp>

#include <cstdint>

namespace usph_dfsph {
namespace {

// A pass's candidate columns, by slot (the arrays a pass does not read stay null).
struct Candidates {
  const float *x, *y, *z, *weight, *volume;
  const float* mass = nullptr;                                  // density, correct, viscosity
  const float *vx = nullptr, *vy = nullptr, *vz = nullptr;      // error (solids), viscosity
  const float *sx = nullptr, *sy = nullptr, *sz = nullptr;      // error: the round's velocities of fluid candidates
  const float* stiffness = nullptr;                             // correct
  const float* density = nullptr;                               // viscosity
  const float *bxx = nullptr, *byy = nullptr, *bzz = nullptr;   // density: the extrapolation B
  const float *bxy = nullptr, *bxz = nullptr, *byz = nullptr;
};

struct KernelSpec {
  usph_kernel_type type;
  float h;
  unsigned dimension;
};

// The density pass's sums of one particle: sum W over this fluid, sum V W over solids, and the
// gradients the solver's factor is made of.
struct DensitySums {
  float fluid = 0, solid = 0;
  float mass_gradient[3] = {0, 0, 0}, gradient[3] = {0, 0, 0}, solid_gradient[3] = {0, 0, 0};
  float squares = 0;  // sum grad W . B_j grad W over this fluid
};

#define USPH_SIMD_PATHS_FILE "dfsph_cells.inc"
#include <usph/simd_paths.inc>

struct CellPaths {
  void (*density)(const Candidates&, const KernelSpec&, uint32_t, uint32_t, const float*, DensitySums&);
  void (*rate)(const Candidates&, const KernelSpec&, uint32_t, uint32_t, const float*, const float*, float&, float&);
  void (*push)(const Candidates&, const KernelSpec&, uint32_t, uint32_t, const float*, float, float, float*);
  void (*laminar)(const Candidates&, const KernelSpec&, uint32_t, uint32_t, const float*, const float*, float, float,
                  float, float*);
};

// The processor's best paths (capped by USPH_SIMD), picked once.
inline const CellPaths& cell_paths() {
  static const CellPaths paths{USPH_SIMD_PICK(density_sums), USPH_SIMD_PICK(rate_sums), USPH_SIMD_PICK(push_sums),
                               USPH_SIMD_PICK(laminar_sums)};
  return paths;
}

}  // namespace
}  // namespace usph_dfsph
