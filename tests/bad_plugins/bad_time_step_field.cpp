// README: refused because its time-step bound names 'density', which is no standard field (ABI 1.3 time_step_fields).
#include "handmade.hpp"

namespace {
double bound(const usph_pass_context*) { return 0.0; }
constexpr const char* kFields[] = {USPH_FIELD_MASS, "density"};
constexpr usph_pass_decl kPass[] = {handmade::pass(handmade::kAccumulateAcceleration, 1)};
constexpr usph_behavior_decl with_fields() {
  usph_behavior_decl b = handmade::behavior("bad_time_step_field", kPass);
  b.time_step_bound = &bound;
  b.time_step_fields = kFields;
  b.time_step_field_count = 2;
  return b;
}
constexpr usph_behavior_decl kBehavior[] = {with_fields()};
constexpr usph_plugin kPlugin = handmade::plugin("bad_time_step_field", kBehavior);
}  // namespace

extern "C" USPH_EXPORT const usph_plugin* usph_plugin_entry(uint32_t host_abi_major, uint32_t) {
  return host_abi_major == USPH_ABI_MAJOR ? &kPlugin : nullptr;
}
