// The elastic behavior (plugins/elastic: corotated SPH, Becker, Ihmsen & Teschner 2009) against
// analytic solutions.
#include "../support.hpp"
#include "measure.hpp"

#include <usph/standard_names.h>

#include <fmt/format.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <fstream>
#include <map>
#include <numbers>
#include <sstream>
#include <string>
#include <vector>

using namespace usph;

namespace {

std::string read_file(const std::filesystem::path& file) {
  std::ifstream in(file);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

// Replaces the first `"key": value` of a scene text (after the text `after`) by another value.
std::string with_number(std::string text, const std::string& key, const std::string& value, const std::string& after = "") {
  const auto at = text.find("\"" + key + "\"", text.find(after));
  REQUIRE(at != std::string::npos);
  const auto begin = text.find(':', at) + 1;
  const auto first = text.find_first_not_of(' ', begin);
  const auto end = text[first] == '[' ? text.find(']', first) + 1 : text.find_first_of(",}", begin);
  return text.replace(begin, end - begin, " " + value);
}

// Indices of the particles of a set.
std::vector<uint32_t> members(const engine::Simulation& sim, const std::string& set_name) {
  const auto& p = sim.particles();
  const int set = test::set_index(sim, set_name);
  const int32_t* sets = p.ints(p.find(USPH_FIELD_SET));
  std::vector<uint32_t> out;
  for (uint32_t i = 0; i < p.size(); ++i)
    if (sets[i] == set) out.push_back(i);
  return out;
}

// ---- the oscillating plate ---------------------------------------------------------------------

// Gray, Monaghan & Swift 2001, "SPH elastic dynamics", CMAME 190: a plate of length L, thickness
// H, clamped at x = 0, starts with the velocity of its first bending mode,
//   v_y(x) = V_f c0 f(x) / f(L),
//   f(x) = (cos kL + cosh kL)(cosh kx - cos kx) + (sin kL - sinh kL)(sinh kx - sin kx),
// kL = 1.875104 (cos kL cosh kL = -1), c0 = sqrt(K / rho) the speed of sound; thin-plate
// (plane strain) theory gives omega^2 = E H^2 k^4 / (12 rho (1 - nu^2)): T = 0.254 s for
// L = 0.2 m, H = 0.02 m, rho = 1000, E = 2 MPa, nu = 0.3975.
constexpr double kLength = 0.2, kThickness = 0.02, kRho = 1000, kE = 2e6, kNu = 0.3975, kVf = 0.01;
constexpr double kModeK = 1.875104 / kLength;

double mode_shape(double x) {
  const double k = kModeK, l = kLength;
  return (std::cos(k * l) + std::cosh(k * l)) * (std::cosh(k * x) - std::cos(k * x)) +
         (std::sin(k * l) - std::sinh(k * l)) * (std::sinh(k * x) - std::sin(k * x));
}

double plate_period() {
  const double omega2 = kE * kThickness * kThickness * std::pow(kModeK, 4) / (12 * kRho * (1 - kNu * kNu));
  return 2 * std::numbers::pi / std::sqrt(omega2);
}

struct Oscillation {
  std::vector<double> crossings;  // times the tip's mean y crosses 0
  std::vector<double> peaks;      // |y| at the extremes between crossings (the first before any)
};

// Runs the plate of scenes/elastic_plate.json at `spacing` with the first mode's velocity until
// `end`, recording the tip's mean displacement.
Oscillation run_plate(double spacing, double damping, double end) {
  std::string text = read_file(test::scene_dir / "elastic_plate.json");
  text = with_number(text, "spacing", fmt::format("{}", spacing));
  text = with_number(text, "min", fmt::format("[{}, -0.01]", -3 * spacing), "\"clamp\"");  // the clamp: 3 columns
  if (damping > 0) text = with_number(text, "rest_density", fmt::format("1000, \"damping\": {}", damping));
  auto loaded = test::load_scene(test::write_temp(fmt::format("plate_{}_{}.json", spacing, damping), text));
  engine::Simulation sim(loaded.scene);
  auto& p = sim.particles();
  const int x = p.find(USPH_FIELD_POSITION), v = p.find(USPH_FIELD_VELOCITY);
  const double bulk = kE / (3 * (1 - 2 * kNu));
  const double c0 = std::sqrt(bulk / kRho);
  std::vector<int32_t> tip_ids;
  const int32_t* id = p.ints(p.find(USPH_FIELD_ID));
  for (const uint32_t i : members(sim, "plate")) {
    p.floats(v, 0)[i] = 0;
    p.floats(v, 1)[i] = float(kVf * c0 * mode_shape(p.floats(x, 0)[i]) / mode_shape(kLength));
    if (p.floats(x, 0)[i] > kLength - spacing) tip_ids.push_back(id[i]);
  }
  REQUIRE(tip_ids.size() == std::size_t(std::lround(kThickness / spacing)));
  Oscillation out;
  double previous = 0, extreme = 0;
  while (sim.time() < end) {
    sim.step();
    double y = 0;
    for (const int32_t tip : tip_ids) y += p.floats(x, 1)[sim.index_of_id()[tip]];
    y /= double(tip_ids.size());
    REQUIRE(std::isfinite(y));
    extreme = std::max(extreme, std::abs(y));
    if ((previous > 0) != (y > 0) && sim.step_count() > 1) {
      const double t1 = sim.time() - sim.last_dt();
      out.crossings.push_back(t1 + sim.last_dt() * previous / (previous - y));
      out.peaks.push_back(extreme);
      extreme = 0;
    }
    previous = y;
  }
  return out;
}

}  // namespace

// Tolerance 5% (the issue's). The thin-plate period neglects shear and rotary inertia (a few
// tenths of a percent at L/H = 10). The SPH plate is softer than the continuum by an error of
// first order in s/H: the corrected kernel gradient is exact for linear fields only, and at the
// free surfaces, where the bending strain is largest, the one-sided neighborhood measures it a
// fraction of a spacing inward (measured, support 1.5 s: +5.4% at H/5, +3.1% at H/8, +2.5% at
// H/10; support 2 s: +12.9%, +6.0%, +4.3%). So the check runs at 6 and 8 particles across the
// thickness, and the finer one must be the closer. The tip's crossings of y = 0 are at T/2 and
// T (it starts at 0, moving up).
TEST_CASE("elastic: oscillating plate (Gray et al. 2001) has the thin-plate period") {
  const double expected = plate_period();
  CHECK(expected == doctest::Approx(0.254).epsilon(0.005));
  std::vector<double> errors;
  for (const double across : {6.0, 8.0}) {
    CAPTURE(across);
    const Oscillation o = run_plate(kThickness / across, 0, 1.1 * expected);
    REQUIRE(o.crossings.size() >= 2);
    const double period = o.crossings[1];
    const double from_half = 2 * (o.crossings[1] - o.crossings[0]);
    MESSAGE(fmt::format("plate at H/{:.0f}: period {:.4f} s from the second crossing, {:.4f} s from the half period "
                        "(analytic {:.4f} s); tip amplitude {:.4f} m then {:.4f} m",
                        across, period, from_half, expected, o.peaks[0], o.peaks[1]));
    CHECK(period == doctest::Approx(expected).epsilon(0.05));
    CHECK(from_half == doctest::Approx(expected).epsilon(0.05));
    // Without damping the amplitude holds (symplectic Euler conserves the energy of a linear
    // oscillator up to O(dt^2)): within 2% over half a period.
    CHECK(o.peaks[1] > 0.98 * o.peaks[0]);
    errors.push_back(std::abs(period / expected - 1));
  }
  CHECK(errors[1] < errors[0]);  // converges
}

// Rayleigh damping a = -damping v makes the mode's amplitude decay as exp(-damping t / 2); the
// amplitude must decay no faster than that (the scheme adds no damping of its own: within 1% of
// the amplitude over the half period between the first two extremes) and not much slower.
TEST_CASE("elastic: the plate's amplitude decays as the damping set") {
  constexpr double kDamping = 2;  // 1/s
  const Oscillation o = run_plate(kThickness / 6, kDamping, 1.1 * plate_period());
  REQUIRE(o.crossings.size() >= 2);
  const double ratio = o.peaks[1] / o.peaks[0];
  const double expected = std::exp(-0.5 * kDamping * (o.crossings[1] - o.crossings[0]));
  MESSAGE(fmt::format("damping {} 1/s: amplitude ratio over half a period {:.4f}, exp(-damping t / 2) = {:.4f}",
                      kDamping, ratio, expected));
  CHECK(ratio > expected - 0.01);
  CHECK(ratio < expected + 0.01);
}

// ---- the cantilever under its own weight -------------------------------------------------------

namespace {

// A 3D beam of square cross-section h x h and length L = 10 h, clamped at x = 0 by fixed
// particles, under gravity g; Rayleigh damping at twice the first mode's Euler–Bernoulli
// angular frequency omega_1 = 1.875^2 sqrt(E I / (rho A L^4)) (critical for that mode) brings it
// to rest: after 1.5 of its periods the tip is within 0.1% of its static deflection.
struct Cantilever {
  double deflection, analytic;
};

Cantilever run_cantilever(int across, double support_factor) {
  constexpr double kH = 0.04, kL = 10 * kH, kRhoBeam = 1000, kG = 9.81, kNuBeam = 0.3;
  const double s = kH / across;
  // E such that the static tip deflection is 1% of L (Euler–Bernoulli holds for small ones).
  const double e = 3 * kRhoBeam * kG * std::pow(kL, 4) / (2 * kH * kH * 0.01 * kL);
  const double omega1 = 1.875104 * 1.875104 * std::sqrt(e * kH * kH / (12 * kRhoBeam * std::pow(kL, 4)));
  const std::string text = fmt::format(R"({{ "usph_scene": 1, "dimension": 3, "spacing": {0}, "kernel": "wendland_c2",
  "support_factor": {1}, "time": {{ "end": 10 }}, "output": {{ "folder": "out/cantilever" }},
  "particle_sets": [
    {{ "name": "beam", "box": {{ "min": [0, 0, 0], "max": [{2}, {3}, {3}] }} }},
    {{ "name": "clamp", "box": {{ "min": [{4}, 0, 0], "max": [0, {3}, {3}] }}, "fixed": true }} ],
  "behaviors": [
    {{ "type": "gravity", "particles": ["beam"], "properties": {{ "acceleration": [0, {5}, 0] }} }},
    {{ "type": "elastic", "particles": ["beam", "clamp"],
       "properties": {{ "youngs_modulus": {6}, "poisson_ratio": {7}, "rest_density": {8}, "damping": {9} }} }} ] }})",
                                       s, support_factor, kL, kH, -3 * s, -kG, e, kNuBeam, kRhoBeam, 2 * omega1);
  auto loaded = test::load_scene(test::write_temp(fmt::format("cantilever_{}.json", across), text));
  engine::Simulation sim(loaded.scene);
  auto& p = sim.particles();
  const int x = p.find(USPH_FIELD_POSITION);
  std::vector<int32_t> tip_ids;
  const int32_t* id = p.ints(p.find(USPH_FIELD_ID));
  std::vector<double> rest_y;
  for (const uint32_t i : members(sim, "beam"))
    if (p.floats(x, 0)[i] > kL - s) tip_ids.push_back(id[i]), rest_y.push_back(p.floats(x, 1)[i]);
  const double end = 1.5 * 2 * std::numbers::pi / omega1;
  while (sim.time() < end) sim.step();
  double sag = 0;
  for (std::size_t k = 0; k < tip_ids.size(); ++k) sag += rest_y[k] - p.floats(x, 1)[sim.index_of_id()[tip_ids[k]]];
  return {sag / double(tip_ids.size()), 0.01 * kL};
}

}  // namespace

