// The walls' volume map as the fluid's own rest lattice continued into the solid: the kernel sum
// over dummy particles (Adami, Hu & Adams 2012) that continue the particles' lattice beyond each
// face, rows at half a spacing, one and a half, ... behind it, so that a particle of the rest
// lattice next to a face, an edge or a corner sees its own discrete sum plus the walls' add up
// to the bulk's lattice sum exactly, and a uniform pressure is in balance there as in the bulk.
// The continuum integral of the kernel over the solid (Bender et al. 2019) is this sum's limit;
// at the usual support of two spacings the two differ by 3% of the rest density at a face.
//
// Along an axis whose face is within reach, the dummies sit on that face's rows; along the other
// axes, on the particle's own columns (a flat wall is the same wherever along it one stands).
// In units of the spacing s, with u_k the particle's distance from the face on axis k (> 0 on
// the fluid's side: inside a tank, outside an obstacle), the volume is
//   V(u) = sum over dummies p of s^d W(|p|),  p_k = -(u_k + 1/2 + j_k) on bounded axes, n_k on
//   the others (j, n integers), the dummies being those in the solid: j_k >= 0 on some bounded
//   axis for a tank (all beyond one face), on every bounded axis for an obstacle (its corner).
// V is symmetric in its bounded axes, so one table per count of them (a face, two: an edge or a
// 2D corner, three: a 3D corner) holds V and its derivative along the first axis, on nodes
// every 1/64, 1/32 or 1/16 spacing (finer where cheap; the rest lattice's distances 1/2, 3/2, ...
// are nodes, so it is exact there).
// Header only, internal to the plugin and its tests.
#pragma once

#include <usph/kernels.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

namespace usph_walls {

enum Side { kInside = 0, kOutside = 1 };  // the particles are inside the box (a tank), or outside it

// V(u) and dV/du_0 for `m` bounded axes of D by direct summation. W: a kernel of support
// radius f (the support in spacings) in dimension D, so W.value(|p|) = s^d W(|p| s).
template <std::size_t D, class Kernel>
double dummy_sum(const Kernel& W, float f, Side side, const double* u, unsigned m, double& derivative) {
  const int reach = static_cast<int>(std::ceil(f)) + 1;
  // The dummies' coordinates along each axis, and whether each lies beyond that axis's face.
  std::array<std::vector<double>, D> coordinate;
  std::array<std::vector<char>, D> beyond;
  for (unsigned k = 0; k < D; ++k)
    for (int j = -reach - (k < m ? static_cast<int>(std::ceil(std::abs(u[k]))) : 0);
         j <= reach + (k < m ? static_cast<int>(std::ceil(std::abs(u[k]))) : 0); ++j) {
      const double p = k < m ? -(u[k] + 0.5 + j) : j;
      if (std::abs(p) >= f) continue;
      coordinate[k].push_back(p);
      beyond[k].push_back(k < m && j >= 0);
    }
  double sum = 0.0;
  derivative = 0.0;
  const std::size_t n1 = D > 1 ? coordinate[1].size() : 1, n2 = D > 2 ? coordinate[2].size() : 1;
  for (std::size_t a = 0; a < coordinate[0].size(); ++a)
    for (std::size_t b = 0; b < n1; ++b)
      for (std::size_t c = 0; c < n2; ++c) {
        const std::size_t at[3] = {a, b, c};
        unsigned count = 0;
        double r2 = 0.0;
        for (unsigned k = 0; k < D; ++k) {
          const double p = coordinate[k][at[k]];
          r2 += p * p;
          count += beyond[k][at[k]];
        }
        if (side == kInside ? count == 0 : count < m) continue;  // not in the solid
        const float r = static_cast<float>(std::sqrt(r2));
        sum += W.value(r);
        derivative -= W.gradient_factor(r) * coordinate[0][a];  // dp_0/du_0 = -1
      }
  return sum;
}

// V and dV/du_0 on a grid over [lo, f]^m, read by multilinear interpolation.
template <std::size_t D>
class DummyTable {
 public:
  static constexpr int kFinest = 64;  // nodes per spacing of a face's table; halved per bounded axis more

  DummyTable() = default;
  template <class Kernel>
  DummyTable(const Kernel& W, float f, Side side, unsigned m, double lo)
      : m_(m), lo_(lo), per_spacing_(kFinest >> (m - 1)) {
    n_ = static_cast<int>(std::ceil((f - lo) * per_spacing_)) + 1;  // nodes per axis
    std::size_t count = 1;
    for (unsigned k = 0; k < m; ++k) count *= static_cast<std::size_t>(n_);
    value_.resize(count);
    slope_.resize(count);
    for (std::size_t at = 0; at < count; ++at) {
      double u[3] = {0, 0, 0}, derivative;
      std::size_t rest = at;
      for (unsigned k = 0; k < m; ++k, rest /= n_) u[k] = lo + static_cast<double>(rest % n_) / per_spacing_;
      value_[at] = static_cast<float>(dummy_sum<D>(W, f, side, u, m, derivative));
      slope_[at] = static_cast<float>(derivative);
    }
  }

