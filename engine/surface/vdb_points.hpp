// Houdini's native particle cache: a frame as an OpenVDB PointDataGrid ("points") with every
// field of the frame as a point attribute (vec3 fields as vectors, ints as int32).
#pragma once

#include "ply_reader.hpp"

#include <filesystem>

namespace usph::surface {

// Throws std::runtime_error naming the file when it cannot be written.
void write_vdb_points(const engine::PlyFrame& frame, const std::filesystem::path& file);

}  // namespace usph::surface
