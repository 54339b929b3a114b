// One simulation: particles, the scheduled passes of the active behaviors, and the step.
//
// A step: call the emit passes and append the particles they create; sort particles by cell and
// rebuild neighbor lists; evaluate weights and blended properties, and which particles' weights
// rose or fell; choose the time step; zero accumulated fields; run the STATE and FORCE groups
// (each stage's weight-transition passes first); integrate velocities; run the UPDATE groups;
// integrate positions; remove the particles marked expired.
#pragma once

#include "blending.hpp"
#include "cell_batches.hpp"
#include "cluster_passes.hpp"
#include "connected_pieces.hpp"
#include "instance_properties.hpp"
#include "neighbor_search.hpp"
#include "own_lists.hpp"
#include "pass_graph.hpp"
#include "pass_times.hpp"
#include "particles.hpp"
#include "scene.hpp"

#include <array>
#include <atomic>
#include <chrono>
#include <map>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace usph::engine {

// A pass reported an error, or the state became invalid. The message names plugin, behavior,
// pass, step and time.
struct SimulationError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Time spent per step, accumulated over the run.
struct StepTimes {
  double neighbor_search = 0;  // s, sort + permute + lists
  double blending = 0;         // s, weights and properties
  double integration = 0;      // s
  double total = 0;            // s
};

class Simulation {
 public:
  // `scene` must be resolved (resolve_behaviors without errors). Throws std::invalid_argument
  // with a "file:pointer: message" text for problems found while setting it up.
  explicit Simulation(const SceneDesc& scene);

  void step();
  double time() const { return time_; }
  uint64_t step_count() const { return steps_; }
  double last_dt() const { return last_dt_; }
  // Caps the next step so it ends exactly at `t` (frame times).
  void limit_next_step_to(double t) { step_limit_time_ = t; }

  const SceneDesc& scene() const { return scene_; }
  const ParticleStore& particles() const { return particles_; }
  ParticleStore& particles() { return particles_; }
  const PassGraph& graph() const { return graph_; }
  const NeighborSearch& neighbors() const { return search_; }
  // How the step's fused groups share their cell-batch passes' candidate packing.
  const SharedCandidates& shared_candidates() const { return shared_candidates_; }
  // How often the pass graph was built: once, plus once per change of the active set.
  uint64_t graph_builds() const { return graph_builds_; }
  const Blender& blender() const { return *blender_; }
  // Runs every pass on its own and checks what it wrote for NaN and Inf, and (particle and
  // cell batches, run one at a time) that no batch changed a particle outside it (usph run
  // --debug).
  void set_debug(bool on) { debug_ = on; }
  // A fixed step above an active behavior's stable step stops the run (SimulationError naming
  // the bound, the instances and the step) unless allowed (usph run --force): then it runs,
  // counted, with one warning per behavior type.
  void set_allow_unstable_step(bool on) { allow_unstable_step_ = on; }
  uint64_t forced_unstable_steps() const { return forced_unstable_steps_; }
  const std::vector<std::string>& stability_warnings() const { return stability_warnings_; }
  // The error a step would stop with now, if the fixed step is above an active behavior's
  // stable step (usph validate: at t = 0, before anything runs); throws SimulationError, as a
  // step would, when a time-step bound fails.
  std::optional<std::string> unstable_fixed_step() const;
  // "particle <id> of set '<name>' at (x, y, z), behaviors on it: <instance> (<type>) at weight w, ..."
  std::string describe_particle(uint32_t index) const;

  // What settling did (time.settle): the relaxation's steps and time, the largest speed of the
  // settling particles over its last tenth, the kinetic-damping resets, and whether the speed
  // stayed below the tolerance for a tenth of the duration, which ends it early.
  struct SettleReport {
    uint64_t steps = 0;
    double time = 0;
    double max_speed = 0;
    uint64_t resets = 0;
    bool converged = false;
  };
  // Relaxes the particles as time.settle says, before the clock starts: the behaviors run as at
  // t = 0 with damped velocities, the clock stands still, other integrated sets are held; then
  // the settled particles start at rest. Runs once (step() calls it first if needed; a
  // restored checkpoint is settled already); without time.settle it does nothing.
  const SettleReport& settle();
  const SettleReport& settle_report() const { return settle_report_; }

