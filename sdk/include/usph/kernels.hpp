// SPH smoothing kernels, header only so that plugins inline them into their loops.
//
// Convention: `h` is the support radius, W(r) = 0 for r >= h, q = r / h. Both kernels are
// normalized in 2D and 3D (the integral of W over the plane or space is 1).
//   value(r)           W(r)
//   gradient_factor(r) (dW/dr) / r, so grad W(x) = gradient_factor(|x|) * x; finite at r = 0
#pragma once

#include <usph/abi.h>

#include <cmath>
#include <numbers>
#include <stdexcept>

namespace usph {

// Monaghan's cubic spline, in the support-radius form used by SPlisHSPlasH.
class CubicSplineKernel {
 public:
  CubicSplineKernel(float support_radius, unsigned dimension)
      : inv_h_(1.0f / support_radius) {
    const double h = support_radius;
    const double pi = std::numbers::pi;
    sigma_ = static_cast<float>(dimension == 3 ? 8.0 / (pi * h * h * h) : 40.0 / (7.0 * pi * h * h));
    grad_sigma_ = sigma_ * inv_h_ * inv_h_;  // (1/r) dW/dr = sigma / h^2 * (dw/dq) / q
  }
  float value(float r) const {
    const float q = r * inv_h_;
    const float a = 1.0f - q;
    const float near = 6.0f * q * q * (q - 1.0f) + 1.0f;
    const float far = 2.0f * a * a * a;
    return q >= 1.0f ? 0.0f : sigma_ * (q <= 0.5f ? near : far);
  }
  float gradient_factor(float r) const {
    const float q = r * inv_h_;
    const float a = 1.0f - q;
    const float near = 6.0f * (3.0f * q - 2.0f);          // (18 q^2 - 12 q) / q
    const float far = -6.0f * a * a / (q > 1e-12f ? q : 1e-12f);
    return q >= 1.0f ? 0.0f : grad_sigma_ * (q <= 0.5f ? near : far);
  }
  float support_radius() const { return 1.0f / inv_h_; }
  // The constants, for the vector forms in usph/kernels_simd.inc.
  float inverse_support() const { return inv_h_; }
  float sigma() const { return sigma_; }
  float gradient_sigma() const { return grad_sigma_; }

 private:
  float inv_h_;
  float sigma_;
  float grad_sigma_;
};

// Wendland C2: smooth, no pairing instability at large neighbor counts.
class WendlandC2Kernel {
 public:
  WendlandC2Kernel(float support_radius, unsigned dimension)
      : inv_h_(1.0f / support_radius) {
    const double h = support_radius;
    const double pi = std::numbers::pi;
    sigma_ = static_cast<float>(dimension == 3 ? 21.0 / (2.0 * pi * h * h * h) : 7.0 / (pi * h * h));
    grad_sigma_ = sigma_ * inv_h_ * inv_h_;
  }
  float value(float r) const {
    const float q = r * inv_h_;
    const float a = 1.0f - q;
    const float a2 = a * a;
    return q >= 1.0f ? 0.0f : sigma_ * a2 * a2 * (1.0f + 4.0f * q);
  }
  float gradient_factor(float r) const {
    const float q = r * inv_h_;
    const float a = 1.0f - q;
    return q >= 1.0f ? 0.0f : grad_sigma_ * (-20.0f) * a * a * a;  // dw/dq = -20 q (1-q)^3
  }
  float support_radius() const { return 1.0f / inv_h_; }
  // The constants, for the vector forms in usph/kernels_simd.inc.
  float inverse_support() const { return inv_h_; }
  float sigma() const { return sigma_; }
  float gradient_sigma() const { return grad_sigma_; }

 private:
  float inv_h_;
  float sigma_;
  float grad_sigma_;
};

// Calls f(kernel) with the scene's kernel, so a loop is compiled once per kernel type and the
// choice costs one branch per batch, not per pair.
template <class F>
decltype(auto) with_kernel(usph_kernel_type type, float support_radius, unsigned dimension, F&& f) {
  switch (type) {
    case USPH_KERNEL_CUBIC_SPLINE: return f(CubicSplineKernel(support_radius, dimension));
    case USPH_KERNEL_WENDLAND_C2: return f(WendlandC2Kernel(support_radius, dimension));
  }
  throw std::invalid_argument("unknown kernel type");
}

}  // namespace usph
