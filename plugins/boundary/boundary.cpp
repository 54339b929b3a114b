// boundary: static wall particles, Akinci et al. 2012 volume-weighted boundary.
//
// Each wall particle gets the volume it covers, V_b = 1 / sum_k W(x_b - x_k) over the wall
// particles k (itself included), so that a wall of uneven sampling pushes back evenly. Its mass
// becomes Psi_b = rho0 V_b: fluid behaviors then treat it like any neighbor in their density
// sums and pressure forces.
#include <usph/kernels.hpp>
#include <usph/sdk.hpp>

namespace {

void volume(const usph::Pass& pass) {
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto mass = pass.write(USPH_FIELD_MASS);
  const auto rho0 = pass.scalar_property(USPH_PROP_REST_DENSITY);
  const auto weight = pass.weights();
  const uint32_t begin = pass.begin(), end = pass.end();

  usph::with_kernel(pass.kernel_type(), pass.support_radius(), pass.dimension(), [&](const auto& W) {
    const float w0 = W.value(0.0f);
    for (uint32_t i = begin; i < end; ++i) {
      if (weight[i] == 0.0f) continue;
      const usph::Vec3 xi = x[i];
      float sum = w0;
      for (const uint32_t j : pass.neighbors(i))  // only other wall particles define the volume
        sum += weight[j] > 0.0f ? W.value((xi - x[j]).norm()) : 0.0f;
      mass[i] = rho0[i] / sum;  // sum >= W(0) > 0
    }
  });
}

usph::Behavior declare() {
  usph::Behavior b("boundary", "1.0.0",
                   "Static wall particles with Akinci et al. 2012 volume-weighted boundary mass.");
  b.scalar(USPH_PROP_REST_DENSITY, 1000).range(1, 1e5).unit("kg/m^3")
      .doc("Rest density of the fluid this wall holds; sets the boundary mass rho0 * V.");
  b.pass("volume", USPH_PASS_NEIGHBOR, USPH_STAGE_STATE)
      .reads_neighbors(USPH_FIELD_POSITION)
      .writes(USPH_FIELD_MASS)
      .doc("Boundary volume V = 1 / sum W over wall neighbors; mass = rest_density * V.")
      .run<volume>();
  return b;
}

}  // namespace

USPH_PLUGIN("boundary", "1.0.0", "Akinci boundary particles.", declare)
