#include "runner.hpp"

#include "checkpoint.hpp"
#include "in_flight.hpp"
#include "ply_writer.hpp"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <cstdlib>
#include <mutex>
#include <stop_token>
#include <thread>
#include <fstream>

namespace usph::engine {
namespace {

std::filesystem::path frame_path(const std::filesystem::path& folder, uint64_t frame) {
  return folder / fmt::format("frame_{:05d}.ply", frame);
}

void require_writable_folder(const std::filesystem::path& folder) {
  std::error_code ec;
  std::filesystem::create_directories(folder, ec);
  if (ec || !std::filesystem::is_directory(folder))
    throw std::runtime_error(fmt::format("cannot create the output folder '{}': {}", folder.string(),
                                         ec ? ec.message() : "not a folder"));
  const auto probe = folder / ".usph_write_test";
  std::ofstream out(probe);
  if (!out) throw std::runtime_error(fmt::format("the output folder '{}' is not writable", folder.string()));
  out.close();
  std::filesystem::remove(probe, ec);
}

double median(std::vector<double> values) {
  if (values.empty()) return 0;
  std::nth_element(values.begin(), values.begin() + values.size() / 2, values.end());
  return values[values.size() / 2];
}

}  // namespace

void write_file_atomically(const std::filesystem::path& file, const std::string& text) {
  const auto temporary = std::filesystem::path(file.string() + ".tmp");
  {
    std::ofstream out(temporary, std::ios::binary);
    out << text;
    out.close();
    if (!out) throw std::runtime_error(fmt::format("cannot write '{}'", file.string()));
  }
  std::error_code ec;
  std::filesystem::rename(temporary, file, ec);
  if (ec) throw std::runtime_error(fmt::format("cannot write '{}': {}", file.string(), ec.message()));
}

namespace {

std::atomic<int> g_stop_requests{0};
static_assert(std::atomic<int>::is_always_lock_free, "request_stop() runs in a signal handler");

// Restores the newest checkpoint that is valid for this scene; says why others were skipped.
std::filesystem::path resume_newest(Simulation& simulation, const std::filesystem::path& folder, uint64_t& frames) {
  std::vector<std::string> skipped;
  for (const auto& file : list_checkpoints(folder)) {
    try {
      frames = read_checkpoint(file, simulation);
      for (const auto& why : skipped) spdlog::warn("{}", why);
      return file;
    } catch (const CheckpointError& e) {
      skipped.push_back(e.what());
    }
  }
  throw std::runtime_error(fmt::format("no valid checkpoint to resume in '{}'{}{}", folder.string(),
                                       skipped.empty() ? "" : ": ", fmt::join(skipped, "; ")));
}

void keep_newest_checkpoints(const std::filesystem::path& folder, std::size_t keep) {
  const auto files = list_checkpoints(folder);
  std::error_code ec;
  for (std::size_t k = keep; k < files.size(); ++k) std::filesystem::remove(files[k], ec);
}

// Relaxes the scene before frame 0 (time.settle), and says how it went.
void settle_and_report(Simulation& simulation) {
  const SettleDesc& desc = simulation.scene().settle;
  if (!desc.enabled()) return;
  const auto& report = simulation.settle();
  std::vector<std::string> sets;
  for (std::size_t k = 0; k < desc.sets.size(); ++k)
    if (desc.sets[k]) sets.push_back(simulation.scene().sets[k].name);
  const std::string damping = desc.damping_rate > 0 ? fmt::format("viscous damping {} 1/s", desc.damping_rate)
                                                    : fmt::format("kinetic damping, {} resets", report.resets);
  const std::string ending = report.converged ? fmt::format("; below the tolerance {} m/s, stopped early", desc.tolerance)
                                              : desc.tolerance > 0 ? fmt::format("; the tolerance {} m/s was not reached", desc.tolerance) : "";
  spdlog::info("settled {} for {:.4g} s in {} steps ({}); max speed over its last tenth {:.3g} m/s{}", fmt::join(sets, ", "),
               report.time, report.steps, damping, report.max_speed, ending);
}

}  // namespace

void request_stop() { g_stop_requests.fetch_add(1); }
bool stop_requested() { return g_stop_requests.load() > 0; }

namespace {

// What the main loop is doing, for the watcher: the grace period after a stop request runs
// only while a step does (not while the checkpoint is written).
std::atomic<bool> g_stepping{false};
std::atomic<uint64_t> g_frames{0};

std::string seconds_text(double s) { return s < 1 ? fmt::format("{:.3g} ms", 1e3 * s) : fmt::format("{:.3g} s", s); }

// Watches the run from its own thread, waking every 100 ms: reports plugin calls that run too
// long (the watchdog), and ends the process when a stop request cannot wait for the step.
class Watcher {
 public:
  Watcher(const RunOptions& options) : options_(options), thread_([this](std::stop_token stop) { watch(stop); }) {}

