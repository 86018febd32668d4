// Stage 4 for the rope: fit a chain of nodes hanging from a driven top. fit_rope() splits the clip into
// equal time windows of about `window` seconds and trains one small network per window, in order, on the
// rope residual (physics/rope.h, the Model) behind RopeWindow (the KeyConstraint):
//   - the top node follows its world motion exactly (its rows are the prescribed motion, N is ignored);
//   - every other node starts from the state the previous window ended in (the input's pose and velocity
//     for the first window) exactly: per node f = b + g + D N, b the baseline below, g + D N the spring's
//     Ansatz (fit/ansatz.h) on the keys' misses of b, with a position-and-velocity key at tau = 0 (a zero
//     miss: b starts from that state);
//   - keys on nodes below the top that fall in the window are keys of that node's Ansatz: met to rounding;
//     in soft mode (RopeSettings::keys) they are penalties instead, and only the start state is exact;
//   - the free end carries no tension by construction (no segment below it).
// The baseline b (RopeSettings::baseline) is the integrator's chain (physics/chain.h ChainTrajectory,
// RK4 with a dense table) from the window's start state under the same top motion, and the tension rows'
// baseline its segments' tensions; the network's output layer starts at zero, so each window starts on the
// integrator and the network learns only the PINN's difference from it, so the windows stop on their own
// long before the cap (bench/README.md measures how soon). Without it (and for chains
// with keys below the top, see RopeSettings::baseline) the positions' baseline is zero and the tensions'
// the static weight below each segment.
// Why this design: one network over the whole clip and the displacement form do not train; windows carried
// over exactly and the mixed form do (physics/rope.h).
//
// The report's parameters are the physics used (wave speed, damping: the last window's when learned,
// RopeSettings::learn_*; gravity, window), the max stretch and the distance to the reference integrator
// (physics/chain.h, at that physics) driven by the same top motion.
#pragma once

#include <Eigen/Core>
#include <array>
#include <functional>
#include <memory>
#include <vector>

#include "fit/ansatz.h"
#include "fit/result.h"
#include "fit/settings.h"
#include "fit/train.h"
#include "physics/chain.h"
#include "physics/rope.h"
#include "physics/spring_bone.h"

