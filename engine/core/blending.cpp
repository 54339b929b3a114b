#include "blending.hpp"

#include <algorithm>
#include <limits>

namespace usph::engine {
namespace {

bool is_float_type(usph_property_type t) { return t == USPH_PROP_SCALAR || t == USPH_PROP_VEC3; }
int components(usph_property_type t) { return t == USPH_PROP_VEC3 ? 3 : 1; }

// Blends one component over the instances active on a particle.
double blend(usph_blend_rule rule, const double* values, const float* weights, std::size_t count) {
  double sum = 0, weight_sum = 0, best_weight = -1, result = 0;
  double lo = std::numeric_limits<double>::max(), hi = std::numeric_limits<double>::lowest();
  for (std::size_t k = 0; k < count; ++k) {
    if (weights[k] <= 0) continue;
    sum += weights[k] * values[k];
    weight_sum += weights[k];
    lo = std::min(lo, values[k]);
    hi = std::max(hi, values[k]);
    if (weights[k] > best_weight) best_weight = weights[k], result = values[k];
  }
  if (weight_sum == 0) return values[0];  // no instance here: the value is never used
  switch (rule) {
    case USPH_BLEND_MEAN: return sum / weight_sum;
    case USPH_BLEND_SUM: return sum;
    case USPH_BLEND_MIN: return lo;
    case USPH_BLEND_MAX: return hi;
    case USPH_BLEND_DOMINANT: return result;
  }
  return result;
}

}  // namespace

BehaviorSlot::BehaviorSlot(const BehaviorType& type, std::vector<const BehaviorInstanceDesc*> instances, int set_count)
    : type_(&type), instances_(std::move(instances)) {
  for (const auto* instance : instances_) {
    std::vector<float> per_set(set_count, 0.0f);
    for (int s : instance->sets) per_set[s] = 1.0f;
    instance_set_weight_.push_back(std::move(per_set));
  }
  blended_.resize(type.properties.size());
  views_.resize(type.properties.size());
  for (std::size_t p = 0; p < type.properties.size(); ++p) {
    views_[p] = usph_property_view{};
    views_[p].struct_size = sizeof(usph_property_view);
    views_[p].type = type.properties[p].type;
    views_[p].name = type.properties[p].name.c_str();
    decide_uniform(p);
  }
}

// A property is uniform when every instance has the same value: then the view points at one
// value and per-particle blending is skipped entirely.
void BehaviorSlot::decide_uniform(std::size_t p) {
  const PropertyDecl& decl = type_->properties[p];
  Blended& b = blended_[p];
  const PropertyValue& first = instances_.front()->values[p];
  b.uniform = std::all_of(instances_.begin(), instances_.end(), [&](const BehaviorInstanceDesc* i) {
    const PropertyValue& v = i->values[p];
    return std::equal(v.number, v.number + 3, first.number) && v.text == first.text;
  });
  for (int c = 0; c < 3; ++c) b.uniform_float[c] = static_cast<float>(first.number[c]);
  b.uniform_int = static_cast<int32_t>(first.number[0]);
  b.uniform_string = first.text.c_str();
  if (!b.uniform) return;
  usph_property_view& view = views_[p];
  view.stride = 0;
  if (is_float_type(decl.type)) view.data = b.uniform_float;
  else if (decl.type == USPH_PROP_STRING) view.data = &b.uniform_string;
  else view.data = &b.uniform_int;
}

void BehaviorSlot::evaluate(const ParticleStore& particles, int set_field) {
  const uint32_t n = particles.size();
  const int32_t* set = particles.ints(set_field);
  const int set_count = instance_set_weight_.empty() ? 0 : static_cast<int>(instance_set_weight_[0].size());

  // The type's weight per set; uniform when it is the same on every set that has particles.
  std::vector<float>& set_weight = scratch_set_weight_;
  set_weight.assign(set_count, 0.0f);
  for (const auto& per_set : instance_set_weight_)
    for (int s = 0; s < set_count; ++s) set_weight[s] = std::min(1.0f, set_weight[s] + per_set[s]);
  active_ = std::any_of(set_weight.begin(), set_weight.end(), [](float w) { return w > 0; });
  const bool uniform = std::all_of(set_weight.begin(), set_weight.end(), [&](float w) { return w == set_weight[0]; });
  if (uniform) {
    weight_stride_ = 0;
    uniform_weight_ = set_count ? set_weight[0] : 0.0f;
  } else {
    weight_stride_ = 1;
    weights_.resize(n);
    for (uint32_t i = 0; i < n; ++i) weights_[i] = set_weight[set[i]];
  }
  for (std::size_t p = 0; p < blended_.size(); ++p)
    if (!blended_[p].uniform) blend_per_particle(p, set, n);
}

void BehaviorSlot::blend_per_particle(std::size_t p, const int32_t* set, uint32_t n) {
  const PropertyDecl& decl = type_->properties[p];
  Blended& b = blended_[p];
  usph_property_view& view = views_[p];
  const std::size_t count = instances_.size();
  std::vector<float>& w = scratch_weights_;
  std::vector<double>& values = scratch_values_;
  w.resize(count);
  values.resize(count);
  const int nc = components(decl.type);
  if (is_float_type(decl.type)) b.floats.resize(std::size_t(n) * nc);
  else if (decl.type == USPH_PROP_STRING) b.strings.resize(n);
  else b.ints.resize(n);
  for (uint32_t i = 0; i < n; ++i) {
    for (std::size_t k = 0; k < count; ++k) w[k] = instance_set_weight_[k][set[i]];
    if (decl.type == USPH_PROP_STRING) {
      const std::size_t best = std::max_element(w.begin(), w.end()) - w.begin();
      b.strings[i] = instances_[best]->values[p].text.c_str();
      continue;
    }
    for (int c = 0; c < nc; ++c) {
      for (std::size_t k = 0; k < count; ++k) values[k] = instances_[k]->values[p].number[c];
      const double v = blend(decl.blend, values.data(), w.data(), count);
      if (is_float_type(decl.type)) b.floats[std::size_t(i) * nc + c] = static_cast<float>(v);
      else b.ints[i] = static_cast<int32_t>(v);
    }
  }
  view.stride = 1;
  if (is_float_type(decl.type)) view.data = b.floats.data();
  else if (decl.type == USPH_PROP_STRING) view.data = b.strings.data();
  else view.data = b.ints.data();
}

}  // namespace usph::engine
