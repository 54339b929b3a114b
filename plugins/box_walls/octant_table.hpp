// The integral of a smoothing kernel over an octant of its support (a quadrant in 2D), and the
// plane integrals that are its derivatives: what the box walls need to know how much of a
// particle's support lies inside a solid, exactly, at faces, edges and corners alike.
//
// In units of the support radius (q = r / h), for e in [0, 1]^D:
//   O(e)      = integral of W over { y : y_k > e_k for every k }          (dimensionless)
//   P(e_k; ·) = integral of W over the plane y_k = e_k within the others  (1 / h)
// so dO/de_k = -P(e_k; the other e). Any e (negative, beyond 1) reduces to these by mirror
// symmetry: see octant(). WallTables adds faster tables for one and two bounds in reach, and
// box_wall_volume() turns a particle's position against a box into V and grad V.
// Header only, internal to the plugin and its tests.
#pragma once

#include <usph/kernels.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

namespace usph_walls {

// O and P on a grid of (N + 1)^D nodes over [0, 1]^D, built once per kernel and dimension by
// midpoint sums (M^D samples a cell) accumulated from the support's edge inward; read by
// multilinear interpolation.
template <std::size_t D>
class OctantTable {
 public:
  static constexpr int N = 64;  // interpolation error ~ (1/N)^2 of the curvature: < 1e-4
  static constexpr int M = 4;

  template <class Kernel>
  explicit OctantTable(const Kernel& unit_kernel)  // a kernel of support radius 1
      : octant_(build(unit_kernel, 0)), plane_(build(unit_kernel, 1)) {}

  // O(e) and P(e_k; e_j) for e in [0, 1]^D.
  float octant(const std::array<float, D>& e) const { return interpolate(octant_, e); }
  float plane(unsigned k, const std::array<float, D>& e) const {
    std::array<float, D> p;  // P's table is indexed (e_k, the others in order)
    p[0] = e[k];
    for (unsigned j = 0, n = 1; j < D; ++j)
      if (j != k) p[n++] = e[j];
    return interpolate(plane_, p);
  }

 private:
  static constexpr std::size_t nodes() { return power(N + 1, D); }
  static constexpr std::size_t power(std::size_t b, std::size_t e) { return e == 0 ? 1 : b * power(b, e - 1); }

  // Node (i_0, ..., i_{D-1}) at i_0 + (N+1) i_1 + ...
  static std::size_t node(const std::array<int, D>& i) {
    std::size_t at = 0;
    for (unsigned k = D; k-- > 0;) at = at * (N + 1) + static_cast<std::size_t>(i[k]);
    return at;
  }

  // Turns per-cell integrals (stored at their lower node; the upper nodes are 0) into sums over
  // every cell above a node along the axes from `first` on.
  static void suffix_sums(std::vector<double>& t, unsigned first) {
    for (unsigned axis = first; axis < D; ++axis) {
      const std::size_t stride = power(N + 1, axis);
      for (std::size_t at = 0; at < t.size(); ++at) {
        const int i = static_cast<int>((at / stride) % (N + 1));
        if (i != 0) continue;  // start of a line along `axis`
        for (int k = N - 1; k >= 0; --k) t[at + k * stride] += t[at + (k + 1) * stride];
      }
    }
  }

  // Per node: the integral of W over the cells above it along the axes from `first` on (M
  // midpoint samples a cell and axis), the axes before `first` held at the node's coordinate.
  // first = 0 gives O, first = 1 gives P (the plane through the node on axis 0).
  template <class Kernel>
  static std::vector<float> build(const Kernel& W, unsigned first) {
    std::vector<double> t(nodes(), 0.0);
    const double step = 1.0 / (N * M);
    const double sample_measure = std::pow(step, D - first);
    for (std::size_t at = 0; at < t.size(); ++at) {
      const std::array<int, D> cell = index_of(at);
      if (!inside_grid(cell, first)) continue;
      double held = 0.0;
      for (unsigned k = 0; k < first; ++k) held += std::pow(static_cast<double>(cell[k]) / N, 2);
      double sum = 0.0;
      for (std::size_t s = 0; s < power(M, D - first); ++s) {
        double r2 = held;
        std::size_t rest = s;
        for (unsigned k = first; k < D; ++k, rest /= M) {
          const double y = (cell[k] * M + static_cast<double>(rest % M) + 0.5) * step;
          r2 += y * y;
        }
        sum += W.value(static_cast<float>(std::sqrt(r2)));
      }
      t[at] = sum * sample_measure;
    }
    suffix_sums(t, first);
    return std::vector<float>(t.begin(), t.end());
  }