  // What a checkpoint needs besides the particle fields to continue bit for bit.
  // next_id: the id the next created particle gets (ids are never given twice).
  struct TimeState {
    double time = 0;
    double last_dt = 0;
    uint64_t steps = 0;
    float max_speed = 0;
    float max_acceleration = 0;
    SettleReport settle;  // for the statistics of a resumed run
    uint64_t next_id = 0;
  };
  TimeState time_state() const {
    return {time_, last_dt_, steps_, max_speed_, max_acceleration_, settle_report_, next_id_};
  }
  // Restores a checkpoint's time state; the particle fields must have been restored already.
  void restore(const TimeState& state);
  // The state of the cluster passes that keep one (ABI 1.1), for checkpoints.
  const std::vector<ClusterState>& cluster_states() const { return cluster_states_; }
  void restore_cluster_states(std::vector<ClusterState> states);
  // Everything a step needs before its passes: particles sorted by cell, neighbor lists,
  // weights and blended properties at the current time, the graph of the active behaviors.
  // step() calls it; call it directly to inspect the state (usph graph).
  void prepare();
  // prepare() as if the simulation stood at time t (usph graph --time).
  void prepare_at(double t) { time_ = t; prepare(); }

  // Current index of each particle id (usph_pass_context.index_of_id). A sort only moves
  // particles, and updates it itself; whatever creates or removes particles calls this after.
  void refresh_index_of_id();
  const std::vector<uint32_t>& index_of_id() const { return index_of_id_; }

  // Timing: per graph node, thread-seconds summed over batches; per group, wall seconds.
  // Thread time of graph node n's pass over the timed steps, graphs it ran in before a rebuild included.
  double pass_seconds(std::size_t n) const;
  // Thread time of passes that ran only in graphs since replaced (behaviors no longer active).
  using PassName = std::pair<std::string, std::string>;  // behavior id, pass name
  std::map<PassName, double> retired_pass_seconds() const;
  // Wall time of the current graph's groups, over the graph_steps() it has run since it was built.
  const std::vector<double>& group_seconds() const { return group_seconds_; }
  uint64_t graph_steps() const { return graph_steps_; }
  const StepTimes& step_times() const { return times_; }
  // Rounds the iterations ran, per behavior type and iteration, over every step that ran them
  // (kept across graph rebuilds).
  struct IterationStats {
    std::string behavior;
    std::string iteration;
    uint64_t steps = 0;
    uint64_t rounds = 0;
    uint32_t most_rounds = 0;
    uint64_t unconverged_steps = 0;  // stopped at the maximum without converging
  };
  const std::vector<IterationStats>& iteration_stats() const { return iteration_stats_; }
  const std::vector<double>& step_durations() const { return step_durations_; }
  // Ids given so far: every id is below it, and an id is never given again (removed particles'
  // ids stay unused), so it sizes an index-of-id table.
  uint64_t next_id() const { return next_id_; }
  // Particles created and removed so far in this run (usph run --stats).
  uint64_t created_particles() const { return created_; }
  uint64_t removed_particles() const { return removed_; }

  // Forgets the timings so far (the steps counted stay): the runner calls it after the first
  // step, whose buffer growth is not what a step costs.
  void reset_timings();

