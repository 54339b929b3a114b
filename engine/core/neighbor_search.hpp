// Uniform-grid neighbor search: particles sorted by cell (radix sort on a Z-order cell key),
// then compact neighbor lists (CSR) of every pair closer than the search radius.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

namespace usph::engine {

namespace detail {
struct CellGrid;  // cell mapping of one call (bounds, cell size, cells per axis)
struct IndexRange {
  uint32_t begin, end;
};
}  // namespace detail

struct PositionArrays {
  const float* x;
  const float* y;
  const float* z;  // ignored in 2D
  uint32_t count;
};

class NeighborSearch {
 public:
  // Computes the order that sorts the particles by cell (cell size = radius). Particle i of the
  // sorted set is particle sort_order()[i] of the input. Call, permute the storage, then build().
  void compute_sort_order(const PositionArrays& p, float radius, unsigned dimension);
  std::span<const uint32_t> sort_order() const { return order_; }

  // Builds the neighbor lists of all particles: j is a neighbor of i (i != j) when
  // |x_i - x_j| < radius. Parallel (oneTBB). Each list is in ascending index order.
  // Fast on storage permuted by sort_order() of the same positions, sorted at any radius r: it
  // searches cells of the radius when radius = r * 2^k (k >= 0), else the smallest such cells
  // larger than the radius (more candidates). Any other order works too, by sorting a private copy
  // and sorting every list (several times slower).
  void build(const PositionArrays& p, float radius, unsigned dimension);

  // CSR: neighbors of i are indices()[offsets()[i] .. offsets()[i + 1]).
  const uint32_t* offsets() const { return offsets_.data(); }
  const uint32_t* indices() const { return indices_.data(); }
  uint64_t pair_count() const { return offsets_.empty() ? 0 : offsets_.back(); }
  double mean_neighbors() const;
  std::size_t bytes() const;

 private:
  using Grid = detail::CellGrid;
  using Range = detail::IndexRange;
  static constexpr uint32_t kMaxRanges = 27;  // 3^3 neighbor cells

  bool compute_keys(const PositionArrays& p, const Grid& grid);
  void sort_by_key(std::vector<uint64_t>& keys, std::vector<uint32_t>& order, unsigned key_bits);
  void build_sorted(const PositionArrays& p, const Grid& grid, float radius);
  void build_unsorted(const PositionArrays& p, const Grid& grid, float radius);
  void find_cells(uint32_t count);
  void build_cell_lookup(const Grid& grid);
  uint32_t find_cell_by_key(const uint32_t coords[3]) const;
  void find_candidate_ranges(const Grid& grid);
  void collect_neighbor_ranges(const Grid& grid, uint32_t cell);
  void size_scratch(uint32_t most_candidates);
  void compute_neighbor_masks(const PositionArrays& p, float radius, unsigned dimension);
  void sum_neighbor_counts(uint32_t count);
  void fill_neighbor_indices(const PositionArrays& p, unsigned dimension);
  template <class F>
  void for_each_cell(const PositionArrays& p, F&& f);
  void remap_to_input_order(uint32_t count);

  std::vector<uint32_t> order_;
  float sort_cell_size_ = 0.0f;  // radius of the last compute_sort_order
  std::vector<uint64_t> keys_;   // Morton cell key per particle
  std::vector<uint32_t> offsets_;
  std::vector<uint32_t> indices_;
  // Radix sort buffers.
  std::vector<uint64_t> sort_keys_;
  std::vector<uint32_t> sort_values_;
  std::vector<uint32_t> histogram_;
  // Grid of the last build: sorted cell keys and the start of each occupied cell.
  std::vector<uint64_t> cell_keys_;
  std::vector<uint32_t> cell_start_;
  std::vector<uint32_t> cell_lookup_;  // dense grid -> occupied cell (compact domains)
  std::vector<Range> cell_ranges_;     // kMaxRanges per cell: neighbor particle ranges, ascending
  std::vector<uint8_t> cell_range_count_;
  std::vector<uint32_t> cell_candidates_;  // candidates per cell
  std::vector<std::size_t> mask_offset_;   // per cell: first mask word of its particles
  std::vector<uint64_t> masks_;            // per particle: one bit per candidate of its cell
  // Input not sorted by cell: the private order and the positions gathered in it.
  std::vector<uint32_t> input_order_;
  std::vector<float> sorted_x_, sorted_y_, sorted_z_;
  std::vector<uint32_t> remap_offsets_, remap_indices_;
  // Per-thread candidates of one cell (positions padded for SIMD, indices), one slice per
  // arena thread: sized by the largest cell, so the same set of cells never allocates again.
  std::vector<float> scratch_positions_;
  std::vector<uint32_t> scratch_indices_;
  uint32_t scratch_stride_ = 0;
};

}  // namespace usph::engine
