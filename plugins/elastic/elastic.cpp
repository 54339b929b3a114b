// elastic: corotated SPH elasticity on reference neighborhoods, with plasticity and fracture.
//
// Method: Becker, Ihmsen & Teschner 2009, "Corotated SPH for deformable solids" — each particle
// keeps its reference neighborhood (the neighbors' ids and rest vectors X_ij = X_j - X_i, taken
// when the behavior's weight on it rises) and measures its deformation against it, in the frame
// of its own rotation, so a body turned as a whole has no strain and feels no force. Chosen over
// Peer et al. 2018 (implicit, for very stiff solids: a linear solve per step) because usph steps
// explicitly: Becker's explicit force fits the engine's passes, time-step bounds and blending,
// and the elastic wave speed bounds its step as the speed of sound bounds the fluid's.
//
// Per particle i, with the corrected kernel gradient g~_ij = L_i^T grad W(X_i - X_j) and
// L_i = A_i^-1, A_i = sum_j V_j X_ij (x) grad W(X_i - X_j) (exact for affine motions):
//   F_i = sum_j V_j (x_j - x_i) (x) g~_ij           deformation gradient
//   R_i = rotation of F_i (polar factor; 2D exact, 3D Müller et al. 2016, warm-started)
//   e_i = sym(R_i^T F_i) - I - e^p_i                 corotated elastic strain
//   s_i = 2 mu e_i + lambda tr(e_i) I                Hooke (3D Lamé constants; 2D: plane strain)
//   P_i = R_i s_i                                    stress, turned back with the body
//   f_i = V_i sum_j V_j (P_i L_i^T + P_j L_j^T) grad W(X_i - X_j)
// f is minus the gradient of the energy sum_i V_i (mu |e_i|^2 + lambda/2 tr(e_i)^2) — the total
// Lagrangian form (as in Ganzenmüller 2015) of Becker's force — so it conserves momentum (the
// pair terms are equal and opposite: reference neighborhoods taken together are symmetric),
// angular momentum and, with no damping, energy.
//
// Plasticity (O'Brien, Bargteil & Hodgins 2002; Müller & Gross 2004): when the deviator of the
// elastic strain exceeds `elastic_limit` (its Frobenius norm), the excess flows into the plastic
// strain e^p (kept in the particle's rotated frame), so the body's rest shape changes for good.
// Fracture: a bond whose stretch |x_j - x_i| / |X_ij| - 1 exceeds `plastic_limit` (the strain at
// rupture; the mean of the two particles' values) is removed from both lists — both decide alike
// from the same numbers — and the correction L is recomputed from the bonds left. A particle left
// with too few bonds to span the space (none, a lone bond, bonds on a line) carries no stress.
// A set of one particle is never a solid: the behavior declares at least 2 particles per set
// (ABI 1.2), so such a scene is refused before the run.
//
// Weights: every force is the particle's weight times the elastic force, so a particle half
// elastic, half fluid is a blend; a particle whose weight falls to 0 drops its neighborhood, one
// whose weight rises takes a new one from its elastic neighbors, and those that were elastic
// already bond back to it in the same step (pass adopt: their lists are not its to write), so
// bonds stay mutual. Bonds must be: the force above is the energy's gradient only when j's list
// holds i whenever i's holds j. Wax that melts, runs down and refreezes bonds to the solid it
// touches; with one-way bonds each refrozen layer kept only the neighbors that froze before it
// (a one-sided neighborhood: an ill-conditioned L, too stiff for the step) and felt its
// neighbors' stress without their feeling its own — a force no energy gives, which a blended
// particle at the side of the candle fed until it flew off (1.3 m/s at 1 s, tens of m/s soon
// after, in a 1,280-particle candle). `damping` is Rayleigh
// (mass-proportional) damping, a = -damping v: every mode's amplitude decays as
// exp(-damping t / 2); it also slows rigid motion, as a drag (leave it 0 for free flight).
//
// Fluid coupling: the fluid treats elastic particles as Akinci et al. 2012 boundary particles
// (rest density times volume in its density, its own pressure mirrored, its laminar friction);
// the reaction — minus the force the fluid neighbor j feels from particle i, the SDK's
// usph::fluid_boundary_reaction, which cloth and rigid use too — pushes and drags the body, so it
// floats or sinks by its density. The fluid's share of j is taken as 1 - (elastic weight of j);
// `density`, `pressure` and `kinematic_viscosity` are the fluid's fields (declared here with the
// same type and unit, so an elastic scene without fluid has them at 0 and feels nothing).
//
// Accuracy: the corrected gradient is exact for linear motions only; at a free surface, where a
// bent beam's strain is largest, its one-sided neighborhood measures the strain a fraction of a
// spacing inward, so thin bodies are softer than the continuum by an error of first order in
// (spacing / thickness): the oscillating plate's period (tests/physics/test_elastic.cpp) is 4.2%
// long at 6 particles across, 3.1% at 8, 2.5% at 10 with a support of 1.5 spacings — and 12.9%
// at 5 across with 2 (a narrower support errs less: use support_factor 1.5 for thin bodies).
//
// Time step: the elastic (P-)wave speed c = sqrt((lambda + 2 mu) / rho0) bounds it, dt <= 0.2 h / c
// (h the support radius, as the fluid's acoustic bound), and damping by dt <= 1 / damping.
//
// Not for periodic scenes (rest vectors are not periodic images). Bodies that start within a
// support radius of each other are joined.
#include "corotation.hpp"

