// The fluid's loops over cell batches, written once for a SIMD backend S (usph/simd.hpp) and
// included once per backend. Each particle of a cell runs a branch-free loop over the cell's
// packed candidates, S::width at a time; the candidates hold the particle itself and padding,
// which the kernels weigh 0, so nothing is tested per pair but through selects.

#include <usph/kernels_simd.inc>

// The kernel sums of one particle over the cell's candidates: over fluid candidates (weight > 0)
// and V-weighted over solids. kSolids false: every candidate is fluid (padding adds 0 either way:
// its kernel value is 0), so the solid sum stays 0 and the fluid one takes every value.
template <bool kSolids, class Kernel>
[[gnu::always_inline]] inline void density_sums(const DensityCells& a, const Kernel& W, uint32_t i, uint32_t first,
                                                uint32_t last, typename S::F& fluid, typename S::F& solid) {
  using F = typename S::F;
  const F zero = S::zero();
  const F xi = S::set1(a.x[i]), yi = S::set1(a.y[i]), zi = S::set1(a.z[i]);
  [[maybe_unused]] const float h2 = a.h * a.h;
  for (uint32_t k = first; k < last; k += S::width) {
    const F dx = xi - S::load(a.cx + k), dy = yi - S::load(a.cy + k), dz = zi - S::load(a.cz + k);
    const F r2 = S::fma(dz, dz, S::fma(dy, dy, dx * dx));
    if (S::beyond(r2, h2)) continue;  // scalar only: far candidates add exactly 0
    const F w = W.value(r2);
    if constexpr (kSolids) {
      const auto is_fluid = S::gt(S::load(a.cweight + k), zero);
      fluid = fluid + S::select(is_fluid, w, zero);
      solid = S::fma(S::select(is_fluid, zero, S::load(a.cvolume + k)), w, solid);
    } else {
      fluid = fluid + w;
    }
  }
}

// ---- windows: the vectors of a cell's candidates a particle reaches ---------------------------

// Candidates come in ascending index, and the grid's row-major cells make that ascending in the
// slowest axis (z in 3D, y in 2D) row by row: the candidates of the rows below a cell come first,
// those above last. A particle in the lower half of its cell is beyond the support of the
// topmost candidates, one in the upper half of the lowest (18% of the 16-lane vectors at the
// rest lattice, 23% of the 8-lane ones). From the range of that coordinate in the first and last
// few vectors, a particle loops from the first vector that reaches down to it to the last that
// reaches up to it. A vector skipped has every candidate at least `reach` = (1 - 1e-4) h away
// along that axis alone: at the rest lattice many lie at h to round-off, and what such a
// candidate adds is below a float's resolution (the cubic spline's gradient goes as (1 - q)^2,
// 1e-8 there; its value and the Wendland kernel's as (1 - q)^3 and faster), so the sums are the
// whole range's within round-off, and still the same for any thread count. Only where every
// candidate is fluid (kSolids false).
struct SlowAxisWindows {
  // Vectors looked at on each end: the rows below (or above) a cell fill about 16 slots.
  static constexpr uint32_t kEnds = S::width > 1 ? 32 / S::width : 1;
  float front_hi[kEnds], back_lo[kEnds];  // of vectors 0, 1, ... and of the last, the one before, ...
  uint32_t first = 0, vectors = 0, ends = 0;  // ends 0: the whole range for every particle
  float reach = 0.0f;

