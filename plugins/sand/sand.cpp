// sand: sand as a fluid — frictional (Drucker–Prager) stress where it shears, a stiff stored
// stress (rigid in the limit) where it does not.
//
// Method: Zhu & Bridson 2005, "Animating sand as a fluid", in the SPH form of Lenaerts & Dutré
// 2009, "Mixing fluids and granular materials": sand is a fluid (its pressure keeps it
// incompressible: the `fluid` behavior on the same particles, whose `pressure` and `density` this
// behavior reads) plus a deviatoric stress s bounded by the Drucker–Prager yield condition
//   sqrt(J2) = sqrt(s:s / 2) <= Y = p tan(phi) + c
// (phi the angle of internal friction, c the cohesion, p the confining pressure below): Coulomb's
// friction tau <= c + sigma_n tan(phi) on the planes the sand slides along (the yield section below
// says why those, and why not Mohr–Coulomb's p sin(phi) + c cos(phi)). Where the sand shears, s
// sits on the yield surface along the strain rate: Zhu & Bridson's frictional stress. A
// cohesionless slope then stands at most at phi. Where the stress that stops
// the shearing lies inside the surface, the sand does not shear: Zhu & Bridson project the velocity
// of each connected rigid region onto a rigid motion; Lenaerts & Dutré apply per particle the
// stress that cancels its strain rate in one step, s = -rho D h^2 / dt.
//
// Why a stored stress as well: Lenaerts & Dutré's rigid stress is a viscosity h^2 / dt, past the
// explicit stability limit; below it a loaded region creeps at D = tau / (rho nu), so a heap
// flattens and a silo settles for ever. And Zhu & Bridson's projection alone locks: a region
// whose velocities are made rigid has no strain rate left to decide that it should yield. So the
// rigid part is the elastic predictor of an elastic–perfectly-plastic model (as Bui et al. 2008 do for soils
// in SPH): ds/dt = 2 G D' + Omega s - s Omega (Jaumann rate; G = rho0 shear_wave_speed^2), returned
// to the yield surface where it is outside. A slope or a silo then holds by its stored stress with
// no strain rate at all — it does not creep. Per particle, the unyielded stress also carries a
// viscous part 2 rho0 nu D', nu = 0.2 shear_wave_speed h — Lenaerts & Dutré's rigid stress at a
// viscosity the explicit step carries — which damps the stored stress's shear waves.
// `shear_wave_speed` is numerical, like the fluid's speed of sound: stiffer is closer to rigid
// (the elastic strain at yield is Y / G) and takes smaller steps.
//
// The yield: the sand's flow rule here scales the deviator only (s along D', no dilatancy, psi =
// 0), so it slides along the planes of greatest shear, where the normal stress is p and the shear
// sqrt(J2) (the Mohr circle's top). Coulomb's friction on those planes is sqrt(J2) <= p tan(phi) +
// c. Mohr–Coulomb's circle condition sqrt(J2) <= p sin(phi) + c cos(phi) (Drucker–Prager matched to
// it in plane strain, alpha = sin(phi) / 3 with I1 = 3p) bounds the friction on the plane at 45 -
// phi / 2 from the major stress, which is where an associated (dilatant, psi = phi) flow slides;
// with psi = 0 the sliding planes carry only tan(phi*) = sin(phi) (Davis 1968: tan(phi*) = sin(phi)
// cos(psi) / (1 - sin(phi) sin(psi))), and that was the angle of repose this behavior gave with
// it: atan(sin 32) = 27.9 degrees, atan(sin 25) = 22.9 (measured 28.6-29.7 and 22.2 — the lost
// 3 degrees). With tan(phi) the stress ratio of steady shear flow is tan(phi), as in granular
// rheology (GDR MiDi 2004; Jop, Forterre & Pouliquen 2006: |tau| = sqrt(J2) <= mu_s p with mu_s
// = tan of the angle at which flow stops). The same rule holds in 3D, where sqrt(J2) is the shear
// stress of simple shear.
//
// The confining pressure is the kernel mean over the particle and its sand neighbors of the pair
// pressure (p_i + p_j) / 2, the pressure a pair transmits in the fluid's momentum equation. In the
// sand, where p varies linearly, it is p_i. At a free surface the summation density of the first
// layer is deficient and the fluid's pressure 0 there, so with p_i alone a skin a layer thick has
// no friction and runs off every slope (a poured heap ends at 26 degrees for phi = 32, still
// creeping); the pair mean gives the skin half the mean pressure of the layers it rests on, which
// carry its weight. Rules tried instead (heap of scenes/sand_pile, column of scenes/sand_column,
// spacing 0.005, with tan(phi)): the larger of p_i and half the kernel mean of p (this behavior's
// earlier calibrated rule) gives 35.5 degrees and a run-out of 2.1, below the band; walls counted
// in the pair mean at the mirrored p_i give lopsided heaps (36.7 and 28.9 degrees; 29.2 at spacing
// 0.004) and a column that has not stopped; pairs weighted by V_j |grad W_ij| (no self term) 33.9
// degrees at 0.005 but 28.6 at 0.004; with sin(phi) the pair mean gave 26 degrees and a run-out of
// 3.4, the calibrated rule 28.6 and 2.7. With the pair mean and tan(phi) a heap of phi = 32 stands
// at 30-33.5 degrees (30.2 and 30.7 at spacings 0.005 and 0.004; 33.3 with the spout 1 cm aside or
// pouring at 0.45 m/s instead of 0.5): the last avalanches stop a little below the static angle,
// often more on one flank than the other; the remaining deficit is the skin, thinner at finer spacing.
// (Measured before the velocity gradient was made exact at surfaces, below; with it: 31.9 and 30.8
// degrees, 24.8 for phi = 25, run-outs 2.67 and 2.80.)
//
// Rigid regions (`rigid_regions`, 0 by default; Zhu & Bridson's projection): the sand that holds
// (does not yield in the stress pass) and touches other held sand within a support radius forms
// regions the engine finds each step (ABI 1.4 connected pieces), and each region's velocities are
// projected onto its rigid motion — momentum and angular momentum kept, deformation dropped — in
// FORCE, before the forces read the velocities. The stress pass, at the start of the next step,
// still sees the strain rate the last step's forces gave, so the stored stress builds and a
// region can yield: the projection damps a held region's internal motion instead of replacing its
// stress. Measured with it: a silo settles to 0.016 spacings of motion in a second (0.076
// without); heaps stand at 31.1 degrees at spacing 0.005, 28.3 at 0.004 (below the 30-35 band)
// and 25.1 for phi = 25; column run-outs 2.68 and 2.78.
//
//   reset (STATE, on weight rise): a particle that becomes sand starts with no stored stress.
//   stress (STATE, neighbors): velocity gradient L = G B^-1, G = sum_j V_j (v_j - v_i) (x) grad W_ij
//     (walls at rest included, so sand sticks to them: a rough floor; volume-map walls through
//     wall_gradient), B = sum_j V_j (x_j - x_i) (x) grad W_ij plus the walls' moment (Bonet & Lok
//     1999: exact for any linear velocity field, at free surfaces too, so a clump turning rigidly
//     has no strain rate); the elastic predictor and viscous part, returned to the yield surface.
//     `sand_shearing` is 1 where the sand yields (flows), 0 where it holds; `sand_holds` 1 where
//     it holds and rigid_regions is on.
//   force (FORCE, neighbors): a_i = w_i sum_j m_j (s_i / rho_i^2 + s_j / rho_j^2) grad W_ij / G
//     over sand neighbors; a fixed neighbor (a wall) mirrors s_i (as the fluid mirrors its
//     pressure), so walls carry the sand's shear — the floor's friction is the sand's own; a moving
//     neighbor that is not sand (water) carries no deviatoric stress.
//   rigid (FORCE, cluster over the connected pieces of sand_holds): v += w r (V + omega x (x - c) - v)
//     with the region's centre c, V = P / M, omega = I^-1 L (w the weight, r rigid_regions).
//
// Weights: the force is the particle's weight times the full term (weight-linear), so a particle
// half sand, half water gets half the frictional stress and otherwise flows as the fluid; it
// takes half of its region's rigid motion and keeps half of its own velocity. The
// stored stress is weight-free. The deviator is taken in the scene's dimension.
//
// The fluid on sand wants artificial_viscosity 0.1 (as in Bui et al. 2008): at the fluid's 0.02 a
// silo of settled sand rings up to 0.3 m/s within a second.
//
// Limits: the pressure's rounding is amplified by the stiffness (G, and a yield that follows the
// Tait pressure): with fluid loaded, `usph conform`'s state.follows_resort sees re-sorted runs
// differ by more than its 1e-6 (its checks pass with a given pressure field). No dilatancy, no
// rate dependence (mu(I)); no friction against rigid or elastic bodies
// (only fixed particles and volume-map walls mirror the stress); neighbor lists (not for periodic
// scenes). Pressure comes from the fluid: sand alone has p = 0, and only its cohesion holds it.
#include <usph/inertia.hpp>
#include <usph/kernels.hpp>
#include <usph/sdk.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>
#include <span>

