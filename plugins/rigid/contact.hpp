// The forces on the bodies' particles: the neighbor passes of rigid.cpp.
//
// A body's neighbors are of three kinds. Particles of the behavior (weight > 0) of the same set
// are the body itself: no force. Those of another set are another body; particles the behavior
// is not on that are fixed are walls (wall particles, a fixed set); and the others, when they
// carry a density, are a fluid.
//
// Contact (walls and other bodies), pressure-like: a body particle's contact density is the
// fluid's density sum over the solids alone — its own body, capped at the rest lattice's sum S
// (so a body made of a compressed fluid pushes nothing away), plus other bodies, wall particles
// and walls without particles (wall_volume) — and its contact pressure the Tait pressure of it,
// p = rho0 c² / 7 ((sum / S)^7 - 1), clamped at 0: zero at the rest lattice's distances, rising
// steeply as solids come closer. Pairs push with the symmetric form -V_i V_j (p_i + p_j) grad W / G
// (wall particles with the body's own pressure mirrored, walls without particles by their
// gradient), and an approaching pair is damped by a Monaghan viscosity of the contact's c (the
// fluid's artificial viscosity), so bodies come to rest on a floor and on each other.
//
// Fluid (two-way coupling): the fluid sees a body's particles as Akinci et al. 2012 boundary
// particles, pushing a fluid particle j with a_j = -2 rho0_j V_i (p_j / rho_j²) grad W_ji / G
// (the mirrored pressure; G the rest lattice's gradient sum) and holding it back by its laminar
// friction. The body particle takes the reaction, F_i = -m_j a_j: equal and opposite, with
// rho0_j = m_j / V_j (the fluid's mass is its rest density times its volume) —
// usph::fluid_boundary_reaction, which elastic and cloth use too (the fluid publishes its
// viscosity per particle for it). What the fluid does beyond that pair sum is not mirrored:
// beside walls without particles, its pressure extrapolated into them.
#pragma once

#include <usph/kernels.hpp>
#include <usph/sdk.hpp>

#include <algorithm>
#include <cmath>

