#include "spawn.hpp"

#include "registry.hpp"

#include <usph/standard_names.h>

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <functional>
#include <stdexcept>

namespace usph::engine {
namespace {

using Visit = std::function<void(const Vec3d&)>;

bool inside_box(const Vec3d& p, const Vec3d& lo, const Vec3d& hi, int dim) {
  for (int c = 0; c < dim; ++c)
    if (p[c] < lo[c] || p[c] > hi[c]) return false;
  return true;
}

// Lattice points anchor + (k + 1/2) s inside [lo, hi] per axis, the lattice anchored at `anchor`
// so that walls and fluid of the same scene line up.
void lattice(const Vec3d& lo, const Vec3d& hi, const Vec3d& anchor, double s, int dim, const Visit& visit) {
  long first[3] = {0, 0, 0}, last[3] = {0, 0, 0};
  for (int c = 0; c < dim; ++c) {
    first[c] = static_cast<long>(std::ceil((lo[c] - anchor[c]) / s - 0.5 - 1e-9));
    last[c] = static_cast<long>(std::floor((hi[c] - anchor[c]) / s - 0.5 + 1e-9));
  }
  for (long k2 = first[2]; k2 <= last[2]; ++k2)
    for (long k1 = first[1]; k1 <= last[1]; ++k1)
      for (long k0 = first[0]; k0 <= last[0]; ++k0) {
        Vec3d p{anchor[0] + (k0 + 0.5) * s, anchor[1] + (k1 + 0.5) * s, dim == 3 ? anchor[2] + (k2 + 0.5) * s : 0.0};
        visit(p);
      }
}

double length(const Vec3d& a) { return std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]); }

// Points along each edge every spacing, half a spacing in from the ends as the lattice's are
// from a box's faces: origin + (a + 1/2) s u/|u| + (b + 1/2) s v/|v|. A 2D sheet is a segment.
void sheet(const ParticleSetDesc& set, double s, int dim, const Visit& visit) {
  const double length_u = length(set.edge_u), length_v = dim == 3 ? length(set.edge_v) : 0.0;
  const long count_u = static_cast<long>(std::floor(length_u / s + 1e-9));
  const long count_v = dim == 3 ? static_cast<long>(std::floor(length_v / s + 1e-9)) : 1;
  for (long b = 0; b < count_v; ++b)
    for (long a = 0; a < count_u; ++a) {
      const double fu = (a + 0.5) * s / length_u, fv = dim == 3 ? (b + 0.5) * s / length_v : 0.0;
      Vec3d p{};
      for (int c = 0; c < dim; ++c) p[c] = set.origin[c] + fu * set.edge_u[c] + fv * set.edge_v[c];
      visit(p);
    }
}

// Distance from p to a region (0 inside it).
double distance_to(const Region& region, const Vec3d& p, int dim) {
  double d2 = 0;
  for (int c = 0; c < dim; ++c) {
    const double outside = region.shape == RegionShape::box ? std::max({region.min[c] - p[c], 0.0, p[c] - region.max[c]})
                                                            : p[c] - region.center[c];
    d2 += outside * outside;
  }
  return region.shape == RegionShape::box ? std::sqrt(d2) : std::max(0.0, std::sqrt(d2) - region.radius);
}

// A shell's lattice points (anchored `layers` spacings below its parts' bounding box) outside
// every part but within `layers` spacings of one, and in no opening.
void shell(const ParticleSetDesc& set, double s, int dim, const Visit& visit) {
  const double t = set.layers * s;
  Vec3d lo = set.min, hi = set.max;
  for (int c = 0; c < dim; ++c) lo[c] -= t, hi[c] += t;
  lattice(lo, hi, lo, s, dim, [&](const Vec3d& p) {
    double nearest = 1e300;
    for (const Region& part : set.parts) nearest = std::min(nearest, distance_to(part, p, dim));
    if (nearest > 0 && nearest <= t * (1 + 1e-9) && !inside_any(set.openings, p, dim)) visit(p);
  });
}

