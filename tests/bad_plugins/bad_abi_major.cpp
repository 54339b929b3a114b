// README: refused because abi_major (USPH_ABI_MAJOR + 1) is not the host's; answers any host.
#include "handmade.hpp"

namespace {
constexpr usph_pass_decl kPass[] = {handmade::pass(handmade::kAccumulateAcceleration, 1)};
constexpr usph_behavior_decl kBehavior[] = {handmade::behavior("bad_abi_major", kPass)};
constexpr usph_plugin kPlugin =
    handmade::plugin("bad_abi_major", kBehavior, USPH_ABI_MAJOR + 1, USPH_ABI_MINOR);
}  // namespace

extern "C" USPH_EXPORT const usph_plugin* usph_plugin_entry(uint32_t, uint32_t) { return &kPlugin; }
