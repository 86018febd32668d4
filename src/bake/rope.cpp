#include "bake/rope.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <tuple>

#include "bake/select.h"
#include "core/error.h"
#include "core/text.h"
#include "gltf/evaluate.h"
#include "gltf/scene.h"
#include "bake/vrm.h"
#include "gltf/vrm.h"
#include "physics/spring_bone.h"

namespace pinnbake::bake {

namespace {

// Step of the central difference that gives world velocities (glTF evaluation has no derivative), s.
constexpr double kVelocityStep = 1e-6;

struct Trs {
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  Eigen::Quaterniond r = Eigen::Quaterniond::Identity();
  Eigen::Vector3d s = Eigen::Vector3d::Ones();
  Eigen::Matrix4d matrix() const {
    Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
    m.topLeftCorner<3, 3>() = r.toRotationMatrix() * s.asDiagonal();
    m.topRightCorner<3, 1>() = t;
    return m;
  }
};

// The scene as one animation plays it: local TRS per node at a time, world matrices up the parents.
class Scene {
 public:
  Scene(const gltf::Asset& asset, const std::vector<gltf::Track>& tracks, int animation)
      : model_(asset.model), parents_(gltf::parents(asset.model)) {
    for (const gltf::Track& t : tracks)
      if (t.animation == animation && t.path != gltf::Path::weights) own_.push_back(&t);
  }

  Trs local(int node, double time) const {
    const tinygltf::Node& n = model_.nodes[static_cast<std::size_t>(node)];
    Trs p;
    if (n.translation.size() == 3) p.t = Eigen::Vector3d(n.translation[0], n.translation[1], n.translation[2]);
    if (n.rotation.size() == 4) p.r = Eigen::Quaterniond(n.rotation[3], n.rotation[0], n.rotation[1], n.rotation[2]);
    if (n.scale.size() == 3) p.s = Eigen::Vector3d(n.scale[0], n.scale[1], n.scale[2]);
    for (const gltf::Track* t : own_) {
      if (t->node != node) continue;
      const std::vector<double> v = gltf::evaluate(*t, time);
      if (t->path == gltf::Path::translation) p.t = Eigen::Vector3d(v[0], v[1], v[2]);
      if (t->path == gltf::Path::rotation) p.r = Eigen::Quaterniond(v[3], v[0], v[1], v[2]).normalized();
      if (t->path == gltf::Path::scale) p.s = Eigen::Vector3d(v[0], v[1], v[2]);
    }
    return p;
  }

  Eigen::Matrix4d local_matrix(int node, double time) const {
    // A node given by a matrix cannot be animated: its matrix is its local transform.
    if (model_.nodes[static_cast<std::size_t>(node)].matrix.size() == 16) return gltf::local_matrix(model_.nodes[static_cast<std::size_t>(node)]);
    return local(node, time).matrix();
  }

  Eigen::Matrix4d world(int node, double time) const {
    Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
    for (int n = node, guard = 0; n >= 0 && guard <= static_cast<int>(parents_.size()); n = parents_[static_cast<std::size_t>(n)], ++guard)
      m = local_matrix(n, time) * m;
    return m;
  }
  Eigen::Matrix4d parent_world(int node, double time) const {
    const int p = parents_[static_cast<std::size_t>(node)];
    return p < 0 ? Eigen::Matrix4d::Identity() : world(p, time);
  }

  Eigen::Vector3d position(int node, double time) const { return world(node, time).topRightCorner<3, 1>(); }
  // A point given in `node`'s frame, in world space.
  Eigen::Vector3d point(int node, const Eigen::Vector3d& local, double time) const { return (world(node, time) * local.homogeneous()).head<3>(); }

 private:
  const tinygltf::Model& model_;
  std::vector<int> parents_;
  std::vector<const gltf::Track*> own_;
};

Eigen::Quaterniond rotation_of(const Eigen::Matrix3d& linear) {
  return Eigen::Quaterniond(Eigen::Matrix3d(linear.colwise().normalized())).normalized();
}

// Per chain node, its local transform at each time, from the rope's world positions.
// A VRM 0.x leaf's virtual tail (its last point has no node: the leaf swings to point at it), and the
// colliders the output's points are moved out of (as the VRM runtime does after each step) before the
// bones are turned to them.
struct ChainExtras {
  bool has_tail = false;
  Eigen::Vector3d tail = Eigen::Vector3d::Zero();  // in the leaf's frame
  std::shared_ptr<const physics::SpringBoneChain> colliders;
};

class ChainOutput {
 public:
  ChainOutput(std::shared_ptr<const Scene> scene, std::vector<int> chain, std::shared_ptr<const fit::RopeCurve> curve, RopeOutput mode,
              ChainExtras extras = {})
      : scene_(std::move(scene)), chain_(std::move(chain)), curve_(std::move(curve)), mode_(mode), extras_(std::move(extras)) {}