 private:
  void spawn_particles();
  void sort_and_search();
  void evaluate_behaviors();
  void mark_recomputed_fields();
  void reset_unwritten_shared_fields(const std::vector<const BehaviorType*>& active);
  struct StepBound {
    double value = 0;
    int type = -1;  // blender type index; -1: no active behavior bounds the step
  };
  double behavior_step_bound(int type) const;
  usph_pass_context scene_context(const char* behavior_id, const char* pass_name, double dt) const;
  StepBound smallest_step_bound() const;
  std::string unstable_step_message(const StepBound& bound) const;
  double choose_time_step();
  void run_group(const PassGroup& group);
  // Runs groups [first, end): the previous values their passes read are copied first.
  void run_groups(std::size_t first, std::size_t end);
  void copy_previous_values(const PassGroup& group);
  void allocate_previous_values();
  void run_iteration(std::size_t iteration);
  uint32_t iteration_max_rounds(const GraphIteration& iteration) const;
  void prepare_iterations();
  void count_reduction_batches(const PassGroup& group, uint32_t batches);
  double* batch_reduction(int node, uint32_t batch);
  void run_cluster_group(const PassGroup& group);
  void label_pieces(const PassDecl& pass);
  ClusterState* cluster_state_of(const GraphNode& node);
  void prepare_contexts(double dt);
  void integrate_velocities(double dt);
  void integrate_positions(double dt);
  void wrap_periodic_positions();
  [[noreturn]] void fail_pass(const GraphNode& node, const std::string& message) const;
  void run_group_checked(const PassGroup& group);
  void check_finite_writes(const GraphNode& node);
  void snapshot_writes(int node);
  void watch_batch(int node, uint32_t begin, uint32_t end);
  void check_overlaps();
  void check_tracks_select_particles() const;
  void check_set_minimums() const;
  void refuse_field_clashes() const;
  void check_runaway(double dt);
  // lifecycle.cpp: weight transitions, emit passes, expired particles.
  void set_up_lifecycle();
  bool type_pending_fall(int type) const;
  void update_transitions();
  bool transition_lists_needed() const;
  void run_transition_group(const PassGroup& group);
  bool emit_particles();
  void emit_instance(std::size_t emitter);
  void remove_expired();
  void forget_transitions();
  // settle.cpp: holding the sets not settled, and damping the settling particles' velocities.
  void hold_unsettled_sets(bool hold);
  void damp_settling(double dt);
  void start_settled_at_rest();

  SceneDesc scene_;
  ParticleStore particles_;
  NeighborSearch search_;
  // ABI 1.2: per graph node, the lists of a pass with a radius property, at the largest radius
  // it asks for (own_radius.cpp), so the other passes keep their search radius; 1.3: only for
  // the particles its behavior is on, against the set its neighbor set property names.
  std::vector<OwnNeighborLists> own_lists_;
  std::vector<int32_t> own_wants_;
  float own_search_radius(const GraphNode& node) const;
  void own_list_wants(const GraphNode& node);
  void build_own_lists();
  std::unique_ptr<Blender> blender_;
  std::vector<int> scheduled_types_;  // blender type indices, by the graph's slot index
  std::vector<int> active_scratch_;
  bool graph_built_ = false;
  uint64_t graph_builds_ = 0;
  PassGraph graph_;
  std::vector<int> accumulated_;

  // Per graph node: the context handed to the plugin, its field views and what they cannot say
  // (field_extras_, parallel to field_views_).
  std::vector<usph_pass_context> contexts_;
  std::vector<std::vector<usph_field_view>> field_views_;
  std::vector<std::vector<usph_field_extra>> field_extras_;  // parallel to field_views_ (ABI 1.1)
  // ABI 1.3: the fields of the time-step bound being called (bounds are called one at a time).
  mutable std::vector<usph_field_view> bound_field_views_;
  mutable std::vector<usph_field_extra> bound_field_extras_;
  std::vector<uint32_t> index_of_id_;  // by particle id: its index, or USPH_NO_PARTICLE
  std::vector<const char*> set_names_;  // the scene's particle sets, for the contexts
  void scatter_index_of_id();

  // READ_PREVIOUS_WRITE: per field id, a copy of its columns taken before the group that reads
  // it runs (empty for fields no active pass reads so).
  std::vector<std::array<std::vector<uint32_t>, 3>> previous_;
  // Iterations: per graph node of an iteration, the reductions of its batches of the current
  // round (batch index * reduction_count) and how many batches it ran; the statistics slot of
  // each graph iteration.
  std::vector<std::vector<double>> reduction_partials_;
  std::vector<uint32_t> reduction_batches_;
  std::vector<double> reduction_sum_;
  std::vector<std::size_t> iteration_stats_slot_;
  std::vector<IterationStats> iteration_stats_;
  std::vector<double> pass_seconds_;
  std::map<PassName, double> replaced_pass_seconds_;  // from graphs since replaced
  uint64_t graph_steps_ = 0;  // timed steps of the current graph
  PassName pass_name(std::size_t n) const;
  std::vector<double> group_seconds_;
  std::vector<int64_t> group_longest_ns_;  // per group: its longest run so far (the watchdog's history)
  // --debug: the written fields' words as the batches run so far left them, and the first batch
  // found writing outside itself.
  bool watch_batches_ = false;
  std::vector<std::vector<uint32_t>> watched_words_;  // per written access and array
  std::string scatter_error_;
  PassTimes pass_times_;

