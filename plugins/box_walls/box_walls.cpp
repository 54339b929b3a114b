// box_walls and box_obstacle: the walls of an axis-aligned box that holds the particles, and a
// solid box among them, as volume maps — no wall particles.
//
// For every particle the behavior is on, the walls' share of its kernel sum and its gradient,
// as the sum over dummy particles that continue the particles' rest lattice into the solid
// (lattice_table.hpp): with the fluid's sum normalized by the bulk's lattice sum, a particle of
// the rest lattice has the rest density at faces, edges and corners alike, and a uniform
// pressure is in balance there. The continuum integral of the kernel over the solid (Bender et
// al. 2019, "Volume maps") is its limit. Walls accumulate into the shared fields, so a tank and
// obstacles add up; fluids read them: rho += rho0 V / S, a -= 2 rho0 (p / rho^2) grad V / G.
// The weight scales the walls, so keyed weights let them appear or fade (with no wall active,
// the engine sets the shared fields back to 0). Viscous friction (wall_viscosity) and a contact
// pass that keeps particles a contact distance from the faces complete them.
#include "face_friction.hpp"
#include "lattice_table.hpp"

#include <usph/kernels.hpp>
#include <usph/sdk.hpp>
#include <usph/standard_names.h>

#include <cmath>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

namespace {
using usph_walls::Side;
using usph_walls::kInside;
using usph_walls::kOutside;

// A friction table in units of the support radius, one per kernel and dimension, built at
// first use.
template <std::size_t D, class Kernel>
const usph_walls::FaceFriction<D>& built_friction() {
  static const usph_walls::FaceFriction<D> table{Kernel(1.0f, D)};
  return table;
}

template <std::size_t D>
const usph_walls::FaceFriction<D>& friction_table(usph_kernel_type kernel) {
  return kernel == USPH_KERNEL_WENDLAND_C2 ? built_friction<D, usph::WendlandC2Kernel>()
                                           : built_friction<D, usph::CubicSplineKernel>();
}

// The dummy-lattice tables of a scene setting (kernel, support in spacings, side), built at
// first use (a few tenths of a second for a 3D corner, in the first step) and kept.
template <std::size_t D>
const usph_walls::WallTables<D>& wall_tables(usph_kernel_type kernel, float support, Side side) {
  struct Entry {
    usph_kernel_type kernel;
    float support;
    Side side;
    std::unique_ptr<usph_walls::WallTables<D>> tables;
  };
  static std::mutex mutex;
  static std::vector<Entry> entries;
  const std::lock_guard<std::mutex> lock(mutex);
  for (const Entry& e : entries)
    if (e.kernel == kernel && e.support == support && e.side == side) return *e.tables;
  auto tables = usph::with_kernel(kernel, support, D, [&](const auto& W) {
    return std::make_unique<usph_walls::WallTables<D>>(W, support, side);
  });
  entries.push_back({kernel, support, side, std::move(tables)});
  return *entries.back().tables;
}

const char* axis_name(unsigned k) { return k == 0 ? "x" : k == 1 ? "y" : "z"; }

// The box [lo, hi] must hold the support twice along every axis, or two opposite faces would
// reach one particle and the tables (one face per axis) would not hold.
void check_box(usph::Vec3 lo, usph::Vec3 hi, unsigned dimension, float h) {
  const float l[3] = {lo.x, lo.y, lo.z}, u[3] = {hi.x, hi.y, hi.z};
  for (unsigned k = 0; k < dimension; ++k)
    if (!(u[k] - l[k] >= 2.0f * h))
      throw usph::PassError("the box is " + std::to_string(u[k] - l[k]) + " m along " + axis_name(k) +
                            "; it must be at least twice the support radius (" + std::to_string(2.0f * h) +
                            " m), with max > min");
}

// The properties every pass reads, per particle (uniform in the usual scene).
struct Box {
  usph::Vec3PropertyView lo, hi;
  explicit Box(const usph::Pass& pass) : lo(pass.vec3_property("min")), hi(pass.vec3_property("max")) {}
  void at(uint32_t i, float* low, float* high) const {
    const usph::Vec3 l = lo[i], u = hi[i];
    low[0] = l.x, low[1] = l.y, low[2] = l.z, high[0] = u.x, high[1] = u.y, high[2] = u.z;
  }
};

// Is no part of the solid within the support radius h of x? A tank's: x is more than h inside
// every face; an obstacle's: x is more than h beyond some face's plane.
template <Side kSide, std::size_t D>
bool out_of_reach(const float* x, const float* low, const float* high, float h) {
  bool inside = true, beyond = false;
  for (unsigned k = 0; k < D; ++k) {
    inside = inside && x[k] - low[k] >= h && high[k] - x[k] >= h;
    beyond = beyond || low[k] - x[k] >= h || x[k] - high[k] >= h;
  }
  return kSide == kInside ? inside : beyond;
}

// wall_volume += w V, wall_gradient += w grad V, wall_moment(_cross) += w M: walls of several
// behaviors add up.
template <Side kSide, std::size_t D>
void volume_pass(const usph::Pass& pass) {
  const float h = pass.support_radius(), s = pass.particle_spacing(), inv_s = 1.0f / s;
  const auto& tables = wall_tables<D>(pass.kernel_type(), h * inv_s, kSide);
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto volume = pass.write(USPH_FIELD_WALL_VOLUME);
  const auto gradient = pass.write_vec3(USPH_FIELD_WALL_GRADIENT);
  const auto moment = pass.write_vec3(USPH_FIELD_WALL_MOMENT);
  const auto cross = pass.write_vec3(USPH_FIELD_WALL_MOMENT_CROSS);
  const Box box(pass);
  const auto weight = pass.weights();
  if (box.lo.uniform() && box.hi.uniform()) check_box(box.lo[0], box.hi[0], D, h);
  for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
    const float w = weight[i];
    if (w == 0.0f) continue;
    if (!box.lo.uniform() || !box.hi.uniform()) check_box(box.lo[i], box.hi[i], D, h);
    float low[3], high[3];
    box.at(i, low, high);
    const usph::Vec3 p = x[i];
    const float at[3] = {p.x, p.y, p.z};
    if (out_of_reach<kSide, D>(at, low, high, h)) continue;  // adds 0: most particles of a tank
    const usph_walls::WallSums sums = usph_walls::box_wall_sums(tables, at, low, high, inv_s);
    volume[i] += w * sums.volume;
    gradient.add(i, usph::Vec3(sums.gradient[0], sums.gradient[1], sums.gradient[2]) * w);
    moment.add(i, usph::Vec3(sums.moment[0], sums.moment[1], sums.moment[2]) * w);
    cross.add(i, usph::Vec3(sums.cross[0], sums.cross[1], sums.cross[2]) * w);
  }
}

