// Continuum surface force (CSF) on particles: the loops surface_tension and interface_tension
// share. Brackbill, Kothe & Zemach (1992) turn a tension sigma on an interface into the volume
// force f = sigma kappa grad c, c a colour that is 1 in the fluid and 0 beyond, so that the
// pressure jumps by sigma kappa across the interface (Young–Laplace); Morris (2000) brought it
// to SPH. Three choices make it hold on particles, each measured (tests/physics/test_surface_tension.cpp):
//   - The colour and its gradient use a kernel of twice the scene's support (kReach): with the
//     scene's own support the normals of a surface sampled by a lattice are too rough, and
//     drops break up.
//   - The curvature is the divergence of the unit normal n = grad c / |grad c| corrected by the
//     moment matrix of the neighbors present (Bonet & Lok 1999):
//       B = sum_j omega_j V_j (x_j - x_i) (x) grad W_ij,  div n_i = sum_j omega_j V_j (n_j - n_i) . (B^-1 grad W_ij),
//     exact for a linear normal field however the band near the interface cuts the support off
//     (a plain SPH divergence misses the absent neighbors, and a trace renormalization, Adami, Hu
//     & Adams 2010, still weighs the band's directions unevenly); omega_j ramps from 0 to 1 as
//     |grad c_j| H rises from 0.1 to 0.3, so only neighbors with a defined normal count.
//   - That divergence is the curvature of the colour's level set through the particle, 1 / r at a
//     depth d inside a drop of radius R; the pressure jump needs the interface's, 1 / R. It is
//     extrapolated along the normal to the colour's 1/2 level: kappa = kappa_level / (1 + d
//     kappa_level), d = (c - 1/2) / |grad c| (Newton's step to that level). Without it a free
//     drop's pressure is sigma / (R - H/2): 13% high at R = 17 spacings.
// Header only, internal to the two plugins.
#pragma once

#include <usph/kernels.hpp>
#include <usph/sdk.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numbers>

