// Weights and blended properties, per behavior type.
//
// Instances of one behavior type (water and honey are two instances of `fluid`) share one
// computation: the type's weight on a particle is the sum of its instances' weights (at most 1),
// and each property is blended over the instances active on the particle by the property's
// rule. When a value is the same for every particle (one instance, or all instances agree and
// cover the same particles) the view has stride 0 and nothing is stored per particle.
#pragma once

#include "particles.hpp"
#include "scene.hpp"

#include <usph/abi.h>

#include <vector>

namespace usph::engine {

class BehaviorSlot {
 public:
  BehaviorSlot(const BehaviorType& type, std::vector<const BehaviorInstanceDesc*> instances, int set_count);

  const BehaviorType& type() const { return *type_; }
  const std::vector<const BehaviorInstanceDesc*>& instances() const { return instances_; }

  // Recomputes weights and blended properties for the particles as they are now ordered.
  // Allocation only when the particle count grows.
  void evaluate(const ParticleStore& particles, int set_field);

  bool active() const { return active_; }  // weight > 0 on some particle
  const float* weight_data() const { return weight_stride_ ? weights_.data() : &uniform_weight_; }
  uint32_t weight_stride() const { return weight_stride_; }
  const std::vector<usph_property_view>& property_views() const { return views_; }

 private:
  struct Blended {
    std::vector<float> floats;          // scalar: 1 per particle, vec3: 3 per particle
    std::vector<int32_t> ints;
    std::vector<const char*> strings;
    float uniform_float[3] = {0, 0, 0};
    int32_t uniform_int = 0;
    const char* uniform_string = "";
    bool uniform = true;
  };
  void decide_uniform(std::size_t property);
  void blend_per_particle(std::size_t property, const int32_t* set, uint32_t n);

  const BehaviorType* type_;
  std::vector<const BehaviorInstanceDesc*> instances_;
  std::vector<std::vector<float>> instance_set_weight_;  // [instance][set] in [0, 1]
  std::vector<float> weights_;
  float uniform_weight_ = 0;
  uint32_t weight_stride_ = 0;
  bool active_ = false;
  std::vector<Blended> blended_;
  std::vector<usph_property_view> views_;
  std::vector<float> scratch_set_weight_;  // reused every step: no allocation in a step
  std::vector<float> scratch_weights_;
  std::vector<double> scratch_values_;
};

}  // namespace usph::engine
