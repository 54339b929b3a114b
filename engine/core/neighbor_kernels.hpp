// The neighbor search's vector kernels: what they work on and their tables, one per instruction
// set (neighbor_kernels_portable.cpp, _avx2.cpp, _avx512.cpp); neighbor_search.cpp picks one at
// run time and drives them. Internal to the engine.
//
// Lists (pass 1 and 2 of NeighborSearch::build), one occupied cell at a time: its candidates (the
// particles of its 3^d neighbor cells) are gathered contiguously, and each particle of the cell
// gets a mask with one bit per candidate closer than the radius (masks); decode turns the set bits
// into indices. Cells for cell batches: per 16 candidates a mask of those within the radius of
// the box of the cell's particles (prune), their indices (index), and the masked candidates of
// each source array compressed into a thread's columns (pack). Also the grid's bounds (extent)
// and cell keys (keys).
//
// Every path computes d2 = fma(dz, dz, fma(dy, dy, dx * dx)) with dx = x_j - x_i in float, so
// all give the same lists (the fused form is the fast one on the vector units).
#pragma once

#include "neighbor_search.hpp"

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>

#if defined(__x86_64__) || defined(__i386__)
#define USPH_NSEARCH_X86 1
#endif

namespace usph::engine {
namespace nsearch {

inline constexpr unsigned kAxisBits = 21;  // Morton key: 3 x 21 bits
inline constexpr uint32_t kMaxCoord = (1u << kAxisBits) - 1;
inline constexpr uint32_t kSimdWidth = 16;  // candidates are padded to whole AVX-512 vectors
inline constexpr float kInfinity = std::numeric_limits<float>::infinity();
inline constexpr uint8_t kNoImage = 13;  // image code of (0, 0, 0) periods

// -- the grid's cell keys: Morton codes, or row-major indices (CellGrid)

// Spreads the low 21 bits of v to every third bit (bit b goes to bit 3b).
inline constexpr uint64_t spread_bits(uint32_t v) {
  uint64_t x = v & kMaxCoord;
  x = (x | x << 32) & 0x1f00000000ffffull;
  x = (x | x << 16) & 0x1f0000ff0000ffull;
  x = (x | x << 8) & 0x100f00f00f00f00full;
  x = (x | x << 4) & 0x10c30c30c30c30c3ull;
  x = (x | x << 2) & 0x1249249249249249ull;
  return x;
}

inline uint32_t compact_bits(uint64_t x) {
  x &= 0x1249249249249249ull;
  x = (x ^ (x >> 2)) & 0x10c30c30c30c30c3ull;
  x = (x ^ (x >> 4)) & 0x100f00f00f00f00full;
  x = (x ^ (x >> 8)) & 0x1f0000ff0000ffull;
  x = (x ^ (x >> 16)) & 0x1f00000000ffffull;
  x = (x ^ (x >> 32)) & kMaxCoord;
  return static_cast<uint32_t>(x);
}

inline constexpr auto kSpreadByte = [] {
  std::array<uint64_t, 256> table{};
  for (uint32_t v = 0; v < 256; ++v) table[v] = spread_bits(v);
  return table;
}();

// spread_bits by table, a byte at a time: the key is computed twice per particle and step.
inline uint64_t spread_bits_fast(uint32_t v) {
  return kSpreadByte[v & 255] | kSpreadByte[(v >> 8) & 255] << 24 | kSpreadByte[(v >> 16) & 31] << 48;
}

inline uint64_t morton_key(const uint32_t c[3]) {
  return spread_bits_fast(c[0]) | spread_bits_fast(c[1]) << 1 | spread_bits_fast(c[2]) << 2;
}

inline void morton_decode(uint64_t key, uint32_t c[3]) {
  for (int a = 0; a < 3; ++a) c[a] = compact_bits(key >> a);
}

}  // namespace nsearch

// Maps positions to cells: coords = floor((x - min) / cell size), computed in double so that
// two particles closer than the cell size never land more than one cell apart.
struct detail::CellGrid {
  unsigned dimension = 3;
  double origin[3] = {0, 0, 0};
  double inverse_cell_size[3] = {1, 1, 1};  // 1 / radius, or cells / period along periodic axes
  uint32_t cells[3] = {1, 1, 1};  // occupied extent per axis (the whole period along periodic ones)
  bool periodic[3] = {false, false, false};
  float period[3] = {0, 0, 0};
  // Largest coordinate: cells - 1 along periodic axes.
  uint32_t top[3] = {nsearch::kMaxCoord, nsearch::kMaxCoord, nsearch::kMaxCoord};
  bool any_periodic() const { return periodic[0] || periodic[1] || periodic[2]; }
  // Dense keys: the row-major index (z ny + y) nx + x of the cell, used when the grid is
  // compact; else Morton keys. Row-major order makes a cell's 3^d neighbors 3^(d-1) runs of
  // three consecutive cells, found by direct lookup.
  bool dense = false;

