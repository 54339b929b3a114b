// Running a simulation to its end time: frames at the scene's frame rate, and run statistics.
#pragma once

#include "simulation.hpp"

#include <nlohmann/json.hpp>

#include <filesystem>
#include <functional>
#include <optional>

namespace usph::engine {

struct RunOptions {
  std::filesystem::path output_folder;  // frames go here as frame_NNNNN.ply, checkpoints beside them
  double end_time = 1.0;
  bool write_frames = true;
  bool progress = true;                 // log a line per frame
  uint64_t checkpoint_every = 0;        // frames between checkpoints; 0: none (but on a stop request)
  bool resume = false;                  // continue from the newest valid checkpoint in output_folder
  // The watchdog: a plugin call running longer than this is reported in the log while it runs,
  // naming it (s; 0: longer than kWatchFactor times the longest its group took before, at
  // least kWatchFloor s, or kWatchFirst s when the group never ran).
  double pass_timeout = 0;
  // After a first stop request, how long the step may take to end before the run stops at once
  // (s); a second request stops at once.
  double stop_grace = 10;
  // Called after every step with the frames written so far (a progress bar).
  std::function<void(const Simulation&, uint64_t frames)> on_step;
};

constexpr double kWatchFactor = 20;
constexpr double kWatchFloor = 2;    // s
constexpr double kWatchFirst = 30;   // s
constexpr int kStoppedAtOnce = 130;  // the exit status of a run stopped at once

struct RunSummary {
  uint64_t frames = 0;                  // frames written, counting those before a resume
  double wall_seconds = 0;
  bool interrupted = false;             // stopped by request_stop(); a checkpoint was written
  std::filesystem::path resumed_from;
  std::filesystem::path last_checkpoint;
  // The sizes of the steps this run took (adaptive: the CFL bounds and the behaviors' bounds;
  // a step landing on a frame time is shortened).
  uint64_t steps_run = 0;
  double step_sum = 0, smallest_step = 0, largest_step = 0;
};

// Steps until end_time, writing frame 0 at the start and one frame per 1/frame_rate, and a
// checkpoint every `checkpoint_every` frames (the two newest are kept). Throws
// std::runtime_error when the output folder cannot be written (before any step) or no valid
// checkpoint is found to resume, and SimulationError when a pass fails; what was written
// before stays on disk.
RunSummary run_to_end(Simulation& simulation, const RunOptions& options);

// Asks a running run_to_end() to stop after the current step, with a checkpoint; the second
// request, or the first when the step does not end within RunOptions::stop_grace, ends the
// process at once (std::_Exit(kStoppedAtOnce)) after printing the plugin calls in flight — pass,
// behavior, plugin file and batch — to stderr. Frames and checkpoints already written stay
// intact (they are written to a temporary name and renamed). Safe to call from a signal handler.
void request_stop();
bool stop_requested();

// Per-run statistics: particle count, steps, simulated and wall time, ms per step (mean,
// median), ms per pass and per group, neighbor search share, mean neighbor count, memory; the
// steps forced above a behavior's stable step (usph run --force) and their warnings.
nlohmann::json run_statistics(const Simulation& simulation, const RunSummary& summary, int threads);

// Writes text to `file` through a temporary name and a rename, so it is never seen half written.
void write_file_atomically(const std::filesystem::path& file, const std::string& text);

}  // namespace usph::engine
