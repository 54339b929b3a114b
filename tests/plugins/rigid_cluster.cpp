// rigid_cluster: every group of particles with the same `rigid_body` id moves as one rigid body
// under the forces the other behaviors accumulate — the example of "Cluster state and
// reductions" in docs/plugin-guide.md (ABI 1.1).
//
// reduce (per member chunk, in parallel): mass, mass-weighted position, force m a, torque about
// the origin x × m a, momentum m v and its moment x × m v, and the second moments m x x^T.
// update (once per body): at the body's first step its centre, momenta and inertia come from
// those sums and the orientation starts at identity; at every step the momenta take the force
// and torque (semi-implicit Euler: V += dt F / M, L += dt tau), the orientation turns by the
// angular velocity (the exact rotation of a unit quaternion by dt omega) and the centre moves by
// dt V. run (per chunk): each member gets the body's velocity v = V + omega × r at its place
// r = R b (b: its offset in the body frame, stored at the first step), and a position that the
// engine's integration (x += dt v) carries to exactly c + R b: the shape stays to float rounding
// however long the body turns.
#include <usph/sdk.hpp>

#include <array>
#include <cmath>

namespace {

using Vec = std::array<double, 3>;

Vec cross(const Vec& a, const Vec& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}

// The reduction: what each member chunk adds.
enum Sum : uint32_t { kMass = 0, kMoment = 1, kForce = 4, kTorque = 7, kMomentum = 10, kAngular = 13, kSecond = 16, kSums = 22 };
// The body's state (doubles), kept across steps.
enum State : uint32_t {
  kStarted = 0,   // 1 once the body has been set up
  kFirst = 1,     // 1 during the step that set it up: run stores the members' body-frame offsets
  kBodyMass = 2,
  kCentre = 3,    // after update: the centre at the end of the step
  kVelocity = 6,
  kMomentumL = 9,   // angular momentum about the centre
  kQuaternion = 12, // w, x, y, z: body frame to world
  kInverseInertia = 16,  // body frame: xx, yy, zz, xy, xz, yz
  kOmega = 22,    // world angular velocity at the end of the step
  kStartCentre = 25,  // the centre when the body was set up, for the offsets
  kStates = 28
};

Vec load(const std::span<double>& s, uint32_t at) { return {s[at], s[at + 1], s[at + 2]}; }
void store(const std::span<double>& s, uint32_t at, const Vec& v) { s[at] = v[0], s[at + 1] = v[1], s[at + 2] = v[2]; }

void reduce(const usph::Pass& pass) {
  const auto weight = pass.weights();
  const auto m = pass.read(USPH_FIELD_MASS);
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto v = pass.read_vec3(USPH_FIELD_VELOCITY);
  const auto a = pass.read_vec3(USPH_FIELD_ACCELERATION);
  const std::span<double> r = pass.reduction();
  for (const uint32_t k : pass.members()) {
    if (weight[k] == 0.0f) continue;
    const double mass = m[k];
    const Vec p{x[k].x, x[k].y, x[k].z};
    const Vec f{mass * a[k].x, mass * a[k].y, mass * a[k].z};
    const Vec q{mass * v[k].x, mass * v[k].y, mass * v[k].z};
    const Vec torque = cross(p, f), angular = cross(p, q);
    r[kMass] += mass;
    for (int c = 0; c < 3; ++c) {
      r[kMoment + c] += mass * p[c];
      r[kForce + c] += f[c];
      r[kTorque + c] += torque[c];
      r[kMomentum + c] += q[c];
      r[kAngular + c] += angular[c];
    }
    const double second[6] = {p[0] * p[0], p[1] * p[1], p[2] * p[2], p[0] * p[1], p[0] * p[2], p[1] * p[2]};
    for (int c = 0; c < 6; ++c) r[kSecond + c] += mass * second[c];
  }
}

// Symmetric 3x3 (xx, yy, zz, xy, xz, yz) inverse; a degenerate body (a point, a line) gets a
// tiny isotropic inertia added, so it does not spin about the axis it has no extent across.
std::array<double, 6> inverse(std::array<double, 6> I) {
  const double trace = I[0] + I[1] + I[2];
  if (trace <= 0) return {};
  auto det = [&] { return I[0] * (I[1] * I[2] - I[5] * I[5]) - I[3] * (I[3] * I[2] - I[5] * I[4]) + I[4] * (I[3] * I[5] - I[1] * I[4]); };
  if (det() <= 1e-9 * trace * trace * trace)
    for (int c = 0; c < 3; ++c) I[c] += 1e-3 * trace;
  const double d = det();
  return {(I[1] * I[2] - I[5] * I[5]) / d, (I[0] * I[2] - I[4] * I[4]) / d, (I[0] * I[1] - I[3] * I[3]) / d,
          (I[4] * I[5] - I[3] * I[2]) / d, (I[3] * I[5] - I[4] * I[1]) / d, (I[3] * I[4] - I[0] * I[5]) / d};
}

Vec times(const std::array<double, 6>& S, const Vec& v) {
  return {S[0] * v[0] + S[3] * v[1] + S[4] * v[2], S[3] * v[0] + S[1] * v[1] + S[5] * v[2],
          S[4] * v[0] + S[5] * v[1] + S[2] * v[2]};
}

// v rotated by the unit quaternion q (w, x, y, z), or by its inverse.
Vec rotate(const std::array<double, 4>& q, const Vec& v, bool inverse_rotation = false) {
  const Vec u{inverse_rotation ? -q[1] : q[1], inverse_rotation ? -q[2] : q[2], inverse_rotation ? -q[3] : q[3]};
  const Vec t = cross(u, v);
  const Vec t2{2 * t[0], 2 * t[1], 2 * t[2]};
  const Vec ut = cross(u, t2);
  return {v[0] + q[0] * t2[0] + ut[0], v[1] + q[0] * t2[1] + ut[1], v[2] + q[0] * t2[2] + ut[2]};
}

std::array<double, 4> load_quaternion(const std::span<double>& s) {
  return {s[kQuaternion], s[kQuaternion + 1], s[kQuaternion + 2], s[kQuaternion + 3]};
}

// World angular velocity: omega = R I_body^-1 R^T L.
Vec angular_velocity(const std::span<double>& s) {
  const auto q = load_quaternion(s);
  std::array<double, 6> inverse_inertia;
  for (int c = 0; c < 6; ++c) inverse_inertia[c] = s[kInverseInertia + c];
  return rotate(q, times(inverse_inertia, rotate(q, load(s, kMomentumL), true)));
}

// q <- exp(dt omega / 2) q, renormalized: a unit quaternion, so the body stays rigid.
void turn(const std::span<double>& s, const Vec& omega, double dt) {
  const double rate = std::sqrt(omega[0] * omega[0] + omega[1] * omega[1] + omega[2] * omega[2]);
  if (rate == 0) return;
  const double half = 0.5 * rate * dt, k = std::sin(half) / rate;
  const std::array<double, 4> e{std::cos(half), k * omega[0], k * omega[1], k * omega[2]};
  const auto q = load_quaternion(s);
  std::array<double, 4> n{e[0] * q[0] - e[1] * q[1] - e[2] * q[2] - e[3] * q[3],
                          e[0] * q[1] + e[1] * q[0] + e[2] * q[3] - e[3] * q[2],
                          e[0] * q[2] - e[1] * q[3] + e[2] * q[0] + e[3] * q[1],
                          e[0] * q[3] + e[1] * q[2] - e[2] * q[1] + e[3] * q[0]};
  const double norm = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2] + n[3] * n[3]);
  for (int c = 0; c < 4; ++c) s[kQuaternion + c] = n[c] / norm;
}

