// usph — the command line: plugins, run, graph, validate, conform, render, surface, export.
#include "conform.hpp"
#include "progress.hpp"
#include "render_command.hpp"
#include "surface_command.hpp"
#include "plugin_report.hpp"
#include "registry.hpp"
#include "runner.hpp"
#include "scene.hpp"
#include "simulation.hpp"
#include "spawn.hpp"

#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <tbb/global_control.h>
#include <tbb/info.h>

#include <cmath>
#include <csignal>
#include <cstdio>
#include <iostream>
#include <memory>
#include <optional>

namespace fs = std::filesystem;
using namespace usph::engine;

namespace {

// Exit codes: 0 success, 1 bad input or a failed run, 2 bad command line (CLI11), 130 stopped.
constexpr int kFailure = 1;
constexpr int kInterrupted = kStoppedAtOnce;  // stopped by SIGINT or SIGTERM: with a checkpoint, or at once (runner.hpp)

void print_error(const std::string& message) { fmt::print(stderr, "usph: error: {}\n", message); }

struct LoadedScene {
  std::unique_ptr<Registry> registry;
  SceneDesc scene;
};

// Reads a scene, loads the plugins it may use and resolves its behaviors. Prints every error
// found and returns nothing when there was any.
std::optional<LoadedScene> load_scene(const fs::path& file, const std::vector<fs::path>& plugin_path) {
  SceneErrors errors(file);
  LoadedScene loaded{std::make_unique<Registry>(), read_scene(file, errors)};
  // Resolve even when reading found errors, so one run reports all of them.
  loaded.registry->load_directories(plugin_search_path(plugin_path, loaded.scene.plugin_path));
  resolve_behaviors(loaded.scene, *loaded.registry, errors);
  if (errors.empty()) return loaded;
  for (const auto& line : errors.lines()) fmt::print(stderr, "usph: error: {}\n", line);
  for (const auto& failure : loaded.registry->failures())
    fmt::print(stderr, "usph: note: plugin {} was refused: {}\n", failure.file.string(), failure.reason);
  return std::nullopt;
}

std::unique_ptr<Simulation> make_simulation(const LoadedScene& loaded) {
  try {
    return std::make_unique<Simulation>(loaded.scene);
  } catch (const std::invalid_argument& e) {
    print_error(e.what());
  } catch (const SimulationError& e) {
    print_error(e.what());
  }
  return nullptr;
}

// Refuses a scene whose particles would not fit in the memory available, before allocating.
bool fits_in_memory(const SceneDesc& scene, bool force) {
  const double particles = approximate_particle_count(scene);
  const double needed = particles * estimated_bytes_per_particle(scene);
  const double available = available_memory_bytes();
  if (available <= 0 || needed < 0.9 * available) return true;
  const std::string message = fmt::format("{}: the scene holds about {:.3g} particles needing about {:.1f} GiB; {:.1f} GiB are available",
                                          scene.file.string(), particles, needed / (1 << 30), available / (1 << 30));
  if (force) {
    spdlog::warn("{} (--force: running anyway)", message);
    return true;
  }
  print_error(message + " (--force runs it anyway)");
  return false;
}

int command_plugins(const std::vector<fs::path>& plugin_path, bool json, bool markdown) {
  Registry registry;
  const auto folders = plugin_search_path(plugin_path, {});
  registry.load_directories(folders);
  if (json) fmt::print("{}\n", plugins_json(registry, folders).dump(2));
  else if (markdown) fmt::print("{}", plugins_markdown(registry));
  else fmt::print("{}", plugins_text(registry, folders));
  return 0;
}

int command_validate(const fs::path& file, const std::vector<fs::path>& plugin_path) {
  auto loaded = load_scene(file, plugin_path);
  if (!loaded) return kFailure;
  if (!fits_in_memory(loaded->scene, false)) return kFailure;
  auto simulation = make_simulation(*loaded);
  if (!simulation) return kFailure;
  try {
    if (const auto unstable = simulation->unstable_fixed_step()) {
      print_error(*unstable);
      return kFailure;
    }
  } catch (const SimulationError& e) {  // a time-step bound that failed
    print_error(e.what());
    return kFailure;
  }
  fmt::print("{}: ok: {} particles in {} sets, {} behavior instances, {} passes in {} groups\n", file.string(),
             simulation->particles().size(), loaded->scene.sets.size(), loaded->scene.behaviors.size(),
             simulation->graph().nodes().size(), simulation->graph().groups().size());
  return 0;
}

int command_graph(const fs::path& file, const std::vector<fs::path>& plugin_path, double time, bool dot) {
  auto loaded = load_scene(file, plugin_path);
  if (!loaded) return kFailure;
  auto simulation = make_simulation(*loaded);
  if (!simulation) return kFailure;
  simulation->prepare_at(time);
  if (dot) fmt::print("{}", simulation->graph().dot());
  else fmt::print("pass graph of {} at t = {} s\n{}", file.string(), time, simulation->graph().text());
  return 0;
}

struct RunArguments {
  fs::path scene;
  fs::path out;
  std::optional<double> end_time;
  int threads = 0;
  fs::path stats;
  bool quiet = false;
  std::optional<uint64_t> checkpoint_every;
  bool resume = false;
  bool debug = false;
  bool force = false;
  double pass_timeout = 0;
  double stop_grace = 10;
  bool preview = false;                  // --preview (or --video): render the frames afterwards
  usph::cli::RenderArguments image;      // their image options
};

// On a terminal and without -q, a progress bar instead of a log line per frame.
std::unique_ptr<usph::cli::ProgressBar> attach_progress_bar(RunOptions& options, const SceneDesc& scene, bool quiet) {
  if (quiet || !usph::cli::stderr_is_terminal()) return nullptr;
  // Frame k at k / rate, and one at the end time when it falls between two.
  const auto frames = uint64_t(std::ceil(options.end_time * scene.frame_rate - 1e-6)) + 1;
  auto bar = std::make_unique<usph::cli::ProgressBar>(options.end_time, frames);
  options.progress = false;
  options.on_step = [bar = bar.get()](const Simulation& simulation, uint64_t written) {
    bar->update(simulation.time(), written, simulation.step_count());
  };
  return bar;
}

// usph run --preview / --video: the frames just written, drawn with the scene's camera.
int render_preview(const RunArguments& args, const RunOptions& options, const SceneDesc& scene) {
  if (!args.preview && !args.image.video) return 0;
  return usph::cli::render_frames(args.image, options.output_folder, scene.camera);
}

extern "C" void on_stop_signal(int) { request_stop(); }

int command_run(const RunArguments& args, const std::vector<fs::path>& plugin_path) {
  auto loaded = load_scene(args.scene, plugin_path);
  if (!loaded) return kFailure;
  if (const auto why = usph::cli::surface_refusal(loaded->scene); !why.empty()) {
    print_error(fmt::format("{}:/output/surface: {}", args.scene.string(), why));
    return kFailure;
  }
  if (!fits_in_memory(loaded->scene, args.force)) return kFailure;
  const int threads = args.threads > 0 ? args.threads : tbb::info::default_concurrency();
  tbb::global_control parallelism(tbb::global_control::max_allowed_parallelism, std::size_t(threads));
  auto simulation = make_simulation(*loaded);
  if (!simulation) return kFailure;
  simulation->set_debug(args.debug);
  simulation->set_allow_unstable_step(args.force);
  RunOptions options;
  options.output_folder = args.out.empty() ? loaded->scene.output_folder : args.out;
  options.end_time = args.end_time.value_or(loaded->scene.end_time);
  options.progress = !args.quiet;
  options.checkpoint_every = args.checkpoint_every.value_or(loaded->scene.checkpoint_every);
  options.resume = args.resume;
  options.pass_timeout = args.pass_timeout;
  options.stop_grace = args.stop_grace;
  auto progress_bar = attach_progress_bar(options, loaded->scene, args.quiet);
  spdlog::info("{}: {} particles, {} threads, until t = {} s, frames to {}", args.scene.string(),
               simulation->particles().size(), threads, options.end_time, options.output_folder.string());
  std::signal(SIGINT, on_stop_signal);
  std::signal(SIGTERM, on_stop_signal);
  RunSummary summary;
  int status = 0;
  try {
    summary = run_to_end(*simulation, options);
  } catch (const std::exception& e) {
    if (progress_bar) progress_bar->finish();
    print_error(e.what());
    status = kFailure;
  }
  if (progress_bar && status == 0) progress_bar->finish();
  if (!args.stats.empty()) {
    try {
      write_file_atomically(args.stats, run_statistics(*simulation, summary, threads).dump(2) + "\n");
    } catch (const std::exception& e) {
      print_error(e.what());
      status = kFailure;
    }
  }
  if (summary.interrupted) {
    fmt::print(stderr, "usph: stopped at t = {:.6g} s after {} frames; checkpoint {}; continue with: usph run {} --out {} --resume\n",
               simulation->time(), summary.frames, summary.last_checkpoint.string(), args.scene.string(),
               options.output_folder.string());
    return kInterrupted;
  }
  if (status == 0)
    spdlog::info("done: {} steps, {} frames, {:.2f} s wall, {:.3f} ms per step", simulation->step_count(),
                 summary.frames, summary.wall_seconds,
                 1e3 * simulation->step_times().total / std::max<double>(1, double(simulation->step_durations().size())));
  if (status == 0 && summary.steps_run > 0)
    spdlog::info("step size: mean {:.3g} s, min {:.3g} s, max {:.3g} s", summary.step_sum / double(summary.steps_run),
                 summary.smallest_step, summary.largest_step);
  if (status == 0) status = render_preview(args, options, loaded->scene);
  if (status == 0) status = usph::cli::surface_after_run(loaded->scene, options.output_folder);
  for (const auto& it : simulation->iteration_stats())
    spdlog::info("iteration {}.{}: {:.2f} rounds per step (at most {}), {} of {} steps stopped at the maximum", it.behavior,
                 it.iteration, it.steps ? double(it.rounds) / double(it.steps) : 0.0, it.most_rounds, it.unconverged_steps,
                 it.steps);
  return status;
}

struct ConformArguments {
  fs::path plugin;
  std::string behavior;
  bool json = false;
  int threads = 2;
  std::vector<std::string> settings;  // NAME=VALUE
  std::vector<std::string> with;      // plugin files or behavior ids
  std::vector<std::string> fields;    // NAME=VALUE
  double timeout = 10;
  uint64_t memory_mib = 4096;
};

// --set (--field) NAME=VALUE: VALUE as JSON (a number, [x, y, z], true) or else as a string.
nlohmann::json property_settings(const std::vector<std::string>& settings, const char* option = "--set") {
  nlohmann::json properties = nlohmann::json::object();
  for (const std::string& setting : settings) {
    const auto equals = setting.find('=');
    if (equals == std::string::npos || equals == 0)
      throw std::invalid_argument(fmt::format("{} {}: expected NAME=VALUE", option, setting));
    const std::string value = setting.substr(equals + 1);
    nlohmann::json parsed = nlohmann::json::parse(value, nullptr, false);
    properties[setting.substr(0, equals)] = parsed.is_discarded() ? nlohmann::json(value) : parsed;
  }
  return properties;
}

// Exit 0 only when every check held.
int command_conform(const ConformArguments& args, const std::vector<fs::path>& plugin_path) {
  conform::Options options;
  options.behavior = args.behavior;
  options.threads = args.threads;
  options.with = args.with;
  options.plugin_path = plugin_path;
  options.timeout = args.timeout;
  options.memory_mib = args.memory_mib;
  try {
    options.properties = property_settings(args.settings);
    options.fields = property_settings(args.fields, "--field");
    const conform::Report report = conform::check_plugin_in_child(args.plugin, options);
    if (args.json) fmt::print("{}\n", report.json().dump(2));
    else fmt::print("{}", report.text());
    return report.passed() ? 0 : kFailure;
  } catch (const std::invalid_argument& e) {
    print_error(e.what());
    return kFailure;
  }
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"usph — unified SPH with run-time behavior plugins", "usph"};
  app.set_version_flag("--version", std::string("usph ") + USPH_VERSION);
  app.require_subcommand(1);
  std::vector<fs::path> plugin_path;
  bool verbose = false;
  app.add_option("--plugin-path", plugin_path, "Folder to load plugins from (repeatable; searched first)");
  app.add_flag("-v,--verbose", verbose, "Log debug messages");

