#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <string>
#include <vector>
#include <usph/kernels.hpp>

using usph::CubicSplineKernel;
using usph::WendlandC2Kernel;

namespace {

// Integral of W over the plane (2D: 2 pi r W dr) or space (3D: 4 pi r^2 W dr), by composite
// Simpson in double over [0, h]; W itself is evaluated in float as the plugins do.
template <class Kernel>
double integral(const Kernel& kernel, unsigned dimension) {
  const double h = kernel.support_radius();
  const int intervals = 20000;  // even
  const double step = h / intervals;
  const auto integrand = [&](double r) {
    const double w = kernel.value(static_cast<float>(r));
    return dimension == 3 ? 4.0 * std::numbers::pi * r * r * w : 2.0 * std::numbers::pi * r * w;
  };
  double sum = integrand(0.0) + integrand(h);
  for (int k = 1; k < intervals; ++k) sum += (k % 2 == 1 ? 4.0 : 2.0) * integrand(k * step);
  return sum * step / 3.0;
}

// Sum over a cubic lattice of spacing s around a lattice point: s^3 W(|x_j|).
template <class Kernel>
double lattice_sum(const Kernel& kernel, double spacing) {
  const int reach = static_cast<int>(kernel.support_radius() / spacing) + 1;
  double sum = 0.0;
  for (int i = -reach; i <= reach; ++i)
    for (int j = -reach; j <= reach; ++j)
      for (int k = -reach; k <= reach; ++k)
        sum += kernel.value(static_cast<float>(spacing * std::sqrt(double(i * i + j * j + k * k))));
  return sum * spacing * spacing * spacing;
}

template <class Kernel>
void check_kernel(const std::string& name, unsigned dimension, float h) {
  CAPTURE(name);
  CAPTURE(dimension);
  CAPTURE(h);
  const Kernel kernel(h, dimension);
  CHECK(std::abs(kernel.support_radius() - h) <= 1e-6f * h);

  // Normalized: Simpson's error at this resolution is ~1e-12, float W adds ~1e-7.
  CHECK(std::abs(integral(kernel, dimension) - 1.0) <= 1e-3);

  // gradient_factor(r) * r is dW/dr: compare with a central difference of value(), step
  // d = 1e-3 h. Its errors, with W' scale = max|dW/dr| ~ 2 sigma / h: truncation d^2/6 |W'''|
  // <= 1e-6 h^2 / 6 * 36 sigma / h^3 ~ 3e-6 of the scale; float rounding of W (2^-24 sigma)
  // over 2d: ~3e-5 of the scale; rounding of r +- d to float: ~6e-5 relative. 1e-3 of the scale
  // leaves a margin of 5 or more.
  const float d = 1e-3f * h;
  double slope_scale = 0.0;
  for (int k = 1; k < 1000; ++k) {
    const float r = h * static_cast<float>(k) / 1000.0f;
    slope_scale = std::max(slope_scale, std::abs(double(kernel.gradient_factor(r)) * r));
  }
  for (int k = 2; k < 999; ++k) {
    const float r = h * static_cast<float>(k) / 1000.0f;
    const double difference = (double(kernel.value(r + d)) - double(kernel.value(r - d))) / (2.0 * double(d));
    CAPTURE(r);
    CHECK(std::abs(double(kernel.gradient_factor(r)) * r - difference) <= 1e-3 * slope_scale);
  }

  // Compact support: nothing at or beyond h.
  for (float factor : {1.0f, 1.0001f, 1.5f, 2.0f, 10.0f}) {
    CHECK(kernel.value(factor * h) == 0.0f);
    CHECK(kernel.gradient_factor(factor * h) == 0.0f);
  }

  // Positive and strictly decreasing inside; the gradient points inwards.
  float previous = kernel.value(0.0f);
  CHECK(previous > 0.0f);
  for (int k = 1; k < 1000; ++k) {
    const float r = h * static_cast<float>(k) / 1000.0f;
    const float w = kernel.value(r);
    CAPTURE(r);
    CHECK(w > 0.0f);
    CHECK(w < previous);
    CHECK(kernel.gradient_factor(r) < 0.0f);
    previous = w;
  }

  // Finite at r = 0, and the limit of its neighborhood ((dW/dr) / r tends to W''(0)).
  const float at_zero = kernel.gradient_factor(0.0f);
  CHECK(std::isfinite(at_zero));
  CHECK(at_zero < 0.0f);
  CHECK(std::abs(at_zero - kernel.gradient_factor(1e-4f * h)) <= 1e-3f * std::abs(at_zero));
}

// The kernels as the literature writes them, q = r / h (h the support radius), in double:
// shape w(q) and its slope dw/dq on [0, 1]; W = sigma_d w / h^d.
//   cubic spline (Monaghan 1992 in the support form of SPlisHSPlasH): w = 6q^3 - 6q^2 + 1 for
//   q <= 1/2, 2 (1 - q)^3 beyond; sigma_2 = 40 / (7 pi), sigma_3 = 8 / pi.
//   Wendland C2 (Wendland 1995; Dehnen & Aly 2012): w = (1 - q)^4 (1 + 4q); sigma_2 = 7 / pi,
//   sigma_3 = 21 / (2 pi).
struct Formula {
  double (*shape)(double q);
  double (*slope)(double q);
  double sigma2, sigma3;
  double curvature;  // the limit of (dw/dq) / q at q = 0, w''(0) from the Taylor terms
  double sigma(unsigned d) const { return d == 3 ? sigma3 : sigma2; }
};
const Formula kCubicFormula{
    [](double q) { return q <= 0.5 ? 6 * q * q * q - 6 * q * q + 1 : 2 * (1 - q) * (1 - q) * (1 - q); },
    [](double q) { return q <= 0.5 ? 18 * q * q - 12 * q : -6 * (1 - q) * (1 - q); },
    40.0 / (7.0 * std::numbers::pi), 8.0 / std::numbers::pi, -12.0};
const Formula kWendlandFormula{
    [](double q) { return std::pow(1 - q, 4) * (1 + 4 * q); },
    [](double q) { return -20 * q * std::pow(1 - q, 3); },  // d/dq of (1-q)^4 (1+4q)
    7.0 / std::numbers::pi, 21.0 / (2.0 * std::numbers::pi), -20.0};

// Integral over the unit disc or ball of sigma_d w(|x|), by a product Gauss-Legendre rule on
// Cartesian cells of [-1, 1]^d (not the radial integral Simpson uses above): 5 nodes per axis
// on each of `cells` intervals; the cells the circle cuts make the error, ~1e-6 here.
double cartesian_integral(const Formula& f, unsigned d, int cells) {
  const double nodes[5] = {0.0, -0.5384693101056831, 0.5384693101056831, -0.9061798459386640, 0.9061798459386640};
  const double weights[5] = {0.5688888888888889, 0.4786286704993665, 0.4786286704993665, 0.2369268850561891,
                             0.2369268850561891};
  std::vector<double> x, w;
  const double half = 1.0 / cells;
  for (int c = 0; c < cells; ++c)
    for (int k = 0; k < 5; ++k) x.push_back(-1 + half * (2 * c + 1 + nodes[k])), w.push_back(half * weights[k]);
  double sum = 0;
  for (std::size_t i = 0; i < x.size(); ++i)
    for (std::size_t j = 0; j < x.size(); ++j) {
      if (d == 2) {
        const double q = std::hypot(x[i], x[j]);
        if (q < 1) sum += w[i] * w[j] * f.shape(q);
        continue;
      }
      for (std::size_t k = 0; k < x.size(); ++k) {
        const double q = std::sqrt(x[i] * x[i] + x[j] * x[j] + x[k] * x[k]);
        if (q < 1) sum += w[i] * w[j] * w[k] * f.shape(q);
      }
    }
  return f.sigma(d) * sum;
}

template <class Kernel>
void check_against_formula(const Formula& f, unsigned d, float h) {
  CAPTURE(d);
  CAPTURE(h);
  const Kernel kernel(h, d);
  const double scale = f.sigma(d) / std::pow(double(h), d);  // sigma_d / h^d
  for (double q : {0.0, 0.25, 0.5, 0.75, 1.0}) {
    CAPTURE(q);
    const float r = static_cast<float>(q * h);
    // Float evaluation: a few ulp of W(0).
    CHECK(std::abs(kernel.value(r) - scale * f.shape(q)) <= 1e-6 * scale);
    // (dW/dr) / r = sigma_d / h^(d+2) (dw/dq) / q, and its limit at q = 0.
    const double slope_over_q = q > 0 ? f.slope(q) / q : f.curvature;
    const double gradient_scale = scale / (double(h) * h);
    CHECK(std::abs(kernel.gradient_factor(r) - gradient_scale * slope_over_q) <= 1e-5 * 20 * gradient_scale);
  }
}

}  // namespace

