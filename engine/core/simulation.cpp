#include "simulation.hpp"

#include "cell_batches.hpp"
#include "cluster_passes.hpp"
#include "in_flight.hpp"
#include "places.hpp"
#include "spawn.hpp"
#include "time_step_fields.hpp"

#include <usph/standard_names.h>

#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <bit>
#include <utility>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <mutex>
#include <utility>

namespace usph::engine {
namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

// Particles per batch: small enough that a fused group's fields stay in cache between passes.
constexpr uint32_t kBlockSize = 512;

struct Extremes {
  float speed2 = 0;
  float acceleration2 = 0;
  int64_t bad = -1;  // index of a particle with a non-finite value
};

// USPH_NO_FUSING=1 runs every pass as a group of its own (to measure what fusing gains); read
// at each graph build.
bool fusing_requested() {
  const char* env = std::getenv("USPH_NO_FUSING");
  return env == nullptr || std::strcmp(env, "0") == 0;
}

// USPH_NO_SHARED_PACKING=1 has every cell-batch pass pack its own candidates (to measure what
// sharing gains, and to check it changes nothing); read when the simulation is made.
bool shared_packing_requested() {
  const char* env = std::getenv("USPH_NO_SHARED_PACKING");
  return env == nullptr || std::strcmp(env, "0") == 0;
}

void refuse_list_positions(const PassGraph& graph, bool lists_forced, const ParticleStore& particles,
                           const SceneDesc& scene);
bool lists_requested();

PeriodicDomain periodic_domain(const SceneDesc& scene) {
  PeriodicDomain domain;
  for (int a = 0; a < scene.dimension; ++a) {
    domain.periodic[a] = scene.periodic[a];
    domain.min[a] = static_cast<float>(scene.domain_min[a]);
    domain.max[a] = static_cast<float>(scene.domain_max[a]);
  }
  return domain;
}

}  // namespace

Simulation::Simulation(const SceneDesc& scene) : scene_(scene), share_candidates_(shared_packing_requested()) {
  refuse_field_clashes();
  for (const FieldInfo& f : standard_fields()) particles_.add_field(f);
  for (const auto& b : scene_.behaviors)
    for (const FieldInfo& f : b.type->fields) {
      try {
        particles_.add_field(f);
      } catch (const std::invalid_argument& e) {
        throw std::invalid_argument(fmt::format("{}:{}: {}", scene_.file.string(), b.pointer, e.what()));
      }
    }
  position_ = particles_.find(USPH_FIELD_POSITION);
  velocity_ = particles_.find(USPH_FIELD_VELOCITY);
  acceleration_ = particles_.find(USPH_FIELD_ACCELERATION);
  fixed_ = particles_.find(USPH_FIELD_FIXED);
  set_ = particles_.find(USPH_FIELD_SET);
  search_.set_periodic(periodic_domain(scene_));
  engine::spawn_particles(scene_, particles_);
  for (const auto& set : scene_.sets) set_names_.push_back(set.name.c_str());
  refresh_index_of_id();
  wrap_periodic_positions();
  check_overlaps();
  check_emitters_within_walls(scene_, particles_, scene_context("", "", 0.0));
  blender_ = std::make_unique<Blender>(scene_, particles_);
  check_tracks_select_particles();
  check_set_minimums();
  set_up_lifecycle();
  set_up_animated_sets();
  step_durations_.reserve(1 << 16);
  prepare();
}

// One column per field name: its declarations must agree (the field is shared, not merged).
void Simulation::refuse_field_clashes() const {
  std::vector<const BehaviorType*> types;
  for (const auto& b : scene_.behaviors)
    if (std::find(types.begin(), types.end(), b.type) == types.end()) types.push_back(b.type);
  try {
    check_field_declarations(types);
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(fmt::format("{}:/behaviors: {}", scene_.file.string(), e.what()));
  }
}

// Two sets sharing space put particles on top of each other, which no SPH force resolves.
// Sets of particles that take up no volume ("volume": 0: control particles) share space freely.
void Simulation::check_overlaps() {
  const float radius = static_cast<float>(0.5 * scene_.spacing);
  const unsigned dim = static_cast<unsigned>(scene_.dimension);
  const PositionArrays p{particles_.floats(position_, 0), particles_.floats(position_, 1), particles_.floats(position_, 2),
                         particles_.size()};
  NeighborSearch search;
  search.set_periodic(search_.periodic());
  search.compute_sort_order(p, radius, dim);
  search.build(p, radius, dim);
  const int32_t* set = particles_.ints(set_);
  for (uint32_t i = 0; i < particles_.size(); ++i)
    for (uint32_t k = search.offsets()[i]; k < search.offsets()[i + 1]; ++k) {
      const uint32_t j = search.indices()[k];
      if (set[i] == set[j]) continue;
      const auto& a = scene_.sets[set[i]];
      const auto& b = scene_.sets[set[j]];
      if (a.volume == 0 || b.volume == 0) continue;
      throw std::invalid_argument(fmt::format("{}:{}: particle set '{}' overlaps particle set '{}' near ({:.4g}, {:.4g}, {:.4g}); sets must not share space",
                                              scene_.file.string(), a.pointer, a.name, b.name, p.x[i], p.y[i], p.z[i]));
    }
}

// A track whose selection holds no particle at the start is most often a mistake (a region
// beside the particles, a field range in other units): the behavior would silently act on
// nothing — a pin holding nothing lets its sheet fall. Said for any behavior, since the engine
// cannot tell which ones are harmless so; a track on a set that starts empty (an emitter fills
// it) is exempt, and `may_start_empty` says particles are meant to arrive later.
void Simulation::check_tracks_select_particles() const {
  std::string found;
  for (std::size_t b = 0; b < scene_.behaviors.size(); ++b) {
    const BehaviorInstanceDesc& instance = scene_.behaviors[b];
    for (std::size_t k = 0; k < instance.tracks.size(); ++k) {
      const Track& track = instance.tracks[k];
      bool emitted = false;
      for (std::size_t s = 0; s < scene_.sets.size(); ++s)
        emitted = emitted || ((track.sets.empty() || track.sets[s]) && scene_.sets[s].shape == ShapeKind::none);
      if (track.may_start_empty || emitted || blender_->selects_any(static_cast<int>(b), k, particles_)) continue;
      std::string what;
      if (track.region != RegionShape::none) what = "its region holds";
      if (!track.where_field.empty()) what += std::string(what.empty() ? "its" : " and its") + " '" + track.where_field + "' range selects";
      found += fmt::format("{}{}:{}: behavior '{}' ({}): the track selects no particle at the start ({} none of the "
                           "particles of its sets); fix the selection, or give \"may_start_empty\": true if particles "
                           "arrive later",
                           found.empty() ? "" : "\n", scene_.file.string(), track.pointer, instance.name,
                           instance.type_id, what.empty() ? "its sets hold" : what);
    }
  }
  if (!found.empty()) throw std::invalid_argument(found);
}

// ABI 1.2: a behavior may declare the fewest particles it can act on in one set (an elastic
// solid of one particle has no neighbors to keep its shape with). Counted as its tracks select
// them at the start, in each set they name; a set that starts empty (an emitter fills it) and a
// set where they select none (check_tracks_select_particles says so when no set gives any) are
// not judged.
void Simulation::check_set_minimums() const {
  std::string found;
  for (std::size_t b = 0; b < scene_.behaviors.size(); ++b) {
    const BehaviorInstanceDesc& instance = scene_.behaviors[b];
    const uint32_t least = instance.type->min_set_particles;
    if (least <= 1) continue;
    const std::vector<uint32_t> counts = blender_->selected_per_set(static_cast<int>(b), particles_);
    for (std::size_t s = 0; s < scene_.sets.size(); ++s) {
      if (counts[s] == 0 || counts[s] >= least || scene_.sets[s].shape == ShapeKind::none) continue;
      const auto names = [s](const Track& t) { return t.sets.empty() || t.sets[s]; };
      const auto track = std::find_if(instance.tracks.begin(), instance.tracks.end(), names);
      found += fmt::format("{}{}:{}: behavior '{}' ({}) acts on {} particle{} of set '{}'; it needs at least {} in each "
                           "set it acts on (add particles to the set, or take it off the set)",
                           found.empty() ? "" : "\n", scene_.file.string(), track->pointer, instance.name,
                           instance.type_id, counts[s], counts[s] == 1 ? "" : "s", scene_.sets[s].name, least);
    }
  }
  if (!found.empty()) throw std::invalid_argument(found);
}

