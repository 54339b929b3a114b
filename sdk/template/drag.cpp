// drag: linear drag, a = -weight * damping * v. The template of a usph behavior plugin: copy
// this folder, rename the behavior, and build it against an installed usph (see README.md).
#include <usph/sdk.hpp>

#include <algorithm>

namespace {

// A PARTICLE pass. The engine calls it with batches of particles [begin, end), several at once
// on different threads; it reads the fields it declared and writes only its batch's particles.
void apply(const usph::Pass& pass) {
  const auto weight = pass.weights();                            // this behavior's weight, 0..1
  const auto damping = pass.scalar_property(USPH_PROP_DAMPING);  // blended per particle
  const auto v = pass.read_vec3(USPH_FIELD_VELOCITY);
  const auto a = pass.write_vec3(USPH_FIELD_ACCELERATION);       // zeroed by the engine every step
  for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
    const float w = weight[i];
    if (w == 0.0f) continue;  // the behavior is not on this particle: leave it untouched
    a.add(i, -w * damping[i] * v[i]);
  }
}

// Optional: the largest stable time step. Euler on dv/dt = -c v is stable for dt < 2 / c; the
// engine takes the smallest bound of the active behaviors. Properties only, no fields.
double time_step(const usph::Pass& pass) {
  const auto damping = pass.scalar_property(USPH_PROP_DAMPING);
  float largest = damping[0];
  if (!damping.uniform())
    for (uint32_t i = 0; i < pass.particle_count(); ++i) largest = std::max(largest, damping[i]);
  return largest > 0.0f ? 1.0 / largest : 0.0;  // <= 0: no bound
}

// Everything the behavior says about itself; the engine reads it once, at load.
usph::Behavior declare() {
  usph::Behavior b("drag", "1.0.0", "Linear drag: velocities decay at the rate `damping`.");
  b.scalar(USPH_PROP_DAMPING, 1.0).range(0, 1e4).unit("1/s")
      .doc("Drag rate; without other forces the speed decays as exp(-damping t).");
  b.pass("apply", USPH_PASS_PARTICLE, USPH_STAGE_FORCE)
      .reads(USPH_FIELD_VELOCITY)
      .accumulates(USPH_FIELD_ACCELERATION)
      .weight_linear()
      .doc("a -= weight * damping * v.")
      .run<apply>();
  b.time_step_bound<time_step>();
  return b;
}

}  // namespace

USPH_PLUGIN("drag", "1.0.0", "Linear drag.", declare)
