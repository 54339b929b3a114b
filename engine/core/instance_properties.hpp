// One behavior instance's own property values, one each (stride 0), not blended with the other
// instances of its type: what its emit passes (lifecycle.cpp) and its places (places.cpp) see.
#pragma once

#include "registry.hpp"
#include "scene.hpp"

#include <usph/abi.h>

#include <array>
#include <cstdint>
#include <vector>

namespace usph::engine {

class InstanceProperties {
 public:
  InstanceProperties() = default;
  // Views over the instance's properties, at their values at t = 0.
  explicit InstanceProperties(const BehaviorInstanceDesc& b) {
    const std::size_t n = b.type->properties.size();
    views_.resize(n);
    floats_.resize(n);
    ints_.resize(n);
    strings_.resize(n);
    for (std::size_t p = 0; p < n; ++p) {
      usph_property_view& view = views_[p];
      view.struct_size = sizeof(usph_property_view);
      view.type = b.type->properties[p].type;
      view.name = b.type->properties[p].name.c_str();
      view.stride = 0;
      const bool is_float = view.type == USPH_PROP_SCALAR || view.type == USPH_PROP_VEC3;
      view.data = is_float ? static_cast<const void*>(floats_[p].data())
                  : view.type == USPH_PROP_STRING ? static_cast<const void*>(&strings_[p])
                                                  : static_cast<const void*>(&ints_[p]);
    }
    at(b, 0.0);
  }
  // The views point into this object's buffers, which a move keeps and a copy would not.
  InstanceProperties(InstanceProperties&&) = default;
  InstanceProperties& operator=(InstanceProperties&&) = default;
  InstanceProperties(const InstanceProperties&) = delete;
  InstanceProperties& operator=(const InstanceProperties&) = delete;

  // The values at time t (keyed properties follow their curves); no allocation.
  void at(const BehaviorInstanceDesc& b, double t) {
    for (std::size_t p = 0; p < views_.size(); ++p) {
      const PropertyValue& value = b.values[p];
      const std::array<double, 3> v = value.curve.at(t);
      for (int c = 0; c < 3; ++c) floats_[p][c] = static_cast<float>(v[c]);
      ints_[p] = static_cast<int32_t>(v[0]);
      strings_[p] = value.text.c_str();
    }
  }
  const usph_property_view* views() const { return views_.data(); }
  uint32_t count() const { return static_cast<uint32_t>(views_.size()); }

 private:
  std::vector<usph_property_view> views_;
  std::vector<std::array<float, 3>> floats_;
  std::vector<int32_t> ints_;
  std::vector<const char*> strings_;
};

}  // namespace usph::engine
