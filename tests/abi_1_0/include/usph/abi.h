/*
 * usph plugin ABI — the only thing that crosses between the engine and a behavior plugin.
 *
 * Rules that keep this boundary stable:
 *   - Plain C: no C++ types, no exceptions, no STL. A plugin built with another compiler or
 *     standard library loads as long as it speaks this ABI.
 *   - Every struct starts with `struct_size`. A reader only touches members that lie inside
 *     the size the writer declared, so structs grow by appending members (minor version).
 *     Arrays of declaration structs are walked with the struct_size of their first element.
 *   - One exported entry point, `usph_plugin_entry`. The host offers its ABI version; the
 *     plugin answers with a description whose `abi_major` must equal the host's and whose
 *     `abi_minor` must not exceed it. Anything else is refused with a message.
 *   - All strings and arrays a plugin hands out live as long as the library stays loaded;
 *     the engine keeps the library loaded while anything made from it exists.
 *   - Nothing crosses per particle or per pair: passes receive batches (ranges of particles,
 *     with neighbor lists, cells with packed candidates, or cluster members) and loop themselves.
 *
 * Numbers: particle fields are float32 (vec3 fields as three component arrays) or int32.
 * Property defaults and ranges are declared in double; blended values reach passes as float32.
 */
#ifndef USPH_ABI_H
#define USPH_ABI_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define USPH_ABI_MAJOR 1u
#define USPH_ABI_MINOR 0u

/* Set by usph_add_behavior_plugin(): headers of another ABI major than the package's. */
#if defined(USPH_EXPECTED_ABI_MAJOR) && (USPH_EXPECTED_ABI_MAJOR != USPH_ABI_MAJOR)
#error "usph SDK headers do not match the ABI major version of the usph package"
#endif

/* Name of the one symbol a plugin exports. */
#define USPH_ENTRY_POINT_NAME "usph_plugin_entry"

#if defined(_WIN32)
#define USPH_EXPORT __declspec(dllexport)
#else
#define USPH_EXPORT __attribute__((visibility("default")))
#endif

/* ---- enumerations (stored as uint32_t in structs, so their size never depends on the compiler) */

typedef enum usph_field_type {
  USPH_FIELD_FLOAT = 1, /* one float per particle */
  USPH_FIELD_VEC3 = 2,  /* three float arrays (x, y, z); z is 0 in 2D scenes */
  USPH_FIELD_INT = 3    /* one int32 per particle */
} usph_field_type;

typedef enum usph_access {
  USPH_READ = 1,            /* reads the value of the batch's own particles */
  USPH_READ_NEIGHBORS = 2,  /* reads the value of neighbors or cluster members too */
  USPH_WRITE = 3,           /* sets the value of the batch's own particles */
  USPH_ACCUMULATE = 4       /* adds to the value; the engine zeroes such fields once per step */
} usph_access;

typedef enum usph_pass_kind {
  USPH_PASS_PARTICLE = 1, /* batch: a range of particles */
  USPH_PASS_NEIGHBOR = 2, /* batch: a range of particles with their neighbor lists */
  USPH_PASS_CLUSTER = 3   /* batch: the members of one cluster (reduce, then scatter) */
} usph_pass_kind;

typedef enum usph_stage {
  USPH_STAGE_STATE = 1,  /* densities, pressures, other per-step state */
  USPH_STAGE_FORCE = 2,  /* accelerations */
  USPH_STAGE_UPDATE = 3  /* after velocities are integrated, before positions are */
} usph_stage;

typedef enum usph_property_type {
  USPH_PROP_SCALAR = 1,
  USPH_PROP_INT = 2,
  USPH_PROP_BOOL = 3,
  USPH_PROP_VEC3 = 4,
  USPH_PROP_STRING = 5,
  USPH_PROP_ENUM = 6
} usph_property_type;

typedef enum usph_blend_rule {
  USPH_BLEND_MEAN = 1,     /* weighted mean over the instances active on the particle */
  USPH_BLEND_MAX = 2,      /* largest value among the active instances */
  USPH_BLEND_MIN = 3,      /* smallest value among the active instances */
  USPH_BLEND_SUM = 4,      /* weighted sum (weights not normalized) */
  USPH_BLEND_DOMINANT = 5  /* value of the instance with the largest weight (int, bool, enum, string) */
} usph_blend_rule;

typedef enum usph_kernel_type {
  USPH_KERNEL_CUBIC_SPLINE = 1,
  USPH_KERNEL_WENDLAND_C2 = 2
} usph_kernel_type;

typedef enum usph_status {
  USPH_OK = 0,
  USPH_ERROR = 1
} usph_status;

