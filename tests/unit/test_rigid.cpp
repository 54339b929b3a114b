// plugins/rigid through the engine: a body of one particle is refused naming its set; fluid and
// body exchange momentum equal and opposite; a fluid keyed to rigid moves rigidly from that
// step on, with the momentum it had, and melts when keyed back; a checkpoint resumes bit for bit.
#include "checkpoint.hpp"
#include "support.hpp"

#include <usph/standard_names.h>

#include <doctest/doctest.h>
#include <fmt/format.h>
#include <tbb/task_arena.h>

#include <array>
#include <cmath>
#include <cstring>
#include <map>
#include <vector>

using namespace usph;

namespace {

using Vec = std::array<double, 3>;

double norm(const Vec& v) { return std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]); }

// Σ m v over the particles of set `set` (all particles for -1).
Vec momentum(const engine::ParticleStore& p, int set = -1) {
  const int v = p.find(USPH_FIELD_VELOCITY), m = p.find(USPH_FIELD_MASS), s = p.find(USPH_FIELD_SET);
  Vec out{};
  for (uint32_t i = 0; i < p.size(); ++i)
    if (set < 0 || p.ints(s)[i] == set)
      for (int c = 0; c < 3; ++c) out[c] += double(p.floats(m)[i]) * p.floats(v, c)[i];
  return out;
}

std::map<int32_t, Vec> positions_by_id(const engine::ParticleStore& p) {
  const int x = p.find(USPH_FIELD_POSITION), id = p.find(USPH_FIELD_ID);
  std::map<int32_t, Vec> out;
  for (uint32_t i = 0; i < p.size(); ++i) out[p.ints(id)[i]] = {p.floats(x, 0)[i], p.floats(x, 1)[i], p.floats(x, 2)[i]};
  return out;
}

// The largest change of the distance of every particle to particle `a` and to `b` (ids).
double shape_change(const std::map<int32_t, Vec>& from, const std::map<int32_t, Vec>& to, int32_t a, int32_t b) {
  const auto distance = [](const Vec& p, const Vec& q) { return norm(Vec{p[0] - q[0], p[1] - q[1], p[2] - q[2]}); };
  double worst = 0;
  for (const auto& [id, x] : to)
    for (const int32_t other : {a, b})
      worst = std::max(worst, std::abs(distance(x, to.at(other)) - distance(from.at(id), from.at(other))));
  return worst;
}

std::map<int32_t, std::vector<uint32_t>> fields_by_id(const engine::ParticleStore& p) {
  const int id = p.find(USPH_FIELD_ID);
  std::map<int32_t, std::vector<uint32_t>> out;
  for (uint32_t i = 0; i < p.size(); ++i) {
    std::vector<uint32_t>& bits = out[p.ints(id)[i]];
    for (int f = 0; f < p.field_count(); ++f)
      for (int c = 0; c < (p.info(f).type == USPH_FIELD_VEC3 ? 3 : 1); ++c) {
        uint32_t word = 0;
        std::memcpy(&word, static_cast<const char*>(p.data(f, c)) + 4 * std::size_t(i), 4);
        bits.push_back(word);
      }
  }
  return out;
}

}  // namespace

TEST_CASE("rigid: a body of one particle is refused, naming its set") {
  const auto file = test::write_temp("rigid_pebble.json", R"({ "usph_scene": 1, "dimension": 2, "spacing": 0.01,
    "time": { "end": 0.1 },
    "particle_sets": [ { "name": "slab", "box": { "min": [0, 0], "max": [0.05, 0.02] } },
                       { "name": "pebble", "box": { "min": [0.2, 0], "max": [0.21, 0.01] } } ],
    "behaviors": [ { "type": "rigid", "particles": ["slab", "pebble"] } ] })");
  auto loaded = test::load_scene(file);
  engine::Simulation sim(loaded.scene);
  REQUIRE(sim.particles().size() == 11);
  try {
    sim.step();
    FAIL("a rigid body of one particle ran");
  } catch (const engine::SimulationError& e) {
    const std::string message = e.what();
    CAPTURE(message);
    CHECK(message.find("pass 'move' of behavior 'rigid'") != std::string::npos);
    CHECK(message.find(file.string() + ":/behaviors/0") != std::string::npos);
    CHECK(message.find("particle set 'pebble' is a rigid body of 1 particle") != std::string::npos);
  }
}

