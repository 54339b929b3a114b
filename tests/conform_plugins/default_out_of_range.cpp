// Fault: the default friction 2 lies outside its declared range [0, 1]. The loader refuses the
// plugin; caught by declarations.defaults_in_range.
#include <usph/sdk.hpp>

namespace {

void slow_down(const usph::Pass& pass) {
  const auto weight = pass.weights();
  const auto friction = pass.scalar_property(USPH_PROP_FRICTION);
  const auto v = pass.read_vec3(USPH_FIELD_VELOCITY);
  const auto a = pass.write_vec3(USPH_FIELD_ACCELERATION);
  for (uint32_t i = pass.begin(); i < pass.end(); ++i)
    if (weight[i] != 0.0f) a.add(i, -weight[i] * friction[i] * v[i]);
}

usph::Behavior declare() {
  usph::Behavior b("default_out_of_range", "1.0.0", "Faulty on purpose: a default outside its range.");
  b.scalar(USPH_PROP_FRICTION, 2.0).range(0, 1).unit("1").doc("Friction coefficient.");  // the fault
  b.pass("slow_down", USPH_PASS_PARTICLE, USPH_STAGE_FORCE)
      .reads(USPH_FIELD_VELOCITY)
      .accumulates(USPH_FIELD_ACCELERATION)
      .doc("a -= weight * friction * v.")
      .run<slow_down>();
  return b;
}

}  // namespace

USPH_PLUGIN("default_out_of_range", "1.0.0", "Faulty on purpose.", declare)
