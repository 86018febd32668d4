#include "bake/options.h"

#include <cmath>
#include <cstdlib>
#include <sstream>

#include "core/error.h"
#include "fit/spring_fit.h"

namespace pinnbake::bake {

using nlohmann::json;

const char* to_string(Method m) {
  switch (m) {
    case Method::spring: return "spring";
    case Method::resample: return "resample";
    case Method::rope: return "rope";
  }
  return "?";
}
const char* to_string(RopeOutput o) { return o == RopeOutput::rotation ? "rotation" : "translation"; }
const char* to_string(OutputMode m) { return m == OutputMode::linear ? "linear" : "cubic"; }
const char* to_string(VelocityKeys v) {
  switch (v) {
    case VelocityKeys::auto_: return "auto";
    case VelocityKeys::on: return "on";
    case VelocityKeys::off: return "off";
  }
  return "?";
}

namespace {

// Thrown inside a setter; apply_setting() prefixes where and key.
struct BadValue {
  std::string reason;
};

std::string fmt(double v) {
  std::ostringstream s;
  s.precision(15);
  s << v;
  return s.str();
}

double number(const json& v, double lo, double hi, bool lo_open = false) {
  if (!v.is_number()) throw BadValue{"expected a number, got " + v.dump()};
  const double x = v.get<double>();
  const bool above = lo_open ? x > lo : x >= lo;
  if (!std::isfinite(x) || !above || x > hi)
    throw BadValue{fmt(x) + " is out of range " + (lo_open ? "(" : "[") + fmt(lo) + ", " + fmt(hi) + "]"};
  return x;
}

int integer(const json& v, double lo, double hi) {
  const double x = number(v, lo, hi);
  if (x != std::floor(x)) throw BadValue{"expected an integer, got " + v.dump()};
  return static_cast<int>(x);
}

bool boolean(const json& v) {
  if (!v.is_boolean()) throw BadValue{"expected on/off (true/false), got " + v.dump()};
  return v.get<bool>();
}

template <class E>
E choice(const json& v, std::initializer_list<std::pair<const char*, E>> options) {
  std::string names;
  if (v.is_string())
    for (const auto& [name, value] : options)
      if (v.get<std::string>() == name) return value;
  for (const auto& o : options) names += std::string(names.empty() ? "" : "|") + o.first;
  throw BadValue{"expected " + names + ", got " + v.dump()};
}

std::array<double, 3> vec3(const json& v) {
  if (!v.is_array() || v.size() != 3) throw BadValue{"expected X,Y,Z, got " + v.dump()};
  std::array<double, 3> out{};
  for (int i = 0; i < 3; ++i) out[i] = number(v[i], -1e12, 1e12);
  return out;
}

std::string show_vec3(const std::array<double, 3>& a) { return fmt(a[0]) + "," + fmt(a[1]) + "," + fmt(a[2]); }

// Value limits. Wider than any sensible scene, narrow enough that nothing overflows in the fit.
constexpr double kMaxFps = 1000;           // 1/s
constexpr double kMaxPhysical = 1e12;      // any mass, stiffness, damping, length
constexpr double kMaxWeight = 1e6;         // loss weights
constexpr int kMaxWidth = 256;
constexpr int kMaxHidden = 16;
constexpr int kMaxIterations = 1000000;
constexpr double kMaxSeed = 9007199254740992.0;  // 2^53: every seed is exact in JSON

std::vector<SettingSpec> make_specs() {
  std::vector<SettingSpec> s;
  auto add = [&](std::string name, std::string value, std::string range, std::string help,
                 std::function<void(NodeSettings&, const json&)> set, std::function<std::string(const NodeSettings&)> show) {
    s.push_back({std::move(name), std::move(value), std::move(range), std::move(help), std::move(set), std::move(show)});
  };
  add("method", "spring|resample|rope", "",
      "spring: fit a spring PINN; resample: evaluate the original curve; rope: the node is the top of a chain",
      [](NodeSettings& n, const json& v) {
        n.method = choice<Method>(v, {{"spring", Method::spring}, {"resample", Method::resample}, {"rope", Method::rope}});
      },
      [](const NodeSettings& n) { return std::string(to_string(n.method)); });
  add("keys", "exact|soft", "", "exact: every key holds by construction; soft: keys are a penalty (thesis)",
      [](NodeSettings& n, const json& v) { n.fit.keys = choice<fit::KeyMode>(v, {{"exact", fit::KeyMode::exact}, {"soft", fit::KeyMode::soft}}); },
      [](const NodeSettings& n) { return std::string(fit::to_string(n.fit.keys)); });
  add("output", "linear|cubic", "", "linear: samples at --fps; cubic: CUBICSPLINE with exact tangents within --tolerance",
      [](NodeSettings& n, const json& v) { n.output = choice<OutputMode>(v, {{"linear", OutputMode::linear}, {"cubic", OutputMode::cubic}}); },
      [](const NodeSettings& n) { return std::string(to_string(n.output)); });
  add("fps", "N", "(0, 1000]", "samples per second of linear output; key times are always included",
      [](NodeSettings& n, const json& v) { n.fps = number(v, 0, kMaxFps, true); },
      [](const NodeSettings& n) { return fmt(n.fps); });
  add("tolerance", "X", "(0, 1e12]", "scene units: max distance of cubic output from the fitted curve",
      [](NodeSettings& n, const json& v) { n.tolerance = number(v, 0, kMaxPhysical, true); },
      [](const NodeSettings& n) { return fmt(n.tolerance); });
  add("key-tolerance", "X", "[0, 1e12]", "scene units: a written key further off counts as missed (--strict fails)",
      [](NodeSettings& n, const json& v) { n.key_tolerance = number(v, 0, kMaxPhysical); },
      [](const NodeSettings& n) { return fmt(n.key_tolerance); });
  add("velocity-keys", "auto|on|off", "", "CUBICSPLINE tangents as velocity keys (auto: when the track is CUBICSPLINE)",
      [](NodeSettings& n, const json& v) {
        n.velocity_keys = choice<VelocityKeys>(v, {{"auto", VelocityKeys::auto_}, {"on", VelocityKeys::on}, {"off", VelocityKeys::off}});
      },
      [](const NodeSettings& n) { return std::string(to_string(n.velocity_keys)); });
  add("collocation", "N", "[1, " + std::to_string(fit::kMaxCollocation) + "]",
      "physics points over the clip (raised to " + std::to_string(fit::kCollocationPerInterval) + " per key interval)",
      [](NodeSettings& n, const json& v) { n.fit.collocation = integer(v, 1, fit::kMaxCollocation); },
      [](const NodeSettings& n) { return std::to_string(n.fit.collocation); });
  add("w-momentum", "X", "[0, 1e6]", "weight of the momentum residual L_m (eq. 5)",
      [](NodeSettings& n, const json& v) { n.fit.w_momentum = number(v, 0, kMaxWeight); },
      [](const NodeSettings& n) { return fmt(n.fit.w_momentum); });
  add("w-energy", "X", "[0, 1e6]", "weight of the energy residual L_e (eq. 12)",
      [](NodeSettings& n, const json& v) { n.fit.w_energy = number(v, 0, kMaxWeight); },
      [](const NodeSettings& n) { return fmt(n.fit.w_energy); });
  add("w-keys", "X", "[0, 1e6]", "weight of the key loss L_b in soft mode (eq. 13)",
      [](NodeSettings& n, const json& v) { n.fit.w_keys = number(v, 0, kMaxWeight); },
      [](const NodeSettings& n) { return fmt(n.fit.w_keys); });
  add("mass", "KG", "(0, 1e12]", "mass m; motion only identifies k/m, m scales the reported k and energy",
      [](NodeSettings& n, const json& v) { n.fit.mass = number(v, 0, kMaxPhysical, true); },
      [](const NodeSettings& n) { return fmt(n.fit.mass); });
  add("stiffness", "auto|N_PER_M", "(0, 1e12]", "spring constant k; auto: classical estimate from the keys",
      [](NodeSettings& n, const json& v) {
        if (v.is_string() && v.get<std::string>() == "auto") n.fit.stiffness.reset();
        else if (v.is_number()) n.fit.stiffness = number(v, 0, kMaxPhysical, true);
        else throw BadValue{"expected auto or a number, got " + v.dump()};
      },
      [](const NodeSettings& n) { return n.fit.stiffness ? fmt(*n.fit.stiffness) : std::string("auto"); });
  add("learn-stiffness", "on|off", "", "train k/m together with the network",
      [](NodeSettings& n, const json& v) { n.fit.learn_stiffness = boolean(v); },
      [](const NodeSettings& n) { return std::string(n.fit.learn_stiffness ? "on" : "off"); });
  add("damping", "NS_PER_M", "[0, 1e12]", "damping c (initial value when learned)",
      [](NodeSettings& n, const json& v) { n.fit.damping = number(v, 0, kMaxPhysical); },
      [](const NodeSettings& n) { return fmt(n.fit.damping); });
  add("learn-damping", "on|off", "", "train the damping (initialised from the keys when --damping is 0)",
      [](NodeSettings& n, const json& v) { n.fit.learn_damping = boolean(v); },
      [](const NodeSettings& n) { return std::string(n.fit.learn_damping ? "on" : "off"); });
  add("gravity", "X,Y,Z", "", "gravity g in the parent space, scene units/s^2 (glTF is Y-up: 0,-9.81,0)",
      [](NodeSettings& n, const json& v) { n.fit.gravity = vec3(v); },
      [](const NodeSettings& n) { return show_vec3(n.fit.gravity); });
  add("anchor", "parent|learned|X,Y,Z|node:NAME", "",
      "spring anchor: the parent's origin, a learned point, a point in the parent space, or a node's rest position",
      [](NodeSettings& n, const json& v) {
        n.anchor_node.clear();
        if (v.is_array()) {
          n.fit.anchor = vec3(v);
          n.fit.anchor_mode = fit::AnchorMode::point;
          return;
        }
        const std::string text = v.is_string() ? v.get<std::string>() : "";
        if (text == "parent") {
          n.fit.anchor_mode = fit::AnchorMode::parent_origin;
          n.fit.anchor = {0, 0, 0};
        } else if (text == "learned") {
          n.fit.anchor_mode = fit::AnchorMode::learned;
        } else if (text.rfind("node:", 0) == 0 && text.size() > 5) {
          n.anchor_node = text.substr(5);
          n.fit.anchor_mode = fit::AnchorMode::point;
        } else {
          throw BadValue{"expected parent, learned, X,Y,Z or node:NAME, got " + v.dump()};
        }
      },
      [](const NodeSettings& n) {
        if (!n.anchor_node.empty()) return "node:" + n.anchor_node;
        switch (n.fit.anchor_mode) {
          case fit::AnchorMode::parent_origin: return std::string("parent");
          case fit::AnchorMode::learned: return std::string("learned");
          case fit::AnchorMode::point: return show_vec3(n.fit.anchor);
        }
        return std::string("?");
      });
  add("rest-length", "X", "[0, 1e12]", "spring rest length L0, scene units",
      [](NodeSettings& n, const json& v) { n.fit.rest_length = number(v, 0, kMaxPhysical); },
      [](const NodeSettings& n) { return fmt(n.fit.rest_length); });
  add("energy", "auto|J", "[-1e12, 1e12]", "total energy H for L_e; auto: from a key with position and velocity",
      [](NodeSettings& n, const json& v) {
        if (v.is_string() && v.get<std::string>() == "auto") n.fit.energy.reset();
        else if (v.is_number()) n.fit.energy = number(v, -kMaxPhysical, kMaxPhysical);
        else throw BadValue{"expected auto or a number, got " + v.dump()};
      },
      [](const NodeSettings& n) { return n.fit.energy ? fmt(*n.fit.energy) : std::string("auto"); });
  add("width", "N", "[1, 256]", "neurons per hidden layer",
      [](NodeSettings& n, const json& v) { n.fit.network.width = integer(v, 1, kMaxWidth); },
      [](const NodeSettings& n) { return std::to_string(n.fit.network.width); });
  add("hidden-layers", "N", "[1, 16]", "tanh hidden layers (thesis: 5, i.e. Linear(1,16) + four Linear(16,16))",
      [](NodeSettings& n, const json& v) { n.fit.network.hidden_layers = integer(v, 1, kMaxHidden); },
      [](const NodeSettings& n) { return std::to_string(n.fit.network.hidden_layers); });
  add("seed", "N", "[0, 2^53]", "weight initialisation seed (same seed: same bytes)",
      [](NodeSettings& n, const json& v) {
        const double x = number(v, 0, kMaxSeed);
        if (x != std::floor(x)) throw BadValue{"expected an integer, got " + v.dump()};
        n.fit.seed = static_cast<std::uint64_t>(x);
      },
      [](const NodeSettings& n) { return std::to_string(n.fit.seed); });
  add("adam-iterations", "N", "[0, 1e6]", "Adam iterations before L-BFGS",
      [](NodeSettings& n, const json& v) { n.fit.adam_iterations = integer(v, 0, kMaxIterations); },
      [](const NodeSettings& n) { return std::to_string(n.fit.adam_iterations); });
  add("adam-lr", "X", "(0, 1]", "Adam learning rate",
      [](NodeSettings& n, const json& v) { n.fit.adam_learning_rate = number(v, 0, 1, true); },
      [](const NodeSettings& n) { return fmt(n.fit.adam_learning_rate); });
  add("lbfgs-iterations", "N", "[0, 1e6]", "L-BFGS iteration cap",
      [](NodeSettings& n, const json& v) { n.fit.lbfgs_iterations = integer(v, 0, kMaxIterations); },
      [](const NodeSettings& n) { return std::to_string(n.fit.lbfgs_iterations); });
  add("lbfgs-tolerance", "X", "[0, 1]", "L-BFGS stops when the relative loss change stays below this",
      [](NodeSettings& n, const json& v) { n.fit.lbfgs_tolerance = number(v, 0, 1); },
      [](const NodeSettings& n) { return fmt(n.fit.lbfgs_tolerance); });
  add("lbfgs-history", "N", "[1, 100]", "L-BFGS memory (correction pairs)",
      [](NodeSettings& n, const json& v) { n.fit.lbfgs_history = integer(v, 1, 100); },
      [](const NodeSettings& n) { return std::to_string(n.fit.lbfgs_history); });
  add("convergence", "X", "[0, 1]",
      "stop training when the curve moves less than this fraction of its extent per 20 iterations (0: never)",
      [](NodeSettings& n, const json& v) { n.fit.convergence = number(v, 0, 1); },
      [](const NodeSettings& n) { return fmt(n.fit.convergence); });
  add("rope-end", "NAME", "", "rope: the chain's last node, followed where a node has several children (\"\": stop there)",
      [](NodeSettings& n, const json& v) {
        if (!v.is_string()) throw BadValue{"expected a node name, got " + v.dump()};
        n.rope_end = v.get<std::string>();
      },
      [](const NodeSettings& n) { return n.rope_end; });
  add("rope-output", "rotation|translation", "",
      "rope: per chain node its local rotation (bones swing along the rope, lengths kept) or its translation",
      [](NodeSettings& n, const json& v) {
        n.rope_output = choice<RopeOutput>(v, {{"rotation", RopeOutput::rotation}, {"translation", RopeOutput::translation}});
      },
      [](const NodeSettings& n) { return std::string(to_string(n.rope_output)); });
  add("wave-speed", "inextensible|M_PER_S", "(0, 1e12]",
      "rope: wave speed c = sqrt(tension per unit strain / line density); stretch under its own weight ~ g L / c^2",
      [](NodeSettings& n, const json& v) {
        if (v.is_string() && v.get<std::string>() == "inextensible") {
          n.rope.inextensible = true;
        } else {
          n.rope.wave_speed = number(v, 0, kMaxPhysical, true);
          n.rope.inextensible = false;
        }
      },
      [](const NodeSettings& n) { return n.rope.inextensible ? std::string("inextensible") : fmt(n.rope.wave_speed); });
  add("rope-damping", "PER_S", "[0, 1e12]", "rope: damping gamma (1/s); below ~0.5/s a rope is chaotic (README, limits)",
      [](NodeSettings& n, const json& v) { n.rope.damping = number(v, 0, kMaxPhysical); },
      [](const NodeSettings& n) { return fmt(n.rope.damping); });
  add("rope-gravity", "X,Y,Z", "", "rope: gravity in world space, scene units/s^2",
      [](NodeSettings& n, const json& v) { n.rope.gravity = vec3(v); },
      [](const NodeSettings& n) { return show_vec3(n.rope.gravity); });
  add("rope-window", "S", "(0, 1e12]", "rope: training window, s (the clip is split into equal windows ending at key times)",
      [](NodeSettings& n, const json& v) { n.rope.window = number(v, 0, kMaxPhysical, true); },
      [](const NodeSettings& n) { return fmt(n.rope.window); });
  add("rope-points", "N", "[4, " + std::to_string(fit::kMaxCollocation) + "]", "rope: collocation points per window",
      [](NodeSettings& n, const json& v) { n.rope.points = integer(v, 4, fit::kMaxCollocation); },
      [](const NodeSettings& n) { return std::to_string(n.rope.points); });
  return s;
}

bool is_number_text(const std::string& t, double* out) {
  if (t.empty()) return false;
  char* end = nullptr;
  const double v = std::strtod(t.c_str(), &end);
  if (end != t.c_str() + t.size()) return false;
  *out = v;
  return true;
}

}  // namespace

const std::vector<SettingSpec>& setting_specs() {
  static const std::vector<SettingSpec> specs = make_specs();
  return specs;
}

const SettingSpec* find_setting(const std::string& name) {
  for (const SettingSpec& s : setting_specs())
    if (s.name == name) return &s;
  return nullptr;
}

void apply_setting(NodeSettings& s, const std::string& key, const json& value, const std::string& where) {
  const SettingSpec* spec = find_setting(key);
  if (!spec) fail(Exit::usage, where + ": unknown setting '" + key + "'");
  try {
    spec->set(s, value);
  } catch (const BadValue& e) {
    // "--fps: 0 is out of range", but "cfg.json: defaults: fps: 0 is out of range"
    fail(Exit::usage, where + ": " + (where == "--" + key ? "" : key + ": ") + e.reason);
  }
}

json cli_value(const std::string& text) {
  double x = 0;
  if (is_number_text(text, &x)) return x;
  if (text == "on" || text == "true" || text == "yes") return true;
  if (text == "off" || text == "false" || text == "no") return false;
  if (text.find(',') != std::string::npos) {
    json list = json::array();
    std::stringstream ss(text);
    std::string part;
    while (std::getline(ss, part, ',')) {
      if (!is_number_text(part, &x)) return text;  // not a number list: let the setter complain
      list.push_back(x);
    }
    if (!text.empty() && text.back() == ',') return text;
    return list;
  }
  return text;
}

void check_settings(const NodeSettings& s, const std::string& where) {
  try {
    fit::check_settings(s.fit);
  } catch (const Error& e) {
    fail(e.code(), where + ": " + e.what());
  }
  if (s.fit.keys == fit::KeyMode::soft && s.fit.w_keys == 0)
    fail(Exit::usage, where + ": w-keys cannot be 0 in soft mode (keys would be ignored)");
  if (s.method == Method::rope) {
    try {
      fit::check_rope_settings(s.rope);
    } catch (const Error& e) {
      fail(e.code(), where + ": " + e.what());
    }
    if (s.fit.lbfgs_iterations == 0) fail(Exit::usage, where + ": lbfgs-iterations cannot be 0 for the rope");
  }
  if (s.fit.adam_iterations == 0 && s.fit.lbfgs_iterations == 0 && s.method == Method::spring)
    fail(Exit::usage, where + ": adam-iterations and lbfgs-iterations cannot both be 0");
}

json settings_json(const NodeSettings& s) {
  json out = json::object();
  for (const SettingSpec& spec : setting_specs()) out[spec.name] = spec.show(s);
  return out;
}

Shard parse_shard(const std::string& text) {
  const auto slash = text.find('/');
  double i = 0, n = 0;
  if (slash == std::string::npos || !is_number_text(text.substr(0, slash), &i) ||
      !is_number_text(text.substr(slash + 1), &n) || i != std::floor(i) || n != std::floor(n) || n < 1 ||
      n > kMaxShards || i < 0 || i >= n)
    fail(Exit::usage, "--shard: expected I/N with 0 <= I < N <= " + std::to_string(kMaxShards) + ", got '" + text + "'");
  return {static_cast<int>(i), static_cast<int>(n)};
}

std::string settings_markdown() {
  const NodeSettings defaults;
  std::string out = "| setting | value | default | range | meaning |\n|---|---|---|---|---|\n";
  auto cell = [](std::string text) {  // a '|' inside a GitHub table cell must be escaped, even in code
    for (size_t at = text.find('|'); at != std::string::npos; at = text.find('|', at + 2)) text.insert(at, "\\");
    return text;
  };
  for (const SettingSpec& s : setting_specs())
    out += "| `--" + s.name + "` | `" + cell(s.value) + "` | `" + cell(s.show(defaults)) + "` | " + s.range + " | " +
           cell(s.help) + " |\n";
  return out;
}

}  // namespace pinnbake::bake
