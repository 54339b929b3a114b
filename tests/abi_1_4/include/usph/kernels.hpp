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

// Sums of a kernel over the particles' rest lattice (spacing s, the particle itself at a node),
// in units of the spacing: what the discrete sums of a particle in the bulk give, which is not
// what the continuum gives (at h = 1.5 s the cubic spline's density sum is 4.9% high in 2D,
// Wendland C2's 17%; its pressure gradient 25% low). Normalizing by them makes the rest lattice
// consistent: density sum = rest density, the gradient of a linear field exact.
struct LatticeSums {
  float density;   // s^d sum_j W(x_j): 1 in the continuum
  float gradient;  // -s^d sum_j (dW/dr / r) x_j,a^2 along any axis a: 1 in the continuum
};

inline LatticeSums lattice_sums(usph_kernel_type kernel, unsigned dimension, float spacing, float support_radius) {
  if (!(spacing > 0.0f) || !(support_radius > 0.0f)) return {1.0f, 1.0f};
  const float q = support_radius / spacing;  // in units of the spacing
  return with_kernel(kernel, q, dimension, [&](const auto& W) {
    const int reach = static_cast<int>(std::ceil(q));
    const int z_reach = dimension == 3 ? reach : 0;
    double density = 0.0, gradient = 0.0;
    for (int i = -reach; i <= reach; ++i)
      for (int j = -reach; j <= reach; ++j)
        for (int k = -z_reach; k <= z_reach; ++k) {
          const float r = std::sqrt(static_cast<float>(i * i + j * j + k * k));
          density += W.value(r);
          gradient -= W.gradient_factor(r) * double(i) * i;
        }
    return LatticeSums{static_cast<float>(density), static_cast<float>(gradient)};
  });
}

// The factor of the laminar (Morris et al. 1997; Monaghan 2005) viscosity term
//   a_i += factor * nu * sum_j V_j (v_ij . x_ij) / (r² + 0.01 h²) grad W_ij,
// 2 (d + 2) in the continuum, divided by the share of nu lap(v) that the term's discrete sum
// gives on the particles' rest lattice (spacing s), so that a keyed viscosity acts as keyed.
// At h = 2 s that share is 0.65 (2D) and 0.70 (3D) for the cubic spline, 0.55 and 0.58 for
// Wendland C2; at h = 3 s, 0.91 to 0.94. The share is the limit k -> 0 for a shear wave
// sin(k y): -2 (d + 2) sum_j (dW/dr / r) (y_j² / 2) x_j² / (r² + 0.01 h²) s^d. A few hundred
// kernel evaluations: compute it once per scene, not per batch.
inline float laminar_factor(usph_kernel_type kernel, unsigned dimension, float spacing, float support_radius) {
  const double base = 2.0 * (dimension + 2.0);
  if (!(spacing > 0.0f) || !(support_radius > spacing)) return static_cast<float>(base);
  const float q = support_radius / spacing;  // in units of the spacing
  return with_kernel(kernel, q, dimension, [&](const auto& W) {
    const int reach = static_cast<int>(std::ceil(q));
    const double eta2 = 0.01 * double(q) * double(q);
    double share = 0.0;
    for (int i = -reach; i <= reach; ++i)
      for (int j = -reach; j <= reach; ++j)
        for (int k = dimension == 3 ? -reach : 0; k <= (dimension == 3 ? reach : 0); ++k) {
          const double r2 = double(i) * i + double(j) * j + double(k) * k;
          if (r2 == 0.0) continue;
          share -= base * W.gradient_factor(static_cast<float>(std::sqrt(r2))) * 0.5 * j * j * i * i / (r2 + eta2);
        }
    return static_cast<float>(share > 0.1 ? base / share : base);
  });
}

}  // namespace usph