TEST_CASE("rigid: a body and a fluid exchange momentum equal and opposite") {
  // No gravity, no walls: a box moving at 1 m/s through a still pool of inviscid fluid. The fluid
  // pushes the box's particles as Akinci boundary particles, the box takes the reaction.
  const auto file = test::write_temp("rigid_momentum.json", R"({ "usph_scene": 1, "dimension": 2, "spacing": 0.01,
    "time": { "end": 1, "cfl": 0.4, "max_step": 0.001 },
    "particle_sets": [ { "name": "pool", "box": { "min": [0, 0], "max": [0.4, 0.3] } },
                       { "name": "box", "box": { "min": [0.4, 0.1], "max": [0.46, 0.2] }, "velocity": [-1, 0.2] } ],
    "behaviors": [
      { "name": "water", "type": "fluid", "particles": ["pool"],
        "properties": { "speed_of_sound": 20, "viscosity": 0, "artificial_viscosity": 0 } },
      { "type": "rigid", "particles": ["box"], "properties": { "rest_density": 800 } } ] })");
  auto loaded = test::load_scene(file);
  engine::Simulation sim(loaded.scene);
  sim.step();  // masses from the rest densities
  const Vec total0 = momentum(sim.particles()), body0 = momentum(sim.particles(), 1);
  double worst = 0;
  for (int n = 0; n < 200; ++n) {
    sim.step();
    const Vec total = momentum(sim.particles());
    worst = std::max(worst, norm(Vec{total[0] - total0[0], total[1] - total0[1], 0}) / norm(body0));
  }
  const Vec body = momentum(sim.particles(), 1);
  const double exchanged = norm(Vec{body[0] - body0[0], body[1] - body0[1], 0}) / norm(body0);
  MESSAGE("the body lost " << 100 * exchanged << "% of its momentum to the fluid; the total changed by " << worst
                           << " of the body's momentum");
  CHECK(exchanged > 0.05);  // the fluid did push back
  // Pair terms equal and opposite, in float: round-off of a few 1e-7 per step and pair.
  CHECK(worst < 1e-4);
}

TEST_CASE("rigid: a fluid keyed to rigid moves rigidly at once, with the momentum it had, and melts when keyed back") {
  // A square of fluid falls in a tank; rigid from t = 0.05 s to 0.12 s (step keys).
  const auto file = test::write_temp("rigid_keyed.json", R"({ "usph_scene": 1, "dimension": 2, "spacing": 0.01,
    "time": { "end": 1, "cfl": 0.4, "max_step": 0.0005 },
    "particle_sets": [ { "name": "drop", "box": { "min": [0.2, 0.3], "max": [0.3, 0.4] } } ],
    "behaviors": [
      { "type": "gravity", "particles": ["drop"], "properties": { "acceleration": [0, -9.81] } },
      { "type": "box_walls", "particles": ["drop"], "properties": { "min": [0, 0], "max": [0.5, 0.5] } },
      { "name": "water", "type": "fluid",
        "tracks": [ { "particles": ["drop"], "interpolation": "step", "keys": [[0, 1], [0.05, 0], [0.12, 1]] } ],
        "properties": { "speed_of_sound": 20 } },
      { "type": "rigid", "tracks": [ { "particles": ["drop"], "interpolation": "step", "keys": [[0, 0], [0.05, 1], [0.12, 0]] } ] } ] })");
  auto loaded = test::load_scene(file);
  engine::Simulation sim(loaded.scene);
  while (sim.time() < 0.05 - 1e-12) sim.step();
  const Vec before = momentum(sim.particles());
  const std::map<int32_t, Vec> at_key = positions_by_id(sim.particles());
  const int32_t a = at_key.begin()->first, b = at_key.rbegin()->first;
  sim.step();  // the first rigid step: the body set up from the particles as they are
  const Vec first = momentum(sim.particles());
  // The body's momentum is the fluid's plus this step's gravity impulse.
  const double gravity_impulse = 1000 * 0.01 * 0.01 * 100 * 9.81 * sim.last_dt();
  CHECK(std::abs(first[0] - before[0]) < 1e-5 * norm(before));
  CHECK(std::abs((before[1] - first[1]) - gravity_impulse) < 1e-3 * gravity_impulse);
  const std::map<int32_t, Vec> started = positions_by_id(sim.particles());
  double rigid_change = 0;
  while (sim.time() < 0.12 - 1e-12) {
    sim.step();
    rigid_change = std::max(rigid_change, shape_change(started, positions_by_id(sim.particles()), a, b));
  }
  CHECK(rigid_change < 1e-6);  // rigid: its shape to float rounding
  CHECK(shape_change(at_key, started, a, b) < 1e-6);  // and from the step the key turned it rigid
  const std::map<int32_t, Vec> melted_at = positions_by_id(sim.particles());
  while (sim.time() < 0.4) sim.step();  // a fluid again: it lands and spreads
  CHECK(shape_change(melted_at, positions_by_id(sim.particles()), a, b) > 0.02);
}

