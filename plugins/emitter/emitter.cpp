// emitter and sink: fluid entering through a nozzle and leaving through a box.
//
// emitter — a nozzle: a rectangle (a segment in 2D) or a disc of lattice-spaced particles,
// emitted at `speed` along `direction` each time the previous layer has moved one spacing
// downstream, so the emitted fluid has the rest spacing and the mass flux rho * speed * area.
// It emits into the first particle set its tracks give weight (an `empty` set of the scene,
// whose density and field values the new particles take), and not at all while its weight is 0.
// Stateless: when to emit follows from the particles already emitted (the nearest layer in the
// nozzle's footprint), so a resumed checkpoint emits exactly as the run it continues.
//
// Over a surface (`shape` "surface"; the paper's dress, Figure 8: "extra fluid is emitted over
// the entire surface of the dress to keep the dress sampled with fluid") — the particles of
// another set (`surface_set`: a cloth, an animation) are the places new particles may appear, at
// such a particle's position and with its velocity, wherever no particle that takes up volume is
// within `clearance` spacings (so new particles never overlap others, and a surface already
// covered gets none). By time t it has created floor(rate t) particles into its set: each step
// the particles due, at most 1024, at free places visited in a fixed pseudo-random order
// (counter-based on the scene's seed and the step, over the surface's particles in id order:
// independent of thread count and sorting); places it cannot find now are owed and made when
// room appears. The count so far is kept in the particles themselves (`emitter_tally`: every
// particle of a batch holds the set's total after it; the largest present is the count), so a
// resumed checkpoint continues bit for bit. Give each surface emitter its own empty set (they
// count per set).
//
// sink — particles where its weight is positive expire (the engine removes them at the end of
// the step); the scene's track `region` makes it a box.
#include <usph/sdk.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numeric>
#include <vector>

