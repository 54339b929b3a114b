/*
 * Names with one meaning across all of usph.
 *
 * Standard fields exist on every particle; the engine creates and integrates them.
 * Shared property names blend between different behaviors that declare them, so a behavior
 * that declares one must use it with the type and unit listed here (the conformance kit
 * checks this).
 */
#ifndef USPH_STANDARD_NAMES_H
#define USPH_STANDARD_NAMES_H

/* Standard fields. */
#define USPH_FIELD_POSITION "position"         /* vec3, m; integrated by the engine */
#define USPH_FIELD_VELOCITY "velocity"         /* vec3, m/s; integrated by the engine */
#define USPH_FIELD_ACCELERATION "acceleration" /* vec3, m/s^2; zeroed every step, forces add to it */
#define USPH_FIELD_MASS "mass"                 /* float, kg */
#define USPH_FIELD_VOLUME "volume"             /* float, m^3 (m^2 in 2D); rest volume, spacing^d at start */
#define USPH_FIELD_ID "id"                     /* int, stable particle id (particles are reordered) */
#define USPH_FIELD_SET "set"                   /* int, index of the particle set it came from */
#define USPH_FIELD_FIXED "fixed"               /* int, 1: the engine does not integrate it */

/* Shared fields: not created by the engine, but one column however many behaviors declare
 * them, each with the type and unit listed here. They are recomputed every step: when no active
 * behavior writes one, the engine sets it back to its initial value. Walls without particles
 * (volume maps) accumulate into them, so several walls add up; fluids read them. */
#define USPH_FIELD_WALL_VOLUME "wall_volume"     /* float, 1: integral of W over the solid within the support */
#define USPH_FIELD_WALL_GRADIENT "wall_gradient" /* vec3, 1/m: gradient of wall_volume */
/* The walls' moment M = sum over the wall's (virtual) particles b of V_b grad W(x - x_b) (x_b - x)^T,
 * a symmetric tensor: its diagonal (xx, yy, zz) and off-diagonal (xy, xz, yz). With it a fluid
 * extrapolates its pressure into the wall (p_b = p + grad p . (x_b - x): along its own gradient,
 * or with grad p = rho g, g the body_acceleration below), so a wall supports a pressure that
 * varies along it, as the hydrostatic one does. */
#define USPH_FIELD_WALL_MOMENT "wall_moment"             /* vec3, 1 */
#define USPH_FIELD_WALL_MOMENT_CROSS "wall_moment_cross" /* vec3, 1 */
/* The body acceleration (gravity) of the particle, g: body forces accumulate into it besides
 * the acceleration. With it a fluid extrapolates its pressure into walls hydrostatically,
 * p_b = p + rho (g - a_w) . (x_b - x) (Adami et al. 2012; the walls at rest, a_w = 0). */
#define USPH_FIELD_BODY_ACCELERATION "body_acceleration" /* vec3, m/s^2 */

/* 1.1: a behavior writes 1 into a particle's `expired` (a shared int field, initial value 0) to
 * remove the particle at the end of the step (a sink, an emitter's particles leaving the domain);
 * it never writes 0, which would undo another behavior's mark. The others keep their order.
 * Frames and checkpoints after that step no longer have it; its id is not given to another
 * particle. */
#define USPH_FIELD_EXPIRED "expired"

/* State shared by name: one column however many behaviors declare it, declared by each with
 * this type and unit (usph::declare_temperature_field in usph/sdk.hpp). Unlike the shared
 * fields above it is kept across steps (a behavior that is not active leaves it as it was), and
 * tracks can key weights over it (`"over": "temperature"`). */
#define USPH_FIELD_TEMPERATURE "temperature" /* float, K; 293.15 K at the start */

/* Shared property names; each must be declared with the type and unit listed below. */
#define USPH_PROP_REST_DENSITY "rest_density"
#define USPH_PROP_VISCOSITY "viscosity" /* kinematic */
#define USPH_PROP_SPEED_OF_SOUND "speed_of_sound"
#define USPH_PROP_STIFFNESS "stiffness"
#define USPH_PROP_SURFACE_TENSION "surface_tension"
#define USPH_PROP_YOUNGS_MODULUS "youngs_modulus"
#define USPH_PROP_POISSON_RATIO "poisson_ratio"
#define USPH_PROP_FRICTION "friction"
#define USPH_PROP_DAMPING "damping"

/* The same names with their type (a usph_property_type of usph/abi.h) and SI unit, as one list:
 * USPH_STANDARD_PROPERTIES(X) expands X(name, type, unit) once per name. */
#define USPH_STANDARD_PROPERTIES(X)                  \
  X(USPH_PROP_REST_DENSITY, USPH_PROP_SCALAR, "kg/m^3") \
  X(USPH_PROP_VISCOSITY, USPH_PROP_SCALAR, "m^2/s")     \
  X(USPH_PROP_SPEED_OF_SOUND, USPH_PROP_SCALAR, "m/s")  \
  X(USPH_PROP_STIFFNESS, USPH_PROP_SCALAR, "Pa")        \
  X(USPH_PROP_SURFACE_TENSION, USPH_PROP_SCALAR, "N/m") \
  X(USPH_PROP_YOUNGS_MODULUS, USPH_PROP_SCALAR, "Pa")   \
  X(USPH_PROP_POISSON_RATIO, USPH_PROP_SCALAR, "1")     \
  X(USPH_PROP_FRICTION, USPH_PROP_SCALAR, "1")          \
  X(USPH_PROP_DAMPING, USPH_PROP_SCALAR, "1/s")

#endif /* USPH_STANDARD_NAMES_H */
