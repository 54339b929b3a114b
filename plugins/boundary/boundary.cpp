// boundary: static wall particles, Akinci et al. 2012 volume-weighted boundary.
//
// Each wall particle gets the volume it covers, V_b = 1 / sum_k W(x_b - x_k) over the wall
// particles k (itself included), so that a wall of uneven sampling pushes back evenly. Fluids
// weigh a wall neighbor by their own rest density times this volume (Psi_b = rho0_i V_b), so
// one wall holds fluids of any density.
#include <usph/kernels.hpp>
#include <usph/sdk.hpp>

namespace {

void volume(const usph::Pass& pass) {
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto volume = pass.write(USPH_FIELD_VOLUME);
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
      volume[i] = 1.0f / sum;  // sum >= W(0) > 0
    }
  });
}

usph::Behavior declare() {
  usph::Behavior b("boundary", "1.1.0",
                   "Static wall particles with Akinci et al. 2012 volume-weighted boundary volumes.");
  b.pass("volume", USPH_PASS_NEIGHBOR, USPH_STAGE_STATE)
      .reads_neighbors(USPH_FIELD_POSITION)
      .writes(USPH_FIELD_VOLUME)
      .doc("Boundary volume V = 1 / sum W over wall neighbors.")
      .run<volume>();
  return b;
}

}  // namespace

USPH_PLUGIN("boundary", "1.1.0", "Akinci boundary particles.", declare)
