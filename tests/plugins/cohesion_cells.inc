// cohesion_cells.inc — no include guard: included once per SIMD backend, inside a namespace that
// defines S (usph/simd.hpp). The cell-batch loop of cohesion.cpp's attract(): the same sum over
// every candidate slot, the terms of padding, far candidates, the particle itself and
// neighbors the behavior is not on selected away instead of skipped.

inline void attract_cells(const usph::Pass& pass) {
  using F = S::F;
  const auto strength = pass.scalar_property("strength");
  const auto rho0 = pass.scalar_property(USPH_PROP_REST_DENSITY);
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto cx = pass.candidates_vec3(USPH_FIELD_POSITION);
  const float* cm = pass.candidates(USPH_FIELD_MASS);
  const float* cw = pass.candidate_weights();
  const auto a = pass.write_vec3(USPH_FIELD_ACCELERATION);
  const float h = pass.support_radius();
  const float h_d = pass.dimension() == 3 ? h * h * h : h * h;
  const F inv_h = S::set1(1.0f / h), one = S::set1(1.0f), half = S::set1(0.5f), zero = S::zero();
  const F peak = S::set1(64.0f), repulsion = S::set1(1.0f / 64.0f), two = S::set1(2.0f);
  for (uint32_t c = 0; c < pass.cell_count(); ++c) {
    const usph::Cell cell = pass.cell(c);
    for (uint32_t i = cell.begin; i < cell.end; ++i) {
      const float weight = pass.weight(i);
      if (weight == 0.0f) continue;
      const F xi = S::set1(x.x[i]), yi = S::set1(x.y[i]), zi = S::set1(x.z[i]);
      F sx = zero, sy = zero, sz = zero;
      for (uint32_t k = cell.candidate_begin; k < cell.candidate_end; k += S::width) {
        const F dx = xi - S::load(cx.x + k), dy = yi - S::load(cx.y + k), dz = zi - S::load(cx.z + k);
        const F r2 = S::fma(dz, dz, S::fma(dy, dy, dx * dx));
        const F r = S::sqrt(r2);
        const F q = r * inv_h;
        const F u = one - q;
        const F far = u * u * u * q * q * q;
        const F spline = peak * S::select(S::gt(q, half), far, two * far - repulsion);
        const auto valid = S::both(S::both(S::gt(S::load(cw + k), zero), S::gt(r2, zero)), S::lt(q, one));
        const F f = S::select(valid, S::load(cm + k) * spline / S::select(valid, r, one), zero);
        sx = S::fma(f, dx, sx);
        sy = S::fma(f, dy, sy);
        sz = S::fma(f, dz, sz);
      }
      const float scale = -weight * strength[i] / (rho0[i] * h_d);
      a.add(i, usph::Vec3{scale * S::sum(sx), scale * S::sum(sy), scale * S::sum(sz)});
    }
  }
}
