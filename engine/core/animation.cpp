#include "animation.hpp"

#include "ply_reader.hpp"

#include <fmt/format.h>
#include <tiny_obj_loader.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <stdexcept>

namespace usph::engine {
namespace {

using Point = std::array<double, 3>;

struct Mesh {
  std::vector<float> vertices;     // x, y, z
  std::vector<uint32_t> triangles; // three vertex indices each
  std::vector<std::size_t> parts;  // first triangle index (into triangles) of each OBJ object or group
  std::size_t vertex_count() const { return vertices.size() / 3; }
};

[[noreturn]] void fail(const std::string& message) { throw std::invalid_argument(message); }

// The one integer conversion of a printf pattern: "%d", "%04d", "%5i", "%u" ("%%" is a percent sign).
bool one_integer_conversion(const std::string& pattern) {
  int conversions = 0;
  for (std::size_t i = 0; i < pattern.size(); ++i) {
    if (pattern[i] != '%') continue;
    if (i + 1 < pattern.size() && pattern[i + 1] == '%') { ++i; continue; }
    std::size_t j = i + 1;
    while (j < pattern.size() && (std::isdigit(static_cast<unsigned char>(pattern[j])) || pattern[j] == '0')) ++j;
    if (j >= pattern.size() || (pattern[j] != 'd' && pattern[j] != 'i' && pattern[j] != 'u')) return false;
    ++conversions;
    i = j;
  }
  return conversions == 1;
}

// OBJ vertex lines must hold three numbers (tinyobjloader reads a malformed number as 0, so
// they are checked here first, with their line).
void check_obj_vertices(const std::filesystem::path& file) {
  std::ifstream in(file);
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    if (!line.starts_with("v ") && !line.starts_with("v\t")) continue;
    std::istringstream words(line.substr(2));
    std::string word;
    int values = 0;
    while (words >> word) {
      double x = 0;
      const auto [end, error] = std::from_chars(word.data(), word.data() + word.size(), x);
      if (error != std::errc() || end != word.data() + word.size() || !std::isfinite(x))
        fail(fmt::format("{}:{}: malformed vertex: '{}' is not a number", file.string(), number, word));
      ++values;
    }
    if (values < 3 || values > 4)
      fail(fmt::format("{}:{}: malformed vertex: expected 3 coordinates, found {}", file.string(), number, values));
  }
}

Mesh read_obj(const std::filesystem::path& file) {
  check_obj_vertices(file);
  tinyobj::ObjReaderConfig config;
  config.triangulate = true;
  config.vertex_color = false;
  config.mtl_search_path = file.parent_path().string();
  tinyobj::ObjReader reader;
  const bool ok = reader.ParseFromFile(file.string(), config);
  // Warnings (an index out of range, with its line) make the frame unusable too.
  std::string problem = ok ? reader.Warning() : reader.Error();
  if (!ok || !problem.empty()) {
    while (!problem.empty() && (problem.back() == '\n' || problem.back() == ' ')) problem.pop_back();
    if (const auto cut = problem.find('\n'); cut != std::string::npos) problem.resize(cut);
    fail(fmt::format("{}: malformed OBJ: {}", file.string(), problem.empty() ? "unreadable" : problem));
  }
  Mesh mesh;
  const auto& v = reader.GetAttrib().vertices;
  mesh.vertices.assign(v.begin(), v.end());
  for (const tinyobj::shape_t& shape : reader.GetShapes()) {
    mesh.parts.push_back(mesh.triangles.size());
    for (const tinyobj::index_t& index : shape.mesh.indices) {
      if (index.vertex_index < 0 || std::size_t(index.vertex_index) >= mesh.vertex_count())
        fail(fmt::format("{}: malformed OBJ: face index {} outside the {} vertices", file.string(), index.vertex_index + 1,
                         mesh.vertex_count()));
      mesh.triangles.push_back(static_cast<uint32_t>(index.vertex_index));
    }
  }
  if (mesh.vertex_count() == 0) fail(fmt::format("{}: malformed OBJ: no vertex", file.string()));
  return mesh;
}

Mesh read_ply_points(const std::filesystem::path& file) {
  PlyFrame frame;
  try {
    frame = read_ply_frame(file);
  } catch (const std::runtime_error& e) {
    fail(e.what());
  }
  const std::vector<float>* axis[3] = {frame.find("x"), frame.find("y"), frame.find("z")};
  if (!axis[0] || !axis[1] || !axis[2]) fail(fmt::format("{}: a point frame needs vertex properties x, y and z", file.string()));
  if (frame.count == 0) fail(fmt::format("{}: no vertex", file.string()));
  Mesh mesh;
  for (uint32_t i = 0; i < frame.count; ++i)
    for (int c = 0; c < 3; ++c) mesh.vertices.push_back((*axis[c])[i]);
  return mesh;
}

Mesh read_frame(const std::filesystem::path& file) {
  if (!std::filesystem::is_regular_file(file)) fail(fmt::format("{}: missing frame (no such file)", file.string()));
  std::string extension = file.extension().string();
  std::transform(extension.begin(), extension.end(), extension.begin(), [](unsigned char c) { return std::tolower(c); });
  if (extension == ".obj") return read_obj(file);
  if (extension == ".ply") return read_ply_points(file);
  fail(fmt::format("{}: unknown frame format '{}'; expected .obj (a mesh) or .ply (points)", file.string(), extension));
}

std::vector<std::filesystem::path> frame_files(const AnimationDesc& desc) {
  std::vector<std::filesystem::path> files;
  if (desc.frame_count > 0) {
    for (int k = 0; k < desc.frame_count; ++k) files.push_back(frame_file(desc, desc.first_frame + k));
    return files;  // read_frame names any that is missing
  }
  for (int n = desc.first_frame;; ++n) {
    std::filesystem::path file = frame_file(desc, n);
    if (!std::filesystem::is_regular_file(file)) break;
    files.push_back(std::move(file));
  }
  if (files.empty())
    fail(fmt::format("{}: no frame: the pattern '{}' matches no file from frame {} on", frame_file(desc, desc.first_frame).string(),
                     desc.pattern, desc.first_frame));
  return files;
}

void check_topology(const Mesh& first, const Mesh& mesh, const std::filesystem::path& first_file,
                    const std::filesystem::path& file) {
  if (mesh.vertex_count() != first.vertex_count() || mesh.triangles != first.triangles)
    fail(fmt::format("{}: {} vertices and {} triangles, but the first frame {} has {} and {} (or other triangles): the "
                     "frames of an animation must share one topology",
                     file.string(), mesh.vertex_count(), mesh.triangles.size() / 3, first_file.string(), first.vertex_count(),
                     first.triangles.size() / 3));
}

Point vertex(const Mesh& mesh, uint32_t v) {
  return {mesh.vertices[3 * v], mesh.vertices[3 * v + 1], mesh.vertices[3 * v + 2]};
}

Point minus(const Point& a, const Point& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
Point cross(const Point& a, const Point& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
double norm(const Point& a) { return std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]); }

}  // namespace