namespace usph_csf {
namespace {

using usph::Vec3;

// The colour and curvature kernels' support, in units of the scene's support radius h.
constexpr float kReach = 2.0f;

// Calls per_particle(i, visit) for every particle i of the batch the behavior is on; visit(fn)
// calls fn(j, x_i - x_j) for every neighbor j. Neighbor lists or cell batches (then x_j is the
// candidate's packed position, the minimum image on periodic axes, and i itself is skipped);
// far candidates and padding come too, and kernels weigh them 0.
template <class PerParticle>
void for_each_particle(const usph::Pass& pass, PerParticle&& per_particle) {
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto weight = pass.weights();
  if (pass.cell_count() == 0) {
    for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
      if (weight[i] == 0.0f) continue;
      const Vec3 xi = x[i];
      per_particle(i, [&](auto&& fn) {
        for (const uint32_t j : pass.neighbors(i)) fn(j, xi - x[j]);
      });
    }
    return;
  }
  const auto cx = pass.candidates_vec3(USPH_FIELD_POSITION);
  const uint32_t* index = pass.candidate_indices();
  for (uint32_t c = 0; c < pass.cell_count(); ++c) {
    const usph::Cell cell = pass.cell(c);
    for (uint32_t i = cell.begin; i < cell.end; ++i) {
      if (weight[i] == 0.0f) continue;
      const Vec3 xi = x[i];
      per_particle(i, [&](auto&& fn) {
        for (uint32_t k = cell.candidate_begin; k < cell.candidate_end; ++k)
          if (index[k] != i) fn(index[k], xi - Vec3(cx.x[k], cx.y[k], cx.z[k]));
      });
    }
  }
}

// The colour of particle i and its gradient, with the kernel of support H = kReach h, over the
// rest lattice's kernel sum S (so the colour is 1 in a fluid at rest), summed over the neighbors
// `counts(i, j)` admits. sign +1: they are the fluid's own particles (a free surface): c = sum_j
// V_j W_ij / S, i itself included, and grad c = sum_j V_j grad W_ij / S points into the fluid.
// sign -1: they are the other fluids' particles, c = 1 - sum_j V_j W_ij / S, and grad c =
// -sum_j V_j grad W_ij / S, the difference form sum_j V_j (c_j - c_i) grad W_ij with c = 1 in i's
// fluid, points into i's fluid.
template <class Counts>
void colour_gradient(const usph::Pass& pass, const char* out_field, const char* colour_field, float sign, Counts&& counts) {
  const auto volume = pass.read(USPH_FIELD_VOLUME);
  const auto out = pass.write_vec3(out_field);
  const auto colour = pass.write(colour_field);
  const float H = kReach * pass.support_radius();
  const float scale = 1.0f / usph::lattice_sums(pass.kernel_type(), pass.dimension(), pass.particle_spacing(), H).density;
  usph::with_kernel(pass.kernel_type(), H, pass.dimension(), [&](const auto& W) {
    for_each_particle(pass, [&](uint32_t i, auto&& visit) {
      Vec3 g;
      float c = sign > 0.0f ? volume[i] * W.value(0.0f) : 0.0f;
      visit([&](uint32_t j, Vec3 xij) {
        if (!counts(i, j)) return;
        const float r = xij.norm();
        g += (volume[j] * W.gradient_factor(r)) * xij;
        c += volume[j] * W.value(r);
      });
      out.set(i, (sign * scale) * g);
      colour[i] = sign > 0.0f ? scale * c : 1.0f - scale * c;
    });
  });
}

// Weight of a neighbor's normal in the curvature: 0 below |grad c| H = 0.1 (no defined normal:
// inside the fluid), 1 above 0.3 (the interface's band, where |grad c| H is about 1).
inline float normal_weight(float gradient_norm, float H) {
  return std::clamp((gradient_norm * H - 0.1f) * 5.0f, 0.0f, 1.0f);
}

// Solves B y = r for symmetric B (xx, yy, zz, xy, xz, yz) in `dimension` dimensions; false when
// B is close to singular (neighbors with a normal along one line only).
inline bool solve_symmetric(const float b[6], unsigned dimension, Vec3 r, Vec3& y) {
  if (dimension == 2) {
    const float det = b[0] * b[1] - b[3] * b[3];
    const float mean = 0.5f * (b[0] + b[1]);
    if (!(det > 0.05f * mean * mean)) return false;
    y = Vec3((b[1] * r.x - b[3] * r.y) / det, (b[0] * r.y - b[3] * r.x) / det, 0.0f);
    return true;
  }
  const float c00 = b[1] * b[2] - b[5] * b[5], c01 = b[4] * b[5] - b[3] * b[2], c02 = b[3] * b[5] - b[1] * b[4];
  const float det = b[0] * c00 + b[3] * c01 + b[4] * c02;
  const float mean = (b[0] + b[1] + b[2]) / 3.0f;
  if (!(det > 0.05f * mean * mean * mean)) return false;
  const float c11 = b[0] * b[2] - b[4] * b[4], c12 = b[3] * b[4] - b[0] * b[5], c22 = b[0] * b[1] - b[3] * b[3];
  y = Vec3((c00 * r.x + c01 * r.y + c02 * r.z) / det, (c01 * r.x + c11 * r.y + c12 * r.z) / det,
           (c02 * r.x + c12 * r.y + c22 * r.z) / det);
  return true;
}

// What the curvature's neighbor sum gathers: B = -sum omega V F x_ij x_ij^T (grad W = F x_ij,
// F < 0) and D = sum omega V F (n_j - n_i) x_ij^T, row by row; grad n_r = B^-1 D_r.
struct NormalMoments {
  float b[6] = {0, 0, 0, 0, 0, 0};
  Vec3 d[3];
  void add(float f, Vec3 xij, Vec3 dn) {
    b[0] -= f * xij.x * xij.x, b[1] -= f * xij.y * xij.y, b[2] -= f * xij.z * xij.z;
    b[3] -= f * xij.x * xij.y, b[4] -= f * xij.x * xij.z, b[5] -= f * xij.y * xij.z;
    d[0] += (f * dn.x) * xij, d[1] += (f * dn.y) * xij, d[2] += (f * dn.z) * xij;
  }
  // div n = sum_r (B^-1 D_r)_r; where B is near singular, the trace renormalization d / tr B.
  float divergence(unsigned dimension) const {
    float sum = 0.0f;
    for (unsigned r = 0; r < dimension; ++r) {
      Vec3 y;
      if (!solve_symmetric(b, dimension, d[r], y)) {
        const float trace = dimension == 3 ? b[0] + b[1] + b[2] : b[0] + b[1];
        if (!(trace > 0.0f)) return 0.0f;
        y = (float(dimension) / trace) * d[r];
      }
      sum += r == 0 ? y.x : r == 1 ? y.y : y.z;
    }
    return sum;
  }
};

// Adds w_i * factor * sigma_i * kappa_i * grad c_i * V_i / m_i (1 / rho_i = V_i / m_i) to the
// acceleration of every particle of the batch with a defined normal. kappa_i: the curvature of
// the level set through i from the normals of the neighbors `same(i, j)` admits (i's fluid),
// extrapolated to the colour's 1/2 level. factor: 1 when both sides of the interface have
// particles, 2 at a free surface (see surface_tension.cpp).
template <class Same>
void csf_force(const usph::Pass& pass, const char* normal_field, const char* colour_field,
               const usph::PropertyView<float>& sigma, float factor, Same&& same) {
  const auto colour = pass.read(colour_field);
  const auto volume = pass.read(USPH_FIELD_VOLUME);
  const auto mass = pass.read(USPH_FIELD_MASS);
  const auto g = pass.read_vec3(normal_field);
  const auto weight = pass.weights();
  const auto a = pass.write_vec3(USPH_FIELD_ACCELERATION);
  const float H = kReach * pass.support_radius();
  const unsigned d = pass.dimension();
  const float kappa_limit = 1.0f / H;  // a drop of radius H (4 spacings): about the smallest the kernel resolves
  usph::with_kernel(pass.kernel_type(), H, d, [&](const auto& W) {
    for_each_particle(pass, [&](uint32_t i, auto&& visit) {
      const Vec3 gi = g[i];
      const float gi_norm = gi.norm();
      if (normal_weight(gi_norm, H) == 0.0f || mass[i] <= 0.0f || sigma[i] == 0.0f) return;
      const Vec3 ni = (1.0f / gi_norm) * gi;
      NormalMoments moments;
      visit([&](uint32_t j, Vec3 xij) {
        if (!same(i, j)) return;
        const Vec3 gj = g[j];
        const float gj_norm = gj.norm();
        const float f = normal_weight(gj_norm, H) * volume[j] * W.gradient_factor(xij.norm());
        if (f != 0.0f) moments.add(f, xij, (1.0f / gj_norm) * gj - ni);
      });
      const float level = std::clamp(-moments.divergence(d), -kappa_limit, kappa_limit);
      const float depth = std::clamp((colour[i] - 0.5f) / gi_norm, 0.0f, H);
      const float kappa = level / std::max(0.5f, 1.0f + depth * level);  // at the 1/2 level
      a.add(i, (weight[i] * factor * sigma[i] * kappa * volume[i] / mass[i]) * gi);
    });
  });
}


// ---- the capillary time step ------------------------------------------------------------------

// Brackbill, Kothe & Zemach (1992), eq. 61: an explicit step must resolve the fastest capillary
// wave the particles carry (wavelength about twice the spacing), dt <= sqrt(rho_avg dx^3 /
// (2 pi sigma)), rho_avg the mean density of the interface's two sides; beyond it the tension
// pumps energy into particle-scale ripples faster than anything else damps them. Smallest over
// the particles the behavior is on (the tension may vary per particle); a particle's density is
// its mass over its volume — the fluid's rest density, which its mass rule sets (ABI 1.3: the
// bound reads these standard fields; declare them with time_step_reads) — and `average` maps it
// to the rho_avg of its interface. Particles of no volume (control particles, tracers) carry no
// interface. <= 0: no tension, no bound.
template <class Average>
double capillary_step(const usph::Pass& pass, usph::PropertyView<float> sigma, Average&& average) {
  const usph_pass_context& ctx = pass.context();
  const auto mass = pass.read(USPH_FIELD_MASS);
  const auto volume = pass.read(USPH_FIELD_VOLUME);
  const double dx3 = double(pass.particle_spacing()) * pass.particle_spacing() * pass.particle_spacing();
  double smallest = 0.0;  // the smallest rho_avg / sigma
  for (uint32_t i = 0; i < ctx.particle_count; ++i) {
    if ((ctx.weight && ctx.weight[i * ctx.weight_stride] <= 0.0f) || sigma[i] <= 0.0f || !(volume[i] > 0.0f)) continue;
    const double ratio = average(double(mass[i]) / volume[i]) / sigma[i];
    smallest = smallest > 0.0 ? std::min(smallest, ratio) : ratio;
  }
  return smallest > 0.0 ? std::sqrt(smallest * dx3 / (2.0 * std::numbers::pi)) : 0.0;
}

}  // namespace
}  // namespace usph_csf
