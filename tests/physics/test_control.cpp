// Animation input (engine/core/animation.*) and control particles (plugins/control, Thuerey,
// Keiser, Pauly & Ruede 2006).
//
// - Animation: two frames of one cube, the second 1 m further along x, played at 10 frames/s:
//   per-vertex linear interpolation puts every sample 0.5 m along at t = 0.05 s, moving at
//   1 m / 0.1 s = 10 m/s. Exact in float up to rounding: tolerance 1e-5 m.
// - A malformed frame is refused before the run, naming the file and the line.
// - Control particles take up no volume (Thuerey et al.): at "volume": 0 a fluid's density with
//   control particles inside equals its density without them (to float rounding, 1e-6); with
//   the volume of a lattice particle they would count as Akinci boundary particles and raise it
//   by about the fluid's own share (checked > 50%), which shows the check can fail.
// - With attraction_strength and velocity_influence 0 the control behavior adds nothing: the
//   run is bit for bit the run without it, and the blob falls freely (centroid drop g t^2 / 2,
//   1%: the fluid's internal forces sum to zero, Monaghan 1992).
// - A 2D fluid blob (no gravity) follows a target, a disc of control particles of its own size,
//   that starts moving at 0.5 m/s along a circle of radius R. The velocity force relaxes the
//   blob's velocity to the target's at rate beta (a first-order lag), so, even without the
//   attraction, the blob's centroid trails by at most v / beta from the start (the blob starts
//   at rest) plus (v^2 / R) T / beta over time T (the steady velocity lag a / beta under the
//   centripetal acceleration a = v^2 / R, integrated); the attraction, which pulls the edge
//   particles back into the target, only makes it smaller. Stated distance: that plus one
//   spacing (the lattice is discrete). Checked at two spacings and strengths; the target moves
//   0.2 m meanwhile, so a blob left behind fails.
#include "support.hpp"

#include <usph/standard_names.h>

#include <fmt/format.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <map>

using namespace usph;

namespace {

std::filesystem::path temp_folder(const std::string& name) {
  const auto folder = usph::test::scratch_dir() / name;
  std::filesystem::remove_all(folder);
  std::filesystem::create_directories(folder);
  return folder;
}

void write_text(const std::filesystem::path& file, const std::string& text) {
  std::ofstream out(file);
  out << text;
}

// A cube of edge 0.2 at x offset `dx`, as an OBJ (8 vertices, 12 triangles).
std::string cube_obj(double dx) {
  std::string s = "o cube\n";
  for (int i = 0; i < 8; ++i)
    s += fmt::format("v {} {} {}\n", dx + 0.2 * (i >> 2 & 1), 0.2 * (i >> 1 & 1), 0.2 * (i & 1));
  const int faces[12][3] = {{0, 1, 3}, {0, 3, 2}, {4, 6, 7}, {4, 7, 5}, {0, 4, 5}, {0, 5, 1},
                            {2, 3, 7}, {2, 7, 6}, {0, 2, 6}, {0, 6, 4}, {1, 5, 7}, {1, 7, 3}};
  for (const auto& f : faces) s += fmt::format("f {} {} {}\n", f[0] + 1, f[1] + 1, f[2] + 1);
  return s;
}

std::map<int32_t, std::array<float, 3>> positions_by_id(const engine::ParticleStore& p, int set) {
  std::map<int32_t, std::array<float, 3>> out;
  const int x = p.find(USPH_FIELD_POSITION);
  for (uint32_t i = 0; i < p.size(); ++i)
    if (p.ints(p.find(USPH_FIELD_SET))[i] == set)
      out[p.ints(p.find(USPH_FIELD_ID))[i]] = {p.floats(x, 0)[i], p.floats(x, 1)[i], p.floats(x, 2)[i]};
  return out;
}

std::string cube_scene(const std::string& folder, const std::string& sample) {
  return fmt::format(R"({{ "dimension": 3, "spacing": 0.05, "time": {{ "fixed_step": 0.005, "end": 1 }},
    "particle_sets": [ {{ "name": "target", "volume": 0,
      "animation": {{ "frames": "{}/cube_%d.obj", "frame_rate": 10, "sample": "{}" }} }} ],
    "behaviors": [ {{ "type": "gravity", "particles": ["target"] }} ] }})",
                     folder, sample);
}

}  // namespace