// The body's first step: centre, momenta (of the velocities just integrated, so this step's
// force is in them) and inertia from the sums, orientation identity, plus the `spin` property.
void start(const usph::Pass& pass, const std::span<double>& r, const std::span<double>& s) {
  const double M = r[kMass];
  const Vec c{r[kMoment] / M, r[kMoment + 1] / M, r[kMoment + 2] / M};
  const Vec P = load(r, kMomentum);
  // Second moments about the centre J = S - M c c^T; inertia I = tr(J) 1 - J.
  const double J[6] = {r[kSecond] - M * c[0] * c[0], r[kSecond + 1] - M * c[1] * c[1], r[kSecond + 2] - M * c[2] * c[2],
                       r[kSecond + 3] - M * c[0] * c[1], r[kSecond + 4] - M * c[0] * c[2], r[kSecond + 5] - M * c[1] * c[2]};
  const double trace = J[0] + J[1] + J[2];
  const std::array<double, 6> I{trace - J[0], trace - J[1], trace - J[2], -J[3], -J[4], -J[5]};
  const usph::Vec3 spin = pass.vec3_property("spin")[pass.members()[0]];
  const Vec L_spin = times(I, Vec{spin.x, spin.y, spin.z});
  const Vec L_orbit = cross(c, P);
  Vec L;
  for (int k = 0; k < 3; ++k) L[k] = r[kAngular + k] - L_orbit[k] + L_spin[k];
  s[kStarted] = 1;
  s[kBodyMass] = M;
  store(s, kStartCentre, c);
  store(s, kCentre, c);
  store(s, kVelocity, Vec{P[0] / M, P[1] / M, P[2] / M});
  store(s, kMomentumL, L);
  s[kQuaternion] = 1, s[kQuaternion + 1] = s[kQuaternion + 2] = s[kQuaternion + 3] = 0;
  const auto inverse_inertia = inverse(I);
  for (int k = 0; k < 6; ++k) s[kInverseInertia + k] = inverse_inertia[k];
}

