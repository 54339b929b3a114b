// reference_strain: per-particle state owned by a behavior — the example of "Per-particle state"
// in docs/plugin-guide.md. Each particle keeps its reference neighborhood (a LIST field: the
// neighbor's id and the rest vector X_j - X_i, 4 words an entry), stored the first time the
// behavior has weight on it, and from it the 3x3 deformation gradient (a FLOATS field)
//   F_i = (sum_j V_j (x_j - x_i) (x) grad W(X_i - X_j)) A_i^-1,
//   A_i = sum_j V_j (X_j - X_i) (x) grad W(X_i - X_j)
// (Becker, Ihmsen & Teschner 2009, corotated SPH: the corrected kernel gradient A_i^-1, also kept
// as FLOATS state, makes F exact for any affine motion), and the Frobenius norm of the Green
// strain E = (F^T F - I) / 2. Neighbors are found by id (pass.index_of), so the state follows
// its particles through the re-sort of every step. Not for periodic scenes: x_j - x_i is taken
// between stored positions, not periodic images.
//
// rigid_motion, a second behavior for the tests: moves its particles as one rigid body — a
// translation at `velocity` and a rotation at `angular_velocity` about `centre` (which moves
// with the body) — exactly, by setting each velocity so that the step's position update is the
// rigid displacement (x -> c + R(omega dt)(x - c) + v dt).
#include <usph/sdk.hpp>

#include <array>
#include <bit>
#include <cmath>

namespace {

constexpr const char* kReference = "reference";
constexpr const char* kCorrection = "reference_correction";
constexpr const char* kGradient = "deformation_gradient";
constexpr const char* kStrain = "green_strain";
constexpr uint32_t kCapacity = 128;  // neighbors within the support: 26 on a 3D lattice at h = 2 s

using Mat3 = std::array<double, 9>;  // row-major

// 2D scenes: the xy block, and 1 for zz (the plane's normal is not deformed).
bool invert(const Mat3& a, unsigned dimension, Mat3& out) {
  out = {};
  if (dimension == 2) {
    const double det = a[0] * a[4] - a[1] * a[3];
    if (!(std::abs(det) > 0)) return false;
    out = {a[4] / det, -a[1] / det, 0, -a[3] / det, a[0] / det, 0, 0, 0, 1};
    return true;
  }
  const double c00 = a[4] * a[8] - a[5] * a[7], c01 = a[5] * a[6] - a[3] * a[8], c02 = a[3] * a[7] - a[4] * a[6];
  const double det = a[0] * c00 + a[1] * c01 + a[2] * c02;
  if (!(std::abs(det) > 0)) return false;
  out = {c00 / det, (a[2] * a[7] - a[1] * a[8]) / det, (a[1] * a[5] - a[2] * a[4]) / det,
         c01 / det, (a[0] * a[8] - a[2] * a[6]) / det, (a[2] * a[3] - a[0] * a[5]) / det,
         c02 / det, (a[1] * a[6] - a[0] * a[7]) / det, (a[0] * a[4] - a[1] * a[3]) / det};
  return true;
}

usph::Vec3 rest_vector(const usph::ListReadView& list, uint32_t i, uint32_t k) {
  return {list.entry_float(i, k, 1), list.entry_float(i, k, 2), list.entry_float(i, k, 3)};
}

// Adds V (a (x) g) with g = grad W(X_i - X_j) = -gradient_factor(|r|) r for the rest vector r.
template <class Kernel>
void add_outer(Mat3& sum, const Kernel& kernel, float volume, usph::Vec3 a, usph::Vec3 rest) {
  const double g = -double(volume) * kernel.gradient_factor(rest.norm());
  const double av[3] = {a.x, a.y, a.z}, rv[3] = {rest.x * g, rest.y * g, rest.z * g};
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) sum[3 * r + c] += av[r] * rv[c];
}

