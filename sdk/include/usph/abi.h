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
 *   - Members marked "1.1" were appended in ABI 1.1. The host reads a plugin's struct only up to
 *     the struct_size it declares and gives the missing members their zero value, which always
 *     means "as in 1.0". A plugin reads a host struct's 1.1 members only when the struct_size the
 *     host wrote covers them (USPH_HAS_MEMBER).
 *   - Members marked "1.2" were appended in ABI 1.2, with the same rules. A member appended to a
 *     plugin struct may lie in the tail padding of the older struct (same struct_size), so the
 *     host reads a plugin's members of minor m only from a plugin that declares abi_minor >= m.
 *   - Members marked "1.3" were appended in ABI 1.3, with the same rules.
 *   - Members marked "1.4" were appended in ABI 1.4, with the same rules.
 *   - Members marked "1.5" were appended in ABI 1.5, with the same rules.
 *   - Arrays the host hands out (field views, property views, packed candidate fields) keep their
 *     element layout for the whole major version, because a plugin indexes them with its own
 *     sizeof; what a later minor has to say per element comes as a parallel array.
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
#define USPH_ABI_MINOR 5u

/* Set by usph_add_behavior_plugin(): headers of another ABI major than the package's. */
#if defined(USPH_EXPECTED_ABI_MAJOR) && (USPH_EXPECTED_ABI_MAJOR != USPH_ABI_MAJOR)
#error "usph SDK headers do not match the ABI major version of the usph package"
#endif

/* True when `object` (a pointer to a struct starting with struct_size) was written by a side that
 * knew `member`: the member lies inside the struct_size it declared. */
#define USPH_HAS_MEMBER(object, type, member) \
  ((object)->struct_size >= offsetof(type, member) + sizeof(((const type*)0)->member))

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
  USPH_FIELD_INT = 3,   /* one int32 per particle */
  /* 1.1: per-particle state of several values, stored particle after particle (data[0]) */
  USPH_FIELD_FLOATS = 4, /* `components` floats per particle: value c of particle i is at i * components + c */
  USPH_FIELD_INTS = 5,   /* `components` int32 per particle, the same layout */
  /* 1.1: a list of up to `capacity` entries of `components` 32-bit words per particle (a reference
   * neighborhood: ids and rest vectors). Word c of entry k of particle i is data[0][(i * capacity
   * + k) * components + c] (uint32_t; floats by bit copy); data[1] holds the int32 entry count of
   * each particle. */
  USPH_FIELD_LIST = 6
} usph_field_type;

typedef enum usph_access {
  USPH_READ = 1,            /* reads the value of the batch's own particles */
  USPH_READ_NEIGHBORS = 2,  /* reads the value of neighbors or cluster members too */
  USPH_WRITE = 3,           /* sets the value of the batch's own particles */
  USPH_ACCUMULATE = 4,      /* adds to the value; the engine zeroes such fields once per step */
  /* 1.1: reads every particle's value as it was when the pass's group began (usph_field_extra.
   * previous; cell batches pack neighbors' previous values) and writes the batch's own new
   * values (data). The group starts after every pass ordered before it, so the copy holds what
   * they wrote and nothing this pass or its group wrote; in an iteration it is taken again every
   * round. To other passes it is a writer of the field. The engine keeps the copy, only for
   * fields some active pass reads so: an XSPH filter or a Jacobi step. */
  USPH_READ_PREVIOUS_WRITE = 5
} usph_access;

