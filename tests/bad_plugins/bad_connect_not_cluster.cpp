// README: refused because a particle pass names a connect field, which only cluster passes have.
#include "handmade.hpp"

namespace {
constexpr usph_field_decl kField[] = {{sizeof(usph_field_decl), USPH_FIELD_INT, "holds", 0.0, "1", "1 where a particle holds."}};
constexpr usph_field_access kAccesses[] = {handmade::access(USPH_READ, "holds"), handmade::access(USPH_WRITE, USPH_FIELD_VELOCITY)};
constexpr usph_pass_decl connected() {
  usph_pass_decl p = handmade::pass(kAccesses, 2, USPH_PASS_PARTICLE);
  p.connect_field = "holds";
  return p;
}
constexpr usph_pass_decl kPass[] = {connected()};
constexpr usph_behavior_decl kBehavior[] = {handmade::behavior("bad_connect_not_cluster", kPass, kField, 1)};
constexpr usph_plugin kPlugin = handmade::plugin("bad_connect_not_cluster", kBehavior);
}  // namespace

extern "C" USPH_EXPORT const usph_plugin* usph_plugin_entry(uint32_t host_abi_major, uint32_t) {
  return host_abi_major == USPH_ABI_MAJOR ? &kPlugin : nullptr;
}
