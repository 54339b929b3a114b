// rigid: rigid bodies of particles, coupled both ways with fluids, in contact with walls and
// with each other.
//
// The paper's rigid behavior (Lenaerts & Dutré, "An Architecture for Unified SPH Simulations",
// section 2): the particle forces of each body are accumulated into a total force and torque,
// which move the body rigidly — its third pass type, a pass over a cluster of particles. A body
// is the particles of one particle set the behavior is on (the cluster field is the standard
// `set`: nothing to declare in a scene); a set the behavior reaches over part of it (a region,
// a field) is a body of that part. Why particles rather than a separate solver: the fluid already
// sees any particle it is not on as an Akinci et al. 2012 boundary particle, so a body sampled by
// particles is a moving wall to it with no extra code, and a fluid keyed to rigid (and back) is
// the same particles, instantly: the body is set up from its particles whenever its weight turns
// positive.
//
//   mass (STATE): m = rest_density V, as the fluid's, so a keyed density makes a body sink.
//   contact_pressure (STATE), forces (FORCE): contact.hpp — pressure-like contact with walls
//     (wall particles, walls without particles through the shared wall fields) and other bodies,
//     and the reaction of the fluid's pressure on the body.
//   move (UPDATE, cluster): body.hpp — the body's momenta from its particles' integrated
//     velocities, its orientation as a unit quaternion, its particles placed rigidly.
//
// Weights: the forces are the particle's weight times the full term (weight-linear); a particle
// of weight w < 1 ends the step at w times its rigid motion plus (1 - w) times what the other
// behaviors gave it, and counts with w times its mass in its body's sums.
#include "body.hpp"
#include "contact.hpp"

#include <usph/sdk.hpp>

#include <algorithm>

namespace {
using namespace usph_rigid;

void mass(const usph::Pass& pass) {
  const auto volume = pass.read(USPH_FIELD_VOLUME);
  const auto m = pass.write(USPH_FIELD_MASS);
  const auto rho0 = pass.scalar_property(USPH_PROP_REST_DENSITY);
  const auto weight = pass.weights();
  for (uint32_t i = pass.begin(); i < pass.end(); ++i)
    if (weight[i] != 0.0f) m[i] = rho0[i] * volume[i];
}

// Contacts are as stiff as a fluid of the same speed of sound: the acoustic CFL 0.2 h / c.
double time_step(const usph::Pass& pass) {
  const float c_max = usph::largest_over_active(pass, pass.scalar_property(USPH_PROP_SPEED_OF_SOUND));
  return c_max > 0.0f ? 0.2 * pass.support_radius() / c_max : 0.0;
}

usph::Behavior declare() {
  usph::Behavior b("rigid", "1.1.0",
                   "Rigid bodies: the particles of each set the behavior is on move as one body under their forces, push "
                   "fluids and are pushed by them, and touch walls and each other.");
  b.scalar(USPH_PROP_REST_DENSITY, 1000).range(1, 1e5).unit("kg/m^3")
      .doc("Density of the body: mass = rest_density x volume, as the fluid's, so a body lighter than the fluid floats.");
  b.scalar(USPH_PROP_SPEED_OF_SOUND, 30).range(1e-4, 1e4).unit("m/s")
      .doc("Stiffness of contacts with walls and other bodies, as of a fluid of this speed of sound (Tait, exponent 7): "
           "about 10x the fastest impact keeps overlaps near 1%; bounds the step to 0.2 h / c.");
  b.scalar(kContactDamping, 0.5).range(0, 10).unit("1")
      .doc("Monaghan viscosity alpha of approaching contacts (as the fluid's artificial viscosity); 0: elastic contacts.");

  usph::declare_fluid_fields(b);  // density, pressure, kinematic_viscosity: read at fluid neighbors
  b.field(kContactPressure, USPH_FIELD_FLOAT, 0.0, "Pa",
          "Pressure of the body's contact with walls and other bodies (0 when it touches none).");
  b.field(kBodyOffset, USPH_FIELD_VEC3, 0.0, "m", "The particle's place in its body's frame, from the body's centre.");
  usph::declare_wall_fields(b);

  b.pass("mass", USPH_PASS_PARTICLE, USPH_STAGE_STATE)
      .reads(USPH_FIELD_VOLUME)
      .writes(USPH_FIELD_MASS)
      .doc("mass = rest_density * volume.")
      .run<mass>();
  b.pass("contact_pressure", USPH_PASS_NEIGHBOR, USPH_STAGE_STATE)
      .reads_neighbors(USPH_FIELD_POSITION)
      .reads(USPH_FIELD_MASS)
      .reads_neighbors(USPH_FIELD_VOLUME)
      .reads_neighbors(USPH_FIELD_SET)
      .reads_neighbors(USPH_FIELD_FIXED)
      .reads(USPH_FIELD_WALL_VOLUME)
      .writes(kContactPressure)
      .cell_batches()
      .doc("Tait pressure of the kernel sum over solids only: the own body (at most the rest lattice's sum), other "
           "bodies, fixed particles, wall_volume.")
      .run<contact_pressure>();
  b.pass("forces", USPH_PASS_NEIGHBOR, USPH_STAGE_FORCE)
      .weight_linear()
      .reads_neighbors(USPH_FIELD_POSITION)
      .reads_neighbors(USPH_FIELD_VELOCITY)
      .reads_neighbors(USPH_FIELD_MASS)
      .reads_neighbors(USPH_FIELD_VOLUME)
      .reads_neighbors(USPH_FIELD_SET)
      .reads_neighbors(USPH_FIELD_FIXED)
      .reads_neighbors(kContactPressure)
      .reads_neighbors(kFluidDensity)
      .reads_neighbors(kFluidPressure)
      .reads_neighbors(kFluidViscosity)
      .reads(USPH_FIELD_WALL_GRADIENT)
      .accumulates(USPH_FIELD_ACCELERATION)
      .cell_batches()
      .doc("Contact pressure and approach damping against other bodies and walls; the reaction of fluid neighbors' "
           "Akinci pressure and laminar friction on the body.")
      .run<forces>();
  b.pass("move", USPH_PASS_CLUSTER, USPH_STAGE_UPDATE)
      .cluster_field(USPH_FIELD_SET)
      .reads(USPH_FIELD_MASS)
      .reads(USPH_FIELD_FIXED)
      .writes(USPH_FIELD_POSITION)
      .writes(USPH_FIELD_VELOCITY)
      .writes(kBodyOffset)
      .doc("Each body's momenta from its particles' velocities, its orientation turned, its particles placed rigidly "
           "(blended with the others' result by weight).")
      .cluster_reduction<reduce, update, run, kSums, kStates>();
  b.time_step_bound<time_step>();
  return b;
}

}  // namespace

USPH_PLUGIN("rigid", "1.1.0", "Rigid bodies of particles, two-way coupled with fluids.", declare)
