// Previous values and declared order through real plugins (tests/plugins/xsph.cpp): the XSPH
// filter reads every particle's velocity from before the filter while it writes the new ones,
// and speed_limit declares it runs after xsph and the box walls' contact, whatever the scene's
// order. The filtered block carries no fluid (the fluid acts on a far set, so the block's only
// velocity change is the filter's, and its density field is set by the scene).
#include "support.hpp"

#include <usph/standard_names.h>

#include <doctest/doctest.h>
#include <fmt/format.h>
#include <tbb/global_control.h>

#include <algorithm>
#include <array>
#include <cmath>

using namespace usph;

namespace {

std::string filter_scene(const std::string& velocity) {
  return fmt::format(R"({{ "usph_scene": 1, "dimension": 2, "spacing": 0.05, "time": {{ "fixed_step": 0.0005 }},
      "particle_sets": [ {{ "name": "block", "box": {{ "min": [0, 0], "max": [1, 0.5] }}, "velocity": {0},
                           "fields": {{ "density": 1000 }} }},
                         {{ "name": "far", "box": {{ "min": [3, 0], "max": [3.5, 0.5] }} }} ],
      "behaviors": [ {{ "type": "fluid", "particles": ["far"] }},
                     {{ "type": "xsph", "particles": ["block"], "properties": {{ "epsilon": 0.5 }} }} ] }})",
                     velocity);
}

struct Block {
  std::vector<std::array<float, 2>> velocity;  // by particle id
  std::vector<float> mass;
};

Block block_velocities(const engine::Simulation& sim) {
  const auto& p = sim.particles();
  const int v = p.find(USPH_FIELD_VELOCITY), m = p.find(USPH_FIELD_MASS), id = p.find(USPH_FIELD_ID), set = p.find(USPH_FIELD_SET);
  Block b;
  for (uint32_t i = 0; i < p.size(); ++i) {
    if (p.ints(set)[i] != 0) continue;
    const auto k = static_cast<std::size_t>(p.ints(id)[i]);
    if (b.velocity.size() <= k) b.velocity.resize(k + 1), b.mass.resize(k + 1);
    b.velocity[k] = {p.floats(v, 0)[i], p.floats(v, 1)[i]};
    b.mass[k] = p.floats(m)[i];
  }
  return b;
}

// A velocity field with structure on the scale of the kernel (wavelengths of 2.5 to 3 spacings).
void shake(engine::Simulation& sim) {
  auto& p = sim.particles();
  const int v = p.find(USPH_FIELD_VELOCITY), x = p.find(USPH_FIELD_POSITION), set = p.find(USPH_FIELD_SET);
  for (uint32_t i = 0; i < p.size(); ++i) {
    if (p.ints(set)[i] != 0) continue;
    const float px = p.floats(x, 0)[i], py = p.floats(x, 1)[i];
    p.floats(v, 0)[i] = std::sin(40 * px + 30 * py);
    p.floats(v, 1)[i] = std::cos(50 * px - 20 * py);
  }
}

Block filtered_once(int threads) {
  tbb::global_control limit(tbb::global_control::max_allowed_parallelism, std::size_t(threads));
  auto loaded = test::load_scene(test::write_temp("xsph_shaken.json", filter_scene("[0, 0]")));
  engine::Simulation sim(loaded.scene);
  shake(sim);
  sim.step();
  return block_velocities(sim);
}

}  // namespace

TEST_CASE("xsph: a uniform velocity field is left exactly as it is") {
  auto loaded = test::load_scene(test::write_temp("xsph_uniform.json", filter_scene("[0.3, -0.2]")));
  engine::Simulation sim(loaded.scene);
  INFO(sim.graph().text());
  REQUIRE(sim.graph().previous_fields().size() == 1);
  for (int k = 0; k < 3; ++k) sim.step();
  for (const auto& v : block_velocities(sim).velocity) {
    CHECK(v[0] == 0.3f);
    CHECK(v[1] == -0.2f);
  }
}

