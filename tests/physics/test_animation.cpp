// Animation input (engine/core/animation.*, engine/core/channel.*): PLY mesh frames, changes of
// topology, and a behavior's property from a channel file.
//
// - Two frames of one cube 1 m apart along x at 10 frames/s, the first an ASCII PLY, the second
//   a binary one: per-vertex linear interpolation puts every sample 0.5 m along at t = 0.05 s,
//   moving at 10 m/s (float rounding: 1e-5 m).
// - A change of topology (a cube of 8 vertices, then a larger, shifted box of 14 vertices with
//   each face split in four): the samples keep their count and ids; on the new frame each surface
//   sample lies on the new surface (the closest-point correspondence puts it there exactly:
//   1e-5 m, float rounding), each volume sample inside the new box or on its surface, each vertex
//   sample on a vertex of the new frame; between the two frames a sample moves on a straight
//   line; and on the next frame of the new topology (the box 1 m further) it follows per vertex
//   again (0.5 m at the middle time).
// - A channel file (CSV: frame, values) keys a property: the value half-way between two frames
//   is the mean of their rows (linear, as keys are), and gravity's acceleration from a channel
//   ramping linearly a_y = -k t gives a particle the velocity -k t^2 / 2 (the integral; the
//   explicit step's error is at most |da/dt| T dt, the stated tolerance).
#include "support.hpp"

#include "animation.hpp"

#include <usph/standard_names.h>

#include <fmt/format.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <map>
#include <set>

using namespace usph;

namespace {

using Vec = std::array<double, 3>;

std::filesystem::path fresh_folder(const std::string& name) {
  const auto folder = usph::test::scratch_dir() / name;
  std::filesystem::remove_all(folder);
  std::filesystem::create_directories(folder);
  return folder;
}

struct TriangleMesh {
  std::vector<Vec> vertices;
  std::vector<std::array<int, 3>> triangles;
};

// A box [lo, lo + size]^3 of 8 vertices and 12 outward triangles.
TriangleMesh box8(Vec lo, double size) {
  TriangleMesh m;
  for (int i = 0; i < 8; ++i) m.vertices.push_back({lo[0] + size * (i >> 2 & 1), lo[1] + size * (i >> 1 & 1), lo[2] + size * (i & 1)});
  m.triangles = {{0, 1, 3}, {0, 3, 2}, {4, 6, 7}, {4, 7, 5}, {0, 4, 5}, {0, 5, 1},
                 {2, 3, 7}, {2, 7, 6}, {0, 2, 6}, {0, 6, 4}, {1, 5, 7}, {1, 7, 3}};
  return m;
}

// The same box with each face split in four around its centre: 14 vertices, 24 triangles.
TriangleMesh box14(Vec lo, double size) {
  TriangleMesh m = box8(lo, size), split;
  split.vertices = m.vertices;
  for (std::size_t f = 0; f < m.triangles.size(); f += 2) {  // a face: two triangles sharing the diagonal
    const auto& a = m.triangles[f];
    const auto& b = m.triangles[f + 1];
    const int quad[4] = {a[0], a[1], a[2], b[2]};
    Vec centre{0, 0, 0};
    for (int k : quad)
      for (int c = 0; c < 3; ++c) centre[c] += m.vertices[k][c] / 4;
    const int mid = static_cast<int>(split.vertices.size());
    split.vertices.push_back(centre);
    for (int k = 0; k < 4; ++k) split.triangles.push_back({quad[k], quad[(k + 1) % 4], mid});
  }
  return split;
}

void write_ascii_ply(const std::filesystem::path& file, const TriangleMesh& m) {
  std::ofstream out(file);
  out << fmt::format("ply\nformat ascii 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\n"
                     "element face {}\nproperty list uchar int vertex_indices\nend_header\n",
                     m.vertices.size(), m.triangles.size());
  for (const Vec& v : m.vertices) out << fmt::format("{} {} {}\n", v[0], v[1], v[2]);
  for (const auto& t : m.triangles) out << fmt::format("3 {} {} {}\n", t[0], t[1], t[2]);
}

void write_binary_ply(const std::filesystem::path& file, const TriangleMesh& m) {
  std::ofstream out(file, std::ios::binary);
  out << fmt::format("ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty float x\nproperty float y\n"
                     "property float z\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
                     m.vertices.size(), m.triangles.size());
  for (const Vec& v : m.vertices)
    for (double x : v) {
      const float f = static_cast<float>(x);
      out.write(reinterpret_cast<const char*>(&f), 4);
    }
  for (const auto& t : m.triangles) {
    const unsigned char three = 3;
    out.write(reinterpret_cast<const char*>(&three), 1);
    for (int i : t) {
      const int32_t index = i;
      out.write(reinterpret_cast<const char*>(&index), 4);
    }
  }
}

// Signed distance to the box [lo, lo + size]^3: negative inside.
double box_distance(const Vec& p, const Vec& lo, double size) {
  double outside = 0, inside = -1e300;
  for (int c = 0; c < 3; ++c) {
    const double d = std::max(lo[c] - p[c], p[c] - lo[c] - size);
    outside += std::max(d, 0.0) * std::max(d, 0.0);
    inside = std::max(inside, d);
  }
  return inside > 0 ? std::sqrt(outside) : inside;
}

engine::AnimationDesc frames_of(const std::filesystem::path& folder, engine::AnimationSampling sampling) {
  engine::AnimationDesc desc;
  desc.pattern = "frame_%d.ply";
  desc.folder = folder;
  desc.frame_rate = 10;
  desc.sampling = sampling;
  return desc;
}

Vec at(const engine::Animation& a, std::size_t k, double t, Vec* velocity = nullptr) {
  std::array<float, 3> x{}, v{};
  a.evaluate(k, t, x, v);
  if (velocity) *velocity = {v[0], v[1], v[2]};
  return {x[0], x[1], x[2]};
}

constexpr engine::AnimationSampling kSamplings[] = {engine::AnimationSampling::surface, engine::AnimationSampling::volume,
                                                    engine::AnimationSampling::vertices};

}  // namespace

