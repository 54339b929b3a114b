// Particles to a watertight surface mesh: OpenVDB rasterizes a sphere per particle into a
// narrow-band level set (tools::ParticlesToLevelSet, after Zhu & Bridson 2005, "Animating sand
// as a fluid"), erodes it back to where the water ends, smooths it, and meshes its zero level
// (tools::volumeToMesh, dual contouring: closed and manifold for a closed level set).
#pragma once

#include <array>
#include <filesystem>
#include <memory>
#include <vector>

namespace usph::surface {

using Vec3f = std::array<float, 3>;

struct Settings {
  double spacing = 0;       // particle spacing h, m (> 0)
  double radius = 1.5;      // sphere radius rasterized per particle, in spacings [0.75, 8]
  int smoothing = 1;        // rounds of mean-curvature smoothing of the level set (0: none)
  double voxel = 1.0 / 3;   // voxel size, in spacings [0.05, 1]
};

struct Mesh {
  std::vector<Vec3f> vertices;
  std::vector<std::array<uint32_t, 3>> triangles;  // counter-clockwise seen from outside
};

// The level set, opaque here so that OpenVDB's headers stay inside engine/surface.
struct LevelSet;
struct LevelSetDeleter { void operator()(LevelSet*) const; };
using LevelSetPtr = std::unique_ptr<LevelSet, LevelSetDeleter>;

// The particles' level set: spheres of radius `radius` spacings, eroded so that the mean of a
// flat lattice face lies half a spacing beyond the outermost particle centres (each particle
// stands for a cube of side h), then smoothed. Throws std::invalid_argument for
// settings out of range.
LevelSetPtr particles_to_level_set(const std::vector<Vec3f>& positions, const Settings& settings);
Mesh level_set_to_mesh(const LevelSet& level_set);
void write_level_set(const LevelSet& level_set, const std::filesystem::path& file);  // .vdb

// The volume a closed, outward-oriented mesh encloses (divergence theorem), m^3.
double enclosed_volume(const Mesh& mesh);

}  // namespace usph::surface
