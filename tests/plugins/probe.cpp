// Test plugin: makes what the engine hands a behavior visible in fields.
//   pass "record_weight" (PARTICLE, UPDATE): probe_value = weight(i), so tests can read the
//     blended weight of every particle (0 where the behavior is not on it).
//   pass "cluster_mean" (CLUSTER, UPDATE): cluster_center = mean position of the cluster's
//     members, for every member, so tests can check cluster batches.
#include <usph/sdk.hpp>

namespace {

// Writes the weight and every blended property into fields the tests read back, on the
// particles it is on.
void record_weight(const usph::Pass& pass) {
  const auto weight = pass.weights();
  const auto value = pass.write("probe_value");
  const auto scale = pass.scalar_property("scale"), peak = pass.scalar_property("peak");
  const auto total = pass.scalar_property("total"), rest_density = pass.scalar_property(USPH_PROP_REST_DENSITY);
  const auto mode = pass.int_property("mode");
  const auto out_scale = pass.write("probe_scale"), out_peak = pass.write("probe_peak");
  const auto out_total = pass.write("probe_total"), out_rest_density = pass.write("probe_rest_density");
  const auto out_mode = pass.write_int("probe_mode");
  for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
    if (weight[i] == 0.0f) continue;  // not on this particle: leaves it untouched
    value[i] = weight[i];
    out_scale[i] = scale[i];
    out_peak[i] = peak[i];
    out_total[i] = total[i];
    out_rest_density[i] = rest_density[i];
    out_mode[i] = mode[i];
  }
}

void cluster_mean(const usph::Pass& pass) {
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto center = pass.write_vec3("cluster_center");
  const auto members = pass.members();
  if (members.empty()) return;
  usph::Vec3 sum;
  for (const uint32_t k : members) sum += x[k];
  const usph::Vec3 mean = sum * (1.0f / float(members.size()));
  for (const uint32_t k : members)
    if (pass.weight(k) > 0.0f) center.set(k, mean);
}

usph::Behavior declare() {
  usph::Behavior b("probe", "1.0.0", "Test behavior: records weights and cluster means.");
  b.scalar("scale", 1.0).range(0, 10).unit("1").doc("Blended by weighted mean.");
  b.scalar("peak", 0.0).range(0, 10).unit("1").blend(USPH_BLEND_MAX).doc("Blended by max.");
  b.scalar("total", 0.0).range(0, 10).unit("1").blend(USPH_BLEND_SUM).doc("Blended by weighted sum.");
  b.scalar(USPH_PROP_REST_DENSITY, 1000).range(1, 1e5).unit("kg/m^3").doc("A shared name: blends with other behaviors'.");
  b.enumeration("mode", {"first", "second", "third"}, 0).doc("Blended by dominant weight.");
  b.field("probe_value", USPH_FIELD_FLOAT, -1.0, "1", "Weight of the probe behavior (-1: never written).");
  b.field("probe_scale", USPH_FIELD_FLOAT, -1.0, "1", "Blended scale.");
  b.field("probe_peak", USPH_FIELD_FLOAT, -1.0, "1", "Blended peak.");
  b.field("probe_total", USPH_FIELD_FLOAT, -1.0, "1", "Blended total.");
  b.field("probe_rest_density", USPH_FIELD_FLOAT, -1.0, "kg/m^3", "Blended rest density.");
  b.field("probe_mode", USPH_FIELD_INT, -1.0, "1", "Blended mode index.");
  b.field("cluster", USPH_FIELD_INT, -1.0, "1", "Cluster id (>= 0), -1 for no cluster.");
  b.field("cluster_center", USPH_FIELD_VEC3, 0.0, "m", "Mean position of the cluster.");
  b.pass("record_weight", USPH_PASS_PARTICLE, USPH_STAGE_UPDATE)
      .writes("probe_value")
      .writes("probe_scale")
      .writes("probe_peak")
      .writes("probe_total")
      .writes("probe_rest_density")
      .writes("probe_mode")
      .doc("probe_value = weight; probe_<property> = the blended property.")
      .run<record_weight>();
  b.pass("cluster_mean", USPH_PASS_CLUSTER, USPH_STAGE_UPDATE)
      .cluster_field("cluster")
      .reads_neighbors(USPH_FIELD_POSITION)
      .writes("cluster_center")
      .doc("cluster_center = mean member position, for every member.")
      .run<cluster_mean>();
  return b;
}

}  // namespace

USPH_PLUGIN("probe", "1.0.0", "Test plugin: probe.", declare)
