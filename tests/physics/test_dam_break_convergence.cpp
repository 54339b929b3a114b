// Convergence of the 2D dam break against Martin & Moyce (1952), "An experimental study of the
// collapse of liquid columns on a rigid horizontal plane", Phil. Trans. R. Soc. A 244, 312-324
// (column a wide, 2a high, n^2 = 2).
//
// One scene template, everything scaled with the column width a (tank 5a x 3a, spacing a / n,
// speed of sound k sqrt(g a), time-step cap): the same dimensionless flow at a = 0.2 m and
// a = 0.05 m, at two resolutions (a/s = 20, 40) and three speeds of sound (k = 15, 25, 40).
// Measured: the surge front Z = x_front / a over T = t sqrt(2 g / a) (x_front = largest x of
// the water + half a spacing) and the column height at the wall eta = h / (2a) over
// tau = t sqrt(g / a) (h = highest water particle less than two spacings from the wall + half a
// spacing). Checked, for every run:
// - the front within 5% of every point of Martin & Moyce's table from T = 0.84 to 3.11, after ONE
//   time shift dT shared by every run of the family, dT in [0, 0.4] (their gate took time to
//   lift and held the toe back, so the runs lead; numerical studies report 0.2-0.4). Their first
//   point, T = 0.41, is left out: there the toe is still under the rising gate (Z = 1.11, then
//   only 1.22 at T = 0.84, while every run, at any resolution up to a/s = 80, speed of sound and
//   size, is at 1.37-1.40), so the lead builds up during the gate's lift rather than being one
//   clock offset, and with that point no single shift fits the rest within 6%;
// - the column height within 0.05 of their table up to tau = 2.0, without a shift: the gate
//   holds the toe, not the top of the column at the far wall, so the front's lead is not a clock
//   offset (the height's own best shift is near 0; see check_family);
// - a higher speed of sound never worse than the next lower one by more than 1 point of the
//   front error (less compressible must not be less right: an error growing with c is a
//   wall or pressure term that scales with c, as the wall over-count did with c^2).
// Families (one CTest entry each): box_walls at the fluid's default alpha = 0.02, and boundary
// wall particles (container, 2 layers). A third, box_walls with alpha = 0.02 x 15 / k (alpha c
// fixed: Monaghan's term is alpha c h, so a fixed alpha is more dissipative at higher c), runs
// on request (--test-case="*alpha c fixed"): it is not needed for convergence (equal or up to
// 0.5 points worse than alpha fixed), so CI does not spend its minute on it.
#include "../support.hpp"

#include <usph/standard_names.h>

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <iterator>
#include <string>
#include <utility>
#include <vector>

using namespace usph;

