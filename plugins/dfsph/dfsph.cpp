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
//           rest lattice has the rest density) and the factor beta_i = S G / D_i (below), with
//           each particle's neighbor records: the kernel gradients the rounds of both solves
//           reuse (dfsph_records.hpp, transient fields, ABI 1.5: positions do not move while
//           the solves iterate); then the divergence solve on v^n: rounds until the mean compressive density rate
//           dt (Drho/Dt)+ / rho0 is below divergence_tolerance.
//   FORCE   laminar viscosity (the fluid's Morris term, with the fluid's lattice factor).
//   UPDATE  after the engine's v* = v + dt a: the density solve, rounds until the mean predicted
//           compression (rho_i + dt Drho/Dt - rho0)+ / rho0 is below tolerance; then the engine
//           moves the particles with the corrected velocity.
// Every neighbor pass takes neighbor lists (the records follow their order). A solve's "start"
// pass takes the velocity the stage left (round 1 only); then each round is two passes over the
// records: "error" computes each particle's density rate from
// the solver's velocities and the stiffness k_i (= kappa_i / rho_i, p_i = k_i rho_i^2);
// "correct" applies v_i -= (dt / G) B_i [sum_j m_j (k_i + k_j) grad W_ij + 2 rho0_i k_i grad V_i]
// (solids and walls push with the particle's own stiffness mirrored, as the fluid's pressure
// does; G the lattice's gradient sum; B_i the box walls' pressure extrapolation along them,
// below). k_i = e_i beta_i / dt (divergence) or / dt^2 (density),
// where D_i = b_i . B_i a_i + m_i^2 sum_j grad W_ij . B_j grad W_ij, a_i = sum_j m_j grad W_ij + 2 rho0_i g_i,
// b_i = m_i sum_j grad W_ij + rho0_i g_i, g_i the solids' and walls' sum V grad W: the exact
// change of rho_i that k_i alone makes (Bender & Koschier's alpha_i for these sums).
//
// Blending: the solver iterates on its own velocity dfsph_round_velocity (v* of a particle fully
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
// keeps its pressure slope within 3.8% (2.9% without) but jitters at 0.63 m/s (0.26 without).
// Relaxed Jacobi rounds that move the
// pressure both ways (IISPH's 0.5) hold a column from the full last pressure with a third fewer
// rounds (2D dam break), but leave its time-averaged pressure 6% short of rho0 g per metre.
#include "dfsph_records.hpp"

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
constexpr const char* kStart = "dfsph_start";
constexpr const char* kExtrapolation = "dfsph_extrapolation";             // B: xx, yy, zz
constexpr const char* kExtrapolationCross = "dfsph_extrapolation_cross";  // B: xy, xz, yz
// Transient (the step's, dfsph_records.hpp): the neighbor records, where each particle's start,
// their sums, and the rows of four the records' loops read by neighbor index.
constexpr const char* kRecordPool = "dfsph_record_pool";
constexpr const char* kRecordStart = "dfsph_record_start";
constexpr const char* kRecordSums = "dfsph_record_sums";
constexpr const char* kPositionMass = "dfsph_position_mass";
constexpr const char* kRoundVelocity = "dfsph_round_velocity";
constexpr const char* kMassStiffness = "dfsph_mass_stiffness";
constexpr const char* kWalled = "dfsph_walled";  // 1 where B is not the identity
// Particles whose summation density is below this share of the rest density have a deficient
// neighborhood (the free surface): the divergence solve leaves their expansion and compression
// to the density solve, as Bender & Koschier skip particles with too few neighbors.
constexpr float kFullNeighborhood = 0.95f;

// max(x, 0) without a branch: GCC compiles std::max(x, 0.0f) in the solves' per-particle loops
// to a compare and jump, whose sign is a coin toss where a solve is nearly converged (perf: the
// instruction after that jump held 12% of the density error pass). NaN stays NaN.
inline float positive_part(float x) { return x * float(x > 0.0f); }

// 1 / the rest lattice's kernel sum S and gradient sum G (usph::lattice_sums).
struct Lattice {
  float inv_density, inv_gradient, density_times_gradient;
};
Lattice lattice_of(const usph::Pass& pass) {
  const usph::LatticeSums sums = usph::lattice_constants(pass).sums;
  return {1.0f / sums.density, 1.0f / sums.gradient, sums.density * sums.gradient};
}

