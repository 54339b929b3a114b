// usph/inertia.hpp: a rigid body's centre and inertia from its members' mass moments, and the
// inertia's inverse, against values worked by hand.
#include <usph/inertia.hpp>

#include <doctest/doctest.h>

#include <array>
#include <vector>

namespace {

struct Point {
  double m, x, y, z;
};

// The sums a cluster pass reduces: sum m x and sum m x x^T (xx, yy, zz, xy, xz, yz).
struct Sums {
  double mass = 0, first[3] = {0, 0, 0}, second[6] = {0, 0, 0, 0, 0, 0};
};
Sums sums_of(const std::vector<Point>& points) {
  Sums s;
  for (const Point& p : points) {
    s.mass += p.m;
    const double x[3] = {p.x, p.y, p.z};
    for (int k = 0; k < 3; ++k) s.first[k] += p.m * x[k];
    const double second[6] = {x[0] * x[0], x[1] * x[1], x[2] * x[2], x[0] * x[1], x[0] * x[2], x[1] * x[2]};
    for (int k = 0; k < 6; ++k) s.second[k] += p.m * second[k];
  }
  return s;
}

}  // namespace

TEST_CASE("inertia: centre and inertia of point masses, by hand") {
  // Masses 1 at (1, 0, 0) and (-1, 0, 0), 2 at (0, 1, 0) and (0, -1, 0), shifted by (3, -2, 5):
  // centre (3, -2, 5); about it I_xx = 2 m y^2 = 4, I_yy = 2 x^2 = 2, I_zz = 6, no products.
  std::vector<Point> points{{1, 1, 0, 0}, {1, -1, 0, 0}, {2, 0, 1, 0}, {2, 0, -1, 0}};
  for (Point& p : points) p.x += 3, p.y -= 2, p.z += 5;
  const Sums s = sums_of(points);
  const usph::CentreAndInertia body = usph::centre_and_inertia(s.mass, s.first, s.second);
  CHECK(body.centre[0] == doctest::Approx(3));
  CHECK(body.centre[1] == doctest::Approx(-2));
  CHECK(body.centre[2] == doctest::Approx(5));
  const std::array<double, 6> expected{4, 2, 6, 0, 0, 0};
  for (int k = 0; k < 6; ++k) CHECK(body.inertia[k] == doctest::Approx(expected[k]).epsilon(1e-12).scale(1));
  // A product of inertia: masses 1 at (1, 1, 0) and (-1, -1, 0): I_xy = -sum m x y = -2.
  const Sums d = sums_of({{1, 1, 1, 0}, {1, -1, -1, 0}});
  const usph::SymmetricTensor I = usph::centre_and_inertia(d.mass, d.first, d.second).inertia;
  CHECK(I[3] == doctest::Approx(-2));
  CHECK(I[0] == doctest::Approx(2));
  CHECK(I[2] == doctest::Approx(4));
}

TEST_CASE("inertia: the inverse times the tensor is the identity; a line is regularised") {
  const usph::SymmetricTensor I{5, 4, 3, 1, -0.5, 0.25};
  const usph::SymmetricTensor inverse = usph::inverse_inertia(I);
  const usph::Vector3d axes[3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  for (int a = 0; a < 3; ++a) {
    const usph::Vector3d column = usph::times(I, usph::times(inverse, axes[a]));
    for (int b = 0; b < 3; ++b) CHECK(column[b] == doctest::Approx(a == b ? 1.0 : 0.0).scale(1));
  }
  // Two masses on the x axis: no inertia about x. The inverse stays finite: about x it is
  // 1 / (1e-3 tr I), about y and z 1 / (I + 1e-3 tr I).
  const Sums s = sums_of({{1, 1, 0, 0}, {1, -1, 0, 0}});
  const usph::SymmetricTensor line = usph::centre_and_inertia(s.mass, s.first, s.second).inertia;
  CHECK(line[0] == doctest::Approx(0).scale(1));
  const usph::SymmetricTensor regular = usph::inverse_inertia(line);
  const double trace = 4;  // I_yy = I_zz = 2
  CHECK(regular[0] == doctest::Approx(1 / (1e-3 * trace)));
  CHECK(regular[1] == doctest::Approx(1 / (2 + 1e-3 * trace)));
  // No body: zero.
  for (const double v : usph::inverse_inertia({0, 0, 0, 0, 0, 0})) CHECK(v == 0);
}
