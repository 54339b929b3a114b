// Before the run: every emitter has a wall to emit into (ABI 1.3 `confines` and `source`).
#pragma once

#include "particles.hpp"
#include "scene.hpp"

#include <usph/abi.h>

namespace usph::engine {

// Throws std::invalid_argument ("file:pointer: message") for the first emitter whose point lies
// outside every wall's box grown by one support radius and whose ray along its direction meets
// none of them, naming the emitter and the walls. Walls: each instance of a behavior that
// confines (its box from its properties at t = 0) and each fixed set that takes up volume (the
// bounding box of its particles). A scene without walls, or without an emitter that has a
// place, is not checked. `base` is the scene's context (dimension, support radius, ...).
void check_emitters_within_walls(const SceneDesc& scene, const ParticleStore& particles, const usph_pass_context& base);

}  // namespace usph::engine