// STATE, neighbor pass: particles with weight and no reference yet store their neighbors within
// the support, and the correction A^-1 of that neighborhood.
void store_reference(const usph::Pass& pass) {
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto id = pass.read_int(USPH_FIELD_ID);
  const auto volume = pass.read(USPH_FIELD_VOLUME);
  const usph::ListWriteView list = pass.write_list(kReference);
  const auto correction = pass.write_floats(kCorrection);
  const float h = pass.support_radius();
  usph::with_kernel(pass.kernel_type(), h, pass.dimension(), [&](const auto& kernel) {
    for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
      if (pass.weight(i) == 0.0f || list.count(i) > 0) continue;
      Mat3 a{};
      for (const uint32_t j : pass.neighbors(i)) {
        const usph::Vec3 rest = x[j] - x[i];
        if (rest.norm() >= h) continue;  // lists may hold farther particles
        if (list.full(i)) throw usph::PassError("reference_strain: more neighbors within the support than the list holds (128)");
        uint32_t* entry = list.append(i);
        entry[0] = static_cast<uint32_t>(id[j]);
        entry[1] = std::bit_cast<uint32_t>(rest.x);
        entry[2] = std::bit_cast<uint32_t>(rest.y);
        entry[3] = std::bit_cast<uint32_t>(rest.z);
        add_outer(a, kernel, volume[j], rest, rest);
      }
      Mat3 inverse;
      if (!invert(a, pass.dimension(), inverse)) inverse = {};  // too few neighbors: F stays I
      for (int c = 0; c < 9; ++c) correction[i][c] = static_cast<float>(inverse[c]);
    }
  });
}

// STATE, particle pass: F from the current positions of the reference neighbors, found by id.
void deformation(const usph::Pass& pass) {
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto volume = pass.read(USPH_FIELD_VOLUME);
  const usph::ListReadView list = pass.read_list(kReference);
  const auto correction = pass.read_floats(kCorrection);
  const auto gradient = pass.write_floats(kGradient);
  const auto strain = pass.write(kStrain);
  usph::with_kernel(pass.kernel_type(), pass.support_radius(), pass.dimension(), [&](const auto& kernel) {
    for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
      if (pass.weight(i) == 0.0f) continue;
      Mat3 b{};
      uint32_t found = 0;
      for (uint32_t k = 0; k < list.count(i); ++k) {
        const uint32_t j = pass.index_of(list.entry(i, k)[0]);
        if (j == USPH_NO_PARTICLE) continue;  // the neighbor was removed
        add_outer(b, kernel, volume[j], x[j] - x[i], rest_vector(list, i, k));
        ++found;
      }
      Mat3 f{1, 0, 0, 0, 1, 0, 0, 0, 1};
      const float* inverse = correction[i];
      if (found > 0 && inverse[0] != 0.0f) {
        for (int r = 0; r < 3; ++r)
          for (int c = 0; c < 3; ++c)
            f[3 * r + c] = b[3 * r] * inverse[c] + b[3 * r + 1] * inverse[3 + c] + b[3 * r + 2] * inverse[6 + c];
        if (pass.dimension() == 2) f[8] = 1;
      }
      double e2 = 0;  // |E|^2, E = (F^T F - I) / 2
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) {
          const double ftf = f[r] * f[c] + f[3 + r] * f[3 + c] + f[6 + r] * f[6 + c];
          const double e = 0.5 * (ftf - (r == c ? 1.0 : 0.0));
          e2 += e * e;
        }
      for (int c = 0; c < 9; ++c) gradient[i][c] = static_cast<float>(f[c]);
      strain[i] = static_cast<float>(std::sqrt(e2));
    }
  });
}

usph::Behavior declare_reference_strain() {
  usph::Behavior b("reference_strain", "1.0.0",
                   "Keeps each particle's reference neighborhood and computes its deformation gradient and Green strain.");
  b.list_field(kReference, 4, kCapacity, "1",
               "Reference neighborhood: per neighbor its id and the rest vector X_j - X_i (m, as float bits).");
  b.floats_field(kCorrection, 9, 0.0, "1/m^2", "Inverse of the reference moment A = sum V (X_j - X_i) x grad W, row-major.");
  b.floats_field(kGradient, 9, 0.0, "1", "Deformation gradient F, row-major.");
  b.field(kStrain, USPH_FIELD_FLOAT, 0.0, "1", "Frobenius norm of the Green strain (F^T F - I) / 2.");
  b.pass("store_reference", USPH_PASS_NEIGHBOR, USPH_STAGE_STATE)
      .reads_neighbors(USPH_FIELD_POSITION)
      .reads_neighbors(USPH_FIELD_ID)
      .reads_neighbors(USPH_FIELD_VOLUME)
      .writes(kReference)
      .writes(kCorrection)
      .doc("Stores the neighbors within the support of particles that have weight and no reference yet.")
      .run<store_reference>();
  b.pass("deformation", USPH_PASS_PARTICLE, USPH_STAGE_STATE)
      .reads_neighbors(USPH_FIELD_POSITION)
      .reads_neighbors(USPH_FIELD_VOLUME)
      .reads(kReference)
      .reads(kCorrection)
      .writes(kGradient)
      .writes(kStrain)
      .doc("Deformation gradient and Green strain from the reference neighbors, found by id.")
      .run<deformation>();
  return b;
}

