// dfsph: divergence-free SPH (Bender & Koschier 2015, "Divergence-free smoothed particle
// hydrodynamics", SCA; 2017, "Divergence-free SPH for incompressible and viscous fluids", TVCG).
//
// Why DFSPH rather than IISPH (Ihmsen et al. 2014): both solve the pressure Poisson equation
// with a Jacobi-like iteration of two neighbor passes per round, but DFSPH's diagonal (the factor
// alpha_i) depends on positions only, so it is computed once per step in the density pass
// instead of in an extra neighbor pass per step, and its second solver makes the velocity field
// divergence-free, which is what lets the step grow to the CFL limit (5-10x WCSPH's) without
// the density oscillations a density-only solver shows at large steps.
//
// A step, on the engine's stages (no velocity is integrated outside them):
//   STATE   mass = rest_density * volume; density by summation (the fluid's number-density form:
//           m_i sum_j W over this fluid's particles, rho0_i V_j W over the rest — walls,
//           solids, particles of other behaviors, Akinci et al. 2012 — and rho0_i wall_volume
//           from volume maps such as box_walls, all over the rest lattice's kernel sum S, so the
//           rest lattice has the rest density) and the factor beta_i = S G / D_i (below);
//           then the divergence solve on v^n: rounds until the mean compressive density rate
//           dt (Drho/Dt)+ / rho0 is below divergence_tolerance.
//   FORCE   laminar viscosity (the fluid's Morris term, with the fluid's lattice factor).
//   UPDATE  after the engine's v* = v + dt a: the density solve, rounds until the mean predicted
//           compression (rho_i + dt Drho/Dt - rho0)+ / rho0 is below tolerance; then the engine
//           moves the particles with the corrected velocity.
// Each solve round is two cell-batch passes: "error" computes each particle's density rate from
// the solver's velocities and the stiffness k_i (= kappa_i / rho_i, p_i = k_i rho_i^2);
// "correct" applies v_i -= (dt / G) B_i [sum_j m_j (k_i + k_j) grad W_ij + 2 rho0_i k_i grad V_i]
// (solids and walls push with the particle's own stiffness mirrored, as the fluid's pressure
// does; G the lattice's gradient sum; B_i the box walls' pressure extrapolation along them,
// below). k_i = e_i beta_i / dt (divergence) or / dt^2 (density),
// where D_i = b_i . B_i a_i + m_i^2 sum_j grad W_ij . B_j grad W_ij, a_i = sum_j m_j grad W_ij + 2 rho0_i g_i,
// b_i = m_i sum_j grad W_ij + rho0_i g_i, g_i the solids' and walls' sum V grad W: the exact
// change of rho_i that k_i alone makes (Bender & Koschier's alpha_i for these sums).
//
// Blending: the solver iterates on its own velocity dfsph_velocity (v* of a particle fully
// under DFSPH) and sets velocity = v_start + w (v* - v_start): a particle at weight w gets w
// times DFSPH's velocity correction, i.e. w times its pressure acceleration, beside what other
// behaviors add. Walls of box_walls enter through wall_volume and wall_gradient (the static
// walls' velocity is 0) and their moment: the pressure is extrapolated into them along the
// walls (Extrapolation), as the fluid's is, but not across them: across, it multiplies the
// walls' push by up to 2.2 at a face, and the Jacobi rounds diverge even with it in the factor.
// Warm start (property warm_start, off by default): the density solve's first round applies a
// share of the last step's summed stiffness (dfsph_total_stiffness) and measures nothing; the rounds
// after it measure and push the rest (Bender & Koschier 2017; SPlisHSPlasH starts from half).
// These rounds only push (Bender & Koschier's, SPlisHSPlasH's), so what the start over-pushes
// stays: from the full last pressure a column blows up, from 0.75 it expands, and from 0.4 it
// rests 4% short of its pressure slope (1.8% without). Relaxed Jacobi rounds that move the
// pressure both ways (IISPH's 0.5) hold a column from the full last pressure with a third fewer
// rounds (2D dam break), but leave its time-averaged pressure 6% short of rho0 g per metre.
#include "dfsph_cells.hpp"

#include <usph/kernels.hpp>
#include <usph/sdk.hpp>

#include <algorithm>
#include <cmath>

