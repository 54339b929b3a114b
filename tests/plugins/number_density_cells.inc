// number_density_cells.inc — no include guard: included once per SIMD backend, inside a
// namespace that defines S (usph/simd.hpp).
#include <usph/kernels_simd.inc>

inline void number_density_cells(const usph::Pass& pass) {
  using F = S::F;
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto cx = pass.candidates_vec3(USPH_FIELD_POSITION);  // the candidates' positions, by slot
  const float* cw = pass.candidate_weights();                 // this behavior's weight on them
  const auto out = pass.write("number_density");
  const auto W = simd_kernel(usph::CubicSplineKernel(pass.support_radius(), pass.dimension()));
  for (uint32_t c = 0; c < pass.cell_count(); ++c) {
    const usph::Cell cell = pass.cell(c);
    for (uint32_t i = cell.begin; i < cell.end; ++i) {
      if (pass.weight(i) == 0.0f) continue;
      const F xi = S::set1(x.x[i]), yi = S::set1(x.y[i]), zi = S::set1(x.z[i]);
      F sum = S::zero();
      // Every slot, S::width at a time: the particle itself is among the candidates, padding and
      // far candidates get W = 0, so there is no test per pair.
      for (uint32_t k = cell.candidate_begin; k < cell.candidate_end; k += S::width) {
        const F dx = xi - S::load(cx.x + k), dy = yi - S::load(cx.y + k), dz = zi - S::load(cx.z + k);
        const F w = W.value(S::fma(dz, dz, S::fma(dy, dy, dx * dx)));
        sum = sum + S::select(S::gt(S::load(cw + k), S::zero()), w, S::zero());
      }
      out[i] = S::sum(sum);
    }
  }
}
