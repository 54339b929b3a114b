// A behavior declaration whose bytes where ABI 1.2's min_set_particles lies hold 7, in a plugin
// that declares ABI 1.DECLARED_MINOR. On 64-bit the member fills the tail padding of the 1.1
// struct, so a 1.1 plugin's struct_size covers it too and the byte there is whatever its
// compiler left: the loader must read it only from a plugin that declares 1.2 (it reads 7) and
// never from one that declares 1.1 (it reads 0, "as in 1.1").
#include "handmade.hpp"

#ifndef DECLARED_MINOR
#error "DECLARED_MINOR (1 or 2) is set by tests/abi_1_1/CMakeLists.txt"
#endif
#define USPH_PADDING_ID_(minor) "padding_1_" #minor
#define USPH_PADDING_ID(minor) USPH_PADDING_ID_(minor)

namespace {

const usph_plugin* make_plugin() {
  static const usph_pass_decl passes[] = {handmade::pass(handmade::kAccumulateAcceleration, 1)};
  static usph_behavior_decl behavior = handmade::behavior(USPH_PADDING_ID(DECLARED_MINOR), passes);
  behavior.min_set_particles = 7;
  static const usph_plugin plugin = handmade::plugin(USPH_PADDING_ID(DECLARED_MINOR), &behavior, 1, DECLARED_MINOR);
  return &plugin;
}

}  // namespace

extern "C" USPH_EXPORT const usph_plugin* usph_plugin_entry(uint32_t host_abi_major, uint32_t) {
  return host_abi_major == 1 ? make_plugin() : nullptr;
}
