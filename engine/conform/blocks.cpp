#include "blocks.hpp"

#include "conform.hpp"
#include "time_step_fields.hpp"

#include <usph/standard_names.h>

#include <fmt/format.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/partitioner.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <exception>
#include <mutex>
#include <optional>
#include <utility>

namespace usph::engine::conform {
namespace {

constexpr float kSpacing = 0.01f;        // m
constexpr float kSupportFactor = 2.0f;   // support radius = 2 * spacing, the scenes' default
constexpr float kIsolation = 40.0f;      // isolated particles: 40 spacings = 20 support radii, beyond any search radius
constexpr float kMaxSpeed = 0.1f;        // m/s, of the blocks' random velocities
constexpr double kLongestStep = 1e-3;    // s, the scenes' default max_step
constexpr std::array<float, 3> kOrigin = {0.105f, 0.205f, 0.305f};  // off the axes; z = 0 in 2D

// splitmix64: the same numbers on every platform (std distributions differ between libraries).
class Random {
 public:
  explicit Random(uint64_t seed) : state_(seed) {}
  float uniform(float lo, float hi) {
    state_ += 0x9e3779b97f4a7c15ull;
    uint64_t z = state_;
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    z ^= z >> 31;
    return lo + (hi - lo) * static_cast<float>(double(z >> 11) * 0x1.0p-53);
  }

 private:
  uint64_t state_;
};

uint64_t seed_of(const std::string& name) {
  uint64_t hash = 14695981039346656037ull;  // FNV-1a
  for (const char c : name) hash = (hash ^ static_cast<unsigned char>(c)) * 1099511628211ull;
  return hash;
}

Block empty_block(const std::string& kind, unsigned dimension) {
  Block b;
  b.name = fmt::format("{}_{}d", kind, dimension);
  b.dimension = dimension;
  b.spacing = kSpacing;
  b.kernel = dimension == 2 ? USPH_KERNEL_CUBIC_SPLINE : USPH_KERNEL_WENDLAND_C2;
  return b;
}

// per_side^dimension particles `distance` apart.
Block grid(const std::string& kind, unsigned dimension, int per_side, float distance) {
  Block b = empty_block(kind, dimension);
  const int nz = dimension == 3 ? per_side : 1;
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < per_side; ++j)
      for (int i = 0; i < per_side; ++i)
        b.positions.push_back({kOrigin[0] + i * distance, kOrigin[1] + j * distance,
                               dimension == 3 ? kOrigin[2] + k * distance : 0.0f});
  return b;
}

Block random_cloud(unsigned dimension, int per_side) {
  Block b = empty_block("random_cloud", dimension);
  Random random(seed_of(b.name));
  const float extent = per_side * kSpacing;
  const std::size_t count = static_cast<std::size_t>(std::pow(per_side, dimension));
  for (std::size_t n = 0; n < count; ++n) {
    std::array<float, 3> x{};
    for (unsigned c = 0; c < dimension; ++c) x[c] = kOrigin[c] + random.uniform(0.0f, extent);
    b.positions.push_back(x);
  }
  return b;
}

// Calls a pass on one batch. Returns the failure: the plugin's error message, or the exception
// that escaped through the C ABI (the host catches it and goes on).
std::optional<std::string> call_pass(const PassDecl& pass, const usph_pass_context& context, const usph_batch& batch) {
  char text[512] = {0};
  usph_message message{sizeof(usph_message), sizeof(text), text};
  try {
    // Isolated as the engine's calls are: a pass may run its own TBB loops.
    if (tbb::this_task_arena::isolate([&] { return pass.run(&context, &batch, &message); }) == USPH_OK) return std::nullopt;
    return text[0] ? std::string(text) : std::string("(the pass returned USPH_ERROR without a message)");
  } catch (const std::exception& e) {
    return fmt::format("an exception crossed the C ABI: {}", e.what());
  } catch (...) {
    return std::string("an exception of unknown type crossed the C ABI");
  }
}

}  // namespace

std::vector<Block> standard_blocks() {
  std::vector<Block> blocks;
  for (const unsigned dimension : {2u, 3u}) {
    const int per_side = dimension == 2 ? 12 : 6;  // 144 and 216 particles: several batches each
    // 2% closer than the rest spacing: a compressed patch with pressure well above the round-off
    // of its density sum (at the rest spacing a consistent fluid's interior has none).
    blocks.push_back(grid("lattice", dimension, per_side, 0.98f * kSpacing));
    blocks.push_back(random_cloud(dimension, per_side));
    blocks.push_back(grid("isolated", dimension, dimension == 2 ? 3 : 2, kIsolation * kSpacing));
    blocks.push_back(grid("single", dimension, 1, kSpacing));
    blocks.push_back(empty_block("empty", dimension));
  }
  return blocks;
}

