// Fault: the box a wall behavior keeps particles in (ABI 1.3 `confines`) throws on a valid
// property value instead of handling it. The SDK's trampoline makes the box NaN; caught by
// passes.finite in usph conform, and `usph run` refuses the scene naming the behavior.
#include <usph/sdk.hpp>

namespace {

void hold(const usph::Pass& pass) {
  const auto weight = pass.weights();
  const auto v = pass.read_vec3(USPH_FIELD_VELOCITY);
  const auto a = pass.write_vec3(USPH_FIELD_ACCELERATION);
  for (uint32_t i = pass.begin(); i < pass.end(); ++i)
    if (weight[i] != 0.0f) a.add(i, -weight[i] * v[i]);
}

bool box(const usph::Pass& pass, usph::Vec3& lo, usph::Vec3& hi) {
  const float size = pass.scalar_property("size")[0];
  if (size == 0.0f) throw usph::PassError("an empty box");  // the fault: 0 is a valid size
  lo = {0, 0, 0};
  hi = {size, size, size};
  return true;
}

usph::Behavior declare() {
  usph::Behavior b("place_throws", "1.0.0", "Faulty on purpose: a wall box that throws.");
  b.scalar("size", 0.0).range(0, 1e3).unit("m").doc("Edge of the box.");
  b.pass("hold", USPH_PASS_PARTICLE, USPH_STAGE_FORCE)
      .reads(USPH_FIELD_VELOCITY)
      .accumulates(USPH_FIELD_ACCELERATION)
      .weight_linear()
      .doc("a -= weight * v.")
      .run<hold>();
  b.confines<box>();
  return b;
}

}  // namespace

USPH_PLUGIN("place_throws", "1.0.0", "Faulty on purpose.", declare)
