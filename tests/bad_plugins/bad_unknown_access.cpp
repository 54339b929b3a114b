// README: refused because a pass access has access mode 0 (no such usph_access).
#include "handmade.hpp"

namespace {
constexpr usph_field_access kAccess[] = {handmade::access(0u, USPH_FIELD_ACCELERATION)};
constexpr usph_pass_decl kPass[] = {handmade::pass(kAccess, 1)};
constexpr usph_behavior_decl kBehavior[] = {handmade::behavior("bad_unknown_access", kPass)};
constexpr usph_plugin kPlugin = handmade::plugin("bad_unknown_access", kBehavior);
}  // namespace

extern "C" USPH_EXPORT const usph_plugin* usph_plugin_entry(uint32_t host_abi_major, uint32_t) {
  return host_abi_major == USPH_ABI_MAJOR ? &kPlugin : nullptr;
}