// Viscous friction, a_i = factor nu_w T v_i (the walls at rest): Akinci's laminar term over
// wall particles in the continuum (face_friction.hpp), each face in reach adding its tensor —
// exact on a face; at edges and corners the faces' overlap counts twice. The factor is the
// fluid's, usph::laminar_factor(): 2 (d + 2) calibrated on the rest lattice, so a no-slip wall
// holds the fluid as its own viscosity does (tests/physics/test_shear_decay.cpp).
template <Side kSide, std::size_t D>
void friction_pass(const usph::Pass& pass) {
  const auto nu = pass.scalar_property("wall_viscosity");
  if (nu.uniform() && nu[0] == 0.0f) return;
  const auto& table = friction_table<D>(pass.kernel_type());
  const auto x = pass.read_vec3(USPH_FIELD_POSITION), v = pass.read_vec3(USPH_FIELD_VELOCITY);
  const auto a = pass.write_vec3(USPH_FIELD_ACCELERATION);
  const Box box(pass);
  const auto weight = pass.weights();
  const float h = pass.support_radius(), inv_h = 1.0f / h;
  const float laminar = usph::laminar_factor(pass) * inv_h * inv_h;  // as the fluid's, on its lattice
  constexpr bool kTank = kSide == kInside;
  for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
    const float w = weight[i] * nu[i];
    if (w == 0.0f) continue;
    float low[3], high[3];
    box.at(i, low, high);
    const usph::Vec3 p = x[i], vi = v[i];
    const float at[3] = {p.x, p.y, p.z}, vel[3] = {vi.x, vi.y, vi.z};
    float distance[3], diagonal[3] = {0.0f, 0.0f, 0.0f};
    bool in_reach = true;
    for (unsigned k = 0; k < D; ++k) {
      // To the nearest face, > 0 on the fluid's side (inside a tank, outside an obstacle).
      const float inside = std::min(at[k] - low[k], high[k] - at[k]) * inv_h;
      distance[k] = kTank ? inside : -inside;
      in_reach = in_reach && (kTank || distance[k] < 1.0f);  // an obstacle needs every axis
    }
    if (!in_reach) continue;
    for (unsigned k = 0; k < D; ++k) {
      // A tank's face beyond reach, or an obstacle's slab the particle is deep within: no face.
      if (distance[k] >= 1.0f || (!kTank && distance[k] <= -1.0f)) continue;
      float normal, tangential;
      table.at(distance[k], normal, tangential);
      for (unsigned j = 0; j < D; ++j) diagonal[j] += j == k ? normal : tangential;
    }
    a.add(i, usph::Vec3(w * laminar * diagonal[0] * vel[0], w * laminar * diagonal[1] * vel[1],
                        D == 3 ? w * laminar * diagonal[2] * vel[2] : 0.0f));
  }
}

