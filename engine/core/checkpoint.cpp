#include "checkpoint.hpp"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <bit>
#include <charconv>
#include <cstring>
#include <fstream>
#include <sstream>

namespace usph::engine {
namespace {

// The last byte is the format version. 2: state fields (floats, ints, lists: counts, then each
// particle's entries back to back), each field's components and capacity, and the cluster
// passes' state, in the header.
constexpr char kMagic[8] = {'U', 'S', 'P', 'H', 'C', 'K', 'P', '2'};
constexpr std::size_t kVersionByte = sizeof kMagic - 1;

std::vector<std::string> behavior_versions(const SceneDesc& scene) {
  std::vector<std::string> out;
  for (const auto& b : scene.behaviors) out.push_back(fmt::format("{}:{}@{}", b.name, b.type_id, b.type->version));
  return out;
}

// One field's particle data, as stored: each array of it whole, except a list's entries, of
// which only the count of each particle are kept. Transient fields (a step's scratch) store nothing.
void append_field(std::string& out, const ParticleStore& p, int f) {
  const FieldInfo& info = p.info(f);
  const std::size_t n = p.size();
  if (info.transient) return;
  if (info.type == USPH_FIELD_LIST) {
    const int32_t* count = p.list_counts(f);
    out.append(reinterpret_cast<const char*>(count), n * 4);
    const std::size_t row = p.words_per_particle(f);
    for (std::size_t i = 0; i < n; ++i)
      out.append(reinterpret_cast<const char*>(p.list_words(f) + i * row), std::size_t(count[i]) * info.components * 4);
    return;
  }
  for (int c = 0; c < ParticleStore::arrays(info.type); ++c)
    out.append(static_cast<const char*>(p.data(f, c)), n * p.words_per_particle(f) * 4);
}

// Restores one field from `data` at `offset` (advanced past it); false when the bytes do not fit.
bool read_field(const std::string& data, std::size_t end, std::size_t& offset, ParticleStore& p, int f) {
  const FieldInfo& info = p.info(f);
  const std::size_t n = p.size();
  if (info.transient) return true;
  const auto take = [&](void* target, std::size_t bytes) {
    if (offset + bytes > end) return false;
    if (bytes > 0) std::memcpy(target, data.data() + offset, bytes);  // no particles: target may be null
    offset += bytes;
    return true;
  };
  if (info.type != USPH_FIELD_LIST) {
    for (int c = 0; c < ParticleStore::arrays(info.type); ++c)
      if (!take(p.data(f, c), n * p.words_per_particle(f) * 4)) return false;
    return true;
  }
  int32_t* count = p.list_counts(f);
  if (!take(count, n * 4)) return false;
  const std::size_t row = p.words_per_particle(f);
  for (std::size_t i = 0; i < n; ++i)
    if (count[i] < 0 || uint32_t(count[i]) > info.capacity ||
        !take(p.list_words(f) + i * row, std::size_t(count[i]) * info.components * 4))
      return false;
  return true;
}

template <class T>
void append(std::string& out, const T& value) {
  out.append(reinterpret_cast<const char*>(&value), sizeof(T));
}

[[noreturn]] void refuse(const std::filesystem::path& file, const std::string& why) {
  throw CheckpointError(fmt::format("checkpoint '{}' refused: {}", file.string(), why));
}

// ---- section "cluster_state": the state cluster passes keep (ABI 1.1), bit for bit as hex ----

nlohmann::json cluster_state_section(const Simulation& simulation) {
  nlohmann::json section = nlohmann::json::array();
  for (const ClusterState& state : simulation.cluster_states()) {
    std::string hex;
    hex.reserve(state.values.size() * 16);
    for (const double v : state.values) hex += fmt::format("{:016x}", std::bit_cast<uint64_t>(v));
    section.push_back({{"pass", state.pass}, {"doubles", state.doubles}, {"values", hex}});
  }
  return section;
}

void restore_cluster_state(const nlohmann::json& header, const std::filesystem::path& file, Simulation& simulation) {
  std::vector<ClusterState> states;
  for (const nlohmann::json& entry : header.value("cluster_state", nlohmann::json::array())) {
    ClusterState& state = states.emplace_back();
    state.pass = entry.at("pass").get<std::string>();
    state.doubles = entry.at("doubles").get<uint32_t>();
    const std::string hex = entry.at("values").get<std::string>();
    if (state.doubles == 0 || hex.size() % (16 * std::size_t(state.doubles)) != 0)
      refuse(file, fmt::format("cluster state of pass '{}' is not whole clusters of {} doubles", state.pass, state.doubles));
    for (std::size_t k = 0; k < hex.size(); k += 16) {
      uint64_t bits = 0;
      const auto [end, error] = std::from_chars(hex.data() + k, hex.data() + k + 16, bits, 16);
      if (error != std::errc() || end != hex.data() + k + 16) refuse(file, fmt::format("cluster state of pass '{}' is not hex", state.pass));
      state.values.push_back(std::bit_cast<double>(bits));
    }
  }
  simulation.restore_cluster_states(std::move(states));
}

}  // namespace

std::filesystem::path checkpoint_path(const std::filesystem::path& folder, uint64_t frames) {
  return folder / fmt::format("checkpoint_{:05d}.usph", frames);
}

std::vector<std::filesystem::path> list_checkpoints(const std::filesystem::path& folder) {
  std::vector<std::filesystem::path> files;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(folder, ec)) {
    const std::string name = entry.path().filename().string();
    if (name.rfind("checkpoint_", 0) == 0 && entry.path().extension() == ".usph") files.push_back(entry.path());
  }
  std::sort(files.rbegin(), files.rend());
  return files;
}

