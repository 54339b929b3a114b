// Plugin loading: the real plugins load with their declarations; every faulty plugin is refused
// with a message that names the fault, and the registry goes on.
#include "support.hpp"

#include <doctest/doctest.h>

using namespace usph;

namespace {

std::string refusal_of(const char* name) {
  engine::Registry registry;
  const auto file = test::bad_plugin_dir / (std::string("usph_") + name + ".so");
  REQUIRE(std::filesystem::exists(file));
  CHECK_FALSE(registry.load_file(file));
  REQUIRE(registry.failures().size() == 1);
  CHECK(registry.behaviors().empty());
  return registry.failures()[0].reason;
}

}  // namespace

TEST_CASE("the in-tree plugins load with their declarations") {
  engine::Registry registry;
  registry.load_directories({test::plugin_dir});
  INFO((registry.failures().empty() ? "" : registry.failures()[0].reason));
  CHECK(registry.failures().empty());
  const engine::BehaviorType* fluid = registry.find("fluid");
  REQUIRE(fluid != nullptr);
  CHECK(fluid->version == "1.3.0");
  CHECK(fluid->find_property("rest_density") >= 0);
  CHECK(fluid->properties[fluid->find_property("rest_density")].unit == "kg/m^3");
  REQUIRE(fluid->passes.size() == 3);
  CHECK(fluid->passes[1].name == "density");
  CHECK(fluid->passes[1].kind == USPH_PASS_NEIGHBOR);
  CHECK(fluid->passes[1].stage == USPH_STAGE_STATE);
  REQUIRE(registry.find("gravity") != nullptr);
  REQUIRE(registry.find("boundary") != nullptr);
  CHECK(registry.find("gravity")->plugin->file.filename() == "usph_gravity.so");
}

TEST_CASE("faulty plugins are refused with a message naming the fault") {
  CHECK(refusal_of("bad_abi_major").find("ABI major version 2 (plugin) differs from 1 (engine)") != std::string::npos);
  CHECK(refusal_of("bad_abi_minor").find("newer than this engine") != std::string::npos);
  CHECK(refusal_of("bad_no_entry").find("no exported 'usph_plugin_entry' entry point") != std::string::npos);
  CHECK(refusal_of("bad_null_entry").find("returned no plugin") != std::string::npos);
  CHECK(refusal_of("bad_default_range").find("property 'stiffness': default 5 is outside its range [0, 1]") != std::string::npos);
  CHECK(refusal_of("bad_duplicate_property").find("duplicate property name 'viscosity'") != std::string::npos);
  CHECK(refusal_of("bad_duplicate_behavior").find("duplicate behavior id 'twin'") != std::string::npos);
  CHECK(refusal_of("bad_field_type").find("unknown type 42") != std::string::npos);
  CHECK(refusal_of("bad_pass_kind").find("unknown pass kind 9") != std::string::npos);
  CHECK(refusal_of("bad_unknown_access").find("unknown access mode 0") != std::string::npos);
  CHECK(refusal_of("bad_shared_field_type").find("shared field 'wall_volume' must be declared with type float") !=
        std::string::npos);
}

TEST_CASE("a folder of faulty plugins beside good ones: the good ones still load") {
  engine::Registry registry;
  registry.load_directories({test::bad_plugin_dir, test::plugin_dir});
  CHECK(registry.failures().size() == 11);
  CHECK(registry.find("fluid") != nullptr);
  for (const auto& failure : registry.failures()) CHECK(failure.file.string().find("bad_") != std::string::npos);
}

TEST_CASE("a behavior id provided twice: the first folder wins, the second is refused") {
  engine::Registry registry;
  registry.load_directories({test::plugin_dir, test::plugin_dir});
  CHECK(registry.find("fluid")->plugin->file.parent_path() == test::plugin_dir);
  std::size_t in_tree = 0;
  for (const auto& entry : std::filesystem::directory_iterator(test::plugin_dir))
    in_tree += entry.path().extension() == ".so" ? 1 : 0;
  REQUIRE(in_tree >= 5);
  REQUIRE(registry.failures().size() == in_tree);  // every plugin of the second folder
  CHECK(registry.failures()[0].reason.find("already provided by") != std::string::npos);
}

TEST_CASE("a file that is not a library is refused, not fatal") {
  engine::Registry registry;
  const auto file = test::write_temp("not_a_plugin.so", "this is not an ELF file");
  CHECK_FALSE(registry.load_file(file));
  REQUIRE(registry.failures().size() == 1);
  CHECK(registry.failures()[0].reason.find("cannot load library") != std::string::npos);
}

TEST_CASE("the library stays loaded while a behavior made from it lives") {
  std::shared_ptr<const engine::BehaviorType> gravity;
  {
    engine::Registry registry;
    registry.load_directories({test::plugin_dir});
    for (const auto& b : registry.behaviors())
      if (b->id == "gravity") gravity = b;
  }
  REQUIRE(gravity);
  // The registry is gone; calling the pass must still work (its code is still mapped).
  float ax[2] = {0, 0}, ay[2] = {0, 0}, az[2] = {0, 0};
  usph_field_view view{sizeof(usph_field_view), USPH_FIELD_VEC3, USPH_ACCUMULATE, "acceleration", {ax, ay, az}};
  const float g[3] = {0, -9.81f, 0};
  usph_property_view property{sizeof(usph_property_view), USPH_PROP_VEC3, "acceleration", g, 0};
  const float weight = 1.0f;
  usph_pass_context ctx{};
  ctx.struct_size = sizeof ctx;
  ctx.dimension = 3;
  ctx.kernel = USPH_KERNEL_CUBIC_SPLINE;
  ctx.particle_count = 2;
  ctx.support_radius = 0.1f;
  ctx.fields = &view;
  ctx.field_count = 1;
  ctx.properties = &property;
  ctx.property_count = 1;
  ctx.weight = &weight;
  usph_batch batch{};
  batch.struct_size = sizeof batch;
  batch.begin = 0;
  batch.end = 2;
  char text[128] = {0};
  usph_message message{sizeof message, sizeof text, text};
  REQUIRE(gravity->passes.at(0).run(&ctx, &batch, &message) == USPH_OK);
  CHECK(ay[0] == doctest::Approx(-9.81));
  CHECK(ay[1] == doctest::Approx(-9.81));
}