TEST_CASE("animation: two PLY mesh frames 1 m apart (ASCII, then binary) move the samples 0.5 m at the middle time") {
  const auto folder = fresh_folder("animation_ply");
  write_ascii_ply(folder / "frame_0.ply", box8({0, 0, 0}, 0.2));
  write_binary_ply(folder / "frame_1.ply", box8({1, 0, 0}, 0.2));
  for (const auto sampling : kSamplings) {
    CAPTURE(int(sampling));
    const auto a = engine::Animation::load(frames_of(folder, sampling), 0.05, 3);
    REQUIRE(a.size() > 0);
    CHECK(a.run_count() == 1);  // one topology: the per-vertex path
    for (std::size_t k = 0; k < a.size(); ++k) {
      Vec v;
      const Vec x0 = at(a, k, 0.0), x = at(a, k, 0.05, &v);
      REQUIRE(std::fabs(x[0] - x0[0] - 0.5) < 1e-5);
      REQUIRE(std::fabs(x[1] - x0[1]) < 1e-6);
      REQUIRE(std::fabs(x[2] - x0[2]) < 1e-6);
      REQUIRE(v[0] == doctest::Approx(10.0).epsilon(1e-5));
    }
  }
}

TEST_CASE("animation: a change of topology keeps the count and ids and puts the samples on the new frame's shape") {
  const auto folder = fresh_folder("animation_topology");
  const Vec lo0{0, 0, 0}, lo1{0.1, 0, 0}, lo2{1.1, 0, 0};
  const double size0 = 0.2, size1 = 0.3;
  write_ascii_ply(folder / "frame_0.ply", box8(lo0, size0));
  const TriangleMesh second = box14(lo1, size1);
  write_ascii_ply(folder / "frame_1.ply", second);
  write_binary_ply(folder / "frame_2.ply", box14(lo2, size1));
  for (const auto sampling : kSamplings) {
    CAPTURE(int(sampling));
    const auto a = engine::Animation::load(frames_of(folder, sampling), 0.05, 3);
    REQUIRE(a.run_count() == 2);
    REQUIRE(a.size() > 0);
    double largest_move = 0;
    for (std::size_t k = 0; k < a.size(); ++k) {
      const Vec x0 = at(a, k, 0.0), x1 = at(a, k, 0.1);
      CHECK(box_distance(x0, lo0, size0) < 1e-5);  // on or in the first cube, as sampled
      const double d = box_distance(x1, lo1, size1);
      if (sampling == engine::AnimationSampling::surface) {
        REQUIRE(std::fabs(d) < 1e-5);
        // The closest point: it moved by the distance from where it was to the new surface.
        REQUIRE(std::hypot(x1[0] - x0[0], x1[1] - x0[1], x1[2] - x0[2]) == doctest::Approx(std::fabs(box_distance(x0, lo1, size1))).epsilon(1e-4).scale(0.1));
      }
      else REQUIRE(d < 1e-5);
      if (sampling == engine::AnimationSampling::vertices)
        REQUIRE(std::any_of(second.vertices.begin(), second.vertices.end(), [&](const Vec& v) {
          return std::fabs(v[0] - x1[0]) + std::fabs(v[1] - x1[1]) + std::fabs(v[2] - x1[2]) < 1e-6;
        }));
      // Between the frames: the straight line, at its slope.
      Vec v;
      const Vec half = at(a, k, 0.05, &v);
      for (int c = 0; c < 3; ++c) {
        REQUIRE(half[c] == doctest::Approx((x0[c] + x1[c]) / 2).epsilon(1e-5));
        REQUIRE(std::fabs(v[c] - 10 * (x1[c] - x0[c])) < 1e-5);  // positions are floats: 10 x their rounding
      }
      // The next frame has the new topology: per vertex again, 0.5 m along half-way.
      const Vec x15 = at(a, k, 0.15);
      REQUIRE(std::fabs(x15[0] - x1[0] - 0.5) < 1e-5);
      largest_move = std::max(largest_move, std::hypot(x1[0] - x0[0], x1[1] - x0[1], x1[2] - x0[2]));
    }
    MESSAGE(fmt::format("sampling {}: {} samples, largest move at the change {:.3f} m", int(sampling), a.size(), largest_move));
    CHECK(largest_move > 0.05);  // they did move to the new shape
  }

  // In a run: the particle count and the ids stay what they were at the start.
  const auto scene = test::write_temp("animation_topology.json", fmt::format(R"({{ "dimension": 3, "spacing": 0.05,
    "time": {{ "fixed_step": 0.005, "end": 1 }},
    "particle_sets": [ {{ "name": "target", "volume": 0, "animation": {{ "frames": "{}/frame_%d.ply", "frame_rate": 10 }} }} ],
    "behaviors": [ {{ "type": "gravity", "particles": ["target"] }} ] }})", folder.string()));
  auto loaded = test::load_scene(scene);
  engine::Simulation sim(loaded.scene);
  const auto ids = [&] {
    const auto& p = sim.particles();
    std::set<int32_t> out;
    for (uint32_t i = 0; i < p.size(); ++i) out.insert(p.ints(p.find(USPH_FIELD_ID))[i]);
    return out;
  };
  const auto start = ids();
  for (int step = 0; step < 25; ++step) sim.step();
  REQUIRE(sim.time() == doctest::Approx(0.125).epsilon(1e-12));
  CHECK(ids() == start);
  const auto& p = sim.particles();
  const int x = p.find(USPH_FIELD_POSITION);
  for (uint32_t i = 0; i < p.size(); ++i)  // a quarter of the way from the second box to the third: on its surface
    REQUIRE(std::fabs(box_distance({p.floats(x, 0)[i], p.floats(x, 1)[i], p.floats(x, 2)[i]}, {lo1[0] + 0.25, 0, 0}, size1)) < 1e-4);
}

