// The paper's dress (Figure 8) and the emitter over a moving surface it needs.
//
// scenes/dress_ci.json (the CI-sized scenes/dress.json; scenes/dress/make_dress.py writes its
// dancer and dress): a cloth dress sewn to a twisting, swaying dancer (cloth's attach_set: bonds
// to her animated samples) carries the control particles (Thuerey et al. 2006) that steer red
// paint; paint is emitted over the dress where it has none. Checked after 0.4 s:
//  - the sewn bodice turns with the dancer: its mean angle about the vertical within one spacing
//    of arc of hers (a bodice that slid or was left behind lags like the free skirt, ~0.5 rad),
//    and the skirt, carried by the cloth alone, turns too, behind it;
//  - it stays on her: every bodice particle within a support radius (where its anchors were
//    taken) of her samples;
//  - the paint follows the dress's particles (its control particles): every paint particle within
//    the steering reach of them, at a root-mean-square distance below a spacing;
//  - the emitter has created exactly floor(rate t) particles at the last emission time t (the
//    dress has room throughout), and no new particle came closer than half a spacing to another.
// A small 2D case checks the emitter alone: the count every step, the surface's velocity, the
// set's mass and a resumed checkpoint bit for bit; and bad input names its place.
#include "checkpoint.hpp"
#include "measure.hpp"
#include "support.hpp"

#include <usph/standard_names.h>

#include <fmt/format.h>

#include <cmath>
#include <cstring>
#include <map>
#include <set>

using namespace usph;

namespace {

struct Point {
  double x, y, z;
};

double distance(const Point& a, const Point& b) { return std::sqrt((a.x - b.x) * (a.x - b.x) + (a.y - b.y) * (a.y - b.y) + (a.z - b.z) * (a.z - b.z)); }

// Positions of set `name`'s particles by id.
std::map<int32_t, Point> positions_by_id(const engine::Simulation& sim, const std::string& name) {
  const auto& p = sim.particles();
  const int set = test::set_index(sim, name), x = p.find(USPH_FIELD_POSITION);
  const int32_t* sets = p.ints(p.find(USPH_FIELD_SET));
  const int32_t* id = p.ints(p.find(USPH_FIELD_ID));
  std::map<int32_t, Point> out;
  for (uint32_t i = 0; i < p.size(); ++i)
    if (sets[i] == set) out[id[i]] = {p.floats(x, 0)[i], p.floats(x, 1)[i], p.floats(x, 2)[i]};
  return out;
}

std::vector<Point> points_of(const std::map<int32_t, Point>& by_id) {
  std::vector<Point> out;
  for (const auto& [id, p] : by_id) out.push_back(p);
  return out;
}

double nearest(const Point& p, const std::vector<Point>& others) {
  double best = 1e30;
  for (const Point& q : others) best = std::min(best, distance(p, q));
  return best;
}

// Mean turn, about the vertical axis, of the particles whose start height is in [low, high)
// and that started off the axis (angles as the dancer's twist turns them: alpha' = alpha - theta).
double mean_turn(const std::map<int32_t, Point>& start, const std::map<int32_t, Point>& now, double low, double high) {
  double sum = 0;
  int n = 0;
  for (const auto& [id, p0] : start) {
    if (p0.y < low || p0.y >= high || std::hypot(p0.x, p0.z) < 0.05 || !now.count(id)) continue;
    const Point& p = now.at(id);
    sum += std::remainder(std::atan2(p0.z, p0.x) - std::atan2(p.z, p.x), 2 * M_PI);
    ++n;
  }
  REQUIRE(n > 0);
  return sum / n;
}

// The distance, after the step that made them, from the particles of ids >= first_new to the
// nearest other particle that takes up volume (1e30 when none is new).
double closest_to_new(const engine::Simulation& sim, uint64_t first_new) {
  const auto& p = sim.particles();
  const int x = p.find(USPH_FIELD_POSITION);
  const int32_t* id = p.ints(p.find(USPH_FIELD_ID));
  const float* volume = p.floats(p.find(USPH_FIELD_VOLUME));
  const auto at = [&](uint32_t i) { return Point{p.floats(x, 0)[i], p.floats(x, 1)[i], p.floats(x, 2)[i]}; };
  double closest = 1e30;
  for (uint32_t i = 0; i < p.size(); ++i) {
    if (uint64_t(id[i]) < first_new) continue;
    for (uint32_t j = 0; j < p.size(); ++j)
      if (j != i && volume[j] > 0) closest = std::min(closest, distance(at(i), at(j)));
  }
  return closest;
}

}  // namespace

