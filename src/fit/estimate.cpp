#include "fit/estimate.h"

#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <cstdint>
#include <iterator>
#include <cmath>
#include <functional>

namespace pinnbake::fit {

namespace {

constexpr double kMinOmega = 0.1;  // rad per clip: slower motion is a straight line over the clip
constexpr int kOmegaSamples = 600;  // log scan
// ... thinned to this spacing (rad per clip) where it is finer: a free oscillation's fit to the keys
// changes with omega through its phase over the clip (omega tau, tau <= 1), so its residual's basins are
// as wide in omega at any frequency, and the log scan's spacing there (its step times omega, about this
// near omega 10 on most clips) resolves them at high frequencies already.
constexpr double kOmegaSpacing = 0.1;
constexpr double kZetaGrid[] = {0, 0.01, 0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.7, 0.9};  // <= kMaxZeta
constexpr int kRefineRounds = 3;
// The refinement's minimisations (brent below): their tolerance in log omega and zeta (relative to
// 1 + |x|), and a cap on the evaluations. Where the keys' best residual (RMS, unit positions) is above
// kPreciseRms the estimate only starts training, which moves it far more than kStartTolerance; at or below
// it the keys may lie on a spring (the closed form answers keys within the stop's tolerance, 6e-4 of the
// extent by default) and the refinement is redone to round-off. Round-off tolerance everywhere costs
// as many evaluations as golden sections: the bracket can only close on noise.
constexpr double kStartTolerance = 1e-9;
constexpr double kPreciseTolerance = 1e-15;
constexpr double kPreciseRms = 1e-2;
constexpr int kBrentIterations = 100;

int equations(const std::vector<UnitKey>& keys) {
  int e = 0;
  for (const UnitKey& k : keys) e += (k.has_position ? 1 : 0) + (k.has_velocity ? 1 : 0);
  return e;
}

// Brent's minimisation on [a, b] to the tolerance tol (golden sections with parabolic steps; Brent,
// "Algorithms for Minimization without Derivatives", 1973, ch. 5): the best point found once the bracket
// is within about 4 tol (1 + |x|) of it. Keys on a spring make the residual a parabola about its minimum
// at 0, where the parabolic steps land on the minimum to round-off.
double brent(const std::function<double(double)>& f, double a, double b, double tol) {
  const double c = 0.5 * (3 - std::sqrt(5.0));
  double x = a + c * (b - a), w = x, v = x, fx = f(x), fw = fx, fv = fx, d = 0, e = 0;
  for (int it = 0; it < kBrentIterations; ++it) {
    const double m = 0.5 * (a + b), tol1 = tol * (1 + std::abs(x)), tol2 = 2 * tol1;
    if (std::abs(x - m) <= tol2 - 0.5 * (b - a)) break;
    bool parabolic = false;
    if (std::abs(e) > tol1) {
      // The parabola through (v, fv), (w, fw), (x, fx): its vertex at x + p / q.
      const double r = (x - w) * (fx - fv);
      double q = (x - v) * (fx - fw), p = (x - v) * q - (x - w) * r;
      q = 2 * (q - r);
      if (q > 0) p = -p;
      else q = -q;
      const double last = e;
      e = d;
      // Taken where it falls inside the bracket and moves less than half the step before last.
      if (std::abs(p) < std::abs(0.5 * q * last) && p > q * (a - x) && p < q * (b - x)) {
        d = p / q;
        const double u = x + d;
        if (u - a < tol2 || b - u < tol2) d = x < m ? tol1 : -tol1;
        parabolic = true;
      }
    }
    if (!parabolic) {
      e = (x < m ? b : a) - x;
      d = c * e;
    }
    const double u = x + (std::abs(d) >= tol1 ? d : (d > 0 ? tol1 : -tol1));
    const double fu = f(u);
    if (fu <= fx) {
      (u < x ? b : a) = x;
      v = w, fv = fw, w = x, fw = fx, x = u, fx = fu;
    } else {
      (u < x ? a : b) = u;
      if (fu <= fw || w == x) {
        v = w, fv = fw, w = u, fw = fu;
      } else if (fu <= fv || v == x || v == w) {
        v = u, fv = fu;
      }
    }
  }
  return x;
}

// A column this much shorter than itself after removing the earlier ones is dependent on them.
constexpr double kDependent = 1e-10;

// One trial (omega, zeta < 1) of the free oscillation: its decay, damped frequency and level, and the
// least-squares rows each key gives (its position's, then its velocity's: the columns e cos, e sin and the
// free level's 1 or 0, and the target). Both solves below build their problem from it.
struct Trial {
  using Row = std::array<double, 3>;
  Trial(const EstimateOptions& o, double omega, double zeta)
      : decay(zeta * omega), omega_d(omega * std::sqrt(std::max(0.0, 1 - zeta * zeta))),
        offset(o.anchor + o.gravity / (omega * omega)), anchor_free(o.anchor_free) {}
  template <class F>
  void rows(const UnitKey& k, F&& row) const {
    const double e = std::exp(-decay * k.tau), c = std::cos(omega_d * k.tau), s = std::sin(omega_d * k.tau);
    if (k.has_position) row(Row{e * c, e * s, 1}, anchor_free ? k.y : Eigen::Vector3d(k.y - offset));
    if (k.has_velocity) row(Row{e * (-decay * c - omega_d * s), e * (-decay * s + omega_d * c), 0}, k.v);
  }
  double decay, omega_d;
  Eigen::Vector3d offset;
  bool anchor_free;
};

// The least-squares trial with matrices of at most MaxRows rows: on the stack for the usual key counts,
// and by Gram-Schmidt on its <= 3 columns, since the scan solves thousands of trials per fit (with heap
// matrices and Eigen's pivoting QR, a quarter of a 256-spring bake's CPU).
template <int MaxRows>
FreeOscillation solve_trial(const std::vector<UnitKey>& keys, const EstimateOptions& o, double omega, double zeta) {
  using Design = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, MaxRows, 3>;
  using Targets = Eigen::Matrix<double, Eigen::Dynamic, 3, 0, MaxRows, 3>;
  using Coefficients = Eigen::Matrix<double, Eigen::Dynamic, 3, 0, 3, 3>;
  const int unknowns = o.anchor_free ? 3 : 2;
  const int rows = equations(keys);
  const Trial trial(o, omega, zeta);
  FreeOscillation fo;
  fo.equations = rows;
  fo.decay = trial.decay;
  fo.omega_d = trial.omega_d;
  Design A(rows, unknowns);
  Targets b(rows, 3);
  int r = 0;
  for (const UnitKey& k : keys)
    trial.rows(k, [&](const Trial::Row& a, const Eigen::Vector3d& target) {
      for (int j = 0; j < unknowns; ++j) A(r, j) = a[static_cast<std::size_t>(j)];
      b.row(r) = target.transpose();
      ++r;
    });
  // Q R = A by modified Gram-Schmidt, each column orthogonalised twice ("twice is enough"); a column
  // dependent on the ones before it (e.g. sin at a single key at tau = 0) gets a zero coefficient.
  Design Q = A;
  Eigen::Matrix3d R = Eigen::Matrix3d::Zero();
  bool dependent[3] = {false, false, false};
  for (int j = 0; j < unknowns; ++j) {
    for (int pass = 0; pass < 2; ++pass)
      for (int i = 0; i < j; ++i) {
        if (dependent[i]) continue;
        const double rij = Q.col(i).dot(Q.col(j));
        R(i, j) += rij;
        Q.col(j) -= rij * Q.col(i);
      }
    const double norm = Q.col(j).norm();
    if (!(norm > kDependent * A.col(j).norm())) {
      dependent[j] = true;
      continue;
    }
    R(j, j) = norm;
    Q.col(j) /= norm;
  }
  Coefficients x = Coefficients::Zero(unknowns, 3);
  for (int j = unknowns - 1; j >= 0; --j) {
    if (dependent[j]) continue;
    Eigen::RowVector3d v = Q.col(j).transpose() * b;
    for (int i = j + 1; i < unknowns; ++i) v -= R(j, i) * x.row(i);
    x.row(j) = v / R(j, j);
  }
  fo.residual = (A * x - b).squaredNorm();
  fo.A = x.row(0).transpose();
  fo.B = x.row(1).transpose();
  fo.c = o.anchor_free ? Eigen::Vector3d(x.row(2).transpose()) : trial.offset;
  return fo;
}

constexpr int kStackRows = 64;

}  // namespace

FreeOscillation free_oscillation(const std::vector<UnitKey>& keys, const EstimateOptions& o, double omega, double zeta) {
  return equations(keys) <= kStackRows ? solve_trial<kStackRows>(keys, o, omega, zeta) : solve_trial<Eigen::Dynamic>(keys, o, omega, zeta);
}

Eigen::Matrix3d FreeOscillation::at(double tau) const {
  const double e = std::exp(-decay * tau), cs = std::cos(omega_d * tau), sn = std::sin(omega_d * tau);
  const double d = decay, w = omega_d, q = d * d - w * w;
  Eigen::Matrix3d y;
  y.col(0) = c + e * (A * cs + B * sn);
  y.col(1) = e * ((w * B - d * A) * cs - (d * B + w * A) * sn);
  y.col(2) = e * ((q * A - 2 * d * w * B) * cs + (q * B + 2 * d * w * A) * sn);
  return y;
}

double spring_fit_residual(const std::vector<UnitKey>& keys, const EstimateOptions& o, double omega, double zeta) {
  return free_oscillation(keys, o, omega, zeta).residual;
}

double spring_scan_residual(const std::vector<UnitKey>& keys, const EstimateOptions& o, double omega, double zeta) {
  const int n = o.anchor_free ? 3 : 2;
  const Trial trial(o, omega, zeta);
  double G[3][3] = {};
  Eigen::Vector3d H[3] = {Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()};
  double bb = 0;
  for (const UnitKey& k : keys)
    trial.rows(k, [&](const Trial::Row& a, const Eigen::Vector3d& b) {
      for (std::size_t i = 0; i < static_cast<std::size_t>(n); ++i) {
        for (std::size_t j = 0; j <= i; ++j) G[i][j] += a[i] * a[j];
        H[i] += a[i] * b;
      }
      bb += b.squaredNorm();
    });
  double L[3][3] = {};
  Eigen::Vector3d z[3];
  double projected = 0;
  for (int j = 0; j < n; ++j) {
    double d = G[j][j];
    for (int k = 0; k < j; ++k) d -= L[j][k] * L[j][k];
    if (!(d > kDependent * kDependent * G[j][j])) return NAN;
    L[j][j] = std::sqrt(d);
    for (int i = j + 1; i < n; ++i) {
      double v = G[i][j];
      for (int k = 0; k < j; ++k) v -= L[i][k] * L[j][k];
      L[i][j] = v / L[j][j];
    }
    z[j] = H[j];
    for (int k = 0; k < j; ++k) z[j] -= L[j][k] * z[k];
    z[j] /= L[j][j];
    projected += z[j].squaredNorm();
  }
  return std::max(0.0, bb - projected);
}

namespace {

// Cephes' sin and cos: pi / 4 in three parts (the first two with trailing zero bits, so y * DP1 and y * DP2
// are exact for the octant counts of |x| < 1e5) and the minimax polynomials on [-pi/4, pi/4].
constexpr double kFourOverPi = 1.27323954473516268615;
constexpr double kDP1 = 7.85398125648498535156e-1, kDP2 = 3.77489470793079817668e-8, kDP3 = 2.69515142907905952645e-15;
constexpr double kSin[] = {1.58962301576546568060e-10, -2.50507477628578072866e-8, 2.75573136213857245213e-6,
                           -1.98412698295895385996e-4, 8.33333333332211858878e-3, -1.66666666666666307295e-1};
constexpr double kCos[] = {-1.13585365213876817300e-11, 2.08757008419747316778e-9, -2.75573141792967388112e-7,
                           2.48015872888517045348e-5, -1.38888888888730564116e-3, 4.16666666666665929218e-2};
// Below this ratio of a pivot to its column's squared norm the exact scan's dependence test (kDependent^2)
// is near enough that the two computations could disagree on it.
constexpr double kNearDependent = 1e6 * kDependent * kDependent;
// sin_cos's range.
constexpr double kMaxAngle = 1e5;
// The bound's safety factor over unit round-off per row and per pivot's loss of accuracy.
constexpr double kBoundFactor = 64 * 2.220446049250313e-16;

}  // namespace

void sin_cos(const double* x, double* s, double* c, int n) {
  for (int i = 0; i < n; ++i) {
    const double ax = std::abs(x[i]);
    auto q = static_cast<std::int64_t>(ax * kFourOverPi);
    q += q & 1;  // the even octant count: z in [-pi/4, pi/4]
    const double y = static_cast<double>(q);
    const double z = ((ax - y * kDP1) - y * kDP2) - y * kDP3, zz = z * z;
    const double ps = z + z * zz * (((((kSin[0] * zz + kSin[1]) * zz + kSin[2]) * zz + kSin[3]) * zz + kSin[4]) * zz + kSin[5]);
    const double pc = 1 - 0.5 * zz + zz * zz * (((((kCos[0] * zz + kCos[1]) * zz + kCos[2]) * zz + kCos[3]) * zz + kCos[4]) * zz + kCos[5]);
    const int octant = static_cast<int>(q & 7);  // 0, 2, 4 or 6
    const bool swap = (octant & 2) != 0;
    const double sv = swap ? pc : ps, cv = swap ? ps : pc;
    const double sin_sign = ((octant & 4) != 0) != (x[i] < 0) ? -1.0 : 1.0;
    const double cos_sign = (((octant >> 1) ^ (octant >> 2)) & 1) != 0 ? -1.0 : 1.0;
    s[i] = sin_sign * sv;
    c[i] = cos_sign * cv;
  }
}

namespace {

// The trials spring_scan_value's vectorised sums take at once, one per lane.
constexpr int kLane = 8;
using Lane = Eigen::Array<double, kLane, 1>;
// The keys as those sums read them: times and values of the position keys and of the velocity keys, one
// array per axis.
struct ScanKeys {
  std::vector<double> tp, y[3], tv, v[3];
  int np = 0, nv = 0;  // position and velocity rows
  double latest = 0;   // the largest |tau|
  explicit ScanKeys(const std::vector<UnitKey>& keys) {
    for (const UnitKey& k : keys) {
      latest = std::max(latest, std::abs(k.tau));
      if (k.has_position) {
        tp.push_back(k.tau);
        for (int a = 0; a < 3; ++a) y[a].push_back(k.y[a]);
      }
      if (k.has_velocity) {
        tv.push_back(k.tau);
        for (int a = 0; a < 3; ++a) v[a].push_back(k.v[a]);
      }
    }
    np = static_cast<int>(tp.size()), nv = static_cast<int>(tv.size());
  }
};

// The values of `count` <= kLane trials (omega[i], zeta[i]) at once, a trial per lane: the normal
// equations' sums run down the keys with every lane a trial's, and each lane's Cholesky on its n <= 3
// columns runs beside the others', so a trial costs its share of one pass over the keys. A pass per
// trial with the keys in the lanes paid for padded lanes and for sums across lanes, which for the few keys
// most tracks have cost more than the sums themselves. The columns (e cos, e sin, the level's 1; 0 on
// velocity rows) are the same numbers either way; only the order of the sums differs, which the bound
// covers.
void scan_values(const ScanKeys& sk, const EstimateOptions& o, const double* omega, const double* zeta, int count, ScanValue* out) {
  const int n = o.anchor_free ? 3 : 2;
  Lane w, z;
  for (int l = 0; l < kLane; ++l) {
    const int i = std::min(l, count - 1);  // unused lanes repeat the last trial
    w[l] = omega[i], z[l] = zeta[i];
  }
  // Trial's numbers, lane by lane.
  const Lane decay = z * w;
  const Lane damped = w * (1 - z * z).max(0.0).sqrt();
  using Mask = Eigen::Array<bool, kLane, 1>;
  const Mask in_range = damped * sk.latest < kMaxAngle;
  const Lane wd = in_range.select(damped, 0.0);  // sin_cos's range; such a trial's value is NaN below
  Lane offset[3];
  for (int a = 0; a < 3; ++a) offset[a] = o.anchor[a] + o.gravity[a] / (w * w);

  Lane G[3][3], H[3][3], sq = Lane::Zero();
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) G[i][j].setZero(), H[i][j].setZero();
  G[2][2].setConstant(sk.np);
  Lane arg, sn, cs, ec, es;
  const auto columns = [&](double tau) {
    arg = wd * tau;
    sin_cos(arg.data(), sn.data(), cs.data(), kLane);
    const Lane e = (-decay * tau).exp();
    ec = e * cs, es = e * sn;
  };
  for (int k = 0; k < sk.np; ++k) {
    columns(sk.tp[static_cast<std::size_t>(k)]);
    G[0][0] += ec * ec, G[1][0] += ec * es, G[1][1] += es * es, G[2][0] += ec, G[2][1] += es;
    for (int a = 0; a < 3; ++a) {
      const double y = sk.y[a][static_cast<std::size_t>(k)];
      const Lane b = o.anchor_free ? Lane::Constant(y) : Lane(y - offset[a]);
      H[0][a] += ec * b, H[1][a] += es * b, H[2][a] += b, sq += b * b;
    }
  }
  for (int k = 0; k < sk.nv; ++k) {
    columns(sk.tv[static_cast<std::size_t>(k)]);
    const Lane a0 = -decay * ec - wd * es, a1 = -decay * es + wd * ec;
    G[0][0] += a0 * a0, G[1][0] += a0 * a1, G[1][1] += a1 * a1;
    for (int a = 0; a < 3; ++a) {
      const double v = sk.v[a][static_cast<std::size_t>(k)];
      H[0][a] += a0 * v, H[1][a] += a1 * v, sq += v * v;
    }
  }

