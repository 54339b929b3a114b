// Surface meshes (usph surface): a block of particles at rest, each standing for a cube h^3 of
// water, meshes to a closed surface enclosing N h^3 within 3%; a ball of particles to a mesh
// whose vertices lie within h/2 of the sphere of the same volume (issue 17's checks), at two
// spacings each. Particles at rest sit on the lattice the scene spawns them on.
#include "mesh_files.hpp"
#include "surface.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <map>
#include <numbers>

using namespace usph::surface;

namespace {

// Lattice points (spacing h, centred in their cells) of the box [0, side)^3 inside `keep`.
template <typename Keep>
std::vector<Vec3f> lattice(double side, double h, Keep keep) {
  std::vector<Vec3f> points;
  const int n = int(std::lround(side / h));
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j)
      for (int k = 0; k < n; ++k) {
        const Vec3f p{float((i + 0.5) * h), float((j + 0.5) * h), float((k + 0.5) * h)};
        if (keep(p)) points.push_back(p);
      }
  return points;
}

// At the default settings (what `usph surface` does unless told otherwise).
Mesh mesh_of(const std::vector<Vec3f>& points, double h) {
  Settings settings;
  settings.spacing = h;
  return level_set_to_mesh(*particles_to_level_set(points, settings));
}

// Closed and consistently oriented: every directed edge once, its reverse once.
bool watertight(const Mesh& mesh) {
  std::map<std::pair<uint32_t, uint32_t>, int> edges;
  for (const auto& t : mesh.triangles)
    for (int e = 0; e < 3; ++e) ++edges[{t[e], t[(e + 1) % 3]}];
  for (const auto& [edge, count] : edges) {
    const auto reverse = edges.find({edge.second, edge.first});
    if (count != 1 || reverse == edges.end() || reverse->second != 1) return false;
  }
  return !mesh.triangles.empty();
}

}  // namespace

TEST_CASE("surface: a resting block of water encloses its volume within 3%") {
  for (const double h : {0.02, 0.015}) {
    CAPTURE(h);
    const double side = 0.24;
    const auto points = lattice(side, h, [](const Vec3f&) { return true; });
    const Mesh mesh = mesh_of(points, h);
    CHECK(watertight(mesh));
    const double water = double(points.size()) * h * h * h;
    const double volume = enclosed_volume(mesh);
    MESSAGE("h = " << h << ": mesh volume " << volume << " m^3, water " << water << " m^3, "
                   << 100 * (volume - water) / water << " %");
    CHECK(std::abs(volume - water) < 0.03 * water);
  }
}

TEST_CASE("surface: a ball of particles meshes within half a spacing of its sphere") {
  for (const double h : {0.02, 0.015}) {
    CAPTURE(h);
    const double radius = 0.1, c = 0.12;
    const auto points = lattice(0.24, h, [&](const Vec3f& p) {
      return std::hypot(p[0] - c, p[1] - c, p[2] - c) <= radius;
    });
    const Mesh mesh = mesh_of(points, h);
    CHECK(watertight(mesh));
    const double sphere = std::cbrt(3 * double(points.size()) * h * h * h / (4 * std::numbers::pi));
    double worst = 0;
    for (const auto& v : mesh.vertices) worst = std::max(worst, std::abs(std::hypot(v[0] - c, v[1] - c, v[2] - c) - sphere));
    MESSAGE("h = " << h << ": sphere of the particles' volume r = " << sphere << " m; farthest vertex off it by "
                   << worst / h << " h");
    CHECK(worst < 0.5 * h);
  }
}

TEST_CASE("surface: mesh files") {
  Mesh mesh;
  mesh.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  mesh.triangles = {{0, 1, 2}};
  CHECK(obj_text(mesh).find("v 1 0 0\n") != std::string::npos);
  CHECK(obj_text(mesh).find("f 1 2 3\n") != std::string::npos);
  const std::string ply = ply_bytes(mesh);
  const auto header_end = ply.find("end_header\n") + 11;
  CHECK(ply.find("element face 1\n") != std::string::npos);
  CHECK(ply.size() == header_end + 3 * 12 + 13);
  Settings bad;
  CHECK_THROWS_WITH(particles_to_level_set({}, bad), "surface: spacing 0 must be > 0");
}