// Euler–Bernoulli: w = q L^4 / (8 E I) = 3 rho g L^4 / (2 E h^2) for q = rho g h^2, I = h^4 / 12;
// E is chosen for w = L / 100 (small deflection, where the theory holds). Tolerance 10% (the
// issue's), at 5 particles across h (1,250 particles, L/h = 10). The SPH beam is softer than
// the continuum by an error of first order in s/h, as the plate (its free surfaces' strain is
// measured a fraction of a spacing inward): measured +13.5% at h/4, +9.8% at h/5 — this check is
// at the edge of its tolerance, and a finer beam (h/8: about +6%) is beyond a CI test's time.
TEST_CASE("elastic: cantilever under its own weight has the Euler-Bernoulli deflection") {
  const Cantilever c = run_cantilever(5, 1.5);
  MESSAGE(fmt::format("cantilever at h/5 (support 1.5 s): tip deflection {:.5f} m, Euler-Bernoulli {:.5f} m ({:+.1f}%)",
                      c.deflection, c.analytic, 100 * (c.deflection / c.analytic - 1)));
  CHECK(c.deflection == doctest::Approx(c.analytic).epsilon(0.10));
}

// ---- rotation: no ghost forces ----------------------------------------------------------------

namespace {

// Root mean square of the bonds' strains |x_ij| / |X_ij| - 1: rotation-invariant, 0 for the rest
// shape, whatever the body's orientation.
double bond_strain(const engine::Simulation& sim) {
  const auto& p = sim.particles();
  const int x = p.find(USPH_FIELD_POSITION), list = p.find("elastic_reference");
  const uint32_t row = p.words_per_particle(list);
  double sum = 0;
  std::size_t bonds = 0;
  for (uint32_t i = 0; i < p.size(); ++i)
    for (int32_t k = 0; k < p.list_counts(list)[i]; ++k) {
      const uint32_t* entry = p.list_words(list) + i * row + 4 * k;
      const uint32_t j = sim.index_of_id()[entry[0]];
      double now = 0, rest = 0;
      for (int c = 0; c < 3; ++c) {
        const double d = double(p.floats(x, c)[j]) - p.floats(x, c)[i];
        const double r = std::bit_cast<float>(entry[1 + c]);
        now += d * d, rest += r * r;
      }
      const double strain = std::sqrt(now / rest) - 1;
      sum += strain * strain, ++bonds;
    }
  REQUIRE(bonds > 0);
  return std::sqrt(sum / double(bonds));
}

}  // namespace

