// Fault: changes velocity, which it declares read-only. Caught by passes.declared_writes.
// A drag that also "helps" by halving the velocity in place, through the read view.
#include <usph/sdk.hpp>

namespace {

void drag(const usph::Pass& pass) {
  const auto weight = pass.weights();
  const auto damping = pass.scalar_property(USPH_PROP_DAMPING);
  const auto v = pass.read_vec3(USPH_FIELD_VELOCITY);
  const auto a = pass.write_vec3(USPH_FIELD_ACCELERATION);
  float* vx = const_cast<float*>(v.x);  // the fault
  for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
    if (weight[i] == 0.0f) continue;
    a.add(i, -weight[i] * damping[i] * v[i]);
    vx[i] *= 0.5f;
  }
}

usph::Behavior declare() {
  usph::Behavior b("writes_undeclared_field", "1.0.0", "Faulty on purpose: writes a field declared read-only.");
  b.scalar(USPH_PROP_DAMPING, 1.0).range(0, 1e3).unit("1/s").doc("Drag rate.");
  b.pass("drag", USPH_PASS_PARTICLE, USPH_STAGE_FORCE)
      .reads(USPH_FIELD_VELOCITY)
      .accumulates(USPH_FIELD_ACCELERATION)
      .doc("a -= weight * damping * v, and v *= 0.5 behind the engine's back.")
      .run<drag>();
  return b;
}

}  // namespace

USPH_PLUGIN("writes_undeclared_field", "1.0.0", "Faulty on purpose.", declare)