TEST_CASE("kernel formulas: the written-out normalizations integrate to 1 (Cartesian Gauss-Legendre)") {
  for (unsigned d : {2u, 3u}) {
    CAPTURE(d);
    CHECK(std::abs(cartesian_integral(kCubicFormula, d, d == 2 ? 400 : 40) - 1.0) <= 1e-4);
    CHECK(std::abs(cartesian_integral(kWendlandFormula, d, d == 2 ? 400 : 40) - 1.0) <= 1e-4);
  }
  // The formulas at q = 0, 1/4, 1/2, 3/4, 1 by hand, so a slip in writing them out shows here;
  // the next case holds the kernels to the formulas at these points.
  const double cubic[] = {1, 23.0 / 32, 1.0 / 4, 1.0 / 32, 0}, wendland[] = {1, 81.0 / 128, 3.0 / 16, 1.0 / 64, 0};
  for (int k = 0; k < 5; ++k) {
    CHECK(kCubicFormula.shape(0.25 * k) == doctest::Approx(cubic[k]).epsilon(1e-15));
    CHECK(kWendlandFormula.shape(0.25 * k) == doctest::Approx(wendland[k]).epsilon(1e-15));
  }
}

TEST_CASE("kernel values and gradients equal the written-out formulas at q = 0, 1/4, 1/2, 3/4, 1") {
  for (unsigned d : {2u, 3u})
    for (float h : {1.0f, 0.037f, 4.5f}) {
      check_against_formula<CubicSplineKernel>(kCubicFormula, d, h);
      check_against_formula<WendlandC2Kernel>(kWendlandFormula, d, h);
    }
}

