// The check before the run that every emitter has a wall to emit into (engine/core/places.cpp;
// ABI 1.3 `confines` of box_walls, `source` of emitter): inside a wall, aimed at one, or refused
// naming the emitter and the walls.
#include "support.hpp"

#include <doctest/doctest.h>

#include <fmt/format.h>

#include <stdexcept>
#include <string>

using namespace usph;

namespace {

// A 2D scene: the tank (a fixed container 0..1 x 0..0.6, open at the top, or box_walls over the
// same box) and a nozzle at `centre` aimed along `direction`.
std::string scene_with(const char* centre, const char* direction, bool box_walls) {
  const std::string tank = box_walls
      ? R"({ "type": "box_walls", "particles": ["water"], "properties": { "min": [0, 0], "max": [1, 0.6] } })"
      : R"({ "name": "walls", "type": "boundary", "particles": ["tank"] })";
  const std::string tank_set = box_walls
      ? ""
      : R"(, { "name": "tank", "container": { "min": [0, 0], "max": [1, 0.6], "layers": 2 }, "fixed": true })";
  return fmt::format(R"({{
    "dimension": 2, "spacing": 0.02, "time": {{ "end": 0.01 }},
    "particle_sets": [ {{ "name": "water", "empty": true }}{} ],
    "behaviors": [ {{ "name": "nozzle", "type": "emitter", "particles": ["water"],
                     "properties": {{ "centre": {}, "direction": {}, "speed": 1, "width": 0.06 }} }}, {} ] }})",
                     tank_set, centre, direction, tank);
}

// "" when the simulation is built, else its error.
std::string refusal(const std::string& name, const std::string& text) {
  auto loaded = test::load_scene(test::write_temp(name, text));
  try {
    engine::Simulation sim(loaded.scene);
    return "";
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
}

}  // namespace

TEST_CASE("an emitter inside a wall or aimed at one is accepted, one outside every wall and aimed at none refused") {
  for (const bool box_walls : {false, true}) {
    CAPTURE(box_walls);
    // Inside the tank, aimed at its far wall.
    CHECK(refusal("inside.json", scene_with("[0.05, 0.45]", "[1, 0]", box_walls)) == "");
    // Above its open top, pouring down into it.
    CHECK(refusal("above.json", scene_with("[0.5, 1.5]", "[0, -1]", box_walls)) == "");
    // Beside it, aimed at it.
    CHECK(refusal("beside.json", scene_with("[-0.5, 0.3]", "[1, 0]", box_walls)) == "");
    // Outside, within one support radius of its side: the grown box holds it.
    CHECK(refusal("near.json", scene_with("[1.02, 0.3]", "[0, 1]", box_walls)) == "");
    // Beside it, aimed away; above it, aimed up: refused, naming the emitter and the walls.
    for (const auto& [centre, direction] : {std::pair{"[1.5, 0.3]", "[1, 0]"}, std::pair{"[0.5, 1.5]", "[0, 1]"}}) {
      const std::string message = refusal("away.json", scene_with(centre, direction, box_walls));
      CAPTURE(message);
      CHECK(message.find("away.json:/behaviors/0: behavior 'nozzle' (emitter) creates particles at") != std::string::npos);
      CHECK(message.find("outside every wall and aimed at none") != std::string::npos);
      CHECK(message.find(box_walls ? "box_walls 'box_walls' from (0, 0) to (1, 0.6)" : "fixed set 'tank' from (") !=
            std::string::npos);
    }
  }
}

TEST_CASE("without walls, or with a surface emitter, nothing is checked") {
  // No wall: an open scene (a jet into the air) is the author's to make.
  const std::string open = R"({
    "dimension": 2, "spacing": 0.02, "time": { "end": 0.01 },
    "particle_sets": [ { "name": "water", "empty": true } ],
    "behaviors": [ { "type": "emitter", "particles": ["water"], "properties": { "centre": [5, 5], "direction": [1, 0] } } ] })";
  CHECK(refusal("open.json", open) == "");
  // A surface emitter has no single place: far from the walls, it is not refused.
  const std::string surface = R"({
    "dimension": 2, "spacing": 0.02, "time": { "end": 0.01 },
    "particle_sets": [ { "name": "line", "volume": 0, "sheet": { "origin": [3, 3], "u": [0.2, 0] } },
                       { "name": "drops", "empty": true },
                       { "name": "tank", "container": { "min": [0, 0], "max": [1, 0.6], "layers": 2 }, "fixed": true } ],
    "behaviors": [ { "type": "emitter", "particles": ["drops"],
                     "properties": { "shape": "surface", "surface_set": "line", "rate": 10 } },
                   { "type": "boundary", "particles": ["tank"] } ] })";
  CHECK(refusal("surface.json", surface) == "");
}