SceneDesc default_scene(const BehaviorType& type, const Registry& registry, const nlohmann::json& properties,
                        const std::vector<const BehaviorType*>& dependencies) {
  SceneDesc scene;
  scene.sets.emplace_back().name = "block";
  auto add = [&](const BehaviorType& t, const nlohmann::json& values) {
    BehaviorInstanceDesc& instance = scene.behaviors.emplace_back();
    instance.name = instance.type_id = t.id;
    instance.tracks.emplace_back();  // every particle, weight 1
    instance.properties = nlohmann::json::object();
    for (const auto& [name, value] : values.items())
      if (t.find_property(name) >= 0) instance.properties[name] = value;
  };
  add(type, properties);
  for (const BehaviorType* dependency : dependencies) add(*dependency, nlohmann::json::object());
  SceneErrors errors("--set");
  resolve_behaviors(scene, registry, errors);
  if (!errors.empty()) throw std::invalid_argument(errors.joined());
  return scene;
}

std::string RunSettings::label() const {
  const std::string weights = holes ? std::string("weight 0 on every third particle, 1 elsewhere")
                                    : fmt::format("weight {}", weight);
  const std::string batches = cells ? fmt::format("cell batches of at least {} candidate slots", cell_block_slots)
                                    : fmt::format("batches of at most {}", batch_size);
  return fmt::format("{}, {} thread{}, {}", weights, threads, threads == 1 ? "" : "s", batches);
}

Bench::Bench(const BehaviorType& type, const std::vector<FieldInfo>& fields, const SceneDesc& defaults, const Block& block,
             const std::vector<const BehaviorType*>& dependencies, const nlohmann::json& field_values)
    : type_(&type), block_(block), scene_(defaults) {
  types_.push_back(type_);
  types_.insert(types_.end(), dependencies.begin(), dependencies.end());
  scene_.dimension = static_cast<int>(block.dimension);
  scene_.spacing = block.spacing;
  scene_.kernel = block.kernel;
  scene_.support_factor = kSupportFactor;
  fill(fields);
  set_field_values(field_values);
  blender_ = std::make_unique<Blender>(scene_, initial_);  // adds the instances' weight fields
  graph_ = PassGraph::build(types_, initial_);
  for (const BehaviorType* t : types_)
    for (const PassDecl& pass : t->passes)
      if (pass.kind == USPH_PASS_CLUSTER) assign_clusters(initial_.find(pass.cluster_field));
  sort_and_search();
  evaluate_blending();
  schedule();
  list_columns();
  particles_ = initial_;
  prepare_contexts(RunSettings{});
  const double bound = call_time_step_bound();
  dt_ = bound > 0 && bound < kLongestStep ? bound : kLongestStep;
}

// The graph's order, one pass at a time (not fused), so every pass's effect can be recorded.
void Bench::schedule() {
  for (const PassGroup& group : graph_.groups())
    for (const int node : group.nodes) {
      nodes_.push_back(node);
      passes_.push_back(graph_.nodes()[node].pass);
    }
  accumulated_ = graph_.accumulated_fields();
  const int acceleration = initial_.find(USPH_FIELD_ACCELERATION);
  if (std::find(accumulated_.begin(), accumulated_.end(), acceleration) == accumulated_.end())
    accumulated_.push_back(acceleration);
}

void Bench::list_columns() {
  for (int f = 0; f < initial_.field_count(); ++f) {
    const FieldInfo& info = initial_.info(f);
    if (info.transient) continue;  // a step's scratch: what it holds between passes is the plugin's
    if (info.type == USPH_FIELD_FLOATS || info.type == USPH_FIELD_INTS) {
      const usph_field_type as = info.type == USPH_FIELD_FLOATS ? USPH_FIELD_FLOAT : USPH_FIELD_INT;
      for (uint32_t c = 0; c < info.components; ++c)
        columns_.push_back({f, 0, as, fmt::format("{}[{}]", info.name, c), info.components, c});
      continue;
    }
    if (info.type == USPH_FIELD_LIST) {
      columns_.push_back({f, 1, USPH_FIELD_INT, info.name + ".count"});
      for (uint32_t k = 0; k < info.capacity; ++k)
        for (uint32_t c = 0; c < info.components; ++c)
          columns_.push_back({f, 0, USPH_FIELD_INT, fmt::format("{}[{}].{}", info.name, k, c), info.capacity * info.components,
                              k * info.components + c, int32_t(k)});
      continue;
    }
    if (info.type != USPH_FIELD_VEC3) {
      columns_.push_back({f, 0, info.type, info.name});
      continue;
    }
    for (int c = 0; c < 3; ++c) columns_.push_back({f, c, info.type, fmt::format("{}.{}", info.name, "xyz"[c])});
  }
}

