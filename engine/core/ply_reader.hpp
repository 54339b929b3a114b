// Reading the PLY frames write_ply() writes (for `usph render` and tests).
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace usph::engine {

// One frame as columns: every vertex property by name, in file order, as floats (int
// properties converted: ids, sets and flags are exact below 2^24).
struct PlyFrame {
  std::filesystem::path file;
  std::optional<double> time;  // "comment usph time T", when the frame has it
  uint32_t count = 0;          // vertices
  std::vector<std::string> names;
  std::vector<std::vector<float>> columns;
  std::vector<bool> is_int;  // per column: an int property in the file (ids, sets, flags)

  // The column of property `name`, or nullptr.
  const std::vector<float>* find(const std::string& name) const;
};

// Reads a binary little-endian PLY whose only element is `vertex` with float and int
// properties (what write_ply() writes). Throws std::runtime_error naming the file and what
// is wrong (cannot open, not a PLY, unsupported format or property type, truncated).
PlyFrame read_ply_frame(const std::filesystem::path& file);

// The frame files `frame_NNNNN.ply` of a folder in frame order (empty when there are none).
std::vector<std::filesystem::path> list_frames(const std::filesystem::path& folder);

// For the commands that read a run's frames (render, surface, export): list_frames(), but
// throws std::runtime_error naming the folder when it is not a folder or holds no frames.
std::vector<std::filesystem::path> require_frames(const std::filesystem::path& folder);
// Creates `folder` if needed and checks a file can be written there; throws
// std::runtime_error naming it otherwise.
void require_writable_folder(const std::filesystem::path& folder);

}  // namespace usph::engine
