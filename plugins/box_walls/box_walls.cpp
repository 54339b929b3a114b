// box_walls: the walls of an axis-aligned box as a volume map — no wall particles.
//
// For every particle the behavior is on, the fraction of its kernel support that lies inside
// the solid, V = integral over the solid of W(x - y) dy, and its gradient: the continuum form
// of Akinci's sum over wall particles (Bender et al. 2019, "Volume maps"), here exact for a
// box, faces, edges and corners alike. Near a corner the solid within the support is bounded
// by one face per axis (the box is at least 2h wide), so V is a kernel integral over an octant
// (octant_table.hpp). Fluids read the two fields: rho += rho0 V, a -= 2 rho0 (p / rho^2) grad V.
// The weight scales the wall, so a keyed weight lets walls appear or fade (at weight 0 the
// engine sets the shared fields back to 0). A contact pass keeps particles one radius from the faces (splashes have no
// pressure to be held by).
#include "face_friction.hpp"
#include "octant_table.hpp"

#include <usph/kernels.hpp>
#include <usph/sdk.hpp>
#include <usph/standard_names.h>

#include <cmath>
#include <string>

namespace {
using usph_walls::WallTables;
using usph_walls::Side;
using usph_walls::kInside;

// Tables in units of the support radius, one per kernel and dimension, built at first use
// (under 0.2 s, in the first step).
template <std::size_t D, class Kernel>
const WallTables<D>& tables() {
  static const WallTables<D> built{Kernel(1.0f, D)};
  return built;
}

template <std::size_t D>
const WallTables<D>& tables_for(usph_kernel_type kernel) {
  return kernel == USPH_KERNEL_WENDLAND_C2 ? tables<D, usph::WendlandC2Kernel>() : tables<D, usph::CubicSplineKernel>();
}

template <std::size_t D, class Kernel>
const usph_walls::FaceFriction<D>& friction() {
  static const usph_walls::FaceFriction<D> built{Kernel(1.0f, D)};
  return built;
}

template <std::size_t D>
const usph_walls::FaceFriction<D>& friction_for(usph_kernel_type kernel) {
  return kernel == USPH_KERNEL_WENDLAND_C2 ? friction<D, usph::WendlandC2Kernel>() : friction<D, usph::CubicSplineKernel>();
}

const char* axis_name(unsigned k) { return k == 0 ? "x" : k == 1 ? "y" : "z"; }

// The box [lo, hi] must hold the support twice along every axis, or two opposite faces would
// reach one particle and the octant form would not hold.
void check_box(usph::Vec3 lo, usph::Vec3 hi, unsigned dimension, float h) {
  const float l[3] = {lo.x, lo.y, lo.z}, u[3] = {hi.x, hi.y, hi.z};
  for (unsigned k = 0; k < dimension; ++k)
    if (!(u[k] - l[k] >= 2.0f * h))
      throw usph::PassError("box_walls: the box is " + std::to_string(u[k] - l[k]) + " m along " + axis_name(k) +
                            "; it must be at least twice the support radius (" + std::to_string(2.0f * h) +
                            " m), with max > min");
}

template <std::size_t D>
void volume_pass(const usph::Pass& pass) {
  const auto& tables = tables_for<D>(pass.kernel_type());
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto volume = pass.write(USPH_FIELD_WALL_VOLUME);
  const auto gradient = pass.write_vec3(USPH_FIELD_WALL_GRADIENT);
  const auto lo = pass.vec3_property("min"), hi = pass.vec3_property("max");
  const auto side = pass.int_property("side");
  const auto weight = pass.weights();
  const float h = pass.support_radius(), inv_h = 1.0f / h;
  if (lo.uniform() && hi.uniform()) check_box(lo[0], hi[0], D, h);
  for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
    const float w = weight[i];
    if (!lo.uniform() || !hi.uniform()) check_box(lo[i], hi[i], D, h);
    const usph::Vec3 l = lo[i], u = hi[i], p = x[i];
    const float low[3] = {l.x, l.y, l.z}, high[3] = {u.x, u.y, u.z}, at[3] = {p.x, p.y, p.z};
    float g[3] = {0.0f, 0.0f, 0.0f};
    const float v = w == 0.0f ? 0.0f : usph_walls::box_wall_volume(tables, at, low, high, static_cast<Side>(side[i]), inv_h, g);
    volume[i] = w * v;
    gradient.set(i, usph::Vec3(w * g[0], w * g[1], w * g[2]));
  }
}