// A cube of side a spun at omega about a body diagonal, in free flight, no damping. A corotated
// force sees no strain in a rotation; one that is not (a linear strain of F - I) sees a strain of
// order the angle turned and blows the body up within a turn. What a spinning body must have is
// the centrifugal stretch, rho omega^2 a^2 / E in order of magnitude (here 4e-3), breathing about
// its static value since the body starts unstretched. The check: over 10 turns the bond strain
// stays within the first turn's largest value, 10% allowed for the breathing's phase, and the
// angular velocity stays within 1% (no torque).
TEST_CASE("elastic: a spinning cube keeps its shape over 10 turns") {
  constexpr double kOmega = 2 * std::numbers::pi, kSide = 0.06, kE = 1e4;
  const std::string text = fmt::format(R"({{ "usph_scene": 1, "dimension": 3, "spacing": 0.01, "kernel": "wendland_c2",
  "time": {{ "end": 100 }}, "output": {{ "folder": "out/spin" }},
  "particle_sets": [ {{ "name": "cube", "box": {{ "min": [0, 0, 0], "max": [{0}, {0}, {0}] }} }} ],
  "behaviors": [ {{ "type": "elastic", "particles": ["cube"], "properties": {{ "youngs_modulus": {1}, "poisson_ratio": 0.3 }} }} ] }})",
                                       kSide, kE);
  auto loaded = test::load_scene(test::write_temp("spin.json", text));
  engine::Simulation sim(loaded.scene);
  auto& p = sim.particles();
  const int x = p.find(USPH_FIELD_POSITION), v = p.find(USPH_FIELD_VELOCITY);
  const double axis = 1 / std::sqrt(3.0), c = kSide / 2;
  const double w[3] = {kOmega * axis, kOmega * axis, kOmega * axis};
  auto angular_velocity = [&] {  // about the axis: L . n / (I . n n), by sums over the particles
    double l = 0, inertia = 0;
    for (uint32_t i = 0; i < p.size(); ++i) {
      const double r[3] = {p.floats(x, 0)[i] - c, p.floats(x, 1)[i] - c, p.floats(x, 2)[i] - c};
      const double u[3] = {p.floats(v, 0)[i], p.floats(v, 1)[i], p.floats(v, 2)[i]};
      const double cross[3] = {r[1] * u[2] - r[2] * u[1], r[2] * u[0] - r[0] * u[2], r[0] * u[1] - r[1] * u[0]};
      const double along = (r[0] + r[1] + r[2]) * axis;
      l += (cross[0] + cross[1] + cross[2]) * axis;
      inertia += r[0] * r[0] + r[1] * r[1] + r[2] * r[2] - along * along;
    }
    return l / inertia;
  };
  for (uint32_t i = 0; i < p.size(); ++i) {
    const double r[3] = {p.floats(x, 0)[i] - c, p.floats(x, 1)[i] - c, p.floats(x, 2)[i] - c};
    p.floats(v, 0)[i] = float(w[1] * r[2] - w[2] * r[1]);
    p.floats(v, 1)[i] = float(w[2] * r[0] - w[0] * r[2]);
    p.floats(v, 2)[i] = float(w[0] * r[1] - w[1] * r[0]);
  }
  const double turn = 2 * std::numbers::pi / kOmega;
  std::vector<double> largest(10, 0.0);
  while (sim.time() < 10 * turn) {
    sim.step();
    const int k = std::min(9, int(sim.time() / turn));
    largest[k] = std::max(largest[k], bond_strain(sim));
  }
  const double omega = angular_velocity();
  MESSAGE(fmt::format("spinning cube: largest RMS bond strain in turn 1 {:.3g}, in turn 10 {:.3g}; angular velocity "
                      "{:.4f} rad/s (started at {:.4f})",
                      largest[0], largest[9], omega, kOmega));
  CHECK(largest[0] < 0.02);
  for (int k = 1; k < 10; ++k) CHECK(largest[k] < 1.1 * largest[0]);
  CHECK(omega == doctest::Approx(kOmega).epsilon(0.01));
}