std::filesystem::path frame_file(const AnimationDesc& desc, int number) {
  if (!one_integer_conversion(desc.pattern))
    fail(fmt::format("frame pattern '{}' needs exactly one integer conversion such as %d or %04d", desc.pattern));
  char name[4096];
  std::snprintf(name, sizeof(name), desc.pattern.c_str(), number);
  return desc.folder / name;
}

namespace {

// What a sample follows: up to Animation::kBound vertices with weights, and a rest offset.
struct Binding {
  std::array<uint32_t, Animation::kBound> vertex{};
  std::array<float, Animation::kBound> weight{};
  std::array<float, 3> offset{};
};

// About one point per spacing^2 of area (the fraction carried from triangle to triangle), at
// the points of the R2 low-discrepancy sequence folded into each triangle.
std::vector<Binding> sample_surface(const Mesh& mesh, double spacing) {
  std::vector<Binding> samples;
  constexpr double a1 = 0.7548776662466927, a2 = 0.5698402909980532;  // R2 sequence (plastic number)
  double carry = 0.5;
  uint64_t n = 0;
  for (std::size_t t = 0; t + 2 < mesh.triangles.size(); t += 3) {
    const uint32_t c[3] = {mesh.triangles[t], mesh.triangles[t + 1], mesh.triangles[t + 2]};
    const Point p0 = vertex(mesh, c[0]);
    carry += 0.5 * norm(cross(minus(vertex(mesh, c[1]), p0), minus(vertex(mesh, c[2]), p0))) / (spacing * spacing);
    for (; carry >= 1.0; carry -= 1.0, ++n) {
      double u = std::fmod(0.5 + a1 * double(n), 1.0), v = std::fmod(0.5 + a2 * double(n), 1.0);
      if (u + v > 1.0) u = 1.0 - u, v = 1.0 - v;
      Binding b;
      b.vertex = {c[0], c[1], c[2], c[0]};
      b.weight = {float(1.0 - u - v), float(u), float(v), 0.0f};
      samples.push_back(b);
    }
  }
  return samples;
}

// x of the crossings of the line (., y, z) with the triangles [first, last), ascending.
void crossings_along_x(const Mesh& mesh, std::size_t first, std::size_t last, double y, double z, std::vector<double>& out) {
  out.clear();
  for (std::size_t t = first; t + 2 < last; t += 3) {
    const Point a = vertex(mesh, mesh.triangles[t]), b = vertex(mesh, mesh.triangles[t + 1]),
                c = vertex(mesh, mesh.triangles[t + 2]);
    // Barycentric coordinates of (y, z) in the triangle's projection onto the y-z plane.
    const double d = (b[1] - a[1]) * (c[2] - a[2]) - (c[1] - a[1]) * (b[2] - a[2]);
    if (d == 0.0) continue;
    const double s = ((y - a[1]) * (c[2] - a[2]) - (c[1] - a[1]) * (z - a[2])) / d;
    const double r = ((b[1] - a[1]) * (z - a[2]) - (y - a[1]) * (b[2] - a[2])) / d;
    if (s < 0.0 || r < 0.0 || s + r > 1.0) continue;
    out.push_back(a[0] + s * (b[0] - a[0]) + r * (c[0] - a[0]));
  }
  std::sort(out.begin(), out.end());
}

// Inverse-distance weights of the kBound nearest vertices, and the offset that puts the
// sample where it is on the first frame.
Binding bind_to_nearest(const Mesh& mesh, const Point& p, double spacing) {
  std::array<std::pair<double, uint32_t>, Animation::kBound> best;
  best.fill({1e300, 0});
  for (uint32_t v = 0; v < mesh.vertex_count(); ++v) {
    const Point d = minus(vertex(mesh, v), p);
    const double r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    if (r2 >= best.back().first) continue;
    best.back() = {r2, v};
    std::sort(best.begin(), best.end());
  }
  Binding b;
  double total = 0;
  std::array<double, Animation::kBound> w{};
  for (int k = 0; k < Animation::kBound; ++k) {
    b.vertex[k] = best[k].second;
    w[k] = best[k].first >= 1e300 ? 0.0 : 1.0 / (best[k].first + 1e-6 * spacing * spacing);
    total += w[k];
  }
  Point rest{0, 0, 0};
  for (int k = 0; k < Animation::kBound; ++k) {
    b.weight[k] = static_cast<float>(w[k] / total);
    const Point q = vertex(mesh, b.vertex[k]);
    for (int c = 0; c < 3; ++c) rest[c] += b.weight[k] * q[c];
  }
  for (int c = 0; c < 3; ++c) b.offset[c] = static_cast<float>(p[c] - rest[c]);
  return b;
}

// The lattice of the spacing inside the closed mesh: a point is inside when, for some part (an
// OBJ object or group: a closed surface of its own; parts may overlap), an odd number of that
// part's crossings lie below it along x (the line nudged off the lattice so it misses edges).
std::vector<Binding> sample_volume(const Mesh& mesh, double spacing) {
  Point lo{1e300, 1e300, 1e300}, hi{-1e300, -1e300, -1e300};
  for (uint32_t v = 0; v < mesh.vertex_count(); ++v)
    for (int c = 0; c < 3; ++c) lo[c] = std::min(lo[c], double(mesh.vertices[3 * v + c])), hi[c] = std::max(hi[c], double(mesh.vertices[3 * v + c]));
  std::vector<Binding> samples;
  std::vector<std::size_t> parts = mesh.parts;
  if (parts.empty()) parts.push_back(0);
  parts.push_back(mesh.triangles.size());
  std::vector<std::vector<double>> xs(parts.size() - 1);
  const auto count = [&](int c) { return static_cast<int>(std::floor((hi[c] - lo[c]) / spacing)) + 1; };
  for (int k = 0; k < count(2); ++k)
    for (int j = 0; j < count(1); ++j) {
      const double y = lo[1] + (j + 0.5) * spacing, z = lo[2] + (k + 0.5) * spacing;
      for (std::size_t part = 0; part + 1 < parts.size(); ++part)
        crossings_along_x(mesh, parts[part], parts[part + 1], y + 1.3e-7 * spacing, z + 0.7e-7 * spacing, xs[part]);
      for (int i = 0; i < count(0); ++i) {
        const Point p{lo[0] + (i + 0.5) * spacing, y, z};
        const bool inside = std::any_of(xs.begin(), xs.end(), [&](const std::vector<double>& part) {
          return (std::lower_bound(part.begin(), part.end(), p[0]) - part.begin()) % 2 == 1;
        });
        if (inside) samples.push_back(bind_to_nearest(mesh, p, spacing));
      }
    }
  return samples;
}

std::vector<Binding> sample_vertices(const Mesh& mesh) {
  std::vector<Binding> samples(mesh.vertex_count());
  for (uint32_t v = 0; v < mesh.vertex_count(); ++v) {
    samples[v].vertex = {v, v, v, v};
    samples[v].weight = {1.0f, 0.0f, 0.0f, 0.0f};
  }
  return samples;
}

const char* sampling_name(AnimationSampling s) {
  return s == AnimationSampling::surface ? "surface" : s == AnimationSampling::volume ? "volume" : "vertices";
}

}  // namespace