// No step ends beyond a face: the velocity into the wall is cut to what reaches the face. The
// volume terms push back only through pressure, which a splash or a lone droplet does not
// have (its density stays below rest however deep it sinks: fluid and wall fractions still add
// up to at most one), so without this contact a droplet would fall through the floor.
// Runs after the engine has integrated velocities and before it moves the particles.
// Along axis k, the velocity that keeps x within [low + r, high - r] after a step of 1 / inv_dt
// (0 into a face the particle is already closer to than r).
inline float contact_speed(float v, float x, float low, float high, float inv_dt) {
  const float below = std::max(x - low, 0.0f), above = std::max(high - x, 0.0f);
  return std::min(std::max(v, -below * inv_dt), above * inv_dt);
}

template <std::size_t D>
void contact_pass(const usph::Pass& pass) {
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto v = pass.write_vec3(USPH_FIELD_VELOCITY);
  const auto lo = pass.vec3_property("min"), hi = pass.vec3_property("max");
  const auto side = pass.int_property("side");
  const auto weight = pass.weights();
  const float inv_dt = 1.0f / pass.dt();
  const float radius = 0.5f * pass.particle_spacing();
  const float* position[3] = {x.x, x.y, x.z};
  float* velocity[3] = {v.x, v.y, v.z};
  const uint32_t begin = pass.begin(), end = pass.end();
  if (lo.uniform() && hi.uniform() && side.uniform() && weight.uniform()) {  // one loop per axis
    if (weight[0] == 0.0f || side[0] != kInside) return;
    const usph::Vec3 l = lo[0], u = hi[0];
    const float low[3] = {l.x, l.y, l.z}, high[3] = {u.x, u.y, u.z};
    for (unsigned k = 0; k < D; ++k) {
      const float a = low[k] + radius, b = high[k] - radius;
      const float* xk = position[k];
      float* vk = velocity[k];
      for (uint32_t i = begin; i < end; ++i) vk[i] = contact_speed(vk[i], xk[i], a, b, inv_dt);
    }
    return;
  }
  for (uint32_t i = begin; i < end; ++i) {
    if (weight[i] == 0.0f || side[i] != kInside) continue;
    const usph::Vec3 l = lo[i], u = hi[i];
    const float low[3] = {l.x, l.y, l.z}, high[3] = {u.x, u.y, u.z};
    for (unsigned k = 0; k < D; ++k)
      velocity[k][i] = contact_speed(velocity[k][i], position[k][i], low[k] + radius, high[k] - radius, inv_dt);
  }
}

// Viscous friction, a_i = 2 (d + 2) nu_w T v_i (the walls at rest): Akinci's laminar term over
// wall particles in the continuum (face_friction.hpp), each face in reach adding its tensor —
// exact on a face; at edges and corners the faces' overlap counts twice.
template <std::size_t D>
void friction_pass(const usph::Pass& pass) {
  const auto nu = pass.scalar_property("wall_viscosity");
  if (nu.uniform() && nu[0] == 0.0f) return;
  const auto& table = friction_for<D>(pass.kernel_type());
  const auto x = pass.read_vec3(USPH_FIELD_POSITION), v = pass.read_vec3(USPH_FIELD_VELOCITY);
  const auto a = pass.write_vec3(USPH_FIELD_ACCELERATION);
  const auto lo = pass.vec3_property("min"), hi = pass.vec3_property("max");
  const auto side = pass.int_property("side");
  const auto weight = pass.weights();
  const float h = pass.support_radius(), inv_h = 1.0f / h;
  const float laminar = 2.0f * (static_cast<float>(D) + 2.0f) * inv_h * inv_h;
  for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
    const float w = weight[i] * nu[i];
    if (w == 0.0f) continue;
    const usph::Vec3 l = lo[i], u = hi[i], p = x[i], vi = v[i];
    const float low[3] = {l.x, l.y, l.z}, high[3] = {u.x, u.y, u.z}, at[3] = {p.x, p.y, p.z};
    const float vel[3] = {vi.x, vi.y, vi.z};
    const bool tank = side[i] == kInside;
    float distance[3], diagonal[3] = {0.0f, 0.0f, 0.0f};
    bool in_reach = true;
    for (unsigned k = 0; k < D; ++k) {
      // To the nearest face, > 0 on the fluid's side (inside a tank, outside an obstacle).
      const float inside = std::min(at[k] - low[k], high[k] - at[k]) * inv_h;
      distance[k] = tank ? inside : -inside;
      in_reach = in_reach && (tank || distance[k] < 1.0f);  // an obstacle needs every axis
    }
    if (!in_reach) continue;
    for (unsigned k = 0; k < D; ++k) {
      // A tank's face beyond reach, or an obstacle's slab the particle is deep within: no face.
      if (distance[k] >= 1.0f || (!tank && distance[k] <= -1.0f)) continue;
      float normal, tangential;
      table.at(distance[k], normal, tangential);
      for (unsigned j = 0; j < D; ++j) diagonal[j] += j == k ? normal : tangential;
    }
    a.add(i, usph::Vec3(w * laminar * diagonal[0] * vel[0], w * laminar * diagonal[1] * vel[1],
                        D == 3 ? w * laminar * diagonal[2] * vel[2] : 0.0f));
  }
}

