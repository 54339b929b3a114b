// cloth: sheets (a line in 2D) that resist stretching, on a reference neighborhood without
// orientation — the paper's simplification of its elastic solid for cloth (Lenaerts & Dutré,
// "An Architecture for Unified SPH Simulations", "Elastic Simulation": "a simplification of this
// method, where the orientation of the reference neighbors is discarded, is used to simulate
// cloth" [its ref. 13]): what a particle keeps is
// the distances to the neighbors it had when the behavior took it on, not their directions, so
// the sheet bends and folds freely and only resists being stretched (or compressed in its plane).
//
// Bonds. On the step its weight on a particle rises (ON_WEIGHT_RISE), the particle stores its
// neighbors of the same set within the support radius h that are cloth too: their ids and rest
// distances L, in a LIST field (ids, since indices change at every re-sort: the bonds follow
// their particles). Each bond is a spring of stiffness
//   k(L) = 2 (d - 1) K s^(d-1) W(L) / S,   S = sum over the sheet's rest lattice of W(|p|) |p|^2
// (K the property `stretch_stiffness`, s the spacing, d the dimension, W the scene's kernel): the
// kernel weighs near bonds more, and S makes a sheet stretched uniformly by a strain e carry the
// membrane tension T = K e (N/m, per unit width; in 2D per unit depth, the line being a sheet
// seen edge-on) whatever the kernel and support — for the bulk lattice, exactly (virial
// T = (1 / (2 a)) sum_j k_j L_j^2 e with a = s^(d-1) the particle's share of the sheet).
// Under uniaxial stress such a central-force lattice has the membrane Young modulus (2/3) K (it
// is an isotropic Poisson 1/3 membrane).
//
// Bending (optional, `bending_stiffness` D > 0): the quadratic, dihedral-free bending energy of
// Bergou, Wardetzky, Harmon, Zorin & Grinspun, "A Quadratic Bending Model for Inextensible
// Surfaces" (SGP 2006), on the particles' own stencil: E = 1/2 kappa sum_i |c_i|^2 with
// c_i = sum_j w_ij (x_j - x_i), w_ij = W(L_ij) / sum_k W(L_ik) over i's bonds — the
// kernel-weighted mean offset of the neighbors, M times the Laplacian of the position on a flat
// sheet (M = sum W r^2 / (2 (d - 1) sum W) over the rest lattice) — and kappa = D s^(d-1) / M^2,
// so E is the plate energy 1/2 D (lap w)^2 per area (Euler-Bernoulli's 1/2 E I w''^2 for a 2D
// line). Why this term: it needs no orientation (no normals, no dihedral angles, which the
// paper's simplification keeps none of) and its force -kappa L^T L x is linear in the positions,
// exact for the nearly inextensible bending of cloth. It acts on interior particles (a full
// neighborhood, where c = 0 in any rigid pose: no ghost force when the sheet turns); the edges,
// whose one-sided mean offset is not zero at rest, carry none (their first ~h is limp).
//
// Damping along bonds: f = gamma (v_j - v_i).n n, gamma = 2 zeta sqrt(k mu) with mu the pair's
// reduced mass — `bond_damping` is the damping ratio zeta of each bond's own oscillation, so it
// means the same at any resolution and stiffness. It damps stretching, not swinging:
// `drag` (1/s) is a linear drag against still air, a -= drag v, which does.
//
// Fluid: the fluid (plugins/fluid) treats cloth particles as Akinci et al. 2012 boundary
// particles (rho0_f V_c in its density, its own pressure mirrored, its laminar friction). Cloth
// feels the reaction in the same pass: for each neighbor f that is not cloth, minus what the
// fluid's pair term adds to f (usph::fluid_boundary_reaction, which elastic and rigid use too),
// so momentum is conserved between the two: water pushes and drags a sheet, a sheet pushes and
// holds back water. (Taken at the fluid's full weight.)
//
// Sewn to a body (`attach_set`, the paper's dress on its dancer, Figure 8): when the cloth takes
// a particle on, it bonds also to the particles of that set within h (an animated body's
// kinematic samples), with the same spring law, its own stiffness and damping and its own mass
// as the pair's (the anchor is moved, not pushed): the garment hangs from the body where it was
// put on it, and follows it as it turns, while the rest of it swings free.
//
// Forces are weight-linear (a = w F / m). The time step is bounded by the stiffest bond
// oscillation: omega^2 <= (2 sum_j k_j + 6 kappa D) / m over the rest lattice (Gershgorin), and
// symplectic Euler with damping ratio zeta is stable for omega dt <= 2 (sqrt(1 + zeta^2) - zeta);
// half of that is allowed (and drag dt <= 1/2). Mass per particle is `areal_density` x s^(d-1).
//
// Not for periodic scenes: distances are taken between stored positions, not periodic images.
#include <usph/kernels.hpp>
#include <usph/sdk.hpp>