// Standard fields get what a scene gives them; the plugin's fields their declared initial value.
void Bench::fill(const std::vector<FieldInfo>& fields) {
  for (const FieldInfo& f : standard_fields()) initial_.add_field(f);
  for (const FieldInfo& f : fields) initial_.add_field(f);
  const uint32_t n = static_cast<uint32_t>(block_.positions.size());
  initial_.resize(n);
  const double volume = std::pow(double(block_.spacing), block_.dimension);
  const int position = initial_.find(USPH_FIELD_POSITION), velocity = initial_.find(USPH_FIELD_VELOCITY);
  Random random(seed_of(block_.name) + 1);  // not the stream the random cloud's positions came from
  for (uint32_t i = 0; i < n; ++i)
    for (int c = 0; c < 3; ++c) {
      initial_.floats(position, c)[i] = block_.positions[i][c];
      initial_.floats(velocity, c)[i] = c < int(block_.dimension) ? random.uniform(-kMaxSpeed, kMaxSpeed) : 0.0f;
    }
  auto set_float = [&](const char* name, double value) {
    if (const int f = initial_.find(name); f >= 0) std::fill_n(initial_.floats(f), n, static_cast<float>(value));
  };
  set_float(USPH_FIELD_MASS, 1000.0 * volume);
  set_float(USPH_FIELD_VOLUME, volume);
  std::fill_n(initial_.ints(initial_.find(USPH_FIELD_SET)), n, 0);
  std::fill_n(initial_.ints(initial_.find(USPH_FIELD_FIXED)), n, 0);
  int32_t* id = initial_.ints(initial_.find(USPH_FIELD_ID));
  for (uint32_t i = 0; i < n; ++i) id[i] = static_cast<int32_t>(i);
}

// usph conform --field NAME=VALUE: every particle starts with VALUE (each component of a vec3
// from [x, y, z], or all three from one number).
void Bench::set_field_values(const nlohmann::json& values) {
  const uint32_t n = initial_.size();
  for (const auto& [name, value] : values.items()) {
    const int f = initial_.find(name);
    if (f < 0) throw std::invalid_argument(fmt::format("--field {}: no standard field and no field of the loaded plugins has this name", name));
    const usph_field_type type = initial_.info(f).type;
    if (type == USPH_FIELD_INT) {
      std::fill_n(initial_.ints(f), n, value.get<int32_t>());
      continue;
    }
    for (int c = 0; c < (type == USPH_FIELD_VEC3 ? 3 : 1); ++c)
      std::fill_n(initial_.floats(f, c), n, value.is_array() ? value.at(c).get<float>() : value.get<float>());
  }
}

// A cluster field no pass writes would hold its initial value (usually -1: no cluster), which
// would test nothing: the block gives it up to four spatially contiguous clusters instead, with
// every seventh particle in none, each of at least two members (a body of one particle is bad
// input to a rigid body, which says so; a block of one particle has no cluster).
void Bench::assign_clusters(int field) {
  const std::string& name = initial_.info(field).name;
  for (const BehaviorType* t : types_)
    for (const PassDecl& pass : t->passes)
      for (const FieldAccess& a : pass.accesses)
        if (a.field == name && (a.access == USPH_WRITE || a.access == USPH_ACCUMULATE || a.access == USPH_READ_PREVIOUS_WRITE)) return;
  const uint32_t n = initial_.size();
  int32_t* cluster = initial_.ints(field);
  const uint64_t clusters = std::min<uint64_t>(4, n / 4);
  for (uint32_t i = 0; i < n; ++i)
    cluster[i] = (i % 7 == 6 || clusters == 0) ? -1 : static_cast<int32_t>(uint64_t(i) * clusters / n);
}

