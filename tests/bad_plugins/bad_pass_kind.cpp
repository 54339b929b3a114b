// README: refused because a pass has kind 9 (no such usph_pass_kind).
#include "handmade.hpp"

namespace {
constexpr usph_pass_decl kPass[] = {handmade::pass(handmade::kAccumulateAcceleration, 1, 9u)};
constexpr usph_behavior_decl kBehavior[] = {handmade::behavior("bad_pass_kind", kPass)};
constexpr usph_plugin kPlugin = handmade::plugin("bad_pass_kind", kBehavior);
}  // namespace

extern "C" USPH_EXPORT const usph_plugin* usph_plugin_entry(uint32_t host_abi_major, uint32_t) {
  return host_abi_major == USPH_ABI_MAJOR ? &kPlugin : nullptr;
}