// Explicit friction is stable while dt * factor nu_w |T| / h² < 2; bounded at half that.
double time_step(const usph::Pass& pass) {
  const auto nu = pass.scalar_property("wall_viscosity");
  float nu_max = 0.0f;
  if (nu.uniform()) nu_max = nu[0];
  else
    for (uint32_t i = 0; i < pass.particle_count(); ++i) nu_max = std::max(nu_max, nu[i]);
  if (nu_max <= 0.0f) return 0.0;  // no bound
  const unsigned d = pass.dimension();
  const float t_max = d == 3 ? friction_table<3>(pass.kernel_type()).largest()
                            : friction_table<2>(pass.kernel_type()).largest();
  const double h = pass.support_radius();
  return h * h / (usph::laminar_factor(pass) * nu_max * t_max);
}

// No step ends closer than the contact distance to a face: the velocity into it is cut to what
// reaches that distance. The volume terms push back only through pressure, which a splash or a
// lone droplet does not have (its density stays below rest however deep it sinks: fluid and
// wall shares still add up to at most one), so without this contact a droplet would fall
// through the floor. Runs after the engine has integrated velocities, before it moves the
// particles.

// Each cut is counted per particle in the field contact_cuts, so a run shows how often the
// walls had to act by contact rather than by pressure (in a resting tank: almost never).
constexpr const char* kContactCuts = "contact_cuts";
constexpr double kDefaultContact = 0.5;

// The contact distance in metres: the property, in particle spacings (one value per scene).
float contact_distance(const usph::Pass& pass) {
  const auto distance = pass.scalar_property("contact_distance");
  if (!distance.uniform()) throw usph::PassError("contact_distance must be the same on every particle of a scene");
  return distance[0] * pass.particle_spacing();
}

// What the contact passes read: positions, velocities, the box, weights, 1 / dt and the
// contact distance.
struct Contact {
  usph::Vec3ReadView x;
  usph::Vec3WriteView v;
  usph::WriteView<int32_t> cuts;
  Box box;
  usph::PropertyView<float> weight;
  float inv_dt, radius;  // radius: the contact distance
  explicit Contact(const usph::Pass& pass)
      : x(pass.read_vec3(USPH_FIELD_POSITION)), v(pass.write_vec3(USPH_FIELD_VELOCITY)),
        cuts(pass.write_int(kContactCuts)), box(pass), weight(pass.weights()), inv_dt(1.0f / pass.dt()),
        radius(contact_distance(pass)) {}
};

// Along axis k of a tank, the velocity that keeps x within [low, high] after a step of
// 1 / inv_dt (0 into a face the particle is already closer to).
inline float tank_speed(float v, float x, float low, float high, float inv_dt) {
  const float below = std::max(x - low, 0.0f), above = std::max(high - x, 0.0f);
  return std::min(std::max(v, -below * inv_dt), above * inv_dt);
}

