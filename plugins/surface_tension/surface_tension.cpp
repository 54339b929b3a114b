// surface_tension: the tension of a liquid's free surface, as a continuum surface force (CSF,
// Brackbill, Kothe & Zemach 1992; in SPH, Morris 2000), a = 2 sigma kappa grad c / rho, the
// curvature from a divergence corrected for the truncated support and extrapolated to the
// surface (csf.hpp, shared with interface_tension).
//
// Why CSF and not Akinci, Akinci & Teschner (2013): their cohesion and curvature forces make
// drops round, but their coefficient is no tension in N/m — the curvature term's pull across a
// drop falls as 1/R, and the pairwise cohesion adds a pressure of its own even under a flat
// surface, so the Laplace pressure is sigma / R at no single setting. CSF's is sigma kappa by
// construction, which tests/physics/test_surface_tension.cpp checks.
//
// A free surface has particles on one side only. The colour c = sum_j V_j W_ij / S falls from 1
// inside to 1/2 at the surface (the kernel is symmetric) and on to 0 a support beyond it, where
// no particle carries the force: the particles sample half of the colour's jump, so the force is
// doubled. Walls and particles the behavior is not on are neither liquid nor vapour: the colour
// counts only the behavior's particles, so a wall neither pulls nor repels (no adhesion).
//
// Time step: the capillary bound of Brackbill et al. (csf.hpp), from the tension and the
// liquid's density, which the bound reads from the particles (mass / volume, ABI 1.3): the
// fluid's rest density, so a scene gives it once. The property `liquid_density` that 1.1 needed
// for it is still accepted (scenes written for 1.1 load) and no longer used.
//
// Passes: `normal` (STATE) writes grad c and c into `surface_normal` and `surface_colour`;
// `force` (FORCE, so after every normal) takes the curvature from the neighbors' normals.
// Weight-linear: a particle's weight scales its force; neighbors count when the behavior is on
// them, whatever their weight. Not antisymmetric: the force is CSF's, not pairwise.
#include "csf.hpp"

#include <usph/sdk.hpp>

namespace {

constexpr const char* kNormal = "surface_normal";
constexpr const char* kColour = "surface_colour";
constexpr const char* kLiquidDensity = "liquid_density";

void normal(const usph::Pass& pass) {
  const auto weight = pass.weights();
  usph_csf::colour_gradient(pass, kNormal, kColour, 1.0f, [&](uint32_t, uint32_t j) { return weight[j] > 0.0f; });
}

void force(const usph::Pass& pass) {
  const auto weight = pass.weights();
  usph_csf::csf_force(pass, kNormal, kColour, pass.scalar_property(USPH_PROP_SURFACE_TENSION), 2.0f,
                      [&](uint32_t, uint32_t j) { return weight[j] > 0.0f; });
}

// The capillary step (csf.hpp) of a free surface: the vapour weighs nothing beside the liquid, so
// the mean density of the two sides is half the liquid's.
double time_step(const usph::Pass& pass) {
  return usph_csf::capillary_step(pass, pass.scalar_property(USPH_PROP_SURFACE_TENSION),
                                  [](double liquid) { return 0.5 * liquid; });
}

usph::Behavior declare() {
  usph::Behavior b("surface_tension", "1.2.0",
                   "Tension of a free liquid surface: continuum surface force with a corrected curvature.");
  b.scalar(USPH_PROP_SURFACE_TENSION, 0.0728).range(0, 1e4).unit("N/m")
      .doc("Surface tension sigma: the pressure inside a drop of radius R exceeds the outside's by sigma / R "
           "(2 sigma / R in 3D).");
  b.scalar(kLiquidDensity, 1000).range(1e-3, 1e5).unit("kg/m^3")
      .doc("Deprecated, not used (accepted so scenes written for 1.1 load): the capillary time-step bound takes "
           "the liquid's density from its particles, mass / volume.");
  b.field(kNormal, USPH_FIELD_VEC3, 0.0, "1/m",
          "Colour gradient sum_j V_j grad W_ij / S over the behavior's particles: points into the liquid, "
          "about 1/(2h) in the surface's band (h the support radius), 0 inside.");
  b.field(kColour, USPH_FIELD_FLOAT, 0.0, "1",
          "Colour sum_j V_j W_ij / S over the behavior's particles, itself included: 1 inside, about 1/2 at the "
          "surface.");
  b.pass("normal", USPH_PASS_NEIGHBOR, USPH_STAGE_STATE)
      .reads_neighbors(USPH_FIELD_POSITION)
      .reads_neighbors(USPH_FIELD_VOLUME)
      .writes(kNormal)
      .writes(kColour)
      .cell_batches()
      .radius_factor(usph_csf::kReach)
      .doc("Colour and colour gradient (kernel of twice the support) over the neighbors the behavior is on.")
      .run<normal>();
  b.pass("force", USPH_PASS_NEIGHBOR, USPH_STAGE_FORCE)
      .reads_neighbors(USPH_FIELD_POSITION)
      .reads_neighbors(USPH_FIELD_VOLUME)
      .reads_neighbors(kNormal)
      .reads(USPH_FIELD_MASS)
      .reads(kColour)
      .accumulates(USPH_FIELD_ACCELERATION)
      .weight_linear()
      .cell_batches()
      .radius_factor(usph_csf::kReach)
      .doc("a = 2 sigma kappa grad c V / m; kappa: -div n (divergence corrected for the cut-off support), "
           "extrapolated to the surface.")
      .run<force>();
  b.time_step_bound<time_step>();
  b.time_step_reads({USPH_FIELD_MASS, USPH_FIELD_VOLUME});
  return b;
}

}  // namespace

USPH_PLUGIN("surface_tension", "1.2.0", "Surface tension of free liquid surfaces (CSF).", declare)
