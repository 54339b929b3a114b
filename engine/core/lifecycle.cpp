// A particle's life: weight transitions (a behavior told when its weight on a particle turns
// positive or returns to 0), emit passes (behaviors creating particles) and expired particles
// (removed at the end of the step). All of it costs nothing in a scene whose behaviors use none.
#include "simulation.hpp"

#include "in_flight.hpp"
#include "spawn.hpp"

#include <usph/standard_names.h>

#include <fmt/format.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <mutex>

namespace usph::engine {
namespace {

// Particles per transition batch (and per bit of Simulation::TransitionSlot::block_kinds).
constexpr uint32_t kTransitionBlock = 512;
constexpr uint8_t kRose = 1, kFell = 2;  // block_kinds bits

// At most this many particles created by one emit call: a count beyond it is a plugin's error,
// not a request to honour.
constexpr uint32_t kMaxEmittedPerCall = 1u << 24;

// Which transitions a pass runs on, as block_kinds bits.
uint8_t kinds_of(const PassDecl& pass) {
  return uint8_t(((pass.flags & USPH_PASS_ON_WEIGHT_RISE) ? kRose : 0) | ((pass.flags & USPH_PASS_ON_WEIGHT_FALL) ? kFell : 0));
}

bool has_emit_pass(const BehaviorType& type) {
  return std::any_of(type.passes.begin(), type.passes.end(), [](const PassDecl& p) { return p.kind == USPH_PASS_EMIT; });
}

}  // namespace

// ---- set up ----------------------------------------------------------------------------------

void Simulation::set_up_lifecycle() {
  expired_ = particles_.find(USPH_FIELD_EXPIRED);
  next_id_ = particles_.size();  // spawn_particles numbers them 0..n-1
  transition_slot_.assign(blender_->type_count(), -1);
  for (int t = 0; t < blender_->type_count(); ++t) {
    const BehaviorType& type = blender_->type(t);
    TransitionSlot slot;
    bool any = false;
    for (const PassDecl& pass : type.passes)
      if (runs_on_transitions(pass)) {
        any = true;
        slot.has_neighbor_pass = slot.has_neighbor_pass || pass.kind == USPH_PASS_NEIGHBOR;
      }
    if (!any) continue;
    slot.type = t;
    slot.had_field = particles_.add_field({"had_weight_" + type.id, USPH_FIELD_INT, 0.0, "1",
                                           "1 where behavior '" + type.id + "' had weight at the previous step (weight transitions).",
                                           "engine"});
    transition_slot_[t] = static_cast<int>(transitions_.size());
    transitions_.push_back(std::move(slot));
  }

  for (std::size_t k = 0; k < scene_.behaviors.size(); ++k) {
    const BehaviorInstanceDesc& b = scene_.behaviors[k];
    if (!has_emit_pass(*b.type)) continue;
    // Its particles do not exist yet when it emits: its weight can depend on set and time only.
    for (std::size_t r = 0; r < b.tracks.size(); ++r)
      if (!b.tracks[r].per_set())
        throw std::invalid_argument(fmt::format(
            "{}:{}: behavior '{}' ({}) creates particles, so its weight can depend on particle sets and time only "
            "(no region, field range or curve over a field)",
            scene_.file.string(), b.tracks[r].pointer.empty() ? b.pointer : b.tracks[r].pointer, b.name, b.type_id));
    int type = -1;
    for (int t = 0; t < blender_->type_count(); ++t)
      if (&blender_->type(t) == b.type) type = t;
    for (const PassDecl& pass : b.type->passes) {
      if (pass.kind != USPH_PASS_EMIT) continue;
      Emitter e;
      e.instance = k;
      e.type = type;
      e.pass = &pass;
      for (const FieldAccess& a : pass.accesses) {
        const int field = particles_.find(a.field);
        if (field < 0)
          throw std::invalid_argument(fmt::format(
              "{}:{}: emit pass '{}' of behavior '{}' accesses field '{}', which neither the engine nor any behavior of the scene declares",
              scene_.file.string(), b.pointer, pass.name, b.type_id, a.field));
        e.field_ids.push_back(field);
        usph_field_view view{};
        view.struct_size = sizeof(usph_field_view);
        view.type = particles_.info(field).type;
        view.access = a.access;
        view.name = a.field.c_str();
        e.views.push_back(view);
        const FieldInfo& info = particles_.info(field);
        e.extras.push_back({info.components, info.capacity, {nullptr, nullptr, nullptr}});
      }
      e.properties = InstanceProperties(b);
      e.set_weight.assign(scene_.sets.size(), 0.0f);
      emitters_.push_back(std::move(e));
    }
  }
}

// ---- weight transitions ------------------------------------------------------------------------

// A type that had weight somewhere at the previous step and has none now still runs this step,
// so its FALL passes see the particles it leaves (the step after, had_weight is back at its
// initial 0 and the type costs nothing).
bool Simulation::type_pending_fall(int type) const {
  const int slot = transition_slot_.empty() ? -1 : transition_slot_[type];
  return slot >= 0 && !particles_.at_initial(transitions_[slot].had_field);
}

// After the weights of the step are evaluated on the sorted particles: each particle's
// transition, had_weight updated, and which blocks hold a rise or a fall.
void Simulation::update_transitions() {
  const uint32_t n = particles_.size();
  const uint32_t blocks = (n + kTransitionBlock - 1) / kTransitionBlock;
  for (TransitionSlot& slot : transitions_) {
    slot.kinds = 0;
    const bool scheduled = std::find(scheduled_types_.begin(), scheduled_types_.end(), slot.type) != scheduled_types_.end();
    if (!scheduled) continue;  // no weight now, none before: nothing rose or fell
    slot.transition.resize(n);
    slot.block_kinds.resize(blocks);
    const float* weight = blender_->weight_data(slot.type);
    const uint32_t stride = blender_->weight_stride(slot.type);
    int32_t* had = particles_.ints(slot.had_field);
    uint8_t* transition = slot.transition.data();
    uint8_t* block_kinds = slot.block_kinds.data();
    slot.kinds = tbb::parallel_reduce(
        tbb::blocked_range<uint32_t>(0, blocks, 16), uint8_t{0},
        [&](const tbb::blocked_range<uint32_t>& r, uint8_t kinds) {
          for (uint32_t b = r.begin(); b < r.end(); ++b) {
            uint8_t block = 0;
            for (uint32_t i = b * kTransitionBlock; i < std::min(n, (b + 1) * kTransitionBlock); ++i) {
              const int32_t now = weight[i * stride] > 0.0f ? 1 : 0;
              const uint8_t t = now > had[i] ? USPH_TRANSITION_ROSE : now < had[i] ? USPH_TRANSITION_FELL : USPH_TRANSITION_NONE;
              transition[i] = t;
              block |= t == USPH_TRANSITION_ROSE ? kRose : t == USPH_TRANSITION_FELL ? kFell : 0;
              had[i] = now;
            }
            block_kinds[b] = block;
            kinds |= block;
          }
          return kinds;
        },
        [](uint8_t a, uint8_t b) { return uint8_t(a | b); });
    // Weight nowhere any more: had_weight is 0 everywhere, which lets the next steps skip the type.
    if (!blender_->active(slot.type)) particles_.reset_to_initial(slot.had_field);
  }
}

// Neighbor passes on transitions take neighbor lists, built only on the steps that have a
// transition for them.
bool Simulation::transition_lists_needed() const {
  return std::any_of(transitions_.begin(), transitions_.end(),
                     [](const TransitionSlot& s) { return s.has_neighbor_pass && s.kinds != 0; });
}

// Settling moves the particles: the clock starts with every weighted particle rising again.
void Simulation::forget_transitions() {
  for (const TransitionSlot& slot : transitions_) particles_.reset_to_initial(slot.had_field);
}

// A pass on transitions, on the blocks that hold a transition of its kind only.
void Simulation::run_transition_group(const PassGroup& group) {
  const int node_index = group.nodes.front();
  const GraphNode& node = graph_.nodes()[node_index];
  const TransitionSlot& slot = transitions_[transition_slot_[scheduled_types_[node.slot]]];
  const uint8_t wanted = kinds_of(*node.pass);
  if ((slot.kinds & wanted) == 0) return;
  const uint32_t n = particles_.size();
  const uint32_t blocks = (n + kTransitionBlock - 1) / kTransitionBlock;
  std::mutex error_mutex;
  std::string error;
  const auto start = std::chrono::steady_clock::now();
  tbb::parallel_for(tbb::blocked_range<uint32_t>(0, blocks, 1), [&](const tbb::blocked_range<uint32_t>& r) { tbb::this_task_arena::isolate([&] {
    InFlightSlot& running = in_flight().thread_slot();
    char text[512] = {0};
    usph_message message{sizeof(usph_message), sizeof(text), text};
    for (uint32_t b = r.begin(); b < r.end(); ++b) {
      if ((slot.block_kinds[b] & wanted) == 0) continue;
      usph_batch batch{};
      batch.struct_size = sizeof(usph_batch);
      batch.begin = b * kTransitionBlock;
      batch.end = std::min(n, (b + 1) * kTransitionBlock);
      batch.cluster_id = -1;
      if (node.pass->kind == USPH_PASS_NEIGHBOR) {
        batch.neighbor_offsets = search_.offsets();
        batch.neighbor_indices = search_.indices();
      }
      InFlight::enter(running, node.type, node.pass->name.c_str(), batch.begin, batch.end, steady_now_ns());
      const uint32_t status = node.pass->run(&contexts_[node_index], &batch, &message);
      InFlight::leave(running);
      if (status != USPH_OK) {
        std::lock_guard lock(error_mutex);
        if (error.empty()) error = text[0] ? text : "unspecified error";
        return;
      }
    }
  }); });
  pass_times_.add_since(node_index, start);
  if (!error.empty()) fail_pass(node, error);
}

// ---- emit passes -------------------------------------------------------------------------------

// Before the step's sort, so the new particles are in its neighbor search. Serial, in scene
// order: the same particles in the same order for any thread count. True when any was created.
bool Simulation::emit_particles() {
  const uint32_t before = particles_.size();
  for (std::size_t e = 0; e < emitters_.size(); ++e) emit_instance(e);
  if (particles_.size() == before) return false;
  refresh_index_of_id();  // new ids; the sort then scatters the indices
  return true;
}

void Simulation::emit_instance(std::size_t index) {
  Emitter& e = emitters_[index];
  const BehaviorInstanceDesc& b = scene_.behaviors[e.instance];
  // The instance's weight on each set now (its tracks select by set and time only).
  bool any = false;
  for (std::size_t s = 0; s < scene_.sets.size(); ++s) {
    bool selected = false;
    double weight = 1;
    for (const Track& t : b.tracks)
      if (t.sets.empty() || t.sets[s]) selected = true, weight *= t.weight.scalar_at(time_);
    e.set_weight[s] = selected ? static_cast<float>(std::min(1.0, weight)) : 0.0f;
    any = any || e.set_weight[s] > 0;
  }
  if (!any) return;  // weight 0: no emission
  e.properties.at(b, time_);  // the instance's own property values now: one value for all (stride 0)
  const auto point_views = [&] {
    for (std::size_t k = 0; k < e.field_ids.size(); ++k)
      for (int c = 0; c < 3; ++c)
        e.views[k].data[c] = c < ParticleStore::arrays(particles_.info(e.field_ids[k]).type)
                                 ? particles_.data(e.field_ids[k], c)
                                 : nullptr;
  };
  point_views();
  // dt: the previous step's; this step's is chosen after the sort, which must see the new particles.
  usph_pass_context ctx = scene_context(b.type->id.c_str(), e.pass->name.c_str(), last_dt_);
  ctx.fields = e.views.data();
  ctx.field_count = static_cast<uint32_t>(e.views.size());
  ctx.field_extras = e.extras.data();
  ctx.properties = e.properties.views();
  ctx.property_count = e.properties.count();
  ctx.weight = e.set_weight.data();  // emit: the weight on set s is weight[s]
  ctx.weight_stride = 1;

  const auto fail = [&](const std::string& message) {
    throw SimulationError(fmt::format("step {} at t = {:.6g} s: emit pass '{}' of behavior '{}' (plugin '{}' {}, {}; {}:{}) failed: {}",
                                      steps_, time_, e.pass->name, b.type->id, b.type->plugin->name, b.type->plugin->version,
                                      b.type->plugin->file.string(), scene_.file.string(), b.pointer, message));
  };
  char text[512] = {0};
  usph_message message{sizeof(usph_message), sizeof(text), text};
  usph_emission emission{sizeof(usph_emission), 0, -1};
  InFlightSlot& running = in_flight().engine_slot();
  InFlight::enter(running, b.type, e.pass->name.c_str(), 0, 0, steady_now_ns());
  const uint32_t emitted = e.pass->emit(&ctx, &emission, &message);
  InFlight::leave(running);
  if (emitted != USPH_OK) fail(text[0] ? text : "unspecified error");
  if (emission.count == 0) return;
  if (emission.set < 0 || emission.set >= static_cast<int32_t>(scene_.sets.size()))
    fail(fmt::format("asked for {} particles in set {}; the scene's sets are 0..{}", emission.count, emission.set,
                     scene_.sets.size() - 1));
  if (e.set_weight[emission.set] <= 0)
    fail(fmt::format("asked for {} particles in set '{}', where its weight is 0 now", emission.count,
                     scene_.sets[emission.set].name));
  if (emission.count > kMaxEmittedPerCall || particles_.size() + uint64_t(emission.count) > 0x7fffffffu ||
      next_id_ + emission.count > 0x7fffffffu)
    fail(fmt::format("asked for {} particles: beyond what one step may create or ids can number", emission.count));

  const uint32_t first = particles_.size();
  particles_.resize(first + emission.count);  // every field at its initial value
  initialize_set_particles(scene_, static_cast<std::size_t>(emission.set), particles_, first, next_id_);
  next_id_ += emission.count;
  created_ += emission.count;

  // The pass sets what the new particles are: one batch over them.
  point_views();
  ctx.particle_count = particles_.size();
  ctx.weight = &e.set_weight[emission.set];
  ctx.weight_stride = 0;
  usph_batch batch{};
  batch.struct_size = sizeof(usph_batch);
  batch.begin = first;
  batch.end = particles_.size();
  batch.cluster_id = -1;
  InFlight::enter(running, b.type, e.pass->name.c_str(), batch.begin, batch.end, steady_now_ns());
  const uint32_t status = e.pass->run(&ctx, &batch, &message);
  InFlight::leave(running);
  if (status != USPH_OK) fail(text[0] ? text : "unspecified error");
}

// ---- expired particles -------------------------------------------------------------------------

// At the end of the step: the particles whose `expired` is not 0 go, the others keep their order.
void Simulation::remove_expired() {
  if (expired_ < 0 || particles_.at_initial(expired_)) return;
  const ParticleStore& store = particles_;
  const int32_t* expired = store.ints(expired_);
  const uint32_t n = particles_.size();
  if (std::none_of(expired, expired + n, [](int32_t x) { return x != 0; })) return;
  survivors_.clear();
  for (uint32_t i = 0; i < n; ++i)
    if (expired[i] == 0) survivors_.push_back(i);
  removed_ += n - survivors_.size();
  particles_.permute(survivors_);  // a shorter order: the others are removed
  refresh_index_of_id();           // the removed ids: USPH_NO_PARTICLE
  prepared_ = false;
}

}  // namespace usph::engine