  // Slots [begin, end) of a cell (a multiple of S::width), coordinates `slow` by slot.
  void compute(const float* slow, uint32_t begin, uint32_t end, float h) {
    constexpr float kInfinity = std::numeric_limits<float>::infinity();
    first = begin;
    vectors = (end - begin) / S::width;
    ends = S::width > 1 ? std::min(kEnds, vectors / 2) : 0;  // the scalar path skips far candidates itself
    reach = h * 0.9999f;
    for (uint32_t v = 0; v < ends; ++v) {
      const typename S::F front = S::load(slow + begin + v * S::width);
      const typename S::F back = S::load(slow + end - (v + 1) * S::width);
      front_hi[v] = S::any_nan(front) ? kInfinity : S::max_of(front);  // NaN: never skipped
      back_lo[v] = S::any_nan(back) ? -kInfinity : S::min_of(back);
    }
  }
  // No window: every particle takes the whole range (scenes with solids keep today's sums bit for
  // bit: a box settling on a film of water, physics_rigid_sink, follows round-off that far).
  void whole(uint32_t begin, uint32_t end) {
    first = begin;
    vectors = (end - begin) / S::width;
    ends = 0;
  }
  // The slots a particle at slow coordinate s reaches, within the cell's [begin, end).
  void range(float s, uint32_t& begin, uint32_t& end) const {
    uint32_t f = 0, b = 0;
    const float below = s - reach, above = s + reach;
    while (f < ends && front_hi[f] <= below) ++f;
    while (b < ends && back_lo[b] >= above) ++b;
    begin = first + f * S::width;
    end = first + (vectors - b) * S::width;
  }
};

// The cell's particles [begin, end) with weight, at most `capacity` from `from` on, by their slow
// coordinate (insertion sort: a cell holds a few): neighbors in that order reach nearly the same
// vectors. Returns how many; `from` moves past those looked at.
inline uint32_t weighted_by_slow_axis(const DensityCells& a, const float* slow, uint32_t& from, uint32_t end,
                                      uint32_t* order, uint32_t capacity) {
  uint32_t n = 0;
  for (; from < end && n < capacity; ++from) {
    if (a.weight[from] == 0.0f) continue;
    uint32_t k = n++;
    for (; k > 0 && slow[order[k - 1]] > slow[from]; --k) order[k] = order[k - 1];
    order[k] = from;
  }
  return n;
}

// Two particles per sweep over the candidates they reach (the candidates are loaded once for
// both, and the two chains overlap), paired by their slow coordinate so that they reach the same
// vectors.
template <bool kSolids, class Kernel>
void density_loop(const DensityCells& a, const Kernel& W) {
  using F = typename S::F;
  const F zero = S::zero();
  const auto finish = [&](uint32_t i, F fluid, F solid) {
    const float sum =
        (S::sum(S::fma(S::set1(a.m[i]), fluid, S::set1(a.rho0[i]) * solid)) + a.rho0[i] * a.wall[i]) * a.inv_lattice_sum;
    a.rho[i] = sum;
    a.p[i] = tait_pressure(sum, a.rho0[i], a.c[i], a.gamma[i]);
  };
  const float* slow = a.dimension == 3 ? a.z : a.y;
  const float* candidate_slow = a.dimension == 3 ? a.cz : a.cy;
  SlowAxisWindows windows;
  constexpr uint32_t kBatch = 32;
  uint32_t order[kBatch];
  for (uint32_t c = 0; c < a.cells.count; ++c) {
    const uint32_t first = a.cells.candidate_begin[c], last = a.cells.candidate_begin[c + 1];
    if constexpr (kSolids) windows.whole(first, last);
    else windows.compute(candidate_slow, first, last, a.h);
    for (uint32_t from = a.cells.cell_begin[c], end = a.cells.cell_begin[c + 1]; from < end;) {
      const uint32_t n = weighted_by_slow_axis(a, slow, from, end, order, kBatch);
      uint32_t q = 0;
      for (; S::width > 1 && q + 1 < n; q += 2) {
        const uint32_t i = order[q], j = order[q + 1];
        uint32_t begin_i, end_i, begin_j, end_j;
        windows.range(slow[i], begin_i, end_i);
        windows.range(slow[j], begin_j, end_j);
        const F xi = S::set1(a.x[i]), yi = S::set1(a.y[i]), zi = S::set1(a.z[i]);
        const F xj = S::set1(a.x[j]), yj = S::set1(a.y[j]), zj = S::set1(a.z[j]);
        F fluid_i = zero, solid_i = zero, fluid_j = zero, solid_j = zero;
        for (uint32_t k = std::min(begin_i, begin_j), stop = std::max(end_i, end_j); k < stop; k += S::width) {
          const F cx = S::load(a.cx + k), cy = S::load(a.cy + k), cz = S::load(a.cz + k);
          const F dxi = xi - cx, dyi = yi - cy, dzi = zi - cz;
          const F dxj = xj - cx, dyj = yj - cy, dzj = zj - cz;
          const F wi = W.value(S::fma(dzi, dzi, S::fma(dyi, dyi, dxi * dxi)));
          const F wj = W.value(S::fma(dzj, dzj, S::fma(dyj, dyj, dxj * dxj)));
          if constexpr (kSolids) {
            const auto is_fluid = S::gt(S::load(a.cweight + k), zero);
            const F volume = S::select(is_fluid, zero, S::load(a.cvolume + k));
            fluid_i = fluid_i + S::select(is_fluid, wi, zero);
            fluid_j = fluid_j + S::select(is_fluid, wj, zero);
            solid_i = S::fma(volume, wi, solid_i);
            solid_j = S::fma(volume, wj, solid_j);
          } else {
            fluid_i = fluid_i + wi;
            fluid_j = fluid_j + wj;
          }
        }
        finish(i, fluid_i, solid_i);
        finish(j, fluid_j, solid_j);
      }
      for (; q < n; ++q) {
        const uint32_t i = order[q];
        uint32_t begin, stop;
        windows.range(slow[i], begin, stop);
        F fluid = zero, solid = zero;
        density_sums<kSolids>(a, W, i, begin, stop, fluid, solid);
        finish(i, fluid, solid);
      }
    }
  }
}