TEST_CASE("xsph: the filter smooths, conserves momentum to float rounding, and gives the same bits for 1 and 2 threads") {
  auto loaded = test::load_scene(test::write_temp("xsph_shaken.json", filter_scene("[0, 0]")));
  engine::Simulation sim(loaded.scene);
  shake(sim);
  const Block before = block_velocities(sim);
  const Block after = filtered_once(2);
  double momentum[2] = {0, 0}, scale = 0, variance_before = 0, variance_after = 0;
  for (std::size_t k = 0; k < before.velocity.size(); ++k)
    for (int c = 0; c < 2; ++c) {
      momentum[c] += double(before.mass[k]) * (double(after.velocity[k][c]) - before.velocity[k][c]);
      scale += double(before.mass[k]) * std::abs(before.velocity[k][c]);
      variance_before += double(before.velocity[k][c]) * before.velocity[k][c];  // the field's mean is ~0
      variance_after += double(after.velocity[k][c]) * after.velocity[k][c];
    }
  MESSAGE("momentum change " << momentum[0] << ", " << momentum[1] << " of sum m|v| " << scale << "; sum v^2 from "
                             << variance_before << " to " << variance_after);
  // Each particle's change is rounded in float (2^-24 relative, a few ulp over ~20 neighbor
  // terms): 1e-6 of sum m |v| bounds the sum of those roundings; a filter that is not
  // antisymmetric (its own old value mixed with a neighbor's new one) is off by percents.
  CHECK(std::abs(momentum[0]) < 1e-6 * scale);
  CHECK(std::abs(momentum[1]) < 1e-6 * scale);
  CHECK(variance_after < 0.8 * variance_before);  // it did smooth
  CHECK(filtered_once(1).velocity == after.velocity);
}

TEST_CASE("speed_limit runs after xsph and the walls' contact though the scene lists it first; usph graph shows why") {
  const auto file = test::write_temp("xsph_order.json", R"({ "usph_scene": 1, "dimension": 2, "spacing": 0.05,
      "particle_sets": [ { "name": "water", "box": { "min": [0.1, 0.1], "max": [0.5, 0.5] } } ],
      "behaviors": [ { "type": "fluid", "particles": ["water"] },
                     { "type": "speed_limit", "particles": ["water"] },
                     { "type": "xsph", "particles": ["water"] },
                     { "type": "box_walls", "particles": ["water"] } ] })");
  auto loaded = test::load_scene(file);
  engine::Simulation sim(loaded.scene);
  const auto& g = sim.graph();
  const std::string text = g.text();
  INFO(text);
  std::vector<std::string> update;
  for (const auto& group : g.groups())
    if (group.stage == USPH_STAGE_UPDATE)
      for (int n : group.nodes) update.push_back(g.nodes()[n].type->id + "." + g.nodes()[n].pass->name);
  CHECK(update == std::vector<std::string>{"xsph.filter", "box_walls.contact", "speed_limit.limit"});
  CHECK(text.find("xsph.filter -> speed_limit.limit  [declared after]") != std::string::npos);
  CHECK(text.find("box_walls.contact -> speed_limit.limit  [declared after]") != std::string::npos);
  CHECK(text.find("xsph.filter -> box_walls.contact  [velocity]") != std::string::npos);  // scene order
  CHECK(text.find("previous velocity") != std::string::npos);
  for (int k = 0; k < 3; ++k) sim.step();
}

TEST_CASE("behaviors that each declare they run after the other are refused, both named") {
  const auto file = test::write_temp("order_conflict.json", R"({ "usph_scene": 1, "dimension": 2, "spacing": 0.05,
      "particle_sets": [ { "name": "a", "box": { "min": [0, 0], "max": [0.5, 0.5] } } ],
      "behaviors": [ { "type": "order_first", "particles": ["a"] }, { "type": "order_second", "particles": ["a"] } ] })");
  auto loaded = test::load_scene(file);
  std::string message;
  try {
    engine::Simulation sim(loaded.scene);
  } catch (const std::invalid_argument& e) {
    message = e.what();
  }
  CAPTURE(message);
  CHECK(message.find("order_conflict.json:/behaviors: the order of the UPDATE passes contradicts itself") != std::string::npos);
  CHECK(message.find("'order_first.nudge' runs after 'order_second.nudge' (it declares after 'order_second')") != std::string::npos);
  CHECK(message.find("'order_second.nudge' runs after 'order_first.nudge' (it declares after 'order_first.nudge')") != std::string::npos);
}
