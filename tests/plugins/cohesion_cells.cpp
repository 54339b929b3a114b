// cohesion_cells: cohesion.cpp's attraction (Akinci et al. 2013) with a cell-batch path, a
// FORCE-stage neighbor pass that reads neighbors' positions and masses as the fluid's force
// pass does: the second extra pass of scenes/bench/dam_break_100k_extra_neighbor_passes.json,
// which measures what neighbor passes beside the fluid's cost (shared candidate packing).
#include <usph/kernels.hpp>
#include <usph/sdk.hpp>
#include <usph/simd.hpp>

#include <cmath>

namespace {

#define USPH_SIMD_PATHS_FILE "cohesion_cells.inc"
#include <usph/simd_paths.inc>

// cohesion.cpp's spline: -1 at q = 0, attraction for q > 0.27, 0 from q = 1.
inline float cohesion_spline(float q) {
  if (q >= 1.0f) return 0.0f;
  const float far = (1.0f - q) * (1.0f - q) * (1.0f - q) * q * q * q;
  return 64.0f * (q > 0.5f ? far : 2.0f * far - 1.0f / 64.0f);
}

// Neighbor lists: what the conformance kit and engines without cell batches hand over.
void attract_lists(const usph::Pass& pass) {
  const auto weight = pass.weights();
  const auto strength = pass.scalar_property("strength");
  const auto rho0 = pass.scalar_property(USPH_PROP_REST_DENSITY);
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto m = pass.read(USPH_FIELD_MASS);
  const auto a = pass.write_vec3(USPH_FIELD_ACCELERATION);
  const float h = pass.support_radius();
  const float h_d = pass.dimension() == 3 ? h * h * h : h * h;
  for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
    if (weight[i] == 0.0f) continue;
    usph::Vec3 sum;
    for (const uint32_t j : pass.neighbors(i)) {
      if (weight[j] == 0.0f) continue;
      const usph::Vec3 xij = x[i] - x[j];
      const float r = xij.norm();
      if (r == 0.0f) continue;
      sum += (m[j] * cohesion_spline(r / h) / r) * xij;
    }
    a.add(i, (-weight[i] * strength[i] / (rho0[i] * h_d)) * sum);
  }
}

void attract(const usph::Pass& pass) {
  if (pass.cell_count() == 0) return attract_lists(pass);
  static void (*const cells)(const usph::Pass&) = USPH_SIMD_PICK(attract_cells);  // chosen once
  cells(pass);
}

usph::Behavior declare() {
  usph::Behavior b("cohesion_cells", "1.0.0", "cohesion with cell batches: Akinci et al. 2013 cohesion between the particles of the behavior.");
  b.scalar("strength", 10.0).range(0, 1e4).unit("m/s^2")
      .doc("Cohesion acceleration scale; a particle full of neighbors at h/2 feels about this much.");
  b.scalar(USPH_PROP_REST_DENSITY, 1000).range(1, 1e5).unit("kg/m^3")
      .doc("Rest density: m_j / rest_density is the neighbor's volume.");
  b.pass("attract", USPH_PASS_NEIGHBOR, USPH_STAGE_FORCE)
      .reads_neighbors(USPH_FIELD_POSITION)
      .reads_neighbors(USPH_FIELD_MASS)
      .accumulates(USPH_FIELD_ACCELERATION)
      .antisymmetric()
      .weight_linear()
      .cell_batches()
      .doc("Pairwise cohesion: repulsive below 0.27 h, attractive up to h (cell batches).")
      .run<attract>();
  return b;
}

}  // namespace

USPH_PLUGIN("cohesion_cells", "1.0.0", "Cohesion (Akinci et al. 2013) with cell batches.", declare)