template <std::size_t D>
void tank_contact(const usph::Pass& pass) {
  const Contact c(pass);
  const float* position[3] = {c.x.x, c.x.y, c.x.z};
  float* velocity[3] = {c.v.x, c.v.y, c.v.z};
  const uint32_t begin = pass.begin(), end = pass.end();
  float low[3], high[3];
  if (c.box.lo.uniform() && c.box.hi.uniform() && c.weight.uniform()) {  // one branch-free loop per axis
    if (c.weight[0] == 0.0f) return;
    c.box.at(0, low, high);
    for (unsigned k = 0; k < D; ++k) {
      const float a = low[k] + c.radius, b = high[k] - c.radius;
      const float* xk = position[k];
      float* vk = velocity[k];
      for (uint32_t i = begin; i < end; ++i) {
        const float cut = tank_speed(vk[i], xk[i], a, b, c.inv_dt);
        c.cuts[i] += cut != vk[i];
        vk[i] = cut;
      }
    }
    return;
  }
  for (uint32_t i = begin; i < end; ++i) {
    if (c.weight[i] == 0.0f) continue;
    c.box.at(i, low, high);
    for (unsigned k = 0; k < D; ++k) {
      const float cut = tank_speed(velocity[k][i], position[k][i], low[k] + c.radius, high[k] - c.radius, c.inv_dt);
      c.cuts[i] += cut != velocity[k][i];
      velocity[k][i] = cut;
    }
  }
}

// An obstacle: the box grown by the contact distance is kept out of. Beside a face (within the grown
// box's span on the other axes), the velocity towards it is cut as at a tank's face; a particle
// already inside the grown box may not move deeper along the axis it is least deep on.
template <std::size_t D>
void obstacle_contact(const usph::Pass& pass) {
  const Contact c(pass);
  for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
    if (c.weight[i] == 0.0f) continue;
    float low[3], high[3];
    c.box.at(i, low, high);
    const usph::Vec3 p = c.x[i], old = c.v[i];
    const float at[3] = {p.x, p.y, p.z};
    float vel[3] = {old.x, old.y, old.z}, depth[3];
    unsigned within = 0, shallowest = 0;
    for (unsigned k = 0; k < D; ++k) {
      low[k] -= c.radius, high[k] += c.radius;
      depth[k] = std::min(at[k] - low[k], high[k] - at[k]);  // > 0: within the grown slab
      within += depth[k] > 0.0f;
      if (depth[k] < depth[shallowest]) shallowest = k;
    }
    if (within == D) {  // inside the grown box: not deeper along the shallowest axis
      const unsigned k = shallowest;
      vel[k] = at[k] - low[k] < high[k] - at[k] ? std::min(vel[k], 0.0f) : std::max(vel[k], 0.0f);
    } else if (within == D - 1) {  // beside one face: cut the approach to it
      for (unsigned k = 0; k < D; ++k)
        if (depth[k] <= 0.0f)
          vel[k] = at[k] <= low[k] ? std::min(vel[k], (low[k] - at[k]) * c.inv_dt)
                                   : std::max(vel[k], (high[k] - at[k]) * c.inv_dt);
    }
    c.cuts[i] += vel[0] != old.x || vel[1] != old.y || vel[2] != old.z;
    c.v.set(i, usph::Vec3(vel[0], vel[1], vel[2]));
  }
}

template <void (*Fn3)(const usph::Pass&), void (*Fn2)(const usph::Pass&)>
void by_dimension(const usph::Pass& pass) {
  if (pass.dimension() == 3) Fn3(pass);
  else Fn2(pass);
}

// A tank's box: where it keeps particles, for the engine's check before the run that every
// emitter has a wall to emit into (ABI 1.3 `confines`).
bool tank_box(const usph::Pass& pass, usph::Vec3& lo, usph::Vec3& hi) {
  lo = pass.vec3_property("min")[0];
  hi = pass.vec3_property("max")[0];
  return true;
}

