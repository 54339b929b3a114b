// Running a simulation to its end time: frames at the scene's frame rate, and run statistics.
#pragma once

#include "simulation.hpp"

#include <nlohmann/json.hpp>

#include <filesystem>
#include <optional>

namespace usph::engine {

struct RunOptions {
  std::filesystem::path output_folder;  // frames go here as frame_NNNNN.ply
  double end_time = 1.0;
  bool write_frames = true;
  bool progress = true;                 // log a line per frame
};

struct RunSummary {
  uint64_t frames = 0;
  double wall_seconds = 0;
};

// Steps until end_time, writing frame 0 at the start and one frame per 1/frame_rate.
// Throws std::runtime_error when the output folder cannot be written (before any step) and
// SimulationError when a pass fails.
RunSummary run_to_end(Simulation& simulation, const RunOptions& options);

// Per-run statistics: particle count, steps, simulated and wall time, ms per step (mean,
// median), ms per pass and per group, neighbor search share, mean neighbor count, memory.
nlohmann::json run_statistics(const Simulation& simulation, const RunSummary& summary, int threads);

// Writes text to `file` through a temporary name and a rename, so it is never seen half written.
void write_file_atomically(const std::filesystem::path& file, const std::string& text);

}  // namespace usph::engine
