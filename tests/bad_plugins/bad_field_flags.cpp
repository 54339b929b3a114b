// README: refused because a field declaration has flags 0x6 (USPH_FIELD_TRANSIENT is the only flag).
#include "handmade.hpp"

namespace {
constexpr usph_field_decl kField[] = {{.struct_size = sizeof(usph_field_decl),
                                       .type = USPH_FIELD_FLOAT,
                                       .name = "odd_field",
                                       .initial_value = 0.0,
                                       .unit = "1",
                                       .doc = "A field with flags no ABI defines.",
                                       .components = 0,
                                       .capacity = 0,
                                       .flags = 0x6u}};
constexpr usph_pass_decl kPass[] = {handmade::pass(handmade::kAccumulateAcceleration, 1)};
constexpr usph_behavior_decl kBehavior[] = {handmade::behavior("bad_field_flags", kPass, kField, 1)};
constexpr usph_plugin kPlugin = handmade::plugin("bad_field_flags", kBehavior);
}  // namespace

extern "C" USPH_EXPORT const usph_plugin* usph_plugin_entry(uint32_t host_abi_major, uint32_t) {
  return host_abi_major == USPH_ABI_MAJOR ? &kPlugin : nullptr;
}