usph_dfsph::KernelSpec kernel_spec(const usph::Pass& pass) {
  return {pass.kernel_type(), pass.support_radius(), pass.dimension()};
}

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
  const auto walled = pass.write_ints(kWalled);
  const float c = lattice_of(pass).inv_gradient;
  for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
    if (pass.weight(i) == 0.0f) continue;
    const Extrapolation e = extrapolation(c, moment[i], cross[i], normal[i], pass.dimension());
    diagonal_out.set(i, usph::Vec3(e.b[0][0], e.b[1][1], e.b[2][2]));
    cross_out.set(i, usph::Vec3(e.b[0][1], e.b[0][2], e.b[1][2]));
    const bool identity = e.b[0][0] == 1.0f && e.b[1][1] == 1.0f && e.b[2][2] == 1.0f && e.b[0][1] == 0.0f &&
                          e.b[0][2] == 0.0f && e.b[1][2] == 0.0f;
    walled[i][0] = identity ? 0 : 1;
  }
}

// ---- STATE: mass, density and the solver's factor ------------------------------------------

void mass(const usph::Pass& pass) {
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto volume = pass.read(USPH_FIELD_VOLUME);
  const auto m = pass.write(USPH_FIELD_MASS);
  const usph::RowsView<float> position_mass = pass.write_floats(kPositionMass);
  const auto rho0 = pass.scalar_property(USPH_PROP_REST_DENSITY);
  for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
    if (pass.weight(i) == 0.0f) continue;
    m[i] = rho0[i] * volume[i];
    float* row = position_mass[i];
    row[0] = x.x[i], row[1] = x.y[i], row[2] = x.z[i], row[3] = m[i];
  }
}

// Summation density (the fluid's number-density form), the solver's factor, and each
// particle's neighbor records with their sums (dfsph_records.hpp), from its neighbor list, for
// the solves' rounds. Solid and wall neighbors get a record of 0 and enter through the sums.
void density(const usph::Pass& pass) {
  using usph_dfsph::Sum;
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto m = pass.read(USPH_FIELD_MASS);
  const auto volume = pass.read(USPH_FIELD_VOLUME);
  const auto wall = pass.read(USPH_FIELD_WALL_VOLUME);
  const auto wall_gradient = pass.read_vec3(USPH_FIELD_WALL_GRADIENT);
  const auto rho0 = pass.scalar_property(USPH_PROP_REST_DENSITY);
  const auto weight = pass.weights();
  const Extrapolations extrapolation(pass.read_vec3(kExtrapolation), pass.read_vec3(kExtrapolationCross));
  const auto walled = pass.read_ints(kWalled);
  const auto rho = pass.write(kDensity);
  const auto factor = pass.write(kFactor);
  float* pool = pass.write_floats(kRecordPool).data;
  const auto start = pass.write_ints(kRecordStart);
  const usph::RowsView<float> sums = pass.write_floats(kRecordSums);
  const Lattice lattice = lattice_of(pass);
  const float own_value = usph::with_kernel(pass.kernel_type(), pass.support_radius(), pass.dimension(),
                                            [](const auto& W) { return W.value(0.0f); });
  const usph_dfsph::DensityNeighbors neighbors{x, m.data, volume.data, weight.data, weight.stride, extrapolation.diagonal,
                                               extrapolation.cross, walled.data, kernel_spec(pass), own_value};
  const auto density_neighbors = usph_dfsph::record_paths().density;
  std::size_t cursor = std::size_t(pass.begin()) * usph_dfsph::kPoolWords;
  const std::size_t pool_end = std::size_t(pass.end()) * usph_dfsph::kPoolWords;
  for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
    start[i][0] = usph_dfsph::kNoRecords;
    if (pass.weight(i) == 0.0f) continue;
    const std::span<const uint32_t> list = pass.neighbors(i);
    const bool kept = cursor + list.size() <= pool_end;
    const float mi = m[i], r0 = rho0[i];
    usph_dfsph::DensitySums d;
    density_neighbors(neighbors, i, list.data(), static_cast<uint32_t>(list.size()), mi, r0, kept ? pool + cursor : nullptr, d);
    if (kept) {
      start[i][0] = static_cast<int32_t>(cursor);
      cursor += list.size();
    }
    float* row = sums[i];
    row[Sum::kGx] = d.solid_gradient.x, row[Sum::kGy] = d.solid_gradient.y, row[Sum::kGz] = d.solid_gradient.z;
    row[Sum::kAx] = d.own_push.x, row[Sum::kAy] = d.own_push.y, row[Sum::kAz] = d.own_push.z;
    row[Sum::kSolidCount] = static_cast<float>(d.solids);
    row[Sum::kSolidRate] = 0.0f;
    rho[i] = (mi * d.fluid + r0 * (d.solid + wall[i])) * lattice.inv_density;
    // The solver's factor: a = sum m_j grad W + 2 rho0_i (walls' and solids' V grad W),
    // b = m_i sum grad W + rho0_i (the same V grad W).
    const usph::Vec3 walls = d.solid_gradient + wall_gradient[i];
    const usph::Vec3 a = d.own_push + wall_gradient[i] * (2.0f * r0);
    const usph::Vec3 b = d.gradient * mi + walls * r0;
    const float diagonal = b.dot(extrapolation.times(i, a)) + mi * mi * d.squares;
    factor[i] = diagonal > 0.0f ? lattice.density_times_gradient / diagonal : 0.0f;
  }
}

