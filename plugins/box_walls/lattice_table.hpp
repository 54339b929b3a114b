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

// What the tables hold at a node, for m bounded axes (u_0 first): V, dV/du_0, and the moment
// M_kl = sum_b s^d dW/dx_k (x_b - x)_l = -sum_b F(|p|) p_k p_l (F = W'/r, p = x_b - x) along
// u_0 (M_00), between u_0 and u_1 (M_01, two or more bounded axes) and along a free axis (the
// free axes are alike, and their cross terms cancel).
struct DummySums {
  double value = 0, slope = 0, along = 0, cross = 0, free = 0;
};

// By direct summation. W: a kernel of support radius f (the support in spacings) in dimension
// D, so W.value(|p|) = s^d W(|p| s).
template <std::size_t D, class Kernel>
DummySums dummy_sum(const Kernel& W, float f, Side side, const double* u, unsigned m) {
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
  DummySums sums;
  const std::size_t n1 = D > 1 ? coordinate[1].size() : 1, n2 = D > 2 ? coordinate[2].size() : 1;
  for (std::size_t a = 0; a < coordinate[0].size(); ++a)
    for (std::size_t b = 0; b < n1; ++b)
      for (std::size_t c = 0; c < n2; ++c) {
        const std::size_t at[3] = {a, b, c};
        unsigned count = 0;
        double r2 = 0.0, p[3] = {0, 0, 0};
        for (unsigned k = 0; k < D; ++k) {
          p[k] = coordinate[k][at[k]];
          r2 += p[k] * p[k];
          count += beyond[k][at[k]];
        }
        if (side == kInside ? count == 0 : count < m) continue;  // not in the solid
        const float r = static_cast<float>(std::sqrt(r2));
        const double F = W.gradient_factor(r);
        sums.value += W.value(r);
        sums.slope -= F * p[0];  // dp_0/du_0 = -1
        sums.along -= F * p[0] * p[0];
        sums.cross -= F * p[0] * p[1];
        if (m < D) sums.free -= F * p[m] * p[m];
      }
  return sums;
}

// The sums on a grid over [lo, f]^m, read by multilinear interpolation.
template <std::size_t D>
class DummyTable {
 public:
  static constexpr int kFinest = 64;  // nodes per spacing of a face's table; halved per bounded axis more

  // At u: V, and per bounded axis dV/du_k and M_kk; M_kl of the bounded pairs (k < l, in
  // order (0,1), (0,2), (1,2)); M of the free axes.
  struct Lookup {
    float value, slope[3], along[3], cross[3], free;
  };

  DummyTable() = default;
  template <class Kernel>
  DummyTable(const Kernel& W, float f, Side side, unsigned m, double lo)
      : m_(m), lo_(lo), per_spacing_(kFinest >> (m - 1)) {
    n_ = static_cast<int>(std::ceil((f - lo) * per_spacing_)) + 1;  // nodes per axis
    std::size_t count = 1;
    for (unsigned k = 0; k < m; ++k) count *= static_cast<std::size_t>(n_);
    for (auto* t : {&value_, &slope_, &along_, &cross_, &free_}) t->resize(count);
    for (std::size_t at = 0; at < count; ++at) {
      double u[3] = {0, 0, 0};
      std::size_t rest = at;
      for (unsigned k = 0; k < m; ++k, rest /= n_) u[k] = lo + static_cast<double>(rest % n_) / per_spacing_;
      const DummySums sums = dummy_sum<D>(W, f, side, u, m);
      value_[at] = static_cast<float>(sums.value);
      slope_[at] = static_cast<float>(sums.slope);
      along_[at] = static_cast<float>(sums.along);
      cross_[at] = static_cast<float>(sums.cross);
      free_[at] = static_cast<float>(sums.free);
    }
  }

  // u in spacings, the m bounded axes. The sums are symmetric in the bounded axes, so a
  // quantity of axis k (or of the pair k, l) is the table's first-axis (first-pair) one with
  // u_k (u_k, u_l) moved to the front.
  Lookup at(const float* u) const {
    Lookup out{};
    out.value = interpolate(value_, u);
    out.free = m_ < D ? interpolate(free_, u) : 0.0f;
    for (unsigned k = 0; k < m_; ++k) {
      float permuted[3];
      front(u, k, k, permuted);
      out.slope[k] = interpolate(slope_, permuted);
      out.along[k] = interpolate(along_, permuted);
    }
    for (unsigned k = 0, pair = 0; k < m_; ++k)
      for (unsigned l = k + 1; l < m_; ++l, ++pair) {
        float permuted[3];
        front(u, k, l, permuted);
        out.cross[pair] = interpolate(cross_, permuted);
      }
    return out;
  }

