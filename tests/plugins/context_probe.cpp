// Test plugin: makes the 1.1 context visible in fields — the step index, a counter-based random
// number of (seed, id, step), the particle set's name length and the index the engine gives each
// particle's own id — so tests can check what reaches a pass.
#include <usph/sdk.hpp>

#include <cstring>

namespace {

void record(const usph::Pass& pass) {
  const auto id = pass.read_int(USPH_FIELD_ID);
  const auto set = pass.read_int(USPH_FIELD_SET);
  const auto out = pass.write_ints("context_ints");  // step, own index by id, set name length
  const auto random = pass.write("context_random");
  for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
    if (pass.weight(i) == 0.0f) continue;
    out[i][0] = static_cast<int32_t>(pass.step());
    out[i][1] = static_cast<int32_t>(pass.index_of(static_cast<uint32_t>(id[i])));
    out[i][2] = static_cast<uint32_t>(set[i]) < pass.set_count() ? int32_t(std::strlen(pass.set_name(uint32_t(set[i])))) : -1;
    random[i] = pass.random(static_cast<uint32_t>(id[i]));
  }
}

usph::Behavior declare() {
  usph::Behavior b("context_probe", "1.0.0", "Records the step, ids' indices, set names and a random number per particle.");
  b.ints_field("context_ints", 3, -1.0, "1", "The step, the index of the particle's own id, its set name's length.");
  b.field("context_random", USPH_FIELD_FLOAT, -1.0, "1", "pass.random(id): uniform in [0, 1) from (seed, id, step).");
  b.pass("record", USPH_PASS_PARTICLE, USPH_STAGE_STATE)
      .reads(USPH_FIELD_ID)
      .reads(USPH_FIELD_SET)
      .writes("context_ints")
      .writes("context_random")
      .doc("Writes the context's step, index_of, set names and random numbers into fields.")
      .run<record>();
  return b;
}

}  // namespace

USPH_PLUGIN("context_probe", "1.0.0", "Records the ABI 1.1 context.", declare)