namespace {

enum Shape { kRectangle = 0, kDisc = 1, kSurface = 2 };

constexpr const char* kTally = "emitter_tally";
constexpr const char* kSurfaceSet = "surface_set";

// The nozzle as its properties say (one value for all: an emit pass has no particles yet).
struct Nozzle {
  usph::Vec3 centre, direction, across, up;  // up: the second lateral axis (3D)
  float speed = 0, spacing = 0;
  int shape = kRectangle;
  float half_width = 0, half_height = 0, radius = 0;
  uint32_t columns = 1, rows = 1;            // lattice of the lateral plane
  std::vector<usph::Vec3> points;            // lateral offsets of one layer
};

usph::Vec3 cross(usph::Vec3 a, usph::Vec3 b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}

usph::Vec3 normalized(usph::Vec3 v, const char* what) {
  const float n = v.norm();
  if (!(n > 0.0f)) throw usph::PassError(std::string(what) + " is the zero vector");
  return v * (1.0f / n);
}

// Lattice points (k + 1/2 - n/2) * spacing across each lateral axis; a disc keeps those within
// its radius. The same points every call, in the same order.
Nozzle nozzle_of(const usph::Pass& pass) {
  Nozzle n;
  n.centre = pass.vec3_property("centre")[0];
  n.direction = normalized(pass.vec3_property("direction")[0], "direction");
  if (pass.dimension() == 2) n.direction.z = 0, n.direction = normalized(n.direction, "direction in the plane");
  n.speed = pass.scalar_property("speed")[0];
  n.spacing = pass.particle_spacing();
  n.shape = pass.int_property("shape")[0];
  const bool plane = pass.dimension() == 2;
  if (plane) {
    n.across = {-n.direction.y, n.direction.x, 0};
  } else {
    const usph::Vec3 d = n.direction;
    const usph::Vec3 axis = std::fabs(d.x) <= std::fabs(d.y) && std::fabs(d.x) <= std::fabs(d.z) ? usph::Vec3{1, 0, 0}
                            : std::fabs(d.y) <= std::fabs(d.z)                                   ? usph::Vec3{0, 1, 0}
                                                                                                  : usph::Vec3{0, 0, 1};
    n.across = normalized(cross(d, axis), "direction");
    n.up = cross(d, n.across);
  }
  const float s = n.spacing;
  const float width = n.shape == kDisc ? 2 * pass.scalar_property("radius")[0] : pass.scalar_property("width")[0];
  const float height = plane ? s : n.shape == kDisc ? width : pass.scalar_property("height")[0];
  n.columns = static_cast<uint32_t>(std::max(1.0f, std::round(width / s)));
  n.rows = plane ? 1u : static_cast<uint32_t>(std::max(1.0f, std::round(height / s)));
  n.half_width = 0.5f * n.columns * s;
  n.half_height = 0.5f * n.rows * s;
  n.radius = 0.5f * width;
  for (uint32_t r = 0; r < n.rows; ++r)
    for (uint32_t c = 0; c < n.columns; ++c) {
      const float a = (c + 0.5f) * s - n.half_width, b = plane ? 0.0f : (r + 0.5f) * s - n.half_height;
      if (n.shape == kDisc && a * a + b * b > n.radius * n.radius) continue;
      n.points.push_back(n.across * a + n.up * b);
    }
  if (n.points.empty()) throw usph::PassError("the nozzle holds no lattice point at this spacing");
  return n;
}

// The set the emitter fills: the first its weight is positive on, or -1.
int32_t target_set(const usph::Pass& pass) {
  for (uint32_t s = 0; s < pass.set_count(); ++s)
    if (pass.weight(s) > 0.0f) return static_cast<int32_t>(s);
  return -1;
}

// How far downstream of the nozzle the nearest particle of `set` in its footprint is, among the
// particles [0, count); infinity when there is none.
float nearest_layer(const usph::Pass& pass, const Nozzle& n, int32_t set, uint32_t count) {
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto sets = pass.read_int(USPH_FIELD_SET);
  const float margin = 0.5f * n.spacing;
  float nearest = std::numeric_limits<float>::infinity();
  for (uint32_t i = 0; i < count; ++i) {
    if (sets[i] != set) continue;
    const usph::Vec3 r = x[i] - n.centre;
    const float along = r.dot(n.direction), a = r.dot(n.across), b = r.dot(n.up);
    const bool inside = n.shape == kDisc ? a * a + b * b <= (n.radius + margin) * (n.radius + margin)
                                         : std::fabs(a) <= n.half_width + margin && std::fabs(b) <= n.half_height + margin;
    if (inside && along >= -margin) nearest = std::min(nearest, along);
  }
  return nearest;
}

// Layers to add now, and where the first of them goes. The layers continue the lattice of the
// nearest one: k spacings behind it, for the k that put them between the nozzle and how far a
// layer moved in the last step (what the nozzle let out meanwhile; ctx.dt of an emit call is the
// last step's). After a pause (weight 0) the gap is a whole number of spacings and nothing is
// emitted for the time the nozzle was shut; with no layer in the footprint one starts at the nozzle.
struct Layers {
  uint32_t count = 0;
  float first_distance = 0;
};

Layers layers_due(const usph::Pass& pass, const Nozzle& n, int32_t set, uint32_t existing) {
  const float nearest = nearest_layer(pass, n, set, existing);
  if (std::isinf(nearest)) return {1, 0.0f};
  const float s = n.spacing;
  const float reach = pass.dt() > 0.0f ? n.speed * pass.dt() * (1.0f + 1e-4f) + 1e-5f * s : s;
  // Layer k sits at nearest - k s: from the first k within reach of the nozzle to the last k
  // still in front of it.
  const float first = std::max(1.0f, std::ceil((nearest - reach) / s));
  const float last = std::floor(nearest / s);
  if (last < first) return {};
  const auto count = static_cast<uint32_t>(std::min(64.0f, last - first + 1.0f));
  return {count, nearest - first * s};
}

// ---- over a surface --------------------------------------------------------------------------

constexpr uint32_t kMostPerStep = 1024;  // bounds a step's search; what is owed follows later

// A hash grid of the particles that take up volume (cell: the clearance), rebuilt when needed.
struct Occupancy {
  float cell = 1;
  std::vector<uint32_t> start, order;  // particles by bucket: order[start[b] .. start[b + 1])
  std::vector<uint32_t> key, cursor;   // each particle's bucket (~0: no volume); scatter cursors
  uint32_t mask = 0;