// ---- plasticity -------------------------------------------------------------------------------

namespace {

// A 2D bar (L = 0.1 m, H = 0.02 m, clamped at x = 0) bent by a load (gravity keyed on for
// 0.15 s, then off over 0.01 s), damped at twice its first mode's frequency so that it rests
// under the load and after it. Returns the tip's deflection under the load and after release.
struct Bend {
  double loaded, released;
};

Bend bend_bar(double elastic_limit) {
  constexpr double kL = 0.1, kH = 0.02, kS = kH / 5, kEBar = 2e6, kNuBar = 0.3, kLoad = 60;
  const double omega1 = 1.875104 * 1.875104 * std::sqrt(kEBar / (1 - kNuBar * kNuBar) * kH * kH / (12 * 1000 * std::pow(kL, 4)));
  const std::string text = fmt::format(R"({{ "usph_scene": 1, "dimension": 2, "spacing": {0}, "kernel": "wendland_c2",
  "support_factor": 1.5, "time": {{ "end": 10 }}, "output": {{ "folder": "out/bend" }},
  "particle_sets": [
    {{ "name": "bar", "box": {{ "min": [0, 0], "max": [{1}, {2}] }} }},
    {{ "name": "clamp", "box": {{ "min": [{3}, 0], "max": [0, {2}] }}, "fixed": true }} ],
  "behaviors": [
    {{ "type": "gravity", "particles": ["bar"],
       "properties": {{ "acceleration": {{ "keys": [[0, [0, {4}]], [0.15, [0, {4}]], [0.16, [0, 0]]] }} }} }},
    {{ "type": "elastic", "particles": ["bar", "clamp"],
       "properties": {{ "youngs_modulus": {5}, "poisson_ratio": {6}, "damping": {7}, "elastic_limit": {8} }} }} ] }})",
                                       kS, kL, kH, -3 * kS, -kLoad, kEBar, kNuBar, 2 * omega1, elastic_limit);
  auto loaded = test::load_scene(test::write_temp(fmt::format("bend_{}.json", elastic_limit), text));
  engine::Simulation sim(loaded.scene);
  auto& p = sim.particles();
  const int x = p.find(USPH_FIELD_POSITION);
  const int32_t* id = p.ints(p.find(USPH_FIELD_ID));
  std::vector<int32_t> tip_ids;
  std::vector<double> rest_y;
  for (const uint32_t i : members(sim, "bar"))
    if (p.floats(x, 0)[i] > kL - kS) tip_ids.push_back(id[i]), rest_y.push_back(p.floats(x, 1)[i]);
  auto sag = [&] {
    double sum = 0;
    for (std::size_t k = 0; k < tip_ids.size(); ++k) sum += rest_y[k] - p.floats(x, 1)[sim.index_of_id()[tip_ids[k]]];
    return sum / double(tip_ids.size());
  };
  Bend out{};
  while (sim.time() < 0.15) sim.step();
  out.loaded = sag();
  while (sim.time() < 0.32) sim.step();
  out.released = sag();
  return out;
}

}  // namespace

