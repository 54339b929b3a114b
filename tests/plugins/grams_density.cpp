// grams_density: declares `density` in g/cm^3, the fluid behavior's field in kg/m^3 — one column
// cannot hold both, so a scene or `usph conform --with fluid` that brings the two together is
// refused with a message naming both behaviors and both plugins (never merged silently).
#include <usph/sdk.hpp>

namespace {

void weigh(const usph::Pass& pass) {
  const auto weight = pass.weights();
  const auto m = pass.read(USPH_FIELD_MASS);
  const auto volume = pass.read(USPH_FIELD_VOLUME);
  const auto density = pass.write("density");
  for (uint32_t i = pass.begin(); i < pass.end(); ++i)
    if (weight[i] > 0.0f) density[i] = 1e-3f * m[i] / volume[i];
}

usph::Behavior declare() {
  usph::Behavior b("grams_density", "1.0.0", "Density as mass over rest volume, in g/cm^3.");
  b.field("density", USPH_FIELD_FLOAT, 0.0, "g/cm^3", "mass / volume, in g/cm^3.");
  b.pass("weigh", USPH_PASS_PARTICLE, USPH_STAGE_STATE)
      .reads(USPH_FIELD_MASS)
      .reads(USPH_FIELD_VOLUME)
      .writes("density")
      .doc("density = mass / volume in g/cm^3, where the behavior has weight.")
      .run<weigh>();
  return b;
}

}  // namespace

USPH_PLUGIN("grams_density", "1.0.0", "Density in g/cm^3 (clashes with fluid's unit).", declare)