#include <usph/kernels.hpp>
#include <usph/sdk.hpp>

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>

namespace {
using namespace usph_elastic;

constexpr const char* kReference = "elastic_reference";
constexpr const char* kCorrection = "elastic_correction";
constexpr const char* kRotation = "elastic_rotation";
constexpr const char* kPlasticStrain = "plastic_strain";
constexpr const char* kStress = "elastic_stress";
constexpr const char* kBondedAt = "elastic_bonded_at";
constexpr const char* kDensity = "density";    // the fluid's
constexpr const char* kPressure = "pressure";  // the fluid's
constexpr const char* kViscosity = "kinematic_viscosity";  // the fluid's
// Bonds a particle keeps: 26 neighbors within h = 2 s on a 3D lattice, 12 in 2D; a denser
// neighborhood (a larger support, a compressed cloud) keeps its nearest 48 — the one case where
// two neighborhoods may disagree (one keeps the bond, the other not) and momentum is not exact.
// The engine moves every particle's whole list at each re-sort: capacity costs bandwidth.
constexpr uint32_t kCapacity = 48;
constexpr uint32_t kWords = 4;  // id, X_ij (x, y, z as float bits)

usph::Vec3 rest_vector(const uint32_t* entry) {
  return {std::bit_cast<float>(entry[1]), std::bit_cast<float>(entry[2]), std::bit_cast<float>(entry[3])};
}

// grad W(X_i - X_j) for the rest vector X_ij = X_j - X_i.
template <class Kernel>
usph::Vec3 rest_gradient(const Kernel& kernel, usph::Vec3 rest) {
  return (-kernel.gradient_factor(rest.norm())) * rest;
}

// Adds V (a (x) g) to a row-major matrix.
void add_outer(Mat3& sum, double volume, usph::Vec3 a, usph::Vec3 g) {
  const double av[3] = {volume * a.x, volume * a.y, volume * a.z}, gv[3] = {g.x, g.y, g.z};
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) sum[3 * r + c] += av[r] * gv[c];
}

// Lamé constants of (E, nu).
struct Lame {
  double lambda, mu;
};
Lame lame(double youngs_modulus, double poisson_ratio) {
  return {youngs_modulus * poisson_ratio / ((1 + poisson_ratio) * (1 - 2 * poisson_ratio)),
          youngs_modulus / (2 * (1 + poisson_ratio))};
}

// ---- pass "reference": the neighborhood, when the weight rises; dropped when it falls ---------

struct Candidate {
  float distance2;
  uint32_t id, index;
};

// L = A^-1 of the particle's bonds (zero when they do not span the space).
template <class Kernel>
void store_correction(const Kernel& kernel, const usph::ListWriteView& list, const usph::ReadView<float>& volume,
                      const usph::Pass& pass, uint32_t i, float* correction) {
  Mat3 a{};
  for (uint32_t k = 0; k < list.count(i); ++k) {
    const uint32_t* entry = list.entry(i, k);
    const uint32_t j = pass.index_of(entry[0]);
    const usph::Vec3 rest = rest_vector(entry);
    add_outer(a, j == USPH_NO_PARTICLE ? 0.0 : volume[j], rest, rest_gradient(kernel, rest));
  }
  Mat3 inverse;
  if (!invert_moment(a, pass.dimension(), inverse)) inverse = {};
  for (int c = 0; c < 9; ++c) correction[c] = static_cast<float>(inverse[c]);
}

void clear_state(uint32_t i, const usph::ListWriteView& list, const usph::RowsView<float>& correction,
                 const usph::RowsView<float>& rotation, const usph::RowsView<float>& plastic,
                 const usph::RowsView<float>& stress) {
  list.clear(i);
  std::fill_n(correction[i], 9, 0.0f);
  std::fill_n(stress[i], 9, 0.0f);
  std::fill_n(plastic[i], 6, 0.0f);
  const float identity[4] = {1, 0, 0, 0};
  std::copy_n(identity, 4, rotation[i]);
}

