#include "vtk_files.hpp"

#include <fmt/format.h>

#include <bit>
#include <cstring>
#include <stdexcept>

namespace usph::surface {
namespace {

static_assert(std::endian::native == std::endian::little, "the files are written little-endian");

bool is_position(const std::string& name) { return name == "x" || name == "y" || name == "z"; }

// Columns base_<suffix[0]>, base_<suffix[1]>, ... from column c on, of one type.
std::size_t run_length(const engine::PlyFrame& frame, std::size_t c, const std::string& base,
                       const std::vector<std::string>& suffixes) {
  std::size_t n = 0;
  while (n < suffixes.size() && c + n < frame.names.size() && frame.names[c + n] == base + "_" + suffixes[n] &&
         frame.is_int[c + n] == frame.is_int[c])
    ++n;
  return n;
}

std::vector<std::string> number_suffixes(std::size_t count) {
  std::vector<std::string> suffixes;
  for (std::size_t i = 0; i < count; ++i) suffixes.push_back(std::to_string(i));
  return suffixes;
}

template <typename T>
void append(std::string& bytes, T value) {
  char raw[sizeof(T)];
  std::memcpy(raw, &value, sizeof(T));
  bytes.append(raw, sizeof(T));
}

}  // namespace

std::vector<PointArray> point_arrays(const engine::PlyFrame& frame) {
  std::vector<PointArray> arrays;
  for (std::size_t c = 0; c < frame.names.size();) {
    const std::string& name = frame.names[c];
    const auto underscore = name.rfind('_');
    const std::string base = underscore == std::string::npos ? name : name.substr(0, underscore);
    std::size_t n = 1;
    std::string array_name = name;
    if (is_position(name)) {
      ++c;
      continue;
    }
    if (underscore != std::string::npos && name.substr(underscore) == "_x" && run_length(frame, c, base, {"x", "y", "z"}) == 3) {
      n = 3, array_name = base;
    } else if (underscore != std::string::npos && name.substr(underscore) == "_0") {
      n = run_length(frame, c, base, number_suffixes(frame.names.size() - c));
      array_name = base;
    }
    PointArray array{array_name, {}, frame.is_int[c]};
    for (std::size_t k = 0; k < n; ++k) array.columns.push_back(c + k);
    arrays.push_back(std::move(array));
    c += n;
  }
  return arrays;
}

std::string vtp_bytes(const engine::PlyFrame& frame) {
  const auto* x = frame.find("x");
  const auto* y = frame.find("y");
  const auto* z = frame.find("z");
  if (!x || !y || !z) throw std::runtime_error(fmt::format("{}: the frame lacks positions x, y, z", frame.file.string()));
  const std::size_t n = frame.count;
  std::string point_data, data;  // the arrays' XML; their bytes, each after its byte count (UInt64)
  for (const auto& array : point_arrays(frame)) {
    point_data += fmt::format("        <DataArray type=\"{}\" Name=\"{}\" NumberOfComponents=\"{}\" format=\"appended\" offset=\"{}\"/>\n",
                                  array.is_int ? "Int32" : "Float32", array.name, array.columns.size(), data.size());
    append(data, uint64_t(n * array.columns.size() * 4));
    for (std::size_t i = 0; i < n; ++i)
      for (std::size_t c : array.columns) {
        const float value = frame.columns[c][i];
        if (array.is_int) append(data, int32_t(value));
        else append(data, value);
      }
  }
  const std::size_t points_offset = data.size();
  append(data, uint64_t(n * 12));
  for (std::size_t i = 0; i < n; ++i) append(data, (*x)[i]), append(data, (*y)[i]), append(data, (*z)[i]);
  const std::size_t connectivity_offset = data.size();
  append(data, uint64_t(n * 8));
  for (std::size_t i = 0; i < n; ++i) append(data, int64_t(i));
  const std::size_t offsets_offset = data.size();
  append(data, uint64_t(n * 8));
  for (std::size_t i = 0; i < n; ++i) append(data, int64_t(i + 1));
  std::string xml = fmt::format(
      "<?xml version=\"1.0\"?>\n"
      "<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n"
      "  <PolyData>\n"
      "    <Piece NumberOfPoints=\"{0}\" NumberOfVerts=\"{0}\" NumberOfLines=\"0\" NumberOfStrips=\"0\" NumberOfPolys=\"0\">\n"
      "      <PointData>\n{1}      </PointData>\n"
      "      <Points>\n"
      "        <DataArray type=\"Float32\" Name=\"Points\" NumberOfComponents=\"3\" format=\"appended\" offset=\"{2}\"/>\n"
      "      </Points>\n"
      "      <Verts>\n"
      "        <DataArray type=\"Int64\" Name=\"connectivity\" format=\"appended\" offset=\"{3}\"/>\n"
      "        <DataArray type=\"Int64\" Name=\"offsets\" format=\"appended\" offset=\"{4}\"/>\n"
      "      </Verts>\n"
      "    </Piece>\n"
      "  </PolyData>\n"
      "  <AppendedData encoding=\"raw\">\n   _",
      n, point_data, points_offset, connectivity_offset, offsets_offset);
  return xml + data + "\n  </AppendedData>\n</VTKFile>\n";
}

std::string pvd_text(const std::vector<TimeStep>& steps) {
  std::string text =
      "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n  <Collection>\n";
  for (const auto& step : steps)
    text += fmt::format("    <DataSet timestep=\"{}\" group=\"\" part=\"0\" file=\"{}\"/>\n", step.time, step.file);
  return text + "  </Collection>\n</VTKFile>\n";
}

}  // namespace usph::surface
