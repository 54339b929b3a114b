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
// sink — particles where its weight is positive expire (the engine removes them at the end of
// the step); the scene's track `region` makes it a box.
#include <usph/sdk.hpp>

#include <cmath>
#include <limits>

namespace {

enum Shape { kRectangle = 0, kDisc = 1 };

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

usph::Emission emit(const usph::Pass& pass) {
  const int32_t set = target_set(pass);
  if (set < 0) return {};
  const Nozzle n = nozzle_of(pass);
  const Layers layers = layers_due(pass, n, set, pass.particle_count());
  return {layers.count * static_cast<uint32_t>(n.points.size()), set};
}

// The batch is the new particles, layer after layer; the particles before it are the old ones.
void place(const usph::Pass& pass) {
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

usph::Behavior declare_emitter() {
  usph::Behavior b("emitter", "1.0.0",
                   "A nozzle: lattice-spaced layers of particles emitted at a speed, one each time the previous layer has moved a spacing.");
  b.vec3("centre", {0, 0, 0}).range(-1e6, 1e6).unit("m").doc("Centre of the nozzle, where each layer starts.");
  b.vec3("direction", {1, 0, 0}).range(-1, 1).unit("1").doc("Direction of the jet (normalized; in 2D its z is dropped).");
  b.scalar("speed", 1.0).range(1e-6, 1e3).unit("m/s").doc("Speed of the emitted particles along the direction.");
  b.enumeration("shape", {"rectangle", "disc"}, kRectangle).doc("Cross-section: a rectangle (a segment in 2D) or a disc.");
  b.scalar("width", 0.1).range(1e-6, 1e3).unit("m").doc("Rectangle: extent across the jet (2D: the segment's length).");
  b.scalar("height", 0.1).range(1e-6, 1e3).unit("m").doc("Rectangle in 3D: the second extent across the jet.");
  b.scalar("radius", 0.05).range(1e-6, 1e3).unit("m").doc("Disc: radius of the cross-section (2D: half the segment).");
  b.pass("layer", USPH_PASS_EMIT, USPH_STAGE_STATE)
      .reads(USPH_FIELD_SET)
      .writes(USPH_FIELD_POSITION)
      .writes(USPH_FIELD_VELOCITY)
      .doc("Adds a layer of particles at the nozzle whenever the previous one has moved a spacing on.")
      .emit<emit>()
      .run<place>();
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

USPH_PLUGIN("emitter", "1.0.0", "A nozzle that emits fluid, and a sink that removes it.", declare_emitter, declare_sink)