// Non-uniform properties of the candidates: gathered once per cell (not once per particle of
// the cell) into buffers of kCellSlots (fluid_cells.hpp), or per particle in larger cells.

// The candidates' property values of slots [k, k + width): from the cell's buffer, by index,
// or the uniform value.
struct FromCell {
  const float* values;  // slot `first` at values[0]
  uint32_t first;
  typename S::F operator()(uint32_t k) const { return S::load(values + (k - first)); }
};
struct ByIndex {
  usph::PropertyView<float> property;
  const uint32_t* index;
  typename S::F operator()(uint32_t k) const {
    return property.uniform() ? S::set1(property.data[0]) : S::gather(property.data, index + k);
  }
};

inline void gather_cell(usph::PropertyView<float> property, const uint32_t* index, uint32_t first, uint32_t last,
                        float* out) {
  for (uint32_t k = first; k < last; ++k) out[k - first] = property.uniform() ? property.data[0] : property.data[index[k]];
}

// One particle's pressure and viscosity forces over the cell's candidates [first, last).
// kUniform: nu, alpha and c the same on every particle (the three sources are then unused);
// kArtificial: alpha is not 0 somewhere; kWall: the particle has walls in reach, so its
// pressure part is summed apart and extrapolated into them (extrapolate_into_walls);
// kNumberForm: the particle's fluid pairs take the number-density pressure force (Formulation);
// kSolids: some candidate may be a solid (else every particle is fluid: no Akinci terms, the same sums);
// kWallSide: the particle has hydrostatic walls in reach, whose pressure is interpolated from the fluid
// candidates on their side (wall_side_weight).
template <bool kUniform, bool kArtificial, bool kWall, bool kNumberForm = false, bool kSolids = true,
          bool kWallSide = false, class Kernel, class Nu, class Alpha, class Sound>