typedef enum usph_pass_kind {
  USPH_PASS_PARTICLE = 1, /* batch: a range of particles */
  USPH_PASS_NEIGHBOR = 2, /* batch: a range of particles with their neighbor lists */
  USPH_PASS_CLUSTER = 3,  /* batch: the members of one cluster (reduce, then scatter) */
  /* 1.1: creates particles. Once per step and behavior instance, before the particles are sorted
   * for the step (so the new ones are in its neighbor search), the engine calls the pass's `emit`
   * (no batch) for how many particles to create and in which set; it appends them (unique new
   * ids, never given twice; every field at its initial value; the set's velocity, density-based
   * mass, volume, fixed flag and field values) and then calls `run` once with a particle batch
   * over the new particles, which sets their positions, velocities and fields. The pass's stage
   * is not used. */
  USPH_PASS_EMIT = 4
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
/* 1.1, weight transitions: the pass runs only on particles whose behavior weight turned positive
 * (ON_WEIGHT_RISE) or returned to 0 (ON_WEIGHT_FALL) since the previous step, before the other
 * passes of its stage, in batches (with neighbor lists for neighbor passes) of which
 * usph_pass_context.transition tells the particles concerned: the moment to store a reference
 * neighborhood or drop it. Only batches holding such a particle are passed; a behavior whose weight
 * fell to 0 everywhere still runs its FALL passes on that step. Particle and neighbor passes only. */
#define USPH_PASS_ON_WEIGHT_RISE 0x8u
#define USPH_PASS_ON_WEIGHT_FALL 0x10u

/* usph_pass_context.transition values (1.1). */
#define USPH_TRANSITION_NONE 0u
#define USPH_TRANSITION_ROSE 1u /* weight was 0 at the previous step (or the particle is new), is > 0 now */
#define USPH_TRANSITION_FELL 2u /* weight was > 0 at the previous step, is 0 now */

/* usph_pass_context.index_of_id value of an id no particle has (any more). */
#define USPH_NO_PARTICLE 0xffffffffu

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
  double initial_value;   /* value of new particles (every component for vec3; every word of FLOATS
                             and INTS; LIST fields start with no entries) */
  const char* unit;
  const char* doc;
  /* 1.1 */
  uint32_t components;    /* FLOATS, INTS, LIST: values (words) per particle or entry, 1..64 */
  uint32_t capacity;      /* LIST: the most entries one particle holds, 1..256 */
  /* 1.5 */
  uint32_t flags;         /* USPH_FIELD_TRANSIENT, or 0 */
} usph_field_decl;

/* usph_field_decl.flags (1.5). A transient field is a step's scratch: passes of one step hand
 * values to later passes of the same step through it (a solver's per-neighbor terms kept across
 * its rounds, an array-of-structs copy of a vector field). Its values do not outlive the step:
 * the re-sort does not move them, checkpoints do not save them, frames do not show them, and
 * `usph conform` does not compare them. Read a transient field only where a pass of the same
 * step wrote it first; at particles no pass wrote this step it holds nothing meaningful. A pass
 * may write it at any particle of its batch, weight 0 included. */
#define USPH_FIELD_TRANSIENT 1u

typedef struct usph_field_access {
  uint32_t struct_size;
  uint32_t access;        /* usph_access */
  const char* field;      /* a standard field or one declared by some loaded behavior */
} usph_field_access;

typedef struct usph_pass_context usph_pass_context;
typedef struct usph_batch usph_batch;
typedef struct usph_message usph_message;

/* Runs a pass on one batch. May be called from several threads at once with disjoint batches,
 * each call isolated (tbb::this_task_arena::isolate), so the pass may run its own TBB loops.
 * On failure, writes a message into `error` and returns USPH_ERROR. */
typedef uint32_t (*usph_pass_fn)(const usph_pass_context* context, const usph_batch* batch,
                                 usph_message* error);

/* Optional: the largest stable time step this behavior allows, given its blended properties
 * (and, 1.3, the standard fields it names in usph_behavior_decl.time_step_fields; no other
 * fields are provided). Return a value <= 0 for "no bound"; NaN is an error, which stops the run
 * naming the behavior. Called once per step. */
typedef double (*usph_time_step_fn)(const usph_pass_context* context);