void Simulation::prepare() {
  sort_and_search();
  const auto start = Clock::now();
  evaluate_behaviors();
  times_.blending += seconds_since(start);
  // A newly active behavior may search farther than the lists just built.
  if (std::max(1.0f, graph_.max_radius_factor()) > searched_radius_factor_) sort_and_search();
  prepared_ = true;
}

// The re-sort at the start of a step need not move what that step zeroes before anything reads
// it: the acceleration and the accumulated shared fields (wall_volume, ...), and transient
// fields, which passes write before they read them within a step. Those are the
// accumulated fields that stay safe if the next graph no longer accumulates them: a shared
// field no active behavior writes goes back to its initial value. A behavior's own accumulated
// field keeps what it last accumulated when the behavior goes inactive, so it is moved.
void Simulation::mark_recomputed_fields() {
  std::vector<int> recomputed;
  for (const int field : accumulated_) {
    const bool shared = std::any_of(shared_fields().begin(), shared_fields().end(),
                                    [&](const SharedField& f) { return particles_.find(f.name) == field; });
    if (field == acceleration_ || shared) recomputed.push_back(field);
  }
  for (int field = 0; field < particles_.field_count(); ++field)
    if (particles_.info(field).transient) recomputed.push_back(field);  // a step's scratch
  particles_.set_recomputed(recomputed);
}

// A shared field no active behavior writes any more goes back to its initial value (see
// shared_fields()); other fields keep what an inactive behavior last wrote (state, such as a
// temperature).
void Simulation::reset_unwritten_shared_fields(const std::vector<const BehaviorType*>& active) {
  for (const SharedField& shared : shared_fields()) {
    const int field = particles_.find(shared.name);
    if (field < 0) continue;
    bool written = false;
    for (const BehaviorType* type : active)
      for (const PassDecl& pass : type->passes)
        for (const FieldAccess& a : pass.accesses)
          written = written || (a.field == shared.name && (a.access == USPH_WRITE || a.access == USPH_ACCUMULATE ||
                                                           a.access == USPH_READ_PREVIOUS_WRITE));
    if (!written) particles_.reset_to_initial(field);
  }
}

void Simulation::evaluate_behaviors() {
  blender_->evaluate(time_, particles_);
  std::vector<int>& active = active_scratch_;
  active.clear();
  for (int t = 0; t < blender_->type_count(); ++t)
    if (blender_->active(t) || type_pending_fall(t)) active.push_back(t);
  if (graph_built_ && active == scheduled_types_) return;
  // The active set changed: rebuild the graph (rare; allocation is fine here), keeping what its
  // passes have cost so far for the statistics.
  if (graph_built_)
    for (std::size_t n = 0; n < graph_.nodes().size(); ++n) replaced_pass_seconds_[pass_name(n)] += pass_seconds_[n];
  std::vector<const BehaviorType*> types;
  for (int t : active) types.push_back(&blender_->type(t));
  try {
    graph_ = PassGraph::build(types, particles_, fusing_requested());
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(fmt::format("{}:/behaviors: {}", scene_.file.string(), e.what()));
  }
  if (scene_.any_periodic()) refuse_list_positions(graph_, lists_requested(), particles_, scene_);
  scheduled_types_ = active;
  graph_built_ = true;
  reset_unwritten_shared_fields(types);
  ++graph_builds_;
  accumulated_ = graph_.accumulated_fields();
  if (std::find(accumulated_.begin(), accumulated_.end(), acceleration_) == accumulated_.end())
    accumulated_.push_back(acceleration_);
  mark_recomputed_fields();
  const std::size_t nodes = graph_.nodes().size();
  contexts_.assign(nodes, usph_pass_context{});
  field_views_.assign(nodes, {});
  field_extras_.assign(nodes, {});
  pass_seconds_.assign(nodes, 0.0);
  group_seconds_.assign(graph_.groups().size(), 0.0);
  graph_steps_ = 0;
  group_longest_ns_.assign(graph_.groups().size(), 0);
  pass_times_.reset(nodes);
  for (std::size_t n = 0; n < nodes; ++n) {
    const GraphNode& node = graph_.nodes()[n];
    for (std::size_t k = 0; k < node.field_ids.size(); ++k) {
      usph_field_view view{};
      view.struct_size = sizeof(usph_field_view);
      view.type = particles_.info(node.field_ids[k]).type;
      view.access = node.pass->accesses[k].access;
      view.name = node.pass->accesses[k].field.c_str();
      field_views_[n].push_back(view);
      const FieldInfo& info = particles_.info(node.field_ids[k]);
      field_extras_[n].push_back({info.components, info.capacity, {nullptr, nullptr, nullptr}});
    }
  }
  field_extras_.assign(nodes, {});
  for (std::size_t n = 0; n < nodes; ++n)
    for (const int field : graph_.nodes()[n].field_ids) {
      const FieldInfo& info = particles_.info(field);
      usph_field_extra extra{};
      extra.components = info.type == USPH_FIELD_VEC3 ? 3 : info.type == USPH_FIELD_FLOAT || info.type == USPH_FIELD_INT ? 1 : info.components;
      extra.capacity = info.type == USPH_FIELD_LIST ? info.capacity : 1;
      field_extras_[n].push_back(extra);
    }
  prepare_iterations();
  spdlog::debug("pass graph rebuilt: {} passes in {} groups", nodes, graph_.groups().size());
}

namespace {

// Neighbor data a graph needs: lists (a neighbor pass without cell batches) and cells.
struct NeighborNeeds {
  bool lists = false;
  bool cells = false;
};

// USPH_NEIGHBOR_LISTS=1 gives every neighbor pass lists (to compare the two paths); read at
// each sort.
bool lists_requested() {
  const char* env = std::getenv("USPH_NEIGHBOR_LISTS");
  return env != nullptr && std::strcmp(env, "0") != 0;
}

// Passes on weight transitions take neighbor lists (Simulation::run_transition_group).
bool takes_cells(const GraphNode& node, bool lists_forced) {
  return node.pass->kind == USPH_PASS_NEIGHBOR && (node.pass->flags & USPH_PASS_CELL_BATCHES) != 0 && !lists_forced &&
         !runs_on_transitions(*node.pass);
}

// Passes on weight transitions need lists only on the steps that have a transition for them
// (Simulation::transition_lists_needed).
NeighborNeeds neighbor_needs(const PassGraph& graph, bool lists_forced) {
  NeighborNeeds needs;
  for (const GraphNode& node : graph.nodes())
    if (node.pass->kind == USPH_PASS_NEIGHBOR && !runs_on_transitions(*node.pass) && node.pass->radius_property.empty())
      (takes_cells(node, lists_forced) ? needs.cells : needs.lists) = true;
    else if (!node.pass->connect_field.empty())  // ABI 1.4: connected pieces come from the lists
      needs.lists = true;
  return needs;
}

// Lists hold indices, not images: a pass that takes them and computes x_i - x_j would use the
// far copy across a periodic face, so periodic scenes refuse it (cell batches shift positions).
void refuse_list_positions(const PassGraph& graph, bool lists_forced, const ParticleStore& particles,
                           const SceneDesc& scene) {
  const int position = particles.find(USPH_FIELD_POSITION);
  for (const GraphNode& node : graph.nodes()) {
    if (node.pass->kind != USPH_PASS_NEIGHBOR || takes_cells(node, lists_forced)) continue;
    for (std::size_t k = 0; k < node.field_ids.size(); ++k)
      if (node.field_ids[k] == position && node.pass->accesses[k].access == USPH_READ_NEIGHBORS)
        throw std::invalid_argument(fmt::format(
            "{}:/periodic: pass '{}' of behavior '{}' reads neighbors' positions from neighbor lists, which are not "
            "shifted to periodic images; periodic scenes need passes with cell batches{}",
            scene.file.string(), node.pass->name, node.type->id,
            lists_forced ? " (unset USPH_NEIGHBOR_LISTS)" : ""));
  }
}

// Builds what is needed and missing on storage sorted at `radius`; lists first, as building
// them reuses the cell arrays.
void build_neighbor_data(NeighborSearch& search, ParticleStore& particles, int position, float radius,
                         unsigned dimension, NeighborNeeds needs, bool& lists_built, bool& cells_built) {
  const PositionArrays sorted{particles.floats(position, 0), particles.floats(position, 1),
                              particles.floats(position, 2), particles.size()};
  if (needs.lists && !lists_built) {
    search.build(sorted, radius, dimension);
    lists_built = true;
    cells_built = false;
  }
  if (needs.cells && !cells_built) {
    search.build_cells(sorted, radius, dimension);
    cells_built = true;
  }
}

}  // namespace

