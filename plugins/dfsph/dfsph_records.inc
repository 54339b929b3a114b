// dfsph's loops over neighbor lists and their records (dfsph_records.hpp), written once and
// compiled per SIMD backend S (usph/simd_paths.inc) for its instruction set: the density pass's
// kernel terms, S::width at a time, and the records' sums, on four lanes (128 bits) that the AVX2
// and AVX-512 builds encode with VEX and fused multiply-adds. No include guard, by design.

#include <usph/kernels_simd.inc>

// W and (dW/dr) / r of `count` squared distances (a multiple of S::width: the caller pads), both 0
// beyond the support: the density pass's kernel terms over a neighbor list.
inline void kernel_terms(const KernelSpec& spec, const float* r2, uint32_t count, float* value, float* gradient) {
  const auto run = [&](const auto& W) {
    for (uint32_t k = 0; k < count; k += S::width) {
      const Distance d = distance_of(S::loadu(r2 + k), W.inv_h, W.h);
      S::store(value + k, W.value_q(d.q));
      S::store(gradient + k, W.gradient_factor_q(d.q, d.inverse_q));
    }
  };
  if (spec.type == USPH_KERNEL_WENDLAND_C2) run(simd_kernel(usph::WendlandC2Kernel(spec.h, spec.dimension)));
  else run(simd_kernel(usph::CubicSplineKernel(spec.h, spec.dimension)));
}

// Four lanes, as one 128-bit register on every target GCC and clang compile for.
typedef float Lanes __attribute__((vector_size(16)));

inline Lanes load_lanes(const float* p) {
  Lanes v;
  std::memcpy(&v, p, sizeof v);
  return v;
}


