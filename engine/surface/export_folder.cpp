#include "export_folder.hpp"

#include "ply_reader.hpp"
#include "runner.hpp"
#include "vdb_points.hpp"
#include "vtk_files.hpp"

#include <fmt/format.h>

#include <stdexcept>

namespace usph::surface {

ExportSummary export_folder(const ExportOptions& options) {
  if (options.format != "vtp" && options.format != "vdb")
    throw std::runtime_error(fmt::format("unknown export format '{}'; expected 'vtp' (ParaView) or 'vdb' (OpenVDB points)",
                                         options.format));
  const auto frames = engine::require_frames(options.frames);
  ExportSummary summary;
  summary.out = options.out.empty() ? options.frames : options.out;
  engine::require_writable_folder(summary.out);
  std::vector<TimeStep> steps;
  for (const auto& file : frames) {
    const engine::PlyFrame frame = engine::read_ply_frame(file);
    const std::string name = file.filename().replace_extension("." + options.format).string();
    if (options.format == "vtp") {
      engine::write_file_atomically(summary.out / name, vtp_bytes(frame));
      // Frames written before times were recorded: their number stands in for the time.
      steps.push_back({frame.time.value_or(double(steps.size())), name});
    } else {
      write_vdb_points(frame, summary.out / name);
    }
    ++summary.files;
    if (options.on_file) options.on_file(summary.files, frames.size());
  }
  if (options.format == "vtp") {
    summary.collection = summary.out / "frames.pvd";
    engine::write_file_atomically(summary.collection, pvd_text(steps));
  }
  return summary;
}

}  // namespace usph::surface