  static std::array<int, D> index_of(std::size_t at) {
    std::array<int, D> i;
    for (unsigned k = 0; k < D; ++k, at /= (N + 1)) i[k] = static_cast<int>(at % (N + 1));
    return i;
  }
  // Is the node the lower corner of a cell along the axes from `first` on?
  static bool inside_grid(const std::array<int, D>& i, unsigned first) {
    for (unsigned k = first; k < D; ++k)
      if (i[k] >= N) return false;
    return true;
  }

  static float interpolate(const std::vector<float>& t, const std::array<float, D>& e) {
    std::array<int, D> base;
    std::array<float, D> frac;
    for (unsigned k = 0; k < D; ++k) {
      const float u = std::min(std::max(e[k], 0.0f), 1.0f) * N;
      base[k] = std::min(static_cast<int>(u), N - 1);
      frac[k] = u - static_cast<float>(base[k]);
    }
    float sum = 0.0f;
    for (unsigned corner = 0; corner < (1u << D); ++corner) {
      std::array<int, D> i = base;
      float w = 1.0f;
      for (unsigned k = 0; k < D; ++k) {
        const bool up = (corner >> k) & 1u;
        i[k] += up;
        w *= up ? frac[k] : 1.0f - frac[k];
      }
      sum += w * t[node(i)];
    }
    return sum;
  }

  std::vector<float> octant_, plane_;
};

// O(e) and its derivatives dO/de_k for any e (in units of h), by mirror symmetry from the
// table: a bound e_k >= 1 leaves nothing of the support; e_k <= -1 constrains nothing, so the
// region is twice the one bounded at 0; -1 < e_k < 0 is the whole slab less the mirrored part.
template <std::size_t D>
float octant(const OctantTable<D>& table, std::array<float, D> e, std::array<float, D>& derivative) {
  derivative.fill(0.0f);
  for (unsigned k = 0; k < D; ++k)
    if (e[k] >= 1.0f) return 0.0f;
  for (unsigned k = 0; k < D; ++k) {
    if (e[k] >= 0.0f) continue;
    const float mirrored = -e[k];
    e[k] = 0.0f;
    std::array<float, D> half_derivative;
    const float half = octant(table, e, half_derivative);  // the bound at 0: half the slab
    if (mirrored >= 1.0f) {
      for (unsigned j = 0; j < D; ++j) derivative[j] = 2.0f * half_derivative[j];
      derivative[k] = 0.0f;
      return 2.0f * half;
    }
    e[k] = mirrored;
    std::array<float, D> part_derivative;
    const float part = octant(table, e, part_derivative);
    for (unsigned j = 0; j < D; ++j) derivative[j] = 2.0f * half_derivative[j] - part_derivative[j];
    derivative[k] = part_derivative[k];  // d/de_k of -O(-e_k, ...) = O_k(-e_k, ...)
    return 2.0f * half - part;
  }
  for (unsigned k = 0; k < D; ++k) derivative[k] = -table.plane(k, e);
  return table.octant(e);
}

// O(e) as the walls need it, fast where it is cheap: only the bounds within reach
// (-1 < e_k < 1) shape the region, so with one such bound (a face) O is a function of one
// variable, with two (an edge, in 3D) of two; those are sampled from octant() once, on finer
// grids over [-1, 1], and interpolated; corners take octant() itself.
template <std::size_t D>
class WallTables {
 public:
  static constexpr int N1 = 256, N2 = 128;  // intervals over [-1, 1]

  template <class Kernel>
  explicit WallTables(const Kernel& unit_kernel) : octant_(unit_kernel) {
    std::array<float, D> e, derivative;
    for (int i = 0; i <= N1; ++i) {
      e.fill(-1.0f);
      e[0] = node(i, N1);
      face_[i] = usph_walls::octant(octant_, e, derivative);
      face_slope_[i] = derivative[0];
    }
    if constexpr (D == 3)
      for (int j = 0; j <= N2; ++j)
        for (int i = 0; i <= N2; ++i) {
          e = {node(i, N2), node(j, N2), -1.0f};
          edge_[j * (N2 + 1) + i] = usph_walls::octant(octant_, e, derivative);
          edge_slope_[j * (N2 + 1) + i] = derivative[0];
        }
  }