// Sorted by cells of the search radius, so the cells of the lists and of cell batches are the
// sort's own; builds the lists and cells the current graph needs (prepare_contexts builds what
// a newer graph needs).
void Simulation::sort_and_search() {
  const auto start = Clock::now();
  const PositionArrays positions{particles_.floats(position_, 0), particles_.floats(position_, 1),
                                 particles_.floats(position_, 2), particles_.size()};
  const float factor = std::max(1.0f, graph_.max_radius_factor());
  const float radius = static_cast<float>(scene_.support_radius()) * factor;
  const unsigned dim = static_cast<unsigned>(scene_.dimension);
  try {
    search_.compute_sort_order(positions, radius, dim);
  } catch (const std::invalid_argument& e) {  // a period below twice a behavior's wider search radius
    throw std::invalid_argument(fmt::format("{}:/domain: {}", scene_.file.string(), e.what()));
  }
  particles_.permute(search_.sort_order());
  scatter_index_of_id();
  searched_radius_factor_ = factor;
  lists_built_ = cells_built_ = false;
  lists_forced_ = lists_requested();
  build_neighbor_data(search_, particles_, position_, radius, dim, neighbor_needs(graph_, lists_forced_), lists_built_,
                      cells_built_);
  times_.neighbor_search += seconds_since(start);
}

void Simulation::prepare_contexts(double dt) {
  allocate_previous_values();
  for (std::size_t n = 0; n < contexts_.size(); ++n) {
    const GraphNode& node = graph_.nodes()[n];
    const int type = scheduled_types_[node.slot];
    for (std::size_t k = 0; k < node.field_ids.size(); ++k) {
      const int arrays = ParticleStore::arrays(particles_.info(node.field_ids[k]).type);
      for (int c = 0; c < 3; ++c) field_views_[n][k].data[c] = c < arrays ? particles_.data(node.field_ids[k], c) : nullptr;
    }
    usph_pass_context& ctx = contexts_[n];
    ctx = scene_context(blender_->type(type).id.c_str(), node.pass->name.c_str(), dt);
    ctx.fields = field_views_[n].data();
    ctx.field_count = static_cast<uint32_t>(field_views_[n].size());
    ctx.properties = blender_->property_views(type).data();
    ctx.property_count = static_cast<uint32_t>(blender_->property_views(type).size());
    ctx.weight = blender_->weight_data(type);
    ctx.weight_stride = blender_->weight_stride(type);
    ctx.transition = runs_on_transitions(*node.pass) ? transitions_[transition_slot_[type]].transition.data() : nullptr;
    ctx.field_extras = field_extras_[n].data();
  }

  // The neighbor data of a graph newer than the sort, and lists for this step's transitions.
  NeighborNeeds needs = neighbor_needs(graph_, lists_forced_);
  needs.lists = needs.lists || transition_lists_needed();
  if ((needs.lists && !lists_built_) || (needs.cells && !cells_built_)) {
    const auto start = Clock::now();
    build_neighbor_data(search_, particles_, position_, static_cast<float>(scene_.support_radius()) * searched_radius_factor_,
                        static_cast<unsigned>(scene_.dimension), needs, lists_built_, cells_built_);
    times_.neighbor_search += seconds_since(start);
  }
  build_own_lists();
  if (!cells_built_) return;

  // Cell batches: per cell-batch pass, the arrays its candidates are packed from.
  const std::size_t nodes = contexts_.size();
  packing_.resize(nodes);
  std::size_t most_fields = 0;
  cell_pass_.assign(nodes, 0);
  for (std::size_t n = 0; n < nodes; ++n) {
    packing_[n].sources.clear();
    packing_[n].columns.clear();
    most_fields = std::max(most_fields, field_views_[n].size());
    cell_pass_[n] = takes_cells(graph_.nodes()[n], lists_forced_);
    if (cell_pass_[n]) plan_candidate_packing(graph_.nodes()[n], field_views_[n], particles_, contexts_[n], packing_[n]);
  }
  if (share_candidates_) shared_candidates_.plan(graph_, packing_, cell_pass_);
  const auto threads = static_cast<std::size_t>(tbb::this_task_arena::max_concurrency());
  if (candidate_views_.size() < threads) candidate_views_.resize(threads);
  for (auto& views : candidate_views_) views.resize(std::max(views.size(), most_fields));
  if (full_nodes_.size() < threads) full_nodes_.resize(threads);
  for (auto& full : full_nodes_) full.reserve(nodes);

  // On which cells each scheduled type has weight.
  const std::size_t types = scheduled_types_.size();
  cell_active_.resize(std::size_t{search_.cell_count()} * types);
  for (std::size_t slot = 0; slot < types; ++slot)
    mark_active_cells(search_, blender_->weight_data(scheduled_types_[slot]),
                      blender_->weight_stride(scheduled_types_[slot]), &cell_active_[slot], types);
}

double Simulation::behavior_step_bound(int type) const {
  const BehaviorType& behavior = blender_->type(type);
  if (!behavior.time_step_bound) return 0;
  usph_pass_context ctx = scene_context(behavior.id.c_str(), "time_step_bound", 0.0);
  ctx.properties = blender_->property_views(type).data();
  ctx.property_count = static_cast<uint32_t>(blender_->property_views(type).size());
  ctx.weight = blender_->weight_data(type);
  ctx.weight_stride = blender_->weight_stride(type);
  give_time_step_fields(behavior, particles_, ctx, bound_field_views_, bound_field_extras_);
  InFlightSlot& running = in_flight().engine_slot();
  InFlight::enter(running, &behavior, "time_step_bound", 0, 0, steady_now_ns());
  const double bound = behavior.time_step_bound(&ctx);
  InFlight::leave(running);
  // NaN is an error (the SDK returns it when the bound throws): no bound would let the run explode.
  if (std::isnan(bound)) {
    std::vector<std::string> instances;
    for (const auto& b : scene_.behaviors)
      if (b.type == &behavior) instances.push_back(fmt::format("{}:{}", scene_.file.string(), b.pointer));
    throw SimulationError(fmt::format("step {} at t = {:.6g} s: the time-step bound of behavior '{}' (plugin '{}' {}, {}; {}) failed: "
                                      "it returned NaN (an SDK plugin's bound threw an exception, whose message the C signature cannot carry)",
                                      steps_, time_, behavior.id, behavior.plugin->name, behavior.plugin->version,
                                      behavior.plugin->file.string(), fmt::join(instances, ", ")));
  }
  return bound;
}

