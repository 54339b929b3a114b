// ParaView's formats: a frame as VTK XML PolyData (.vtp: the particles as points with a vertex
// cell each, every field as point data), a run as a .pvd collection giving each frame its time.
#pragma once

#include "ply_reader.hpp"

#include <filesystem>
#include <string>
#include <vector>

namespace usph::surface {

// One point-data array of a frame: PLY columns name_x/_y/_z (vec3 fields) and name_0..name_n
// (multi-component fields) gathered back into one array of that many components.
struct PointArray {
  std::string name;
  std::vector<std::size_t> columns;  // the frame's columns, one per component
  bool is_int = false;
};
std::vector<PointArray> point_arrays(const engine::PlyFrame& frame);

std::string vtp_bytes(const engine::PlyFrame& frame);  // appended raw binary, little-endian

struct TimeStep {
  double time;
  std::string file;  // relative to the .pvd
};
std::string pvd_text(const std::vector<TimeStep>& steps);

}  // namespace usph::surface