// Weights and properties of the block's one set. A cluster pass may group by the standard `set`
// field (a rigid body per set), which assign_clusters then filled with cluster ids the kit's
// one-set scene does not have: the blending, which indexes its tables by set, sees set 0.
void Bench::evaluate_blending() {
  int32_t* set = initial_.ints(initial_.find(USPH_FIELD_SET));
  const std::vector<int32_t> clusters(set, set + initial_.size());
  std::fill(set, set + initial_.size(), 0);
  blender_->evaluate(0.0, initial_);
  std::copy(clusters.begin(), clusters.end(), set);
}

// As Simulation::sort_and_search: sorted by cells of the largest radius any pass needs, lists
// at that radius (cells too, for the cell-batch runs: build_cells).
void Bench::sort_and_search() {
  search_.compute_sort_order(sorted_positions(), search_radius(), block_.dimension);
  initial_.permute(search_.sort_order());
  search_.build(sorted_positions(), search_radius(), block_.dimension);
}

// As Simulation::refresh_index_of_id, on the particles being run.
void Bench::refresh_index_of_id() {
  const int32_t* id = std::as_const(particles_).ints(particles_.find(USPH_FIELD_ID));
  int32_t largest = -1;
  for (uint32_t i = 0; i < particles_.size(); ++i) largest = std::max(largest, id[i]);
  index_of_id_.assign(std::size_t(largest + 1), USPH_NO_PARTICLE);
  for (uint32_t i = 0; i < particles_.size(); ++i) index_of_id_[id[i]] = i;
}

float Bench::search_radius() const {
  return kSupportFactor * block_.spacing * std::max(1.0f, graph_.max_radius_factor());
}

PositionArrays Bench::sorted_positions() const {
  const int position = initial_.find(USPH_FIELD_POSITION);
  return {initial_.floats(position, 0), initial_.floats(position, 1), initial_.floats(position, 2), initial_.size()};
}

// Cells of the lists' radius on the sorted block, built in the run's arena: packing uses one
// buffer per thread of the arena that built the cells.
void Bench::build_cells() { search_.build_cells(sorted_positions(), search_radius(), block_.dimension); }

// As Simulation::prepare_contexts: each cell-batch pass's packing, and the cells the behavior
// has weight on. The second slot of each cell stands for another behavior of a fused group
// that is on every cell, so blocks span cells the behavior is not on, which then come without
// candidates — as in a step where the fluid's and the walls' passes run fused.
void Bench::prepare_cells(const RunSettings& settings) {
  cell_block_slots_ = settings.cell_block_slots;
  packing_.assign(passes_.size(), {});
  for (int k = 0; k < static_cast<int>(passes_.size()); ++k)
    if (takes_cells(k)) plan_candidate_packing(graph_.nodes()[nodes_[k]], field_views_[k], particles_, contexts_[k], packing_[k]);
  cell_active_.assign(std::size_t{search_.cell_count()} * 2, 1);
  mark_active_cells(search_, settings.holes ? weights_.data() : &uniform_weight_, settings.holes ? 1 : 0,
                    cell_active_.data(), 2);
}

bool Bench::takes_cells(int pass) const {
  return passes_[pass]->kind == USPH_PASS_NEIGHBOR && (passes_[pass]->flags & USPH_PASS_CELL_BATCHES) != 0;
}

bool Bench::under_test(int pass) const { return &type_of(pass) == type_; }
const BehaviorType& Bench::type_of(int pass) const { return *graph_.nodes()[nodes_[pass]].type; }