/* 1.3, optional: a behavior instance's place in the scene, for the checks before the run. Given
 * the instance's context at t = 0 (its own property values, one each, stride 0; no fields, no
 * particles), writes two vectors and returns 1, or returns 0 when the instance has no such place. */
typedef uint32_t (*usph_place_fn)(const usph_pass_context* context, float first[3], float second[3]);

/* 1.1, emit passes: how many particles to create this step, and in which particle set (the index
 * of a set of the scene, usph_pass_context.set_names). Return 0 for none. No batch; the context
 * holds the instance's own property values (stride 0), its weight on set s as weight[s]
 * (weight_stride 1, set_count values; the engine calls emit only when one is positive and refuses
 * particles for a set at weight 0), the fields the pass declares over the current particles, and
 * as dt the previous step's (this step's is chosen after the sort; 0 at the first). The `run`
 * that follows gets the same context with particle_count grown, weight the instance's on the set
 * (stride 0), and the batch [begin, end) of the new particles. */
typedef struct usph_emission {
  uint32_t struct_size;
  uint32_t count;
  int32_t set;
} usph_emission;
typedef uint32_t (*usph_emit_fn)(const usph_pass_context* context, usph_emission* emission, usph_message* error);

/* 1.1, cluster passes with per-cluster state: after the reduction over the cluster's members
 * (batch.reduction holds the sum over all of them; batch.members all of them), updates the
 * cluster's state (batch.cluster_state) once per cluster, clusters in parallel; then `run`
 * scatters, member chunk by member chunk, with that state. Without a reduction (reduction_count
 * 0) the update runs once per cluster before the one `run` of the cluster, reduction NULL. */
typedef uint32_t (*usph_cluster_update_fn)(const usph_pass_context* context, const usph_batch* batch,
                                           usph_message* error);

/* 1.1, iterations: after each round, whether the iteration has converged, given the sum over all
 * batches of the round's reductions (reduction_count doubles) and the round number (1, 2, ...).
 * Returns 1 to stop, 0 to run another round (the engine stops at max_iterations anyway). */
typedef uint32_t (*usph_converged_fn)(const usph_pass_context* context, const double* reduction,
                                      uint32_t round);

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
  /* 1.1 */
  /* Passes this one runs after, beyond what the fields it declares imply: "behavior_id" (all its
   * passes of the stage) or "behavior_id.pass_name". Behaviors not in the scene and passes of
   * other stages are ignored; writers of one field that no order relates run in scene order.
   * An order that contradicts another declaration or the fields is an error naming both. */
  const char* const* after;
  uint32_t after_count;
  usph_emit_fn emit;                 /* USPH_PASS_EMIT: required */
  /* Cluster passes: doubles each member chunk's `reduce` adds into batch.reduction (chunks of a
   * fixed member count, ascending particle index, reduced in parallel and summed in chunk order,
   * so the same bits for any thread count), and doubles of state each cluster keeps across steps
   * (batch.cluster_state, saved in checkpoints, zero for a cluster first seen; `reduce` and `run`
   * see it read-only, `reduce` as the previous step's update left it). With reduction_count 0 a
   * cluster pass runs as in 1.0: one batch a cluster. */
  uint32_t reduction_count;
  uint32_t cluster_state_count;
  usph_pass_fn reduce;               /* member chunk by member chunk; required with reduction_count */
  usph_cluster_update_fn update;     /* once per cluster after the reduction; may be NULL */
  /* 1.2 */
  /* Neighbor passes: the name of a scalar property of the behavior that gives this pass's search
   * radius in support radii (the largest blended value over the particles the behavior is on,
   * each step; in (0, 8]): a pass that reaches farther than the others (control particles reach
   * twice the support). The engine builds this pass its own neighbor lists at that radius, so
   * every other pass keeps its search; the pass takes lists (not cell batches) and radius_factor
   * is not used. NULL: the search radius is radius_factor, as in 1.1. */
  const char* radius_property;
  /* 1.3 */
  /* Passes with a radius_property: the name of a string property of the behavior naming the
   * particle set whose particles alone are this pass's neighbors (control particles). Each
   * particle the behavior is on (weight > 0) then lists the particles of the set its blended
   * value names (none when it names no set); particles at weight 0 get empty lists. So the lists
   * cost what the particles it is on and their neighbors in that set do, not every particle's
   * wide neighborhood. NULL: every particle lists every particle within the radius, as in 1.2. */
  const char* neighbor_set_property;
  /* 1.4 */
  /* Cluster passes: an int field the engine finds the clusters from, each step, before the pass
   * runs: the connected pieces of the particles whose connect field is nonzero, two of them joined
   * when they lie within radius_factor support radii of each other (periodic images included).
   * The engine writes cluster_field: the least particle id (USPH_FIELD_ID) of each piece of two
   * or more, the same for any thread count and storage order; -1 everywhere else (a lone
   * particle's rigid motion is its own). So regions that change every
   * step — sand that stops shearing — move as clusters, found in one pass instead of one
   * neighbor hop per round. The pass declares that it reads the connect field and writes the
   * cluster field; it keeps no cluster state (its pieces have no identity across steps).
   * NULL: the cluster field is what the passes before left in it, as in 1.3. */
  const char* connect_field;
} usph_pass_decl;

