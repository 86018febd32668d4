// The analytic motions behind every file in testdata/ (see testdata/README.md). The generator writes
// its keys from these numbers and the tests compute the analytic truth from the same numbers, so a
// change here changes both (and the committed files must then be regenerated).
#pragma once

#include <array>
#include <cmath>
#include <numbers>

namespace pinnbake::testdata {

using Vec3 = std::array<double, 3>;

// A mass on a (possibly damped) spring about the parent origin:
//   undamped: x(t) = x0 cos(w t) + (v0 / w) sin(w t)
//   damped:   x(t) = e^{-zeta w t} (A cos(wd t) + B sin(wd t)), wd = w sqrt(1 - zeta^2),
//             A = x0, B = (v0 + zeta w x0) / wd
// so x(0) = x0, x'(0) = v0 and x'' + 2 zeta w x' + w^2 x = 0 in every component.
struct Spring {
  Vec3 x0{};
  Vec3 v0{};
  double omega = 1.0;  // rad/s, natural angular frequency
  double zeta = 0.0;   // damping ratio, < 1

  double damped_omega() const { return omega * std::sqrt(1.0 - zeta * zeta); }

  Vec3 position(double t) const {
    const double wd = damped_omega(), decay = std::exp(-zeta * omega * t);
    const double c = std::cos(wd * t), s = std::sin(wd * t);
    Vec3 x{};
    for (int k = 0; k < 3; ++k) {
      const double b = (v0[k] + zeta * omega * x0[k]) / wd;
      x[k] = decay * (x0[k] * c + b * s);
    }
    return x;
  }