void visit_set(const ParticleSetDesc& set, double s, int dim, const Visit& visit) {
  switch (set.shape) {
    case ShapeKind::box:
      lattice(set.min, set.max, set.min, s, dim, visit);
      return;
    case ShapeKind::sphere: {
      const Vec3d lo{set.center[0] - set.radius, set.center[1] - set.radius, set.center[2] - set.radius};
      const Vec3d hi{set.center[0] + set.radius, set.center[1] + set.radius, set.center[2] + set.radius};
      lattice(lo, hi, lo, s, dim, [&](const Vec3d& p) {
        double d2 = 0;
        for (int c = 0; c < dim; ++c) d2 += (p[c] - set.center[c]) * (p[c] - set.center[c]);
        if (d2 <= set.radius * set.radius) visit(p);
      });
      return;
    }
    case ShapeKind::cylinder:  // the lattice of its bounding box, within the radius of the y axis through `center`
      lattice(set.min, set.max, set.min, s, dim, [&](const Vec3d& p) {
        const double dx = p[0] - set.center[0], dz = dim == 3 ? p[2] - set.center[2] : 0.0;
        if (dx * dx + dz * dz <= set.radius * set.radius) visit(p);
      });
      return;
    case ShapeKind::animation:
      for (const auto& p : set.animation->rest_positions()) visit(p);
      return;
    case ShapeKind::none:
      return;
    case ShapeKind::sheet:
      sheet(set, s, dim, visit);
      return;
    case ShapeKind::shell:
      shell(set, s, dim, visit);
      return;
    case ShapeKind::container: {
      // `layers` of particles outside the inner extent; y is up and an open top has no lid.
      const double t = set.layers * s;
      Vec3d lo = set.min, hi = set.max;
      for (int c = 0; c < dim; ++c) {
        lo[c] -= t;
        hi[c] += (c == 1 && set.open_top) ? 0.0 : t;
      }
      lattice(lo, hi, lo, s, dim, [&](const Vec3d& p) {
        if (!inside_box(p, set.min, set.max, dim)) visit(p);
      });
      return;
    }
  }
}

}  // namespace

bool inside_any(const std::vector<Region>& regions, const Vec3d& p, int dimension) {
  for (const Region& region : regions)
    if (distance_to(region, p, dimension) == 0) return true;
  return false;
}

double approximate_particle_count(const SceneDesc& scene) {
  const double s = scene.spacing;
  const int d = scene.dimension;
  double count = 0;
  for (const auto& set : scene.sets) {
    double inner = 1, outer = 1;
    for (int c = 0; c < d; ++c) {
      const double extent = (set.max[c] - set.min[c]) / s;
      inner *= std::max(0.0, extent);
      const bool open = c == 1 && set.open_top && set.shape == ShapeKind::container;
      outer *= std::max(0.0, extent) + (open ? 1.0 : 2.0) * set.layers;
    }
    switch (set.shape) {
      case ShapeKind::box: count += inner; break;
      case ShapeKind::container: count += outer - inner; break;
      case ShapeKind::sphere: count += (d == 3 ? 4.18879 : 3.14159) * std::pow(set.radius / s, d); break;
      case ShapeKind::cylinder: count += inner * (d == 3 ? 0.785398 : 1.0); break;  // pi r^2 h over its box's 4 r^2 h
      case ShapeKind::sheet: count += length(set.edge_u) / s * (d == 3 ? length(set.edge_v) / s : 1.0); break;
      case ShapeKind::shell: count += outer - inner; break;  // walls about as many as a container's of its bounds
      case ShapeKind::animation: count += set.animation ? double(set.animation->size()) : 0.0; break;
      case ShapeKind::none: break;
    }
  }
  return count;
}

double estimated_bytes_per_particle(const SceneDesc& scene) {
  double components = 0;
  auto count = [&](const FieldInfo& f) {
    components += f.type == USPH_FIELD_VEC3 ? 3 : ParticleStore::words_per_particle(f) + (f.type == USPH_FIELD_LIST ? 1 : 0);
  };
  for (const FieldInfo& f : standard_fields()) count(f);
  for (const auto& b : scene.behaviors) {
    components += 1;  // its weight field
    if (b.type)
      for (const FieldInfo& f : b.type->fields) count(f);
  }
  const double r = scene.support_factor;  // neighbors within r spacings
  const double neighbors = scene.dimension == 3 ? 4.18879 * r * r * r : 3.14159 * r * r;
  return 4.0 * components * 1.25 + 4.0 * neighbors * 1.2 + 48.0;  // fields, lists, sort and blend buffers
}

double available_memory_bytes() {
  std::ifstream meminfo("/proc/meminfo");
  std::string key;
  double kib = 0;
  std::string unit;
  while (meminfo >> key >> kib >> unit)
    if (key == "MemAvailable:") return kib * 1024.0;
  return 0;
}

