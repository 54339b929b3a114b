// README: refused because its cluster pass finds connected pieces from 'holds' but does not declare that it reads it.
#include "handmade.hpp"

namespace {
constexpr usph_field_decl kFields[] = {
    {sizeof(usph_field_decl), USPH_FIELD_INT, "holds", 0.0, "1", "1 where a particle holds."},
    {sizeof(usph_field_decl), USPH_FIELD_INT, "region", -1.0, "1", "Its connected piece."}};
constexpr usph_field_access kAccesses[] = {handmade::access(USPH_WRITE, "region"), handmade::access(USPH_WRITE, USPH_FIELD_VELOCITY)};
constexpr usph_pass_decl connected() {
  usph_pass_decl p = handmade::pass(kAccesses, 2, USPH_PASS_CLUSTER);
  p.cluster_field = "region";
  p.connect_field = "holds";
  return p;
}
constexpr usph_pass_decl kPass[] = {connected()};
constexpr usph_behavior_decl kBehavior[] = {handmade::behavior("bad_connect_undeclared", kPass, kFields, 2)};
constexpr usph_plugin kPlugin = handmade::plugin("bad_connect_undeclared", kBehavior);
}  // namespace

extern "C" USPH_EXPORT const usph_plugin* usph_plugin_entry(uint32_t host_abi_major, uint32_t) {
  return host_abi_major == USPH_ABI_MAJOR ? &kPlugin : nullptr;
}
