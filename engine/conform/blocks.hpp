// The conformance kit's test bench: standard particle blocks, and one behavior's passes run on
// a block exactly as a simulation step would run them — particles sorted by cell, neighbor
// lists or (for passes declared USPH_PASS_CELL_BATCHES) cell batches, the engine's pass order, a
// usph_pass_context and usph_batch per call — with a snapshot of every field after every pass
// so the checks can compare runs bit for bit.
#pragma once

#include "blending.hpp"
#include "cell_batches.hpp"
#include "cluster_passes.hpp"
#include "connected_pieces.hpp"
#include "neighbor_search.hpp"
#include "particles.hpp"
#include "pass_graph.hpp"
#include "registry.hpp"
#include "scene.hpp"

#include <usph/abi.h>

#include <tbb/task_arena.h>

#include <array>
#include <memory>
#include <string>
#include <vector>

namespace usph::engine::conform {

struct Block {
  std::string name;  // "lattice_2d", "random_cloud_3d", ...
  unsigned dimension = 2;
  float spacing = 0.01f;  // m; support radius 2 * spacing
  usph_kernel_type kernel = USPH_KERNEL_CUBIC_SPLINE;
  std::vector<std::array<float, 3>> positions;
};

// 2D (cubic spline) and 3D (Wendland C2): a lattice, a random cloud of as many particles in the
// same box, isolated particles (none within any search radius of another), a single particle,
// and no particle at all.
std::vector<Block> standard_blocks();

// A scene of one particle set with one instance of `type` on every particle, resolved as a
// scene file's instance is: at its defaults but for `properties` (a scene's "properties"
// object; those `type` does not declare are left out). Throws std::invalid_argument when a
// value is refused.
// `dependencies` (usph conform --with) get an instance each after it, at their defaults, on every
// particle at weight 1 whatever the run's weights of `type`.
SceneDesc default_scene(const BehaviorType& type, const Registry& registry,
                        const nlohmann::json& properties = nlohmann::json::object(),
                        const std::vector<const BehaviorType*>& dependencies = {});

// How the passes are called in one run.
struct RunSettings {
  float weight = 1.0f;   // the behavior's weight on every particle (stride 0) ...
  bool holes = false;    // ... or per particle (stride 1): 0 where id % 3 == 0, 1 elsewhere
  int threads = 2;
  uint32_t batch_size = 64;
  // Cell-batch passes get cell batches (blocks of at least this many candidate slots) instead
  // of neighbor lists; every other pass runs as without.
  bool cells = false;
  uint32_t cell_block_slots = kCellBlockSlots;
  // The batches run one at a time, each checked to change no particle outside it (with one
  // thread, the order is the same).
  bool watch_batches = false;
  std::string label() const;  // "weight 1, 2 threads, batches of at most 64"
};

// A pass call that returned USPH_ERROR or let an exception out.
struct PassFailure {
  int pass = 0;        // index in Bench::passes()
  std::string batch;   // "particles [0, 64)", "cells [0, 9) (particles [0, 36))" or "cluster 2"
  std::string message;
};

// A batch that changed a particle outside itself.
struct OutsideWrite {
  int pass = 0;
  std::string batch;
  int column = 0;
  uint32_t particle = 0;
  uint32_t before = 0, after = 0;
};

// Every component of every field, bit for bit: [column][particle].
using Snapshot = std::vector<std::vector<uint32_t>>;

struct Trace {
  std::vector<Snapshot> states;  // [0]: before the first pass; [k + 1]: after pass k
  std::vector<PassFailure> failures;
  double time_step_bound = 0;    // what the behavior's bound returned (0 when it has none)
  // watch_batches: the first particle outside its batch that a pass's batch changed, per pass.
  std::vector<OutsideWrite> outside_writes;
};

// One field component of the particle store: word `offset` of each particle's row of `stride`
// words in the field's array `component`. Floats fields give one float column per component;
// ints fields and lists int columns (list words are ids and float bits alike): a list's count
// (array 1), and each word of each entry, 0 past the particle's count (entry >= 0).
struct Column {
  int field = 0;
  int component = 0;
  usph_field_type type = USPH_FIELD_FLOAT;  // FLOAT, VEC3 or INT: how the checks read the value
  std::string label;  // "density", "velocity.y", "gradient[4]", "reference[3].1", "reference.count"
  uint32_t stride = 1;
  uint32_t offset = 0;
  int32_t entry = -1;
};

// What happens between the two steps of Bench::run_two_steps.
enum class Between {
  nothing,    // the second step follows the first
  resort,     // the kit re-sorts the particles (another storage order, new indices)
  interlude   // the kit runs the second step on other positions first, then on the saved state
};

// The second step of a two-step run: its trace and the id of each particle index.
struct StepTrace {
  Trace trace;
  std::vector<int32_t> ids;
};

class Bench {
 public:
  // `fields`: every field the plugin declares; `defaults`: a resolved scene with one particle set
  // and one instance of the behavior, on every particle, with its default property values.
  // Throws std::invalid_argument when the passes cannot be scheduled on those fields (a field
  // nobody declares, a cycle).
  // `dependencies`: behaviors whose passes run in the graph with those of `type`, as in a scene
  // with both (their instances in `defaults`); `field_values`: NAME -> initial value of every
  // particle (a number, or [x, y, z] for vec3 fields), set before the passes run.
  Bench(const BehaviorType& type, const std::vector<FieldInfo>& fields, const SceneDesc& defaults, const Block& block,
        const std::vector<const BehaviorType*>& dependencies = {},
        const nlohmann::json& field_values = nlohmann::json::object());
  Bench(const Bench&) = delete;
  Bench& operator=(const Bench&) = delete;