namespace {

constexpr const char* kStress = "sand_stress";        // floats[6]: xx yy zz xy xz yz, Pa
constexpr const char* kElastic = "sand_elastic_stress";  // floats[6]: its stored part
constexpr const char* kShearing = "sand_shearing";    // float: 1 on the yield surface
constexpr const char* kHolds = "sand_holds";          // int: 1 where rigid regions join it
constexpr const char* kRegion = "sand_region";        // int: its held region (the engine labels it)
constexpr const char* kDensity = "density";           // the fluid's
constexpr const char* kPressure = "pressure";         // the fluid's
constexpr const char* kFriction = "friction_angle";
constexpr const char* kCohesion = "cohesion";
constexpr const char* kShearWaveSpeed = "shear_wave_speed";
constexpr const char* kRigidRegions = "rigid_regions";
// The rigidity viscosity, nu = kRigidity c_shear h: damps the stored stress's shear waves (a
// damping ratio of 2 pi kRigidity at a wavelength of two spacings) within the step the shear
// wave speed allows (the explicit viscous bound 0.125 (h/2)^2 / nu is 1.5 times that step).
constexpr float kRigidity = 0.2f;

using Mat3 = std::array<std::array<float, 3>, 3>;

// Sums over neighbors are kept in double: their terms cancel (on a lattice, exactly), and in float
// the rounding would depend on the neighbors' order, which changes at every re-sort.
struct Sum3 {
  double x = 0, y = 0, z = 0;
  void add(double s, usph::Vec3 v) { x += s * v.x, y += s * v.y, z += s * v.z; }
  usph::Vec3 times(double s) const { return {float(x * s), float(y * s), float(z * s)}; }
};

Mat3 unpack(const float* s) {
  return {{{s[0], s[3], s[4]}, {s[3], s[1], s[5]}, {s[4], s[5], s[2]}}};
}
void pack(const Mat3& m, float* s) {
  s[0] = m[0][0], s[1] = m[1][1], s[2] = m[2][2], s[3] = m[0][1], s[4] = m[0][2], s[5] = m[1][2];
}

// The fluid's density where it runs; the rest density m / V where it does not.
float density_of(float rho, float m, float volume) { return rho > 0.0f ? rho : m / volume; }

// ---- pass "reset" ----------------------------------------------------------------------------

void reset(const usph::Pass& pass) {
  const auto elastic = pass.write_floats(kElastic);
  const auto acting = pass.write_floats(kStress);
  for (uint32_t i = pass.begin(); i < pass.end(); ++i)
    if (pass.rose(i)) std::fill_n(elastic[i], 6, 0.0f), std::fill_n(acting[i], 6, 0.0f);
}

// ---- pass "stress" ---------------------------------------------------------------------------

// The walls' moment M = sum_b V_b grad W (x_b - x)^T (shared fields; symmetric).
struct WallMoment {
  usph::Vec3 diagonal, cross;  // xx yy zz; xy xz yz
};

// B^-1 in the scene's dimension, or nothing when B is far from invertible (a particle with a
// handful of neighbors): det B below 2% of the rest lattice's, which a corner of a free block
// (1/16 in 2D) still passes.
bool invert(Mat3& B, uint32_t dimension, double lattice) {
  if (dimension == 2) {
    const double det = double(B[0][0]) * B[1][1] - double(B[0][1]) * B[1][0];
    if (!(det > 0.02 * lattice * lattice)) return false;
    const float a = B[0][0], b = B[0][1], c = B[1][0], d = B[1][1];
    B = {{{float(d / det), float(-b / det), 0.0f}, {float(-c / det), float(a / det), 0.0f}, {0.0f, 0.0f, 0.0f}}};
    return true;
  }
  const double det = double(B[0][0]) * (double(B[1][1]) * B[2][2] - double(B[1][2]) * B[2][1]) -
                     double(B[0][1]) * (double(B[1][0]) * B[2][2] - double(B[1][2]) * B[2][0]) +
                     double(B[0][2]) * (double(B[1][0]) * B[2][1] - double(B[1][1]) * B[2][0]);
  if (!(det > 0.02 * lattice * lattice * lattice)) return false;
  Mat3 inv;
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) {
      const int a1 = (b + 1) % 3, a2 = (b + 2) % 3, b1 = (a + 1) % 3, b2 = (a + 2) % 3;
      inv[a][b] = float((double(B[a1][b1]) * B[a2][b2] - double(B[a1][b2]) * B[a2][b1]) / det);
    }
  B = inv;
  return true;
}

