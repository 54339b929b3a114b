// Test plugin: a pass that fails, so tests can check how the engine reports plugin errors.
// Throws usph::PassError("deliberate failure") on every batch that contains particle 0.
#include <usph/sdk.hpp>

namespace {

void fail(const usph::Pass& pass) {
  if (pass.begin() == 0 && pass.end() > 0) throw usph::PassError("deliberate failure");
}

usph::Behavior declare() {
  usph::Behavior b("thrower", "1.0.0", "Test behavior: fails on the batch holding particle 0.");
  b.pass("fail", USPH_PASS_PARTICLE, USPH_STAGE_FORCE)
      .accumulates(USPH_FIELD_ACCELERATION)
      .doc("Throws usph::PassError(\"deliberate failure\") on a batch containing particle 0.")
      .run<fail>();
  return b;
}

}  // namespace

USPH_PLUGIN("thrower", "1.0.0", "Test plugin: thrower.", declare)