// The members of a context that are the scene's and the step's, not a pass's.
usph_pass_context Simulation::scene_context(const char* behavior_id, const char* pass_name, double dt) const {
  usph_pass_context ctx{};
  ctx.struct_size = sizeof(usph_pass_context);
  ctx.dimension = static_cast<uint32_t>(scene_.dimension);
  ctx.kernel = scene_.kernel;
  ctx.particle_count = particles_.size();
  ctx.time = time_;
  ctx.dt = dt;
  ctx.support_radius = static_cast<float>(scene_.support_radius());
  ctx.particle_spacing = static_cast<float>(scene_.spacing);
  ctx.behavior_id = behavior_id;
  ctx.pass_name = pass_name;
  ctx.step = steps_;
  ctx.seed = scene_.seed;
  ctx.index_of_id = index_of_id_.data();
  ctx.id_count = static_cast<uint32_t>(index_of_id_.size());
  ctx.set_names = set_names_.data();
  ctx.set_count = static_cast<uint32_t>(set_names_.size());
  return ctx;
}

Simulation::StepBound Simulation::smallest_step_bound() const {
  StepBound smallest;
  for (int type : scheduled_types_) {
    if (!blender_->active(type)) continue;  // scheduled for its fall passes only
    const double bound = behavior_step_bound(type);
    if (bound > 0 && (smallest.type < 0 || bound < smallest.value)) smallest = {bound, type};
  }
  return smallest;
}

namespace {

// x rounded down to three significant digits, so a step of the printed value is stable too.
double round_down(double x) {
  const int exponent = static_cast<int>(std::floor(std::log10(x))) - 2;
  const double unit = std::pow(10.0, -exponent);  // 10^-exponent is exact for the usual steps
  double rounded = std::floor(x * unit) / unit;
  if (rounded > x) rounded = (std::floor(x * unit) - 1) / unit;
  return rounded;
}

}  // namespace

// "scene.json:/time/fixed_step: 0.002 s is above the stable step 0.000666 s of behavior
// 'water' (fluid, /behaviors/1); use a step <= 0.000666 s or --force": the instances of the
// bounding type that have weight now (the bound follows their blended properties).
std::string Simulation::unstable_step_message(const StepBound& bound) const {
  std::vector<std::string> instances;
  for (std::size_t k = 0; k < scene_.behaviors.size(); ++k) {
    const auto& b = scene_.behaviors[k];
    if (b.type != &blender_->type(bound.type)) continue;
    const float* w = particles_.floats(blender_->weight_field(static_cast<int>(k)));
    if (std::any_of(w, w + particles_.size(), [](float x) { return x > 0; }))
      instances.push_back(fmt::format("'{}' ({}, {})", b.name, b.type_id, b.pointer));
  }
  const double stable = round_down(bound.value);
  return fmt::format("{}:/time/fixed_step: {} s is above the stable step {:.3g} s of behavior {}{}; use a step <= {:.3g} s or --force",
                     scene_.file.string(), scene_.fixed_step, stable, fmt::join(instances, ", blended with "),
                     steps_ > 0 ? fmt::format(" at t = {:.6g} s (step {})", time_, steps_) : std::string(), stable);
}

std::optional<std::string> Simulation::unstable_fixed_step() const {
  const StepBound bound = smallest_step_bound();  // throws SimulationError for a bound that fails
  if (scene_.fixed_step <= 0) return std::nullopt;
  if (bound.type < 0 || scene_.fixed_step <= bound.value) return std::nullopt;
  return unstable_step_message(bound);
}

double Simulation::choose_time_step() {
  // Every step: the bounds follow the blended properties, which keys change.
  const StepBound bound = smallest_step_bound();
  if (scene_.fixed_step > 0) {
    if (bound.type >= 0 && scene_.fixed_step > bound.value) {
      if (!allow_unstable_step_) throw SimulationError(unstable_step_message(bound));
      ++forced_unstable_steps_;
      const std::string& id = blender_->type(bound.type).id;
      if (std::find(warned_types_.begin(), warned_types_.end(), id) == warned_types_.end()) {  // once per type
        warned_types_.push_back(id);
        stability_warnings_.push_back(unstable_step_message(bound));
        spdlog::warn("{} (--force: running anyway)", stability_warnings_.back());
      }
    }
    return scene_.fixed_step;
  }
  double dt = scene_.max_step;
  const double spacing = scene_.spacing;
  if (max_speed_ > 0) dt = std::min(dt, scene_.cfl * spacing / max_speed_);
  if (max_acceleration_ > 0) dt = std::min(dt, scene_.cfl * std::sqrt(spacing / max_acceleration_));
  if (bound.type >= 0) dt = std::min(dt, bound.value);
  if (step_limit_time_ > time_) {
    const double remaining = step_limit_time_ - time_;
    // Land on the limit exactly; stretch by up to 1% rather than leave a sliver of a step.
    if (dt >= remaining * 0.99) dt = remaining;
    else if (dt > remaining * 0.5) dt = remaining * 0.5;
  }
  return dt;
}

// Names the scene's instances of the pass's behavior type, whose properties the pass was
// given, so an error about a property value leads to its place in the scene file.
void Simulation::fail_pass(const GraphNode& node, const std::string& message) const {
  std::vector<std::string> instances;
  for (const auto& b : scene_.behaviors)
    if (b.type == node.type) instances.push_back(fmt::format("{}:{}", scene_.file.string(), b.pointer));
  throw SimulationError(fmt::format("step {} at t = {:.6g} s: pass '{}' of behavior '{}' (plugin '{}' {}, {}; {}) failed: {}",
                                    steps_, time_, node.pass->name, node.type->id, node.type->plugin->name,
                                    node.type->plugin->version, node.type->plugin->file.string(),
                                    fmt::join(instances, ", "), message));
}