#include <algorithm>
#include <bit>
#include <cmath>

namespace {

constexpr const char* kBonds = "cloth_bonds";
constexpr const char* kStrain = "cloth_strain";
constexpr const char* kStiffness = "stretch_stiffness";
constexpr const char* kDamping = "bond_damping";
constexpr const char* kArealDensity = "areal_density";
constexpr const char* kDrag = "drag";
constexpr const char* kAttachSet = "attach_set";
constexpr const char* kBending = "bending_stiffness";
constexpr const char* kInterior = "cloth_interior";
constexpr const char* kCurvature = "cloth_curvature";
constexpr const char* kCurvatureOverSum = "cloth_curvature_over_sum";
constexpr const char* kDensity = "density";
constexpr const char* kPressure = "pressure";
constexpr const char* kViscosity = "kinematic_viscosity";
constexpr uint32_t kCapacity = 64;  // bonds within h on a sheet: 8 at h = 2 s, 48 at h = 4 s

// S = sum over the sheet's rest lattice (a line in 2D, a square lattice in 3D; the particle
// itself left out) of W(|p|) |p|^2.
template <class Kernel>
double lattice_moment(const Kernel& W, unsigned dimension, double s, double h) {
  const long reach = static_cast<long>(std::ceil(h / s));
  double sum = 0;
  for (long b = dimension == 3 ? -reach : 0; b <= (dimension == 3 ? reach : 0); ++b)
    for (long a = -reach; a <= reach; ++a) {
      const double r = s * std::sqrt(double(a * a + b * b));
      if (r > 0 && r < h) sum += W.value(static_cast<float>(r)) * r * r;
    }
  return sum;
}

// Sum over the sheet's rest lattice (the particle itself left out) of W(|p|).
template <class Kernel>
double lattice_sum(const Kernel& W, unsigned dimension, double s, double h) {
  const long reach = static_cast<long>(std::ceil(h / s));
  double sum = 0;
  for (long b = dimension == 3 ? -reach : 0; b <= (dimension == 3 ? reach : 0); ++b)
    for (long a = -reach; a <= reach; ++a) {
      const double r = s * std::sqrt(double(a * a + b * b));
      if (r > 0 && r < h) sum += W.value(static_cast<float>(r));
    }
  return sum;
}

// Bending: kappa = D s^(d-1) / M^2 per unit bending stiffness D, M = sum W r^2 / (2 (d-1) sum W)
// the factor that turns the weighted neighbor mean's offset into the Laplacian (c = M lap x).
template <class Kernel>
double bending_factor(const Kernel& W, unsigned dimension, double s, double h) {
  const double sum = lattice_sum(W, dimension, s, h);
  if (!(sum > 0)) return 0;
  const double m = lattice_moment(W, dimension, s, h) / (2.0 * (dimension - 1) * sum);
  return (dimension == 3 ? s * s : s) / (m * m);
}

// k(L) = scale W(L), and the sum of k over the rest lattice (for the time-step bound).
struct BondLaw {
  double scale = 0;        // 2 (d - 1) s^(d-1) / S, times the stiffness K
  double lattice_sum = 0;  // sum over the rest lattice of W, times scale
};

template <class Kernel>
BondLaw bond_law(const Kernel& W, unsigned dimension, double s, double h) {
  const double share = dimension == 3 ? s * s : s;
  const double moment = lattice_moment(W, dimension, s, h);
  BondLaw law;
  if (!(moment > 0)) return law;
  law.scale = 2.0 * (dimension - 1) * share / moment;
  const long reach = static_cast<long>(std::ceil(h / s));
  for (long b = dimension == 3 ? -reach : 0; b <= (dimension == 3 ? reach : 0); ++b)
    for (long a = -reach; a <= reach; ++a) {
      const double r = s * std::sqrt(double(a * a + b * b));
      if (r > 0 && r < h) law.lattice_sum += law.scale * W.value(static_cast<float>(r));
    }
  return law;
}

// ---- pass "bonds": the reference neighborhood, stored when the weight rises ------------------

// Entries of two words (id, rest distance) in id order: the list, and the order the forces are
// summed in, then depend on the particles only, not on how they are sorted at the rise.
void sort_by_id(uint32_t* entries, uint32_t count) {
  for (uint32_t a = 1; a < count; ++a)
    for (uint32_t b = a; b > 0 && entries[2 * b] < entries[2 * (b - 1)]; --b) {
      std::swap(entries[2 * b], entries[2 * (b - 1)]);
      std::swap(entries[2 * b + 1], entries[2 * (b - 1) + 1]);
    }
}

// A particle whose bonds' kernel-weighted mean offset vanishes at rest (a full, symmetric
// neighborhood, not an edge's one-sided one) carries the bending term: there the offset is
// zero in any rigid pose, so bending exerts no force on an undeformed sheet however it turned.
bool is_interior(const usph::Pass& pass, const usph::Vec3ReadView& x, const usph::ListWriteView& bonds, uint32_t i) {
  return usph::with_kernel(pass.kernel_type(), pass.support_radius(), pass.dimension(), [&](const auto& W) {
    usph::Vec3 c{};
    float sum = 0;
    for (uint32_t b = 0; b < bonds.count(i); ++b) {
      const uint32_t j = pass.index_of(bonds.entry(i, b)[0]);
      const float w = W.value(std::bit_cast<float>(bonds.entry(i, b)[1]));
      c += (x[j] - x[i]) * w;
      sum += w;
    }
    return sum > 0 && c.norm() < 1e-3f * pass.particle_spacing() * sum;
  });
}

// The set the cloth particle i is sewn to (attach_set), -1 for none.
int32_t attach_set_of(const usph::Pass& pass, uint32_t i) {
  const char* name = pass.string_property(kAttachSet)[i];
  if (name[0] == '\0') return -1;
  const int32_t set = pass.find_set(name);
  if (set < 0) {
    std::string sets;
    for (uint32_t k = 0; k < pass.set_count(); ++k) sets += (k ? ", " : "") + std::string(pass.set_name(k));
    throw usph::PassError("property 'attach_set' is '" + std::string(name) + "', which names no particle set of the scene (sets: " + sets + ")");
  }
  return set;
}

void store_bonds(const usph::Pass& pass) {
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const auto id = pass.read_int(USPH_FIELD_ID);
  const auto set = pass.read_int(USPH_FIELD_SET);
  const usph::ListWriteView bonds = pass.write_list(kBonds);
  const auto interior = pass.write_int(kInterior);
  const float h = pass.support_radius();
  for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
    if (pass.fell(i)) {
      bonds.clear(i);
      interior[i] = 0;
      continue;
    }
    if (!pass.rose(i)) continue;
    bonds.clear(i);
    const int32_t anchors = attach_set_of(pass, i);
    for (const uint32_t j : pass.neighbors(i)) {
      const float rest = (x[j] - x[i]).norm();
      if (rest >= h || !(rest > 0.0f)) continue;
      const bool cloth = pass.weight(j) != 0.0f && set[j] == set[i];
      if (!cloth && set[j] != anchors) continue;
      if (bonds.full(i)) throw usph::PassError("cloth: more neighbors within the support than the bond list holds (64); is the cloth on a sheet?");
      uint32_t* entry = bonds.append(i);
      entry[0] = static_cast<uint32_t>(id[j]);
      entry[1] = std::bit_cast<uint32_t>(rest);
    }
    sort_by_id(bonds.entry(i, 0), bonds.count(i));
    interior[i] = is_interior(pass, x, bonds, i) ? 1 : 0;
  }
}

