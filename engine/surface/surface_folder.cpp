#include "surface_folder.hpp"

#include "mesh_files.hpp"
#include "scene.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace usph::surface {
namespace {

namespace fs = std::filesystem;

const std::vector<float>& column(const engine::PlyFrame& frame, const std::string& name) {
  const auto* values = frame.find(name);
  if (!values) throw std::runtime_error(fmt::format("{}: no field '{}' in the frame", frame.file.string(), name));
  return *values;
}

// Per particle, the sum of its weights in `instances`.
std::vector<float> weight_sums(const engine::PlyFrame& frame, const std::vector<std::string>& instances) {
  std::vector<std::string> all;
  for (const auto& name : frame.names)
    if (name.starts_with("weight_")) all.push_back(name.substr(7));
  std::vector<float> sums(frame.count, 0.0f);
  for (const auto& instance : instances) {
    const auto* weights = frame.find("weight_" + instance);
    if (!weights)
      throw std::runtime_error(fmt::format("{}: no behavior instance '{}' in the frame (no field 'weight_{}'){}",
                                           frame.file.string(), instance, instance, engine::suggest(instance, all)));
    for (uint32_t i = 0; i < frame.count; ++i) sums[i] += (*weights)[i];
  }
  return sums;
}

}  // namespace

std::vector<Vec3f> surface_particles(const engine::PlyFrame& frame, const std::vector<std::string>& instances) {
  const auto &x = column(frame, "x"), &y = column(frame, "y"), &z = column(frame, "z");
  const auto* fixed = frame.find("fixed");
  const auto sums = weight_sums(frame, instances);
  std::vector<Vec3f> positions;
  for (uint32_t i = 0; i < frame.count; ++i) {
    if (fixed && (*fixed)[i] != 0) continue;
    if (!instances.empty() && sums[i] < 0.5f) continue;
    positions.push_back({x[i], y[i], z[i]});
  }
  return positions;
}

double spacing_of(const engine::PlyFrame& frame) {
  const auto& z = column(frame, "z");
  if (frame.count > 0 && std::all_of(z.begin(), z.end(), [&](float v) { return v == z.front(); }))
    throw std::runtime_error(fmt::format("{}: the frame is flat (every z is {}): a surface mesh needs 3D particles",
                                         frame.file.string(), z.front()));
  const auto* volume = frame.find("volume");
  if (!volume || volume->empty())
    throw std::runtime_error(fmt::format("{}: no field 'volume' to take the spacing from; give --spacing", frame.file.string()));
  std::vector<float> sorted = *volume;
  std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
  const double h = std::cbrt(double(sorted[sorted.size() / 2]));
  if (!(h > 0)) throw std::runtime_error(fmt::format("{}: particle volumes are not positive; give --spacing", frame.file.string()));
  return h;
}

FolderSummary surface_folder(const FolderOptions& options) {
  const auto frames = engine::require_frames(options.frames);
  if (options.format != "obj" && options.format != "ply")
    throw std::runtime_error(fmt::format("unknown mesh format '{}'; expected 'obj' or 'ply'", options.format));
  FolderSummary summary;
  summary.out = options.out.empty() ? options.frames : options.out;
  engine::require_writable_folder(summary.out);
  Settings settings = options.settings;
  for (const auto& file : frames) {
    const engine::PlyFrame frame = engine::read_ply_frame(file);
    if (settings.spacing <= 0) settings.spacing = spacing_of(frame);
    const std::string stem = "surface" + file.stem().string().substr(5);  // frame_00012 -> surface_00012
    const auto level_set = particles_to_level_set(surface_particles(frame, options.instances), settings);
    write_mesh(level_set_to_mesh(*level_set), summary.out / (stem + "." + options.format), options.format);
    if (options.level_set) write_level_set(*level_set, summary.out / (stem + ".vdb"));
    ++summary.meshes;
    if (options.on_mesh) options.on_mesh(summary.meshes, frames.size());
  }
  summary.spacing = settings.spacing;
  return summary;
}

}  // namespace usph::surface
