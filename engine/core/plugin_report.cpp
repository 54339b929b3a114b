#include "plugin_report.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

namespace usph::engine {
namespace {

std::string number(double v) { return fmt::format("{:g}", v); }

std::string range_text(const PropertyDecl& p) {
  if (p.type == USPH_PROP_STRING || p.type == USPH_PROP_BOOL) return "";
  if (p.type == USPH_PROP_ENUM) return fmt::format("{}", fmt::join(p.choices, " | "));
  return fmt::format("[{}, {}]", number(p.min_value), number(p.max_value));
}

// "float", "vec3", "floats[9]", "ints[2]", "list[128 x 4]" (entries x words an entry).
std::string field_type_text(const FieldInfo& f) {
  const std::string prefix = f.transient ? "transient " : "";
  if (f.type == USPH_FIELD_FLOATS || f.type == USPH_FIELD_INTS)
    return prefix + fmt::format("{}[{}]", to_string(f.type), f.components);
  if (f.type == USPH_FIELD_LIST) return prefix + fmt::format("list[{} x {}]", f.capacity, f.components);
  return prefix + to_string(f.type);
}

std::string accesses_text(const PassDecl& pass) {
  std::vector<std::string> parts;
  for (const FieldAccess& a : pass.accesses) parts.push_back(fmt::format("{} {}", to_string(a.access), a.field));
  return fmt::format("{}", fmt::join(parts, ", "));
}

std::string pass_shape(const PassDecl& pass) {
  std::string s = fmt::format("{} {}", to_string(pass.kind), to_string(pass.stage));
  if (pass.kind == USPH_PASS_NEIGHBOR && pass.radius_factor != 1.0f) s += fmt::format(" radius x{}", number(pass.radius_factor));
  if (pass.kind == USPH_PASS_CLUSTER) s += fmt::format(" by {}", pass.cluster_field);
  if (pass.flags & USPH_PASS_ANTISYMMETRIC) s += " antisymmetric";
  if (pass.flags & USPH_PASS_WEIGHT_LINEAR) s += " weight-linear";
  if (pass.flags & USPH_PASS_CELL_BATCHES) s += " cell-batches";
  if (!pass.after.empty()) s += fmt::format(" after {}", fmt::join(pass.after, ", "));
  return s;
}

// Markdown table cell: a '|' would end the cell, a newline the row.
std::string cell(const std::string& text) {
  std::string out;
  for (const char c : text) {
    if (c == '|') out += "\\|";
    else out += c == '\n' ? ' ' : c;
  }
  return out;
}

}  // namespace

std::string default_text(const PropertyDecl& p) {
  switch (p.type) {
    case USPH_PROP_VEC3:
      return fmt::format("[{}, {}, {}]", number(p.default_value[0]), number(p.default_value[1]), number(p.default_value[2]));
    case USPH_PROP_STRING: return fmt::format("\"{}\"", p.default_string);
    case USPH_PROP_BOOL: return p.default_value[0] != 0 ? "true" : "false";
    case USPH_PROP_ENUM: return fmt::format("\"{}\"", p.choices.at(std::size_t(p.default_value[0])));
    default: return number(p.default_value[0]);
  }
}

std::string plugins_text(const Registry& registry, const std::vector<std::filesystem::path>& searched) {
  std::string out;
  for (const auto& b : registry.behaviors()) {
    out += fmt::format("{} {}  — {}\n  plugin {} {} (ABI {}.{}) from {}\n", b->id, b->version, b->doc, b->plugin->name,
                       b->plugin->version, b->plugin->abi_major, b->plugin->abi_minor, b->plugin->file.string());
    if (b->min_set_particles > 1) out += fmt::format("  needs at least {} particles in each set it acts on\n", b->min_set_particles);
    if (!b->properties.empty()) out += "  properties:\n";
    for (const auto& p : b->properties)
      out += fmt::format("    {:<22} {:<6} default {:<16} {:<18} {:<8} blend {:<8} {}\n", p.name, to_string(p.type),
                         default_text(p), range_text(p), p.unit, to_string(p.blend), p.doc);
    if (!b->fields.empty()) out += "  fields:\n";
    for (const auto& f : b->fields)
      out += fmt::format("    {:<22} {:<6} initial {:<8} {:<8} {}\n", f.name, field_type_text(f), number(f.initial_value),
                         f.unit, f.doc);
    out += "  passes:\n";
    for (const auto& pass : b->passes)
      out += fmt::format("    {:<22} {}\n      {}\n", pass.name, pass_shape(pass), accesses_text(pass));
    if (!b->iterations.empty()) out += "  iterations:\n";
    for (const auto& it : b->iterations)
      out += fmt::format("    {:<22} repeats {}, {} reduction values, {} to {} rounds{}\n", it.name, fmt::join(it.passes, ", "),
                         it.reduction_count, it.min_rounds, it.max_rounds,
                         it.max_rounds_property.empty() ? "" : fmt::format(" (at most property {})", it.max_rounds_property));
    out += "\n";
  }
  if (registry.behaviors().empty()) out += "no behaviors found\n";
  out += "searched:\n";
  for (const auto& folder : searched) out += fmt::format("  {}\n", folder.string());
  if (!registry.failures().empty()) out += "refused:\n";
  for (const auto& f : registry.failures()) out += fmt::format("  {}: {}\n", f.file.string(), f.reason);
  return out;
}

nlohmann::json plugins_json(const Registry& registry, const std::vector<std::filesystem::path>& searched) {
  using nlohmann::json;
  json behaviors = json::array();
  for (const auto& b : registry.behaviors()) {
    json properties = json::array(), fields = json::array(), passes = json::array();
    for (const auto& p : b->properties) {
      json entry = {{"name", p.name}, {"type", to_string(p.type)}, {"blend", to_string(p.blend)},
                    {"unit", p.unit}, {"doc", p.doc}, {"default", json::parse(default_text(p))}};
      if (p.type != USPH_PROP_STRING && p.type != USPH_PROP_BOOL) entry["min"] = p.min_value, entry["max"] = p.max_value;
      if (p.type == USPH_PROP_ENUM) entry["choices"] = p.choices;
      properties.push_back(entry);
    }
    for (const auto& f : b->fields)
      fields.push_back({{"name", f.name}, {"type", to_string(f.type)}, {"components", f.components}, {"capacity", f.capacity},
                        {"transient", f.transient}, {"initial", f.initial_value}, {"unit", f.unit}, {"doc", f.doc}});
    for (const auto& pass : b->passes) {
      json accesses = json::array();
      for (const auto& a : pass.accesses) accesses.push_back({{"field", a.field}, {"access", to_string(a.access)}});
      passes.push_back({{"name", pass.name}, {"kind", to_string(pass.kind)}, {"stage", to_string(pass.stage)},
                        {"radius_factor", pass.radius_factor}, {"cluster_field", pass.cluster_field},
                        {"antisymmetric", (pass.flags & USPH_PASS_ANTISYMMETRIC) != 0},
                        {"weight_linear", (pass.flags & USPH_PASS_WEIGHT_LINEAR) != 0}, {"cell_batches", (pass.flags & USPH_PASS_CELL_BATCHES) != 0}, {"doc", pass.doc},
                        {"fields", accesses}});
    }
    behaviors.push_back({{"id", b->id}, {"version", b->version}, {"doc", b->doc},
                         {"plugin", {{"name", b->plugin->name}, {"version", b->plugin->version},
                                     {"file", b->plugin->file.string()},
                                     {"abi", fmt::format("{}.{}", b->plugin->abi_major, b->plugin->abi_minor)}}},
                         {"properties", properties}, {"fields", fields}, {"passes", passes},
                         {"min_set_particles", b->min_set_particles}});
  }
  json refused = json::array();
  for (const auto& f : registry.failures()) refused.push_back({{"file", f.file.string()}, {"reason", f.reason}});
  json folders = json::array();
  for (const auto& folder : searched) folders.push_back(folder.string());
  return {{"behaviors", behaviors}, {"refused", refused}, {"searched", folders}};
}

// Only names and versions, never a path: the page is the same wherever the plugins were built.
std::string plugins_markdown(const Registry& registry) {
  std::string out =
      "# Behavior reference\n\nGenerated by `usph plugins --markdown` from the plugins' own declarations; "
      "do not edit.\n\n";
  for (const auto& b : registry.behaviors()) out += fmt::format("- [{}](#{}) — {}\n", b->id, b->id, cell(b->doc));
  for (const auto& b : registry.behaviors()) {
    out += fmt::format("\n## {}\n\n{}\n\nVersion {}, plugin `{}` {} (`{}`, ABI {}.{}).", b->id, b->doc, b->version,
                       b->plugin->name, b->plugin->version, b->plugin->file.filename().string(), b->plugin->abi_major,
                       b->plugin->abi_minor);
    if (b->time_step_bound && b->time_step_fields.empty()) out += " Bounds the time step.";
    if (!b->time_step_fields.empty())
      out += fmt::format(" Bounds the time step, reading {}.", fmt::join(b->time_step_fields, ", "));
    if (b->min_set_particles > 1) out += fmt::format(" Needs at least {} particles in each set it acts on.", b->min_set_particles);
    if (b->confines) out += " Keeps particles inside a box, which emitters must lie in or aim at.";
    if (b->source) out += " Creates particles at a place, refused before the run when outside every wall and aimed at none.";
    out += "\n";
    if (!b->properties.empty()) {
      out += "\n### Properties\n\n| name | type | default | range | unit | blend | description |\n|---|---|---|---|---|---|---|\n";
      for (const auto& p : b->properties)
        out += fmt::format("| `{}` | {} | `{}` | {} | {} | {} | {} |\n", p.name, to_string(p.type), cell(default_text(p)),
                           cell(range_text(p)), cell(p.unit), to_string(p.blend), cell(p.doc));
    }
    if (!b->fields.empty()) {
      out += "\n### Fields it adds\n\n| name | type | initial | unit | description |\n|---|---|---|---|---|\n";
      for (const auto& f : b->fields)
        out += fmt::format("| `{}` | {} | {} | {} | {} |\n", f.name, field_type_text(f), number(f.initial_value),
                           cell(f.unit), cell(f.doc));
    }
    out += "\n### Passes\n\n| pass | kind, stage | fields | description |\n|---|---|---|---|\n";
    for (const auto& pass : b->passes)
      out += fmt::format("| `{}` | {} | {} | {} |\n", pass.name, pass_shape(pass), accesses_text(pass), cell(pass.doc));
  }
  return out;
}

}  // namespace usph::engine
