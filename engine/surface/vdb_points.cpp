#include "vdb_points.hpp"

#include "vtk_files.hpp"

#include <fmt/format.h>
#include <openvdb/openvdb.h>
#include <openvdb/points/PointConversion.h>
#include <openvdb/points/PointDataGrid.h>

#include <mutex>
#include <stdexcept>

namespace usph::surface {
namespace {

namespace vp = openvdb::points;

using IndexTree = openvdb::tools::PointIndexGrid::TreeType;

// The array's values particle-major (component c of particle i at i * n + c).
template <typename T>
std::vector<T> interleaved(const engine::PlyFrame& frame, const PointArray& array) {
  std::vector<T> values;
  values.reserve(std::size_t(frame.count) * array.columns.size());
  for (uint32_t i = 0; i < frame.count; ++i)
    for (std::size_t c : array.columns) values.push_back(T(frame.columns[c][i]));
  return values;
}

void add_attribute(vp::PointDataGrid& grid, const IndexTree& index, const engine::PlyFrame& frame, const PointArray& array) {
  const auto stride = openvdb::Index(array.columns.size());
  if (!array.is_int && stride == 3) {  // a vector: Houdini shows it as one
    std::vector<openvdb::Vec3f> values;
    for (uint32_t i = 0; i < frame.count; ++i)
      values.emplace_back(frame.columns[array.columns[0]][i], frame.columns[array.columns[1]][i], frame.columns[array.columns[2]][i]);
    vp::appendAttribute<openvdb::Vec3f>(grid.tree(), array.name);
    vp::populateAttribute(grid.tree(), index, array.name, vp::PointAttributeVector<openvdb::Vec3f>(values));
  } else if (array.is_int) {
    const auto values = interleaved<int32_t>(frame, array);
    vp::appendAttribute<int32_t>(grid.tree(), array.name, 0, stride);
    vp::populateAttribute(grid.tree(), index, array.name, vp::PointAttributeVector<int32_t>(values, stride), stride);
  } else {
    const auto values = interleaved<float>(frame, array);
    vp::appendAttribute<float>(grid.tree(), array.name, 0.0f, stride);
    vp::populateAttribute(grid.tree(), index, array.name, vp::PointAttributeVector<float>(values, stride), stride);
  }
}

}  // namespace

void write_vdb_points(const engine::PlyFrame& frame, const std::filesystem::path& file) {
  static std::once_flag once;
  std::call_once(once, [] { openvdb::initialize(); });
  const auto *x = frame.find("x"), *y = frame.find("y"), *z = frame.find("z");
  if (!x || !y || !z) throw std::runtime_error(fmt::format("{}: the frame lacks positions x, y, z", frame.file.string()));
  std::vector<openvdb::Vec3R> positions;
  positions.reserve(frame.count);
  for (uint32_t i = 0; i < frame.count; ++i) positions.emplace_back((*x)[i], (*y)[i], (*z)[i]);
  const vp::PointAttributeVector<openvdb::Vec3R> wrapper(positions);
  // About 8 points a voxel, the usual choice for VDB points; any positive size for one point.
  const double voxel = frame.count > 1 ? vp::computeVoxelSize(wrapper, 8) : 1.0;
  const auto transform = openvdb::math::Transform::createLinearTransform(voxel);
  const auto index = openvdb::tools::createPointIndexGrid<openvdb::tools::PointIndexGrid>(wrapper, *transform);
  auto grid = vp::createPointDataGrid<vp::NullCodec, vp::PointDataGrid>(*index, wrapper, *transform);
  grid->setName("points");
  if (frame.time) grid->insertMeta("usph_time", openvdb::DoubleMetadata(*frame.time));  // s
  for (const auto& array : point_arrays(frame)) add_attribute(*grid, index->tree(), frame, array);
  try {
    openvdb::io::File out(file.string());
    out.write({grid});
    out.close();
  } catch (const openvdb::Exception& e) {
    throw std::runtime_error(fmt::format("{}: cannot write the points: {}", file.string(), e.what()));
  }
}

}  // namespace usph::surface
