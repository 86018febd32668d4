// Per-node settings from their three sources, merged in one fixed order:
//   command line  >  the node's extras.pinnbake  >  config "nodes" globs (file order, later wins)
//   >  config "defaults"  >  built-in (bake/options.h).
// A config file is JSON: {"defaults": {KEY: VALUE, ...}, "nodes": {"GLOB": {KEY: VALUE, ...}, ...}} with the
// keys of the CLI's per-node options. Unknown keys and bad values are errors naming the key and the source.
#pragma once

#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "bake/options.h"
#include "gltf/load.h"

namespace pinnbake::bake {

struct Config {
  std::string path;  // "" when there is no config file
  nlohmann::json defaults = nlohmann::json::object();
  std::vector<std::pair<std::string, nlohmann::json>> nodes;  // (glob, settings) in file order
};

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
