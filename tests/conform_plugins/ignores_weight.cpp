// Fault: pushes every particle of the batch, including those the behavior has weight 0 on.
// Caught by weights.zero_has_no_effect.
#include <usph/sdk.hpp>

namespace {

void blow(const usph::Pass& pass) {
  const auto wind = pass.vec3_property("wind");
  const auto a = pass.write_vec3(USPH_FIELD_ACCELERATION);
  for (uint32_t i = pass.begin(); i < pass.end(); ++i) a.add(i, wind[i]);  // the fault: no weight
}

usph::Behavior declare() {
  usph::Behavior b("ignores_weight", "1.0.0", "Faulty on purpose: ignores its weight.");
  b.vec3("wind", {1, 0, 0}).range(-100, 100).unit("m/s^2").doc("Acceleration of the wind.");
  b.pass("blow", USPH_PASS_PARTICLE, USPH_STAGE_FORCE)
      .accumulates(USPH_FIELD_ACCELERATION)
      .doc("a += wind, whatever the weight.")
      .run<blow>();
  return b;
}

}  // namespace

USPH_PLUGIN("ignores_weight", "1.0.0", "Faulty on purpose.", declare)
