// The ABI 1.1 context reaches passes: the step, the scene's seed (through pass.random), the index
// of every id after the re-sorts, and the particle sets' names (tests/plugins/context_probe).
#include "support.hpp"

#include <usph/sdk.hpp>
#include <usph/standard_names.h>

#include <fmt/format.h>
#include <tbb/global_control.h>

#include <cmath>
#include <string>
#include <vector>

using namespace usph;

namespace {

std::string scene_text(uint64_t seed) {
  return fmt::format(R"({{ "usph_scene": 1, "dimension": 2, "spacing": 0.01, "seed": {},
  "time": {{ "end": 1, "fixed_step": 0.001 }},
  "particle_sets": [ {{ "name": "falling", "box": {{ "min": [0, 0], "max": [0.1, 0.1] }}, "velocity": [0.5, -0.3] }} ],
  "behaviors": [ {{ "type": "context_probe", "particles": ["falling"] }} ] }})",
                     seed);
}

// Random numbers by id after `steps` steps.
std::vector<float> run(uint64_t seed, int steps, int threads) {
  tbb::global_control limit(tbb::global_control::max_allowed_parallelism, static_cast<std::size_t>(threads));
  auto loaded = test::load_scene(test::write_temp(fmt::format("context_{}.json", seed), scene_text(seed)));
  engine::Simulation sim(loaded.scene);
  for (int s = 0; s < steps; ++s) sim.step();
  const auto& p = sim.particles();
  const int32_t* id = p.ints(p.find(USPH_FIELD_ID));
  const int32_t* ints = p.ints(p.find("context_ints"));
  const float* random = p.floats(p.find("context_random"));
  std::vector<float> by_id(p.size());
  for (uint32_t i = 0; i < p.size(); ++i) {
    // The last step's STATE pass ran before its integration, on the order of that step's sort.
    REQUIRE(ints[3 * i] == steps - 1);
    REQUIRE(uint32_t(ints[3 * i + 1]) == sim.index_of_id()[id[i]]);
    REQUIRE(ints[3 * i + 2] == int32_t(std::string("falling").size()));
    REQUIRE(random[i] == usph::uniform_random(seed, uint32_t(id[i]), uint64_t(steps - 1)));
    by_id[id[i]] = random[i];
  }
  return by_id;
}

}  // namespace

TEST_CASE("context: step, index_of, set names and seeded random numbers reach the passes") {
  const std::vector<float> a = run(7, 20, 2);
  CHECK(a == run(7, 20, 1));  // a function of (seed, id, step): any thread count
  CHECK(a != run(8, 20, 2));  // another seed, other numbers
  double mean = 0;
  for (const float x : a) {
    REQUIRE(x >= 0.0f);
    REQUIRE(x < 1.0f);
    mean += x / double(a.size());
  }
  // 100 uniform numbers: the mean is 0.5 within 3 standard deviations, 3 * 0.289 / sqrt(100).
  CHECK(std::abs(mean - 0.5) < 0.087);
}

TEST_CASE("uniform_random: different ids, steps and streams give different numbers") {
  CHECK(usph::uniform_random(0, 1, 0) != usph::uniform_random(0, 2, 0));
  CHECK(usph::uniform_random(0, 1, 0) != usph::uniform_random(0, 1, 1));
  CHECK(usph::uniform_random(0, 1, 0, 0) != usph::uniform_random(0, 1, 0, 1));
  CHECK(usph::uniform_random(3, 1, 5) == usph::uniform_random(3, 1, 5));
}

TEST_CASE("a particle set cannot give a value to per-particle state fields") {
  const auto file = test::write_temp("state_field_value.json", R"({ "usph_scene": 1, "dimension": 2, "spacing": 0.01,
  "particle_sets": [ { "name": "falling", "box": { "min": [0, 0], "max": [0.1, 0.1] }, "fields": { "context_ints": 1 } } ],
  "behaviors": [ { "type": "context_probe", "particles": ["falling"] } ] })");
  auto loaded = test::load_scene(file);
  try {
    engine::Simulation sim(loaded.scene);
    FAIL("a value for an ints field must be refused");
  } catch (const std::invalid_argument& e) {
    CHECK(std::string(e.what()) == file.string() + ":/particle_sets/0/fields/context_ints: field 'context_ints' is per-particle "
                                                   "state of type ints, which its behavior sets; a set's fields give float, vec3 and int fields");
  }
}