// ---- the solves: "error" and "correct" passes ------------------------------------------------

enum class Solve { divergence, density };

// sum over solid and wall neighbors of V_j grad W_ij . v_j: constant over a solve.
template <class Kernel>
float solid_rate(const Kernel& W, const usph::Vec3ReadView& x, const usph::ReadView<float>& volume,
                 const usph::Vec3ReadView& velocity, const usph::PropertyView<float>& weight, float h2, uint32_t i,
                 std::span<const uint32_t> list) {
  float sum = 0.0f;
  for (const uint32_t j : list) {
    if (weight[j] > 0.0f) continue;
    const usph::Vec3 d = x[i] - x[j];
    const float r2 = d.squared_norm();
    if (r2 < h2) sum += volume[j] * velocity[j].dot(d * W.gradient_factor(std::sqrt(r2)));
  }
  return sum;
}

// A solve's start, in its first round: the velocity as the stage left it, also as rows for the
// records' loops.
void start(const usph::Pass& pass) {
  if (pass.round() != 1) return;
  const auto velocity = pass.read_vec3(USPH_FIELD_VELOCITY);
  const auto start = pass.write_vec3(kStart);
  const usph::RowsView<float> round_velocity = pass.write_floats(kRoundVelocity);
  for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
    if (pass.weight(i) == 0.0f) continue;
    const usph::Vec3 v = velocity[i];
    start.set(i, v);
    float* row = round_velocity[i];
    row[0] = v.x, row[1] = v.y, row[2] = v.z, row[3] = 0.0f;
  }
}

