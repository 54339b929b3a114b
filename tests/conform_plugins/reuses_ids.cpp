// Fault: an emitter whose placing pass overwrites the ids the engine gave its new particles
// (numbering each layer from 0 again), so ids repeat. Caught by lifecycle.unique_ids.
#include <usph/sdk.hpp>

namespace {

usph::Emission emit(const usph::Pass& pass) {
  return {pass.weight(0) > 0.0f ? 4u : 0u, 0};  // four particles a step into the first set
}

void place(const usph::Pass& pass) {
  const auto x = pass.write_vec3(USPH_FIELD_POSITION);
  const auto id = pass.write_int(USPH_FIELD_ID);
  const float s = pass.particle_spacing();
  for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
    const uint32_t k = i - pass.begin();
    x.set(i, {static_cast<float>(pass.context().step) * s, static_cast<float>(k) * s, 0.0f});
    id[i] = static_cast<int32_t>(k);  // the fault
  }
}

usph::Behavior declare() {
  usph::Behavior b("reuses_ids", "1.0.0", "Faulty on purpose: numbers its new particles itself.");
  b.pass("layer", USPH_PASS_EMIT, USPH_STAGE_STATE)
      .writes(USPH_FIELD_POSITION)
      .writes(USPH_FIELD_ID)
      .doc("Four particles a step, a column further each step, ids 0..3 every time.")
      .emit<emit>()
      .run<place>();
  return b;
}

}  // namespace

USPH_PLUGIN("reuses_ids", "1.0.0", "Faulty: reuses ids.", declare)
