#include "registry.hpp"

#include <dlfcn.h>

#include <usph/standard_names.h>

#include <boost/dll/runtime_symbol_info.hpp>
#include <boost/dll/shared_library.hpp>
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <set>
#include <stdexcept>

namespace usph::engine {
namespace {

// Refusal of a plugin: the message names what is wrong and where in the declarations; the rule
// says which kind of check it failed.
struct Refusal : std::runtime_error {
  Refusal(LoadRule broken, const std::string& message) : std::runtime_error(message), rule(broken) {}
  LoadRule rule;
};

template <class... Args>
[[noreturn]] void refuse(LoadRule rule, fmt::format_string<Args...> format, Args&&... args) {
  throw Refusal(rule, fmt::format(format, std::forward<Args>(args)...));
}

// Element i of a plugin's array, walked with the writer's struct size (structs grow by appending).
template <class T>
const T& element(const T* array, uint32_t i) {
  const uint32_t stride = array[0].struct_size;
  return *reinterpret_cast<const T*>(reinterpret_cast<const char*>(array) + std::size_t(i) * stride);
}

// The size of each plugin-written struct in ABI 1.0: the least the loader accepts.
template <class T>
constexpr std::size_t abi_1_0_size();
template <> constexpr std::size_t abi_1_0_size<usph_plugin>() { return sizeof(usph_plugin); }
template <> constexpr std::size_t abi_1_0_size<usph_property_decl>() { return sizeof(usph_property_decl); }
template <> constexpr std::size_t abi_1_0_size<usph_field_access>() { return sizeof(usph_field_access); }
template <> constexpr std::size_t abi_1_0_size<usph_field_decl>() { return offsetof(usph_field_decl, components); }
template <> constexpr std::size_t abi_1_0_size<usph_pass_decl>() { return offsetof(usph_pass_decl, after); }
template <> constexpr std::size_t abi_1_0_size<usph_behavior_decl>() { return offsetof(usph_behavior_decl, iterations); }
// Added in 1.1: the least is the whole struct of the minor that added it.
template <> constexpr std::size_t abi_1_0_size<usph_iteration_decl>() { return sizeof(usph_iteration_decl); }

// A plugin's struct as this host knows it: the members inside the plugin's struct_size, and the
// zero value ("as in 1.0") for members appended after the minor the plugin was built against.
// A struct smaller than its first version is refused.
template <class T>
T read_struct(const T& s, const char* what, const std::string& where) {
  if (s.struct_size < abi_1_0_size<T>())
    refuse(LoadRule::abi, "{}: {} struct_size {} is smaller than the {} bytes of its first ABI version", where, what,
           s.struct_size, abi_1_0_size<T>());
  T copy{};
  std::memcpy(&copy, &s, std::min<std::size_t>(s.struct_size, sizeof(T)));
  return copy;
}

std::string text(const char* s) { return s ? std::string(s) : std::string(); }

bool well_formed_id(const std::string& id) {
  if (id.empty() || !(id[0] >= 'a' && id[0] <= 'z')) return false;
  return std::all_of(id.begin(), id.end(),
                     [](char c) { return (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_'; });
}

void require_id(const std::string& id, const std::string& what) {
  if (!well_formed_id(id)) refuse(LoadRule::identifiers, "{} '{}' is not lower_snake_case ([a-z][a-z0-9_]*)", what, id);
}

template <class Item>
void require_unique(const std::vector<Item>& items, const std::string& where, const char* what) {
  std::set<std::string> seen;
  for (const Item& item : items)
    if (!seen.insert(item.name).second) refuse(LoadRule::identifiers, "{}: duplicate {} name '{}'", where, what, item.name);
}

PropertyDecl read_property(const usph_property_decl& declared, const std::string& where) {
  const usph_property_decl p = read_struct(declared, "property", where);
  PropertyDecl d;
  d.name = text(p.name);
  require_id(d.name, where + ": property");
  const std::string at = where + ": property '" + d.name + "'";
  if (p.type < USPH_PROP_SCALAR || p.type > USPH_PROP_ENUM) refuse(LoadRule::types, "{}: unknown property type {}", at, p.type);
  if (p.blend < USPH_BLEND_MEAN || p.blend > USPH_BLEND_DOMINANT) refuse(LoadRule::types, "{}: unknown blend rule {}", at, p.blend);
  d.type = static_cast<usph_property_type>(p.type);
  d.blend = static_cast<usph_blend_rule>(p.blend);
  std::copy(p.default_value, p.default_value + 3, d.default_value);
  d.min_value = p.min_value;
  d.max_value = p.max_value;
  d.default_string = text(p.default_string);
  d.unit = text(p.unit);
  d.doc = text(p.doc);
  for (uint32_t k = 0; k < p.choice_count; ++k) d.choices.push_back(text(p.choices[k]));

  const bool numeric = d.type != USPH_PROP_STRING;
  const bool continuous = d.type == USPH_PROP_SCALAR || d.type == USPH_PROP_VEC3;
  if (!continuous && d.blend != USPH_BLEND_DOMINANT && d.type != USPH_PROP_INT)
    refuse(LoadRule::types, "{}: a {} property blends only by 'dominant'", at, to_string(d.type));
  if (d.type == USPH_PROP_ENUM) {
    if (d.choices.empty()) refuse(LoadRule::types, "{}: enum without choices", at);
    d.min_value = 0;
    d.max_value = double(d.choices.size()) - 1;
  }
  if (numeric) {
    if (!(d.min_value <= d.max_value)) refuse(LoadRule::defaults_in_range, "{}: range [{}, {}] is empty", at, d.min_value, d.max_value);
    const int n = d.type == USPH_PROP_VEC3 ? 3 : 1;
    for (int c = 0; c < n; ++c) {
      const double v = d.default_value[c];
      if (!std::isfinite(v) || v < d.min_value || v > d.max_value)
        refuse(LoadRule::defaults_in_range, "{}: default {} is outside its range [{}, {}]", at, v, d.min_value, d.max_value);
      if (d.type != USPH_PROP_SCALAR && d.type != USPH_PROP_VEC3 && v != std::floor(v))
        refuse(LoadRule::defaults_in_range, "{}: default {} is not a whole number", at, v);
    }
  }
  return d;
}

FieldInfo read_field(const usph_field_decl& declared, uint32_t abi_minor, const std::string& where, const std::string& owner) {
  const usph_field_decl f = read_struct(declared, "field", where);
  FieldInfo info;
  info.name = text(f.name);
  require_id(info.name, where + ": field");
  if (f.type < USPH_FIELD_FLOAT || f.type > USPH_FIELD_LIST)
    refuse(LoadRule::types, "{}: field '{}' has unknown type {}", where, info.name, f.type);
  info.type = static_cast<usph_field_type>(f.type);
  const bool multi = info.type == USPH_FIELD_FLOATS || info.type == USPH_FIELD_INTS || info.type == USPH_FIELD_LIST;
  info.components = multi ? f.components : info.type == USPH_FIELD_VEC3 ? 3 : 1;
  info.capacity = info.type == USPH_FIELD_LIST ? f.capacity : 1;
  if (multi && (info.components < 1 || info.components > 64))
    refuse(LoadRule::types, "{}: field '{}' has {} components; a {} field has 1 to 64", where, info.name, f.components,
           to_string(info.type));
  if (info.type == USPH_FIELD_LIST && (info.capacity < 1 || info.capacity > 256))
    refuse(LoadRule::types, "{}: list field '{}' has capacity {}; a list holds 1 to 256 entries", where, info.name, f.capacity);
  // 1.5 members may sit in a 1.4 struct's tail padding: read only from plugins of 1.5 on.
  const uint32_t flags = abi_minor >= 5 ? f.flags : 0;
  if (flags & ~USPH_FIELD_TRANSIENT)
    refuse(LoadRule::types, "{}: field '{}' has unknown flags 0x{:x}", where, info.name, flags & ~USPH_FIELD_TRANSIENT);
  info.transient = (flags & USPH_FIELD_TRANSIENT) != 0;
  info.initial_value = f.initial_value;
  info.unit = text(f.unit);
  info.doc = text(f.doc);
  info.owner = owner;
  for (const FieldInfo& standard : standard_fields())
    if (standard.name == info.name && standard.type != info.type)
      refuse(LoadRule::types, "{}: field '{}' clashes with the standard field of type {}", where, info.name,
             to_string(standard.type));
  for (const SharedField& shared : shared_fields())
    if (shared.name == info.name && shared.type != info.type)
      refuse(LoadRule::types, "{}: shared field '{}' must be declared with type {} (usph/standard_names.h)", where,
             info.name, to_string(shared.type));
  return info;
}

constexpr uint32_t kKnownPassFlags = USPH_PASS_ANTISYMMETRIC | USPH_PASS_WEIGHT_LINEAR | USPH_PASS_CELL_BATCHES |
                                     USPH_PASS_ON_WEIGHT_RISE | USPH_PASS_ON_WEIGHT_FALL;

// "behavior_id" or "behavior_id.pass_name", each part lower_snake_case.
void require_order_target(const std::string& target, const std::string& at) {
  const std::size_t dot = target.find('.');
  const std::string behavior = target.substr(0, dot);
  if (!well_formed_id(behavior) || (dot != std::string::npos && !well_formed_id(target.substr(dot + 1))))
    refuse(LoadRule::identifiers, "{}: runs after '{}', which is not 'behavior_id' or 'behavior_id.pass_name'", at, target);
}

void read_pass_1_1(const usph_pass_decl& p, PassDecl& d, const std::string& at) {
  for (uint32_t k = 0; k < p.after_count; ++k) {
    const std::string target = text(p.after ? p.after[k] : nullptr);
    require_order_target(target, at);
    d.after.push_back(target);
  }
  d.emit = p.emit;
  d.reduction_count = p.reduction_count;
  d.cluster_state_count = p.cluster_state_count;
  d.reduce = p.reduce;
  d.update = p.update;
  if (d.kind == USPH_PASS_EMIT && !d.emit) refuse(LoadRule::types, "{}: emit pass without an emit function", at);
  if ((d.flags & (USPH_PASS_ON_WEIGHT_RISE | USPH_PASS_ON_WEIGHT_FALL)) && d.kind != USPH_PASS_PARTICLE &&
      d.kind != USPH_PASS_NEIGHBOR)
    refuse(LoadRule::types, "{}: only particle and neighbor passes run on weight transitions", at);
  if (d.kind != USPH_PASS_CLUSTER && (d.reduction_count || d.cluster_state_count || d.reduce || d.update))
    refuse(LoadRule::types, "{}: reductions and cluster state are for cluster passes", at);
  if (d.reduction_count > 64 || d.cluster_state_count > 256)
    refuse(LoadRule::types, "{}: {} reduction doubles and {} cluster state doubles; at most 64 and 256", at,
           d.reduction_count, d.cluster_state_count);
  if ((d.reduction_count > 0) != (d.reduce != nullptr))
    refuse(LoadRule::types, "{}: a cluster reduction needs both reduction_count and a reduce function", at);
  if (d.update && d.reduction_count == 0 && d.cluster_state_count == 0)
    refuse(LoadRule::types, "{}: a cluster update without reduction or cluster state", at);
}

// ABI 1.4: a cluster pass whose clusters are the connected pieces of a flag field. It declares
// the fields the engine reads and writes for it, so the pass graph orders it by them.
void read_connect_field(const usph_pass_decl& p, PassDecl& d, const std::string& at) {
  d.connect_field = text(p.connect_field);
  if (d.connect_field.empty()) return;
  if (d.kind != USPH_PASS_CLUSTER) refuse(LoadRule::types, "{}: a connect field is for cluster passes", at);
  if (d.cluster_state_count > 0)
    refuse(LoadRule::types, "{}: clusters of connected pieces keep no cluster state (they have no identity across steps)", at);
  if (!(d.radius_factor > 0.0f && d.radius_factor <= 8.0f))
    refuse(LoadRule::types, "{}: radius factor {} is outside (0, 8]", at, d.radius_factor);
  const auto declared = [&](const std::string& field, bool write) {
    return std::any_of(d.accesses.begin(), d.accesses.end(), [&](const FieldAccess& a) {
      return a.field == field && (write ? a.access == USPH_WRITE : a.access == USPH_READ || a.access == USPH_READ_NEIGHBORS);
    });
  };
  if (!declared(d.connect_field, false))
    refuse(LoadRule::types, "{}: connect field '{}' is not declared read by the pass", at, d.connect_field);
  if (!declared(d.cluster_field, true))
    refuse(LoadRule::types, "{}: cluster field '{}' of connected pieces is not declared written by the pass", at, d.cluster_field);
}

PassDecl read_pass(const usph_pass_decl& declared, const std::string& where) {
  const usph_pass_decl p = read_struct(declared, "pass", where);
  PassDecl d;
  d.name = text(p.name);
  require_id(d.name, where + ": pass");
  const std::string at = where + ": pass '" + d.name + "'";
  if (p.kind < USPH_PASS_PARTICLE || p.kind > USPH_PASS_EMIT) refuse(LoadRule::types, "{}: unknown pass kind {}", at, p.kind);
  if (p.stage < USPH_STAGE_STATE || p.stage > USPH_STAGE_UPDATE) refuse(LoadRule::types, "{}: unknown stage {}", at, p.stage);
  if (!p.run) refuse(LoadRule::types, "{}: no run function", at);
  if (p.flags & ~kKnownPassFlags) refuse(LoadRule::types, "{}: unknown pass flags {:#x}", at, p.flags);
  if ((p.flags & USPH_PASS_CELL_BATCHES) && p.kind != USPH_PASS_NEIGHBOR)
    refuse(LoadRule::types, "{}: only neighbor passes take cell batches", at);
  d.kind = static_cast<usph_pass_kind>(p.kind);
  d.stage = static_cast<usph_stage>(p.stage);
  d.flags = p.flags;
  d.doc = text(p.doc);
  d.run = p.run;
  d.radius_factor = p.radius_factor;
  d.cluster_field = text(p.cluster_field);
  if (d.kind == USPH_PASS_NEIGHBOR && !(d.radius_factor > 0.0f && d.radius_factor <= 8.0f))
    refuse(LoadRule::types, "{}: radius factor {} is outside (0, 8]", at, d.radius_factor);
  if (d.kind == USPH_PASS_CLUSTER && d.cluster_field.empty()) refuse(LoadRule::types, "{}: cluster pass without cluster field", at);
  for (uint32_t k = 0; k < p.access_count; ++k) {
    const usph_field_access a = read_struct(element(p.accesses, k), "field access", at);
    FieldAccess access{text(a.field), static_cast<usph_access>(a.access)};
    if (a.access < USPH_READ || a.access > USPH_READ_PREVIOUS_WRITE)
      refuse(LoadRule::types, "{}: field '{}' has unknown access mode {}", at, access.field, a.access);
    if (access.field.empty()) refuse(LoadRule::types, "{}: field access without a field name", at);
    for (const FieldAccess& other : d.accesses)
      if (other.field == access.field) refuse(LoadRule::identifiers, "{}: field '{}' is listed twice", at, access.field);
    d.accesses.push_back(std::move(access));
  }
  read_pass_1_1(p, d, at);
  d.radius_property = text(p.radius_property);
  if (!d.radius_property.empty() && (d.kind != USPH_PASS_NEIGHBOR || (d.flags & (USPH_PASS_CELL_BATCHES | USPH_PASS_ON_WEIGHT_RISE | USPH_PASS_ON_WEIGHT_FALL))))
    refuse(LoadRule::types, "{}: a radius property is for neighbor passes on neighbor lists (no cell batches, no weight transitions)", at);
  d.neighbor_set_property = text(p.neighbor_set_property);
  if (!d.neighbor_set_property.empty() && d.radius_property.empty())
    refuse(LoadRule::types, "{}: a neighbor set property is for passes with a radius property", at);
  read_connect_field(p, d, at);
  return d;
}

// ABI 1.2: a pass's radius property is a scalar property of its behavior; 1.3: its neighbor set
// property a string property.
void require_scalar_radius_properties(const BehaviorType& type, const std::string& at) {
  for (const PassDecl& pass : type.passes) {
    if (pass.radius_property.empty()) continue;
    const int k = type.find_property(pass.radius_property);
    if (k < 0 || type.properties[k].type != USPH_PROP_SCALAR)
      refuse(LoadRule::types, "{}: pass '{}': radius property '{}' is not a scalar property of the behavior", at, pass.name,
             pass.radius_property);
    if (pass.neighbor_set_property.empty()) continue;
    const int s = type.find_property(pass.neighbor_set_property);
    if (s < 0 || type.properties[s].type != USPH_PROP_STRING)
      refuse(LoadRule::types, "{}: pass '{}': neighbor set property '{}' is not a string property of the behavior", at,
             pass.name, pass.neighbor_set_property);
  }
}

IterationDecl read_iteration(const usph_iteration_decl& declared, const BehaviorType& type, const std::string& where) {
  const usph_iteration_decl it = read_struct(declared, "iteration", where);
  IterationDecl d;
  d.name = text(it.name);
  require_id(d.name, where + ": iteration");
  const std::string at = where + ": iteration '" + d.name + "'";
  d.doc = text(it.doc);
  if (!it.converged) refuse(LoadRule::types, "{}: no converged function", at);
  d.converged = it.converged;
  if (it.reduction_count < 1 || it.reduction_count > 16)
    refuse(LoadRule::types, "{}: {} reduction doubles; an iteration reduces 1 to 16", at, it.reduction_count);
  d.reduction_count = it.reduction_count;
  d.min_rounds = std::max(1u, it.min_rounds);
  d.max_rounds = it.max_rounds ? it.max_rounds : 100;
  if (d.min_rounds > d.max_rounds) refuse(LoadRule::defaults_in_range, "{}: at least {} rounds but at most {}", at, d.min_rounds, d.max_rounds);
  d.max_rounds_property = text(it.max_rounds_property);
  if (!d.max_rounds_property.empty()) {
    const int k = type.find_property(d.max_rounds_property);
    if (k < 0 || type.properties[k].type != USPH_PROP_INT)
      refuse(LoadRule::types, "{}: max_rounds_property '{}' is not an int property of the behavior", at, d.max_rounds_property);
  }
  if (it.pass_count == 0) refuse(LoadRule::types, "{}: repeats no pass", at);
  const PassDecl* first = nullptr;
  for (uint32_t k = 0; k < it.pass_count; ++k) {
    const std::string name = text(it.passes ? it.passes[k] : nullptr);
    const auto pass = std::find_if(type.passes.begin(), type.passes.end(), [&](const PassDecl& p) { return p.name == name; });
    if (pass == type.passes.end()) refuse(LoadRule::identifiers, "{}: no pass '{}' in the behavior", at, name);
    if (pass->kind != USPH_PASS_PARTICLE && pass->kind != USPH_PASS_NEIGHBOR)
      refuse(LoadRule::types, "{}: pass '{}' is a {} pass; iterations repeat particle and neighbor passes", at, name,
             to_string(pass->kind));
    if (pass->flags & (USPH_PASS_ON_WEIGHT_RISE | USPH_PASS_ON_WEIGHT_FALL))
      refuse(LoadRule::types, "{}: pass '{}' runs on weight transitions, not in rounds", at, name);
    if (first && pass->stage != first->stage)
      refuse(LoadRule::types, "{}: passes '{}' ({}) and '{}' ({}) are in different stages", at, first->name,
             to_string(first->stage), name, to_string(pass->stage));
    if (std::find(d.passes.begin(), d.passes.end(), name) != d.passes.end())
      refuse(LoadRule::identifiers, "{}: pass '{}' is listed twice", at, name);
    first = first ? first : &*pass;
    d.passes.push_back(name);
  }
  return d;
}

// A cluster pass groups particles by an int field: a standard one or one the behavior declares
// must be of that type (a field only another plugin declares is checked when a scene builds the
// pass graph).
void require_int_cluster_fields(const BehaviorType& type, const std::string& at) {
  for (const PassDecl& pass : type.passes) {
    if (pass.kind != USPH_PASS_CLUSTER) continue;
    std::vector<FieldInfo> known = standard_fields();
    known.insert(known.end(), type.fields.begin(), type.fields.end());
    for (const FieldInfo& f : known)
      if (f.name == pass.cluster_field && f.type != USPH_FIELD_INT)
        refuse(LoadRule::types, "{}: pass '{}': cluster field '{}' is a {} field; a cluster pass groups particles by an "
               "int field", at, pass.name, pass.cluster_field, to_string(f.type));
    for (const FieldInfo& f : known)
      if (f.name == pass.connect_field && f.type != USPH_FIELD_INT)
        refuse(LoadRule::types, "{}: pass '{}': connect field '{}' is a {} field; connected pieces are found from an "
               "int field", at, pass.name, pass.connect_field, to_string(f.type));
  }
}

// ABI 1.3: the time-step bound reads standard fields only (every particle has them), once each.
void read_time_step_fields(const usph_behavior_decl& b, BehaviorType& type, const std::string& at) {
  if (b.time_step_field_count > 0 && !b.time_step_bound)
    refuse(LoadRule::types, "{}: names time-step fields but has no time-step bound", at);
  if (b.time_step_field_count > 0 && !b.time_step_fields) refuse(LoadRule::types, "{}: time-step fields missing", at);
  for (uint32_t k = 0; k < b.time_step_field_count; ++k) {
    const std::string name = text(b.time_step_fields[k]);
    const auto& standard = standard_fields();
    if (std::none_of(standard.begin(), standard.end(), [&](const FieldInfo& f) { return f.name == name; }))
      refuse(LoadRule::types, "{}: time-step field '{}' is not a standard field (usph/standard_names.h)", at, name);
    if (std::count(type.time_step_fields.begin(), type.time_step_fields.end(), name))
      refuse(LoadRule::identifiers, "{}: time-step field '{}' named twice", at, name);
    type.time_step_fields.push_back(name);
  }
}

std::shared_ptr<BehaviorType> read_behavior(const usph_behavior_decl& declared, uint32_t abi_minor, const std::string& where) {
  const usph_behavior_decl b = read_struct(declared, "behavior", where);
  auto type = std::make_shared<BehaviorType>();
  type->id = text(b.id);
  require_id(type->id, where + ": behavior id");
  const std::string at = where + ": behavior '" + type->id + "'";
  type->version = text(b.version);
  if (type->version.empty()) refuse(LoadRule::version, "{}: no version", at);
  type->doc = text(b.doc);
  for (uint32_t k = 0; k < b.property_count; ++k) type->properties.push_back(read_property(element(b.properties, k), at));
  for (uint32_t k = 0; k < b.field_count; ++k) type->fields.push_back(read_field(element(b.fields, k), abi_minor, at, type->id));
  for (uint32_t k = 0; k < b.pass_count; ++k) type->passes.push_back(read_pass(element(b.passes, k), at));
  require_unique(type->properties, at, "property");
  require_unique(type->fields, at, "field");
  require_unique(type->passes, at, "pass");
  require_int_cluster_fields(*type, at);
  require_scalar_radius_properties(*type, at);
  if (type->passes.empty()) refuse(LoadRule::types, "{}: declares no pass", at);
  type->time_step_bound = b.time_step_bound;
  // 1.2 members may sit in a 1.1 struct's tail padding: read only from plugins of 1.2 on.
  type->min_set_particles = abi_minor >= 2 ? b.min_set_particles : 0;
  if (abi_minor >= 3) {
    read_time_step_fields(b, *type, at);
    type->confines = b.confines;
    type->source = b.source;
  }
  for (uint32_t k = 0; k < b.iteration_count; ++k) type->iterations.push_back(read_iteration(element(b.iterations, k), *type, at));
  require_unique(type->iterations, at, "iteration");
  for (std::size_t k = 0; k < type->iterations.size(); ++k)
    for (std::size_t j = 0; j < k; ++j)
      for (const std::string& pass : type->iterations[k].passes)
        if (std::count(type->iterations[j].passes.begin(), type->iterations[j].passes.end(), pass))
          refuse(LoadRule::identifiers, "{}: pass '{}' is in iterations '{}' and '{}'", at, pass, type->iterations[j].name,
                 type->iterations[k].name);
  return type;
}

void split_path_list(const char* list, std::vector<std::filesystem::path>& out) {
  if (!list) return;
  std::string s(list);
  std::size_t start = 0;
  while (start <= s.size()) {
    std::size_t end = s.find(':', start);
    if (end == std::string::npos) end = s.size();
    if (end > start) out.emplace_back(s.substr(start, end - start));
    start = end + 1;
  }
}

}  // namespace

int BehaviorType::find_property(std::string_view name) const {
  for (std::size_t k = 0; k < properties.size(); ++k)
    if (properties[k].name == name) return static_cast<int>(k);
  return -1;
}

namespace {

std::string field_declaration(const FieldInfo& f, const BehaviorType& type) {
  std::string shape = to_string(f.type);
  if (f.type == USPH_FIELD_FLOATS || f.type == USPH_FIELD_INTS) shape += fmt::format(" of {}", f.components);
  if (f.type == USPH_FIELD_LIST) shape += fmt::format(" of {} x {}", f.capacity, f.components);
  if (f.transient) shape = "transient " + shape;
  return fmt::format("{} in '{}' by behavior '{}' (plugin '{}', {})", shape, f.unit, type.id, type.plugin ? type.plugin->name : "?",
                     type.plugin ? type.plugin->file.string() : "?");
}

bool same_declaration(const FieldInfo& a, const FieldInfo& b) {
  return a.type == b.type && a.unit == b.unit && a.components == b.components && a.capacity == b.capacity &&
         a.transient == b.transient;
}

}  // namespace

void check_field_declarations(const std::vector<const BehaviorType*>& types) {
  for (std::size_t t = 0; t < types.size(); ++t)
    for (const FieldInfo& field : types[t]->fields)
      for (std::size_t u = 0; u < t; ++u)
        for (const FieldInfo& earlier : types[u]->fields)
          if (earlier.name == field.name && !same_declaration(earlier, field))
            throw std::invalid_argument(fmt::format(
                "field '{}' is declared as {} and as {}; behaviors that share a field must declare one type and one unit",
                field.name, field_declaration(earlier, *types[u]), field_declaration(field, *types[t])));
}

const std::vector<SharedField>& shared_fields() {
  static const std::vector<SharedField> fields = {
      {USPH_FIELD_WALL_VOLUME, USPH_FIELD_FLOAT},
      {USPH_FIELD_WALL_GRADIENT, USPH_FIELD_VEC3},
      {USPH_FIELD_WALL_MOMENT, USPH_FIELD_VEC3},
      {USPH_FIELD_WALL_MOMENT_CROSS, USPH_FIELD_VEC3},
      {USPH_FIELD_EXPIRED, USPH_FIELD_INT},
  };
  return fields;
}

const std::vector<FieldInfo>& standard_fields() {
  static const std::vector<FieldInfo> fields = {
      {USPH_FIELD_POSITION, USPH_FIELD_VEC3, 0.0, "m", "Position; integrated by the engine.", "engine"},
      {USPH_FIELD_VELOCITY, USPH_FIELD_VEC3, 0.0, "m/s", "Velocity; integrated by the engine.", "engine"},
      {USPH_FIELD_ACCELERATION, USPH_FIELD_VEC3, 0.0, "m/s^2", "Acceleration; zeroed every step, forces add to it.", "engine"},
      {USPH_FIELD_MASS, USPH_FIELD_FLOAT, 0.0, "kg", "Mass.", "engine"},
      {USPH_FIELD_VOLUME, USPH_FIELD_FLOAT, 0.0, "m^d", "Rest volume; spacing^dimension at start.", "engine"},
      {USPH_FIELD_ID, USPH_FIELD_INT, -1.0, "1", "Stable particle id.", "engine"},
      {USPH_FIELD_SET, USPH_FIELD_INT, -1.0, "1", "Index of the particle set the particle came from.", "engine"},
      {USPH_FIELD_FIXED, USPH_FIELD_INT, 0.0, "1", "1: not integrated (static walls).", "engine"},
  };
  return fields;
}

void Registry::load_directories(const std::vector<std::filesystem::path>& folders) {
  const std::string suffix = boost::dll::shared_library::suffix().string();
  for (const auto& folder : folders) {
    std::error_code ec;
    if (!std::filesystem::is_directory(folder, ec)) continue;
    std::vector<std::filesystem::path> files;
    for (const auto& entry : std::filesystem::directory_iterator(folder, ec))
      if (entry.is_regular_file() && entry.path().extension() == suffix) files.push_back(entry.path());
    std::sort(files.begin(), files.end());
    for (const auto& file : files) load_file(file);
  }
}

namespace {

// Boost.DLL's error code says only "Bad file descriptor"; dlerror() says why: not an ELF object,
// a dependency or symbol missing.
std::string load_failure(const std::filesystem::path& file, const boost::system::error_code& ec) {
  std::error_code status;
  if (!std::filesystem::exists(file, status)) return "no such file";
  if (!std::filesystem::is_regular_file(file, status)) return "not a regular file";
  if (void* handle = ::dlopen(file.c_str(), RTLD_NOW | RTLD_LOCAL)) {
    ::dlclose(handle);
    return ec.message();
  }
  const char* why = ::dlerror();
  return why ? why : ec.message();
}

}  // namespace

bool Registry::load_file(const std::filesystem::path& file) {
  const std::string where = file.string();
  try {
    auto library = std::make_shared<boost::dll::shared_library>();
    boost::system::error_code ec;
    library->load(boost::dll::fs::path(file.string()),
                  boost::dll::load_mode::rtld_now | boost::dll::load_mode::rtld_local, ec);
    if (ec) refuse(LoadRule::entry_point, "cannot load library: {}", load_failure(file, ec));
    if (!library->has(USPH_ENTRY_POINT_NAME))
      refuse(LoadRule::entry_point, "not a usph plugin: no exported '{}' entry point", USPH_ENTRY_POINT_NAME);
    auto entry = library->get<const usph_plugin*(uint32_t, uint32_t)>(USPH_ENTRY_POINT_NAME);
    const usph_plugin* plugin = entry(USPH_ABI_MAJOR, USPH_ABI_MINOR);
    if (!plugin) refuse(LoadRule::abi, "the plugin declined ABI {}.{} (its entry point returned no plugin)", USPH_ABI_MAJOR, USPH_ABI_MINOR);
    if (plugin->struct_size < sizeof(uint32_t) * 3) refuse(LoadRule::abi, "plugin struct_size {} is too small", plugin->struct_size);
    const usph_plugin* declared = plugin;
    if (plugin->abi_major != USPH_ABI_MAJOR)
      refuse(LoadRule::abi, "ABI major version {} (plugin) differs from {} (engine); rebuild the plugin against this SDK",
             plugin->abi_major, USPH_ABI_MAJOR);
    if (plugin->abi_minor > USPH_ABI_MINOR)
      refuse(LoadRule::abi, "ABI {}.{} is newer than this engine's {}.{}; update usph", plugin->abi_major, plugin->abi_minor,
             USPH_ABI_MAJOR, USPH_ABI_MINOR);
    const usph_plugin plugin_copy = read_struct(*declared, "plugin", where);
    plugin = &plugin_copy;

    auto info = std::make_shared<PluginInfo>();
    info->file = file;
    info->name = text(plugin->name);
    info->version = text(plugin->version);
    info->doc = text(plugin->doc);
    info->abi_major = plugin->abi_major;
    info->abi_minor = plugin->abi_minor;
    if (info->name.empty()) refuse(LoadRule::identifiers, "plugin without a name");
    if (info->version.empty()) refuse(LoadRule::version, "plugin '{}' without a version", info->name);

    std::vector<std::shared_ptr<BehaviorType>> types;
    for (uint32_t k = 0; k < plugin->behavior_count; ++k) {
      auto type = read_behavior(element(plugin->behaviors, k), plugin->abi_minor, "plugin '" + info->name + "'");
      for (const auto& other : types)
        if (other->id == type->id) refuse(LoadRule::identifiers, "plugin '{}': duplicate behavior id '{}'", info->name, type->id);
      if (const BehaviorType* existing = find(type->id))
        refuse(LoadRule::identifiers, "behavior '{}' is already provided by {}", type->id, existing->plugin->file.string());
      type->plugin = info;
      type->library = library;
      types.push_back(std::move(type));
    }
    if (types.empty()) refuse(LoadRule::types, "plugin '{}' declares no behavior", info->name);
    plugins_.push_back(info);
    behaviors_.insert(behaviors_.end(), types.begin(), types.end());
    return true;
  } catch (const Refusal& e) {
    failures_.push_back({file, e.what(), e.rule});
    return false;
  } catch (const std::exception& e) {
    failures_.push_back({file, e.what(), LoadRule::entry_point});
    return false;
  }
}

const BehaviorType* Registry::find(std::string_view id) const {
  for (const auto& b : behaviors_)
    if (b->id == id) return b.get();
  return nullptr;
}

std::vector<std::string> Registry::ids() const {
  std::vector<std::string> out;
  for (const auto& b : behaviors_) out.push_back(b->id);
  return out;
}

std::vector<std::filesystem::path> plugin_search_path(const std::vector<std::filesystem::path>& from_command_line,
                                                      const std::vector<std::filesystem::path>& from_scene) {
  std::vector<std::filesystem::path> path = from_command_line;
  split_path_list(std::getenv("USPH_PLUGIN_PATH"), path);
  path.insert(path.end(), from_scene.begin(), from_scene.end());
  const std::filesystem::path exe = boost::dll::program_location().string();
  path.push_back(exe.parent_path().parent_path() / USPH_PLUGIN_DIR_RELATIVE);
  return path;
}

std::string to_string(usph_pass_kind kind) {
  switch (kind) {
    case USPH_PASS_PARTICLE: return "PARTICLE";
    case USPH_PASS_NEIGHBOR: return "NEIGHBOR";
    case USPH_PASS_CLUSTER: return "CLUSTER";
    case USPH_PASS_EMIT: return "EMIT";
  }
  return "?";
}

std::string to_string(usph_stage stage) {
  switch (stage) {
    case USPH_STAGE_STATE: return "STATE";
    case USPH_STAGE_FORCE: return "FORCE";
    case USPH_STAGE_UPDATE: return "UPDATE";
  }
  return "?";
}

std::string to_string(usph_access access) {
  switch (access) {
    case USPH_READ: return "read";
    case USPH_READ_NEIGHBORS: return "read_neighbors";
    case USPH_WRITE: return "write";
    case USPH_ACCUMULATE: return "accumulate";
    case USPH_READ_PREVIOUS_WRITE: return "read_previous_write";
  }
  return "?";
}

std::string to_string(usph_property_type type) {
  switch (type) {
    case USPH_PROP_SCALAR: return "scalar";
    case USPH_PROP_INT: return "int";
    case USPH_PROP_BOOL: return "bool";
    case USPH_PROP_VEC3: return "vec3";
    case USPH_PROP_STRING: return "string";
    case USPH_PROP_ENUM: return "enum";
  }
  return "?";
}

std::string to_string(usph_field_type type) {
  switch (type) {
    case USPH_FIELD_FLOAT: return "float";
    case USPH_FIELD_VEC3: return "vec3";
    case USPH_FIELD_INT: return "int";
    case USPH_FIELD_FLOATS: return "floats";
    case USPH_FIELD_INTS: return "ints";
    case USPH_FIELD_LIST: return "list";
  }
  return "?";
}

std::string to_string(usph_blend_rule rule) {
  switch (rule) {
    case USPH_BLEND_MEAN: return "mean";
    case USPH_BLEND_MAX: return "max";
    case USPH_BLEND_MIN: return "min";
    case USPH_BLEND_SUM: return "sum";
    case USPH_BLEND_DOMINANT: return "dominant";
  }
  return "?";
}

}  // namespace usph::engine
