// A cheap classical estimate of the spring's frequency (and damping) from the keys, to start a learnable
// stiffness in the right basin: for each trial (omega, zeta) the keys are fitted by linear least squares
// with the analytic solution about the anchor,
//     y(tau) = c + e^{-zeta omega tau} (A cos(omega_d tau) + B sin(omega_d tau)),  omega_d = omega sqrt(1 - zeta^2)
// (c = anchor + g / omega^2, or free per axis when the anchor is learned), key positions and key
// velocities each giving equations (a velocity-only key: one); the trial with the smallest residual wins after a log scan of omega (and a grid of zeta)
// and a refinement by Brent's minimisation (to round-off where the keys lie near a spring). All in the
// unit problem (fit/problem.h).
#pragma once

#include <Eigen/Core>
#include <vector>

#include <Eigen/StdVector>

#include "fit/problem.h"

namespace pinnbake::fit {

// The largest damping ratio the estimate tries: its free oscillation is an underdamped one.
constexpr double kMaxZeta = 0.99;

struct SpringEstimate {
  bool identifiable = false;  // false: no more equations than unknowns, omega2/gamma are the fallbacks given
  double omega2 = 0;          // (omega T)^2
  double gamma = 0;           // 2 zeta omega T
  double rms = 0;             // RMS residual of the best trial (unit positions)
  // The scan's best frequency was faster than the keys show (shown_omega) without the evidence
  // kFastEvidence asks for: the estimate is the best frequency the keys do show.
  bool fast_rejected = false;
};

// The fastest oscillation a set of keys can show without sampling it: a half period as long as the longest
// key interval (unit time). Faster frequencies meet a few keys as well as slow ones by turning between
// them (two keys of a lid 180 degrees apart are met by one whole extra turn); the estimate takes one only
// when the keys demand it (kFastEvidence).
double shown_omega(const std::vector<UnitKey>& keys);

// A frequency faster than shown_omega is taken only when the best one at or below it misses the keys by
// more than kFastEvidence times as much (RMS) and by more than kFastMiss of the keys' extent: keys that
// sample the oscillation (short intervals somewhere) identify it, keys that merely allow it do not.
constexpr double kFastEvidence = 10;
constexpr double kFastMiss = 1e-3;

struct EstimateOptions {
  Eigen::Vector3d anchor = Eigen::Vector3d::Zero();
  bool anchor_free = false;
  Eigen::Vector3d gravity = Eigen::Vector3d::Zero();
  bool scan_damping = false;
  double gamma = 0;            // used when not scanning
  double fallback_omega2 = 0;  // returned when not identifiable
  bool prefer_shown = true;    // shown_omega's rule; off: the scan's best up to the keys' Nyquist rate
};

SpringEstimate estimate_spring(const std::vector<UnitKey>& keys, const EstimateOptions& options);

// Whether the keys hold more values per axis than a free oscillation's own unknowns (start position and
// velocity, the anchor's offset when it is learned, and the frequency when it is learned too). With no
// more than those, every frequency (or, with the frequency learned, every damping: a 1-D family of
// exact fits) meets the keys exactly: it cannot be learned from them. testdata/holds.gltf's stretch
// arriving at its hold (3 values) had stiffness and damping picked by the scan's rounding.
bool overdetermined(const std::vector<UnitKey>& keys, bool anchor_free, bool omega_learned = false);

// Key values per axis: one per position, one per velocity.
int key_equations(const std::vector<UnitKey>& keys);

// The stiffness held where the keys cannot determine it (rad per unit clip): among the free oscillations
// through the keys the slowest is the one with the least motion between them (in the limit, the keys
// joined by free motion: a straight line, or a parabola under gravity), so a two-key track moves from one
// key to the next without turns the keys do not show.
// 0.01 rad per clip bows the path towards the anchor by omega^2 / 8 = 1.25e-5 of the keys' distance from it.
constexpr double kLeastMotionOmega = 1e-2;

// The least-squares free oscillation at one trial (omega, zeta < 1, unit problem):
//     y(tau) = c + e^{-zeta omega tau} (A cos(omega_d tau) + B sin(omega_d tau))  per axis,
// c the anchor's offset (or free per axis). It solves the spring's equation exactly for that omega and
// damping whatever the coefficients, so it is also the spring fit's baseline (fit/key_correction.h).
struct FreeOscillation {
  double decay = 0, omega_d = 0;
  Eigen::Vector3d c = Eigen::Vector3d::Zero(), A = Eigen::Vector3d::Zero(), B = Eigen::Vector3d::Zero();
  double residual = 0;  // sum of squares of the key misses (positions and velocities)
  int equations = 0;    // key values per axis behind it
  // Columns y, y', y'' at tau.
  Eigen::Matrix3d at(double tau) const;
};
FreeOscillation free_oscillation(const std::vector<UnitKey>& keys, const EstimateOptions& options, double omega, double zeta);

// Residual sum of squares of the least-squares fit at one trial, for tests and the refinement.
double spring_fit_residual(const std::vector<UnitKey>& keys, const EstimateOptions& options, double omega, double zeta);

// The same residual by the normal equations of the trial's <= 3 columns (Cholesky), for the scan's trials
// that spring_scan_value's bounds do not rule out: no design matrix or orthogonalisation, ~2x cheaper. Squaring the condition number costs digits
// only near an exact fit, where the scan's neighbouring samples differ by far more; the refinement after the
// scan uses spring_fit_residual. NaN when a column depends on the ones before it by free_oscillation's test
// (the scan then asks spring_fit_residual).
double spring_scan_residual(const std::vector<UnitKey>& keys, const EstimateOptions& options, double omega, double zeta);

// sin and cos of x[0 .. n-1] into s and c, for the scan's thousands of trials: Cephes' polynomials on
// [-pi/4, pi/4] after a three-part Cody-Waite reduction, branch-free (libm's sincos is a call
// per angle, with its rounding-mode switches). Within 2 ulp of libm's for |x| < 1e5 (the scan's angles are below
// its Nyquist rate times the clip), not bit-identical to it.
void sin_cos(const double* x, double* s, double* c, int n);

// spring_scan_residual's value from sin_cos and a vectorised exp, with a bound on how far it can lie from
// spring_scan_residual's own value (`bound`: from the round-off of both, grown with the normal matrix's
// pivots' loss of accuracy). The scan takes it for every trial and recomputes exactly only the trials that
// the bounds cannot rule out as the best, so it chooses the trial the exact scan would. residual NaN where
// the columns come near free_oscillation's dependence test (the exact scan may fall back to
// spring_fit_residual there): such a trial is always recomputed.
struct ScanValue {
  double residual = 0, bound = 0;
};
ScanValue spring_scan_value(const std::vector<UnitKey>& keys, const EstimateOptions& options, double omega, double zeta);

// The least-bending curve through the keys over the unit clip [0, 1]: per axis the minimiser of the
// integral of (f'' - g)^2 subject to the keys' positions and velocities, which is the spring objective's
// optimum as the stiffness goes to 0 without damping (the least-motion prior, kLeastMotionOmega). Its
// Euler-Lagrange equation f'''' = 0 makes it a cubic between keys (plus g tau^2 / 2), C2 where no velocity
// is keyed, with free ends (f'' = g) and straight past the first and last key. Solved exactly: one small
// KKT system of the pieces' coefficients and the constraints. `valid` is false without a position key
// (the level is then undetermined).
struct LeastBending {
  bool valid = false;
  std::vector<double> knots;                 // 0, the key times, 1 (duplicates dropped)
  std::vector<Eigen::Matrix<double, 4, 3>> pieces;  // per knot interval: a, b, c, d per axis in s = tau - knot
  Eigen::Vector3d gravity = Eigen::Vector3d::Zero();
  // Columns y, y', y'' at tau.
  Eigen::Matrix3d at(double tau) const;
};
LeastBending least_bending(const std::vector<UnitKey>& keys, const Eigen::Vector3d& gravity);

}  // namespace pinnbake::fit
