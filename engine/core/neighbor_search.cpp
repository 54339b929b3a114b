// Neighbor search on a uniform grid of cells of the search radius.
//
// compute_sort_order: bounds (parallel reduce) -> the key of each particle's cell: its
// row-major index when the grid is compact (dense keys), else its Morton code -> a stable sort
// of (key, index): one-pass parallel counting sort for dense keys, LSD radix sort otherwise.
// Cells = runs of equal keys; a cell's 3^d neighbor cells are 3^(d-1) rows of three consecutive
// cells for dense keys (read off the table of cell starts), else found by Morton order.
// build, on storage in key order: per cell, the particle ranges of its neighbor cells in
// ascending order (pass A) -> per cell, candidates gathered contiguously and one bit per
// (particle, candidate) within the radius, counts per particle (pass 1) -> prefix sum into the
// CSR offsets -> set bits turned into indices (pass 2).
// build_cells, for cell batches: pass A, then per cell a 16-bit mask per 16 candidates of those
// within the radius of the bounding box of its particles, and their index list; pack() copies
// the masked candidates of each source array into the thread's buffers.
// Passes run in parallel over cells, without locks, and the vector kernels exist for AVX-512,
// AVX2 and portable C++ (chosen at run time, capped by USPH_SIMD).
// Periodic axes: cells tile the period, a cell's neighbor ranges wrap around it, each tagged
// with its image (the shift by the period that brings it next to the cell); the lists' gathered
// positions, the prune boxes and the packed position columns take that shift, so every
// distance is the minimum image's. Grids without a periodic axis skip all of it per cell.

#include "neighbor_search.hpp"

#include <fmt/format.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <bit>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <stdexcept>

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#define USPH_NSEARCH_X86 1
#endif

namespace usph::engine {

namespace {

constexpr unsigned kAxisBits = 21;  // Morton key: 3 x 21 bits
constexpr uint32_t kMaxCoord = (1u << kAxisBits) - 1;
constexpr uint32_t kNoCell = std::numeric_limits<uint32_t>::max();
constexpr std::size_t kParticleGrain = 4096;
constexpr std::size_t kCellGrain = 16;
constexpr uint32_t kSimdWidth = 16;  // candidates are padded to whole AVX-512 vectors
constexpr float kInfinity = std::numeric_limits<float>::infinity();
constexpr uint8_t kNoImage = 13;  // image code of (0, 0, 0) periods
constexpr int kImageStride[3] = {1, 3, 9};
constexpr float kNoShift[3] = {0.0f, 0.0f, 0.0f};

// Spreads the low 21 bits of v to every third bit (bit b goes to bit 3b).
constexpr uint64_t spread_bits(uint32_t v) {
  uint64_t x = v & kMaxCoord;
  x = (x | x << 32) & 0x1f00000000ffffull;
  x = (x | x << 16) & 0x1f0000ff0000ffull;
  x = (x | x << 8) & 0x100f00f00f00f00full;
  x = (x | x << 4) & 0x10c30c30c30c30c3ull;
  x = (x | x << 2) & 0x1249249249249249ull;
  return x;
}

uint32_t compact_bits(uint64_t x) {
  x &= 0x1249249249249249ull;
  x = (x ^ (x >> 2)) & 0x10c30c30c30c30c3ull;
  x = (x ^ (x >> 4)) & 0x100f00f00f00f00full;
  x = (x ^ (x >> 8)) & 0x1f0000ff0000ffull;
  x = (x ^ (x >> 16)) & 0x1f00000000ffffull;
  x = (x ^ (x >> 32)) & kMaxCoord;
  return static_cast<uint32_t>(x);
}

constexpr auto kSpreadByte = [] {
  std::array<uint64_t, 256> table{};
  for (uint32_t v = 0; v < 256; ++v) table[v] = spread_bits(v);
  return table;
}();

// spread_bits by table, a byte at a time: the key is computed twice per particle and step.
uint64_t spread_bits_fast(uint32_t v) {
  return kSpreadByte[v & 255] | kSpreadByte[(v >> 8) & 255] << 24 | kSpreadByte[(v >> 16) & 31] << 48;
}

uint64_t morton_key(const uint32_t c[3]) {
  return spread_bits_fast(c[0]) | spread_bits_fast(c[1]) << 1 | spread_bits_fast(c[2]) << 2;
}

void morton_decode(uint64_t key, uint32_t c[3]) {
  for (int a = 0; a < 3; ++a) c[a] = compact_bits(key >> a);
}

// Morton order of a cell's 3^d neighbors, without computing and sorting their keys. Along each
// axis the coordinates c-1, c, c+1 form a pair that differs only in bit 0 and a single one that
// differs from the pair first at a higher bit, `level`. Keys compare lexicographically on these
// splits taken by their bit position in the key: the coarse ones (position 3 level + axis, >= 3)
// by descending position, then the bit-0 ones of z, y, x. rank() packs them into 6 bits.
class NeighborOrder {
 public:
  explicit NeighborOrder(const uint32_t center[3]) {
    unsigned position[3];
    for (unsigned a = 0; a < 3; ++a) {
      const bool even = (center[a] & 1) == 0;
      const auto level =
          static_cast<unsigned>(even ? std::countr_zero(center[a]) : std::countr_one(center[a]));
      position[a] = 3 * level + a;
    }
    for (unsigned a = 0; a < 3; ++a) {
      unsigned slot = 5;
      for (unsigned b = 0; b < 3; ++b) slot -= position[b] > position[a] ? 1 : 0;
      const bool even = (center[a] & 1) == 0;
      static constexpr unsigned kCoarse[2][3] = {{0, 0, 1}, {0, 1, 1}};  // [even][offset + 1]
      static constexpr unsigned kFine[2][3] = {{0, 1, 0}, {0, 0, 1}};
      for (unsigned d = 0; d < 3; ++d)
        part_[a][d] = static_cast<uint8_t>(kCoarse[even][d] << slot | kFine[even][d] << a);
    }
  }
  unsigned rank(int dx, int dy, int dz) const {
    return part_[0][dx + 1] | part_[1][dy + 1] | part_[2][dz + 1];
  }

 private:
  uint8_t part_[3][3];
};

// ---- bounds ------------------------------------------------------------------------------------

struct Bounds {
  float lo[3] = {kInfinity, kInfinity, kInfinity};
  float hi[3] = {-kInfinity, -kInfinity, -kInfinity};
  void merge(const Bounds& other) {
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min(lo[a], other.lo[a]);
      hi[a] = std::max(hi[a], other.hi[a]);
    }
  }
};

// Smallest and largest value of values[begin, end), NaN skipped (it never compares true).
void extent_portable(const float* values, uint32_t begin, uint32_t end, float& lo, float& hi) {
  float low = lo, high = hi;
  for (uint32_t i = begin; i < end; ++i) {
    low = values[i] < low ? values[i] : low;
    high = values[i] > high ? values[i] : high;
  }
  lo = low;
  hi = high;
}

#ifdef USPH_NSEARCH_X86
// min/max return their second operand when one is NaN, so NaN is skipped here as well.
__attribute__((target("avx512f"))) void extent_avx512(const float* values, uint32_t begin, uint32_t end,
                                                      float& lo, float& hi) {
  __m512 low = _mm512_set1_ps(lo), high = _mm512_set1_ps(hi);
  uint32_t i = begin;
  for (; i + 16 <= end; i += 16) {
    const __m512 v = _mm512_loadu_ps(values + i);
    low = _mm512_min_ps(v, low);
    high = _mm512_max_ps(v, high);
  }
  lo = _mm512_reduce_min_ps(low);
  hi = _mm512_reduce_max_ps(high);
  extent_portable(values, i, end, lo, hi);
}
#endif

using ExtentKernel = void (*)(const float* values, uint32_t begin, uint32_t end, float& lo, float& hi);

bool has_avx512();

Bounds compute_bounds(const PositionArrays& p, unsigned dimension) {
  ExtentKernel extent = extent_portable;
#ifdef USPH_NSEARCH_X86
  if (has_avx512()) extent = extent_avx512;
#endif
  const float* axes[3] = {p.x, p.y, p.z};
  const auto add_range = [&](const tbb::blocked_range<uint32_t>& r, Bounds b) {
    for (unsigned a = 0; a < dimension; ++a) extent(axes[a], r.begin(), r.end(), b.lo[a], b.hi[a]);
    return b;
  };
  return tbb::parallel_reduce(tbb::blocked_range<uint32_t>(0, p.count, kParticleGrain), Bounds{}, add_range,
                              [](Bounds a, const Bounds& b) {
                                a.merge(b);
                                return a;
                              });
}

}  // namespace