// The step tag of this step in elastic_bonded_at: 1 + the step (mod 2^31), never 0.
int32_t step_tag(const usph::Pass& pass) { return static_cast<int32_t>(pass.step() % 0x7fffffffu) + 1; }

void reference(const usph::Pass& pass) {
  const auto bonded_at = pass.write_int(kBondedAt);
  const int32_t now = step_tag(pass);
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto id = pass.read_int(USPH_FIELD_ID);
  const auto volume = pass.read(USPH_FIELD_VOLUME);
  const usph::ListWriteView list = pass.write_list(kReference);
  const auto correction = pass.write_floats(kCorrection);
  const auto rotation = pass.write_floats(kRotation);
  const auto plastic = pass.write_floats(kPlasticStrain);
  const auto stress = pass.write_floats(kStress);
  const float h = pass.support_radius();
  usph::with_kernel(pass.kernel_type(), h, pass.dimension(), [&](const auto& kernel) {
    std::array<Candidate, 512> near;
    for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
      if (!pass.rose(i) && !pass.fell(i)) continue;
      clear_state(i, list, correction, rotation, plastic, stress);
      bonded_at[i] = 0;
      if (pass.fell(i)) continue;
      uint32_t found = 0;
      for (const uint32_t j : pass.neighbors(i)) {
        const float d2 = (x[j] - x[i]).squared_norm();
        if (d2 < h * h && pass.weight(j) > 0.0f && found < near.size())
          near[found++] = {d2, static_cast<uint32_t>(id[j]), j};
      }
      // Its elastic neighbors bond back (pass adopt) unless it kept only the nearest: then those
      // it left out could not tell, and none does (its bonds to them stay one-way).
      bonded_at[i] = found > kCapacity ? -now : now;
      if (found > kCapacity) {  // keep the nearest (ties by id)
        std::partial_sort(near.begin(), near.begin() + kCapacity, near.begin() + found, [](Candidate a, Candidate b) {
          return a.distance2 < b.distance2 || (a.distance2 == b.distance2 && a.id < b.id);
        });
        found = kCapacity;
      }
      // Bonds in id order: the sums over them do not depend on how the particles are sorted.
      std::sort(near.begin(), near.begin() + found, [](Candidate a, Candidate b) { return a.id < b.id; });
      for (uint32_t k = 0; k < found; ++k) {
        const uint32_t j = near[k].index;
        const usph::Vec3 rest = x[j] - x[i];
        uint32_t* entry = list.append(i);
        entry[0] = near[k].id;
        entry[1] = std::bit_cast<uint32_t>(rest.x);
        entry[2] = std::bit_cast<uint32_t>(rest.y);
        entry[3] = std::bit_cast<uint32_t>(rest.z);
      }
      store_correction(kernel, list, volume, pass, i, correction[i]);
    }
  });
}

// ---- pass "adopt": bonds back to the particles that took this one into a new neighborhood ------

// Appends the bond to neighbor k (rest vector x_k - x_i, the exact negative of k's X_ki) and
// keeps the list in id order.
void append_bond_in_order(const usph::ListWriteView& list, uint32_t i, uint32_t id_k, usph::Vec3 rest) {
  uint32_t* entry = list.append(i);
  const uint32_t words[kWords] = {id_k, std::bit_cast<uint32_t>(rest.x), std::bit_cast<uint32_t>(rest.y),
                                  std::bit_cast<uint32_t>(rest.z)};
  std::copy_n(words, kWords, entry);
  for (uint32_t k = list.count(i) - 1; k > 0 && list.entry(i, k - 1)[0] > list.entry(i, k)[0]; --k)
    std::swap_ranges(list.entry(i, k - 1), list.entry(i, k), list.entry(i, k));
}

// Particle i (elastic, not new this step) bonds back to every neighbor k that took a complete
// new neighborhood this step (elastic_bonded_at = +now) within the support: k bonded i, since i
// was elastic then. neighbors(f) calls f(k index, position, id, bonded_at) for each candidate.
template <class Kernel, class Neighbors>
void adopt_particle(const usph::Pass& pass, const Kernel& kernel, const usph::ListWriteView& list,
                    const usph::RowsView<float>& correction, const usph::ReadView<float>& volume, uint32_t i,
                    usph::Vec3 xi, Neighbors&& neighbors) {
  const int32_t now = step_tag(pass);
  const float h2 = pass.support_radius() * pass.support_radius();
  bool added = false;
  neighbors([&](usph::Vec3 xk, int32_t id_k, int32_t bonded_at_k) {
    const usph::Vec3 rest = xk - xi;
    const float d2 = rest.squared_norm();
    if (bonded_at_k != now || !(d2 < h2) || !(d2 > 0.0f) || list.full(i)) return;
    append_bond_in_order(list, i, static_cast<uint32_t>(id_k), rest);
    added = true;
  });
  if (added) store_correction(kernel, list, volume, pass, i, correction[i]);
}