  // Cell batches (run_group): what this step's search built, on which cells each scheduled
  // type has weight (cell * types + slot), the blocks of cells of the group being run, and per
  // graph node the arrays its candidates are packed from (the type's weight last) with the
  // field view and component of each.
  bool lists_built_ = false;
  bool cells_built_ = false;
  bool lists_forced_ = false;  // USPH_NEIGHBOR_LISTS: lists for cell-batch passes too
  std::vector<uint8_t> cell_active_;
  std::vector<uint32_t> blocks_;
  std::vector<uint8_t> group_slots_;  // run_group: which behavior slots the group has
  std::vector<CandidatePacking> packing_;
  std::vector<uint8_t> cell_pass_;  // per graph node: takes cell batches
  bool share_candidates_ = true;  // not USPH_NO_SHARED_PACKING=1
  SharedCandidates shared_candidates_;
  std::vector<std::vector<int>> full_nodes_;  // run_group, per arena thread: the block's sharing passes
  std::vector<std::vector<usph_field_view>> candidate_views_;  // per arena thread

  // Cluster passes: membership rebuilt for each (members sorted by cluster), the chunks and
  // partial sums of reductions, and the state of each pass that keeps one (by pass key).
  ClusterMembership cluster_membership_;
  ClusterScratch cluster_scratch_;
  PieceScratch piece_scratch_;  // ABI 1.4: connected pieces' union-find
  std::vector<ClusterState> cluster_states_;

  int position_ = -1, velocity_ = -1, acceleration_ = -1, fixed_ = -1, set_ = -1;
  double time_ = 0;
  double last_dt_ = 0;
  double step_limit_time_ = -1;
  bool prepared_ = false;
  bool debug_ = false;
  bool allow_unstable_step_ = false;
  uint64_t forced_unstable_steps_ = 0;
  std::vector<std::string> warned_types_;
  std::vector<std::string> stability_warnings_;
  float searched_radius_factor_ = 0;
  float max_speed_ = 0;
  float max_acceleration_ = 0;
  uint64_t steps_ = 0;
  // Settling (settle.cpp): while `settling_`, steps relax the particles and the clock stands still.
  bool settled_ = false;
  bool settling_ = false;
  SettleReport settle_report_;
  double previous_kinetic_energy_ = 0;
  double window_start_ = 0;  // the tolerance window: a tenth of the duration
  float window_peak_ = 0, last_window_peak_ = 0;
  StepTimes times_;
  std::vector<double> step_durations_;

  // Weight transitions, per blender type with USPH_PASS_ON_WEIGHT_RISE/FALL passes: the hidden
  // int field (moved with the particles, saved in checkpoints) holding whether the type had
  // weight at the previous step, this step's transition of each particle, and which blocks of
  // kTransitionBlock particles hold a rise (bit 0) or a fall (bit 1).
  struct TransitionSlot {
    int type = -1;
    int had_field = -1;
    bool has_neighbor_pass = false;
    std::vector<uint8_t> transition;
    std::vector<uint8_t> block_kinds;
    uint8_t kinds = 0;  // this step: bit 0 some rose, bit 1 some fell
  };
  std::vector<TransitionSlot> transitions_;
  std::vector<int> transition_slot_;  // blender type -> index in transitions_, or -1

  // Emit passes, one per (instance, emit pass) of the scene: the instance's properties alone
  // (stride 0), its weight per set, the pass's field views.
  struct Emitter {
    std::size_t instance = 0;  // scene behavior index
    int type = -1;             // blender type
    const PassDecl* pass = nullptr;
    std::vector<int> field_ids;
    std::vector<usph_field_view> views;
    std::vector<usph_field_extra> extras;  // parallel to views
    InstanceProperties properties;
    std::vector<float> set_weight;
  };
  std::vector<Emitter> emitters_;
  // Animated sets (animated_sets.cpp): their particles, ids first_id.., follow the animation.
  struct AnimatedSet {
    const Animation* animation = nullptr;
    uint32_t first_id = 0;
  };
  std::vector<AnimatedSet> animated_;
  void set_up_animated_sets();
  void move_animated_sets();  // to the animation at time_: positions and velocities
  uint64_t next_id_ = 0;
  uint64_t created_ = 0, removed_ = 0;
  int expired_ = -1;                     // the shared field `expired`, when a behavior declares it
  std::vector<uint32_t> survivors_;      // remove_expired: the kept particles, in order
};

}  // namespace usph::engine