void Bench::prepare_contexts(const RunSettings& settings, uint64_t step) {
  refresh_index_of_id();
  const uint32_t n = particles_.size();
  uniform_weight_ = settings.weight;
  if (settings.holes) {
    weights_.resize(n);
    for (uint32_t i = 0; i < n; ++i) weights_[i] = has_zero_weight(i, settings) ? 0.0f : 1.0f;
  }
  transitions_.resize(n);
  for (uint32_t i = 0; i < n; ++i)
    transitions_[i] = (settings.holes ? weights_[i] : uniform_weight_) > 0.0f ? USPH_TRANSITION_ROSE : USPH_TRANSITION_NONE;
  contexts_.assign(nodes_.size(), usph_pass_context{});
  field_views_.assign(nodes_.size(), {});
  field_extras_.assign(nodes_.size(), {});
  previous_.assign(nodes_.size(), {});
  for (std::size_t k = 0; k < nodes_.size(); ++k) {
    const GraphNode& node = graph_.nodes()[nodes_[k]];
    for (std::size_t a = 0; a < node.field_ids.size(); ++a) {
      const int field = node.field_ids[a];
      usph_field_view view{};
      view.struct_size = sizeof(usph_field_view);
      view.type = particles_.info(field).type;
      view.access = node.pass->accesses[a].access;
      view.name = node.pass->accesses[a].field.c_str();
      const int arrays = ParticleStore::arrays(particles_.info(field).type);
      for (int c = 0; c < 3; ++c) view.data[c] = c < arrays ? particles_.data(field, c) : nullptr;
      field_views_[k].push_back(view);
      usph_field_extra extra{particles_.info(field).components, particles_.info(field).capacity, {nullptr, nullptr, nullptr}};
      auto& copy = previous_[k].emplace_back();
      if (view.access == USPH_READ_PREVIOUS_WRITE)
        for (int c = 0; c < 3; ++c) {
          copy[c].resize(ParticleStore::column_bytes(particles_.info(field), c, n) / 4);
          extra.previous[c] = copy[c].empty() ? nullptr : copy[c].data();
        }
      field_extras_[k].push_back(extra);
    }
    usph_pass_context& ctx = contexts_[k];
    ctx.struct_size = sizeof(usph_pass_context);
    ctx.dimension = block_.dimension;
    ctx.kernel = block_.kernel;
    ctx.particle_count = n;
    ctx.time = 0.0;
    ctx.dt = dt_;
    ctx.support_radius = kSupportFactor * block_.spacing;
    ctx.particle_spacing = block_.spacing;
    const int slot = node.slot;  // the blender's type slot: types_ order, as the scene's instances
    const bool tested = slot == 0;
    ctx.behavior_id = node.type->id.c_str();
    ctx.pass_name = node.pass->name.c_str();
    ctx.fields = field_views_[k].data();
    ctx.field_count = static_cast<uint32_t>(field_views_[k].size());
    ctx.properties = blender_->property_views(slot).data();
    ctx.property_count = static_cast<uint32_t>(blender_->property_views(slot).size());
    ctx.weight = !tested ? &dependency_weight_ : settings.holes ? weights_.data() : &uniform_weight_;
    ctx.weight_stride = tested && settings.holes ? 1 : 0;
    ctx.transition = runs_on_transitions(*node.pass) ? transitions_.data() : nullptr;
    ctx.field_extras = field_extras_[k].data();
    ctx.step = step;
    ctx.seed = 0;
    ctx.index_of_id = index_of_id_.data();
    ctx.id_count = static_cast<uint32_t>(index_of_id_.size());
    ctx.set_names = &set_name_;
    ctx.set_count = 1;
    ctx.round = node.iteration >= 0 ? 1 : 0;  // the kit runs an iteration's passes one round
  }
}

// As Simulation::copy_previous_values, before the pass (its group, in the kit).
void Bench::copy_previous_values(int k) {
  const GraphNode& node = graph_.nodes()[nodes_[k]];
  for (std::size_t a = 0; a < node.field_ids.size(); ++a)
    for (int c = 0; c < 3; ++c)
      if (!previous_[k][a][c].empty())
        std::memcpy(previous_[k][a][c].data(), std::as_const(particles_).data(node.field_ids[a], c), previous_[k][a][c].size() * 4);
}

// Doubles each batch of the pass adds into: its iteration's reduction, or none.
uint32_t Bench::reduction_count(int k) const {
  const GraphNode& node = graph_.nodes()[nodes_[k]];
  return node.iteration >= 0 ? graph_.iterations()[node.iteration].decl->reduction_count : 0;
}

// The behavior's own context outside passes (its time-step bound, its places): the block's
// properties and weights, no fields.
usph_pass_context Bench::behavior_context(const char* name) const {
  usph_pass_context ctx{};
  ctx.struct_size = sizeof(usph_pass_context);
  ctx.dimension = block_.dimension;
  ctx.kernel = block_.kernel;
  ctx.particle_count = particles_.size();
  ctx.support_radius = kSupportFactor * block_.spacing;
  ctx.particle_spacing = block_.spacing;
  ctx.behavior_id = type_->id.c_str();
  ctx.pass_name = name;
  ctx.properties = blender_->property_views(0).data();
  ctx.property_count = static_cast<uint32_t>(blender_->property_views(0).size());
  ctx.weight = contexts_.empty() ? &uniform_weight_ : contexts_[0].weight;
  ctx.weight_stride = contexts_.empty() ? 0 : contexts_[0].weight_stride;
  return ctx;
}