 private:
  void watch(const std::stop_token& stop) {
    std::mutex mutex;
    std::condition_variable_any wake;
    std::unique_lock lock(mutex);
    while (!stop.stop_requested()) {
      wake.wait_for(lock, stop, std::chrono::milliseconds(100), [] { return false; });
      if (stop.stop_requested()) break;
      const int64_t now = steady_now_ns();
      check_stop(now);
      check_long_calls(now);
    }
  }

  void check_stop(int64_t now) {
    const int requests = g_stop_requests.load();
    if (requests == 0) return;
    if (first_request_ns_ == 0) {
      first_request_ns_ = now;
      fmt::print(stderr, "usph: stopping after this step, with a checkpoint (interrupt again to stop at once)\n");
    }
    const bool late = g_stepping.load() && 1e-9 * double(now - first_request_ns_) > options_.stop_grace;
    if (requests >= 2 || late) stop_at_once(now, requests >= 2 ? "a second interrupt" : fmt::format("the step did not end within {} s of the interrupt", options_.stop_grace));
  }

  [[noreturn]] void stop_at_once(int64_t now, const std::string& why) {
    const std::vector<RunningCall> calls = in_flight().running(now);
    std::string running;
    for (const RunningCall& call : calls) running += fmt::format("\n  {}, running for {}", call.text(), seconds_text(call.seconds));
    fmt::print(stderr, "usph: stopped at once ({}) in step {}: {}{}\n", why, in_flight().step() + 1,
               calls.empty() ? "no plugin call was in flight" : "in flight:", running);
    const uint64_t checkpoints = list_checkpoints(options_.output_folder).size();
    fmt::print(stderr, "usph: the {} frames and {} checkpoints written in {} are intact{}\n", g_frames.load(), checkpoints,
               options_.output_folder.string(),
               checkpoints ? "; usph run --resume continues from the newest checkpoint" : " (--checkpoint-every N writes checkpoints to resume from)");
    remove_partial_files();
    std::fflush(nullptr);
    std::_Exit(kStoppedAtOnce);
  }

  // A frame or checkpoint cut short is a temporary file, never renamed: not left behind.
  void remove_partial_files() const {
    std::error_code ec;
    for (const auto& entry : std::filesystem::directory_iterator(options_.output_folder, ec)) {
      const std::string name = entry.path().filename().string();
      if (name.ends_with(".tmp") && (name.starts_with("frame_") || name.starts_with("checkpoint_"))) std::filesystem::remove(entry.path(), ec);
    }
  }

  double limit_seconds() const {
    if (options_.pass_timeout > 0) return options_.pass_timeout;
    const int64_t longest = in_flight().group_longest_ns();
    return longest > 0 ? std::max(kWatchFloor, kWatchFactor * 1e-9 * double(longest)) : kWatchFirst;
  }

  // Each call once past the limit, then again each time its running time doubles.
  void check_long_calls(int64_t now) {
    const std::vector<RunningCall> calls = in_flight().running(now);
    if (calls.empty() || calls.front().seconds < limit_seconds()) return;
    const RunningCall& call = calls.front();
    const int64_t started = now - static_cast<int64_t>(1e9 * call.seconds);
    if (std::llabs(started - reported_start_ns_) < 1000000 && call.seconds < 2 * reported_seconds_) return;
    reported_start_ns_ = started;
    reported_seconds_ = call.seconds;
    const int64_t longest = in_flight().group_longest_ns();
    spdlog::warn("watchdog: {} has run for {} in step {}; {}", call.text(), seconds_text(call.seconds), in_flight().step() + 1,
                 options_.pass_timeout > 0 ? fmt::format("longer than --pass-timeout {} s", options_.pass_timeout)
                 : longest > 0            ? fmt::format("its group of passes took at most {} before", seconds_text(1e-9 * double(longest)))
                                          : "its group of passes never ran before");
  }

