#include "bake/options.h"

#include <cmath>
#include <cstdlib>
#include <sstream>

#include "core/error.h"
#include "fit/spring_fit.h"
#include "gltf/load.h"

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
const char* to_string(StepMode m) { return m == StepMode::keep ? "keep" : "bake"; }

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

// Type checks only: apply_setting() has checked every number against the spec's range already.
double number(const json& v) {
  if (!v.is_number()) throw BadValue{"expected a number, got " + v.dump()};
  return v.get<double>();
}

int integer(const json& v) {
  const double x = number(v);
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
  for (int i = 0; i < 3; ++i) out[i] = number(v[i]);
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
constexpr Range kPositive{0, kMaxPhysical, true};
constexpr Range kNonNegative{0, kMaxPhysical};
constexpr Range kCoordinate{-kMaxPhysical, kMaxPhysical};
constexpr Range kWeight{0, kMaxWeight};
constexpr Range kIterations{0, kMaxIterations};
constexpr Range kFraction{0, 1};

// "1e12" rather than "1000000000000", "2^53" rather than "9007199254740992": the bounds read as written.
std::string bound_text(double v) {
  if (v < 0) return "-" + bound_text(-v);
  int exponent = 0;
  if (v >= (1 << 20) && std::frexp(v, &exponent) == 0.5) return "2^" + std::to_string(exponent - 1);
  const int decade = static_cast<int>(std::lround(std::log10(v > 0 ? v : 1)));
  if (v >= 1e6 && std::pow(10.0, decade) == v) return "1e" + std::to_string(decade);
  return fmt(v);
}
// A given anchor quaternion further from unit length is a typo, not rounding (the glTF validator's bound).
constexpr double kUnitQuaternionTolerance = 0.00769;

std::vector<SettingSpec> make_specs() {
  std::vector<SettingSpec> s;
  auto add = [&](std::string name, std::string value, std::string group, std::optional<Range> range, std::string help,
                 std::function<void(NodeSettings&, const json&)> set, std::function<std::string(const NodeSettings&)> show) {
    s.push_back({std::move(name), std::move(value), std::move(group), range, std::move(help), std::move(set), std::move(show)});
  };
  const std::string model = kSettingGroups[0], keys = kSettingGroups[1], training = kSettingGroups[2],
                    sampling = kSettingGroups[3];
  add("method", "spring|resample|rope", model, std::nullopt,
      "spring: fit a spring PINN; resample: evaluate the original curve; rope: the node is the top of a chain",
      [](NodeSettings& n, const json& v) {
        n.method = choice<Method>(v, {{"spring", Method::spring}, {"resample", Method::resample}, {"rope", Method::rope}});
      },
      [](const NodeSettings& n) { return std::string(to_string(n.method)); });
  add("keys", "exact|soft", keys, std::nullopt, "exact: every key holds by construction; soft: keys are a penalty (thesis)",
      [](NodeSettings& n, const json& v) { n.fit.keys = choice<fit::KeyMode>(v, {{"exact", fit::KeyMode::exact}, {"soft", fit::KeyMode::soft}}); },
      [](const NodeSettings& n) { return std::string(fit::to_string(n.fit.keys)); });
  add("optimizer", "varpro|lbfgs|lm", training, std::nullopt,
      "varpro: variable projection (the output layer of seeded tanh features solved exactly, stiffness, damping and a learned anchor by Gauss-Newton) "
      "and lm: Levenberg-Marquardt over the --width x --hidden-layers network, both on Gauss-Legendre collocation, need exact keys and no rest "
      "length or energy term (else L-BFGS); lbfgs: L-BFGS on the mean loss; rope chains train their windows by Gauss-Newton "
      "on the output layer of the rope's least-squares form (varpro and lm), or with lbfgs by L-BFGS (docs/rope.md)",
      [](NodeSettings& n, const json& v) {
        n.fit.optimizer = choice<fit::Optimizer>(v, {{"varpro", fit::Optimizer::varpro}, {"lbfgs", fit::Optimizer::lbfgs}, {"lm", fit::Optimizer::lm}});
      },
      [](const NodeSettings& n) {
        return std::string(n.fit.optimizer == fit::Optimizer::lm ? "lm" : n.fit.optimizer == fit::Optimizer::lbfgs ? "lbfgs" : "varpro");
      });
  add("output", "linear|cubic", sampling, std::nullopt, "linear: samples at --fps; cubic: CUBICSPLINE with exact tangents within --tolerance",
      [](NodeSettings& n, const json& v) { n.output = choice<OutputMode>(v, {{"linear", OutputMode::linear}, {"cubic", OutputMode::cubic}}); },
      [](const NodeSettings& n) { return std::string(to_string(n.output)); });
  add("fps", "N", sampling, Range{0, kMaxFps, true}, "samples per second of linear output; key times are always included",
      [](NodeSettings& n, const json& v) { n.fps = number(v); },
      [](const NodeSettings& n) { return fmt(n.fps); });
  add("tolerance", "X", sampling, kPositive, "scene units (radians on rotation tracks): max distance of cubic output from the fitted curve",
      [](NodeSettings& n, const json& v) { n.tolerance = number(v); },
      [](const NodeSettings& n) { return fmt(n.tolerance); });
  add("key-tolerance", "X", keys, kNonNegative, "scene units (radians on rotation tracks): a written key further off counts as missed (--strict fails)",
      [](NodeSettings& n, const json& v) { n.key_tolerance = number(v); },
      [](const NodeSettings& n) { return fmt(n.key_tolerance); });
  add("max-deviation", "X", keys, kPositive,
      "fraction of a track's extent: a fitted curve further from the original between the keys is implausible, the original is kept (--strict fails)",
      [](NodeSettings& n, const json& v) { n.max_deviation = number(v); },
      [](const NodeSettings& n) { return fmt(n.max_deviation); });
  add("velocity-keys", "auto|on|off", keys, std::nullopt, "CUBICSPLINE tangents as velocity keys (auto: when the track is CUBICSPLINE)",
      [](NodeSettings& n, const json& v) {
        n.velocity_keys = choice<VelocityKeys>(v, {{"auto", VelocityKeys::auto_}, {"on", VelocityKeys::on}, {"off", VelocityKeys::off}});
      },
      [](const NodeSettings& n) { return std::string(to_string(n.velocity_keys)); });
  add("step", "keep|bake", sampling, std::nullopt, "STEP tracks: keep them bit-identical, or bake them with the method (resample stays STEP)",
      [](NodeSettings& n, const json& v) { n.step = choice<StepMode>(v, {{"keep", StepMode::keep}, {"bake", StepMode::bake}}); },
      [](const NodeSettings& n) { return std::string(to_string(n.step)); });
  add("collocation", "N", training, Range{1, fit::kMaxCollocation},
      "physics points over the clip: lbfgs spaces them evenly (raised to " + std::to_string(fit::kCollocationPerInterval) +
          " per key interval); varpro and lm place Gauss-Legendre nodes in each key interval, shared out by length, at least " +
          std::to_string(fit::kGaussPerInterval) + " per interval (varpro: and " + std::to_string(fit::kPointsPerFeature) + " per feature)",
      [](NodeSettings& n, const json& v) { n.fit.collocation = integer(v); },
      [](const NodeSettings& n) { return std::to_string(n.fit.collocation); });
  add("w-momentum", "X", training, kWeight, "weight of the momentum residual L_m (eq. 5)",
      [](NodeSettings& n, const json& v) { n.fit.w_momentum = number(v); },
      [](const NodeSettings& n) { return fmt(n.fit.w_momentum); });
  add("w-energy", "X", training, kWeight, "weight of the energy residual L_e (eq. 12)",
      [](NodeSettings& n, const json& v) { n.fit.w_energy = number(v); },
      [](const NodeSettings& n) { return fmt(n.fit.w_energy); });
  add("w-keys", "X", training, kWeight, "weight of the key loss L_b in soft mode (eq. 13)",
      [](NodeSettings& n, const json& v) { n.fit.w_keys = number(v); },
      [](const NodeSettings& n) { return fmt(n.fit.w_keys); });
  add("mass", "KG", model, kPositive, "mass m; motion only identifies k/m, m scales the reported k and energy",
      [](NodeSettings& n, const json& v) { n.fit.mass = number(v); },
      [](const NodeSettings& n) { return fmt(n.fit.mass); });
  add("stiffness", "auto|N_PER_M", model, kPositive, "spring constant k; auto: classical estimate from the keys",
      [](NodeSettings& n, const json& v) {
        if (v.is_string() && v.get<std::string>() == "auto") n.fit.stiffness.reset();
        else if (v.is_number()) n.fit.stiffness = number(v);
        else throw BadValue{"expected auto or a number, got " + v.dump()};
      },
      [](const NodeSettings& n) { return n.fit.stiffness ? fmt(*n.fit.stiffness) : std::string("auto"); });
  add("learn-stiffness", "on|off", model, std::nullopt, "train k/m together with the network",
      [](NodeSettings& n, const json& v) { n.fit.learn_stiffness = boolean(v); },
      [](const NodeSettings& n) { return std::string(n.fit.learn_stiffness ? "on" : "off"); });
  add("damping", "NS_PER_M", model, kNonNegative, "damping c (initial value when learned)",
      [](NodeSettings& n, const json& v) { n.fit.damping = number(v); },
      [](const NodeSettings& n) { return fmt(n.fit.damping); });
  add("learn-damping", "on|off", model, std::nullopt, "train the damping (initialised from the keys when --damping is 0)",
      [](NodeSettings& n, const json& v) { n.fit.learn_damping = boolean(v); },
      [](const NodeSettings& n) { return std::string(n.fit.learn_damping ? "on" : "off"); });
  add("gravity", "X,Y,Z", model, kCoordinate, "gravity g in the parent space, scene units/s^2 (glTF is Y-up: 0,-9.81,0)",
      [](NodeSettings& n, const json& v) { n.fit.gravity = vec3(v); },
      [](const NodeSettings& n) { return show_vec3(n.fit.gravity); });
  add("anchor", "parent|learned|X,Y,Z|node:NAME", model, kCoordinate,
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
  add("rest-length", "X", model, kNonNegative, "spring rest length L0, scene units",
      [](NodeSettings& n, const json& v) { n.fit.rest_length = number(v); },
      [](const NodeSettings& n) { return fmt(n.fit.rest_length); });
  add("energy", "auto|J", model, kCoordinate, "total energy H for L_e; auto: from a key with position and velocity",
      [](NodeSettings& n, const json& v) {
        if (v.is_string() && v.get<std::string>() == "auto") n.fit.energy.reset();
        else if (v.is_number()) n.fit.energy = number(v);
        else throw BadValue{"expected auto or a number, got " + v.dump()};
      },
      [](const NodeSettings& n) { return n.fit.energy ? fmt(*n.fit.energy) : std::string("auto"); });
  add("inertia", "KG_M2", model, kPositive,
      "rotation tracks: moment of inertia I; motion only identifies kappa/I, I scales the reported kappa and energy",
      [](NodeSettings& n, const json& v) { n.fit.torsion.inertia = number(v); },
      [](const NodeSettings& n) { return fmt(n.fit.torsion.inertia); });
  add("torsion-stiffness", "auto|N_M_PER_RAD", model, kPositive,
      "rotation tracks: torsion constant kappa; auto: classical estimate from the keys (learned with --learn-stiffness)",
      [](NodeSettings& n, const json& v) {
        if (v.is_string() && v.get<std::string>() == "auto") n.fit.torsion.stiffness.reset();
        else if (v.is_number()) n.fit.torsion.stiffness = number(v);
        else throw BadValue{"expected auto or a number, got " + v.dump()};
      },
      [](const NodeSettings& n) { return n.fit.torsion.stiffness ? fmt(*n.fit.torsion.stiffness) : std::string("auto"); });
  add("torsion-damping", "NMS_PER_RAD", model, kNonNegative,
      "rotation tracks: damping c (initial value when learned with --learn-damping)",
      [](NodeSettings& n, const json& v) { n.fit.torsion.damping = number(v); },
      [](const NodeSettings& n) { return fmt(n.fit.torsion.damping); });
  add("rotation-anchor", "rest|learned|X,Y,Z,W", model, Range{-1, 1},
      "rotation tracks: the orientation the torsion spring pulls to: the node's rest rotation, one learned "
      "(started at the rest rotation) or a quaternion",
      [](NodeSettings& n, const json& v) {
        n.fit.torsion.learn_anchor = false;
        if (v.is_string() && (v.get<std::string>() == "rest" || v.get<std::string>() == "learned")) {
          n.fit.torsion.anchor.reset();
          n.fit.torsion.learn_anchor = v.get<std::string>() == "learned";
          return;
        }
        if (!v.is_array() || v.size() != 4) throw BadValue{"expected rest, learned or X,Y,Z,W, got " + v.dump()};
        std::array<double, 4> q{};
        double len = 0;
        for (int i = 0; i < 4; ++i) {
          q[static_cast<size_t>(i)] = number(v[static_cast<size_t>(i)]);
          len += q[static_cast<size_t>(i)] * q[static_cast<size_t>(i)];
        }
        if (std::abs(std::sqrt(len) - 1) > kUnitQuaternionTolerance)
          throw BadValue{"the quaternion " + v.dump() + " is not of unit length"};
        n.fit.torsion.anchor = q;
      },
      [](const NodeSettings& n) {
        if (n.fit.torsion.learn_anchor) return std::string("learned");
        if (!n.fit.torsion.anchor) return std::string("rest");
        const auto& q = *n.fit.torsion.anchor;
        return fmt(q[0]) + "," + fmt(q[1]) + "," + fmt(q[2]) + "," + fmt(q[3]);
      });
  add("width", "N", model, Range{1, kMaxWidth}, "neurons per hidden layer",
      [](NodeSettings& n, const json& v) { n.fit.network.width = integer(v); },
      [](const NodeSettings& n) { return std::to_string(n.fit.network.width); });
  add("hidden-layers", "N", model, Range{1, kMaxHidden}, "tanh hidden layers (thesis: 5, i.e. Linear(1,16) + four Linear(16,16))",
      [](NodeSettings& n, const json& v) { n.fit.network.hidden_layers = integer(v); },
      [](const NodeSettings& n) { return std::to_string(n.fit.network.hidden_layers); });
  add("seed", "N", training, Range{0, kMaxSeed}, "weight initialisation seed (same seed: same bytes)",
      [](NodeSettings& n, const json& v) {
        const double x = number(v);
        if (x != std::floor(x)) throw BadValue{"expected an integer, got " + v.dump()};
        n.fit.seed = static_cast<std::uint64_t>(x);
      },
      [](const NodeSettings& n) { return std::to_string(n.fit.seed); });
  add("adam-iterations", "N", training, kIterations, "Adam iterations before L-BFGS",
      [](NodeSettings& n, const json& v) { n.fit.adam_iterations = integer(v); },
      [](const NodeSettings& n) { return std::to_string(n.fit.adam_iterations); });
  add("adam-lr", "X", training, Range{0, 1, true}, "Adam learning rate",
      [](NodeSettings& n, const json& v) { n.fit.adam_learning_rate = number(v); },
      [](const NodeSettings& n) { return fmt(n.fit.adam_learning_rate); });
  add("lbfgs-iterations", "N", training, kIterations, "L-BFGS iteration cap",
      [](NodeSettings& n, const json& v) { n.fit.lbfgs_iterations = integer(v); },
      [](const NodeSettings& n) { return std::to_string(n.fit.lbfgs_iterations); });
  add("lbfgs-tolerance", "X", training, kFraction, "L-BFGS stops when the relative loss change stays below this",
      [](NodeSettings& n, const json& v) { n.fit.lbfgs_tolerance = number(v); },
      [](const NodeSettings& n) { return fmt(n.fit.lbfgs_tolerance); });
  add("baseline", "on|off", training, std::nullopt,
      "start from a solution of the physics, the network fitting only its correction: springs with exact keys the keys' "
      "least-squares free oscillation when it meets them within " +
          fmt(100 * fit::kMaxBaselineMiss) + " % of their extent; ropes without keys below the top the integrated chain; off: the network alone, as the thesis trains it",
      [](NodeSettings& n, const json& v) { n.fit.baseline = boolean(v); },
      [](const NodeSettings& n) { return std::string(n.fit.baseline ? "on" : "off"); });
  add("lbfgs-history", "N", training, Range{1, 100}, "L-BFGS memory (correction pairs)",
      [](NodeSettings& n, const json& v) { n.fit.lbfgs_history = integer(v); },
      [](const NodeSettings& n) { return std::to_string(n.fit.lbfgs_history); });
  add("convergence", "X", training, kFraction,
      "stop training when the curve's estimated error (" + fmt(fit::kRemainingPerMovement) + "x its move per " +
          std::to_string(fit::kConvergenceWindow) +
          " iterations) is below this fraction of its extent or --key-tolerance, whichever is larger (0: never)",
      [](NodeSettings& n, const json& v) { n.fit.convergence = number(v); },
      [](const NodeSettings& n) { return fmt(n.fit.convergence); });
  add("rope-end", "NAME", model, std::nullopt, "rope: the chain's last node, followed where a node has several children (\"\": stop there)",
      [](NodeSettings& n, const json& v) {
        if (!v.is_string()) throw BadValue{"expected a node name, got " + v.dump()};
        n.rope_end = v.get<std::string>();
      },
      [](const NodeSettings& n) { return n.rope_end; });
  add("vrm-springs", "auto|off", model, std::nullopt,
      "VRM spring bones (VRMC_springBone, VRM 0.x secondaryAnimation), on a spring's first joint: auto bakes every "
      "spring as a rope (its joints the chain, its settings the physics) without --nodes; off: only those named as ropes",
      [](NodeSettings& n, const json& v) {
        // "off" may arrive as JSON false (the command line's and config files' on|off switches).
        n.vrm_springs = v.is_boolean() ? v.get<bool>() : choice<bool>(v, {{"auto", true}, {"off", false}});
      },
      [](const NodeSettings& n) { return std::string(n.vrm_springs ? "auto" : "off"); });
  add("rope-output", "rotation|translation", sampling, std::nullopt,
      "rope: per chain node its local rotation (bones swing along the rope, lengths kept) or its translation",
      [](NodeSettings& n, const json& v) {
        n.rope_output = choice<RopeOutput>(v, {{"rotation", RopeOutput::rotation}, {"translation", RopeOutput::translation}});
      },
      [](const NodeSettings& n) { return std::string(to_string(n.rope_output)); });
  add("rope-model", "segment|continuous", model, std::nullopt,
      "rope: each window's network maps time to every node and segment (segment: the lumped chain's physics) or "
      "(time, place along the chain) to the rope there (continuous: the rope PDE; exact keys only; docs/rope.md)",
      [](NodeSettings& n, const json& v) {
        n.rope.model = choice<fit::RopeModel>(v, {{"segment", fit::RopeModel::segment}, {"continuous", fit::RopeModel::continuous}});
      },
      [](const NodeSettings& n) { return std::string(fit::to_string(n.rope.model)); });
  add("wave-speed", "inextensible|M_PER_S", model, kPositive,
      "rope: wave speed c = sqrt(tension per unit strain / line density); stretch under its own weight ~ g L / c^2",
      [](NodeSettings& n, const json& v) {
        if (v.is_string() && v.get<std::string>() == "inextensible") {
          n.rope.inextensible = true;
        } else {
          n.rope.wave_speed = number(v);
          n.rope.inextensible = false;
        }
      },
      [](const NodeSettings& n) { return n.rope.inextensible ? std::string("inextensible") : fmt(n.rope.wave_speed); });
  add("rope-damping", "PER_S", model, kNonNegative, "rope: damping gamma (1/s); below ~0.5/s a rope is chaotic (docs/rope.md, limits)",
      [](NodeSettings& n, const json& v) { n.rope.damping = number(v); },
      [](const NodeSettings& n) { return fmt(n.rope.damping); });
  add("rope-learn-wave-speed", "on|off", model, std::nullopt,
      "rope: train the wave speed (from --wave-speed, not inextensible) on the keys of chain nodes below the top; without such keys it stays fixed",
      [](NodeSettings& n, const json& v) { n.rope.learn_wave_speed = boolean(v); },
      [](const NodeSettings& n) { return std::string(n.rope.learn_wave_speed ? "on" : "off"); });
  add("rope-learn-damping", "on|off", model, std::nullopt,
      "rope: train the damping (from --rope-damping) on the keys of chain nodes below the top; without such keys it stays fixed",
      [](NodeSettings& n, const json& v) { n.rope.learn_damping = boolean(v); },
      [](const NodeSettings& n) { return std::string(n.rope.learn_damping ? "on" : "off"); });
  add("rope-gravity", "X,Y,Z", model, kCoordinate, "rope: gravity in world space, scene units/s^2",
      [](NodeSettings& n, const json& v) { n.rope.gravity = vec3(v); },
      [](const NodeSettings& n) { return show_vec3(n.rope.gravity); });
  add("rope-window", "S", training, kPositive, "rope: training window, s (the clip is split into equal windows ending at key times)",
      [](NodeSettings& n, const json& v) { n.rope.window = number(v); },
      [](const NodeSettings& n) { return fmt(n.rope.window); });
  add("rope-points", "N", training, Range{4, fit::kMaxCollocation}, "rope: collocation points per window",
      [](NodeSettings& n, const json& v) { n.rope.points = integer(v); },
      [](const NodeSettings& n) { return std::to_string(n.rope.points); });
  // The rope's own network: one per window, smaller than the spring's (a window's motion is short and
  // smooth; tests/fit/rope_fit_test.cpp holds its accuracy); --width and --hidden-layers are the spring's.
  add("rope-width", "N", model, Range{1, kMaxWidth}, "rope: neurons per hidden layer of each window's network",
      [](NodeSettings& n, const json& v) { n.rope.network.width = integer(v); },
      [](const NodeSettings& n) { return std::to_string(n.rope.network.width); });
  add("rope-hidden-layers", "N", model, Range{1, kMaxHidden}, "rope: tanh hidden layers of each window's network",
      [](NodeSettings& n, const json& v) { n.rope.network.hidden_layers = integer(v); },
      [](const NodeSettings& n) { return std::to_string(n.rope.network.hidden_layers); });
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

std::string Range::text() const {
  return (lo_open ? "(" : "[") + bound_text(lo) + ", " + bound_text(hi) + "]";
}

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
    if (spec->range)
      for (const json& x : value.is_array() ? value : json::array({value}))
        if (x.is_number() && !spec->range->contains(x.get<double>()))
          throw BadValue{fmt(x.get<double>()) + " is out of range " + spec->range->text()};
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
      fit::RopeSettings r = s.rope;  // with the key settings the rope bake passes on (bake/rope.cpp)
      r.keys = s.fit.keys;
      r.w_keys = s.fit.w_keys;
      r.w_momentum = s.fit.w_momentum;
      fit::check_rope_settings(r);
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

namespace {

constexpr double kMaxSamples = 1e12;    // any sample budget: far above what memory could hold
constexpr double kMaxFitSeconds = 1e6;  // s
constexpr double kMaxPageBytes = 1e12;  // any embed limit

std::vector<LimitSpec> make_limits() {
  std::vector<LimitSpec> l;
  const Range samples{1, kMaxSamples};
  l.push_back({"max-samples", "N", samples, true, "output samples per track: more is an error (exit 2); cubic refinement stops there",
               [](CostLimits& c, double x) { c.max_samples = static_cast<long long>(x); },
               [](const CostLimits& c) { return std::to_string(c.max_samples); }});
  l.push_back({"max-file-samples", "N", samples, true, "output samples per input file, all tracks: more is an error (exit 2)",
               [](CostLimits& c, double x) { c.max_file_samples = static_cast<long long>(x); },
               [](const CostLimits& c) { return std::to_string(c.max_file_samples); }});
  l.push_back({"fit-seconds", "S", Range{0, kMaxFitSeconds, true}, false,
               "wall clock per fit; then the best curve so far is used (status capped)",
               [](CostLimits& c, double x) { c.fit_seconds = x; }, [](const CostLimits& c) { return fmt(c.fit_seconds); }});
  l.push_back({"max-chain-seconds", "S", Range{0, fit::kMaxRopeClip, true}, false,
               "rope and spring-bone chains: a clip longer than this is an error (exit 2); a chain is simulated over all of it",
               [](CostLimits& c, double x) { c.max_chain_seconds = x; }, [](const CostLimits& c) { return fmt(c.max_chain_seconds); }});
  l.push_back({"max-rope-windows", "N", Range{1, fit::kMaxRopeWindows}, true,
               "rope and spring-bone chains: more training windows (clip / --rope-window, split at keys) is an error (exit 2)",
               [](CostLimits& c, double x) { c.max_rope_windows = x; }, [](const CostLimits& c) { return fmt(c.max_rope_windows); }});
  l.push_back({"max-width", "N", Range{1, kMaxWidth}, true, "cap on --width from node extras and config (lowered, with a warning)",
               [](CostLimits& c, double x) { c.max_width = static_cast<int>(x); },
               [](const CostLimits& c) { return std::to_string(c.max_width); }});
  l.push_back({"max-layers", "N", Range{1, kMaxHidden}, true, "cap on --hidden-layers from node extras and config",
               [](CostLimits& c, double x) { c.max_layers = static_cast<int>(x); },
               [](const CostLimits& c) { return std::to_string(c.max_layers); }});
  l.push_back({"max-iterations", "N", kIterations, true, "cap on --adam-iterations and --lbfgs-iterations from node extras and config",
               [](CostLimits& c, double x) { c.max_iterations = static_cast<int>(x); },
               [](const CostLimits& c) { return std::to_string(c.max_iterations); }});
  l.push_back({"html-embed-bytes", "N", Range{0, kMaxPageBytes}, true,
               "--html and view: a glTF larger than this (as GLB) is linked from the page, not embedded",
               [](CostLimits& c, double x) { c.html_embed_bytes = static_cast<long long>(x); },
               [](const CostLimits& c) { return std::to_string(c.html_embed_bytes); }});
  return l;
}

// The settings a cap bounds: key, the value's place, the cap.
struct Capped {
  const char* key;
  int* value;
  int cap;
  const char* limit;
};
std::vector<Capped> capped(NodeSettings& s, const CostLimits& c) {
  return {{"width", &s.fit.network.width, c.max_width, "max-width"},
          {"hidden-layers", &s.fit.network.hidden_layers, c.max_layers, "max-layers"},
          {"adam-iterations", &s.fit.adam_iterations, c.max_iterations, "max-iterations"},
          {"lbfgs-iterations", &s.fit.lbfgs_iterations, c.max_iterations, "max-iterations"}};
}

}  // namespace

void LimitSpec::set(CostLimits& c, const std::string& text) const {
  double x = 0;
  if (!is_number_text(text, &x) || !range.contains(x) || (whole && x != std::floor(x)))
    fail(Exit::usage, "--" + name + ": expected " + (whole ? "an integer" : "a number") + " in " + range.text() + ", got '" +
                          text + "'");
  store(c, x);
}

const std::vector<LimitSpec>& limit_specs() {
  static const std::vector<LimitSpec> specs = make_limits();
  return specs;
}

void cap_settings(NodeSettings& s, const CostLimits& limits, const std::string& where, std::vector<std::string>* warnings) {
  for (const Capped& c : capped(s, limits))
    if (*c.value > c.cap) {
      if (warnings)
        warnings->push_back(where + ": " + c.key + " " + std::to_string(*c.value) + " is above --" + c.limit + " " +
                            std::to_string(c.cap) + ": " + std::to_string(c.cap) + " used");
      *c.value = c.cap;
    }
  s.fit.max_seconds = limits.fit_seconds;
  s.max_chain_seconds = limits.max_chain_seconds;
  s.max_rope_windows = limits.max_rope_windows;
}

void check_cli_caps(const std::map<std::string, json>& cli, const CostLimits& limits) {
  NodeSettings s;
  for (const auto& [key, value] : cli) apply_setting(s, key, value, "--" + key);
  for (const Capped& c : capped(s, limits))
    if (cli.count(c.key) && *c.value > c.cap)
      fail(Exit::usage, std::string("--") + c.key + ": " + std::to_string(*c.value) + " is above --" + c.limit + " " +
                            std::to_string(c.cap) + " (raise --" + c.limit + ")");
}

std::string limits_markdown() {
  const CostLimits c;
  const gltf::LoadLimits l;
  std::string out = "| limit | value | default | range | meaning |\n|---|---|---|---|---|\n";
  for (const LimitSpec& s : limit_specs())
    out += "| `--" + s.name + "` | `" + s.value + "` | `" + s.show(c) + "` | " + s.range.text() + " | " + s.help + " |\n";
  const auto fixed = [&](const std::string& what, std::uintmax_t v, const std::string& help) {
    out += "| " + what + " | | `" + std::to_string(v) + "` | fixed | " + help + " |\n";
  };
  fixed("file size", l.max_file_bytes, "bytes of any file read (the glTF, each .bin)");
  fixed("elements", l.max_elements, "entries of any JSON array or object, any accessor count");
  fixed("JSON depth", l.max_depth, "nesting of JSON arrays and objects");
  fixed("key length", l.max_key_bytes, "bytes of a JSON object key");
  fixed("string length", l.max_string_bytes, "bytes of a JSON string (data: URIs hold whole buffers)");
  fixed("index", gltf::kMaxIndex, "any glTF index, checked in 64 bits");
  return out;
}

std::string settings_markdown() {
  const NodeSettings defaults;
  std::string out = "| setting | value | default | range | meaning |\n|---|---|---|---|---|\n";
  auto cell = [](std::string text) {  // a '|' inside a GitHub table cell must be escaped, even in code
    for (size_t at = text.find('|'); at != std::string::npos; at = text.find('|', at + 2)) text.insert(at, "\\");
    return text;
  };
  for (const SettingSpec& s : setting_specs())
    out += "| `--" + s.name + "` | `" + cell(s.value) + "` | `" + cell(s.show(defaults)) + "` | " + (s.range ? s.range->text() : "") + " | " +
           cell(s.help) + " |\n";
  return out;
}

}  // namespace pinnbake::bake