  // Cholesky of G, the targets' projections onto its columns, per lane.
  Lane L[3][3], Z[3][3], projected = Lane::Zero(), loss = Lane::Ones();
  Mask valid = in_range;
  for (int j = 0; j < n; ++j) {
    Lane d = G[j][j];
    for (int k = 0; k < j; ++k) d -= L[j][k] * L[j][k];
    valid = valid && d > kNearDependent * G[j][j];
    loss = loss.max(G[j][j] / d);
    L[j][j] = d.sqrt();
    for (int i = j + 1; i < n; ++i) {
      Lane v = G[i][j];
      for (int k = 0; k < j; ++k) v -= L[i][k] * L[j][k];
      L[i][j] = v / L[j][j];
    }
    for (int a = 0; a < 3; ++a) {
      Lane zj = H[j][a];
      for (int k = 0; k < j; ++k) zj -= L[j][k] * Z[k][a];
      Z[j][a] = zj / L[j][j];
      projected += Z[j][a] * Z[j][a];
    }
  }
  const Lane residual = (sq - projected).max(0.0);
  const Lane bound = kBoundFactor * (sk.np + sk.nv + 8) * loss * (sq + projected);
  for (int l = 0; l < count; ++l) out[l] = valid[l] ? ScanValue{residual[l], bound[l]} : ScanValue{NAN, NAN};
}

}  // namespace