// L_ab = dv_a / dx_b at particle i, from every neighbor (walls at rest included) and the
// volume-map walls (at rest: -v_i (x) grad V): G = sum_j V_j (v_j - v_i) (x) grad W_ij, made exact
// for linear velocity fields by B = sum_j V_j (x_j - x_i) (x) grad W_ij + M (Bonet & Lok 1999):
// L = G B^-1. On the rest lattice B is the lattice's gradient sum times 1; at a free surface or
// a corner it is what is left of it, so a body turning rigidly has no strain rate there either
// (with the lattice's sum alone it had, and the stress that built from it braked any spinning
// clump). Where B is far from invertible, G over the lattice's sum.
template <class Kernel>
Mat3 velocity_gradient(const usph::Pass& pass, const Kernel& W, uint32_t i, usph::Vec3ReadView x,
                       usph::Vec3ReadView v, usph::ReadView<float> volume, usph::Vec3 wall_gradient,
                       const WallMoment& wall_moment, float gradient_sum) {
  const usph::Vec3 xi = x[i], vi = v[i];
  Sum3 dv[3], dx[3];  // rows: sum V_j (v_j - v_i)_a grad W, sum V_j (x_j - x_i)_a grad W
  auto add = [&](usph::Vec3 dvel, usph::Vec3 grad) {
    dv[0].add(dvel.x, grad), dv[1].add(dvel.y, grad), dv[2].add(dvel.z, grad);
  };
  for (const uint32_t j : pass.neighbors(i)) {
    const usph::Vec3 xij = xi - x[j];
    const usph::Vec3 grad = (volume[j] * W.gradient_factor(xij.norm())) * xij;
    add(v[j] - vi, grad);
    dx[0].add(-xij.x, grad), dx[1].add(-xij.y, grad), dx[2].add(-xij.z, grad);
  }
  add(-1.0f * vi, wall_gradient);
  const usph::Vec3 md = wall_moment.diagonal, mc = wall_moment.cross;
  Mat3 B{{{float(dx[0].x + md.x), float(dx[0].y + mc.x), float(dx[0].z + mc.y)},
          {float(dx[1].x + mc.x), float(dx[1].y + md.y), float(dx[1].z + mc.z)},
          {float(dx[2].x + mc.y), float(dx[2].y + mc.z), float(dx[2].z + md.z)}}};
  const double G[3][3] = {{dv[0].x, dv[0].y, dv[0].z}, {dv[1].x, dv[1].y, dv[1].z}, {dv[2].x, dv[2].y, dv[2].z}};
  Mat3 L{};
  if (!invert(B, pass.dimension(), gradient_sum)) {
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) L[a][b] = float(G[a][b] / gradient_sum);
    return L;
  }
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) L[a][b] = float(G[a][0] * B[0][b] + G[a][1] * B[1][b] + G[a][2] * B[2][b]);
  return L;
}