template <Side kSide>
usph::Behavior declare_box(const char* id, const char* doc, const char* max_doc, const char* contact_doc) {
  usph::Behavior b(id, "1.2.0", doc);
  b.vec3("min", {0, 0, 0}).range(-1e6, 1e6).unit("m").blend(USPH_BLEND_DOMINANT)
      .doc("Lower corner of the box.");
  b.vec3("max", {1, 1, 1}).range(-1e6, 1e6).unit("m").blend(USPH_BLEND_DOMINANT).doc(max_doc);
  b.scalar("wall_viscosity", 0).range(0, 1e3).unit("m^2/s")
      .doc("Kinematic viscosity of the fluid against the walls: no slip in proportion (as the fluid's own viscosity "
           "against Akinci wall particles); 0: frictionless walls.");
  b.scalar("contact_distance", kDefaultContact).range(0.2, 0.5).unit("1")
      .doc("Distance from the faces that no step ends closer than, in particle spacings. Below one half (the rest "
           "lattice's), a compressed first layer rests on the walls' pressure instead of on the contact.");
  usph::declare_wall_fields(b);
  b.field(kContactCuts, USPH_FIELD_INT, 0, "1",
          "Velocity cuts by the contact pass so far (per axis in a tank): how often the walls acted by contact.");
  b.pass("volume", USPH_PASS_PARTICLE, USPH_STAGE_STATE)
      .weight_linear()
      .reads(USPH_FIELD_POSITION)
      .accumulates(USPH_FIELD_WALL_VOLUME)
      .accumulates(USPH_FIELD_WALL_GRADIENT)
      .accumulates(USPH_FIELD_WALL_MOMENT)
      .accumulates(USPH_FIELD_WALL_MOMENT_CROSS)
      .doc("wall_volume += the kernel sum over dummy particles continuing the rest lattice into the solid, "
           "wall_gradient += its gradient, wall_moment(_cross) += their moment (tabulated per scene).")
      .run<by_dimension<volume_pass<kSide, 3>, volume_pass<kSide, 2>>>();
  b.pass("friction", USPH_PASS_PARTICLE, USPH_STAGE_FORCE)
      .weight_linear()
      .reads(USPH_FIELD_POSITION)
      .reads(USPH_FIELD_VELOCITY)
      .accumulates(USPH_FIELD_ACCELERATION)
      .doc("Viscous wall friction: the fluid's calibrated laminar factor x wall_viscosity T v, T the continuum Akinci "
           "tensor of each face in reach.")
      .run<by_dimension<friction_pass<kSide, 3>, friction_pass<kSide, 2>>>();
  b.time_step_bound<time_step>();
  if constexpr (kSide == kInside) b.confines<tank_box>();  // an obstacle keeps particles out
  constexpr auto contact3 = kSide == kInside ? tank_contact<3> : obstacle_contact<3>;
  constexpr auto contact2 = kSide == kInside ? tank_contact<2> : obstacle_contact<2>;
  b.pass("contact", USPH_PASS_PARTICLE, USPH_STAGE_UPDATE)
      .reads(USPH_FIELD_POSITION)
      .writes(USPH_FIELD_VELOCITY)
      .writes(kContactCuts)
      .doc(contact_doc)
      .run<by_dimension<contact3, contact2>>();
  return b;
}

usph::Behavior declare_tank() {
  return declare_box<kInside>(
      "box_walls", "The walls of an axis-aligned box that holds the particles (a tank), as a volume map of the rest "
                   "lattice continued into the solid, no wall particles.",
      "Upper corner of the box; at least twice the support radius from min on every axis.",
      "The velocity into a face is cut so that no step ends closer to it than the contact distance.");
}

usph::Behavior declare_obstacle() {
  return declare_box<kOutside>(
      "box_obstacle", "A solid axis-aligned box among the particles, as a volume map of the rest lattice continued into it, "
                      "no wall particles. Adds to the walls of box_walls.",
      "Upper corner of the box; at least twice the support radius from min on every axis, and the box at least a "
      "support radius from other walls (their shares add up).",
      "The velocity towards the box is cut so that no step ends closer to it than the contact distance.");
}

}  // namespace

USPH_PLUGIN("box_walls", "1.2.0", "Box walls and box obstacles as volume maps.", declare_tank, declare_obstacle)