void Simulation::run_group(const PassGroup& group) {
  std::mutex error_mutex;
  std::string error;
  int error_node = -1;
  const uint32_t n = particles_.size();
  if (cells_built_) {
    // Blocks of whole cells (so cell-batch passes see every cell entire) on which some pass of
    // the group has weight; each pass is called only on the blocks where its type has weight,
    // and gets candidates only for the cells where it has.
    const std::size_t types = scheduled_types_.size();
    group_slots_.assign(types, 0);  // the group's behavior slots (no allocation once grown)
    for (int node : group.nodes) group_slots_[graph_.nodes()[node].slot] = 1;
    split_cell_blocks(search_, cell_active_.data(), types, group_slots_.data(), kCellBlockSlots, blocks_);
    const uint32_t* start = search_.cell_starts();
    const auto block_count = static_cast<uint32_t>(blocks_.size() / 2);
    // The group's place in the graph: its shared candidates (a checked run's one-pass groups pack alone).
    const PassGroup* groups = graph_.groups().data();
    const bool shared = share_candidates_ && std::less_equal<>()(groups, &group) &&
                        std::less<>()(&group, groups + graph_.groups().size());
    const std::size_t group_index = shared ? static_cast<std::size_t>(&group - groups) : 0;
    for (int node : group.nodes)
      if (cell_pass_[node]) pack_uniform_as_constants(packing_[node].sources, packing_[node].arrays, n);
    if (shared) shared_candidates_.pack_uniform_as_constants(group_index, n);
    // Isolated: a worker waiting inside a pass's own parallel loop runs only that loop's tasks,
    // never another block of this group, which would reuse the thread's candidate scratch.
    const auto body = [&](const tbb::blocked_range<uint32_t>& r) { tbb::this_task_arena::isolate([&] {
      const auto thread = static_cast<std::size_t>(tbb::this_task_arena::current_thread_index());
      std::vector<usph_field_view>& views = candidate_views_[thread];
      std::vector<int>& full = full_nodes_[thread];
      InFlightSlot& running = in_flight().slot(thread);
      char text[512] = {0};
      usph_message message{sizeof(usph_message), sizeof(text), text};
      for (uint32_t b = r.begin(); b < r.end(); ++b) {
        const uint32_t first = blocks_[2 * b], last = blocks_[2 * b + 1];
        // The cell-batch passes with weight on every cell of the block share one packing.
        full.clear();
        if (shared)
          for (int node : group.nodes)
            if (cell_pass_[node] && all_cells_active(&cell_active_[graph_.nodes()[node].slot], types, first, last))
              full.push_back(node);
        if (!full.empty()) {  // timed as the first sharing pass's, as its own packing would be
          const auto pack_start = Clock::now();
          shared_candidates_.pack_block(search_, group_index, full, packing_, first, last);
          pass_times_.add_since(full.front(), pack_start);
        }
        for (int node : group.nodes) {
          const GraphNode& graph_node = graph_.nodes()[node];
          double* reduction = batch_reduction(node, b);
          if (!any_cell_active(&cell_active_[graph_node.slot], types, first, last)) continue;
          const auto pass_start = Clock::now();
          usph_batch batch{};
          batch.struct_size = sizeof(usph_batch);
          batch.begin = start[first];
          batch.end = start[last];
          batch.cluster_id = -1;
          if (std::find(full.begin(), full.end(), node) != full.end()) {
            batch = shared_candidates_.batch(search_, packing_[node], field_views_[node], views.data());
          } else if (cell_pass_[node]) {
            // Cells where the pass's type has no weight need no candidates (it skips their particles).
            batch = cell_batch(search_, first, last, packing_[node], field_views_[node], views.data(),
                               &cell_active_[graph_node.slot], types);
          } else if (!graph_node.pass->radius_property.empty()) {
            batch.neighbor_offsets = own_lists_[node].offsets();
            batch.neighbor_indices = own_lists_[node].indices();
          } else if (lists_built_) {
            batch.neighbor_offsets = search_.offsets();
            batch.neighbor_indices = search_.indices();
          }
          batch.reduction = reduction;
          InFlight::enter(running, graph_node.type, graph_node.pass->name.c_str(), batch.begin, batch.end,
                          pass_start.time_since_epoch().count());
          const uint32_t status = graph_node.pass->run(&contexts_[node], &batch, &message);
          InFlight::leave(running);
          if (watch_batches_) watch_batch(node, batch.begin, batch.end);
          pass_times_.add_since(node, pass_start);
          if (status != USPH_OK) {
            std::lock_guard lock(error_mutex);
            if (error_node < 0) error_node = node, error = text[0] ? text : "unspecified error";
            return;
          }
        }
      }
    }); };
    count_reduction_batches(group, block_count);
    // The auto partitioner: measured as fast as simple and affinity, static slower (README).
    tbb::parallel_for(tbb::blocked_range<uint32_t>(0, block_count, 1), body);
    if (error_node >= 0) fail_pass(graph_.nodes()[error_node], error);
    return;
  }
  // Batches of kBlockSize particles, numbered, so reductions add up in batch order.
  const uint32_t batches = (n + kBlockSize - 1) / kBlockSize;
  count_reduction_batches(group, batches);
  tbb::parallel_for(tbb::blocked_range<uint32_t>(0, batches, 1), [&](const tbb::blocked_range<uint32_t>& r) { tbb::this_task_arena::isolate([&] {
    InFlightSlot& running = in_flight().thread_slot();
    char text[512] = {0};
    usph_message message{sizeof(usph_message), sizeof(text), text};
    for (uint32_t b = r.begin(); b < r.end(); ++b) {
      usph_batch batch{};
      batch.struct_size = sizeof(usph_batch);
      batch.begin = b * kBlockSize;
      batch.end = std::min(n, batch.begin + kBlockSize);
      batch.neighbor_offsets = search_.offsets();
      batch.neighbor_indices = search_.indices();
      batch.cluster_id = -1;
      for (int node : group.nodes) {
        if (!blender_->active(scheduled_types_[graph_.nodes()[node].slot])) continue;  // only its fall passes run
        batch.reduction = batch_reduction(node, b);
        const auto start = Clock::now();
        const GraphNode& graph_node = graph_.nodes()[node];
        const bool own = !graph_node.pass->radius_property.empty();
        batch.neighbor_offsets = own ? own_lists_[node].offsets() : search_.offsets();
        batch.neighbor_indices = own ? own_lists_[node].indices() : search_.indices();
        InFlight::enter(running, graph_node.type, graph_node.pass->name.c_str(), batch.begin, batch.end,
                        start.time_since_epoch().count());
        const uint32_t status = graph_node.pass->run(&contexts_[node], &batch, &message);
        InFlight::leave(running);
        if (watch_batches_) watch_batch(node, batch.begin, batch.end);
        pass_times_.add_since(node, start);
        if (status != USPH_OK) {
          std::lock_guard lock(error_mutex);
          if (error_node < 0) error_node = node, error = text[0] ? text : "unspecified error";
          return;
        }
      }
    }
  }); });
  if (error_node >= 0) fail_pass(graph_.nodes()[error_node], error);
}

void Simulation::run_cluster_group(const PassGroup& group) {
  const int node_index = group.nodes.front();
  const GraphNode& node = graph_.nodes()[node_index];
  const bool active = blender_->active(scheduled_types_[node.slot]);  // else scheduled for its fall passes only
  if (active && !node.pass->connect_field.empty()) label_pieces(*node.pass);
  cluster_membership_.build(particles_.ints(particles_.find(node.pass->cluster_field)), particles_.size());
  if (!active) return;
  const auto start = Clock::now();
  InFlightSlot& running = in_flight().engine_slot();  // the pass's clusters, all of them
  InFlight::enter(running, node.type, node.pass->name.c_str(), 0, 0, start.time_since_epoch().count());
  const auto failure = run_cluster_pass(*node.pass, contexts_[node_index], cluster_membership_, cluster_scratch_,
                                        cluster_state_of(node));
  InFlight::leave(running);
  pass_times_.add_since(node_index, start);
  if (failure) fail_pass(node, fmt::format("{}: {}", failure->batch, failure->message));
}

// ABI 1.4: the pass's clusters are the connected pieces of its connect field, on this step's
// lists (positions have not moved since they were built).
void Simulation::label_pieces(const PassDecl& pass) {
  const auto start = Clock::now();
  PieceInput in;
  in.offsets = search_.offsets();
  in.indices = search_.indices();
  in.positions = {particles_.floats(position_, 0), particles_.floats(position_, 1), particles_.floats(position_, 2),
                  particles_.size()};
  in.dimension = static_cast<unsigned>(scene_.dimension);
  in.periodic = &search_.periodic();
  in.radius = static_cast<float>(scene_.support_radius()) * pass.radius_factor;
  in.flag = std::as_const(particles_).ints(particles_.find(pass.connect_field));
  in.id = std::as_const(particles_).ints(particles_.find(USPH_FIELD_ID));
  label_connected_pieces(in, particles_.ints(particles_.find(pass.cluster_field)), piece_scratch_);
  times_.neighbor_search += seconds_since(start);
}

// The pass's persistent state, made (empty) the first time the pass runs; NULL without state.
ClusterState* Simulation::cluster_state_of(const GraphNode& node) {
  if (node.pass->cluster_state_count == 0) return nullptr;
  const std::string& id = node.type->id;
  for (ClusterState& state : cluster_states_)  // "id.name", compared without building it (no allocation)
    if (state.pass.size() == id.size() + 1 + node.pass->name.size() && state.pass.starts_with(id) &&
        state.pass[id.size()] == '.' && state.pass.ends_with(node.pass->name)) {
      if (state.doubles != node.pass->cluster_state_count)  // a checkpoint of another declaration
        throw SimulationError(fmt::format("pass '{}' of behavior '{}' keeps {} doubles of cluster state; the restored state has {}",
                                          node.pass->name, id, node.pass->cluster_state_count, state.doubles));
      return &state;
    }
  ClusterState& state = cluster_states_.emplace_back();
  state.pass = cluster_state_key(id, *node.pass);
  state.doubles = node.pass->cluster_state_count;
  return &state;
}