/* 1.1: passes of one behavior repeated as a group until converged (an incompressible solver's
 * pressure iteration). The passes are named in their order; they belong to one stage and run, each
 * round, in that order, after the stage's other passes they depend on and before those that
 * depend on them, in groups of their own (a field one of them reads that a later one writes comes
 * from the previous round). Every batch of every pass of the group gets a zeroed batch.reduction
 * of reduction_count doubles to add into (a density error, a count); after a round the engine sums
 * them pass by pass in batch order (the same bits for any thread count) and asks `converged`
 * (context: the first pass's, pass_name the iteration's name, round set). usph graph shows the
 * group; --stats counts its rounds per step. */
typedef struct usph_iteration_decl {
  uint32_t struct_size;
  const char* name;
  const char* doc;
  const char* const* passes;
  uint32_t pass_count;
  uint32_t reduction_count;          /* 1..16 */
  uint32_t min_rounds;               /* at least this many rounds (0 counts as 1) */
  uint32_t max_rounds;               /* at most this many (0: 100); or the int property below */
  const char* max_rounds_property;   /* an int property of the behavior giving the maximum (the largest
                                        value among the particles it is on; at least min_rounds); may be NULL */
  usph_converged_fn converged;
} usph_iteration_decl;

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
  /* 1.1 */
  const usph_iteration_decl* iterations;
  uint32_t iteration_count;
  /* 1.2 */
  /* The fewest particles the behavior can act on in one particle set: for every set a track of
   * an instance names (and that does not start empty, to be filled by an emitter), the particles
   * its tracks select there at the start. A scene that gives it fewer is refused before the run,
   * naming the track and the set (a solid of one particle has no neighborhood to resist
   * deformation with). 0 or 1: no minimum, as in 1.1. */
  uint32_t min_set_particles;
  /* 1.3 */
  /* Standard fields (usph/standard_names.h: mass, volume, ...) the time-step bound reads: its
   * context's fields hold them read-only, in this order, over every particle, as the previous
   * step left them (at the first step, as the scene set them up). A capillary bound takes the
   * liquid's density from mass / volume this way instead of a property of its own. NULL, 0: no
   * fields, as in 1.2. */
  const char* const* time_step_fields;
  uint32_t time_step_field_count;
  /* The box the behavior keeps particles inside (walls such as box_walls): first = its lower
   * corner, second = its upper one. NULL: it keeps none. */
  usph_place_fn confines;
  /* Where the behavior creates particles (an emitter's nozzle): first = the point, second = the
   * direction they leave it along (any length; zero: none). A scene with walls (behaviors that
   * confine, fixed particle sets) is refused when an emitter's point lies outside every wall's box
   * grown by one support radius and its ray along the direction meets none of them: its particles
   * would fall where no wall is. NULL: it creates none at a single place (a surface emitter). */
  usph_place_fn source;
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
  void* data[3];          /* float or int32 arrays indexed by particle; vec3 uses x, y, z;
                             FLOATS, INTS and LIST: see usph_field_type */
} usph_field_view;

