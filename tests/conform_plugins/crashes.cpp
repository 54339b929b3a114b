// Fault: takes the nearest neighbor of every particle from the front of its list, so a
// particle without neighbors reads through a null list and the process dies (SIGSEGV).
// Caught by robustness.no_crash: usph conform runs the checks in a child process and names the
// pass and block that were running.
#include <usph/sdk.hpp>

namespace {

void follow(const usph::Pass& pass) {
  const auto weight = pass.weights();
  const auto v = pass.read_vec3(USPH_FIELD_VELOCITY);
  const auto a = pass.write_vec3(USPH_FIELD_ACCELERATION);
  const usph_batch& batch = *pass.batch();
  for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
    if (weight[i] == 0.0f) continue;
    // The fault: the first neighbor's index, read without looking at the count; a lone
    // particle's list is empty, and this one reads it through a null pointer.
    const uint32_t* list = batch.neighbor_offsets[i + 1] > batch.neighbor_offsets[i]
                               ? batch.neighbor_indices + batch.neighbor_offsets[i]
                               : nullptr;
    const uint32_t j = *static_cast<const uint32_t* volatile>(list);
    a.add(i, weight[i] * (v[j] - v[i]));
  }
}

usph::Behavior declare() {
  usph::Behavior b("crashes", "1.0.0", "Faulty on purpose: crashes on particles without neighbors.");
  b.pass("follow", USPH_PASS_NEIGHBOR, USPH_STAGE_FORCE)
      .reads_neighbors(USPH_FIELD_VELOCITY)
      .accumulates(USPH_FIELD_ACCELERATION)
      .doc("a += weight * (v of the first neighbor - v); crashes without neighbors.")
      .run<follow>();
  return b;
}

}  // namespace

USPH_PLUGIN("crashes", "1.0.0", "Faulty on purpose.", declare)