// The confining pressure: the kernel mean of the pair pressures (p_i + p_j) / 2 over the particle
// and its sand neighbors (the header says why).
template <class Kernel>
float confining_pressure(const usph::Pass& pass, const Kernel& W, uint32_t i, usph::Vec3ReadView x,
                         usph::ReadView<float> p, usph::PropertyView<float> weight) {
  const float w0 = W.value(0.0f);
  double sum = w0 * p[i], kernel_sum = w0;
  for (const uint32_t j : pass.neighbors(i)) {
    if (weight[j] == 0.0f) continue;
    const float wij = W.value((x[i] - x[j]).norm());
    sum += wij * 0.5 * (p[i] + p[j]), kernel_sum += wij;
  }
  return std::max(0.0f, float(sum / kernel_sum));
}

// D' = sym(L) - tr(L) / d over the scene's `dimension` axes.
Mat3 deviatoric_strain_rate(const Mat3& L, uint32_t dimension) {
  float trace = 0.0f;
  for (uint32_t a = 0; a < dimension; ++a) trace += L[a][a];
  Mat3 D;
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b)
      D[a][b] = 0.5f * (L[a][b] + L[b][a]) - (a == b && a < int(dimension) ? trace / float(dimension) : 0.0f);
  return D;
}

// s + dt (2 G D' + Omega s - s Omega), Omega = (L - L^T) / 2: the Jaumann rate, so a stress turns
// with the sand (a heap turned as a whole keeps its stress in its own frame).
Mat3 elastic_predictor(const Mat3& s, const Mat3& L, const Mat3& D, float shear_modulus, float dt) {
  Mat3 next = s;
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) {
      float rotation = 0.0f;  // (Omega s - s Omega)_ab
      for (int k = 0; k < 3; ++k)
        rotation += 0.5f * (L[a][k] - L[k][a]) * s[k][b] - s[a][k] * 0.5f * (L[k][b] - L[b][k]);
      next[a][b] += dt * (2.0f * shear_modulus * D[a][b] + rotation);
    }
  return next;
}

