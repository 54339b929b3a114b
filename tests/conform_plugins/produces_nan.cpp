// Fault: divides by the neighbor count, so a particle without neighbors gets 0 / 0 = NaN.
// Caught by passes.finite (the isolated and single-particle blocks).
#include <usph/sdk.hpp>

namespace {

void smooth(const usph::Pass& pass) {
  const auto weight = pass.weights();
  const auto rate = pass.scalar_property("rate");
  const auto v = pass.read_vec3(USPH_FIELD_VELOCITY);
  const auto a = pass.write_vec3(USPH_FIELD_ACCELERATION);
  for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
    if (weight[i] == 0.0f) continue;
    usph::Vec3 sum;
    for (const uint32_t j : pass.neighbors(i)) sum += v[j];
    const float count = static_cast<float>(pass.neighbors(i).size());
    a.add(i, weight[i] * rate[i] * (sum * (1.0f / count) - v[i]));  // the fault: count may be 0
  }
}

usph::Behavior declare() {
  usph::Behavior b("produces_nan", "1.0.0", "Faulty on purpose: NaN for particles without neighbors.");
  b.scalar("rate", 1.0).range(0, 1e3).unit("1/s").doc("Relaxation rate toward the neighbors' mean velocity.");
  b.pass("smooth", USPH_PASS_NEIGHBOR, USPH_STAGE_FORCE)
      .reads_neighbors(USPH_FIELD_VELOCITY)
      .accumulates(USPH_FIELD_ACCELERATION)
      .doc("a += weight * rate * (mean neighbor velocity - v).")
      .run<smooth>();
  return b;
}

}  // namespace

USPH_PLUGIN("produces_nan", "1.0.0", "Faulty on purpose.", declare)
