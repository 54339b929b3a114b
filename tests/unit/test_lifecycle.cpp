// A particle's life: weight transitions (tests/plugins/rest_position), particles created by emit
// passes and removed when expired (plugins/emitter: emitter and sink), in sets that start empty.
#include "checkpoint.hpp"
#include "ply_writer.hpp"
#include "support.hpp"

#include <usph/standard_names.h>

#include <tbb/global_control.h>

#include <fstream>
#include <map>
#include <set>

using namespace usph;

namespace {

// Positions (x, y) by particle id.
std::map<int32_t, std::pair<float, float>> positions_by_id(const engine::ParticleStore& p) {
  std::map<int32_t, std::pair<float, float>> out;
  const int x = p.find(USPH_FIELD_POSITION), id = p.find(USPH_FIELD_ID);
  for (uint32_t i = 0; i < p.size(); ++i) out[p.ints(id)[i]] = {p.floats(x, 0)[i], p.floats(x, 1)[i]};
  return out;
}

// A block moving at 1 m/s along x; rest_position's weight is 0, then 1 from t = 0.0105 s (the
// step starting at t = 0.011), then 0 again from t = 0.0205 s (the step starting at t = 0.021).
const char* kRestScene = R"({
  "dimension": 2, "spacing": 0.1, "time": { "fixed_step": 0.001, "end": 0.03 },
  "particle_sets": [ { "name": "block", "box": { "min": [0, 0], "max": [0.5, 0.3] }, "velocity": [1, 0] } ],
  "behaviors": [ { "type": "rest_position", "tracks": [ { "particles": ["block"], "interpolation": "step",
                   "keys": [[0, 0], [0.0105, 1], [0.0205, 0]] } ] } ] })";

}  // namespace

TEST_CASE("weight transitions: a rise stores that step's position and neighbor count, a fall clears them") {
  auto loaded = test::load_scene(test::write_temp("rest_position.json", kRestScene));
  engine::Simulation sim(loaded.scene);
  const auto& p = sim.particles();
  std::map<int32_t, std::pair<float, float>> at_rise;
  std::map<int32_t, int> neighbors_at_rise;
  for (int k = 0; k < 30; ++k) {
    const double t = sim.time();
    const auto before = positions_by_id(p);
    sim.step();
    const int rest = p.find("rest_position"), count = p.find("rest_neighbors"), id = p.find(USPH_FIELD_ID);
    const bool on = t > 0.0105 && t < 0.0205;
    if (on && at_rise.empty()) {
      at_rise = before;
      const float h = static_cast<float>(loaded.scene.support_radius());
      for (const auto& [i, xi] : before) {  // brute force, on the positions of that step
        int n = 0;
        for (const auto& [j, xj] : before) {
          const float dx = xj.first - xi.first, dy = xj.second - xi.second;
          n += i != j && dx * dx + dy * dy < h * h ? 1 : 0;
        }
        neighbors_at_rise[i] = n;
      }
    }
    CAPTURE(k);
    CAPTURE(t);
    for (uint32_t i = 0; i < p.size(); ++i) {
      const int32_t who = p.ints(id)[i];
      if (on) {  // the position of the step it rose on, exactly, however far it has moved since
        CHECK(p.floats(rest, 0)[i] == at_rise.at(who).first);
        CHECK(p.floats(rest, 1)[i] == at_rise.at(who).second);
        CHECK(p.ints(count)[i] == neighbors_at_rise.at(who));
      } else {
        CHECK(p.floats(rest, 0)[i] == 0.0f);
        CHECK(p.ints(count)[i] == -1);
      }
    }
  }
  REQUIRE_FALSE(at_rise.empty());
  CHECK(at_rise.begin()->second.first != 0.0f);  // it had moved: the stored value is that step's, not the start's
  // Interior particles of the 6 x 3 block have 4 neighbors within h = 2 spacings... of the lattice:
  // the count is not trivial.
  CHECK(std::any_of(neighbors_at_rise.begin(), neighbors_at_rise.end(), [](const auto& n) { return n.second > 4; }));
}

