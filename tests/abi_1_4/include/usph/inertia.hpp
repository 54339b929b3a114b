// Rigid-body helpers for cluster passes (header only, no ABI): a body's centre and inertia from
// the mass moments its members sum, and the inverse of that inertia. plugins/rigid and sand's
// rigid regions use them; any plugin that moves clusters as rigid bodies can.
#pragma once

#include <array>

namespace usph {

using Vector3d = std::array<double, 3>;
using SymmetricTensor = std::array<double, 6>;  // xx, yy, zz, xy, xz, yz

struct CentreAndInertia {
  Vector3d centre;
  SymmetricTensor inertia;  // about the centre
};

// Of point masses from their sums: mass M = sum m, first moment sum m x, second moments
// sum m x x^T (xx, yy, zz, xy, xz, yz). The centre c = first / M; about it J = second - M c c^T
// and the inertia I = tr(J) 1 - J. In 2D (every z 0) I_zz = J_xx + J_yy. M must be positive.
inline CentreAndInertia centre_and_inertia(double mass, const double* first, const double* second) {
  const Vector3d c{first[0] / mass, first[1] / mass, first[2] / mass};
  const double J[6] = {second[0] - mass * c[0] * c[0], second[1] - mass * c[1] * c[1],
                       second[2] - mass * c[2] * c[2], second[3] - mass * c[0] * c[1],
                       second[4] - mass * c[0] * c[2], second[5] - mass * c[1] * c[2]};
  const double trace = J[0] + J[1] + J[2];
  return {c, {trace - J[0], trace - J[1], trace - J[2], -J[3], -J[4], -J[5]}};
}

// I^-1 of a symmetric inertia tensor; zero for tr I <= 0 (no body). A body with no extent across
// some axis (a line of particles) has a singular I: it gets 1e-3 tr I added on the diagonal, so
// it does not spin about that axis without resistance.
inline SymmetricTensor inverse_inertia(SymmetricTensor I) {
  const double trace = I[0] + I[1] + I[2];
  if (!(trace > 0)) return {};
  const auto det = [&] {
    return I[0] * (I[1] * I[2] - I[5] * I[5]) - I[3] * (I[3] * I[2] - I[5] * I[4]) + I[4] * (I[3] * I[5] - I[1] * I[4]);
  };
  if (det() <= 1e-9 * trace * trace * trace)
    for (int c = 0; c < 3; ++c) I[c] += 1e-3 * trace;
  const double d = det();
  return {(I[1] * I[2] - I[5] * I[5]) / d, (I[0] * I[2] - I[4] * I[4]) / d, (I[0] * I[1] - I[3] * I[3]) / d,
          (I[4] * I[5] - I[3] * I[2]) / d, (I[3] * I[5] - I[4] * I[1]) / d, (I[3] * I[4] - I[0] * I[5]) / d};
}

// S v for a symmetric S.
inline Vector3d times(const SymmetricTensor& S, const Vector3d& v) {
  return {S[0] * v[0] + S[3] * v[1] + S[4] * v[2], S[3] * v[0] + S[1] * v[1] + S[5] * v[2],
          S[4] * v[0] + S[5] * v[1] + S[2] * v[2]};
}

}  // namespace usph