Animation Animation::load(const AnimationDesc& desc, double scene_spacing, int dimension) {
  const double spacing = desc.spacing > 0 ? desc.spacing : scene_spacing;
  Animation a;
  a.frame_rate_ = desc.frame_rate;
  a.loop_ = desc.loop;
  a.kinematic_ = desc.kinematic;
  a.files_ = frame_files(desc);
  Mesh first;
  for (std::size_t f = 0; f < a.files_.size(); ++f) {
    Mesh mesh = read_frame(a.files_[f]);
    if (f == 0) first = mesh;
    else check_topology(first, mesh, a.files_[0], a.files_[f]);
    a.frames_.push_back(std::move(mesh.vertices));
  }
  if (desc.sampling != AnimationSampling::vertices && (dimension != 3 || first.triangles.empty()))
    fail(fmt::format("{}: '{}' sampling needs triangles in a 3D scene{}; use \"sample\": \"vertices\"", a.files_[0].string(),
                     sampling_name(desc.sampling), first.triangles.empty() ? " (the frame has none)" : ""));
  std::vector<Binding> samples = desc.sampling == AnimationSampling::surface  ? sample_surface(first, spacing)
                                 : desc.sampling == AnimationSampling::volume ? sample_volume(first, spacing)
                                                                              : sample_vertices(first);
  if (samples.empty())
    fail(fmt::format("{}: the first frame holds no {} sample at spacing {:g}", a.files_[0].string(), sampling_name(desc.sampling),
                     spacing));
  for (const Binding& b : samples) {
    a.vertex_.push_back(b.vertex);
    a.weight_.push_back(b.weight);
    a.offset_.push_back(b.offset);
  }
  if (dimension == 2)  // the plane z = 0
    for (auto& frame : a.frames_)
      for (std::size_t v = 2; v < frame.size(); v += 3) frame[v] = 0.0f;
  return a;
}