// As Simulation::choose_time_step: properties, weights and the standard fields the bound names
// (ABI 1.3). NaN when it throws, so passes.finite reports it.
double Bench::call_time_step_bound() const {
  if (!type_->time_step_bound) return 0.0;
  usph_pass_context ctx = behavior_context("time_step_bound");
  give_time_step_fields(*type_, particles_, ctx, bound_field_views_, bound_field_extras_);
  try {
    return type_->time_step_bound(&ctx);
  } catch (...) {
    return std::nan("");
  }
}

// As the engine's check before the run (engine/core/places.cpp): the instance's properties,
// no fields.
std::string Bench::place_problem() const {
  std::string problem;
  const auto check = [&](usph_place_fn fn, const char* name) {
    if (!fn || !problem.empty()) return;
    const usph_pass_context ctx = behavior_context(name);
    float a[3] = {0, 0, 0}, b[3] = {0, 0, 0};
    if (fn(&ctx, a, b) == 0) return;
    const bool finite = std::all_of(a, a + 3, [](float v) { return std::isfinite(v); }) &&
                        std::all_of(b, b + 3, [](float v) { return std::isfinite(v); });
    const bool ordered = fn != type_->confines || (a[0] <= b[0] && a[1] <= b[1] && a[2] <= b[2]);
    if (!finite || !ordered)
      problem = fmt::format("{}.{} on {} gave ({}, {}, {}), ({}, {}, {}){}", type_->id, name, block_.name, a[0], a[1],
                            a[2], b[0], b[1], b[2],
                            finite ? ": the lower corner is above the upper" : " (an SDK place is NaN when it throws)");
  };
  check(type_->confines, "confines");
  check(type_->source, "source");
  return problem;
}

Trace Bench::run(const RunSettings& settings) {
  particles_ = initial_;
  particles_.zero(accumulated_);
  prepare_contexts(settings);
  Trace trace;
  note_activity(fmt::format("the time-step bound of behavior '{}' on block '{}'", type_->id, block_.name));
  trace.time_step_bound = call_time_step_bound();
  tbb::task_arena arena(settings.threads);  // builds the cells in the arena the passes then run in
  if (settings.cells && size() > 0) {  // no particle, no pass called: nothing to pack
    arena.execute([&] { build_cells(); });
    prepare_cells(settings);
  }
  run_passes(settings, arena, trace);
  return trace;
}

void Bench::run_passes(const RunSettings& settings, tbb::task_arena& arena, Trace& trace) {
  trace.states.push_back(snapshot());
  for (int k = 0; k < static_cast<int>(passes_.size()); ++k) {
    note_activity(fmt::format("pass '{}' of behavior '{}' on block '{}' ({})", passes_[k]->name, type_->id, block_.name,
                              settings.label()));
    copy_previous_values(k);
    if (settings.watch_batches && under_test(k)) watched_ = snapshot();
    outside_writes_ = settings.watch_batches && under_test(k) ? &trace.outside_writes : nullptr;
    arena.execute([&] {
      if (passes_[k]->kind == USPH_PASS_CLUSTER) run_clusters(k, trace.failures);
      else if (settings.cells && takes_cells(k)) run_cell_pass(k, trace.failures);
      else run_pass(k, settings, trace.failures);
    });
    trace.states.push_back(snapshot());
  }
}

namespace {

void advance_positions(ParticleStore& particles, unsigned dimension, float dt) {
  const int x = particles.find(USPH_FIELD_POSITION), v = particles.find(USPH_FIELD_VELOCITY);
  for (unsigned c = 0; c < dimension; ++c)
    for (uint32_t i = 0; i < particles.size(); ++i) particles.floats(x, int(c))[i] += dt * particles.floats(v, int(c))[i];
}

}  // namespace

// The second step on the particles as they are: accumulated fields zeroed, lists of the current
// storage order, ctx.step 1.
void Bench::second_step(const RunSettings& settings, Trace& trace) {
  particles_.zero(accumulated_);
  const int position = particles_.find(USPH_FIELD_POSITION);
  const PositionArrays p{particles_.floats(position, 0), particles_.floats(position, 1), particles_.floats(position, 2),
                         particles_.size()};
  step_search_.build(p, search_radius(), block_.dimension);
  lists_ = &step_search_;
  prepare_contexts(settings, 1);
  tbb::task_arena arena(settings.threads);
  run_passes(settings, arena, trace);
  lists_ = &search_;
}