void adopt(const usph::Pass& pass) {
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto id = pass.read_int(USPH_FIELD_ID);
  const auto volume = pass.read(USPH_FIELD_VOLUME);
  const auto bonded_at = pass.read_int(kBondedAt);
  const usph::ListWriteView list = pass.write_list(kReference);
  const auto correction = pass.write_floats(kCorrection);
  const int32_t now = step_tag(pass);
  const auto takes_part = [&](uint32_t i) { return pass.weight(i) > 0.0f && std::abs(bonded_at[i]) != now; };
  usph::with_kernel(pass.kernel_type(), pass.support_radius(), pass.dimension(), [&](const auto& kernel) {
    if (pass.cell_count() > 0) {
      const auto cx = pass.candidates_vec3(USPH_FIELD_POSITION);
      const int32_t *cid = pass.candidates_int(USPH_FIELD_ID), *cbonded = pass.candidates_int(kBondedAt);
      for (uint32_t c = 0; c < pass.cell_count(); ++c) {
        const usph::Cell cell = pass.cell(c);
        // Most steps no particle is new: one look at the cell's candidates says so.
        if (std::none_of(cbonded + cell.candidate_begin, cbonded + cell.candidate_end, [&](int32_t b) { return b == now; }))
          continue;
        for (uint32_t i = cell.begin; i < cell.end; ++i)
          if (takes_part(i))
            adopt_particle(pass, kernel, list, correction, volume, i, x[i], [&](auto&& f) {
              for (uint32_t k = cell.candidate_begin; k < cell.candidate_end; ++k) f(cx[k], cid[k], cbonded[k]);
            });
      }
      return;
    }
    for (uint32_t i = pass.begin(); i < pass.end(); ++i)
      if (takes_part(i))
        adopt_particle(pass, kernel, list, correction, volume, i, x[i], [&](auto&& f) {
          for (const uint32_t k : pass.neighbors(i)) f(x[k], id[k], bonded_at[k]);
        });
  });
}

// ---- pass "mass" -------------------------------------------------------------------------------

void mass(const usph::Pass& pass) {
  const auto volume = pass.read(USPH_FIELD_VOLUME);
  const auto m = pass.write(USPH_FIELD_MASS);
  const auto rho0 = pass.scalar_property(USPH_PROP_REST_DENSITY);
  for (uint32_t i = pass.begin(); i < pass.end(); ++i)
    if (pass.weight(i) != 0.0f) m[i] = rho0[i] * volume[i];
}

// ---- pass "stress": fracture, deformation, rotation, plastic flow, stress ---------------------

struct StressInput {
  usph::Vec3ReadView x;
  usph::ReadView<float> volume;
  usph::PropertyView<float> youngs_modulus, poisson_ratio, elastic_limit, plastic_limit;
};

// Removes the bonds whose neighbor is gone (removed, or no longer elastic) or stretched past the
// rupture strain, and sums B = sum_j V_j (x_j - x_i) (x) grad W(X_i - X_j) over those it keeps
// (one pass over the bonds; F = B L). Returns whether any was removed.
template <class Kernel>
bool keep_bonds(const usph::Pass& pass, const StressInput& in, const Kernel& kernel, const usph::ListWriteView& list,
                uint32_t i, Mat3& b) {
  bool removed = false;
  for (uint32_t k = 0; k < list.count(i);) {
    uint32_t* entry = list.entry(i, k);
    const uint32_t j = pass.index_of(entry[0]);
    bool keep = j != USPH_NO_PARTICLE && pass.weight(j) > 0.0f;
    const usph::Vec3 rest = rest_vector(entry);
    if (keep) {  // |x_ij| / |X_ij| - 1 > limit, squared (no root)
      const float stretched = 1.0f + 0.5f * (in.plastic_limit[i] + in.plastic_limit[j]);
      const usph::Vec3 now = in.x[j] - in.x[i];
      keep = !(now.squared_norm() > stretched * stretched * rest.squared_norm());
      if (keep) {
        add_outer(b, in.volume[j], now, rest_gradient(kernel, rest));
        ++k;
        continue;
      }
    }
    const uint32_t last = list.count(i) - 1;  // the last entry takes its place
    std::copy_n(list.entry(i, last), kWords, entry);
    list.counts[i] = static_cast<int32_t>(last);
    removed = true;
  }
  return removed;
}

