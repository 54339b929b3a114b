// Plugin loading and the registry of behavior types.
//
// A plugin's C declarations are validated and copied into the C++ types below at load; only
// the pass and time-step function pointers keep pointing into the library, which therefore
// stays loaded (shared_ptr) while any BehaviorType made from it lives.
#pragma once

#include "particles.hpp"

#include <usph/abi.h>

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

namespace boost::dll {
class shared_library;
}

namespace usph::engine {

struct PropertyDecl {
  std::string name;
  usph_property_type type = USPH_PROP_SCALAR;
  usph_blend_rule blend = USPH_BLEND_MEAN;
  double default_value[3] = {0, 0, 0};
  double min_value = 0;
  double max_value = 0;
  std::string default_string;
  std::vector<std::string> choices;
  std::string unit;
  std::string doc;
};

struct FieldAccess {
  std::string field;
  usph_access access = USPH_READ;
};

struct PassDecl {
  std::string name;
  std::string doc;
  usph_pass_kind kind = USPH_PASS_PARTICLE;
  usph_stage stage = USPH_STAGE_FORCE;
  uint32_t flags = 0;
  float radius_factor = 1.0f;
  std::string cluster_field;
  std::vector<FieldAccess> accesses;
  usph_pass_fn run = nullptr;
  // ABI 1.1 (defaults: as in 1.0)
  std::vector<std::string> after;  // "behavior_id" or "behavior_id.pass_name"
  usph_emit_fn emit = nullptr;
  uint32_t reduction_count = 0;
  uint32_t cluster_state_count = 0;
  usph_pass_fn reduce = nullptr;
  usph_cluster_update_fn update = nullptr;
  // ABI 1.2: a scalar property giving the search radius (support radii) of this pass's own lists
  std::string radius_property;
  // ABI 1.3: a string property naming the set of this pass's only neighbors (with radius_property)
  std::string neighbor_set_property;
  // ABI 1.4: cluster passes whose clusters the engine labels from this int field's connected pieces
  std::string connect_field;
};

// ABI 1.1: passes of a behavior repeated until converged.
struct IterationDecl {
  std::string name;
  std::string doc;
  std::vector<std::string> passes;  // names of the behavior's passes, in order
  uint32_t reduction_count = 1;
  uint32_t min_rounds = 1;
  uint32_t max_rounds = 100;
  std::string max_rounds_property;  // an int property, or empty
  usph_converged_fn converged = nullptr;
};

struct PluginInfo {
  std::filesystem::path file;
  std::string name;
  std::string version;
  std::string doc;
  uint32_t abi_major = 0;
  uint32_t abi_minor = 0;
};

struct BehaviorType {
  std::string id;
  std::string version;
  std::string doc;
  std::vector<PropertyDecl> properties;
  std::vector<FieldInfo> fields;
  std::vector<PassDecl> passes;
  usph_time_step_fn time_step_bound = nullptr;
  std::vector<IterationDecl> iterations;  // ABI 1.1
  uint32_t min_set_particles = 0;           // ABI 1.2: the fewest particles it acts on in one set (0, 1: any)
  std::vector<std::string> time_step_fields;  // ABI 1.3: standard fields its time-step bound reads
  usph_place_fn confines = nullptr;            // ABI 1.3: the box it keeps particles inside (walls)
  usph_place_fn source = nullptr;              // ABI 1.3: where it creates particles (emitters)
  std::shared_ptr<const PluginInfo> plugin;
  std::shared_ptr<boost::dll::shared_library> library;  // keeps the code of `passes` loaded

  int find_property(std::string_view name) const;
};

// The rule a refused plugin broke, so the conformance kit can report it as its own check.
enum class LoadRule {
  entry_point,        // not a loadable library, or no usph_plugin_entry
  abi,                // ABI negotiation: versions, struct sizes, the entry point declined
  identifiers,        // a name that is not lower_snake_case, or not unique
  version,            // no version
  types,              // an unknown type, kind, stage, access mode, blend rule or flag; a pass without code
  defaults_in_range,  // a default outside its range, or an empty range
};

struct LoadFailure {
  std::filesystem::path file;
  std::string reason;
  LoadRule rule = LoadRule::entry_point;
};

// The standard fields every particle has (see usph/standard_names.h).
const std::vector<FieldInfo>& standard_fields();

// The shared fields of usph/standard_names.h: declared by behaviors, one column however many
// do, with this type only. Each is recomputed every step by the behaviors that write it, so
// when none of them is active it goes back to its initial value (walls that have faded out
// leave nothing behind).
struct SharedField {
  std::string name;
  usph_field_type type;
};
const std::vector<SharedField>& shared_fields();

// Behaviors that declare the same field name must agree on its type (components, capacity) and
// unit: the engine keeps one column. Throws std::invalid_argument naming the field, both
// behaviors and both plugins (name and file).
void check_field_declarations(const std::vector<const BehaviorType*>& types);

class Registry {
 public:
  // Loads every shared library in each folder (not recursive), in name order. Earlier folders
  // win when two plugins provide the same behavior id. Missing folders are skipped.
  void load_directories(const std::vector<std::filesystem::path>& folders);
  // Loads one plugin file. Returns false (and records why) when it is refused.
  bool load_file(const std::filesystem::path& file);

  const BehaviorType* find(std::string_view id) const;
  const std::vector<std::shared_ptr<const BehaviorType>>& behaviors() const { return behaviors_; }
  const std::vector<std::shared_ptr<const PluginInfo>>& plugins() const { return plugins_; }
  const std::vector<LoadFailure>& failures() const { return failures_; }
  std::vector<std::string> ids() const;

 private:
  std::vector<std::shared_ptr<const BehaviorType>> behaviors_;
  std::vector<std::shared_ptr<const PluginInfo>> plugins_;
  std::vector<LoadFailure> failures_;
};

// The folders searched for plugins, in order: the command line's, USPH_PLUGIN_PATH's (split on
// ':'), the scene's, then the install folder beside the executable (<bin>/../lib/usph/plugins).
std::vector<std::filesystem::path> plugin_search_path(
    const std::vector<std::filesystem::path>& from_command_line,
    const std::vector<std::filesystem::path>& from_scene);

std::string to_string(usph_pass_kind kind);
std::string to_string(usph_stage stage);
std::string to_string(usph_access access);
std::string to_string(usph_property_type type);
std::string to_string(usph_field_type type);
std::string to_string(usph_blend_rule rule);

}  // namespace usph::engine