TEST_CASE("rigid: the same bits with 1 and 2 threads and after a checkpoint") {
  const auto file = test::write_temp("rigid_resume.json", R"({ "usph_scene": 1, "dimension": 2, "spacing": 0.01,
    "time": { "end": 1, "cfl": 0.4, "max_step": 0.0005 },
    "particle_sets": [ { "name": "water", "box": { "min": [0, 0], "max": [0.3, 0.1] } },
                       { "name": "a", "box": { "min": [0.05, 0.12], "max": [0.1, 0.15] }, "velocity": [0.5, 0] },
                       { "name": "b", "box": { "min": [0.15, 0.12], "max": [0.2, 0.17] } } ],
    "behaviors": [
      { "type": "gravity", "particles": ["water", "a", "b"], "properties": { "acceleration": [0, -9.81] } },
      { "type": "box_walls", "particles": ["water", "a", "b"], "properties": { "min": [0, 0], "max": [0.3, 0.3] } },
      { "name": "water", "type": "fluid", "particles": ["water"], "properties": { "speed_of_sound": 20 } },
      { "type": "rigid", "particles": ["a", "b"], "properties": { "rest_density": 600 } } ] })");
  auto run = [&](int threads, int steps) {
    tbb::task_arena arena(threads);
    return arena.execute([&] {
      test::Loaded loaded = test::load_scene(file);
      engine::Simulation sim(loaded.scene);
      for (int n = 0; n < steps; ++n) sim.step();
      return fields_by_id(sim.particles());
    });
  };
  const auto one = run(1, 80), two = run(2, 80);
  CHECK(one == two);

  test::Loaded loaded = test::load_scene(file);
  engine::Simulation whole(loaded.scene);
  for (int n = 0; n < 40; ++n) whole.step();
  const auto checkpoint = usph::test::scratch_dir() / "rigid_plugin_checkpoint.usph";
  engine::write_checkpoint(checkpoint, whole, 0);
  for (int n = 0; n < 40; ++n) whole.step();
  test::Loaded again = test::load_scene(file);
  engine::Simulation resumed(again.scene);
  engine::read_checkpoint(checkpoint, resumed);
  for (int n = 0; n < 40; ++n) resumed.step();
  CHECK(fields_by_id(resumed.particles()) == fields_by_id(whole.particles()));
  CHECK(one == fields_by_id(whole.particles()));
}