// The load bends the bar to a tip deflection of about L/10, a strain of about 2 delta H / L^2
// = 4% at the root. With no yield (the default elastic_limit) the bar springs back: the residual
// deflection is what the damped vibration has left after 0.16 s (under 2% of the loaded one).
// With a yield strain of 0.5%, far below the root's strain, the root flows plastically and the
// bar stays bent: more than half the deflection remains (elastic-perfectly-plastic theory keeps
// all but the elastic part, about elastic_limit / strain of it).
TEST_CASE("elastic: a bar bent past its elastic limit stays bent, below it springs back") {
  const Bend elastic = bend_bar(1000);
  const Bend plastic = bend_bar(0.005);
  MESSAGE(fmt::format("elastic bar: tip deflection {:.4f} m loaded, {:.5f} m released; plastic bar (limit 0.005): "
                      "{:.4f} m loaded, {:.4f} m released",
                      elastic.loaded, elastic.released, plastic.loaded, plastic.released));
  CHECK(elastic.loaded > 0.005);
  CHECK(std::abs(elastic.released) < 0.02 * elastic.loaded);
  CHECK(plastic.released > 0.5 * plastic.loaded);
}

// ---- floating -------------------------------------------------------------------------------------

// An elastic box (B = H = 0.1 m, rest density 500) in water (rest density 1000, depth 0.3 m): the
// fluid pushes on it as on boundary particles (Akinci et al. 2012) and the box feels the
// reaction (pass fluid_reaction), so it floats with the draft Archimedes gives, d = (500 / 1000)
// H = H / 2. It starts there, the water around it settled with the box held; after 1.5 s free
// the draft (the water level far from the box minus the box's lowest face) must be within one
// spacing of H / 2 (the issue's tolerance: the free surface and the box's faces are known to
// half a spacing each).
TEST_CASE("elastic: a box of half the water's density floats at half its height") {
  constexpr double kS = 0.01, kDepth = 0.3, kWidth = 0.8, kBox = 0.1;
  const double x0 = 0.5 * (kWidth - kBox), x1 = x0 + kBox, bottom = kDepth - kBox / 2;
  const std::string text = fmt::format(R"({{ "usph_scene": 1, "dimension": 2, "spacing": {0}, "kernel": "wendland_c2",
  "time": {{ "end": 10, "settle": {{ "duration": 1, "sets": ["left", "right", "below"] }} }}, "output": {{ "folder": "out/float" }},
  "particle_sets": [
    {{ "name": "left", "box": {{ "min": [0, 0], "max": [{1}, {2}] }} }},
    {{ "name": "right", "box": {{ "min": [{3}, 0], "max": [{4}, {2}] }} }},
    {{ "name": "below", "box": {{ "min": [{1}, 0], "max": [{3}, {5}] }} }},
    {{ "name": "box", "box": {{ "min": [{1}, {5}], "max": [{3}, {6}] }} }} ],
  "behaviors": [
    {{ "type": "gravity", "particles": ["left", "right", "below", "box"], "properties": {{ "acceleration": [0, -9.81] }} }},
    {{ "type": "box_walls", "particles": ["left", "right", "below", "box"], "properties": {{ "min": [0, 0], "max": [{4}, 1] }} }},
    {{ "type": "fluid", "particles": ["left", "right", "below"],
       "properties": {{ "speed_of_sound": 30, "viscosity": 1e-4, "artificial_viscosity": 0.05 }} }},
    {{ "type": "elastic", "particles": ["box"], "properties": {{ "youngs_modulus": 2e5, "poisson_ratio": 0.3, "rest_density": 500 }} }} ] }})",
                                       kS, x0, kDepth, x1, kWidth, bottom, bottom + kBox);
  auto loaded = test::load_scene(test::write_temp("float.json", text));
  engine::Simulation sim(loaded.scene);
  while (sim.time() < 1.5) sim.step();
  const auto water = test::sample(sim, "left");
  const auto box = test::sample(sim, "box");
  double level = 0;  // mean top of the water column near the tank's left wall
  std::vector<double> tops;
  for (std::size_t k = 0; k < water.x.size(); ++k)
    if (water.x[k] < 0.1) tops.push_back(water.y[k]);
  std::sort(tops.rbegin(), tops.rend());
  for (int k = 0; k < 10; ++k) level += tops[k] / 10;
  level += kS / 2;
  const double lowest = *std::min_element(box.y.begin(), box.y.end()) - kS / 2;
  const double draft = level - lowest;
  double mass = 0;
  for (const double m : box.mass) mass += m;
  MESSAGE(fmt::format("floating box: water level {:.4f} m, box bottom {:.4f} m, draft {:.4f} m (Archimedes {:.4f} m); "
                      "box mass {:.3f} kg/m",
                      level, lowest, draft, kBox / 2, mass));
  CHECK(mass == doctest::Approx(500 * kBox * kBox).epsilon(1e-5));
  CHECK(std::abs(draft - kBox / 2) < kS);
}