  static uint32_t bucket_of(int64_t a, int64_t b, int64_t c, uint32_t mask) {
    const uint64_t h = uint64_t(a) * 73856093ull ^ uint64_t(b) * 19349663ull ^ uint64_t(c) * 83492791ull;
    return static_cast<uint32_t>(usph::splitmix64(h)) & mask;
  }
  int64_t coordinate(float x) const { return static_cast<int64_t>(std::floor(x / cell)); }
  uint32_t bucket(usph::Vec3 p) const { return bucket_of(coordinate(p.x), coordinate(p.y), coordinate(p.z), mask); }
};

// The plan of one step's emission: made in `emit`, placed by the `run` that follows it.
struct Plan {
  uint64_t step = ~0ull;
  uint32_t old_count = 0;
  int32_t set = -1;
  int32_t tally = 0;  // the set's count after this batch
  std::vector<usph::Vec3> x, v;
  std::vector<uint32_t> sites;  // the surface's particles in id order
  Occupancy occupancy;
};

thread_local Plan plan;  // emit passes run serially: the emit and its run on one thread

int32_t surface_of(const usph::Pass& pass, int32_t target) {
  const char* name = pass.string_property(kSurfaceSet)[0];
  const int32_t surface = pass.find_set(name);
  if (surface < 0) {
    std::string sets;
    for (uint32_t s = 0; s < pass.set_count(); ++s) sets += (s ? ", " : "") + std::string(pass.set_name(s));
    throw usph::PassError("property 'surface_set' is '" + std::string(name) + "', which names no particle set of the scene (sets: " + sets + ")");
  }
  if (surface == target)
    throw usph::PassError("property 'surface_set' is '" + std::string(name) + "', the set it emits into; name another set's particles");
  return surface;
}

// How many particles the emitter has created into `set`: the largest tally its particles hold.
int32_t tally_of(const usph::Pass& pass, int32_t set, uint32_t count) {
  const auto sets = pass.read_int(USPH_FIELD_SET);
  const auto tally = pass.read_int(kTally);
  int32_t most = 0;
  for (uint32_t i = 0; i < count; ++i)
    if (sets[i] == set) most = std::max(most, tally[i]);
  return most;
}

// Counting sort of the particles that take up volume by bucket (cell: the clearance).
void fill_occupancy(const usph::Pass& pass, Occupancy& grid, float clearance, uint32_t count) {
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto volume = pass.read(USPH_FIELD_VOLUME);
  grid.cell = clearance;
  uint32_t buckets = 64;
  while (buckets < 2 * count) buckets *= 2;
  grid.mask = buckets - 1;
  grid.start.assign(buckets + 1, 0);
  grid.key.resize(count);
  for (uint32_t i = 0; i < count; ++i) {
    grid.key[i] = volume[i] > 0.0f ? grid.bucket(x[i]) : ~0u;
    if (grid.key[i] != ~0u) ++grid.start[grid.key[i] + 1];
  }
  std::partial_sum(grid.start.begin(), grid.start.end(), grid.start.begin());
  grid.order.resize(grid.start.back());
  grid.cursor.assign(grid.start.begin(), grid.start.end() - 1);
  for (uint32_t i = 0; i < count; ++i)
    if (grid.key[i] != ~0u) grid.order[grid.cursor[grid.key[i]]++] = i;
}

bool is_free(const usph::Pass& pass, const Occupancy& grid, usph::Vec3 p, float clearance) {
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const float c2 = clearance * clearance;
  const int64_t a = grid.coordinate(p.x), b = grid.coordinate(p.y), c = grid.coordinate(p.z);
  const int64_t reach_z = pass.dimension() == 3 ? 1 : 0;
  for (int64_t dz = -reach_z; dz <= reach_z; ++dz)
    for (int64_t dy = -1; dy <= 1; ++dy)
      for (int64_t dx = -1; dx <= 1; ++dx) {
        const uint32_t k = Occupancy::bucket_of(a + dx, b + dy, c + dz, grid.mask);
        for (uint32_t o = grid.start[k]; o < grid.start[k + 1]; ++o)
          if ((x[grid.order[o]] - p).squared_norm() < c2) return false;
      }
  for (const usph::Vec3& q : plan.x)
    if ((q - p).squared_norm() < c2) return false;
  return true;
}

// The surface's particles in id order (independent of how the particles are sorted).
void collect_sites(const usph::Pass& pass, int32_t surface) {
  const auto sets = pass.read_int(USPH_FIELD_SET);
  const usph_pass_context& ctx = pass.context();
  plan.sites.clear();
  for (uint32_t id = 0; id < ctx.id_count; ++id) {
    const uint32_t i = ctx.index_of_id[id];
    if (i != USPH_NO_PARTICLE && i < ctx.particle_count && sets[i] == surface) plan.sites.push_back(i);
  }
}

// A step through all n sites that spreads consecutive visits over the surface: about n / phi,
// made coprime to n.
uint32_t stride_for(uint32_t n) {
  uint32_t stride = std::max(1u, static_cast<uint32_t>(0.6180339887 * n));
  while (std::gcd(stride, n) != 1) ++stride;
  return stride;
}

// This step's new particles: the ones due, at free places of the surface.
void make_plan(const usph::Pass& pass, int32_t set) {
  const uint32_t count = pass.particle_count();
  plan.step = pass.step();
  plan.old_count = count;
  plan.set = set;
  plan.x.clear();
  plan.v.clear();
  const int32_t surface = surface_of(pass, set);
  const int32_t tally = tally_of(pass, set, count);
  plan.tally = tally;
  const double budget = std::floor(double(pass.scalar_property("rate")[0]) * pass.time());
  const double owed = std::min<double>(kMostPerStep, budget - tally);
  if (!(owed >= 1.0)) return;
  collect_sites(pass, surface);
  const auto n = static_cast<uint32_t>(plan.sites.size());
  if (n == 0) return;
  const float clearance = pass.scalar_property("clearance")[0] * pass.particle_spacing();
  fill_occupancy(pass, plan.occupancy, clearance, count);
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto v = pass.read_vec3(USPH_FIELD_VELOCITY);
  const uint32_t stride = stride_for(n);
  uint32_t k = std::min(n - 1, static_cast<uint32_t>(pass.random(0, static_cast<uint32_t>(set)) * float(n)));
  for (uint32_t visited = 0; visited < n && plan.x.size() < owed; ++visited, k = (k + stride) % n) {
    const uint32_t i = plan.sites[k];
    if (!is_free(pass, plan.occupancy, x[i], clearance)) continue;
    plan.x.push_back(x[i]);
    plan.v.push_back(v[i]);
  }
  plan.tally = tally + static_cast<int32_t>(plan.x.size());
}

usph::Emission emit_over_surface(const usph::Pass& pass, int32_t set) {
  make_plan(pass, set);
  return {static_cast<uint32_t>(plan.x.size()), set};
}

void place_over_surface(const usph::Pass& pass) {
  const int32_t set = pass.read_int(USPH_FIELD_SET)[pass.begin()];
  if (plan.step != pass.step() || plan.old_count != pass.begin() || plan.set != set ||
      plan.x.size() != pass.end() - pass.begin())
    throw usph::PassError("surface emission: the particles to place are not the ones planned this step");
  const auto x = pass.write_vec3(USPH_FIELD_POSITION);
  const auto v = pass.write_vec3(USPH_FIELD_VELOCITY);
  const auto tally = pass.write_int(kTally);
  for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
    x.set(i, plan.x[i - pass.begin()]);
    v.set(i, plan.v[i - pass.begin()]);
    tally[i] = plan.tally;
  }
}

