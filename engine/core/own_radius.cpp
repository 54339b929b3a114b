// ABI 1.2, passes with a radius property: neighbor lists of their own at the radius the
// property asks for (control particles reach twice the support), built after the blending of
// the step, so the other passes keep the search of their own radius and cost what they did.
#include "simulation.hpp"

#include <algorithm>
#include <chrono>

namespace usph::engine {

// The largest value of the radius properties over the particles their behaviors are on, times
// the support radius; 0 when no active pass has one.
float Simulation::own_search_radius() const {
  float most = 0;
  for (const GraphNode& node : graph_.nodes()) {
    if (node.pass->radius_property.empty()) continue;
    const int type = scheduled_types_[node.slot];
    const usph_property_view& view = blender_->property_views(type)[node.type->find_property(node.pass->radius_property)];
    const auto* value = static_cast<const float*>(view.data);
    const float* weight = blender_->weight_data(type);
    const uint32_t weight_stride = blender_->weight_stride(type);
    const uint32_t count = view.stride ? particles_.size() : 1;
    for (uint32_t i = 0; i < count; ++i)
      if (!view.stride || weight[i * weight_stride] > 0.0f) most = std::max(most, value[i]);
  }
  return std::min(most, 8.0f) * static_cast<float>(scene_.support_radius());
}

void Simulation::build_own_lists() {
  own_radius_ = own_search_radius();
  if (own_radius_ <= 0.0f) return;
  const auto start = std::chrono::steady_clock::now();
  own_search_.set_periodic(search_.periodic());
  const PositionArrays positions{particles_.floats(position_, 0), particles_.floats(position_, 1),
                                 particles_.floats(position_, 2), particles_.size()};
  own_search_.build(positions, own_radius_, static_cast<unsigned>(scene_.dimension));
  times_.neighbor_search += std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

}  // namespace usph::engine
