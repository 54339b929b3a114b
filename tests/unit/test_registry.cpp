// Plugin loading: the real plugins load with their declarations; every faulty plugin is refused
// with a message that names the fault, and the registry goes on.
#include "support.hpp"

#include <usph/standard_names.h>

#include <doctest/doctest.h>
#include <fmt/format.h>

#include <cstddef>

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

TEST_CASE("a plugin file that is missing or not a library: the reason, not the error code") {
  engine::Registry registry;
  const auto folder = test::scratch_dir();
  CHECK_FALSE(registry.load_file(folder / "usph_missing.so"));
  const auto junk = test::write_temp("usph_junk.so", std::string(256, 'x'));  // text, longer than an ELF header
  CHECK_FALSE(registry.load_file(junk));
  REQUIRE(registry.failures().size() == 2);
  CHECK(registry.failures()[0].reason.find("cannot load library: no such file") != std::string::npos);
  CHECK(registry.failures()[1].reason.find("cannot load library: ") != std::string::npos);
  CHECK(registry.failures()[1].reason.find("ELF") != std::string::npos);  // dlerror: "invalid ELF header"
  CHECK(registry.failures()[1].reason.find("Bad file descriptor") == std::string::npos);
}

TEST_CASE("the in-tree plugins load with their declarations") {
  engine::Registry registry;
  registry.load_directories({test::plugin_dir});
  INFO((registry.failures().empty() ? "" : registry.failures()[0].reason));
  CHECK(registry.failures().empty());
  const engine::BehaviorType* fluid = registry.find("fluid");
  REQUIRE(fluid != nullptr);
  CHECK(fluid->version == "1.4.0");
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
  CHECK(refusal_of("bad_field_flags").find("field 'odd_field' has unknown flags 0x6") != std::string::npos);
  CHECK(refusal_of("bad_pass_kind").find("unknown pass kind 9") != std::string::npos);
  CHECK(refusal_of("bad_unknown_access").find("unknown access mode 0") != std::string::npos);
  CHECK(refusal_of("bad_shared_field_type").find("shared field 'wall_volume' must be declared with type float") !=
        std::string::npos);
  CHECK(refusal_of("bad_cluster_field_type")
            .find("behavior 'bad_cluster_field_type': pass 'apply': cluster field 'body' is a float field; a cluster pass "
                  "groups particles by an int field") != std::string::npos);
  CHECK(refusal_of("bad_time_step_field")
            .find("behavior 'bad_time_step_field': time-step field 'density' is not a standard field") != std::string::npos);
  CHECK(refusal_of("bad_struct_size")
            .find(fmt::format("plugin 'bad_struct_size': behavior 'bad_struct_size': pass struct_size {} is smaller than "
                              "the {} bytes of its first ABI version",
                              offsetof(usph_pass_decl, run), offsetof(usph_pass_decl, after))) != std::string::npos);
  CHECK(refusal_of("bad_neighbor_set_without_radius")
            .find("behavior 'bad_neighbor_set_without_radius': pass 'apply': a neighbor set property is for passes with "
                  "a radius property") != std::string::npos);
  CHECK(refusal_of("bad_neighbor_set_type")
            .find("behavior 'bad_neighbor_set_type': pass 'apply': neighbor set property 'reach' is not a string "
                  "property of the behavior") != std::string::npos);
  CHECK(refusal_of("bad_connect_field_type")
            .find("behavior 'bad_connect_field_type': pass 'apply': connect field 'holds' is a float field; connected "
                  "pieces are found from an int field") != std::string::npos);
  CHECK(refusal_of("bad_connect_undeclared")
            .find("behavior 'bad_connect_undeclared': pass 'apply': connect field 'holds' is not declared read by the pass") !=
        std::string::npos);
  CHECK(refusal_of("bad_connect_not_cluster")
            .find("behavior 'bad_connect_not_cluster': pass 'apply': a connect field is for cluster passes") !=
        std::string::npos);
}

