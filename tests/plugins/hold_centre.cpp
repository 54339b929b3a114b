// hold_centre: every group of particles with the same `body` id keeps its centre of mass still,
// while the particles move freely around it — the CLUSTER-pass example of docs/plugin-guide.md.
//
// A cluster pass gets one group per batch: it reduces over the members (the mass-weighted mean
// velocity of the group), then scatters to them (each member loses that mean, scaled by its
// weight and by how much of it `damping` removes in one step).
#include <usph/sdk.hpp>

#include <algorithm>

namespace {

void hold(const usph::Pass& pass) {
  const auto weight = pass.weights();
  const auto damping = pass.scalar_property(USPH_PROP_DAMPING);
  const auto m = pass.read(USPH_FIELD_MASS);
  const auto v = pass.write_vec3(USPH_FIELD_VELOCITY);
  usph::Vec3 momentum;
  float mass = 0.0f;
  for (const uint32_t k : pass.members()) {
    if (weight[k] == 0.0f) continue;
    momentum += m[k] * v[k];
    mass += m[k];
  }
  if (mass == 0.0f) return;
  const usph::Vec3 centre_velocity = momentum * (1.0f / mass);
  for (const uint32_t k : pass.members()) {
    if (weight[k] == 0.0f) continue;
    const float removed = std::min(1.0f, damping[k] * pass.dt());
    v.set(k, v[k] - (weight[k] * removed) * centre_velocity);
  }
}

usph::Behavior declare() {
  usph::Behavior b("hold_centre", "1.0.0", "Holds the centre of mass of each body still; its particles move freely.");
  b.scalar(USPH_PROP_DAMPING, 1e4).range(0, 1e9).unit("1/s")
      .doc("Rate at which the centre's velocity is removed; above 1/dt it is removed every step.");
  b.field("body", USPH_FIELD_INT, -1.0, "1", "Body the particle belongs to (>= 0), -1 for none.");
  b.pass("hold", USPH_PASS_CLUSTER, USPH_STAGE_UPDATE)
      .cluster_field("body")
      .reads_neighbors(USPH_FIELD_MASS)
      .writes(USPH_FIELD_VELOCITY)
      .doc("Removes the mass-weighted mean velocity of each body from its members.")
      .run<hold>();
  return b;
}

}  // namespace

USPH_PLUGIN("hold_centre", "1.0.0", "Hold a body's centre of mass.", declare)