// The density pass's sums over particle i's neighbor list [list, list + count), with m_i and
// rho0_i, and its records (c = m_i (dW/dr)/r for this fluid's neighbors, 0 for the rest) when
// `records` is not null. The kernel terms come S::width at a time, a chunk of the list after
// another. Where every neighbor is of this fluid and none has walls in reach (B = I: the
// particles more than a support from the walls, most of them) the sums are vector sums too;
// elsewhere they run in list order, term by term.
inline void density_neighbors(const DensityNeighbors& in, uint32_t i, const uint32_t* list, uint32_t count, float mi,
                              float r0, float* records, DensitySums& out) {
  constexpr uint32_t kChunk = 128, kPad = 16;
  alignas(64) float dx[kChunk + kPad], dy[kChunk + kPad], dz[kChunk + kPad], r2[kChunk + kPad], w[kChunk + kPad],
      g[kChunk + kPad];
  alignas(64) uint32_t index[kChunk + kPad];
  const float beyond = 4.0f * in.kernel.h * in.kernel.h;  // pads the vector loop
  const float xi = in.position.x[i], yi = in.position.y[i], zi = in.position.z[i];
  const bool all_fluid = in.weight_stride == 0 && in.weight[0] > 0.0f;
  // Sums in locals, written out once: `out` may alias the records, which would keep them in memory.
  float fluid = in.own_value, solid = 0.0f, squares = 0.0f;
  usph::Vec3 gradient, solid_gradient, own_push;
  uint32_t solids = 0;
  for (uint32_t first = 0; first < count; first += kChunk) {
    const uint32_t n = std::min(kChunk, count - first);
    int32_t walled = 0;
    for (uint32_t k = 0; k < n; ++k) {
      const uint32_t j = list[first + k];
      index[k] = j;
      walled |= in.walled[j];
      dx[k] = xi - in.position.x[j], dy[k] = yi - in.position.y[j], dz[k] = zi - in.position.z[j];
      r2[k] = dx[k] * dx[k] + dy[k] * dy[k] + dz[k] * dz[k];
    }
    const uint32_t padded = (n + kPad - 1) / kPad * kPad;
    for (uint32_t k = n; k < padded; ++k) r2[k] = beyond, dx[k] = dy[k] = dz[k] = 0.0f, index[k] = i;
    kernel_terms(in.kernel, r2, padded, w, g);
    if (all_fluid && walled == 0) {
      if (records)
        for (uint32_t k = 0; k < n; ++k) records[first + k] = mi * g[k];
      using F = typename S::F;
      F sum_w = S::zero(), gx = sum_w, gy = sum_w, gz = sum_w, px = sum_w, py = sum_w, pz = sum_w, sq = sum_w;
      for (uint32_t k = 0; k < padded; k += S::width) {  // padding: w = g = 0
        const F gk = S::load(g + k);
        const F ax = S::load(dx + k) * gk, ay = S::load(dy + k) * gk, az = S::load(dz + k) * gk;
        const F mj = S::gather(in.mass, index + k);
        sum_w = sum_w + S::load(w + k);
        gx = gx + ax, gy = gy + ay, gz = gz + az;
        px = S::fma(ax, mj, px), py = S::fma(ay, mj, py), pz = S::fma(az, mj, pz);
        sq = S::fma(ax, ax, S::fma(ay, ay, S::fma(az, az, sq)));
      }
      fluid += S::sum(sum_w), squares += S::sum(sq);
      gradient = gradient + usph::Vec3(S::sum(gx), S::sum(gy), S::sum(gz));
      own_push = own_push + usph::Vec3(S::sum(px), S::sum(py), S::sum(pz));
      continue;
    }
    for (uint32_t k = 0; k < n; ++k) {
      const uint32_t j = index[k];
      const bool is_fluid = in.weight[j * in.weight_stride] > 0.0f;
      if (records) records[first + k] = is_fluid ? mi * g[k] : 0.0f;
      if (w[k] == 0.0f) continue;  // beyond the support
      const usph::Vec3 gj(dx[k] * g[k], dy[k] * g[k], dz[k] * g[k]);
      if (is_fluid) {
        fluid += w[k];
        gradient = gradient + gj;
        own_push = own_push + gj * in.mass[j];
        if (in.walled[j]) {
          const usph::Vec3 d = in.diagonal[j], c = in.cross[j];
          squares += gj.x * (d.x * gj.x + c.x * gj.y + c.y * gj.z) + gj.y * (c.x * gj.x + d.y * gj.y + c.z * gj.z) +
                     gj.z * (c.y * gj.x + c.z * gj.y + d.z * gj.z);
        } else {
          squares += gj.squared_norm();
        }
      } else {
        solid += in.volume[j] * w[k];
        solid_gradient = solid_gradient + gj * in.volume[j];
        own_push = own_push + gj * (2.0f * r0 * in.volume[j]);
        ++solids;
      }
    }
  }
  out.fluid = fluid, out.solid = solid, out.squares = squares;
  out.gradient = gradient, out.solid_gradient = solid_gradient, out.own_push = own_push, out.solids = solids;
}

// sum_k c_k (x_i - x_j) . (u_i - u_j) over the records [0, count): sum over this fluid's neighbors
// of m_i grad W . (u_i - u_j), the difference taken per pair (a sum of u_j alone, subtracted from
// u_i times the sum of gradients, would lose the rate to round-off in a fast, uniform flow).
// Four sums in flight: one chain of dependent adds would bound the loop by the adder's latency.
inline float gradient_dot(const float* records, const uint32_t* neighbors, uint32_t count, const Rows& rows, uint32_t i) {
  const Lanes xi = load_lanes(rows.position_mass + 4u * std::size_t(i));
  const Lanes ui = load_lanes(rows.velocity + 4u * std::size_t(i));
  Lanes a0 = {0, 0, 0, 0}, a1 = a0, a2 = a0, a3 = a0;
  const auto term = [&](uint32_t k) {
    const std::size_t j = neighbors[k];
    return (xi - load_lanes(rows.position_mass + 4u * j)) * (ui - load_lanes(rows.velocity + 4u * j)) * records[k];
  };
  uint32_t k = 0;
  for (; k + 4 <= count; k += 4) a0 += term(k), a1 += term(k + 1), a2 += term(k + 2), a3 += term(k + 3);
  for (; k < count; ++k) a0 += term(k);
  const Lanes t = (a0 + a1) + (a2 + a3);  // lane 3 is (m_i - m_j) * 0
  return t[0] + t[1] + t[2];
}

