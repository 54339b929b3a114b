// Sampling a scene's particle sets on a lattice of the scene's spacing.
#pragma once

#include "particles.hpp"
#include "scene.hpp"

namespace usph::engine {

// About how many particles the sets will have, computed from their extents without sampling
// (for the memory check before anything is allocated).
double approximate_particle_count(const SceneDesc& scene);

// Bytes a particle will need: its fields (with the reorder scratch) and its neighbor list at
// the kernel's neighbor count.
double estimated_bytes_per_particle(const SceneDesc& scene);
// MemAvailable of /proc/meminfo, or 0 where unknown.
double available_memory_bytes();

// True when p lies in one of the regions (bounds inclusive): a shell's parts hold its inside,
// its openings have no walls.
bool inside_any(const std::vector<Region>& regions, const Vec3d& p, int dimension);

// Appends the particles of every set: positions on the lattice, velocity, mass = density *
// spacing^dimension, id, set index, fixed flag, and the set's initial field values.
// Throws std::invalid_argument ("file:pointer: message") for a field value naming no field.
// Sets without a shape (`empty`) start with no particle.
void spawn_particles(const SceneDesc& scene, ParticleStore& particles);

// What a particle of set k gets besides its position, as spawn_particles gives it, for the
// particles [first, size()): velocity, mass, volume, ids from first_id on, set index, fixed
// flag, the set's field values.
void initialize_set_particles(const SceneDesc& scene, std::size_t k, ParticleStore& particles, uint32_t first,
                              uint64_t first_id);

}  // namespace usph::engine