void initialize_set_particles(const SceneDesc& scene, std::size_t k, ParticleStore& particles, uint32_t first,
                              uint64_t first_id) {
  const ParticleSetDesc& set = scene.sets[k];
  const int velocity = particles.find(USPH_FIELD_VELOCITY), mass = particles.find(USPH_FIELD_MASS);
  const int id = particles.find(USPH_FIELD_ID), volume_field = particles.find(USPH_FIELD_VOLUME);
  const int set_field = particles.find(USPH_FIELD_SET), fixed = particles.find(USPH_FIELD_FIXED);
  const double lattice_volume = std::pow(scene.spacing, scene.dimension);
  const double volume = set.volume >= 0 ? set.volume : lattice_volume;
  for (uint32_t i = first; i < particles.size(); ++i) {
    for (int c = 0; c < 3; ++c) particles.floats(velocity, c)[i] = static_cast<float>(set.velocity[c]);
    particles.floats(mass)[i] = static_cast<float>(set.density * lattice_volume);
    particles.floats(volume_field)[i] = static_cast<float>(volume);
    particles.ints(id)[i] = static_cast<int32_t>(first_id + (i - first));
    particles.ints(set_field)[i] = static_cast<int32_t>(k);
    particles.ints(fixed)[i] = set.fixed ? 1 : 0;
  }
  for (const auto& [name, value] : set.field_values) {
    const int field = particles.find(name);
    if (field < 0 || name == USPH_FIELD_ID || name == USPH_FIELD_SET)
      throw std::invalid_argument(fmt::format("{}:{}/fields/{}: no field '{}' on these particles (fields come from the engine and the scene's behaviors)",
                                              scene.file.string(), set.pointer, name, name));
    if (particles.info(field).transient)
      throw std::invalid_argument(fmt::format("{}:{}/fields/{}: field '{}' is transient (scratch its behavior writes and "
                                              "reads within each step); a set cannot give it values",
                                              scene.file.string(), set.pointer, name, name));
    const usph_field_type type = particles.info(field).type;
    if (type == USPH_FIELD_FLOATS || type == USPH_FIELD_INTS || type == USPH_FIELD_LIST)
      throw std::invalid_argument(fmt::format("{}:{}/fields/{}: field '{}' is per-particle state of type {}, which its behavior "
                                              "sets; a set's fields give float, vec3 and int fields",
                                              scene.file.string(), set.pointer, name, name, to_string(type)));
    if (type == USPH_FIELD_INT && !(value == std::floor(value) && std::abs(value) <= 2147483647.0))
      throw std::invalid_argument(fmt::format("{}:{}/fields/{}: field '{}' is an int field (a cluster id, a count); {} is "
                                              "not a whole number",
                                              scene.file.string(), set.pointer, name, name, value));
    const int components = type == USPH_FIELD_VEC3 ? 3 : 1;
    for (uint32_t i = first; i < particles.size(); ++i)
      for (int c = 0; c < components; ++c) {
        if (particles.info(field).type == USPH_FIELD_INT) particles.ints(field)[i] = static_cast<int32_t>(value);
        else particles.floats(field, c)[i] = static_cast<float>(value);
      }
  }
}

void spawn_particles(const SceneDesc& scene, ParticleStore& particles) {
  const int position = particles.find(USPH_FIELD_POSITION);
  for (std::size_t k = 0; k < scene.sets.size(); ++k) {
    const ParticleSetDesc& set = scene.sets[k];
    if (set.shape == ShapeKind::none) {  // filled by emit passes; its field values are checked now
      initialize_set_particles(scene, k, particles, particles.size(), 0);
      continue;
    }
    const uint32_t first = particles.size();
    std::vector<Vec3d> points;
    visit_set(set, scene.spacing, scene.dimension, [&](const Vec3d& p) { points.push_back(p); });
    if (points.empty())
      throw std::invalid_argument(fmt::format("{}:{}: the shape holds no particle at spacing {}", scene.file.string(),
                                              set.pointer, scene.spacing));
    particles.resize(first + static_cast<uint32_t>(points.size()));
    for (std::size_t p = 0; p < points.size(); ++p)
      for (int c = 0; c < 3; ++c) particles.floats(position, c)[first + p] = static_cast<float>(points[p][c]);
    initialize_set_particles(scene, k, particles, first, first);
  }
}

}  // namespace usph::engine
