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
#define USPH_FIELD_ID "id"                     /* int, stable particle id (particles are reordered) */
#define USPH_FIELD_SET "set"                   /* int, index of the particle set it came from */
#define USPH_FIELD_FIXED "fixed"               /* int, 1: the engine does not integrate it */

/* Shared property names: name, type, unit. */
#define USPH_PROP_REST_DENSITY "rest_density"     /* scalar, kg/m^3 */
#define USPH_PROP_VISCOSITY "viscosity"           /* scalar, m^2/s (kinematic) */
#define USPH_PROP_SPEED_OF_SOUND "speed_of_sound" /* scalar, m/s */
#define USPH_PROP_STIFFNESS "stiffness"           /* scalar, Pa */
#define USPH_PROP_SURFACE_TENSION "surface_tension" /* scalar, N/m */
#define USPH_PROP_YOUNGS_MODULUS "youngs_modulus" /* scalar, Pa */
#define USPH_PROP_POISSON_RATIO "poisson_ratio"   /* scalar, 1 */
#define USPH_PROP_FRICTION "friction"             /* scalar, 1 */
#define USPH_PROP_DAMPING "damping"               /* scalar, 1/s */

#endif /* USPH_STANDARD_NAMES_H */
