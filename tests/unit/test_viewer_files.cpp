// The files `usph export` writes for viewers, read back: OpenVDB points (Houdini) through
// OpenVDB's own reader, every particle once with its fields as attributes; the VTK arrays'
// grouping of PLY columns (vec3 fields as 3 components, ints as ints). The .vtp files are read
// back with VTK's reader in tests/cli/check_vtk_export.py.
#include "vdb_points.hpp"
#include "vtk_files.hpp"

#include <doctest/doctest.h>
#include <openvdb/openvdb.h>
#include <openvdb/points/PointDataGrid.h>

#include <filesystem>
#include <map>
#include <random>

using namespace usph;
namespace fs = std::filesystem;

namespace {

// 40 particles on a helix, with a vec3, a float, an int and a weight column.
engine::PlyFrame sample_frame() {
  engine::PlyFrame frame;
  frame.file = "sample.ply";
  frame.time = 0.25;
  frame.count = 40;
  frame.names = {"x", "y", "z", "velocity_x", "velocity_y", "velocity_z", "density", "id", "weight_water"};
  frame.is_int = {false, false, false, false, false, false, false, true, false};
  frame.columns.assign(frame.names.size(), std::vector<float>(frame.count));
  for (uint32_t i = 0; i < frame.count; ++i) {
    const float t = 0.3f * float(i);
    const std::vector<float> row = {std::cos(t), std::sin(t), 0.05f * t, -std::sin(t), std::cos(t), 0.05f,
                                    1000 + float(i), float(100 + i), float(i % 2)};
    for (std::size_t c = 0; c < row.size(); ++c) frame.columns[c][i] = row[c];
  }
  return frame;
}

}  // namespace

TEST_CASE("export: PLY columns become VTK arrays: vec3 fields as three components, ints as ints") {
  const auto arrays = surface::point_arrays(sample_frame());
  REQUIRE(arrays.size() == 4);  // velocity, density, id, weight_water (positions are the points)
  CHECK(arrays[0].name == "velocity");
  CHECK(arrays[0].columns == std::vector<std::size_t>{3, 4, 5});
  CHECK(arrays[2].name == "id");
  CHECK(arrays[2].is_int);
  CHECK(arrays[3].name == "weight_water");
  const std::string vtp = surface::vtp_bytes(sample_frame());
  CHECK(vtp.find("NumberOfVerts=\"40\"") != std::string::npos);
  CHECK(vtp.find("type=\"Int32\" Name=\"id\"") != std::string::npos);
  CHECK(surface::pvd_text({{0.25, "frame_00001.vtp"}}).find("timestep=\"0.25\" group=\"\" part=\"0\" file=\"frame_00001.vtp\"") !=
        std::string::npos);
}

TEST_CASE("export: OpenVDB points hold every particle once with its fields") {
  const auto frame = sample_frame();
  const fs::path file = fs::temp_directory_path() / ("usph_points_" + std::to_string(std::random_device{}()) + ".vdb");
  surface::write_vdb_points(frame, file);
  openvdb::io::File in(file.string());
  in.open();
  const auto grid = openvdb::gridPtrCast<openvdb::points::PointDataGrid>(in.readGrid("points"));
  in.close();
  fs::remove(file);
  REQUIRE(grid);
  CHECK(grid->metaValue<double>("usph_time") == 0.25);
  std::map<int, int> seen;  // id -> times
  for (auto leaf = grid->tree().cbeginLeaf(); leaf; ++leaf) {
    openvdb::points::AttributeHandle<openvdb::Vec3f> position(leaf->constAttributeArray("P"));
    openvdb::points::AttributeHandle<openvdb::Vec3f> velocity(leaf->constAttributeArray("velocity"));
    openvdb::points::AttributeHandle<float> density(leaf->constAttributeArray("density"));
    openvdb::points::AttributeHandle<int32_t> id(leaf->constAttributeArray("id"));
    for (auto index = leaf->beginIndexOn(); index; ++index) {
      const int i = id.get(*index) - 100;
      REQUIRE(i >= 0);
      REQUIRE(i < int(frame.count));
      ++seen[i];
      const openvdb::Vec3d world = grid->transform().indexToWorld(position.get(*index) + index.getCoord().asVec3d());
      CHECK(world.x() == doctest::Approx(frame.columns[0][i]).epsilon(1e-5));
      CHECK(world.z() == doctest::Approx(frame.columns[2][i]).epsilon(1e-5));
      CHECK(velocity.get(*index).y() == frame.columns[4][i]);
      CHECK(density.get(*index) == frame.columns[6][i]);
    }
  }
  CHECK(seen.size() == frame.count);
  for (const auto& [i, times] : seen) CHECK(times == 1);
}
