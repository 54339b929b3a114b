// The pass graph: the passes of the active behaviors (emit passes aside: the engine calls them
// before the step), ordered by stage and by the fields they declare, and cut into groups that run fused — block by block, every pass of the group on the
// block before the next block — unless a pass reads neighbors' values of a field another pass
// of the group produces (then a barrier: a new group).
#pragma once

#include "particles.hpp"
#include "registry.hpp"

#include <string>
#include <vector>

namespace usph::engine {

struct GraphNode {
  int slot = 0;                  // index of the behavior type among the scheduled ones
  const BehaviorType* type = nullptr;
  const PassDecl* pass = nullptr;
  std::vector<int> field_ids;    // particle-store field index of each access
};

struct GraphEdge {
  int from = 0;
  int to = 0;
  int field_id = 0;
  std::string field;
  bool barrier = false;          // the reader needs the field complete on all particles
};

struct PassGroup {
  usph_stage stage = USPH_STAGE_STATE;
  bool cluster = false;          // cluster passes run alone, one cluster per batch
  std::vector<int> nodes;        // in execution order
  // A pass with USPH_PASS_ON_WEIGHT_RISE/FALL, alone, at the start of its stage: it runs only on
  // the batches holding a transition of its kind.
  bool transition = false;
};

// Passes that run on weight transitions, not in the stage's regular order.
inline bool runs_on_transitions(const PassDecl& pass) {
  return (pass.flags & (USPH_PASS_ON_WEIGHT_RISE | USPH_PASS_ON_WEIGHT_FALL)) != 0;
}

class PassGraph {
 public:
  // `types` are the active behavior types, in scene order. Throws std::invalid_argument when a
  // pass accesses a field nobody declares or the declared dependencies form a cycle. With
  // `fuse` false every pass is a group of its own (to measure what fusing gains).
  static PassGraph build(const std::vector<const BehaviorType*>& types, const ParticleStore& store, bool fuse = true);

  const std::vector<GraphNode>& nodes() const { return nodes_; }
  const std::vector<GraphEdge>& edges() const { return edges_; }
  const std::vector<PassGroup>& groups() const { return groups_; }
  // Largest neighbor search radius needed, in units of the support radius (0: no neighbor pass).
  float max_radius_factor() const;
  // Fields some pass accumulates into; the engine zeroes them at the start of every step.
  std::vector<int> accumulated_fields() const;

  std::string text() const;
  std::string dot() const;

 private:
  std::vector<GraphNode> nodes_;
  std::vector<GraphEdge> edges_;
  std::vector<PassGroup> groups_;
};

}  // namespace usph::engine
