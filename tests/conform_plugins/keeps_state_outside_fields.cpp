// Fault: keeps each particle's previous position in a static array by id instead of a floats
// field, so a run resumed from a checkpoint (fresh plugin memory) computes another velocity.
// Caught by state.survives_resume: the second step differs when another second step ran right
// before it. Its first steps depend on nothing kept, so passes.hidden_state holds.
#include <usph/sdk.hpp>

#include <array>

namespace {

std::array<usph::Vec3, 1 << 16> previous_position;  // the fault: state outside declared fields

void displacement(const usph::Pass& pass) {
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto id = pass.read_int(USPH_FIELD_ID);
  const auto moved = pass.write_floats("displacement");
  for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
    if (pass.weight(i) == 0.0f) continue;
    const auto k = static_cast<uint32_t>(id[i]);
    if (k >= previous_position.size()) throw usph::PassError("too many particles");
    const usph::Vec3 d = pass.step() == 0 ? usph::Vec3() : x[i] - previous_position[k];
    moved[i][0] = d.x;
    moved[i][1] = d.y;
    moved[i][2] = d.z;
    previous_position[k] = x[i];
  }
}

usph::Behavior declare() {
  usph::Behavior b("keeps_state_outside_fields", "1.0.0", "Faulty on purpose: remembers positions in plugin memory.");
  b.floats_field("displacement", 3, 0.0, "m", "Displacement since the previous step.");
  b.pass("displacement", USPH_PASS_PARTICLE, USPH_STAGE_STATE)
      .reads(USPH_FIELD_POSITION)
      .reads(USPH_FIELD_ID)
      .writes("displacement")
      .doc("Displacement since the previous step, the previous position kept in a static array.")
      .run<displacement>();
  return b;
}

}  // namespace

USPH_PLUGIN("keeps_state_outside_fields", "1.0.0", "Faulty on purpose.", declare)
