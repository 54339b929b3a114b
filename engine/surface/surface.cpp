#include "surface.hpp"

#include <fmt/format.h>
#include <openvdb/openvdb.h>
#include <openvdb/tools/LevelSetFilter.h>
#include <openvdb/tools/ParticlesToLevelSet.h>
#include <openvdb/tools/VolumeToMesh.h>

#include <cmath>
#include <mutex>
#include <stdexcept>

namespace usph::surface {

struct LevelSet {
  openvdb::FloatGrid::Ptr grid;
};

void LevelSetDeleter::operator()(LevelSet* level_set) const { delete level_set; }

namespace {

void initialize_openvdb() {
  static std::once_flag once;
  std::call_once(once, [] { openvdb::initialize(); });
}

// What ParticlesToLevelSet reads: positions, one radius for all.
class ParticleList {
 public:
  using PosType = openvdb::Vec3R;
  ParticleList(const std::vector<Vec3f>& positions, double radius) : positions_(positions), radius_(radius) {}
  std::size_t size() const { return positions_.size(); }
  void getPos(std::size_t n, openvdb::Vec3R& xyz) const { xyz = {positions_[n][0], positions_[n][1], positions_[n][2]}; }
  void getPosRad(std::size_t n, openvdb::Vec3R& xyz, openvdb::Real& radius) const {
    getPos(n, xyz);
    radius = radius_;
  }

 private:
  const std::vector<Vec3f>& positions_;
  double radius_;
};

// The mean height, over a square lattice of spheres of radius r (spacing 1), of their union's
// top above the centres' plane: the mean of sqrt(r^2 - d^2), d the distance to the nearest
// centre. Eroding by it less 1/2 puts a flat face's mean half a spacing beyond the centres.
double mean_face_height(double r) {
  constexpr int kSamples = 64;
  double sum = 0;
  for (int a = 0; a < kSamples; ++a)
    for (int b = 0; b < kSamples; ++b) {
      const double x = (a + 0.5) / kSamples - 0.5, y = (b + 0.5) / kSamples - 0.5;
      sum += std::sqrt(std::max(0.0, r * r - x * x - y * y));
    }
  return sum / (kSamples * kSamples);
}

void validate(const Settings& s) {
  if (!(s.spacing > 0)) throw std::invalid_argument(fmt::format("surface: spacing {} must be > 0", s.spacing));
  if (!(s.radius >= 0.75 && s.radius <= 8))
    throw std::invalid_argument(fmt::format("surface: radius {} spacings must be in [0.75, 8]", s.radius));
  if (!(s.voxel >= 0.05 && s.voxel <= 1))
    throw std::invalid_argument(fmt::format("surface: voxel {} spacings must be in [0.05, 1]", s.voxel));
  if (s.smoothing < 0 || s.smoothing > 100)
    throw std::invalid_argument(fmt::format("surface: smoothing {} must be in [0, 100]", s.smoothing));
}

}  // namespace

LevelSetPtr particles_to_level_set(const std::vector<Vec3f>& positions, const Settings& settings) {
  validate(settings);
  initialize_openvdb();
  const double h = settings.spacing, voxel = settings.voxel * h;
  const double erosion = (mean_face_height(settings.radius) - 0.5) * h;
  // The band must reach the eroded surface inside, with the filters' stencil around it.
  const double half_width = std::ceil(erosion / voxel) + 3;
  auto grid = openvdb::createLevelSet<openvdb::FloatGrid>(voxel, half_width);
  grid->setName("surface");
  openvdb::tools::ParticlesToLevelSet<openvdb::FloatGrid> raster(*grid);
  raster.setRmin(1);  // voxels; the defaults' 1.5 would drop spheres at the coarsest settings
  raster.rasterizeSpheres(ParticleList(positions, settings.radius * h));
  raster.finalize(true);
  openvdb::tools::LevelSetFilter<openvdb::FloatGrid> filter(*grid);
  filter.offset(float(erosion));
  for (int i = 0; i < settings.smoothing; ++i) filter.meanCurvature();
  return LevelSetPtr(new LevelSet{grid});
}

Mesh level_set_to_mesh(const LevelSet& level_set) {
  std::vector<openvdb::Vec3s> points;
  std::vector<openvdb::Vec3I> triangles;
  std::vector<openvdb::Vec4I> quads;
  openvdb::tools::volumeToMesh(*level_set.grid, points, triangles, quads, 0.0, 0.0);
  Mesh mesh;
  mesh.vertices.reserve(points.size());
  for (const auto& p : points) mesh.vertices.push_back({p.x(), p.y(), p.z()});
  // volumeToMesh winds its polygons clockwise seen from outside: reversed here.
  mesh.triangles.reserve(triangles.size() + 2 * quads.size());
  for (const auto& t : triangles) mesh.triangles.push_back({t[2], t[1], t[0]});
  for (const auto& q : quads) {
    mesh.triangles.push_back({q[2], q[1], q[0]});
    mesh.triangles.push_back({q[3], q[2], q[0]});
  }
  return mesh;
}

void write_level_set(const LevelSet& level_set, const std::filesystem::path& file) {
  try {
    openvdb::io::File out(file.string());
    out.write({level_set.grid});
    out.close();
  } catch (const openvdb::Exception& e) {
    throw std::runtime_error(fmt::format("{}: cannot write the level set: {}", file.string(), e.what()));
  }
}

double enclosed_volume(const Mesh& mesh) {
  double six_volume = 0;
  for (const auto& t : mesh.triangles) {
    const Vec3f &a = mesh.vertices[t[0]], &b = mesh.vertices[t[1]], &c = mesh.vertices[t[2]];
    six_volume += double(a[0]) * (double(b[1]) * c[2] - double(b[2]) * c[1]) -
                  double(a[1]) * (double(b[0]) * c[2] - double(b[2]) * c[0]) +
                  double(a[2]) * (double(b[0]) * c[1] - double(b[1]) * c[0]);
  }
  return six_volume / 6;
}

}  // namespace usph::surface