// ---- fracture -----------------------------------------------------------------------------------

namespace {

// Bonds of every particle, as (id, neighbor id) pairs.
std::vector<std::pair<int32_t, int32_t>> bonds(const engine::Simulation& sim) {
  const auto& p = sim.particles();
  const int list = p.find("elastic_reference");
  const int32_t* id = p.ints(p.find(USPH_FIELD_ID));
  const uint32_t row = p.words_per_particle(list);
  std::vector<std::pair<int32_t, int32_t>> out;
  for (uint32_t i = 0; i < p.size(); ++i)
    for (int32_t k = 0; k < p.list_counts(list)[i]; ++k) out.emplace_back(id[i], int32_t(p.list_words(list)[i * row + 4 * k]));
  std::sort(out.begin(), out.end());
  return out;
}

// A soft 2D block pulled apart (initial velocity v_x = rate (x - centre), the elastic force too
// weak to stop it): along x its bonds stretch by about rate t. With a rupture strain of 5% the
// bonds along x break once stretched past it — in both particles' lists alike — while the bonds
// across (y) hold; with the default rupture strain none breaks. (The lattice's 8 neighbors within
// the support 1.5 s: the diagonal bonds stretch by about half as much as those along x.)
struct Pulled {
  std::vector<std::pair<int32_t, int32_t>> before, after;
};

Pulled pull_apart(const std::string& properties) {
  const std::string text = fmt::format(R"({{ "usph_scene": 1, "dimension": 2, "spacing": 0.01, "kernel": "wendland_c2",
  "support_factor": 1.5, "time": {{ "end": 1 }}, "output": {{ "folder": "out/pull" }},
  "particle_sets": [ {{ "name": "block", "box": {{ "min": [0, 0], "max": [0.1, 0.04] }} }} ],
  "behaviors": [ {{ "type": "elastic", "particles": ["block"], "properties": {{ "youngs_modulus": 10 {0} }} }} ] }})",
                                       properties);
  auto loaded = test::load_scene(test::write_temp("pull.json", text));
  engine::Simulation sim(loaded.scene);
  auto& p = sim.particles();
  const int x = p.find(USPH_FIELD_POSITION), v = p.find(USPH_FIELD_VELOCITY);
  for (uint32_t i = 0; i < p.size(); ++i) p.floats(v, 0)[i] = float(2.0 * (p.floats(x, 0)[i] - 0.05));
  sim.step();
  Pulled out;
  out.before = bonds(sim);
  while (sim.time() < 0.06) sim.step();  // x stretched by 12%: the diagonal bonds by 6%
  out.after = bonds(sim);
  return out;
}

}  // namespace

TEST_CASE("elastic: bonds stretched past the rupture strain break, in both lists") {
  const Pulled kept = pull_apart("");
  const Pulled pulled = pull_apart(R"(, "plastic_limit": 0.05)");
  const auto& broken = pulled.after;
  MESSAGE(fmt::format("pulled block: {} bonds at first, {} after with the default rupture strain, {} with 5%",
                      kept.before.size(), kept.after.size(), broken.size()));
  CHECK(kept.after == kept.before);
  CHECK(pulled.before == kept.before);
  // Symmetric: every bond i -> j has its j -> i.
  for (const auto& [a, b] : broken) CHECK(std::binary_search(broken.begin(), broken.end(), std::pair{b, a}));
  // What is left: bonds with no x extent (the columns' vertical bonds, 2 per inner particle of a
  // column of 4: 3 pairs, 10 columns, both directions).
  CHECK(broken.size() == 2 * 3 * 10);
}

// ---- a lone elastic particle --------------------------------------------------------------------

