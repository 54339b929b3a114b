// Settling (time.settle): damped relaxation before the clock starts. The engine knows no
// equation of state and no gravity, so it cannot compute a state at rest from a formula; with
// summation density the density is set by the positions, so "at rest" is a configuration of
// particles. The scene's own behaviors find it: steps run as at t = 0, the clock standing
// still, and the motion they make is taken out (Cundall's kinetic damping by default).
#include "simulation.hpp"

#include <usph/standard_names.h>

#include <fmt/format.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <cmath>

namespace usph::engine {
namespace {

// Kinetic energy and largest squared speed of the particles that move (fixed[i] == 0).
struct Motion {
  double kinetic_energy = 0;
  float speed2 = 0;
};

constexpr uint32_t kGrain = 4096;

// The deterministic reduce splits the range the same way on any thread count, so the energy,
// and with it every kinetic-damping reset, is the same bit for bit.
Motion measure_motion(const float* const v[3], const float* mass, const int32_t* fixed, uint32_t n) {
  return tbb::parallel_deterministic_reduce(
      tbb::blocked_range<uint32_t>(0, n, kGrain), Motion{},
      [&](const tbb::blocked_range<uint32_t>& r, Motion m) {
        for (uint32_t i = r.begin(); i < r.end(); ++i) {
          if (fixed[i]) continue;
          const float v2 = v[0][i] * v[0][i] + v[1][i] * v[1][i] + v[2][i] * v[2][i];
          m.kinetic_energy += 0.5 * double(mass[i]) * double(v2);
          m.speed2 = std::max(m.speed2, v2);
        }
        return m;
      },
      [](Motion a, const Motion& b) {
        a.kinetic_energy += b.kinetic_energy;
        a.speed2 = std::max(a.speed2, b.speed2);
        return a;
      });
}

void scale_moving(float* const v[3], const int32_t* fixed, uint32_t n, float factor) {
  tbb::parallel_for(tbb::blocked_range<uint32_t>(0, n, kGrain), [&](const tbb::blocked_range<uint32_t>& r) {
    for (int c = 0; c < 3; ++c)
      for (uint32_t i = r.begin(); i < r.end(); ++i) v[c][i] = fixed[i] ? v[c][i] : factor * v[c][i];
  });
}

}  // namespace

const Simulation::SettleReport& Simulation::settle() {
  if (settled_ || settling_) return settle_report_;
  const SettleDesc& desc = scene_.settle;
  if (!desc.enabled()) {
    settled_ = true;
    return settle_report_;
  }
  const double frame_limit = step_limit_time_;
  step_limit_time_ = -1;  // frame times do not apply while the clock stands still
  hold_unsettled_sets(true);
  settling_ = true;
  try {
    while (settle_report_.time < desc.duration && !settle_report_.converged) step();
  } catch (const SimulationError& e) {
    settling_ = false;
    throw SimulationError(fmt::format("while settling, in its step {} after {:.4g} s of relaxation: {}",
                                      settle_report_.steps + 1, settle_report_.time, e.what()));
  }
  settling_ = false;
  settled_ = true;
  step_limit_time_ = frame_limit;
  settle_report_.max_speed = std::max(last_window_peak_, window_peak_);
  hold_unsettled_sets(false);
  start_settled_at_rest();
  reset_timings();  // the statistics time the steps of the clock
  return settle_report_;
}

// Integrated sets that are not settled are marked fixed while settling, so no step moves them,
// and at rest; afterwards they are integrated again, with their scene velocity.
void Simulation::hold_unsettled_sets(bool hold) {
  const int32_t* set = particles_.ints(set_);
  int32_t* fixed = particles_.ints(fixed_);
  float* v[3] = {particles_.floats(velocity_, 0), particles_.floats(velocity_, 1), particles_.floats(velocity_, 2)};
  for (uint32_t i = 0; i < particles_.size(); ++i) {
    const ParticleSetDesc& desc = scene_.sets[set[i]];
    if (desc.fixed || scene_.settle.sets[set[i]]) continue;
    fixed[i] = hold ? 1 : 0;
    for (int c = 0; c < 3; ++c) v[c][i] = hold ? 0.0f : static_cast<float>(desc.velocity[c]);
  }
}

// The clock starts with the settled particles at rest, and the time step chosen as at a start.
void Simulation::start_settled_at_rest() {
  const int32_t* set = particles_.ints(set_);
  float* v[3] = {particles_.floats(velocity_, 0), particles_.floats(velocity_, 1), particles_.floats(velocity_, 2)};
  for (uint32_t i = 0; i < particles_.size(); ++i)
    if (scene_.settle.sets[set[i]])
      for (int c = 0; c < 3; ++c) v[c][i] = 0.0f;
  max_speed_ = 0;
  max_acceleration_ = 0;
  forget_transitions();
}

// After the velocity update and the UPDATE passes, before positions move. Kinetic damping
// (dynamic relaxation, Cundall 1987): once the kinetic energy has passed a peak, the particles
// are near the bottom of the potential they oscillate in, so every velocity is set to zero
// there; no rate to match to the scene (physics_settle: about ten periods of the slowest
// motion). A damping rate gives viscous damping instead, v *= exp(-rate dt). Tolerance: the
// largest speed over each tenth of the duration; a tenth wholly below it ends the settling.
void Simulation::damp_settling(double dt) {
  const uint32_t n = particles_.size();
  float* v[3] = {particles_.floats(velocity_, 0), particles_.floats(velocity_, 1), particles_.floats(velocity_, 2)};
  const int32_t* fixed = particles_.ints(fixed_);
  const Motion motion = measure_motion(v, particles_.floats(particles_.find(USPH_FIELD_MASS)), fixed, n);
  const SettleDesc& desc = scene_.settle;

  window_peak_ = std::max(window_peak_, std::sqrt(motion.speed2));
  const double now = settle_report_.time + dt;
  if (now - window_start_ >= 0.1 * desc.duration) {
    last_window_peak_ = window_peak_;
    settle_report_.converged = desc.tolerance > 0 && window_peak_ < desc.tolerance;
    window_start_ = now;
    window_peak_ = 0;
  }

  if (desc.damping_rate > 0) {
    scale_moving(v, fixed, n, static_cast<float>(std::exp(-desc.damping_rate * dt)));
  } else if (motion.kinetic_energy < previous_kinetic_energy_) {
    scale_moving(v, fixed, n, 0.0f);
    ++settle_report_.resets;
    previous_kinetic_energy_ = 0;
  } else {
    previous_kinetic_energy_ = motion.kinetic_energy;
  }
}

}  // namespace usph::engine