TEST_CASE("dress: the dress follows the dancer, the paint follows the dress, paint is emitted at the rate") {
  auto loaded = test::load_scene(test::scene_dir / "dress_ci.json");
  engine::Simulation sim(loaded.scene);
  const double s = loaded.scene.spacing, h = 2 * s;  // the scene's support factor 2
  const auto dancer0 = positions_by_id(sim, "dancer");
  const auto dress0 = positions_by_id(sim, "dress");
  const double rate = 1000, end = 0.4;
  double last_emission = 0, closest_new = 1e30;
  while (sim.time() < end - 1e-9) {
    last_emission = sim.time();  // each step's emit call sees the time at its start
    const uint64_t first_new = sim.next_id();
    sim.step();
    closest_new = std::min(closest_new, closest_to_new(sim, first_new));
  }
  const auto dancer = positions_by_id(sim, "dancer");
  const auto dress = positions_by_id(sim, "dress");

  // The bodice (above the waist, where the dress fits) turns with the dancer.
  const double her_turn = mean_turn(dancer0, dancer, 1.0, 1.28), its_turn = mean_turn(dress0, dress, 1.0, 1.28);
  const double skirt_turn = mean_turn(dress0, dress, 0.15, 0.9);
  const double lag_bound = s / 0.13;  // one spacing of arc at the bodice's radius
  MESSAGE(fmt::format("after {:.3f} s: the dancer turned {:.3f} rad, the bodice {:.3f} rad (bound {:.3f} rad apart), the skirt {:.3f} rad",
                      sim.time(), her_turn, its_turn, lag_bound, skirt_turn));
  CHECK(her_turn > 0.8);  // she did turn (50 degrees by 0.4 s)
  CHECK(std::fabs(her_turn - its_turn) <= lag_bound);
  CHECK(skirt_turn > 0.2 * her_turn);
  CHECK(skirt_turn < its_turn);

  // It stays on her: within a support radius of her samples.
  const std::vector<Point> her = points_of(dancer);
  double farthest = 0;
  for (const auto& [id, p0] : dress0)
    if (p0.y >= 1.0 && p0.y < 1.28) farthest = std::max(farthest, nearest(dress.at(id), her));
  MESSAGE(fmt::format("bodice: farthest from the dancer's samples {:.4f} m (support {:.3f} m)", farthest, h));
  CHECK(farthest <= h);

  // The paint follows the dress's particles.
  const std::vector<Point> cloth = points_of(dress);
  std::vector<Point> paint = points_of(positions_by_id(sim, "paint"));
  for (const Point& p : points_of(positions_by_id(sim, "fresh_paint"))) paint.push_back(p);
  const double reach = 1.5 * h;  // the steering control's support_range
  double sum2 = 0;
  int outside = 0;
  for (const Point& p : paint) {
    const double d = nearest(p, cloth);
    sum2 += d * d;
    outside += d > reach;
  }
  const double rms = std::sqrt(sum2 / paint.size());
  MESSAGE(fmt::format("paint: {} particles, rms distance to the dress {:.4f} m, {} beyond the steering reach {:.3f} m",
                      paint.size(), rms, outside, reach));
  CHECK(rms < s);
  CHECK(outside == 0);

  // Emission: exactly floor(rate t) at the last emission, and no overlap.
  const uint64_t due = static_cast<uint64_t>(std::floor(rate * last_emission));
  MESSAGE(fmt::format("emitted {} by t = {:.5f} s (rate t = {:.2f}; at the end rate T = {:.2f})", sim.created_particles(),
                      last_emission, rate * last_emission, rate * sim.time()));
  CHECK(sim.created_particles() == due);
  MESSAGE(fmt::format("new paint at least {:.4f} m from any other after its step (half a spacing {:.4f} m)", closest_new, 0.5 * s));
  CHECK(closest_new >= 0.5 * s);
}

