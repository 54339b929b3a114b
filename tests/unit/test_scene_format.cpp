// docs/scene-format.md documents every key the scene reader knows. The reader reads the page's
// example scenes (each must be valid, as `usph validate` sees it) and notes, for every object it
// reads, the keys it knows there (SceneErrors::known_keys); each must be in the table of that
// object's section, and the example must reach every object the page documents, so a key added
// to any of them is seen.
#include "support.hpp"

#include <doctest/doctest.h>

#include <fstream>
#include <map>
#include <regex>
#include <set>
#include <sstream>

using namespace usph;

namespace {

const std::filesystem::path source_dir = USPH_TEST_SOURCE_DIR;

std::string read_text(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  REQUIRE_MESSAGE(in, "cannot read " << file);
  std::stringstream buffer;
  buffer << in.rdbuf();
  return buffer.str();
}

// Section headings name an object by its pointer ("## Time: `/time`"); the rows of the table
// under one name its keys ("| `end` | ...").
std::map<std::string, std::set<std::string>> documented_keys(const std::string& page) {
  static const std::regex heading(R"(^#+ .*`(/[^`]*)`\s*$)"), row(R"(^\| `([a-z_]+)` \|)");
  std::map<std::string, std::set<std::string>> keys;
  std::istringstream in(page);
  std::string line, object;
  std::smatch match;
  while (std::getline(in, line)) {
    if (std::regex_search(line, match, heading)) object = match[1];
    else if (!object.empty() && std::regex_search(line, match, row)) keys[object].insert(match[1]);
  }
  return keys;
}

// The page's example scenes: the one with every object, and those of objects it cannot hold
// (a 3D-only key in its 2D scene), each a ```json block after a marker.
std::vector<std::string> example_scenes(const std::string& page) {
  std::vector<std::string> scenes;
  for (std::size_t marker = page.find("<!-- scene-format example -->"); marker != std::string::npos;
       marker = page.find("<!-- scene-format example -->", marker + 1)) {
    const std::size_t begin = page.find("```json\n", marker);
    REQUIRE(begin != std::string::npos);
    const std::size_t end = page.find("\n```", begin + 8);
    REQUIRE(end != std::string::npos);
    scenes.push_back(page.substr(begin + 8, end - begin - 8));
  }
  REQUIRE(!scenes.empty());
  return scenes;
}

}  // namespace

TEST_CASE("docs/scene-format.md documents every key the scene reader knows, and its example is valid") {
  const std::string page = read_text(source_dir / "docs" / "scene-format.md");
  const auto documented = documented_keys(page);
  REQUIRE(documented.size() >= 10);
  std::set<std::string> read;
  for (const std::string& example : example_scenes(page)) {
    const auto file = test::write_temp("scene_format_example.json", example);
    engine::SceneErrors errors(file);
    engine::SceneDesc scene = engine::read_scene(file, errors);
    engine::Registry registry;
    registry.load_directories({test::plugin_dir});
    if (errors.empty()) engine::resolve_behaviors(scene, registry, errors);
    INFO(errors.joined());
    REQUIRE(errors.empty());
    // Valid as `usph validate` sees it: the particles and the pass graph can be built.
    std::unique_ptr<engine::Simulation> simulation;
    REQUIRE_NOTHROW(simulation = std::make_unique<engine::Simulation>(scene));
    CHECK_FALSE(simulation->unstable_fixed_step());

    for (const auto& [object, keys] : errors.known_keys()) {
      // A keyed property's object is named by its property: one section documents them all.
      const std::string section = std::regex_replace(object, std::regex("/properties/[^/]+$"), "/properties/NAME");
      read.insert(section);
      CAPTURE(section);
      const auto it = documented.find(section);
      REQUIRE_MESSAGE(it != documented.end(), "docs/scene-format.md has no section for the object " << section);
      for (const std::string& key : keys)
        CHECK_MESSAGE(it->second.count(key) == 1, "docs/scene-format.md does not document key '" << key << "' of " << section);
      // Documented keys the reader does not know (a key removed from the reader, or misspelled here).
      for (const std::string& key : it->second)
        CHECK_MESSAGE(keys.count(key) == 1, "docs/scene-format.md documents key '" << key << "' of " << section
                                                                                     << ", which the reader does not know");
    }
  }
  for (const auto& [section, keys] : documented)
    CHECK_MESSAGE(read.count(section) == 1, "the example of docs/scene-format.md does not reach " << section);
}