StepTrace Bench::run_two_steps(const RunSettings& settings, Between between) {
  StepTrace out;
  Trace first = run(settings);
  out.trace.failures = std::move(first.failures);
  const auto dt = static_cast<float>(dt_);
  advance_positions(particles_, block_.dimension, dt);
  if (between == Between::resort && particles_.size() > 1) {
    // Reversed, then sorted by cell as the engine does: a stable sort keeps the reversal within
    // cells, so indices change while the cells stay sorted.
    std::vector<uint32_t> reverse(particles_.size());
    for (uint32_t i = 0; i < particles_.size(); ++i) reverse[i] = particles_.size() - 1 - i;
    particles_.permute(reverse);
    const int position = particles_.find(USPH_FIELD_POSITION);
    const PositionArrays p{particles_.floats(position, 0), particles_.floats(position, 1), particles_.floats(position, 2),
                           particles_.size()};
    step_search_.compute_sort_order(p, search_radius(), block_.dimension);
    particles_.permute(step_search_.sort_order());
  }
  if (between == Between::interlude) {
    // What a resumed run has is what the fields hold: the second step is run first on other
    // positions (moved back instead of on), then on the saved state.
    const ParticleStore saved = particles_;
    advance_positions(particles_, block_.dimension, -2 * dt);
    Trace ignored;
    second_step(settings, ignored);
    particles_ = saved;
  }
  second_step(settings, out.trace);
  const int32_t* id = std::as_const(particles_).ints(particles_.find(USPH_FIELD_ID));
  out.ids.assign(id, id + particles_.size());
  return out;
}

// Fixed batch boundaries (simple partitioner), so a run is reproducible whatever the threads do.
void Bench::run_pass(int k, const RunSettings& settings, std::vector<PassFailure>& failures) {
  std::mutex mutex;
  const PassDecl& pass = *passes_[k];
  tbb::parallel_for(
      tbb::blocked_range<uint32_t>(0, particles_.size(), settings.batch_size),
      [&](const tbb::blocked_range<uint32_t>& r) {
        usph_batch batch{};
        batch.struct_size = sizeof(usph_batch);
        batch.begin = r.begin();
        batch.end = r.end();
        if (pass.kind == USPH_PASS_NEIGHBOR) {
          batch.neighbor_offsets = lists_->offsets();
          batch.neighbor_indices = lists_->indices();
        }
        batch.cluster_id = -1;
        std::array<double, 16> reduction{};
        if (reduction_count(k) > 0) batch.reduction = reduction.data();
        if (auto message = call_pass(pass, contexts_[k], batch)) {
          std::lock_guard lock(mutex);
          failures.push_back({k, fmt::format("particles [{}, {})", r.begin(), r.end()), *message});
        }
        if (outside_writes_) watch_batch(k, batch.begin, batch.end, fmt::format("particles [{}, {})", r.begin(), r.end()));
      },
      tbb::simple_partitioner());
}

// As Simulation::run_group for a cell-batch pass: blocks of whole cells, each with the
// candidates of the cells the behavior is on packed; fixed blocks (simple partitioner).
void Bench::run_cell_pass(int k, std::vector<PassFailure>& failures) {
  if (size() == 0) return;  // no cells were built (Bench::run): as the engine, no call
  const uint8_t in_group[2] = {1, 1};
  // A dependency is on every cell: the second slot.
  const uint8_t* active = cell_active_.data() + (under_test(k) ? 0 : 1);
  split_cell_blocks(search_, cell_active_.data(), 2, in_group, cell_block_slots_, cell_blocks_);
  std::mutex mutex;
  const auto blocks = static_cast<uint32_t>(cell_blocks_.size() / 2);
  tbb::parallel_for(
      tbb::blocked_range<uint32_t>(0, blocks, 1),
      [&](const tbb::blocked_range<uint32_t>& r) {
        std::vector<usph_field_view> views(field_views_[k].size());  // per block: the kit may allocate
        for (uint32_t b = r.begin(); b < r.end(); ++b) {
          const uint32_t first = cell_blocks_[2 * b], last = cell_blocks_[2 * b + 1];
          if (!any_cell_active(active, 2, first, last)) continue;  // as the engine: no call
          usph_batch batch = cell_batch(search_, first, last, packing_[k], field_views_[k], views.data(), active, 2);
          std::array<double, 16> reduction{};
          if (reduction_count(k) > 0) batch.reduction = reduction.data();
          if (auto message = call_pass(*passes_[k], contexts_[k], batch)) {
            std::lock_guard lock(mutex);
            failures.push_back({k, fmt::format("cells [{}, {}) (particles [{}, {}))", first, last, batch.begin, batch.end), *message});
          }
          if (outside_writes_)
            watch_batch(k, batch.begin, batch.end, fmt::format("cells [{}, {}) (particles [{}, {}))", first, last, batch.begin, batch.end));
        }
      },
      tbb::simple_partitioner());
}

