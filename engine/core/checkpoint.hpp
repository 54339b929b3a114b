// Checkpoints: everything a run needs to continue bit for bit — every particle field in
// storage order and the simulation's time state — with the scene's hash, the behaviors'
// versions and a checksum, so a checkpoint of another scene, another plugin version or a
// damaged file is refused with a message rather than resumed wrongly.
#pragma once

#include "hash.hpp"
#include "simulation.hpp"

#include <filesystem>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace usph::engine {

struct CheckpointError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Writes through a temporary name and a rename. `frames` is the number of frames written so far.
void write_checkpoint(const std::filesystem::path& file, const Simulation& simulation, uint64_t frames);

// Restores `simulation` (built from the same scene) and returns the frames written so far.
// Throws CheckpointError naming the file and what does not match.
uint64_t read_checkpoint(const std::filesystem::path& file, Simulation& simulation);

// checkpoint_NNNNN.usph in `folder`, newest first.
std::vector<std::filesystem::path> list_checkpoints(const std::filesystem::path& folder);
std::filesystem::path checkpoint_path(const std::filesystem::path& folder, uint64_t frames);

}  // namespace usph::engine