 private:
  // u with u_k first and u_l second (l == k: only u_k moved), the others in order.
  void front(const float* u, unsigned k, unsigned l, float* out) const {
    unsigned n = 0;
    out[n++] = u[k];
    if (l != k) out[n++] = u[l];
    for (unsigned j = 0; j < m_; ++j)
      if (j != k && j != l) out[n++] = u[j];
  }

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
  std::vector<float> value_, slope_, along_, cross_, free_;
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
    const DummySums solid = dummy_sum<D>(W, f, side, nullptr, 0);
    solid_ = static_cast<float>(solid.value);
    solid_moment_ = static_cast<float>(solid.free);
  }

  float support() const { return f_; }
  Side side() const { return side_; }
  // V and M_kk with no face in reach: 0 in a tank, the whole lattice's deep in an obstacle.
  float unbounded() const { return solid_; }
  float unbounded_moment() const { return solid_moment_; }
  const DummyTable<D>& bounded(unsigned m) const { return table_[m - 1]; }

 private:
  float f_;
  Side side_;
  float solid_, solid_moment_;
  std::array<DummyTable<D>, D> table_;
};

// What the walls add to a particle: V, grad V (1/m), and the moment M (dimensionless), its
// diagonal (xx, yy, zz) and off-diagonal (xy, xz, yz).
struct WallSums {
  float volume = 0.0f, gradient[3] = {0, 0, 0}, moment[3] = {0, 0, 0}, cross[3] = {0, 0, 0};
};

// The sums at x for a box [lo, hi] (metres; inv_s = 1 / spacing).
template <std::size_t D>
WallSums box_wall_sums(const WallTables<D>& tables, const float* x, const float* lo, const float* hi, float inv_s) {
  const float f = tables.support();
  const bool tank = tables.side() == kInside;
  WallSums out;
  float u[D], du_dx[D];
  unsigned axis[D], m = 0;
  for (unsigned k = 0; k < D; ++k) {
    const float below = (x[k] - lo[k]) * inv_s, above = (hi[k] - x[k]) * inv_s;  // > 0 within the slab
    const bool lower = below < above;
    const float within = lower ? below : above;  // to the nearest face, > 0 inside the slab
    const float distance = tank ? within : -within;
    if (tank ? distance >= f : distance <= -f) continue;  // no face of this axis in reach
    if (!tank && distance >= f) return out;               // beyond an obstacle's reach
    u[m] = distance;
    du_dx[m] = (lower ? inv_s : -inv_s) * (tank ? 1.0f : -1.0f);
    axis[m++] = k;
  }
  if (m == 0) {
    out.volume = tables.unbounded();
    for (unsigned k = 0; k < D; ++k) out.moment[k] = tables.unbounded_moment();
    return out;
  }
  const auto sums = tables.bounded(m).at(u);
  out.volume = sums.value;
  for (unsigned k = 0; k < D; ++k) out.moment[k] = sums.free;  // the free axes'; bounded ones below
  for (unsigned k = 0; k < m; ++k) {
    out.gradient[axis[k]] = sums.slope[k] * du_dx[k];
    out.moment[axis[k]] = sums.along[k];
  }
  // Off-diagonal terms between bounded axes, signed by the faces' orientations (a pair's
  // physical displacement components are the table's times the signs of du/dx).
  for (unsigned k = 0, pair = 0; k < m; ++k)
    for (unsigned l = k + 1; l < m; ++l, ++pair) {
      const unsigned a = axis[k], b = axis[l];
      const float sign = (du_dx[k] > 0.0f) == (du_dx[l] > 0.0f) ? 1.0f : -1.0f;
      out.cross[a + b - 1] = sign * sums.cross[pair];  // (0,1) -> xy, (0,2) -> xz, (1,2) -> yz
    }
  return out;
}

}  // namespace usph_walls