// As Simulation::run_cluster_group, through the same function: one batch per cluster (same
// non-negative cluster id), members in ascending index order; with a reduction, chunks, the
// update and the scatter. Every run starts a step from the block's state, so the clusters' state
// starts at zero (a cluster first seen).
void Bench::run_clusters(int k, std::vector<PassFailure>& failures) {
  const PassDecl& pass = *passes_[k];
  if (!pass.connect_field.empty()) label_pieces(pass);
  membership_.build(particles_.ints(particles_.find(pass.cluster_field)), particles_.size());
  ClusterState state;
  state.doubles = pass.cluster_state_count;
  if (auto failure = run_cluster_pass(pass, contexts_[k], membership_, cluster_scratch_, &state))
    failures.push_back({k, failure->batch, failure->message});
}

// As Simulation::label_pieces, on the lists of the particles being run.
void Bench::label_pieces(const PassDecl& pass) {
  const int position = particles_.find(USPH_FIELD_POSITION);
  PieceInput in;
  in.offsets = lists_->offsets();
  in.indices = lists_->indices();
  in.positions = {particles_.floats(position, 0), particles_.floats(position, 1), particles_.floats(position, 2),
                  particles_.size()};
  in.dimension = block_.dimension;
  in.radius = kSupportFactor * block_.spacing * pass.radius_factor;
  in.flag = std::as_const(particles_).ints(particles_.find(pass.connect_field));
  in.id = std::as_const(particles_).ints(particles_.find(USPH_FIELD_ID));
  label_connected_pieces(in, particles_.ints(particles_.find(pass.cluster_field)), piece_scratch_);
}

// After one batch of a watched run (one thread): every particle outside [begin, end) as the
// batches before left it; the pass's first such change is kept.
void Bench::watch_batch(int k, uint32_t begin, uint32_t end, const std::string& batch) {
  Snapshot now = snapshot();
  bool found = std::any_of(outside_writes_->begin(), outside_writes_->end(), [&](const OutsideWrite& w) { return w.pass == k; });
  for (std::size_t c = 0; c < now.size() && !found; ++c)
    for (uint32_t i = 0; i < now[c].size() && !found; ++i)
      if ((i < begin || i >= end) && now[c][i] != watched_[c][i]) {
        outside_writes_->push_back({k, batch, static_cast<int>(c), i, watched_[c][i], now[c][i]});
        found = true;
      }
  watched_ = std::move(now);
}

Snapshot Bench::snapshot() const {
  Snapshot s(columns_.size());
  const uint32_t n = particles_.size();
  for (std::size_t c = 0; c < columns_.size(); ++c) {
    const Column& column = columns_[c];
    s[c].resize(n);
    if (n == 0) continue;
    const auto* words = static_cast<const uint32_t*>(particles_.data(column.field, column.component));
    const auto* count = column.entry >= 0 ? static_cast<const int32_t*>(particles_.data(column.field, 1)) : nullptr;
    for (uint32_t i = 0; i < n; ++i)
      s[c][i] = count && count[i] <= column.entry ? 0u : words[std::size_t(i) * column.stride + column.offset];
  }
  return s;
}

usph_access Bench::access(int pass, int column) const {
  const std::string& name = initial_.info(columns_[column].field).name;
  for (const FieldAccess& a : passes_[pass]->accesses)
    if (a.field == name) return a.access;
  return static_cast<usph_access>(0);
}

int Bench::column(const char* field, int component) const {
  const int f = initial_.find(field);
  for (std::size_t c = 0; c < columns_.size(); ++c)
    if (columns_[c].field == f && columns_[c].component == component) return static_cast<int>(c);
  return -1;
}

int32_t Bench::id(uint32_t i) const { return initial_.ints(initial_.find(USPH_FIELD_ID))[i]; }

bool Bench::has_zero_weight(uint32_t i, const RunSettings& settings) const {
  return settings.holes ? id(i) % 3 == 0 : settings.weight == 0.0f;
}

}  // namespace usph::engine::conform
