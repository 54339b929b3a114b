// README: refused because property "stiffness" has default 5 outside its range [0, 1].
#include <usph/sdk.hpp>

namespace {

void apply(const usph::Pass&) {}

usph::Behavior declare() {
  usph::Behavior b("bad_default_range", "1.0.0", "Made to be refused by the loader.");
  b.scalar(USPH_PROP_STIFFNESS, 5).range(0, 1).unit("Pa").doc("Default outside its range.");
  b.pass("apply", USPH_PASS_PARTICLE, USPH_STAGE_FORCE)
      .accumulates(USPH_FIELD_ACCELERATION)
      .run<apply>();
  return b;
}

}  // namespace

USPH_PLUGIN("bad_default_range", "1.0.0", "Made to be refused by the loader.", declare)
