#include "bake/config.h"

#include <fnmatch.h>

#include <algorithm>

#include "bake/select.h"
#include "core/error.h"
#include "core/fs.h"

namespace pinnbake::bake {

using nlohmann::json;

namespace {

void apply_all(NodeSettings& s, const json& settings, const std::string& where) {
  for (const auto& [key, value] : settings.items()) apply_setting(s, key, value, where);
}

// Checks every key of a settings object without keeping the result, so a typo in a glob that matches
// no node of this file is still reported.
void check_object(const json& settings, const std::string& where) {
  if (!settings.is_object()) fail(Exit::bad_input, where + ": expected an object of settings");
  NodeSettings scratch;
  apply_all(scratch, settings, where);
}

}  // namespace

bool glob_match(const std::string& pattern, const std::string& name) {
  return fnmatch(pattern.c_str(), name.c_str(), 0) == 0;
}

Config load_config(const std::string& path) {
  Config c;
  c.path = path;
  const std::string text = read_file(path);
  nlohmann::ordered_json doc;  // ordered: "nodes" globs apply in file order
  try {
    doc = nlohmann::ordered_json::parse(text);
  } catch (const json::exception& e) {
    fail(Exit::bad_input, path + ": not valid JSON: " + e.what());
  }
  if (!doc.is_object()) fail(Exit::bad_input, path + ": expected a JSON object with \"defaults\" and/or \"nodes\"");
  auto plain = [](const nlohmann::ordered_json& v) { return json::parse(v.dump()); };
  for (const auto& [key, value] : doc.items()) {
    if (key == "defaults") {
      c.defaults = plain(value);
      check_object(c.defaults, path + ": defaults");
    } else if (key == "nodes") {
      if (!value.is_object()) fail(Exit::bad_input, path + ": nodes: expected an object {\"GLOB\": {settings}}");
      for (const auto& [glob, settings] : value.items()) {
        c.nodes.emplace_back(glob, plain(settings));
        check_object(c.nodes.back().second, path + ": nodes." + glob);
      }
    } else {
      fail(Exit::usage, path + ": unknown key '" + key + "' (expected \"defaults\" or \"nodes\")");
    }
  }
  return c;
}

namespace {

std::string extras_where(const gltf::Asset& asset, int node) {
  return asset.path + ": nodes[" + std::to_string(node) + "].extras.pinnbake";
}

}  // namespace

json node_extras(const gltf::Asset& asset, int node) {
  const tinygltf::Node& n = asset.model.nodes.at(static_cast<size_t>(node));
  if (!n.extras.IsObject() || !n.extras.Has("pinnbake")) return nullptr;
  json e = gltf::to_json(n.extras.Get("pinnbake"));
  if (!e.is_object()) fail(Exit::bad_input, extras_where(asset, node) + ": expected an object");
  return e;
}

bool node_sets(const Config& config, const gltf::Asset& asset, int node, const std::string& key) {
  // Read without node_extras' check: a node that is not baked may carry what it likes.
  const tinygltf::Node& n = asset.model.nodes.at(static_cast<size_t>(node));
  if (n.extras.IsObject() && n.extras.Has("pinnbake") && n.extras.Get("pinnbake").IsObject() && n.extras.Get("pinnbake").Has(key))
    return true;
  const std::string& name = n.name;
  return std::any_of(config.nodes.begin(), config.nodes.end(),
                     [&](const auto& entry) { return glob_match(entry.first, name) && entry.second.contains(key); });
}

NodeSettings resolve_settings(const Config& config, const gltf::Asset& asset, int node,
                              const std::map<std::string, json>& cli, const CostLimits& limits,
                              std::vector<std::string>* warnings) {
  NodeSettings s;
  const std::string& name = asset.model.nodes.at(static_cast<size_t>(node)).name;
  apply_all(s, config.defaults, config.path + ": defaults");
  for (const auto& [glob, settings] : config.nodes)
    if (glob_match(glob, name)) apply_all(s, settings, config.path + ": nodes." + glob);
  const json extras = node_extras(asset, node);
  if (!extras.is_null()) {
    try {
      apply_all(s, extras, extras_where(asset, node));
    } catch (const Error& e) {
      fail(Exit::bad_input, e.what());
    }
  }
  cap_settings(s, limits, asset.path + ": " + node_label(asset, node), warnings);
  for (const auto& [key, value] : cli) apply_setting(s, key, value, "--" + key);
  check_settings(s, asset.path + ": " + node_label(asset, node));
  return s;
}

}  // namespace pinnbake::bake
