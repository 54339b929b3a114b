// README: refused because abi_minor (USPH_ABI_MINOR + 1) is newer than the host's.
#include "handmade.hpp"

namespace {
constexpr usph_pass_decl kPass[] = {handmade::pass(handmade::kAccumulateAcceleration, 1)};
constexpr usph_behavior_decl kBehavior[] = {handmade::behavior("bad_abi_minor", kPass)};
constexpr usph_plugin kPlugin =
    handmade::plugin("bad_abi_minor", kBehavior, USPH_ABI_MAJOR, USPH_ABI_MINOR + 1);
}  // namespace

extern "C" USPH_EXPORT const usph_plugin* usph_plugin_entry(uint32_t host_abi_major, uint32_t) {
  return host_abi_major == USPH_ABI_MAJOR ? &kPlugin : nullptr;
}