ScanValue spring_scan_value(const std::vector<UnitKey>& keys, const EstimateOptions& o, double omega, double zeta) {
  ScanValue v;
  scan_values(ScanKeys(keys), o, &omega, &zeta, 1, &v);
  return v;
}

int key_equations(const std::vector<UnitKey>& keys) { return equations(keys); }

double shown_omega(const std::vector<UnitKey>& keys) {
  double longest = 0;
  for (std::size_t i = 1; i < keys.size(); ++i) longest = std::max(longest, keys[i].tau - keys[i - 1].tau);
  return longest > 0 ? M_PI / longest : HUGE_VAL;
}

bool overdetermined(const std::vector<UnitKey>& keys, bool anchor_free, bool omega_learned) {
  return equations(keys) > 2 + (anchor_free ? 1 : 0) + (omega_learned ? 1 : 0);
}

SpringEstimate estimate_spring(const std::vector<UnitKey>& keys, const EstimateOptions& o) {
  SpringEstimate est;
  est.omega2 = o.fallback_omega2;
  est.gamma = o.gamma;
  if (!overdetermined(keys, o.anchor_free)) return est;
  est.identifiable = true;
  const int rows = equations(keys);

  // Above the keys' Nyquist rate any frequency aliases onto a slower one that fits as well.
  double min_gap = 1;
  for (std::size_t i = 1; i < keys.size(); ++i) min_gap = std::min(min_gap, keys[i].tau - keys[i - 1].tau);
  // Two values per key (position and velocity) sample the motion twice as densely.
  const bool velocities = rows > static_cast<int>(keys.size());
  const double max_omega = std::max(2 * kMinOmega, (velocities ? 2 : 1) * M_PI / min_gap);

  const double fixed_zeta = o.gamma > 0 ? -1 : 0;  // -1: derive from gamma per omega
  auto zeta_of = [&](double omega) { return fixed_zeta < 0 ? std::min(kMaxZeta, o.gamma / (2 * omega)) : 0.0; };
  // The scan's best overall and its best at or below the fastest frequency the keys show.
  struct Best {
    double r = INFINITY, omega = kMinOmega, zeta = 0;
    int index = -1;  // on the scan's grid
    void take(double r2, double w, double z, int i) {
      if (r2 < r) r = r2, omega = w, zeta = z, index = i;
    }
  } any, shown;
  const double shown_limit = shown_omega(keys);
  const auto trial = [&](double omega, double zeta) {
    const double r = spring_scan_residual(keys, o, omega, zeta);
    return std::isnan(r) ? spring_fit_residual(keys, o, omega, zeta) : r;
  };
  const double step = std::log(max_omega / kMinOmega) / (kOmegaSamples - 1);
  // The log scan's frequencies: grid(i) = kMinOmega e^{step i}. The first pass takes those at least
  // kOmegaSpacing apart; the second the whole grid between the first pass's neighbours of its choices (of
  // `any` and of `shown`), so the choice and its refinement's bracket are the whole grid's wherever its
  // best lies in the basin the first pass found. (A first pass alone left keys on a spring with a sample
  // of nonzero damping off their frequency, from which the alternating refinement did not get back.)
  const auto grid = [&](int i) { return kMinOmega * std::exp(step * i); };
  std::vector<int> first{0};
  for (int i = 1; i < kOmegaSamples; ++i)
    if (i == kOmegaSamples - 1 || grid(i) - grid(first.back()) >= kOmegaSpacing) first.push_back(i);
  const ScanKeys scan_keys(keys);
  // One pass over grid frequencies (each with the zeta grid, or its zeta): every trial's residual by
  // scan_values, then the exact residual (`trial`) only where the bounds leave a trial a chance of beating
  // the best so far of `any` or of `shown`: in scan order, so the choice (the first smallest exact
  // residual) is the exact scan's.
  struct Sample {
    int index;
    double omega, zeta;
    ScanValue v;
  };
  const auto pass = [&](const std::vector<int>& indices) {
    std::vector<Sample> samples;
    samples.reserve(indices.size() * (o.scan_damping ? std::size(kZetaGrid) : 1));
    for (int i : indices) {
      const double omega = grid(i);
      if (o.scan_damping) {
        for (double zeta : kZetaGrid) samples.push_back({i, omega, zeta, {}});
      } else {
        samples.push_back({i, omega, zeta_of(omega), {}});
      }
    }
    for (std::size_t at = 0; at < samples.size(); at += kLane) {
      const int count = static_cast<int>(std::min<std::size_t>(kLane, samples.size() - at));
      double omega[kLane], zeta[kLane];
      for (int l = 0; l < count; ++l) omega[l] = samples[at + l].omega, zeta[l] = samples[at + l].zeta;
      ScanValue v[kLane];
      scan_values(scan_keys, o, omega, zeta, count, v);
      for (int l = 0; l < count; ++l) samples[at + l].v = v[l];
    }
    double ceiling_any = any.r, ceiling_shown = shown.r;  // no exact residual of the set's best lies above
    for (const Sample& s : samples)
      if (!std::isnan(s.v.residual)) {
        ceiling_any = std::min(ceiling_any, s.v.residual + s.v.bound);
        if (s.omega <= shown_limit) ceiling_shown = std::min(ceiling_shown, s.v.residual + s.v.bound);
      }
    for (const Sample& s : samples) {
      const bool shown_set = s.omega <= shown_limit;
      const bool uncertain = std::isnan(s.v.residual);
      const double floor = s.v.residual - s.v.bound;
      if (!uncertain && floor > ceiling_any && (!shown_set || floor > ceiling_shown)) continue;
      const double r = trial(s.omega, s.zeta);
      any.take(r, s.omega, s.zeta, s.index);
      if (shown_set) shown.take(r, s.omega, s.zeta, s.index);
    }
  };
  pass(first);
  std::vector<int> second;
  for (const Best* b : {&any, &shown}) {
    if (b->index < 0) continue;
    const auto at = std::lower_bound(first.begin(), first.end(), b->index);
    const int lo = at == first.begin() ? 0 : *(at - 1), hi = at + 1 < first.end() ? *(at + 1) : kOmegaSamples - 1;
    for (int i = lo + 1; i < hi; ++i)
      if (!std::binary_search(first.begin(), first.end(), i)) second.push_back(i);
  }
  std::sort(second.begin(), second.end());
  second.erase(std::unique(second.begin(), second.end()), second.end());
  pass(second);
  Best chosen = any;
  if (o.prefer_shown && any.omega > shown_limit && std::isfinite(shown.r)) {
    const double rms_any = std::sqrt(any.r / rows), rms_shown = std::sqrt(shown.r / rows);
    if (!(rms_shown > kFastEvidence * rms_any && rms_shown > kFastMiss)) {
      chosen = shown;
      est.fast_rejected = true;
    }
  }
  // The refinement stays on the side of shown_omega the choice was made on.
  const double refine_cap = est.fast_rejected ? std::log(shown_limit) : HUGE_VAL;
  // Refine on the log scale around the best sample, then zeta, alternately, to the tolerance tol.
  double best_omega = chosen.omega, best_zeta = chosen.zeta;
  const auto refine = [&](double tol) {
    best_omega = chosen.omega, best_zeta = chosen.zeta;
    for (int round = 0; round < kRefineRounds; ++round) {
      const double lw = std::log(best_omega);
      const double lo = lw - step, hi = std::min(lw + step, refine_cap);
      const double zeta_now = best_zeta;
      best_omega = std::exp(brent(
          [&](double l) {
            const double w = std::exp(l);
            return spring_fit_residual(keys, o, w, o.scan_damping ? zeta_now : zeta_of(w));
          },
          lo, hi, tol));
      if (o.scan_damping) best_zeta = brent([&](double z) { return spring_fit_residual(keys, o, best_omega, z); }, 0, kMaxZeta, tol);
      else best_zeta = zeta_of(best_omega);
      if (!o.scan_damping) break;
    }
    return spring_fit_residual(keys, o, best_omega, best_zeta);
  };
  double best = refine(kStartTolerance);
  // Keys near a spring may be answered by its closed form: that one is refined to round-off.
  if (std::sqrt(best / rows) <= kPreciseRms) best = refine(kPreciseTolerance);
  est.omega2 = best_omega * best_omega;
  est.gamma = 2 * best_zeta * best_omega;
  est.rms = std::sqrt(best / rows);
  return est;
}

