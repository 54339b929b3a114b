// The rigid motion of the bodies: the cluster pass of rigid.cpp (one body per particle set the
// behavior is on; the cluster field is the standard `set`).
//
// reduce (member chunk by chunk, in parallel): weighted mass, mass moments, momentum m v and its
// moment x × m v of the velocities the engine has just integrated (v + dt a), and the second
// moments m x x^T. The momenta are the particles' own, so this step's force and torque are in
// them: Σ m (v + dt a) = P + dt F, Σ x × m (v + dt a) = L + dt τ — the particle forces
// accumulated into a total force and torque (Lenaerts & Dutré), in impulse form, which is the
// rigid projection of Carlson, Mucha & Turk 2004 ("Rigid fluid"). Whatever else changed the
// particles' velocities this step (a wall's contact, settling's damping) reaches the body too.
// update (once per body): the body frame is set up from its particles when it starts — at its
// first step, when its weight turns positive, when what it is made of changes (members, mass),
// after a step it was not moved (weight 0, held fixed): centre, inertia, orientation identity,
// each member's offset in the body frame. Then every step: V = P / M, L about the centre, the
// orientation turned by the exact rotation of a unit quaternion by dt ω (ω = R I⁻¹ Rᵀ L), the
// centre moved by dt V. run (per chunk): each member goes where the engine's x += dt v lands it
// on c + R b with v = V + ω × R b, so the body keeps its shape to float rounding however long it
// turns; at weight w < 1 both are w times that plus (1 - w) times what the others gave it.
#pragma once

#include <usph/inertia.hpp>
#include <usph/sdk.hpp>

#include <array>
#include <cmath>
#include <span>
#include <string>