// ---- pass "curvature": c_i = sum_j w_ij (x_j - x_i) / sum_j w_ij on interior particles ---------

void curvature(const usph::Pass& pass) {
  const auto x = pass.read_vec3(USPH_FIELD_POSITION);
  const usph::ListReadView bonds = pass.read_list(kBonds);
  const auto interior = pass.read_int(kInterior);
  const auto c = pass.write_vec3(kCurvature);
  const auto c_over_sum = pass.write_vec3(kCurvatureOverSum);
  usph::with_kernel(pass.kernel_type(), pass.support_radius(), pass.dimension(), [&](const auto& W) {
    for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
      if (pass.weight(i) == 0.0f || interior[i] == 0) {
        c.set(i, {});
        c_over_sum.set(i, {});
        continue;
      }
      usph::Vec3 offset{};
      float sum = 0;
      for (uint32_t b = 0; b < bonds.count(i); ++b) {
        const uint32_t j = pass.index_of(bonds.entry(i, b)[0]);
        if (j == USPH_NO_PARTICLE) continue;
        const float w = W.value(bonds.entry_float(i, b, 1));
        offset += (x[j] - x[i]) * w;
        sum += w;
      }
      const usph::Vec3 ci = sum > 0 ? offset * (1.0f / sum) : usph::Vec3{};
      c.set(i, ci);
      c_over_sum.set(i, sum > 0 ? ci * (1.0f / sum) : usph::Vec3{});
    }
  });
}