TEST_CASE("cubic spline kernel") {
  for (unsigned dimension : {2u, 3u})
    for (float h : {1.0f, 0.037f, 4.5f}) check_kernel<CubicSplineKernel>("cubic spline", dimension, h);
}

TEST_CASE("Wendland C2 kernel") {
  for (unsigned dimension : {2u, 3u})
    for (float h : {1.0f, 0.037f, 4.5f}) check_kernel<WendlandC2Kernel>("Wendland C2", dimension, h);
}

TEST_CASE("lattice sums of the kernels") {
  // With h = 2s only 33 lattice points lie inside the support, so the sum is a coarse Riemann
  // sum of the integral (= 1): its error is the kernel's discretization error at that
  // resolution, not a rounding effect. The cubic spline is exact to 3e-5 there, within 2%
  // with a wide margin.
  const double s = 0.01;
  CHECK(std::abs(lattice_sum(CubicSplineKernel(static_cast<float>(2 * s), 3), s) - 1.0) <= 0.02);
  // Wendland C2 is flatter near r = 0 and more sharply peaked relative to its support, and at
  // h = 2s its lattice sum is 1.034 (an analytic property of the kernel, the same in double): it
  // needs a wider support for a 2% sum, reached by h = 2.5s (1.013) and h = 3s (1.003).
  CHECK(std::abs(lattice_sum(WendlandC2Kernel(static_cast<float>(2 * s), 3), s) - 1.034) <= 0.002);
  CHECK(std::abs(lattice_sum(WendlandC2Kernel(static_cast<float>(2.5 * s), 3), s) - 1.0) <= 0.02);
  CHECK(std::abs(lattice_sum(WendlandC2Kernel(static_cast<float>(3 * s), 3), s) - 1.0) <= 0.005);
  // The same sums from the written-out formulas in double: the 1.034 is the kernel's, not the
  // code's (float rounding over 33-123 points: ~1e-6).
  const auto formula_sum = [](const Formula& f, double support_in_spacings) {
    const int reach = static_cast<int>(support_in_spacings) + 1;
    double sum = 0;
    for (int i = -reach; i <= reach; ++i)
      for (int j = -reach; j <= reach; ++j)
        for (int k = -reach; k <= reach; ++k) {
          const double q = std::sqrt(double(i * i + j * j + k * k)) / support_in_spacings;
          if (q < 1) sum += f.shape(q);
        }
    return f.sigma(3) * sum / std::pow(support_in_spacings, 3);
  };
  CHECK(formula_sum(kWendlandFormula, 2) == doctest::Approx(1.034).epsilon(2e-3));
  for (double factor : {2.0, 2.5, 3.0}) {
    CAPTURE(factor);
    CHECK(lattice_sum(CubicSplineKernel(static_cast<float>(factor * s), 3), s) ==
          doctest::Approx(formula_sum(kCubicFormula, factor)).epsilon(1e-5));
    CHECK(lattice_sum(WendlandC2Kernel(static_cast<float>(factor * s), 3), s) ==
          doctest::Approx(formula_sum(kWendlandFormula, factor)).epsilon(1e-5));
  }
}

