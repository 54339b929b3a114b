// Cell batches as the engine hands them to a NEIGHBOR pass declared USPH_PASS_CELL_BATCHES: the
// arrays its candidates are packed from, the cells its behavior has weight on, blocks of whole
// cells, and the usph_batch of one block. Simulation::run_group and the conformance kit both
// build them here, so the kit checks plugins on exactly what a step gives them.
#pragma once

#include "neighbor_search.hpp"
#include "particles.hpp"
#include "pass_graph.hpp"

#include <usph/abi.h>

#include <cstdint>
#include <utility>
#include <vector>

namespace usph::engine {

// Blocks of whole cells with at least this many candidate slots, so a pass's packed candidates
// (about 90 KB for the fluid's force pass) stay in the core's L2 cache while calls stay few
// (measured against 32 to 256 particles per block: README).
constexpr uint32_t kCellBlockSlots = 2048;

// What one pass's candidates are packed from: each component of the fields it reads from
// neighbors (padding far away for the position), then its type's weight (0 on padding); and
// the pass's field view and component each source but the last fills.
// SharedCandidates::plan sets `shared`: each source's place among its group's. `arrays` keeps
// each source's particle array while pack_uniform_as_constants may pack a source as a constant.
struct CandidatePacking {
  std::vector<NeighborSearch::PackSource> sources;
  std::vector<const void*> arrays;
  std::vector<std::pair<uint32_t, uint32_t>> columns;
  std::vector<uint32_t> shared;
};

// Fills `packing` for `node`, whose field views (`views`, data set) and context (weights set)
// are the ones its calls get.
void plan_candidate_packing(const GraphNode& node, const std::vector<usph_field_view>& views,
                            const ParticleStore& particles, const usph_pass_context& context,
                            CandidatePacking& packing);

// Sources whose particle array holds one value for all `particles` (the volume and mass of a
// set spawned on one lattice) are packed as that constant: filling slots costs less than
// compressing them from memory; the others from their arrays again. Called for the group about
// to run, since a later group may write a field uniform now. Positions are always packed.
void pack_uniform_as_constants(std::vector<NeighborSearch::PackSource>& sources, const std::vector<const void*>& arrays,
                               uint32_t particles);

// active[c * stride] = whether `weight` (one value when weight_stride is 0) is > 0 on some
// particle of cell c, for every cell of the search's last build_cells.
void mark_active_cells(const NeighborSearch& search, const float* weight, uint32_t weight_stride, uint8_t* active,
                       std::size_t stride);

// Whether some cell of [first, last) is active (active[c * stride]).
bool any_cell_active(const uint8_t* active, std::size_t stride, uint32_t first, uint32_t last);

// Consecutive runs of cells on which some behavior slot with in_group[slot] is active
// (active[c * slots + slot]), cut after at least `block_slots` candidate slots: block b is
// cells [blocks[2 b], blocks[2 b + 1]).
void split_cell_blocks(const NeighborSearch& search, const uint8_t* active, std::size_t slots, const uint8_t* in_group,
                       uint32_t block_slots, std::vector<uint32_t>& blocks);

// The batch of cells [first, last) for a pass packed by `packing`, with its candidates packed
// in the calling thread's buffers (valid until it packs again; cells c with active[c * stride]
// == 0 get none). `views` (one per field of the pass) receives the packed candidate views the
// batch points to.
usph_batch cell_batch(const NeighborSearch& search, uint32_t first, uint32_t last, const CandidatePacking& packing,
                      const std::vector<usph_field_view>& pass_views, usph_field_view* views, const uint8_t* active,
                      std::size_t stride);

// Whether every cell of [first, last) is active (active[c * stride]).
bool all_cells_active(const uint8_t* active, std::size_t stride, uint32_t first, uint32_t last);

// One packing of a block's candidates for the cell-batch passes of a fused group whose behavior
// has weight on every cell of the block: each source (a field component read from neighbors, a
// behavior's weight) once, however many of them read it, so each pass sees the batch cell_batch
// would give it alone. A pass with weight on part of the block only packs its own with
// cell_batch (its other cells come without candidates). Sources are not kept from one group to
// the next: at 97k particles a step's candidates are tens of MB, and reading them back costs
// more than packing them again from the particle arrays in cache (README, Performance).
class SharedCandidates {
 public:
  // For the step: each group's sources from its nodes' `packing` (taking cells: takes[node]),
  // and each node's place among them (CandidatePacking::shared).
  void plan(const PassGraph& graph, std::vector<CandidatePacking>& packing, const std::vector<uint8_t>& takes);
  // Packs block [first, last) of group `group` for its nodes `full` (each takes cells and has
  // weight on every cell of the block), in the calling thread's second pack buffer.
  void pack_block(const NeighborSearch& search, std::size_t group, const std::vector<int>& full,
                  const std::vector<CandidatePacking>& packing, uint32_t first, uint32_t last);
  // The batch of that block for one of those nodes, as cell_batch would make it (`views` as
  // there). Valid until the thread packs its next block.
  usph_batch batch(const NeighborSearch& search, const CandidatePacking& packing,
                   const std::vector<usph_field_view>& pass_views, usph_field_view* views) const;
  // Sources of the group, each once (what a block of it packs when all its passes share).
  std::size_t source_count(std::size_t group) const { return groups_[group].sources.size(); }
  // pack_uniform_as_constants on the group's sources.
  void pack_uniform_as_constants(std::size_t group, uint32_t particles);

 private:
  struct Block {  // what the thread packed last
    std::vector<NeighborSearch::PackSource> sources;
    std::vector<uint32_t> which;          // the group source of each packed one
    std::vector<uint8_t> needed;          // per group source
    std::vector<const uint32_t*> column;  // per group source: slot 0 of the block
    const uint32_t* slot_begin = nullptr;
    const uint32_t* index = nullptr;
    uint32_t first = 0, last = 0;
  };
  struct Group {
    std::vector<NeighborSearch::PackSource> sources;  // each once
    std::vector<const void*> arrays;                  // their particle arrays
    std::size_t cell_passes = 0;                      // its nodes that take cells
  };
  std::vector<Group> groups_;
  std::vector<Block> blocks_;  // per arena thread
};

}  // namespace usph::engine