namespace pinnbake::fit {

// A key on a chain node below the top, world space.
struct NodeKey {
  int node = 1;  // chain index, >= 1
  double time = 0;
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
};

struct RopeProblem {
  std::vector<double> rest;  // segment rest lengths, world units (nodes - 1 of them)
  physics::ChainState start; // world pose and velocity of every node at `start_time`
  physics::TopMotion top;    // world motion of the top node
  std::vector<NodeKey> keys; // keys on lower nodes (strictly inside (start_time, end_time])
  double start_time = 0, end_time = 0;
  // Accelerations added per node at a time and state (VRM's stiffness and colliders, physics/spring_bone.h),
  // or none. The integrator takes them as they are; the PINN's momentum residual takes them at each
  // collocation point from the window's integrator (exact where the fit sits on it, which the baseline
  // makes the case), as prescribed rows of its streams (physics/rope.h `forced`).
  physics::ChainForce external;
  // The colliders and hit radii (each bone's tail, node j + 1, against its joint j's colliders) the PINN's
  // penetration term keeps the network's chain out of at the collocation points (physics/rope.h), or none.
  // Their pushes belong in `external` too (the integrator's).
  std::shared_ptr<const physics::SpringBoneChain> colliders;
};

// The network of a window: `segment` maps tau to every node's position and every segment's tension
// (physics/rope.h, the lumped chain); `continuous` maps (tau, u) to the rope's position and tension at u
// along the chain (physics/rope_continuous.h, the rope PDE; fit/rope_continuous_fit.h).
enum class RopeModel { segment, continuous };
const char* to_string(RopeModel m);

struct RopeSettings {
  RopeModel model = RopeModel::segment;
  double wave_speed = 50;     // m/s: sqrt(tension per unit strain / line density); stretch ~ g L / c^2
  bool inextensible = false;  // the limit c -> infinity: segments keep their rest lengths
  double damping = 1;         // 1/s
  std::array<double, 3> gravity{0, -9.81, 0};  // m/s^2, world space
  // VRM's chains (physics/chain.h ChainSpec::follow): each segment pulls its lower node only; per-node
  // damping (top first; replaces `damping`, the report's damping is their mean over the free nodes).
  bool follow = false;
  std::vector<double> node_damping;
  double window = 0.25;       // s, the clip is split into equal windows no longer than this
  int points = 48;            // collocation points per window (jittered)
  nn::MlpShape network{1, 16, 3, 0};  // outputs are set from the chain
  std::uint64_t seed = 1;
  // The windows' optimiser: lm (the default), Levenberg-Marquardt on the model's least-squares form
  // (physics/model.h LeastSquares: every term of both rope models is a sum of squares), stopping on its
  // optimality test (lm_tolerance) or the field's movement; lbfgs, L-BFGS on the mean loss, stopping on the
  // field's movement or a loss plateau (keyed_loss_tolerance). Soft keys (a penalty outside the form) train
  // with L-BFGS. With lm_output_layer (the default) lm is Gauss-Newton on the output layer and the learned
  // physics only (below); the default windows of the benchmarks' and tests' plain and learning chains then
  // end on the optimality test after 2-6 steps, at L-BFGS's distance from the integrator and its learned
  // values, in 0.6-1.7 times its CPU and within the 0.5 s per 2 s chain (bench/README.md RopeFit,
  // RopeModels, RopeLearn). Over every weight (lm_output_layer false) it took 5-25 times L-BFGS's CPU and
  // its windows ended on the loss-plateau rule (nn::LmOptions::patience), not on the test: at their loss
  // floor the Gauss-Newton step still predicted 2-5 % of the loss.
  Optimizer optimizer = Optimizer::lm;
  // lm trains the output layer and the learned physics only, the hidden layers held at their seeded start
  // as random features (TrainSettings::lm_output_layer: the features' significant directions, exact damped
  // normal equations whatever lm_cg_iterations): a window on the integrator's chain (`baseline` below)
  // learns only a small correction, which those features carry. The other windows train by L-BFGS under
  // this setting: those without the baseline (keys below the top with set physics: the network learns the
  // whole motion there, and the features alone stretched the keyed-bottom chain of
  // tests/fit/rope_fit_test.cpp to 6.9 % against L-BFGS's 2.8 %) and the continuous model's (its (tau, u)
  // network has two inputs).
  bool lm_output_layer = true;
  int lm_iterations = 100;      // per window
  // nn::LmOptions::tolerance: a window stops when a step's predicted reduction (the Gauss-Newton
  // decrement: the gradient in the Gauss-Newton metric) falls below this fraction of its loss. The
  // segment windows start on the integrator's chain, where one or two steps take the loss to its floor:
  // 1e-4 then polished that floor for ~28 iterations per window for the same chain (bench/README.md
  // RopeModels).
  double lm_tolerance = 1e-2;
  // lm's steps on the segment model over every weight: > 0, the trust-region form with Steihaug's conjugate gradients
  // (nn::LmOptions::cg_iterations: at most this many products with the Jacobian per step, preconditioned
  // per neuron); 0, the exact damped normal equations (the continuous model's always). A segment window's
  // system is 1,344 residuals by 1,103 weights: forming and factoring its normal matrix cost ~150 ms per
  // step where 20 products cost ~10 (bench/README.md RopeModels).
  int lm_cg_iterations = 20;
  double lm_cg_tolerance = 1e-2;  // nn::LmOptions::cg_tolerance
  int lbfgs_iterations = 1000;  // per window
  double max_seconds = 60;      // s, wall clock for the whole chain (0: none); each window gets an equal share of what is left
  // Per window: stop when the unit field moves less than this. Not the spring's error-tolerance stop: the
  // field's rows mix positions and tensions. With the baseline the windows of the test chains stop early,
  // close to the integrator (tests/fit/rope_fit_test.cpp bounds the distance); without it they run to the
  // cap (bench/README.md).
  double convergence = 1e-5;
  // Learning windows that start on the integrator at shot values (shoot_parameters below: the window's own
  // or the clip's) also stop when L-BFGS's loss stops falling: less than this relative change per
  // iteration over nn::LbfgsOptions::patience iterations (TrainSettings::lbfgs_tolerance). A key off every
  // integrator's path leaves a physics residual the network can only shave: those windows' loss levels off
  // within ~100 iterations, about 2 % above where 1,000 leave it, while the field keeps drifting by more
  // than `convergence`, so they ran to the cap (tests/fit/rope_fit_test.cpp, the moved keys). Not for the
  // other windows, whose loss falls slowly but far: without the baseline (1e-4 there stretched the keyed
  // bottom's chain with set physics to 6 %, and took the continuous model from 2.6 % to 3.6 % of the length
  // off the integrator) or with values trained from the previous window's (shoot_parameters false: the
  // values ran away, 900 % stretch); they wait for `convergence`. 1e-12: L-BFGS's own default, the field
  // stop alone.
  double keyed_loss_tolerance = 1e-4;
  // The integrator's chain from each window's start state under the network (its output layer starting
  // at zero), so the network learns only the PINN's difference from it. false: the static tensions alone.
  // Chains with keys below the top train without it: the integrator, unaware of the keys, rings the
  // stretch modes the keyed windows' pull leaves, and the chain stretches more with it than without.
  // Learning chains (below) keep it with their keys: the integrator at the values learned so far, which the
  // keys' misses correct; it brings the learned values closer to the keys' (tests/fit/rope_fit_test.cpp
  // checks the learned wave speed and damping).
  bool baseline = true;
  // The baseline under keys below the top with set physics too. fit_rope sets it for the windows that hold
  // values fitted to the clip's keys (shoot_parameters, below): the integrator then knows the keys through
  // its physics.
  bool keyed_baseline = false;
  double collider_weight = physics::kColliderWeight;  // the penetration term's (physics/rope.h), with colliders
  double constitutive_scale = 10;  // kc of physics/rope.h: strain misses weighed against momentum (larger weights trained worse)
  bool diagnostics = true;
  // Train the wave speed / damping with the networks, started from wave_speed / damping; each window starts
  // from the values the previous one learned, and the report gives the last window's (learned = true). Only
  // the keys below the top can tell them apart from the given ones: without such keys the caller holds them
  // fixed (bake/rope.cpp warns). The inextensible limit has no wave speed to learn (check_rope_settings:
  // usage error). How well keys identify them: docs/rope.md (keys on every node below the top do; the
  // bottom node alone gives the wave speed roughly and the damping not at all).
  bool learn_wave_speed = false;
  bool learn_damping = false;
  // Learning windows whose keys cover every node below the top start their parameters at the integrator's
  // least-squares fit to the window's keys (Levenberg-Marquardt over the learned parameters,
  // fit/rope_fit.cpp shoot_parameters), the baseline at those values. A chain with windows whose keys
  // leave some node free (keys on one or two nodes) first fits them to every key of the clip through the
  // integrator from the clip's start (shoot_clip), and those windows hold that fit (the network trains
  // alone, on the integrator at those values): one window's keys on one node do not pin them. false: every
  // window starts at the previous window's values, as L-BFGS left them.
  bool shoot_parameters = true;
  // soft: the keys below the top are penalties of weight w_keys against the momentum's w_momentum, as the
  // spring's soft keys (fit/settings.h) at unit mass (the rope's momentum is per unit mass); the top and each
  // window's start state stay exact.
  KeyMode keys = KeyMode::exact;
  double w_keys = FitSettings{}.w_keys;
  double w_momentum = FitSettings{}.w_momentum;
};

// Throws Error(usage) "rope settings: ..." for settings out of range.
void check_rope_settings(const RopeSettings& s);

// One trained window.
struct RopeWindowFit {
  double t0 = 0, T = 1;
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  double S = 1;
  Field field;
  std::vector<double> u;  // the nodes' u of a (tau, u) field (RopeModel::continuous); empty: rows per node
};

// A window's nodes at the window's unit times: positions and velocities (world units, per second) out[k][node],
// tensions per line density of every segment (for a (tau, u) field: at the segment's middle).
void window_nodes(const RopeWindowFit& w, int nodes, const std::vector<double>& tau, std::vector<std::vector<Eigen::Vector3d>>* pos,
                  std::vector<std::vector<Eigen::Vector3d>>* vel, std::vector<std::vector<double>>* tension);

// The fitted chain in world space.
class RopeCurve {
 public:
  RopeCurve(std::vector<RopeWindowFit> windows, int nodes);
  int nodes() const { return nodes_; }
  // World positions (and velocities, per second) of every node at `times`: out[time][node]; tensions per
  // line density (tension / rho, m^2/s^2) of every segment: tension[time][segment].
  void evaluate(const std::vector<double>& times, std::vector<std::vector<Eigen::Vector3d>>* pos,
                std::vector<std::vector<Eigen::Vector3d>>* vel = nullptr, std::vector<std::vector<double>>* tension = nullptr) const;

