#include <doctest/doctest.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "ply_writer.hpp"

using usph::engine::FieldInfo;
using usph::engine::ParticleStore;
using usph::engine::write_ply;
namespace fs = std::filesystem;

namespace {

FieldInfo field(const char* name, usph_field_type type) {
  FieldInfo info;
  info.name = name;
  info.type = type;
  return info;
}

// A fresh directory under the system temp folder, removed at the end of the test.
struct TempDir {
  fs::path path;
  TempDir() {
    path = fs::temp_directory_path() / ("usph_ply_test_" + std::to_string(std::random_device{}()));
    fs::create_directories(path);
  }
  ~TempDir() {
    std::error_code ignored;
    fs::remove_all(path, ignored);
  }
};

struct Ply {
  std::vector<std::string> header;  // lines up to and including end_header
  std::vector<char> body;
};

Ply read_ply(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  REQUIRE(in);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const std::string end = "end_header\n";
  const std::size_t end_at = bytes.find(end);
  REQUIRE(end_at != std::string::npos);
  Ply ply;
  std::istringstream lines(bytes.substr(0, end_at + end.size()));
  for (std::string line; std::getline(lines, line);) ply.header.push_back(line);
  ply.body.assign(bytes.begin() + static_cast<std::ptrdiff_t>(end_at + end.size()), bytes.end());
  return ply;
}

// Little-endian 4-byte value at row r, property p of rows with `properties` properties.
template <class T>
T value_at(const Ply& ply, std::size_t properties, std::size_t row, std::size_t property) {
  const auto* at =
      reinterpret_cast<const unsigned char*>(ply.body.data()) + 4 * (row * properties + property);
  const uint32_t bits =
      uint32_t{at[0]} | uint32_t{at[1]} << 8 | uint32_t{at[2]} << 16 | uint32_t{at[3]} << 24;
  T value;
  std::memcpy(&value, &bits, 4);
  return value;
}

}  // namespace

TEST_CASE("PLY frame: header, values and id order") {
  ParticleStore store;
  const int position = store.add_field(field("position", USPH_FIELD_VEC3));
  const int density = store.add_field(field("density", USPH_FIELD_FLOAT));
  const int id = store.add_field(field("id", USPH_FIELD_INT));
  const int velocity = store.add_field(field("velocity", USPH_FIELD_VEC3));
  const int set = store.add_field(field("set", USPH_FIELD_INT));
  const uint32_t n = 9;
  store.resize(n);
  const std::vector<int> ids = {4, 7, 0, 2, 8, 1, 6, 3, 5};  // storage order is shuffled by id
  for (uint32_t i = 0; i < n; ++i) {
    const int k = ids[i];
    store.ints(id)[i] = k;
    store.ints(set)[i] = -k;
    store.floats(density)[i] = 1000.0f + 0.5f * k;
    for (int c = 0; c < 3; ++c) {
      store.floats(position, c)[i] = -1.25f * k + c;
      store.floats(velocity, c)[i] = 3.0f * k - 0.125f * c;
    }
  }
  TempDir dir;
  const fs::path file = dir.path / "frame_00001.ply";
  write_ply(file, store);

  const Ply ply = read_ply(file);
  const std::vector<std::string> expected_header = {"ply",
                                                    "format binary_little_endian 1.0",
                                                    "comment usph frame",
                                                    "element vertex 9",
                                                    "property float x",
                                                    "property float y",
                                                    "property float z",
                                                    "property float density",
                                                    "property int id",
                                                    "property float velocity_x",
                                                    "property float velocity_y",
                                                    "property float velocity_z",
                                                    "property int set",
                                                    "end_header"};
  CHECK(ply.header == expected_header);
  const std::size_t properties = 9;
  REQUIRE(ply.body.size() == 4 * properties * n);
  for (uint32_t row = 0; row < n; ++row) {
    const int k = static_cast<int>(row);  // rows come in ascending id order
    CAPTURE(row);
    for (int c = 0; c < 3; ++c) CHECK(value_at<float>(ply, properties, row, c) == -1.25f * k + c);
    CHECK(value_at<float>(ply, properties, row, 3) == 1000.0f + 0.5f * k);
    CHECK(value_at<int32_t>(ply, properties, row, 4) == k);
    for (int c = 0; c < 3; ++c) CHECK(value_at<float>(ply, properties, row, 5 + c) == 3.0f * k - 0.125f * c);
    CHECK(value_at<int32_t>(ply, properties, row, 8) == -k);
  }

  // Nothing else is left in the folder: the .tmp file was renamed.
  std::vector<fs::path> files;
  for (const auto& entry : fs::directory_iterator(dir.path)) files.push_back(entry.path().filename());
  CHECK(files == std::vector<fs::path>{"frame_00001.ply"});

  // Writing again replaces the frame.
  store.resize(2);
  write_ply(file, store);
  CHECK(read_ply(file).header[3] == "element vertex 2");
}

