// dfsph's sums over a cell's packed candidates, written once for a SIMD backend S
// (usph/simd.hpp) and included once per backend (dfsph_cells.hpp). Each function sums what one
// particle needs over the candidates [first, last), S::width at a time and branch free: the
// candidates hold the particle itself (whose gradient is 0 and whose kernel value counts, as
// in the neighbor-list path's W(0)) and padding beyond the support, which the kernels weigh 0.

#include <usph/kernels_simd.inc>

template <class F>
struct Lanes3 {
  F x, y, z;
};

// Calls body(kernel) with the vector form of the pass's kernel.
template <class Body>
[[gnu::always_inline]] inline void with_simd_kernel(const KernelSpec& k, const Body& body) {
  if (k.type == USPH_KERNEL_WENDLAND_C2) body(simd_kernel(usph::WendlandC2Kernel(k.h, k.dimension)));
  else body(simd_kernel(usph::CubicSplineKernel(k.h, k.dimension)));
}

inline void density_sums(const Candidates& c, const KernelSpec& spec, uint32_t first, uint32_t last, const float* xi,
                         DensitySums& out) {
  using F = typename S::F;
  with_simd_kernel(spec, [&](const auto& W) {
    const F zero = S::zero();
    const F px = S::set1(xi[0]), py = S::set1(xi[1]), pz = S::set1(xi[2]);
    F fluid = zero, solid = zero;
    F mgx = zero, mgy = zero, mgz = zero, gx = zero, gy = zero, gz = zero, sgx = zero, sgy = zero, sgz = zero;
    F squares = zero;
    for (uint32_t k = first; k < last; k += S::width) {
      const F dx = px - S::load(c.x + k), dy = py - S::load(c.y + k), dz = pz - S::load(c.z + k);
      const F r2 = S::fma(dz, dz, S::fma(dy, dy, dx * dx));
      const Distance d = distance_of(r2, W.inv_h, W.h);
      const F w = W.value_q(d.q), g = W.gradient_factor_q(d.q, d.inverse_q);
      const F ex = dx * g, ey = dy * g, ez = dz * g;
      const auto is_fluid = S::gt(S::load(c.weight + k), zero);
      const F fluid_one = S::select(is_fluid, S::set1(1.0f), zero);
      const F mass = S::select(is_fluid, S::load(c.mass + k), zero);
      const F volume = S::select(is_fluid, zero, S::load(c.volume + k));
      fluid = S::fma(fluid_one, w, fluid);
      solid = S::fma(volume, w, solid);
      mgx = S::fma(mass, ex, mgx), mgy = S::fma(mass, ey, mgy), mgz = S::fma(mass, ez, mgz);
      const F fx = fluid_one * ex, fy = fluid_one * ey, fz = fluid_one * ez;
      gx = gx + fx, gy = gy + fy, gz = gz + fz;
      sgx = S::fma(volume, ex, sgx), sgy = S::fma(volume, ey, sgy), sgz = S::fma(volume, ez, sgz);
      const F bxx = S::load(c.bxx + k), byy = S::load(c.byy + k), bzz = S::load(c.bzz + k);
      const F bxy = S::load(c.bxy + k), bxz = S::load(c.bxz + k), byz = S::load(c.byz + k);
      const F bx = S::fma(bxz, ez, S::fma(bxy, ey, bxx * ex)), by = S::fma(byz, ez, S::fma(byy, ey, bxy * ex)),
              bz = S::fma(bzz, ez, S::fma(byz, ey, bxz * ex));
      squares = S::fma(fz, bz, S::fma(fy, by, S::fma(fx, bx, squares)));
    }
    out.fluid = S::sum(fluid), out.solid = S::sum(solid);
    out.mass_gradient[0] = S::sum(mgx), out.mass_gradient[1] = S::sum(mgy), out.mass_gradient[2] = S::sum(mgz);
    out.gradient[0] = S::sum(gx), out.gradient[1] = S::sum(gy), out.gradient[2] = S::sum(gz);
    out.solid_gradient[0] = S::sum(sgx), out.solid_gradient[1] = S::sum(sgy), out.solid_gradient[2] = S::sum(sgz);
    out.squares = S::sum(squares);
  });
}

