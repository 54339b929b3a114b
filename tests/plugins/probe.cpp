// Test plugin: makes what the engine hands a behavior visible in fields.
//   pass "record_weight" (PARTICLE, UPDATE): probe_value = weight(i), so tests can read the
//     blended weight of every particle (0 where the behavior is not on it).
//   pass "cluster_mean" (CLUSTER, UPDATE): cluster_center = mean position of the cluster's
//     members, for every member, so tests can check cluster batches.
#include <usph/sdk.hpp>

namespace {

void record_weight(const usph::Pass& pass) {
  const auto weight = pass.weights();
  const auto value = pass.write("probe_value");
  for (uint32_t i = pass.begin(); i < pass.end(); ++i) value[i] = weight[i];
}

void cluster_mean(const usph::Pass& pass) {
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto center = pass.write_vec3("cluster_center");
  const auto members = pass.members();
  if (members.empty()) return;
  usph::Vec3 sum;
  for (const uint32_t k : members) sum += x[k];
  const usph::Vec3 mean = sum * (1.0f / float(members.size()));
  for (const uint32_t k : members) center.set(k, mean);
}

usph::Behavior declare() {
  usph::Behavior b("probe", "1.0.0", "Test behavior: records weights and cluster means.");
  b.scalar("scale", 1.0).range(0, 10).unit("1").doc("Unused; a property for tests to set.");
  b.field("probe_value", USPH_FIELD_FLOAT, 0.0, "1", "Weight of the probe behavior.");
  b.field("cluster", USPH_FIELD_INT, -1.0, "1", "Cluster id (>= 0), -1 for no cluster.");
  b.field("cluster_center", USPH_FIELD_VEC3, 0.0, "m", "Mean position of the cluster.");
  b.pass("record_weight", USPH_PASS_PARTICLE, USPH_STAGE_UPDATE)
      .writes("probe_value")
      .doc("probe_value = weight.")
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