// UPDATE: v = v0 + (R(omega dt) - I)(x - c(t)) / dt, c(t) = centre + v0 t, in double.
void rigid_motion(const usph::Pass& pass) {
  const auto v0 = pass.vec3_property("velocity");
  const auto omega = pass.vec3_property("angular_velocity");
  const auto spin = pass.scalar_property("spin");
  const auto centre = pass.vec3_property("centre");
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto v = pass.write_vec3(USPH_FIELD_VELOCITY);
  const double dt = pass.context().dt, t = pass.time();
  for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
    if (pass.weight(i) == 0.0f) continue;
    const usph::Vec3 w = omega[i] + usph::Vec3(0, 0, spin[i]), u = v0[i], c0 = centre[i];
    const double wv[3] = {w.x, w.y, w.z};
    const double angle = std::sqrt(wv[0] * wv[0] + wv[1] * wv[1] + wv[2] * wv[2]) * dt;
    const double r[3] = {double(x[i].x) - (c0.x + u.x * t), double(x[i].y) - (c0.y + u.y * t), double(x[i].z) - (c0.z + u.z * t)};
    double moved[3] = {r[0], r[1], r[2]};
    if (angle > 0) {  // Rodrigues: R r = r cos + (k x r) sin + k (k . r)(1 - cos)
      const double k[3] = {wv[0] * dt / angle, wv[1] * dt / angle, wv[2] * dt / angle};
      const double kr = k[0] * r[0] + k[1] * r[1] + k[2] * r[2];
      const double cross[3] = {k[1] * r[2] - k[2] * r[1], k[2] * r[0] - k[0] * r[2], k[0] * r[1] - k[1] * r[0]};
      for (int a = 0; a < 3; ++a)
        moved[a] = r[a] * std::cos(angle) + cross[a] * std::sin(angle) + k[a] * kr * (1 - std::cos(angle));
    }
    v.set(i, {float(u.x + (moved[0] - r[0]) / dt), float(u.y + (moved[1] - r[1]) / dt), float(u.z + (moved[2] - r[2]) / dt)});
  }
}

usph::Behavior declare_rigid_motion() {
  usph::Behavior b("rigid_motion", "1.0.0", "Moves its particles as one rigid body: a translation and a rotation.");
  b.vec3("velocity", {0, 0, 0}).range(-1e3, 1e3).unit("m/s").doc("Velocity of the centre.");
  b.vec3("angular_velocity", {0, 0, 0}).range(-1e3, 1e3).unit("rad/s").doc("Angular velocity about the centre (3D scenes).");
  b.scalar("spin", 0.0).range(-1e3, 1e3).unit("rad/s").doc("Angular velocity about the z axis, added to angular_velocity (2D scenes).");
  b.vec3("centre", {0, 0, 0}).range(-1e6, 1e6).unit("m").doc("Centre of rotation at t = 0; moves at `velocity`.");
  b.pass("move", USPH_PASS_PARTICLE, USPH_STAGE_UPDATE)
      .reads(USPH_FIELD_POSITION)
      .writes(USPH_FIELD_VELOCITY)
      .doc("Sets each velocity so that the position update is the step's rigid displacement.")
      .run<rigid_motion>();
  return b;
}

}  // namespace

USPH_PLUGIN("reference_strain", "1.0.0", "Per-particle reference neighborhoods and strain; rigid motion for its tests.",
            declare_reference_strain, declare_rigid_motion)
