// README: refused because it declares the shared field wall_volume as an int (standard_names.h
// lists it as float).
#include "handmade.hpp"

#include <usph/standard_names.h>

namespace {
constexpr usph_field_decl kField[] = {
    {sizeof(usph_field_decl), USPH_FIELD_INT, USPH_FIELD_WALL_VOLUME, 0.0, "1", "The wrong type."}};
constexpr usph_pass_decl kPass[] = {handmade::pass(handmade::kAccumulateAcceleration, 1)};
constexpr usph_behavior_decl kBehavior[] = {
    handmade::behavior("bad_shared_field_type", kPass, kField, 1)};
constexpr usph_plugin kPlugin = handmade::plugin("bad_shared_field_type", kBehavior);
}  // namespace

extern "C" USPH_EXPORT const usph_plugin* usph_plugin_entry(uint32_t host_abi_major, uint32_t) {
  return host_abi_major == USPH_ABI_MAJOR ? &kPlugin : nullptr;
}
