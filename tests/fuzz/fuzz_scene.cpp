// libFuzzer target for the scene loader: any bytes go through what `usph validate` does.
//
//   1. read_scene_text() on the bytes (JSON syntax, every key, type and range);
//   2. resolve_behaviors() against the real in-tree plugins, loaded once — always, even after
//      reading errors, as the CLI does so that one run reports every error;
//   3. when there is no error and the scene is small, build the Simulation (spawn the
//      particles, neighbor search, weights and blending, pass graph) as `validate` does.
//
// Whatever the input, the loader must answer with errors, never crash, leak, hang or hit
// undefined behavior; every error line must name the file. Only the exceptions the CLI expects
// from building a simulation are caught; any other escaping exception is a finding.
// The scene's own plugin_path is ignored: the fuzzer never loads libraries named by an input.
#include "registry.hpp"
#include "scene.hpp"
#include "simulation.hpp"

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>
#include <string>

namespace {

using namespace usph::engine;

const char* const kFile = "fuzz.json";

// Loaded once for the whole run; intentionally never destroyed (still reachable, so LeakSanitizer
// does not count it), so the plugins stay loaded.
const Registry& registry() {
  static const Registry* loaded = [] {
    auto* r = new Registry;
    r->load_directories({USPH_FUZZ_PLUGIN_DIR});
    if (!r->find("fluid") || !r->find("gravity") || !r->find("boundary")) {
      std::fprintf(stderr, "fuzz_scene: the in-tree plugins did not load from %s\n", USPH_FUZZ_PLUGIN_DIR);
      for (const auto& f : r->failures()) std::fprintf(stderr, "  %s: %s\n", f.file.c_str(), f.reason.c_str());
      std::abort();
    }
    return r;
  }();
  return *loaded;
}

// An upper bound on the particle count, computed without visiting the lattice (count_particles
// walks it, which is slow for a huge set): stage 3 runs only for small scenes.
double particle_bound(const SceneDesc& scene) {
  double total = 0;
  for (const auto& set : scene.sets) {
    double n = 1;
    for (int c = 0; c < scene.dimension; ++c) {
      double extent = 0;
      if (set.shape == ShapeKind::sphere) extent = 2 * set.radius;
      else extent = set.max[c] - set.min[c] + (set.shape == ShapeKind::container ? 2.0 * set.layers * scene.spacing : 0);
      n *= std::abs(extent) / scene.spacing + 2;
    }
    total += n;
  }
  return std::isfinite(total) ? total : HUGE_VAL;
}

constexpr double kMaxParticles = 3000;

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  registry();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  SceneErrors errors(kFile);
  SceneDesc scene = read_scene_text(text, kFile, errors);
  resolve_behaviors(scene, registry(), errors);
  for (const auto& line : errors.lines())
    if (line.rfind(std::string(kFile) + ":", 0) != 0) {
      std::fprintf(stderr, "fuzz_scene: an error does not name the file: %s\n", line.c_str());
      std::abort();
    }
  (void)errors.joined();
  if (!errors.empty() || particle_bound(scene) > kMaxParticles) return 0;
  try {
    Simulation simulation(scene);
  } catch (const std::invalid_argument&) {  // what `usph validate` reports as an error
  } catch (const SimulationError&) {
  }
  return 0;
}