void write_checkpoint(const std::filesystem::path& file, const Simulation& simulation, uint64_t frames) {
  const ParticleStore& p = simulation.particles();
  const auto state = simulation.time_state();
  nlohmann::json fields = nlohmann::json::array();
  for (int f = 0; f < p.field_count(); ++f)
    fields.push_back({{"name", p.info(f).name}, {"type", int(p.info(f).type)}, {"components", p.info(f).components},
                      {"capacity", p.info(f).capacity}});
  const nlohmann::json header = {
      {"scene", simulation.scene().file.string()},
      {"scene_hash", fmt::format("{:016x}", simulation.scene().source_hash)},
      {"behaviors", behavior_versions(simulation.scene())},
      {"frames", frames},
      {"time", state.time},
      {"last_dt", state.last_dt},
      {"steps", state.steps},
      {"max_speed", state.max_speed},
      {"max_acceleration", state.max_acceleration},
      {"settle", {{"steps", state.settle.steps}, {"time", state.settle.time}, {"max_speed", state.settle.max_speed},
                  {"resets", state.settle.resets}, {"converged", state.settle.converged}}},
      {"particles", p.size()},
      {"next_id", state.next_id},
      {"fields", fields},
      {"cluster_state", cluster_state_section(simulation)}};
  const std::string header_text = header.dump();
  std::string out(kMagic, sizeof kMagic);
  append(out, static_cast<uint32_t>(header_text.size()));
  out += header_text;
  for (int f = 0; f < p.field_count(); ++f) append_field(out, p, f);
  append(out, fnv1a(out.data(), out.size()));

  const auto temporary = std::filesystem::path(file.string() + ".tmp");
  std::ofstream stream(temporary, std::ios::binary);
  stream.write(out.data(), static_cast<std::streamsize>(out.size()));
  stream.close();
  std::error_code ec;
  if (!stream || (std::filesystem::rename(temporary, file, ec), ec))
    throw std::runtime_error(fmt::format("cannot write checkpoint '{}'", file.string()));
}