TEST_CASE("animation: two frames of a mesh 1 m apart move the samples 0.5 m at the middle time") {
  const auto folder = temp_folder("animation_cube");
  write_text(folder / "cube_0.obj", cube_obj(0.0));
  write_text(folder / "cube_1.obj", cube_obj(1.0));
  for (const char* sample : {"surface", "volume", "vertices"}) {
    CAPTURE(sample);
    auto loaded = test::load_scene(test::write_temp("animation_cube.json", cube_scene(folder.string(), sample)));
    engine::Simulation sim(loaded.scene);
    const auto& p = sim.particles();
    REQUIRE(p.size() > 0);
    const auto start = positions_by_id(p, 0);
    for (int k = 0; k < 10; ++k) sim.step();  // gravity acts on none of them: they are kinematic
    REQUIRE(sim.time() == doctest::Approx(0.05).epsilon(1e-12));
    const auto middle = positions_by_id(p, 0);
    const int v = p.find(USPH_FIELD_VELOCITY);
    for (const auto& [id, x] : middle) {
      const auto& x0 = start.at(id);
      REQUIRE(std::fabs(x[0] - x0[0] - 0.5f) < 1e-5f);
      REQUIRE(std::fabs(x[1] - x0[1]) < 1e-6f);
      REQUIRE(std::fabs(x[2] - x0[2]) < 1e-6f);
    }
    for (uint32_t i = 0; i < p.size(); ++i) REQUIRE(p.floats(v, 0)[i] == doctest::Approx(10.0).epsilon(1e-5));
    MESSAGE(fmt::format("{}: {} samples moved 0.5 m at t = 0.05 s", sample, p.size()));
  }
}

TEST_CASE("animation: a malformed or missing frame is refused before the run, naming the file and line") {
  const auto folder = temp_folder("animation_bad");
  write_text(folder / "cube_0.obj", cube_obj(0.0));
  std::string bad = cube_obj(1.0);
  bad.replace(bad.find("v 1 0 0.2"), 9, "v 1 zero 0.2");  // the second vertex, line 3
  write_text(folder / "cube_1.obj", bad);
  const auto file = test::write_temp("animation_bad.json", cube_scene(folder.string(), "surface"));
  engine::SceneErrors errors(file);
  engine::read_scene(file, errors);
  REQUIRE(errors.size() == 1);
  const std::string message = errors.joined();
  MESSAGE(message);
  CHECK(message.find("/particle_sets/0/animation/frames") != std::string::npos);
  CHECK(message.find((folder / "cube_1.obj").string() + ":3: malformed vertex: 'zero' is not a number") != std::string::npos);

  std::filesystem::remove(folder / "cube_1.obj");
  const auto missing = test::write_temp("animation_missing.json",
                                        fmt::format(R"({{ "dimension": 3, "spacing": 0.05, "particle_sets": [ {{ "animation":
      {{ "frames": "{}/cube_%d.obj", "frame_count": 2 }} }} ] }})", folder.string()));
  engine::SceneErrors missing_errors(missing);
  engine::read_scene(missing, missing_errors);
  MESSAGE(missing_errors.joined());
  CHECK(missing_errors.joined().find((folder / "cube_1.obj").string() + ": missing frame") != std::string::npos);

  const auto none = test::write_temp("animation_none.json",
                                     fmt::format(R"({{ "dimension": 3, "spacing": 0.05, "particle_sets": [ {{ "animation":
      {{ "frames": "{}/horse_%04d.obj" }} }} ] }})", folder.string()));
  engine::SceneErrors none_errors(none);
  engine::read_scene(none, none_errors);
  MESSAGE(none_errors.joined());
  CHECK(none_errors.joined().find("matches no file") != std::string::npos);
}