void update(const usph::Pass& pass) {
  const std::span<double> r = pass.reduction(), s = pass.cluster_state();
  if (r[kMass] == 0) return;  // no member with weight
  const double dt = pass.context().dt;
  const bool first = s[kStarted] == 0;
  s[kFirst] = first ? 1 : 0;
  if (first) {
    start(pass, r, s);
  } else {  // semi-implicit Euler: the momenta take this step's force and torque about the centre
    const Vec F = load(r, kForce), c = load(s, kCentre), orbit = cross(c, F);
    Vec V = load(s, kVelocity), L = load(s, kMomentumL);
    for (int k = 0; k < 3; ++k) {
      V[k] += dt * F[k] / s[kBodyMass];
      L[k] += dt * (r[kTorque + k] - orbit[k]);
    }
    store(s, kVelocity, V);
    store(s, kMomentumL, L);
  }
  if (pass.dimension() == 2) s[kMomentumL] = s[kMomentumL + 1] = 0;  // turns about z only
  turn(s, angular_velocity(s), dt);
  const Vec V = load(s, kVelocity);
  Vec c = load(s, kCentre);
  for (int k = 0; k < 3; ++k) c[k] += dt * V[k];
  store(s, kCentre, c);
  store(s, kOmega, angular_velocity(s));  // at the new orientation: sum m r x v = L
}

void run(const usph::Pass& pass) {
  const std::span<double> s = pass.cluster_state();
  if (s[kStarted] == 0) return;  // no member had weight
  const auto weight = pass.weights();
  const auto x = pass.write_vec3(USPH_FIELD_POSITION);
  const auto v = pass.write_vec3(USPH_FIELD_VELOCITY);
  const auto offset = pass.write_vec3("body_offset");
  const auto q = load_quaternion(s);
  const Vec c = load(s, kCentre), V = load(s, kVelocity), omega = load(s, kOmega), c0 = load(s, kStartCentre);
  const double h = pass.dt();  // the engine integrates x += dt v in float, with dt as a float
  const bool planar = pass.dimension() == 2;
  for (const uint32_t k : pass.members()) {
    if (weight[k] == 0.0f) continue;
    if (s[kFirst] != 0) {
      const Vec start{x[k].x - c0[0], x[k].y - c0[1], x[k].z - c0[2]};
      offset.set(k, {float(start[0]), float(start[1]), planar ? 0.0f : float(start[2])});
    }
    const usph::Vec3 b = offset[k];
    const Vec arm = rotate(q, Vec{b.x, b.y, b.z});
    const Vec spin = cross(omega, arm);
    const usph::Vec3 velocity{float(V[0] + spin[0]), float(V[1] + spin[1]), planar ? 0.0f : float(V[2] + spin[2])};
    v.set(k, velocity);
    // Where the engine's x += dt v lands on c + R b.
    x.set(k, {float(c[0] + arm[0] - h * velocity.x), float(c[1] + arm[1] - h * velocity.y),
              planar ? x[k].z : float(c[2] + arm[2] - h * velocity.z)});
  }
}

usph::Behavior declare() {
  usph::Behavior b("rigid_cluster", "1.0.0",
                   "Moves each group of particles with the same rigid_body id as one rigid body under the accumulated forces.");
  b.vec3("spin", {0, 0, 0}).range(-1e3, 1e3).unit("rad/s")
      .doc("Angular velocity a body gets at its first step, added to what its particles' velocities give.");
  b.field("rigid_body", USPH_FIELD_INT, -1.0, "1", "Rigid body the particle belongs to (>= 0), -1 for none.");
  b.field("body_offset", USPH_FIELD_VEC3, 0.0, "m", "The particle's place in its body's frame, from the body's centre.");
  b.pass("rigid", USPH_PASS_CLUSTER, USPH_STAGE_UPDATE)
      .cluster_field("rigid_body")
      .reads(USPH_FIELD_MASS)
      .reads(USPH_FIELD_ACCELERATION)
      .writes(USPH_FIELD_POSITION)
      .writes(USPH_FIELD_VELOCITY)
      .writes("body_offset")
      .doc("Sums each body's mass, force and torque, integrates its momenta and orientation, and moves its particles rigidly.")
      .cluster_reduction<reduce, update, run, kSums, kStates>();
  return b;
}

}  // namespace

USPH_PLUGIN("rigid_cluster", "1.0.0", "Rigid bodies made of particles (cluster reductions and state).", declare)