// ---- pass "mass" --------------------------------------------------------------------------

void mass(const usph::Pass& pass) {
  const auto m = pass.write(USPH_FIELD_MASS);
  const auto areal = pass.scalar_property(kArealDensity);
  const float s = pass.particle_spacing();
  const float share = pass.dimension() == 3 ? s * s : s;
  for (uint32_t i = pass.begin(); i < pass.end(); ++i)
    if (pass.weight(i) != 0.0f) m[i] = areal[i] * share;
}

// ---- pass "forces": bonds, bond damping, the fluid's pressure -------------------------------

struct ForceInput {
  usph::Vec3ReadView x, v;
  usph::ReadView<float> m, volume, rho, p, nu;
  usph::PropertyView<float> stiffness, damping, bending;
  usph::ListReadView bonds;
  usph::Vec3ReadView curvature, curvature_over_sum;
};

template <class Kernel>
usph::Vec3 bond_force(const usph::Pass& pass, const ForceInput& in, const Kernel& W, double scale, uint32_t i,
                      float& strain) {
  usph::Vec3 f{};
  strain = 0.0f;
  for (uint32_t b = 0; b < in.bonds.count(i); ++b) {
    const uint32_t j = pass.index_of(in.bonds.entry(i, b)[0]);
    if (j == USPH_NO_PARTICLE) continue;  // the neighbor was removed
    const float rest = in.bonds.entry_float(i, b, 1);
    const usph::Vec3 d = in.x[j] - in.x[i];
    const float r = d.norm();
    if (!(r > 0.0f)) continue;
    const usph::Vec3 n = d * (1.0f / r);
    // An anchor (no cloth there: a body it is sewn to) is moved, not pushed: i's own values.
    const bool anchor = pass.weight(j) == 0.0f;
    const float k = static_cast<float>(scale * W.value(rest)) * (anchor ? in.stiffness[i] : 0.5f * (in.stiffness[i] + in.stiffness[j]));
    const float mu = anchor ? in.m[i] : in.m[i] * in.m[j] / (in.m[i] + in.m[j]);
    const float gamma = anchor ? 2 * in.damping[i] : in.damping[i] + in.damping[j];  // 2 zeta, zeta the pair's mean
    const float c = gamma * std::sqrt(k * mu);
    f += n * (k * (r - rest) + c * (in.v[j] - in.v[i]).dot(n));
    strain = std::max(strain, (r - rest) / rest);
  }
  return f;
}

