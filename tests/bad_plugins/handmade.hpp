// A valid behavior written as plain C structs, for the faults the SDK builder cannot make
// (ABI versions, enum values outside their enumerations, access mode 0). Each bad plugin
// changes exactly one thing; everything else here passes the loader's checks.
#pragma once

#include <usph/abi.h>
#include <usph/standard_names.h>

namespace handmade {

inline uint32_t noop(const usph_pass_context*, const usph_batch*, usph_message*) { return USPH_OK; }

constexpr usph_field_access access(uint32_t mode, const char* field) {
  return {sizeof(usph_field_access), mode, field};
}

// A FORCE pass that accumulates acceleration (pass `accesses` to change that).
constexpr usph_pass_decl pass(const usph_field_access* accesses, uint32_t access_count,
                              uint32_t kind = USPH_PASS_PARTICLE) {
  return {.struct_size = sizeof(usph_pass_decl),
          .kind = kind,
          .stage = USPH_STAGE_FORCE,
          .flags = 0,
          .name = "apply",
          .doc = "Does nothing; never run.",
          .radius_factor = 1.0f,
          .cluster_field = nullptr,
          .accesses = accesses,
          .access_count = access_count,
          .run = &noop};
}

constexpr usph_behavior_decl behavior(const char* id, const usph_pass_decl* passes,
                                      const usph_field_decl* fields = nullptr,
                                      uint32_t field_count = 0) {
  return {.struct_size = sizeof(usph_behavior_decl),
          .id = id,
          .version = "1.0.0",
          .doc = "Made to be refused by the loader.",
          .properties = nullptr,
          .property_count = 0,
          .fields = fields,
          .field_count = field_count,
          .passes = passes,
          .pass_count = 1,
          .time_step_bound = nullptr};
}

constexpr usph_plugin plugin(const char* name, const usph_behavior_decl* behaviors,
                             uint32_t abi_major = USPH_ABI_MAJOR,
                             uint32_t abi_minor = USPH_ABI_MINOR) {
  return {.struct_size = sizeof(usph_plugin),
          .abi_major = abi_major,
          .abi_minor = abi_minor,
          .name = name,
          .version = "1.0.0",
          .doc = "Made to be refused by the loader.",
          .behaviors = behaviors,
          .behavior_count = 1};
}

// The acceleration access every handmade pass uses unless a test changes it.
constexpr usph_field_access kAccumulateAcceleration[] = {
    access(USPH_ACCUMULATE, USPH_FIELD_ACCELERATION)};

}  // namespace handmade
