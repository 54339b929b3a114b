// Scene files: JSON read into a checked description. Every error names the file and the place
// in it (a JSON pointer, or line and column for syntax errors), and all errors are collected
// in one pass rather than stopping at the first.
#pragma once

#include "animation.hpp"
#include "registry.hpp"
#include "timeline.hpp"

#include <nlohmann/json.hpp>

#include <array>
#include <filesystem>
#include <map>
#include <memory>
#include <set>
#include <optional>
#include <string>
#include <vector>

namespace usph::engine {

using Vec3d = std::array<double, 3>;

class SceneErrors {
 public:
  explicit SceneErrors(std::filesystem::path file) : file_(std::move(file)) {}
  // `where` is a JSON pointer ("/behaviors/0/type") or "line L, column C".
  void add(const std::string& where, const std::string& message);
  bool empty() const { return lines_.empty(); }
  std::size_t size() const { return lines_.size(); }
  const std::vector<std::string>& lines() const { return lines_; }
  std::string joined() const;  // one error per line
  const std::filesystem::path& file() const { return file_; }

  // Every key the reader knows in each object it read, given there or not, by the object's JSON
  // pointer with array indices as '*' ("/particle_sets/*/box"): what docs/scene-format.md must
  // document (tests/unit/test_scene_format.cpp).
  void note_known_keys(const std::string& object, const std::set<std::string>& keys);
  const std::map<std::string, std::set<std::string>>& known_keys() const { return known_keys_; }

 private:
  std::filesystem::path file_;
  std::vector<std::string> lines_;
  std::map<std::string, std::set<std::string>> known_keys_;
};

enum class ShapeKind { box, sphere, container, cylinder, sheet, shell, none, animation };  // none: `empty`, filled by emit passes

// A box or a sphere of space: a track's region's form, also a `shell`'s parts and openings.
struct Region {
  RegionShape shape = RegionShape::none;
  Vec3d min{0, 0, 0}, max{0, 0, 0};  // box
  Vec3d center{0, 0, 0};             // sphere
  double radius = 0;
};

struct ParticleSetDesc {
  std::string name;
  std::string pointer;  // JSON pointer of the set, for later messages
  ShapeKind shape = ShapeKind::box;
  Vec3d min{0, 0, 0}, max{0, 0, 0};  // box, container (inner extent), cylinder (its bounding box)
  Vec3d center{0, 0, 0};             // sphere; cylinder: centre of its base
  double radius = 0;                 // sphere, cylinder
  int layers = 1;                    // container, shell: wall thickness, in particles
  Vec3d origin{0, 0, 0}, edge_u{0, 0, 0}, edge_v{0, 0, 0};  // sheet (min, max: its bounding box)
  bool open_top = true;              // container
  double density = 1000;             // sets particle mass = density * spacing^dimension
  Vec3d velocity{0, 0, 0};
  bool fixed = false;                // not integrated
  std::vector<std::pair<std::string, double>> field_values;  // initial values of named fields
  std::vector<Region> parts, openings;  // shell: walls `layers` deep around the union of parts, none in openings
  // `animation`: the sampled sequence that moves the set's particles (kinematic: fixed, their
  // position and velocity set by the engine every step); loaded by read_scene.
  std::shared_ptr<const Animation> animation;
  double volume = -1;  // m^3 per particle; < 0: spacing^dimension. 0: takes up no volume (control particles)
};

// One property value of an instance: numbers (scalar, int, bool, enum index, vec3) or a string;
// scalar and vec3 values may be keyed over time (`curve`; constant when not keyed).
struct PropertyValue {
  double number[3] = {0, 0, 0};
  std::string text;
  Curve curve;
  bool keyed = false;
};

struct BehaviorInstanceDesc {
  std::string name;
  std::string type_id;
  std::string pointer;
  const BehaviorType* type = nullptr;  // resolved against the registry
  std::vector<Track> tracks;           // where and how strongly it acts
  std::vector<PropertyValue> values;   // one per property of the type, defaults filled in
  nlohmann::json properties;           // as written, checked by resolve_behaviors()
  std::vector<std::pair<std::string, std::string>> fields_named;  // (field, JSON pointer) tracks use
};

// time.settle: damped relaxation before the clock starts (README, "Settling").
struct SettleDesc {
  double duration = 0;      // s of relaxation; 0: none
  double damping_rate = 0;  // 1/s: viscous damping v *= exp(-rate dt); 0: kinetic damping
  double tolerance = 0;     // m/s; > 0: stop once the speed stays below it for a tenth of `duration`
  std::vector<bool> sets;   // per scene set: settled; integrated sets not listed are held
  bool enabled() const { return duration > 0; }
};

// `camera`: how preview images see the scene (usph render, usph run --preview).
struct CameraDesc {
  bool given = false;  // false: the renderer frames the particles itself
  Vec3d position{0, 0, 1}, look_at{0, 0, 0};  // always three numbers; 2D scenes lie in z = 0
  double fov_degrees = 40;                    // vertical field of view
};

// `output.surface`: after the run, the frames meshed as `usph surface` does (engine/surface).
// Unset values keep that command's defaults.
struct SurfaceOutputDesc {
  bool given = false;
  std::optional<double> radius, voxel;  // in spacings
  std::optional<int> smoothing;
  std::string format = "obj";           // or "ply"
  bool level_set = false;               // also surface_NNNNN.vdb
  std::vector<std::string> instances;   // empty: every particle not fixed
  std::string pointer;                  // "/output/surface", for messages
};

struct SceneDesc {
  std::filesystem::path file;
  uint64_t source_hash = 0;  // FNV-1a of the file's bytes: checkpoints must match it
  int dimension = 3;
  double spacing = 0.02;
  usph_kernel_type kernel = USPH_KERNEL_CUBIC_SPLINE;
  double support_factor = 2.0;  // support radius = support_factor * spacing
  uint64_t seed = 0;  // randomness of behaviors: a function of (seed, particle id, step)
  std::vector<std::filesystem::path> plugin_path;  // resolved relative to the scene file
  double end_time = 1.0;
  double cfl = 0.4;
  double max_step = 1e-3;
  double fixed_step = 0;  // > 0: constant time step
  SettleDesc settle;
  double frame_rate = 30;
  uint64_t checkpoint_every = 0;  // frames between checkpoints; 0: none
  std::filesystem::path output_folder = "out";
  CameraDesc camera;
  SurfaceOutputDesc surface;
  std::vector<ParticleSetDesc> sets;
  std::vector<BehaviorInstanceDesc> behaviors;
  // Periodic axes (`periodic`) and the domain they repeat over (`domain`, needed by them).
  bool periodic[3] = {false, false, false};
  Vec3d domain_min{0, 0, 0}, domain_max{0, 0, 0};
  bool any_periodic() const { return periodic[0] || periodic[1] || periodic[2]; }

  double support_radius() const { return support_factor * spacing; }
};

// Reads the file and checks everything that does not depend on plugins. Errors go to `errors`;
// the description is usable for resolve_behaviors() only when no error was added.
SceneDesc read_scene(const std::filesystem::path& file, SceneErrors& errors);
// The same for a scene's text; `file` names it in messages and anchors its plugin_path.
SceneDesc read_scene_text(const std::string& text, const std::filesystem::path& file, SceneErrors& errors);

// Resolves behavior types and property values against the loaded plugins.
void resolve_behaviors(SceneDesc& scene, const Registry& registry, SceneErrors& errors);

// "did you mean 'x'?" for the closest of `candidates`, or a list of them when none is close.
std::string suggest(const std::string& name, const std::vector<std::string>& candidates);

}  // namespace usph::engine