  // Resets the particles to the block's state at the start of a step and runs every pass once,
  // in the engine's order (STATE, FORCE, UPDATE; producers before consumers).
  Trace run(const RunSettings& settings);
  // Two steps from the block's state (ctx.step 0, then 1; positions advanced by dt v between
  // them, on neighbor lists), for the per-particle state checks: the trace of the second.
  StepTrace run_two_steps(const RunSettings& settings, Between between);

  const Block& block() const { return block_; }
  const BehaviorType& type() const { return *type_; }
  // What is wrong with the behavior's places (ABI 1.3 confines, source) on this block's
  // properties: a non-finite vector, a box whose lower corner is above its upper; "" when none.
  std::string place_problem() const;
  uint32_t size() const { return initial_.size(); }
  const std::vector<const PassDecl*>& passes() const { return passes_; }
  const std::vector<Column>& columns() const { return columns_; }
  // How pass k declares the field of column c (0: not at all).
  usph_access access(int pass, int column) const;
  int column(const char* field, int component = 0) const;
  // The stable id of the particle at index i (particles are sorted by cell).
  int32_t id(uint32_t i) const;
  bool has_zero_weight(uint32_t i, const RunSettings& settings) const;
  // Whether pass k takes cell batches when a run asks for them.
  bool takes_cells(int pass) const;
  // Whether pass k is one of `type`'s (the checks judge those) or of a dependency's.
  bool under_test(int pass) const;
  const BehaviorType& type_of(int pass) const;

 private:
  void fill(const std::vector<FieldInfo>& fields);
  void set_field_values(const nlohmann::json& values);
  void assign_clusters(int field);
  void schedule();
  void list_columns();
  void sort_and_search();
  void evaluate_blending();
  float search_radius() const;
  PositionArrays sorted_positions() const;
  void build_cells();
  void prepare_cells(const RunSettings& settings);
  void prepare_contexts(const RunSettings& settings, uint64_t step = 0);
  void run_passes(const RunSettings& settings, tbb::task_arena& arena, Trace& trace);
  void second_step(const RunSettings& settings, Trace& trace);
  void refresh_index_of_id();
  usph_pass_context behavior_context(const char* name) const;
  double call_time_step_bound() const;
  void copy_previous_values(int pass);
  uint32_t reduction_count(int pass) const;
  void run_pass(int pass, const RunSettings& settings, std::vector<PassFailure>& failures);
  void run_cell_pass(int pass, std::vector<PassFailure>& failures);
  void run_clusters(int pass, std::vector<PassFailure>& failures);
  void label_pieces(const PassDecl& pass);
  Snapshot snapshot() const;
  void watch_batch(int pass, uint32_t begin, uint32_t end, const std::string& batch);

  const BehaviorType* type_;
  std::vector<const BehaviorType*> types_;  // type_, then the dependencies (blender slots in this order)
  Block block_;
  SceneDesc scene_;
  std::unique_ptr<Blender> blender_;  // the default property views, blended as in a scene
  ParticleStore initial_;
  ParticleStore particles_;
  // ABI 1.3: the fields of the time-step bound.
  mutable std::vector<usph_field_view> bound_field_views_;
  mutable std::vector<usph_field_extra> bound_field_extras_;
  NeighborSearch search_;
  PassGraph graph_;
  std::vector<const PassDecl*> passes_;
  std::vector<int> nodes_;  // graph node of each pass, in run order
  std::vector<Column> columns_;
  std::vector<int> accumulated_;
  double dt_ = 1e-3;

  std::vector<float> weights_;
  float uniform_weight_ = 1.0f;
  // Passes on weight transitions: every particle with weight has just risen (a block seen for
  // the first time), the others had none and have none.
  std::vector<uint8_t> transitions_;
  float dependency_weight_ = 1.0f;
  std::vector<usph_pass_context> contexts_;
  std::vector<std::vector<usph_field_view>> field_views_;
  std::vector<std::vector<usph_field_extra>> field_extras_;
  // Per pass and access: the copy a USPH_READ_PREVIOUS_WRITE field is read from (each pass runs
  // alone in the kit, so its group begins with it).
  std::vector<std::vector<std::array<std::vector<uint32_t>, 3>>> previous_;
  std::vector<uint32_t> index_of_id_;
  const char* set_name_ = "block";
  const NeighborSearch* lists_ = &search_;  // the lists run_pass hands out
  NeighborSearch step_search_;              // the second step's, on its own storage order

  // Cell batches (runs with `cells`): what each cell-batch pass's candidates are packed from,
  // per cell whether the behavior has weight on it and (always) whether another behavior of a
  // fused group has, and the blocks of cells of the run.
  std::vector<CandidatePacking> packing_;
  std::vector<uint8_t> cell_active_;
  std::vector<uint32_t> cell_blocks_;
  uint32_t cell_block_slots_ = kCellBlockSlots;
  // watch_batches: the fields as the batches so far left them, and what was found.
  Snapshot watched_;
  std::vector<OutsideWrite>* outside_writes_ = nullptr;
  ClusterMembership membership_;
  ClusterScratch cluster_scratch_;
  PieceScratch piece_scratch_;
};

}  // namespace usph::engine::conform
