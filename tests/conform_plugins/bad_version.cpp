// Fault: the behavior's version "1.0" is not MAJOR.MINOR.PATCH. Caught by loading.version.
#include <usph/sdk.hpp>

namespace {

void apply(const usph::Pass& pass) {
  const auto weight = pass.weights();
  const auto g = pass.vec3_property("acceleration");
  const auto a = pass.write_vec3(USPH_FIELD_ACCELERATION);
  for (uint32_t i = pass.begin(); i < pass.end(); ++i)
    if (weight[i] != 0.0f) a.add(i, weight[i] * g[i]);
}

usph::Behavior declare() {
  usph::Behavior b("bad_version", "1.0", "Faulty on purpose: a version without its patch number.");  // the fault
  b.vec3("acceleration", {0, -9.81, 0}).range(-1e3, 1e3).unit("m/s^2").doc("Body acceleration.");
  b.pass("apply", USPH_PASS_PARTICLE, USPH_STAGE_FORCE)
      .accumulates(USPH_FIELD_ACCELERATION)
      .weight_linear()
      .doc("a += weight * acceleration.")
      .run<apply>();
  return b;
}

}  // namespace

USPH_PLUGIN("bad_version", "1.0.0", "Faulty on purpose.", declare)
