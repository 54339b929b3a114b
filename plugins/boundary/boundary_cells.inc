// The boundary volume over cell batches, once per SIMD backend S (usph/simd.hpp): each wall
// particle sums the kernel over the candidates the behavior is on (itself included);
// V = S / sum, S the rest lattice's sum, so a full lattice of walls has the rest volume s^d.

#include <usph/kernels_simd.inc>

template <class Kernel>
void volume_loop(const VolumeCells& a, const Kernel& W) {
  using F = typename S::F;
  const F zero = S::zero();
  for (uint32_t c = 0; c < a.count; ++c) {
    const uint32_t first = a.candidate_begin[c], last = a.candidate_begin[c + 1];
    for (uint32_t i = a.cell_begin[c]; i < a.cell_begin[c + 1]; ++i) {
      if (a.weight[i] == 0.0f) continue;
      const F xi = S::set1(a.x[i]), yi = S::set1(a.y[i]), zi = S::set1(a.z[i]);
      F sum = zero;
      for (uint32_t k = first; k < last; k += S::width) {
        const F dx = xi - S::load(a.cx + k), dy = yi - S::load(a.cy + k), dz = zi - S::load(a.cz + k);
        const F r2 = S::fma(dz, dz, S::fma(dy, dy, dx * dx));
        if (S::beyond(r2, a.h * a.h)) continue;  // scalar only: far candidates add exactly 0
        const F w = W.value(r2);
        sum = sum + S::select(S::gt(S::load(a.cweight + k), zero), w, zero);
      }
      a.volume[i] = a.lattice_sum / S::sum(sum);  // the particle itself: sum >= W(0) > 0
    }
  }
}

inline void volume_cells(const VolumeCells& a) {
  if (a.kernel == USPH_KERNEL_WENDLAND_C2) volume_loop(a, simd_kernel(usph::WendlandC2Kernel(a.h, a.dimension)));
  else volume_loop(a, simd_kernel(usph::CubicSplineKernel(a.h, a.dimension)));
}
