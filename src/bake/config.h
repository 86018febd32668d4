// Per-node settings from their three sources, merged in one fixed order:
//   command line  >  the node's extras.pinnbake  >  config "nodes" globs (file order, later wins)
//   >  config "defaults"  >  built-in (bake/options.h).
// A config file is JSON: {"defaults": {KEY: VALUE, ...}, "nodes": {"GLOB": {KEY: VALUE, ...}, ...}} with the
// keys of the CLI's per-node options. Unknown keys and bad values are errors naming the key and the source.
// A third key, "colliders", lists spheres and capsules attached to nodes (by name) that every rope chain
// (--method rope) of a file is kept out of, as VRM's colliders keep a spring's (physics/spring_bone.h); the
// shape is VRM 1.0's: [{"node": NAME, "shape": {"sphere": {"offset": [x, y, z], "radius": r}}},
// {"node": NAME, "shape": {"capsule": {"offset": [..], "tail": [..], "radius": r}}}], offset and tail in the
// node's frame (default [0, 0, 0]). A bad entry is Error(bad_input) naming the file and the entry.
#pragma once

#include <Eigen/Core>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "bake/options.h"
#include "gltf/load.h"

namespace pinnbake::bake {

struct ConfigCollider {
  std::string node;  // the name of the node it is attached to
  bool capsule = false;
  Eigen::Vector3d offset = Eigen::Vector3d::Zero(), tail = Eigen::Vector3d::Zero();  // in the node's frame
  double radius = 0;
  std::string where;  // "FILE: colliders[k]"
};

struct Config {
  std::string path;  // "" when there is no config file
  nlohmann::json defaults = nlohmann::json::object();
  std::vector<std::pair<std::string, nlohmann::json>> nodes;  // (glob, settings) in file order
  std::vector<ConfigCollider> colliders;                      // in file order
};

// The config's "colliders" value (from the file at `path`), checked: each a single-reason check naming the
// entry, Error(bad_input).
std::vector<ConfigCollider> parse_colliders(const nlohmann::json& value, const std::string& path);

// Throws Error(bad_input) for unreadable JSON or a wrong shape, Error(usage) for unknown keys / bad values,
// Error(io) when the file cannot be read.
Config load_config(const std::string& path);

// shell-style glob: '*' any run, '?' one character, [abc] a class.
bool glob_match(const std::string& pattern, const std::string& name);

// The node's extras.pinnbake as JSON (null when absent). Throws Error(bad_input) when it is not an object.
nlohmann::json node_extras(const gltf::Asset& asset, int node);

// Whether the node's own sources set `key`: its extras.pinnbake, or a config "nodes" glob matching its name
// (not the config's defaults, not the command line).
bool node_sets(const Config& config, const gltf::Asset& asset, int node, const std::string& key);

// Merges every source for one node and checks the result. What the asset's extras get wrong is the input's
// fault: Error(bad_input). The file-borne layers (config, extras) are capped by `limits` before the command
// line applies (cap_settings; a warning per lowered value goes to `warnings`).
NodeSettings resolve_settings(const Config& config, const gltf::Asset& asset, int node,
                              const std::map<std::string, nlohmann::json>& cli, const CostLimits& limits = {},
                              std::vector<std::string>* warnings = nullptr);

}  // namespace pinnbake::bake