TEST_CASE("PLY frame: sparse ids, no id field, no particles") {
  TempDir dir;
  ParticleStore store;
  const int id = store.add_field(field("id", USPH_FIELD_INT));
  const int mass = store.add_field(field("mass", USPH_FIELD_FLOAT));
  store.resize(4);
  const int ids[4] = {40, -3, 17, 17};  // not a range, and a repeated id: sorted, ties in storage order
  for (uint32_t i = 0; i < 4; ++i) {
    store.ints(id)[i] = ids[i];
    store.floats(mass)[i] = float(i);
  }
  write_ply(dir.path / "sparse.ply", store);
  const Ply sparse = read_ply(dir.path / "sparse.ply");
  const int expected_ids[4] = {-3, 17, 17, 40};
  const float expected_mass[4] = {1, 2, 3, 0};
  for (uint32_t row = 0; row < 4; ++row) {
    CHECK(value_at<int32_t>(sparse, 2, row, 0) == expected_ids[row]);
    CHECK(value_at<float>(sparse, 2, row, 1) == expected_mass[row]);
  }

  ParticleStore plain;
  const int value = plain.add_field(field("value", USPH_FIELD_FLOAT));
  plain.resize(3);
  for (uint32_t i = 0; i < 3; ++i) plain.floats(value)[i] = 10.0f - float(i);
  write_ply(dir.path / "plain.ply", plain);
  const Ply storage_order = read_ply(dir.path / "plain.ply");
  for (uint32_t row = 0; row < 3; ++row)
    CHECK(value_at<float>(storage_order, 1, row, 0) == 10.0f - float(row));

  plain.resize(0);
  write_ply(dir.path / "empty.ply", plain);
  const Ply empty = read_ply(dir.path / "empty.ply");
  CHECK(empty.header[3] == "element vertex 0");
  CHECK(empty.body.empty());
}

TEST_CASE("PLY frame: a file that cannot be written throws with its path") {
  TempDir dir;
  ParticleStore store;
  store.add_field(field("position", USPH_FIELD_VEC3));
  store.resize(3);
  const fs::path file = dir.path / "missing" / "folder" / "frame.ply";
  try {
    write_ply(file, store);
    FAIL("writing into a missing folder must throw");
  } catch (const std::runtime_error& error) {
    const std::string message = error.what();
    CHECK(message.find("cannot write '" + file.string() + "'") == 0);
    CHECK(message.size() > ("cannot write '" + file.string() + "': ").size());  // and a reason
  }
  CHECK_FALSE(fs::exists(file));
  CHECK_FALSE(fs::exists(dir.path / "missing"));
}

TEST_CASE("PLY frame: floats and ints fields as one property per component, lists as their count") {
  ParticleStore store;
  const int id = store.add_field(field("id", USPH_FIELD_INT));
  FieldInfo gradient = field("gradient", USPH_FIELD_FLOATS);
  gradient.components = 3;
  FieldInfo flags = field("flags", USPH_FIELD_INTS);
  flags.components = 2;
  FieldInfo reference = field("reference", USPH_FIELD_LIST);
  reference.components = 4;
  reference.capacity = 5;
  const int g = store.add_field(gradient), f = store.add_field(flags), r = store.add_field(reference);
  const uint32_t n = 4;
  store.resize(n);
  for (uint32_t i = 0; i < n; ++i) {
    const int k = int(n - 1 - i);  // storage order is the reverse of the id order
    store.ints(id)[i] = k;
    for (int c = 0; c < 3; ++c) store.floats(g)[i * 3 + c] = 10.0f * k + c;
    for (int c = 0; c < 2; ++c) store.ints(f)[i * 2 + c] = -10 * k - c;
    store.list_counts(r)[i] = k;
  }
  TempDir dir;
  write_ply(dir.path / "state.ply", store);
  const Ply ply = read_ply(dir.path / "state.ply");
  const std::vector<std::string> expected_header = {
      "ply", "format binary_little_endian 1.0", "comment usph frame", "element vertex 4", "property int id",
      "property float gradient_0", "property float gradient_1", "property float gradient_2", "property int flags_0",
      "property int flags_1", "property int reference_count", "end_header"};
  CHECK(ply.header == expected_header);
  const std::size_t properties = 7;
  REQUIRE(ply.body.size() == 4 * properties * n);
  for (uint32_t row = 0; row < n; ++row) {
    const int k = int(row);
    CHECK(value_at<int32_t>(ply, properties, row, 0) == k);
    for (int c = 0; c < 3; ++c) CHECK(value_at<float>(ply, properties, row, 1 + c) == 10.0f * k + c);
    for (int c = 0; c < 2; ++c) CHECK(value_at<int32_t>(ply, properties, row, 4 + c) == -10 * k - c);
    CHECK(value_at<int32_t>(ply, properties, row, 6) == k);
  }
}
