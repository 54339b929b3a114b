// compression: how far the fluid is compressed, density / reference_density - 1 — a behavior
// that reads a field another plugin declares (fluid's `density`) without declaring it itself,
// the example of `usph conform --with` in docs/plugin-guide.md. Alone it cannot be scheduled:
// nothing would produce `density`.
#include <usph/sdk.hpp>

namespace {

void measure(const usph::Pass& pass) {
  const auto weight = pass.weights();
  const auto reference = pass.scalar_property("reference_density");
  const auto density = pass.read("density");
  const auto compression = pass.write("compression");
  for (uint32_t i = pass.begin(); i < pass.end(); ++i)
    if (weight[i] > 0.0f) compression[i] = density[i] / reference[i] - 1.0f;
}

usph::Behavior declare() {
  usph::Behavior b("compression", "1.0.0", "Relative compression of the fluid, from the fluid behavior's density.");
  b.scalar("reference_density", 1000).range(1, 1e5).unit("kg/m^3").doc("Density at which the compression is 0.");
  b.field("compression", USPH_FIELD_FLOAT, 0.0, "1", "density / reference_density - 1.");
  b.pass("measure", USPH_PASS_PARTICLE, USPH_STAGE_STATE)
      .reads("density")
      .writes("compression")
      .doc("compression = density / reference_density - 1, where the behavior has weight.")
      .run<measure>();
  return b;
}

}  // namespace

USPH_PLUGIN("compression", "1.0.0", "Compression of the fluid (reads fluid's density).", declare)