  // The rope's points at `times` as written: moved out of the colliders.
  std::vector<std::vector<Eigen::Vector3d>> points(const std::vector<double>& times) const {
    std::vector<std::vector<Eigen::Vector3d>> pos;
    curve_->evaluate(times, &pos);
    if (extras_.colliders)
      for (std::size_t j = 0; j < times.size(); ++j) extras_.colliders->project_out(times[j], &pos[j]);
    return pos;
  }

  // locals[time][chain index]
  std::vector<std::vector<Trs>> locals(const std::vector<double>& times) const {
    const std::vector<std::vector<Eigen::Vector3d>> pos = points(times);
    const int N = static_cast<int>(chain_.size()), points_n = N + (extras_.has_tail ? 1 : 0);
    std::vector<std::vector<Trs>> out(times.size());
    for (std::size_t j = 0; j < times.size(); ++j) {
      const double t = times[j];
      Eigen::Matrix4d parent = scene_->parent_world(chain_[0], t);
      for (int i = 0; i < N; ++i) {
        Trs p = scene_->local(chain_[static_cast<std::size_t>(i)], t);
        if (mode_ == RopeOutput::translation && i > 0) {
          // The node's local translation that puts it on the rope.
          const Eigen::Vector4d x = parent.inverse() * pos[j][static_cast<std::size_t>(i)].homogeneous();
          p.t = x.head<3>();
        }
        // A VRM 0.x leaf swings to its virtual tail in either mode (the runtime turns it; translations
        // alone would leave it at rest).
        if ((mode_ == RopeOutput::rotation || i == N - 1) && i + 1 < points_n) {
          // Swing the bone so its child points at the rope's next node, from where the node really is.
          const Eigen::Matrix4d M = parent * p.matrix();
          const Eigen::Vector3d here = M.topRightCorner<3, 1>();
          const Eigen::Vector3d c = i + 1 < N ? scene_->local(chain_[static_cast<std::size_t>(i + 1)], t).t : extras_.tail;
          const Eigen::Vector3d u = M.topLeftCorner<3, 3>() * c;
          const Eigen::Vector3d d = pos[j][static_cast<std::size_t>(i + 1)] - here;
          if (u.norm() > 0 && d.norm() > 0) {
            const Eigen::Vector4d a = gltf::shortest_arc(u, d);
            const Eigen::Quaterniond q(a.w(), a.x(), a.y(), a.z());
            const Eigen::Quaterniond Rw = rotation_of(parent.topLeftCorner<3, 3>());
            p.r = (Rw.conjugate() * q * Rw * p.r).normalized();
          }
        }
        out[j].push_back(p);
        parent = parent * p.matrix();
      }
    }
    return out;
  }

 private:
  std::shared_ptr<const Scene> scene_;
  std::vector<int> chain_;
  std::shared_ptr<const fit::RopeCurve> curve_;
  RopeOutput mode_;
  ChainExtras extras_;
};

// One chain node's channel as a TrackModel.
class RopeChannel final : public TrackModel {
 public:
  RopeChannel(std::shared_ptr<const ChainOutput> out, int index, RopeOutput mode) : out_(std::move(out)), index_(index), mode_(mode) {}
  int components() const override { return mode_ == RopeOutput::rotation ? 4 : 3; }
  void evaluate(const std::vector<double>& times, std::vector<double>* values, std::vector<double>* rates) const override {
    fill(times, values);
    if (!rates) return;
    // Rates by central differences (the composed transform has no closed-form derivative here).
    std::vector<double> tp, tm, a, b;
    for (double t : times) tp.push_back(t + kVelocityStep), tm.push_back(t - kVelocityStep);
    fill(tp, &a);
    fill(tm, &b);
    rates->resize(a.size());
    for (std::size_t k = 0; k < a.size(); ++k) (*rates)[k] = (a[k] - b[k]) / (2 * kVelocityStep);
  }