  // V(u) and dV/du_k for the m bounded axes; u in spacings.
  float volume(const float* u, float* derivative) const {
    for (unsigned k = 0; k < m_; ++k) {
      float permuted[3];  // u_k first: dV/du_k is the first-axis slope there
      permuted[0] = u[k];
      for (unsigned j = 0, n = 1; j < m_; ++j)
        if (j != k) permuted[n++] = u[j];
      derivative[k] = interpolate(slope_, permuted);
    }
    return interpolate(value_, u);
  }

 private:
  float interpolate(const std::vector<float>& t, const float* u) const {
    int base[3];
    float frac[3];
    for (unsigned k = 0; k < m_; ++k) {
      const float x = std::clamp(static_cast<float>((u[k] - lo_) * per_spacing_), 0.0f, static_cast<float>(n_ - 1));
      base[k] = std::min(static_cast<int>(x), n_ - 2);
      frac[k] = x - static_cast<float>(base[k]);
    }
    float sum = 0.0f;
    for (unsigned corner = 0; corner < (1u << m_); ++corner) {
      std::size_t at = 0, stride = 1;
      float w = 1.0f;
      for (unsigned k = 0; k < m_; ++k, stride *= static_cast<std::size_t>(n_)) {
        const bool up = (corner >> k) & 1u;
        at += static_cast<std::size_t>(base[k] + up) * stride;
        w *= up ? frac[k] : 1.0f - frac[k];
      }
      sum += w * t[at];
    }
    return sum;
  }

  unsigned m_ = 0;
  double lo_ = 0.0;
  int per_spacing_ = 1;
  int n_ = 0;
  std::vector<float> value_, slope_;
};

// The tables of one scene setting: kernel, dimension, support in spacings f, side. A tank's
// particles stay on its side of the faces (the contact pass), so its tables start one spacing
// beyond them; an obstacle's reach a support radius into its slabs.
template <std::size_t D>
class WallTables {
 public:
  template <class Kernel>
  WallTables(const Kernel& W, float f, Side side) : f_(f), side_(side) {
    const double lo = side == kInside ? -1.0 : -std::ceil(f);  // whole spacings: rest distances are nodes
    for (unsigned m = 1; m <= D; ++m) table_[m - 1] = DummyTable<D>(W, f, side, m, lo);
    double unused;
    solid_ = static_cast<float>(dummy_sum<D>(W, f, side, nullptr, 0, unused));
  }

  float support() const { return f_; }
  Side side() const { return side_; }
  // V with no face in reach: 0 in a tank, the whole lattice sum deep in an obstacle.
  float unbounded() const { return solid_; }
  const DummyTable<D>& bounded(unsigned m) const { return table_[m - 1]; }

 private:
  float f_;
  Side side_;
  float solid_;
  std::array<DummyTable<D>, D> table_;
};

// V and grad V at x for a box [lo, hi] (metres; inv_s = 1 / spacing; gradient in 1/m).
template <std::size_t D>
float box_wall_volume(const WallTables<D>& tables, const float* x, const float* lo, const float* hi, float inv_s,
                      float* gradient) {
  const float f = tables.support();
  const bool tank = tables.side() == kInside;
  float u[D], du_dx[D];
  unsigned axis[D], m = 0;
  for (unsigned k = 0; k < 3; ++k) gradient[k] = 0.0f;
  for (unsigned k = 0; k < D; ++k) {
    const float below = (x[k] - lo[k]) * inv_s, above = (hi[k] - x[k]) * inv_s;  // > 0 within the slab
    const bool lower = below < above;
    const float within = lower ? below : above;  // to the nearest face, > 0 inside the slab
    const float distance = tank ? within : -within;
    if (tank ? distance >= f : distance <= -f) continue;  // no face of this axis in reach
    if (!tank && distance >= f) return 0.0f;              // beyond an obstacle's reach
    u[m] = distance;
    du_dx[m] = (lower ? inv_s : -inv_s) * (tank ? 1.0f : -1.0f);
    axis[m++] = k;
  }
  if (m == 0) return tables.unbounded();
  float derivative[D];
  const float v = tables.bounded(m).volume(u, derivative);
  for (unsigned k = 0; k < m; ++k) gradient[axis[k]] = derivative[k] * du_dx[k];
  return v;
}

}  // namespace usph_walls