// -dE/dx_i of E = 1/2 kappa sum_m |c_m|^2 (Bergou et al. 2006): -kappa (sum_m w_mi c_m / S_m - c_i).
template <class Kernel>
usph::Vec3 bending_force(const usph::Pass& pass, const ForceInput& in, const Kernel& W, double factor, uint32_t i) {
  if (!(in.bending[i] > 0.0f)) return {};
  usph::Vec3 pull{};
  for (uint32_t b = 0; b < in.bonds.count(i); ++b) {
    const uint32_t m = pass.index_of(in.bonds.entry(i, b)[0]);
    if (m == USPH_NO_PARTICLE) continue;
    pull += in.curvature_over_sum[m] * W.value(in.bonds.entry_float(i, b, 1));
  }
  return (pull - in.curvature[i]) * static_cast<float>(-factor * in.bending[i]);
}

// The reaction to the fluid's Akinci boundary term on i (see the header).
template <class Kernel>
usph::Vec3 fluid_reaction(const usph::Pass& pass, const ForceInput& in, const Kernel& W,
                          const usph::FluidReactionConstants& constants, uint32_t i) {
  double f[3] = {0, 0, 0};  // in double: the sum's bits then hardly depend on the neighbors' order
  for (const uint32_t j : pass.neighbors(i)) {
    if (pass.weight(j) != 0.0f) continue;  // cloth
    const usph::FluidNeighbor fluid{in.x[j], in.v[j], in.m[j], in.volume[j], in.rho[j], in.p[j], in.nu[j]};
    const float grad = W.gradient_factor((in.x[j] - in.x[i]).norm());
    const usph::Vec3 r = usph::fluid_boundary_reaction(constants, in.x[i], in.v[i], in.volume[i], fluid, grad);
    f[0] += r.x, f[1] += r.y, f[2] += r.z;
  }
  return {float(f[0]), float(f[1]), float(f[2])};
}

void forces(const usph::Pass& pass) {
  const ForceInput in{pass.read_vec3(USPH_FIELD_POSITION), pass.read_vec3(USPH_FIELD_VELOCITY),
                      pass.read(USPH_FIELD_MASS),          pass.read(USPH_FIELD_VOLUME),
                      pass.read(kDensity),                 pass.read(kPressure),
                      pass.read(kViscosity),
                      pass.scalar_property(kStiffness),    pass.scalar_property(kDamping),
                      pass.scalar_property(kBending),
                      pass.read_list(kBonds),              pass.read_vec3(kCurvature),
                      pass.read_vec3(kCurvatureOverSum)};
  const auto acceleration = pass.write_vec3(USPH_FIELD_ACCELERATION);
  const auto strain = pass.write(kStrain);
  const float h = pass.support_radius();
  const usph::FluidReactionConstants constants = usph::fluid_reaction_constants(pass);
  usph::with_kernel(pass.kernel_type(), h, pass.dimension(), [&](const auto& W) {
    const double scale = bond_law(W, pass.dimension(), pass.particle_spacing(), h).scale;
    const double bending = bending_factor(W, pass.dimension(), pass.particle_spacing(), h);
    for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
      const float w = pass.weight(i);
      if (w == 0.0f) continue;
      float largest = 0.0f;
      const usph::Vec3 f = bond_force(pass, in, W, scale, i, largest) + bending_force(pass, in, W, bending, i) +
                           fluid_reaction(pass, in, W, constants, i);
      strain[i] = largest;
      if (in.m[i] > 0.0f) acceleration.add(i, f * (w / in.m[i]));
    }
  });
}

