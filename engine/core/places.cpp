#include "places.hpp"

#include "instance_properties.hpp"
#include "registry.hpp"

#include <usph/standard_names.h>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

namespace usph::engine {
namespace {

struct Box {
  Vec3d lo, hi;
  std::string what;  // "box_walls 'tank'", "fixed set 'tank'"
};

// Calls a place function of instance b; false when it has no place. A non-finite place is an
// error naming the instance and its plugin: a broken place would leave the check undone.
bool place_of(usph_place_fn fn, const SceneDesc& scene, const BehaviorInstanceDesc& b, usph_pass_context ctx,
              const char* name, Vec3d& first, Vec3d& second) {
  const InstanceProperties properties(b);
  const float one = 1.0f;
  ctx.behavior_id = b.type->id.c_str();
  ctx.pass_name = name;
  ctx.properties = properties.views();
  ctx.property_count = properties.count();
  ctx.weight = &one;
  ctx.weight_stride = 0;
  float a[3] = {0, 0, 0}, c[3] = {0, 0, 0};
  if (fn(&ctx, a, c) == 0) return false;
  for (int k = 0; k < 3; ++k) {
    if (!std::isfinite(a[k]) || !std::isfinite(c[k]))
      throw std::invalid_argument(fmt::format(
          "{}:{}: behavior '{}' ({}, plugin '{}' {}, {}) gave a non-finite {}: ({}, {}, {}), ({}, {}, {}) (an SDK plugin's "
          "place is NaN when it throws)",
          scene.file.string(), b.pointer, b.name, b.type_id, b.type->plugin->name, b.type->plugin->version,
          b.type->plugin->file.string(), name, a[0], a[1], a[2], c[0], c[1], c[2]));
    first[k] = a[k], second[k] = c[k];
  }
  return true;
}

// The walls: boxes of the behaviors that confine, bounding boxes of the fixed sets taking up volume.
std::vector<Box> walls_of(const SceneDesc& scene, const ParticleStore& particles, const usph_pass_context& base) {
  std::vector<Box> walls;
  for (const BehaviorInstanceDesc& b : scene.behaviors) {
    Vec3d lo{}, hi{};
    if (b.type->confines && place_of(b.type->confines, scene, b, base, "confines", lo, hi))
      walls.push_back({lo, hi, fmt::format("{} '{}'", b.type_id, b.name)});
  }
  const int x = particles.find(USPH_FIELD_POSITION), set = particles.find(USPH_FIELD_SET);
  const int32_t* set_of = particles.ints(set);
  for (std::size_t k = 0; k < scene.sets.size(); ++k) {
    if (!scene.sets[k].fixed || scene.sets[k].volume == 0) continue;
    constexpr double kInf = std::numeric_limits<double>::infinity();
    Box box{{kInf, kInf, kInf}, {-kInf, -kInf, -kInf}, fmt::format("fixed set '{}'", scene.sets[k].name)};
    bool any = false;
    for (uint32_t i = 0; i < particles.size(); ++i) {
      if (set_of[i] != static_cast<int32_t>(k)) continue;
      any = true;
      for (int c = 0; c < 3; ++c) {
        box.lo[c] = std::min(box.lo[c], double(particles.floats(x, c)[i]));
        box.hi[c] = std::max(box.hi[c], double(particles.floats(x, c)[i]));
      }
    }
    if (any) walls.push_back(box);
  }
  return walls;
}

// Whether p + s d (s >= 0) meets the box [lo, hi] on the first `dimension` axes (slabs).
bool ray_meets(const Vec3d& lo, const Vec3d& hi, const Vec3d& p, const Vec3d& d, int dimension) {
  double enter = 0, leave = std::numeric_limits<double>::infinity();
  for (int c = 0; c < dimension; ++c) {
    if (d[c] == 0) {
      if (p[c] < lo[c] || p[c] > hi[c]) return false;
      continue;
    }
    double a = (lo[c] - p[c]) / d[c], b = (hi[c] - p[c]) / d[c];
    if (a > b) std::swap(a, b);
    enter = std::max(enter, a);
    leave = std::min(leave, b);
    if (enter > leave) return false;
  }
  return true;
}

std::string point_text(const Vec3d& v, int dimension) {
  std::vector<std::string> parts;
  for (int c = 0; c < dimension; ++c) parts.push_back(fmt::format("{:.4g}", v[c]));
  return fmt::format("({})", fmt::join(parts, ", "));
}

}  // namespace

void check_emitters_within_walls(const SceneDesc& scene, const ParticleStore& particles, const usph_pass_context& base) {
  const bool any_source = std::any_of(scene.behaviors.begin(), scene.behaviors.end(),
                                      [](const BehaviorInstanceDesc& b) { return b.type->source != nullptr; });
  if (!any_source) return;
  const std::vector<Box> walls = walls_of(scene, particles, base);
  if (walls.empty()) return;  // an open scene: nothing to emit into or miss
  const int dimension = scene.dimension;
  const double grow = scene.support_radius();
  for (const BehaviorInstanceDesc& b : scene.behaviors) {
    Vec3d point{}, direction{};
    if (!b.type->source || !place_of(b.type->source, scene, b, base, "source", point, direction)) continue;
    const bool within = std::any_of(walls.begin(), walls.end(), [&](const Box& w) {
      Vec3d lo = w.lo, hi = w.hi;
      for (int c = 0; c < 3; ++c) lo[c] -= grow, hi[c] += grow;
      return ray_meets(lo, hi, point, direction, dimension);  // inside: the ray starts in the box
    });
    if (within) continue;
    std::vector<std::string> listed;
    for (const Box& w : walls)
      listed.push_back(fmt::format("{} from {} to {}", w.what, point_text(w.lo, dimension), point_text(w.hi, dimension)));
    throw std::invalid_argument(fmt::format(
        "{}:{}: behavior '{}' ({}) creates particles at {} moving along {}, outside every wall and aimed at none "
        "(walls, grown by one support radius, {:.4g} m: {}); move it inside a wall or aim it at one",
        scene.file.string(), b.pointer, b.name, b.type_id, point_text(point, dimension), point_text(direction, dimension),
        grow, fmt::join(listed, "; ")));
  }
}

}  // namespace usph::engine
