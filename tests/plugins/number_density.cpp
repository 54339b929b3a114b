// number_density.cpp
#include <usph/kernels.hpp>
#include <usph/sdk.hpp>
#include <usph/simd.hpp>

namespace {

#define USPH_SIMD_PATHS_FILE "number_density_cells.inc"
#include <usph/simd_paths.inc>

// Neighbor lists: what the conformance kit and engines without cell batches hand over.
void number_density_lists(const usph::Pass& pass) {
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto weight = pass.weights();
  const auto out = pass.write("number_density");
  const usph::CubicSplineKernel W(pass.support_radius(), pass.dimension());
  for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
    if (weight[i] == 0.0f) continue;
    float sum = W.value(0.0f);
    for (const uint32_t j : pass.neighbors(i))
      if (weight[j] > 0.0f) sum += W.value((x[i] - x[j]).norm());
    out[i] = sum;
  }
}

void number_density(const usph::Pass& pass) {
  if (pass.cell_count() == 0) return number_density_lists(pass);
  static void (*const cells)(const usph::Pass&) = USPH_SIMD_PICK(number_density_cells);  // chosen once
  cells(pass);
}

usph::Behavior declare() {
  usph::Behavior b("number_density", "1.0.0", "Kernel sum over the particles the behavior is on.");
  b.field("number_density", USPH_FIELD_FLOAT, 0.0, "1/m^3", "Sum of W over neighbors.");
  b.pass("sum", USPH_PASS_NEIGHBOR, USPH_STAGE_STATE)
      .reads_neighbors(USPH_FIELD_POSITION)
      .writes("number_density")
      .cell_batches()
      .doc("Sum of W over the neighbors the behavior is on, itself included.")
      .run<number_density>();
  return b;
}

}  // namespace

USPH_PLUGIN("number_density", "1.0.0", "Number density.", declare)
