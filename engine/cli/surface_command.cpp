#include "surface_command.hpp"

#include "progress.hpp"
#ifdef USPH_WITH_SURFACE
#include "export_folder.hpp"
#include "surface_folder.hpp"
#endif

#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <tbb/global_control.h>
#include <tbb/info.h>

namespace usph::cli {
namespace {

#ifdef USPH_WITH_SURFACE

// "meshing frame 3/40" in place on a terminal; nothing otherwise.
std::function<void(std::size_t, std::size_t)> counter(const char* what) {
  if (!stderr_is_terminal()) return {};
  return [what](std::size_t done, std::size_t total) {
    fmt::print(stderr, "\r{} frame {}/{}\033[K{}", what, done, total, done == total ? "\n" : "");
  };
}

int run_surface(const surface::FolderOptions& options) {
  try {
    const auto summary = surface::surface_folder(options);
    spdlog::info("meshed {} frames (spacing {:.4g} m) to {}", summary.meshes, summary.spacing, summary.out.string());
    return 0;
  } catch (const std::exception& e) {
    fmt::print(stderr, "usph: error: {}\n", e.what());
    return 1;
  }
}

template <typename T>
void set_if(const std::optional<T>& value, T& target) {
  if (value) target = *value;
}
#else
constexpr const char* kBuiltWithout =
    "this usph was built without surface meshes and viewer exports (CMake option USPH_WITH_SURFACE=OFF)";

int refuse(const char* command) {
  fmt::print(stderr, "usph: error: {}: {}\n", command, kBuiltWithout);
  return 1;
}
#endif

}  // namespace

CLI::App* add_surface_command(CLI::App& app, SurfaceArguments& args) {
  auto* command = app.add_subcommand("surface", "Turn the frames of a run into surface meshes (OpenVDB)");
  command->add_option("frames", args.frames, "Folder of frame_NNNNN.ply files")->required();
  command->add_option("--out", args.out, "Folder for surface_NNNNN.obj/.ply/.vdb (default: the frames folder)");
  command->add_option("--format", args.format, "Mesh file format: obj (default) or ply")->check(CLI::IsMember({"obj", "ply"}));
  command->add_flag("--level-set", args.level_set, "Also write each frame's level set as surface_NNNNN.vdb");
  command->add_option("--spacing", args.spacing, "Particle spacing, m (default: the cube root of the median particle volume)")
      ->check(CLI::PositiveNumber);
  command->add_option("--radius", args.radius, "Sphere radius per particle, in spacings (default 1.5)")->check(CLI::Range(0.75, 8.0));
  command->add_option("--smoothing", args.smoothing, "Rounds of mean-curvature smoothing (default 1)")->check(CLI::Range(0, 100));
  command->add_option("--voxel", args.voxel, "Voxel size, in spacings (default 1/3)")->check(CLI::Range(0.05, 1.0));
  command->add_option("--instances", args.instances,
                      "Mesh only particles whose weights in these behavior instances add to 1/2 or more (default: every particle not fixed)")
      ->delimiter(',');
  command->add_option("--threads", args.threads, "Worker threads (default: all cores)")->check(CLI::Range(1, 1024));
  return command;
}

CLI::App* add_export_command(CLI::App& app, ExportArguments& args) {
  auto* command = app.add_subcommand("export", "Convert the frames of a run for ParaView (vtp) or Houdini (vdb points)");
  command->add_option("frames", args.frames, "Folder of frame_NNNNN.ply files")->required();
  command->add_option("--out", args.out, "Folder for the files (default: the frames folder)");
  command->add_option("--format", args.format,
                      "vtp: frame_NNNNN.vtp and the time series frames.pvd (ParaView, VisIt); vdb: frame_NNNNN.vdb, OpenVDB points (Houdini)")
      ->check(CLI::IsMember({"vtp", "vdb"}));
  command->add_option("--threads", args.threads, "Worker threads (default: all cores)")->check(CLI::Range(1, 1024));
  return command;
}

std::string surface_refusal(const engine::SceneDesc& scene) {
#ifdef USPH_WITH_SURFACE
  (void)scene;
  return {};
#else
  return scene.surface.given ? kBuiltWithout : "";
#endif
}

#ifdef USPH_WITH_SURFACE
int command_surface(const SurfaceArguments& args) {
  const int threads = args.threads > 0 ? args.threads : tbb::info::default_concurrency();
  tbb::global_control parallelism(tbb::global_control::max_allowed_parallelism, std::size_t(threads));
  surface::FolderOptions options;
  options.frames = args.frames;
  options.out = args.out;
  options.format = args.format;
  options.level_set = args.level_set;
  options.instances = args.instances;
  set_if(args.spacing, options.settings.spacing);
  set_if(args.radius, options.settings.radius);
  set_if(args.voxel, options.settings.voxel);
  set_if(args.smoothing, options.settings.smoothing);
  options.on_mesh = counter("meshing");
  return run_surface(options);
}

int surface_after_run(const engine::SceneDesc& scene, const std::filesystem::path& frames) {
  if (!scene.surface.given) return 0;
  surface::FolderOptions options;
  options.frames = frames;
  options.format = scene.surface.format;
  options.level_set = scene.surface.level_set;
  options.instances = scene.surface.instances;
  options.settings.spacing = scene.spacing;
  set_if(scene.surface.radius, options.settings.radius);
  set_if(scene.surface.voxel, options.settings.voxel);
  set_if(scene.surface.smoothing, options.settings.smoothing);
  options.on_mesh = counter("meshing");
  return run_surface(options);
}

int command_export(const ExportArguments& args) {
  const int threads = args.threads > 0 ? args.threads : tbb::info::default_concurrency();
  tbb::global_control parallelism(tbb::global_control::max_allowed_parallelism, std::size_t(threads));
  surface::ExportOptions options;
  options.frames = args.frames;
  options.out = args.out;
  options.format = args.format;
  options.on_file = counter("exporting");
  try {
    const auto summary = surface::export_folder(options);
    spdlog::info("exported {} frames as {} to {}{}", summary.files, args.format, summary.out.string(),
                 summary.collection.empty() ? "" : "; open " + summary.collection.string() + " in ParaView");
    return 0;
  } catch (const std::exception& e) {
    fmt::print(stderr, "usph: error: {}\n", e.what());
    return 1;
  }
}

#else
int command_surface(const SurfaceArguments&) { return refuse("surface"); }
int surface_after_run(const engine::SceneDesc& scene, const std::filesystem::path&) {
  return scene.surface.given ? refuse("output.surface") : 0;
}
int command_export(const ExportArguments&) { return refuse("export"); }
#endif

}  // namespace usph::cli
