// Cluster reductions and cluster state (ABI 1.1) through a real plugin, rigid_cluster: a body of
// several member chunks (696 particles, chunks of 256) falls freely on the discrete
// semi-implicit Euler solution, spins torque-free keeping its angular momentum and its shape
// while the engine re-sorts its particles every step, gives the same bits with 1 and 2 threads,
// and continues bit for bit from a checkpoint (the bodies' state is in it).
#include "checkpoint.hpp"
#include "cluster_passes.hpp"
#include "support.hpp"

#include <usph/standard_names.h>

#include <doctest/doctest.h>
#include <fmt/format.h>
#include <tbb/task_arena.h>

#include <array>
#include <cmath>
#include <cstring>
#include <map>

using namespace usph;

namespace {

constexpr double kStep = 1e-3;  // s
constexpr float kGravity = 9.81f;

// One L-shaped body, 0.02 m apart: a 12 x 8 x 6 block and a 4 x 5 x 6 arm on it (696 particles,
// three member chunks; the arm gives it products of inertia), optionally falling, optionally
// spinning about an axis that is no principal axis (so omega precesses about L).
std::string body_scene(bool gravity, const std::string& spin) {
  const std::string fall = gravity ? fmt::format(R"(, {{ "type": "gravity", "particles": ["body", "arm"], "properties": {{ "acceleration": [0, -{}, 0] }} }})", kGravity) : "";
  return fmt::format(R"({{ "usph_scene": 1, "dimension": 3, "spacing": 0.02,
      "time": {{ "end": 10, "fixed_step": {} }},
      "particle_sets": [ {{ "name": "body", "box": {{ "min": [0.2, 0.3, 0.4], "max": [0.44, 0.46, 0.52] }},
                           "fields": {{ "rigid_body": 0 }} }},
                         {{ "name": "arm", "box": {{ "min": [0.2, 0.46, 0.4], "max": [0.28, 0.56, 0.52] }},
                           "fields": {{ "rigid_body": 0 }} }} ],
      "behaviors": [ {{ "type": "rigid_cluster", "particles": ["body", "arm"], "properties": {{ "spin": {} }} }}{} ] }})",
                     kStep, spin, fall);
}

using Vec = std::array<double, 3>;

struct Body {
  double mass = 0;
  Vec centre{}, momentum{}, angular{};  // angular momentum about the centre
};

// The body's totals measured from its particles (not from the plugin's state).
Body measure(const engine::ParticleStore& p) {
  const int x = p.find(USPH_FIELD_POSITION), v = p.find(USPH_FIELD_VELOCITY), m = p.find(USPH_FIELD_MASS);
  Body b;
  for (uint32_t i = 0; i < p.size(); ++i) {
    b.mass += p.floats(m)[i];
    for (int c = 0; c < 3; ++c) {
      b.centre[c] += p.floats(m)[i] * double(p.floats(x, c)[i]);
      b.momentum[c] += p.floats(m)[i] * double(p.floats(v, c)[i]);
    }
  }
  for (int c = 0; c < 3; ++c) b.centre[c] /= b.mass;
  for (uint32_t i = 0; i < p.size(); ++i) {
    const Vec r{p.floats(x, 0)[i] - b.centre[0], p.floats(x, 1)[i] - b.centre[1], p.floats(x, 2)[i] - b.centre[2]};
    const Vec u{p.floats(v, 0)[i], p.floats(v, 1)[i], p.floats(v, 2)[i]};
    const double mi = p.floats(m)[i];
    b.angular[0] += mi * (r[1] * u[2] - r[2] * u[1]);
    b.angular[1] += mi * (r[2] * u[0] - r[0] * u[2]);
    b.angular[2] += mi * (r[0] * u[1] - r[1] * u[0]);
  }
  return b;
}

double norm(const Vec& v) { return std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]); }

// Positions by particle id (the engine re-sorts particles every step).
std::map<int32_t, Vec> positions_by_id(const engine::ParticleStore& p) {
  const int x = p.find(USPH_FIELD_POSITION), id = p.find(USPH_FIELD_ID);
  std::map<int32_t, Vec> out;
  for (uint32_t i = 0; i < p.size(); ++i) out[p.ints(id)[i]] = {p.floats(x, 0)[i], p.floats(x, 1)[i], p.floats(x, 2)[i]};
  return out;
}

double distance(const Vec& a, const Vec& b) { return norm(Vec{a[0] - b[0], a[1] - b[1], a[2] - b[2]}); }

// Every component of every field, bit for bit, by particle id.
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

