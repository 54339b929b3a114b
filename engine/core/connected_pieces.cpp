#include "connected_pieces.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <atomic>
#include <cmath>
#include <cstdint>
#include <utility>

namespace usph::engine {

namespace {

uint32_t find_root(std::vector<uint32_t>& parent, uint32_t i) {
  for (;;) {
    const uint32_t up = std::atomic_ref<uint32_t>(parent[i]).load(std::memory_order_relaxed);
    if (up == i) return i;
    i = up;
  }
}

// Links the two pieces: the larger root under the smaller. A root only ever gains a parent
// smaller than itself, so a lost race retries on the new roots and the end is the same.
void unite(std::vector<uint32_t>& parent, uint32_t a, uint32_t b) {
  for (;;) {
    a = find_root(parent, a), b = find_root(parent, b);
    if (a == b) return;
    if (a < b) std::swap(a, b);
    uint32_t expected = a;
    if (std::atomic_ref<uint32_t>(parent[a]).compare_exchange_weak(expected, b, std::memory_order_relaxed)) return;
  }
}

float separation_squared(const PieceInput& in, uint32_t i, uint32_t j) {
  const float* axis[3] = {in.positions.x, in.positions.y, in.positions.z};
  float r2 = 0;
  for (unsigned c = 0; c < in.dimension; ++c) {
    float d = axis[c][i] - axis[c][j];
    if (in.periodic && in.periodic->periodic[c]) {
      const float period = in.periodic->max[c] - in.periodic->min[c];
      d -= period * std::nearbyint(d / period);
    }
    r2 += d * d;
  }
  return r2;
}

}  // namespace

template <class Body>
void each_particle(uint32_t n, Body body) {
  tbb::parallel_for(tbb::blocked_range<uint32_t>(0, n), [&](const tbb::blocked_range<uint32_t>& r) {
    for (uint32_t i = r.begin(); i < r.end(); ++i) body(i);
  });
}

void lower_to(uint32_t& slot, uint32_t value) {
  std::atomic_ref<uint32_t> least(slot);
  uint32_t now = least.load(std::memory_order_relaxed);
  while (value < now && !least.compare_exchange_weak(now, value, std::memory_order_relaxed)) {
  }
}

void label_connected_pieces(const PieceInput& in, int32_t* label, PieceScratch& scratch) {
  const uint32_t n = in.positions.count;
  std::vector<uint32_t>& parent = scratch.parent;
  std::vector<uint32_t>& least_id = scratch.least_id;
  if (parent.size() < n) parent.resize(n), least_id.resize(n);
  const float r2 = in.radius * in.radius;
  each_particle(n, [&](uint32_t i) { parent[i] = i; });
  each_particle(n, [&](uint32_t i) {
    if (in.flag[i] == 0) return;
    for (uint32_t k = in.offsets[i]; k < in.offsets[i + 1]; ++k) {
      const uint32_t j = in.indices[k];
      if (j < i && in.flag[j] != 0 && separation_squared(in, i, j) <= r2) unite(parent, i, j);
    }
  });
  // label = the root's index for now; least_id[root] = the piece's least id, and `parent` marks
  // the roots another member points at (a piece of one has none).
  each_particle(n, [&](uint32_t i) { label[i] = in.flag[i] != 0 ? static_cast<int32_t>(find_root(parent, i)) : -1; });
  each_particle(n, [&](uint32_t i) { parent[i] = 0, least_id[i] = UINT32_MAX; });
  each_particle(n, [&](uint32_t i) {
    if (label[i] < 0) return;
    lower_to(least_id[label[i]], static_cast<uint32_t>(in.id[i]));
    if (static_cast<uint32_t>(label[i]) != i) std::atomic_ref<uint32_t>(parent[label[i]]).store(1, std::memory_order_relaxed);
  });
  each_particle(n, [&](uint32_t i) {
    if (label[i] >= 0) label[i] = parent[label[i]] != 0 ? static_cast<int32_t>(least_id[label[i]]) : -1;
  });
}

}  // namespace usph::engine
