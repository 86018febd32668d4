#include "fit/key_correction.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace pinnbake::fit {
namespace {

// velocity_only: every third key (k % 3 == 1) has a velocity and no position.
std::vector<UnitKey> some_keys(int K, bool velocities, unsigned seed, bool velocity_only = false) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> U(-1, 1);
  std::vector<UnitKey> keys(static_cast<std::size_t>(K));
  for (int k = 0; k < K; ++k) {
    UnitKey& key = keys[static_cast<std::size_t>(k)];
    key.tau = K == 1 ? 0.3 : (k + 0.3 * (k % 2) * (k + 1 < K)) / (K - 1.0);
    key.y = Eigen::Vector3d(U(rng), U(rng), U(rng));
    key.has_velocity = velocities && k % 2 == 0;
    key.v = Eigen::Vector3d(U(rng), U(rng), U(rng));
    if (velocity_only && k % 3 == 1) key.has_position = false, key.has_velocity = true;
  }
  return keys;
}

// An arbitrary smooth network output per axis, analytic derivatives d = 0, 1, 2.
Eigen::Vector3d net(double t, int d) {
  Eigen::Vector3d v;
  for (int i = 0; i < 3; ++i) {
    const double w = 2.5 + i, a = 1.1 - 0.4 * i;
    v[i] = d == 0 ? a * std::sin(w * t) + 0.2 * i : d == 1 ? a * w * std::cos(w * t) : -a * w * w * std::sin(w * t);
  }
  return v;
}

// f at `tau` (order 2) for the network above, through the constraint's own point layout.
physics::Streams wrapped(const KeyCorrection& c, const Eigen::VectorXd& tau, Eigen::Vector3d (*N)(double, int) = net) {
  const Eigen::MatrixXd points = tau.transpose();
  const Eigen::MatrixXd at = c.network_points(points);
  const int m = static_cast<int>(at.cols());
  Eigen::MatrixXd streams(3, 3 * m);
  for (int p = 0; p < m; ++p)
    for (int d = 0; d < 3; ++d) streams.col(d * m + p) = N(at(0, p), d);
  physics::Streams f;
  c.wrap(*c.table(points), streams, 2, &f);
  return f;
}

// With velocity-only keys among them: there f(tau_k) = N(tau_k) stays free (a zero position miss in the
// correction) and f'(tau_k) = v_k holds.
TEST(KeyCorrection, KeysAndKeyVelocitiesHoldWhateverTheNetwork) {
  for (bool velocity_only : {false, true})
    for (int K : {1, 2, 5, 40})
      for (bool vel : {false, true}) {
        const auto keys = some_keys(K, vel, 3u + static_cast<unsigned>(K), velocity_only);
        const KeyCorrection c(keys);
        Eigen::VectorXd tau(K);
        for (int k = 0; k < K; ++k) tau[k] = keys[static_cast<std::size_t>(k)].tau;
        const physics::Streams f = wrapped(c, tau);
        for (int k = 0; k < K; ++k) {
          const UnitKey& key = keys[static_cast<std::size_t>(k)];
          const Eigen::Vector3d want = key.has_position ? key.y : net(key.tau, 0);
          EXPECT_LE((f.value().col(k) - want).norm(), 1e-12) << "K " << K << " key " << k << " velocity-only " << velocity_only;
          if (key.has_velocity) {
            EXPECT_LE((f.d(0).col(k) - key.v).norm(), 1e-11) << "K " << K << " key " << k;
          }
        }
      }
}

// The point of the form: a network that already is a curve through the keys comes out unchanged, so the
// exact solution is reachable with a smooth network (f = g + D N would need a kinked N).
TEST(KeyCorrection, ANetworkThroughTheKeysIsLeftUnchanged) {
  std::vector<UnitKey> keys;
  for (double t : {0.0, 0.2, 0.45, 0.7, 1.0}) {
    UnitKey k;
    k.tau = t;
    k.y = net(t, 0);
    k.has_velocity = t == 0.45;
    k.v = net(t, 1);
    keys.push_back(k);
  }
  const KeyCorrection c(keys);
  const Eigen::VectorXd tau = Eigen::VectorXd::LinSpaced(37, -0.05, 1.05);
  const physics::Streams f = wrapped(c, tau);
  for (int p = 0; p < 37; ++p)
    for (int d = 0; d < 3; ++d) EXPECT_LE((f.block(d).col(p) - net(tau[p], d)).norm(), 1e-12) << tau[p];
}

TEST(KeyCorrection, DerivativesMatchFiniteDifferences) {
  for (bool velocity_only : {false, true}) {
    const KeyCorrection c(some_keys(6, true, 9, velocity_only));
    const double h = 1e-5;
    for (double t : {-0.1, 0.03, 0.21, 0.5, 0.77, 0.98, 1.05}) {
      Eigen::VectorXd tau(3);
      tau << t - h, t, t + h;
      const physics::Streams f = wrapped(c, tau);
      const Eigen::Vector3d d1 = (f.value().col(2) - f.value().col(0)) / (2 * h);
      const Eigen::Vector3d d2 = (f.d(0).col(2) - f.d(0).col(0)) / (2 * h);
      EXPECT_LE((f.d(0).col(1) - d1).norm(), 1e-6 * (1 + d1.norm())) << "t " << t;
      EXPECT_LE((f.dd(0).col(1) - d2).norm(), 1e-5 * (1 + d2.norm())) << "t " << t;
    }
  }
}