// sqrt(J2) of a deviator.
float equivalent_shear(const Mat3& s) {
  float ss = 0.0f;
  for (const auto& row : s)
    for (const float e : row) ss += e * e;
  return std::sqrt(0.5f * ss);
}

void stress(const usph::Pass& pass) {
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto v = pass.read_vec3(USPH_FIELD_VELOCITY);
  const auto volume = pass.read(USPH_FIELD_VOLUME);
  const auto mass = pass.read(USPH_FIELD_MASS);
  const auto p = pass.read(kPressure);
  const auto wall_gradient = pass.read_vec3(USPH_FIELD_WALL_GRADIENT);
  const auto wall_moment = pass.read_vec3(USPH_FIELD_WALL_MOMENT);
  const auto wall_cross = pass.read_vec3(USPH_FIELD_WALL_MOMENT_CROSS);
  const auto elastic = pass.write_floats(kElastic);
  const auto acting = pass.write_floats(kStress);
  const auto shearing = pass.write(kShearing);
  const auto holds = pass.write_int(kHolds);
  const auto rigid_regions = pass.scalar_property(kRigidRegions);
  const auto phi = pass.scalar_property(kFriction);
  const auto cohesion = pass.scalar_property(kCohesion);
  const auto wave_speed = pass.scalar_property(kShearWaveSpeed);
  const auto weight = pass.weights();
  const float gradient_sum = usph::lattice_constants(pass).sums.gradient;
  const float dt = pass.dt();
  constexpr float kRadian = std::numbers::pi_v<float> / 180.0f;
  usph::with_kernel(pass.kernel_type(), pass.support_radius(), pass.dimension(), [&](const auto& W) {
    for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
      holds[i] = 0;
      if (weight[i] == 0.0f) continue;
      const Mat3 L = velocity_gradient(pass, W, i, x, v, volume, wall_gradient[i], {wall_moment[i], wall_cross[i]},
                                       gradient_sum);
      const float rho0 = mass[i] / volume[i];
      const float shear_modulus = rho0 * wave_speed[i] * wave_speed[i];
      const Mat3 D = deviatoric_strain_rate(L, pass.dimension());
      Mat3 s = elastic_predictor(unpack(elastic[i]), L, D, shear_modulus, dt);
      Mat3 total = s;  // with the rigidity viscosity, which resists any shearing at all
      const float eta = 2.0f * rho0 * kRigidity * wave_speed[i] * pass.support_radius();
      for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b) total[a][b] += eta * D[a][b];
      const float yield = confining_pressure(pass, W, i, x, p, weight) * std::tan(phi[i] * kRadian) + cohesion[i];
      const float shear = equivalent_shear(total);
      const bool yielded = shear > yield;
      if (yielded) {  // flowing: on the yield surface, and what it stores is all plastic
        const float scale = yield / shear;
        for (auto& row : total)
          for (float& e : row) e *= scale;
        s = total;
      }
      pack(s, elastic[i]);
      pack(total, acting[i]);
      shearing[i] = yielded ? 1.0f : 0.0f;
      holds[i] = !yielded && rigid_regions[i] > 0.0f;
    }
  });
}

