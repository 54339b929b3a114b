// Test plugin: a force that turns NaN on the particle with id 0, so the engine's health checks
// can be seen naming the particle, its behaviors, and (with --debug) the pass.
#include <usph/sdk.hpp>

#include <limits>

namespace {

void poison(const usph::Pass& pass) {
  const auto id = pass.read_int(USPH_FIELD_ID);
  const auto acceleration = pass.write_vec3(USPH_FIELD_ACCELERATION);
  for (uint32_t i = pass.begin(); i < pass.end(); ++i)
    if (id[i] == 0 && pass.weight(i) > 0) acceleration.add(i, {std::numeric_limits<float>::quiet_NaN(), 0, 0});
}

usph::Behavior declare() {
  usph::Behavior b("nan_source", "1.0.0", "Test behavior: a NaN acceleration on particle 0.");
  b.pass("poison", USPH_PASS_PARTICLE, USPH_STAGE_FORCE)
      .reads(USPH_FIELD_ID)
      .accumulates(USPH_FIELD_ACCELERATION)
      .doc("acceleration.x += NaN on the particle with id 0.")
      .run<poison>();
  return b;
}

}  // namespace

USPH_PLUGIN("nan_source", "1.0.0", "Test plugin: NaN source.", declare)