namespace usph_rigid {
namespace {

constexpr const char* kFluidDensity = "density";
constexpr const char* kFluidPressure = "pressure";
constexpr const char* kFluidViscosity = "kinematic_viscosity";
constexpr const char* kContactPressure = "contact_pressure";
constexpr const char* kContactDamping = "contact_damping";

// The neighbors' values a pass reads, by slot k: with neighbor lists the fields themselves
// (k = j, the neighbor's index), with cell batches the cell's packed candidates (k a slot; j =
// index[k]). Padding slots lie beyond every radius, and a candidate across a periodic face comes
// at its image position.
struct Slots {
  usph::Vec3ReadView x;
  usph::PropertyView<float> weight;  // the behavior's weight
  const uint32_t* index;             // cells: the particle of each slot
  bool cells;
  const float* floats(const usph::Pass& pass, const char* name) const {
    return cells ? pass.candidates(name) : pass.read(name).data;
  }
  const int32_t* ints(const usph::Pass& pass, const char* name) const {
    return cells ? pass.candidates_int(name) : pass.read_int(name).data;
  }
};

inline Slots slots_of(const usph::Pass& pass) {
  if (pass.cell_count() == 0) return {pass.read_vec3(USPH_FIELD_POSITION), pass.weights(), nullptr, false};
  return {pass.candidates_vec3(USPH_FIELD_POSITION), {pass.candidate_weights(), 1}, pass.candidate_indices(), true};
}

// Calls body(i, neighbors) for each particle i of the batch the behavior is on, where
// neighbors(f) calls f(j, k) for every other particle j in reach (slot k of `slots`), nearer
// than h (r2 = |x_i - x_j|² < h², r2 > 0).
template <class Body>
void for_each_particle(const usph::Pass& pass, const Slots& slots, float h, Body&& body) {
  const auto weight = pass.weights();
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const float h2 = h * h;
  const auto near = [&](uint32_t i, uint32_t k) {
    const float dx = x.x[i] - slots.x.x[k], dy = x.y[i] - slots.x.y[k], dz = x.z[i] - slots.x.z[k];
    const float r2 = dx * dx + dy * dy + dz * dz;
    return r2 < h2 && r2 > 0.0f;
  };
  if (!slots.cells) {
    for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
      if (weight[i] == 0.0f) continue;
      body(i, [&](auto&& f) {
        for (const uint32_t j : pass.neighbors(i))
          if (near(i, j)) f(j, j);
      });
    }
    return;
  }
  for (uint32_t c = 0; c < pass.cell_count(); ++c) {
    const usph::Cell cell = pass.cell(c);
    for (uint32_t i = cell.begin; i < cell.end; ++i) {
      if (weight[i] == 0.0f) continue;
      body(i, [&](auto&& f) {
        for (uint32_t k = cell.candidate_begin; k < cell.candidate_end; ++k)
          if (near(i, k)) f(slots.index[k], k);
      });
    }
  }
}

// Tait, clamped at 0 (a body's surface does not pull), integer exponent 7 by multiplication.
inline float contact_tait(float ratio, float rho0, float c) {
  const float r2 = ratio * ratio;
  return std::max(0.0f, rho0 * c * c / 7.0f * (r2 * r2 * r2 * ratio - 1.0f));
}

// ---- pass "contact_pressure" (STATE) ---------------------------------------------------------

void contact_pressure(const usph::Pass& pass) {
  const auto weight = pass.weights();
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto m = pass.read(USPH_FIELD_MASS);
  const auto volume = pass.read(USPH_FIELD_VOLUME);
  const auto set = pass.read_int(USPH_FIELD_SET);
  const auto wall = pass.read(USPH_FIELD_WALL_VOLUME);
  const auto c = pass.scalar_property(USPH_PROP_SPEED_OF_SOUND);
  const auto p = pass.write(kContactPressure);
  const Slots slots = slots_of(pass);
  const float *volume_k = slots.floats(pass, USPH_FIELD_VOLUME);
  const int32_t *set_k = slots.ints(pass, USPH_FIELD_SET), *fixed_k = slots.ints(pass, USPH_FIELD_FIXED);
  const float h = pass.support_radius(), lattice_sum = usph::lattice_constants(pass).sums.density;
  usph::with_kernel(pass.kernel_type(), h, pass.dimension(), [&](const auto& W) {
    const float w0 = W.value(0.0f);
    for_each_particle(pass, slots, h, [&](uint32_t i, auto&& neighbors) {
      float own = volume[i] * w0, others = 0.0f;
      neighbors([&](uint32_t, uint32_t k) {
        const float share = volume_k[k] * W.value((x[i] - slots.x[k]).norm());
        if (slots.weight[k] > 0.0f) (set_k[k] == set[i] ? own : others) += share;
        else if (fixed_k[k] != 0) others += share;
      });
      const float ratio = (std::min(own, lattice_sum) + others + wall[i]) / lattice_sum;
      p[i] = contact_tait(ratio, m[i] / volume[i], c[i]);
    });
  });
}

// ---- pass "forces" (FORCE) -------------------------------------------------------------------

// The batch's own particles (by index i) and their neighbors (by slot k, Slots).
struct ForceInput {
  usph::Vec3ReadView x, v, wall_gradient;
  usph::ReadView<float> m, volume, contact;
  usph::ReadView<int32_t> set;
  usph::PropertyView<float> weight, c, alpha;
  Slots slots;
  usph::Vec3ReadView v_k;
  const float *m_k, *volume_k, *contact_k, *fluid_rho_k, *fluid_p_k, *fluid_nu_k;
  const int32_t *set_k, *fixed_k;
  float h, eta2, inv_gradient;  // eta2 = 0.01 h² keeps the viscous term finite; 1 / G
  usph::FluidReactionConstants fluid;
};

ForceInput force_input(const usph::Pass& pass) {
  const float h = pass.support_radius();
  const Slots slots = slots_of(pass);
  const bool cells = slots.cells;
  return {pass.read_vec3(USPH_FIELD_POSITION), pass.read_vec3(USPH_FIELD_VELOCITY),
          pass.read_vec3(USPH_FIELD_WALL_GRADIENT), pass.read(USPH_FIELD_MASS), pass.read(USPH_FIELD_VOLUME),
          pass.read(kContactPressure), pass.read_int(USPH_FIELD_SET), pass.weights(),
          pass.scalar_property(USPH_PROP_SPEED_OF_SOUND), pass.scalar_property(kContactDamping), slots,
          cells ? pass.candidates_vec3(USPH_FIELD_VELOCITY) : pass.read_vec3(USPH_FIELD_VELOCITY),
          slots.floats(pass, USPH_FIELD_MASS), slots.floats(pass, USPH_FIELD_VOLUME), slots.floats(pass, kContactPressure),
          slots.floats(pass, kFluidDensity), slots.floats(pass, kFluidPressure), slots.floats(pass, kFluidViscosity),
          slots.ints(pass, USPH_FIELD_SET), slots.ints(pass, USPH_FIELD_FIXED), h, 0.01f * h * h,
          1.0f / usph::lattice_constants(pass).sums.gradient, usph::fluid_reaction_constants(pass)};
}

// Monaghan's viscosity of an approaching pair, times V_i V_j: rho c h mu (mu < 0 approaching).
inline float approach_damping(float rho, float c, float alpha, float h, float mu) {
  return mu < 0.0f ? rho * alpha * c * h * mu : 0.0f;
}

// The force on body particle i from neighbor j in slot k (x_ij, grad W_ij), by the kind of j.
inline usph::Vec3 pair_force(const ForceInput& in, uint32_t i, uint32_t j, uint32_t k, usph::Vec3 xij,
                             float grad_factor) {
  const usph::Vec3 grad = grad_factor * xij;
  const float Vi = in.volume[i], Vj = in.volume_k[k];
  if (in.slots.weight[k] > 0.0f) {
    if (in.set_k[k] == in.set[i]) return {};  // the body itself
    // Another body: symmetric in i and j, so the pair conserves momentum.
    const float mu = (in.v[i] - in.v_k[k]).dot(xij) / (xij.squared_norm() + in.eta2);
    const float rho = 0.5f * (in.m[i] / Vi + in.m_k[k] / Vj), c = 0.5f * (in.c[i] + in.c[j]);
    const float alpha = 0.5f * (in.alpha[i] + in.alpha[j]);
    return (Vi * Vj * (approach_damping(rho, c, alpha, in.h, mu) - (in.contact[i] + in.contact_k[k]) * in.inv_gradient)) * grad;
  }
  if (in.fixed_k[k] != 0) {  // a wall particle: the body's own pressure mirrored
    const float mu = (in.v[i] - in.v_k[k]).dot(xij) / (xij.squared_norm() + in.eta2);
    const float rho = in.m[i] / Vi;
    return (Vi * Vj * (approach_damping(rho, in.c[i], in.alpha[i], in.h, mu) - 2.0f * in.contact[i] * in.inv_gradient)) * grad;
  }
  // A fluid (zero density: neither fluid nor solid, nothing to push with): the reaction to its
  // Akinci pressure and laminar friction on j, -m_j a_j.
  const usph::FluidNeighbor fluid{in.slots.x[k], in.v_k[k], in.m_k[k], Vj, in.fluid_rho_k[k], in.fluid_p_k[k], in.fluid_nu_k[k]};
  return usph::fluid_boundary_reaction(in.fluid, in.x[i], in.v[i], Vi, fluid, grad_factor);
}

// Walls without particles (wall_volume's gradient points into them): the mirrored contact
// pressure, -2 V_i p_i grad V / G, and approach damped as by wall particles at rest.
inline usph::Vec3 wall_force(const ForceInput& in, uint32_t i) {
  const usph::Vec3 g = in.wall_gradient[i];
  const float g2 = g.squared_norm();
  if (g2 == 0.0f) return {};
  usph::Vec3 f = (-2.0f * in.volume[i] * in.contact[i] * in.inv_gradient) * g;
  const float approach = in.v[i].dot(g);  // > 0: moving into the walls
  if (approach > 0.0f) f -= (2.0f * in.m[i] * in.alpha[i] * in.c[i] * approach / std::sqrt(g2)) * g;
  return f;
}

void forces(const usph::Pass& pass) {
  const ForceInput in = force_input(pass);
  const auto acceleration = pass.write_vec3(USPH_FIELD_ACCELERATION);
  usph::with_kernel(pass.kernel_type(), in.h, pass.dimension(), [&](const auto& W) {
    for_each_particle(pass, in.slots, in.h, [&](uint32_t i, auto&& neighbors) {
      usph::Vec3 f = wall_force(in, i);
      neighbors([&](uint32_t j, uint32_t k) {
        const usph::Vec3 xij = in.x[i] - in.slots.x[k];
        f += pair_force(in, i, j, k, xij, W.gradient_factor(xij.norm()));
      });
      acceleration.add(i, (in.weight[i] / in.m[i]) * f);
    });
  });
}

}  // namespace
}  // namespace usph_rigid