// The SDK gives a behavior no way to refuse a scene before the run, and a lone particle is an
// ordinary input a pass must take (usph conform runs one): an elastic particle without bonds (a
// set of one particle, or one farther than the support from any other elastic particle) carries
// no stress and moves under the other forces alone — here it falls freely at g — and shows 0 in
// its frames' `elastic_reference_count`.
// Two particles one support radius apart (support_factor 1): neither is within the other's
// support, so neither has a bond. (A set of one particle is refused: tests/bad_scenes.)
TEST_CASE("elastic: a particle without bonds falls freely") {
  const std::string text = R"({ "usph_scene": 1, "dimension": 2, "spacing": 0.01, "support_factor": 1,
  "time": { "end": 1, "fixed_step": 5e-5 }, "output": { "folder": "out/lone" },
  "particle_sets": [ { "name": "pebble", "box": { "min": [0, 0], "max": [0.02, 0.01] } } ],
  "behaviors": [ { "type": "gravity", "particles": ["pebble"], "properties": { "acceleration": [0, -9.81] } },
                 { "type": "elastic", "particles": ["pebble"] } ] })";
  auto loaded = test::load_scene(test::write_temp("lone.json", text));
  engine::Simulation sim(loaded.scene);
  REQUIRE(sim.particles().size() == 2);
  for (int s = 0; s < 100; ++s) sim.step();
  const auto& p = sim.particles();
  for (uint32_t i = 0; i < 2; ++i) {
    CHECK(p.list_counts(p.find("elastic_reference"))[i] == 0);
    CHECK(p.floats(p.find(USPH_FIELD_VELOCITY), 1)[i] == doctest::Approx(-9.81 * sim.time()).epsilon(1e-5));
  }
}

// ---- the example scene ----------------------------------------------------------------------------

// scenes/elastic_ball.json: a rubber ball (rest density 400) thrown into a pool and a plastic clay
// bar (1200) dropping flat into it. Until the ball is in the water (0.35 s) every value stays
// finite, the ball keeps its shape within 10% of its diameter and every bond of it (nothing in
// it yields or breaks), and both bodies stay above the floor.
TEST_CASE("elastic: the ball scene runs") {
  auto loaded = test::load_scene(test::scene_dir / "elastic_ball.json");
  engine::Simulation sim(loaded.scene);
  sim.step();
  const std::size_t ball_bonds = [&] {
    const auto& p = sim.particles();
    const int list = p.find("elastic_reference"), set = test::set_index(sim, "ball");
    const int32_t* sets = p.ints(p.find(USPH_FIELD_SET));
    std::size_t n = 0;
    for (uint32_t i = 0; i < p.size(); ++i) n += sets[i] == set ? std::size_t(p.list_counts(list)[i]) : 0;
    return n;
  }();
  while (sim.time() < 0.35) sim.step();
  const auto ball = test::sample(sim, "ball");
  const auto bar = test::sample(sim, "bar");
  for (const auto* s : {&ball, &bar})
    for (std::size_t k = 0; k < s->x.size(); ++k) REQUIRE((std::isfinite(s->x[k]) && std::isfinite(s->y[k]) && s->y[k] > 0));
  const double width = *std::max_element(ball.x.begin(), ball.x.end()) - *std::min_element(ball.x.begin(), ball.x.end());
  const double height = *std::max_element(ball.y.begin(), ball.y.end()) - *std::min_element(ball.y.begin(), ball.y.end());
  MESSAGE(fmt::format("ball at 0.35 s: {:.3f} m wide, {:.3f} m high (0.15 m at rest), {} bonds", width, height, ball_bonds));
  CHECK(std::abs(width - 0.15) < 0.016);
  CHECK(std::abs(height - 0.15) < 0.016);
  const auto& p = sim.particles();
  const int list = p.find("elastic_reference"), set = test::set_index(sim, "ball");
  const int32_t* sets = p.ints(p.find(USPH_FIELD_SET));
  std::size_t now = 0;
  for (uint32_t i = 0; i < p.size(); ++i) now += sets[i] == set ? std::size_t(p.list_counts(list)[i]) : 0;
  CHECK(now == ball_bonds);
}

// ---- melting and freezing: weight transitions ------------------------------------------------------