  uint32_t coord(float x, int axis) const {
    const double q = (static_cast<double>(x) - origin[axis]) * inverse_cell_size[axis];
    if (!(q >= 0.0)) return 0;  // NaN
    return q >= top[axis] ? top[axis] : static_cast<uint32_t>(q);  // periodic: rounding at the far face
  }
  uint64_t key(const PositionArrays& p, uint32_t i) const {
    const uint32_t c[3] = {coord(p.x[i], 0), coord(p.y[i], 1), dimension == 3 ? coord(p.z[i], 2) : 0u};
    return dense ? dense_index(c) : nsearch::morton_key(c);
  }
  unsigned key_bits() const {
    if (dense) return std::max(1u, static_cast<unsigned>(std::bit_width(dense_size() - 1)));
    const uint32_t widest = std::max({cells[0], cells[1], cells[2]}) - 1;
    return 3 * static_cast<unsigned>(std::bit_width(widest));
  }
  // Dense keys fit 32 bits and the table of cell starts stays a few bytes per particle.
  bool can_be_dense(uint32_t particles) const {
    return dense_size() <= 4 * uint64_t{particles} + 65536 && dense_size() < (uint64_t{1} << 31);
  }
  uint64_t dense_size() const { return uint64_t{cells[0]} * cells[1] * cells[2]; }
  uint64_t dense_index(const uint32_t c[3]) const {
    return (uint64_t{c[2]} * cells[1] + c[1]) * cells[0] + c[0];
  }
};

namespace nsearch {

using detail::CellGrid;
using detail::IndexRange;

// -- what the kernels work on

inline uint32_t mask_words(uint32_t candidates) { return (candidates + 63) / 64; }

inline uint32_t round_up(uint32_t n, uint32_t multiple) { return (n + multiple - 1) / multiple * multiple; }

inline constexpr uint32_t kCopyChunk = 8;

// Copies a short run in fixed chunks (inlined moves, not a library call per run); may write up
// to kCopyChunk - 1 floats past dst + n, and reads past the run only inside the array.
inline void copy_run(const float* array, uint32_t array_size, uint32_t begin, uint32_t n, float* dst) {
  if (begin + round_up(n, kCopyChunk) > array_size) {
    std::copy_n(array + begin, n, dst);
    return;
  }
  for (uint32_t k = 0; k < n; k += kCopyChunk)
    std::memcpy(dst + k, array + begin + k, kCopyChunk * sizeof(float));
}

struct CellJob {
  PositionArrays positions;  // z is null in 2D
  const IndexRange* ranges;  // ascending, disjoint
  uint32_t range_count;
  uint32_t candidates;    // particles in the ranges
  uint32_t first, count;  // the cell's own particles
  uint64_t* masks;        // count x mask_words(candidates)
  const uint8_t* images;  // per range its periodic image (nullptr: no periodic axis)
  const float (*image_shift)[3];
};

// Per-thread buffers, each with room for round_up(candidates, 64) + kSimdWidth, 64-byte aligned.
struct CandidateBuffers {
  float* x;
  float* y;
  float* z;
  uint32_t* index;
};

using KeyKernel = void (*)(const CellGrid& grid, const PositionArrays& p, uint32_t begin, uint32_t end,
                           uint64_t* keys);
using MaskKernel = void (*)(const CellJob& job, const CandidateBuffers& buffers, float r2, uint32_t* counts);
using DecodeKernel = void (*)(const CellJob& job, const CandidateBuffers& buffers, const uint32_t* offsets,
                              uint32_t* indices);

// Candidate position of the cell's first particle (its own cell is one of the ranges).
inline uint32_t self_position(const CellJob& job) {
  uint32_t k = 0;
  for (uint32_t r = 0; r < job.range_count; ++r) {
    const IndexRange range = job.ranges[r];
    if (job.first >= range.begin && job.first < range.end) return k + (job.first - range.begin);
    k += range.end - range.begin;
  }
  return k;
}

// Stores mask word `base / 64` without the particle itself (candidate `self`) and returns its
// neighbor count; in registers, as reading the stored words back stalls on store forwarding.
[[gnu::always_inline]] inline uint32_t store_mask_word(uint64_t* mask, uint32_t base, uint64_t word,
                                                       uint32_t self) {
  const uint64_t self_bit = base / 64 == self / 64 ? uint64_t{1} << (self % 64) : 0;
  word &= ~self_bit;
  mask[base / 64] = word;
  return static_cast<uint32_t>(__builtin_popcountll(word));
}

// -- shared by the paths: the portable keys, gathering and bounds, and the cells' boxes

inline void keys_portable(const CellGrid& grid, const PositionArrays& p, uint32_t begin, uint32_t end,
                          uint64_t* keys) {
  for (uint32_t i = begin; i < end; ++i) keys[i] = grid.key(p, i);
}

// Periodic grids: the gathered positions of ranges across a face moved to their image.
inline void shift_gathered_images(const CellJob& job, const CandidateBuffers& b) {
  if (!job.images) return;
  uint32_t k = 0;
  for (uint32_t r = 0; r < job.range_count; ++r) {
    const uint32_t n = job.ranges[r].end - job.ranges[r].begin;
    if (job.images[r] != kNoImage) {
      const float* shift = job.image_shift[job.images[r]];
      float* axes[3] = {b.x, b.y, job.positions.z ? b.z : nullptr};
      for (int a = 0; a < 3; ++a)
        if (axes[a] && shift[a] != 0.0f)
          for (uint32_t q = k; q < k + n; ++q) axes[a][q] += shift[a];
    }
    k += n;
  }
}

// Positions of the candidates, then +inf (never within the radius) up to a whole vector.
inline void gather_portable(const CellJob& job, const CandidateBuffers& b) {
  const PositionArrays& p = job.positions;
  uint32_t k = 0;
  for (uint32_t r = 0; r < job.range_count; ++r) {
    const uint32_t begin = job.ranges[r].begin, n = job.ranges[r].end - begin;
    copy_run(p.x, p.count, begin, n, b.x + k);
    copy_run(p.y, p.count, begin, n, b.y + k);
    if (p.z) copy_run(p.z, p.count, begin, n, b.z + k);
    k += n;
  }
  for (uint32_t pad = k; pad < round_up(k, kSimdWidth); ++pad) {
    b.x[pad] = b.y[pad] = kInfinity;
    if (p.z) b.z[pad] = kInfinity;
  }
  shift_gathered_images(job, b);
}

// Smallest and largest value of values[begin, end), NaN skipped (it never compares true).
inline void extent_portable(const float* values, uint32_t begin, uint32_t end, float& lo, float& hi) {
  float low = lo, high = hi;
  for (uint32_t i = begin; i < end; ++i) {
    low = values[i] < low ? values[i] : low;
    high = values[i] > high ? values[i] : high;
  }
  lo = low;
  hi = high;
}

using ExtentKernel = void (*)(const float* values, uint32_t begin, uint32_t end, float& lo, float& hi);

struct CellBounds {
  float lo[3], hi[3];
};

inline CellBounds cell_box(const PositionArrays& p, uint32_t begin, uint32_t end) {
  CellBounds b{{kInfinity, kInfinity, kInfinity}, {-kInfinity, -kInfinity, -kInfinity}};
  const float* axes[3] = {p.x, p.y, p.z};
  for (int a = 0; a < (p.z ? 3 : 2); ++a)
    for (uint32_t i = begin; i < end; ++i) {
      b.lo[a] = std::min(b.lo[a], axes[a][i]);
      b.hi[a] = std::max(b.hi[a], axes[a][i]);
    }
  if (!p.z) b.lo[2] = b.hi[2] = 0.0f;
  return b;
}

// Squared distance from x to [lo, hi] along one axis, as max(lo - x, x - hi, 0)^2.
inline float axis_gap(float x, float lo, float hi) {
  const float g = std::max(std::max(lo - x, x - hi), 0.0f);
  return g * g;
}

// The box moved by -shift (when given): candidates shifted by +shift are within the radius of
// the box exactly when they are within the radius of this one.
inline CellBounds shifted(CellBounds b, const float* shift) {
  if (shift)
    for (int a = 0; a < 3; ++a) {
      b.lo[a] -= shift[a];
      b.hi[a] -= shift[a];
    }
  return b;
}

// Masks of one cell's ranges: bit k of word t of a range: candidate begin + 16 t + k is within
// the radius of the box of particles [first, end) (moved by -box_shift, when given: the ranges
// are of one periodic image). Returns the number of set bits.
using PruneKernel = uint32_t (*)(const PositionArrays& p, const IndexRange* ranges, uint32_t range_count,
                                 uint32_t first, uint32_t end, float r2, uint16_t* masks, const float* box_shift);
using PackKernel = void (*)(const IndexRange* ranges, uint32_t range_count, const uint16_t* masks,
                            const NeighborSearch::PackSource* sources, uint32_t source_count, uint32_t particles,
                            uint32_t* const* columns, uint32_t at);
// The particle index of each candidate within the radius, in order (exactly, no spill).
using IndexKernel = void (*)(const IndexRange* ranges, uint32_t range_count, const uint16_t* masks, uint32_t* index);

// -- the tables: the kernels of one instruction set. The list kernels' masks depend on the dimension.
struct ListKernels {
  ExtentKernel extent;
  KeyKernel keys;
  MaskKernel masks;
  DecodeKernel decode;
};
struct CellKernels {
  PruneKernel prune;
  IndexKernel index;
  PackKernel pack;
};

ListKernels portable_list_kernels(unsigned dimension);
CellKernels portable_cell_kernels();
#ifdef USPH_NSEARCH_X86
ListKernels avx2_list_kernels(unsigned dimension);
CellKernels avx2_cell_kernels();
ListKernels avx512_list_kernels(unsigned dimension, bool vbmi2);
CellKernels avx512_cell_kernels();
#endif

}  // namespace nsearch
}  // namespace usph::engine
