// Test plugin: a velocity filter and a speed limit in UPDATE — the worked example of previous
// values and declared pass order.
//   "xsph", pass "filter" (NEIGHBOR, UPDATE, cell batches): Monaghan's (1989) XSPH smoothing
//     v_i <- v_i + eps sum_j (m_j / rho_ij) (v_j - v_i) W_ij,  rho_ij = (rho_i + rho_j) / 2,
//     from every particle's velocity before the filter (reads_previous_writes), so the result
//     does not depend on the order batches run in. The pair terms are antisymmetric (m_i m_j /
//     rho_ij is symmetric): total momentum is conserved; a uniform field is left as it is.
//   "speed_limit", pass "limit" (PARTICLE, UPDATE): scales velocities above max_speed down to
//     it. It declares that it runs after xsph and box_walls: a limit has the last word, whatever
//     the order of the behaviors in the scene.
#include <usph/sdk.hpp>

#include <cmath>

namespace {

constexpr const char* kDensity = "density";

void filter(const usph::Pass& pass) {
  const auto epsilon = pass.scalar_property("epsilon");
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto density = pass.read(kDensity);
  const auto previous = pass.read_previous_vec3(USPH_FIELD_VELOCITY);
  const auto velocity = pass.write_vec3(USPH_FIELD_VELOCITY);
  usph::with_kernel(pass.kernel_type(), pass.support_radius(), pass.dimension(), [&](const auto& W) {
    const auto smooth = [&](uint32_t i, auto&& neighbors) {
      usph::Vec3 change;
      neighbors([&](float r, float mass, float rho, usph::Vec3 v) {
        change += (mass / (0.5f * (density[i] + rho)) * W.value(r)) * (v - previous[i]);
      });
      velocity.set(i, previous[i] + (pass.weight(i) * epsilon[i]) * change);
    };
    if (pass.cell_count() > 0) {
      const auto cx = pass.candidates_vec3(USPH_FIELD_POSITION);
      const auto cv = pass.candidates_vec3(USPH_FIELD_VELOCITY);  // previous values, packed
      const float* mass = pass.candidates(USPH_FIELD_MASS);
      const float* rho = pass.candidates(kDensity);
      const uint32_t* index = pass.candidate_indices();
      for (uint32_t c = 0; c < pass.cell_count(); ++c) {
        const usph::Cell cell = pass.cell(c);
        for (uint32_t i = cell.begin; i < cell.end; ++i) {
          if (pass.weight(i) <= 0.0f) continue;
          smooth(i, [&](auto&& add) {
            for (uint32_t k = cell.candidate_begin; k < cell.candidate_end; ++k)
              if (index[k] != i) add((x[i] - cx[k]).norm(), mass[k], rho[k], cv[k]);
          });
        }
      }
      return;
    }
    const auto mass = pass.read(USPH_FIELD_MASS);
    for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
      if (pass.weight(i) <= 0.0f) continue;
      smooth(i, [&](auto&& add) {
        for (const uint32_t j : pass.neighbors(i)) add((x[i] - x[j]).norm(), mass[j], density[j], previous[j]);
      });
    }
  });
}

void limit(const usph::Pass& pass) {
  const auto most = pass.scalar_property("max_speed");
  const auto velocity = pass.write_vec3(USPH_FIELD_VELOCITY);
  for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
    const usph::Vec3 v = velocity[i];
    const float speed = v.norm();
    if (pass.weight(i) > 0.0f && speed > most[i]) velocity.set(i, v * (most[i] / speed));
  }
}

usph::Behavior declare_xsph() {
  usph::Behavior b("xsph", "1.0.0", "Test behavior: XSPH velocity smoothing (Monaghan 1989) after the velocity update.");
  b.scalar("epsilon", 0.1).range(0, 1).unit("1").doc("Share of the neighbors' mean velocity difference taken each step.");
  b.pass("filter", USPH_PASS_NEIGHBOR, USPH_STAGE_UPDATE)
      .cell_batches()
      .antisymmetric()
      .reads_neighbors(USPH_FIELD_POSITION)
      .reads_neighbors(USPH_FIELD_MASS)
      .reads_neighbors(kDensity)
      .reads_previous_writes(USPH_FIELD_VELOCITY)
      .doc("v_i += eps sum_j m_j / rho_ij (v_j - v_i) W_ij, from the velocities before the filter.")
      .run<filter>();
  return b;
}

usph::Behavior declare_speed_limit() {
  usph::Behavior b("speed_limit", "1.0.0", "Test behavior: caps the speed, after every other velocity change.");
  b.scalar("max_speed", 10).range(0, 1e4).unit("m/s").doc("Largest speed kept.");
  b.pass("limit", USPH_PASS_PARTICLE, USPH_STAGE_UPDATE)
      .writes(USPH_FIELD_VELOCITY)
      .after("xsph")
      .after("box_walls.contact")
      .doc("|v| <= max_speed, direction kept.")
      .run<limit>();
  return b;
}

}  // namespace

USPH_PLUGIN("xsph", "1.0.0", "Test plugin: XSPH velocity smoothing and a speed limit.", declare_xsph, declare_speed_limit)
