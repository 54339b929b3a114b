// A field declaration with USPH_FIELD_TRANSIENT in its 1.5 member `flags`, in a plugin that
// declares ABI 1.DECLARED_MINOR: the loader reads the flag from a plugin that declares 1.5 (the
// field is transient) and never from one that declares 1.4, whose struct ends before it (the
// field is an ordinary one, as in 1.4).
#include "handmade.hpp"

#ifndef DECLARED_MINOR
#error "DECLARED_MINOR (4 or 5) is set by tests/abi_1_4/CMakeLists.txt"
#endif
#define USPH_FLAGS_ID_(minor) "flags_1_" #minor
#define USPH_FLAGS_ID(minor) USPH_FLAGS_ID_(minor)

namespace {

const usph_plugin* make_plugin() {
  static const usph_field_decl fields[] = {{.struct_size = sizeof(usph_field_decl),
                                            .type = USPH_FIELD_FLOAT,
                                            .name = "scratch",
                                            .initial_value = 0.0,
                                            .unit = "1",
                                            .doc = "Marked transient.",
                                            .components = 0,
                                            .capacity = 0,
                                            .flags = USPH_FIELD_TRANSIENT}};
  static const usph_pass_decl passes[] = {handmade::pass(handmade::kAccumulateAcceleration, 1)};
  static const usph_behavior_decl behavior = handmade::behavior(USPH_FLAGS_ID(DECLARED_MINOR), passes, fields, 1);
  static const usph_plugin plugin = handmade::plugin(USPH_FLAGS_ID(DECLARED_MINOR), &behavior, 1, DECLARED_MINOR);
  return &plugin;
}

}  // namespace

extern "C" USPH_EXPORT const usph_plugin* usph_plugin_entry(uint32_t host_abi_major, uint32_t) {
  return host_abi_major == 1 ? make_plugin() : nullptr;
}
