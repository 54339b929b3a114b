// ABI 1.4 connected pieces (engine/core/connected_pieces.cpp): the clusters of a cluster pass
// with a connect field. Checked against a breadth-first search over all pairs, for any thread
// count, any storage order, across periodic faces, and on the pairs within the radius only.
#include "connected_pieces.hpp"

#include <doctest/doctest.h>

#include <tbb/task_arena.h>

#include <algorithm>
#include <deque>
#include <random>
#include <vector>

using namespace usph::engine;

namespace {

struct Points {
  std::vector<float> x, y, z;
  std::vector<int32_t> flag, id;
  uint32_t size() const { return static_cast<uint32_t>(x.size()); }
  PositionArrays arrays() const { return {x.data(), y.data(), z.data(), size()}; }
};

// Every pair in every list: a superset of any radius, as the step's lists are of a pass's.
struct AllPairs {
  std::vector<uint32_t> offsets{0}, indices;
  explicit AllPairs(uint32_t n) {
    for (uint32_t i = 0; i < n; ++i) {
      for (uint32_t j = 0; j < n; ++j)
        if (j != i) indices.push_back(j);
      offsets.push_back(static_cast<uint32_t>(indices.size()));
    }
  }
};

float distance2(const Points& p, uint32_t i, uint32_t j, const PeriodicDomain* periodic) {
  const std::vector<float>* axes[3] = {&p.x, &p.y, &p.z};
  float r2 = 0;
  for (int c = 0; c < 3; ++c) {
    float d = (*axes[c])[i] - (*axes[c])[j];
    if (periodic && periodic->periodic[c]) {
      const float period = periodic->max[c] - periodic->min[c];
      d -= period * std::nearbyint(d / period);
    }
    r2 += d * d;
  }
  return r2;
}

// The reference: breadth first from each unvisited flagged particle; each piece labelled by its
// least id, pieces of one -1.
std::vector<int32_t> reference(const Points& p, float radius, const PeriodicDomain* periodic = nullptr) {
  const uint32_t n = p.size();
  std::vector<int32_t> label(n, -1);
  for (uint32_t s = 0; s < n; ++s) {
    if (!p.flag[s] || label[s] >= 0) continue;
    std::vector<uint32_t> piece{s};
    std::deque<uint32_t> queue{s};
    label[s] = static_cast<int32_t>(s);
    while (!queue.empty()) {
      const uint32_t i = queue.front();
      queue.pop_front();
      for (uint32_t j = 0; j < n; ++j)
        if (p.flag[j] && label[j] < 0 && distance2(p, i, j, periodic) <= radius * radius)
          label[j] = static_cast<int32_t>(s), queue.push_back(j), piece.push_back(j);
    }
    int32_t least = p.id[s];
    for (const uint32_t i : piece) least = std::min(least, p.id[i]);
    for (const uint32_t i : piece) label[i] = piece.size() == 1 ? -1 : least;
  }
  return label;
}

std::vector<int32_t> label(const Points& p, float radius, const PeriodicDomain* periodic = nullptr, int threads = 2) {
  const AllPairs lists(p.size());
  PieceInput in;
  in.offsets = lists.offsets.data();
  in.indices = lists.indices.data();
  in.positions = p.arrays();
  in.periodic = periodic;
  in.radius = radius;
  in.flag = p.flag.data();
  in.id = p.id.data();
  std::vector<int32_t> out(p.size(), 7);
  PieceScratch scratch;
  tbb::task_arena(threads).execute([&] { label_connected_pieces(in, out.data(), scratch); });
  return out;
}

Points random_points(uint32_t n, unsigned seed, double flagged) {
  std::mt19937 random(seed);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  Points p;
  for (uint32_t i = 0; i < n; ++i) {
    p.x.push_back(u(random)), p.y.push_back(u(random)), p.z.push_back(u(random));
    p.flag.push_back(u(random) < flagged ? 1 : 0);
    p.id.push_back(static_cast<int32_t>(i));
  }
  return p;
}

}  // namespace

TEST_CASE("connected pieces: two pieces, a lone particle and an unflagged bridge") {
  // A row at spacing 1: 0-1-2 flagged, 3 not (it would bridge), 4-5 flagged, 6 flagged and 2 away.
  Points p;
  for (const float x : {0.0f, 1.0f, 2.0f, 3.0f, 4.0f, 5.0f, 7.0f}) p.x.push_back(x), p.y.push_back(0), p.z.push_back(0);
  p.flag = {1, 1, 1, 0, 1, 1, 1};
  p.id = {0, 1, 2, 3, 4, 5, 6};
  CHECK(label(p, 1.0f) == std::vector<int32_t>{0, 0, 0, -1, 4, 4, -1});
  // Within a radius of 2 the lone particle joins, but the unflagged one still does not.
  CHECK(label(p, 2.0f) == std::vector<int32_t>{0, 0, 0, -1, 0, 0, 0});
  // Pairs farther than the radius are in the lists and ignored.
  CHECK(label(p, 0.99f) == std::vector<int32_t>(7, -1));
}

TEST_CASE("connected pieces: random points in 3D and 2D match a breadth-first search for 1 and 2 threads") {
  for (const unsigned seed : {1u, 2u, 3u})
    for (const double flagged : {0.3, 0.7, 1.0}) {
      Points p = random_points(400, seed, flagged);
      const float radius = 0.11f;
      const auto expected = reference(p, radius);
      CHECK(label(p, radius, nullptr, 1) == expected);
      CHECK(label(p, radius, nullptr, 2) == expected);
      std::fill(p.z.begin(), p.z.end(), 0.0f);  // 2D: z is 0
      CHECK(label(p, 0.06f, nullptr, 2) == reference(p, 0.06f));
    }
}

TEST_CASE("connected pieces: a piece across a periodic face is one piece") {
  Points p;
  for (const float x : {0.05f, 0.5f, 0.95f}) p.x.push_back(x), p.y.push_back(0.5f), p.z.push_back(0);
  p.flag = {1, 1, 1};
  p.id = {0, 1, 2};
  PeriodicDomain periodic;
  periodic.periodic[0] = true;
  periodic.max[0] = periodic.max[1] = periodic.max[2] = 1.0f;
  CHECK(label(p, 0.2f) == std::vector<int32_t>{-1, -1, -1});
  CHECK(label(p, 0.2f, &periodic) == std::vector<int32_t>{0, -1, 0});
  Points q = random_points(300, 9, 0.8);
  periodic.periodic[1] = true;
  CHECK(label(q, 0.12f, &periodic) == reference(q, 0.12f, &periodic));
}

TEST_CASE("connected pieces: labels are least ids, the same in any storage order") {
  Points p = random_points(500, 4, 0.8);
  std::vector<uint32_t> order(p.size());
  for (uint32_t i = 0; i < p.size(); ++i) order[i] = i;
  std::shuffle(order.begin(), order.end(), std::mt19937(5));
  for (uint32_t i = 0; i < p.size(); ++i) p.id[order[i]] = static_cast<int32_t>(i);  // ids unrelated to indices
  const auto first = label(p, 0.1f);
  CHECK(first == reference(p, 0.1f));
  Points q;  // the same particles stored in reverse
  for (uint32_t i = p.size(); i-- > 0;)
    q.x.push_back(p.x[i]), q.y.push_back(p.y[i]), q.z.push_back(p.z[i]), q.flag.push_back(p.flag[i]), q.id.push_back(p.id[i]);
  const auto second = label(q, 0.1f);
  for (uint32_t i = 0; i < p.size(); ++i) CHECK(second[p.size() - 1 - i] == first[i]);
}
