#include "timeline.hpp"

#include <algorithm>

namespace usph::engine {

Curve::Curve(std::vector<double> x, std::vector<std::array<double, 3>> values, Interpolation interpolation)
    : x_(std::move(x)), values_(std::move(values)), interpolation_(interpolation) {}

Curve Curve::constant(std::array<double, 3> value) { return Curve({0.0}, {value}, Interpolation::step); }

std::array<double, 3> Curve::at(double x) const {
  if (values_.empty()) return {0, 0, 0};
  if (x <= x_.front()) return values_.front();
  if (x >= x_.back()) return values_.back();
  const std::size_t k = std::upper_bound(x_.begin(), x_.end(), x) - x_.begin();  // x_[k-1] <= x < x_[k]
  const std::array<double, 3>& a = values_[k - 1];
  const std::array<double, 3>& b = values_[k];
  double u = (x - x_[k - 1]) / (x_[k] - x_[k - 1]);
  switch (interpolation_) {
    case Interpolation::step: return a;
    case Interpolation::smooth: u = u * u * (3.0 - 2.0 * u); break;
    case Interpolation::linear: break;
  }
  return {a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1]), a[2] + u * (b[2] - a[2])};
}

bool Curve::is_zero() const {
  return std::all_of(values_.begin(), values_.end(), [](const std::array<double, 3>& v) { return v[0] == 0; });
}

}  // namespace usph::engine
