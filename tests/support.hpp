// Helpers shared by the tests: where the built plugins and the scenes are, and loading a scene
// the way the CLI does.
#pragma once

#include "registry.hpp"
#include "scene.hpp"
#include "simulation.hpp"

#include <doctest/doctest.h>

#include <filesystem>
#include <memory>
#include <string>

#include <unistd.h>

namespace usph::test {

inline const std::filesystem::path plugin_dir = USPH_TEST_PLUGIN_DIR;          // in-tree plugins
inline const std::filesystem::path test_plugin_dir = USPH_TEST_EXTRA_PLUGIN_DIR;  // probe, thrower
inline const std::filesystem::path bad_plugin_dir = USPH_TEST_BAD_PLUGIN_DIR;  // made to be refused
inline const std::filesystem::path scene_dir = USPH_TEST_SCENE_DIR;

struct Loaded {
  std::unique_ptr<engine::Registry> registry = std::make_unique<engine::Registry>();
  engine::SceneDesc scene;
};

// Reads and resolves a scene against the in-tree and test plugins; fails the test on errors.
inline Loaded load_scene(const std::filesystem::path& file) {
  Loaded loaded;
  engine::SceneErrors errors(file);
  loaded.scene = engine::read_scene(file, errors);
  loaded.registry->load_directories({plugin_dir, test_plugin_dir});
  if (errors.empty()) engine::resolve_behaviors(loaded.scene, *loaded.registry, errors);
  INFO(errors.joined());
  REQUIRE(errors.empty());
  return loaded;
}

// The message the first step of the scene in `file` stops with; fails the test if it does not.
inline std::string first_step_error(const std::filesystem::path& file, bool debug = false) {
  auto loaded = load_scene(file);
  engine::Simulation sim(loaded.scene);
  sim.set_debug(debug);
  try {
    sim.step();
  } catch (const engine::SimulationError& e) {
    return e.what();
  }
  FAIL("the first step should have failed");
  return {};
}

// This test process's own folder for the files it writes: ctest runs test cases of one
// executable as parallel processes, which must never read each other's half-written files.
inline std::filesystem::path scratch_dir() {
  const auto folder = std::filesystem::temp_directory_path() / "usph_tests" / std::to_string(::getpid());
  std::filesystem::create_directories(folder);
  return folder;
}

// Writes `text` to a fresh file in this process's scratch folder and returns its path.
inline std::filesystem::path write_temp(const std::string& name, const std::string& text) {
  const auto file = scratch_dir() / name;
  FILE* f = std::fopen(file.string().c_str(), "wb");
  REQUIRE(f != nullptr);
  std::fwrite(text.data(), 1, text.size(), f);
  std::fclose(f);
  return file;
}

}  // namespace usph::test
