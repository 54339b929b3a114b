// Fault: throws on a particle without neighbors instead of handling it. Caught by
// robustness.errors_reported: the kit names plugin, behavior and pass, and goes on.
#include <usph/sdk.hpp>

#include <string>

namespace {

void smooth(const usph::Pass& pass) {
  const auto weight = pass.weights();
  const auto rate = pass.scalar_property("rate");
  const auto v = pass.read_vec3(USPH_FIELD_VELOCITY);
  const auto a = pass.write_vec3(USPH_FIELD_ACCELERATION);
  for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
    if (weight[i] == 0.0f) continue;
    const auto neighbors = pass.neighbors(i);
    if (neighbors.empty())  // the fault: a lone particle is a valid input
      throw usph::PassError("particle " + std::to_string(i) + " has no neighbors");
    usph::Vec3 sum;
    for (const uint32_t j : neighbors) sum += v[j];
    a.add(i, weight[i] * rate[i] * (sum * (1.0f / float(neighbors.size())) - v[i]));
  }
}

usph::Behavior declare() {
  usph::Behavior b("throws", "1.0.0", "Faulty on purpose: throws for particles without neighbors.");
  b.scalar("rate", 1.0).range(0, 1e3).unit("1/s").doc("Relaxation rate toward the neighbors' mean velocity.");
  b.pass("smooth", USPH_PASS_NEIGHBOR, USPH_STAGE_FORCE)
      .reads_neighbors(USPH_FIELD_VELOCITY)
      .accumulates(USPH_FIELD_ACCELERATION)
      .doc("a += weight * rate * (mean neighbor velocity - v); throws without neighbors.")
      .run<smooth>();
  return b;
}

}  // namespace

USPH_PLUGIN("throws", "1.0.0", "Faulty on purpose.", declare)
