// README: refused because a field declaration has type 42 (no such usph_field_type).
#include "handmade.hpp"

namespace {
constexpr usph_field_decl kField[] = {
    {sizeof(usph_field_decl), 42u, "odd_field", 0.0, "1", "A field of an unknown type."}};
constexpr usph_pass_decl kPass[] = {handmade::pass(handmade::kAccumulateAcceleration, 1)};
constexpr usph_behavior_decl kBehavior[] = {
    handmade::behavior("bad_field_type", kPass, kField, 1)};
constexpr usph_plugin kPlugin = handmade::plugin("bad_field_type", kBehavior);
}  // namespace

extern "C" USPH_EXPORT const usph_plugin* usph_plugin_entry(uint32_t host_abi_major, uint32_t) {
  return host_abi_major == USPH_ABI_MAJOR ? &kPlugin : nullptr;
}
