// usph/kernels_simd.inc — the kernels of usph/kernels.hpp in vector form, as functions of the
// squared distance (what a vector loop has first), branch free. No include guard: include it
// inside each backend namespace (see usph/simd.hpp), where `S` names the backend and
// usph/kernels.hpp is already included. Same formulas as kernels.hpp; the results agree
// within round-off.

// r = r2 / sqrt(r2) and 1 / r from one reciprocal square root, r2 kept above 1e-24 m^2 so the
// particle itself (r2 = 0) gives r ~ 1e-12 m, q ~ 0, and finite values.
struct Distance {
  typename S::F q, inverse_q;  // r / h and h / r
};
inline Distance distance_of(typename S::F r2, typename S::F inv_h, typename S::F h) {
  const typename S::F r2c = S::max(r2, S::set1(1e-24f));
  const typename S::F inverse_r = S::rsqrt(r2c);
  return {r2c * inverse_r * inv_h, h * inverse_r};
}

struct CubicSplineSimd {
  using F = typename S::F;
  F inv_h, h, sigma, grad_sigma, one, half, two, six, minus_six, three;
  explicit CubicSplineSimd(const usph::CubicSplineKernel& k)
      : inv_h(S::set1(k.inverse_support())), h(S::set1(k.support_radius())), sigma(S::set1(k.sigma())),
        grad_sigma(S::set1(k.gradient_sigma())), one(S::set1(1.0f)), half(S::set1(0.5f)), two(S::set1(2.0f)),
        six(S::set1(6.0f)), minus_six(S::set1(-6.0f)), three(S::set1(3.0f)) {}
  // W(r) from q = r / h.
  F value_q(F q) const {
    const F a = one - q;
    const F near = S::fma(six * q * q, q - one, one);
    const F far = two * a * a * a;
    return S::select(S::lt(q, one), sigma * S::select(S::le(q, half), near, far), S::zero());
  }
  // (dW/dr) / r from q = r / h and 1 / q: finite at q = 0.
  F gradient_factor_q(F q, F inverse_q) const {
    const F a = one - q;
    const F near = six * S::fma(three, q, -two);
    const F far = minus_six * a * a * inverse_q;
    return S::select(S::lt(q, one), grad_sigma * S::select(S::le(q, half), near, far), S::zero());
  }
  F value(F r2) const { return value_q(distance_of(r2, inv_h, h).q); }
  F gradient_factor(F r2) const {
    const Distance d = distance_of(r2, inv_h, h);
    return gradient_factor_q(d.q, d.inverse_q);
  }
};

struct WendlandC2Simd {
  using F = typename S::F;
  F inv_h, h, sigma, grad_sigma, one, four, minus_twenty;
  explicit WendlandC2Simd(const usph::WendlandC2Kernel& k)
      : inv_h(S::set1(k.inverse_support())), h(S::set1(k.support_radius())), sigma(S::set1(k.sigma())),
        grad_sigma(S::set1(k.gradient_sigma())), one(S::set1(1.0f)), four(S::set1(4.0f)),
        minus_twenty(S::set1(-20.0f)) {}
  F value_q(F q) const {
    const F a = S::max(one - q, S::zero());
    const F a2 = a * a;
    return sigma * a2 * a2 * S::fma(four, q, one);
  }
  F gradient_factor_q(F q, F /*inverse_q*/) const {
    const F a = S::max(one - q, S::zero());
    return grad_sigma * minus_twenty * a * a * a;
  }
  F value(F r2) const { return value_q(distance_of(r2, inv_h, h).q); }
  F gradient_factor(F r2) const { return gradient_factor_q(distance_of(r2, inv_h, h).q, S::zero()); }
};

// The vector form of a kernels.hpp kernel.
inline CubicSplineSimd simd_kernel(const usph::CubicSplineKernel& k) { return CubicSplineSimd(k); }
inline WendlandC2Simd simd_kernel(const usph::WendlandC2Kernel& k) { return WendlandC2Simd(k); }
