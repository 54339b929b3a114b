// Sampling a scene's particle sets on a lattice of the scene's spacing.
#pragma once

#include "particles.hpp"
#include "scene.hpp"

namespace usph::engine {

// Number of particles the sets will have (for estimates before anything is allocated).
uint64_t count_particles(const SceneDesc& scene);

// Appends the particles of every set: positions on the lattice, velocity, mass = density *
// spacing^dimension, id, set index, fixed flag, and the set's initial field values.
// Throws std::invalid_argument ("file:pointer: message") for a field value naming no field.
void spawn_particles(const SceneDesc& scene, ParticleStore& particles);

}  // namespace usph::engine
