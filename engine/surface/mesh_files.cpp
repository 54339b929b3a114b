#include "mesh_files.hpp"

#include "runner.hpp"

#include <fmt/format.h>

#include <cstring>
#include <stdexcept>

namespace usph::surface {
namespace {

template <typename T>
void append(std::string& bytes, T value) {  // little-endian hosts only (as the PLY frames)
  static_assert(std::endian::native == std::endian::little);
  char raw[sizeof(T)];
  std::memcpy(raw, &value, sizeof(T));
  bytes.append(raw, sizeof(T));
}

}  // namespace

std::string obj_text(const Mesh& mesh) {
  std::string text = fmt::format("# usph surface: {} vertices, {} triangles\n", mesh.vertices.size(), mesh.triangles.size());
  for (const auto& v : mesh.vertices) text += fmt::format("v {} {} {}\n", v[0], v[1], v[2]);
  for (const auto& t : mesh.triangles) text += fmt::format("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1);
  return text;
}

std::string ply_bytes(const Mesh& mesh) {
  std::string bytes = fmt::format(
      "ply\nformat binary_little_endian 1.0\ncomment usph surface\nelement vertex {}\nproperty float x\n"
      "property float y\nproperty float z\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
      mesh.vertices.size(), mesh.triangles.size());
  bytes.reserve(bytes.size() + 12 * mesh.vertices.size() + 13 * mesh.triangles.size());
  for (const auto& v : mesh.vertices)
    for (float c : v) append(bytes, c);
  for (const auto& t : mesh.triangles) {
    append(bytes, uint8_t{3});
    for (uint32_t i : t) append(bytes, int32_t(i));
  }
  return bytes;
}

void write_mesh(const Mesh& mesh, const std::filesystem::path& file, const std::string& format) {
  if (format != "obj" && format != "ply")
    throw std::invalid_argument(fmt::format("unknown mesh format '{}'; expected 'obj' or 'ply'", format));
  engine::write_file_atomically(file, format == "obj" ? obj_text(mesh) : ply_bytes(mesh));
}

}  // namespace usph::surface