  bool json = false, markdown = false;
  auto* plugins = app.add_subcommand("plugins", "List the behaviors found on the plugin path");
  plugins->add_flag("--json", json, "Print as JSON");
  plugins->add_flag("--markdown", markdown, "Print the reference pages as Markdown");
  plugins->add_option("--plugin-path", plugin_path, "Folder to load plugins from (repeatable)");

  RunArguments run;
  auto* run_command = app.add_subcommand("run", "Simulate a scene and write frames");
  run_command->add_option("scene", run.scene, "Scene file")->required();
  run_command->add_option("--out", run.out, "Output folder (default: the scene's output.folder)");
  run_command->add_option("--end-time", run.end_time, "Simulated time to stop at, s")->check(CLI::PositiveNumber);
  run_command->add_option("--threads", run.threads, "Worker threads (default: all cores)")->check(CLI::Range(1, 1024));
  run_command->add_option("--stats", run.stats, "Write run statistics as JSON to this file");
  run_command->add_flag("-q,--quiet", run.quiet, "No progress bar (on a terminal) or progress lines");
  run_command->add_option("--checkpoint-every", run.checkpoint_every, "Frames between checkpoints (default: the scene's output.checkpoint_every; 0 none)");
  run_command->add_flag("--resume", run.resume, "Continue from the newest valid checkpoint in the output folder");
  run_command->add_flag("--debug", run.debug, "Check every pass's output for NaN and Inf, naming the first bad pass");
  run_command->add_flag("--force", run.force, "Run even when the memory estimate exceeds the memory available, or the fixed step a behavior's stable step");
  run_command->add_option("--pass-timeout", run.pass_timeout,
                          "Report in the log a plugin call running longer than this, s (default: 20 times the longest its group of passes took, at least 2 s)")
      ->check(CLI::PositiveNumber);
  run_command->add_option("--stop-grace", run.stop_grace,
                          "After an interrupt, how long the step may take to end before the run stops at once, s (default 10)")
      ->check(CLI::NonNegativeNumber);
  run_command->add_option("--plugin-path", plugin_path, "Folder to load plugins from (repeatable)");
  run_command->add_flag("--preview", run.preview, "Afterwards draw every frame as a PNG beside it (the image options of usph render)");
  usph::cli::add_image_options(*run_command, run.image);