// The density rate of each particle from the solver's velocities (round 1: the velocities as
// the solve found them), its stiffness, and the round's error over the tolerance.
template <Solve kSolve>
void error(const usph::Pass& pass) {
  using usph_dfsph::Sum;
  double* reduction = pass.iteration_reduction();
  if (!reduction) throw usph::PassError("dfsph's error passes run only in its iterations");
  const bool first_round = pass.round() == 1;
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto velocity = pass.read_vec3(USPH_FIELD_VELOCITY);
  const auto m = pass.read(USPH_FIELD_MASS);
  const auto volume = pass.read(USPH_FIELD_VOLUME);
  const auto rho = pass.read(kDensity);
  const auto factor = pass.read(kFactor);
  const auto wall_gradient = pass.read_vec3(USPH_FIELD_WALL_GRADIENT);
  const float* pool = pass.read_floats(kRecordPool).data;
  const auto start = pass.read_ints(kRecordStart);
  const usph::RowsView<float> sums = pass.write_floats(kRecordSums);
  const usph_dfsph::Rows rows{pass.read_floats(kPositionMass).data, pass.read_floats(kRoundVelocity).data};
  const auto solver_velocity = [&](uint32_t j) {  // the solve's velocity of particle j, this round
    const float* u = rows.velocity + 4u * std::size_t(j);
    return usph::Vec3(u[0], u[1], u[2]);
  };
  const usph_dfsph::RecordPaths& paths = usph_dfsph::record_paths();
  const auto stiffness = pass.write(kStiffness);
  const auto mass_stiffness = pass.write(kMassStiffness);
  const auto p = pass.write(kPressure);
  const auto total = kSolve == Solve::density ? pass.write(kTotalStiffness) : usph::WriteView<float>{};
  const auto warm = kSolve == Solve::density ? pass.scalar_property(kWarmStart) : usph::PropertyView<float>{};
  const auto rho0 = pass.scalar_property(USPH_PROP_REST_DENSITY);
  const auto tolerance =
      pass.scalar_property(kSolve == Solve::density ? "tolerance" : "divergence_tolerance");
  const auto weight = pass.weights();
  const Lattice lattice = lattice_of(pass);
  const float h2 = pass.support_radius() * pass.support_radius();
  const float dt = pass.dt(), inv_dt = 1.0f / dt, inv_dt2 = inv_dt * inv_dt;
  // 1 / (rho0 tolerance): the error's scale, once when both are the same on every particle.
  const bool uniform_scale = rho0.uniform() && tolerance.uniform();
  const float uniform_inverse = uniform_scale ? 1.0f / (rho0[0] * tolerance[0]) : 0.0f;
  // What the records cannot give: the solids' rate term, and every term where there are none.
  const auto with_kernel = [&](const auto& body) {
    return usph::with_kernel(pass.kernel_type(), pass.support_radius(), pass.dimension(), body);
  };
  const auto solids = [&](uint32_t i, std::span<const uint32_t> list) {
    return with_kernel([&](const auto& W) { return solid_rate(W, x, volume, velocity, weight, h2, i, list); });
  };
  const auto direct = [&](uint32_t i, usph::Vec3 vi, std::span<const uint32_t> list) {
    return with_kernel([&](const auto& W) {
      const usph::Vec3 xi = x[i];
      float fluid = 0.0f, solid = 0.0f;
      for (const uint32_t j : list) {
        const usph::Vec3 d = xi - x[j];
        const float r2 = d.squared_norm();
        if (r2 >= h2) continue;
        const usph::Vec3 g = d * W.gradient_factor(std::sqrt(r2));
        if (weight[j] > 0.0f) fluid += (vi - solver_velocity(j)).dot(g);
        else solid += volume[j] * (vi - velocity[j]).dot(g);
      }
      return m[i] * fluid + rho0[i] * solid;
    });
  };
  // The records' sums a chunk of particles at a time, then the per-particle code over them.
  const usph_dfsph::RecordBatch records_of = usph_dfsph::records_of(pass, pool, start.data, rows);
  float fluid_rates[usph_dfsph::kRecordChunk];
  for (uint32_t chunk = pass.begin(); chunk < pass.end(); chunk += usph_dfsph::kRecordChunk) {
    const uint32_t chunk_end = std::min(pass.end(), chunk + usph_dfsph::kRecordChunk);
    paths.gradient_dots(records_of, chunk, chunk_end, fluid_rates);
    for (uint32_t i = chunk; i < chunk_end; ++i) {
      if (pass.weight(i) == 0.0f) continue;
      const usph::Vec3 vi = solver_velocity(i);
      const float r0 = rho0[i];
      float* row = sums[i];
      // rate_sum = m_i sum_fluid (v_i - v_j) . grad W + rho0_i sum_solid V_j (v_i - v_j) . grad W
      const std::span<const uint32_t> list = pass.neighbors(i);
      float rate_sum;
      if (start[i][0] != usph_dfsph::kNoRecords) {
        if (first_round && row[Sum::kSolidCount] > 0.0f) row[Sum::kSolidRate] = solids(i, list);  // fixed over the solve
        const float fluid = fluid_rates[i - chunk];
        const float solid = vi.x * row[Sum::kGx] + vi.y * row[Sum::kGy] + vi.z * row[Sum::kGz] - row[Sum::kSolidRate];
        rate_sum = fluid + r0 * solid;
      } else {
        rate_sum = direct(i, vi, list);
      }
      const float rate = (rate_sum + r0 * vi.dot(wall_gradient[i])) * lattice.inv_density;
      float excess, k;  // the error (kg/m^3 over the step) and the stiffness
      if constexpr (kSolve == Solve::density) {
        excess = positive_part(rho[i] + dt * rate - r0);
        k = excess * factor[i] * inv_dt2;
        if (first_round && warm[i] > 0.0f) {  // the warm start alone; round 2 measures what it left
          k = warm[i] * total[i];
          reduction[2] += 1.0;
        }
        total[i] = (first_round ? 0.0f : total[i]) + k;
      } else {
        const float compression = rho[i] >= kFullNeighborhood * r0 ? positive_part(rate) : 0.0f;
        excess = dt * compression;
        k = compression * factor[i] * inv_dt;
      }
      // The step's pressure p = rho^2 k summed over both solves' rounds: a correction dv = -dt (1/G)
      // sum m_j (k_i + k_j) grad W is the pressure acceleration with p / rho^2 = k, whichever solve
      // makes it (the divergence solve takes up what the last density solve left).
      const bool step_start = kSolve == Solve::divergence && first_round;
      p[i] = (step_start ? 0.0f : p[i]) + k * rho[i] * rho[i];
      stiffness[i] = k;
      mass_stiffness[i] = m[i] * k;
      const float w = pass.weight(i);
      reduction[0] += double(w * excess * (uniform_scale ? uniform_inverse : 1.0f / (r0 * tolerance[i])));
      reduction[1] += w;
    }
  }
}

