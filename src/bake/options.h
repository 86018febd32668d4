// Every bake option, its default, range and help, in ONE table. The CLI (tools/pinnbake.cpp) registers its
// options and its grouped `bake --help` from it, the config-file and node-extras readers (bake/config.h)
// parse with it, and `pinnbake options` prints docs/cli.md's table from it: a default or a range is written
// nowhere else.
//
// Two kinds of settings:
//   NodeSettings  - may differ per node: CLI > node extras.pinnbake > config "nodes" glob > config
//                   "defaults" > built-in. Keys are the long CLI names without "--" (e.g. "key-tolerance").
//   BakeOptions   - per run (paths, jobs, shard, strictness); CLI only.
#pragma once

#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "fit/rope_fit.h"
#include "fit/settings.h"

namespace pinnbake::bake {

enum class Method { spring, resample, rope };
// True for the physics models (trained networks), false for the original curve resampled.
inline bool is_physics(Method m) { return m != Method::resample; }
enum class OutputMode { linear, cubic };
enum class VelocityKeys { auto_, on, off };
enum class StepMode { keep, bake };  // keep: a STEP track passes through bit-identical
// What the rope writes per chain node: its local rotation (bones swing along the rope, lengths kept) or
// its local translation.
enum class RopeOutput { rotation, translation };
const char* to_string(Method);
const char* to_string(OutputMode);
const char* to_string(VelocityKeys);
const char* to_string(StepMode);
const char* to_string(RopeOutput);

// --max-deviation's default: between what the physical motions of the tests move from their original
// (LINEAR) curves - the most, a spring keyed 5 times over 4 s whose keys' straight lines miss it by 77 % of
// its amplitude - and what a spin between two keys does (a lid keyed 180 degrees apart spun by a whole
// turn: 99 % of its extent). tests/tools/cli_bake_test.cpp (MaxDeviation...) measures both ends.
constexpr double kDefaultMaxDeviation = 0.75;

struct NodeSettings {
  Method method = Method::spring;
  OutputMode output = OutputMode::linear;
  double fps = 60;                 // samples per second of LINEAR output (key times always included)
  double tolerance = 1e-4;         // scene units: max distance of CUBICSPLINE output from the network
  double key_tolerance = 1e-4;     // scene units: a written key further off is "missed-keys"
  // Fraction of a track's extent (bake/sample.h Deviation): a fitted curve further from the original
  // anywhere between the keys is "implausible" and the original is kept.
  double max_deviation = kDefaultMaxDeviation;
  VelocityKeys velocity_keys = VelocityKeys::auto_;
  StepMode step = StepMode::keep;
  std::string anchor_node;         // non-empty: anchor at this node's rest position (fit.anchor_mode = point)
  fit::FitSettings fit;
  // --method rope: the node is the top of a chain (bake/rope.h).
  std::string rope_end;            // non-empty: the chain follows this descendant where a node has several children
  RopeOutput rope_output = RopeOutput::rotation;
  // On a VRM spring's first joint: bake the spring as a rope without --nodes or --method (auto), or leave
  // it to the VRM viewer unless named as a rope (off).
  bool vrm_springs = true;
  fit::RopeSettings rope;          // physics and windows (seed, iterations and diagnostics come from `fit`)
  // Per-run limits (CostLimits), copied in by cap_settings like fit.max_seconds: no node sets them.
  double max_chain_seconds = 600;
  double max_rope_windows = 10000;
};

// An interval of allowed values. The value check and every text that shows it (help, docs/cli.md table,
// error messages) use the same object, so they cannot disagree.
struct Range {
  double lo = 0, hi = 0;
  bool lo_open = false;  // (lo, hi]: lo itself is excluded
  bool contains(double x) const { return (lo_open ? x > lo : x >= lo) && x <= hi; }  // false for NaN
  std::string text() const;  // "(0, 1e12]", "[0, 2^53]", "[1, 1024]"
};

constexpr double kMaxSeed = 9007199254740992.0;  // 2^53: every seed is exact in JSON

// One settable key of NodeSettings.
struct SettingSpec {
  std::string name;     // CLI long name without "--", config / extras key
  std::string value;    // value syntax for the help text: "N", "X", "X,Y,Z", "exact|soft", ...
  std::string group;    // `bake --help` group: one of the kSettingGroups
  std::optional<Range> range;  // every number in the value (each of X,Y,Z) must lie in it; none for choices
  std::string help;
  // Parses a value given as a JSON value (config, extras) or a CLI string (converted by the parser).
  std::function<void(NodeSettings&, const nlohmann::json&)> set;
  std::function<std::string(const NodeSettings&)> show;  // the current value in CLI syntax
};
const std::vector<SettingSpec>& setting_specs();
// The groups settings fall in, in `bake --help` order (the CLI puts its per-run groups around them).
inline const std::vector<std::string> kSettingGroups{"Model", "Keys", "Training", "Output sampling"};
const SettingSpec* find_setting(const std::string& name);

// Applies `value` to `key` after checking it against the spec's range; throws Error(usage) "WHERE: KEY: reason" naming the source (e.g.
// "--fps", "config.json: nodes.Arm*", "scene.gltf: nodes[3].extras.pinnbake").
void apply_setting(NodeSettings& s, const std::string& key, const nlohmann::json& value, const std::string& where);
// CLI strings: numbers, booleans (on/off/true/false/1/0), lists ("0,-9.81,0") become JSON first.
nlohmann::json cli_value(const std::string& text);

// Settings checked together after all layers are applied (ranges that depend on each other).
void check_settings(const NodeSettings& s, const std::string& where);

// The settings a node used, as JSON in CLI syntax (report.json "settings").
nlohmann::json settings_json(const NodeSettings& s);

struct Shard {
  int index = 0, count = 1;  // bake the inputs i with i % count == index
};

// Bounds on what one input may cost, per run (CLI only): a pipeline baking files it did not write sets them.
// Node extras and config files cannot raise a node's network or iteration caps above them (the values
// are lowered, with a warning); a command-line setting above them is a usage error.
struct CostLimits {
  long long max_samples = 1000000;        // output samples (keys) per track
  long long max_file_samples = 10000000;  // output samples per input file, all tracks together
  double fit_seconds = fit::FitSettings{}.max_seconds;  // wall clock per fit (fit::FitSettings::max_seconds)
  // A rope or spring-bone chain is integrated over its whole clip and trained window by window, so its
  // time and memory grow with the clip and with clip / --rope-window (each window is a fit that keeps its
  // tables until the chain is sampled).
  double max_chain_seconds = NodeSettings{}.max_chain_seconds;  // s, a chain's clip
  double max_rope_windows = NodeSettings{}.max_rope_windows;    // windows per chain
  int max_width = 64;
  int max_layers = 8;
  int max_iterations = 10000;  // Adam and L-BFGS, each
  // --html: a glTF whose GLB form is larger than this is linked from the page instead of embedded (base64
  // grows it by a third; the page's own three.js is about 0.6 MB).
  long long html_embed_bytes = 4 << 20;
};

// One per-run limit: CLI name (without "--"), value syntax, range (the check, the help text and docs/cli.md
// table all show this one object), meaning.
struct LimitSpec {
  std::string name, value;
  Range range;
  bool whole = true;  // integers only
  std::string help;
  std::function<void(CostLimits&, double)> store;  // a value already checked against `range`
  std::function<std::string(const CostLimits&)> show;
  // Parses and range-checks a CLI string, then stores it; Error(usage) naming the option.
  void set(CostLimits& c, const std::string& text) const;
};
const std::vector<LimitSpec>& limit_specs();

// Lowers what `limits` caps in `s` (network size, iterations), one warning per lowered value naming
// `where`; sets the fit's wall-clock budget.
void cap_settings(NodeSettings& s, const CostLimits& limits, const std::string& where, std::vector<std::string>* warnings);
// Error(usage) when a command-line setting exceeds a cap.
void check_cli_caps(const std::map<std::string, nlohmann::json>& cli, const CostLimits& limits);

// Per-run options (CLI only).
struct BakeOptions {
  std::vector<std::string> inputs;
  std::string output;                // file (one input) or folder (several inputs, or ends in '/')
  std::vector<std::string> nodes;    // name globs or indices; empty: every node with a selected path track
  std::vector<std::string> paths{"translation"};  // which channel paths to bake
  std::string report;                // "" -> OUT.report.json
  std::string diagnostics;           // "" -> OUT.loss.exr
  bool no_diagnostics = false;
  std::string plots;                 // folder for SVG plots, "" none
  std::string html;                  // self-contained HTML page of the bake (bake/page.h), "" none
  std::string config;                // JSON config file
  int jobs = 0;                      // 0: all hardware threads
  Shard shard;
  bool strict = false;
  bool keep_original = false;
  bool embed = false;
  bool quiet = false;
  std::map<std::string, nlohmann::json> cli_settings;  // NodeSettings keys given on the command line
  CostLimits limits;
};

// Per-run option limits (shared by the CLI and its tests).
constexpr int kMaxJobs = 256;
inline constexpr Range kJobsRange{0, kMaxJobs};  // --jobs; 0: all hardware threads
constexpr int kMaxShards = 1 << 20;

// "I/N" -> Shard; throws Error(usage).
Shard parse_shard(const std::string& text);

// Markdown table of every setting with default and range (docs/cli.md, `pinnbake options`).
std::string settings_markdown();
// Markdown table of the input and cost limits with their defaults (docs/cli.md "Limits", `pinnbake options --limits`).
std::string limits_markdown();

}  // namespace pinnbake::bake