  Vec3 velocity(double t) const {
    const double wd = damped_omega(), decay = std::exp(-zeta * omega * t);
    const double c = std::cos(wd * t), s = std::sin(wd * t);
    Vec3 v{};
    for (int k = 0; k < 3; ++k) {
      const double a = x0[k], b = (v0[k] + zeta * omega * x0[k]) / wd;
      // d/dt of e^{-zeta w t}(a c + b s)
      v[k] = decay * (-zeta * omega * (a * c + b * s) + wd * (-a * s + b * c));
    }
    return v;
  }
};

// `count` keys evenly spaced over [t0, t1] (both ends included).
struct Keys {
  double t0 = 0.0, t1 = 1.0;
  int count = 2;
  double time(int i) const { return i == count - 1 ? t1 : t0 + (t1 - t0) * i / (count - 1); }
};

inline constexpr double pi = std::numbers::pi;

// Appendix A in 3D: the one motion most files share.
inline const Spring appendix_a{{3.0, 5.0, 0.0}, {5.0, 3.0, 0.0}, 1.0, 0.0};

// spring_linear / spring_step: a key every 0.3 s over 3 s. Sparse enough that the straight lines through
// the keys miss the spring by 1.1 % of its amplitude, so a bake that follows it tests the physics.
inline const Keys linear_keys{0.0, 3.0, 11};
// spring_cubic: 3 keys over 3 s, tangents = appendix_a.velocity(): the Hermite curve through them misses
// the spring by 1.3 % of its amplitude (with 7 keys it was within 0.02 %, leaving the physics untested).
inline const Keys cubic_keys{0.0, 3.0, 3};

// spring_appendix_a: the thesis's appendix-A problem as a file (bench/peer.sh): position and velocity
// at both ends of the 3 s clip, two CUBICSPLINE keys.
inline const Keys appendix_keys{0.0, 3.0, 2};

// spring_keys5: what an animator sets - 5 keys over 1.5 periods of w = 2 rad/s.
inline const Spring keys5_spring{{3.0, 5.0, 0.0}, {5.0, 3.0, 0.0}, 2.0, 0.0};
inline const Keys keys5_keys{0.0, 1.5 * 2.0 * pi / 2.0, 5};

// spring_long (the cost case of a very long clip): a slow spring whose last key is at 10,000 s; 60 fps gives 600,001
// samples, the bench figure of bench/README.md "Long clip".
inline const Spring long_spring{{1.0, 0.5, 0.0}, {0.0, 0.0, 0.0}, 0.0005, 0.0};
inline const Keys long_keys{0.0, 10000.0, 5};

// spring_damped: zeta = 0.1, 7 keys over 2 damped periods.
inline const Spring damped_spring{{3.0, 5.0, 0.0}, {5.0, 3.0, 0.0}, 2.0, 0.1};
inline const Keys damped_keys{0.0, 2.0 * 2.0 * pi / (2.0 * std::sqrt(1.0 - 0.1 * 0.1)), 7};

// spring_sparse: appendix_a at 11 keys; the base bufferView holds the even keys right and zeros at
// the odd keys, the sparse part substitutes the odd keys, so the effective curve is appendix_a.
inline const Keys sparse_keys{0.0, 3.0, 11};

// spring_embedded: appendix_a at 13 keys, buffer as a data URI.
inline const Keys embedded_keys{0.0, 3.0, 13};

// multi_anim: "Bounce" moves MassA, "Sway" moves MassB, over different time ranges.
inline const Spring bounce_spring{{0.0, 2.0, 0.0}, {0.0, 0.0, 1.0}, 2.0, 0.0};
inline const Keys bounce_keys{0.0, 2.0, 11};
inline const Spring sway_spring{{1.5, 0.0, 0.0}, {0.0, 0.0, 2.0}, 1.5, 0.0};
inline const Keys sway_keys{0.5, 3.5, 13};

// chain: Link0..Link4, each the child of the previous, each x(t) = A cos(w t - phi_i) +
// C sin(w t - phi_i) about its parent, phi_i = i * chain_phase.
inline constexpr int chain_links = 5;
inline constexpr double chain_omega = 1.5;
inline constexpr double chain_phase = pi / 4.0;
inline const Vec3 chain_a{0.6, -0.3, 0.0};
inline const Vec3 chain_c{0.0, 0.0, 0.4};
inline Spring chain_spring(int i) {
  // cos(wt - phi) = cos phi cos wt + sin phi sin wt; sin(wt - phi) = cos phi sin wt - sin phi cos wt
  const double cp = std::cos(i * chain_phase), sp = std::sin(i * chain_phase);
  Spring s;
  s.omega = chain_omega;
  for (int k = 0; k < 3; ++k) {
    s.x0[k] = chain_a[k] * cp - chain_c[k] * sp;
    s.v0[k] = chain_omega * (chain_a[k] * sp + chain_c[k] * cp);
  }
  return s;
}
inline const Keys chain_keys{0.0, 4.0, 17};

// rope_chain: RopeTop at (0, 2, 0) and rope_nodes - 1 links rope_segment apart along -y (unanimated); the
// top keyed LINEAR at rope_top_frames + 1 times over rope_clip seconds on x = rope_amplitude (1 - cos(pi t)),
// starting at rest.
inline constexpr int rope_nodes = 8;
inline constexpr double rope_segment = 0.25;
inline constexpr double rope_clip = 2.0;
inline constexpr int rope_top_frames = 60;
inline constexpr double rope_amplitude = 0.25;
inline Vec3 rope_top(double t) { return {rope_amplitude * (1 - std::cos(pi * t)), 2.0, 0.0}; }

// vrm_springs: the rope_chain top motion on "Hair" with vrm_hair_nodes - 1 links rope_segment apart, spring
// 0 of VRMC_springBone with these joint settings (the last joint is a tail only); spring 1 "Tail", an
// unanimated chain of vrm_tail_nodes with the schema's defaults; one sphere collider in group 0, used by both.
inline constexpr int vrm_hair_nodes = 4;
inline constexpr int vrm_tail_nodes = 3;
inline constexpr double vrm_stiffness = 0.5, vrm_gravity_power = 1.0, vrm_drag_force = 0.4, vrm_hit_radius = 0.02;

// vrm_head: "Head" at (0, 2, 0) keyed on the rope_chain top motion and turning about +y by
// vrm_head_yaw(t); its child "HeadHair" (no keys of its own) at vrm_hair_offset heads spring 0 (the hair
// settings above, no colliders) with vrm_hair_nodes - 1 links rope_segment apart along -y; spring 1 "Tail"
// as in vrm_springs (nothing moves it).
inline constexpr double vrm_head_turn = 0.5;  // rad
inline double vrm_head_yaw(double t) { return vrm_head_turn * (1 - std::cos(pi * t)) / 2; }
inline const Vec3 vrm_hair_offset{0.0, -0.1, -0.1};

// vrm_avatar (VRM 1.0), vrm_avatar_colliders (the same with a sphere and a capsule collider on the head) and
// vrm0_avatar (VRM 0.x, extensions.VRM.secondaryAnimation, the sphere only): Hips at (0, 1, 0) > Spine >
// Head at avatar_head above the hips, a hair of avatar_hair_joints joints avatar_hair_segment apart along -y
// from HairRoot at avatar_hair_root on the head (the VRM 0.x group's last joint swings a 7 cm virtual tail,
// as three-vrm gives every leaf of a bone group), the settings avatar_* on every joint that heads a bone; the
// humanoid's required bones (limbs under Hips, unanimated). Three clips of avatar_clip seconds keyed LINEAR at
// avatar_key_rate, still for their last avatar_settle seconds: "Turn" (head yaw avatar_turn sin^3(pi t)),
// "Nod" (head pitch avatar_nod sin^3(pi t)), "Sway" (hips x avatar_sway sin^3(pi t)); each starts at rest.
// vrm_avatar_scaled: vrm_avatar_colliders with Head scaled avatar_head_scale and the hair's translations and
// the colliders' offsets and tails given in its scaled units (the same world pose; the radii are not scaled:
// three-vrm takes them as they are).
// vrm_avatar_center and vrm0_avatar_center: vrm_avatar and vrm0_avatar with the spring's `center` on Hips,
// their Sway turning the hips too (yaw avatar_center_yaw sin^3(pi t)): the hair then moves with the hips,
// which a world-space bake does not do.
inline constexpr int avatar_hair_joints = 4;
inline constexpr double avatar_hair_segment = 0.06;
inline const Vec3 avatar_head{0.0, 0.5, 0.0};
inline const Vec3 avatar_hair_root{0.0, 0.06, -0.13};
inline constexpr double avatar_stiffness = 1.0, avatar_gravity_power = 0.5, avatar_drag_force = 0.4, avatar_hit_radius = 0.015;
inline const Vec3 avatar_sphere_offset{0.0, 0.06, 0.0};  // on Head
inline constexpr double avatar_sphere_radius = 0.12;
inline const Vec3 avatar_capsule_offset{0.0, -0.04, -0.02}, avatar_capsule_tail{0.0, -0.2, -0.02};  // on Head
inline constexpr double avatar_capsule_radius = 0.09;
inline constexpr double avatar_clip = 2.5, avatar_settle = 0.5, avatar_key_rate = 60;
inline constexpr double avatar_turn = 40 * pi / 180, avatar_nod = 25 * pi / 180, avatar_sway = 0.08;
inline constexpr double avatar_center_yaw = 90 * pi / 180;
inline constexpr double avatar_head_scale = 2;
inline double avatar_wave(double t) { return t >= avatar_clip - avatar_settle ? 0.0 : std::pow(std::sin(pi * t), 3); }

// passthrough: every channel kind the writer must carry over.
//   Mass: translation appendix_a at passthrough_keys (LINEAR), scale 1 + passthrough_scale (LINEAR)
//   Spinner: rotation about +Y by angle(t) (LINEAR), Spinner2: the same angle (CUBICSPLINE, exact tangents)
//   Morph: weights w0 = 0.5 + 0.5 cos(w t), w1 = 0.5 - 0.5 cos(w t) (LINEAR)
inline const Keys passthrough_keys{0.0, 2.0, 9};
inline const Spring passthrough_scale{{0.2, -0.1, 0.2}, {0.0, 0.3, 0.0}, 2.0, 0.0};
inline const Spring passthrough_angle{{1.0, 0.0, 0.0}, {0.0, 0.0, 0.0}, 1.5, 0.0};  // x component, rad
inline constexpr double passthrough_weight_omega = 1.5;

inline std::array<double, 4> passthrough_rotation(double t) {
  const double a = passthrough_angle.position(t)[0];
  return {0.0, std::sin(a / 2), 0.0, std::cos(a / 2)};
}
inline std::array<double, 4> passthrough_rotation_rate(double t) {
  const double a = passthrough_angle.position(t)[0], da = passthrough_angle.velocity(t)[0];
  return {0.0, 0.5 * da * std::cos(a / 2), 0.0, -0.5 * da * std::sin(a / 2)};
}
inline std::array<double, 2> passthrough_weights(double t) {
  const double c = std::cos(passthrough_weight_omega * t);
  return {0.5 + 0.5 * c, 0.5 - 0.5 * c};
}

// spring_damped15: a decaying bounce as an animator keys it, zeta = 0.15, 6 LINEAR keys over 5 s.
inline const Spring damped15_spring{{1.0, 0.0, 0.0}, {0.0, 1.5, 0.0}, 2.0, 0.15};
inline const Keys damped15_keys{0.0, 5.0, 6};

// holds: what the animator means, not physics.
//   Hold:  y = hold_y[i] at t = i (LINEAR): 0 -> 1, held over keys 1..3, back to 0
//   Step:  appendix_a at step_keys (STEP)
//   Still: every key at still_position (LINEAR), a constant track
inline constexpr std::array<double, 5> hold_y{0.0, 1.0, 1.0, 1.0, 0.0};
inline constexpr int hold_first = 1, hold_last = 3;  // the held keys
inline const Keys step_keys{0.0, 3.0, 7};
inline const Vec3 still_position{0.5, 1.0, -0.25};
inline const Keys still_keys{0.0, 2.0, 5};

// demo: the README demo - one node whose keys lie on a spring and two whose keys lie on none, so the bake
// shows both solvers: Spring is answered in closed form (no training), Bounce and Sway train the network and
// learn their stiffness (each has more keys per axis than a start state, a frequency and a damping need).
struct DemoMass {
  const char* name;
  Spring spring;
  Keys keys;
};
inline const DemoMass demo_spring{"Spring", {{0.0, 1.5, 0.0}, {0.0, 0.0, 3.0}, 2.0, 0.0}, {0.0, 3.0, 5}};

// Bounce: a settling bounce keyed by eye - the keys of a damped spring (zeta 0.15), each then moved by hand
// by demo_bounce_nudge[i] (x, and half of it the other way in y): every key is off that spring by up to
// 8 cm, so no free oscillation meets them and the network trains, ending near the spring it was drawn from.
inline const Spring demo_bounce_spring{{1.0, 0.0, 0.0}, {0.0, 1.5, 0.0}, 2.0, 0.15};
inline const Keys demo_bounce_keys{0.0, 5.0, 9};
inline constexpr std::array<double, 9> demo_bounce_nudge{0.0, 0.08, -0.06, 0.05, -0.07, 0.04, 0.06, -0.05, 0.03};
inline Vec3 demo_bounce_key(int i) {
  const Vec3 x = demo_bounce_spring.position(demo_bounce_keys.time(i));
  return {x[0] + demo_bounce_nudge[i], x[1] - 0.5 * demo_bounce_nudge[i], x[2]};
}

// Sway: a branch swaying at two frequencies at once, the sum of two springs (1.5 and 3 rad/s), keyed every
// 1/3 s over 4 s: a single spring has one frequency, so none passes through these keys; the learned one lies
// between the two.
inline const std::array<Spring, 2> demo_sway{{{{0.6, 0.0, 0.0}, {0.0, 0.0, 0.45}, 1.5, 0.0},
                                              {{0.0, 0.0, 0.0}, {0.6, 0.3, 0.0}, 3.0, 0.0}}};
inline const Keys demo_sway_keys{0.0, 4.0, 13};
inline Vec3 demo_sway_position(double t) {
  const Vec3 a = demo_sway[0].position(t), b = demo_sway[1].position(t);
  return {a[0] + b[0], a[1] + b[1], a[2] + b[2]};
}

// torsion: rotational springs. Quaternions x, y, z, w; qmul is the Hamilton product and
// qexp(r) = exp(r/2) = (sin(|r|/2) r/|r|, cos(|r|/2)), the rotation by |r| about r.
using Quat = std::array<double, 4>;
inline Quat qmul(const Quat& a, const Quat& b) {
  return {a[3] * b[0] + a[0] * b[3] + a[1] * b[2] - a[2] * b[1], a[3] * b[1] - a[0] * b[2] + a[1] * b[3] + a[2] * b[0],
          a[3] * b[2] + a[0] * b[1] - a[1] * b[0] + a[2] * b[3], a[3] * b[3] - a[0] * b[0] - a[1] * b[1] - a[2] * b[2]};
}
inline Quat qexp(const Vec3& r) {
  const double a = std::sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
  const double s = a > 0 ? std::sin(a / 2) / a : 0.5;
  return {s * r[0], s * r[1], s * r[2], std::cos(a / 2)};
}

// A single-axis torsional oscillator (exact for the rotational spring at any angle): node "Single" (and
// "Flipped", "Cubic", "Stepped") turns about torsion_axis by angle(t) relative to its rest rotation,
//   q(t) = torsion_rest * qexp(torsion_axis angle(t)),  angle(t) = torsion_angle.position(t)[0]
// with an amplitude of 120 degrees.
inline const Vec3 torsion_axis{1.0 / 3.0, 2.0 / 3.0, 2.0 / 3.0};
inline const Quat torsion_rest{0.0, 0.0, 0.25881904510252074, 0.96592582628906831};  // 30 degrees about +Z
inline const Spring torsion_angle{{2.0 * pi / 3.0, 0.0, 0.0}, {0.0, 0.0, 0.0}, 2.0, 0.0};
inline const Keys torsion_keys{0.0, 1.5 * pi, 7};  // 1.5 periods, a key every 90 degrees of phase

inline Quat torsion_rotation(double t) {
  const double a = torsion_angle.position(t)[0];
  return qmul(torsion_rest, qexp({torsion_axis[0] * a, torsion_axis[1] * a, torsion_axis[2] * a}));
}
// dq/dt = torsion_rest * d/dt qexp(axis angle) = torsion_rest * (cos(a/2) axis, -sin(a/2)) angle'/2.
inline Quat torsion_rotation_rate(double t) {
  const double a = torsion_angle.position(t)[0], da = torsion_angle.velocity(t)[0];
  const double c = 0.5 * da * std::cos(a / 2);
  return qmul(torsion_rest, {c * torsion_axis[0], c * torsion_axis[1], c * torsion_axis[2], -0.5 * da * std::sin(a / 2)});
}

// A damped 3-axis torsion at small angles (node "Damped", rest rotation identity): the rotation vector is
// the damped spring theta(t) = torsion_damped.position(t), the exact solution of the linear model.
inline const Spring torsion_damped{{0.10, -0.05, 0.08}, {0.10, 0.20, -0.15}, 2.0, 0.1};
inline const Keys torsion_damped_keys{0.0, 2.0 * 2.0 * pi / (2.0 * std::sqrt(1.0 - 0.1 * 0.1)), 13};
inline Quat torsion_damped_rotation(double t) { return qexp(torsion_damped.position(t)); }

// torsion_holds: the single-axis oscillator of "Single" with a hold (node "HeldTurn", LINEAR, rest
// torsion_rest): angle A cos(w t) swings from +A to -A over half a period P = pi / w, stays at -A for
// torsion_hold_seconds, then swings back the same way, each swing starting and ending at rest - a spring
// motion on either side of the hold. A key every 45 degrees of phase, the hold keyed at its ends and
// middle; keys torsion_hold_flipped are stored as -q (the same rotation), one of them inside the hold.
inline constexpr double torsion_hold_seconds = 1.0;
inline constexpr int torsion_hold_first = 4, torsion_hold_last = 6;  // the held keys
inline constexpr std::array<int, 2> torsion_hold_flipped{5, 8};
inline double torsion_hold_angle(double t) {
  const double A = torsion_angle.x0[0], w = torsion_angle.omega, P = pi / w;
  if (t <= P) return A * std::cos(w * t);
  if (t <= P + torsion_hold_seconds) return -A;
  return A * std::cos(w * (t - torsion_hold_seconds));
}
inline std::array<double, 11> torsion_hold_times() {
  const double P = pi / torsion_angle.omega, H = torsion_hold_seconds;
  return {0, P / 4, P / 2, 3 * P / 4, P, P + H / 2, P + H, P + H + P / 4, P + H + P / 2, P + H + 3 * P / 4, 2 * P + H};
}
inline Quat torsion_hold_rotation(double t) {
  const double a = torsion_hold_angle(t);
  return qmul(torsion_rest, qexp({torsion_axis[0] * a, torsion_axis[1] * a, torsion_axis[2] * a}));
}

// few_keys: what animators key with few keys (node "Few*", animation "FewKeys"), each track's keys too few
// to determine a spring's stiffness or damping, or (Stiff5) just enough to show its oscillation:
//   translation (values in m, times in s):
//     Lift2   LINEAR, 2 keys: (0, 0, 0) at 0 -> (0, 1, 0.2) at 1.25
//     Drift2  LINEAR, 2 keys over 10 s, far from the parent origin: (100, 2, -1) -> (101, -3, 0.5)
//     Hop3    LINEAR, 3 keys at uneven times: (0, 0, 0) at 0, (0.5, 1, 0) at 0.8, (1, 0, 0) at 2
//     Ease2   CUBICSPLINE, 2 keys with zero tangents (ease in and out): (0, 0, 0) at 0 -> (2, 0, 0) at 1
//     Stiff5  LINEAR, 5 keys at 0, 1, 2, 3, 4 on few_stiff (2.9 rad/s: a half period of 1.08 s)
//   rotation (about few_axis from the identity, angles in degrees):
//     Lid2    LINEAR, 2 keys 180 apart over 1.25 s, stored as BoxAnimated's lid: (0, 0, 0, -1) -> (1, 0, 0, 0)
//     Nod2    LINEAR, 2 keys, 0 -> 4 over 0.5 s
//     Turn3   LINEAR, 3 keys: 0 at 0, 60 at 0.6, 100 at 2
//     Swing2  CUBICSPLINE, 2 keys with zero tangents: 0 -> 90 over 0.8 s
//   Dense   LINEAR translation, 400 keys over 4 s on few_stiff: denser than physics adds to (kept as it is)
inline const Spring few_stiff{{1.0, 0.4, -0.3}, {-0.5, 2.0, 1.0}, 2.9, 0.0};
inline const Keys few_stiff_keys{0.0, 4.0, 5};
inline const Keys few_dense_keys{0.0, 4.0, 400};
inline const Vec3 few_axis{0.0, 0.6, 0.8};

}  // namespace pinnbake::testdata
