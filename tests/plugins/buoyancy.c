/* buoyancy: Archimedes' upthrust on particles immersed in an ambient fluid of density rho_a that
 * is not simulated (a balloon in air, a body in a sea not resolved by particles):
 *
 *   a_i += -weight_i * submerged_i * (rho_a / rho_i) * g,   rho_i = mass_i / volume_i
 *
 * With the same g given to a gravity behavior, a particle lighter than the ambient fluid rises.
 * A plugin written in plain C11 against usph/abi.h alone, without the C++ layer: the declaration
 * structs are written out, and the pass reads the views by the order it declared them in. */
#include <usph/abi.h>
#include <usph/standard_names.h>

#include <inttypes.h>
#include <stdio.h>

/* The pass's field views, in the order of kAccesses. */
enum { MASS, VOLUME, SUBMERGED, ACCELERATION, UPTHRUST };
/* The property views, in the order of kProperties. */
enum { AMBIENT_DENSITY, GRAVITY };

static const float* floats_of(const usph_pass_context* context, int field) {
  return (const float*)context->fields[field].data[0];
}

static float scalar_at(const usph_property_view* view, uint32_t i) {
  return ((const float*)view->data)[i * view->stride];
}

static const float* vec3_at(const usph_property_view* view, uint32_t i) {
  return (const float*)view->data + 3u * i * view->stride;
}

static uint32_t upthrust(const usph_pass_context* context, const usph_batch* batch, usph_message* error) {
  const float* mass = floats_of(context, MASS);
  const float* volume = floats_of(context, VOLUME);
  const float* submerged = floats_of(context, SUBMERGED);
  float* a[3] = {(float*)context->fields[ACCELERATION].data[0], (float*)context->fields[ACCELERATION].data[1],
                 (float*)context->fields[ACCELERATION].data[2]};
  float* ratio = (float*)context->fields[UPTHRUST].data[0];
  const usph_property_view* ambient = &context->properties[AMBIENT_DENSITY];
  const usph_property_view* gravity = &context->properties[GRAVITY];
  for (uint32_t i = batch->begin; i < batch->end; ++i) {
    const float w = context->weight[i * context->weight_stride];
    if (w == 0.0f) continue; /* the behavior is not on this particle: leave it untouched */
    if (!(mass[i] > 0.0f)) {
      snprintf(error->text, error->capacity, "particle %" PRIu32 " has mass %g; buoyancy needs a positive mass", i,
               (double)mass[i]);
      return USPH_ERROR;
    }
    ratio[i] = w * submerged[i] * scalar_at(ambient, i) * volume[i] / mass[i];
    const float* g = vec3_at(gravity, i);
    for (int c = 0; c < 3; ++c) a[c][i] -= ratio[i] * g[c];
  }
  return USPH_OK;
}

static const usph_property_decl kProperties[] = {
    {.struct_size = sizeof(usph_property_decl), .type = USPH_PROP_SCALAR, .blend = USPH_BLEND_MEAN,
     .name = "ambient_density", .default_value = {1000.0, 0.0, 0.0}, .min_value = 0.0, .max_value = 1e5,
     .unit = "kg/m^3", .doc = "Density of the fluid the particles are immersed in (not simulated)."},
    {.struct_size = sizeof(usph_property_decl), .type = USPH_PROP_VEC3, .blend = USPH_BLEND_MEAN,
     .name = "gravity", .default_value = {0.0, -9.81, 0.0},
     .min_value = -1e3, .max_value = 1e3, .unit = "m/s^2",
     .doc = "Gravity the ambient fluid is under; give a gravity behavior the same."}};

static const usph_field_decl kFields[] = {
    {.struct_size = sizeof(usph_field_decl), .type = USPH_FIELD_FLOAT, .name = "submerged", .initial_value = 1.0,
     .unit = "1", .doc = "Fraction of the particle's volume in the ambient fluid, 0..1 (a set's `fields`)."},
    {.struct_size = sizeof(usph_field_decl), .type = USPH_FIELD_FLOAT, .name = "upthrust", .initial_value = 0.0,
     .unit = "1", .doc = "Upthrust over the particle's weight this step (weighted); above 1 it rises."}};

static const usph_field_access kAccesses[] = {
    {sizeof(usph_field_access), USPH_READ, USPH_FIELD_MASS},
    {sizeof(usph_field_access), USPH_READ, USPH_FIELD_VOLUME},
    {sizeof(usph_field_access), USPH_READ, "submerged"},
    {sizeof(usph_field_access), USPH_ACCUMULATE, USPH_FIELD_ACCELERATION},
    {sizeof(usph_field_access), USPH_WRITE, "upthrust"}};

static const usph_pass_decl kPasses[] = {
    {.struct_size = sizeof(usph_pass_decl), .kind = USPH_PASS_PARTICLE, .stage = USPH_STAGE_FORCE,
     .flags = USPH_PASS_WEIGHT_LINEAR, .name = "upthrust",
     .doc = "a -= weight * submerged * (ambient_density / rho) * gravity, rho = mass / volume.",
     .accesses = kAccesses, .access_count = sizeof kAccesses / sizeof kAccesses[0], .run = upthrust}};

static const usph_behavior_decl kBehaviors[] = {
    {.struct_size = sizeof(usph_behavior_decl), .id = "buoyancy", .version = "1.0.0",
     .doc = "Archimedes' upthrust from an ambient fluid that is not simulated.", .properties = kProperties,
     .property_count = sizeof kProperties / sizeof kProperties[0], .fields = kFields,
     .field_count = sizeof kFields / sizeof kFields[0], .passes = kPasses,
     .pass_count = sizeof kPasses / sizeof kPasses[0]}};

static const usph_plugin kPlugin = {.struct_size = sizeof(usph_plugin), .abi_major = USPH_ABI_MAJOR,
                                    .abi_minor = USPH_ABI_MINOR, .name = "buoyancy", .version = "1.0.0",
                                    .doc = "Buoyancy, written in C.", .behaviors = kBehaviors,
                                    .behavior_count = 1};

USPH_EXPORT const usph_plugin* usph_plugin_entry(uint32_t host_abi_major, uint32_t host_abi_minor) {
  (void)host_abi_minor;
  return host_abi_major == USPH_ABI_MAJOR ? &kPlugin : NULL;
}
