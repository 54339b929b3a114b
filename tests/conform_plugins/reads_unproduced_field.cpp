// Fault: reads "density", which neither the engine nor this plugin declares, so the pass works
// only beside some other plugin that happens to. Caught by declarations.fields_produced.
#include <usph/sdk.hpp>

namespace {

void buoyancy(const usph::Pass& pass) {
  const auto weight = pass.weights();
  const auto rho = pass.read("density");
  const auto rho0 = pass.scalar_property(USPH_PROP_REST_DENSITY);
  const auto a = pass.write_vec3(USPH_FIELD_ACCELERATION);
  for (uint32_t i = pass.begin(); i < pass.end(); ++i)
    if (weight[i] != 0.0f) a.add(i, weight[i] * usph::Vec3(0, 9.81f * (1.0f - rho[i] / rho0[i]), 0));
}

usph::Behavior declare() {
  usph::Behavior b("reads_unproduced_field", "1.0.0", "Faulty on purpose: reads a field nobody declares.");
  b.scalar(USPH_PROP_REST_DENSITY, 1000).range(1, 1e5).unit("kg/m^3").doc("Density of the surrounding fluid.");
  b.pass("buoyancy", USPH_PASS_PARTICLE, USPH_STAGE_FORCE)
      .reads("density")  // the fault: declared by no one here
      .accumulates(USPH_FIELD_ACCELERATION)
      .doc("a += weight * g (1 - density / rest_density).")
      .run<buoyancy>();
  return b;
}

}  // namespace

USPH_PLUGIN("reads_unproduced_field", "1.0.0", "Faulty on purpose.", declare)