namespace usph_rigid {
namespace {

using Vec = usph::Vector3d;
using Quaternion = std::array<double, 4>;  // w, x, y, z: body frame to world
using Symmetric = usph::SymmetricTensor;  // xx, yy, zz, xy, xz, yz

constexpr const char* kBodyOffset = "body_offset";

// The reduction: what each member chunk adds (member masses times the behavior's weight).
enum Sum : uint32_t {
  kMass = 0,
  kMoment = 1,    // Σ m x
  kMomentum = 4,  // Σ m v
  kAngular = 7,   // Σ x × m v
  kSecond = 10,   // Σ m x x^T (symmetric)
  kCount = 16,    // members with weight
  kFixed = 17,    // of them fixed
  kSums = 18
};

// The body's state, kept across steps (doubles).
enum State : uint32_t {
  kStarted = 0,
  kNextStep = 1,  // the step after the last update: a body not updated at the step before starts again
  kFirst = 2,     // 1 in the step that set the body up: run stores the members' offsets
  kMembers = 3,
  kBodyMass = 4,
  kStartCentre = 5,      // the centre when the body was set up (offsets are from it)
  kCentre = 8,           // after update: the centre at the end of the step
  kVelocity = 11,
  kOmega = 14,           // world angular velocity at the end of the step
  kQuaternion = 17,
  kInverseInertia = 21,  // body frame
  kStates = 27
};

Vec cross(const Vec& a, const Vec& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
Vec load(std::span<const double> s, uint32_t at) { return {s[at], s[at + 1], s[at + 2]}; }
void store(std::span<double> s, uint32_t at, const Vec& v) { s[at] = v[0], s[at + 1] = v[1], s[at + 2] = v[2]; }
Quaternion load_quaternion(std::span<const double> s) {
  return {s[kQuaternion], s[kQuaternion + 1], s[kQuaternion + 2], s[kQuaternion + 3]};
}

// ---- reduce ----------------------------------------------------------------------------------

void reduce(const usph::Pass& pass) {
  const auto weight = pass.weights();
  const auto m = pass.read(USPH_FIELD_MASS);
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto v = pass.read_vec3(USPH_FIELD_VELOCITY);
  const auto fixed = pass.read_int(USPH_FIELD_FIXED);
  const std::span<double> r = pass.reduction();
  for (const uint32_t k : pass.members()) {
    if (weight[k] == 0.0f) continue;
    const double mass = double(weight[k]) * m[k];
    const Vec p{x[k].x, x[k].y, x[k].z};
    const Vec q{mass * v[k].x, mass * v[k].y, mass * v[k].z};
    const Vec moment = cross(p, q);
    r[kMass] += mass;
    r[kCount] += 1;
    r[kFixed] += fixed[k] != 0;
    for (int c = 0; c < 3; ++c) {
      r[kMoment + c] += mass * p[c];
      r[kMomentum + c] += q[c];
      r[kAngular + c] += moment[c];
    }
    const double second[6] = {p[0] * p[0], p[1] * p[1], p[2] * p[2], p[0] * p[1], p[0] * p[2], p[1] * p[2]};
    for (int c = 0; c < 6; ++c) r[kSecond + c] += mass * second[c];
  }
}

// ---- update ----------------------------------------------------------------------------------

// v rotated by the unit quaternion q, or by its inverse.
Vec rotate(const Quaternion& q, const Vec& v, bool inverse_rotation = false) {
  const double sign = inverse_rotation ? -1.0 : 1.0;
  const Vec u{sign * q[1], sign * q[2], sign * q[3]};
  const Vec t = cross(u, v);
  const Vec t2{2 * t[0], 2 * t[1], 2 * t[2]};
  const Vec ut = cross(u, t2);
  return {v[0] + q[0] * t2[0] + ut[0], v[1] + q[0] * t2[1] + ut[1], v[2] + q[0] * t2[2] + ut[2]};
}

// World angular velocity of angular momentum L: ω = R I_body⁻¹ Rᵀ L.
Vec angular_velocity(std::span<const double> s, const Vec& L) {
  const Quaternion q = load_quaternion(s);
  Symmetric inverse_inertia;
  for (int c = 0; c < 6; ++c) inverse_inertia[c] = s[kInverseInertia + c];
  return rotate(q, usph::times(inverse_inertia, rotate(q, L, true)));
}

// q <- exp(dt ω / 2) q, renormalized: a unit quaternion, so the body stays rigid.
void turn(std::span<double> s, const Vec& omega, double dt) {
  const double rate = std::sqrt(omega[0] * omega[0] + omega[1] * omega[1] + omega[2] * omega[2]);
  if (rate == 0) return;
  const double half = 0.5 * rate * dt, k = std::sin(half) / rate;
  const Quaternion e{std::cos(half), k * omega[0], k * omega[1], k * omega[2]};
  const Quaternion q = load_quaternion(s);
  const Quaternion n{e[0] * q[0] - e[1] * q[1] - e[2] * q[2] - e[3] * q[3],
                     e[0] * q[1] + e[1] * q[0] + e[2] * q[3] - e[3] * q[2],
                     e[0] * q[2] - e[1] * q[3] + e[2] * q[0] + e[3] * q[1],
                     e[0] * q[3] + e[1] * q[2] - e[2] * q[1] + e[3] * q[0]};
  const double norm = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2] + n[3] * n[3]);
  for (int c = 0; c < 4; ++c) s[kQuaternion + c] = n[c] / norm;
}

// The body set up from its particles as they are: centre, inertia about it (body frame = world
// frame now), orientation identity.
void start(std::span<const double> r, std::span<double> s) {
  const double M = r[kMass];
  const usph::CentreAndInertia body = usph::centre_and_inertia(M, &r[kMoment], &r[kSecond]);
  const Vec c = body.centre;
  const Symmetric inverse_inertia = usph::inverse_inertia(body.inertia);
  s[kStarted] = 1;
  s[kFirst] = 1;
  s[kMembers] = r[kCount];
  s[kBodyMass] = M;
  store(s, kStartCentre, c);
  store(s, kCentre, c);
  s[kQuaternion] = 1, s[kQuaternion + 1] = s[kQuaternion + 2] = s[kQuaternion + 3] = 0;
  for (int k = 0; k < 6; ++k) s[kInverseInertia + k] = inverse_inertia[k];
}

// Set up again when it was not moved at the step before, or what it is made of changed.
bool needs_start(const usph::Pass& pass, std::span<const double> r, std::span<const double> s) {
  return s[kStarted] == 0 || s[kNextStep] != double(pass.step()) || s[kMembers] != r[kCount] ||
         std::abs(s[kBodyMass] - r[kMass]) > 1e-9 * r[kMass];
}

std::string body_name(const usph::Pass& pass) {
  const int32_t set = pass.cluster_id();
  if (set >= 0 && uint32_t(set) < pass.set_count()) return "particle set '" + std::string(pass.set_name(set)) + "'";
  return "cluster " + std::to_string(set);
}

void update(const usph::Pass& pass) {
  const std::span<double> r = pass.reduction(), s = pass.cluster_state();
  if (r[kMass] == 0) return;  // no member with weight: not moved, set up again when it has one
  if (r[kCount] < 2)
    throw usph::PassError(body_name(pass) +
                          " is a rigid body of 1 particle (where the behavior has weight); a rigid body needs at least "
                          "2 (a body is the particles of one set the behavior is on)");
  if (r[kFixed] > 0) {  // held in place (a fixed set, or a set held while the scene settles)
    s[kStarted] = 0;
    return;
  }
  if (needs_start(pass, r, s)) start(r, s);
  else s[kFirst] = 0;
  const double dt = pass.context().dt, M = r[kMass];
  const Vec c = load(s, kCentre), P = load(r, kMomentum), orbit = cross(c, P);
  const Vec V{P[0] / M, P[1] / M, P[2] / M};
  Vec L;
  for (int k = 0; k < 3; ++k) L[k] = r[kAngular + k] - orbit[k];  // about the centre
  if (pass.dimension() == 2) L[0] = L[1] = 0;                     // turns about z only
  turn(s, angular_velocity(s, L), dt);
  store(s, kOmega, angular_velocity(s, L));  // at the new orientation: Σ m r × v = L
  store(s, kVelocity, V);
  store(s, kCentre, {c[0] + dt * V[0], c[1] + dt * V[1], c[2] + dt * V[2]});
  s[kNextStep] = double(pass.step() + 1);
}

// ---- run -------------------------------------------------------------------------------------

void run(const usph::Pass& pass) {
  const std::span<double> s = pass.cluster_state();
  if (s[kStarted] == 0 || s[kNextStep] != double(pass.step() + 1)) return;  // not moved this step
  const auto weight = pass.weights();
  const auto x = pass.write_vec3(USPH_FIELD_POSITION);
  const auto v = pass.write_vec3(USPH_FIELD_VELOCITY);
  const auto offset = pass.write_vec3(kBodyOffset);
  const Quaternion q = load_quaternion(s);
  const Vec c = load(s, kCentre), V = load(s, kVelocity), omega = load(s, kOmega), c0 = load(s, kStartCentre);
  const float h = pass.dt();  // the engine integrates x += dt v in float, with dt as a float
  const bool planar = pass.dimension() == 2;
  for (const uint32_t k : pass.members()) {
    const float w = weight[k];
    if (w == 0.0f) continue;
    if (s[kFirst] != 0)
      offset.set(k, {float(x[k].x - c0[0]), float(x[k].y - c0[1]), planar ? 0.0f : float(x[k].z - c0[2])});
    const usph::Vec3 b = offset[k];
    const Vec arm = rotate(q, Vec{b.x, b.y, b.z});
    const Vec spin = cross(omega, arm);
    const Vec rigid_v{V[0] + spin[0], V[1] + spin[1], planar ? 0.0 : V[2] + spin[2]};
    const Vec rigid_x{c[0] + arm[0], c[1] + arm[1], planar ? double(x[k].z) : c[2] + arm[2]};
    const usph::Vec3 free_v = v[k], free_x = x[k] + h * free_v;  // what the others gave it
    const double keep = 1.0 - double(w);
    const Vec end_v{w * rigid_v[0] + keep * free_v.x, w * rigid_v[1] + keep * free_v.y, w * rigid_v[2] + keep * free_v.z};
    const usph::Vec3 velocity{float(end_v[0]), float(end_v[1]), float(end_v[2])};
    const Vec end_x{w * rigid_x[0] + keep * free_x.x, w * rigid_x[1] + keep * free_x.y, w * rigid_x[2] + keep * free_x.z};
    v.set(k, velocity);
    // Where the engine's x += dt v lands on the end position.
    x.set(k, {float(end_x[0] - h * velocity.x), float(end_x[1] - h * velocity.y),
              planar ? x[k].z : float(end_x[2] - h * velocity.z)});
  }
}

}  // namespace
}  // namespace usph_rigid