TEST_CASE("animation: a property from a channel file takes the value between frames, linearly") {
  const auto folder = fresh_folder("animation_channel");
  {
    std::ofstream out(folder / "gravity.csv");
    out << "frame,acceleration_x,acceleration_y\n";
    for (int f = 1; f <= 11; ++f) out << fmt::format("{},0,{}\n", f, -1.0 * (f - 1));  // a_y = -10 t at 10 frames/s
  }
  const auto scene = folder / "channel.json";
  {
    std::ofstream out(scene);
    out << R"({ "dimension": 2, "spacing": 0.1, "time": { "fixed_step": 0.005, "end": 1 },
      "particle_sets": [ { "name": "ball", "box": { "min": [0, 0], "max": [0.1, 0.1] } } ],
      "behaviors": [ { "type": "gravity", "particles": ["ball"],
                       "properties": { "acceleration": { "channel": "gravity.csv", "frame_rate": 10, "first_frame": 1 } } } ] })";
  }
  auto loaded = test::load_scene(scene);
  const engine::PropertyValue& g = loaded.scene.behaviors[0].values[0];
  REQUIRE(g.keyed);
  CHECK(g.curve.at(0.05)[1] == doctest::Approx(-0.5).epsilon(1e-12));  // half-way from frame 1 (0) to frame 2 (-1)
  CHECK(g.curve.at(0.25)[1] == doctest::Approx(-2.5).epsilon(1e-12));
  CHECK(g.curve.at(5.0)[1] == doctest::Approx(-10.0).epsilon(1e-12));  // the last row holds

  engine::Simulation sim(loaded.scene);
  REQUIRE(sim.particles().size() == 1);
  const double k = 10, end = 0.5, dt = 0.005;
  for (int step = 0; step < 100; ++step) sim.step();
  REQUIRE(sim.time() == doctest::Approx(end).epsilon(1e-12));
  const auto& p = sim.particles();
  const float vy = p.floats(p.find(USPH_FIELD_VELOCITY), 1)[0];
  MESSAGE(fmt::format("v_y at {} s: {:.5f} m/s, expected {:.5f}", end, vy, -k * end * end / 2));
  CHECK(std::fabs(vy + k * end * end / 2) <= k * end * dt + 1e-6);
}