 private:
  std::vector<RopeWindowFit> windows_;
  int nodes_;
};

struct RopeFit {
  std::shared_ptr<const RopeCurve> curve;  // null when status == diverged
  FitReport report;
  double max_stretch = 0;           // max over segments and frames of |segment| / rest - 1
  double integrator_distance = 0;   // max over nodes and frames of |x - x_ref|, world units
  double integrator_lag = 0;        // (see rope_lag) of the integrator
  double lag = 0;                   // of the fit
};

// The bottom's lag behind the top: the time shift (s) that best aligns the bottom's sideways motion with
// the top's, by cross-correlation over the clip at the given frames.
double rope_lag(const std::vector<std::vector<Eigen::Vector3d>>& pos, const std::vector<double>& times);

// The chain integrated by physics/chain.h from the problem's start state at `times`.
std::vector<std::vector<Eigen::Vector3d>> integrate_rope(const RopeProblem& problem, const RopeSettings& settings,
                                                         const std::vector<double>& times);

// The first window's problem, for gradient checks.
ObjectiveProbe rope_objective(const RopeProblem& problem, const RopeSettings& settings);

RopeFit fit_rope(const RopeProblem& problem, const RopeSettings& settings);

// The windows fit_rope splits the clip into: equal windows no longer than settings.window between
// consecutive breaks (the clip's ends and every key time). A double, so an absurd count is not an overflow.
double rope_window_count(const RopeProblem& problem, const RopeSettings& settings);
// What fit_rope accepts (Error bad_input beyond): the chain is integrated over its whole clip and every
// window is a fit, so both bound its time and memory (the bake's --max-chain-seconds and
// --max-rope-windows are lower).
constexpr double kMaxRopeClip = 1e6;      // s
constexpr double kMaxRopeWindows = 1e7;   // windows per chain
// The integrator's steps over the clip times the nodes, at physics/chain.h's trajectory step (which the
// wave speed sets): the fitted curve keeps each window's table (72 bytes an entry), and no --fit-seconds
// bounds the integration: 10 c n / l a second of clip for n nodes, wave speed c and shortest segment l.
double rope_integration_steps(const RopeProblem& problem, const RopeSettings& settings);
constexpr double kMaxRopeStepNodes = 5e7;  // 3.6 GB of tables

// One window's training problem, as fit_rope's loop trains either model (RopeSettings::model): the
// problem's model and constraint live here.
struct RopeWindowProblem {
  virtual ~RopeWindowProblem() = default;
  double t0 = 0, T = 1, S = 1;
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  bool baseline = false;     // the integrator under the network (RopeSettings::baseline)
  bool zero_output = false;  // the network's output layer starts at zero, on the constraint's base
  std::vector<double> u;  // RopeWindowFit::u
  std::shared_ptr<const KeyConstraint> constraint;
  TrainProblem problem;
  virtual physics::RopeConstants resolve(const double* theta) const = 0;
  // The field's squared residuals per node (rows 0 .. N-1 momentum, N .. 2N-1 constitutive, as
  // physics::Rope::node_residuals) at the window's unit times (columns).
  virtual Eigen::MatrixXd node_residuals(const Field& field, const double* theta, const Eigen::VectorXd& tau) const = 0;
};

// Shared by the rope models' windows.
double chain_length(const RopeProblem& p);
// The physical chain as the integrator takes it (the inextensible limit through its stand-in wave speed).
physics::ChainSpec rope_chain_spec(const RopeProblem& p, const RopeSettings& s);
// The nondimensional constants of a window of length T (physics/rope.h), S the chain length.
physics::RopeConstants rope_constants(const RopeProblem& p, const RopeSettings& s, double T, double S);
// The top's motion in a window's units: tau -> y, y'.
std::function<void(double, Eigen::Vector3d*, Eigen::Vector3d*)> window_top(const RopeProblem& p, double t0, double T, const Eigen::Vector3d& center, double S);
// Keys this close to a window's start (in tau) belong to the previous window's end.
constexpr double kKeyTauEpsilon = 1e-9;
// The diagnostic grid per window (convergence, waterfall columns).
constexpr int kWindowGrid = 16;

// The report's sampling of the clip for stretch and integrator distance: frames per second.
constexpr double kRopeCheckRate = 120;
// The inextensible limit's stand-in wave speed in the integrator, m/s (a 2 m chain stretches ~2e-5).
constexpr double kInextensibleWaveSpeed = 1000;
// ... and in the windows' baseline (stretch ~7e-5, which the network's constitutive term takes out): its
// RK4 table (physics/chain.h, steps ~ c) is half the one at 1000 m/s, and the fit stays as close to the
// integrator as at 1000 m/s (tests/fit/rope_fit_test.cpp bounds the inextensible fit's distance).
constexpr double kInextensibleBaselineSpeed = 500;
// A learned wave speed above this, m/s, ran away (the fit fails, the chain keeps its curves): the keys ask
// for a chain stiffer than the inextensible limit's stand-in, and the integrator's step shrinks as 1 / c.
constexpr double kMaxLearnedWaveSpeed = kInextensibleWaveSpeed;

}  // namespace pinnbake::fit