TEST_CASE("the laminar factor is 2 (d + 2) over its share of the Laplacian on the rest lattice") {
  // Shares at h = 2 s (cubic spline 0.649 in 2D, 0.698 in 3D; Wendland C2 0.549, 0.581) and
  // h = 3 s (cubic 0.914 in 2D), from the lattice sum; physics_shear_decay checks the outcome.
  CHECK(usph::laminar_factor(USPH_KERNEL_CUBIC_SPLINE, 2, 0.01f, 0.02f) == doctest::Approx(8 / 0.649).epsilon(2e-3));
  CHECK(usph::laminar_factor(USPH_KERNEL_CUBIC_SPLINE, 3, 0.01f, 0.02f) == doctest::Approx(10 / 0.698).epsilon(2e-3));
  CHECK(usph::laminar_factor(USPH_KERNEL_WENDLAND_C2, 2, 0.01f, 0.02f) == doctest::Approx(8 / 0.549).epsilon(2e-3));
  CHECK(usph::laminar_factor(USPH_KERNEL_WENDLAND_C2, 3, 0.01f, 0.02f) == doctest::Approx(10 / 0.581).epsilon(2e-3));
  CHECK(usph::laminar_factor(USPH_KERNEL_CUBIC_SPLINE, 2, 0.01f, 0.03f) == doctest::Approx(8 / 0.914).epsilon(2e-3));
  CHECK(usph::laminar_factor(USPH_KERNEL_CUBIC_SPLINE, 3, 0.0f, 0.02f) == 10.0f);  // no lattice: the continuum's
}

// The share of nu lap(v) the laminar term gives in the continuum, from the written-out kernel:
// for v = sin(k y) x^, k -> 0, -2 (d + 2) int (W'/r) (y^2 / 2) x^2 / (r^2 + eta^2) dV; the angles
// give pi/4 (2D) and 4 pi/15 (3D), and with r = q h it is independent of h:
// -(d + 2) A_d sigma_d int_0^1 (dw/dq) q^(d+2) / (q^2 + eta^2/h^2) dq (midpoint rule).
double continuum_share(const Formula& f, unsigned d, double eta2) {
  const double angles = d == 2 ? std::numbers::pi / 4 : 4 * std::numbers::pi / 15;
  const int n = 200000;
  double sum = 0;
  for (int m = 0; m < n; ++m) {
    const double q = (m + 0.5) / n;
    sum += f.slope(q) * std::pow(q, d + 2) / (q * q + eta2);
  }
  return -(d + 2.0) * angles * f.sigma(d) * sum / n;
}

TEST_CASE("the laminar factor tends to the continuum's on fine lattices") {
  for (unsigned d : {2u, 3u}) {
    CAPTURE(d);
    // Without the 0.01 h^2 regularization the continuum share is exactly 1: the 2 (d + 2) of
    // Morris et al. (a check of the integral itself).
    CHECK(continuum_share(kCubicFormula, d, 0.0) == doctest::Approx(1.0).epsilon(1e-6));
    CHECK(continuum_share(kWendlandFormula, d, 0.0) == doctest::Approx(1.0).epsilon(1e-6));
    // With it (0.951 in 2D, 0.963 in 3D for the cubic spline), the lattice sum at 10 (2D) or
    // 8 (3D) spacings per support radius is within 2e-4 of the continuum's; 1e-3 is allowed.
    const float support = d == 2 ? 0.1f : 0.08f;
    const double base = 2.0 * (d + 2);
    CHECK(usph::laminar_factor(USPH_KERNEL_CUBIC_SPLINE, d, 0.01f, support) ==
          doctest::Approx(base / continuum_share(kCubicFormula, d, 0.01)).epsilon(1e-3));
    CHECK(usph::laminar_factor(USPH_KERNEL_WENDLAND_C2, d, 0.01f, support) ==
          doctest::Approx(base / continuum_share(kWendlandFormula, d, 0.01)).epsilon(1e-3));
  }
}