 private:
  void fill(const std::vector<double>& times, std::vector<double>* values) const {
    const auto locals = out_->locals(times);
    values->clear();
    Eigen::Quaterniond last = Eigen::Quaterniond::Identity();
    for (std::size_t j = 0; j < times.size(); ++j) {
      const Trs& p = locals[j][static_cast<std::size_t>(index_)];
      if (mode_ == RopeOutput::translation) {
        values->insert(values->end(), {p.t[0], p.t[1], p.t[2]});
        continue;
      }
      Eigen::Quaterniond q = p.r;
      // Same hemisphere as the previous sample, so LINEAR slerps the short way between samples.
      if (j > 0 && q.dot(last) < 0) q.coeffs() = -q.coeffs();
      else if (j == 0 && q.w() < 0) q.coeffs() = -q.coeffs();
      last = q;
      values->insert(values->end(), {q.x(), q.y(), q.z(), q.w()});
    }
  }

  std::shared_ptr<const ChainOutput> out_;
  int index_;
  RopeOutput mode_;
};

}  // namespace

std::vector<std::vector<Eigen::Vector3d>> chain_world_positions(const gltf::Asset& asset, const std::vector<gltf::Track>& tracks,
                                                                int animation, const std::vector<int>& chain,
                                                                const std::vector<double>& times) {
  const Scene scene(asset, tracks, animation);
  std::vector<std::vector<Eigen::Vector3d>> out(times.size());
  for (std::size_t j = 0; j < times.size(); ++j)
    for (int node : chain) out[j].push_back(scene.position(node, times[j]));
  return out;
}

std::vector<int> rope_chain(const gltf::Asset& asset, int top, const NodeSettings& settings) {
  return gltf::chain_from(asset.model, top, settings.rope_end);
}

UnitFit fit_rope_unit(const gltf::Asset& asset, const std::vector<gltf::Track>& tracks, UnitFit out) {
  const FitUnit& unit = out.unit;
  const std::vector<int>& chain = unit.nodes;
  const int N = static_cast<int>(chain.size());
  out.method = Method::rope;
  out.outputs.clear();
  const std::string where = asset.path + ": " + node_label(asset, chain[0]);
  if (N < 2) {  // make_units leaves out a top without keys of its own and without children
    const int t = unit.tracks.front();
    out.method = Method::resample;
    out.outputs.push_back({t, original_curve(tracks[static_cast<std::size_t>(t)]), {}});
    out.warnings.push_back(where + ": --method rope on a node without children: resampled");
    return out;
  }
  const double t0 = unit.start, t1 = unit.end;
  // Before anything is integrated: a chain's cost grows with its clip (bake/options.h CostLimits).
  if (t1 - t0 > out.settings.max_chain_seconds)
    fail(Exit::bad_input, where + ": a chain over " + format_number("%g", t1 - t0) + " s exceeds --max-chain-seconds " +
                              format_number("%g", out.settings.max_chain_seconds));
  auto scene = std::make_shared<Scene>(asset, tracks, unit.animation);
  const gltf::VrmSpring* spring = unit.spring.get();
  ChainExtras extras;
  if (spring && spring->has_virtual_tail) extras.has_tail = true, extras.tail = spring->virtual_tail;
  // The rope's points: the chain's nodes, then a VRM 0.x leaf's virtual tail.
  const int points_n = N + (extras.has_tail ? 1 : 0);
  const auto point = [&](int i, double t) {
    return i < N ? scene->position(chain[static_cast<std::size_t>(i)], t) : scene->point(chain.back(), extras.tail, t);
  };

  fit::RopeProblem p;
  p.start_time = t0;
  p.end_time = t1;
  for (int i = 0; i < points_n; ++i) {
    const Eigen::Vector3d x = point(i, t0);
    p.start.x.push_back(x);
    p.start.v.push_back((point(i, t0 + kVelocityStep) - x) / kVelocityStep);
    if (i > 0) p.rest.push_back((x - p.start.x[static_cast<std::size_t>(i - 1)]).norm());
  }
  for (std::size_t s = 0; s < p.rest.size(); ++s)
    if (!(p.rest[s] > 0)) fail(Exit::bad_input, where + ": chain nodes " + std::to_string(s) + " and " + std::to_string(s + 1) + " coincide");
  const int top = chain[0];
  p.top = [scene, top](double t, Eigen::Vector3d* x, Eigen::Vector3d* v) {
    *x = scene->position(top, t);
    *v = (scene->position(top, t + kVelocityStep) - scene->position(top, t - kVelocityStep)) / (2 * kVelocityStep);
  };
  for (const gltf::Track& t : tracks) {
    if (t.animation != unit.animation || t.path != gltf::Path::translation) continue;
    for (int i = 1; i < N; ++i)
      if (t.node == chain[static_cast<std::size_t>(i)])
        for (double k : t.times)
          if (k > t0 && k <= t1) p.keys.push_back({i, k, scene->position(t.node, k)});
  }

  // A VRM spring's physics and colliders, or a plain rope's colliders from the config (bake/config.h).
  const std::vector<gltf::VrmCollider>& colliders = spring ? spring->colliders : unit.colliders;
  std::shared_ptr<physics::SpringBoneChain> bones;
  if (spring || !colliders.empty()) {
    bones = std::make_shared<physics::SpringBoneChain>();
    // Full world matrices: scale moves the colliders' offsets and turns the rest directions (three-vrm).
    const auto frame_of = [scene](int node) -> physics::NodeTransform {
      return [scene, node](double t) -> Eigen::Matrix4d { return node >= 0 ? scene->world(node, t) : Eigen::Matrix4d::Identity(); };
    };
    if (spring) {
      // The spring's stiffness (towards the rest pose in the parent's current frame), the joints' gravity
      // beyond the settings' mean and the colliders, moving with their nodes (bake/vrm.h).
      const auto& g = out.settings.rope.gravity;
      bones->joints = vrm_joints(asset.model, *spring, Eigen::Vector3d(g[0], g[1], g[2]));
      bones->top_parent = frame_of(gltf::parents(asset.model)[static_cast<std::size_t>(top)]);
      // A center keeps the tails in its space (inertia relative to it; physics/spring_bone.h).
      // Past the clip's ends the center keeps its end velocity: glTF holds the end pose, and that stop
      // would enter the central differences as a kick the runtime never sees inside the clip.
      if (spring->center >= 0)
        bones->center = physics::continued_past_ends(frame_of(spring->center), t0, t1, kVelocityStep);
    } else {
      // No stiffness, gravity or hit radius of their own: every node below the top against every collider.
      bones->joints.resize(static_cast<std::size_t>(points_n - 1));
      for (physics::SpringBoneJoint& j : bones->joints)
        for (std::size_t c = 0; c < colliders.size(); ++c) j.colliders.push_back(static_cast<int>(c));
    }
    for (const gltf::VrmCollider& c : colliders) {
      physics::SpringBoneCollider col;
      col.frame = static_cast<int>(bones->frames.size());
      bones->frames.push_back(frame_of(c.node));
      col.capsule = c.capsule;
      col.offset = c.offset;
      col.tail = c.tail;
      col.radius = c.radius;
      bones->colliders.push_back(col);
    }
    p.external = [bones](double t, const physics::ChainState& st, std::vector<Eigen::Vector3d>* a) {
      bones->accelerations(t, st.x, st.v, a);
    };
    if (!bones->colliders.empty()) extras.colliders = p.colliders = bones;
  }

  fit::RopeSettings rs = out.settings.rope;
  rs.seed = out.settings.fit.seed;
  rs.lbfgs_iterations = out.settings.fit.lbfgs_iterations;
  // lbfgs: L-BFGS; varpro (the springs' default) and lm: the rope's default, Gauss-Newton on the output layer
  // of the rope's least-squares form (fit/rope_fit.h RopeSettings::optimizer).
  rs.optimizer = out.settings.fit.optimizer == fit::Optimizer::lbfgs ? fit::Optimizer::lbfgs : fit::Optimizer::lm;
  rs.max_seconds = out.settings.fit.max_seconds;
  rs.diagnostics = out.settings.fit.diagnostics;
  rs.baseline = out.settings.fit.baseline;
  rs.keys = out.settings.fit.keys;
  rs.w_keys = out.settings.fit.w_keys;
  rs.w_momentum = out.settings.fit.w_momentum;
  std::vector<std::pair<std::string, std::string>> held;  // report parameter -> why
  if (p.keys.empty()) {
    // Only keys below the top tell a wave speed or damping from the given one.
    for (auto [learn, name, param, value] :
         {std::tuple{&rs.learn_wave_speed, "rope-learn-wave-speed", "wave_speed", &rs.wave_speed},
          std::tuple{&rs.learn_damping, "rope-learn-damping", "damping", &rs.damping}})
      if (*learn) {
        const std::string why = "no translation keys on the chain's nodes below the top: held at the given " + format_number("%g", *value);
        out.warnings.push_back(where + ": " + name + " without translation keys on the chain's nodes below the top: held at the given " +
                               format_number("%g", *value));
        held.emplace_back(param, why);
        *learn = false;
      }
  }
  const double windows = fit::rope_window_count(p, rs);
  if (windows > out.settings.max_rope_windows)
    fail(Exit::bad_input, where + ": " + format_number("%.12g", windows) + " windows of --rope-window " +
                              format_number("%g", rs.window) + " s exceed --max-rope-windows " +
                              format_number("%.12g", out.settings.max_rope_windows));
  fit::RopeFit f;
  try {
    f = fit::fit_rope(p, rs);
  } catch (const Error& e) {  // the fit's refusals name no file or node
    fail(e.code(), where + ": " + e.what());
  }
  out.report = std::move(f.report);
  for (const auto& [name, why] : held)
    for (fit::Parameter& param : out.report.parameters)
      if (param.name == name) param.source = "held", param.why = why;
  if (!f.curve) {
    out.fell_back = true;
    out.message = "rope fit failed (" + out.report.message + "): original curves kept";
    if (!unit.tracks.empty()) out.outputs.push_back({unit.tracks.front(), nullptr, {}});
    return out;
  }
  std::string names;
  for (int n : chain) names += (names.empty() ? "" : ", ") + asset.model.nodes[static_cast<std::size_t>(n)].name;
  out.message = "chain: " + names;
  if (spring) out.message += " (" + spring->where() + ")";

  const RopeOutput mode = out.settings.rope_output;
  auto output = std::make_shared<const ChainOutput>(scene, chain, f.curve, mode, extras);
  if (extras.colliders) {
    // How deep the fitted chain enters its colliders, and how far the output's points were moved out of
    // them (ChainExtras), over the report's checks.
    std::vector<double> times;
    const int frames = std::max(2, static_cast<int>(std::ceil((t1 - t0) * fit::kRopeCheckRate)) + 1);
    for (int j = 0; j < frames; ++j) times.push_back(t0 + (t1 - t0) * j / (frames - 1.0));
    std::vector<std::vector<Eigen::Vector3d>> fitted;
    f.curve->evaluate(times, &fitted);
    double depth = 0, moved = 0;
    for (std::size_t j = 0; j < times.size(); ++j) {
      for (int i = 1; i < points_n; ++i) depth = std::max(depth, bones->depth(times[j], i, fitted[j][static_cast<std::size_t>(i)]));
      moved = std::max(moved, bones->project_out(times[j], &fitted[j]));
    }
    out.report.parameters.push_back({"collider_depth", "depth", "m", {depth}, false, "measured"});
    if (depth > physics::kColliderTolerance)
      out.warnings.push_back(where + ": the fitted chain enters a collider by " + format_number("%.3g", 1000 * depth) + " mm (more than " +
                             format_number("%g", 1000 * physics::kColliderTolerance) + " mm) before the output is moved out of it");
    out.report.parameters.push_back({"collider_projection", "moved", "m", {moved}, false, "measured"});
  }
  // Rotation: every node but the last (its child would point nowhere; a virtual tail's leaf points at it);
  // translation: every node below the top, and a virtual tail's leaf's rotation too.
  std::vector<std::pair<int, RopeOutput>> channels;
  if (mode == RopeOutput::rotation)
    for (int i = 0; i + 1 < points_n; ++i) channels.emplace_back(i, mode);
  else
    for (int i = 1; i < points_n; ++i) channels.emplace_back(std::min(i, N - 1), i < N ? mode : RopeOutput::rotation);
  for (const auto& [i, channel] : channels) {
    const int node = chain[static_cast<std::size_t>(i)];
    const gltf::Path path = channel == RopeOutput::rotation ? gltf::Path::rotation : gltf::Path::translation;
    UnitOutput o;
    o.model = std::make_shared<RopeChannel>(output, i, channel);
    for (std::size_t k = 0; k < tracks.size(); ++k)
      if (tracks[k].animation == unit.animation && tracks[k].node == node && tracks[k].path == path) o.track = static_cast<int>(k);
    if (o.track < 0) {
      o.added.animation = unit.animation;
      o.added.channel = -1;
      o.added.node = node;
      o.added.path = path;
      o.added.interpolation = gltf::Interpolation::linear;
      o.added.components = channel == RopeOutput::rotation ? 4 : 3;
      // The top's keys where it has them (so cubic refinement starts from them), else the clip's ends.
      o.added.times = unit.tracks.empty() ? std::vector<double>{t0, t1} : tracks[static_cast<std::size_t>(unit.tracks.front())].times;
    }
    out.outputs.push_back(std::move(o));
  }
  return out;
}

}  // namespace pinnbake::bake