namespace {

// A 2D line moving at (0.3, 0.1) m/s through empty space (nothing acts on it), paint emitted
// over it that falls off under gravity, making room.
std::string moving_line_scene(const std::string& emitter_properties) {
  return R"({ "dimension": 2, "spacing": 0.01, "time": { "fixed_step": 0.001, "end": 10 },
    "particle_sets": [ { "name": "line", "volume": 0, "velocity": [0.3, 0.1], "sheet": { "origin": [0, 0.5], "u": [0.4, 0] } },
                       { "name": "drops", "empty": true, "density": 500 } ],
    "behaviors": [ { "type": "gravity", "particles": ["drops"] },
                   { "name": "paint", "type": "emitter", "particles": ["drops"], "properties": )" +
         emitter_properties + " } ] }";
}

}  // namespace

TEST_CASE("dress emitter: over a moving surface, floor(rate t) particles, at its velocity, resumed bit for bit") {
  const auto file = test::write_temp("surface_emitter.json", moving_line_scene(R"({ "shape": "surface", "surface_set": "line", "rate": 500 })"));
  auto loaded = test::load_scene(file);
  const double s = 0.01, rate = 500;
  engine::Simulation whole(loaded.scene);
  for (int k = 0; k < 300; ++k) {
    const double t = whole.time();
    whole.step();
    REQUIRE(whole.created_particles() == static_cast<uint64_t>(std::floor(rate * t)));
    // The particles made this step moved one step from a place on the line at its velocity:
    // x-velocity exactly the line's (gravity acts along y), mass density s^2.
    const auto& p = whole.particles();
    const int v = p.find(USPH_FIELD_VELOCITY), m = p.find(USPH_FIELD_MASS), id = p.find(USPH_FIELD_ID);
    const int drops = test::set_index(whole, "drops");
    for (uint32_t i = 0; i < p.size(); ++i) {
      if (p.ints(p.find(USPH_FIELD_SET))[i] != drops) continue;
      REQUIRE(p.floats(v, 0)[i] == 0.3f);
      REQUIRE(p.floats(m)[i] == static_cast<float>(500 * s * s));
      (void)id;
    }
  }
  CHECK(whole.created_particles() >= 149);
  {  // every id once, the new ones above the line's
    const auto& p = whole.particles();
    const int32_t* id = p.ints(p.find(USPH_FIELD_ID));
    std::set<int32_t> ids(id, id + p.size());
    CHECK(ids.size() == p.size());
    CHECK(uint64_t(*ids.rbegin()) < whole.next_id());
  }
  const auto drops = points_of(positions_by_id(whole, "drops"));
  double closest = 1e30;
  for (std::size_t a = 0; a < drops.size(); ++a)
    for (std::size_t b = a + 1; b < drops.size(); ++b) closest = std::min(closest, distance(drops[a], drops[b]));
  MESSAGE(fmt::format("{} drops, closest pair {:.4f} m", drops.size(), closest));
  CHECK(closest >= 0.5 * s);

  engine::Simulation first(loaded.scene);
  for (int k = 0; k < 150; ++k) first.step();
  const auto checkpoint = usph::test::scratch_dir() / "surface_emitter.usph";
  engine::write_checkpoint(checkpoint, first, 1);
  engine::Simulation resumed(loaded.scene);
  CHECK(engine::read_checkpoint(checkpoint, resumed) == 1);
  for (int k = 0; k < 150; ++k) resumed.step();
  const auto& a = whole.particles();
  const auto& b = resumed.particles();
  REQUIRE(a.size() == b.size());
  for (int f = 0; f < a.field_count(); ++f) {
    CAPTURE(a.info(f).name);
    if (a.info(f).type == USPH_FIELD_LIST) continue;
    const std::size_t words = std::size_t(a.size()) * a.words_per_particle(f);
    for (int c = 0; c < engine::ParticleStore::arrays(a.info(f).type); ++c) CHECK(std::memcmp(a.data(f, c), b.data(f, c), words * 4) == 0);
  }
}

// Bad input only the first step can see: the surface set the emitter names.
TEST_CASE("dress emitter: a surface_set naming no set, or its own set, is refused with its place") {
  const auto refused = [](const std::string& name, const std::string& properties, const std::string& expected) {
    const auto file = test::write_temp(name, moving_line_scene(properties));
    const std::string message = test::first_step_error(file);
    CAPTURE(message);
    CHECK(message.find("emit pass 'layer' of behavior 'emitter'") != std::string::npos);
    CHECK(message.find(file.string() + ":/behaviors/1") != std::string::npos);
    CHECK(message.find(expected) != std::string::npos);
  };
  refused("surface_unknown.json", R"({ "shape": "surface", "surface_set": "lime", "rate": 10 })",
          "property 'surface_set' is 'lime', which names no particle set of the scene (sets: line, drops)");
  refused("surface_own.json", R"({ "shape": "surface", "surface_set": "drops", "rate": 10 })",
          "property 'surface_set' is 'drops', the set it emits into");
}

TEST_CASE("dress cloth: attach_set naming no set is refused with its place") {
  const auto file = test::write_temp("attach_unknown.json", R"({ "dimension": 2, "spacing": 0.01,
    "particle_sets": [ { "name": "rope", "sheet": { "origin": [0, 0.5], "u": [0.2, 0] } } ],
    "behaviors": [ { "type": "cloth", "particles": ["rope"], "properties": { "attach_set": "body" } } ] })");
  const std::string message = test::first_step_error(file);
  CAPTURE(message);
  CHECK(message.find("behavior 'cloth'") != std::string::npos);
  CHECK(message.find(file.string() + ":/behaviors/0") != std::string::npos);
  CHECK(message.find("property 'attach_set' is 'body', which names no particle set of the scene (sets: rope)") != std::string::npos);
}
