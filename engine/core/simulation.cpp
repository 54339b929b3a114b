#include "simulation.hpp"

#include "spawn.hpp"

#include <usph/standard_names.h>

#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <cmath>
#include <mutex>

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

}  // namespace

Simulation::Simulation(const SceneDesc& scene) : scene_(scene) {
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
  engine::spawn_particles(scene_, particles_);
  blender_ = std::make_unique<Blender>(scene_, particles_);
  step_durations_.reserve(1 << 16);
  prepare();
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

void Simulation::evaluate_behaviors() {
  blender_->evaluate(time_, particles_);
  std::vector<int>& active = active_scratch_;
  active.clear();
  for (int t = 0; t < blender_->type_count(); ++t)
    if (blender_->active(t)) active.push_back(t);
  if (graph_built_ && active == scheduled_types_) return;
  // The active set changed: rebuild the graph (rare; allocation is fine here).
  std::vector<const BehaviorType*> types;
  for (int t : active) types.push_back(&blender_->type(t));
  try {
    graph_ = PassGraph::build(types, particles_);
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(fmt::format("{}:/behaviors: {}", scene_.file.string(), e.what()));
  }
  scheduled_types_ = active;
  graph_built_ = true;
  ++graph_builds_;
  accumulated_ = graph_.accumulated_fields();
  if (std::find(accumulated_.begin(), accumulated_.end(), acceleration_) == accumulated_.end())
    accumulated_.push_back(acceleration_);
  const std::size_t nodes = graph_.nodes().size();
  contexts_.assign(nodes, usph_pass_context{});
  field_views_.assign(nodes, {});
  pass_seconds_.assign(nodes, 0.0);
  group_seconds_.assign(graph_.groups().size(), 0.0);
  pass_nanoseconds_.clear();
  for (std::size_t n = 0; n < nodes; ++n) {
    pass_nanoseconds_.push_back(std::make_unique<std::atomic<int64_t>>(0));
    const GraphNode& node = graph_.nodes()[n];
    for (std::size_t k = 0; k < node.field_ids.size(); ++k) {
      usph_field_view view{};
      view.struct_size = sizeof(usph_field_view);
      view.type = particles_.info(node.field_ids[k]).type;
      view.access = node.pass->accesses[k].access;
      view.name = node.pass->accesses[k].field.c_str();
      field_views_[n].push_back(view);
    }
  }
  spdlog::debug("pass graph rebuilt: {} passes in {} groups", nodes, graph_.groups().size());
}

void Simulation::sort_and_search() {
  const auto start = Clock::now();
  const PositionArrays positions{particles_.floats(position_, 0), particles_.floats(position_, 1),
                                 particles_.floats(position_, 2), particles_.size()};
  const float h = static_cast<float>(scene_.support_radius());
  const unsigned dim = static_cast<unsigned>(scene_.dimension);
  search_.compute_sort_order(positions, h, dim);
  particles_.permute(search_.sort_order());
  const float factor = std::max(1.0f, graph_.max_radius_factor());
  searched_radius_factor_ = factor;
  const PositionArrays sorted{particles_.floats(position_, 0), particles_.floats(position_, 1),
                              particles_.floats(position_, 2), particles_.size()};
  search_.build(sorted, h * factor, dim);
  times_.neighbor_search += seconds_since(start);
}

void Simulation::prepare_contexts(double dt) {
  for (std::size_t n = 0; n < contexts_.size(); ++n) {
    const GraphNode& node = graph_.nodes()[n];
    const int type = scheduled_types_[node.slot];
    for (std::size_t k = 0; k < node.field_ids.size(); ++k)
      for (int c = 0; c < 3; ++c)
        field_views_[n][k].data[c] =
            (c == 0 || particles_.info(node.field_ids[k]).type == USPH_FIELD_VEC3) ? particles_.data(node.field_ids[k], c) : nullptr;
    usph_pass_context& ctx = contexts_[n];
    ctx.struct_size = sizeof(usph_pass_context);
    ctx.dimension = static_cast<uint32_t>(scene_.dimension);
    ctx.kernel = scene_.kernel;
    ctx.particle_count = particles_.size();
    ctx.time = time_;
    ctx.dt = dt;
    ctx.support_radius = static_cast<float>(scene_.support_radius());
    ctx.particle_spacing = static_cast<float>(scene_.spacing);
    ctx.behavior_id = blender_->type(type).id.c_str();
    ctx.pass_name = node.pass->name.c_str();
    ctx.fields = field_views_[n].data();
    ctx.field_count = static_cast<uint32_t>(field_views_[n].size());
    ctx.properties = blender_->property_views(type).data();
    ctx.property_count = static_cast<uint32_t>(blender_->property_views(type).size());
    ctx.weight = blender_->weight_data(type);
    ctx.weight_stride = blender_->weight_stride(type);
  }
}

double Simulation::choose_time_step() {
  if (scene_.fixed_step > 0) return scene_.fixed_step;
  double dt = scene_.max_step;
  const double spacing = scene_.spacing;
  if (max_speed_ > 0) dt = std::min(dt, scene_.cfl * spacing / max_speed_);
  if (max_acceleration_ > 0) dt = std::min(dt, scene_.cfl * std::sqrt(spacing / max_acceleration_));
  for (int type : scheduled_types_) {
    const BehaviorType& behavior = blender_->type(type);
    if (!behavior.time_step_bound) continue;
    usph_pass_context ctx{};
    ctx.struct_size = sizeof(usph_pass_context);
    ctx.dimension = static_cast<uint32_t>(scene_.dimension);
    ctx.kernel = scene_.kernel;
    ctx.particle_count = particles_.size();
    ctx.time = time_;
    ctx.support_radius = static_cast<float>(scene_.support_radius());
    ctx.particle_spacing = static_cast<float>(spacing);
    ctx.behavior_id = behavior.id.c_str();
    ctx.pass_name = "time_step_bound";
    ctx.properties = blender_->property_views(type).data();
    ctx.property_count = static_cast<uint32_t>(blender_->property_views(type).size());
    ctx.weight = blender_->weight_data(type);
    ctx.weight_stride = blender_->weight_stride(type);
    const double bound = behavior.time_step_bound(&ctx);
    if (bound > 0) dt = std::min(dt, bound);
  }
  if (step_limit_time_ > time_) {
    const double remaining = step_limit_time_ - time_;
    // Land on the limit exactly; stretch by up to 1% rather than leave a sliver of a step.
    if (dt >= remaining * 0.99) dt = remaining;
    else if (dt > remaining * 0.5) dt = remaining * 0.5;
  }
  return dt;
}

void Simulation::fail_pass(const GraphNode& node, const std::string& message) const {
  throw SimulationError(fmt::format("step {} at t = {:.6g} s: pass '{}' of behavior '{}' (plugin '{}' {}, {}) failed: {}",
                                    steps_, time_, node.pass->name, node.type->id, node.type->plugin->name,
                                    node.type->plugin->version, node.type->plugin->file.string(), message));
}

void Simulation::run_group(const PassGroup& group, double dt) {
  (void)dt;
  std::mutex error_mutex;
  std::string error;
  int error_node = -1;
  const uint32_t n = particles_.size();
  tbb::parallel_for(tbb::blocked_range<uint32_t>(0, n, kBlockSize), [&](const tbb::blocked_range<uint32_t>& r) {
    usph_batch batch{};
    batch.struct_size = sizeof(usph_batch);
    batch.begin = r.begin();
    batch.end = r.end();
    batch.neighbor_offsets = search_.offsets();
    batch.neighbor_indices = search_.indices();
    batch.cluster_id = -1;
    char text[512] = {0};
    usph_message message{sizeof(usph_message), sizeof(text), text};
    for (int node : group.nodes) {
      const auto start = Clock::now();
      const uint32_t status = graph_.nodes()[node].pass->run(&contexts_[node], &batch, &message);
      pass_nanoseconds_[node]->fetch_add(
          std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now() - start).count(), std::memory_order_relaxed);
      if (status != USPH_OK) {
        std::lock_guard lock(error_mutex);
        if (error_node < 0) error_node = node, error = text[0] ? text : "unspecified error";
        return;
      }
    }
  });
  if (error_node >= 0) fail_pass(graph_.nodes()[error_node], error);
}