  // O(e) and dO/de_k for any e in units of h.
  float octant(const std::array<float, D>& e, std::array<float, D>& derivative) const {
    derivative.fill(0.0f);
    unsigned reach[D], m = 0;
    for (unsigned k = 0; k < D; ++k) {
      if (e[k] >= 1.0f) return 0.0f;  // nothing of the support beyond this bound
      if (e[k] > -1.0f) reach[m++] = k;
    }
    if (m == 0) return 1.0f;
    if (m == 1) {
      const unsigned k = reach[0];
      derivative[k] = lerp1(face_slope_, e[k]);
      return lerp1(face_, e[k]);
    }
    if (D == 3 && m == 2) {
      const unsigned a = reach[0], b = reach[1];
      derivative[a] = lerp2(edge_slope_, e[a], e[b]);
      derivative[b] = lerp2(edge_slope_, e[b], e[a]);  // O is symmetric in its bounds
      return lerp2(edge_, e[a], e[b]);
    }
    return usph_walls::octant(octant_, e, derivative);
  }

 private:
  static float node(int i, int n) { return -1.0f + 2.0f * static_cast<float>(i) / static_cast<float>(n); }
  // Cell and fraction of u in [-1, 1] on a grid of n intervals.
  static int cell(float u, int n, float& fraction) {
    const float t = (std::min(std::max(u, -1.0f), 1.0f) + 1.0f) * 0.5f * static_cast<float>(n);
    const int c = std::min(static_cast<int>(t), n - 1);
    fraction = t - static_cast<float>(c);
    return c;
  }
  static float lerp1(const std::array<float, N1 + 1>& t, float u) {
    float f;
    const int c = cell(u, N1, f);
    return t[c] + f * (t[c + 1] - t[c]);
  }
  static float lerp2(const std::vector<float>& t, float u, float v) {
    float fu, fv;
    const int cu = cell(u, N2, fu), cv = cell(v, N2, fv);
    const float* row = t.data() + cv * (N2 + 1) + cu;
    const float low = row[0] + fu * (row[1] - row[0]);
    const float high = row[N2 + 1] + fu * (row[N2 + 2] - row[N2 + 1]);
    return low + fv * (high - low);
  }

  OctantTable<D> octant_;
  std::array<float, N1 + 1> face_{}, face_slope_{};
  std::vector<float> edge_ = std::vector<float>(D == 3 ? (N2 + 1) * (N2 + 1) : 0);
  std::vector<float> edge_slope_ = std::vector<float>(D == 3 ? (N2 + 1) * (N2 + 1) : 0);
};

enum Side { kInside = 0, kOutside = 1 };  // the particles are inside the box, or outside it

// V and grad V at x for a box [lo, hi]; x, lo and hi in metres, inv_h = 1 / h; gradient in 1/m.
template <std::size_t D>
float box_wall_volume(const WallTables<D>& tables, const float* x, const float* lo, const float* hi, Side side,
                      float inv_h, float* gradient) {
  // e_k: signed distance beyond the nearest face on axis k (> 0: outside the box's slab),
  // de_k/dx_k = -1 for the lower face, +1 for the upper.
  std::array<float, D> e, derivative;
  float de_dx[D];
  for (unsigned k = 0; k < D; ++k) {
    const bool lower = x[k] - lo[k] < hi[k] - x[k];
    e[k] = (lower ? lo[k] - x[k] : x[k] - hi[k]) * inv_h;
    de_dx[k] = lower ? -1.0f : 1.0f;
  }
  const float o = tables.octant(e, derivative);
  // Obstacle: the solid is the box, V = O. Tank: the solid is all but the box, V = 1 - O.
  const float sign = side == kOutside ? 1.0f : -1.0f;
  for (unsigned k = 0; k < 3; ++k) gradient[k] = k < D ? sign * derivative[k] * de_dx[k] * inv_h : 0.0f;
  return side == kOutside ? o : 1.0f - o;
}

}  // namespace usph_walls