  const RunOptions& options_;
  int64_t first_request_ns_ = 0;
  int64_t reported_start_ns_ = 0;
  double reported_seconds_ = 0;
  std::jthread thread_;  // last: starts when the rest is set up, joined first
};

}  // namespace

RunSummary run_to_end(Simulation& simulation, const RunOptions& options) {
  RunSummary summary;
  const auto start = std::chrono::steady_clock::now();
  g_frames = 0;
  g_stepping = false;
  const Watcher watcher(options);
  if (options.write_frames || options.resume || options.checkpoint_every) require_writable_folder(options.output_folder);
  const double frame_interval = 1.0 / simulation.scene().frame_rate;
  auto checkpoint = [&] {
    summary.last_checkpoint = checkpoint_path(options.output_folder, summary.frames);
    write_checkpoint(summary.last_checkpoint, simulation, summary.frames);
    keep_newest_checkpoints(options.output_folder, 2);
  };
  auto write_frame = [&] {
    if (options.write_frames) write_ply(frame_path(options.output_folder, summary.frames), simulation.particles(), simulation.time());
    if (options.progress)
      spdlog::info("frame {:5d}  t = {:.4f} s  steps {}  dt {:.3g} s", summary.frames, simulation.time(),
                   simulation.step_count(), simulation.last_dt());
    g_frames = ++summary.frames;
    if (options.checkpoint_every && summary.frames % options.checkpoint_every == 0) checkpoint();
  };
  if (options.resume) {
    summary.resumed_from = resume_newest(simulation, options.output_folder, summary.frames);
    spdlog::info("resumed from {} at t = {:.6g} s, frame {}", summary.resumed_from.string(), simulation.time(), summary.frames);
  } else {
    g_stepping = true;
    settle_and_report(simulation);  // frame 0 is the settled state; a resumed run is settled already
    g_stepping = false;
    write_frame();
  }
  // Frame k is due at k * interval; tolerance for round-off in the sum of steps.
  const double epsilon = 1e-9 * std::max(1.0, options.end_time);
  uint64_t steps_run = 0;
  while (simulation.time() < options.end_time - epsilon) {
    const double next_frame = std::min(options.end_time, double(summary.frames) * frame_interval);
    simulation.limit_next_step_to(next_frame);
    g_stepping = true;
    simulation.step();
    g_stepping = false;
    if (++steps_run == 1) simulation.reset_timings();  // warm-up: buffers grow in the first step
    const double dt = simulation.last_dt();
    summary.smallest_step = summary.steps_run ? std::min(summary.smallest_step, dt) : dt;
    summary.largest_step = std::max(summary.largest_step, dt);
    summary.step_sum += dt;
    ++summary.steps_run;
    if (simulation.time() >= next_frame - epsilon) write_frame();
    if (options.on_step) options.on_step(simulation, summary.frames);
    if (stop_requested()) {
      checkpoint();
      summary.interrupted = true;
      break;
    }
  }
  summary.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return summary;
}

nlohmann::json run_statistics(const Simulation& simulation, const RunSummary& summary, int threads) {
  using nlohmann::json;
  const double steps = std::max<double>(1, double(simulation.step_durations().size()));  // timed steps
  const auto& times = simulation.step_times();
  const auto& graph = simulation.graph();
  std::vector<double> ms;
  for (double s : simulation.step_durations()) ms.push_back(1e3 * s);
  json passes = json::array();
  for (std::size_t n = 0; n < graph.nodes().size(); ++n) {
    const GraphNode& node = graph.nodes()[n];
    int group = 0;
    for (std::size_t g = 0; g < graph.groups().size(); ++g)
      if (std::count(graph.groups()[g].nodes.begin(), graph.groups()[g].nodes.end(), int(n))) group = int(g);
    passes.push_back({{"behavior", node.type->id},
                      {"pass", node.pass->name},
                      {"kind", to_string(node.pass->kind)},
                      {"stage", to_string(node.pass->stage)},
                      {"group", group},
                      {"thread_ms_per_step", 1e3 * simulation.pass_seconds(n) / steps}});
  }
  // Passes of behaviors no longer active: their time while they were, over the whole run.
  for (const auto& [name, seconds] : simulation.retired_pass_seconds())
    passes.push_back({{"behavior", name.first}, {"pass", name.second}, {"retired", true},
                      {"thread_ms_per_step", 1e3 * seconds / steps}});
  // The groups of the last graph (the active behaviors set them), over the steps it ran.
  const double graph_steps = std::max<double>(1, double(simulation.graph_steps()));
  json groups = json::array();
  for (std::size_t g = 0; g < graph.groups().size(); ++g)
    groups.push_back({{"group", g},
                      {"stage", to_string(graph.groups()[g].stage)},
                      {"passes", graph.groups()[g].nodes.size()},
                      {"steps", simulation.graph_steps()},
                      {"ms_per_step", 1e3 * simulation.group_seconds()[g] / graph_steps}});
  // Rounds per step of each iteration, over the steps that ran it.
  json iterations = json::array();
  for (const auto& it : simulation.iteration_stats())
    iterations.push_back({{"behavior", it.behavior},
                          {"iteration", it.iteration},
                          {"steps", it.steps},
                          {"rounds_per_step", {{"mean", it.steps ? double(it.rounds) / double(it.steps) : 0.0},
                                               {"max", it.most_rounds}}},
                          {"unconverged_steps", it.unconverged_steps}});
  const double particles = std::max<double>(1, simulation.particles().size());
  const double mean_ms = ms.empty() ? 0 : 1e3 * times.total / steps;
  // Ordered pairs within the search radius at the last step, per second of a median step: the
  // throughput figure SPH codes compare by.
  const double mean_neighbors = simulation.neighbors().mean_neighbors();
  const double pairs = mean_neighbors * double(simulation.particles().size());
  const double median_ms = median(ms);
  return {{"particles", simulation.particles().size()},
          {"particles_created", simulation.created_particles()},  // by emit passes, in this run
          {"particles_removed", simulation.removed_particles()},  // expired, in this run
          {"threads", threads},
          {"steps", simulation.step_count()},
          {"timed_steps", simulation.step_durations().size()},
          {"frames", summary.frames},
          {"simulated_time_s", simulation.time()},
          {"settle", {{"steps", simulation.settle_report().steps},
                      {"time_s", simulation.settle_report().time},
                      {"max_speed", simulation.settle_report().max_speed},
                      {"stopped_early", simulation.settle_report().converged}}},
          {"wall_time_s", summary.wall_seconds},
          {"ms_per_step", {{"mean", mean_ms}, {"median", median_ms}}},
          {"step_size_s", {{"mean", summary.steps_run ? summary.step_sum / double(summary.steps_run) : 0.0},
                           {"min", summary.smallest_step},
                           {"max", summary.largest_step}}},
          {"neighbor_search_ms_per_step", 1e3 * times.neighbor_search / steps},
          {"neighbor_search_share", times.total > 0 ? times.neighbor_search / times.total : 0.0},
          {"blending_ms_per_step", 1e3 * times.blending / steps},
          {"integration_ms_per_step", 1e3 * times.integration / steps},
          {"mean_neighbors", mean_neighbors},
          {"neighbor_pairs", pairs},
          {"pairs_per_second", median_ms > 0 ? pairs / (1e-3 * median_ms) : 0.0},
          {"bytes_per_particle", double(simulation.particles().bytes() + simulation.neighbors().bytes()) / particles},
          {"passes", passes},
          {"groups", groups},
          {"iterations", iterations},
          // Steps run with --force at a fixed step above a behavior's stable step, and why.
          {"forced_unstable_steps", simulation.forced_unstable_steps()},
          {"stability_warnings", simulation.stability_warnings()}};
}

}  // namespace usph::engine
