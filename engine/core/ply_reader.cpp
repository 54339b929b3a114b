#include "ply_reader.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <bit>
#include <cstring>
#include <fstream>
#include <iterator>
#include <sstream>
#include <stdexcept>

namespace usph::engine {
namespace {

[[noreturn]] void fail_reading(const std::filesystem::path& file, const std::string& reason) {
  throw std::runtime_error(fmt::format("{}: {}", file.string(), reason));
}

struct Header {
  std::optional<double> time;
  uint32_t count = 0;
  std::vector<std::string> names;
  std::vector<bool> is_int;
  std::size_t bytes = 0;  // header length, up to and including "end_header\n"
};

std::optional<double> time_of(const std::string& comment) {
  std::istringstream words(comment);
  std::string usph, key;
  double value = 0;
  if (words >> usph >> key >> value && usph == "usph" && key == "time") return value;
  return std::nullopt;
}

void read_property(const std::filesystem::path& file, std::istringstream& words, Header& header) {
  std::string type, name;
  words >> type >> name;
  if (type != "float" && type != "int" && type != "float32" && type != "int32")
    fail_reading(file, fmt::format("property '{}' has type '{}'; expected float or int (a usph frame)", name, type));
  header.names.push_back(name);
  header.is_int.push_back(type.starts_with("int"));
}

Header read_header(const std::filesystem::path& file, const std::string& bytes) {
  const std::size_t end = bytes.find("end_header\n");
  if (!bytes.starts_with("ply\n") || end == std::string::npos) fail_reading(file, "not a PLY file (no 'ply' ... 'end_header')");
  Header header;
  header.bytes = end + std::strlen("end_header\n");
  std::istringstream lines(bytes.substr(0, end));
  bool vertex = false;
  for (std::string line; std::getline(lines, line);) {
    std::istringstream words(line);
    std::string keyword;
    words >> keyword;
    if (keyword == "format") {
      std::string format;
      words >> format;
      if (format != "binary_little_endian") fail_reading(file, fmt::format("format '{}'; expected binary_little_endian", format));
    } else if (keyword == "comment") {
      std::string rest;
      std::getline(words, rest);
      if (auto t = time_of(rest)) header.time = t;
    } else if (keyword == "element") {
      std::string name;
      long long count = -1;
      words >> name >> count;
      if (name != "vertex" || vertex || count < 0 || count > 0xffffffffLL)
        fail_reading(file, fmt::format("element '{}'; expected one element 'vertex' (a usph frame)", name));
      header.count = static_cast<uint32_t>(count);
      vertex = true;
    } else if (keyword == "property") {
      read_property(file, words, header);
    }
  }
  if (!vertex) fail_reading(file, "no 'element vertex' in the header");
  return header;
}

// Column c of the row-major little-endian body, as floats.
std::vector<float> column_of(const char* body, const Header& header, std::size_t c) {
  const std::size_t stride = 4 * header.names.size();
  std::vector<float> values(header.count);
  for (uint32_t row = 0; row < header.count; ++row) {
    uint32_t bits;
    std::memcpy(&bits, body + row * stride + 4 * c, 4);
    if constexpr (std::endian::native == std::endian::big) bits = __builtin_bswap32(bits);
    if (header.is_int[c]) values[row] = static_cast<float>(std::bit_cast<int32_t>(bits));
    else values[row] = std::bit_cast<float>(bits);
  }
  return values;
}

}  // namespace

const std::vector<float>* PlyFrame::find(const std::string& name) const {
  const auto at = std::find(names.begin(), names.end(), name);
  return at == names.end() ? nullptr : &columns[std::size_t(at - names.begin())];
}

PlyFrame read_ply_frame(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) fail_reading(file, "cannot open the frame file");
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const Header header = read_header(file, bytes);
  const std::size_t body = std::size_t(header.count) * 4 * header.names.size();
  if (bytes.size() < header.bytes + body)
    fail_reading(file, fmt::format("truncated: {} vertices need {} bytes after the header, found {}", header.count, body,
                           bytes.size() - header.bytes));
  PlyFrame frame{file, header.time, header.count, header.names, {}, header.is_int};
  for (std::size_t c = 0; c < header.names.size(); ++c)
    frame.columns.push_back(column_of(bytes.data() + header.bytes, header, c));
  return frame;
}

std::vector<std::filesystem::path> list_frames(const std::filesystem::path& folder) {
  std::vector<std::filesystem::path> frames;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(folder, ec)) {
    const std::string name = entry.path().filename().string();
    if (name.starts_with("frame_") && name.ends_with(".ply") && entry.is_regular_file()) frames.push_back(entry.path());
  }
  // By number: frame_100000 comes after frame_99999 (shorter names first, then by name).
  std::sort(frames.begin(), frames.end(), [](const auto& a, const auto& b) {
    const std::string x = a.filename().string(), y = b.filename().string();
    return x.size() != y.size() ? x.size() < y.size() : x < y;
  });
  return frames;
}

std::vector<std::filesystem::path> require_frames(const std::filesystem::path& folder) {
  if (!std::filesystem::is_directory(folder))
    throw std::runtime_error(fmt::format("'{}' is not a folder of frames", folder.string()));
  auto frames = list_frames(folder);
  if (frames.empty())
    throw std::runtime_error(fmt::format("'{}' holds no frames (frame_NNNNN.ply files, as usph run writes)", folder.string()));
  return frames;
}

void require_writable_folder(const std::filesystem::path& folder) {
  std::error_code ec;
  std::filesystem::create_directories(folder, ec);
  if (ec || !std::filesystem::is_directory(folder))
    throw std::runtime_error(fmt::format("cannot create the output folder '{}': {}", folder.string(),
                                         ec ? ec.message() : "not a folder"));
  const std::filesystem::path probe = folder / ".usph_write_test";
  std::ofstream out(probe);
  if (!out) throw std::runtime_error(fmt::format("the output folder '{}' is not writable", folder.string()));
  out.close();
  std::filesystem::remove(probe, ec);
}

}  // namespace usph::engine