/* Pass flags. */
#define USPH_PASS_ANTISYMMETRIC 0x1u /* pair terms are antisymmetric: conserves linear momentum */
#define USPH_PASS_WEIGHT_LINEAR 0x2u /* what it accumulates is proportional to the particle's weight */
/* Neighbor passes: takes cell batches (the cell members of usph_batch: every cell's candidates
 * packed contiguously, for branch-free vector loops) instead of neighbor lists. When no pass of a
 * step needs neighbor lists, the engine builds none. The pass must still accept a batch with
 * neighbor lists (cell_count 0, or a batch too small to hold the cell members): engines and
 * tools that do not make cell batches call it that way. */
#define USPH_PASS_CELL_BATCHES 0x4u

/* Cell batches: each cell's candidate slots start at a multiple of this count (and at a 64-byte
 * boundary), and padding fills the last slots up to the next multiple. */
#define USPH_CANDIDATE_PADDING 16u
/* Position of padding candidates on every axis, m: farther than any search radius. */
#define USPH_PADDING_POSITION 1.0e9f

/* ---- declarations: what a plugin says about itself (read once, at load) ---------------------- */

typedef struct usph_property_decl {
  uint32_t struct_size;
  uint32_t type;          /* usph_property_type */
  uint32_t blend;         /* usph_blend_rule */
  const char* name;       /* lower_snake_case; shared physical names blend across behaviors */
  double default_value[3];/* scalar/int/bool/enum index: [0]; vec3: all three */
  double min_value;       /* inclusive bounds for scalar, int and each vec3 component */
  double max_value;
  const char* default_string;   /* string properties */
  const char* const* choices;   /* enum properties: the names of the choices */
  uint32_t choice_count;
  const char* unit;       /* SI unit ("kg/m^3", "m/s", "1" for dimensionless) */
  const char* doc;        /* one line */
} usph_property_decl;

typedef struct usph_field_decl {
  uint32_t struct_size;
  uint32_t type;          /* usph_field_type */
  const char* name;       /* a field this behavior adds to particles */
  double initial_value;   /* value of new particles (every component for vec3) */
  const char* unit;
  const char* doc;
} usph_field_decl;

typedef struct usph_field_access {
  uint32_t struct_size;
  uint32_t access;        /* usph_access */
  const char* field;      /* a standard field or one declared by some loaded behavior */
} usph_field_access;

typedef struct usph_pass_context usph_pass_context;
typedef struct usph_batch usph_batch;
typedef struct usph_message usph_message;

/* Runs a pass on one batch. May be called from several threads at once with disjoint batches.
 * On failure, writes a message into `error` and returns USPH_ERROR. */
typedef uint32_t (*usph_pass_fn)(const usph_pass_context* context, const usph_batch* batch,
                                 usph_message* error);

/* Optional: the largest stable time step this behavior allows, given its blended properties
 * (fields are not provided). Return a value <= 0 for "no bound". Called once per step. */
typedef double (*usph_time_step_fn)(const usph_pass_context* context);

typedef struct usph_pass_decl {
  uint32_t struct_size;
  uint32_t kind;          /* usph_pass_kind */
  uint32_t stage;         /* usph_stage */
  uint32_t flags;         /* USPH_PASS_* */
  const char* name;
  const char* doc;
  float radius_factor;    /* neighbor passes: search radius in units of the support radius */
  const char* cluster_field; /* cluster passes: int field whose value (>= 0) names the cluster */
  const usph_field_access* accesses;
  uint32_t access_count;
  usph_pass_fn run;
} usph_pass_decl;

typedef struct usph_behavior_decl {
  uint32_t struct_size;
  const char* id;         /* lower_snake_case, unique on the plugin path */
  const char* version;    /* semantic version of the behavior and its saved properties */
  const char* doc;
  const usph_property_decl* properties;
  uint32_t property_count;
  const usph_field_decl* fields;
  uint32_t field_count;
  const usph_pass_decl* passes;
  uint32_t pass_count;
  usph_time_step_fn time_step_bound; /* may be NULL */
} usph_behavior_decl;

typedef struct usph_plugin {
  uint32_t struct_size;
  uint32_t abi_major;     /* must equal the host's USPH_ABI_MAJOR */
  uint32_t abi_minor;     /* must be <= the host's USPH_ABI_MINOR */
  const char* name;
  const char* version;    /* semantic version of the library */
  const char* doc;
  const usph_behavior_decl* behaviors;
  uint32_t behavior_count;
} usph_plugin;

/* ---- run time: what a pass receives ----------------------------------------------------------- */

