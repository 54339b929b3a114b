// interface_tension: the tension of the interface between two fluids, as a continuum surface
// force on a colour field (Brackbill, Kothe & Zemach 1992; in multiphase SPH, Hu & Adams 2006,
// Adami, Hu & Adams 2010), a = sigma kappa grad c / rho, the curvature from a divergence
// corrected for the truncated band and extrapolated to the interface (csf.hpp, shared with
// surface_tension).
//
// Which particles are one fluid: a particle's fluid is its particle set, or the set its
// instance's `fluid` property names (so "water_left" and "water_right" can be one water). The
// set is a standard field, so this knows nothing of the behaviors that move the fluids; a
// `fluid` naming no set of the scene is an error at the first step, which the engine reports
// with the instances' places in the scene file. Particles the behavior is not on (walls, fluids
// without interface tension) are neither side.
//
// Each particle sees its own fluid as c = 1 and any other as 0: the colour gradient is the
// difference form sum_j V_j (c_j - c_i) grad W_ij = -sum_{j other} V_j grad W_ij, pointing into
// its own fluid, and its curvature comes from its own fluid's normals. A drop's particles and the
// surrounding fluid's then push the same way (the normal and the curvature both change sign),
// each side carrying the half of the colour jump it samples, so the jump is whole with no factor.
// The tension is a property per fluid: each side carries its own value, so an interface gets the
// mean of its two fluids' values (give both the same value for a pair). It is not the shared
// `surface_tension`, which would blend with a free surface's on the same particles.
//
// Time step: the capillary bound of Brackbill et al. (csf.hpp), from the tension and each
// particle's density, which the bound reads from the particles (mass / volume, ABI 1.3): its
// fluid's rest density, so a scene gives it once. The property `fluid_density` that 1.1 needed
// for it is still accepted (scenes written for 1.1 load) and no longer used.
//
// Passes: `identify` (STATE) writes the fluid's set index into `phase`; `normal` (STATE) the
// colour gradient and colour into `interface_normal` and `interface_colour`; `force` (FORCE) the
// force. Weight-linear.
#include "csf.hpp"

#include <usph/sdk.hpp>

#include <cstring>
#include <string>

