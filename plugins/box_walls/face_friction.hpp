// The viscous friction of a flat wall: the continuum limit of Akinci's laminar term over wall
// particles, sum_b V_b F(r) x xᵀ / (r² + η²) -> T = integral over the solid half space of
// F(|x|) x xᵀ / (|x|² + η²) dy, x from the wall point to the particle, F = (dW/dr) / r and
// η = 0.1 h (the fluid's). T is diagonal in the face's frame: t_n along the normal, t_t along
// the face, both <= 0 (friction opposes motion). Header only, internal to the plugin and its tests.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>
#include <vector>

namespace usph_walls {

// t_n(f) and t_t(f) for a unit-support kernel, f the particle's distance to the face (in units
// of h, > 0 on the fluid side; the solid is the half space beyond it), tabulated over [-1, 1];
// in units of 1 / h².
template <std::size_t D>
class FaceFriction {
 public:
  static constexpr int N = 256;    // table intervals over [-1, 1]
  static constexpr int kFine = 4096;  // integration intervals along the normal
  static constexpr int kPlane = 256;  // integration intervals within a plane
  static constexpr double kEta2 = 0.01;

  template <class Kernel>
  explicit FaceFriction(const Kernel& W) {
    // Plane integrals at u (the normal coordinate of the wall point, seen from the particle),
    // then their integral from the support's edge inward: the half space beyond f.
    std::vector<double> normal(kFine + 1), tangential(kFine + 1);
    for (int k = 0; k <= kFine; ++k) plane(W, -1.0 + 2.0 * k / kFine, normal[k], tangential[k]);
    double sum_n = 0, sum_t = 0;
    const double du = 2.0 / kFine;
    std::vector<double> cumulative_n(kFine + 1, 0.0), cumulative_t(kFine + 1, 0.0);
    for (int k = kFine - 1; k >= 0; --k) {
      sum_n += 0.5 * du * (normal[k] + normal[k + 1]);
      sum_t += 0.5 * du * (tangential[k] + tangential[k + 1]);
      cumulative_n[k] = sum_n, cumulative_t[k] = sum_t;
    }
    for (int i = 0; i <= N; ++i) {
      normal_[i] = static_cast<float>(cumulative_n[i * (kFine / N)]);
      tangential_[i] = static_cast<float>(cumulative_t[i * (kFine / N)]);
    }
  }

  // The largest |t_n| or |t_t| (for the time-step bound).
  float largest() const {
    float m = 0.0f;
    for (int i = 0; i <= N; ++i) m = std::max({m, -normal_[i], -tangential_[i]});
    return m;
  }

  // t_n and t_t at distance f (units of h; 1 / h² units): 0 beyond the support's reach.
  void at(float f, float& normal, float& tangential) const {
    const float t = (std::min(std::max(f, -1.0f), 1.0f) + 1.0f) * 0.5f * N;
    const int c = std::min(static_cast<int>(t), N - 1);
    const float w = t - static_cast<float>(c);
    normal = normal_[c] + w * (normal_[c + 1] - normal_[c]);
    tangential = tangential_[c] + w * (tangential_[c + 1] - tangential_[c]);
  }

 private:
  // Over the plane at normal coordinate u (|u| < 1): F(r) u² / (r² + η²) and F(r) v² / (r² + η²),
  // v one coordinate within the plane. Simpson over the in-plane radius s.
  template <class Kernel>
  static void plane(const Kernel& W, double u, double& normal, double& tangential) {
    normal = tangential = 0.0;
    const double reach = std::sqrt(std::max(0.0, 1.0 - u * u));
    if (reach == 0.0) return;
    const double ds = reach / kPlane;
    for (int k = 0; k <= kPlane; ++k) {
      const double s = k * ds, r2 = u * u + s * s;
      const double f = W.gradient_factor(static_cast<float>(std::sqrt(r2))) / (r2 + kEta2);
      const double weight = (k == 0 || k == kPlane ? 1.0 : k % 2 ? 4.0 : 2.0) * ds / 3.0;
      // In 3D the plane is a disc (ring 2 pi s ds, mean v² = s² / 2); in 2D a line (both sides).
      const double measure = D == 3 ? 2.0 * std::numbers::pi * s : 2.0;
      const double v2 = D == 3 ? 0.5 * s * s : s * s;
      normal += weight * measure * f * u * u;
      tangential += weight * measure * f * v2;
    }
  }

  std::array<float, N + 1> normal_{}, tangential_{};
};

}  // namespace usph_walls
