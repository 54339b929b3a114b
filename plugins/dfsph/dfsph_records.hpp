// dfsph's neighbor records: the solves' kernel gradients, computed once per step and kept over
// their rounds in transient fields (ABI 1.5). Positions do not change during a solve, so neither
// do the gradients; a round then streams 8 bytes per neighbor (the record and the list's index)
// and reads the neighbor's current velocity or stiffness, instead of packing candidates and
// evaluating the kernel again.
//
// The record of the k-th neighbor j of particle i (pass.neighbors(i)[k]) is one float,
// c = m_i (dW/dr)/r (r = |x_i - x_j|), so m_i grad W_ij = c (x_i - x_j); it is 0 beyond the
// support and for neighbors that are not of this fluid (solids, walls: their sums are kept per
// particle, below). The records of a batch's particles lie, one after the other, in the batch's
// own rows of a transient pool field (kPoolWords floats per particle: every pass writes only its
// batch's rows); each particle keeps where its records start.
// Header only, internal to the plugin.
#pragma once

#include <usph/kernels.hpp>
#include <usph/sdk.hpp>
#include <usph/simd.hpp>

#include <algorithm>
#include <cstdint>
#include <cstring>

namespace usph_dfsph {
namespace {

// Pool floats per particle: room for that many neighbors on the batch's average. A batch whose
// particles have more (a support of 2.5 spacings in 3D) keeps records for the first of them;
// the rest take the direct sums over their lists (kNoRecords).
constexpr uint32_t kPoolWords = 48;
constexpr int32_t kNoRecords = -1;
// Particles a range of the records' loops takes at a time (their sums on the caller's stack).
constexpr uint32_t kRecordChunk = 256;

struct KernelSpec {
  usph_kernel_type type;
  float h;
  unsigned dimension;
};

// Per-particle sums (a transient floats field of kSumCount): G = sum V_j grad W over solid and
// wall-particle neighbors; A = the push proportional to the particle's own stiffness,
// sum m_j grad W + sum 2 rho0_i V_j grad W; the count of solid neighbors; and their
// sum V_j grad W . v_j, constant over a solve, taken in its first round.
enum Sum : uint32_t { kGx, kGy, kGz, kAx, kAy, kAz, kSolidCount, kSolidRate, kSumCount };

// The transient rows the records' loops read by neighbor index: positions with the mass,
// (x, y, z, m), and the round's velocities, (x, y, z, 0).
struct Rows {
  const float* position_mass;
  const float* velocity;
};

// A batch's records, for the loops that take a range of its particles at a time: each
// particle with weight and records (start[i] != kNoRecords) gets its sum, the others are
// skipped. One call per range, not per particle: the per-particle code around the sums then
// has no call in it to spill its values across.
struct RecordBatch {
  const float* pool;
  const int32_t* start;       // one per particle
  const uint32_t* offsets;    // the neighbor lists (CSR), by particle
  const uint32_t* neighbors;
  Rows rows;
  const float* weight;
  uint32_t weight_stride;     // 0: one weight for every particle
};

// The RecordBatch of a pass's batch (its neighbor lists; none in a batch without them).
inline RecordBatch records_of(const usph::Pass& pass, const float* pool, const int32_t* start, const Rows& rows) {
  const usph_batch* batch = pass.batch();
  const usph::PropertyView<float> weight = pass.weights();
  return {pool, start, batch ? batch->neighbor_offsets : nullptr, batch ? batch->neighbor_indices : nullptr,
          rows, weight.data, weight.stride};
}

// What the records' viscosity loop reads by neighbor index: velocity, density and viscosity
// (nu[j * nu_stride]: stride 0 when every particle has the same).
struct Laminar {
  usph::Vec3ReadView velocity;
  const float* density;
  const float* nu;
  uint32_t nu_stride;
  float eta2;
};

// What the density pass reads by neighbor index, and what it sums over one particle's list.
struct DensityNeighbors {
  usph::Vec3ReadView position;
  const float *mass, *volume;
  const float* weight;
  uint32_t weight_stride;
  usph::Vec3ReadView diagonal, cross;  // the walls' extrapolation B of each particle
  const int32_t* walled;               // 1 where B is not the identity
  KernelSpec kernel;
  float own_value;                     // W(0): the particle itself, which its list omits
};
struct DensitySums {
  float fluid = 0, solid = 0, squares = 0;  // sum W, sum V W (solids), sum grad W . B_j grad W
  usph::Vec3 gradient, solid_gradient, own_push;  // sum grad W, sum V grad W (solids), A (kAx..)
  uint32_t solids = 0;
};

#define USPH_SIMD_PATHS_FILE "dfsph_records.inc"
#include <usph/simd_paths.inc>

struct RecordPaths {
  void (*gradient_dots)(const RecordBatch&, uint32_t, uint32_t, float*);
  void (*stiffness_pushes)(const RecordBatch&, uint32_t, uint32_t, const float*, float*);
  usph::Vec3 (*laminar)(const float*, const uint32_t*, uint32_t, const Rows&, uint32_t, const Laminar&);
  void (*density)(const DensityNeighbors&, uint32_t, const uint32_t*, uint32_t, float, float, float*, DensitySums&);
};

// The processor's best paths (capped by USPH_SIMD), picked once.
inline const RecordPaths& record_paths() {
  static const RecordPaths paths{USPH_SIMD_PICK(gradient_dots), USPH_SIMD_PICK(stiffness_pushes), USPH_SIMD_PICK(laminar),
                                 USPH_SIMD_PICK(density_neighbors)};
  return paths;
}

}  // namespace
}  // namespace usph_dfsph