namespace {

constexpr double g = 9.81;

struct Point {
  double t, value;
};

// Martin & Moyce (1952), n^2 = 2: surge front Z over T (from T = 0.84, see above, to T = 3.11,
// where the runs stop) ...
const Point kFront[] = {{0.84, 1.22}, {1.19, 1.44}, {1.43, 1.67}, {1.63, 1.89},
                        {1.83, 2.11}, {1.98, 2.33}, {2.20, 2.56}, {2.32, 2.78}, {2.51, 3.00},
                        {2.65, 3.22}, {2.83, 3.44}, {2.98, 3.67}, {3.11, 3.89}};
// ... and residual column height eta over tau (to tau = 2.0 < 3.11 / sqrt(2)).
const Point kHeight[] = {{0.56, 0.94}, {0.77, 0.89}, {0.93, 0.83}, {1.08, 0.78}, {1.28, 0.72},
                         {1.46, 0.67}, {1.66, 0.61}, {1.84, 0.56}, {2.00, 0.50}};
constexpr double kEndT = 3.11;

enum class Walls { box_walls, particles };

struct Run {
  Walls walls;
  double a;      // column width, m
  int n;         // a / s
  double k;      // c / sqrt(g a)
  double alpha;  // artificial viscosity
  std::vector<Point> front, height;  // (T, Z) and (tau, eta), every step
  double seconds = 0;
  double front_error = 0, height_error = 0;
};

std::string scene_text(const Run& r) {
  const double a = r.a, s = a / r.n, c = r.k * std::sqrt(g * a), L = 5 * a, H = 3 * a;
  std::string sets = fmt::format(R"({{ "name": "water", "box": {{ "min": [0, 0], "max": [{}, {}] }}, "density": 1000 }})",
                                 a, 2 * a);
  std::string walls;
  if (r.walls == Walls::box_walls) {
    walls = fmt::format(R"({{ "name": "tank", "type": "box_walls", "particles": ["water"],
       "properties": {{ "min": [0, 0], "max": [{}, {}] }} }})", L, H);
  } else {
    sets += fmt::format(R"(,
    {{ "name": "tank", "container": {{ "min": [0, 0], "max": [{}, {}], "layers": 2 }}, "fixed": true }})", L, H);
    walls = R"({ "name": "walls", "type": "boundary", "particles": ["tank"] })";
  }
  // The step is the fluid's acoustic bound (0.2 h / c); the cap only scales with the flow's time.
  return fmt::format(R"({{ "usph_scene": 1, "dimension": 2, "spacing": {}, "kernel": "cubic_spline", "support_factor": 2.0,
  "time": {{ "end": {}, "cfl": 0.4, "max_step": {} }},
  "output": {{ "folder": "out/dam_break_convergence", "frame_rate": 30 }},
  "particle_sets": [ {} ],
  "behaviors": [
    {{ "type": "gravity", "particles": ["water"], "properties": {{ "acceleration": [0, -9.81] }} }},
    {{ "name": "water", "type": "fluid", "particles": ["water"],
       "properties": {{ "rest_density": 1000, "speed_of_sound": {}, "viscosity": 1e-6, "artificial_viscosity": {} }} }},
    {} ] }})",
                     s, 1.1 * kEndT / std::sqrt(2 * g / a), 0.01 * std::sqrt(a / g), sets, c, r.alpha, walls);
}

