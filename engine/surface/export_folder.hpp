// `usph export FRAMES_DIR`: a run's PLY frames converted for viewers that do not read them
// whole: ParaView (frame_NNNNN.vtp and frames.pvd, the time series) or Houdini (frame_NNNNN.vdb,
// OpenVDB points).
#pragma once

#include <filesystem>
#include <functional>
#include <string>

namespace usph::surface {

struct ExportOptions {
  std::filesystem::path frames;
  std::filesystem::path out;  // empty: beside the frames
  std::string format = "vtp";  // or "vdb"
  std::function<void(std::size_t done, std::size_t total)> on_file;
};

struct ExportSummary {
  std::size_t files = 0;
  std::filesystem::path out;
  std::filesystem::path collection;  // frames.pvd (vtp only)
};

// Throws std::runtime_error with a one-line message: no frames, an unknown format, an
// unwritable output folder, a frame that cannot be read.
ExportSummary export_folder(const ExportOptions& options);

}  // namespace usph::surface