uint64_t read_checkpoint(const std::filesystem::path& file, Simulation& simulation) {
  std::ifstream in(file, std::ios::binary);
  if (!in) refuse(file, "cannot open it");
  std::stringstream buffer;
  buffer << in.rdbuf();
  const std::string data = buffer.str();
  const std::size_t minimum = sizeof kMagic + sizeof(uint32_t) + sizeof(uint64_t);
  if (data.size() < minimum || std::memcmp(data.data(), kMagic, kVersionByte) != 0) refuse(file, "not a usph checkpoint");
  if (data[kVersionByte] != kMagic[kVersionByte])
    refuse(file, fmt::format("it has checkpoint format version {}; this engine reads version {} only (resume with the usph "
                             "that wrote it, or rerun)", data[kVersionByte], kMagic[kVersionByte]));
  uint64_t stored_sum = 0;
  std::memcpy(&stored_sum, data.data() + data.size() - sizeof stored_sum, sizeof stored_sum);
  if (fnv1a(data.data(), data.size() - sizeof stored_sum) != stored_sum) refuse(file, "checksum mismatch (damaged or truncated)");
  uint32_t header_size = 0;
  std::memcpy(&header_size, data.data() + sizeof kMagic, sizeof header_size);
  const std::size_t body = sizeof kMagic + sizeof header_size + header_size;
  if (body > data.size() - sizeof stored_sum) refuse(file, "header runs past the end");
  nlohmann::json header;
  try {
    header = nlohmann::json::parse(data.substr(sizeof kMagic + sizeof header_size, header_size));
  } catch (const std::exception& e) {
    refuse(file, std::string("unreadable header: ") + e.what());
  }

  const SceneDesc& scene = simulation.scene();
  if (header.value("scene_hash", "") != fmt::format("{:016x}", scene.source_hash))
    refuse(file, fmt::format("it was written for another scene (or another version of '{}')", scene.file.string()));
  if (header.value("behaviors", std::vector<std::string>{}) != behavior_versions(scene))
    refuse(file, fmt::format("behavior versions differ: checkpoint has [{}], loaded plugins give [{}]",
                             fmt::join(header.value("behaviors", std::vector<std::string>{}), ", "),
                             fmt::join(behavior_versions(scene), ", ")));
  ParticleStore& p = simulation.particles();
  const auto& fields = header.at("fields");
  if (fields.size() != std::size_t(p.field_count())) refuse(file, "its particle fields differ from the scene's");
  for (int f = 0; f < p.field_count(); ++f)
    if (fields[f].at("name") != p.info(f).name || fields[f].at("type") != int(p.info(f).type) ||
        fields[f].at("components") != p.info(f).components || fields[f].at("capacity") != p.info(f).capacity)
      refuse(file, fmt::format("field {} is '{}' ({}, {} x {}) there and '{}' ({}, {} x {}) here", f,
                               fields[f].at("name").get<std::string>(), fields[f].at("type").get<int>(),
                               fields[f].at("capacity").get<uint32_t>(), fields[f].at("components").get<uint32_t>(),
                               p.info(f).name, int(p.info(f).type), p.info(f).capacity, p.info(f).components));
  const uint32_t count = header.at("particles").get<uint32_t>();

  p.resize(count);
  std::size_t offset = body;
  const std::size_t end = data.size() - sizeof stored_sum;
  for (int f = 0; f < p.field_count(); ++f)
    if (!read_field(data, end, offset, p, f)) refuse(file, "size does not match its header");
  if (offset != end) refuse(file, "size does not match its header");
  Simulation::TimeState state;
  state.time = header.at("time").get<double>();
  state.last_dt = header.at("last_dt").get<double>();
  state.steps = header.at("steps").get<uint64_t>();
  state.max_speed = header.at("max_speed").get<float>();
  state.max_acceleration = header.at("max_acceleration").get<float>();
  const nlohmann::json settle = header.value("settle", nlohmann::json::object());
  state.settle.steps = settle.value("steps", uint64_t{0});
  state.settle.time = settle.value("time", 0.0);
  state.settle.max_speed = settle.value("max_speed", 0.0);
  state.settle.resets = settle.value("resets", uint64_t{0});
  state.settle.converged = settle.value("converged", false);
  state.next_id = header.at("next_id").get<uint64_t>();
  restore_cluster_state(header, file, simulation);
  simulation.restore(state);
  return header.at("frames").get<uint64_t>();
}

}  // namespace usph::engine
