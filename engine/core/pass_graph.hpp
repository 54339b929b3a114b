// The pass graph: the passes of the active behaviors (emit passes aside: the engine calls them
// before the step), ordered by stage, by the fields they declare and by the orders they declare
// (`after`), and cut into groups that run fused — block by block, every pass of the group on the
// block before the next block — unless a pass reads neighbors' values of a field another pass of
// the group produces (then a barrier: a new group). The passes of an iteration run as
// consecutive groups of their own, repeated in rounds; passes on weight transitions run alone at
// the start of their stage.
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
  int iteration = -1;            // index into PassGraph::iterations(), or -1
};

struct GraphEdge {
  int from = 0;
  int to = 0;
  int field_id = -1;             // -1: an order declared with `after` alone
  std::string field;
  bool barrier = false;          // the reader needs the field complete on all particles
  bool declared = false;         // `to` declares it runs after `from`
  bool next_round = false;       // inside an iteration, against its order: read from the previous round
};

struct PassGroup {
  usph_stage stage = USPH_STAGE_STATE;
  bool cluster = false;          // cluster passes run alone, one cluster per batch
  std::vector<int> nodes;        // in execution order
  // A pass with USPH_PASS_ON_WEIGHT_RISE/FALL, alone, at the start of its stage: it runs only on
  // the batches holding a transition of its kind.
  bool transition = false;
  int iteration = -1;            // the iteration the group belongs to, or -1
  // Fields a pass of the group reads as USPH_READ_PREVIOUS_WRITE: copied before the group runs.
  std::vector<int> previous_fields;
};

// An iteration of a scheduled behavior: its passes, in its order, fill groups
// [first_group, end_group), which run again round after round until converged.
struct GraphIteration {
  int slot = 0;
  const BehaviorType* type = nullptr;
  const IterationDecl* decl = nullptr;
  std::vector<int> nodes;
  std::size_t first_group = 0;
  std::size_t end_group = 0;
};

// Passes that run on weight transitions, not in the stage's regular order.
inline bool runs_on_transitions(const PassDecl& pass) {
  return (pass.flags & (USPH_PASS_ON_WEIGHT_RISE | USPH_PASS_ON_WEIGHT_FALL)) != 0;
}

class PassGraph {
 public:
  // `types` are the active behavior types, in scene order. Throws std::invalid_argument when a
  // pass accesses a field nobody declares, or the orders the fields imply and the passes
  // declare contradict each other (naming the passes). With `fuse` false every pass is a group
  // of its own (to measure what fusing gains).
  static PassGraph build(const std::vector<const BehaviorType*>& types, const ParticleStore& store, bool fuse = true);

  const std::vector<GraphNode>& nodes() const { return nodes_; }
  const std::vector<GraphEdge>& edges() const { return edges_; }
  const std::vector<PassGroup>& groups() const { return groups_; }
  const std::vector<GraphIteration>& iterations() const { return iterations_; }
  // Largest neighbor search radius needed, in units of the support radius (0: no neighbor pass).
  float max_radius_factor() const;
  // Fields some pass accumulates into; the engine zeroes them at the start of every step.
  std::vector<int> accumulated_fields() const;
  // Fields some pass reads as USPH_READ_PREVIOUS_WRITE (the engine keeps a copy of each).
  const std::vector<int>& previous_fields() const { return previous_fields_; }

  std::string text() const;
  std::string dot() const;

 private:
  void order_stage(usph_stage stage, const ParticleStore& store, bool fuse);

  std::vector<GraphNode> nodes_;
  std::vector<GraphEdge> edges_;
  std::vector<PassGroup> groups_;
  std::vector<GraphIteration> iterations_;
  std::vector<int> previous_fields_;
};

}  // namespace usph::engine
