// Fault: random kicks drawn from std::random_device, so one input gives another result every
// time. Caught by determinism.repeat.
#include <usph/sdk.hpp>

#include <random>

namespace {

void kick(const usph::Pass& pass) {
  const auto weight = pass.weights();
  const auto strength = pass.scalar_property("strength");
  const auto a = pass.write_vec3(USPH_FIELD_ACCELERATION);
  std::random_device entropy;  // the fault: not a function of the particle, step or seed
  std::minstd_rand random(entropy());
  std::uniform_real_distribution<float> noise(-1.0f, 1.0f);
  for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
    if (weight[i] == 0.0f) continue;
    a.add(i, weight[i] * strength[i] * usph::Vec3(noise(random), noise(random), 0.0f));
  }
}

usph::Behavior declare() {
  usph::Behavior b("nondeterministic", "1.0.0", "Faulty on purpose: random kicks from std::random_device.");
  b.scalar("strength", 0.1).range(0, 10).unit("m/s^2").doc("Largest kick per component.");
  b.pass("kick", USPH_PASS_PARTICLE, USPH_STAGE_FORCE)
      .accumulates(USPH_FIELD_ACCELERATION)
      .doc("a += weight * strength * a random vector.")
      .run<kick>();
  return b;
}

}  // namespace

USPH_PLUGIN("nondeterministic", "1.0.0", "Faulty on purpose.", declare)