// F = B L; 2D: the xy block, 1 for zz.
Mat3 deformation_gradient(const Mat3& b, const float* correction, unsigned dimension) {
  Mat3 l;
  std::copy_n(correction, 9, l.begin());
  Mat3 f = multiply(b, l);
  if (dimension == 2) f[2] = f[5] = f[6] = f[7] = 0, f[8] = 1;
  return f;
}

// Symmetric strain as 6 values: xx, yy, zz, xy, xz, yz.
using Sym = std::array<double, 6>;

Sym symmetric_part_minus_identity(const Mat3& m) {
  return {m[0] - 1, m[4] - 1, m[8] - 1, 0.5 * (m[1] + m[3]), 0.5 * (m[2] + m[6]), 0.5 * (m[5] + m[7])};
}

double frobenius(const Sym& e) {
  return std::sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2] + 2 * (e[3] * e[3] + e[4] * e[4] + e[5] * e[5]));
}

// Returns to the yield surface: the part of the deviatoric elastic strain beyond the limit
// becomes plastic strain. 2D: the in-plane deviator.
void plastic_flow(Sym& elastic, float* plastic, double limit, unsigned dimension) {
  const double mean = (elastic[0] + elastic[1] + elastic[2]) / dimension;
  Sym deviator = elastic;
  for (unsigned a = 0; a < dimension; ++a) deviator[a] -= mean;
  const double norm = frobenius(deviator);
  if (!(norm > limit)) return;
  const double flow = 1.0 - limit / norm;
  for (int c = 0; c < 6; ++c) {
    plastic[c] = static_cast<float>(plastic[c] + flow * deviator[c]);
    elastic[c] -= flow * deviator[c];
  }
}

// Q = R s L^T, what the force pass multiplies by rest kernel gradients.
void store_stress(const Mat3& r, const Sym& e, Lame c, const float* correction, unsigned dimension, float* out) {
  const double trace = e[0] + e[1] + (dimension == 3 ? e[2] : 0.0);
  const Mat3 s{2 * c.mu * e[0] + c.lambda * trace, 2 * c.mu * e[3], 2 * c.mu * e[4],
               2 * c.mu * e[3], 2 * c.mu * e[1] + c.lambda * trace, 2 * c.mu * e[5],
               2 * c.mu * e[4], 2 * c.mu * e[5], dimension == 3 ? 2 * c.mu * e[2] + c.lambda * trace : 0.0};
  Mat3 l;
  std::copy_n(correction, 9, l.begin());
  const Mat3 q = multiply_transposed_right(multiply(r, s), l);
  for (int k = 0; k < 9; ++k) out[k] = static_cast<float>(q[k]);
}

void stress(const usph::Pass& pass) {
  const StressInput in{pass.read_vec3(USPH_FIELD_POSITION), pass.read(USPH_FIELD_VOLUME),
                       pass.scalar_property(USPH_PROP_YOUNGS_MODULUS), pass.scalar_property(USPH_PROP_POISSON_RATIO),
                       pass.scalar_property("elastic_limit"), pass.scalar_property("plastic_limit")};
  const usph::ListWriteView list = pass.write_list(kReference);
  const auto correction = pass.write_floats(kCorrection);
  const auto rotation = pass.write_floats(kRotation);
  const auto plastic = pass.write_floats(kPlasticStrain);
  const auto out = pass.write_floats(kStress);
  const unsigned dimension = pass.dimension();
  usph::with_kernel(pass.kernel_type(), pass.support_radius(), dimension, [&](const auto& kernel) {
    for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
      if (pass.weight(i) == 0.0f) continue;
      Mat3 b{};
      if (keep_bonds(pass, in, kernel, list, i, b)) store_correction(kernel, list, in.volume, pass, i, correction[i]);
      if (list.count(i) == 0 || correction[i][0] == 0.0f) {  // no bonds that span the space: no stress
        std::fill_n(out[i], 9, 0.0f);
        continue;
      }
      const Mat3 f = deformation_gradient(b, correction[i], dimension);
      const float* stored = rotation[i];
      const Quaternion q = rotation_of(f, dimension, normalized({stored[0], stored[1], stored[2], stored[3]}));
      const float turned[4] = {float(q.w), float(q.x), float(q.y), float(q.z)};
      std::copy_n(turned, 4, rotation[i]);
      const Mat3 r = rotation_matrix(q);
      Sym e = symmetric_part_minus_identity(multiply_transposed_left(r, f));
      if (dimension == 2) e[2] = e[4] = e[5] = 0;
      for (int c = 0; c < 6; ++c) e[c] -= plastic[i][c];
      plastic_flow(e, plastic[i], in.elastic_limit[i], dimension);
      store_stress(r, e, lame(in.youngs_modulus[i], in.poisson_ratio[i]), correction[i], dimension, out[i]);
    }
  });
}