void force_particle(const ForceCells& a, const Kernel& W, uint32_t i, uint32_t first, uint32_t last, const Nu& nu_at,
                    const Alpha& alpha_at, const Sound& c_at) {
  using F = typename S::F;
  const F zero = S::zero(), half = S::set1(0.5f);
  const F eta2 = S::set1(a.eta2), laminar = S::set1(a.laminar_factor), h = S::set1(a.artificial_h);
  [[maybe_unused]] const float h2 = a.h * a.h;
  const float weight = a.weight[i];
  const float rho_i = a.rho[i];
  const float inv_rho_i = safe_inverse(rho_i);
  const F xi = S::set1(a.x[i]), yi = S::set1(a.y[i]), zi = S::set1(a.z[i]);
  const F vxi = S::set1(a.vx[i]), vyi = S::set1(a.vy[i]), vzi = S::set1(a.vz[i]);
  const F own_p = S::set1(a.p[i] * inv_rho_i * inv_rho_i), own_rho = S::set1(rho_i);
  [[maybe_unused]] F own_q = zero, inv_m_i = zero;  // kNumberForm: p_i / delta_i^2 and 1 / m_i
  if constexpr (kNumberForm) own_q = own_p * S::set1(a.m[i] * a.m[i]), inv_m_i = S::set1(safe_inverse(a.m[i]));
  const F own_nu = S::set1(a.nu[i]), own_alpha = S::set1(a.alpha[i]), own_c = S::set1(a.c[i]);
  // Solid candidates: Psi_j = rho0_i V_j pushes with the own pressure mirrored (p_j = p_i, as the
  // pair term of a fluid neighbor at the same pressure), holds by the own viscosity.
  const F rho0 = S::set1(a.rho0[i]), own_p2 = own_p + own_p;
  const F solid_viscous = S::set1(a.laminar_factor * a.nu[i] * inv_rho_i);
  F ax = zero, ay = zero, az = zero;
  [[maybe_unused]] F px = zero, py = zero, pz = zero;  // the pressure part (kWall)
  // kWallSide: the interpolation's sums, g, and grad V's direction n (toward the walls).
  [[maybe_unused]] F side_w = zero, side_p = zero, gx = zero, gy = zero, gz = zero, nx = zero, ny = zero, nz = zero;
  [[maybe_unused]] const F one = S::set1(1.0f), inv_side = S::set1(a.inv_wall_side);
  if constexpr (kWallSide) {
    gx = S::set1(a.body_x[i]), gy = S::set1(a.body_y[i]), gz = S::set1(a.body_z[i]);
    const float g2 = a.wall_gx[i] * a.wall_gx[i] + a.wall_gy[i] * a.wall_gy[i] + a.wall_gz[i] * a.wall_gz[i];
    const float inv = g2 > 0.0f ? 1.0f / std::sqrt(g2) : 0.0f;
    nx = S::set1(a.wall_gx[i] * inv), ny = S::set1(a.wall_gy[i] * inv), nz = S::set1(a.wall_gz[i] * inv);
  }
  for (uint32_t k = first; k < last; k += S::width) {
    const F dx = xi - S::load(a.cx + k), dy = yi - S::load(a.cy + k), dz = zi - S::load(a.cz + k);
    const F r2 = S::fma(dz, dz, S::fma(dy, dy, dx * dx));
    if (S::beyond(r2, h2)) continue;  // scalar only: far candidates add exactly 0
    const F gradient = W.gradient_factor(r2);
    const F dvx = vxi - S::load(a.cvx + k), dvy = vyi - S::load(a.cvy + k), dvz = vzi - S::load(a.cvz + k);
    const F vx = S::fma(dvz, dz, S::fma(dvy, dy, dvx * dx));
    const F mu = vx * S::rcp(r2 + eta2);
    const F mj = S::load(a.cm + k), rhoj = S::load(a.crho + k);
    const F inv_rhoj = S::select(S::gt(rhoj, zero), S::rcp(rhoj), zero);
    const F pj = S::load(a.cp + k) * inv_rhoj * inv_rhoj;
    const F rho_mean = half * (own_rho + rhoj);
    const F inv_rho_mean = S::select(S::gt(rho_mean, zero), S::rcp(rho_mean), zero);
    F nu_ij = own_nu;
    if constexpr (!kUniform) nu_ij = half * (own_nu + nu_at(k));
    // Fluid pair: pressure, Morris laminar viscosity with the mean density, Monaghan.
    F fluid;
    [[maybe_unused]] F number_pressure;  // -(p_i/delta_i^2 + p_j/delta_j^2) / m_i
    if constexpr (kNumberForm) {
      number_pressure = -(own_q + pj * mj * mj) * inv_m_i;
      fluid = S::fma(laminar * nu_ij * inv_rho_mean * mu, mj, number_pressure);
    } else {
      fluid = S::fma(laminar * nu_ij * inv_rho_mean, mu, -(own_p + pj)) * mj;
    }
    if constexpr (kArtificial) {
      F alpha_ij = own_alpha, c_ij = own_c;
      if constexpr (!kUniform) {
        alpha_ij = half * (own_alpha + alpha_at(k));
        c_ij = half * (own_c + c_at(k));
      }
      const F pi_ij = alpha_ij * c_ij * h * mu * inv_rho_mean;  // = -Pi_ij
      fluid = fluid + S::select(S::lt(vx, zero), mj * pi_ij, zero);
    }
    // Padding slots (weight 0, far away) add 0 either way: their gradient factor is 0.
    [[maybe_unused]] F psi = zero;
    [[maybe_unused]] typename S::M is_fluid{};
    F s = fluid;
    if constexpr (kSolids) {
      psi = rho0 * S::load(a.cvolume + k);
      const F solid = psi * S::fma(solid_viscous, mu, -own_p2);
      is_fluid = S::gt(S::load(a.cweight + k), zero);
      s = S::select(is_fluid, fluid, solid);
    }
    if constexpr (kWallSide) {  // wall_side_weight, the candidate's pressure carried to i by g
      const F farther = S::fma(nz, dz, S::fma(ny, dy, nx * dx));  // n . (x_i - x_j)
      F w = W.value(r2) * S::max(zero, S::min(one, S::fma(-farther, inv_side, one)));
      if constexpr (kSolids) w = S::select(is_fluid, w, zero);
      const F carried = S::fma(rhoj, S::fma(gz, dz, S::fma(gy, dy, gx * dx)), S::load(a.cp + k));  // p_j + rho_j g . (x_i - x_j)
      side_w = side_w + w;
      side_p = S::fma(w, carried, side_p);
    }
    s = s * gradient;
    ax = S::fma(s, dx, ax);
    ay = S::fma(s, dy, ay);
    az = S::fma(s, dz, az);
    if constexpr (kWall) {
      F fluid_pressure;
      if constexpr (kNumberForm) fluid_pressure = number_pressure;
      else fluid_pressure = -(own_p + pj) * mj;
      F pressure = fluid_pressure;
      if constexpr (kSolids) pressure = S::select(is_fluid, fluid_pressure, -(psi * own_p2));
      pressure = pressure * gradient;
      px = S::fma(pressure, dx, px);
      py = S::fma(pressure, dy, py);
      pz = S::fma(pressure, dz, pz);
    }
  }
  // Walls without particles: at the own pressure mirrored, or (kWallSide) p_i + p_w.
  float wall_p = 2.0f * a.p[i];
  if constexpr (kWallSide) wall_p = a.p[i] + wall_side_pressure(S::sum(side_w), S::sum(side_p), a.p[i]);
  const float wall = -a.rho0[i] * wall_p * inv_rho_i * inv_rho_i;
  float total[3] = {S::sum(ax) + wall * a.wall_gx[i], S::sum(ay) + wall * a.wall_gy[i], S::sum(az) + wall * a.wall_gz[i]};
  if constexpr (kWall) {
    float pressure[3] = {S::sum(px) + wall * a.wall_gx[i], S::sum(py) + wall * a.wall_gy[i],
                         S::sum(pz) + wall * a.wall_gz[i]};
    const float diagonal[3] = {a.wall_mxx[i], a.wall_myy[i], a.wall_mzz[i]};
    const float off[3] = {a.wall_mxy[i], a.wall_mxz[i], a.wall_myz[i]};
    for (unsigned k = 0; k < 3; ++k) total[k] = (total[k] - pressure[k]) * a.inv_gradient;  // the viscous part
    for (unsigned k = 0; k < 3; ++k) pressure[k] *= a.inv_gradient;
    extrapolate_into_walls(a.rho0[i] * a.inv_gradient * inv_rho_i, diagonal, off, a.dimension, pressure);
    a.ax[i] += weight * (total[0] + pressure[0]);
    a.ay[i] += weight * (total[1] + pressure[1]);
    a.az[i] += weight * (total[2] + pressure[2]);
    return;
  }
  const float scale = weight * a.inv_gradient;
  a.ax[i] += scale * total[0];
  a.ay[i] += scale * total[1];
  a.az[i] += scale * total[2];
}