void friction(const usph::Pass& pass) {
  if (pass.dimension() == 3) friction_pass<3>(pass);
  else friction_pass<2>(pass);
}

// Explicit friction is stable while dt * 2 (d + 2) nu_w |T| < 2; bounded at half that.
double time_step(const usph::Pass& pass) {
  const auto nu = pass.scalar_property("wall_viscosity");
  float nu_max = 0.0f;
  if (nu.uniform()) nu_max = nu[0];
  else
    for (uint32_t i = 0; i < pass.particle_count(); ++i) nu_max = std::max(nu_max, nu[i]);
  if (nu_max <= 0.0f) return 0.0;  // no bound
  const unsigned d = pass.dimension();
  const float t_max = d == 3 ? friction_for<3>(pass.kernel_type()).largest() : friction_for<2>(pass.kernel_type()).largest();
  const double h = pass.support_radius();
  return h * h / (2.0 * (d + 2.0) * nu_max * t_max);
}

void contact(const usph::Pass& pass) {
  if (pass.dimension() == 3) contact_pass<3>(pass);
  else contact_pass<2>(pass);
}

void volume(const usph::Pass& pass) {
  if (pass.dimension() == 3) volume_pass<3>(pass);
  else volume_pass<2>(pass);
}

usph::Behavior declare() {
  usph::Behavior b("box_walls", "1.0.0",
                   "The walls of an axis-aligned box as a volume map: exact kernel integrals over the solid, "
                   "no wall particles.");
  b.vec3("min", {0, 0, 0}).range(-1e6, 1e6).unit("m").blend(USPH_BLEND_DOMINANT)
      .doc("Lower corner of the box.");
  b.vec3("max", {1, 1, 1}).range(-1e6, 1e6).unit("m").blend(USPH_BLEND_DOMINANT)
      .doc("Upper corner of the box; at least twice the support radius from min on every axis.");
  b.scalar("wall_viscosity", 0).range(0, 1e3).unit("m^2/s")
      .doc("Kinematic viscosity of the fluid against the walls: no slip in proportion (as the fluid's own viscosity "
           "against Akinci wall particles); 0: frictionless walls.");
  b.enumeration("side", {"inside", "outside"}, kInside)
      .doc("inside: the particles are held in the box (a tank); outside: the box is a solid obstacle.");
  usph::declare_wall_fields(b);
  b.pass("volume", USPH_PASS_PARTICLE, USPH_STAGE_STATE)
      .reads(USPH_FIELD_POSITION)
      .writes(USPH_FIELD_WALL_VOLUME)
      .writes(USPH_FIELD_WALL_GRADIENT)
      .doc("wall_volume = integral of W over the solid, and its gradient, from the kernel's tabulated octant integrals.")
      .run<volume>();
  b.pass("friction", USPH_PASS_PARTICLE, USPH_STAGE_FORCE)
      .weight_linear()
      .reads(USPH_FIELD_POSITION)
      .reads(USPH_FIELD_VELOCITY)
      .accumulates(USPH_FIELD_ACCELERATION)
      .doc("Viscous wall friction 2 (d + 2) wall_viscosity T v, T the continuum Akinci tensor of each face in reach.")
      .run<friction>();
  b.time_step_bound<time_step>();
  b.pass("contact", USPH_PASS_PARTICLE, USPH_STAGE_UPDATE)
      .reads(USPH_FIELD_POSITION)
      .writes(USPH_FIELD_VELOCITY)
      .doc("Tank walls (side inside): the velocity into a face is cut so that no step ends closer to it than one particle radius.")
      .run<contact>();
  return b;
}

}  // namespace

USPH_PLUGIN("box_walls", "1.0.0", "Box walls as volume maps.", declare)
