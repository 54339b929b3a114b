// Per-particle state (ABI 1.1) proven by the reference_strain test plugin: each particle's
// reference neighborhood (a list field of neighbor ids and rest vectors) and the deformation
// gradient and Green strain computed from it (Becker, Ihmsen & Teschner 2009).
//
//  - A block in rigid motion (rigid_motion: translation and rotation, re-sorted every step as
//    every step is) keeps its strain at float32 round-off, and every stored id keeps naming the
//    particle whose rest vector was stored.
//  - A block stretched uniformly (initial velocities v_x = rate (x - c_x), no force) has the
//    analytic Green strain E_xx = (lambda^2 - 1) / 2, lambda = 1 + rate t.
//  - A run checkpointed and resumed halfway ends bit for bit as the uninterrupted run.
#include "../support.hpp"

#include "checkpoint.hpp"

#include <usph/standard_names.h>

#include <fmt/format.h>

#include <bit>
#include <cmath>
#include <cstring>
#include <map>
#include <string>
#include <vector>

using namespace usph;

namespace {

constexpr double kSpacing = 0.01, kStep = 1e-3;

std::string scene_text(int dimension, const std::string& extra_behaviors) {
  const std::string max = dimension == 2 ? "[0.1, 0.1]" : "[0.08, 0.08, 0.08]";
  const std::string min = dimension == 2 ? "[0, 0]" : "[0, 0, 0]";
  return fmt::format(R"({{ "usph_scene": 1, "dimension": {0}, "spacing": {1}, "seed": 7,
  "time": {{ "end": 1, "fixed_step": {2} }}, "output": {{ "folder": "out/reference_strain" }},
  "particle_sets": [ {{ "name": "block", "box": {{ "min": {3}, "max": {4} }} }} ],
  "behaviors": [ {{ "type": "reference_strain", "particles": ["block"] }}{5} ] }})",
                     dimension, kSpacing, kStep, min, max, extra_behaviors);
}

std::string rigid_motion(int dimension) {
  return dimension == 2
             ? R"(, { "type": "rigid_motion", "particles": ["block"], "properties": { "velocity": [0.3, 0.1], "spin": 2, "centre": [0.05, 0.05] } })"
             : R"(, { "type": "rigid_motion", "particles": ["block"], "properties": { "velocity": [0.3, 0.1, -0.2], "angular_velocity": [1, 2, 0.5], "centre": [0.04, 0.04, 0.04] } })";
}

struct Particle {
  float x[3];
};

// Positions by id.
std::map<int32_t, Particle> positions(const engine::Simulation& sim) {
  const auto& p = sim.particles();
  const int x = p.find(USPH_FIELD_POSITION);
  const int32_t* id = p.ints(p.find(USPH_FIELD_ID));
  std::map<int32_t, Particle> out;
  for (uint32_t i = 0; i < p.size(); ++i) out[id[i]] = {{p.floats(x, 0)[i], p.floats(x, 1)[i], p.floats(x, 2)[i]}};
  return out;
}

float largest_strain(const engine::Simulation& sim) {
  const auto& p = sim.particles();
  const float* strain = p.floats(p.find("green_strain"));
  float most = 0;
  for (uint32_t i = 0; i < p.size(); ++i) most = std::max(most, strain[i]);
  return most;
}

// Every particle keeps its reference: each stored id names the particle whose position at t = 0,
// minus this particle's, is the stored rest vector (exactly: both were float positions then).
void check_reference_ids(const engine::Simulation& sim, const std::map<int32_t, Particle>& initial, int dimension) {
  const auto& p = sim.particles();
  const int list = p.find("reference");
  const int32_t* id = p.ints(p.find(USPH_FIELD_ID));
  const uint32_t row = p.words_per_particle(list);
  const std::size_t bulk = dimension == 2 ? 12 : 32;  // lattice neighbors within h = 2 s: 12 in 2D, 26..32 in 3D
  std::size_t entries = 0;
  for (uint32_t i = 0; i < p.size(); ++i) {
    const int32_t count = p.list_counts(list)[i];
    REQUIRE(count > 0);
    REQUIRE(std::size_t(count) <= bulk);
    entries += std::size_t(count);
    for (int32_t k = 0; k < count; ++k) {
      const uint32_t* entry = p.list_words(list) + i * row + 4 * k;
      const auto neighbor = initial.find(int32_t(entry[0]));
      REQUIRE(neighbor != initial.end());
      for (int c = 0; c < 3; ++c)
        REQUIRE(std::bit_cast<float>(entry[1 + c]) == neighbor->second.x[c] - initial.at(id[i]).x[c]);
    }
  }
  CHECK(entries > p.size() * (dimension == 2 ? 6 : 12));  // most particles are in the bulk
}

}  // namespace

