#include "ply_writer.hpp"

#include <fmt/format.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <usph/standard_names.h>

#include <algorithm>
#include <bit>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <string>
#include <system_error>
#include <vector>

namespace usph::engine {

namespace {

// One 4-byte property of the vertex element: a field component.
struct Column {
  std::string name;
  const void* data;  // float or int32: value of particle i at data[i * stride], storage order
  bool is_int;
  uint32_t stride = 1;
};

// Floats and ints fields: one property per component, name_0 .. name_{n-1}. Lists: their
// entry count only, name_count (entries are ids and rest vectors, not something to render).
void add_state_columns(const ParticleStore& particles, int f, std::vector<Column>& columns) {
  const FieldInfo& info = particles.info(f);
  if (info.type == USPH_FIELD_LIST) {
    columns.push_back({info.name + "_count", particles.list_counts(f), true});
    return;
  }
  const auto* values = static_cast<const uint32_t*>(particles.data(f));
  for (uint32_t c = 0; c < info.components; ++c)
    columns.push_back({info.name + "_" + std::to_string(c), values + c, info.type == USPH_FIELD_INTS, info.components});
}

std::vector<Column> columns_of(const ParticleStore& particles) {
  static constexpr const char* kAxes[3] = {"x", "y", "z"};
  std::vector<Column> columns;
  for (int f = 0; f < particles.field_count(); ++f) {
    const FieldInfo& info = particles.info(f);
    if (info.transient) continue;  // a step's scratch
    if (info.type == USPH_FIELD_FLOATS || info.type == USPH_FIELD_INTS || info.type == USPH_FIELD_LIST) {
      add_state_columns(particles, f, columns);
      continue;
    }
    if (info.type != USPH_FIELD_VEC3) {
      columns.push_back({info.name, particles.data(f), info.type == USPH_FIELD_INT});
      continue;
    }
    const bool position = info.name == USPH_FIELD_POSITION;
    for (int c = 0; c < 3; ++c)
      columns.push_back(
          {position ? std::string(kAxes[c]) : info.name + "_" + kAxes[c], particles.data(f, c), false});
  }
  return columns;
}

std::string header_of(const std::vector<Column>& columns, uint32_t count, std::optional<double> time) {
  std::string header = "ply\nformat binary_little_endian 1.0\ncomment usph frame\n";
  if (time) header += fmt::format("comment usph time {}\n", *time);
  header += "element vertex " + std::to_string(count) + "\n";
  for (const Column& column : columns)
    header += std::string("property ") + (column.is_int ? "int " : "float ") + column.name + "\n";
  return header + "end_header\n";
}

// Usually the ids are a permutation of [lowest, lowest + n): each particle then goes straight
// to its row. Returns false (order unusable) otherwise.
bool place_by_id(const int32_t* ids, uint32_t n, std::vector<uint32_t>& order) {
  constexpr uint32_t kEmpty = std::numeric_limits<uint32_t>::max();
  const int64_t lowest = *std::min_element(ids, ids + n);
  order.assign(n, kEmpty);
  for (uint32_t i = 0; i < n; ++i) {
    const auto row = static_cast<uint64_t>(ids[i] - lowest);
    if (row >= n || order[row] != kEmpty) return false;
    order[row] = i;
  }
  return true;
}

// Storage indices in ascending id order (equal ids, or no int "id" field: storage order).
std::vector<uint32_t> order_by_id(const ParticleStore& particles) {
  const uint32_t n = particles.size();
  std::vector<uint32_t> order;
  const int id_field = particles.find(USPH_FIELD_ID);
  const bool has_ids = id_field >= 0 && particles.info(id_field).type == USPH_FIELD_INT && n > 0;
  if (has_ids && place_by_id(particles.ints(id_field), n, order)) return order;
  order.resize(n);
  for (uint32_t i = 0; i < n; ++i) order[i] = i;
  if (has_ids) {
    const int32_t* ids = particles.ints(id_field);
    std::stable_sort(order.begin(), order.end(), [ids](uint32_t a, uint32_t b) { return ids[a] < ids[b]; });
  }
  return order;
}

// The whole file: header, then the rows in file order, each column as 4 little-endian bytes.
std::vector<char> file_of(const std::string& header, const std::vector<Column>& columns,
                          const std::vector<uint32_t>& order) {
  const std::size_t row_bytes = 4 * columns.size();
  std::vector<char> bytes(header.size() + row_bytes * order.size());
  std::memcpy(bytes.data(), header.data(), header.size());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, order.size(), 4096), [&](const auto& rows) {
    for (std::size_t c = 0; c < columns.size(); ++c) {
      const auto* values = static_cast<const uint32_t*>(columns[c].data);  // float and int: 4 bytes
      const std::size_t stride = columns[c].stride;
      char* out = bytes.data() + header.size() + rows.begin() * row_bytes + 4 * c;
      for (std::size_t row = rows.begin(); row < rows.end(); ++row, out += row_bytes) {
        uint32_t bits = values[order[row] * stride];
        if constexpr (std::endian::native == std::endian::big) bits = __builtin_bswap32(bits);
        std::memcpy(out, &bits, 4);
      }
    }
  });
  return bytes;
}

[[noreturn]] void fail_writing(const std::filesystem::path& file, const std::string& reason) {
  throw std::runtime_error("cannot write '" + file.string() + "': " + reason);
}

// One write call for the whole file; on any failure the partial file is removed.
void write_file(const std::filesystem::path& file, const std::filesystem::path& target,
                const std::vector<char>& bytes) {
  std::FILE* out = std::fopen(file.string().c_str(), "wb");
  if (out == nullptr) fail_writing(target, std::strerror(errno));
  const bool written = std::fwrite(bytes.data(), 1, bytes.size(), out) == bytes.size();
  const int write_error = errno;
  if (std::fclose(out) != 0 || !written) {
    const int error = written ? errno : write_error;
    std::error_code ignored;
    std::filesystem::remove(file, ignored);
    fail_writing(target, std::strerror(error));
  }
}

}  // namespace

void write_ply(const std::filesystem::path& file, const ParticleStore& particles, std::optional<double> time) {
  static_assert(sizeof(float) == 4 && std::numeric_limits<float>::is_iec559,
                "PLY floats are IEEE 754 binary32");
  const std::vector<Column> columns = columns_of(particles);
  const std::vector<char> bytes =
      file_of(header_of(columns, particles.size(), time), columns, order_by_id(particles));
  std::filesystem::path temporary = file;
  temporary += ".tmp";
  write_file(temporary, file, bytes);
  std::error_code error;
  std::filesystem::rename(temporary, file, error);
  if (error) {
    std::error_code ignored;
    std::filesystem::remove(temporary, ignored);
    fail_writing(file, error.message());
  }
}

}  // namespace usph::engine