namespace {

constexpr const char* kPhase = "phase";
constexpr const char* kNormal = "interface_normal";
constexpr const char* kColour = "interface_colour";
constexpr const char* kFluid = "fluid";
constexpr const char* kTension = "interface_tension";
constexpr const char* kFluidDensity = "fluid_density";

// The set index the `fluid` property names, or `own` for "" (the particle's own set).
int32_t fluid_set(const usph::Pass& pass, const char* name, int32_t own) {
  if (name == nullptr || name[0] == '\0') return own;
  const int32_t set = pass.find_set(name);
  if (set >= 0) return set;
  std::string sets;
  for (uint32_t s = 0; s < pass.set_count(); ++s) sets += (s ? ", " : "") + std::string(pass.set_name(s));
  throw usph::PassError("property 'fluid' is '" + std::string(name) + "', which names no particle set of the scene (sets: " +
                        sets + ")");
}

void identify(const usph::Pass& pass) {
  const auto weight = pass.weights();
  const auto set = pass.read_int(USPH_FIELD_SET);
  const auto fluid = pass.string_property(kFluid);
  const auto phase = pass.write_int(kPhase);
  for (uint32_t i = pass.begin(); i < pass.end(); ++i)
    if (weight[i] != 0.0f) phase[i] = fluid_set(pass, fluid[i], set[i]);
}

void normal(const usph::Pass& pass) {
  const auto weight = pass.weights();
  const auto phase = pass.read_int(kPhase);
  usph_csf::colour_gradient(pass, kNormal, kColour, -1.0f,
                            [&](uint32_t i, uint32_t j) { return weight[j] > 0.0f && phase[j] != phase[i]; });
}

void force(const usph::Pass& pass) {
  const auto weight = pass.weights();
  const auto phase = pass.read_int(kPhase);
  usph_csf::csf_force(pass, kNormal, kColour, pass.scalar_property(kTension), 1.0f,
                      [&](uint32_t i, uint32_t j) { return weight[j] > 0.0f && phase[j] == phase[i]; });
}

// The capillary step (csf.hpp) with each particle's own density and tension: an interface has the
// mean of its two sides' densities and tensions, and (rho_a + rho_b) / (sigma_a + sigma_b) is at
// least the smaller of rho_a / sigma_a and rho_b / sigma_b, so the smallest bound over the
// behavior's particles holds for every interface.
double time_step(const usph::Pass& pass) {
  return usph_csf::capillary_step(pass, pass.scalar_property(kTension), [](double own) { return own; });
}

usph::Behavior declare() {
  usph::Behavior b("interface_tension", "1.2.0",
                   "Tension of the interface between fluids: continuum surface force on a colour field.");
  b.scalar(kTension, 0.03).range(0, 1e4).unit("N/m")
      .doc("Tension of this fluid's interfaces with the other fluids of the behavior; an interface gets the mean "
           "of its two fluids' values. The pressure inside a drop of radius R exceeds the outside's by sigma / R "
           "(2 sigma / R in 3D).");
  b.scalar(kFluidDensity, 1000).range(1e-3, 1e5).unit("kg/m^3")
      .doc("Deprecated, not used (accepted so scenes written for 1.1 load): the capillary time-step bound takes "
           "each fluid's density from its particles, mass / volume.");
  b.string(kFluid, "")
      .doc("The particle set whose fluid these particles are; empty: each particle's own set.");
  b.field(kPhase, USPH_FIELD_INT, -1.0, "1", "Index of the particle set naming the particle's fluid.");
  b.field(kNormal, USPH_FIELD_VEC3, 0.0, "1/m",
          "Colour gradient -sum_{j of another fluid} V_j grad W_ij / S: points into the particle's fluid, about 1/(2h) "
          "at an interface, 0 away from one.");
  b.field(kColour, USPH_FIELD_FLOAT, 0.0, "1",
          "Colour of the particle's own fluid, 1 - sum_{j of another fluid} V_j W_ij / S: 1 away from an interface, "
          "about 1/2 at one.");
  b.pass("identify", USPH_PASS_PARTICLE, USPH_STAGE_STATE)
      .reads(USPH_FIELD_SET)
      .writes(kPhase)
      .doc("phase = the set `fluid` names, or the particle's own set.")
      .run<identify>();
  b.pass("normal", USPH_PASS_NEIGHBOR, USPH_STAGE_STATE)
      .reads_neighbors(USPH_FIELD_POSITION)
      .reads_neighbors(USPH_FIELD_VOLUME)
      .reads_neighbors(kPhase)
      .writes(kNormal)
      .writes(kColour)
      .cell_batches()
      .radius_factor(usph_csf::kReach)
      .doc("Colour and colour gradient (kernel of twice the support) over the neighbors of other fluids.")
      .run<normal>();
  b.pass("force", USPH_PASS_NEIGHBOR, USPH_STAGE_FORCE)
      .reads_neighbors(USPH_FIELD_POSITION)
      .reads_neighbors(USPH_FIELD_VOLUME)
      .reads_neighbors(kPhase)
      .reads_neighbors(kNormal)
      .reads(USPH_FIELD_MASS)
      .reads(kColour)
      .accumulates(USPH_FIELD_ACCELERATION)
      .weight_linear()
      .cell_batches()
      .radius_factor(usph_csf::kReach)
      .doc("a = sigma kappa grad c V / m; kappa: -div n over the own fluid's normals (divergence corrected for the "
           "cut-off support), extrapolated to the interface.")
      .run<force>();
  b.time_step_bound<time_step>();
  b.time_step_reads({USPH_FIELD_MASS, USPH_FIELD_VOLUME});
  return b;
}

}  // namespace

USPH_PLUGIN("interface_tension", "1.2.0", "Tension of interfaces between fluids (CSF).", declare)
