// Test plugin: two behaviors whose declared orders contradict each other (each runs after the
// other), so that a scene with both is refused, naming both.
#include <usph/sdk.hpp>

namespace {

void nudge(const usph::Pass& pass) {
  const auto velocity = pass.write_vec3(USPH_FIELD_VELOCITY);
  for (uint32_t i = pass.begin(); i < pass.end(); ++i) velocity.set(i, velocity[i] * (1.0f - 0.01f * pass.weight(i)));
}

usph::Behavior declare(const char* id, const char* other) {
  usph::Behavior b(id, "1.0.0", "Test behavior: damps velocities by 1% a step; declared after its twin.");
  b.pass("nudge", USPH_PASS_PARTICLE, USPH_STAGE_UPDATE).writes(USPH_FIELD_VELOCITY).after(other).run<nudge>();
  return b;
}

usph::Behavior declare_first() { return declare("order_first", "order_second"); }
usph::Behavior declare_second() { return declare("order_second", "order_first.nudge"); }

}  // namespace

USPH_PLUGIN("order_conflict", "1.0.0", "Test plugin: a contradictory pass order.", declare_first, declare_second)
