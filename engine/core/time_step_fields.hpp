// ABI 1.3: the standard fields a behavior's time-step bound reads (BehaviorType::time_step_fields),
// as read-only views over every particle, for the engine and the conformance kit alike.
#pragma once

#include "particles.hpp"
#include "registry.hpp"

#include <usph/abi.h>

#include <vector>

namespace usph::engine {

// Fills views and extras (kept by the caller: no allocation once they have grown) and points the
// context at them; a bound that names no field gets none, as in 1.2.
inline void give_time_step_fields(const BehaviorType& type, const ParticleStore& particles, usph_pass_context& ctx,
                                  std::vector<usph_field_view>& views, std::vector<usph_field_extra>& extras) {
  const std::size_t count = type.time_step_fields.size();
  views.resize(count);
  extras.resize(count);
  for (std::size_t k = 0; k < count; ++k) {
    const int field = particles.find(type.time_step_fields[k]);  // standard: every store has it
    const FieldInfo& info = particles.info(field);
    usph_field_view& view = views[k];
    view = usph_field_view{sizeof(usph_field_view), static_cast<uint32_t>(info.type), USPH_READ, info.name.c_str(), {}};
    for (int c = 0; c < ParticleStore::arrays(info.type); ++c) view.data[c] = const_cast<void*>(particles.data(field, c));
    extras[k] = usph_field_extra{info.type == USPH_FIELD_VEC3 ? 3u : 1u, 1u, {nullptr, nullptr, nullptr}};
  }
  ctx.fields = count ? views.data() : nullptr;
  ctx.field_count = static_cast<uint32_t>(count);
  ctx.field_extras = count ? extras.data() : nullptr;
}

}  // namespace usph::engine
