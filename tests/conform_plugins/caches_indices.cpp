// Fault: keeps its neighbors' indices in a list field instead of their ids, so after the next
// step's re-sort it reads other particles. Caught by state.follows_resort: re-sorted between two
// steps, the second step's results by id differ from those of two steps without.
#include <usph/sdk.hpp>

#include <cstdint>

namespace {

void spread(const usph::Pass& pass) {
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const usph::ListWriteView list = pass.write_list("neighborhood");
  const auto spread = pass.write_floats("spread");
  for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
    if (pass.weight(i) == 0.0f) continue;
    if (list.count(i) == 0)
      for (const uint32_t j : pass.neighbors(i))
        if (!list.full(i)) list.append(i)[0] = j;  // the fault: an index, valid for this step only
    usph::Vec3 sum;
    for (uint32_t k = 0; k < list.count(i); ++k) sum += x[list.entry(i, k)[0]] - x[i];
    spread[i][0] = sum.x;
    spread[i][1] = sum.y;
  }
}

usph::Behavior declare() {
  usph::Behavior b("caches_indices", "1.0.0", "Faulty on purpose: remembers neighbors by index.");
  b.list_field("neighborhood", 1, 128, "1", "Indices of the first step's neighbors (should be ids).");
  b.floats_field("spread", 2, 0.0, "m", "Sum of x_j - x_i over the remembered neighbors (x, y).");
  b.pass("spread", USPH_PASS_NEIGHBOR, USPH_STAGE_STATE)
      .reads_neighbors(USPH_FIELD_POSITION)
      .writes("neighborhood")
      .writes("spread")
      .doc("Remembers the neighbors at the first step, and sums x_j - x_i over them.")
      .run<spread>();
  return b;
}

}  // namespace

USPH_PLUGIN("caches_indices", "1.0.0", "Faulty on purpose.", declare)
