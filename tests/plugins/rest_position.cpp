// rest_position: on the step its weight on a particle turns positive, stores the particle's
// position and how many neighbors it has within the support radius (a reference neighborhood,
// in miniature); on the step the weight returns to 0, clears them — the weight-transition example
// of docs/plugin-guide.md.
//
// One neighbor pass on both transitions: it is called only on batches that hold a transition,
// and each particle of the batch says which one it had (or none).
#include <usph/sdk.hpp>

namespace {

void remember(const usph::Pass& pass) {
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto rest = pass.write_vec3("rest_position");
  const auto count = pass.write_int("rest_neighbors");
  const float h2 = pass.support_radius() * pass.support_radius();
  for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
    if (pass.fell(i)) {
      rest.set(i, {});
      count[i] = -1;
      continue;
    }
    if (!pass.rose(i)) continue;
    int32_t within = 0;
    for (const uint32_t j : pass.neighbors(i)) within += (x[j] - x[i]).squared_norm() < h2 ? 1 : 0;
    rest.set(i, x[i]);
    count[i] = within;
  }
}

usph::Behavior declare() {
  usph::Behavior b("rest_position", "1.0.0",
                   "Stores a particle's position and neighbor count when its weight turns positive; clears them when it returns to 0.");
  b.field("rest_position", USPH_FIELD_VEC3, 0.0, "m", "Position when the weight last turned positive; 0 without weight.");
  b.field("rest_neighbors", USPH_FIELD_INT, -1.0, "1",
          "Neighbors within the support radius when the weight last turned positive; -1 without weight.");
  b.pass("remember", USPH_PASS_NEIGHBOR, USPH_STAGE_STATE)
      .on_weight_rise()
      .on_weight_fall()
      .reads_neighbors(USPH_FIELD_POSITION)
      .writes("rest_position")
      .writes("rest_neighbors")
      .doc("On a rise: stores the position and the neighbor count; on a fall: clears them.")
      .run<remember>();
  return b;
}

}  // namespace

USPH_PLUGIN("rest_position", "1.0.0", "Remember where a particle was when a behavior took it on.", declare)