// ---- pass "force": the elastic force from the particle's and its bonds' stresses --------------

void force(const usph::Pass& pass) {
  const usph::ListReadView list = pass.read_list(kReference);
  const auto q = pass.read_floats(kStress);
  const auto volume = pass.read(USPH_FIELD_VOLUME);
  const auto m = pass.read(USPH_FIELD_MASS);
  const auto acceleration = pass.write_vec3(USPH_FIELD_ACCELERATION);
  usph::with_kernel(pass.kernel_type(), pass.support_radius(), pass.dimension(), [&](const auto& kernel) {
    for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
      const float w = pass.weight(i);
      if (w == 0.0f || list.count(i) == 0) continue;
      const float* qi = q[i];
      float sum[3] = {0, 0, 0};
      for (uint32_t k = 0; k < list.count(i); ++k) {
        const uint32_t* entry = list.entry(i, k);
        const uint32_t j = pass.index_of(entry[0]);
        if (j == USPH_NO_PARTICLE) continue;
        const usph::Vec3 g = rest_gradient(kernel, rest_vector(entry)) * volume[j];
        const float* qj = q[j];
        for (int r = 0; r < 3; ++r)
          sum[r] += (qi[3 * r] + qj[3 * r]) * g.x + (qi[3 * r + 1] + qj[3 * r + 1]) * g.y + (qi[3 * r + 2] + qj[3 * r + 2]) * g.z;
      }
      const float scale = w * volume[i] / m[i];
      acceleration.add(i, {scale * sum[0], scale * sum[1], scale * sum[2]});
    }
  });
}

// ---- pass "damping" ----------------------------------------------------------------------------

void damping(const usph::Pass& pass) {
  const auto v = pass.read_vec3(USPH_FIELD_VELOCITY);
  const auto rate = pass.scalar_property(USPH_PROP_DAMPING);
  const auto acceleration = pass.write_vec3(USPH_FIELD_ACCELERATION);
  for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
    const float w = pass.weight(i);
    if (w != 0.0f && rate[i] != 0.0f) acceleration.add(i, (-w * rate[i]) * v[i]);
  }
}

// ---- pass "fluid_reaction": the reaction to the fluid's pressure and friction -------------------

// The fluid's share of neighbor j is 1 - (elastic weight of j): a particle half fluid pushes the
// fluid with half a boundary's push, the other half as a fluid particle.
void fluid_reaction(const usph::Pass& pass) {
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto v = pass.read_vec3(USPH_FIELD_VELOCITY);
  const auto m = pass.read(USPH_FIELD_MASS);
  const auto volume = pass.read(USPH_FIELD_VOLUME);
  const auto rho = pass.read(kDensity);
  const auto p = pass.read(kPressure);
  const auto nu = pass.read(kViscosity);
  const auto acceleration = pass.write_vec3(USPH_FIELD_ACCELERATION);
  const usph::FluidReactionConstants constants = usph::fluid_reaction_constants(pass);
  usph::with_kernel(pass.kernel_type(), pass.support_radius(), pass.dimension(), [&](const auto& W) {
    // Neighbors that hold no fluid (share 0, or no fluid density: elastic, padding) are
    // skipped before anything else is read of them.
    auto holds_fluid = [](float share, float density) { return share > 0.0f && density > 0.0f; };
    auto push = [&](uint32_t i, float share, const usph::FluidNeighbor& f) {
      const float grad = W.gradient_factor((f.x - x[i]).norm());
      return share * usph::fluid_boundary_reaction(constants, x[i], v[i], volume[i], f, grad);
    };
    auto finish = [&](uint32_t i, usph::Vec3 force) { acceleration.add(i, (pass.weight(i) / m[i]) * force); };
    if (pass.cell_count() > 0) {
      const auto cx = pass.candidates_vec3(USPH_FIELD_POSITION), cv = pass.candidates_vec3(USPH_FIELD_VELOCITY);
      const float *cm = pass.candidates(USPH_FIELD_MASS), *cvol = pass.candidates(USPH_FIELD_VOLUME);
      const float *crho = pass.candidates(kDensity), *cp = pass.candidates(kPressure), *cnu = pass.candidates(kViscosity);
      const float* cw = pass.candidate_weights();
      for (uint32_t c = 0; c < pass.cell_count(); ++c) {
        const usph::Cell cell = pass.cell(c);
        for (uint32_t i = cell.begin; i < cell.end; ++i) {
          if (pass.weight(i) == 0.0f) continue;
          usph::Vec3 force;
          for (uint32_t k = cell.candidate_begin; k < cell.candidate_end; ++k)
            if (holds_fluid(1.0f - cw[k], crho[k]))
              force += push(i, 1.0f - cw[k], {cx[k], cv[k], cm[k], cvol[k], crho[k], cp[k], cnu[k]});
          finish(i, force);
        }
      }
      return;
    }
    for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
      if (pass.weight(i) == 0.0f) continue;
      usph::Vec3 force;
      for (const uint32_t j : pass.neighbors(i))
        if (holds_fluid(1.0f - pass.weight(j), rho[j]))
          force += push(i, 1.0f - pass.weight(j), {x[j], v[j], m[j], volume[j], rho[j], p[j], nu[j]});
      finish(i, force);
    }
  });
}