namespace {

constexpr const char* kDensity = "density";
constexpr const char* kPressure = "pressure";
constexpr const char* kFactor = "dfsph_factor";
constexpr const char* kStiffness = "dfsph_stiffness";
constexpr const char* kTotalStiffness = "dfsph_total_stiffness";  // the density solve's sum of rounds
constexpr const char* kWarmStart = "warm_start";
constexpr const char* kSolverVelocity = "dfsph_velocity";
constexpr const char* kStart = "dfsph_start";
constexpr const char* kExtrapolation = "dfsph_extrapolation";             // B: xx, yy, zz
constexpr const char* kExtrapolationCross = "dfsph_extrapolation_cross";  // B: xy, xz, yz
// Particles whose summation density is below this share of the rest density have a deficient
// neighborhood (the free surface): the divergence solve leaves their expansion and compression
// to the density solve, as Bender & Koschier skip particles with too few neighbors.
constexpr float kFullNeighborhood = 0.95f;

// 1 / the rest lattice's kernel sum S and gradient sum G (usph::lattice_sums).
struct Lattice {
  float inv_density, inv_gradient, density_times_gradient;
};
Lattice lattice_of(const usph::Pass& pass) {
  const usph::LatticeSums sums = usph::lattice_constants(pass).sums;
  return {1.0f / sums.density, 1.0f / sums.gradient, sums.density * sums.gradient};
}

// The candidate slots of a particle's cell (cell batches), which the vector sums of
// dfsph_cells.hpp take; empty with neighbor lists.
struct Slots {
  uint32_t first = 0, last = 0;
  bool cells = false;
};

// Calls f(i, slots, visit) for each particle i of the batch the behavior is on. With cell
// batches the pass sums over slots with the vector paths; with neighbor lists visit(body)
// calls body(j) for each of i's neighbors, a particle index (i not among them).
template <class F>
void for_each_own(const usph::Pass& pass, F&& f) {
  if (pass.cell_count() > 0) {
    const auto none = [](auto&&) {};
    for (uint32_t c = 0; c < pass.cell_count(); ++c) {
      const usph::Cell cell = pass.cell(c);
      const Slots slots{cell.candidate_begin, cell.candidate_end, true};
      for (uint32_t i = cell.begin; i < cell.end; ++i)
        if (pass.weight(i) != 0.0f) f(i, slots, none);
    }
    return;
  }
  for (uint32_t i = pass.begin(); i < pass.end(); ++i)
    if (pass.weight(i) != 0.0f)
      f(i, Slots{}, [&](auto&& body) {
        for (const uint32_t j : pass.neighbors(i)) body(j);
      });
}

usph_dfsph::KernelSpec kernel_spec(const usph::Pass& pass) {
  return {pass.kernel_type(), pass.support_radius(), pass.dimension()};
}

// The neighbors' values of fields read from neighbors, by what for_each_own's visit hands out.
struct Columns {
  const usph::Pass& pass;
  bool cells = pass.cell_count() > 0;
  usph::Vec3ReadView vec3(const char* name) const {
    return cells ? pass.candidates_vec3(name) : pass.read_vec3(name);
  }
  const float* scalar(const char* name) const { return cells ? pass.candidates(name) : pass.read(name).data; }
  usph::PropertyView<float> weight() const {
    return cells ? usph::PropertyView<float>{pass.candidate_weights(), 1} : pass.weights();
  }
  // The particle index of j (for blended properties).
  uint32_t index(uint32_t j) const { return cells ? pass.candidate_indices()[j] : j; }
  // The columns every sum reads, for the vector paths.
  usph_dfsph::Candidates candidates() const {
    const usph::Vec3ReadView x = vec3(USPH_FIELD_POSITION);
    return {x.x, x.y, x.z, weight().data, scalar(USPH_FIELD_VOLUME)};
  }
};

// ---- the walls' pressure extrapolation ---------------------------------------------------------

// Walls of box_walls take the particle's pressure extrapolated along its own gradient,
// p_b = p_i + grad p_i . (x_b - x_i), grad p_i = -rho_i a_i, as the fluid's do (plugins/fluid):
// their term then adds c M a_i (c = rho0_i / (G rho_i), M the walls' moment), so the pressure
// acceleration is a_i = B b_i, B = (I - c M)^-1, b_i the acceleration with the walls at p_i.
// Without it a particle beside a side wall feels only the fluid's share of the vertical
// pressure gradient: no pressure field then balances gravity there, and the solve leaves a
// circulation, down along both side walls and up in the middle, that never comes to rest.
// Here only along the walls: M is projected on the plane normal to grad V (P M P); across
// them the extrapolation would stiffen the walls' push 2.2-fold and the rounds diverge. c M is
// capped at 0.9 (Gershgorin), as the fluid's, for a particle pressed into a corner. B is
// linear, so it applies to every round's correction alike; the solver's factor holds it
// (density(), with the neighbors' B), or the rounds would overshoot.
struct Extrapolation {
  float b[3][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  usph::Vec3 operator*(usph::Vec3 v) const {
    return {b[0][0] * v.x + b[0][1] * v.y + b[0][2] * v.z, b[1][0] * v.x + b[1][1] * v.y + b[1][2] * v.z,
            b[2][0] * v.x + b[2][1] * v.y + b[2][2] * v.z};
  }
};

Extrapolation extrapolation(float c, usph::Vec3 diagonal, usph::Vec3 off, usph::Vec3 normal, unsigned dimension) {
  Extrapolation e;
  if (diagonal.x == 0.0f && diagonal.y == 0.0f && diagonal.z == 0.0f) return e;  // no walls in reach
  const float full[3][3] = {{diagonal.x, off.x, off.y}, {off.x, diagonal.y, off.z}, {off.y, off.z, diagonal.z}};
  // Along the walls only: m = P M P, P = I - n n^T (n the walls' normal, along grad V).
  const float length = normal.norm();
  const float n[3] = {length > 0.0f ? normal.x / length : 0.0f, length > 0.0f ? normal.y / length : 0.0f,
                      length > 0.0f ? normal.z / length : 0.0f};
  float projector[3][3], pm[3][3], m[3][3];
  for (unsigned k = 0; k < 3; ++k)
    for (unsigned l = 0; l < 3; ++l) projector[k][l] = (k == l ? 1.0f : 0.0f) - n[k] * n[l];
  for (unsigned k = 0; k < 3; ++k)
    for (unsigned l = 0; l < 3; ++l)
      pm[k][l] = projector[k][0] * full[0][l] + projector[k][1] * full[1][l] + projector[k][2] * full[2][l];
  for (unsigned k = 0; k < 3; ++k)
    for (unsigned l = 0; l < 3; ++l)
      m[k][l] = pm[k][0] * projector[0][l] + pm[k][1] * projector[1][l] + pm[k][2] * projector[2][l];
  float bound = 0.0f;
  for (unsigned k = 0; k < dimension; ++k)
    bound = std::max(bound, c * (std::abs(m[k][0]) + std::abs(m[k][1]) + (dimension == 3 ? std::abs(m[k][2]) : 0.0f)));
  const float scale = bound > 0.9f ? 0.9f * c / bound : c;
  float a[3][3];
  for (unsigned k = 0; k < 3; ++k)
    for (unsigned l = 0; l < 3; ++l)
      a[k][l] = (k == l ? 1.0f : 0.0f) - (k < dimension && l < dimension ? scale * m[k][l] : 0.0f);
  // The inverse by cofactors (a is symmetric).
  const float c00 = a[1][1] * a[2][2] - a[1][2] * a[2][1], c01 = a[1][2] * a[2][0] - a[1][0] * a[2][2],
              c02 = a[1][0] * a[2][1] - a[1][1] * a[2][0];
  const float inv_det = 1.0f / (a[0][0] * c00 + a[0][1] * c01 + a[0][2] * c02);
  e.b[0][0] = c00 * inv_det, e.b[0][1] = (a[0][2] * a[2][1] - a[0][1] * a[2][2]) * inv_det;
  e.b[0][2] = (a[0][1] * a[1][2] - a[0][2] * a[1][1]) * inv_det;
  e.b[1][0] = c01 * inv_det, e.b[1][1] = (a[0][0] * a[2][2] - a[0][2] * a[2][0]) * inv_det;
  e.b[1][2] = (a[0][2] * a[1][0] - a[0][0] * a[1][2]) * inv_det;
  e.b[2][0] = c02 * inv_det, e.b[2][1] = (a[0][1] * a[2][0] - a[0][0] * a[2][1]) * inv_det;
  e.b[2][2] = (a[0][0] * a[1][1] - a[0][1] * a[1][0]) * inv_det;
  return e;
}

// B of each particle, from the fields the extrapolation pass writes.
struct Extrapolations {
  usph::Vec3ReadView diagonal, cross;
  explicit Extrapolations(const usph::Vec3ReadView& d, const usph::Vec3ReadView& c) : diagonal(d), cross(c) {}
  usph::Vec3 times(uint32_t i, usph::Vec3 v) const {
    const usph::Vec3 d = diagonal[i], c = cross[i];
    return {d.x * v.x + c.x * v.y + c.y * v.z, c.x * v.x + d.y * v.y + c.z * v.z, c.y * v.x + c.z * v.y + d.z * v.z};
  }
};

// B = (I - M / G)^-1 of every particle (c = rho0_i / (G rho_i) at the rest density: the solve
// keeps rho within its tolerance of it), before the density pass, which needs the neighbors'.
void extrapolation_pass(const usph::Pass& pass) {
  const auto moment = pass.read_vec3(USPH_FIELD_WALL_MOMENT), cross = pass.read_vec3(USPH_FIELD_WALL_MOMENT_CROSS);
  const auto normal = pass.read_vec3(USPH_FIELD_WALL_GRADIENT);
  const auto diagonal_out = pass.write_vec3(kExtrapolation), cross_out = pass.write_vec3(kExtrapolationCross);
  const float c = lattice_of(pass).inv_gradient;
  for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
    if (pass.weight(i) == 0.0f) continue;
    const Extrapolation e = extrapolation(c, moment[i], cross[i], normal[i], pass.dimension());
    diagonal_out.set(i, usph::Vec3(e.b[0][0], e.b[1][1], e.b[2][2]));
    cross_out.set(i, usph::Vec3(e.b[0][1], e.b[0][2], e.b[1][2]));
  }
}

// ---- STATE: mass, density and the solver's factor ------------------------------------------

void mass(const usph::Pass& pass) {
  const auto volume = pass.read(USPH_FIELD_VOLUME);
  const auto m = pass.write(USPH_FIELD_MASS);
  const auto rho0 = pass.scalar_property(USPH_PROP_REST_DENSITY);
  for (uint32_t i = pass.begin(); i < pass.end(); ++i)
    if (pass.weight(i) != 0.0f) m[i] = rho0[i] * volume[i];
}

void density(const usph::Pass& pass) {
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto m = pass.read(USPH_FIELD_MASS);
  const auto wall = pass.read(USPH_FIELD_WALL_VOLUME);
  const auto wall_gradient = pass.read_vec3(USPH_FIELD_WALL_GRADIENT);
  const auto rho = pass.write(kDensity);
  const auto factor = pass.write(kFactor);
  const auto rho0 = pass.scalar_property(USPH_PROP_REST_DENSITY);
  const Columns columns{pass};
  const Extrapolations own(pass.read_vec3(kExtrapolation), pass.read_vec3(kExtrapolationCross));
  const Extrapolations neighbor(columns.vec3(kExtrapolation), columns.vec3(kExtrapolationCross));
  const auto cx = columns.vec3(USPH_FIELD_POSITION);
  const float* cm = columns.scalar(USPH_FIELD_MASS);
  const float* cvolume = columns.scalar(USPH_FIELD_VOLUME);
  const auto cweight = columns.weight();
  usph_dfsph::Candidates candidates = columns.candidates();
  candidates.mass = cm;
  candidates.bxx = neighbor.diagonal.x, candidates.byy = neighbor.diagonal.y, candidates.bzz = neighbor.diagonal.z;
  candidates.bxy = neighbor.cross.x, candidates.bxz = neighbor.cross.y, candidates.byz = neighbor.cross.z;
  const usph_dfsph::KernelSpec spec = kernel_spec(pass);
  const Lattice lattice = lattice_of(pass);
  const float h2 = pass.support_radius() * pass.support_radius();
  usph::with_kernel(pass.kernel_type(), pass.support_radius(), pass.dimension(), [&](const auto& W) {
    for_each_own(pass, [&](uint32_t i, const Slots& slots, const auto& visit) {
      const usph::Vec3 xi = x[i];
      float fluid = W.value(0.0f), solid = 0.0f;  // lists omit i
      usph::Vec3 mass_gradient, gradient, solid_gradient = wall_gradient[i];
      float squares = 0.0f;  // sum_j grad W . B_j grad W over this fluid
      if (slots.cells) {
        usph_dfsph::DensitySums sums;
        const float at[3] = {xi.x, xi.y, xi.z};
        usph_dfsph::cell_paths().density(candidates, spec, slots.first, slots.last, at, sums);
        const auto vec = [](const float* v) { return usph::Vec3(v[0], v[1], v[2]); };
        fluid = sums.fluid, solid = sums.solid;
        mass_gradient = vec(sums.mass_gradient), gradient = vec(sums.gradient);
        solid_gradient = solid_gradient + vec(sums.solid_gradient);
        squares = sums.squares;
      }
      visit([&](uint32_t k) {
        const usph::Vec3 d = xi - cx[k];
        const float r2 = d.squared_norm();
        if (r2 >= h2) return;
        const float r = std::sqrt(r2);
        const float w = W.value(r);
        const usph::Vec3 g = d * W.gradient_factor(r);
        if (cweight[k] > 0.0f) {
          fluid += w;
          mass_gradient = mass_gradient + g * cm[k];
          gradient = gradient + g;
          squares += g.dot(neighbor.times(k, g));
        } else {
          solid += cvolume[k] * w;
          solid_gradient = solid_gradient + g * cvolume[k];
        }
      });
      const float mi = m[i], r0 = rho0[i];
      const float rho_i = (mi * fluid + r0 * (solid + wall[i])) * lattice.inv_density;
      rho[i] = rho_i;
      const usph::Vec3 a = mass_gradient + solid_gradient * (2.0f * r0);
      const usph::Vec3 b = gradient * mi + solid_gradient * r0;
      const float diagonal = b.dot(own.times(i, a)) + mi * mi * squares;
      factor[i] = diagonal > 0.0f ? lattice.density_times_gradient / diagonal : 0.0f;
    });
  });
}

// ---- the solves: "error" and "correct" passes ------------------------------------------------

enum class Solve { divergence, density };

// The density rate of each particle from the solver's velocities (round 1: the velocities as
// the solve found them), its stiffness, and the round's error over the tolerance.
template <Solve kSolve>
void error(const usph::Pass& pass) {
  double* reduction = pass.iteration_reduction();
  if (!reduction) throw usph::PassError("dfsph's error passes run only in its iterations");
  const bool first_round = pass.round() == 1;
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto velocity = pass.read_vec3(USPH_FIELD_VELOCITY);
  const auto solver_velocity = pass.read_vec3(kSolverVelocity);
  const auto m = pass.read(USPH_FIELD_MASS);
  const auto rho = pass.read(kDensity);
  const auto factor = pass.read(kFactor);
  const auto wall_gradient = pass.read_vec3(USPH_FIELD_WALL_GRADIENT);
  const auto stiffness = pass.write(kStiffness);
  const auto p = kSolve == Solve::density ? pass.write(kPressure) : usph::WriteView<float>{};
  const auto total = kSolve == Solve::density ? pass.write(kTotalStiffness) : usph::WriteView<float>{};
  const auto warm = kSolve == Solve::density ? pass.scalar_property(kWarmStart) : usph::PropertyView<float>{};
  const auto rho0 = pass.scalar_property(USPH_PROP_REST_DENSITY);
  const auto tolerance =
      pass.scalar_property(kSolve == Solve::density ? "tolerance" : "divergence_tolerance");
  const Columns columns{pass};
  const auto cx = columns.vec3(USPH_FIELD_POSITION);
  const auto cv = columns.vec3(USPH_FIELD_VELOCITY);
  const auto cs = columns.vec3(kSolverVelocity);
  const float* cvolume = columns.scalar(USPH_FIELD_VOLUME);
  const auto cweight = columns.weight();
  const auto round_velocity = first_round ? cv : cs;  // of fluid neighbors
  usph_dfsph::Candidates candidates = columns.candidates();
  candidates.vx = cv.x, candidates.vy = cv.y, candidates.vz = cv.z;
  candidates.sx = round_velocity.x, candidates.sy = round_velocity.y, candidates.sz = round_velocity.z;
  const usph_dfsph::KernelSpec spec = kernel_spec(pass);
  const Lattice lattice = lattice_of(pass);
  const float h2 = pass.support_radius() * pass.support_radius();
  const float dt = pass.dt();
  usph::with_kernel(pass.kernel_type(), pass.support_radius(), pass.dimension(), [&](const auto& W) {
    for_each_own(pass, [&](uint32_t i, const Slots& slots, const auto& visit) {
      const usph::Vec3 xi = x[i], vi = first_round ? velocity[i] : solver_velocity[i];
      const float r0 = rho0[i];
      float fluid = 0.0f, solid = 0.0f;  // sum_j (v_i - v_j) . grad W_ij, and V_j-weighted
      if (slots.cells) {
        const float at[3] = {xi.x, xi.y, xi.z}, u[3] = {vi.x, vi.y, vi.z};
        usph_dfsph::cell_paths().rate(candidates, spec, slots.first, slots.last, at, u, fluid, solid);
      }
      visit([&](uint32_t k) {
        const usph::Vec3 d = xi - cx[k];
        const float r2 = d.squared_norm();
        if (r2 >= h2) return;
        const usph::Vec3 g = d * W.gradient_factor(std::sqrt(r2));
        if (cweight[k] > 0.0f) fluid += (vi - round_velocity[k]).dot(g);
        else solid += cvolume[k] * (vi - cv[k]).dot(g);
      });
      const float rate = (m[i] * fluid + r0 * (solid + vi.dot(wall_gradient[i]))) * lattice.inv_density;
      float excess, k;  // the error (kg/m^3 over the step) and the stiffness
      if constexpr (kSolve == Solve::density) {
        excess = std::max(rho[i] + dt * rate - r0, 0.0f);
        k = excess * factor[i] / (dt * dt);
        if (first_round && warm[i] > 0.0f) {  // the warm start alone; round 2 measures what it left
          k = warm[i] * total[i];
          reduction[2] += 1.0;
        }
        total[i] = (first_round ? 0.0f : total[i]) + k;
        p[i] = (first_round ? 0.0f : p[i]) + k * rho[i] * rho[i];  // the rounds' sum: the step's pressure
      } else {
        const float compression = rho[i] >= kFullNeighborhood * r0 ? std::max(rate, 0.0f) : 0.0f;
        excess = dt * compression;
        k = compression * factor[i] / dt;
      }
      stiffness[i] = k;
      const double w = pass.weight(i);
      reduction[0] += w * excess / (double(r0) * tolerance[i]);
      reduction[1] += w;
    });
  });
}

// v*_i += dt a_i, a_i = -(1/G) [sum_j m_j (k_i + k_j) grad W_ij + 2 rho0_i k_i (sum_b V_b grad W_ib + grad V_i)];
// velocity = v_start + w (v* - v_start).
void correct(const usph::Pass& pass) {
  const bool first_round = pass.round() == 1;
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto stiffness = pass.read(kStiffness);
  const auto wall_gradient = pass.read_vec3(USPH_FIELD_WALL_GRADIENT);
  const auto velocity = pass.write_vec3(USPH_FIELD_VELOCITY);
  const auto solver_velocity = pass.write_vec3(kSolverVelocity);
  const auto start = pass.write_vec3(kStart);
  const auto rho0 = pass.scalar_property(USPH_PROP_REST_DENSITY);
  const Extrapolations own(pass.read_vec3(kExtrapolation), pass.read_vec3(kExtrapolationCross));
  const Columns columns{pass};
  const auto cx = columns.vec3(USPH_FIELD_POSITION);
  const float* cm = columns.scalar(USPH_FIELD_MASS);
  const float* cvolume = columns.scalar(USPH_FIELD_VOLUME);
  const float* ck = columns.scalar(kStiffness);
  const auto cweight = columns.weight();
  usph_dfsph::Candidates candidates = columns.candidates();
  candidates.mass = cm, candidates.stiffness = ck;
  const usph_dfsph::KernelSpec spec = kernel_spec(pass);
  const Lattice lattice = lattice_of(pass);
  const float h2 = pass.support_radius() * pass.support_radius();
  const float dt = pass.dt();
  usph::with_kernel(pass.kernel_type(), pass.support_radius(), pass.dimension(), [&](const auto& W) {
    for_each_own(pass, [&](uint32_t i, const Slots& slots, const auto& visit) {
      if (first_round) {
        start.set(i, velocity[i]);
        solver_velocity.set(i, velocity[i]);
      }
      const usph::Vec3 xi = x[i];
      const float ki = stiffness[i], mirrored = 2.0f * rho0[i] * ki;
      usph::Vec3 push = wall_gradient[i] * mirrored;
      if (slots.cells) {
        const float at[3] = {xi.x, xi.y, xi.z};
        float sums[3];
        usph_dfsph::cell_paths().push(candidates, spec, slots.first, slots.last, at, ki, mirrored, sums);
        push = push + usph::Vec3(sums[0], sums[1], sums[2]);
      }
      visit([&](uint32_t k) {
        const usph::Vec3 d = xi - cx[k];
        const float r2 = d.squared_norm();
        if (r2 >= h2) return;
        const float s = cweight[k] > 0.0f ? cm[k] * (ki + ck[k]) : mirrored * cvolume[k];
        push = push + d * (s * W.gradient_factor(std::sqrt(r2)));
      });
      const usph::Vec3 a = own.times(i, push * -lattice.inv_gradient);
      const usph::Vec3 v = solver_velocity[i] + a * dt, v0 = start[i];
      solver_velocity.set(i, v);
      velocity.set(i, v0 + (v - v0) * pass.weight(i));
    });
  });
}

bool converged(const usph::Pass&, const double* reduction, uint32_t) {
  return reduction[1] <= 0.0 || reduction[0] < reduction[1];  // mean error / tolerance < 1
}

// A round 1 that only applied a warm start (reduction[2]: how many particles took one) has not
// measured the error of the velocities it left.
bool density_converged(const usph::Pass& pass, const double* reduction, uint32_t round) {
  return !(round == 1 && reduction[2] > 0.0) && converged(pass, reduction, round);
}

// ---- FORCE: laminar viscosity ------------------------------------------------------------------

// The fluid's Morris et al. (1997) term: between particles of this fluid with their mean
// viscosity and density, against solids with the particle's own viscosity (no slip in
// proportion to it).
void viscosity(const usph::Pass& pass) {
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto v = pass.read_vec3(USPH_FIELD_VELOCITY);
  const auto rho = pass.read(kDensity);
  const auto acceleration = pass.write_vec3(USPH_FIELD_ACCELERATION);
  const auto nu = pass.scalar_property(USPH_PROP_VISCOSITY);
  const auto rho0 = pass.scalar_property(USPH_PROP_REST_DENSITY);
  const Columns columns{pass};
  const auto cx = columns.vec3(USPH_FIELD_POSITION);
  const auto cv = columns.vec3(USPH_FIELD_VELOCITY);
  const float* cm = columns.scalar(USPH_FIELD_MASS);
  const float* cvolume = columns.scalar(USPH_FIELD_VOLUME);
  const float* crho = columns.scalar(kDensity);
  const auto cweight = columns.weight();
  const float h = pass.support_radius(), h2 = h * h, eta2 = 0.01f * h2;
  const float laminar = usph::lattice_constants(pass).laminar_factor;
  usph_dfsph::Candidates candidates = columns.candidates();
  candidates.mass = cm, candidates.density = crho, candidates.vx = cv.x, candidates.vy = cv.y, candidates.vz = cv.z;
  const usph_dfsph::KernelSpec spec = kernel_spec(pass);
  usph::with_kernel(pass.kernel_type(), h, pass.dimension(), [&](const auto& W) {
    for_each_own(pass, [&](uint32_t i, const Slots& slots, const auto& visit) {
      const usph::Vec3 xi = x[i], vi = v[i];
      const float rho_i = rho[i];
      if (!(rho_i > 0.0f)) return;
      // One neighbor's term: fluid pairs with their mean viscosity and density, solids with i's own.
      const auto term = [&](uint32_t k) {
        const usph::Vec3 d = xi - cx[k];
        const float r2 = d.squared_norm();
        if (r2 >= h2) return usph::Vec3();
        const float mu = (vi - cv[k]).dot(d) / (r2 + eta2);
        const float s = cweight[k] > 0.0f ? 0.5f * (nu[i] + nu[columns.index(k)]) * cm[k] * 2.0f / (rho_i + crho[k])
                                          : nu[i] * rho0[i] * cvolume[k] / rho_i;
        return d * (laminar * s * mu * W.gradient_factor(std::sqrt(r2)));
      };
      usph::Vec3 a;
      if (slots.cells && nu.uniform()) {  // the vector path: nu factors out
        const float at[3] = {xi.x, xi.y, xi.z}, u[3] = {vi.x, vi.y, vi.z};
        float sums[3];
        usph_dfsph::cell_paths().laminar(candidates, spec, slots.first, slots.last, at, u, rho_i, rho0[i], eta2, sums);
        a = usph::Vec3(sums[0], sums[1], sums[2]) * (laminar * nu[i]);
      } else if (slots.cells) {  // blended viscosities, per candidate
        for (uint32_t k = slots.first; k < slots.last; ++k) a = a + term(k);
      }
      visit([&](uint32_t k) { a = a + term(k); });
      acceleration.add(i, a * pass.weight(i));
    });
  });
}

// Viscous diffusion dt <= 0.125 (h/2)^2 / nu_max: no acoustic bound, the engine's CFL (scene
// cfl: dt <= cfl s / v_max, and its force bound) chooses the step as it does for WCSPH.
double time_step(const usph::Pass& pass) {
  const double nu_max = usph::largest_over_active(pass, pass.scalar_property(USPH_PROP_VISCOSITY));
  const double h = pass.support_radius();
  return nu_max > 0.0 ? 0.125 * (0.5 * h) * (0.5 * h) / nu_max : 0.0;
}

// ---- declaration ---------------------------------------------------------------------------

// One solve: its error pass (the density solve's also sums the pressure), its correct pass, iterated.
template <Solve kSolve>
void declare_solve(usph::Behavior& b, usph_stage stage) {
  constexpr bool kDensitySolve = kSolve == Solve::density;
  const char* error_name = kDensitySolve ? "density_error" : "divergence_error";
  const char* correct_name = kDensitySolve ? "density_correct" : "divergence_correct";
  auto error_pass = b.pass(error_name, USPH_PASS_NEIGHBOR, stage);
  error_pass.cell_batches()
      .reads_neighbors(USPH_FIELD_POSITION)
      .reads_neighbors(USPH_FIELD_VELOCITY)
      .reads_neighbors(kSolverVelocity)
      .reads_neighbors(USPH_FIELD_VOLUME)
      .reads(USPH_FIELD_MASS)
      .reads(kDensity)
      .reads(kFactor)
      .reads(USPH_FIELD_WALL_GRADIENT)
      .writes(kStiffness);
  if constexpr (kDensitySolve) error_pass.writes(kPressure).writes(kTotalStiffness);
  error_pass
      .doc(kDensitySolve
               ? "Predicted compression (rho + dt Drho/Dt - rho0)+ from the solver's velocities, the stiffness, and "
                 "pressure = the rounds' sum of stiffness rho^2."
               : "Compressive density rate (Drho/Dt)+ from the solver's velocities, and the stiffness.")
      .run<error<kSolve>>();
  b.pass(correct_name, USPH_PASS_NEIGHBOR, stage)
      .cell_batches()
      .reads_neighbors(USPH_FIELD_POSITION)
      .reads_neighbors(USPH_FIELD_MASS)
      .reads_neighbors(USPH_FIELD_VOLUME)
      .reads_neighbors(kStiffness)
      .reads(USPH_FIELD_WALL_GRADIENT)
      .reads(kExtrapolation)
      .reads(kExtrapolationCross)
      .writes(USPH_FIELD_VELOCITY)
      .writes(kSolverVelocity)
      .writes(kStart)
      .doc("Pressure velocity correction of the solver's velocity; velocity = start + weight (solver - start).")
      .run<correct>();
  if constexpr (kDensitySolve)
    b.iteration<density_converged>("density_solve", {"density_error", "density_correct"}, 3)
        .rounds(1, 100)
        .max_rounds_property("max_iterations")
        .doc("Rounds until the mean predicted compression over rest density is below tolerance.");
  else
    b.iteration<converged>("divergence_solve", {"divergence_error", "divergence_correct"}, 2)
        .rounds(1, 100)
        .max_rounds_property("max_divergence_iterations")
        .doc("Rounds until the mean compressive density change over a step is below divergence_tolerance.");
}

usph::Behavior declare() {
  usph::Behavior b("dfsph", "1.1.0", "Divergence-free SPH fluid (Bender & Koschier 2015): incompressible.");
  b.scalar(USPH_PROP_REST_DENSITY, 1000).range(1, 1e5).unit("kg/m^3").doc("Density of the fluid at rest.");
  b.scalar(USPH_PROP_VISCOSITY, 1e-6).range(0, 1e3).unit("m^2/s")
      .doc("Kinematic viscosity of the laminar (Morris) viscosity term.");
  b.scalar("tolerance", 1e-3).range(1e-6, 0.1).unit("1")
      .doc("Density solve: stop when the mean predicted compression over rest density is below this.");
  b.scalar("divergence_tolerance", 1e-3).range(1e-6, 0.1).unit("1")
      .doc("Divergence solve: stop when the mean compressive density change over a step, over rest density, is "
           "below this.");
  b.scalar(kWarmStart, 0).range(0, 1).unit("1")
      .doc("Density solve: the share of the last step's pressure its first round applies before it measures "
           "(Bender & Koschier 2017's warm start; SPlisHSPlasH starts from half). The rounds only push, so what it "
           "over-pushes stays: 0.4 takes the 97k dam break's rounds from 8.2 to 5.9 per step but leaves a column at "
           "rest 4% short of its pressure slope (1.8% without); at 0.75 a column at rest expands.");
  b.integer("max_iterations", 100).range(1, 10000).unit("1")
      .doc("Most rounds of the density solve per step.");
  b.integer("max_divergence_iterations", 100).range(1, 10000).unit("1")
      .doc("Most rounds of the divergence solve per step.");

  b.field(kDensity, USPH_FIELD_FLOAT, 0.0, "kg/m^3", "SPH density by summation.");
  b.field(kPressure, USPH_FIELD_FLOAT, 0.0, "Pa", "Pressure of the step's density solve.");
  b.field(kFactor, USPH_FIELD_FLOAT, 0.0, "m^8/kg^2",
          "S G / D_i (3D units): the stiffness per unit density error, DFSPH's alpha_i over rho_i.");
  b.field(kStiffness, USPH_FIELD_FLOAT, 0.0, "m^5/(kg s^2)", "kappa_i / rho_i of the solve's current round.");
  b.field(kTotalStiffness, USPH_FIELD_FLOAT, 0.0, "m^5/(kg s^2)",
          "The density solve's stiffness summed over its rounds (pressure / rho^2): what the next step's warm start "
          "takes its share of.");
  b.field(kSolverVelocity, USPH_FIELD_VEC3, 0.0, "m/s", "The solve's velocity of the particle at full weight.");
  b.field(kStart, USPH_FIELD_VEC3, 0.0, "m/s", "Velocity when the current solve began.");
  b.field(kExtrapolation, USPH_FIELD_VEC3, 1.0, "1",
          "B = (I - M / G)^-1, diagonal (xx, yy, zz): the pressure acceleration with walls extrapolating the pressure.");
  b.field(kExtrapolationCross, USPH_FIELD_VEC3, 0.0, "1", "B, off-diagonal (xy, xz, yz).");
  usph::declare_wall_fields(b);

  b.pass("mass", USPH_PASS_PARTICLE, USPH_STAGE_STATE)
      .reads(USPH_FIELD_VOLUME)
      .writes(USPH_FIELD_MASS)
      .doc("mass = rest_density * volume.")
      .run<mass>();
  b.pass("extrapolation", USPH_PASS_PARTICLE, USPH_STAGE_STATE)
      .reads(USPH_FIELD_WALL_GRADIENT)
      .reads(USPH_FIELD_WALL_MOMENT)
      .reads(USPH_FIELD_WALL_MOMENT_CROSS)
      .writes(kExtrapolation)
      .writes(kExtrapolationCross)
      .doc("B = (I - M / G)^-1, the walls' pressure extrapolation (M their moment, G the lattice's gradient sum).")
      .run<extrapolation_pass>();
  b.pass("density", USPH_PASS_NEIGHBOR, USPH_STAGE_STATE)
      .cell_batches()
      .reads_neighbors(USPH_FIELD_POSITION)
      .reads_neighbors(USPH_FIELD_MASS)
      .reads_neighbors(USPH_FIELD_VOLUME)
      .reads(USPH_FIELD_WALL_VOLUME)
      .reads(USPH_FIELD_WALL_GRADIENT)
      .reads_neighbors(kExtrapolation)
      .reads_neighbors(kExtrapolationCross)
      .writes(kDensity)
      .writes(kFactor)
      .doc("Summation density (solids and walls as rho0_i V W) and the solver's factor.")
      .run<density>();
  declare_solve<Solve::divergence>(b, USPH_STAGE_STATE);
  b.pass("viscosity", USPH_PASS_NEIGHBOR, USPH_STAGE_FORCE)
      .cell_batches()
      .antisymmetric()
      .reads_neighbors(USPH_FIELD_POSITION)
      .reads_neighbors(USPH_FIELD_VELOCITY)
      .reads_neighbors(USPH_FIELD_MASS)
      .reads_neighbors(USPH_FIELD_VOLUME)
      .reads_neighbors(kDensity)
      .accumulates(USPH_FIELD_ACCELERATION)
      .doc("Morris laminar viscosity; solids hold the fluid back by its own viscosity.")
      .run<viscosity>();
  declare_solve<Solve::density>(b, USPH_STAGE_UPDATE);
  b.time_step_bound<time_step>();
  return b;
}

}  // namespace

USPH_PLUGIN("dfsph", "1.1.0", "Divergence-free SPH fluid.", declare)
