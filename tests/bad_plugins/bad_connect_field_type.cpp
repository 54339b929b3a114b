// README: refused because its cluster pass finds connected pieces from 'holds', which it declares as a float field.
#include "handmade.hpp"

namespace {
constexpr usph_field_decl kFields[] = {
    {sizeof(usph_field_decl), USPH_FIELD_FLOAT, "holds", 0.0, "1", "Whether a particle holds, as a float."},
    {sizeof(usph_field_decl), USPH_FIELD_INT, "region", -1.0, "1", "Its connected piece."}};
constexpr usph_field_access kAccesses[] = {handmade::access(USPH_READ, "holds"), handmade::access(USPH_WRITE, "region"),
                                           handmade::access(USPH_WRITE, USPH_FIELD_VELOCITY)};
constexpr usph_pass_decl connected() {
  usph_pass_decl p = handmade::pass(kAccesses, 3, USPH_PASS_CLUSTER);
  p.cluster_field = "region";
  p.connect_field = "holds";
  return p;
}
constexpr usph_pass_decl kPass[] = {connected()};
constexpr usph_behavior_decl kBehavior[] = {handmade::behavior("bad_connect_field_type", kPass, kFields, 2)};
constexpr usph_plugin kPlugin = handmade::plugin("bad_connect_field_type", kBehavior);
}  // namespace

extern "C" USPH_EXPORT const usph_plugin* usph_plugin_entry(uint32_t host_abi_major, uint32_t) {
  return host_abi_major == USPH_ABI_MAJOR ? &kPlugin : nullptr;
}
