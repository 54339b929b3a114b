// Fault: declares USPH_PASS_WEIGHT_LINEAR but applies sqrt(weight) * g. Caught by
// weights.linear: weight 0.5 gives 0.71 of weight 1, not half.
#include <usph/sdk.hpp>

#include <cmath>

namespace {

void apply(const usph::Pass& pass) {
  const auto weight = pass.weights();
  const auto g = pass.vec3_property("acceleration");
  const auto a = pass.write_vec3(USPH_FIELD_ACCELERATION);
  for (uint32_t i = pass.begin(); i < pass.end(); ++i)
    if (weight[i] != 0.0f) a.add(i, std::sqrt(weight[i]) * g[i]);  // the fault
}

usph::Behavior declare() {
  usph::Behavior b("not_weight_linear", "1.0.0", "Faulty on purpose: sqrt(weight) while declaring weight-linear.");
  b.vec3("acceleration", {0, -9.81, 0}).range(-1e3, 1e3).unit("m/s^2").doc("Body acceleration.");
  b.pass("apply", USPH_PASS_PARTICLE, USPH_STAGE_FORCE)
      .accumulates(USPH_FIELD_ACCELERATION)
      .weight_linear()
      .doc("a += sqrt(weight) * acceleration.")
      .run<apply>();
  return b;
}

}  // namespace

USPH_PLUGIN("not_weight_linear", "1.0.0", "Faulty on purpose.", declare)
