// `usph surface FRAMES_DIR` (and the scene's output.surface after `usph run`) and
// `usph export FRAMES_DIR`: surface meshes and the files viewers read (engine/surface).
#pragma once

#include "scene.hpp"

#include <CLI/CLI.hpp>

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace usph::cli {

struct SurfaceArguments {
  std::filesystem::path frames, out;
  std::optional<double> spacing, radius, voxel;
  std::optional<int> smoothing;
  std::string format = "obj";
  bool level_set = false;
  std::vector<std::string> instances;
  int threads = 0;
};

struct ExportArguments {
  std::filesystem::path frames, out;
  std::string format = "vtp";
  int threads = 0;
};

CLI::App* add_surface_command(CLI::App& app, SurfaceArguments& args);
CLI::App* add_export_command(CLI::App& app, ExportArguments& args);

// Return the exit status; errors printed as "usph: error: ...".
int command_surface(const SurfaceArguments& args);
int command_export(const ExportArguments& args);
// Empty, or why this build cannot do what the scene's output.surface asks (checked before a run).
std::string surface_refusal(const engine::SceneDesc& scene);
// After `usph run`: the frames in `frames` meshed as the scene's output.surface asks, if it does.
int surface_after_run(const engine::SceneDesc& scene, const std::filesystem::path& frames);

}  // namespace usph::cli