// A block keyed from elastic to fluid (0.1 to 0.3 s) and back (0.4 to 0.5 s): while elastic it
// stands (its top within a spacing of where it started), as a fluid it slumps and spreads, and
// once elastic again it keeps the shape it froze in (the width moves by less than a spacing over
// the last 0.1 s) — its particles dropped their bonds when the elastic weight fell to 0 and took
// new ones, in the slumped shape, when it rose again. The candle's wax does this over temperature.
TEST_CASE("elastic: a block melts into a fluid and freezes in its new shape") {
  const std::string text = R"({ "usph_scene": 1, "dimension": 2, "spacing": 0.01, "kernel": "wendland_c2",
  "time": { "end": 1, "max_step": 0.001 }, "output": { "folder": "out/melt" },
  "particle_sets": [ { "name": "block", "box": { "min": [0.3, 0.0], "max": [0.5, 0.2] } } ],
  "behaviors": [
    { "type": "gravity", "particles": ["block"], "properties": { "acceleration": [0, -9.81] } },
    { "type": "box_walls", "particles": ["block"], "properties": { "min": [0, 0], "max": [0.8, 0.6] } },
    { "type": "elastic", "tracks": [ { "particles": ["block"], "keys": [[0.1, 1], [0.3, 0], [0.4, 0], [0.5, 1]] } ],
      "properties": { "youngs_modulus": 2e5, "poisson_ratio": 0.3, "damping": 5 } },
    { "type": "fluid", "tracks": [ { "particles": ["block"], "keys": [[0.1, 0], [0.3, 1], [0.4, 1], [0.5, 0]] } ],
      "properties": { "speed_of_sound": 20, "viscosity": 1e-4, "artificial_viscosity": 0.05 } } ] })";
  auto loaded = test::load_scene(test::write_temp("melt.json", text));
  engine::Simulation sim(loaded.scene);
  auto extent = [&] {
    const auto s = test::sample(sim, "block");
    return std::pair{*std::max_element(s.x.begin(), s.x.end()) - *std::min_element(s.x.begin(), s.x.end()),
                     *std::max_element(s.y.begin(), s.y.end())};
  };
  auto bonds_now = [&] {
    const auto& p = sim.particles();
    const int list = p.find("elastic_reference");
    std::size_t n = 0;
    for (uint32_t i = 0; i < p.size(); ++i) n += std::size_t(p.list_counts(list)[i]);
    return n;
  };
  while (sim.time() < 0.1) sim.step();
  const auto solid = extent();
  const std::size_t solid_bonds = bonds_now();
  while (sim.time() < 0.4) sim.step();
  const std::size_t molten_bonds = bonds_now();
  const auto molten = extent();
  while (sim.time() < 0.5) sim.step();
  const auto frozen = extent();
  while (sim.time() < 0.6) sim.step();
  const auto later = extent();
  MESSAGE(fmt::format("block: {:.3f} m wide, top {:.3f} m solid; {:.3f} m, {:.3f} m molten; {:.3f} m frozen, {:.3f} m "
                      "0.1 s later; bonds {} solid, {} molten",
                      solid.first, solid.second, molten.first, molten.second, frozen.first, later.first, solid_bonds,
                      molten_bonds));
  CHECK(solid.second > 0.195 - 0.01);
  CHECK(solid_bonds > 0);
  CHECK(molten_bonds == 0);
  CHECK(molten.first > solid.first + 0.1);  // slumped
  CHECK(std::abs(later.first - frozen.first) < 0.01);
  CHECK(bonds_now() > 0);
}

// ---- bonds stay mutual when a neighbor's weight rises later ----------------------------------------

// The force V_i V_j (Q_i + Q_j) grad W is the energy's gradient only when j's bonds hold i
// whenever i's hold j. A block whose right half turns elastic 5 ms after its left half (the
// candle's wax freezing against wax that froze before): the new particles bond to their elastic
// neighbors, and those bond back in the same step (pass adopt). Every bond must then be found in
// both lists, with rest vectors exactly opposite, and bonds must cross the seam. (With one-way
// bonds the refrozen side of the candle flew off.)
TEST_CASE("elastic: a particle whose weight rises later is bonded both ways") {
  const std::string text = R"({ "usph_scene": 1, "dimension": 2, "spacing": 0.01,
  "time": { "end": 1, "fixed_step": 1e-4 }, "output": { "folder": "out/mutual" },
  "particle_sets": [ { "name": "early", "box": { "min": [0, 0], "max": [0.1, 0.1] } },
                     { "name": "late", "box": { "min": [0.1, 0], "max": [0.2, 0.1] } } ],
  "behaviors": [
    { "type": "elastic", "tracks": [ { "particles": ["early"] },
                                     { "particles": ["late"], "keys": [[0.005, 0], [0.0051, 1]] } ],
      "properties": { "youngs_modulus": 1e5 } } ] })";
  auto loaded = test::load_scene(test::write_temp("mutual.json", text));
  engine::Simulation sim(loaded.scene);
  while (sim.time() < 0.01) sim.step();
  const auto& p = sim.particles();
  const int list = p.find("elastic_reference"), id = p.find(USPH_FIELD_ID), set = p.find(USPH_FIELD_SET);
  std::map<int32_t, uint32_t> index;
  for (uint32_t i = 0; i < p.size(); ++i) index[p.ints(id)[i]] = i;
  const uint32_t capacity = p.info(list).capacity, words = p.info(list).components;
  auto entry = [&](uint32_t i, int k) { return p.list_words(list) + (std::size_t(i) * capacity + k) * words; };
  std::size_t bonds = 0, across = 0, one_way = 0;
  for (uint32_t i = 0; i < p.size(); ++i)
    for (int k = 0; k < p.list_counts(list)[i]; ++k) {
      const uint32_t* e = entry(i, k);
      const uint32_t j = index.at(int32_t(e[0]));
      ++bonds;
      across += p.ints(set)[i] != p.ints(set)[j];
      bool back = false;
      for (int b = 0; b < p.list_counts(list)[j]; ++b) {
        const uint32_t* f = entry(j, b);
        if (int32_t(f[0]) != p.ints(id)[i]) continue;
        back = std::bit_cast<float>(f[1]) == -std::bit_cast<float>(e[1]) && std::bit_cast<float>(f[2]) == -std::bit_cast<float>(e[2]);
      }
      one_way += !back;
    }
  MESSAGE(fmt::format("{} bonds, {} across the seam, {} one-way", bonds, across, one_way));
  CHECK(across > 0);
  CHECK(one_way == 0);
}