TEST(KeyCorrection, AdjointIsTheTransposeOfTheWrap) {
  for (bool velocity_only : {false, true}) {
    const KeyCorrection c(some_keys(4, true, 5, velocity_only));
    const Eigen::MatrixXd points = Eigen::VectorXd::LinSpaced(9, 0, 1).transpose();
    const auto table = c.table(points);
    const int m = static_cast<int>(c.network_points(points).cols());
    ASSERT_EQ(m, 9 + 4);
    std::mt19937 rng(1);
    std::normal_distribution<double> N01;
    for (int order : {1, 2}) {
      Eigen::MatrixXd dN(3, (1 + order) * m);
      physics::Streams df(3, 9, 1, order), f1, f0;
      for (Eigen::Index i = 0; i < dN.size(); ++i) dN.data()[i] = N01(rng);
      for (Eigen::Index i = 0; i < df.data.size(); ++i) df.data.data()[i] = N01(rng);
      // The wrap is affine in N: its linear part is wrap(N) - wrap(0).
      c.wrap(*table, dN, order, &f1);
      c.wrap(*table, Eigen::MatrixXd::Zero(3, (1 + order) * m), order, &f0);
      Eigen::MatrixXd adj;
      c.adjoint(*table, df, &adj);
      ASSERT_EQ(adj.cols(), dN.cols());
      EXPECT_NEAR((df.data.array() * (f1.data - f0.data).array()).sum(), (adj.array() * dN.array()).sum(), 1e-10) << order;
    }
  }
}

// With a baseline the keys hold whatever the network, and keys lying on the baseline with N = 0 give the
// baseline itself, with its derivatives: the correction adds nothing.
TEST(KeyCorrection, BaselineKeepsTheKeysAndIsTheFieldWhenTheKeysLieOnIt) {
  auto b = [](double t) {
    Eigen::Matrix3d m;
    for (int d = 0; d < 3; ++d)
      m.col(d) = Eigen::Vector3d(d == 0 ? std::cos(3 * t) : d == 1 ? -3 * std::sin(3 * t) : -9 * std::cos(3 * t),
                                 d == 0 ? 0.5 + t * t : d == 1 ? 2 * t : 2.0, 0);
    return m;
  };
  for (bool vel : {false, true}) {
    auto keys = some_keys(5, vel, 11u);
    const KeyCorrection random(keys, b);
    Eigen::VectorXd tau(5);
    for (int k = 0; k < 5; ++k) tau[k] = keys[static_cast<std::size_t>(k)].tau;
    const physics::Streams f = wrapped(random, tau);
    for (int k = 0; k < 5; ++k) {
      EXPECT_NEAR((f.value().col(k) - keys[static_cast<std::size_t>(k)].y).norm(), 0, 1e-13) << k;
      if (vel && keys[static_cast<std::size_t>(k)].has_velocity) {
        EXPECT_NEAR((f.d(0).col(k) - keys[static_cast<std::size_t>(k)].v).norm(), 0, 1e-12) << k;
      }
    }
    for (UnitKey& k : keys) k.y = b(k.tau).col(0), k.v = b(k.tau).col(1);
    const KeyCorrection on(keys, b);
    const Eigen::VectorXd at = Eigen::VectorXd::LinSpaced(17, -0.1, 1.1);
    const physics::Streams g = wrapped(on, at, [](double, int) { return Eigen::Vector3d::Zero().eval(); });
    for (int j = 0; j < 17; ++j) {
      const Eigen::Matrix3d want = b(at[j]);
      EXPECT_NEAR((g.value().col(j) - want.col(0)).norm(), 0, 1e-13) << j;
      EXPECT_NEAR((g.d(0).col(j) - want.col(1)).norm(), 0, 1e-12) << j;
      EXPECT_NEAR((g.dd(0).col(j) - want.col(2)).norm(), 0, 1e-11) << j;
    }
  }
}


// baseline_correction is how far the untrained field (N = 0) is from b: measured here independently as
// |f - b| through the wrap. Keys on b give 0; keys off b by delta_k give |delta_k| at their own times.
TEST(KeyCorrection, BaselineCorrectionIsTheUntrainedFieldsDistanceFromTheBaseline) {
  auto b = [](double t) {
    Eigen::Matrix3d m;
    for (int d = 0; d < 3; ++d) m.col(d) = Eigen::Vector3d(d == 0 ? std::sin(2 * t) : d == 1 ? 2 * std::cos(2 * t) : -4 * std::sin(2 * t), 0, 0);
    return m;
  };
  auto zero = [](double, int) { return Eigen::Vector3d::Zero().eval(); };
  for (bool vel : {false, true}) {
    std::vector<UnitKey> keys = some_keys(5, vel, 3u);
    for (UnitKey& k : keys) k.y = b(k.tau).col(0), k.v = b(k.tau).col(1);
    const Eigen::VectorXd at = Eigen::VectorXd::LinSpaced(33, 0, 1);
    EXPECT_NEAR(KeyCorrection(keys, b).baseline_correction(at.transpose()), 0, 1e-15) << vel;
    keys[2].y += Eigen::Vector3d(0, 3e-4, -4e-4);  // |delta| = 5e-4
    const KeyCorrection off(keys, b);
    const physics::Streams f = wrapped(off, at, zero);
    double distance = 0;
    for (int j = 0; j < 33; ++j) distance = std::max(distance, (f.value().col(j) - b(at[j]).col(0)).norm());
    EXPECT_NEAR(off.baseline_correction(at.transpose()), distance, 1e-15) << vel;
    Eigen::MatrixXd key_time(1, 1);
    key_time(0, 0) = keys[2].tau;
    EXPECT_NEAR(off.baseline_correction(key_time), 5e-4, 1e-15) << vel;
  }
}

}  // namespace
}  // namespace pinnbake::fit
