// Cluster passes: members grouped by cluster id, and (ABI 1.1) the reduction over each cluster's
// members and the state each cluster keeps across steps. The simulation and the conformance kit
// run cluster passes through these functions, so both call the plugin the same way.
//
// A pass with reduction_count: each cluster's members (ascending particle index) are cut into
// chunks of kClusterChunk; `reduce` runs on every chunk in parallel into zeroed partials; the
// partials are summed in chunk order, so the sum has the same bits for any thread count; `update`
// runs once per cluster with the sum and the cluster's state writable; then `run` per chunk with
// the sum and the state read-only. Without reduction_count: `update` (if any) once per cluster,
// then `run` once per cluster on all its members, as in ABI 1.0.
#pragma once

#include "registry.hpp"

#include <usph/abi.h>

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace usph::engine {

// Members per chunk of a reduction: fixed, so the partials (and the sum's bits) do not depend
// on the thread count; large enough that a call's overhead is small against its loop.
constexpr uint32_t kClusterChunk = 256;

// Particle indices sorted by cluster id (a counting sort: stable, ascending index in a cluster).
struct ClusterMembership {
  std::vector<uint32_t> members;
  std::vector<uint32_t> offsets;  // cluster c: members[offsets[c], offsets[c + 1])
  std::vector<uint32_t> cursor;   // scratch of the sort
  int32_t cluster_count() const { return offsets.empty() ? 0 : static_cast<int32_t>(offsets.size() - 1); }
  // Ids < 0 are in no cluster. No allocation once the arrays have grown to the run's size.
  void build(const int32_t* cluster, uint32_t particle_count);
};

// The state one cluster pass keeps: `doubles` per cluster id, zero for an id first seen.
struct ClusterState {
  std::string pass;  // "behavior_id.pass_name"
  uint32_t doubles = 0;
  std::vector<double> values;  // cluster c: values[c * doubles, (c + 1) * doubles)
  // Grows (zero-filled) to hold ids below `clusters`; never shrinks, so a cluster that empties
  // and fills again finds its state.
  void reserve_clusters(int32_t clusters);
  int32_t cluster_capacity() const { return doubles ? static_cast<int32_t>(values.size() / doubles) : 0; }
};

// Reused between calls: chunks and partial sums.
struct ClusterScratch {
  std::vector<uint32_t> chunk_offsets;  // cluster c: chunks [chunk_offsets[c], chunk_offsets[c + 1])
  std::vector<int32_t> chunk_cluster;   // cluster of each chunk
  std::vector<double> partials;         // chunk k: partials[k * reduction_count, ...)
  std::vector<double> sums;             // cluster c: sums[c * reduction_count, ...)
};

struct ClusterFailure {
  std::string batch;    // "cluster 2", "cluster 2 members [256, 512)", "cluster 2 update"
  std::string message;
};

// Runs one cluster pass on the clusters of `membership`, in the calling task arena. `state` is
// required when the pass declares cluster_state_count. Returns the first failure (by cluster,
// then chunk), with every batch called nonetheless as in a step that completes.
std::optional<ClusterFailure> run_cluster_pass(const PassDecl& pass, const usph_pass_context& context,
                                               const ClusterMembership& membership, ClusterScratch& scratch,
                                               ClusterState* state);

// The key of a pass's state: "behavior_id.pass_name".
std::string cluster_state_key(const std::string& behavior_id, const PassDecl& pass);

}  // namespace usph::engine