usph::Emission emit(const usph::Pass& pass) {
  const int32_t set = target_set(pass);
  if (set < 0) return {};
  if (pass.int_property("shape")[0] == kSurface) return emit_over_surface(pass, set);
  const Nozzle n = nozzle_of(pass);
  const Layers layers = layers_due(pass, n, set, pass.particle_count());
  return {layers.count * static_cast<uint32_t>(n.points.size()), set};
}

// The batch is the new particles, layer after layer; the particles before it are the old ones.
void place(const usph::Pass& pass) {
  if (pass.int_property("shape")[0] == kSurface) return place_over_surface(pass);
  const Nozzle n = nozzle_of(pass);
  const int32_t set = pass.read_int(USPH_FIELD_SET)[pass.begin()];
  const Layers layers = layers_due(pass, n, set, pass.begin());
  const auto x = pass.write_vec3(USPH_FIELD_POSITION);
  const auto v = pass.write_vec3(USPH_FIELD_VELOCITY);
  const auto per_layer = static_cast<uint32_t>(n.points.size());
  for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
    const uint32_t k = i - pass.begin();
    const float distance = layers.first_distance - static_cast<float>(k / per_layer) * n.spacing;  // >= 0
    x.set(i, n.centre + n.direction * distance + n.points[k % per_layer]);
    v.set(i, n.direction * n.speed);
  }
}

