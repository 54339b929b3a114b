// ABI 1.4: the clusters of a cluster pass with a connect field — the connected pieces of the
// particles whose flag is nonzero, two joined when within the pass's radius of each other.
//
// A lock-free union–find over the step's neighbor lists: every root is linked under the smaller
// of two roots (compare-and-swap), so each piece's root is its least index whatever the threads'
// interleaving. A piece is labelled by its least particle id, which no re-sort changes: the same
// labels for any thread count and any storage order; -1 for unflagged particles and pieces of one.
// One sweep over the pairs and five light ones over the particles; no allocation once grown.
#pragma once

#include "neighbor_search.hpp"

#include <cstdint>
#include <vector>

namespace usph::engine {

struct PieceInput {
  const uint32_t* offsets = nullptr;  // CSR neighbor lists (a superset of the pairs within radius)
  const uint32_t* indices = nullptr;
  PositionArrays positions{};
  unsigned dimension = 3;
  const PeriodicDomain* periodic = nullptr;  // distances across a periodic face by the nearest image
  float radius = 0;
  const int32_t* flag = nullptr;
  const int32_t* id = nullptr;  // the standard particle ids
};

struct PieceScratch {
  std::vector<uint32_t> parent, least_id;  // grown, never shrunk
};

// Writes each particle's piece into `label`.
void label_connected_pieces(const PieceInput& in, int32_t* label, PieceScratch& scratch);

}  // namespace usph::engine