void Simulation::restore_cluster_states(std::vector<ClusterState> states) { cluster_states_ = std::move(states); }

// ---- previous values and iterations (ABI 1.1) ----------------------------------------------

// Buffers for the fields some pass reads as previous values, grown to the particle count (no
// allocation once grown), and the pointers the passes' field extras hand out.
void Simulation::allocate_previous_values() {
  const std::vector<int>& fields = graph_.previous_fields();
  if (fields.empty()) return;
  previous_.resize(static_cast<std::size_t>(particles_.field_count()));
  for (const int field : fields)
    for (int c = 0; c < 3; ++c) {
      const std::size_t words = ParticleStore::column_bytes(particles_.info(field), c, particles_.size()) / 4;
      if (previous_[field][c].size() < words) previous_[field][c].resize(words);
    }
  for (std::size_t n = 0; n < field_extras_.size(); ++n) {
    const GraphNode& node = graph_.nodes()[n];
    for (std::size_t k = 0; k < node.field_ids.size(); ++k) {
      if (node.pass->accesses[k].access != USPH_READ_PREVIOUS_WRITE) continue;
      for (int c = 0; c < 3; ++c)
        field_extras_[n][k].previous[c] = previous_[node.field_ids[k]][c].empty() ? nullptr : previous_[node.field_ids[k]][c].data();
    }
  }
}

// The values when the group begins: after every pass before it, before any of its own.
void Simulation::copy_previous_values(const PassGroup& group) {
  for (const int field : group.previous_fields)
    for (int c = 0; c < 3; ++c) {
      const std::size_t bytes = ParticleStore::column_bytes(particles_.info(field), c, particles_.size());
      if (bytes) std::memcpy(previous_[field][c].data(), std::as_const(particles_).data(field, c), bytes);
    }
}

void Simulation::run_groups(std::size_t first, std::size_t end) {
  for (std::size_t g = first; g < end; ++g) {
    const PassGroup& group = graph_.groups()[g];
    const auto group_start = Clock::now();
    in_flight().enter_group(group_start.time_since_epoch().count(), group_longest_ns_[g], steps_);
    copy_previous_values(group);
    if (group.transition) run_transition_group(group);
    else if (debug_) run_group_checked(group);
    else if (group.cluster) run_cluster_group(group);
    else run_group(group);
    const double took = seconds_since(group_start);
    group_seconds_[g] += took;
    group_longest_ns_[g] = std::max(group_longest_ns_[g], static_cast<int64_t>(1e9 * took));
  }
}

// Statistics slots kept by behavior and iteration name, so they survive graph rebuilds.
void Simulation::prepare_iterations() {
  reduction_partials_.resize(graph_.nodes().size());
  reduction_batches_.assign(graph_.nodes().size(), 0);
  iteration_stats_slot_.clear();
  for (const GraphIteration& it : graph_.iterations()) {
    auto slot = std::find_if(iteration_stats_.begin(), iteration_stats_.end(), [&](const IterationStats& s) {
      return s.behavior == it.type->id && s.iteration == it.decl->name;
    });
    if (slot == iteration_stats_.end()) {
      iteration_stats_.push_back({it.type->id, it.decl->name});
      slot = iteration_stats_.end() - 1;
    }
    iteration_stats_slot_.push_back(static_cast<std::size_t>(slot - iteration_stats_.begin()));
  }
}

void Simulation::count_reduction_batches(const PassGroup& group, uint32_t batches) {
  if (group.iteration < 0) return;
  const uint32_t doubles = graph_.iterations()[group.iteration].decl->reduction_count;
  for (const int node : group.nodes) {
    if (reduction_partials_[node].size() < std::size_t{batches} * doubles) reduction_partials_[node].resize(std::size_t{batches} * doubles);
    reduction_batches_[node] = batches;
  }
}

// The zeroed reduction of batch `batch` of an iteration's pass; NULL for other passes.
double* Simulation::batch_reduction(int node, uint32_t batch) {
  const int it = graph_.nodes()[node].iteration;
  if (it < 0) return nullptr;
  const uint32_t doubles = graph_.iterations()[it].decl->reduction_count;
  double* reduction = reduction_partials_[node].data() + std::size_t{batch} * doubles;
  std::fill_n(reduction, doubles, 0.0);
  return reduction;
}

// The declared maximum, or the int property's largest value on the particles the behavior is on.
uint32_t Simulation::iteration_max_rounds(const GraphIteration& iteration) const {
  const IterationDecl& decl = *iteration.decl;
  if (decl.max_rounds_property.empty()) return decl.max_rounds;
  const int type = scheduled_types_[iteration.slot];
  const usph_property_view& view = blender_->property_views(type)[iteration.type->find_property(decl.max_rounds_property)];
  const auto* value = static_cast<const int32_t*>(view.data);
  const float* weight = blender_->weight_data(type);
  const uint32_t weight_stride = blender_->weight_stride(type);
  int32_t most = 0;
  const uint32_t count = view.stride ? particles_.size() : 1;
  for (uint32_t i = 0; i < count; ++i)
    if (!view.stride || weight[i * weight_stride] > 0.0f) most = std::max(most, value[i]);
  return std::max<uint32_t>(decl.min_rounds, static_cast<uint32_t>(std::max(most, 1)));
}

// Rounds of the iteration's groups until `converged` says so (from min_rounds on) or the
// maximum; the batches' reductions are summed in pass and batch order (the same bits for any
// thread count).
void Simulation::run_iteration(std::size_t index) {
  const GraphIteration& it = graph_.iterations()[index];
  const IterationDecl& decl = *it.decl;
  const uint32_t most = iteration_max_rounds(it);
  usph_pass_context context = contexts_[it.nodes.front()];
  context.pass_name = decl.name.c_str();
  reduction_sum_.resize(decl.reduction_count);
  uint32_t round = 0;
  bool converged = false;
  while (!converged && round < most) {
    ++round;
    for (const int node : it.nodes) contexts_[node].round = round;
    run_groups(it.first_group, it.end_group);
    std::fill(reduction_sum_.begin(), reduction_sum_.end(), 0.0);
    for (const int node : it.nodes)
      for (uint32_t b = 0; b < reduction_batches_[node]; ++b)
        for (uint32_t k = 0; k < decl.reduction_count; ++k)
          reduction_sum_[k] += reduction_partials_[node][std::size_t{b} * decl.reduction_count + k];
    context.round = round;
    InFlightSlot& running = in_flight().engine_slot();
    InFlight::enter(running, it.type, "converged", 0, 0, steady_now_ns());
    converged = decl.converged(&context, reduction_sum_.data(), round) != 0 && round >= decl.min_rounds;
    InFlight::leave(running);
  }
  IterationStats& stats = iteration_stats_[iteration_stats_slot_[index]];
  ++stats.steps;
  stats.rounds += round;
  stats.most_rounds = std::max(stats.most_rounds, round);
  if (!converged) ++stats.unconverged_steps;
}