typedef struct usph_field_view {
  uint32_t struct_size;
  uint32_t type;          /* usph_field_type */
  uint32_t access;        /* usph_access, as declared by the pass */
  const char* name;
  void* data[3];          /* float or int32 arrays indexed by particle; vec3 uses x, y, z */
} usph_field_view;

/* The blended value of one property for every particle: value(i) = data[i * stride]
 * (stride 0: one value for all particles). Element type: float (scalar), float[3] (vec3),
 * int32 (int, bool, enum index) or const char* (string). */
typedef struct usph_property_view {
  uint32_t struct_size;
  uint32_t type;          /* usph_property_type */
  const char* name;
  const void* data;
  uint32_t stride;        /* 0 or 1 */
} usph_property_view;

struct usph_pass_context {
  uint32_t struct_size;
  uint32_t dimension;         /* 2 or 3 */
  uint32_t kernel;            /* usph_kernel_type chosen by the scene */
  uint32_t particle_count;    /* all particles; valid indices are [0, particle_count) */
  double time;                /* at the start of the step */
  double dt;                  /* of this step */
  float support_radius;       /* kernel support h: W(r) = 0 for r >= h */
  float particle_spacing;     /* initial spacing of the scene's particles */
  const char* behavior_id;
  const char* pass_name;
  const usph_field_view* fields;          /* in the order of the pass's accesses */
  uint32_t field_count;
  const usph_property_view* properties;   /* in the order of the behavior's properties */
  uint32_t property_count;
  const float* weight;        /* the behavior's weight on particle i: weight[i * weight_stride] */
  uint32_t weight_stride;     /* 0 or 1 */
};

struct usph_batch {
  uint32_t struct_size;
  uint32_t begin;             /* particle range [begin, end) */
  uint32_t end;
  /* Neighbor passes: neighbors of particle i are
   *   neighbor_indices[neighbor_offsets[i] .. neighbor_offsets[i + 1])
   * (global indices, self excluded, every particle within radius_factor * support_radius; the
   * list may hold some farther ones, which kernels weigh 0). NULL for other kinds. */
  const uint32_t* neighbor_offsets;
  const uint32_t* neighbor_indices;
  /* Cluster passes: the particle indices of one cluster, and its id. NULL for other kinds. */
  const uint32_t* members;
  uint32_t member_count;
  int32_t cluster_id;

  /* Cell batches (neighbor passes with USPH_PASS_CELL_BATCHES; members added in ABI 1.0, read
   * them only when struct_size covers them, and use the neighbor lists when cell_count is 0).
   * The batch's particles are cut into cell_count cells of consecutive particles: cell c holds
   * [cell_begin[c], cell_begin[c + 1]), with cell_begin[0] = begin, cell_begin[cell_count] = end.
   * Its candidates are the slots [candidate_begin[c], candidate_begin[c + 1]): every particle
   * within radius_factor * support_radius of any particle of the cell — the cell's own
   * particles included, each particle itself too — in ascending index order, maybe some farther
   * ones (kernels weigh them 0), then padding up to a multiple of USPH_CANDIDATE_PADDING.
   * Padding slots repeat the last candidate's index and field values, except that their
   * position is USPH_PADDING_POSITION on every axis and their weight is 0. A cell on none of
   * whose particles the behavior has weight may come without candidates (the pass skips
   * particles at weight 0). A pass writes only its batch's particles, as with neighbor lists. */
  uint32_t cell_count;
  const uint32_t* cell_begin;          /* cell_count + 1 particle indices */
  const uint32_t* candidate_begin;     /* cell_count + 1 slot offsets, multiples of USPH_CANDIDATE_PADDING */
  const uint32_t* candidate_index;     /* particle index of each slot */
  /* Parallel to the context's fields: for fields the pass declares USPH_READ_NEIGHBORS, data[]
   * holds their values gathered by slot (data[c][k] is the value of particle candidate_index[k]);
   * other fields have NULL data here (read them through the context, by particle index). */
  const usph_field_view* candidate_fields;
  const float* candidate_weight;       /* the behavior's weight on each slot's particle */
};

struct usph_message {
  uint32_t struct_size;
  uint32_t capacity;          /* bytes available in text, including the terminating zero */
  char* text;
};

/* The entry point every plugin exports (see USPH_ENTRY_POINT_NAME). Returns NULL when the
 * plugin cannot serve a host of that ABI major version. */
typedef const usph_plugin* (*usph_plugin_entry_fn)(uint32_t host_abi_major, uint32_t host_abi_minor);

#ifdef __cplusplus
}
#endif

#endif /* USPH_ABI_H */