// Round-off budget: each step's x += dt v rounds to half an ulp of x (3.7e-9 m below 0.125 m),
// so after n = 200 steps the vector between neighbors 1 cm apart is off by at most
// 2 n 3.7e-9 m / 0.01 m = 1.5e-4 of its length, and F and E (linear in that error near F = R) by
// as much; the roundings partly cancel (measured: 1.2e-5). A reference by index instead of id
// (neighbors swapped by the re-sort) gives strains of order 1.
TEST_CASE("reference_strain: a block in rigid motion keeps its strain at round-off and its references by id") {
  for (const int dimension : {2, 3}) {
    CAPTURE(dimension);
    auto loaded = test::load_scene(test::write_temp(fmt::format("rigid_{}d.json", dimension),
                                                    scene_text(dimension, rigid_motion(dimension))));
    engine::Simulation sim(loaded.scene);
    const auto initial = positions(sim);
    std::vector<uint32_t> first_order(sim.index_of_id());
    for (int s = 0; s < 200; ++s) sim.step();
    CHECK(sim.index_of_id() != first_order);  // the motion re-sorted the particles
    const float strain = largest_strain(sim);
    MESSAGE(fmt::format("{}D rigid motion over 200 steps: largest Green strain {:.2g}", dimension, strain));
    CHECK(strain < 2 * 200 * 0.5 * std::ldexp(1.0, -27) / kSpacing);
    check_reference_ids(sim, initial, dimension);
    // The engine's index of every id is where that particle is.
    const auto& p = sim.particles();
    const int32_t* id = p.ints(p.find(USPH_FIELD_ID));
    for (uint32_t i = 0; i < p.size(); ++i) REQUIRE(sim.index_of_id()[id[i]] == i);
  }
}

// lambda = 1 + rate t exactly for an affine motion, and F is exact for affine motions (the
// correction A^-1), so what differs is float32 round-off of the positions: each step adds the
// same increment dt v to x, so its rounding (at most half an ulp of x, 3.7e-9 m below 0.125 m)
// can pile up in one direction: over n steps, for x_i and x_j both, 2 n 3.7e-9 m on a neighbor
// vector of 1 cm. F is off by as much relative, E = (lambda^2 - 1) / 2 by lambda times that.
TEST_CASE("reference_strain: a uniformly stretched block has the analytic Green strain") {
  constexpr double kRate = 2.0;  // 1/s
  for (const int dimension : {2, 3}) {
    CAPTURE(dimension);
    auto loaded = test::load_scene(test::write_temp(fmt::format("stretch_{}d.json", dimension), scene_text(dimension, "")));
    engine::Simulation sim(loaded.scene);
    auto& p = sim.particles();
    const int x = p.find(USPH_FIELD_POSITION), v = p.find(USPH_FIELD_VELOCITY);
    const double centre = dimension == 2 ? 0.05 : 0.04;
    for (uint32_t i = 0; i < p.size(); ++i) p.floats(v, 0)[i] = float(kRate * (p.floats(x, 0)[i] - centre));
    for (int s = 0; s < 50; ++s) sim.step();
    // The strain of the last step was computed from the positions at its start.
    const double lambda = 1 + kRate * (sim.time() - sim.last_dt());
    const double expected = 0.5 * (lambda * lambda - 1);
    const float* strain = p.floats(p.find("green_strain"));
    const float* gradient = p.floats(p.find("deformation_gradient"));
    double worst = 0;
    for (uint32_t i = 0; i < p.size(); ++i) {
      worst = std::max(worst, std::abs(strain[i] - expected) / expected);
      REQUIRE(std::abs(gradient[9 * i] - lambda) < 1e-4 * lambda);  // bound below: 3.7e-5
      REQUIRE(std::abs(gradient[9 * i + 4] - 1) < 1e-4);
    }
    const double f_bound = 2 * 50 * 0.5 * std::ldexp(1.0, -27) / kSpacing;  // ulp of x in [0.0625, 0.125): 2^-27
    const double bound = f_bound * lambda / expected;
    MESSAGE(fmt::format("{}D stretch to lambda = {:.3f}: E = {:.5f} analytic, worst relative error {:.2g} (bound {:.2g})",
                        dimension, lambda, expected, worst, bound));
    CHECK(worst < bound);
  }
}