// Branch free, eight lanes of extremes at a time, so the compiler vectorizes it; a non-finite
// value (NaN or Inf, which a product by zero turns into NaN) sends the block to a scalar rescan.
void Simulation::integrate_velocities(double dt) {
  const float h = static_cast<float>(dt);
  float* v[3] = {particles_.floats(velocity_, 0), particles_.floats(velocity_, 1), particles_.floats(velocity_, 2)};
  const float* a[3] = {particles_.floats(acceleration_, 0), particles_.floats(acceleration_, 1),
                       particles_.floats(acceleration_, 2)};
  const int32_t* fixed = particles_.ints(fixed_);
  constexpr uint32_t kLanes = 8;
  const Extremes extremes = tbb::parallel_reduce(
      tbb::blocked_range<uint32_t>(0, particles_.size(), 4096), Extremes{},
      [&](const tbb::blocked_range<uint32_t>& r, Extremes e) {
        float speed2[kLanes] = {}, acceleration2[kLanes] = {}, poison[kLanes] = {};
        const auto update = [&](uint32_t i, uint32_t lane) {
          const bool moving = fixed[i] == 0;
          const float ax = moving ? a[0][i] : 0.0f, ay = moving ? a[1][i] : 0.0f, az = moving ? a[2][i] : 0.0f;
          const float vx = v[0][i] + h * ax, vy = v[1][i] + h * ay, vz = v[2][i] + h * az;
          v[0][i] = vx, v[1][i] = vy, v[2][i] = vz;
          const float a2 = ax * ax + ay * ay + az * az;
          const float v2 = moving ? vx * vx + vy * vy + vz * vz : 0.0f;
          poison[lane] += (a2 + v2) * 0.0f;
          speed2[lane] = v2 > speed2[lane] ? v2 : speed2[lane];
          acceleration2[lane] = a2 > acceleration2[lane] ? a2 : acceleration2[lane];
        };
        uint32_t i = r.begin();
        for (; i + kLanes <= r.end(); i += kLanes)
          for (uint32_t lane = 0; lane < kLanes; ++lane) update(i + lane, lane);
        for (; i < r.end(); ++i) update(i, 0);
        float bad = 0.0f;
        for (uint32_t lane = 0; lane < kLanes; ++lane) {
          e.speed2 = std::max(e.speed2, speed2[lane]);
          e.acceleration2 = std::max(e.acceleration2, acceleration2[lane]);
          bad += poison[lane];
        }
        if (bad != 0.0f && e.bad < 0)  // NaN: find the first such particle of the block
          for (uint32_t k = r.begin(); k < r.end() && e.bad < 0; ++k)
            if (!fixed[k] && !std::isfinite(a[0][k] * a[0][k] + a[1][k] * a[1][k] + a[2][k] * a[2][k] +
                                            v[0][k] * v[0][k] + v[1][k] * v[1][k] + v[2][k] * v[2][k]))
              e.bad = k;
        return e;
      },
      [](Extremes x, const Extremes& y) {
        x.speed2 = std::max(x.speed2, y.speed2);
        x.acceleration2 = std::max(x.acceleration2, y.acceleration2);
        if (x.bad < 0) x.bad = y.bad;
        return x;
      });
  if (extremes.bad >= 0) {
    throw SimulationError(fmt::format("step {} at t = {:.6g} s: non-finite velocity or acceleration on {} (run with --debug to name the pass)",
                                      steps_, time_, describe_particle(static_cast<uint32_t>(extremes.bad))));
  }
  max_speed_ = std::sqrt(extremes.speed2);
  max_acceleration_ = std::sqrt(extremes.acceleration2);
}

void Simulation::integrate_positions(double dt) {
  const float h = static_cast<float>(dt);
  float* x[3] = {particles_.floats(position_, 0), particles_.floats(position_, 1), particles_.floats(position_, 2)};
  const float* v[3] = {particles_.floats(velocity_, 0), particles_.floats(velocity_, 1), particles_.floats(velocity_, 2)};
  const int32_t* fixed = particles_.ints(fixed_);
  const int dims = scene_.dimension;
  tbb::parallel_for(tbb::blocked_range<uint32_t>(0, particles_.size(), 4096), [&](const tbb::blocked_range<uint32_t>& r) {
    for (int c = 0; c < dims; ++c)
      for (uint32_t i = r.begin(); i < r.end(); ++i) x[c][i] += fixed[i] ? 0.0f : h * v[c][i];
  });
  wrap_periodic_positions();
}

// Along periodic axes positions go back into [min, max), where the neighbor search expects
// them (a particle moves less than a support radius per step, so one period at most).
void Simulation::wrap_periodic_positions() {
  const PeriodicDomain& domain = search_.periodic();
  for (int a = 0; a < scene_.dimension; ++a) {
    if (!domain.periodic[a]) continue;
    float* x = particles_.floats(position_, a);
    const float lo = domain.min[a], hi = domain.max[a], period = hi - lo;
    tbb::parallel_for(tbb::blocked_range<uint32_t>(0, particles_.size(), 4096), [&](const tbb::blocked_range<uint32_t>& r) {
      for (uint32_t i = r.begin(); i < r.end(); ++i) {
        const float v = x[i];
        if (v >= lo && v < hi) continue;
        const float wrapped = v - period * std::floor((v - lo) / period);
        x[i] = wrapped >= hi || wrapped < lo ? lo : wrapped;  // rounding can land on hi; NaN stays NaN
      }
    });
  }
}

// --debug: every pass on its own, and its written fields checked for NaN and Inf after it,
// so the first pass that produced a bad value is named. Particle and cell batches run one at a
// time (an arena of one thread), each checked to have changed no particle outside it.
void Simulation::run_group_checked(const PassGroup& group) {
  for (int node : group.nodes) {
    const PassGroup single{group.stage, group.cluster, {node}, group.transition, group.iteration, {}};
    if (group.cluster) {
      run_cluster_group(single);
    } else {
      snapshot_writes(node);
      watch_batches_ = true;
      tbb::task_arena one_at_a_time(1);
      try {
        one_at_a_time.execute([&] { run_group(single); });
      } catch (...) {
        watch_batches_ = false;
        throw;
      }
      watch_batches_ = false;
      if (!scatter_error_.empty()) throw SimulationError(std::exchange(scatter_error_, {}));
    }
    check_finite_writes(graph_.nodes()[node]);
  }
}

namespace {

bool writes(usph_access access) {
  return access == USPH_WRITE || access == USPH_ACCUMULATE || access == USPH_READ_PREVIOUS_WRITE;
}

}  // namespace

void Simulation::check_finite_writes(const GraphNode& n) {
  for (std::size_t k = 0; k < n.field_ids.size(); ++k) {
    if (!writes(n.pass->accesses[k].access)) continue;
    const int field = n.field_ids[k];
    const usph_field_type type = particles_.info(field).type;
    if (type == USPH_FIELD_INT || type == USPH_FIELD_INTS || type == USPH_FIELD_LIST) continue;
    const std::size_t words = particles_.words_per_particle(field);
    for (int c = 0; c < ParticleStore::arrays(type); ++c) {
      const float* v = particles_.floats(field, c);
      for (std::size_t w = 0; w < particles_.size() * words; ++w)
        if (const auto i = static_cast<uint32_t>(w / words); !std::isfinite(v[w]))
          throw SimulationError(fmt::format("step {} at t = {:.6g} s: pass '{}' of behavior '{}' (plugin '{}' {}) wrote a non-finite '{}' on {}",
                                            steps_, time_, n.pass->name, n.type->id, n.type->plugin->name,
                                            n.type->plugin->version, n.pass->accesses[k].field, describe_particle(i)));
    }
  }
}

// The words of every array of every field the pass writes, before its first batch.
void Simulation::snapshot_writes(int node) {
  const GraphNode& n = graph_.nodes()[node];
  watched_words_.assign(n.field_ids.size() * 3, {});
  for (std::size_t k = 0; k < n.field_ids.size(); ++k) {
    if (!writes(n.pass->accesses[k].access)) continue;
    const FieldInfo& info = particles_.info(n.field_ids[k]);
    for (int c = 0; c < ParticleStore::arrays(info.type); ++c) {
      const auto* data = static_cast<const uint32_t*>(std::as_const(particles_).data(n.field_ids[k], c));
      watched_words_[k * 3 + c].assign(data, data + ParticleStore::column_bytes(info, c, particles_.size()) / 4);
    }
  }
}