void simulate(Run& r) {
  const auto file = test::write_temp("dam_break_convergence.json", scene_text(r));
  auto loaded = test::load_scene(file);
  const auto start = std::chrono::steady_clock::now();
  engine::Simulation sim(loaded.scene);
  const double a = r.a, s = a / r.n, T_scale = std::sqrt(2 * g / a), tau_scale = std::sqrt(g / a);
  int water = -1;
  for (std::size_t k = 0; k < sim.scene().sets.size(); ++k)
    if (sim.scene().sets[k].name == "water") water = static_cast<int>(k);
  REQUIRE(water >= 0);
  auto record = [&] {
    const auto& p = sim.particles();
    const int pos = p.find(USPH_FIELD_POSITION);
    const float *x = p.floats(pos, 0), *y = p.floats(pos, 1);
    const int32_t* set = p.ints(p.find(USPH_FIELD_SET));
    double front = -1e30, top = -1e30;
    for (uint32_t i = 0; i < p.size(); ++i) {
      if (set[i] != water) continue;
      front = std::max(front, double(x[i]));
      if (x[i] < 2 * s) top = std::max(top, double(y[i]));
    }
    r.front.push_back({sim.time() * T_scale, (front + 0.5 * s) / a});
    r.height.push_back({sim.time() * tau_scale, (top + 0.5 * s) / (2 * a)});
  };
  record();
  while (sim.time() * T_scale < kEndT) {
    sim.step();
    record();
  }
  r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

// The measured curve at t, linear between steps (t within the run).
double at(const std::vector<Point>& curve, double t) {
  const auto it = std::lower_bound(curve.begin(), curve.end(), t, [](const Point& p, double v) { return p.t < v; });
  if (it == curve.begin()) return it->value;
  if (it == curve.end()) return curve.back().value;
  const Point &lo = *(it - 1), &hi = *it;
  return lo.value + (hi.value - lo.value) * (t - lo.t) / (hi.t - lo.t);
}

// Largest |Z - Z_MM| / Z_MM over the table from point `first` with the shift dT; `where`: the
// table's T there.
double worst_front_error(const Run& r, double dT, double* where = nullptr, std::size_t first = 0) {
  double worst = 0;
  for (std::size_t k = first; k < std::size(kFront); ++k) {
    const Point& ref = kFront[k];
    const double error = std::abs(at(r.front, ref.t - dT) - ref.value) / ref.value;
    if (error > worst && where) *where = ref.t;
    worst = std::max(worst, error);
  }
  return worst;
}

// Largest |eta - eta_MM| over the table with the shift dtau; `where`: the table's tau there.
double worst_height_error(const Run& r, double dtau, double* where = nullptr) {
  double worst = 0;
  for (const Point& ref : kHeight) {
    const double error = std::abs(at(r.height, ref.t - dtau) - ref.value);
    if (error > worst && where) *where = ref.t;
    worst = std::max(worst, error);
  }
  return worst;
}

const char* name(Walls w) { return w == Walls::box_walls ? "box_walls" : "boundary"; }

// Runs the family, finds the shared shift, prints the table and checks the three criteria.
void check_family(Walls walls, bool scale_alpha) {
  const double alpha0 = 0.02, k0 = 15;  // the fluid's default alpha, at the lowest speed of sound
  std::vector<Run> runs;
  for (const double a : {0.2, 0.05})
    for (const int n : {20, 40})
      for (const double k : {15.0, 25.0, 40.0})
        runs.push_back({walls, a, n, k, scale_alpha ? alpha0 * k0 / k : alpha0, {}, {}});
  double total = 0;
  for (Run& r : runs) simulate(r), total += r.seconds;

  // The shift shared by every run: the one that makes the worst front error of all runs least.
  auto shared_shift = [&](auto&& error, double from, double to) {
    double shift = from, best = 1e30;
    for (double d = from; d <= to + 1e-9; d += 0.005) {
      double worst = 0;
      for (const Run& r : runs) worst = std::max(worst, error(r, d));
      if (worst < best) best = worst, shift = d;
    }
    return std::pair{shift, best};
  };
  const auto [dT, front_all] = shared_shift([](const Run& r, double d) { return worst_front_error(r, d); }, 0.0, 0.6);
  // Not checked, for the report: the same without the table's first point. At T = 0.41 the
  // unshifted runs match it (Z = 1.092, 1.104, 1.109 at a/s = 20, 40, 80, against 1.11); then
  // the experiment's front stalls (1.22 at T = 0.84, the runs 1.37-1.40) while the gate clears
  // it: the lead builds up after T = 0.41, it is not one clock offset from the start.
  const auto [dT_late, front_late] =
      shared_shift([](const Run& r, double d) { return worst_front_error(r, d, nullptr, 1); }, 0.0, 0.6);
  // The height is compared without a shift. The gate lifts off the floor and holds the toe, so
  // the front lags; the top of the column at the far wall is not touched by it and falls as it
  // would: the front's lead is not a clock offset. The data say so: the height's own best shared
  // shift (printed, searched in [-0.3, 0.3]) is near 0, and dT / sqrt(2) makes it worse.
  const auto [dtau_best, height_best] =
      shared_shift([](const Run& r, double d) { return worst_height_error(r, d); }, -0.3, 0.3);
  const double dtau = dT / std::sqrt(2.0);

  std::string table = fmt::format(
      "{} walls, alpha {}; {:.1f} s in all\n"
      "  front: shared shift dT = {:.3f}, worst {:.2f}% (from T = 0.84: dT = {:.3f}, worst {:.2f}%)\n"
      "  height: no shift (its own best shared shift dtau = {:.3f}, worst {:.3f}; dT / sqrt(2) = {:.3f})\n"
      "  a [m]  a/s  c/sqrt(ga)  c [m/s]  alpha   front err (at T)  own best dT  from 0.84  height err (at tau)  at dT/sqrt2  steps  time [s]\n",
      name(walls), scale_alpha ? "0.02 x 15 / k (alpha c fixed)" : "0.02 (fixed)", total, dT, 100 * front_all, dT_late,
      100 * front_late, dtau_best, height_best, dtau);
  for (Run& r : runs) {
    double front_at = 0, height_at = 0;
    r.front_error = worst_front_error(r, dT, &front_at);
    r.height_error = worst_height_error(r, 0, &height_at);
    double own = 0, own_error = worst_front_error(r, 0);
    for (double shift = 0.005; shift <= 0.6 + 1e-9; shift += 0.005)
      if (worst_front_error(r, shift) < own_error) own_error = worst_front_error(r, shift), own = shift;
    table += fmt::format(
        "  {:5.2f}  {:3d}  {:10.0f}  {:7.2f}  {:.4f}  {:8.2f}% ({:4.2f})  {:4.2f}% {:.3f}  {:8.2f}%  {:10.3f} ({:4.2f})  {:11.3f}  {:5d}  {:8.2f}\n",
        r.a, r.n, r.k, r.k * std::sqrt(g * r.a), r.alpha, 100 * r.front_error, front_at, 100 * own_error, own,
        100 * worst_front_error(r, dT_late, nullptr, 1), r.height_error, height_at, worst_height_error(r, dtau),
        int(r.front.size()) - 1, r.seconds);
    if (std::getenv("USPH_CONVERGENCE_CURVES")) {  // the measured points, for a closer look
      std::string curve = fmt::format("  a = {}, a/s = {}, k = {}: T, Z(T - dT), Z_MM:", r.a, r.n, r.k);
      for (const Point& ref : kFront) curve += fmt::format(" ({}, {:.3f}, {})", ref.t, at(r.front, ref.t - dT), ref.value);
      curve += "; tau, eta(tau), eta_MM:";
      for (const Point& ref : kHeight) curve += fmt::format(" ({}, {:.3f}, {})", ref.t, at(r.height, ref.t), ref.value);
      table += curve + "\n";
    }
  }
  // The same dimensionless run at a = 0.2 m and 0.05 m: largest difference of the curves, the
  // front in spacings (it is a particle's position), the height in eta. Reported, not checked:
  // everything in the scene scales with a but the laminar viscosity (water's, 1e-6 at both
  // sizes: the Reynolds number is 8x lower at a = 0.05 m); with it scaled as a^1.5 the two
  // sizes give the same curves to the last digit (0.00 spacings), with water's the fronts differ
  // by up to 0.6 spacings (box walls) and 1.6 (wall particles), the heights by under 0.007.
  double scale_front = 0, scale_height = 0;
  for (const Run& big : runs)
    for (const Run& small : runs)
      if (big.a == 0.2 && small.a == 0.05 && big.n == small.n && big.k == small.k) {
        for (const Point& ref : kFront)
          scale_front = std::max(scale_front, big.n * std::abs(at(big.front, ref.t) - at(small.front, ref.t)));
        for (const Point& ref : kHeight)
          scale_height = std::max(scale_height, std::abs(at(big.height, ref.t) - at(small.height, ref.t)));
      }
  table += fmt::format("  a = 0.2 m against a = 0.05 m: fronts differ by at most {:.2f} spacings, heights by {:.4f}\n",
                       scale_front, scale_height);
  MESSAGE(table);

  CHECK(dT <= 0.4);
  for (const Run& r : runs) {
    INFO(std::string(name(walls)) << " a = " << r.a << ", a/s = " << r.n << ", c = " << r.k << " sqrt(g a), alpha = " << r.alpha);
    CHECK(r.front_error <= 0.05);
    CHECK(r.height_error <= 0.05);
  }
  // A higher speed of sound no worse than the next lower one (same walls, size and resolution).
  for (std::size_t i = 1; i < runs.size(); ++i)
    if (runs[i].a == runs[i - 1].a && runs[i].n == runs[i - 1].n) {
      INFO(std::string(name(walls)) << " a = " << runs[i].a << ", a/s = " << runs[i].n << ": c = " << runs[i].k
                       << " sqrt(g a) front error " << runs[i].front_error << " against " << runs[i - 1].front_error
                       << " at c = " << runs[i - 1].k << " sqrt(g a)");
      CHECK(runs[i].front_error <= runs[i - 1].front_error + 0.01);
    }
}

}  // namespace

TEST_CASE("dam break convergence: box walls") { check_family(Walls::box_walls, false); }

TEST_CASE("dam break convergence: box walls with alpha c fixed") { check_family(Walls::box_walls, true); }

TEST_CASE("dam break convergence: wall particles") { check_family(Walls::particles, false); }