TEST_CASE("weight transitions cost a type without such passes nothing: no hidden field") {
  auto loaded = test::load_scene(test::scene_dir / "dam_break.json");
  engine::Simulation sim(loaded.scene);
  for (int f = 0; f < sim.particles().field_count(); ++f)
    CHECK(sim.particles().info(f).name.rfind("had_weight_", 0) == std::string::npos);
}

namespace {

// A 2D jet: 10 particles a layer (width 0.1 at spacing 0.01), 1 m/s along x from x = 0, into an
// empty set; a sink removes what passes x = 0.1. No forces: the layers fly at the speed.
std::string jet_scene(const std::string& extra_behaviors = "") {
  return R"({
  "dimension": 2, "spacing": 0.01, "time": { "fixed_step": 0.002, "end": 1 },
  "particle_sets": [ { "name": "jet", "empty": true, "density": 1000 } ],
  "behaviors": [
    { "name": "nozzle", "type": "emitter", "particles": ["jet"],
      "properties": { "centre": [0, 0.5], "direction": [1, 0], "speed": 1, "width": 0.1 } },
    { "name": "drain", "type": "sink", "tracks": [ { "particles": ["jet"], "region": { "min": [0.1, 0], "max": [1, 1] } } ] })" +
         extra_behaviors + "] }";
}

struct Run {
  std::vector<std::tuple<int32_t, float, float, float, float>> state;  // by id: x, y, vx, vy
  uint64_t created = 0, removed = 0, next_id = 0;
  bool operator==(const Run& o) const = default;
};

Run snapshot(const engine::Simulation& sim) {
  const auto& p = sim.particles();
  const int x = p.find(USPH_FIELD_POSITION), v = p.find(USPH_FIELD_VELOCITY), id = p.find(USPH_FIELD_ID);
  Run run;
  for (uint32_t i = 0; i < p.size(); ++i)
    run.state.emplace_back(p.ints(id)[i], p.floats(x, 0)[i], p.floats(x, 1)[i], p.floats(v, 0)[i], p.floats(v, 1)[i]);
  std::sort(run.state.begin(), run.state.end());
  run.created = sim.created_particles();
  run.removed = sim.removed_particles();
  run.next_id = sim.next_id();
  return run;
}

Run run_jet(int threads, int steps) {
  tbb::global_control limit(tbb::global_control::max_allowed_parallelism, std::size_t(threads));
  auto loaded = test::load_scene(test::write_temp("jet.json", jet_scene()));
  engine::Simulation sim(loaded.scene);
  for (int k = 0; k < steps; ++k) sim.step();
  return snapshot(sim);
}

}  // namespace

TEST_CASE("emitted particles: unique ids never given again, after the sink removed their holders") {
  auto loaded = test::load_scene(test::write_temp("jet.json", jet_scene()));
  engine::Simulation sim(loaded.scene);
  CHECK(sim.particles().size() == 0);  // the set starts empty
  std::set<int32_t> seen, gone;
  std::set<int32_t> previous;
  for (int k = 0; k < 120; ++k) {
    sim.step();
    const auto& p = sim.particles();
    const int32_t* id = p.ints(p.find(USPH_FIELD_ID));
    std::set<int32_t> now(id, id + p.size());
    REQUIRE(now.size() == p.size());  // unique
    for (const int32_t i : now) REQUIRE(gone.count(i) == 0);  // never reused
    for (const int32_t i : previous)
      if (!now.count(i)) gone.insert(i);
    seen.insert(now.begin(), now.end());
    previous = now;
  }
  // 120 steps of 2 ms: 0.24 m of jet; the sink keeps 0.1 m of it (10 layers of 10).
  CHECK(gone.size() > 100);
  CHECK(sim.removed_particles() == gone.size());
  CHECK(sim.created_particles() == seen.size());
  CHECK(sim.next_id() == seen.size());
  CHECK(sim.particles().size() == sim.created_particles() - sim.removed_particles());
  CHECK(sim.particles().size() >= 100);
  CHECK(sim.particles().size() <= 110);
}

