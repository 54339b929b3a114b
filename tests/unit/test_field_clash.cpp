// A field declared by two behaviors is one column: with another type or another unit it is
// refused, naming the field, both behaviors and both plugins (name and file) — at scene load,
// and (tests/cli/test_conform_cli.sh) by usph conform --with.
#include "support.hpp"

#include <doctest/doctest.h>

#include <functional>
#include <stdexcept>
#include <string>

using namespace usph;

namespace {

std::string refusal(const std::function<void()>& action) {
  try {
    action();
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST_CASE("a scene whose behaviors declare one field in two units is refused, naming both plugins") {
  const auto file = test::write_temp("unit_clash.json", R"({ "usph_scene": 1, "dimension": 2, "spacing": 0.02,
      "time": { "end": 0.01, "fixed_step": 0.001 },
      "particle_sets": [ { "name": "water", "box": { "min": [0, 0], "max": [0.1, 0.1] } } ],
      "behaviors": [ { "type": "fluid", "particles": ["water"] }, { "type": "grams_density", "particles": ["water"] } ] })");
  test::Loaded loaded = test::load_scene(file);
  const std::string message = refusal([&] { engine::Simulation sim(loaded.scene); });
  INFO(message);
  CHECK(message.find(file.string() + ":/behaviors: field 'density' is declared as float in 'kg/m^3' by behavior 'fluid'") == 0);
  CHECK(message.find("float in 'g/cm^3' by behavior 'grams_density'") != std::string::npos);
  CHECK(message.find(loaded.registry->find("fluid")->plugin->file.string()) != std::string::npos);
  CHECK(message.find(loaded.registry->find("grams_density")->plugin->file.string()) != std::string::npos);
}

TEST_CASE("two declarations of a field with another type are refused; the same type and unit are shared") {
  test::Loaded loaded;
  loaded.registry->load_directories({test::plugin_dir, test::test_plugin_dir});
  const engine::BehaviorType& fluid = *loaded.registry->find("fluid");
  engine::BehaviorType integer = *loaded.registry->find("grams_density");
  integer.fields[0].type = USPH_FIELD_INT;
  integer.fields[0].unit = "kg/m^3";
  const std::string message = refusal([&] { engine::check_field_declarations({&fluid, &integer}); });
  CHECK(message.find("field 'density' is declared as float in 'kg/m^3' by behavior 'fluid'") == 0);
  CHECK(message.find("and as int in 'kg/m^3' by behavior 'grams_density'") != std::string::npos);
  engine::BehaviorType same = integer;
  same.fields[0].type = USPH_FIELD_FLOAT;
  CHECK(refusal([&] { engine::check_field_declarations({&fluid, &same}); }).empty());
}