// ---- time step ---------------------------------------------------------------------------------

// dt <= 0.2 h / c, c = sqrt((lambda + 2 mu) / rho0) the fastest elastic wave where the behavior
// is on; and dt <= 1 / damping.
double time_step(const usph::Pass& pass) {
  const auto e = pass.scalar_property(USPH_PROP_YOUNGS_MODULUS), nu = pass.scalar_property(USPH_PROP_POISSON_RATIO);
  const auto rho0 = pass.scalar_property(USPH_PROP_REST_DENSITY), rate = pass.scalar_property(USPH_PROP_DAMPING);
  const usph_pass_context& ctx = pass.context();
  const bool uniform = e.uniform() && nu.uniform() && rho0.uniform() && rate.uniform();
  double wave2 = 0, damping_rate = 0;
  for (uint32_t i = 0; i < (uniform ? 1 : ctx.particle_count); ++i) {
    if (!uniform && ctx.weight && ctx.weight[i * ctx.weight_stride] == 0.0f) continue;
    const Lame c = lame(e[i], nu[i]);
    wave2 = std::max(wave2, (c.lambda + 2 * c.mu) / rho0[i]);
    damping_rate = std::max(damping_rate, double(rate[i]));
  }
  double dt = wave2 > 0 ? 0.2 * pass.support_radius() / std::sqrt(wave2) : 0.0;
  if (damping_rate > 0) dt = dt > 0 ? std::min(dt, 1.0 / damping_rate) : 1.0 / damping_rate;
  return dt;
}

// ---- declaration -------------------------------------------------------------------------------

void declare_properties(usph::Behavior& b) {
  b.scalar(USPH_PROP_YOUNGS_MODULUS, 1e6).range(1, 1e12).unit("Pa").doc("Young's modulus E.");
  b.scalar(USPH_PROP_POISSON_RATIO, 0.3).range(0, 0.499).unit("1")
      .doc("Poisson's ratio nu, in [0, 0.5): 0.5 would be incompressible (an infinite Lamé lambda).");
  b.scalar("elastic_limit", 1000).range(0, 1000).unit("1")
      .doc("Yield strain: the Frobenius norm of the deviatoric elastic strain beyond which the excess becomes "
           "permanent (plastic) strain; the default 1000 never yields.");
  b.scalar("plastic_limit", 1000).range(0, 1000).unit("1")
      .doc("Rupture strain: a bond stretched by more than this (|x_ij| / |X_ij| - 1) breaks for good (fracture); "
           "the default 1000 never breaks.");
  b.scalar(USPH_PROP_DAMPING, 0).range(0, 1e4).unit("1/s")
      .doc("Rayleigh (mass-proportional) damping rate: a = -damping v, so vibrations decay as exp(-damping t / 2); "
           "it slows rigid motion too.");
  b.scalar(USPH_PROP_REST_DENSITY, 1000).range(1, 1e5).unit("kg/m^3").doc("Density of the solid at rest.");
}

void declare_fields(usph::Behavior& b) {
  b.list_field(kReference, kWords, kCapacity, "1",
               "Reference neighborhood (bonds): per neighbor its id and the rest vector X_j - X_i (m, as float bits).");
  b.floats_field(kCorrection, 9, 0.0, "1",
                 "Kernel-gradient correction L = A^-1 of the bonds, row-major; 0 when they do not span the space.");
  b.floats_field(kRotation, 4, 0.0, "1", "Rotation of the deformation gradient, a unit quaternion (w, x, y, z).");
  b.floats_field(kPlasticStrain, 6, 0.0, "1", "Plastic strain in the particle's rotated frame (xx, yy, zz, xy, xz, yz).");
  b.floats_field(kStress, 9, 0.0, "Pa", "Corotated stress R s times the correction's transpose (R s L^T), row-major.");
  b.field(kBondedAt, USPH_FIELD_INT, 0.0, "1",
          "1 + the step (mod 2^31) at which the particle took its neighborhood, negative when it kept only its nearest "
          "(its neighbors then do not bond back); 0 without one.");
  usph::declare_fluid_fields(b);  // density, pressure, kinematic_viscosity: read at fluid neighbors
}

