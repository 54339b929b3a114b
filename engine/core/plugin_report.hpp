// What `usph plugins` prints: every behavior found, from its own declarations (so the docs
// cannot drift from the code), and every plugin that was refused, with the reason.
#pragma once

#include "registry.hpp"

#include <nlohmann/json.hpp>

#include <filesystem>
#include <string>
#include <vector>

namespace usph::engine {

std::string plugins_text(const Registry& registry, const std::vector<std::filesystem::path>& searched);
nlohmann::json plugins_json(const Registry& registry, const std::vector<std::filesystem::path>& searched);
// Reference pages, one section per behavior (docs/behaviors.md is generated with this).
std::string plugins_markdown(const Registry& registry);

// A property's default as written in a scene file ("1000", "[0, -9.81, 0]", "\"text\"").
std::string default_text(const PropertyDecl& p);

}  // namespace usph::engine