// The walls' hydrostatic part of particle i (wall_pressure "hydrostatic").
[[gnu::noinline]] inline void add_hydrostatic_part(const ForceCells& a, uint32_t i) {
  const float diagonal[3] = {a.wall_mxx[i], a.wall_myy[i], a.wall_mzz[i]};
  const float off[3] = {a.wall_mxy[i], a.wall_mxz[i], a.wall_myz[i]};
  const float g[3] = {a.body_x[i], a.body_y[i], a.body_z[i]};
  float walls[3] = {0.0f, 0.0f, 0.0f};
  add_hydrostatic_walls(a.rho0[i] * a.inv_gradient * safe_inverse(a.rho[i]), diagonal, off, g, walls);
  a.ax[i] += a.weight[i] * walls[0];
  a.ay[i] += a.weight[i] * walls[1];
  a.az[i] += a.weight[i] * walls[2];
}

// force_particle for a particle with hydrostatic walls in reach: out of line, so the fluid-only
// loop compiles as before.
template <bool kUniform, bool kArtificial, bool kSolids, class Kernel, class Nu, class Alpha, class Sound>
[[gnu::noinline]] void force_hydrostatic_walls(const ForceCells& a, const Kernel& W, uint32_t i, uint32_t first,
                                               uint32_t last, const Nu& nu_at, const Alpha& alpha_at, const Sound& c_at) {
  force_particle<kUniform, kArtificial, false, false, kSolids, true>(a, W, i, first, last, nu_at, alpha_at, c_at);
  add_hydrostatic_part(a, i);
}