void Simulation::run_cluster_group(const PassGroup& group, double dt) {
  (void)dt;
  const GraphNode& node = graph_.nodes()[group.nodes.front()];
  const int field = particles_.find(node.pass->cluster_field);
  const int32_t* cluster = particles_.ints(field);
  const uint32_t n = particles_.size();
  // Counting sort of particle indices by cluster id (ids < 0: in no cluster).
  int32_t max_id = -1;
  for (uint32_t i = 0; i < n; ++i) max_id = std::max(max_id, cluster[i]);
  cluster_offsets_.assign(std::size_t(max_id) + 2, 0);
  for (uint32_t i = 0; i < n; ++i)
    if (cluster[i] >= 0) ++cluster_offsets_[cluster[i] + 1];
  for (std::size_t c = 1; c < cluster_offsets_.size(); ++c) cluster_offsets_[c] += cluster_offsets_[c - 1];
  cluster_members_.resize(cluster_offsets_.back());
  cluster_ids_.assign(cluster_offsets_.begin(), cluster_offsets_.end() - 1);  // fill cursor per cluster
  for (uint32_t i = 0; i < n; ++i)
    if (cluster[i] >= 0) cluster_members_[cluster_ids_[cluster[i]]++] = i;

  std::mutex error_mutex;
  std::string error;
  const auto start = Clock::now();
  tbb::parallel_for(int32_t(0), max_id + 1, [&](int32_t c) {
    const uint32_t begin = cluster_offsets_[c], end = cluster_offsets_[c + 1];
    if (begin == end) return;
    usph_batch batch{};
    batch.struct_size = sizeof(usph_batch);
    batch.members = cluster_members_.data() + begin;
    batch.member_count = end - begin;
    batch.cluster_id = c;
    char text[512] = {0};
    usph_message message{sizeof(usph_message), sizeof(text), text};
    if (node.pass->run(&contexts_[group.nodes.front()], &batch, &message) != USPH_OK) {
      std::lock_guard lock(error_mutex);
      if (error.empty()) error = text[0] ? text : "unspecified error";
    }
  });
  pass_nanoseconds_[group.nodes.front()]->fetch_add(
      std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now() - start).count());
  if (!error.empty()) fail_pass(node, error);
}

