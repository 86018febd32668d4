#include "bake/config.h"

#include <fnmatch.h>

#include <algorithm>
#include <cmath>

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

std::string describe(const json& v) {
  const std::string d = v.dump();
  return d.size() > 40 ? d.substr(0, 37) + "..." : d;
}

Eigen::Vector3d vector3(const json& v, const std::string& where) {
  if (!v.is_array() || v.size() != 3 || !std::all_of(v.begin(), v.end(), [](const json& x) { return x.is_number() && std::isfinite(x.get<double>()); }))
    fail(Exit::bad_input, where + ": expected 3 finite numbers [x, y, z], got " + describe(v));
  return {v[0].get<double>(), v[1].get<double>(), v[2].get<double>()};
}

ConfigCollider parse_collider(const json& entry, const std::string& where) {
  if (!entry.is_object()) fail(Exit::bad_input, where + ": expected an object {\"node\": NAME, \"shape\": {...}}, got " + describe(entry));
  for (const auto& [key, value] : entry.items())
    if (key != "node" && key != "shape") fail(Exit::bad_input, where + ": unknown key '" + key + "' (expected \"node\" and \"shape\")");
  if (!entry.contains("node")) fail(Exit::bad_input, where + ": \"node\" is missing (the name of the node it is attached to)");
  if (!entry["node"].is_string() || entry["node"].get<std::string>().empty())
    fail(Exit::bad_input, where + ": node: expected a node's name, got " + describe(entry["node"]));
  if (!entry.contains("shape")) fail(Exit::bad_input, where + ": \"shape\" is missing ({\"sphere\": {...}} or {\"capsule\": {...}})");
  const json& shape = entry["shape"];
  if (!shape.is_object() || shape.size() != 1 || !(shape.contains("sphere") || shape.contains("capsule")))
    fail(Exit::bad_input, where + ": shape: expected exactly one of \"sphere\" or \"capsule\", got " + describe(shape));
  ConfigCollider c;
  c.where = where;
  c.node = entry["node"].get<std::string>();
  c.capsule = shape.contains("capsule");
  const std::string kind = c.capsule ? "capsule" : "sphere", at = where + ": shape." + kind;
  const json& body = shape[kind];
  if (!body.is_object()) fail(Exit::bad_input, at + ": expected an object, got " + describe(body));
  for (const auto& [key, value] : body.items())
    if (key != "offset" && key != "radius" && !(c.capsule && key == "tail"))
      fail(Exit::bad_input, at + ": unknown key '" + key + "' (expected \"offset\", " + (c.capsule ? "\"tail\", " : "") + "\"radius\")");
  if (body.contains("offset")) c.offset = vector3(body["offset"], at + ".offset");
  if (body.contains("tail")) c.tail = vector3(body["tail"], at + ".tail");
  if (!body.contains("radius")) fail(Exit::bad_input, at + ": \"radius\" is missing");
  const json& r = body["radius"];
  if (!r.is_number() || !(r.get<double>() > 0) || !std::isfinite(r.get<double>()))
    fail(Exit::bad_input, at + ".radius: expected a finite number > 0, got " + describe(r));
  c.radius = r.get<double>();
  return c;
}

}  // namespace

std::vector<ConfigCollider> parse_colliders(const json& value, const std::string& path) {
  if (!value.is_array()) fail(Exit::bad_input, path + ": colliders: expected an array of {\"node\", \"shape\"} objects, got " + describe(value));
  std::vector<ConfigCollider> out;
  for (std::size_t k = 0; k < value.size(); ++k) out.push_back(parse_collider(value[k], path + ": colliders[" + std::to_string(k) + "]"));
  return out;
}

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
  if (!doc.is_object()) fail(Exit::bad_input, path + ": expected a JSON object with \"defaults\", \"nodes\" and/or \"colliders\"");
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
    } else if (key == "colliders") {
      c.colliders = parse_colliders(plain(value), path);
    } else {
      fail(Exit::usage, path + ": unknown key '" + key + "' (expected \"defaults\", \"nodes\" or \"colliders\")");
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