TEST_CASE("a folder of faulty plugins beside good ones: the good ones still load") {
  engine::Registry registry;
  registry.load_directories({test::bad_plugin_dir, test::plugin_dir});
  CHECK(registry.failures().size() == 20);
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
  float ax[2] = {0, 0}, ay[2] = {0, 0}, az[2] = {0, 0}, bx[2] = {0, 0}, by[2] = {0, 0}, bz[2] = {0, 0};
  const usph_field_view views[2] = {
      {sizeof(usph_field_view), USPH_FIELD_VEC3, USPH_ACCUMULATE, "acceleration", {ax, ay, az}},
      {sizeof(usph_field_view), USPH_FIELD_VEC3, USPH_ACCUMULATE, "body_acceleration", {bx, by, bz}}};
  const float g[3] = {0, -9.81f, 0};
  usph_property_view property{sizeof(usph_property_view), USPH_PROP_VEC3, "acceleration", g, 0};
  const float weight = 1.0f;
  usph_pass_context ctx{};
  ctx.struct_size = sizeof ctx;
  ctx.dimension = 3;
  ctx.kernel = USPH_KERNEL_CUBIC_SPLINE;
  ctx.particle_count = 2;
  ctx.support_radius = 0.1f;
  ctx.fields = views;
  ctx.field_count = 2;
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

// ABI 1.0 plugins on this 1.1 host (tests/abi_1_0): the loader reads each struct only up to the
// struct_size the plugin declared and gives the 1.1 members their defaults ("as in 1.0").
namespace {

const std::filesystem::path abi_1_0_plugin_dir = USPH_TEST_ABI_1_0_PLUGIN_DIR;
const std::filesystem::path abi_1_0_handmade_dir = USPH_TEST_ABI_1_0_HANDMADE_DIR;

// doctest cannot print function pointers: compare them here.
template <class Function>
bool absent(Function function) {
  return function == nullptr;
}

void check_1_1_defaults(const engine::BehaviorType& type) {
  CAPTURE(type.id);
  CHECK(type.iterations.empty());
  for (const auto& field : type.fields) {
    CAPTURE(field.name);
    CHECK(field.components == (field.type == USPH_FIELD_VEC3 ? 3u : 1u));
    CHECK(field.capacity == 1);
  }
  for (const auto& pass : type.passes) {
    CAPTURE(pass.name);
    CHECK(pass.after.empty());
    CHECK(absent(pass.emit));
    CHECK(pass.reduction_count == 0);
    CHECK(pass.cluster_state_count == 0);
    CHECK(absent(pass.reduce));
    CHECK(absent(pass.update));
    CHECK((pass.flags & (USPH_PASS_ON_WEIGHT_RISE | USPH_PASS_ON_WEIGHT_FALL)) == 0);
  }
}

}  // namespace

TEST_CASE("test plugins built against the frozen 1.0 headers load as ABI 1.0 with the 1.1 members defaulted") {
  engine::Registry registry;
  registry.load_directories({abi_1_0_plugin_dir});
  INFO((registry.failures().empty() ? "" : registry.failures()[0].reason));
  REQUIRE(registry.failures().empty());
  for (const char* id : {"cohesion", "number_density"}) {
    const engine::BehaviorType* type = registry.find(id);
    REQUIRE(type != nullptr);
    CHECK(type->plugin->abi_major == 1);
    CHECK(type->plugin->abi_minor == 0);
    check_1_1_defaults(*type);
  }
  const engine::BehaviorType& number_density = *registry.find("number_density");
  REQUIRE(number_density.passes.size() == 1);
  CHECK((number_density.passes[0].flags & USPH_PASS_CELL_BATCHES) != 0);
  REQUIRE(number_density.fields.size() == 1);
  CHECK(number_density.fields[0].name == "number_density");
}

TEST_CASE("test plugins built against the frozen 1.1 headers load as ABI 1.1 with the 1.2 members defaulted") {
  engine::Registry registry;
  REQUIRE(registry.load_file(std::filesystem::path(USPH_TEST_ABI_1_1_PLUGIN_DIR) / "usph_reference_strain.so"));
  const engine::BehaviorType* type = registry.find("reference_strain");
  REQUIRE(type != nullptr);
  CHECK(type->plugin->abi_minor == 1);
  CHECK(type->min_set_particles == 0);
  CHECK(type->fields.at(0).type == USPH_FIELD_LIST);  // its 1.1 members are read
}

// usph_behavior_decl.min_set_particles (1.2) fills the 1.1 struct's tail padding on 64-bit:
// struct_size cannot tell whether a plugin wrote it, the declared minor does.
TEST_CASE("a 1.2 member in a 1.1 struct's tail padding is read from 1.2 plugins only") {
  engine::Registry registry;
  const std::filesystem::path dir = USPH_TEST_ABI_1_1_HANDMADE_DIR;
  REQUIRE(registry.load_file(dir / "usph_padding_1_1.so"));
  REQUIRE(registry.load_file(dir / "usph_padding_1_2.so"));
  CHECK(registry.find("padding_1_1")->min_set_particles == 0);
  CHECK(registry.find("padding_1_2")->min_set_particles == 7);
}

// usph_field_decl.flags (1.5) lies past the 1.4 struct: a 1.4 plugin's fields are never transient.
TEST_CASE("a field's 1.5 flags are read from 1.5 plugins only") {
  engine::Registry registry;
  const std::filesystem::path dir = USPH_TEST_ABI_1_4_HANDMADE_DIR;
  REQUIRE(registry.load_file(dir / "usph_flags_1_4.so"));
  REQUIRE(registry.load_file(dir / "usph_flags_1_5.so"));
  REQUIRE(registry.find("flags_1_4")->fields.size() == 1);
  CHECK_FALSE(registry.find("flags_1_4")->fields[0].transient);
  CHECK(registry.find("flags_1_5")->fields[0].transient);
}

TEST_CASE("declarations of the 1.0 struct sizes made by hand load, walked at their stride, and run") {
  engine::Registry registry;
  REQUIRE(registry.load_file(abi_1_0_handmade_dir / "usph_sized_1_0.so"));
  const engine::BehaviorType* type = registry.find("sized_1_0");
  REQUIRE(type != nullptr);
  CHECK(type->plugin->abi_minor == 0);
  REQUIRE(type->fields.size() == 2);
  CHECK(type->fields[1].name == "marked_twice");
  CHECK(type->fields[1].doc == "2 * marked, set by `double_mark`.");
  REQUIRE(type->passes.size() == 2);
  CHECK(type->passes[1].name == "double_mark");
  REQUIRE(type->passes[1].accesses.size() == 2);
  CHECK(type->passes[1].accesses[1].field == "marked_twice");
  check_1_1_defaults(*type);

  // One step of a scene with the behavior on one of two sets: both passes ran where it is on.
  const auto scene = test::write_temp("sized_1_0.json", R"({ "usph_scene": 1, "dimension": 2, "spacing": 0.1,
      "time": { "end": 0.01, "fixed_step": 0.001 },
      "particle_sets": [ { "name": "on", "box": { "min": [0, 0], "max": [0.3, 0.3] } },
                         { "name": "off", "box": { "min": [1, 0], "max": [1.3, 0.3] } } ],
      "behaviors": [ { "type": "sized_1_0", "particles": ["on"] } ] })");
  engine::SceneErrors errors(scene);
  engine::SceneDesc desc = engine::read_scene(scene, errors);
  if (errors.empty()) engine::resolve_behaviors(desc, registry, errors);
  INFO(errors.joined());
  REQUIRE(errors.empty());
  engine::Simulation sim(desc);
  sim.step();
  const auto& p = sim.particles();
  const int set = p.find(USPH_FIELD_SET), marked = p.find("marked"), twice = p.find("marked_twice");
  REQUIRE(marked >= 0);
  REQUIRE(twice >= 0);
  std::size_t on = 0;
  for (uint32_t i = 0; i < p.size(); ++i) {
    const float want = p.ints(set)[i] == 0 ? 1.0f : 0.0f;
    on += want == 1.0f;
    CHECK(p.floats(marked)[i] == want);
    CHECK(p.floats(twice)[i] == 2 * want);
  }
  CHECK(on > 0);
  CHECK(on < p.size());
}
