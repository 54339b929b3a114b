// `usph surface` and the scene's output.surface: every frame of a folder to a surface mesh
// surface_NNNNN.obj (or .ply), and optionally its level set surface_NNNNN.vdb.
#pragma once

#include "ply_reader.hpp"
#include "surface.hpp"

#include <filesystem>
#include <functional>
#include <string>
#include <vector>

namespace usph::surface {

struct FolderOptions {
  std::filesystem::path frames;     // holds frame_NNNNN.ply
  std::filesystem::path out;        // empty: beside the frames
  Settings settings;                // spacing 0: from the frames' particle volumes
  std::string format = "obj";       // or "ply"
  bool level_set = false;           // also surface_NNNNN.vdb
  std::vector<std::string> instances;  // mesh the particles mostly of these behavior instances; empty: all not fixed
  std::function<void(std::size_t done, std::size_t total)> on_mesh;
};

struct FolderSummary {
  std::size_t meshes = 0;
  std::filesystem::path out;
  double spacing = 0;  // the one used
};

// The positions to mesh: not fixed and, with instances, whose weights in them add to at
// least 1/2. Throws std::runtime_error naming the frame for an instance it lacks.
std::vector<Vec3f> surface_particles(const engine::PlyFrame& frame, const std::vector<std::string>& instances);
// h from the frame: the cube root of the median particle volume. Throws when the frame has
// no `volume` field or is flat (2D: z all equal; a surface mesh needs 3D particles).
double spacing_of(const engine::PlyFrame& frame);

// Throws std::runtime_error (std::invalid_argument for bad settings) with a one-line message:
// no frames, an unwritable output folder, a frame that cannot be read, a 2D frame, an unknown
// instance.
FolderSummary surface_folder(const FolderOptions& options);

}  // namespace usph::surface
