// boundary: static wall particles, with the volume each stands for.
//
// Fluids weigh a wall neighbor by their own rest density times its volume (Psi_b = rho0_i V_b),
// so one wall holds fluids of any density. Two models of V_b:
// - "lattice" (default): the rest volume s^d of the particles' lattice. A wall sampled on the
//   scene's lattice (a `container` set, at least one support radius deep) then continues the
//   fluid's own lattice, and a fluid particle of the rest lattice next to it has exactly the
//   rest density, as deep in the fluid (the fluid normalizes its sums on that lattice).
// - "akinci" (Akinci et al. 2012): V_b = S / sum_k W(x_b - x_k) over the wall particles k (itself
//   included; S the rest lattice's sum, so a full lattice gives s^d), so that a wall sampled
//   unevenly or in a single layer pushes back evenly; over-counts next to lattice walls several
//   layers deep (about 3% of the rest density at a face), as its sum misses the fluid's side.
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
  float h, lattice_sum;
  unsigned dimension;
};

#define USPH_SIMD_PATHS_FILE "boundary_cells.inc"
#include <usph/simd_paths.inc>

// The widest path the processor runs (USPH_SIMD caps it); chosen once.
void (*volume_path())(const VolumeCells&) {
  static void (*const path)(const VolumeCells&) = USPH_SIMD_PICK(volume_cells);
  return path;
}

enum VolumeModel { kLattice = 0, kAkinci = 1 };

// The rest volume of the lattice, s^d.
void lattice_volume(const usph::Pass& pass) {
  const auto volume = pass.write(USPH_FIELD_VOLUME);
  const auto weight = pass.weights();
  const float s = pass.particle_spacing();
  const float rest = pass.dimension() == 3 ? s * s * s : s * s;
  for (uint32_t i = pass.begin(); i < pass.end(); ++i)
    if (weight[i] != 0.0f) volume[i] = rest;
}

void volume(const usph::Pass& pass) {
  const auto model = pass.int_property("volume_model");
  if (!model.uniform()) throw usph::PassError("volume_model must be the same on every wall particle of a scene");
  if (model[0] == kLattice) {
    lattice_volume(pass);
    return;
  }
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto volume = pass.write(USPH_FIELD_VOLUME);
  const auto weight = pass.weights();
  const uint32_t begin = pass.begin(), end = pass.end();
  const float lattice_sum = usph::lattice_constants(pass).sums.density;

  if (pass.cell_count() > 0) {
    const auto cx = pass.candidates_vec3(USPH_FIELD_POSITION);
    volume_path()(VolumeCells{pass.cell_count(), pass.batch()->cell_begin, pass.batch()->candidate_begin, x.x, x.y,
                              x.z, cx.x, cx.y, cx.z, pass.candidate_weights(), volume.data, weight,
                              pass.kernel_type(), pass.support_radius(), lattice_sum, pass.dimension()});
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
      volume[i] = lattice_sum / sum;  // sum >= W(0) > 0
    }
  });
}

usph::Behavior declare() {
  usph::Behavior b("boundary", "1.2.0", "Static wall particles and the volume each stands for.");
  b.enumeration("volume_model", {"lattice", "akinci"}, kLattice)
      .doc("lattice: the rest volume s^d (walls sampled on the scene's lattice, a support radius deep: consistent "
           "with the fluid's sums); akinci: S / sum W over the wall particles (Akinci et al. 2012: uneven or "
           "single-layer walls).");
  b.pass("volume", USPH_PASS_NEIGHBOR, USPH_STAGE_STATE)
      .reads_neighbors(USPH_FIELD_POSITION)
      .writes(USPH_FIELD_VOLUME)
      .cell_batches()
      .doc("Wall volume: s^d (lattice), or S / sum W over wall neighbors (akinci).")
      .run<volume>();
  return b;
}

}  // namespace

USPH_PLUGIN("boundary", "1.2.0", "Wall particles (lattice or Akinci volumes).", declare)
