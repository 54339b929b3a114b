// README: refused because its pass declaration's struct_size (the offset of `run`) is smaller
// than the pass struct of ABI 1.0.
#include "handmade.hpp"

namespace {
constexpr usph_pass_decl short_pass() {
  usph_pass_decl p = handmade::pass(handmade::kAccumulateAcceleration, 1);
  p.struct_size = offsetof(usph_pass_decl, run);
  return p;
}
constexpr usph_pass_decl kPass[] = {short_pass()};
constexpr usph_behavior_decl kBehavior[] = {handmade::behavior("bad_struct_size", kPass)};
constexpr usph_plugin kPlugin = handmade::plugin("bad_struct_size", kBehavior);
}  // namespace

extern "C" USPH_EXPORT const usph_plugin* usph_plugin_entry(uint32_t host_abi_major, uint32_t) {
  return host_abi_major == USPH_ABI_MAJOR ? &kPlugin : nullptr;
}
