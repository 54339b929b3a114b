// Fault: keeps the previous call's velocities in a static array instead of a declared field.
// Caught by passes.hidden_state: a block's result depends on the block run before it.
#include <usph/sdk.hpp>

#include <array>

namespace {

std::array<usph::Vec3, 1 << 16> previous_velocity;  // the fault: state outside declared fields

void velocity_change(const usph::Pass& pass) {
  if (pass.particle_count() > previous_velocity.size()) throw usph::PassError("too many particles");
  const auto weight = pass.weights();
  const auto rate = pass.scalar_property("rate");
  const auto v = pass.read_vec3(USPH_FIELD_VELOCITY);
  const auto a = pass.write_vec3(USPH_FIELD_ACCELERATION);
  for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
    if (weight[i] == 0.0f) continue;
    a.add(i, weight[i] * rate[i] * (v[i] - previous_velocity[i]));
    previous_velocity[i] = v[i];
  }
}

usph::Behavior declare() {
  usph::Behavior b("keeps_hidden_state", "1.0.0", "Faulty on purpose: remembers velocities between calls.");
  b.scalar("rate", 10.0).range(0, 1e3).unit("1/s").doc("Gain on the velocity change since the last call.");
  b.pass("velocity_change", USPH_PASS_PARTICLE, USPH_STAGE_FORCE)
      .reads(USPH_FIELD_VELOCITY)
      .accumulates(USPH_FIELD_ACCELERATION)
      .doc("a += weight * rate * (v - v at the previous call), v kept in a static array.")
      .run<velocity_change>();
  return b;
}

}  // namespace

USPH_PLUGIN("keeps_hidden_state", "1.0.0", "Faulty on purpose.", declare)