// ---- pass "drag": against still air, an external force (not in the antisymmetric pass) --------

void drag(const usph::Pass& pass) {
  const auto v = pass.read_vec3(USPH_FIELD_VELOCITY);
  const auto rate = pass.scalar_property(kDrag);
  const auto acceleration = pass.write_vec3(USPH_FIELD_ACCELERATION);
  for (uint32_t i = pass.begin(); i < pass.end(); ++i) {
    const float w = pass.weight(i);
    if (w != 0.0f && rate[i] > 0.0f) acceleration.add(i, v[i] * (-w * rate[i]));
  }
}

// ---- time step ------------------------------------------------------------------------------

// Largest (or smallest) value of a blended property over the particles cloth is on.
float extreme_over_cloth(const usph::Pass& pass, usph::PropertyView<float> prop, bool largest) {
  if (prop.uniform()) return prop[0];
  const usph_pass_context& ctx = pass.context();
  float best = largest ? 0.0f : 1e30f;
  for (uint32_t i = 0; i < ctx.particle_count; ++i)
    if (!ctx.weight || ctx.weight[i * ctx.weight_stride] > 0.0f) best = largest ? std::max(best, prop[i]) : std::min(best, prop[i]);
  return best;
}

double time_step(const usph::Pass& pass) {
  const double stiffness = extreme_over_cloth(pass, pass.scalar_property(kStiffness), true);
  const double zeta = extreme_over_cloth(pass, pass.scalar_property(kDamping), true);
  const double areal = extreme_over_cloth(pass, pass.scalar_property(kArealDensity), false);
  const double s = pass.particle_spacing(), h = pass.support_radius();
  const double m = areal * (pass.dimension() == 3 ? s * s : s);
  const double drag = extreme_over_cloth(pass, pass.scalar_property(kDrag), true);
  const double drag_bound = drag > 0 ? 0.5 / drag : 0.0;  // explicit drag is stable for drag dt < 2
  return usph::with_kernel(pass.kernel_type(), pass.support_radius(), pass.dimension(), [&](const auto& W) {
    const double bending = extreme_over_cloth(pass, pass.scalar_property(kBending), true);
    // Bending's force is -kappa L^T L x with the rows of L summing to 2 in absolute value:
    // |L^T L| <= 4, and 6 for the edges' heavier columns.
    const double omega2 = (2.0 * stiffness * bond_law(W, pass.dimension(), s, h).lattice_sum +
                           6.0 * bending * bending_factor(W, pass.dimension(), s, h)) / m;
    if (!(omega2 > 0)) return drag_bound;  // no stiffness: the drag's bound or none
    const double bond_bound = 0.5 * 2.0 * (std::sqrt(1.0 + zeta * zeta) - zeta) / std::sqrt(omega2);
    return drag_bound > 0 ? std::min(bond_bound, drag_bound) : bond_bound;
  });
}

// ---- declaration ----------------------------------------------------------------------------

