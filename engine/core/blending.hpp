// Weights and blended properties.
//
// Every step, at time t:
//  1. each behavior instance's weight on each particle, from its tracks, is stored in the
//     particle field `weight_<instance>` (so frames show it);
//  2. each behavior type's weight is the sum of its instances' weights, at most 1: instances of
//     one type (water and honey are two instances of `fluid`) run one computation;
//  3. each property of a type is blended per particle over the instances that declare it — the
//     type's own, and for the shared physical names of usph/standard_names.h the instances of
//     every type declaring the name — by the property's rule (mean, max, min, sum, dominant).
// Values that are the same on every particle are handed over with stride 0: nothing is stored
// or computed per particle for them. Dense per-instance weights cost 4 bytes per particle per
// instance and are written in one sequential sweep; blending touches only the instances that
// declare a property, so the per-particle cost follows the instances a property involves.
#pragma once

#include "particles.hpp"
#include "scene.hpp"

#include <usph/abi.h>

#include <array>
#include <vector>

namespace usph::engine {

class Blender {
 public:
  // Adds a `weight_<instance>` field per instance of the (resolved) scene.
  Blender(const SceneDesc& scene, ParticleStore& particles);

  // Recomputes everything for the particles as they are ordered now. No allocation once the
  // buffers have grown to the particle count.
  void evaluate(double time, ParticleStore& particles);

  int type_count() const { return static_cast<int>(types_.size()); }
  const BehaviorType& type(int t) const { return *types_[t].type; }
  bool active(int t) const { return types_[t].active; }
  const float* weight_data(int t) const;
  uint32_t weight_stride(int t) const { return types_[t].weight_uniform ? 0u : 1u; }
  const std::vector<usph_property_view>& property_views(int t) const { return types_[t].views; }
  // Index of the weight field of instance k (scene order).
  int weight_field(int instance) const { return instances_[instance].weight_field; }
  // Whether track k of instance `instance` selects at least one particle as they are now (its
  // sets, region and field range; its keys do not matter).
  bool selects_any(int instance, std::size_t k, const ParticleStore& particles) const;
  // How many particles of each set the tracks of instance `instance` select as they are now
  // (any of its tracks; sets, regions and field ranges, not keys), indexed by set.
  std::vector<uint32_t> selected_per_set(int instance, const ParticleStore& particles) const;

 private:
  struct Instance {
    const BehaviorInstanceDesc* desc;
    int type;              // index into types_
    int weight_field;
    bool uniform = false;  // same weight on every particle this step
    float value = 0;       // that weight
    bool per_set = false;  // every track depends on set and time only
    std::vector<float> set_weight;
    std::vector<int> over_field;   // per track: field index, or -1 for time
    std::vector<int> where_field;  // per track: field index, or -1
    std::vector<double> time_weights;  // per track: its curve at this step's time
    std::vector<uint8_t> set_selected;  // [track][set]: whether the track selects the set (fixed)
  };
  struct Contributor {
    int instance;
    int property;  // index in that instance's type's properties
  };
  struct Blended {
    std::vector<Contributor> contributors;
    std::vector<float> floats;  // per particle (1 or 3 per particle) when not uniform
    std::vector<int32_t> ints;
    std::vector<const char*> strings;
    float uniform_float[3] = {0, 0, 0};
    int32_t uniform_int = 0;
    const char* uniform_string = "";
    std::vector<std::array<double, 3>> values;  // contributors' values at this step's time
    std::vector<double> set_values;             // blended per set (blend_by_set)
  };
  struct TypeSlot {
    const BehaviorType* type;
    std::vector<int> instances;
    std::vector<float> weights;
    float uniform_weight = 0;
    bool weight_uniform = true;
    bool active = false;
    std::vector<Blended> blended;
    std::vector<usph_property_view> views;
  };

  void evaluate_instance(Instance& instance, double time, ParticleStore& particles);
  void evaluate_type_weight(TypeSlot& slot, const ParticleStore& particles);
  const PropertyValue& value_of(const Contributor& c) const { return instances_[c.instance].desc->values[c.property]; }
  void blend_property(TypeSlot& slot, std::size_t p, double time, const ParticleStore& particles);
  bool weigh_by_set(Instance& instance, double time, ParticleStore& particles);
  bool weigh_per_particle(Instance& instance, double time, ParticleStore& particles);
  void apply_track(const Track& t, const Instance& instance, std::size_t k, const ParticleStore& particles,
                   const int32_t* set, uint32_t first, uint32_t count, int dims, const float* const* x,
                   double time_weight, float* weight, uint32_t* selected) const;
  void blend_per_particle(Blended& b, const PropertyDecl& decl, usph_property_view& view, const ParticleStore& particles);
  bool blend_by_set(TypeSlot& slot, Blended& b, const PropertyDecl& decl, usph_property_view& view,
                    const ParticleStore& particles);

  const SceneDesc* scene_;
  std::vector<Instance> instances_;
  std::vector<TypeSlot> types_;
  int set_field_ = -1, position_field_ = -1;
};

}  // namespace usph::engine
