// gravity: a uniform body acceleration, blended per particle. It adds to the acceleration and
// to the shared body_acceleration, with which fluids extrapolate their pressure into walls
// (Adami et al. 2012).
#include <usph/sdk.hpp>

namespace {

void apply(const usph::Pass& pass) {
  const auto g = pass.vec3_property("acceleration");
  const auto weight = pass.weights();
  const auto acceleration = pass.write_vec3(USPH_FIELD_ACCELERATION);
  const auto body = pass.write_vec3(USPH_FIELD_BODY_ACCELERATION);
  for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
    const float w = weight[i];
    if (w == 0.0f) continue;  // behavior not on this particle
    acceleration.add(i, w * g[i]);
    body.add(i, w * g[i]);
  }
}

usph::Behavior declare() {
  usph::Behavior b("gravity", "1.0.0", "Uniform gravitational acceleration.");
  b.vec3("acceleration", {0, -9.81, 0})
      .range(-1e3, 1e3)
      .unit("m/s^2")
      .doc("Gravitational acceleration; 2D scenes use y as up.");
  usph::declare_body_acceleration_field(b);
  b.pass("apply", USPH_PASS_PARTICLE, USPH_STAGE_FORCE)
      .accumulates(USPH_FIELD_ACCELERATION)
      .accumulates(USPH_FIELD_BODY_ACCELERATION)
      .weight_linear()
      .doc("Adds weight * g to the acceleration and to body_acceleration.")
      .run<apply>();
  return b;
}

}  // namespace

USPH_PLUGIN("gravity", "1.0.0", "Uniform gravity.", declare)
