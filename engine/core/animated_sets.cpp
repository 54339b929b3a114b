// Animated particle sets: kinematic particles the engine moves along their animation
// (animation.hpp). They are fixed (never integrated); at the start and after every step each
// takes the animation's position and velocity at the current time, so frames show them where
// the animation has them, and passes see how fast it moves them.
#include "simulation.hpp"

#include <tbb/parallel_for.h>
#include <usph/standard_names.h>

#include <algorithm>

namespace usph::engine {

void Simulation::set_up_animated_sets() {
  const int32_t* id = std::as_const(particles_).ints(particles_.find(USPH_FIELD_ID));
  const int32_t* set = std::as_const(particles_).ints(set_);
  for (std::size_t k = 0; k < scene_.sets.size(); ++k) {
    if (!scene_.sets[k].animation || !scene_.sets[k].animation->kinematic()) continue;
    int32_t first = -1;  // spawn_particles numbers a set's particles consecutively
    for (uint32_t i = 0; i < particles_.size(); ++i)
      if (set[i] == static_cast<int32_t>(k) && (first < 0 || id[i] < first)) first = id[i];
    if (first >= 0) animated_.push_back({scene_.sets[k].animation.get(), static_cast<uint32_t>(first)});
  }
  if (!animated_.empty()) move_animated_sets();
}

void Simulation::move_animated_sets() {
  float* x[3] = {particles_.floats(position_, 0), particles_.floats(position_, 1), particles_.floats(position_, 2)};
  float* v[3] = {particles_.floats(velocity_, 0), particles_.floats(velocity_, 1), particles_.floats(velocity_, 2)};
  for (const AnimatedSet& animated : animated_) {
    const Animation& animation = *animated.animation;
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, animation.size(), 1024), [&](const tbb::blocked_range<std::size_t>& r) {
      std::array<float, 3> position{}, velocity{};
      for (std::size_t k = r.begin(); k < r.end(); ++k) {
        const std::size_t id = animated.first_id + k;
        if (id >= index_of_id_.size() || index_of_id_[id] == USPH_NO_PARTICLE) continue;  // removed (a sink)
        const uint32_t i = index_of_id_[id];
        animation.evaluate(k, time_, position, velocity);
        for (int c = 0; c < 3; ++c) x[c][i] = position[c], v[c][i] = velocity[c];
      }
    });
  }
  wrap_periodic_positions();
}

}  // namespace usph::engine
