// The paper's candle (Lenaerts & Dutré, Figure 6; scenes/candle.json) at a lower resolution: a
// wax cylinder on a plate, a flame (heat_source on a sphere region) heating its top, heat
// conducted down (heat), the wax elastic below 320 K and fluid above 340 K (weights keyed over
// each particle's temperature). What the figure shows, each checked on what the particles did:
// - the top melts: the wax inside the flame passes the melting range;
// - heat diffuses down: wax below the flame warms;
// - the molten wax flows: it runs down and out over the rim, below its starting height and
//   outside the candle's radius;
// - it re-solidifies as it cools: wax that was molten and ran off the top is solid again;
// - the base keeps its shape: the lower third never melts and does not move (less than a
//   tenth of a spacing: the elastic body's sag under its own weight, rho g H^2 / E ~ 1e-5 m);
// - nothing flies: no particle is ever faster than sqrt(2 g H), the speed of a fall from the
//   candle's top to the plate — the flame gives heat, not momentum. (Wax that froze again in
//   one-way bonds once fed an instability at the side, 1.3 m/s at 1 s at 1,280 particles; the
//   run goes on to 1.6 s, past where it began.)
// The thresholds are fractions of what the particles did, not numbers of one run, so they hold
// at any resolution of the same scene.
#include "../support.hpp"

#include <usph/standard_names.h>

#include <tbb/global_control.h>

#include <algorithm>
#include <cmath>
#include <map>

using namespace usph;

namespace {

constexpr double kRadius = 0.02, kHeight = 0.064;         // the candle (scenes/candle.json)
constexpr double kFlameY = 0.072, kFlameRadius = 0.026;   // the flame's sphere, on the axis
constexpr double kSolid = 320, kLiquid = 340;              // the melting range of the keys

struct History {
  double x0, y0, z0;
  double peak = 0;  // highest temperature
};

}  // namespace

TEST_CASE("candle: the top melts, the molten wax runs down and re-solidifies, the base keeps its shape") {
  tbb::global_control limit(tbb::global_control::max_allowed_parallelism, 2);
  auto loaded = test::load_scene(test::scene_dir / "candle.json");
  loaded.scene.spacing = 0.005;  // about 600 particles instead of 20,000
  const double s = loaded.scene.spacing, end = 1.6;
  double fastest = 0;  // m/s, over the whole run
  engine::Simulation sim(loaded.scene);
  auto& p = sim.particles();
  const int position = p.find(USPH_FIELD_POSITION), temperature = p.find(USPH_FIELD_TEMPERATURE);
  const int id = p.find(USPH_FIELD_ID), velocity = p.find(USPH_FIELD_VELOCITY);
  std::map<int32_t, History> history;
  for (uint32_t i = 0; i < p.size(); ++i)
    history[p.ints(id)[i]] = {p.floats(position, 0)[i], p.floats(position, 1)[i], p.floats(position, 2)[i]};
  while (sim.time() < end - 1e-9) {
    sim.step();
    for (uint32_t i = 0; i < p.size(); ++i) {
      History& h = history[p.ints(id)[i]];
      h.peak = std::max(h.peak, double(p.floats(temperature)[i]));
      fastest = std::max(fastest, std::hypot(double(p.floats(velocity, 0)[i]), double(p.floats(velocity, 1)[i]),
                                             double(p.floats(velocity, 2)[i])));
    }
  }
  int in_flame = 0, melted_in_flame = 0, below_flame = 0, warmed_below = 0, melted = 0, ran_off = 0, resolidified = 0,
      base = 0, base_melted = 0;
  double base_largest_move = 0;
  for (uint32_t i = 0; i < p.size(); ++i) {
    const History& h = history[p.ints(id)[i]];
    const double x = p.floats(position, 0)[i], y = p.floats(position, 1)[i], z = p.floats(position, 2)[i];
    const double t = p.floats(temperature)[i];
    const bool started_in_flame = std::hypot(h.x0, h.y0 - kFlameY, h.z0) <= kFlameRadius;
    in_flame += started_in_flame;
    melted_in_flame += started_in_flame && h.peak >= kLiquid;
    if (!started_in_flame && h.y0 > kHeight / 3) {
      ++below_flame;
      warmed_below += h.peak > 300;
    }
    if (h.peak >= kLiquid) {
      ++melted;
      // Ran down the side: outside the candle's radius, below where it started.
      const bool off = std::hypot(x, z) > kRadius + s / 2 && y < h.y0 - 2 * s;
      ran_off += off;
      resolidified += off && t < kSolid;
    }
    if (h.y0 < kHeight / 3) {
      ++base;
      base_melted += h.peak >= kSolid;
      base_largest_move = std::max(base_largest_move, std::hypot(x - h.x0, y - h.y0, z - h.z0));
    }
  }
  MESSAGE(p.size() << " particles, " << sim.step_count() << " steps to t = " << end << " s: " << melted_in_flame << " of "
                   << in_flame << " in the flame melted; " << warmed_below << " of " << below_flame
                   << " below it warmed; " << melted << " melted, " << ran_off << " ran down the side, "
                   << resolidified << " of them solid again; base: " << base_melted << " of " << base
                   << " melted, largest move " << base_largest_move << " m; fastest " << fastest << " m/s");
  CHECK(melted_in_flame >= 0.9 * in_flame);
  CHECK(warmed_below >= 0.1 * below_flame);
  CHECK(ran_off >= 0.2 * melted);
  CHECK(resolidified >= 0.1 * ran_off);
  CHECK(base_melted == 0);
  CHECK(base_largest_move < 0.1 * s);
  CHECK(fastest < std::sqrt(2 * 9.81 * kHeight));
}
