// README: refused because the plugin holds two behaviors with the same id "twin".
#include <usph/sdk.hpp>

namespace {

void apply(const usph::Pass&) {}

usph::Behavior declare_twin() {
  usph::Behavior b("twin", "1.0.0", "Declared twice by this plugin.");
  b.pass("apply", USPH_PASS_PARTICLE, USPH_STAGE_FORCE)
      .accumulates(USPH_FIELD_ACCELERATION)
      .run<apply>();
  return b;
}

}  // namespace

USPH_PLUGIN("bad_duplicate_behavior", "1.0.0", "Made to be refused by the loader.", declare_twin,
            declare_twin)