usph::Behavior declare() {
  usph::Behavior b("cloth", "1.2.0",
                   "Sheets (lines in 2D) that resist stretching: springs to the reference neighbors, bond damping, the fluid's pressure.");
  b.scalar(kStiffness, 1000).range(0, 1e9).unit("N/m")
      .doc("Membrane tension per unit strain of a uniformly stretched sheet (in 2D: of the line, per unit depth).");
  b.scalar(kDamping, 0.1).range(0, 1).unit("1")
      .doc("Damping ratio of each bond's stretching oscillation.");
  b.scalar(kArealDensity, 0.2).range(1e-6, 1e6).unit("kg/m^2")
      .doc("Mass per area of the sheet: a particle's mass is areal_density * spacing^(d-1).");
  b.scalar(kBending, 0).range(0, 1e6).unit("N*m")
      .doc("Bending stiffness D of the plate energy 1/2 D (lap w)^2 per area (in 2D: of the line, E I per unit depth); 0: none.");
  b.scalar(kDrag, 0).range(0, 1e4).unit("1/s")
      .doc("Linear drag against still air: a -= drag * v, the damping that brings a swinging sheet to rest.");
  b.string(kAttachSet, "")
      .doc("A set the cloth is sewn to (an animated body): it bonds also to that set's particles within the support when it takes a particle on; empty: none.");
  b.list_field(kBonds, 2, kCapacity, "1", "Reference neighbors: per bond the neighbor's id and the rest distance (m, as float bits).");
  b.field(kStrain, USPH_FIELD_FLOAT, 0.0, "1", "Largest strain (r - L) / L of the particle's bonds.");
  b.field(kInterior, USPH_FIELD_INT, 0.0, "1", "1 where the particle's rest neighborhood is full (bending acts), 0 at edges.");
  b.field(kCurvature, USPH_FIELD_VEC3, 0.0, "m", "Interior particles: the kernel-weighted mean offset of the bond neighbors, M times the Laplacian of the position.");
  b.field(kCurvatureOverSum, USPH_FIELD_VEC3, 0.0, "m", "cloth_curvature divided by the particle's kernel sum over its bonds.");
  usph::declare_fluid_fields(b);  // density, pressure, kinematic_viscosity: read at fluid neighbors
  b.pass("bonds", USPH_PASS_NEIGHBOR, USPH_STAGE_STATE)
      .on_weight_rise()
      .on_weight_fall()
      .reads_neighbors(USPH_FIELD_POSITION)
      .reads_neighbors(USPH_FIELD_ID)
      .reads_neighbors(USPH_FIELD_SET)
      .writes(kBonds)
      .writes(kInterior)
      .doc("On a rise: stores the cloth neighbors of the same set (and of attach_set) within the support (ids, rest distances); on a fall: drops them.")
      .run<store_bonds>();
  b.pass("mass", USPH_PASS_PARTICLE, USPH_STAGE_STATE)
      .writes(USPH_FIELD_MASS)
      .doc("mass = areal_density * spacing^(d-1).")
      .run<mass>();
  b.pass("curvature", USPH_PASS_PARTICLE, USPH_STAGE_FORCE)
      .reads_neighbors(USPH_FIELD_POSITION)
      .reads(kBonds)
      .reads(kInterior)
      .writes(kCurvature)
      .writes(kCurvatureOverSum)
      .doc("Interior particles: the kernel-weighted mean offset of the bond neighbors (bending's discrete Laplacian).")
      .run<curvature>();
  b.pass("forces", USPH_PASS_NEIGHBOR, USPH_STAGE_FORCE)
      .antisymmetric()
      .weight_linear()
      .reads_neighbors(USPH_FIELD_POSITION)
      .reads_neighbors(USPH_FIELD_VELOCITY)
      .reads_neighbors(USPH_FIELD_MASS)
      .reads_neighbors(USPH_FIELD_VOLUME)
      .reads_neighbors(kDensity)
      .reads_neighbors(kPressure)
      .reads_neighbors(kViscosity)
      .reads(kBonds)
      .reads(kCurvature)
      .reads_neighbors(kCurvatureOverSum)
      .accumulates(USPH_FIELD_ACCELERATION)
      .writes(kStrain)
      .doc("Bond springs and damping to the reference neighbors (by id), and the reaction to the fluid's pressure and friction.")
      .run<forces>();
  b.pass("drag", USPH_PASS_PARTICLE, USPH_STAGE_FORCE)
      .weight_linear()
      .reads(USPH_FIELD_VELOCITY)
      .accumulates(USPH_FIELD_ACCELERATION)
      .doc("a -= weight * drag * v.")
      .run<drag>();
  b.time_step_bound<time_step>();
  b.min_set_particles(2);  // a sheet of one particle has no bond to stretch (ABI 1.2)
  return b;
}

}  // namespace

USPH_PLUGIN("cloth", "1.2.0", "Cloth: sheets resisting stretch, pinned by the pin behavior.", declare)