// The checkpoint holds the lists (entries and counts) and the floats fields; a resumed run
// continues bit for bit.
TEST_CASE("reference_strain: checkpoint and resume halfway give the uninterrupted run bit for bit") {
  for (const int dimension : {2, 3}) {
    CAPTURE(dimension);
    const auto file = test::write_temp(fmt::format("resume_{}d.json", dimension), scene_text(dimension, rigid_motion(dimension)));
    auto loaded = test::load_scene(file);
    engine::Simulation whole(loaded.scene);
    for (int s = 0; s < 60; ++s) whole.step();

    engine::Simulation first(loaded.scene);
    for (int s = 0; s < 30; ++s) first.step();
    const auto checkpoint = usph::test::scratch_dir() / fmt::format("strain_{}d.usph", dimension);
    engine::write_checkpoint(checkpoint, first, 3);
    engine::Simulation resumed(loaded.scene);
    CHECK(engine::read_checkpoint(checkpoint, resumed) == 3);
    for (int s = 0; s < 30; ++s) resumed.step();

    const auto& a = whole.particles();
    const auto& b = resumed.particles();
    REQUIRE(a.size() == b.size());
    for (int f = 0; f < a.field_count(); ++f) {
      CAPTURE(a.info(f).name);
      const std::size_t words = std::size_t(a.size()) * a.words_per_particle(f);
      if (a.info(f).type != USPH_FIELD_LIST) {
        for (int c = 0; c < engine::ParticleStore::arrays(a.info(f).type); ++c)
          CHECK(std::memcmp(a.data(f, c), b.data(f, c), words * 4) == 0);
      } else {
        CHECK(std::memcmp(a.list_counts(f), b.list_counts(f), a.size() * 4) == 0);
        for (uint32_t i = 0; i < a.size(); ++i)  // entries past the count hold nothing
          REQUIRE(std::memcmp(a.list_words(f) + i * a.words_per_particle(f), b.list_words(f) + i * a.words_per_particle(f),
                              std::size_t(a.list_counts(f)[i]) * a.info(f).components * 4) == 0);
      }
    }
    CHECK(b.floats(b.find("deformation_gradient"))[0] != 0.0f);  // something was computed
  }
}

// Particles removed during a run (a sink over part of the block, the lifecycle of ABI 1.1) take
// their list rows with them: the survivors keep their own references by id, entries naming a
// removed neighbor stay in the list and are skipped (index_of gives USPH_NO_PARTICLE), and
// a particle whose whole reference survives still has the strain of a rigid motion.
TEST_CASE("reference_strain: removing particles mid-run keeps the survivors' references and strain") {
  for (const int dimension : {2, 3}) {
    CAPTURE(dimension);
    const double cut = dimension == 2 ? 0.05 : 0.04;  // the sink takes x < cut at t = 0.02 s
    const std::string low = dimension == 2 ? "[-1, -1]" : "[-1, -1, -1]";
    const std::string high = dimension == 2 ? "[0.05, 1]" : "[0.04, 1, 1]";
    const std::string sink = fmt::format(
        R"(, {{ "type": "sink", "tracks": [ {{ "region": {{ "min": {}, "max": {} }}, "interpolation": "step", "keys": [[0.0195, 0], [0.02, 1], [0.0215, 0]] }} ] }})",
        low, high);
    const std::string translation = dimension == 2
        ? R"(, { "type": "rigid_motion", "particles": ["block"], "properties": { "velocity": [0.3, 0.1], "centre": [0.05, 0.05] } })"
        : R"(, { "type": "rigid_motion", "particles": ["block"], "properties": { "velocity": [0.3, 0.1, -0.2], "centre": [0.04, 0.04, 0.04] } })";
    auto loaded = test::load_scene(test::write_temp(fmt::format("removal_{}d.json", dimension),
                                                    scene_text(dimension, translation + sink)));
    engine::Simulation sim(loaded.scene);
    const auto initial = positions(sim);
    const std::size_t before = sim.particles().size();
    for (int s = 0; s < 60; ++s) sim.step();
    const auto& p = sim.particles();
    REQUIRE(sim.removed_particles() > 0);
    REQUIRE(p.size() + sim.removed_particles() == before);
    check_reference_ids(sim, initial, dimension);
    // Removed ids are gone from the index; every survivor is where the index says.
    const int32_t* id = p.ints(p.find(USPH_FIELD_ID));
    std::vector<bool> alive(sim.index_of_id().size(), false);
    for (uint32_t i = 0; i < p.size(); ++i) {
      REQUIRE(sim.index_of_id()[id[i]] == i);
      alive[id[i]] = true;
    }
    for (std::size_t k = 0; k < alive.size(); ++k)
      if (!alive[k]) REQUIRE(sim.index_of_id()[k] == USPH_NO_PARTICLE);
    // Survivors away from the cut (more than a support radius, 2 s) keep the translation's strain.
    const float* strain = p.floats(p.find("green_strain"));
    const float h = 2 * kSpacing;
    std::size_t far = 0;
    for (uint32_t i = 0; i < p.size(); ++i) {
      if (initial.at(id[i]).x[0] < cut + h) continue;
      ++far;
      REQUIRE(strain[i] < 1e-4f);
    }
    MESSAGE(fmt::format("{}D: {} of {} particles removed, {} survivors away from the cut checked", dimension,
                        sim.removed_particles(), before, far));
    CHECK(far > 0);
  }
}
