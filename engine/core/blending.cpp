#include "blending.hpp"

#include <usph/standard_names.h>

#include <fmt/format.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <stdexcept>
#include <limits>
#include <set>
#include <string_view>
#include <utility>

namespace usph::engine {
namespace {

constexpr std::size_t kMaxContributors = 64;  // instances blending one property name
constexpr uint32_t kBlendBlock = 4096;             // particles per parallel task
constexpr uint32_t kChunk = 512;              // particles per sweep of a track (stack buffers)

template <class F>
void for_blocks(uint32_t n, F&& f) {
  tbb::parallel_for(tbb::blocked_range<uint32_t>(0, n, kBlendBlock),
                    [&](const tbb::blocked_range<uint32_t>& r) { f(r.begin(), r.end()); });
}

// The float comparisons x >= float_at_or_above(lo) and x <= float_at_or_below(hi) are exactly
// double(x) >= lo and double(x) <= hi, for every float x: bounds rounded inwards.
float float_at_or_above(double lo) {
  if (lo > std::numeric_limits<float>::max()) return std::numeric_limits<float>::infinity();
  if (lo < -std::numeric_limits<float>::max()) return -std::numeric_limits<float>::infinity();
  const auto f = static_cast<float>(lo);
  return double(f) < lo ? std::nextafter(f, std::numeric_limits<float>::infinity()) : f;
}
float float_at_or_below(double hi) { return -float_at_or_above(-hi); }

bool is_float_type(usph_property_type t) { return t == USPH_PROP_SCALAR || t == USPH_PROP_VEC3; }
int components(usph_property_type t) { return t == USPH_PROP_VEC3 ? 3 : 1; }

bool is_shared_name(std::string_view name) {
#define USPH_SHARED_NAME(n, type, unit) n,
  static const std::set<std::string_view> shared = {USPH_STANDARD_PROPERTIES(USPH_SHARED_NAME)};
#undef USPH_SHARED_NAME
  return shared.count(name) > 0;
}

// Blends one component over the contributors active on a particle (weights[k] > 0).
double blend(usph_blend_rule rule, const double* values, const float* weights, std::size_t count) {
  double sum = 0, weight_sum = 0, best_weight = -1, dominant = values[0];
  double lo = std::numeric_limits<double>::max(), hi = std::numeric_limits<double>::lowest();
  for (std::size_t k = 0; k < count; ++k) {
    if (weights[k] <= 0) continue;
    sum += weights[k] * values[k];
    weight_sum += weights[k];
    lo = std::min(lo, values[k]);
    hi = std::max(hi, values[k]);
    if (weights[k] > best_weight) best_weight = weights[k], dominant = values[k];
  }
  if (weight_sum == 0) return values[0];  // no contributor here: the type is not on it either
  switch (rule) {
    case USPH_BLEND_MEAN: return sum / weight_sum;
    case USPH_BLEND_SUM: return sum;
    case USPH_BLEND_MIN: return lo;
    case USPH_BLEND_MAX: return hi;
    case USPH_BLEND_DOMINANT: return dominant;
  }
  return dominant;
}

}  // namespace

Blender::Blender(const SceneDesc& scene, ParticleStore& particles) : scene_(&scene) {
  set_field_ = particles.find(USPH_FIELD_SET);
  position_field_ = particles.find(USPH_FIELD_POSITION);
  for (const auto& b : scene.behaviors) {
    auto it = std::find_if(types_.begin(), types_.end(), [&](const TypeSlot& t) { return t.type == b.type; });
    if (it == types_.end()) {
      types_.push_back(TypeSlot{b.type, {}, {}, 0, true, false, {}, {}});
      it = types_.end() - 1;
    }
    Instance instance{&b, static_cast<int>(it - types_.begin()), -1};
    FieldInfo weight{"weight_" + b.name, USPH_FIELD_FLOAT, 0.0, "1", "Weight of behavior instance '" + b.name + "'.", "engine"};
    instance.weight_field = particles.add_field(weight);
    instance.per_set = std::all_of(b.tracks.begin(), b.tracks.end(), [](const Track& t) { return t.per_set(); });
    for (const Track& t : b.tracks) {
      instance.over_field.push_back(t.over_time() ? -1 : particles.find(t.over));
      instance.where_field.push_back(t.where_field.empty() ? -1 : particles.find(t.where_field));
      for (std::size_t s = 0; s < scene.sets.size(); ++s) instance.set_selected.push_back(t.sets.empty() || t.sets[s]);
    }
    it->instances.push_back(static_cast<int>(instances_.size()));
    instances_.push_back(std::move(instance));
  }
  // Contributors of each property: the type's instances, and for shared names every instance
  // declaring the name with the same type.
  for (TypeSlot& slot : types_) {
    slot.blended.resize(slot.type->properties.size());
    slot.views.resize(slot.type->properties.size());
    for (std::size_t p = 0; p < slot.type->properties.size(); ++p) {
      const PropertyDecl& decl = slot.type->properties[p];
      for (std::size_t k = 0; k < instances_.size(); ++k) {
        const BehaviorType& other = *types_[instances_[k].type].type;
        const int q = other.find_property(decl.name);
        const bool own = &other == slot.type;
        if (q >= 0 && (own || (is_shared_name(decl.name) && other.properties[q].type == decl.type)))
          slot.blended[p].contributors.push_back({static_cast<int>(k), q});
      }
      if (slot.blended[p].contributors.size() > kMaxContributors)
        throw std::invalid_argument(fmt::format("{}: more than {} behavior instances declare property '{}'",
                                                scene.file.string(), kMaxContributors, decl.name));
      slot.blended[p].values.resize(slot.blended[p].contributors.size());
      usph_property_view& view = slot.views[p];
      view = usph_property_view{};
      view.struct_size = sizeof(usph_property_view);
      view.type = decl.type;
      view.name = decl.name.c_str();
    }
  }
}

const float* Blender::weight_data(int t) const {
  return types_[t].weight_uniform ? &types_[t].uniform_weight : types_[t].weights.data();
}

void Blender::evaluate(double time, ParticleStore& particles) {
  for (Instance& instance : instances_) evaluate_instance(instance, time, particles);
  for (TypeSlot& slot : types_) {
    evaluate_type_weight(slot, particles);
    for (std::size_t p = 0; p < slot.blended.size(); ++p) blend_property(slot, p, time, particles);
  }
}

void Blender::evaluate_instance(Instance& instance, double time, ParticleStore& particles) {
  if (instance.per_set ? weigh_by_set(instance, time, particles) : weigh_per_particle(instance, time, particles))
    return;
  // Weight 0 on every particle: the field back at its initial 0 (nothing to write from then on,
  // and the sort skips it), so an inactive instance costs nothing per step.
  instance.uniform = true;
  instance.value = 0.0f;
  particles.reset_to_initial(instance.weight_field);
}

// Weight by set: the product over the tracks selecting the set, 0 where none does. False when
// it is 0 everywhere (nothing written).
bool Blender::weigh_by_set(Instance& instance, double time, ParticleStore& particles) {
  const auto& tracks = instance.desc->tracks;
  const std::size_t sets = scene_->sets.size();
  instance.set_weight.assign(sets, 0.0f);
  for (std::size_t s = 0; s < sets; ++s) {
    bool selected = false;
    double weight = 1;
    for (const Track& t : tracks)
      if (t.sets.empty() || t.sets[s]) selected = true, weight *= t.weight.scalar_at(time);
    instance.set_weight[s] = selected ? static_cast<float>(weight) : 0.0f;
  }
  const auto& sw = instance.set_weight;
  if (std::all_of(sw.begin(), sw.end(), [](float x) { return x == 0.0f; })) return false;
  instance.uniform = std::all_of(sw.begin(), sw.end(), [&](float x) { return x == sw[0]; });
  instance.value = sw[0];
  const int32_t* set = std::as_const(particles).ints(set_field_);
  float* w = particles.floats(instance.weight_field);
  for_blocks(particles.size(), [&](uint32_t begin, uint32_t end) {
    for (uint32_t i = begin; i < end; ++i) w[i] = sw[set[i]];
  });
  return true;
}

// Per particle: the product over the tracks that select it, 0 where none does. Track by track
// over chunks of particles, so each selection test is a loop without branches. False when it
// is 0 everywhere (nothing written).
bool Blender::weigh_per_particle(Instance& instance, double time, ParticleStore& particles) {
  const ParticleStore& read = particles;
  const auto& tracks = instance.desc->tracks;
  std::vector<double>& time_weights = instance.time_weights;  // each track's curve at this time
  time_weights.resize(tracks.size());
  bool all_zero = true;  // a particle's weight is a product over the tracks that select it
  for (std::size_t k = 0; k < tracks.size(); ++k) {
    time_weights[k] = tracks[k].weight.scalar_at(time);
    all_zero = all_zero && (instance.over_field[k] < 0 ? time_weights[k] == 0 : tracks[k].weight.is_zero());
  }
  if (all_zero) return false;
  const int32_t* set = read.ints(set_field_);
  const float* x[3] = {read.floats(position_field_, 0), read.floats(position_field_, 1), read.floats(position_field_, 2)};
  const int dims = scene_->dimension;
  float* w = particles.floats(instance.weight_field);
  for_blocks(particles.size(), [&](uint32_t begin, uint32_t end) {
    float weight[kChunk];
    uint32_t selected[kChunk];
    for (uint32_t from = begin; from < end; from += kChunk) {
      const uint32_t count = std::min(kChunk, end - from);
      std::fill(weight, weight + count, 1.0f);
      std::fill(selected, selected + count, 0u);
      for (std::size_t k = 0; k < tracks.size(); ++k)
        apply_track(tracks[k], instance, k, read, set + from, from, count, dims, x, time_weights[k], weight, selected);
      for (uint32_t i = 0; i < count; ++i) w[from + i] = selected[i] ? weight[i] : 0.0f;
    }
  });
  instance.uniform = false;
  return true;
}

void Blender::evaluate_type_weight(TypeSlot& slot, const ParticleStore& particles) {
  const uint32_t n = particles.size();
  slot.weight_uniform = std::all_of(slot.instances.begin(), slot.instances.end(),
                                    [&](int k) { return instances_[k].uniform; });
  if (slot.weight_uniform) {
    float sum = 0;
    for (int k : slot.instances) sum += instances_[k].value;
    slot.uniform_weight = std::min(1.0f, sum);
    slot.active = slot.uniform_weight > 0 && n > 0;
    return;
  }
  slot.weights.resize(n);
  float* weights = slot.weights.data();
  const float peak = tbb::parallel_reduce(
      tbb::blocked_range<uint32_t>(0, n, kBlendBlock), 0.0f,
      [&](const tbb::blocked_range<uint32_t>& r, float best) {
        std::fill(weights + r.begin(), weights + r.end(), 0.0f);
        for (int k : slot.instances) {
          const float* w = particles.floats(instances_[k].weight_field);
          for (uint32_t i = r.begin(); i < r.end(); ++i) weights[i] += w[i];
        }
        for (uint32_t i = r.begin(); i < r.end(); ++i) {
          weights[i] = std::min(1.0f, weights[i]);
          best = std::max(best, weights[i]);
        }
        return best;
      },
      [](float a, float b) { return std::max(a, b); });
  slot.active = peak > 0;
}

void Blender::blend_property(TypeSlot& slot, std::size_t p, double time, const ParticleStore& particles) {
  const PropertyDecl& decl = slot.type->properties[p];
  Blended& b = slot.blended[p];
  usph_property_view& view = slot.views[p];
  const std::size_t count = b.contributors.size();
  for (std::size_t k = 0; k < count; ++k) b.values[k] = value_of(b.contributors[k]).curve.at(time);

  // One value for all particles when every contributor agrees, or only one has weight.
  std::size_t first_weighted = count;
  bool all_equal = true, weights_uniform = true;
  for (std::size_t k = 0; k < count; ++k) {
    const Instance& inst = instances_[b.contributors[k].instance];
    weights_uniform = weights_uniform && inst.uniform;
    if (inst.uniform && inst.value == 0) continue;  // contributes nowhere this step
    if (first_weighted == count) first_weighted = k;
    all_equal = all_equal && b.values[k] == b.values[first_weighted] &&
                value_of(b.contributors[k]).text == value_of(b.contributors[first_weighted]).text;
  }
  if (first_weighted == count) first_weighted = 0;
  if (all_equal || (weights_uniform && decl.type == USPH_PROP_STRING)) {
    const std::array<double, 3>& v = b.values[first_weighted];
    for (int c = 0; c < 3; ++c) b.uniform_float[c] = static_cast<float>(v[c]);
    b.uniform_int = static_cast<int32_t>(v[0]);
    b.uniform_string = value_of(b.contributors[first_weighted]).text.c_str();
    view.stride = 0;
    view.data = is_float_type(decl.type) ? static_cast<const void*>(b.uniform_float)
              : decl.type == USPH_PROP_STRING ? static_cast<const void*>(&b.uniform_string)
                                              : static_cast<const void*>(&b.uniform_int);
    return;
  }

  if (decl.type != USPH_PROP_STRING && blend_by_set(slot, b, decl, view, particles)) return;

  blend_per_particle(b, decl, view, particles);
}

// Per particle: the contributors' weights on it, then the rule per component.
void Blender::blend_per_particle(Blended& b, const PropertyDecl& decl, usph_property_view& view,
                                 const ParticleStore& particles) {
  const uint32_t n = particles.size();
  const std::size_t count = b.contributors.size();
  const int nc = components(decl.type);
  if (is_float_type(decl.type)) b.floats.resize(std::size_t(n) * nc);
  else if (decl.type == USPH_PROP_STRING) b.strings.resize(n);
  else b.ints.resize(n);
  std::array<const float*, kMaxContributors> weight_of{};
  for (std::size_t k = 0; k < count; ++k) weight_of[k] = particles.floats(instances_[b.contributors[k].instance].weight_field);
  if (is_float_type(decl.type) && decl.blend == USPH_BLEND_MEAN) {  // the usual rule, contributor by contributor
    for_blocks(n, [&](uint32_t begin, uint32_t end) {
      double sum[kChunk], weight_sum[kChunk];
      for (uint32_t from = begin; from < end; from += kChunk) {
        const uint32_t chunk = std::min(kChunk, end - from);
        for (int c = 0; c < nc; ++c) {
          std::fill(sum, sum + chunk, 0.0);
          std::fill(weight_sum, weight_sum + chunk, 0.0);
          for (std::size_t k = 0; k < count; ++k) {
            const float* w = weight_of[k] + from;
            const double value = b.values[k][c];
            for (uint32_t i = 0; i < chunk; ++i) {
              const double positive = std::max(w[i], 0.0f);  // weights are never negative; 0 adds nothing
              sum[i] += positive * value;
              weight_sum[i] += positive;
            }
          }
          const double fallback = b.values[0][c];  // no contributor: the type is not on it either
          for (uint32_t i = 0; i < chunk; ++i)
            b.floats[std::size_t(from + i) * nc + c] = static_cast<float>(weight_sum[i] == 0 ? fallback : sum[i] / weight_sum[i]);
        }
      }
    });
  } else {
    for_blocks(n, [&](uint32_t begin, uint32_t end) {
      std::array<float, kMaxContributors> w{};
      std::array<double, kMaxContributors> v{};
      for (uint32_t i = begin; i < end; ++i) {
        for (std::size_t k = 0; k < count; ++k) w[k] = weight_of[k][i];
        if (decl.type == USPH_PROP_STRING) {
          const std::size_t best = std::max_element(w.begin(), w.begin() + count) - w.begin();
          b.strings[i] = value_of(b.contributors[best]).text.c_str();
          continue;
        }
        for (int c = 0; c < nc; ++c) {
          for (std::size_t k = 0; k < count; ++k) v[k] = b.values[k][c];
          const double x = blend(decl.blend, v.data(), w.data(), count);
          if (is_float_type(decl.type)) b.floats[std::size_t(i) * nc + c] = static_cast<float>(x);
          else b.ints[i] = static_cast<int32_t>(x);
        }
      }
    });
  }
  view.stride = 1;
  view.data = is_float_type(decl.type) ? static_cast<const void*>(b.floats.data())
            : decl.type == USPH_PROP_STRING ? static_cast<const void*>(b.strings.data())
                                            : static_cast<const void*>(b.ints.data());
}

// When every contributor weighs by set (and time), the blend is one value per set. Sets the
// type is not on do not count: what a property holds where its type has weight 0 is never
// used, so a blend that is the same on every set the type is on is handed over uniform (two
// instances mixed at fixed weights, a fade over time). Otherwise each particle gets its set's
// value. Returns false when some contributor's weight varies within a set.
bool Blender::blend_by_set(TypeSlot& slot, Blended& b, const PropertyDecl& decl, usph_property_view& view,
                           const ParticleStore& particles) {
  const std::size_t count = b.contributors.size();
  const auto per_set = [&](const Contributor& c) { return instances_[c.instance].per_set; };
  if (!std::all_of(b.contributors.begin(), b.contributors.end(), per_set)) return false;
  const auto own_per_set = [&](int k) { return instances_[k].per_set; };
  if (!std::all_of(slot.instances.begin(), slot.instances.end(), own_per_set)) return false;
  const int nc = components(decl.type);
  const std::size_t sets = scene_->sets.size();
  b.set_values.resize(sets * nc);
  std::array<float, kMaxContributors> w{};
  std::array<double, kMaxContributors> v{};
  bool uniform = true;
  std::size_t first_on = sets;  // the first set the type is on
  for (std::size_t s = 0; s < sets; ++s) {
    for (std::size_t k = 0; k < count; ++k) w[k] = instances_[b.contributors[k].instance].set_weight[s];
    float type_weight = 0;
    for (int k : slot.instances) type_weight += instances_[k].set_weight[s];
    for (int c = 0; c < nc; ++c) {
      for (std::size_t k = 0; k < count; ++k) v[k] = b.values[k][c];
      b.set_values[s * nc + c] = blend(decl.blend, v.data(), w.data(), count);
    }
    if (type_weight == 0) continue;
    if (first_on == sets) first_on = s;
    for (int c = 0; c < nc; ++c) uniform = uniform && b.set_values[s * nc + c] == b.set_values[first_on * nc + c];
  }
  if (uniform) {
    const std::size_t from = first_on == sets ? 0 : first_on;
    for (int c = 0; c < nc; ++c) b.uniform_float[c] = static_cast<float>(b.set_values[from * nc + c]);
    b.uniform_int = static_cast<int32_t>(b.set_values[from * nc]);
    view.stride = 0;
    view.data = is_float_type(decl.type) ? static_cast<const void*>(b.uniform_float) : static_cast<const void*>(&b.uniform_int);
    return true;
  }
  const uint32_t n = particles.size();
  const int32_t* set = particles.ints(set_field_);
  const double* table = b.set_values.data();
  if (is_float_type(decl.type)) {
    b.floats.resize(std::size_t(n) * nc);
    for_blocks(n, [&](uint32_t begin, uint32_t end) {
      for (uint32_t i = begin; i < end; ++i)
        for (int c = 0; c < nc; ++c) b.floats[std::size_t(i) * nc + c] = static_cast<float>(table[std::size_t(set[i]) * nc + c]);
    });
  } else {
    b.ints.resize(n);
    for_blocks(n, [&](uint32_t begin, uint32_t end) {
      for (uint32_t i = begin; i < end; ++i) b.ints[i] = static_cast<int32_t>(table[set[i]]);
    });
  }
  view.stride = 1;
  view.data = is_float_type(decl.type) ? static_cast<const void*>(b.floats.data()) : static_cast<const void*>(b.ints.data());
  return true;
}

// One track on `count` particles from `first`: where it selects a particle, multiply the
// particle's weight by the track's curve (at the time, or at the particle's field value).
void Blender::apply_track(const Track& t, const Instance& instance, std::size_t k, const ParticleStore& particles,
                          const int32_t* set, uint32_t first, uint32_t count, int dims, const float* const* x,
                          double time_weight, float* weight, uint32_t* selected) const {
  const uint8_t* set_ok = instance.set_selected.data() + k * scene_->sets.size();
  uint32_t ok[kChunk];  // 32-bit lanes like the floats, so the loops below vectorize
  for (uint32_t i = 0; i < count; ++i) ok[i] = set_ok[set[i]];
  const auto keep_inside = [&](const float* value, double lo, double hi) {
    const float low = float_at_or_above(lo), high = float_at_or_below(hi);
    for (uint32_t i = 0; i < count; ++i) ok[i] &= static_cast<uint32_t>((value[i] >= low) & (value[i] <= high));
  };
  if (const int f = instance.where_field[k]; f >= 0) keep_inside(particles.floats(f) + first, t.where_min, t.where_max);
  if (t.region == RegionShape::box)
    for (int c = 0; c < dims; ++c) keep_inside(x[c] + first, t.region_min[c], t.region_max[c]);
  if (t.region == RegionShape::sphere) {  // |x - center| <= radius, in doubles like the box's bounds
    const double radius2 = t.region_radius * t.region_radius;
    for (uint32_t i = 0; i < count; ++i) {
      double distance2 = 0;
      for (int c = 0; c < dims; ++c) {
        const double d = double(x[c][first + i]) - t.region_center[c];
        distance2 += d * d;
      }
      ok[i] &= static_cast<uint32_t>(distance2 <= radius2);
    }
  }
  if (const int over = instance.over_field[k]; over >= 0) {
    const float* value = particles.floats(over) + first;
    for (uint32_t i = 0; i < count; ++i)
      if (ok[i]) weight[i] *= static_cast<float>(t.weight.scalar_at(value[i]));
  } else {
    // weight *= ok ? factor : 1, as a bit select (ok is 0 or 1) so that it vectorizes.
    const auto factor = std::bit_cast<uint32_t>(static_cast<float>(time_weight)), one = std::bit_cast<uint32_t>(1.0f);
    for (uint32_t i = 0; i < count; ++i) {
      const uint32_t all = 0u - ok[i];
      weight[i] *= std::bit_cast<float>((factor & all) | (one & ~all));
    }
  }
  for (uint32_t i = 0; i < count; ++i) selected[i] |= ok[i];
}

bool Blender::selects_any(int instance, std::size_t k, const ParticleStore& particles) const {
  const Instance& inst = instances_[instance];
  const int32_t* set = particles.ints(set_field_);
  const float* x[3] = {particles.floats(position_field_, 0), particles.floats(position_field_, 1),
                       particles.floats(position_field_, 2)};
  float weight[kChunk];
  uint32_t selected[kChunk];
  for (uint32_t from = 0; from < particles.size(); from += kChunk) {
    const uint32_t count = std::min(kChunk, particles.size() - from);
    std::fill(weight, weight + count, 1.0f);
    std::fill(selected, selected + count, 0u);
    apply_track(inst.desc->tracks[k], inst, k, particles, set + from, from, count, scene_->dimension, x, 1.0, weight, selected);
    if (std::any_of(selected, selected + count, [](uint32_t s) { return s != 0; })) return true;
  }
  return false;
}

std::vector<uint32_t> Blender::selected_per_set(int instance, const ParticleStore& particles) const {
  const Instance& inst = instances_[instance];
  const int32_t* set = particles.ints(set_field_);
  const float* x[3] = {particles.floats(position_field_, 0), particles.floats(position_field_, 1),
                       particles.floats(position_field_, 2)};
  std::vector<uint32_t> counts(scene_->sets.size(), 0);
  float weight[kChunk];
  uint32_t selected[kChunk];
  for (uint32_t from = 0; from < particles.size(); from += kChunk) {
    const uint32_t count = std::min(kChunk, particles.size() - from);
    std::fill(selected, selected + count, 0u);
    for (std::size_t k = 0; k < inst.desc->tracks.size(); ++k) {
      std::fill(weight, weight + count, 1.0f);
      apply_track(inst.desc->tracks[k], inst, k, particles, set + from, from, count, scene_->dimension, x, 1.0, weight, selected);
    }
    for (uint32_t i = 0; i < count; ++i)
      if (selected[i]) ++counts[set[from + i]];
  }
  return counts;
}

}  // namespace usph::engine