TEST_CASE("animation: a malformed PLY face or channel row is refused before the run, naming the file and line") {
  const auto folder = fresh_folder("animation_bad_ply");
  write_ascii_ply(folder / "frame_0.ply", box8({0, 0, 0}, 0.2));
  const auto frame = [&](const std::string& from, const std::string& to) {
    std::ifstream in(folder / "frame_0.ply");
    std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    text.replace(text.find(from), from.size(), to);
    std::ofstream(folder / "frame_1.ply") << text;
  };
  const auto message = [&] {
    try {
      engine::Animation::load(frames_of(folder, engine::AnimationSampling::surface), 0.05, 3);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  const std::string file = (folder / "frame_1.ply").string();
  frame("3 0 1 3\n", "3 0 1\n");  // the first face (line 18) lacks an index
  CHECK(message() == file + ":18: malformed face: a list of 3 needs 3 numbers after its count, found 2");
  frame("3 0 1 3\n", "3 0 1 8\n");
  CHECK(message() == file + ":18: malformed face: vertex index 8 is not one of the 8 vertices");
  frame("3 0 1 3\n", "3 0 one 3\n");
  CHECK(message() == file + ":18: malformed face: 'one' is not a number");
  frame("0 0 0\n", "0 0\n");  // the first vertex (line 10)
  CHECK(message() == file + ":10: malformed vertex: expected 3 properties, found 2 numbers");
  write_binary_ply(folder / "frame_1.ply", box8({0, 0, 0}, 0.2));
  std::filesystem::resize_file(folder / "frame_1.ply", std::filesystem::file_size(folder / "frame_1.ply") - 6);
  MESSAGE(message());
  CHECK(message().starts_with(file + ": malformed PLY"));
}
