#include "cell_batches.hpp"

#include <usph/standard_names.h>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <tbb/task_arena.h>

#include <algorithm>
#include <bit>

namespace usph::engine {

void plan_candidate_packing(const GraphNode& node, const std::vector<usph_field_view>& views,
                            const ParticleStore& particles, const usph_pass_context& context,
                            CandidatePacking& packing) {
  packing.sources.clear();
  packing.arrays.clear();
  packing.columns.clear();
  packing.shared.clear();
  const int position = particles.find(USPH_FIELD_POSITION);
  for (std::size_t k = 0; k < node.field_ids.size(); ++k) {
    // Fields read as previous values are gathered from the engine's copy (field_extras).
    const bool previous = node.pass->accesses[k].access == USPH_READ_PREVIOUS_WRITE;
    if (node.pass->accesses[k].access != USPH_READ_NEIGHBORS && !previous) continue;
    if (ParticleStore::words_per_particle(particles.info(node.field_ids[k])) > 1 ||
        particles.info(node.field_ids[k]).type == USPH_FIELD_LIST)
      continue;  // multi-value state is read by candidate index, never packed
    const bool is_position = node.field_ids[k] == position;
    const int components = particles.info(node.field_ids[k]).type == USPH_FIELD_VEC3 ? 3 : 1;
    for (int c = 0; c < components; ++c) {
      NeighborSearch::PackSource source;
      source.data = previous && context.field_extras ? context.field_extras[k].previous[c] : views[k].data[c];
      source.pad_with_value = is_position;
      source.pad = std::bit_cast<uint32_t>(USPH_PADDING_POSITION);
      source.position_axis = static_cast<int8_t>(is_position ? c : -1);  // periodic images shift it
      packing.sources.push_back(source);
      packing.columns.emplace_back(static_cast<uint32_t>(k), static_cast<uint32_t>(c));
    }
  }
  NeighborSearch::PackSource weight;
  weight.data = context.weight_stride ? context.weight : nullptr;
  weight.value = std::bit_cast<uint32_t>(context.weight[0]);
  weight.pad_with_value = true;
  weight.pad = 0;
  packing.sources.push_back(weight);
  for (const auto& source : packing.sources) packing.arrays.push_back(source.data);
}

namespace {

// Whether the n words from `words` on are all the same (compared by bits: -0 and 0 differ,
// which only packs one more column). Chunks OR-ed branch-free, so the common non-uniform
// column stops after its first chunk and a uniform one streams at memory speed.
bool uniform_words(const uint32_t* words, uint32_t n) {
  constexpr uint32_t kChunk = 256;
  const uint32_t first = words[0];
  for (uint32_t begin = 0; begin < n; begin += kChunk) {
    const uint32_t end = std::min(n, begin + kChunk);
    uint32_t differ = 0;
    for (uint32_t i = begin; i < end; ++i) differ |= words[i] ^ first;
    if (differ != 0) return false;
  }
  return true;
}

}  // namespace

void pack_uniform_as_constants(std::vector<NeighborSearch::PackSource>& sources, const std::vector<const void*>& arrays,
                               uint32_t particles) {
  for (std::size_t s = 0; s < sources.size(); ++s) {
    NeighborSearch::PackSource& source = sources[s];
    source.data = arrays[s];
    if (!source.data || source.position_axis >= 0 || particles == 0) continue;
    const auto* words = static_cast<const uint32_t*>(source.data);
    if (!uniform_words(words, particles)) continue;
    source.value = words[0];
    source.data = nullptr;
  }
}

void mark_active_cells(const NeighborSearch& search, const float* weight, uint32_t weight_stride, uint8_t* active,
                       std::size_t stride) {
  const uint32_t cells = search.cell_count();
  const uint32_t* start = search.cell_starts();
  if (weight_stride == 0) {
    for (uint32_t c = 0; c < cells; ++c) active[c * stride] = weight[0] > 0.0f;
    return;
  }
  tbb::parallel_for(tbb::blocked_range<uint32_t>(0, cells, 1024), [&](const tbb::blocked_range<uint32_t>& r) {
    for (uint32_t c = r.begin(); c < r.end(); ++c) {
      bool any = false;
      for (uint32_t i = start[c]; i < start[c + 1]; ++i) any |= weight[i] > 0.0f;
      active[c * stride] = any;
    }
  });
}

bool all_cells_active(const uint8_t* active, std::size_t stride, uint32_t first, uint32_t last) {
  bool all = true;
  for (uint32_t c = first; c < last; ++c) all &= active[c * stride] != 0;
  return all;
}

bool any_cell_active(const uint8_t* active, std::size_t stride, uint32_t first, uint32_t last) {
  bool any = false;
  for (uint32_t c = first; c < last; ++c) any |= active[c * stride] != 0;
  return any;
}

void split_cell_blocks(const NeighborSearch& search, const uint8_t* active, std::size_t slots, const uint8_t* in_group,
                       uint32_t block_slots, std::vector<uint32_t>& blocks) {
  const uint32_t cells = search.cell_count();
  blocks.clear();
  constexpr uint32_t kNone = ~0u;
  uint32_t open = kNone, filled = 0;
  for (uint32_t c = 0; c < cells; ++c) {
    bool any = false;
    for (std::size_t slot = 0; slot < slots; ++slot) any |= in_group[slot] && active[c * slots + slot];
    if (!any) {
      if (open != kNone) blocks.insert(blocks.end(), {open, c});
      open = kNone;
      filled = 0;
      continue;
    }
    if (open == kNone) open = c;
    filled += search.padded_candidate_count(c);
    if (filled >= block_slots) {
      filled = 0;
      blocks.insert(blocks.end(), {open, c + 1});
      open = kNone;
    }
  }
  if (open != kNone) blocks.insert(blocks.end(), {open, cells});
}

usph_batch cell_batch(const NeighborSearch& search, uint32_t first, uint32_t last, const CandidatePacking& packing,
                      const std::vector<usph_field_view>& pass_views, usph_field_view* views, const uint8_t* active,
                      std::size_t stride) {
  const uint32_t* start = search.cell_starts();
  const auto sources = static_cast<uint32_t>(packing.sources.size());
  const NeighborSearch::PackedCells packed = search.pack(first, last, packing.sources.data(), sources, active, stride);
  for (std::size_t k = 0; k < pass_views.size(); ++k) {
    views[k] = pass_views[k];
    views[k].data[0] = views[k].data[1] = views[k].data[2] = nullptr;
  }
  for (uint32_t s = 0; s + 1 < sources; ++s) views[packing.columns[s].first].data[packing.columns[s].second] = packed.columns[s];
  usph_batch batch{};
  batch.struct_size = sizeof(usph_batch);
  batch.begin = start[first];
  batch.end = start[last];
  batch.cluster_id = -1;
  batch.cell_count = last - first;
  batch.cell_begin = start + first;
  batch.candidate_begin = packed.slot_begin;
  batch.candidate_index = packed.index;
  batch.candidate_fields = views;
  batch.candidate_weight = reinterpret_cast<const float*>(packed.columns[sources - 1]);
  return batch;
}

namespace {

// Sources that pack the same values into the same slots.
bool same_source(const NeighborSearch::PackSource& a, const NeighborSearch::PackSource& b) {
  return a.data == b.data && (a.data || a.value == b.value) && a.pad_with_value == b.pad_with_value &&
         (!a.pad_with_value || a.pad == b.pad) && a.position_axis == b.position_axis;
}

}  // namespace

void SharedCandidates::plan(const PassGraph& graph, std::vector<CandidatePacking>& packing,
                            const std::vector<uint8_t>& takes) {
  const auto& groups = graph.groups();
  groups_.resize(groups.size());
  for (std::size_t g = 0; g < groups.size(); ++g) {
    std::vector<NeighborSearch::PackSource>& sources = groups_[g].sources;
    sources.clear();
    groups_[g].arrays.clear();
    groups_[g].cell_passes = 0;
    for (int node : groups[g].nodes) {
      if (!takes[node]) continue;
      ++groups_[g].cell_passes;
      CandidatePacking& p = packing[node];
      p.shared.resize(p.sources.size());
      for (std::size_t s = 0; s < p.sources.size(); ++s) {
        std::size_t u = 0;
        while (u < sources.size() && !same_source(sources[u], p.sources[s])) ++u;
        if (u == sources.size()) {
          sources.push_back(p.sources[s]);
          groups_[g].arrays.push_back(p.arrays[s]);
        }
        p.shared[s] = static_cast<uint32_t>(u);
      }
    }
  }
  const auto threads = static_cast<std::size_t>(tbb::this_task_arena::max_concurrency());
  if (blocks_.size() < threads) blocks_.resize(threads);
}

void SharedCandidates::pack_uniform_as_constants(std::size_t group, uint32_t particles) {
  engine::pack_uniform_as_constants(groups_[group].sources, groups_[group].arrays, particles);
}

void SharedCandidates::pack_block(const NeighborSearch& search, std::size_t group, const std::vector<int>& full,
                                  const std::vector<CandidatePacking>& packing, uint32_t first, uint32_t last) {
  Block& b = blocks_[static_cast<std::size_t>(tbb::this_task_arena::current_thread_index())];
  const std::vector<NeighborSearch::PackSource>& sources = groups_[group].sources;
  b.column.resize(sources.size());
  // Every cell of the block gets its candidates (all are active for these passes), in the
  // second buffer: a pass of the group packing its own with cell_batch uses the first.
  if (full.size() == groups_[group].cell_passes) {  // all of them share: every source
    const NeighborSearch::PackedCells packed =
        search.pack(first, last, sources.data(), static_cast<uint32_t>(sources.size()), nullptr, 0, 1);
    std::copy(packed.columns, packed.columns + sources.size(), b.column.begin());
    b.slot_begin = packed.slot_begin;
    b.index = packed.index;
  } else {  // the sources of those that share
    b.needed.assign(sources.size(), 0);
    for (int node : full)
      for (uint32_t u : packing[node].shared) b.needed[u] = 1;
    b.sources.clear();
    b.which.clear();
    for (std::size_t u = 0; u < sources.size(); ++u)
      if (b.needed[u]) {
        b.sources.push_back(sources[u]);
        b.which.push_back(static_cast<uint32_t>(u));
      }
    const NeighborSearch::PackedCells packed =
        search.pack(first, last, b.sources.data(), static_cast<uint32_t>(b.sources.size()), nullptr, 0, 1);
    for (std::size_t i = 0; i < b.which.size(); ++i) b.column[b.which[i]] = packed.columns[i];
    b.slot_begin = packed.slot_begin;
    b.index = packed.index;
  }
  b.first = first;
  b.last = last;
}

usph_batch SharedCandidates::batch(const NeighborSearch& search, const CandidatePacking& packing,
                                   const std::vector<usph_field_view>& pass_views, usph_field_view* views) const {
  const Block& b = blocks_[static_cast<std::size_t>(tbb::this_task_arena::current_thread_index())];
  for (std::size_t k = 0; k < pass_views.size(); ++k) {
    views[k] = pass_views[k];
    views[k].data[0] = views[k].data[1] = views[k].data[2] = nullptr;
  }
  const std::size_t sources = packing.sources.size();
  for (std::size_t s = 0; s + 1 < sources; ++s)
    views[packing.columns[s].first].data[packing.columns[s].second] = const_cast<uint32_t*>(b.column[packing.shared[s]]);
  const uint32_t* start = search.cell_starts();
  usph_batch batch{};
  batch.struct_size = sizeof(usph_batch);
  batch.begin = start[b.first];
  batch.end = start[b.last];
  batch.cluster_id = -1;
  batch.cell_count = b.last - b.first;
  batch.cell_begin = start + b.first;
  batch.candidate_begin = b.slot_begin;
  batch.candidate_index = b.index;
  batch.candidate_fields = views;
  batch.candidate_weight = reinterpret_cast<const float*>(b.column[packing.shared[sources - 1]]);
  return batch;
}

}  // namespace usph::engine