// Maps positions to cells: coords = floor((x - min) / cell size), computed in double so that
// two particles closer than the cell size never land more than one cell apart.
struct detail::CellGrid {
  unsigned dimension = 3;
  double origin[3] = {0, 0, 0};
  double inverse_cell_size[3] = {1, 1, 1};  // 1 / radius, or cells / period along periodic axes
  uint32_t cells[3] = {1, 1, 1};  // occupied extent per axis (the whole period along periodic ones)
  bool periodic[3] = {false, false, false};
  float period[3] = {0, 0, 0};
  uint32_t top[3] = {kMaxCoord, kMaxCoord, kMaxCoord};  // largest coordinate: cells - 1 along periodic axes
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
    return dense ? dense_index(c) : morton_key(c);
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

namespace {

using detail::CellGrid;

const char* const kAxisNames[3] = {"x", "y", "z"};

// Along a periodic axis the cells tile the period exactly, each at least the radius wide.
void make_periodic_axis(CellGrid& grid, const PeriodicDomain& domain, unsigned a, float radius) {
  const double period = static_cast<double>(domain.max[a]) - domain.min[a];
  const double cells = std::floor(period / radius);
  if (!(cells >= 2.0))
    throw std::invalid_argument(fmt::format(
        "neighbor search: the periodic extent along {} ({:g}) is below twice the search radius ({:g})",
        kAxisNames[a], period, radius));
  grid.periodic[a] = true;
  grid.period[a] = static_cast<float>(period);
  grid.origin[a] = domain.min[a];
  grid.cells[a] = static_cast<uint32_t>(std::min(cells, double{kMaxCoord}));
  grid.inverse_cell_size[a] = grid.cells[a] / period;
  grid.top[a] = grid.cells[a] - 1;
}

CellGrid make_cell_grid(const PositionArrays& p, float radius, unsigned dimension, const PeriodicDomain& domain) {
  if (dimension != 2 && dimension != 3)
    throw std::invalid_argument("neighbor search: dimension must be 2 or 3");
  if (!(radius > 0.0f) || !std::isfinite(radius))
    throw std::invalid_argument("neighbor search: radius must be positive and finite");
  CellGrid grid;
  grid.dimension = dimension;
  for (double& inverse : grid.inverse_cell_size) inverse = 1.0 / static_cast<double>(radius);
  const Bounds bounds = compute_bounds(p, dimension);
  for (unsigned a = 0; a < dimension; ++a) {
    if (domain.periodic[a]) {
      make_periodic_axis(grid, domain, a, radius);
      continue;
    }
    grid.origin[a] = bounds.lo[a] <= bounds.hi[a] ? bounds.lo[a] : 0.0f;  // else no number at all
    grid.cells[a] = grid.coord(bounds.hi[a], static_cast<int>(a)) + 1;
  }
  return grid;
}

// ---- radix sort ------------------------------------------------------------------------------

// One stable counting-sort pass of (key, value) pairs by the `digit_bits` bits at `shift`.
// Fixed blocks count their digits in parallel, then scatter in input order to precomputed
// slots: stable, so the result is the same for any block count.
void radix_pass(const uint64_t* keys, const uint32_t* values, uint64_t* out_keys, uint32_t* out_values,
                uint32_t n, unsigned shift, unsigned digit_bits, std::vector<uint32_t>& histogram) {
  const uint32_t digits = 1u << digit_bits;
  const auto threads = static_cast<uint32_t>(tbb::this_task_arena::max_concurrency());
  const uint32_t blocks = std::clamp<uint32_t>(n / 16384, 1, threads);
  const uint32_t block_size = (n + blocks - 1) / blocks;
  histogram.assign(std::size_t{blocks} * digits, 0);
  const auto digit = [&](uint32_t i) { return static_cast<uint32_t>(keys[i] >> shift) & (digits - 1); };
  tbb::parallel_for(0u, blocks, [&](uint32_t b) {
    uint32_t* count = &histogram[std::size_t{b} * digits];
    for (uint32_t i = b * block_size, end = std::min(n, i + block_size); i < end; ++i) ++count[digit(i)];
  });
  uint32_t next = 0;  // counts -> first slot of each (block, digit), digit-major
  for (uint32_t d = 0; d < digits; ++d)
    for (uint32_t b = 0; b < blocks; ++b) {
      uint32_t& entry = histogram[std::size_t{b} * digits + d];
      const uint32_t count = entry;
      entry = next;
      next += count;
    }
  tbb::parallel_for(0u, blocks, [&](uint32_t b) {
    uint32_t* slot = &histogram[std::size_t{b} * digits];
    for (uint32_t i = b * block_size, end = std::min(n, i + block_size); i < end; ++i) {
      const uint32_t s = slot[digit(i)]++;
      out_keys[s] = keys[i];
      out_values[s] = values[i];
    }
  });
}

// Digits as wide as the particle count allows (a histogram no larger than the data, at most
// 16 bits), split evenly over the passes: a compact block of 100k particles sorts in one pass.
unsigned digit_bits_for(uint32_t n, unsigned key_bits) {
  const unsigned widest = std::clamp(static_cast<unsigned>(std::bit_width(n)) - 1, 8u, 16u);
  const unsigned passes = (key_bits + widest - 1) / widest;
  return passes == 0 ? widest : (key_bits + passes - 1) / passes;
}

uint32_t mask_words(uint32_t candidates) { return (candidates + 63) / 64; }

// The first 64-byte aligned element: vector loads that straddle cache lines cost two.
template <class T>
T* align_to_vector(T* p) {
  constexpr std::uintptr_t kAlign = kSimdWidth * 4;
  return reinterpret_cast<T*>((reinterpret_cast<std::uintptr_t>(p) + kAlign - 1) & ~(kAlign - 1));
}

uint32_t round_up(uint32_t n, uint32_t multiple) { return (n + multiple - 1) / multiple * multiple; }

constexpr uint32_t kCopyChunk = 8;

// Copies a short run in fixed chunks (inlined moves, not a library call per run); may write up
// to kCopyChunk - 1 floats past dst + n, and reads past the run only inside the array.
void copy_run(const float* array, uint32_t array_size, uint32_t begin, uint32_t n, float* dst) {
  if (begin + round_up(n, kCopyChunk) > array_size) {
    std::copy_n(array + begin, n, dst);
    return;
  }
  for (uint32_t k = 0; k < n; k += kCopyChunk)
    std::memcpy(dst + k, array + begin + k, kCopyChunk * sizeof(float));
}

// ---- SIMD kernels ------------------------------------------------------------------------------
// One occupied cell at a time: its candidates (the particles of its 3^d neighbor cells) are
// gathered contiguously, and each particle of the cell gets a mask with one bit per candidate
// closer than the radius (pass 1); pass 2 turns the set bits into indices.
//
// Every path computes d2 = fma(dz, dz, fma(dy, dy, dx * dx)) with dx = x_j - x_i in float, so
// all give the same lists (the fused form is the fast one on the vector units).

using detail::IndexRange;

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
uint32_t self_position(const CellJob& job) {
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

// -- portable

void keys_portable(const CellGrid& grid, const PositionArrays& p, uint32_t begin, uint32_t end,
                   uint64_t* keys) {
  for (uint32_t i = begin; i < end; ++i) keys[i] = grid.key(p, i);
}

// Periodic grids: the gathered positions of ranges across a face moved to their image.
void shift_gathered_images(const CellJob& job, const CandidateBuffers& b) {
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
void gather_portable(const CellJob& job, const CandidateBuffers& b) {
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

template <unsigned Dim>
void cell_masks_portable(const CellJob& job, const CandidateBuffers& b, float r2, uint32_t* counts) {
  gather_portable(job, b);
  const uint32_t padded = round_up(job.candidates, kSimdWidth), words = mask_words(job.candidates);
  const PositionArrays& p = job.positions;
  uint64_t* masks = job.masks;
  for (uint32_t i = 0, self = self_position(job); i < job.count; ++i, ++self, masks += words) {
    const uint32_t q = job.first + i;
    const float qx = p.x[q], qy = p.y[q], qz = Dim == 3 ? p.z[q] : 0.0f;
    uint32_t count = 0;
    for (uint32_t base = 0; base < padded; base += 64) {
      uint64_t word = 0;
      for (uint32_t k = base, end = std::min(padded, base + 64); k < end; ++k) {
        const float dx = b.x[k] - qx, dy = b.y[k] - qy;
        float d2 = std::fma(dy, dy, dx * dx);
        if constexpr (Dim == 3) {
          const float dz = b.z[k] - qz;
          d2 = std::fma(dz, dz, d2);
        }
        word |= uint64_t{d2 < r2} << (k - base);
      }
      count += store_mask_word(masks, base, word, self);
    }
    counts[i] = count;
  }
}

void decode_portable(const CellJob& job, const CandidateBuffers& b, const uint32_t* offsets,
                     uint32_t* indices) {
  uint32_t* index = b.index;
  for (uint32_t r = 0; r < job.range_count; ++r)
    for (uint32_t j = job.ranges[r].begin; j < job.ranges[r].end; ++j) *index++ = j;
  const uint32_t words = mask_words(job.candidates);
  const uint64_t* masks = job.masks;
  for (uint32_t i = 0; i < job.count; ++i, masks += words) {
    uint32_t* out = indices + offsets[i];
    for (uint32_t w = 0; w < words; ++w)
      for (uint64_t bits = masks[w]; bits != 0; bits &= bits - 1)
        *out++ = b.index[w * 64 + static_cast<uint32_t>(std::countr_zero(bits))];
  }
}

#ifdef USPH_NSEARCH_X86
// -- AVX2: 8 candidates per instruction

template <unsigned Dim>
__attribute__((target("avx2,fma,popcnt"))) void cell_masks_avx2(const CellJob& job, const CandidateBuffers& b,
                                                                float r2, uint32_t* counts) {
  gather_portable(job, b);
  const uint32_t padded = round_up(job.candidates, kSimdWidth), words = mask_words(job.candidates);
  const PositionArrays& p = job.positions;
  const __m256 limit = _mm256_set1_ps(r2);
  uint64_t* masks = job.masks;
  for (uint32_t i = 0, self = self_position(job); i < job.count; ++i, ++self, masks += words) {
    const uint32_t q = job.first + i;
    const __m256 qx = _mm256_set1_ps(p.x[q]), qy = _mm256_set1_ps(p.y[q]);
    const __m256 qz = _mm256_set1_ps(Dim == 3 ? p.z[q] : 0.0f);
    uint32_t count = 0;
    for (uint32_t base = 0; base < padded; base += 64) {
      uint64_t word = 0;
      for (uint32_t k = base, end = std::min(padded, base + 64); k < end; k += 8) {
        const __m256 dx = _mm256_sub_ps(_mm256_loadu_ps(b.x + k), qx);
        const __m256 dy = _mm256_sub_ps(_mm256_loadu_ps(b.y + k), qy);
        __m256 d2 = _mm256_fmadd_ps(dy, dy, _mm256_mul_ps(dx, dx));
        if constexpr (Dim == 3) {
          const __m256 dz = _mm256_sub_ps(_mm256_loadu_ps(b.z + k), qz);
          d2 = _mm256_fmadd_ps(dz, dz, d2);
        }
        const auto inside = static_cast<uint32_t>(_mm256_movemask_ps(_mm256_cmp_ps(d2, limit, _CMP_LT_OQ)));
        word |= uint64_t{inside} << (k - base);
      }
      count += store_mask_word(masks, base, word, self);
    }
    counts[i] = count;
  }
}

// -- AVX-512: 16 candidates per instruction

__attribute__((target("avx512f"))) inline __mmask16 first_lanes_avx512(uint32_t n) {
  return n >= 16 ? static_cast<__mmask16>(0xffff) : static_cast<__mmask16>((1u << n) - 1);
}

__attribute__((target("avx512f"))) inline __m512i spread_bits_avx512(__m512i x) {
  x = _mm512_and_si512(_mm512_or_si512(x, _mm512_slli_epi64(x, 32)), _mm512_set1_epi64(0x1f00000000ffffll));
  x = _mm512_and_si512(_mm512_or_si512(x, _mm512_slli_epi64(x, 16)), _mm512_set1_epi64(0x1f0000ff0000ffll));
  x = _mm512_and_si512(_mm512_or_si512(x, _mm512_slli_epi64(x, 8)), _mm512_set1_epi64(0x100f00f00f00f00fll));
  x = _mm512_and_si512(_mm512_or_si512(x, _mm512_slli_epi64(x, 4)), _mm512_set1_epi64(0x10c30c30c30c30c3ll));
  return _mm512_and_si512(_mm512_or_si512(x, _mm512_slli_epi64(x, 2)),
                          _mm512_set1_epi64(0x1249249249249249ll));
}

// 8 keys at a time; the same arithmetic as CellGrid::coord (max/min return their second operand
// for NaN, so NaN lands in cell 0 as there).
__attribute__((target("avx512f"))) void keys_avx512(const CellGrid& grid, const PositionArrays& p,
                                                    uint32_t begin, uint32_t end, uint64_t* keys) {
  const float* axes[3] = {p.x, p.y, p.z};
  const __m512d inverse = _mm512_set1_pd(grid.inverse_cell_size[0]);  // equal on every axis (not periodic)
  const __m512d top = _mm512_set1_pd(kMaxCoord);
  uint32_t i = begin;
  for (; i + 8 <= end; i += 8) {
    __m512i key = _mm512_setzero_si512();
    __m512i coords[3] = {key, key, key};
    for (unsigned a = 0; a < grid.dimension; ++a) {
      const __m512d x = _mm512_cvtps_pd(_mm256_loadu_ps(axes[a] + i));
      __m512d q = _mm512_mul_pd(_mm512_sub_pd(x, _mm512_set1_pd(grid.origin[a])), inverse);
      q = _mm512_min_pd(_mm512_max_pd(q, _mm512_setzero_pd()), top);
      coords[a] = _mm512_cvtepu32_epi64(_mm512_cvttpd_epu32(q));
      if (!grid.dense)
        key = _mm512_or_si512(
            key, _mm512_sll_epi64(spread_bits_avx512(coords[a]), _mm_cvtsi32_si128(static_cast<int>(a))));
    }
    if (grid.dense) {  // (z ny + y) nx + x, below 2^31
      const __m512i row = _mm512_add_epi64(coords[1], _mm512_mul_epu32(coords[2], _mm512_set1_epi64(grid.cells[1])));
      key = _mm512_add_epi64(coords[0], _mm512_mul_epu32(row, _mm512_set1_epi64(grid.cells[0])));
    }
    _mm512_storeu_si512(keys + i, key);
  }
  keys_portable(grid, p, i, end, keys);
}

// Plain loads where the vector stays inside the array, masked ones at its end.
__attribute__((target("avx512f"))) inline __m512 load_run_avx512(const float* array, uint32_t array_size,
                                                                 uint32_t at, uint32_t remaining) {
  if (at + 16 <= array_size) return _mm512_loadu_ps(array + at);
  return _mm512_maskz_loadu_ps(first_lanes_avx512(remaining), array + at);
}

// Whole-vector copies; the lanes past a run are overwritten by the next run or the padding.
__attribute__((target("avx512f"))) void gather_avx512(const CellJob& job, const CandidateBuffers& b) {
  const PositionArrays& p = job.positions;
  uint32_t k = 0;
  for (uint32_t r = 0; r < job.range_count; ++r) {
    const uint32_t begin = job.ranges[r].begin, n = job.ranges[r].end - begin;
    for (uint32_t t = 0; t < n; t += 16) {
      _mm512_storeu_ps(b.x + k + t, load_run_avx512(p.x, p.count, begin + t, n - t));
      _mm512_storeu_ps(b.y + k + t, load_run_avx512(p.y, p.count, begin + t, n - t));
      if (p.z) _mm512_storeu_ps(b.z + k + t, load_run_avx512(p.z, p.count, begin + t, n - t));
    }
    k += n;
  }
  const __m512 infinity = _mm512_set1_ps(kInfinity);
  _mm512_storeu_ps(b.x + k, infinity);
  _mm512_storeu_ps(b.y + k, infinity);
  if (p.z) _mm512_storeu_ps(b.z + k, infinity);
  shift_gathered_images(job, b);
}

// Candidates k .. k + 15 closer than the radius to the query (qx, qy, qz).
template <unsigned Dim>
__attribute__((target("avx512f"))) inline __mmask16 inside_avx512(const CandidateBuffers& b, uint32_t k,
                                                                  __m512 qx, __m512 qy, __m512 qz,
                                                                  __m512 limit) {
  const __m512 dx = _mm512_sub_ps(_mm512_load_ps(b.x + k), qx);
  const __m512 dy = _mm512_sub_ps(_mm512_load_ps(b.y + k), qy);
  __m512 d2 = _mm512_fmadd_ps(dy, dy, _mm512_mul_ps(dx, dx));
  if constexpr (Dim == 3) {
    const __m512 dz = _mm512_sub_ps(_mm512_load_ps(b.z + k), qz);
    d2 = _mm512_fmadd_ps(dz, dz, d2);
  }
  return _mm512_cmp_ps_mask(d2, limit, _CMP_LT_OQ);
}

// Whole mask words from four chunk masks joined in mask registers (no shifts and ors per chunk).
template <unsigned Dim>
__attribute__((target("avx512f,avx512bw,popcnt"))) void cell_masks_avx512(const CellJob& job,
                                                                          const CandidateBuffers& b, float r2,
                                                                          uint32_t* counts) {
  gather_avx512(job, b);
  const uint32_t padded = round_up(job.candidates, kSimdWidth), words = mask_words(job.candidates);
  const PositionArrays& p = job.positions;
  const __m512 limit = _mm512_set1_ps(r2);
  uint64_t* masks = job.masks;
  for (uint32_t i = 0, self = self_position(job); i < job.count; ++i, ++self, masks += words) {
    const uint32_t q = job.first + i;
    const __m512 qx = _mm512_set1_ps(p.x[q]), qy = _mm512_set1_ps(p.y[q]);
    const __m512 qz = _mm512_set1_ps(Dim == 3 ? p.z[q] : 0.0f);
    uint32_t count = 0, base = 0;
    for (; base + 64 <= padded; base += 64) {
      const __mmask16 m0 = inside_avx512<Dim>(b, base, qx, qy, qz, limit);
      const __mmask16 m1 = inside_avx512<Dim>(b, base + 16, qx, qy, qz, limit);
      const __mmask16 m2 = inside_avx512<Dim>(b, base + 32, qx, qy, qz, limit);
      const __mmask16 m3 = inside_avx512<Dim>(b, base + 48, qx, qy, qz, limit);
      const __mmask64 word = _mm512_kunpackd(_mm512_kunpackw(m3, m2), _mm512_kunpackw(m1, m0));
      count += store_mask_word(masks, base, _cvtmask64_u64(word), self);
    }
    if (base < padded) {
      uint64_t word = 0;
      for (uint32_t k = base; k < padded; k += 16)
        word |= uint64_t{inside_avx512<Dim>(b, k, qx, qy, qz, limit)} << (k - base);
      count += store_mask_word(masks, base, word, self);
    }
    counts[i] = count;
  }
}

// Compresses 16 candidates at a time by their mask bits: no branch per neighbor. Full-width
// stores may spill past a list; the next store overwrites that, and the cell's last stores
// are masked so nothing lands outside the cell's part of the output.
__attribute__((target("avx512f,popcnt"))) void decode_avx512(const CellJob& job, const CandidateBuffers& b,
                                                             const uint32_t* offsets, uint32_t* indices) {
  const __m512i lane = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
  uint32_t k = 0;
  for (uint32_t r = 0; r < job.range_count; ++r) {
    const uint32_t begin = job.ranges[r].begin, n = job.ranges[r].end - begin;
    for (uint32_t t = 0; t < n; t += 16)
      _mm512_storeu_si512(b.index + k + t,
                          _mm512_add_epi32(_mm512_set1_epi32(static_cast<int>(begin + t)), lane));
    k += n;
  }
  const uint32_t padded = round_up(job.candidates, kSimdWidth), words = mask_words(job.candidates);
  // Positions, not pointers: `indices` is null when no particle has a neighbor.
  const uint32_t cell_end = offsets[job.count];
  const uint64_t* masks = job.masks;
  for (uint32_t i = 0; i < job.count; ++i, masks += words) {
    uint32_t at = offsets[i];
    for (uint32_t t = 0; t < padded; t += 16) {
      const auto bits = static_cast<__mmask16>(masks[t / 64] >> (t % 64));
      const __m512i packed = _mm512_maskz_compress_epi32(bits, _mm512_loadu_si512(b.index + t));
      const auto n = static_cast<uint32_t>(__builtin_popcount(bits));
      if (at + 16 <= cell_end)
        _mm512_storeu_si512(indices + at, packed);
      else
        _mm512_mask_storeu_epi32(indices + at, first_lanes_avx512(n), packed);
      at += n;
    }
  }
}

// With VBMI2, one byte-compress gives the positions of all set bits of a 64-bit word; two
// table permutes turn up to 16 of them into particle indices. Rows of more than 16 neighbors
// in one word are rare and take the extra rounds.
__attribute__((target("avx512f,avx512bw,avx512vbmi2,popcnt"))) void decode_vbmi2(const CellJob& job,
                                                                                 const CandidateBuffers& b,
                                                                                 const uint32_t* offsets,
                                                                                 uint32_t* indices) {
  const __m512i lane = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
  uint32_t k = 0;
  for (uint32_t r = 0; r < job.range_count; ++r) {
    const uint32_t begin = job.ranges[r].begin, n = job.ranges[r].end - begin;
    for (uint32_t t = 0; t < n; t += 16)
      _mm512_storeu_si512(b.index + k + t,
                          _mm512_add_epi32(_mm512_set1_epi32(static_cast<int>(begin + t)), lane));
    k += n;
  }
  static constexpr auto kByteLanes = [] {
    std::array<uint8_t, 64> lanes{};
    for (uint8_t t = 0; t < 64; ++t) lanes[t] = t;
    return lanes;
  }();
  const __m512i bit_positions = _mm512_loadu_si512(kByteLanes.data());
  const __m512i upper_half = _mm512_set1_epi32(32);
  const uint32_t words = mask_words(job.candidates);
  const uint32_t cell_end = offsets[job.count];  // positions: `indices` may be null (no pairs)
  const uint64_t* masks = job.masks;
  for (uint32_t i = 0; i < job.count; ++i, masks += words) {
    uint32_t slot = offsets[i];
    for (uint32_t w = 0; w < words; ++w) {
      const uint64_t bits = masks[w];
      const auto n = static_cast<uint32_t>(__builtin_popcountll(bits));
      __m512i positions = _mm512_maskz_compress_epi8(bits, bit_positions);  // kept in registers:
      const uint32_t* table = b.index + 64 * w;                             // a store and reload stalls
      const __m512i t0 = _mm512_loadu_si512(table), t1 = _mm512_loadu_si512(table + 16);
      const __m512i t2 = _mm512_loadu_si512(table + 32), t3 = _mm512_loadu_si512(table + 48);
      uint32_t done = 0;
      do {  // once even for n = 0: a store of nothing beats a mispredicted branch
        const __m512i at = _mm512_cvtepu8_epi32(_mm512_castsi512_si128(positions));
        positions = _mm512_alignr_epi64(_mm512_setzero_si512(), positions, 2);  // next 16 bytes
        const __m512i low = _mm512_permutex2var_epi32(t0, at, t1);
        const __m512i high = _mm512_permutex2var_epi32(t2, at, t3);
        const __m512i index = _mm512_mask_blend_epi32(_mm512_test_epi32_mask(at, upper_half), low, high);
        const uint32_t stored = std::min(n - done, 16u);
        if (slot + 16 <= cell_end)
          _mm512_storeu_si512(indices + slot, index);
        else
          _mm512_mask_storeu_epi32(indices + slot, first_lanes_avx512(stored), index);
        slot += stored;
        done += 16;
      } while (done < n);
    }
  }
}
#endif

struct Kernels {
  KeyKernel keys;
  MaskKernel masks;
  DecodeKernel decode;
};

// USPH_SIMD=portable|avx2|avx512f caps the instruction set, so tests cover every path on any
// machine that has the best one.
unsigned simd_cap() {
  const char* cap = std::getenv("USPH_SIMD");
  if (cap == nullptr) return 3;
  for (unsigned level = 0; const char* name : {"portable", "avx2", "avx512f"}) {
    if (std::strcmp(cap, name) == 0) return level;
    ++level;
  }
  return 3;
}

bool has_avx512() {
#ifdef USPH_NSEARCH_X86
  __builtin_cpu_init();
  return simd_cap() >= 2 && __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw");
#else
  return false;
#endif
}

bool has_vbmi2() {
#ifdef USPH_NSEARCH_X86
  __builtin_cpu_init();
  return simd_cap() >= 3 && __builtin_cpu_supports("avx512vbmi2") && __builtin_cpu_supports("avx512bw");
#else
  return false;
#endif
}

bool has_avx2() {
#ifdef USPH_NSEARCH_X86
  __builtin_cpu_init();
  return simd_cap() >= 1 && __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
#else
  return false;
#endif
}

Kernels select_kernels(unsigned dimension) {
  const bool three = dimension == 3;
#ifdef USPH_NSEARCH_X86
  if (has_avx512())
    return {keys_avx512, three ? cell_masks_avx512<3> : cell_masks_avx512<2>,
            has_vbmi2() ? decode_vbmi2 : decode_avx512};
  if (has_avx2()) return {keys_portable, three ? cell_masks_avx2<3> : cell_masks_avx2<2>, decode_portable};
#endif
  return {keys_portable, three ? cell_masks_portable<3> : cell_masks_portable<2>, decode_portable};
}

// Exclusive prefix sum of counts[1..n] in place (counts[0] = 0); throws when it overflows.
void exclusive_scan_counts(uint32_t* counts, uint32_t n) {
  uint64_t total = 0;
  for (uint32_t i = 1; i <= n; ++i) {
    total += counts[i];
    counts[i] = static_cast<uint32_t>(total);
  }
  if (total > std::numeric_limits<uint32_t>::max())
    throw std::length_error("neighbor search: more than 2^32 neighbor pairs");
}

}  // namespace

// ---- public -----------------------------------------------------------------------------------

void NeighborSearch::compute_sort_order(const PositionArrays& p, float radius, unsigned dimension) {
  Grid grid = make_cell_grid(p, radius, dimension, domain_);
  grid.dense = grid.can_be_dense(p.count);
  compute_keys(p, grid);
  if (!grid.dense || !counting_sort(keys_, order_, grid.dense_size())) sort_by_key(keys_, order_, grid.key_bits());
  sort_cell_size_ = radius;
  sort_dense_ = grid.dense;
  lists_valid_ = cells_valid_ = false;
}

void NeighborSearch::build(const PositionArrays& p, float radius, unsigned dimension) {
  Grid grid = make_cell_grid(p, radius, dimension, domain_);
  grid.dense = sort_dense_ && radius == sort_cell_size_ && grid.can_be_dense(p.count);
  offsets_.resize(std::size_t{p.count} + 1);
  offsets_[0] = 0;
  lists_valid_ = true;
  cells_valid_ = false;  // the cell arrays are rebuilt for the lists' grid
  if (p.count == 0) {
    indices_.clear();
    return;
  }
  if (compute_keys(p, grid)) return build_sorted(p, grid, radius);
  // Storage sorted by cells of the last sort's size s is sorted by cells of s * 2^k as well
  // (scaling by a power of two is exact): search with the smallest such cells >= radius, larger
  // than needed, rather than sorting again. Not along a period, whose cells are not nested so.
  if (sort_cell_size_ > 0.0f && !domain_.any()) {
    float cell_size = sort_cell_size_;
    while (cell_size < radius) cell_size *= 2.0f;
    const Grid coarse = make_cell_grid(p, cell_size, dimension, domain_);
    if (std::isfinite(cell_size) && compute_keys(p, coarse)) return build_sorted(p, coarse, radius);
    compute_keys(p, grid);
  }
  build_unsorted(p, grid, radius);
}

double NeighborSearch::mean_neighbors() const {
  if (!lists_valid_ && cells_valid_) {
    const uint32_t count = cell_positions_.count;
    return count == 0 ? 0.0 : static_cast<double>(count_cell_pairs(cell_positions_, cell_radius_)) / count;
  }
  const std::size_t count = offsets_.empty() ? 0 : offsets_.size() - 1;
  return count == 0 ? 0.0 : static_cast<double>(pair_count()) / static_cast<double>(count);
}

std::size_t NeighborSearch::bytes() const {
  const auto capacity = [](const auto& v) { return v.capacity() * sizeof(v[0]); };
  std::size_t pack_bytes = 0;
  for (const PackBuffer& b : pack_buffers_)
    pack_bytes += capacity(b.words) + capacity(b.slot_begin) + capacity(b.columns);
  return capacity(order_) + capacity(keys_) + capacity(offsets_) + capacity(indices_) + capacity(sort_keys_) +
         capacity(sort_values_) + capacity(histogram_) + capacity(cell_keys_) + capacity(cell_start_) +
         capacity(cell_lookup_) + capacity(dense_start_) + capacity(cell_ranges_) + capacity(cell_range_count_) +
         capacity(cell_candidates_) + capacity(mask_offset_) + capacity(masks_) + capacity(input_order_) +
         capacity(sorted_x_) + capacity(sorted_y_) + capacity(sorted_z_) + capacity(remap_offsets_) +
         capacity(remap_indices_) + capacity(scratch_positions_) + capacity(scratch_indices_) +
         capacity(prune_masks_) + capacity(prune_offset_) + capacity(cell_pruned_) + capacity(cell_slot_) +
         capacity(cell_index_) + capacity(chunk_totals_) + pack_bytes;
}

// ---- keys and sorting -------------------------------------------------------------------------

// Fills keys_ and tells whether they are already in ascending order.
bool NeighborSearch::compute_keys(const PositionArrays& p, const Grid& grid) {
  // Periodic grids: per-axis cell sizes and clamps, which only the portable kernel handles.
  const KeyKernel kernel = grid.any_periodic() ? keys_portable : select_kernels(grid.dimension).keys;
  keys_.resize(p.count);
  std::atomic<bool> sorted{true};
  tbb::parallel_for(tbb::blocked_range<uint32_t>(0, p.count, kParticleGrain), [&](const auto& r) {
    kernel(grid, p, r.begin(), r.end(), keys_.data());
    bool ascending = r.begin() == 0 || grid.key(p, r.begin() - 1) <= keys_[r.begin()];
    for (uint32_t i = r.begin() + 1; i < r.end(); ++i) ascending &= keys_[i - 1] <= keys_[i];
    if (!ascending) sorted.store(false, std::memory_order_relaxed);
  });
  return sorted.load();
}

// Sorts keys ascending and sets order to the permutation that does it; LSD radix passes are
// stable, so equal keys keep ascending indices.
void NeighborSearch::sort_by_key(std::vector<uint64_t>& keys, std::vector<uint32_t>& order,
                                 unsigned key_bits) {
  const auto n = static_cast<uint32_t>(keys.size());
  order.resize(n);
  tbb::parallel_for(tbb::blocked_range<uint32_t>(0, n, kParticleGrain), [&](const auto& r) {
    for (uint32_t i = r.begin(); i < r.end(); ++i) order[i] = i;
  });
  sort_keys_.resize(n);
  sort_values_.resize(n);
  const unsigned digit_bits = digit_bits_for(n, key_bits);
  for (unsigned shift = 0; shift < key_bits; shift += digit_bits) {
    radix_pass(keys.data(), order.data(), sort_keys_.data(), sort_values_.data(), n, shift, digit_bits,
               histogram_);
    keys.swap(sort_keys_);
    order.swap(sort_values_);
  }
}

// Stable counting sort by dense keys (< bins) in one pass: fixed blocks count in parallel,
// then scatter in input order to precomputed slots (so the result is the radix sort's).
// Declines (false) when the counters of all blocks would outweigh the keys.
bool NeighborSearch::counting_sort(std::vector<uint64_t>& keys, std::vector<uint32_t>& order, uint64_t bins) {
  const auto n = static_cast<uint32_t>(keys.size());
  const auto threads = static_cast<uint32_t>(tbb::this_task_arena::max_concurrency());
  const uint32_t blocks = std::clamp<uint32_t>(n / 16384, 1, threads);
  if (uint64_t{blocks} * bins > 8 * uint64_t{n} + 65536) return false;
  const uint32_t block_size = (n + blocks - 1) / blocks;
  histogram_.resize(std::size_t{blocks} * bins);  // [block][bin]: each block zeroes and counts its row
  tbb::parallel_for(0u, blocks, [&](uint32_t b) {
    uint32_t* count = &histogram_[std::size_t{b} * bins];
    std::fill(count, count + bins, 0u);
    for (uint32_t i = b * block_size, end = std::min(n, i + block_size); i < end; ++i) ++count[keys[i]];
  });
  // Slots in (bin, block) order, scanned in parallel over chunks of bins: chunk totals, their
  // exclusive scan, then each chunk's own scan from its start.
  constexpr uint64_t kChunk = 4096;
  const auto chunks = static_cast<uint32_t>((bins + kChunk - 1) / kChunk);
  chunk_totals_.resize(std::size_t{chunks} + 1);
  tbb::parallel_for(0u, chunks, [&](uint32_t k) {
    uint32_t total = 0;
    for (uint64_t bin = k * kChunk, end = std::min(bins, bin + kChunk); bin < end; ++bin)
      for (uint32_t b = 0; b < blocks; ++b) total += histogram_[b * bins + bin];
    chunk_totals_[k + 1] = total;
  });
  chunk_totals_[0] = 0;
  for (uint32_t k = 0; k < chunks; ++k) chunk_totals_[k + 1] += chunk_totals_[k];
  tbb::parallel_for(0u, chunks, [&](uint32_t k) {
    uint32_t next = chunk_totals_[k];
    for (uint64_t bin = k * kChunk, end = std::min(bins, bin + kChunk); bin < end; ++bin)
      for (uint32_t b = 0; b < blocks; ++b) {
        uint32_t& entry = histogram_[b * bins + bin];
        const uint32_t count = entry;
        entry = next;
        next += count;
      }
  });
  order.resize(n);
  sort_keys_.resize(n);
  tbb::parallel_for(0u, blocks, [&](uint32_t b) {
    uint32_t* slot = &histogram_[std::size_t{b} * bins];
    for (uint32_t i = b * block_size, end = std::min(n, i + block_size); i < end; ++i) {
      const uint32_t s = slot[keys[i]]++;
      sort_keys_[s] = keys[i];
      order[s] = i;
    }
  });
  keys.swap(sort_keys_);
  return true;
}

// ---- build ------------------------------------------------------------------------------------

void NeighborSearch::build_sorted(const PositionArrays& p, const Grid& grid, float radius) {
  find_cells(p.count);
  if (grid.dense) build_dense_starts(grid, p.count);
  else build_cell_lookup(grid);
  find_candidate_ranges(grid);
  size_neighbor_masks();
  compute_neighbor_masks(p, radius, grid.dimension);
  sum_neighbor_counts(p.count);
  fill_neighbor_indices(p, grid.dimension);
  // With two cells along a periodic axis, the other cell is a candidate twice (two images), so
  // its neighbors come after the ranges between: restore ascending order.
  bool two_cells = false;
  for (int a = 0; a < 3; ++a) two_cells |= grid.periodic[a] && grid.cells[a] == 2;
  if (two_cells) sort_each_list(p.count);
}

void NeighborSearch::sort_each_list(uint32_t count) {
  tbb::parallel_for(tbb::blocked_range<uint32_t>(0, count, 1024), [&](const auto& r) {
    for (uint32_t i = r.begin(); i < r.end(); ++i) std::sort(indices_.data() + offsets_[i], indices_.data() + offsets_[i + 1]);
  });
}

// Correct for any input order: sorts a private copy of the positions, builds on it and maps the
// lists back (slower than building on storage sorted by compute_sort_order's order).
void NeighborSearch::build_unsorted(const PositionArrays& p, const Grid& grid, float radius) {
  sort_by_key(keys_, input_order_, grid.key_bits());
  const bool three = grid.dimension == 3;
  sorted_x_.resize(p.count);
  sorted_y_.resize(p.count);
  sorted_z_.resize(three ? p.count : 0);
  tbb::parallel_for(tbb::blocked_range<uint32_t>(0, p.count, kParticleGrain), [&](const auto& r) {
    for (uint32_t s = r.begin(); s < r.end(); ++s) {
      const uint32_t i = input_order_[s];
      sorted_x_[s] = p.x[i];
      sorted_y_[s] = p.y[i];
      if (three) sorted_z_[s] = p.z[i];
    }
  });
  build_sorted({sorted_x_.data(), sorted_y_.data(), three ? sorted_z_.data() : nullptr, p.count}, grid,
               radius);
  remap_to_input_order(p.count);
}

// Occupied cells are the runs of equal keys.
void NeighborSearch::find_cells(uint32_t count) {
  cell_keys_.clear();
  cell_start_.clear();
  for (uint32_t i = 0; i < count; ++i)
    if (i == 0 || keys_[i] != keys_[i - 1]) {
      cell_keys_.push_back(keys_[i]);
      cell_start_.push_back(i);
    }
  cell_start_.push_back(count);
}

// A dense table from grid cell to occupied cell when the occupied extent is compact; otherwise
// find_cell_by_key is the fallback: a binary search on the sorted cell keys.
void NeighborSearch::build_cell_lookup(const Grid& grid) {
  const uint64_t limit = 8 * uint64_t{cell_keys_.size()} + 4096;
  if (grid.dense_size() > limit) {
    cell_lookup_.clear();
    return;
  }
  cell_lookup_.assign(grid.dense_size(), kNoCell);
  for (uint32_t c = 0; c < cell_keys_.size(); ++c) {
    uint32_t coords[3];
    morton_decode(cell_keys_[c], coords);
    cell_lookup_[grid.dense_index(coords)] = c;
  }
}

// The occupied cell at coords (inside the grid), or kNoCell, by binary search.
uint32_t NeighborSearch::find_cell_by_key(const uint32_t coords[3]) const {
  const uint64_t key = morton_key(coords);
  const auto it = std::lower_bound(cell_keys_.begin(), cell_keys_.end(), key);
  return it != cell_keys_.end() && *it == key ? static_cast<uint32_t>(it - cell_keys_.begin()) : kNoCell;
}

void NeighborSearch::find_candidate_ranges(const Grid& grid) {
  const auto cells = static_cast<uint32_t>(cell_keys_.size());
  images_ = grid.any_periodic();
  range_stride_ = grid.dense && !images_ ? kDenseRanges : kMaxRanges;
  cell_ranges_.resize(std::size_t{cells} * range_stride_);
  cell_range_count_.resize(cells);
  cell_candidates_.resize(cells);
  if (images_) {
    cell_images_.resize(std::size_t{cells} * range_stride_);
    for (int code = 0; code < 27; ++code)
      for (int a = 0; a < 3; ++a) image_shift_[code][a] = static_cast<float>(code / kImageStride[a] % 3 - 1) * grid.period[a];
  }
  tbb::parallel_for(tbb::blocked_range<uint32_t>(0, cells, kCellGrain), [&](const auto& r) {
    if (images_)
      for (uint32_t c = r.begin(); c < r.end(); ++c) collect_periodic_ranges(grid, c);
    else if (grid.dense)
      for (uint32_t c = r.begin(); c < r.end(); ++c) collect_dense_ranges(grid, c);
    else
      for (uint32_t c = r.begin(); c < r.end(); ++c) collect_neighbor_ranges(grid, c);
  });
}

// Dense grid: the first particle of every grid cell (empty cells included), so any run of
// consecutive cells is one particle range: dense_start_[k] = first particle with key >= k.
void NeighborSearch::build_dense_starts(const Grid& grid, uint32_t count) {
  const uint64_t cells = grid.dense_size();
  dense_start_.resize(cells + 1);
  tbb::parallel_for(tbb::blocked_range<uint32_t>(0, count, kParticleGrain), [&](const auto& r) {
    for (uint32_t i = r.begin(); i < r.end(); ++i) {
      const uint64_t from = i == 0 ? 0 : keys_[i - 1] + 1;
      for (uint64_t k = from; k <= keys_[i]; ++k) dense_start_[k] = i;
    }
  });
  for (uint64_t k = keys_[count - 1] + 1; k <= cells; ++k) dense_start_[k] = count;
}

// Dense grid: the 3^(d-1) rows of three cells around the cell, ascending (touching ones merged).
void NeighborSearch::collect_dense_ranges(const Grid& grid, uint32_t cell) {
  const auto key = static_cast<uint32_t>(cell_keys_[cell]);
  const uint32_t nx = grid.cells[0], ny = grid.cells[1], nz = grid.cells[2];
  const uint32_t x = key % nx, y = key / nx % ny, z = key / nx / ny;
  const uint32_t x0 = x > 0 ? x - 1 : x, x1 = x + 1 < nx ? x + 1 : x;
  Range* out = &cell_ranges_[std::size_t{cell} * range_stride_];
  uint32_t count = 0, candidates = 0;
  for (uint32_t zz = z > 0 ? z - 1 : z; zz <= z + 1 && zz < nz; ++zz)
    for (uint32_t yy = y > 0 ? y - 1 : y; yy <= y + 1 && yy < ny; ++yy) {
      const uint32_t row = (zz * ny + yy) * nx;
      const uint32_t begin = dense_start_[row + x0], end = dense_start_[row + x1 + 1];
      if (begin == end) continue;
      candidates += end - begin;
      if (count > 0 && out[count - 1].end == begin) out[count - 1].end = end;
      else out[count++] = {begin, end};
    }
  cell_range_count_[cell] = static_cast<uint8_t>(count);
  cell_candidates_[cell] = candidates;
}

// Periodic grids: the particle ranges of the cell's 3^d neighbor cells, each with its image —
// the period is added along an axis where the neighbor lies across the face — ordered by first
// index (ascending per image), touching ranges of the same image merged.
void NeighborSearch::collect_periodic_ranges(const Grid& grid, uint32_t cell) {
  uint32_t center[3];
  if (grid.dense) {
    const auto key = static_cast<uint32_t>(cell_keys_[cell]);
    center[0] = key % grid.cells[0];
    center[1] = key / grid.cells[0] % grid.cells[1];
    center[2] = key / grid.cells[0] / grid.cells[1];
  } else {
    morton_decode(cell_keys_[cell], center);
  }
  struct Piece {
    Range range;
    uint8_t image;
  };
  Piece pieces[kMaxRanges];
  uint32_t count = 0;
  const int reach_z = grid.dimension == 3 ? 1 : 0;
  for (int dz = -reach_z; dz <= reach_z; ++dz)
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx) {
        const int offset[3] = {dx, dy, dz};
        uint32_t coords[3];
        int image = 0;
        bool inside = true;
        for (int a = 0; a < 3; ++a) {
          int64_t c = int64_t{center[a]} + offset[a];
          int wrap = 0;
          if (c < 0 || c >= grid.cells[a]) {
            inside &= grid.periodic[a];
            wrap = c < 0 ? -1 : 1;
            c -= wrap * int64_t{grid.cells[a]};
          }
          coords[a] = static_cast<uint32_t>(c);
          image += (wrap + 1) * kImageStride[a];
        }
        if (!inside) continue;
        Range range{0, 0};
        if (grid.dense) {
          const uint64_t k = grid.dense_index(coords);
          range = {dense_start_[k], dense_start_[k + 1]};
        } else {
          const uint32_t found = cell_lookup_.empty() ? find_cell_by_key(coords) : cell_lookup_[grid.dense_index(coords)];
          if (found != kNoCell) range = {cell_start_[found], cell_start_[found + 1]};
        }
        if (range.begin != range.end) pieces[count++] = {range, static_cast<uint8_t>(image)};
      }
  std::sort(pieces, pieces + count, [](const Piece& a, const Piece& b) {
    return a.range.begin != b.range.begin ? a.range.begin < b.range.begin : a.image < b.image;
  });
  Range* out = &cell_ranges_[std::size_t{cell} * range_stride_];
  uint8_t* images = &cell_images_[std::size_t{cell} * range_stride_];
  uint32_t merged = 0, candidates = 0;
  for (uint32_t k = 0; k < count; ++k) {
    candidates += pieces[k].range.end - pieces[k].range.begin;
    if (merged > 0 && out[merged - 1].end == pieces[k].range.begin && images[merged - 1] == pieces[k].image) {
      out[merged - 1].end = pieces[k].range.end;
      continue;
    }
    out[merged] = pieces[k].range;
    images[merged++] = pieces[k].image;
  }
  cell_range_count_[cell] = static_cast<uint8_t>(merged);
  cell_candidates_[cell] = candidates;
}

// Lists: per particle, one bit per candidate of its cell.
void NeighborSearch::size_neighbor_masks() {
  const auto cells = static_cast<uint32_t>(cell_keys_.size());
  mask_offset_.resize(std::size_t{cells} + 1);
  std::size_t words = 0;
  uint32_t most_candidates = 0;
  for (uint32_t c = 0; c < cells; ++c) {
    mask_offset_[c] = words;
    words += std::size_t{cell_start_[c + 1] - cell_start_[c]} * mask_words(cell_candidates_[c]);
    most_candidates = std::max(most_candidates, cell_candidates_[c]);
  }
  mask_offset_[cells] = words;
  masks_.resize(words);
  size_scratch(most_candidates);
}

// Room for the largest cell's candidates, padded to whole mask words, plus one vector of slack
// for full-width writes, for every thread of the arena; slices are 64-byte aligned.
void NeighborSearch::size_scratch(uint32_t most_candidates) {
  scratch_stride_ = round_up(most_candidates, 64) + kSimdWidth;  // whole mask words of indices
  const auto slots = static_cast<std::size_t>(tbb::this_task_arena::max_concurrency());
  if (scratch_indices_.size() < slots * scratch_stride_ + kSimdWidth) {
    scratch_positions_.resize(3 * slots * scratch_stride_ + kSimdWidth);  // + room to align
    scratch_indices_.resize(slots * scratch_stride_ + kSimdWidth);
  }
}

// The particle ranges of the cell's 3^d neighbor cells in ascending order (cells are stored in
// key order), touching ranges merged, so candidates come out in ascending index order.
void NeighborSearch::collect_neighbor_ranges(const Grid& grid, uint32_t cell) {
  uint32_t center[3];
  morton_decode(cell_keys_[cell], center);
  const NeighborOrder order(center);
  int low[3], high[3];
  for (int a = 0; a < 3; ++a) {
    low[a] = center[a] > 0 ? -1 : 0;
    high[a] = center[a] + 1 < grid.cells[a] ? 1 : 0;
  }
  Range by_rank[64];
  uint64_t present = 0;
  const auto add_neighbors = [&](auto find) {
    for (int dz = low[2]; dz <= high[2]; ++dz)
      for (int dy = low[1]; dy <= high[1]; ++dy)
        for (int dx = low[0]; dx <= high[0]; ++dx) {
          const uint32_t neighbor = find(dx, dy, dz);
          if (neighbor == kNoCell) continue;
          const unsigned rank = order.rank(dx, dy, dz);
          by_rank[rank] = {cell_start_[neighbor], cell_start_[neighbor + 1]};
          present |= uint64_t{1} << rank;
        }
  };
  if (!cell_lookup_.empty()) {  // dense table: neighbors are fixed strides apart
    const uint32_t* at_center = &cell_lookup_[grid.dense_index(center)];
    const int64_t row = grid.cells[0], plane = int64_t{grid.cells[0]} * grid.cells[1];
    add_neighbors([&](int dx, int dy, int dz) { return at_center[dz * plane + dy * row + dx]; });
  } else {
    add_neighbors([&](int dx, int dy, int dz) {
      const uint32_t coords[3] = {center[0] + dx, center[1] + dy, center[2] + dz};
      return find_cell_by_key(coords);
    });
  }
  // Merge touching ranges with the current run kept in registers and stores only: reading back
  // the last stored range, or branching on the unpredictable "touching", costs more.
  Range* out = &cell_ranges_[std::size_t{cell} * range_stride_];
  Range run = by_rank[std::countr_zero(present)];  // the cell itself is always present
  uint32_t merged = 0, candidates = run.end - run.begin;
  for (present &= present - 1; present != 0; present &= present - 1) {
    const Range range = by_rank[std::countr_zero(present)];
    candidates += range.end - range.begin;
    const uint32_t touching = range.begin == run.end ? ~0u : 0u;
    out[merged] = run;
    merged += 1u - (touching & 1u);
    run.begin = (run.begin & touching) | (range.begin & ~touching);
    run.end = range.end;
  }
  out[merged++] = run;
  cell_range_count_[cell] = static_cast<uint8_t>(merged);
  cell_candidates_[cell] = candidates;
}

// Pass 1: per particle, one bit per candidate of its cell; the count goes to offsets_[i + 1].
void NeighborSearch::compute_neighbor_masks(const PositionArrays& p, float radius, unsigned dimension) {
  const MaskKernel kernel = select_kernels(dimension).masks;
  const float r2 = radius * radius;
  const PositionArrays positions{p.x, p.y, dimension == 3 ? p.z : nullptr, p.count};
  for_each_cell(positions, [&](const CellJob& job, const CandidateBuffers& buffers) {
    kernel(job, buffers, r2, &offsets_[std::size_t{job.first} + 1]);
  });
}

void NeighborSearch::sum_neighbor_counts(uint32_t count) {
  exclusive_scan_counts(offsets_.data(), count);
  indices_.resize(offsets_[count]);
}

// Pass 2: the candidates whose bits are set, in candidate (= ascending index) order.
void NeighborSearch::fill_neighbor_indices(const PositionArrays& p, unsigned dimension) {
  const DecodeKernel decode = select_kernels(dimension).decode;
  const PositionArrays positions{p.x, p.y, dimension == 3 ? p.z : nullptr, p.count};
  for_each_cell(positions, [&](const CellJob& job, const CandidateBuffers& buffers) {
    decode(job, buffers, &offsets_[job.first], indices_.data());
  });
}

// Runs f(job, buffers) for every occupied cell, in parallel, with the thread's buffers.
template <class F>
void NeighborSearch::for_each_cell(const PositionArrays& p, F&& f) {
  const auto cells = static_cast<uint32_t>(cell_keys_.size());
  tbb::parallel_for(tbb::blocked_range<uint32_t>(0, cells, kCellGrain), [&](const auto& r) {
    const auto slot =
        static_cast<std::size_t>(tbb::this_task_arena::current_thread_index()) * scratch_stride_;
    float* positions = align_to_vector(scratch_positions_.data()) + 3 * slot;
    const CandidateBuffers buffers{positions, positions + scratch_stride_, positions + 2 * scratch_stride_,
                                   align_to_vector(scratch_indices_.data()) + slot};
    for (uint32_t c = r.begin(); c < r.end(); ++c)
      f(CellJob{p, &cell_ranges_[std::size_t{c} * range_stride_], cell_range_count_[c], cell_candidates_[c],
                cell_start_[c], cell_start_[c + 1] - cell_start_[c], &masks_[mask_offset_[c]],
                images_ ? &cell_images_[std::size_t{c} * range_stride_] : nullptr, image_shift_},
        buffers);
  });
}

// Lists were built on the privately sorted copy: renumber them to the input order and sort
// each list, since the renumbering does not keep them ascending.
void NeighborSearch::remap_to_input_order(uint32_t count) {
  remap_offsets_.resize(std::size_t{count} + 1);
  remap_offsets_[0] = 0;
  for (uint32_t s = 0; s < count; ++s) remap_offsets_[input_order_[s] + 1] = offsets_[s + 1] - offsets_[s];
  exclusive_scan_counts(remap_offsets_.data(), count);
  remap_indices_.resize(indices_.size());
  tbb::parallel_for(tbb::blocked_range<uint32_t>(0, count, 1024), [&](const auto& r) {
    for (uint32_t s = r.begin(); s < r.end(); ++s) {
      uint32_t* const first = remap_indices_.data() + remap_offsets_[input_order_[s]];
      uint32_t* out = first;
      for (uint32_t k = offsets_[s]; k < offsets_[s + 1]; ++k) *out++ = input_order_[indices_[k]];
      std::sort(first, out);
    }
  });
  offsets_.swap(remap_offsets_);
  indices_.swap(remap_indices_);
}

}  // namespace usph::engine

// ---- cells for cell batches -------------------------------------------------------------------
//
// build_cells: the cells and candidate ranges as for the lists, then per cell the bounding box
// of its particles and, per 16 candidates of each range, a 16-bit mask of those within the
// radius of that box. pack: per cell, the masked candidates of each range compressed into
// contiguous slots, one column per source array, then padding to whole vectors.

namespace usph::engine {
namespace {

struct CellBounds {
  float lo[3], hi[3];
};

CellBounds cell_box(const PositionArrays& p, uint32_t begin, uint32_t end) {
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
CellBounds shifted(CellBounds b, const float* shift) {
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

void index_portable(const IndexRange* ranges, uint32_t range_count, const uint16_t* masks, uint32_t* index) {
  for (uint32_t r = 0; r < range_count; ++r)
    for (uint32_t t = 0, n = ranges[r].end - ranges[r].begin; t < n; t += 16)
      for (uint32_t bits = *masks++; bits != 0; bits &= bits - 1)
        *index++ = ranges[r].begin + t + static_cast<uint32_t>(std::countr_zero(bits));
}

uint32_t prune_portable(const PositionArrays& p, const IndexRange* ranges, uint32_t range_count, uint32_t first,
                        uint32_t end, float r2, uint16_t* masks, const float* box_shift) {
  const CellBounds box = shifted(cell_box(p, first, end), box_shift);
  uint32_t kept = 0;
  for (uint32_t r = 0; r < range_count; ++r) {
    const uint32_t begin = ranges[r].begin, n = ranges[r].end - begin;
    for (uint32_t t = 0; t < n; t += 16) {
      uint32_t bits = 0;
      for (uint32_t k = 0; k < 16 && t + k < n; ++k) {
        const uint32_t j = begin + t + k;
        float d2 = axis_gap(p.x[j], box.lo[0], box.hi[0]) + axis_gap(p.y[j], box.lo[1], box.hi[1]);
        if (p.z) d2 += axis_gap(p.z[j], box.lo[2], box.hi[2]);
        bits |= uint32_t{d2 < r2} << k;
      }
      *masks++ = static_cast<uint16_t>(bits);
      kept += static_cast<uint32_t>(std::popcount(bits));
    }
  }
  return kept;
}

void pack_portable(const IndexRange* ranges, uint32_t range_count, const uint16_t* masks,
                   const NeighborSearch::PackSource* sources, uint32_t source_count, uint32_t /*particles*/,
                   uint32_t* const* columns, uint32_t at) {
  for (uint32_t r = 0; r < range_count; ++r) {
    const uint32_t begin = ranges[r].begin, n = ranges[r].end - begin;
    for (uint32_t t = 0; t < n; t += 16) {
      for (uint32_t bits = *masks++; bits != 0; bits &= bits - 1) {
        const uint32_t j = begin + t + static_cast<uint32_t>(std::countr_zero(bits));
        for (uint32_t s = 0; s < source_count; ++s)
          columns[s][at] = sources[s].data ? static_cast<const uint32_t*>(sources[s].data)[j] : sources[s].value;
        ++at;
      }
    }
  }
}

#ifdef USPH_NSEARCH_X86
__attribute__((target("avx512f"))) inline __m512 gap2_avx512(__m512 x, float lo, float hi) {
  const __m512 g = _mm512_max_ps(_mm512_max_ps(_mm512_sub_ps(_mm512_set1_ps(lo), x), _mm512_sub_ps(x, _mm512_set1_ps(hi))),
                                 _mm512_setzero_ps());
  return _mm512_mul_ps(g, g);
}

// The box of the cell's particles, 16 at a time (NaN skipped, as by std::min and max).
__attribute__((target("avx512f"))) CellBounds cell_box_avx512(const PositionArrays& p, uint32_t first, uint32_t end) {
  CellBounds b;
  const float* axes[3] = {p.x, p.y, p.z};
  for (int a = 0; a < 3; ++a) {
    if (!axes[a]) {
      b.lo[a] = b.hi[a] = 0.0f;
      continue;
    }
    __m512 lo = _mm512_set1_ps(kInfinity), hi = _mm512_set1_ps(-kInfinity);
    for (uint32_t i = first; i < end; i += 16) {
      const __mmask16 lanes = first_lanes_avx512(end - i);
      const __m512 v = _mm512_maskz_loadu_ps(lanes, axes[a] + i);
      lo = _mm512_mask_min_ps(lo, lanes, v, lo);
      hi = _mm512_mask_max_ps(hi, lanes, v, hi);
    }
    b.lo[a] = _mm512_reduce_min_ps(lo);
    b.hi[a] = _mm512_reduce_max_ps(hi);
  }
  return b;
}

__attribute__((target("avx512f,popcnt"))) uint32_t prune_avx512(const PositionArrays& p, const IndexRange* ranges,
                                                                uint32_t range_count, uint32_t first, uint32_t end,
                                                                float r2, uint16_t* masks, const float* box_shift) {
  const CellBounds box = shifted(cell_box_avx512(p, first, end), box_shift);
  uint32_t kept = 0;
  const __m512 limit = _mm512_set1_ps(r2);
  for (uint32_t r = 0; r < range_count; ++r) {
    const uint32_t begin = ranges[r].begin, n = ranges[r].end - begin;
    for (uint32_t t = 0; t < n; t += 16) {
      const __mmask16 lanes = first_lanes_avx512(n - t);
      const __m512 x = _mm512_maskz_loadu_ps(lanes, p.x + begin + t);
      const __m512 y = _mm512_maskz_loadu_ps(lanes, p.y + begin + t);
      __m512 d2 = _mm512_add_ps(gap2_avx512(x, box.lo[0], box.hi[0]), gap2_avx512(y, box.lo[1], box.hi[1]));
      if (p.z) d2 = _mm512_add_ps(d2, gap2_avx512(_mm512_maskz_loadu_ps(lanes, p.z + begin + t), box.lo[2], box.hi[2]));
      const __mmask16 bits = _mm512_mask_cmp_ps_mask(lanes, d2, limit, _CMP_LT_OQ);
      *masks++ = static_cast<uint16_t>(bits);
      kept += static_cast<uint32_t>(__builtin_popcount(bits));
    }
  }
  return kept;
}

#endif

// Up to four sources in one sweep over the cell's chunks: the mask, its count and the loop
// are shared. Constant sources (no data) are filled by the caller's padding pass instead.
template <uint32_t kCount>
__attribute__((target("avx512f,popcnt"))) inline void pack_group_avx512(const IndexRange* ranges,
                                                                       uint32_t range_count, const uint16_t* masks,
                                                                       const uint32_t* const* data,
                                                                       uint32_t* const* out_columns, uint32_t particles,
                                                                       uint32_t at) {
  for (uint32_t r = 0; r < range_count; ++r) {
    const uint32_t begin = ranges[r].begin, n = ranges[r].end - begin;
    for (uint32_t t = 0; t < n; t += 16) {
      const __mmask16 bits = *masks++;
      if (bits == 0) continue;
      const uint32_t j = begin + t;
      if (j + 16 <= particles) {
        for (uint32_t s = 0; s < kCount; ++s)
          _mm512_storeu_si512(out_columns[s] + at, _mm512_maskz_compress_epi32(bits, _mm512_loadu_si512(data[s] + j)));
      } else {
        for (uint32_t s = 0; s < kCount; ++s)
          _mm512_storeu_si512(out_columns[s] + at,
                              _mm512_maskz_compress_epi32(bits, _mm512_maskz_loadu_epi32(bits, data[s] + j)));
      }
      at += static_cast<uint32_t>(__builtin_popcount(bits));
    }
  }
}

__attribute__((target("avx512f,popcnt"))) void pack_avx512(const IndexRange* ranges, uint32_t range_count,
                                                            const uint16_t* masks,
                                                            const NeighborSearch::PackSource* sources,
                                                            uint32_t source_count, uint32_t particles,
                                                            uint32_t* const* columns, uint32_t at) {
  const uint32_t* data[6];
  uint32_t* out[6];
  uint32_t count = 0;
  const auto flush = [&] {
    switch (count) {
      case 1: pack_group_avx512<1>(ranges, range_count, masks, data, out, particles, at); break;
      case 2: pack_group_avx512<2>(ranges, range_count, masks, data, out, particles, at); break;
      case 3: pack_group_avx512<3>(ranges, range_count, masks, data, out, particles, at); break;
      case 4: pack_group_avx512<4>(ranges, range_count, masks, data, out, particles, at); break;
      case 5: pack_group_avx512<5>(ranges, range_count, masks, data, out, particles, at); break;
      case 6: pack_group_avx512<6>(ranges, range_count, masks, data, out, particles, at); break;
      default: break;
    }
    count = 0;
  };
  constexpr uint32_t group = 6;
  uint32_t with_data = 0;
  for (uint32_t s = 0; s < source_count; ++s) with_data += sources[s].data != nullptr;
  const uint32_t groups = (with_data + group - 1) / group;
  const uint32_t per_group = groups ? (with_data + groups - 1) / groups : 0;  // balanced: 11 -> 6 + 5
  for (uint32_t s = 0; s < source_count; ++s) {
    if (!sources[s].data) continue;
    data[count] = static_cast<const uint32_t*>(sources[s].data);
    out[count++] = columns[s];
    if (count == per_group) flush();
  }
  flush();
}

__attribute__((target("avx512f,popcnt"))) void index_avx512(const IndexRange* ranges, uint32_t range_count,
                                                             const uint16_t* masks, uint32_t* index) {
  const __m512i lane = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
  for (uint32_t r = 0; r < range_count; ++r) {
    const uint32_t begin = ranges[r].begin, n = ranges[r].end - begin;
    for (uint32_t t = 0; t < n; t += 16) {
      const __mmask16 bits = *masks++;
      const auto count = static_cast<uint32_t>(__builtin_popcount(bits));
      const __m512i packed = _mm512_maskz_compress_epi32(bits, _mm512_add_epi32(_mm512_set1_epi32(int(begin + t)), lane));
      _mm512_mask_storeu_epi32(index, first_lanes_avx512(count), packed);
      index += count;
    }
  }
}

#ifdef USPH_NSEARCH_X86
// -- AVX2: 8 lanes; compress by a permutation per 8-bit mask (the positions of its set bits,
// 3 bits each).
constexpr auto kCompress8 = [] {
  std::array<uint32_t, 256> table{};
  for (uint32_t m = 0; m < 256; ++m) {
    uint32_t packed = 0, k = 0;
    for (uint32_t b = 0; b < 8; ++b)
      if (m >> b & 1) packed |= b << (4 * k++);
    table[m] = packed;
  }
  return table;
}();

__attribute__((target("avx2"))) inline __m256i compress_permutation(uint32_t m) {
  const __m256i shifts = _mm256_setr_epi32(0, 4, 8, 12, 16, 20, 24, 28);
  return _mm256_and_si256(_mm256_srlv_epi32(_mm256_set1_epi32(int(kCompress8[m])), shifts), _mm256_set1_epi32(7));
}

__attribute__((target("avx2"))) inline __m256i first_lanes_avx2(uint32_t n) {
  return _mm256_cmpgt_epi32(_mm256_set1_epi32(int(std::min(n, 8u))), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
}

__attribute__((target("avx2"))) inline __m256 gap2_avx2(__m256 x, float lo, float hi) {
  const __m256 g = _mm256_max_ps(_mm256_max_ps(_mm256_sub_ps(_mm256_set1_ps(lo), x), _mm256_sub_ps(x, _mm256_set1_ps(hi))),
                                 _mm256_setzero_ps());
  return _mm256_mul_ps(g, g);
}

__attribute__((target("avx2,popcnt"))) uint32_t prune_avx2(const PositionArrays& p, const IndexRange* ranges,
                                                          uint32_t range_count, uint32_t first, uint32_t end, float r2,
                                                          uint16_t* masks, const float* box_shift) {
  const CellBounds box = shifted(cell_box(p, first, end), box_shift);
  const __m256 limit = _mm256_set1_ps(r2);
  uint32_t kept = 0;
  for (uint32_t r = 0; r < range_count; ++r) {
    const uint32_t begin = ranges[r].begin, n = ranges[r].end - begin;
    for (uint32_t t = 0; t < n; t += 16) {
      uint32_t bits = 0;
      for (uint32_t half = 0; half < 16 && t + half < n; half += 8) {
        const uint32_t j = begin + t + half;
        const __m256i lanes = first_lanes_avx2(n - t - half);
        const __m256 x = _mm256_maskload_ps(p.x + j, lanes), y = _mm256_maskload_ps(p.y + j, lanes);
        __m256 d2 = _mm256_add_ps(gap2_avx2(x, box.lo[0], box.hi[0]), gap2_avx2(y, box.lo[1], box.hi[1]));
        if (p.z) d2 = _mm256_add_ps(d2, gap2_avx2(_mm256_maskload_ps(p.z + j, lanes), box.lo[2], box.hi[2]));
        const __m256 inside = _mm256_and_ps(_mm256_cmp_ps(d2, limit, _CMP_LT_OQ), _mm256_castsi256_ps(lanes));
        bits |= static_cast<uint32_t>(_mm256_movemask_ps(inside)) << half;
      }
      *masks++ = static_cast<uint16_t>(bits);
      kept += static_cast<uint32_t>(__builtin_popcount(bits));
    }
  }
  return kept;
}

__attribute__((target("avx2,popcnt"))) void index_avx2(const IndexRange* ranges, uint32_t range_count,
                                                      const uint16_t* masks, uint32_t* index) {
  const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  for (uint32_t r = 0; r < range_count; ++r) {
    const uint32_t begin = ranges[r].begin, n = ranges[r].end - begin;
    for (uint32_t t = 0; t < n; t += 16) {
      const uint32_t bits = *masks++;
      for (uint32_t half = 0; half < 16; half += 8) {
        const uint32_t m = bits >> half & 0xff;
        const auto count = static_cast<uint32_t>(__builtin_popcount(m));
        const __m256i indices = _mm256_add_epi32(_mm256_set1_epi32(int(begin + t + half)), lane);
        _mm256_maskstore_epi32(reinterpret_cast<int*>(index), first_lanes_avx2(count),
                               _mm256_permutevar8x32_epi32(indices, compress_permutation(m)));
        index += count;
      }
    }
  }
}

template <uint32_t kCount>
__attribute__((target("avx2,popcnt"))) inline void pack_group_avx2(const IndexRange* ranges, uint32_t range_count,
                                                                  const uint16_t* masks, const uint32_t* const* data,
                                                                  uint32_t* const* out_columns, uint32_t particles,
                                                                  uint32_t at) {
  for (uint32_t r = 0; r < range_count; ++r) {
    const uint32_t begin = ranges[r].begin, n = ranges[r].end - begin;
    for (uint32_t t = 0; t < n; t += 16) {
      const uint32_t bits = *masks++;
      if (bits == 0) continue;
      for (uint32_t half = 0; half < 16; half += 8) {
        const uint32_t m = bits >> half & 0xff;
        if (m == 0) continue;
        const uint32_t j = begin + t + half;
        const __m256i permutation = compress_permutation(m);
        const bool inside = j + 8 <= particles;
        const __m256i lanes = inside ? _mm256_set1_epi32(-1) : first_lanes_avx2(particles - j);
        for (uint32_t s = 0; s < kCount; ++s) {
          const __m256i v = inside ? _mm256_loadu_si256(reinterpret_cast<const __m256i*>(data[s] + j))
                                   : _mm256_maskload_epi32(reinterpret_cast<const int*>(data[s] + j), lanes);
          _mm256_storeu_si256(reinterpret_cast<__m256i*>(out_columns[s] + at), _mm256_permutevar8x32_epi32(v, permutation));
        }
        at += static_cast<uint32_t>(__builtin_popcount(m));
      }
    }
  }
}

__attribute__((target("avx2,popcnt"))) void pack_avx2(const IndexRange* ranges, uint32_t range_count,
                                                     const uint16_t* masks, const NeighborSearch::PackSource* sources,
                                                     uint32_t source_count, uint32_t particles,
                                                     uint32_t* const* columns, uint32_t at) {
  const uint32_t* data[4];
  uint32_t* out[4];
  uint32_t count = 0;
  const auto flush = [&] {
    switch (count) {
      case 1: pack_group_avx2<1>(ranges, range_count, masks, data, out, particles, at); break;
      case 2: pack_group_avx2<2>(ranges, range_count, masks, data, out, particles, at); break;
      case 3: pack_group_avx2<3>(ranges, range_count, masks, data, out, particles, at); break;
      case 4: pack_group_avx2<4>(ranges, range_count, masks, data, out, particles, at); break;
      default: break;
    }
    count = 0;
  };
  for (uint32_t s = 0; s < source_count; ++s) {
    if (!sources[s].data) continue;
    data[count] = static_cast<const uint32_t*>(sources[s].data);
    out[count++] = columns[s];
    if (count == 4) flush();
  }
  flush();
}
#endif

// The cells' kernels for the instruction set USPH_SIMD and the processor allow.
struct CellKernels {
  PruneKernel prune;
  IndexKernel index;
  PackKernel pack;
};

CellKernels select_cell_kernels() {
#ifdef USPH_NSEARCH_X86
  if (has_avx512()) return {prune_avx512, index_avx512, pack_avx512};
  if (has_avx2()) return {prune_avx2, index_avx2, pack_avx2};
#endif
  return {prune_portable, index_portable, pack_portable};
}

}  // namespace

void NeighborSearch::build_cells(const PositionArrays& p, float radius, unsigned dimension) {
  Grid grid = make_cell_grid(p, radius, dimension, domain_);
  grid.dense = sort_dense_ && radius == sort_cell_size_ && grid.can_be_dense(p.count);
  cells_valid_ = true;
  cell_positions_ = {p.x, p.y, dimension == 3 ? p.z : nullptr, p.count};
  cell_radius_ = radius;
  if (p.count == 0) {
    cell_keys_.clear();
    cell_start_.assign(1, 0);
    cell_pruned_.clear();
    candidate_slots_ = 0;
    return;
  }
  if (!compute_keys(p, grid)) {
    cells_valid_ = false;
    throw std::logic_error("neighbor search: build_cells needs storage sorted by cells of the radius");
  }
  find_cells(p.count);
  if (grid.dense) build_dense_starts(grid, p.count);
  else build_cell_lookup(grid);
  find_candidate_ranges(grid);
  compute_prune_masks(cell_positions_, radius, dimension);
  const auto threads = static_cast<std::size_t>(tbb::this_task_arena::max_concurrency());
  if (pack_buffers_.size() < threads * kPackBufferSets) pack_buffers_.resize(threads * kPackBufferSets);
  pack_level_ = static_cast<uint8_t>(
#ifdef USPH_NSEARCH_X86
      has_avx512() ? 2 : has_avx2() ? 1 :
#endif
                                     0);
}

// Periodic grids: the packed positions of a cell's candidates across a face (slots from `at`,
// range by range) moved to their image.
void NeighborSearch::shift_packed_images(uint32_t cell, const PackSource* sources, uint32_t source_count,
                                         uint32_t* const* columns, uint32_t at) const {
  const Range* ranges = &cell_ranges_[std::size_t{cell} * range_stride_];
  const uint16_t* masks = &prune_masks_[prune_offset_[cell]];
  for (uint32_t r = 0; r < cell_range_count_[cell]; ++r) {
    uint32_t packed = 0;
    for (uint32_t t = 0, n = ranges[r].end - ranges[r].begin; t < n; t += 16) packed += std::popcount(uint32_t{*masks++});
    const uint8_t image = cell_images_[std::size_t{cell} * range_stride_ + r];
    if (image != kNoImage)
      for (uint32_t s = 0; s < source_count; ++s) {
        const int axis = sources[s].position_axis;
        if (axis < 0 || !sources[s].data || image_shift_[image][axis] == 0.0f) continue;
        float* column = reinterpret_cast<float*>(columns[s]);
        for (uint32_t k = at; k < at + packed; ++k) column[k] += image_shift_[image][axis];
      }
    at += packed;
  }
}

void NeighborSearch::compute_prune_masks(const PositionArrays& p, float radius, unsigned /*dimension*/) {
  const auto cells = static_cast<uint32_t>(cell_keys_.size());
  prune_offset_.resize(std::size_t{cells} + 1);
  uint32_t words = 0;
  for (uint32_t c = 0; c < cells; ++c) {
    prune_offset_[c] = words;
    const Range* ranges = &cell_ranges_[std::size_t{c} * range_stride_];
    for (uint32_t r = 0; r < cell_range_count_[c]; ++r) words += (ranges[r].end - ranges[r].begin + 15) / 16;
  }
  prune_offset_[cells] = words;
  prune_masks_.resize(words);
  cell_pruned_.resize(cells);
  const PruneKernel prune = select_cell_kernels().prune;
  const float r2 = radius * radius;
  // On a periodic grid range by range, each against the cell's box moved by -shift of its image.
  const auto prune_cell = [&](uint32_t c) {
    const Range* ranges = &cell_ranges_[std::size_t{c} * range_stride_];
    uint16_t* masks = &prune_masks_[prune_offset_[c]];
    const uint32_t first = cell_start_[c], end = cell_start_[c + 1];
    if (!images_) return prune(p, ranges, cell_range_count_[c], first, end, r2, masks, nullptr);
    uint32_t kept = 0;
    for (uint32_t r = 0; r < cell_range_count_[c]; ++r) {
      const uint8_t image = cell_images_[std::size_t{c} * range_stride_ + r];
      kept += prune(p, ranges + r, 1, first, end, r2, masks, image == kNoImage ? nullptr : image_shift_[image]);
      masks += (ranges[r].end - ranges[r].begin + 15) / 16;
    }
    return kept;
  };
  candidate_slots_ = tbb::parallel_reduce(
      tbb::blocked_range<uint32_t>(0, cells, kCellGrain), uint64_t{0},
      [&](const tbb::blocked_range<uint32_t>& r, uint64_t slots) {
        for (uint32_t c = r.begin(); c < r.end(); ++c) {
          cell_pruned_[c] = prune_cell(c);
          slots += padded_candidate_count(c);
        }
        return slots;
      },
      std::plus<uint64_t>());
  // Every cell's candidate indices, once per build: slots padded as packing pads them.
  if (candidate_slots_ > std::numeric_limits<uint32_t>::max())
    throw std::length_error("neighbor search: more than 2^32 candidate slots");
  cell_slot_.resize(std::size_t{cells} + 1);
  uint32_t slot = 0;
  for (uint32_t c = 0; c < cells; ++c) {
    cell_slot_[c] = slot;
    slot += padded_candidate_count(c);
  }
  cell_slot_[cells] = slot;
  cell_index_.resize(std::size_t{slot} + 2 * kCandidatePadding);
  uint32_t* const indices = align_to_vector(cell_index_.data());  // slots start 64-byte aligned
  cell_index_offset_ = static_cast<uint32_t>(indices - cell_index_.data());
#ifdef USPH_NSEARCH_X86
  const IndexKernel index = select_cell_kernels().index;
#else
  const IndexKernel index = index_portable;
#endif
  tbb::parallel_for(tbb::blocked_range<uint32_t>(0, cells, kCellGrain), [&](const tbb::blocked_range<uint32_t>& r) {
    for (uint32_t c = r.begin(); c < r.end(); ++c) {
      uint32_t* out = indices + cell_slot_[c];
      index(&cell_ranges_[std::size_t{c} * range_stride_], cell_range_count_[c], &prune_masks_[prune_offset_[c]], out);
      const uint32_t real = cell_pruned_[c], padded = cell_slot_[c + 1] - cell_slot_[c];
      for (uint32_t k = real; k < padded; ++k) out[k] = out[real - 1];
    }
  });
}

NeighborSearch::PackedCells NeighborSearch::pack(uint32_t first, uint32_t last, const PackSource* sources,
                                                 uint32_t source_count, const uint8_t* active,
                                                 std::size_t active_stride, unsigned buffer_set) const {
  const auto thread = static_cast<std::size_t>(tbb::this_task_arena::current_thread_index());
  const std::size_t slot = thread * kPackBufferSets + buffer_set;
  if (buffer_set >= kPackBufferSets || pack_buffers_.size() <= slot)
    throw std::logic_error("neighbor search: pack called from a thread outside the arena of build_cells");
  PackBuffer& buffer = pack_buffers_[slot];
  buffer.slot_begin.resize(std::size_t{last - first} + 1);
  uint32_t slots = 0;
  for (uint32_t c = first; c < last; ++c) {
    buffer.slot_begin[c - first] = slots;
    if (!active || active[c * active_stride]) slots += padded_candidate_count(c);
  }
  buffer.slot_begin[last - first] = slots;
  // With cells left out, slots no longer match the build's index list: the indices are copied.
  bool contiguous = true;
  if (active)
    for (uint32_t c = first; c < last; ++c) contiguous &= active[c * active_stride] != 0;
  // Columns of slots + one vector of slack each, 64-byte aligned; the indices are the build's.
  const std::size_t stride = std::size_t{slots} + kCandidatePadding;
  const std::size_t needed = stride * (source_count + (contiguous ? 0 : 1)) + kCandidatePadding;
  if (buffer.words.size() < needed) buffer.words.resize(needed + needed / 4);
  uint32_t* base = align_to_vector(buffer.words.data());
  buffer.columns.resize(source_count);
  for (uint32_t s = 0; s < source_count; ++s) buffer.columns[s] = base + stride * s;
  const uint32_t* const built = cell_index_.data() + cell_index_offset_;
  const uint32_t* index = built + cell_slot_[first];
  if (!contiguous) {
    uint32_t* copy = base + stride * source_count;
    for (uint32_t c = first; c < last; ++c)
      std::copy(built + cell_slot_[c], built + cell_slot_[c] + (buffer.slot_begin[c - first + 1] - buffer.slot_begin[c - first]),
                copy + buffer.slot_begin[c - first]);
    index = copy;
  }
#ifdef USPH_NSEARCH_X86
  const PackKernel kernel = pack_level_ == 2 ? pack_avx512 : pack_level_ == 1 ? pack_avx2 : pack_portable;
#else
  const PackKernel kernel = pack_portable;
#endif
  const uint32_t particles = cell_positions_.count;
  for (uint32_t c = first; c < last; ++c) {
    const uint32_t at = buffer.slot_begin[c - first], end = buffer.slot_begin[c - first + 1];
    if (at == end) continue;  // left out (or no candidates)
    kernel(&cell_ranges_[std::size_t{c} * range_stride_], cell_range_count_[c], &prune_masks_[prune_offset_[c]], sources,
           source_count, particles, buffer.columns.data(), at);
    if (images_) shift_packed_images(c, sources, source_count, buffer.columns.data(), at);
    const uint32_t filled = at + cell_pruned_[c];
    for (uint32_t s = 0; s < source_count; ++s)  // constant sources: the value, then the padding
      if (!sources[s].data)
        for (uint32_t k = at; k < filled; ++k) buffer.columns[s][k] = sources[s].value;
    if (filled == end) continue;
    for (uint32_t s = 0; s < source_count; ++s) {
      uint32_t* column = buffer.columns[s];
      const uint32_t pad = sources[s].pad_with_value ? sources[s].pad : column[filled - 1];
      for (uint32_t k = filled; k < end; ++k) column[k] = pad;
    }
  }
  return {buffer.slot_begin.data(), index, buffer.columns.data(), slots};
}

// Pairs (i, j), i != j, closer than the radius, over the cells' candidates.
uint64_t NeighborSearch::count_cell_pairs(const PositionArrays& p, float radius) const {
  const auto cells = static_cast<uint32_t>(cell_keys_.size());
  const float r2 = radius * radius;
  return tbb::parallel_reduce(
      tbb::blocked_range<uint32_t>(0, cells, kCellGrain), uint64_t{0},
      [&](const tbb::blocked_range<uint32_t>& r, uint64_t pairs) {
        for (uint32_t c = r.begin(); c < r.end(); ++c) {
          const Range* ranges = &cell_ranges_[std::size_t{c} * range_stride_];
          for (uint32_t i = cell_start_[c]; i < cell_start_[c + 1]; ++i)
            for (uint32_t q = 0; q < cell_range_count_[c]; ++q) {
              const float* shift = images_ ? image_shift_[cell_images_[std::size_t{c} * range_stride_ + q]] : kNoShift;
              for (uint32_t j = ranges[q].begin; j < ranges[q].end; ++j) {
                const float dx = p.x[j] + shift[0] - p.x[i], dy = p.y[j] + shift[1] - p.y[i];
                const float dz = p.z ? p.z[j] + shift[2] - p.z[i] : 0.0f;
                pairs += (j != i && dx * dx + dy * dy + dz * dz < r2) ? 1 : 0;
              }
            }
        }
        return pairs;
      },
      std::plus<uint64_t>());
}

}  // namespace usph::engine