// force_particle in the number-density form (density_formulation "number").
template <bool kUniform, bool kArtificial, class Kernel, class Nu, class Alpha, class Sound>
[[gnu::noinline]] void force_one_number(const ForceCells& a, const Kernel& W, uint32_t i, uint32_t first, uint32_t last,
                                        const Nu& nu_at, const Alpha& alpha_at, const Sound& c_at) {
  const bool walls = a.wall_mxx[i] + a.wall_myy[i] + a.wall_mzz[i] > 0.0f;
  if (walls && !a.hydrostatic_walls) {
    force_particle<kUniform, kArtificial, true, true>(a, W, i, first, last, nu_at, alpha_at, c_at);
    return;
  }
  if (walls) {
    force_particle<kUniform, kArtificial, false, true, true, true>(a, W, i, first, last, nu_at, alpha_at, c_at);
    add_hydrostatic_part(a, i);
    return;
  }
  force_particle<kUniform, kArtificial, false, true>(a, W, i, first, last, nu_at, alpha_at, c_at);
}

// force_particle for particle i, with its pressure extrapolated into walls where it has any:
// along its own gradient, or hydrostatically (wall_pressure).
// kAnyNumber: some particle of the batch takes the number form (else none, as by default: the
// default path has no test per particle).
template <bool kUniform, bool kArtificial, bool kAnyNumber, bool kSolids, class Kernel, class Nu, class Alpha, class Sound>
[[gnu::always_inline]] inline void force_one(const ForceCells& a, const Kernel& W, uint32_t i, uint32_t first, uint32_t last, const Nu& nu_at,
                      const Alpha& alpha_at, const Sound& c_at) {
  if (kAnyNumber && number_form(a.formulation, i)) {
    force_one_number<kUniform, kArtificial>(a, W, i, first, last, nu_at, alpha_at, c_at);
    return;
  }
  const bool walls = a.wall_mxx[i] + a.wall_myy[i] + a.wall_mzz[i] > 0.0f;
  if (walls && !a.hydrostatic_walls) {
    force_particle<kUniform, kArtificial, true, false, kSolids>(a, W, i, first, last, nu_at, alpha_at, c_at);
    return;
  }
  if (walls) {
    force_hydrostatic_walls<kUniform, kArtificial, kSolids>(a, W, i, first, last, nu_at, alpha_at, c_at);
    return;
  }
  force_particle<kUniform, kArtificial, false, false, kSolids>(a, W, i, first, last, nu_at, alpha_at, c_at);
}