TEST_CASE("emission and removal are the same bit for bit on 1 and 2 threads") {
  const Run one = run_jet(1, 90), two = run_jet(2, 90);
  CHECK(one.removed > 0);
  CHECK(one == two);
}

TEST_CASE("a checkpoint mid-emission resumes bit for bit: particles, ids and the id counter") {
  const auto folder = usph::test::scratch_dir() / "jet_checkpoint";
  std::filesystem::create_directories(folder);
  const auto file = folder / "checkpoint.usph";
  Run straight;
  {
    auto loaded = test::load_scene(test::write_temp("jet.json", jet_scene()));
    engine::Simulation sim(loaded.scene);
    for (int k = 0; k < 63; ++k) sim.step();  // mid-layer, after removals began
    REQUIRE(sim.removed_particles() > 0);
    engine::write_checkpoint(file, sim, 1);
    for (int k = 0; k < 40; ++k) sim.step();
    straight = snapshot(sim);
  }
  auto loaded = test::load_scene(test::write_temp("jet.json", jet_scene()));
  engine::Simulation resumed(loaded.scene);
  engine::read_checkpoint(file, resumed);
  for (int k = 0; k < 40; ++k) resumed.step();
  Run again = snapshot(resumed);
  CHECK(again.state == straight.state);
  CHECK(again.next_id == straight.next_id);
}

TEST_CASE("frames hold the particles of their step: a PLY of the jet has the current count") {
  auto loaded = test::load_scene(test::write_temp("jet.json", jet_scene()));
  engine::Simulation sim(loaded.scene);
  const auto file = usph::test::scratch_dir() / "jet_frame.ply";
  for (int k = 0; k < 70; ++k) sim.step();
  REQUIRE(sim.removed_particles() > 0);
  engine::write_ply(file, sim.particles());
  std::ifstream in(file, std::ios::binary);
  std::string line;
  uint64_t vertices = 0;
  while (std::getline(in, line) && line != "end_header")
    if (line.rfind("element vertex ", 0) == 0) vertices = std::stoull(line.substr(15));
  CHECK(vertices == sim.particles().size());
}

TEST_CASE("bad lifecycle input: one clear error each") {
  auto errors_of = [](const std::string& name, const std::string& text) {
    const auto file = test::write_temp(name, text);
    engine::SceneErrors errors(file);
    engine::read_scene(file, errors);
    return errors.joined();
  };
  CHECK(errors_of("empty_false.json", R"({ "particle_sets": [ { "name": "a", "empty": false } ], "behaviors": [] })")
            .find("/particle_sets/0/empty: expected true") != std::string::npos);
  CHECK(errors_of("empty_and_box.json", R"({ "particle_sets": [ { "name": "a", "empty": true, "box": { "min": [0, 0, 0], "max": [1, 1, 1] } } ], "behaviors": [] })")
            .find("/particle_sets/0: an empty set has no shape") != std::string::npos);

  // An emitter's weight cannot depend on where particles are: there are none yet.
  std::string scene = jet_scene();
  const std::string shorthand = R"("particles": ["jet"],
      "properties")";
  scene.replace(scene.find(shorthand), shorthand.size(),
                R"("tracks": [ { "particles": ["jet"], "region": { "min": [0, 0], "max": [1, 1] } } ], "properties")");
  auto loaded = test::load_scene(test::write_temp("jet_region.json", scene));
  try {
    engine::Simulation sim(loaded.scene);
    FAIL("an emitter weighed by region should be refused");
  } catch (const std::invalid_argument& e) {
    const std::string message = e.what();
    CAPTURE(message);
    CHECK(message.find("jet_region.json:/behaviors/0/tracks/0: behavior 'nozzle' (emitter) creates particles") != std::string::npos);
  }
}