// After one batch of a --debug run: every written word outside [begin, end) as before it; the
// batch's own words are taken as they are now for the next batch's comparison.
void Simulation::watch_batch(int node, uint32_t begin, uint32_t end) {
  if (!scatter_error_.empty()) return;
  const GraphNode& n = graph_.nodes()[node];
  const uint32_t count = particles_.size();
  for (std::size_t a = 0; a < watched_words_.size(); ++a) {
    std::vector<uint32_t>& before = watched_words_[a];
    if (before.empty()) continue;
    const auto* now = static_cast<const uint32_t*>(std::as_const(particles_).data(n.field_ids[a / 3], static_cast<int>(a % 3)));
    const std::size_t per = before.size() / count;  // words per particle in this array
    for (std::size_t w = 0; w < before.size(); ++w) {
      const auto i = static_cast<uint32_t>(w / per);
      if (i >= begin && i < end) {
        before[w] = now[w];
      } else if (before[w] != now[w] && scatter_error_.empty()) {
        scatter_error_ = fmt::format("step {} at t = {:.6g} s: pass '{}' of behavior '{}' (plugin '{}' {}, {}) wrote '{}' of {}, outside its batch "
                                     "of particles [{}, {}): a pass writes only its batch's own particles (gather, never scatter)",
                                     steps_, time_, n.pass->name, n.type->id, n.type->plugin->name, n.type->plugin->version,
                                     n.type->plugin->file.string(), n.pass->accesses[a / 3].field, describe_particle(i), begin, end);
      }
    }
  }
}

// A step that moves a particle farther than the support radius has lost stability: the
// neighbor search can no longer see what it collides with.
void Simulation::check_runaway(double dt) {
  if (max_speed_ * dt <= scene_.support_radius()) return;
  const int velocity = velocity_;
  uint32_t fastest = 0;
  float best = -1;
  for (uint32_t i = 0; i < particles_.size(); ++i) {
    float v2 = 0;
    for (int c = 0; c < 3; ++c) v2 += particles_.floats(velocity, c)[i] * particles_.floats(velocity, c)[i];
    if (v2 > best) best = v2, fastest = i;
  }
  throw SimulationError(fmt::format("step {} at t = {:.6g} s: runaway velocity {:.4g} m/s moves {} by {:.3g} m in one step, more than the support radius {:.3g} m",
                                    steps_, time_, max_speed_, describe_particle(fastest), max_speed_ * dt, scene_.support_radius()));
}

std::string Simulation::describe_particle(uint32_t i) const {
  const int id = particles_.find(USPH_FIELD_ID);
  std::vector<std::string> on;
  for (std::size_t k = 0; k < scene_.behaviors.size(); ++k) {
    const float w = particles_.floats(blender_->weight_field(static_cast<int>(k)))[i];
    if (w > 0) on.push_back(fmt::format("{} ({}) at weight {:.3g}", scene_.behaviors[k].name, scene_.behaviors[k].type_id, w));
  }
  return fmt::format("particle {} of set '{}' at ({:.4g}, {:.4g}, {:.4g}), behaviors on it: {}", particles_.ints(id)[i],
                     scene_.sets[particles_.ints(set_)[i]].name, particles_.floats(position_, 0)[i],
                     particles_.floats(position_, 1)[i], particles_.floats(position_, 2)[i],
                     on.empty() ? std::string("none") : fmt::format("{}", fmt::join(on, ", ")));
}

// Ids are unique and not negative; the table spans [0, largest id].
void Simulation::refresh_index_of_id() {
  const int32_t* id = std::as_const(particles_).ints(particles_.find(USPH_FIELD_ID));
  const int32_t largest = tbb::parallel_reduce(
      tbb::blocked_range<uint32_t>(0, particles_.size(), 16384), int32_t{-1},
      [&](const tbb::blocked_range<uint32_t>& r, int32_t most) {
        for (uint32_t i = r.begin(); i < r.end(); ++i) most = std::max(most, id[i]);
        return most;
      },
      [](int32_t a, int32_t b) { return std::max(a, b); });
  index_of_id_.resize(static_cast<std::size_t>(largest) + 1);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, index_of_id_.size(), 16384), [&](const tbb::blocked_range<std::size_t>& r) {
    std::fill(index_of_id_.begin() + static_cast<std::ptrdiff_t>(r.begin()),
              index_of_id_.begin() + static_cast<std::ptrdiff_t>(r.end()), USPH_NO_PARTICLE);
  });
  scatter_index_of_id();
}

// One parallel pass after a sort, race free as ids are unique; the ids present are those of
// the last refresh.
void Simulation::scatter_index_of_id() {
  const int32_t* id = std::as_const(particles_).ints(particles_.find(USPH_FIELD_ID));
  uint32_t* index = index_of_id_.data();
  tbb::parallel_for(tbb::blocked_range<uint32_t>(0, particles_.size(), 16384), [&](const tbb::blocked_range<uint32_t>& r) {
    for (uint32_t i = r.begin(); i < r.end(); ++i) index[id[i]] = i;
  });
}

void Simulation::restore(const TimeState& state) {
  time_ = state.time;
  last_dt_ = state.last_dt;
  steps_ = state.steps;
  max_speed_ = state.max_speed;
  max_acceleration_ = state.max_acceleration;
  settle_report_ = state.settle;
  next_id_ = state.next_id;
  settled_ = true;  // a checkpoint holds the settled state
  prepared_ = false;  // the restored particles need sorting, lists and weights
  refresh_index_of_id();
}

void Simulation::step() {
  if (!settled_ && !settling_) settle();
  const auto start = Clock::now();
  // The clock stands still while settling: nothing is emitted.
  if (!emitters_.empty() && !settling_ && emit_particles()) prepared_ = false;
  if (!prepared_) prepare();
  prepared_ = false;
  if (!transitions_.empty()) update_transitions();

  const double dt = choose_time_step();
  prepare_contexts(dt);
  particles_.zero(accumulated_);

  bool velocities_done = false;
  for (std::size_t g = 0; g < graph_.groups().size(); ++g) {
    const PassGroup& group = graph_.groups()[g];
    if (group.stage == USPH_STAGE_UPDATE && !velocities_done) {
      const auto t = Clock::now();
      integrate_velocities(dt);
      velocities_done = true;
      times_.integration += seconds_since(t);
    }
    if (group.iteration >= 0) {
      run_iteration(static_cast<std::size_t>(group.iteration));
      g = graph_.iterations()[group.iteration].end_group - 1;
    } else {
      run_groups(g, g + 1);
    }
  }
  const auto t = Clock::now();
  if (!velocities_done) integrate_velocities(dt);
  if (settling_) damp_settling(dt);
  integrate_positions(dt);
  times_.integration += seconds_since(t);
  check_runaway(dt);
  remove_expired();

  for (std::size_t k = 0; k < pass_times_.size(); ++k) pass_seconds_[k] = 1e-9 * double(pass_times_.total(k));
  if (settling_) {  // the clock stands still
    settle_report_.time += dt;
    ++settle_report_.steps;
  } else {
    time_ += dt;
    last_dt_ = dt;
    ++steps_;
  }
  if (!animated_.empty()) move_animated_sets();  // where the animation has them at the new time
  const double duration = seconds_since(start);
  times_.total += duration;
  step_durations_.push_back(duration);
  ++graph_steps_;
}

Simulation::PassName Simulation::pass_name(std::size_t n) const {
  const GraphNode& node = graph_.nodes()[n];
  return {node.type->id, node.pass->name};
}

double Simulation::pass_seconds(std::size_t n) const {
  const auto earlier = replaced_pass_seconds_.find(pass_name(n));
  return pass_seconds_[n] + (earlier == replaced_pass_seconds_.end() ? 0.0 : earlier->second);
}

std::map<Simulation::PassName, double> Simulation::retired_pass_seconds() const {
  std::map<PassName, double> retired = replaced_pass_seconds_;
  for (std::size_t n = 0; n < graph_.nodes().size(); ++n) retired.erase(pass_name(n));
  return retired;
}

void Simulation::reset_timings() {
  times_ = {};
  step_durations_.clear();
  std::fill(group_seconds_.begin(), group_seconds_.end(), 0.0);
  std::fill(pass_seconds_.begin(), pass_seconds_.end(), 0.0);
  replaced_pass_seconds_.clear();
  graph_steps_ = 0;
  pass_times_.clear();
}

}  // namespace usph::engine