namespace {

// A 2D blob of fluid (a disc of radius r at the origin of the circle's top) and a disc of control
// particles; `control` is the control behavior's properties, or empty for none.
std::string blob_scene(double spacing, const std::string& control_set, const std::string& control, bool gravity = true) {
  return fmt::format(R"({{ "dimension": 2, "spacing": {0}, "time": {{ "fixed_step": {1}, "end": 10 }},
    "particle_sets": [ {{ "name": "blob", "sphere": {{ "center": [0, 0], "radius": 0.05 }} }}{2} ],
    "behaviors": [
      {{ "type": "fluid", "particles": ["blob"], "properties": {{ "speed_of_sound": 10, "viscosity": 1e-4 }} }},
      {{ "type": "gravity", "particles": ["blob"], "properties": {{ "acceleration": [0, {4}] }} }}{3} ] }})",
                     spacing, 0.03 * spacing, control_set.empty() ? "" : ", " + control_set,
                     control.empty() ? "" : R"(, { "type": "control", "particles": ["blob"], "properties": )" + control + " }",
                     gravity ? -9.81 : 0.0);
}

std::array<double, 2> centroid(const engine::ParticleStore& p, int set) {
  const int x = p.find(USPH_FIELD_POSITION);
  double sx = 0, sy = 0, n = 0;
  for (uint32_t i = 0; i < p.size(); ++i)
    if (p.ints(p.find(USPH_FIELD_SET))[i] == set) sx += p.floats(x, 0)[i], sy += p.floats(x, 1)[i], n += 1;
  return {sx / n, sy / n};
}

std::map<int32_t, float> density_by_id(const engine::ParticleStore& p) {
  std::map<int32_t, float> out;
  for (uint32_t i = 0; i < p.size(); ++i)
    if (p.ints(p.find(USPH_FIELD_SET))[i] == 0) out[p.ints(p.find(USPH_FIELD_ID))[i]] = p.floats(p.find("density"))[i];
  return out;
}

}  // namespace

TEST_CASE("control: control particles take up no volume in the fluid's density") {
  const double s = 0.005;
  // Control particles on a lattice shifted half a spacing, inside the blob.
  const std::string inside = fmt::format(R"({{ "name": "control", "fixed": true, "volume": 0,
      "sphere": {{ "center": [{0}, {0}], "radius": 0.04 }} }})", 0.5 * s);
  const std::string with_volume = fmt::format(R"({{ "name": "control", "fixed": true,
      "sphere": {{ "center": [{0}, {0}], "radius": 0.04 }} }})", 0.5 * s);
  const std::string steer = R"({ "attraction_strength": 100, "velocity_influence": 10 })";
  auto density_after_a_step = [&](const std::string& text, const char* name) {
    auto loaded = test::load_scene(test::write_temp(name, text));
    engine::Simulation sim(loaded.scene);
    sim.step();
    return density_by_id(sim.particles());
  };
  const auto alone = density_after_a_step(blob_scene(s, "", ""), "control_alone.json");
  const auto ghosts = density_after_a_step(blob_scene(s, inside, steer), "control_ghosts.json");
  const auto solids = density_after_a_step(blob_scene(s, with_volume, steer), "control_solids.json");
  REQUIRE(alone.size() == ghosts.size());
  double worst = 0;
  for (const auto& [id, rho] : alone) worst = std::max(worst, std::fabs(double(ghosts.at(id)) - rho) / rho);
  MESSAGE(fmt::format("largest relative density change with volume-free control particles: {:.2e}", worst));
  CHECK(worst <= 1e-6);
  // With a volume they are boundary particles: somewhere the density rises by more than half.
  double most = 0;
  for (const auto& [id, rho] : alone) most = std::max(most, double(solids.at(id)) / rho - 1);
  MESSAGE(fmt::format("with a lattice particle's volume they raise it by up to {:.0f}%", 100 * most));
  CHECK(most > 0.5);
}