void Simulation::integrate_velocities(double dt) {
  const float h = static_cast<float>(dt);
  float* v[3] = {particles_.floats(velocity_, 0), particles_.floats(velocity_, 1), particles_.floats(velocity_, 2)};
  const float* a[3] = {particles_.floats(acceleration_, 0), particles_.floats(acceleration_, 1),
                       particles_.floats(acceleration_, 2)};
  const int32_t* fixed = particles_.ints(fixed_);
  const Extremes extremes = tbb::parallel_reduce(
      tbb::blocked_range<uint32_t>(0, particles_.size(), 4096), Extremes{},
      [&](const tbb::blocked_range<uint32_t>& r, Extremes e) {
        for (uint32_t i = r.begin(); i < r.end(); ++i) {
          if (fixed[i]) continue;
          const float a2 = a[0][i] * a[0][i] + a[1][i] * a[1][i] + a[2][i] * a[2][i];
          for (int c = 0; c < 3; ++c) v[c][i] += h * a[c][i];
          const float v2 = v[0][i] * v[0][i] + v[1][i] * v[1][i] + v[2][i] * v[2][i];
          if (!std::isfinite(a2 + v2) && e.bad < 0) e.bad = i;
          e.speed2 = std::max(e.speed2, v2);
          e.acceleration2 = std::max(e.acceleration2, a2);
        }
        return e;
      },
      [](Extremes x, const Extremes& y) {
        x.speed2 = std::max(x.speed2, y.speed2);
        x.acceleration2 = std::max(x.acceleration2, y.acceleration2);
        if (x.bad < 0) x.bad = y.bad;
        return x;
      });
  if (extremes.bad >= 0) {
    const int32_t id = particles_.ints(particles_.find(USPH_FIELD_ID))[extremes.bad];
    throw SimulationError(fmt::format("step {} at t = {:.6g} s: particle {} (set '{}') has a non-finite velocity or acceleration",
                                      steps_, time_, id, scene_.sets[particles_.ints(set_)[extremes.bad]].name));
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
      for (uint32_t i = r.begin(); i < r.end(); ++i)
        if (!fixed[i]) x[c][i] += h * v[c][i];
  });
}

void Simulation::step() {
  const auto start = Clock::now();
  if (!prepared_) prepare();
  prepared_ = false;

  const double dt = choose_time_step();
  prepare_contexts(dt);
  const uint32_t n = particles_.size();
  for (int field : accumulated_) {
    const int components = particles_.info(field).type == USPH_FIELD_VEC3 ? 3 : 1;
    for (int c = 0; c < components; ++c) {
      float* values = particles_.floats(field, c);
      std::fill(values, values + n, 0.0f);
    }
  }

  bool velocities_done = false;
  for (std::size_t g = 0; g < graph_.groups().size(); ++g) {
    const PassGroup& group = graph_.groups()[g];
    if (group.stage == USPH_STAGE_UPDATE && !velocities_done) {
      const auto t = Clock::now();
      integrate_velocities(dt);
      velocities_done = true;
      times_.integration += seconds_since(t);
    }
    const auto group_start = Clock::now();
    if (group.cluster) run_cluster_group(group, dt);
    else run_group(group, dt);
    group_seconds_[g] += seconds_since(group_start);
  }
  const auto t = Clock::now();
  if (!velocities_done) integrate_velocities(dt);
  integrate_positions(dt);
  times_.integration += seconds_since(t);

  for (std::size_t k = 0; k < pass_nanoseconds_.size(); ++k)
    pass_seconds_[k] = 1e-9 * double(pass_nanoseconds_[k]->load(std::memory_order_relaxed));
  time_ += dt;
  last_dt_ = dt;
  ++steps_;
  const double duration = seconds_since(start);
  times_.total += duration;
  step_durations_.push_back(duration);
}

}  // namespace usph::engine