namespace {

// Lowest and highest particle height of set `set`, and the smallest distance between a particle
// of set `a` and one of set `b`.
std::pair<double, double> extent_y(const engine::ParticleStore& p, int set) {
  const int x = p.find(USPH_FIELD_POSITION), s = p.find(USPH_FIELD_SET);
  double lo = 1e9, hi = -1e9;
  for (uint32_t i = 0; i < p.size(); ++i)
    if (p.ints(s)[i] == set) lo = std::min<double>(lo, p.floats(x, 1)[i]), hi = std::max<double>(hi, p.floats(x, 1)[i]);
  return {lo, hi};
}

double closest(const engine::ParticleStore& p, int a, int b) {
  const int x = p.find(USPH_FIELD_POSITION), s = p.find(USPH_FIELD_SET);
  double best = 1e9;
  for (uint32_t i = 0; i < p.size(); ++i)
    for (uint32_t j = 0; j < p.size(); ++j)
      if (p.ints(s)[i] == a && p.ints(s)[j] == b)
        best = std::min(best, std::hypot(double(p.floats(x, 0)[i]) - p.floats(x, 0)[j], double(p.floats(x, 1)[i]) - p.floats(x, 1)[j]));
  return best;
}

}  // namespace

TEST_CASE("rigid: a box dropped on another comes to rest on it, and both on the floor") {
  // In air, on a floor of either kind: box_walls' (walls without particles), or a fixed slab of
  // `boundary` wall particles (box_walls then only the side walls, its floor far below).
  for (const bool wall_particles : {false, true}) {
    CAPTURE(wall_particles);
    const std::string floor = wall_particles
        ? R"({ "name": "floor", "box": { "min": [0, -0.04], "max": [0.4, 0] }, "fixed": true })"
        : R"({ "name": "floor", "box": { "min": [0.45, 0.9], "max": [0.5, 0.95] }, "fixed": true })";  // out of the way
    const auto file = test::write_temp(fmt::format("rigid_stack_{}.json", wall_particles), fmt::format(R"({{ "usph_scene": 1, "dimension": 2, "spacing": 0.01,
      "time": {{ "end": 1, "cfl": 0.4, "max_step": 0.0005 }},
      "particle_sets": [ {{ "name": "lower", "box": {{ "min": [0.1, 0.02], "max": [0.2, 0.07] }} }},
                         {{ "name": "upper", "box": {{ "min": [0.12, 0.1], "max": [0.18, 0.15] }} }}, {} ],
      "behaviors": [
        {{ "type": "gravity", "particles": ["lower", "upper"], "properties": {{ "acceleration": [0, -9.81] }} }},
        {{ "type": "box_walls", "particles": ["lower", "upper"], "properties": {{ "min": [0, {}], "max": [0.4, 1] }} }},
        {{ "type": "boundary", "particles": ["floor"] }},
        {{ "type": "rigid", "particles": ["lower", "upper"], "properties": {{ "rest_density": 500 }} }} ] }})",
      floor, wall_particles ? -1.0 : 0.0));
    auto loaded = test::load_scene(file);
    engine::Simulation sim(loaded.scene);
    const double s = 0.01;
    double nearest = 1e9;
    while (sim.time() < 0.8) {
      sim.step();
      if (sim.step_count() % 20 == 0) nearest = std::min(nearest, closest(sim.particles(), 0, 1));
    }
    const auto lower = extent_y(sim.particles(), 0), upper = extent_y(sim.particles(), 1);
    MESSAGE("lower box's bottom particles at " << lower.first << " m, upper box's " << upper.first - lower.second
                                               << " m above the lower's top ones; closest approach " << nearest << " m");
    // Each rests a spacing above what carries it (particle centres s / 2 from the faces), within
    // half a spacing, and the bodies never overlapped by more than half a spacing.
    CHECK(std::abs(lower.first - 0.5 * s) < 0.5 * s);
    CHECK(std::abs((upper.first - lower.second) - s) < 0.5 * s);
    CHECK(nearest > 0.5 * s);
    const Vec p = momentum(sim.particles(), 1);  // of the upper box, 1.5 kg/m: at rest within 0.01 m/s
    CHECK(std::hypot(p[0], p[1]) < 0.015);
  }
}