// sum_k c_k q_j (x_i - x_j) over the records, q = m k by particle: m_i times the fluid part of
// sum m_j k_j grad W.
inline usph::Vec3 stiffness_push(const float* records, const uint32_t* neighbors, uint32_t count, const Rows& rows,
                                 uint32_t i, const float* mass_stiffness) {
  const Lanes xi = load_lanes(rows.position_mass + 4u * std::size_t(i));
  Lanes a0 = {0, 0, 0, 0}, a1 = a0, a2 = a0, a3 = a0;
  const auto term = [&](uint32_t k) {
    const std::size_t j = neighbors[k];
    return (xi - load_lanes(rows.position_mass + 4u * j)) * (records[k] * mass_stiffness[j]);
  };
  uint32_t k = 0;
  for (; k + 4 <= count; k += 4) a0 += term(k), a1 += term(k + 1), a2 += term(k + 2), a3 += term(k + 3);
  for (; k < count; ++k) a0 += term(k);
  const Lanes t = (a0 + a1) + (a2 + a3);
  return {t[0], t[1], t[2]};
}

// gradient_dot of each particle of [begin, end) with weight and records: out[i - begin].
inline void gradient_dots(const RecordBatch& b, uint32_t begin, uint32_t end, float* out) {
  for (uint32_t i = begin; i < end; ++i) {
    const int32_t first = b.start[i];
    if (first == kNoRecords || b.weight[i * b.weight_stride] == 0.0f) continue;
    const uint32_t at = b.offsets[i];
    out[i - begin] = gradient_dot(b.pool + first, b.neighbors + at, b.offsets[i + 1] - at, b.rows, i);
  }
}

// stiffness_push of each particle of [begin, end) with weight and records: out[3 (i - begin) ..].
inline void stiffness_pushes(const RecordBatch& b, uint32_t begin, uint32_t end, const float* mass_stiffness,
                             float* out) {
  for (uint32_t i = begin; i < end; ++i) {
    const int32_t first = b.start[i];
    if (first == kNoRecords || b.weight[i * b.weight_stride] == 0.0f) continue;
    const uint32_t at = b.offsets[i];
    const usph::Vec3 push =
        stiffness_push(b.pool + first, b.neighbors + at, b.offsets[i + 1] - at, b.rows, i, mass_stiffness);
    float* o = out + 3 * std::size_t(i - begin);
    o[0] = push.x, o[1] = push.y, o[2] = push.z;
  }
}

// sum_k (nu_i + nu_j) m_j / (rho_i + rho_j) (v_i - v_j) . x_ij / (r^2 + eta^2) c_k x_ij over the
// records, x_ij = x_i - x_j: m_i times the fluid part of the Morris sum (the caller scales by the
// lattice's laminar factor).
inline usph::Vec3 laminar(const float* records, const uint32_t* neighbors, uint32_t count, const Rows& rows, uint32_t i,
                          const Laminar& l) {
  const float* xi = rows.position_mass + 4u * std::size_t(i);
  const usph::Vec3ReadView& v = l.velocity;
  const float vx = v.x[i], vy = v.y[i], vz = v.z[i], rho_i = l.density[i], nu_i = l.nu[i * l.nu_stride];
  float ax = 0.0f, ay = 0.0f, az = 0.0f;
  for (uint32_t k = 0; k < count; ++k) {
    const uint32_t j = neighbors[k];
    const float* xj = rows.position_mass + 4u * std::size_t(j);
    const float dx = xi[0] - xj[0], dy = xi[1] - xj[1], dz = xi[2] - xj[2];
    const float r2 = dx * dx + dy * dy + dz * dz;
    const float approach = (vx - v.x[j]) * dx + (vy - v.y[j]) * dy + (vz - v.z[j]) * dz;
    const float s = records[k] * (nu_i + l.nu[j * l.nu_stride]) * xj[3] * approach /
                    ((r2 + l.eta2) * (rho_i + l.density[j]));
    ax += s * dx, ay += s * dy, az += s * dz;
  }
  return {ax, ay, az};
}
