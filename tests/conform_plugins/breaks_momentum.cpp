// Fault: declares USPH_PASS_ANTISYMMETRIC, but scales each pair term by the particle's own
// neighbor count, so the force of i on j is not minus that of j on i. Caught by
// symmetry.momentum.
#include <usph/kernels.hpp>
#include <usph/sdk.hpp>

namespace {

void crowding(const usph::Pass& pass) {
  const auto weight = pass.weights();
  const auto strength = pass.scalar_property("strength");
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto m = pass.read(USPH_FIELD_MASS);
  const auto a = pass.write_vec3(USPH_FIELD_ACCELERATION);
  usph::with_kernel(pass.kernel_type(), pass.support_radius(), pass.dimension(), [&](const auto& W) {
    for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
      if (weight[i] == 0.0f) continue;
      const float crowd = static_cast<float>(pass.neighbors(i).size());  // the fault: i's own count
      usph::Vec3 sum;
      for (const uint32_t j : pass.neighbors(i)) {
        const usph::Vec3 xij = x[i] - x[j];
        sum -= (m[j] * crowd * W.gradient_factor(xij.norm())) * xij;
      }
      a.add(i, weight[i] * strength[i] * sum);
    }
  });
}

usph::Behavior declare() {
  usph::Behavior b("breaks_momentum", "1.0.0", "Faulty on purpose: an asymmetric pair force declared antisymmetric.");
  b.scalar("strength", 1e-6).range(0, 1).unit("m^(d+2)/(kg s^2)").doc("Repulsion per neighbor.");
  b.pass("crowding", USPH_PASS_NEIGHBOR, USPH_STAGE_FORCE)
      .antisymmetric()
      .reads_neighbors(USPH_FIELD_POSITION)
      .reads_neighbors(USPH_FIELD_MASS)
      .accumulates(USPH_FIELD_ACCELERATION)
      .doc("Repulsion scaled by the particle's own neighbor count.")
      .run<crowding>();
  return b;
}

}  // namespace

USPH_PLUGIN("breaks_momentum", "1.0.0", "Faulty on purpose.", declare)