TEST_CASE("rigid_cluster: a falling body follows the discrete semi-implicit Euler solution") {
  test::Loaded loaded = test::load_scene(test::write_temp("rigid_fall.json", body_scene(true, "[0, 0, 0]")));
  engine::Simulation sim(loaded.scene);
  const Body start = measure(sim.particles());
  REQUIRE(sim.particles().size() == 696);
  const std::map<int32_t, Vec> initial = positions_by_id(sim.particles());
  // v_n = v_{n-1} - g dt, y_n = y_{n-1} + dt v_n, from rest; g as the gravity behavior's float.
  double v = 0, y = start.centre[1];
  for (int n = 1; n <= 300; ++n) {
    sim.step();
    v -= kStep * double(kGravity);
    y += kStep * v;
  }
  const Body end = measure(sim.particles());
  // Float positions near 0.4 m are 3e-8 apart; each step puts every particle on the rigid pose
  // afresh (no accumulation), so the centre is off the solution by round-off, not by dt.
  CHECK(std::abs(end.centre[1] - y) < 1e-6);
  CHECK(std::abs(end.centre[0] - start.centre[0]) < 1e-6);
  CHECK(std::abs(end.centre[2] - start.centre[2]) < 1e-6);
  CHECK(std::abs(end.momentum[1] / end.mass - v) < 1e-6 * std::abs(v));
  // No torque, no turn: every particle fell by the same distance.
  for (const auto& [id, x] : positions_by_id(sim.particles())) {
    CHECK(std::abs(x[0] - initial.at(id)[0]) < 1e-6);
    CHECK(std::abs((initial.at(id)[1] - x[1]) - (start.centre[1] - y)) < 2e-6);
  }
}

TEST_CASE("rigid_cluster: a torque-free spinning body keeps its angular momentum and its shape") {
  test::Loaded loaded = test::load_scene(test::write_temp("rigid_spin.json", body_scene(false, "[0.5, 2.0, 1.0]")));
  engine::Simulation sim(loaded.scene);
  const std::map<int32_t, Vec> initial = positions_by_id(sim.particles());
  sim.step();
  const Vec L0 = measure(sim.particles()).angular;
  REQUIRE(norm(L0) > 0);
  double worst_momentum = 0, worst_shape = 0, turned = 0;
  for (int n = 0; n < 1000; ++n) {
    sim.step();
    if (n % 100 != 99) continue;
    const Body b = measure(sim.particles());
    worst_momentum = std::max(worst_momentum, distance(b.angular, L0) / norm(L0));
    const std::map<int32_t, Vec> now = positions_by_id(sim.particles());
    // Every particle against particle 0 and against its id's mirror (pairs across the body).
    const int32_t count = static_cast<int32_t>(now.size());
    for (int32_t id = 1; id < count; ++id) {
      worst_shape = std::max(worst_shape, std::abs(distance(now.at(id), now.at(0)) - distance(initial.at(id), initial.at(0))));
      const int32_t mirror = count - 1 - id;
      worst_shape = std::max(worst_shape, std::abs(distance(now.at(id), now.at(mirror)) - distance(initial.at(id), initial.at(mirror))));
    }
    turned = std::max(turned, distance(now.at(0), initial.at(0)));
  }
  MESSAGE("angular momentum off by " << worst_momentum << " (relative), distances by " << worst_shape << " m");
  // The state's L takes dt * torque, exactly 0 here; the particles' L = sum m r x (omega x r)
  // is rebuilt each step from float positions and velocities (relative round-off ~1e-7 each,
  // summed over 696 particles), so 1e-5 is 100x that round-off — yet a wrong inertia (an
  // off-diagonal sign) or omega from the old orientation would be off by percents.
  CHECK(worst_momentum < 1e-5);
  // Float positions below 0.6 m are within 6e-8 m; a first-order turn x += dt (omega x r)
  // would stretch the body by dt^2 |omega|^2 |r| / 2 a step, 1e-4 m after these 1000 steps.
  CHECK(worst_shape < 1e-6);
  CHECK(turned > 0.05);  // it did turn (|omega| ~ 2.3 rad/s for 1 s)
}

TEST_CASE("rigid_cluster: the same bits with 1 and 2 threads, and from a checkpoint taken mid-run") {
  const auto file = test::write_temp("rigid_threads.json", body_scene(true, "[0.5, 2.0, 1.0]"));
  auto run = [&](int threads, int steps) {
    tbb::task_arena arena(threads);
    return arena.execute([&] {
      test::Loaded loaded = test::load_scene(file);
      engine::Simulation sim(loaded.scene);
      for (int n = 0; n < steps; ++n) sim.step();
      return fields_by_id(sim.particles());
    });
  };
  const auto one = run(1, 60), two = run(2, 60);
  CHECK(one == two);

  test::Loaded loaded = test::load_scene(file);
  engine::Simulation whole(loaded.scene);
  for (int n = 0; n < 30; ++n) whole.step();
  const auto checkpoint = usph::test::scratch_dir() / "rigid_checkpoint.usph";
  engine::write_checkpoint(checkpoint, whole, 0);
  for (int n = 0; n < 30; ++n) whole.step();
  REQUIRE(whole.cluster_states().size() == 1);
  CHECK(whole.cluster_states()[0].pass == "rigid_cluster.rigid");

  test::Loaded again = test::load_scene(file);
  engine::Simulation resumed(again.scene);
  engine::read_checkpoint(checkpoint, resumed);
  REQUIRE(resumed.cluster_states().size() == 1);
  for (int n = 0; n < 30; ++n) resumed.step();
  CHECK(fields_by_id(resumed.particles()) == fields_by_id(whole.particles()));
  CHECK(resumed.cluster_states()[0].values == whole.cluster_states()[0].values);
  CHECK(one == fields_by_id(whole.particles()));  // and the same as the 60 steps above
}
