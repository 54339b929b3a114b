// Test plugin: heat conduction dT/dt = alpha lap T, implicit in time (backward Euler), solved
// every step by Jacobi rounds — the worked example of iterations and previous values.
//   pass "jacobi" (NEIGHBOR, STATE, cell batches), repeated by the iteration "solve": in round 1
//     it keeps the step's T^n (the previous values then) in implicit_diffusion_start; then
//     T_i <- (T^n_i + c sum_j a_ij T_j) / (1 + c sum_j a_ij),  c = alpha dt,
//     a_ij = -2 V_j (dW/dr / r)(r_ij) / S, Brookshaw's (1985) Laplacian (Cleary & Monaghan 1999
//     give it for conduction), S the kernel's lattice gradient sum (usph::lattice_sums), so
//     that on the rest lattice sum_j a_ij (1 - cos k x_ij) -> k^2 as k -> 0. T_j are the values
//     the previous round left (reads_previous_writes), so every batch of a round sees the same
//     iterate and the result does not depend on the order batches run in. Each batch adds the
//     sum of its particles' squared corrections and their count to its reduction.
//   converged: the RMS correction of the round is below `tolerance`.
#include <usph/sdk.hpp>

#include <cmath>

namespace {

constexpr const char* kTemperature = "temperature";
constexpr const char* kStart = "implicit_diffusion_start";

void jacobi(const usph::Pass& pass) {
  double* reduction = pass.iteration_reduction();
  if (!reduction) throw usph::PassError("jacobi runs only in the iteration 'solve'");
  const auto diffusivity = pass.scalar_property("diffusivity");
  const float lattice = usph::lattice_constants(pass).sums.gradient;
  const float dt = pass.dt();
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto begin = pass.write(kStart);
  const auto previous = pass.read_previous(kTemperature);
  const auto temperature = pass.write(kTemperature);
  const bool first_round = pass.round() == 1;
  // The update of particle i, given c sum_j a_ij and c sum_j a_ij T_j.
  const auto update = [&](uint32_t i, float coupling, float inflow) {
    if (first_round) begin[i] = previous[i];  // T^n: the values when the step's solve began
    const float after = (begin[i] + inflow) / (1.0f + coupling);
    temperature[i] = after;
    const double change = double(after) - double(previous[i]);
    reduction[0] += change * change;
    reduction[1] += 1.0;
  };
  usph::with_kernel(pass.kernel_type(), pass.support_radius(), pass.dimension(), [&](const auto& W) {
    if (pass.cell_count() > 0) {
      const auto cx = pass.candidates_vec3(USPH_FIELD_POSITION);
      const float* volume = pass.candidates(USPH_FIELD_VOLUME);
      const float* t = pass.candidates(kTemperature);  // previous values, packed
      const uint32_t* index = pass.candidate_indices();
      for (uint32_t c = 0; c < pass.cell_count(); ++c) {
        const usph::Cell cell = pass.cell(c);
        for (uint32_t i = cell.begin; i < cell.end; ++i) {
          if (pass.weight(i) <= 0.0f) continue;
          const float coefficient = pass.weight(i) * diffusivity[i] * dt / lattice;
          float coupling = 0.0f, inflow = 0.0f;
          for (uint32_t k = cell.candidate_begin; k < cell.candidate_end; ++k) {
            if (index[k] == i) continue;
            const float a = -2.0f * coefficient * volume[k] * W.gradient_factor((x[i] - cx[k]).norm());
            coupling += a;
            inflow += a * t[k];
          }
          update(i, coupling, inflow);
        }
      }
      return;
    }
    const auto volume = pass.read(USPH_FIELD_VOLUME);
    for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
      if (pass.weight(i) <= 0.0f) continue;
      const float coefficient = pass.weight(i) * diffusivity[i] * dt / lattice;
      float coupling = 0.0f, inflow = 0.0f;
      for (const uint32_t j : pass.neighbors(i)) {
        const float a = -2.0f * coefficient * volume[j] * W.gradient_factor((x[i] - x[j]).norm());
        coupling += a;
        inflow += a * previous[j];
      }
      update(i, coupling, inflow);
    }
  });
}

bool converged(const usph::Pass& pass, const double* reduction, uint32_t /*round*/) {
  const double tolerance = pass.scalar_property("tolerance")[0];
  return std::sqrt(reduction[0] / std::max(reduction[1], 1.0)) < tolerance;
}

usph::Behavior declare() {
  usph::Behavior b("implicit_diffusion", "1.0.0",
                   "Test behavior: heat conduction, backward Euler in time, solved by Jacobi rounds each step.");
  b.scalar("diffusivity", 1e-3).range(0, 1e3).unit("m^2/s").doc("Thermal diffusivity alpha.");
  b.scalar("tolerance", 1e-4).range(1e-12, 1e3).unit("K").doc("Stop when the RMS correction of a round is below this.");
  b.integer("max_rounds", 200).range(1, 100000).unit("1").doc("Most Jacobi rounds per step.");
  b.field(kTemperature, USPH_FIELD_FLOAT, 293.15, "K", "Temperature.");
  b.field(kStart, USPH_FIELD_FLOAT, 0.0, "K", "Temperature at the start of the step (T^n of backward Euler).");
  b.pass("jacobi", USPH_PASS_NEIGHBOR, USPH_STAGE_STATE)
      .cell_batches()
      .reads_neighbors(USPH_FIELD_POSITION)
      .reads_neighbors(USPH_FIELD_VOLUME)
      .writes(kStart)
      .reads_previous_writes(kTemperature)
      .doc("One Jacobi round of (1 - alpha dt lap) T = T^n with Brookshaw's Laplacian.")
      .run<jacobi>();
  b.iteration<converged>("solve", {"jacobi"}, 2)
      .rounds(1, 200)
      .max_rounds_property("max_rounds")
      .doc("Jacobi rounds until the RMS correction is below the tolerance.");
  return b;
}

}  // namespace

USPH_PLUGIN("implicit_diffusion", "1.0.0", "Test plugin: implicit heat conduction by Jacobi iterations.", declare)