// ---- pass "force" ----------------------------------------------------------------------------

// (s . g) for a stored stress row s and a vector g.
usph::Vec3 stress_dot(const float* s, usph::Vec3 g) {
  return {s[0] * g.x + s[3] * g.y + s[4] * g.z, s[3] * g.x + s[1] * g.y + s[5] * g.z,
          s[4] * g.x + s[5] * g.y + s[2] * g.z};
}

void force(const usph::Pass& pass) {
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto m = pass.read(USPH_FIELD_MASS);
  const auto volume = pass.read(USPH_FIELD_VOLUME);
  const auto rho = pass.read(kDensity);
  const auto fixed = pass.read_int(USPH_FIELD_FIXED);
  const auto stored = pass.read_floats(kStress);
  const auto wall_gradient = pass.read_vec3(USPH_FIELD_WALL_GRADIENT);
  const auto acceleration = pass.write_vec3(USPH_FIELD_ACCELERATION);
  const auto weight = pass.weights();
  const float inv_gradient_sum = 1.0f / usph::lattice_constants(pass).sums.gradient;
  usph::with_kernel(pass.kernel_type(), pass.support_radius(), pass.dimension(), [&](const auto& W) {
    for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
      const float w = weight[i];
      if (w == 0.0f) continue;
      const float rho_i = density_of(rho[i], m[i], volume[i]);
      const float own = 1.0f / (rho_i * rho_i);
      const float rho0 = m[i] / volume[i];
      const float* si = stored[i];
      // Volume-map walls mirror the stress: 2 rho0_i (s_i / rho_i^2) . grad V.
      Sum3 a;
      a.add(2.0f * rho0 * own, stress_dot(si, wall_gradient[i]));
      for (const uint32_t j : pass.neighbors(i)) {
        const usph::Vec3 xij = x[i] - x[j];
        const usph::Vec3 grad = W.gradient_factor(xij.norm()) * xij;
        if (weight[j] > 0.0f) {
          const float rho_j = density_of(rho[j], m[j], volume[j]);
          a.add(m[j] * own, stress_dot(si, grad));
          a.add(m[j] / (rho_j * rho_j), stress_dot(stored[j], grad));
        } else if (fixed[j] != 0) {
          a.add(2.0f * rho0 * volume[j] * own, stress_dot(si, grad));
        } else {
          a.add(m[j] * own, stress_dot(si, grad));
        }
      }
      acceleration.add(i, a.times(double(w) * inv_gradient_sum));
    }
  });
}

// ---- pass "rigid" (cluster: the held regions) ------------------------------------------------

// The reduction over a region's members, each with mass w m: Zhu & Bridson's rigid projection
// keeps the region's momentum and angular momentum and drops its deformation.
enum RegionSum : uint32_t {
  kMass = 0,
  kMoment = 1,    // sum m x
  kMomentum = 4,  // sum m v
  kAngular = 7,   // sum x x m v
  kSecond = 10,   // sum m x x^T: xx yy zz xy xz yz
  kRegionSums = 16
};

using Vec = usph::Vector3d;
Vec cross(const Vec& a, const Vec& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}

void region_sums(const usph::Pass& pass) {
  const auto weight = pass.weights();
  const auto m = pass.read(USPH_FIELD_MASS);
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto v = pass.write_vec3(USPH_FIELD_VELOCITY);
  const std::span<double> r = pass.reduction();
  for (const uint32_t k : pass.members()) {
    const double mass = double(weight[k]) * m[k];
    const Vec p{x[k].x, x[k].y, x[k].z}, q{mass * v[k].x, mass * v[k].y, mass * v[k].z};
    const Vec moment = cross(p, q);
    r[kMass] += mass;
    for (int c = 0; c < 3; ++c) r[kMoment + c] += mass * p[c], r[kMomentum + c] += q[c], r[kAngular + c] += moment[c];
    const double second[6] = {p[0] * p[0], p[1] * p[1], p[2] * p[2], p[0] * p[1], p[0] * p[2], p[1] * p[2]};
    for (int c = 0; c < 6; ++c) r[kSecond + c] += mass * second[c];
  }
}