// Each particle over the vectors of candidates it reaches (SlowAxisWindows).
template <bool kUniform, bool kArtificial, bool kAnyNumber, bool kSolids, class Kernel>
void force_loop(const ForceCells& a, const Kernel& W) {
  alignas(64) float cell_nu[kUniform ? 1 : kCellSlots];
  alignas(64) float cell_alpha[kUniform || !kArtificial ? 1 : kCellSlots];
  alignas(64) float cell_c[kUniform || !kArtificial ? 1 : kCellSlots];
  const float* slow = a.dimension == 3 ? a.z : a.y;
  SlowAxisWindows windows;
  const auto each_particle = [&](uint32_t c, const auto& nu, const auto& alpha, const auto& sound) {
    for (uint32_t i = a.cells.cell_begin[c], end = a.cells.cell_begin[c + 1]; i < end; ++i) {
      if (a.weight[i] == 0.0f) continue;
      uint32_t begin, stop;
      windows.range(slow[i], begin, stop);
      force_one<kUniform, kArtificial, kAnyNumber, kSolids>(a, W, i, begin, stop, nu, alpha, sound);
    }
  };
  for (uint32_t c = 0; c < a.cells.count; ++c) {
    const uint32_t first = a.cells.candidate_begin[c], last = a.cells.candidate_begin[c + 1];
    if constexpr (kSolids) windows.whole(first, last);
    else windows.compute(a.dimension == 3 ? a.cz : a.cy, first, last, a.h);
    if (kUniform || last - first > std::min(a.gather_limit, kCellSlots)) {
      each_particle(c, ByIndex{a.nu, a.cindex}, ByIndex{a.alpha, a.cindex}, ByIndex{a.c, a.cindex});
      continue;
    }
    if constexpr (!kUniform) {
      gather_cell(a.nu, a.cindex, first, last, cell_nu);
      if constexpr (kArtificial) {
        gather_cell(a.alpha, a.cindex, first, last, cell_alpha);
        gather_cell(a.c, a.cindex, first, last, cell_c);
      }
      each_particle(c, FromCell{cell_nu, first}, FromCell{cell_alpha, first}, FromCell{cell_c, first});
    }
  }
}

template <bool kAnyNumber, bool kSolids, class Kernel>
void force_kernel_formulation(const ForceCells& a, const Kernel& W) {
  if (a.uniform) {
    if (a.artificial) force_loop<true, true, kAnyNumber, kSolids>(a, W);
    else force_loop<true, false, kAnyNumber, kSolids>(a, W);
  } else {
    if (a.artificial) force_loop<false, true, kAnyNumber, kSolids>(a, W);
    else force_loop<false, false, kAnyNumber, kSolids>(a, W);
  }
}

// Batches with number-form particles: out of line, so the default path compiles as before.
template <class Kernel>
[[gnu::noinline]] void force_kernel_any_number(const ForceCells& a, const Kernel& W) {
  force_kernel_formulation<true, true>(a, W);
}

template <class Kernel>
void force_kernel(const ForceCells& a, const Kernel& W) {
  const bool none = a.formulation.data == nullptr || (a.formulation.uniform() && a.formulation[0] != kNumber);
  // The fluid on every particle with one weight: every candidate is fluid (the common case, a
  // scene of one fluid with walls as volume maps).
  const bool all_fluid = a.weight.uniform() && a.weight[0] > 0.0f;
  if (!none) force_kernel_any_number(a, W);
  else if (all_fluid) force_kernel_formulation<false, false>(a, W);
  else force_kernel_formulation<false, true>(a, W);
}

// The fluid on every particle with one weight: every candidate is fluid (as in force_kernel).
template <class Kernel>
void density_kernel(const DensityCells& a, const Kernel& W) {
  if (a.weight.uniform() && a.weight[0] > 0.0f) density_loop<false>(a, W);
  else density_loop<true>(a, W);
}

inline void density_cells(const DensityCells& a) {
  if (a.kernel == USPH_KERNEL_WENDLAND_C2) density_kernel(a, simd_kernel(usph::WendlandC2Kernel(a.h, a.dimension)));
  else density_kernel(a, simd_kernel(usph::CubicSplineKernel(a.h, a.dimension)));
}

inline void force_cells(const ForceCells& a) {
  if (a.kernel == USPH_KERNEL_WENDLAND_C2) force_kernel(a, simd_kernel(usph::WendlandC2Kernel(a.h, a.dimension)));
  else force_kernel(a, simd_kernel(usph::CubicSplineKernel(a.h, a.dimension)));
}
