// Fault: relaxes each velocity toward the mean velocity of its batch, as if a batch were a
// neighborhood; batch boundaries change with the thread count. Caught by determinism.threads.
#include <usph/sdk.hpp>

namespace {

void relax(const usph::Pass& pass) {
  const auto weight = pass.weights();
  const auto rate = pass.scalar_property("rate");
  const auto v = pass.read_vec3(USPH_FIELD_VELOCITY);
  const auto a = pass.write_vec3(USPH_FIELD_ACCELERATION);
  usph::Vec3 sum;
  float count = 0.0f;
  for (uint32_t i = pass.begin(); i < pass.end(); ++i)
    if (weight[i] != 0.0f) sum += v[i], count += 1.0f;
  if (count == 0.0f) return;
  const usph::Vec3 mean = sum * (1.0f / count);  // the fault: a mean over the batch
  for (uint32_t i = pass.begin(); i < pass.end(); ++i)
    if (weight[i] != 0.0f) a.add(i, weight[i] * rate[i] * (mean - v[i]));
}

usph::Behavior declare() {
  usph::Behavior b("depends_on_batches", "1.0.0", "Faulty on purpose: a batch mean instead of a neighborhood mean.");
  b.scalar("rate", 1.0).range(0, 1e3).unit("1/s").doc("Relaxation rate toward the mean velocity.");
  b.pass("relax", USPH_PASS_PARTICLE, USPH_STAGE_FORCE)
      .reads(USPH_FIELD_VELOCITY)
      .accumulates(USPH_FIELD_ACCELERATION)
      .doc("a += weight * rate * (mean velocity of the batch - v).")
      .run<relax>();
  return b;
}

}  // namespace

USPH_PLUGIN("depends_on_batches", "1.0.0", "Faulty on purpose.", declare)
