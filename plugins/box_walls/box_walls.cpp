// box_walls: the walls of an axis-aligned box as a volume map — no wall particles.
//
// For every particle the behavior is on, the fraction of its kernel support that lies inside
// the solid, V = integral over the solid of W(x - y) dy, and its gradient: the continuum form
// of Akinci's sum over wall particles (Bender et al. 2019, "Volume maps"), here exact for a
// box, faces, edges and corners alike. Near a corner the solid within the support is bounded
// by one face per axis (the box is at least 2h wide), so V is a kernel integral over an octant
// (octant_table.hpp). Fluids read the two fields: rho += rho0 V, a -= rho0 (p / rho^2) grad V.
// The weight scales the wall, so a keyed weight lets walls appear or dissolve.
#include "octant_table.hpp"

#include <usph/kernels.hpp>
#include <usph/sdk.hpp>
#include <usph/standard_names.h>

#include <cmath>
#include <string>

namespace {
using usph_walls::OctantTable;
using usph_walls::Side;
using usph_walls::kInside;

// Tables in units of the support radius, one per kernel and dimension, built at first use.
template <std::size_t D>
const OctantTable<D>& table_for(usph_kernel_type kernel) {
  static const OctantTable<D> cubic(usph::CubicSplineKernel(1.0f, D));
  static const OctantTable<D> wendland(usph::WendlandC2Kernel(1.0f, D));
  return kernel == USPH_KERNEL_WENDLAND_C2 ? wendland : cubic;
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
  const auto& table = table_for<D>(pass.kernel_type());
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
    const float v = w == 0.0f ? 0.0f : usph_walls::box_wall_volume(table, at, low, high, static_cast<Side>(side[i]), inv_h, g);
    volume[i] = w * v;
    gradient.set(i, usph::Vec3(w * g[0], w * g[1], w * g[2]));
  }
}

// No step ends beyond a face: the velocity into the wall is cut to what reaches the face. The
// volume terms push back only through pressure, which a splash or a lone droplet does not
// have (its density stays below rest however deep it sinks: fluid and wall fractions still add
// up to at most one), so without this contact a droplet would fall through the floor.
// Runs after the engine has integrated velocities and before it moves the particles.
template <std::size_t D>
void contact_pass(const usph::Pass& pass) {
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto v = pass.write_vec3(USPH_FIELD_VELOCITY);
  const auto lo = pass.vec3_property("min"), hi = pass.vec3_property("max");
  const auto side = pass.int_property("side");
  const auto weight = pass.weights();
  const float dt = pass.dt();
  const float radius = 0.5f * pass.particle_spacing();
  for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
    if (weight[i] == 0.0f || side[i] != kInside) continue;
    const usph::Vec3 l = lo[i], u = hi[i], p = x[i];
    const float low[3] = {l.x, l.y, l.z}, high[3] = {u.x, u.y, u.z}, at[3] = {p.x, p.y, p.z};
    const usph::Vec3 old = v[i];
    float vel[3] = {old.x, old.y, old.z};
    for (unsigned k = 0; k < D; ++k) {
      // Gap to each face (0 once on or past it), and the speed that closes it in one step.
      const float below = std::fmax(at[k] - low[k] - radius, 0.0f), above = std::fmax(high[k] - at[k] - radius, 0.0f);
      vel[k] = std::fmin(std::fmax(vel[k], -below / dt), above / dt);
    }
    v.set(i, usph::Vec3(vel[0], vel[1], vel[2]));
  }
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
  b.enumeration("side", {"inside", "outside"}, kInside)
      .doc("inside: the particles are held in the box (a tank); outside: the box is a solid obstacle.");
  b.field(USPH_FIELD_WALL_VOLUME, USPH_FIELD_FLOAT, 0.0, "1",
          "Fraction of the kernel support inside solid walls, times the walls' weight.");
  b.field(USPH_FIELD_WALL_GRADIENT, USPH_FIELD_VEC3, 0.0, "1/m", "Gradient of wall_volume.");
  b.pass("volume", USPH_PASS_PARTICLE, USPH_STAGE_STATE)
      .reads(USPH_FIELD_POSITION)
      .writes(USPH_FIELD_WALL_VOLUME)
      .writes(USPH_FIELD_WALL_GRADIENT)
      .doc("wall_volume = integral of W over the solid, and its gradient, from the kernel's octant table.")
      .run<volume>();
  b.pass("contact", USPH_PASS_PARTICLE, USPH_STAGE_UPDATE)
      .reads(USPH_FIELD_POSITION)
      .writes(USPH_FIELD_VELOCITY)
      .doc("Tank walls (side inside): the velocity into a face is cut so that no step ends beyond it.")
      .run<contact>();
  return b;
}

}  // namespace

USPH_PLUGIN("box_walls", "1.0.0", "Box walls as volume maps.", declare)
