// Uniform-grid neighbor search: particles sorted by cell (dense row-major or Z-order cell keys),
// then compact neighbor lists (CSR) of every pair closer than the search radius, or cells with
// their candidates packed for cell batches (see build_cells).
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

// Axes along which space repeats: along axis a with periodic[a], x and x + (max[a] - min[a])
// are the same place. Positions must lie in [min[a], max[a]) along those axes (the simulation
// wraps them after every step). Cells span the period exactly (floor(period / radius) of
// them, at least 2), and candidates across a periodic face are *images*: their positions are
// shifted by the period wherever the search hands positions out (cell batches' packed
// positions; the lists hold indices only, see build()).
struct PeriodicDomain {
  bool periodic[3] = {false, false, false};
  float min[3] = {0, 0, 0};
  float max[3] = {0, 0, 0};
  bool any() const { return periodic[0] || periodic[1] || periodic[2]; }
};

class NeighborSearch {
 public:
  // Applies from the next compute_sort_order(); the default is no periodic axis.
  void set_periodic(const PeriodicDomain& domain) { domain_ = domain; }
  const PeriodicDomain& periodic() const { return domain_; }

  // Computes the order that sorts the particles by cell (cell size = radius). Particle i of the
  // sorted set is particle sort_order()[i] of the input. Call, permute the storage, then build().
  void compute_sort_order(const PositionArrays& p, float radius, unsigned dimension);
  std::span<const uint32_t> sort_order() const { return order_; }

  // Builds the neighbor lists of all particles: j is a neighbor of i (i != j) when
  // |x_i - x_j| < radius. Parallel (oneTBB). Each list is in ascending index order.
  // Periodic axes: the distance is to the nearest image of j (the period is at least twice the
  // radius, so at most one image is that close); x[j] itself is not shifted, so a pass that
  // takes lists gets the right neighbors but must not compute x_i - x_j from them.
  // Fast on storage permuted by sort_order() of the same positions at this radius; with Morton
  // keys (sparse domains) also at any sort radius r: it searches cells of the radius when
  // radius = r * 2^k (k >= 0), else the smallest such cells larger than the radius (more
  // candidates). Any other order works too, by sorting a private copy and sorting every list
  // (several times slower).
  void build(const PositionArrays& p, float radius, unsigned dimension);

  // CSR: neighbors of i are indices()[offsets()[i] .. offsets()[i + 1]).
  const uint32_t* offsets() const { return offsets_.data(); }
  const uint32_t* indices() const { return indices_.data(); }
  uint64_t pair_count() const { return offsets_.empty() ? 0 : offsets_.back(); }
  // Mean count of neighbors within the radius per particle: of the lists when build() made
  // them, else counted on the cells of build_cells() with the positions as they are now.
  double mean_neighbors() const;
  std::size_t bytes() const;

  // Cells for cell batches, without neighbor lists. The storage must be sorted by
  // compute_sort_order() at this radius (std::logic_error otherwise). Cell c holds particles
  // [cell_starts()[c], cell_starts()[c + 1]); its candidates are the particles of its 3^d
  // neighbor cells that lie within the radius of the bounding box of the cell's particles
  // (a superset of every member's neighbors, the members themselves included), ascending
  // (across a periodic face: ascending per image; with two cells along a periodic axis the
  // other cell's particles come twice, as two images).
  void build_cells(const PositionArrays& p, float radius, unsigned dimension);
  bool has_cells() const { return cells_valid_; }
  uint32_t cell_count() const { return cells_valid_ ? static_cast<uint32_t>(cell_keys_.size()) : 0; }
  const uint32_t* cell_starts() const { return cell_start_.data(); }
  uint32_t candidate_count(uint32_t cell) const { return cell_pruned_[cell]; }
  // Slots of a cell's packed candidates: the count rounded up to kCandidatePadding.
  static constexpr uint32_t kCandidatePadding = 16;
  uint32_t padded_candidate_count(uint32_t cell) const {
    return (cell_pruned_[cell] + kCandidatePadding - 1) / kCandidatePadding * kCandidatePadding;
  }
  uint64_t candidate_slot_count() const { return candidate_slots_; }  // all cells, padded

  // One array of 32-bit values (float or int32) to pack per candidate.
  struct PackSource {
    const void* data = nullptr;  // indexed by particle; nullptr: `value` for every candidate
    uint32_t value = 0;          // bits of that value
    bool pad_with_value = false; // padding slots get `pad` rather than the last candidate's value
    uint32_t pad = 0;
    int8_t position_axis = -1;   // 0, 1, 2: the position's component, shifted for periodic images
  };
  // The candidates of cells [first, last), packed in the calling thread's buffers (valid until
  // that thread packs again): cell first + c has slots [slot_begin[c], slot_begin[c + 1]),
  // each a multiple of kCandidatePadding, 64-byte aligned; index[k] is the particle of slot k,
  // columns[s][k] the value of source s. Padding repeats the last candidate (index and values)
  // unless the source says otherwise. With `active`, cells c with active[c * active_stride]
  // == 0 get no slots. Each thread has kPackBufferSets buffers (`buffer` picks one), so
  // columns packed in one stay valid while another is packed. Safe to call from several
  // threads at once.
  struct PackedCells {
    const uint32_t* slot_begin;
    const uint32_t* index;
    uint32_t* const* columns;
    uint32_t slots;
  };
  static constexpr unsigned kPackBufferSets = 2;
  PackedCells pack(uint32_t first, uint32_t last, const PackSource* sources, uint32_t source_count,
                   const uint8_t* active = nullptr, std::size_t active_stride = 0, unsigned buffer = 0) const;

