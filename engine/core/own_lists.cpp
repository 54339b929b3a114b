// Own neighbor lists (own_lists.hpp): a dense grid over the candidates only (cells of at least
// the radius), sorted by cell, and each asking particle's 3^d cells as a few ranges of them.
#include "own_lists.hpp"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <limits>

namespace usph::engine {

namespace {

constexpr uint32_t kListBlock = 1024;

float coordinate(const PositionArrays& p, int axis, uint32_t i) { return axis == 0 ? p.x[i] : axis == 1 ? p.y[i] : p.z[i]; }

}  // namespace

void OwnNeighborLists::collect_candidates(const int32_t* set, const int32_t* wants, uint32_t count) {
  int32_t most = -1;
  for (uint32_t i = 0; i < count; ++i) most = std::max(most, set[i]);
  wanted_set_.assign(static_cast<std::size_t>(most) + 2, 0);
  for (uint32_t i = 0; i < count; ++i)
    if (wants[i] != kNoList && wants[i] <= most) wanted_set_[wants[i] + 1] = 1;
  any_set_ = wanted_set_[0] != 0;
  candidates_.clear();
  for (uint32_t j = 0; j < count; ++j)
    if (any_set_ || (set[j] >= 0 && wanted_set_[set[j] + 1])) candidates_.push_back(j);
}

// Cells of at least the radius; along periodic axes a whole number of them spans the period.
// A sparse candidate set in a wide box gets coarser cells, so the grid stays within a bound.
void OwnNeighborLists::build_grid(const PositionArrays& p, float radius, unsigned dimension, const PeriodicDomain& domain) {
  float lo[3] = {0, 0, 0}, hi[3] = {0, 0, 0};
  for (unsigned a = 0; a < dimension; ++a) {
    lo[a] = std::numeric_limits<float>::max(), hi[a] = std::numeric_limits<float>::lowest();
    for (const uint32_t j : candidates_) lo[a] = std::min(lo[a], coordinate(p, a, j)), hi[a] = std::max(hi[a], coordinate(p, a, j));
  }
  const double most_cells = std::max<double>(1 << 20, 32.0 * static_cast<double>(candidates_.size()));
  for (float scale = 1;; scale *= 2) {
    double total = 1;
    for (unsigned a = 0; a < 3; ++a) {
      periodic_[a] = a < dimension && domain.periodic[a];
      if (a >= dimension) {
        cells_[a] = 1, cell_size_[a] = 1, origin_[a] = 0;
      } else if (periodic_[a]) {
        period_[a] = domain.max[a] - domain.min[a];
        cells_[a] = std::max<int64_t>(1, static_cast<int64_t>(std::floor(period_[a] / (radius * scale))));
        cell_size_[a] = period_[a] / static_cast<float>(cells_[a]);
        origin_[a] = domain.min[a];
      } else {
        cell_size_[a] = radius * scale;
        origin_[a] = lo[a];
        cells_[a] = static_cast<int64_t>(std::floor((hi[a] - lo[a]) / cell_size_[a])) + 1;
      }
      total *= static_cast<double>(cells_[a]);
    }
    if (total <= most_cells) break;
  }
  const std::size_t cell_count = static_cast<std::size_t>(cells_[0] * cells_[1] * cells_[2]);
  cell_start_.assign(cell_count + 1, 0);
  cell_of_candidate_.resize(candidates_.size());
  for (std::size_t k = 0; k < candidates_.size(); ++k) {
    int64_t c[3];
    cell_of(p, candidates_[k], c);
    cell_of_candidate_[k] = static_cast<uint32_t>((c[2] * cells_[1] + c[1]) * cells_[0] + c[0]);
    ++cell_start_[cell_of_candidate_[k] + 1];
  }
  for (std::size_t c = 0; c < cell_count; ++c) cell_start_[c + 1] += cell_start_[c];
  // Counting sort, stable: within a cell in ascending index.
  sorted_.resize(candidates_.size());
  cursor_.assign(cell_start_.begin(), cell_start_.end() - 1);
  for (std::size_t k = 0; k < candidates_.size(); ++k) sorted_[cursor_[cell_of_candidate_[k]]++] = candidates_[k];
  candidates_.swap(sorted_);
  for (int a = 0; a < 3; ++a) {
    candidate_position_[a].resize(candidates_.size());
    for (std::size_t k = 0; k < candidates_.size(); ++k)
      candidate_position_[a][k] = static_cast<unsigned>(a) < dimension ? coordinate(p, a, candidates_[k]) : 0.0f;
  }
  candidate_set_.resize(candidates_.size());
  for (std::size_t k = 0; k < candidates_.size(); ++k) candidate_set_[k] = set_[candidates_[k]];
}

// The grid cell of particle i, clamped to the grid; false when it lies more than a cell outside
// (no candidate can be within the radius).
bool OwnNeighborLists::cell_of(const PositionArrays& p, uint32_t i, int64_t cell[3]) const {
  for (int a = 0; a < 3; ++a) {
    cell[a] = 0;
    if (static_cast<unsigned>(a) >= dimension_) continue;
    const float x = coordinate(p, a, i);
    const int64_t c = static_cast<int64_t>(std::floor((x - origin_[a]) / cell_size_[a]));
    if (!periodic_[a] && (c < -1 || c > cells_[a])) return false;
    cell[a] = std::clamp<int64_t>(c, 0, cells_[a] - 1);
  }
  return true;
}

// Candidate ranges: per row of cells along y and z, the cells along x as one range of the
// sorted candidates (along a periodic x, each wrapped cell its own), so the loop runs over a few
// contiguous ranges rather than 3^d cells of a couple of candidates each.
template <class Visit>
void OwnNeighborLists::for_each_candidate(const PositionArrays& p, uint32_t i, Visit&& visit) const {
  int64_t home[3];
  if (!cell_of(p, i, home)) return;
  int64_t first[3], last[3];
  for (int a = 0; a < 3; ++a) {
    if (static_cast<unsigned>(a) >= dimension_) {
      first[a] = last[a] = 0;
    } else if (periodic_[a]) {  // the distinct cells among home - 1, home, home + 1
      first[a] = cells_[a] >= 3 ? home[a] - 1 : 0;
      last[a] = cells_[a] >= 3 ? home[a] + 1 : cells_[a] - 1;
    } else {  // the unclamped cell: one just outside the grid still reaches its edge cells
      const int64_t c = static_cast<int64_t>(std::floor((coordinate(p, a, i) - origin_[a]) / cell_size_[a]));
      first[a] = std::max<int64_t>(c - 1, 0);
      last[a] = std::min<int64_t>(c + 1, cells_[a] - 1);
    }
  }
  int64_t x_from[3], x_to[3];
  int x_ranges = 0;
  if (periodic_[0]) {
    for (int64_t cx = first[0]; cx <= last[0]; ++cx, ++x_ranges)
      x_from[x_ranges] = x_to[x_ranges] = (cx + cells_[0]) % cells_[0];
  } else {
    x_from[0] = first[0], x_to[0] = last[0], x_ranges = 1;
  }
  const float xi[3] = {p.x[i], p.y[i], dimension_ == 3 ? p.z[i] : 0.0f};
  const float r2 = radius_ * radius_;
  const int32_t want = wants_[i];
  for (int64_t cz = first[2]; cz <= last[2]; ++cz)
    for (int64_t cy = first[1]; cy <= last[1]; ++cy) {
      const int64_t wz = periodic_[2] ? (cz + cells_[2]) % cells_[2] : cz;
      const int64_t wy = periodic_[1] ? (cy + cells_[1]) % cells_[1] : cy;
      const int64_t row = (wz * cells_[1] + wy) * cells_[0];
      for (int x = 0; x < x_ranges; ++x)
        for (uint32_t k = cell_start_[row + x_from[x]]; k < cell_start_[row + x_to[x] + 1]; ++k) {
          float r = 0;
          for (unsigned a = 0; a < dimension_; ++a) {
            float d = candidate_position_[a][k] - xi[a];
            if (periodic_[a]) d -= period_[a] * std::nearbyint(d / period_[a]);
            r += d * d;
          }
          const uint32_t j = candidates_[k];
          if (r < r2 && j != i && (want == kEverySet || candidate_set_[k] == want)) visit(j);
        }
    }
}

// One pass over the asking particles, block by block into the block's own buffer (kept across
// steps), then the counts summed and the buffers copied into place.
void OwnNeighborLists::build(const PositionArrays& p, const int32_t* set, const int32_t* wants, float radius,
                             unsigned dimension, const PeriodicDomain& domain) {
  set_ = set, wants_ = wants, radius_ = radius, dimension_ = dimension;
  collect_candidates(set, wants, p.count);
  build_grid(p, radius, dimension, domain);
  offsets_.resize(static_cast<std::size_t>(p.count) + 1);
  offsets_[0] = 0;
  const uint32_t blocks = (p.count + kListBlock - 1) / kListBlock;
  if (block_lists_.size() < blocks) block_lists_.resize(blocks);
  tbb::parallel_for(tbb::blocked_range<uint32_t>(0, blocks, 1), [&](const tbb::blocked_range<uint32_t>& r) {
    for (uint32_t b = r.begin(); b < r.end(); ++b) {
      std::vector<uint32_t>& out = block_lists_[b];
      out.clear();
      for (uint32_t i = b * kListBlock; i < std::min(p.count, (b + 1) * kListBlock); ++i) {
        const std::size_t before = out.size();
        if (wants_[i] != kNoList && !candidates_.empty()) for_each_candidate(p, i, [&](uint32_t j) { out.push_back(j); });
        offsets_[i + 1] = static_cast<uint32_t>(out.size() - before);
      }
    }
  });
  for (uint32_t i = 0; i < p.count; ++i) offsets_[i + 1] += offsets_[i];
  indices_.resize(offsets_[p.count]);
  tbb::parallel_for(tbb::blocked_range<uint32_t>(0, blocks, 1), [&](const tbb::blocked_range<uint32_t>& r) {
    for (uint32_t b = r.begin(); b < r.end(); ++b)
      std::copy(block_lists_[b].begin(), block_lists_[b].end(), indices_.begin() + offsets_[b * kListBlock]);
  });
}

}  // namespace usph::engine
