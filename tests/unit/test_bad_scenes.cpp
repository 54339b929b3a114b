// Every scene in tests/bad_scenes/ must be refused with exactly the messages in the .expected
// file beside it (paths shown relative to that folder). All errors of a scene are reported.
#include "support.hpp"

#include <doctest/doctest.h>

#include <fstream>
#include <sstream>

using namespace usph;

namespace {

const std::filesystem::path bad_scene_dir = USPH_TEST_BAD_SCENE_DIR;

std::string read_text(const std::filesystem::path& file) {
  std::ifstream in(file);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

void replace_all(std::string& text, const std::string& from, const std::string& to) {
  for (std::size_t p = text.find(from); p != std::string::npos; p = text.find(from, p + to.size()))
    text.replace(p, from.size(), to);
}

// What usph validate reports for the scene, one message per line.
std::string messages_for(const std::filesystem::path& file) {
  engine::SceneErrors errors(file);
  engine::SceneDesc scene = engine::read_scene(file, errors);
  engine::Registry registry;
  registry.load_directories({test::plugin_dir});
  engine::resolve_behaviors(scene, registry, errors);  // all errors in one pass
  std::string text = errors.joined();
  if (errors.empty()) {
    try {
      engine::Simulation simulation(scene);
    } catch (const std::exception& e) {
      text = e.what();
    }
  }
  replace_all(text, (bad_scene_dir / "").string(), "");
  return text + "\n";
}

}  // namespace

TEST_CASE("bad scenes are refused with the expected messages") {
  int checked = 0;
  for (const auto& entry : std::filesystem::directory_iterator(bad_scene_dir)) {
    if (entry.path().extension() != ".json") continue;
    auto expected_file = entry.path();
    expected_file.replace_extension(".expected");
    CAPTURE(entry.path().filename().string());
    REQUIRE(std::filesystem::exists(expected_file));
    CHECK(messages_for(entry.path()) == read_text(expected_file));
    ++checked;
  }
  CHECK(checked >= 9);
}