 private:
  using Grid = detail::CellGrid;
  using Range = detail::IndexRange;
  static constexpr uint32_t kMaxRanges = 27;   // 3^3 neighbor cells
  static constexpr uint32_t kDenseRanges = 9;  // dense grid: 3^2 rows of three cells

  bool compute_keys(const PositionArrays& p, const Grid& grid);
  void sort_by_key(std::vector<uint64_t>& keys, std::vector<uint32_t>& order, unsigned key_bits);
  bool counting_sort(std::vector<uint64_t>& keys, std::vector<uint32_t>& order, uint64_t bins);
  void build_sorted(const PositionArrays& p, const Grid& grid, float radius);
  void build_unsorted(const PositionArrays& p, const Grid& grid, float radius);
  void find_cells(uint32_t count);
  void build_cell_lookup(const Grid& grid);
  void build_dense_starts(const Grid& grid, uint32_t count);
  void collect_dense_ranges(const Grid& grid, uint32_t cell);
  void collect_periodic_ranges(const Grid& grid, uint32_t cell);
  void shift_packed_images(uint32_t cell, const PackSource* sources, uint32_t source_count, uint32_t* const* columns,
                           uint32_t at) const;
  void sort_each_list(uint32_t count);
  uint32_t find_cell_by_key(const uint32_t coords[3]) const;
  void find_candidate_ranges(const Grid& grid);
  void size_neighbor_masks();
  void compute_prune_masks(const PositionArrays& p, float radius, unsigned dimension);
  uint64_t count_cell_pairs(const PositionArrays& p, float radius) const;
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
  bool sort_dense_ = false;      // ... and whether it sorted by dense (row-major) cell keys
  std::vector<uint64_t> keys_;   // Morton cell key per particle
  std::vector<uint32_t> offsets_;
  std::vector<uint32_t> indices_;
  // Radix sort buffers.
  std::vector<uint64_t> sort_keys_;
  std::vector<uint32_t> sort_values_;
  std::vector<uint32_t> histogram_;
  std::vector<uint32_t> chunk_totals_;  // counting sort: parallel scan of the histogram
  // Grid of the last build: sorted cell keys and the start of each occupied cell.
  std::vector<uint64_t> cell_keys_;
  std::vector<uint32_t> cell_start_;
  std::vector<uint32_t> cell_lookup_;  // dense grid -> occupied cell (compact domains)
  std::vector<uint32_t> dense_start_;  // dense keys: first particle of each grid cell
  std::vector<Range> cell_ranges_;     // range_stride_ per cell: neighbor particle ranges, ascending
  uint32_t range_stride_ = kMaxRanges;
  std::vector<uint8_t> cell_range_count_;
  // Periodic grids: per range (range_stride_ per cell) its image, (ix + 1) + 3 (iy + 1) +
  // 9 (iz + 1) with i in {-1, 0, 1} periods along each axis, and that image's shift.
  PeriodicDomain domain_;
  bool images_ = false;  // the last build's grid has a periodic axis
  std::vector<uint8_t> cell_images_;
  float image_shift_[27][3] = {};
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
  // Validity: lists of the last build(), cells of the last build_cells() (both end at a sort).
  bool lists_valid_ = false;
  bool cells_valid_ = false;
  // Cells for cell batches: per cell, one 16-bit mask per 16 candidates of each range (bit set:
  // within the radius of the cell's box), where its masks start, and how many bits are set.
  std::vector<uint16_t> prune_masks_;
  std::vector<uint32_t> prune_offset_;
  std::vector<uint32_t> cell_pruned_;
  std::vector<uint32_t> cell_slot_;   // first candidate slot of each cell (padded counts)
  std::vector<uint32_t> cell_index_;  // particle index of every cell's candidate slots
  uint32_t cell_index_offset_ = 0;    // of slot 0 in cell_index_ (64-byte aligned)
  uint64_t candidate_slots_ = 0;
  PositionArrays cell_positions_{};  // of the last build_cells, for mean_neighbors()
  float cell_radius_ = 0.0f;
  // Per-thread pack buffers (kPackBufferSets per arena slot), grown on demand.
  struct PackBuffer {
    std::vector<uint32_t> words;
    std::vector<uint32_t> slot_begin;
    std::vector<uint32_t*> columns;
  };
  mutable std::vector<PackBuffer> pack_buffers_;
  uint8_t pack_level_ = 0;  // packing kernel: portable, AVX2, AVX-512 (chosen by build_cells)
};

}  // namespace usph::engine
