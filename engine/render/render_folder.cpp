#include "render_folder.hpp"

#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <stdexcept>

extern char** environ;

namespace usph::render {
namespace {

namespace fs = std::filesystem;

// Frames per second from the first and last frame times, when the frames carry them.
double frame_rate(const std::vector<fs::path>& frames, std::optional<double> requested) {
  if (requested) return *requested;
  if (frames.size() < 2) return 30;
  const auto first = engine::read_ply_frame(frames.front()).time, last = engine::read_ply_frame(frames.back()).time;
  if (!first || !last || *last <= *first) return 30;
  return std::clamp(double(frames.size() - 1) / (*last - *first), 1.0, 240.0);
}

int run_program(const std::vector<std::string>& arguments) {
  std::vector<char*> argv;
  for (const auto& a : arguments) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  pid_t pid = 0;
  if (posix_spawnp(&pid, argv[0], nullptr, nullptr, argv.data(), environ) != 0) return -1;
  int status = 0;
  if (waitpid(pid, &status, 0) < 0) return -1;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

fs::path make_video(const fs::path& out, double fps) {
  if (!find_on_path("ffmpeg"))
    throw std::runtime_error(fmt::format("--video needs ffmpeg, which is not on PATH (Debian: apt-get install ffmpeg); "
                                         "the PNG frames are in '{}'", out.string()));
  const fs::path video = out / "video.mp4";
  // Even dimensions for yuv420p; H.264 as every player reads it.
  const int status = run_program({"ffmpeg", "-y", "-loglevel", "error", "-framerate", fmt::format("{:.6g}", fps),
                                  "-pattern_type", "glob", "-i", (out / "frame_*.png").string(), "-vf",
                                  "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-c:v", "libx264", "-pix_fmt", "yuv420p",
                                  video.string()});
  if (status != 0) throw std::runtime_error(fmt::format("ffmpeg failed (status {}) making '{}'", status, video.string()));
  return video;
}

}  // namespace

std::optional<fs::path> find_on_path(const std::string& program) {
  const char* path = std::getenv("PATH");
  std::string folders = path ? path : "";
  std::size_t start = 0;
  while (start <= folders.size()) {
    const std::size_t end = std::min(folders.find(':', start), folders.size());
    const fs::path candidate = fs::path(folders.substr(start, end - start)) / program;
    if (end > start && access(candidate.c_str(), X_OK) == 0) return candidate;
    start = end + 1;
  }
  return std::nullopt;
}

FolderSummary render_folder(const FolderOptions& options) {
  const auto frames = engine::require_frames(options.frames);
  FolderSummary summary;
  summary.out = options.out.empty() ? options.frames : options.out;
  engine::require_writable_folder(summary.out);
  colormap_color(options.settings.colormap, 0);  // an unknown map fails before any work
  Survey survey;
  for (const auto& file : frames) survey.add(engine::read_ply_frame(file), options.settings);
  for (const auto& file : frames) {
    const engine::PlyFrame frame = engine::read_ply_frame(file);
    write_png(summary.out / file.filename().replace_extension(".png"), render_frame(frame, options.settings, survey));
    ++summary.images;
    if (options.on_image) options.on_image(summary.images, frames.size());
  }
  if (options.video) summary.video = make_video(summary.out, frame_rate(frames, options.fps));
  return summary;
}

}  // namespace usph::render