usph::Behavior declare() {
  usph::Behavior b("elastic", "1.1.0",
                   "Corotated SPH elasticity on reference neighborhoods (Becker et al. 2009), with plasticity and fracture.");
  declare_properties(b);
  declare_fields(b);
  b.pass("reference", USPH_PASS_NEIGHBOR, USPH_STAGE_STATE)
      .on_weight_rise()
      .on_weight_fall()
      .reads_neighbors(USPH_FIELD_POSITION)
      .reads_neighbors(USPH_FIELD_ID)
      .reads_neighbors(USPH_FIELD_VOLUME)
      .writes(kReference)
      .writes(kCorrection)
      .writes(kRotation)
      .writes(kPlasticStrain)
      .writes(kStress)
      .writes(kBondedAt)
      .doc("On a rise: bonds to the elastic neighbors within the support and their correction; on a fall: drops them.")
      .run<reference>();
  b.pass("adopt", USPH_PASS_NEIGHBOR, USPH_STAGE_STATE)
      .reads_neighbors(USPH_FIELD_POSITION)
      .reads_neighbors(USPH_FIELD_ID)
      .reads_neighbors(USPH_FIELD_VOLUME)
      .reads_neighbors(kBondedAt)
      .writes(kReference)
      .writes(kCorrection)
      .cell_batches()
      .doc("Bonds back to the neighbors whose weight rose this step (they bonded this particle): bonds stay mutual.")
      .run<adopt>();
  b.pass("mass", USPH_PASS_PARTICLE, USPH_STAGE_STATE)
      .reads(USPH_FIELD_VOLUME)
      .writes(USPH_FIELD_MASS)
      .doc("mass = rest_density * volume.")
      .run<mass>();
  b.pass("stress", USPH_PASS_PARTICLE, USPH_STAGE_STATE)
      .reads_neighbors(USPH_FIELD_POSITION)
      .reads_neighbors(USPH_FIELD_VOLUME)
      .writes(kReference)
      .writes(kCorrection)
      .writes(kRotation)
      .writes(kPlasticStrain)
      .writes(kStress)
      .doc("Breaks bonds past the rupture strain; deformation gradient, rotation, plastic flow and corotated stress.")
      .run<stress>();
  b.pass("force", USPH_PASS_PARTICLE, USPH_STAGE_FORCE)
      .antisymmetric()
      .weight_linear()
      .reads(kReference)
      .reads_neighbors(kStress)
      .reads_neighbors(USPH_FIELD_VOLUME)
      .reads(USPH_FIELD_MASS)
      .accumulates(USPH_FIELD_ACCELERATION)
      .doc("Elastic force V_i sum_j V_j (Q_i + Q_j) grad W(X_i - X_j) over the bonds, Q the stored stress.")
      .run<force>();
  b.pass("damping", USPH_PASS_PARTICLE, USPH_STAGE_FORCE)
      .weight_linear()
      .reads(USPH_FIELD_VELOCITY)
      .accumulates(USPH_FIELD_ACCELERATION)
      .doc("Rayleigh damping a = -damping v.")
      .run<damping>();
  b.pass("fluid_reaction", USPH_PASS_NEIGHBOR, USPH_STAGE_FORCE)
      .weight_linear()
      .reads_neighbors(USPH_FIELD_POSITION)
      .reads_neighbors(USPH_FIELD_VELOCITY)
      .reads_neighbors(USPH_FIELD_MASS)
      .reads_neighbors(USPH_FIELD_VOLUME)
      .reads_neighbors(kDensity)
      .reads_neighbors(kPressure)
      .reads_neighbors(kViscosity)
      .accumulates(USPH_FIELD_ACCELERATION)
      .cell_batches()
      .doc("Reaction to the pressure and laminar friction of fluid neighbors on the solid (Akinci et al. 2012, "
           "usph::fluid_boundary_reaction): the body floats or sinks, and is dragged along.")
      .run<fluid_reaction>();
  b.time_step_bound<time_step>();
  b.min_set_particles(2);
  return b;
}

}  // namespace

USPH_PLUGIN("elastic", "1.1.0", "Corotated SPH elastic solids with plasticity and fracture.", declare)