/* 1.1: what a field view cannot say, in an array parallel to the context's fields (field views
 * keep their 1.0 layout: plugins index arrays of them with their own sizeof). */
typedef struct usph_field_extra {
  uint32_t components;     /* FLOAT, INT: 1; VEC3: 3; FLOATS, INTS, LIST: as declared */
  uint32_t capacity;       /* LIST: entries per particle; others 1 */
  const void* previous[3]; /* USPH_READ_PREVIOUS_WRITE: the values when the pass's group began
                              (each round, in an iteration), laid out as data; NULL for other
                              access modes */
} usph_field_extra;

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
  /* 1.1 */
  const usph_field_extra* field_extras;  /* parallel to fields */
  uint64_t step;              /* steps taken before this one (0 at the first; settling steps count not) */
  uint64_t seed;              /* the scene's seed: randomness as a function of (seed, id, step) */
  /* Current index of each particle id (ids are stable; indices change as particles are re-sorted
   * every step): index_of_id[id] for id < id_count, USPH_NO_PARTICLE for an id no particle has. */
  const uint32_t* index_of_id;
  uint32_t id_count;
  uint32_t round;             /* passes of an iteration: the round, from 1; others 0 */
  /* Passes with USPH_PASS_ON_WEIGHT_RISE/FALL: USPH_TRANSITION_* of particle i; NULL for others. */
  const uint8_t* transition;
  const char* const* set_names;  /* the scene's particle sets, by index (the `set` field) */
  uint32_t set_count;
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
  /* Cluster passes: the particle indices of one cluster (ascending), and its id; with a
   * reduction, `reduce` and `run` get one chunk of them, `update` all. NULL for other kinds. */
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
  /* Parallel to the context's fields: for USPH_READ_NEIGHBORS fields, data[c][k] is the value of
   * particle candidate_index[k]; for USPH_READ_PREVIOUS_WRITE (1.1), their previous values; other
   * fields, and FLOATS, INTS and LIST fields (1.1), have NULL data here (read them by particle
   * index: candidate_index). Read-only, as all candidate arrays: passes of a fused group reading a
   * field may share them. */
  const usph_field_view* candidate_fields;
  const float* candidate_weight;       /* the behavior's weight on each slot's particle */

  /* 1.1 */
  /* Passes of an iteration, and cluster passes with reduction_count: the doubles this batch adds
   * into (zeroed for it; a cluster's update and run get the cluster's sum here, read-only). */
  double* reduction;
  /* Cluster passes with cluster_state_count: the cluster's state, cluster_state_count doubles
   * (writable in update only). */
  double* cluster_state;
};

struct usph_message {
  uint32_t struct_size;
  uint32_t capacity;          /* bytes available in text, including the terminating zero */
  char* text;
};

/* The entry point every plugin exports (see USPH_ENTRY_POINT_NAME). Returns NULL when the
 * plugin cannot serve a host of that ABI major version. */
typedef const usph_plugin* (*usph_plugin_entry_fn)(uint32_t host_abi_major, uint32_t host_abi_minor);
/* Its prototype, for plugins to define (C: `USPH_EXPORT const usph_plugin* usph_plugin_entry(...)`). */
USPH_EXPORT const usph_plugin* usph_plugin_entry(uint32_t host_abi_major, uint32_t host_abi_minor);

#ifdef __cplusplus
}
#endif

#endif /* USPH_ABI_H */