// The region's rigid motion: centre c, velocity V = P / M and angular velocity omega = I^-1 L
// about c (in 2D about z only). A region along a line (no inertia about it) turns about the
// other axes: I is regularised by a thousandth of its trace, only then.
struct RigidMotion {
  Vec centre, velocity, omega;
  Vec at(const usph::Vec3& x) const {
    const Vec spin = cross(omega, {x.x - centre[0], x.y - centre[1], x.z - centre[2]});
    return {velocity[0] + spin[0], velocity[1] + spin[1], velocity[2] + spin[2]};
  }
};

RigidMotion rigid_motion(std::span<const double> r, uint32_t dimension) {
  const double M = r[kMass];
  RigidMotion motion{};
  if (!(M > 0)) return motion;
  const usph::CentreAndInertia body = usph::centre_and_inertia(M, &r[kMoment], &r[kSecond]);
  const Vec c = body.centre;
  const Vec P{r[kMomentum], r[kMomentum + 1], r[kMomentum + 2]};
  motion.centre = c;
  motion.velocity = {P[0] / M, P[1] / M, P[2] / M};
  const Vec orbit = cross(c, P);
  Vec L;
  for (int k = 0; k < 3; ++k) L[k] = r[kAngular + k] - orbit[k];
  const usph::SymmetricTensor& I = body.inertia;
  if (dimension == 2) {
    if (I[2] > 0) motion.omega = {0, 0, L[2] / I[2]};
    return motion;
  }
  motion.omega = usph::times(usph::inverse_inertia(I), L);
  return motion;
}

// v += w r (V + omega x (x - c) - v): a particle all sand with rigid_regions 1 takes its
// region's rigid motion; less weight keeps the rest of what the others gave it.
void project_regions(const usph::Pass& pass) {
  const auto weight = pass.weights();
  const auto share = pass.scalar_property(kRigidRegions);
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto v = pass.write_vec3(USPH_FIELD_VELOCITY);
  const RigidMotion motion = rigid_motion(pass.reduction(), pass.dimension());
  for (const uint32_t k : pass.members()) {
    const Vec rigid = motion.at(x[k]);
    const float f = weight[k] * share[k];
    const usph::Vec3 now = v[k];
    v.set(k, {now.x + f * float(rigid[0] - now.x), now.y + f * float(rigid[1] - now.y),
              pass.dimension() == 2 ? now.z : now.z + f * float(rigid[2] - now.z)});
  }
}

// ---- time step -------------------------------------------------------------------------------

// The shear wave adds to the fluid's pressure wave: dt <= 0.2 h / (2 c_shear), over sand particles.
double time_step(const usph::Pass& pass) {
  const float c_max = usph::largest_over_active(pass, pass.scalar_property(kShearWaveSpeed));
  return c_max > 0.0f ? 0.1 * pass.support_radius() / c_max : 0.0;
}

// ---- declaration -----------------------------------------------------------------------------

