// Animation input: a particle set sampled from a sequence of meshes (or point files), one file
// per frame, moved by the engine along the sequence (kinematic particles).
//
// Frames are OBJ meshes (read with tinyobjloader, polygons triangulated) or PLY point files
// (vertex x, y, z; read_ply_frame). Every frame must have the topology of the first (same
// vertex count, same triangles), so a sample is bound once, on the first frame, to a few
// vertices with fixed weights, and follows them per vertex: x(t) = offset + sum_k w_k v_k(t),
// with v_k(t) linear in time between frames. Its velocity is that line's slope.
//   surface:  points over the triangles at about one per spacing^2 (area-proportional,
//             low-discrepancy barycentric points), bound to the triangle's corners;
//   volume:   the lattice of the spacing inside the closed mesh (ray parity along x, per OBJ
//             object or group, so a mesh may be a union of overlapping closed parts), bound by
//             inverse-distance weights to the four nearest vertices, plus a rest offset;
//   vertices: one point per vertex (a point sequence; PLY frames are always this).
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace usph::engine {

enum class AnimationSampling { surface, volume, vertices };

struct AnimationDesc {
  std::string pattern;            // printf-style, one integer conversion ("horse_%04d.obj")
  std::filesystem::path folder;   // the pattern is relative to it (the scene file's folder)
  int first_frame = 0;            // number of the first file
  int frame_count = 0;            // 0: every consecutive file from first_frame on
  double frame_rate = 24;         // frames per second of animation time
  AnimationSampling sampling = AnimationSampling::surface;
  bool loop = false;              // after the last frame: back to the first (else it holds)
  bool kinematic = true;          // false: the first frame only gives the particles' start positions
  double spacing = 0;             // of the samples; 0: the scene's
};

// The file of frame number `number` (std::invalid_argument for a pattern without exactly one
// integer conversion).
std::filesystem::path frame_file(const AnimationDesc& desc, int number);

class Animation {
 public:
  // Reads the frames and binds the samples. Throws std::invalid_argument naming the file (and
  // line, for a malformed OBJ) of a missing, unreadable, malformed or mismatched frame.
  static Animation load(const AnimationDesc& desc, double spacing, int dimension);

  std::size_t size() const { return offset_.size(); }
  std::size_t frame_count() const { return frames_.size(); }
  bool kinematic() const { return kinematic_; }
  const std::vector<std::filesystem::path>& files() const { return files_; }
  // Sample k at `time` (s of animation time): position and velocity.
  void evaluate(std::size_t k, double time, std::array<float, 3>& position, std::array<float, 3>& velocity) const;
  // Positions at time 0, and their bounding box.
  std::vector<std::array<double, 3>> rest_positions() const;

  static constexpr int kBound = 4;  // vertices a sample follows

 private:
  struct Segment {
    std::size_t from, to;  // frames
    double fraction;       // of the way from `from` to `to`
    double rate;           // 1/s: the velocity is rate * (to - from)
  };
  Segment segment_at(double time) const;

  double frame_rate_ = 24;
  bool loop_ = false;
  bool kinematic_ = true;
  std::vector<std::filesystem::path> files_;
  std::vector<std::vector<float>> frames_;       // per frame: x, y, z of every vertex
  std::vector<std::array<uint32_t, kBound>> vertex_;  // per sample
  std::vector<std::array<float, kBound>> weight_;
  std::vector<std::array<float, 3>> offset_;
};

}  // namespace usph::engine