Animation::Segment Animation::segment_at(double time) const {
  const std::size_t n = frames_.size();
  const double u = std::max(0.0, time) * frame_rate_;
  if (n == 1) return {0, 0, 0.0, 0.0};
  if (!loop_ && u >= double(n - 1)) return {n - 1, n - 1, 0.0, 0.0};
  const double whole = std::floor(u);
  const auto from = static_cast<std::size_t>(std::fmod(whole, double(n)));
  return {from, (from + 1) % n, u - whole, frame_rate_};
}

void Animation::evaluate(std::size_t k, double time, std::array<float, 3>& position, std::array<float, 3>& velocity) const {
  const Segment s = segment_at(time);
  const std::vector<float>& a = frames_[s.from];
  const std::vector<float>& b = frames_[s.to];
  for (int c = 0; c < 3; ++c) {
    double x = offset_[k][c], v = 0;
    for (int j = 0; j < kBound; ++j) {
      const std::size_t at = 3 * std::size_t{vertex_[k][j]} + c;
      x += weight_[k][j] * ((1.0 - s.fraction) * a[at] + s.fraction * b[at]);
      v += weight_[k][j] * (double(b[at]) - double(a[at])) * s.rate;
    }
    position[c] = static_cast<float>(x);
    velocity[c] = static_cast<float>(v);
  }
}

std::vector<std::array<double, 3>> Animation::rest_positions() const {
  std::vector<std::array<double, 3>> out(size());
  std::array<float, 3> x{}, v{};
  for (std::size_t k = 0; k < size(); ++k) {
    evaluate(k, 0.0, x, v);
    out[k] = {x[0], x[1], x[2]};
  }
  return out;
}

}  // namespace usph::engine