usph::Behavior declare() {
  usph::Behavior b("sand", "1.1.0",
                   "Sand as a fluid (Zhu & Bridson 2005; Lenaerts & Dutre 2009): Drucker-Prager frictional stress "
                   "where it shears, a stiff stored stress where it does not; with `fluid` on the same particles.");
  b.scalar(kFriction, 32).range(0.1, 89.9).unit("deg")
      .doc("Angle of internal friction phi, strictly between 0 and 90 degrees: the sand yields where sqrt(J2) "
           "exceeds p tan(phi) + c (Coulomb friction on the planes it slides along): a heap stands at about phi. Dry "
           "sand 30-35.");
  b.scalar(kCohesion, 0).range(0, 1e9).unit("Pa")
      .doc("Cohesion c: shear the sand carries without pressure (0: dry sand; damp sand a few hundred Pa).");
  b.scalar(kShearWaveSpeed, 10).range(1e-3, 1e4).unit("m/s")
      .doc("Numerical stiffness of unyielded sand, as a shear wave speed: G = rest density x speed^2 (rigid in the "
           "limit; about half the fluid's speed of sound). Bounds the step to 0.1 h / speed.");

  b.scalar(kRigidRegions, 0).range(0, 1).unit("1")
      .doc("How much of its held region's rigid motion a sand particle takes each step (Zhu & Bridson 2005: 1): the "
           "connected sand that does not yield moves as one rigid body, its momentum and angular momentum kept; "
           "0: held sand holds by its stored stress alone.");
  b.floats_field(kStress, 6, 0.0, "Pa",
                 "Deviatoric stress acting (xx, yy, zz, xy, xz, yz), on or inside the yield surface.");
  b.floats_field(kElastic, 6, 0.0, "Pa", "Its stored (elastic) part, kept from step to step.");
  b.field(kShearing, USPH_FIELD_FLOAT, 0.0, "1", "1 where the sand yields (flows), 0 where it holds (rigid).");
  b.field(kHolds, USPH_FIELD_INT, 0.0, "1", "1 where the sand holds and rigid_regions joins it to its held region.");
  b.field(kRegion, USPH_FIELD_INT, -1.0, "1",
          "Its held region: the least particle id of the connected sand that holds (-1: none, or alone).");
  b.field(kDensity, USPH_FIELD_FLOAT, 0.0, "kg/m^3", "The fluid's density (its field); rest density where it is 0.");
  b.field(kPressure, USPH_FIELD_FLOAT, 0.0, "Pa", "The fluid's pressure (its field): the yield grows with it.");
  usph::declare_wall_fields(b);

  b.pass("reset", USPH_PASS_PARTICLE, USPH_STAGE_STATE)
      .on_weight_rise()
      .writes(kElastic)
      .writes(kStress)
      .doc("A particle that becomes sand starts with no stored stress.")
      .run<reset>();
  b.pass("stress", USPH_PASS_NEIGHBOR, USPH_STAGE_STATE)
      .reads_neighbors(USPH_FIELD_POSITION)
      .reads_neighbors(USPH_FIELD_VELOCITY)
      .reads_neighbors(USPH_FIELD_VOLUME)
      .reads(USPH_FIELD_MASS)
      .reads_neighbors(kPressure)
      .reads(USPH_FIELD_WALL_GRADIENT)
      .reads(USPH_FIELD_WALL_MOMENT)
      .reads(USPH_FIELD_WALL_MOMENT_CROSS)
      .writes(kElastic)
      .writes(kStress)
      .writes(kShearing)
      .writes(kHolds)
      .doc("Velocity gradient; stored stress advanced by the Jaumann rate 2 G D', plus a viscous part where it holds, "
           "returned to the Drucker-Prager surface sqrt(J2) <= p tan(phi) + c, p the confining pressure.")
      .run<stress>();
  b.pass("force", USPH_PASS_NEIGHBOR, USPH_STAGE_FORCE)
      .weight_linear()
      .reads_neighbors(USPH_FIELD_POSITION)
      .reads_neighbors(USPH_FIELD_MASS)
      .reads_neighbors(USPH_FIELD_VOLUME)
      .reads_neighbors(kDensity)
      .reads_neighbors(USPH_FIELD_FIXED)
      .reads_neighbors(kStress)
      .reads(USPH_FIELD_WALL_GRADIENT)
      .accumulates(USPH_FIELD_ACCELERATION)
      .doc("Divergence of the stored stress, sum m_j (s_i / rho_i^2 + s_j / rho_j^2) grad W; walls mirror s_i.")
      .run<force>();
  b.pass("rigid", USPH_PASS_CLUSTER, USPH_STAGE_FORCE)
      .clusters_connected_by(kHolds, kRegion)
      .reads(USPH_FIELD_MASS)
      .reads(USPH_FIELD_POSITION)
      .writes(USPH_FIELD_VELOCITY)
      .doc("Each connected region of sand that holds (neighbors within the support radius) takes its rigid motion: "
           "velocities projected onto the region's momentum and angular momentum (Zhu & Bridson 2005), by weight x "
           "rigid_regions, before the forces read them.")
      .cluster_reduction<region_sums, nullptr, project_regions, kRegionSums, 0>();
  b.time_step_bound<time_step>();
  return b;
}

}  // namespace

USPH_PLUGIN("sand", "1.1.0", "Sand as a fluid: Drucker-Prager friction, rigid where it does not shear.", declare)
