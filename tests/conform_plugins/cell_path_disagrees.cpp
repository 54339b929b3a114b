// Fault: the cell-batch path of a number density counts every candidate, forgetting the
// candidates' weights, while the neighbor-list path counts only the particles the behavior is
// on. The two agree at weight 1 and 0.5 and differ wherever some neighbor has weight 0.
// Caught by passes.cell_batches_agree.
#include <usph/kernels.hpp>
#include <usph/sdk.hpp>

namespace {

void sum_lists(const usph::Pass& pass) {
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto weight = pass.weights();
  const auto out = pass.write("crowding");
  const usph::CubicSplineKernel W(pass.support_radius(), pass.dimension());
  for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
    if (weight[i] == 0.0f) continue;
    float sum = W.value(0.0f);
    for (const uint32_t j : pass.neighbors(i))
      if (weight[j] > 0.0f) sum += W.value((x[i] - x[j]).norm());
    out[i] = sum;
  }
}

void sum_cells(const usph::Pass& pass) {
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto cx = pass.candidates_vec3(USPH_FIELD_POSITION);
  const auto out = pass.write("crowding");
  const usph::CubicSplineKernel W(pass.support_radius(), pass.dimension());
  for (uint32_t c = 0; c < pass.cell_count(); ++c) {
    const usph::Cell cell = pass.cell(c);
    for (uint32_t i = cell.begin; i < cell.end; ++i) {
      if (pass.weight(i) == 0.0f) continue;
      float sum = 0.0f;
      for (uint32_t k = cell.candidate_begin; k < cell.candidate_end; ++k)  // the fault: no candidate weight
        sum += W.value((x[i] - cx[k]).norm());
      out[i] = sum;
    }
  }
}

void crowding(const usph::Pass& pass) {
  if (pass.cell_count() == 0) sum_lists(pass);
  else sum_cells(pass);
}

usph::Behavior declare() {
  usph::Behavior b("cell_path_disagrees", "1.0.0", "Faulty on purpose: its cell path ignores the candidates' weights.");
  b.field("crowding", USPH_FIELD_FLOAT, 0.0, "1/m^3", "Sum of W over the neighbors the behavior is on.");
  b.pass("crowding", USPH_PASS_NEIGHBOR, USPH_STAGE_STATE)
      .reads_neighbors(USPH_FIELD_POSITION)
      .writes("crowding")
      .cell_batches()
      .doc("Sum of W over neighbors; with cell batches over every candidate.")
      .run<crowding>();
  return b;
}

}  // namespace

USPH_PLUGIN("cell_path_disagrees", "1.0.0", "Faulty on purpose.", declare)
