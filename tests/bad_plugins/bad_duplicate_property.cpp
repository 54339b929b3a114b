// README: refused because the behavior declares two properties named "viscosity".
#include <usph/sdk.hpp>

namespace {

void apply(const usph::Pass&) {}

usph::Behavior declare() {
  usph::Behavior b("bad_duplicate_property", "1.0.0", "Made to be refused by the loader.");
  b.scalar(USPH_PROP_VISCOSITY, 1e-6).range(0, 1e3).unit("m^2/s").doc("First of two.");
  b.scalar(USPH_PROP_VISCOSITY, 1e-3).range(0, 1e3).unit("m^2/s").doc("Second of two.");
  b.pass("apply", USPH_PASS_PARTICLE, USPH_STAGE_FORCE)
      .accumulates(USPH_FIELD_ACCELERATION)
      .run<apply>();
  return b;
}

}  // namespace

USPH_PLUGIN("bad_duplicate_property", "1.0.0", "Made to be refused by the loader.", declare)
