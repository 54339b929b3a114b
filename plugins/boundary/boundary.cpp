// boundary: static wall particles, Akinci et al. 2012 volume-weighted boundary.
//
// Each wall particle gets the volume it covers, V_b = 1 / sum_k W(x_b - x_k) over the wall
// particles k (itself included), so that a wall of uneven sampling pushes back evenly. Fluids
// weigh a wall neighbor by their own rest density times this volume (Psi_b = rho0_i V_b), so
// one wall holds fluids of any density.
#include <usph/kernels.hpp>
#include <usph/sdk.hpp>
#include <usph/simd.hpp>

namespace {

// What the vector loop of boundary_cells.inc reads: the batch's cells and packed candidates.
struct VolumeCells {
  uint32_t count;
  const uint32_t *cell_begin, *candidate_begin;
  const float *x, *y, *z;                // own particles
  const float *cx, *cy, *cz, *cweight;  // candidates, by slot
  float* volume;
  usph::PropertyView<float> weight;
  usph_kernel_type kernel;
  float h;
  unsigned dimension;
};

#define USPH_SIMD_PATHS_FILE "boundary_cells.inc"
#include <usph/simd_paths.inc>

// The widest path the processor runs (USPH_SIMD caps it); chosen once.
void (*volume_path())(const VolumeCells&) {
  static void (*const path)(const VolumeCells&) = USPH_SIMD_PICK(volume_cells);
  return path;
}

void volume(const usph::Pass& pass) {
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto volume = pass.write(USPH_FIELD_VOLUME);
  const auto weight = pass.weights();
  const uint32_t begin = pass.begin(), end = pass.end();

  if (pass.cell_count() > 0) {
    const auto cx = pass.candidates_vec3(USPH_FIELD_POSITION);
    volume_path()(VolumeCells{pass.cell_count(), pass.batch()->cell_begin, pass.batch()->candidate_begin, x.x, x.y,
                              x.z, cx.x, cx.y, cx.z, pass.candidate_weights(), volume.data, weight,
                              pass.kernel_type(), pass.support_radius(), pass.dimension()});
    return;
  }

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
      .cell_batches()
      .doc("Boundary volume V = 1 / sum W over wall neighbors.")
      .run<volume>();
  return b;
}

}  // namespace

USPH_PLUGIN("boundary", "1.1.0", "Akinci boundary particles.", declare)