LeastBending least_bending(const std::vector<UnitKey>& keys, const Eigen::Vector3d& g) {
  LeastBending lb;
  lb.gravity = g;
  if (std::none_of(keys.begin(), keys.end(), [](const UnitKey& k) { return k.has_position; })) return lb;
  // Knots: the clip's ends and the key times; key k sits on knot key_knot[k].
  std::vector<double>& x = lb.knots;
  x.push_back(std::min(0.0, keys.front().tau));
  std::vector<int> key_knot;
  for (const UnitKey& k : keys) {
    if (k.tau > x.back()) x.push_back(k.tau);
    key_knot.push_back(static_cast<int>(x.size()) - 1);
  }
  if (x.back() < 1) x.push_back(1);
  const int n = static_cast<int>(x.size()) - 1;  // pieces: >= 1, the knots span at least [0, 1]
  // Unknowns: a, b, c, d of each piece. Rows of A x = r (targets per axis, with gravity's g tau^2 / 2 taken out).
  std::vector<Eigen::RowVectorXd> rows;
  std::vector<Eigen::RowVector3d> targets;
  const auto value_row = [&](int piece, double s, int derivative) {
    Eigen::RowVectorXd r = Eigen::RowVectorXd::Zero(4 * n);
    const double p[4][4] = {{1, s, s * s, s * s * s}, {0, 1, 2 * s, 3 * s * s}, {0, 0, 2, 6 * s}, {0, 0, 0, 6}};
    for (int j = 0; j < 4; ++j) r(4 * piece + j) = p[derivative][j];
    return r;
  };
  const auto h = [&](int i) { return x[static_cast<std::size_t>(i) + 1] - x[static_cast<std::size_t>(i)]; };
  std::vector<const UnitKey*> position_at(static_cast<std::size_t>(n) + 1, nullptr), velocity_at(position_at);
  for (std::size_t k = 0; k < keys.size(); ++k) {
    if (keys[k].has_position) position_at[static_cast<std::size_t>(key_knot[k])] = &keys[k];
    if (keys[k].has_velocity) velocity_at[static_cast<std::size_t>(key_knot[k])] = &keys[k];
  }
  for (int j = 0; j <= n; ++j) {
    const double t = x[static_cast<std::size_t>(j)];
    const int left = j - 1, right = j < n ? j : -1;  // the pieces that meet at knot j
    if (const UnitKey* k = position_at[static_cast<std::size_t>(j)]) {
      const Eigen::RowVector3d y = (k->y - 0.5 * g * t * t).transpose();
      if (right >= 0) rows.push_back(value_row(right, 0, 0)), targets.push_back(y);
      if (left >= 0) rows.push_back(value_row(left, h(left), 0)), targets.push_back(y);
    } else if (left >= 0 && right >= 0) {
      rows.push_back(value_row(left, h(left), 0) - value_row(right, 0, 0)), targets.push_back(Eigen::RowVector3d::Zero());
    }
    if (left >= 0 && right >= 0)
      rows.push_back(value_row(left, h(left), 1) - value_row(right, 0, 1)), targets.push_back(Eigen::RowVector3d::Zero());
    if (const UnitKey* k = velocity_at[static_cast<std::size_t>(j)]) {
      const Eigen::RowVector3d v = (k->v - g * t).transpose();
      rows.push_back(right >= 0 ? value_row(right, 0, 1) : value_row(left, h(left), 1)), targets.push_back(v);
    }
  }
  const int m = static_cast<int>(rows.size()), N = 4 * n;
  // KKT of min x' Q x subject to A x = r, Q the pieces' integrals of f''^2.
  Eigen::MatrixXd K = Eigen::MatrixXd::Zero(N + m, N + m);
  for (int i = 0; i < n; ++i) {
    const double w = h(i);
    K(4 * i + 2, 4 * i + 2) = 2 * 4 * w;
    K(4 * i + 2, 4 * i + 3) = K(4 * i + 3, 4 * i + 2) = 2 * 6 * w * w;
    K(4 * i + 3, 4 * i + 3) = 2 * 12 * w * w * w;
  }
  Eigen::MatrixXd rhs = Eigen::MatrixXd::Zero(N + m, 3);
  for (int r = 0; r < m; ++r) {
    K.block(N + r, 0, 1, N) = rows[static_cast<std::size_t>(r)];
    K.block(0, N + r, N, 1) = rows[static_cast<std::size_t>(r)].transpose();
    rhs.row(N + r) = targets[static_cast<std::size_t>(r)];
  }
  const Eigen::FullPivLU<Eigen::MatrixXd> lu(K);
  if (lu.rank() < N + m) return lb;  // e.g. a velocity key contradicting a position key at the same time
  const Eigen::MatrixXd sol = lu.solve(rhs);
  for (int i = 0; i < n; ++i) lb.pieces.push_back(sol.block<4, 3>(4 * i, 0));
  lb.valid = sol.allFinite();
  return lb;
}

Eigen::Matrix3d LeastBending::at(double tau) const {
  std::size_t i = 0;
  while (i + 1 < pieces.size() && tau > knots[i + 1]) ++i;
  const double s = tau - knots[i];
  const Eigen::Matrix<double, 4, 3>& c = pieces[i];
  Eigen::Matrix3d y;
  y.col(0) = (c.row(0) + s * c.row(1) + s * s * c.row(2) + s * s * s * c.row(3)).transpose() + 0.5 * gravity * tau * tau;
  y.col(1) = (c.row(1) + 2 * s * c.row(2) + 3 * s * s * c.row(3)).transpose() + gravity * tau;
  y.col(2) = (2 * c.row(2) + 6 * s * c.row(3)).transpose() + gravity;
  return y;
}

}  // namespace pinnbake::fit