TEST_CASE("control: attraction_strength 0 adds nothing, bit for bit; the blob falls freely") {
  const double s = 0.005;
  const std::string target = R"({ "name": "control", "fixed": true, "volume": 0, "sphere": { "center": [0, 0], "radius": 0.05 } })";
  auto run = [&](const std::string& control, const char* name) {
    auto loaded = test::load_scene(test::write_temp(name, blob_scene(s, target, control)));
    engine::Simulation sim(loaded.scene);
    for (int k = 0; k < 200; ++k) sim.step();
    return std::make_pair(positions_by_id(sim.particles(), 0), sim.time());
  };
  const auto [without, t] = run("", "control_without.json");
  const auto [off, t_off] = run(R"({ "attraction_strength": 0, "velocity_influence": 0 })", "control_off.json");
  REQUIRE(t == t_off);
  REQUIRE(without.size() == off.size());
  for (const auto& [id, x] : without) REQUIRE(std::memcmp(x.data(), off.at(id).data(), sizeof(x)) == 0);
  double y = 0;
  for (const auto& [id, x] : off) y += x[1];
  y /= double(off.size());
  const double drop = -y, expected = 0.5 * 9.81 * t * t;
  MESSAGE(fmt::format("centroid dropped {:.5f} m in {} s; g t^2 / 2 = {:.5f} m", drop, t, expected));
  CHECK(drop == doctest::Approx(expected).epsilon(0.01));
}

namespace {

// Frames of a disc of control points (radius 0.05, lattice of the spacing) whose centre moves at
// `speed` along a circle of radius R about (0, -R), starting at the origin; as OBJ point files.
void write_circling_target(const std::filesystem::path& folder, double spacing, double speed, double R, int frames,
                           double rate) {
  std::vector<std::array<double, 2>> disc;
  const int n = static_cast<int>(std::floor(0.05 / spacing));
  for (int i = -n; i <= n; ++i)
    for (int j = -n; j <= n; ++j)
      if (std::hypot(i, j) * spacing <= 0.05) disc.push_back({i * spacing, j * spacing});
  for (int f = 0; f < frames; ++f) {
    const double angle = speed / R * (f / rate);
    const double cx = R * std::sin(angle), cy = -R + R * std::cos(angle);
    std::string text;
    for (const auto& d : disc) text += fmt::format("v {} {} 0\n", cx + d[0], cy + d[1]);
    write_text(folder / fmt::format("target_{:03d}.obj", f), text);
  }
}

void check_follows(double spacing, double alpha, double beta) {
  const double speed = 0.5, R = 0.2, rate = 50, T = 0.4;
  const auto folder = temp_folder(fmt::format("control_circle_{}", spacing));
  write_circling_target(folder, spacing, speed, R, 22, rate);
  const std::string target = fmt::format(R"({{ "name": "control", "volume": 0,
      "animation": {{ "frames": "{}/target_%03d.obj", "frame_rate": {}, "sample": "vertices" }} }})",
                                         folder.string(), rate);
  const std::string control = fmt::format(R"({{ "attraction_strength": {}, "velocity_influence": {} }})", alpha, beta);
  auto loaded = test::load_scene(test::write_temp("control_circle.json", blob_scene(spacing, target, control, false)));
  engine::Simulation sim(loaded.scene);
  const double bound = speed / beta + speed * speed / R * T / beta + spacing;
  double worst = 0;
  while (sim.time() < T - 1e-9) {
    sim.step();
    const auto blob = centroid(sim.particles(), 0), aim = centroid(sim.particles(), 1);
    worst = std::max(worst, std::hypot(blob[0] - aim[0], blob[1] - aim[1]));
  }
  const auto aim = centroid(sim.particles(), 1);
  MESSAGE(fmt::format("spacing {}, alpha {}, beta {}: the blob's centroid stayed within {:.4f} m of the target's (bound "
                      "{:.4f} m); target at ({:.3f}, {:.3f}) after {:.2f} s",
                      spacing, alpha, beta, worst, bound, aim[0], aim[1], sim.time()));
  CHECK(worst <= bound);
  CHECK(std::hypot(aim[0], aim[1]) > 0.18);  // the target went somewhere: 0.2 m of arc (chord 0.19 m)
}

}  // namespace

TEST_CASE("control: a fluid blob follows a target moving at 0.5 m/s along a circle") {
  check_follows(0.005, 2000, 90);
  check_follows(0.0065, 500, 40);
}