// sum over fluid candidates of (v_i - v_j) . grad W (v_j from the round's velocities), and over
// solids of V_j (v_i - v_j) . grad W (v_j their own velocities).
inline void rate_sums(const Candidates& c, const KernelSpec& spec, uint32_t first, uint32_t last, const float* xi,
                      const float* vi, float& fluid_sum, float& solid_sum) {
  using F = typename S::F;
  with_simd_kernel(spec, [&](const auto& W) {
    const F zero = S::zero();
    const F px = S::set1(xi[0]), py = S::set1(xi[1]), pz = S::set1(xi[2]);
    const F ux = S::set1(vi[0]), uy = S::set1(vi[1]), uz = S::set1(vi[2]);
    F fluid = zero, solid = zero;
    for (uint32_t k = first; k < last; k += S::width) {
      const F dx = px - S::load(c.x + k), dy = py - S::load(c.y + k), dz = pz - S::load(c.z + k);
      const F r2 = S::fma(dz, dz, S::fma(dy, dy, dx * dx));
      const F g = W.gradient_factor(r2);
      const auto is_fluid = S::gt(S::load(c.weight + k), zero);
      const F wx = S::select(is_fluid, S::load(c.sx + k), S::load(c.vx + k));
      const F wy = S::select(is_fluid, S::load(c.sy + k), S::load(c.vy + k));
      const F wz = S::select(is_fluid, S::load(c.sz + k), S::load(c.vz + k));
      const F rate = S::fma(uz - wz, dz, S::fma(uy - wy, dy, (ux - wx) * dx)) * g;
      fluid = fluid + S::select(is_fluid, rate, zero);
      solid = S::fma(S::select(is_fluid, zero, S::load(c.volume + k)), rate, solid);
    }
    fluid_sum = S::sum(fluid), solid_sum = S::sum(solid);
  });
}

// sum_j s_j grad W, s_j = m_j (k_i + k_j) over fluid candidates, mirrored V_j over solids.
inline void push_sums(const Candidates& c, const KernelSpec& spec, uint32_t first, uint32_t last, const float* xi,
                      float ki, float mirrored, float* push) {
  using F = typename S::F;
  with_simd_kernel(spec, [&](const auto& W) {
    const F zero = S::zero(), own = S::set1(ki), wall = S::set1(mirrored);
    const F px = S::set1(xi[0]), py = S::set1(xi[1]), pz = S::set1(xi[2]);
    F ax = zero, ay = zero, az = zero;
    for (uint32_t k = first; k < last; k += S::width) {
      const F dx = px - S::load(c.x + k), dy = py - S::load(c.y + k), dz = pz - S::load(c.z + k);
      const F r2 = S::fma(dz, dz, S::fma(dy, dy, dx * dx));
      const auto is_fluid = S::gt(S::load(c.weight + k), zero);
      const F s = S::select(is_fluid, S::load(c.mass + k) * (own + S::load(c.stiffness + k)), wall * S::load(c.volume + k)) *
                  W.gradient_factor(r2);
      ax = S::fma(s, dx, ax), ay = S::fma(s, dy, ay), az = S::fma(s, dz, az);
    }
    push[0] = S::sum(ax), push[1] = S::sum(ay), push[2] = S::sum(az);
  });
}

// The laminar (Morris) sum of one particle with a viscosity nu the same on every particle:
// fluid pairs nu m_j 2 / (rho_i + rho_j), solids nu rho0_i V_j / rho_i, each times
// (v_i - v_j) . x_ij / (r^2 + eta^2) grad W (the caller multiplies by the laminar factor).
inline void laminar_sums(const Candidates& c, const KernelSpec& spec, uint32_t first, uint32_t last, const float* xi,
                         const float* vi, float rho_i, float rho0_i, float eta2, float* a) {
  using F = typename S::F;
  with_simd_kernel(spec, [&](const auto& W) {
    const F zero = S::zero(), two = S::set1(2.0f), own_rho = S::set1(rho_i), e2 = S::set1(eta2);
    const F solid_scale = S::set1(rho0_i / rho_i);
    const F px = S::set1(xi[0]), py = S::set1(xi[1]), pz = S::set1(xi[2]);
    const F ux = S::set1(vi[0]), uy = S::set1(vi[1]), uz = S::set1(vi[2]);
    F ax = zero, ay = zero, az = zero;
    for (uint32_t k = first; k < last; k += S::width) {
      const F dx = px - S::load(c.x + k), dy = py - S::load(c.y + k), dz = pz - S::load(c.z + k);
      const F r2 = S::fma(dz, dz, S::fma(dy, dy, dx * dx));
      const F dvx = ux - S::load(c.vx + k), dvy = uy - S::load(c.vy + k), dvz = uz - S::load(c.vz + k);
      const F mu = S::fma(dvz, dz, S::fma(dvy, dy, dvx * dx)) / (r2 + e2);
      const auto is_fluid = S::gt(S::load(c.weight + k), zero);
      const F fluid = S::load(c.mass + k) * two / (own_rho + S::load(c.density + k));
      const F s = S::select(is_fluid, fluid, solid_scale * S::load(c.volume + k)) * mu * W.gradient_factor(r2);
      ax = S::fma(s, dx, ax), ay = S::fma(s, dy, ay), az = S::fma(s, dz, az);
    }
    a[0] = S::sum(ax), a[1] = S::sum(ay), a[2] = S::sum(az);
  });
}
