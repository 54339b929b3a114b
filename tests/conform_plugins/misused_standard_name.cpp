// Fault: declares the shared name "viscosity" as a dynamic viscosity in Pa s; usph means the
// kinematic viscosity in m^2/s, and blends it with other behaviors' viscosity. Caught by
// declarations.standard_names.
#include <usph/sdk.hpp>

namespace {

void drag(const usph::Pass& pass) {
  const auto weight = pass.weights();
  const auto mu = pass.scalar_property(USPH_PROP_VISCOSITY);
  const auto v = pass.read_vec3(USPH_FIELD_VELOCITY);
  const auto m = pass.read(USPH_FIELD_MASS);
  const auto a = pass.write_vec3(USPH_FIELD_ACCELERATION);
  const float size = pass.particle_spacing();
  for (uint32_t i = pass.begin(); i < pass.end(); ++i)  // Stokes drag 3 pi mu d v / m
    if (weight[i] != 0.0f) a.add(i, -weight[i] * (3.0f * 3.14159265f * mu[i] * size / m[i]) * v[i]);
}

usph::Behavior declare() {
  usph::Behavior b("misused_standard_name", "1.0.0", "Faulty on purpose: a shared name with another unit.");
  b.scalar(USPH_PROP_VISCOSITY, 1e-3).range(0, 1e3).unit("Pa s").doc("Dynamic viscosity.");  // the fault
  b.pass("drag", USPH_PASS_PARTICLE, USPH_STAGE_FORCE)
      .reads(USPH_FIELD_VELOCITY)
      .reads(USPH_FIELD_MASS)
      .accumulates(USPH_FIELD_ACCELERATION)
      .weight_linear()
      .doc("Stokes drag of a sphere of the particle spacing's diameter.")
      .run<drag>();
  return b;
}

}  // namespace

USPH_PLUGIN("misused_standard_name", "1.0.0", "Faulty on purpose.", declare)