  fs::path scene;
  double time = 0;
  bool dot = false;
  auto* graph = app.add_subcommand("graph", "Print the pass graph of the behaviors active at a time");
  graph->add_option("scene", scene, "Scene file")->required();
  graph->add_option("--time", time, "Time at which to evaluate the timeline, s")->check(CLI::NonNegativeNumber);
  graph->add_flag("--dot", dot, "Print Graphviz DOT");
  graph->add_option("--plugin-path", plugin_path, "Folder to load plugins from (repeatable)");

  auto* validate = app.add_subcommand("validate", "Check a scene without running it");
  validate->add_option("scene", scene, "Scene file")->required();
  validate->add_option("--plugin-path", plugin_path, "Folder to load plugins from (repeatable)");

  ConformArguments conform_args;
  auto* conform_command = app.add_subcommand("conform", "Check a plugin file against the SDK contract, check by check");
  conform_command->add_option("plugin", conform_args.plugin, "Plugin library (.so)")->required();
  conform_command->add_option("--behavior", conform_args.behavior, "Check only this behavior id");
  conform_command->add_flag("--json", conform_args.json, "Print the report as JSON");
  conform_command->add_option("--threads", conform_args.threads, "N of the 1-thread vs N-thread check (default 2)")
      ->check(CLI::Range(2, 1024));
  conform_command->add_option("--set", conform_args.settings, "Check with this property value instead of the default: NAME=VALUE (repeatable)");
  conform_command->add_option("--with", conform_args.with,
                              "Also load this plugin (a file, or a behavior id on the plugin path) and run its passes with the checked ones (repeatable)");
  conform_command->add_option("--field", conform_args.fields, "Start every particle with this field value: NAME=VALUE (repeatable)");
  conform_command->add_option("--timeout", conform_args.timeout,
                              "Longest a run of a pass on a block may take before robustness.terminates fails, s (default 10)")
      ->check(CLI::PositiveNumber);
  conform_command->add_option("--memory", conform_args.memory_mib,
                              "Address space the checks may add before robustness.memory fails, MiB (default 4096)")
      ->check(CLI::Range(uint64_t{64}, uint64_t{1} << 24));
  conform_command->add_option("--plugin-path", plugin_path, "Folder to look up --with behavior ids in (repeatable)");

  usph::cli::RenderArguments render_args;
  auto* render_command = usph::cli::add_render_command(app, render_args);

  usph::cli::SurfaceArguments surface_args;
  auto* surface_command = usph::cli::add_surface_command(app, surface_args);
  usph::cli::ExportArguments export_args;
  auto* export_command = usph::cli::add_export_command(app, export_args);

  CLI11_PARSE(app, argc, argv);
  spdlog::set_pattern("[%H:%M:%S] %^%l%$ %v");
  spdlog::set_level(verbose ? spdlog::level::debug : spdlog::level::info);

  if (*plugins) return command_plugins(plugin_path, json, markdown);
  if (*run_command) return command_run(run, plugin_path);
  if (*graph) return command_graph(scene, plugin_path, time, dot);
  if (*validate) return command_validate(scene, plugin_path);
  if (*conform_command) return command_conform(conform_args, plugin_path);
  if (*render_command) return usph::cli::command_render(render_args);
  if (*surface_command) return usph::cli::command_surface(surface_args);
  if (*export_command) return usph::cli::command_export(export_args);
  return kFailure;
}