// v*_i += dt a_i, a_i = -(1/G) [sum_j m_j (k_i + k_j) grad W_ij + 2 rho0_i k_i (sum_b V_b grad W_ib + grad V_i)];
// velocity = v_start + w (v* - v_start).
void correct(const usph::Pass& pass) {
  using usph_dfsph::Sum;
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto m = pass.read(USPH_FIELD_MASS);
  const auto volume = pass.read(USPH_FIELD_VOLUME);
  const auto stiffness = pass.read(kStiffness);
  const auto mass_stiffness = pass.read(kMassStiffness);
  const auto wall_gradient = pass.read_vec3(USPH_FIELD_WALL_GRADIENT);
  const float* pool = pass.read_floats(kRecordPool).data;
  const auto record_start = pass.read_ints(kRecordStart);
  const usph::RowsView<const float> sums = pass.read_floats(kRecordSums);
  const usph_dfsph::Rows rows{pass.read_floats(kPositionMass).data, nullptr};
  const usph_dfsph::RecordPaths& paths = usph_dfsph::record_paths();
  const usph::RowsView<float> round_velocity = pass.write_floats(kRoundVelocity);
  const auto velocity = pass.write_vec3(USPH_FIELD_VELOCITY);
  const auto start = pass.read_vec3(kStart);
  const auto rho0 = pass.scalar_property(USPH_PROP_REST_DENSITY);
  const auto weight = pass.weights();
  const Extrapolations own(pass.read_vec3(kExtrapolation), pass.read_vec3(kExtrapolationCross));
  const Lattice lattice = lattice_of(pass);
  const float h2 = pass.support_radius() * pass.support_radius();
  const float dt = pass.dt();
  // Where there are no records: the sums over the neighbor list.
  const auto direct = [&](uint32_t i, float ki, float mirrored, std::span<const uint32_t> list) {
    return usph::with_kernel(pass.kernel_type(), pass.support_radius(), pass.dimension(), [&](const auto& W) {
      const usph::Vec3 xi = x[i];
      usph::Vec3 push;
      for (const uint32_t j : list) {
        const usph::Vec3 d = xi - x[j];
        const float r2 = d.squared_norm();
        if (r2 >= h2) continue;
        const float s = weight[j] > 0.0f ? m[j] * (ki + stiffness[j]) : mirrored * volume[j];
        push = push + d * (s * W.gradient_factor(std::sqrt(r2)));
      }
      return push;
    });
  };
  // The records' sums a chunk of particles at a time, then the per-particle code over them.
  const usph_dfsph::RecordBatch records_of = usph_dfsph::records_of(pass, pool, record_start.data, rows);
  float pushes[3 * usph_dfsph::kRecordChunk];
  for (uint32_t chunk = pass.begin(); chunk < pass.end(); chunk += usph_dfsph::kRecordChunk) {
    const uint32_t chunk_end = std::min(pass.end(), chunk + usph_dfsph::kRecordChunk);
    paths.stiffness_pushes(records_of, chunk, chunk_end, mass_stiffness.data, pushes);
    for (uint32_t i = chunk; i < chunk_end; ++i) {
      if (pass.weight(i) == 0.0f) continue;
      const float ki = stiffness[i], mirrored = 2.0f * rho0[i] * ki;
      const float* row = sums[i];
      usph::Vec3 push = wall_gradient[i] * mirrored;
      const std::span<const uint32_t> list = pass.neighbors(i);
      if (record_start[i][0] != usph_dfsph::kNoRecords) {  // k_i A_i + sum_fluid m_j k_j grad W
        const usph::Vec3 own_push(row[Sum::kAx], row[Sum::kAy], row[Sum::kAz]);
        const float* others_of = pushes + 3 * std::size_t(i - chunk);
        const usph::Vec3 others(others_of[0], others_of[1], others_of[2]);
        push = push + own_push * ki + others * (1.0f / m[i]);
      } else {
        push = push + direct(i, ki, mirrored, list);
      }
      const usph::Vec3 a = own.times(i, push * -lattice.inv_gradient);
      float* u = round_velocity[i];
      const usph::Vec3 v = usph::Vec3(u[0], u[1], u[2]) + a * dt;
      u[0] = v.x, u[1] = v.y, u[2] = v.z;
      const float w = pass.weight(i);
      velocity.set(i, w == 1.0f ? v : start[i] + (v - start[i]) * w);
    }
  }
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
// proportion to it). Over the density pass's records where the particle has them.
void viscosity(const usph::Pass& pass) {
  using usph_dfsph::Sum;
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto v = pass.read_vec3(USPH_FIELD_VELOCITY);
  const auto m = pass.read(USPH_FIELD_MASS);
  const auto volume = pass.read(USPH_FIELD_VOLUME);
  const auto rho = pass.read(kDensity);
  const float* pool = pass.read_floats(kRecordPool).data;
  const auto record_start = pass.read_ints(kRecordStart);
  const usph::RowsView<const float> sums = pass.read_floats(kRecordSums);
  const usph_dfsph::Rows rows{pass.read_floats(kPositionMass).data, nullptr};
  const usph_dfsph::RecordPaths& paths = usph_dfsph::record_paths();
  const auto acceleration = pass.write_vec3(USPH_FIELD_ACCELERATION);
  const auto nu = pass.scalar_property(USPH_PROP_VISCOSITY);
  const auto rho0 = pass.scalar_property(USPH_PROP_REST_DENSITY);
  const auto weight = pass.weights();
  const float h = pass.support_radius(), h2 = h * h, eta2 = 0.01f * h2;
  const float laminar = usph::lattice_constants(pass).laminar_factor;
  const usph_dfsph::Laminar viscosities{v, rho.data, nu.data, nu.stride, eta2};
  usph::with_kernel(pass.kernel_type(), h, pass.dimension(), [&](const auto& W) {
    for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
      if (pass.weight(i) == 0.0f) continue;
      const usph::Vec3 xi = x[i], vi = v[i];
      const float rho_i = rho[i];
      if (!(rho_i > 0.0f)) continue;
      // One neighbor's term, kernel and all: fluid pairs with their mean viscosity and density, solids with i's own.
      const auto term = [&](uint32_t j) {
        const usph::Vec3 d = xi - x[j];
        const float r2 = d.squared_norm();
        if (r2 >= h2) return usph::Vec3();
        const float mu = (vi - v[j]).dot(d) / (r2 + eta2);
        const float s = weight[j] > 0.0f ? 0.5f * (nu[i] + nu[j]) * m[j] * 2.0f / (rho_i + rho[j])
                                         : nu[i] * rho0[i] * volume[j] / rho_i;
        return d * (s * mu * W.gradient_factor(std::sqrt(r2)));
      };
      const std::span<const uint32_t> list = pass.neighbors(i);
      usph::Vec3 a;
      if (record_start[i][0] != usph_dfsph::kNoRecords) {  // this fluid from the records, solids term by term
        a = paths.laminar(pool + record_start[i][0], list.data(), static_cast<uint32_t>(list.size()), rows, i,
                          viscosities) * (1.0f / m[i]);
        if (sums[i][Sum::kSolidCount] > 0.0f)
          for (const uint32_t j : list)
            if (!(weight[j] > 0.0f)) a = a + term(j);
      } else {
        for (const uint32_t j : list) a = a + term(j);
      }
      acceleration.add(i, a * (laminar * pass.weight(i)));
    }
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
  const char* start_name = kDensitySolve ? "density_start" : "divergence_start";
  b.pass(start_name, USPH_PASS_PARTICLE, stage)
      .reads(USPH_FIELD_VELOCITY)
      .writes(kStart)
      .writes(kRoundVelocity)
      .doc("Round 1: the solve starts from the velocity the stage left (start, solver velocity and its rows).")
      .run<start>();
  auto error_pass = b.pass(error_name, USPH_PASS_NEIGHBOR, stage);
  error_pass.reads_neighbors(USPH_FIELD_POSITION)
      .reads_neighbors(USPH_FIELD_VELOCITY)
      .reads_neighbors(kRoundVelocity)
      .reads_neighbors(kPositionMass)
      .reads_neighbors(USPH_FIELD_VOLUME)
      .reads(USPH_FIELD_MASS)
      .reads(kDensity)
      .reads(kFactor)
      .reads(USPH_FIELD_WALL_GRADIENT)
      .reads_neighbors(kRecordPool)
      .reads(kRecordStart)
      .writes(kRecordSums)
      .writes(kStiffness)
      .writes(kMassStiffness);
  error_pass.writes(kPressure);
  if constexpr (kDensitySolve) error_pass.writes(kTotalStiffness);
  error_pass
      .doc(kDensitySolve
               ? "Predicted compression (rho + dt Drho/Dt - rho0)+ from the solver's velocities, the stiffness, and "
                 "its share of the step's pressure (rho^2 times the stiffness, summed over both solves' rounds)."
               : "Compressive density rate (Drho/Dt)+ from the solver's velocities, the stiffness, and its share of "
                 "the step's pressure.")
      .run<error<kSolve>>();
  b.pass(correct_name, USPH_PASS_NEIGHBOR, stage)
      .reads_neighbors(USPH_FIELD_POSITION)
      .reads_neighbors(USPH_FIELD_MASS)
      .reads_neighbors(USPH_FIELD_VOLUME)
      .reads_neighbors(kStiffness)
      .reads_neighbors(kMassStiffness)
      .reads_neighbors(kPositionMass)
      .reads(USPH_FIELD_WALL_GRADIENT)
      .reads(kExtrapolation)
      .reads(kExtrapolationCross)
      .reads_neighbors(kRecordPool)
      .reads(kRecordStart)
      .reads(kRecordSums)
      .reads(kStart)
      .writes(USPH_FIELD_VELOCITY)
      .writes(kRoundVelocity)
      .doc("Pressure velocity correction of the solver's velocity; velocity = start + weight (solver - start).")
      .run<correct>();
  if constexpr (kDensitySolve)
    b.iteration<density_converged>("density_solve", {start_name, "density_error", "density_correct"}, 3)
        .rounds(1, 100)
        .max_rounds_property("max_iterations")
        .doc("Rounds until the mean predicted compression over rest density is below tolerance.");
  else
    b.iteration<converged>("divergence_solve", {start_name, "divergence_error", "divergence_correct"}, 2)
        .rounds(1, 100)
        .max_rounds_property("max_divergence_iterations")
        .doc("Rounds until the mean compressive density change over a step is below divergence_tolerance.");
}

usph::Behavior declare() {
  usph::Behavior b("dfsph", "1.2.0", "Divergence-free SPH fluid (Bender & Koschier 2015): incompressible.");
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
           "over-pushes stays: 0.4 takes the 97k dam break's rounds from 7.7 to 5.8 per step, and a column at rest "
           "keeps its pressure slope within 3.8% (2.9% without) but jitters twice as fast; at 0.75 it expands.");
  b.integer("max_iterations", 100).range(1, 10000).unit("1")
      .doc("Most rounds of the density solve per step.");
  b.integer("max_divergence_iterations", 100).range(1, 10000).unit("1")
      .doc("Most rounds of the divergence solve per step.");

  b.field(kDensity, USPH_FIELD_FLOAT, 0.0, "kg/m^3", "SPH density by summation.");
  b.field(kPressure, USPH_FIELD_FLOAT, 0.0, "Pa", "The step's pressure: rho^2 times the stiffness of both solves' rounds.");
  b.field(kFactor, USPH_FIELD_FLOAT, 0.0, "m^8/kg^2",
          "S G / D_i (3D units): the stiffness per unit density error, DFSPH's alpha_i over rho_i.");
  b.field(kStiffness, USPH_FIELD_FLOAT, 0.0, "m^5/(kg s^2)", "kappa_i / rho_i of the solve's current round.");
  b.field(kTotalStiffness, USPH_FIELD_FLOAT, 0.0, "m^5/(kg s^2)",
          "The density solve's stiffness summed over its rounds (pressure / rho^2): what the next step's warm start "
          "takes its share of.");
  b.field(kStart, USPH_FIELD_VEC3, 0.0, "m/s", "Velocity when the current solve began.");
  b.field(kExtrapolation, USPH_FIELD_VEC3, 1.0, "1",
          "B = (I - M / G)^-1, diagonal (xx, yy, zz): the pressure acceleration with walls extrapolating the pressure.");
  b.field(kExtrapolationCross, USPH_FIELD_VEC3, 0.0, "1", "B, off-diagonal (xy, xz, yz).");
  b.floats_field(kRecordPool, usph_dfsph::kPoolWords, 0.0, "kg/m^5",
                 "The solves' neighbor records, m_i (dW/dr)/r per entry of the neighbor list (0 for solids), packed "
                 "batch by batch into the batch's rows.")
      .transient();
  b.ints_field(kRecordStart, 1, -1.0, "1", "Where the particle's records start in the pool (-1: none kept).").transient();
  b.floats_field(kRecordSums, usph_dfsph::kSumCount, 0.0, "1",
                 "Sums over the neighbors: m_i grad W (rho0_i V_j grad W for solids), the own-stiffness push, the solid "
                 "neighbors' count and their V_j grad W . v_j.")
      .transient();
  b.floats_field(kPositionMass, 4, 0.0, "m", "Position and mass (x, y, z, m) as one row, for the records' loops.")
      .transient();
  b.floats_field(kRoundVelocity, 4, 0.0, "m/s", "The solve's velocity of the particle at full weight, (x, y, z, 0) as one row.")
      .transient();
  b.field(kMassStiffness, USPH_FIELD_FLOAT, 0.0, "m^5/s^2", "m_i k_i of the solve's round, for the records' loops.")
      .transient();
  b.ints_field(kWalled, 1, 0.0, "1", "1 where the walls' extrapolation B is not the identity (the density pass's shortcut).")
      .transient();
  usph::declare_wall_fields(b);

  b.pass("mass", USPH_PASS_PARTICLE, USPH_STAGE_STATE)
      .reads(USPH_FIELD_POSITION)
      .reads(USPH_FIELD_VOLUME)
      .writes(USPH_FIELD_MASS)
      .writes(kPositionMass)
      .doc("mass = rest_density * volume; the rows of position and mass the solves' records read.")
      .run<mass>();
  b.pass("extrapolation", USPH_PASS_PARTICLE, USPH_STAGE_STATE)
      .reads(USPH_FIELD_WALL_GRADIENT)
      .reads(USPH_FIELD_WALL_MOMENT)
      .reads(USPH_FIELD_WALL_MOMENT_CROSS)
      .writes(kExtrapolation)
      .writes(kExtrapolationCross)
      .writes(kWalled)
      .doc("B = (I - M / G)^-1, the walls' pressure extrapolation (M their moment, G the lattice's gradient sum).")
      .run<extrapolation_pass>();
  b.pass("density", USPH_PASS_NEIGHBOR, USPH_STAGE_STATE)
      .reads_neighbors(USPH_FIELD_POSITION)
      .reads_neighbors(USPH_FIELD_MASS)
      .reads_neighbors(USPH_FIELD_VOLUME)
      .reads(USPH_FIELD_WALL_VOLUME)
      .reads(USPH_FIELD_WALL_GRADIENT)
      .reads_neighbors(kExtrapolation)
      .reads_neighbors(kExtrapolationCross)
      .reads_neighbors(kWalled)
      .writes(kDensity)
      .writes(kFactor)
      .writes(kRecordPool)
      .writes(kRecordStart)
      .writes(kRecordSums)
      .doc("Summation density (solids and walls as rho0_i V W), the solver's factor, and each particle's neighbor "
           "records (m_i (dW/dr)/r per neighbor) with their sums, kept for the solves' rounds.")
      .run<density>();
  declare_solve<Solve::divergence>(b, USPH_STAGE_STATE);
  b.pass("viscosity", USPH_PASS_NEIGHBOR, USPH_STAGE_FORCE)
      .antisymmetric()
      .reads_neighbors(USPH_FIELD_POSITION)
      .reads_neighbors(USPH_FIELD_VELOCITY)
      .reads_neighbors(USPH_FIELD_MASS)
      .reads_neighbors(USPH_FIELD_VOLUME)
      .reads_neighbors(kDensity)
      .reads_neighbors(kPositionMass)
      .reads_neighbors(kRecordPool)
      .reads(kRecordStart)
      .reads(kRecordSums)
      .accumulates(USPH_FIELD_ACCELERATION)
      .doc("Morris laminar viscosity; solids hold the fluid back by its own viscosity.")
      .run<viscosity>();
  declare_solve<Solve::density>(b, USPH_STAGE_UPDATE);
  b.time_step_bound<time_step>();
  return b;
}

}  // namespace

USPH_PLUGIN("dfsph", "1.2.0", "Divergence-free SPH fluid.", declare)