void expire(const usph::Pass& pass) {
  const auto weight = pass.weights();
  const auto expired = pass.write_int(USPH_FIELD_EXPIRED);
  for (uint32_t i = pass.begin(); i < pass.end(); ++i)
    if (weight[i] > 0.0f) expired[i] = 1;  // never 0: another behavior may have marked it
}

// The nozzle, for the engine's check before the run that it emits into a wall (ABI 1.3
// `source`); a surface emitter has no single place.
bool nozzle(const usph::Pass& pass, usph::Vec3& point, usph::Vec3& direction) {
  if (pass.int_property("shape")[0] == kSurface) return false;
  point = pass.vec3_property("centre")[0];
  direction = pass.vec3_property("direction")[0];
  return true;
}

usph::Behavior declare_emitter() {
  usph::Behavior b("emitter", "1.2.0",
                   "A nozzle: lattice-spaced layers of particles emitted at a speed, one each time the previous layer has moved a spacing; or particles over a moving surface at a rate.");
  b.vec3("centre", {0, 0, 0}).range(-1e6, 1e6).unit("m").doc("Centre of the nozzle, where each layer starts.");
  b.vec3("direction", {1, 0, 0}).range(-1, 1).unit("1").doc("Direction of the jet (normalized; in 2D its z is dropped).");
  b.scalar("speed", 1.0).range(1e-6, 1e3).unit("m/s").doc("Speed of the emitted particles along the direction.");
  b.enumeration("shape", {"rectangle", "disc", "surface"}, kRectangle)
      .doc("Cross-section: a rectangle (a segment in 2D) or a disc; or \"surface\": over the particles of surface_set, at rate.");
  b.scalar("width", 0.1).range(1e-6, 1e3).unit("m").doc("Rectangle: extent across the jet (2D: the segment's length).");
  b.scalar("height", 0.1).range(1e-6, 1e3).unit("m").doc("Rectangle in 3D: the second extent across the jet.");
  b.scalar("radius", 0.05).range(1e-6, 1e3).unit("m").doc("Disc: radius of the cross-section (2D: half the segment).");
  b.string(kSurfaceSet, "").doc("Surface: the set over whose particles it emits (a cloth, an animation), at their positions and velocities.");
  b.scalar("rate", 1000).range(0, 1e9).unit("1/s").doc("Surface: particles per second; by time t, floor(rate t) (what finds no room now follows later).");
  b.scalar("clearance", 1).range(0.5, 4).unit("1")
      .doc("Surface: a new particle needs no particle taking up volume within this many spacings.");
  b.field(kTally, USPH_FIELD_INT, 0.0, "1", "Surface emission: particles created into the set so far, when this one was (the largest present is the count).");
  b.pass("layer", USPH_PASS_EMIT, USPH_STAGE_STATE)
      .reads(USPH_FIELD_SET)
      .reads(USPH_FIELD_VOLUME)
      .writes(USPH_FIELD_POSITION)
      .writes(USPH_FIELD_VELOCITY)
      .writes(kTally)
      .doc("Adds a layer of particles at the nozzle whenever the previous one has moved a spacing on; or, over a surface, the particles due at free places.")
      .emit<emit>()
      .run<place>();
  b.source<nozzle>();
  return b;
}

usph::Behavior declare_sink() {
  usph::Behavior b("sink", "1.0.0", "Removes the particles it has weight on (give it a region) at the end of each step.");
  b.field(USPH_FIELD_EXPIRED, USPH_FIELD_INT, 0.0, "1", "1: the particle is removed at the end of the step.");
  b.pass("drain", USPH_PASS_PARTICLE, USPH_STAGE_UPDATE)
      .writes(USPH_FIELD_EXPIRED)
      .doc("Marks the particles with weight as expired.")
      .run<expire>();
  return b;
}

}  // namespace

USPH_PLUGIN("emitter", "1.2.0", "A nozzle or a surface that emits fluid, and a sink that removes it.", declare_emitter, declare_sink)
