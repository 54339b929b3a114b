// Surface meshes as files every viewer reads: Wavefront OBJ (text) and binary PLY faces.
#pragma once

#include "surface.hpp"

#include <filesystem>
#include <string>

namespace usph::surface {

std::string obj_text(const Mesh& mesh);
std::string ply_bytes(const Mesh& mesh);  // binary little-endian, vertex and face elements
// By `format` ("obj" or "ply"), written atomically; throws std::runtime_error naming the file.
void write_mesh(const Mesh& mesh, const std::filesystem::path& file, const std::string& format);

}  // namespace usph::surface
