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
// AVX2 and portable C++ (neighbor_kernels_*.cpp; chosen at run time, capped by USPH_SIMD).
// Periodic axes: cells tile the period, a cell's neighbor ranges wrap around it, each tagged
// with its image (the shift by the period that brings it next to the cell); the lists' gathered
// positions, the prune boxes and the packed position columns take that shift, so every
// distance is the minimum image's. Grids without a periodic axis skip all of it per cell.

#include "neighbor_kernels.hpp"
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

namespace usph::engine {

namespace {

using namespace nsearch;

constexpr uint32_t kNoCell = std::numeric_limits<uint32_t>::max();
constexpr std::size_t kParticleGrain = 4096;
constexpr std::size_t kCellGrain = 16;
constexpr int kImageStride[3] = {1, 3, 9};
constexpr float kNoShift[3] = {0.0f, 0.0f, 0.0f};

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

ListKernels select_kernels(unsigned dimension);

Bounds compute_bounds(const PositionArrays& p, unsigned dimension) {
  const ExtentKernel extent = select_kernels(dimension).extent;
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

namespace {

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

// The first 64-byte aligned element: vector loads that straddle cache lines cost two.
template <class T>
T* align_to_vector(T* p) {
  constexpr std::uintptr_t kAlign = kSimdWidth * 4;
  return reinterpret_cast<T*>((reinterpret_cast<std::uintptr_t>(p) + kAlign - 1) & ~(kAlign - 1));
}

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
ListKernels select_kernels(unsigned dimension) {
#ifdef USPH_NSEARCH_X86
  if (has_avx512()) return avx512_list_kernels(dimension, has_vbmi2());
  if (has_avx2()) return avx2_list_kernels(dimension);
#endif
  return portable_list_kernels(dimension);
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

using namespace nsearch;

// The cells' kernels for the instruction set USPH_SIMD and the processor allow.
CellKernels select_cell_kernels() {
#ifdef USPH_NSEARCH_X86
  if (has_avx512()) return avx512_cell_kernels();
  if (has_avx2()) return avx2_cell_kernels();
#endif
  return portable_cell_kernels();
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
  const IndexKernel index = select_cell_kernels().index;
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
  const PackKernel kernel = pack_level_ == 2   ? avx512_cell_kernels().pack
                            : pack_level_ == 1 ? avx2_cell_kernels().pack
                                               : portable_cell_kernels().pack;
#else
  const PackKernel kernel = portable_cell_kernels().pack;
#endif
  const uint32_t particles = cell_positions_.count;
  for (uint32_t s = 0; s < source_count; ++s)  // constant sources: the value in every slot, padding below
    if (!sources[s].data) std::fill_n(buffer.columns[s], slots, sources[s].value);
  for (uint32_t c = first; c < last; ++c) {
    const uint32_t at = buffer.slot_begin[c - first], end = buffer.slot_begin[c - first + 1];
    if (at == end) continue;  // left out (or no candidates)
    kernel(&cell_ranges_[std::size_t{c} * range_stride_], cell_range_count_[c], &prune_masks_[prune_offset_[c]], sources,
           source_count, particles, buffer.columns.data(), at);
    if (images_) shift_packed_images(c, sources, source_count, buffer.columns.data(), at);
    const uint32_t filled = at + cell_pruned_[c];
    if (filled == end) continue;
    for (uint32_t s = 0; s < source_count; ++s) {
      if (!sources[s].data && !sources[s].pad_with_value) continue;  // padded with the value already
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
