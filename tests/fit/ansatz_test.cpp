#include "fit/ansatz.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/error.h"

namespace pinnbake::fit {
namespace {

std::vector<UnitKey> random_keys(int K, bool velocities, bool uneven, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> U(-1, 1), G(0.2, 1.0);
  std::vector<double> gaps(K > 1 ? K - 1 : 0);
  double total = 0;
  for (double& g : gaps) total += (g = uneven ? G(rng) : 1.0);
  std::vector<UnitKey> keys(static_cast<std::size_t>(K));
  double t = 0;
  for (int k = 0; k < K; ++k) {
    keys[static_cast<std::size_t>(k)].tau = K == 1 ? 0 : t;
    if (k + 1 < K) t += gaps[static_cast<std::size_t>(k)] / total;
    if (k == K - 1 && K > 1) keys[static_cast<std::size_t>(k)].tau = 1;
    keys[static_cast<std::size_t>(k)].y = Eigen::Vector3d(U(rng), U(rng), U(rng));
    keys[static_cast<std::size_t>(k)].has_velocity = velocities && (k % 2 == 0 || K < 3);
    keys[static_cast<std::size_t>(k)].v = Eigen::Vector3d(U(rng), U(rng), U(rng));
  }
  return keys;
}

// f = g + D N with an arbitrary smooth N: analytic N, N', N''.
Eigen::Vector3d net(double t, int d) {
  const Eigen::Vector3d a(1.3, -0.7, 2.1);
  Eigen::Vector3d v;
  for (int i = 0; i < 3; ++i) {
    const double w = 2 + i;
    v[i] = d == 0 ? a[i] * std::sin(w * t) + 0.5 : d == 1 ? a[i] * w * std::cos(w * t) : -a[i] * w * w * std::sin(w * t);
  }
  return v;
}

Eigen::MatrixXd wrapped(const Ansatz& a, const Eigen::VectorXd& tau) {
  const auto tab = a.tabulate(tau);
  const int n = static_cast<int>(tau.size());
  Eigen::MatrixXd N(3, 3 * n), f;
  for (int j = 0; j < n; ++j)
    for (int d = 0; d < 3; ++d) N.col(d * n + j) = net(tau[j], d);
  Ansatz::wrap(tab, N, 2, &f);
  return f;
}

class AnsatzKeys : public ::testing::TestWithParam<int> {};

TEST_P(AnsatzKeys, KeysHoldExactlyWhateverTheNetwork) {
  const int K = GetParam();
  for (bool vel : {false, true})
    for (bool uneven : {false, true}) {
      const auto keys = random_keys(K, vel, uneven, 7u + static_cast<unsigned>(K));
      const Ansatz a(keys, KeyMode::exact);
      Eigen::VectorXd tau(K);
      for (int k = 0; k < K; ++k) tau[k] = keys[static_cast<std::size_t>(k)].tau;
      const Eigen::MatrixXd f = wrapped(a, tau);
      ASSERT_TRUE(f.allFinite());
      for (int k = 0; k < K; ++k) {
        const UnitKey& key = keys[static_cast<std::size_t>(k)];
        EXPECT_LE((f.col(k) - key.y).cwiseAbs().maxCoeff(), 1e-12 * (1 + key.y.norm())) << "key " << k;
        if (key.has_velocity) {
          EXPECT_LE((f.col(K + k) - key.v).norm(), 1e-9 * (1 + key.v.norm())) << "velocity " << k;
        }
      }
      // Bounded between the keys: no product of (tau - tau_i) that under- or overflows.
      const Eigen::MatrixXd g = wrapped(a, Eigen::VectorXd::LinSpaced(2001, 0, 1));
      EXPECT_TRUE(g.allFinite());
      EXPECT_LT(g.middleCols(0, 2001).cwiseAbs().maxCoeff(), 100);
    }
}
INSTANTIATE_TEST_SUITE_P(KeyCounts, AnsatzKeys, ::testing::Values(1, 2, 7, 31, 300));

TEST(Ansatz, DerivativesMatchFiniteDifferences) {
  const auto keys = random_keys(6, true, true, 3);
  const Ansatz a(keys, KeyMode::exact);
  const double h = 1e-5;
  for (double t : {-0.1, 0.03, 0.21, 0.5, 0.77, 0.98, 1.05}) {
    Eigen::VectorXd tau(3);
    tau << t - h, t, t + h;
    const Eigen::MatrixXd f = wrapped(a, tau);
    const Eigen::Vector3d d1 = (f.col(2) - f.col(0)) / (2 * h);
    const Eigen::Vector3d d2 = (f.col(3 + 2) - f.col(3 + 0)) / (2 * h);
    EXPECT_LE((f.col(3 + 1) - d1).norm(), 1e-6 * (1 + d1.norm())) << "t " << t;
    EXPECT_LE((f.col(6 + 1) - d2).norm(), 1e-5 * (1 + d2.norm())) << "t " << t;
  }
}

TEST(Ansatz, VelocityIsContinuousAcrossPositionKeys) {
  // The alternating sign of D keeps f' continuous at keys that fix only the position.
  const auto keys = random_keys(5, false, true, 11);
  const Ansatz a(keys, KeyMode::exact);
  for (int k = 1; k < 4; ++k) {
    const double t = keys[static_cast<std::size_t>(k)].tau, h = 1e-7;
    Eigen::VectorXd tau(2);
    tau << t - h, t + h;
    const Eigen::MatrixXd f = wrapped(a, tau);
    EXPECT_LE((f.col(2) - f.col(3)).norm(), 1e-4) << "key " << k;
  }
}

TEST(Ansatz, AdjointIsTheTransposeOfTheWrap) {
  const auto keys = random_keys(4, true, true, 5);
  const Ansatz a(keys, KeyMode::exact);
  const Eigen::VectorXd tau = Eigen::VectorXd::LinSpaced(9, 0, 1);
  const auto tab = a.tabulate(tau);
  std::mt19937 rng(1);
  std::normal_distribution<double> N01;
  Eigen::MatrixXd dN(3, 27), df(3, 27);
  for (int i = 0; i < 81; ++i) dN.data()[i] = N01(rng), df.data()[i] = N01(rng);
  // The wrap is affine in N: its linear part is wrap(N) - wrap(0).
  Eigen::MatrixXd f1, f0, adj;
  Ansatz::wrap(tab, dN, 2, &f1);
  Ansatz::wrap(tab, Eigen::MatrixXd::Zero(3, 27), 2, &f0);
  Ansatz::adjoint(tab, df, 2, &adj);
  EXPECT_NEAR((df.array() * (f1 - f0).array()).sum(), (adj.array() * dN.array()).sum(), 1e-10);
}

TEST(Ansatz, SoftModeIsTheNetworkItself) {
  const Ansatz a(random_keys(3, false, false, 1), KeyMode::soft);
  Eigen::VectorXd tau(2);
  tau << 0.2, 0.6;
  const Eigen::MatrixXd f = wrapped(a, tau);
  EXPECT_NEAR((f.col(1) - net(0.6, 0)).norm(), 0, 1e-15);
  EXPECT_NEAR((f.col(5) - net(0.6, 2)).norm(), 0, 1e-15);
}

TEST(Ansatz, SingleKeyWithVelocityIsTheAppendixAForm) {
  // One key at tau = 0 with a velocity: f = y0 + v0 tau + tau^2 N.
  UnitKey k;
  k.y = Eigen::Vector3d(1, 2, 3);
  k.v = Eigen::Vector3d(-1, 0.5, 2);
  k.has_velocity = true;
  const Ansatz a({k}, KeyMode::exact);
  Eigen::Matrix3d g;
  Eigen::Vector3d D;
  a.at(0.4, &g, &D);
  EXPECT_NEAR((g.col(0) - (k.y + 0.4 * k.v)).norm(), 0, 1e-15);
  EXPECT_NEAR(D[0], 0.16, 1e-15);
  EXPECT_NEAR(D[1], 0.8, 1e-15);
  EXPECT_NEAR(D[2], 2, 1e-15);
}

// Soft keys (thesis eq. 13): mean squared position miss over the keys with a position plus mean squared
// velocity miss over the keys with a velocity; a velocity-only key adds no position term.
TEST(Ansatz, SoftKeyLossOfVelocityOnlyKeys) {
  std::vector<UnitKey> keys = random_keys(4, true, true, 13);  // velocities at keys 0 and 2
  keys[2].has_position = false;                                 // key 2: velocity only
  keys[2].y = Eigen::Vector3d(1e3, 1e3, 1e3);                   // ignored
  const Ansatz a(keys, KeyMode::soft);
  std::mt19937 rng(2);
  std::normal_distribution<double> N01;
  physics::Streams f(3, 4, 1, 1);
  for (Eigen::Index i = 0; i < f.data.size(); ++i) f.data.data()[i] = N01(rng);
  double want = 0;
  for (int k : {0, 1, 3}) want += (f.data.col(k) - keys[static_cast<std::size_t>(k)].y).squaredNorm() / 3;
  for (int k : {0, 2}) want += (f.data.col(4 + k) - keys[static_cast<std::size_t>(k)].v).squaredNorm() / 2;
  std::vector<double> per_key;
  physics::Streams df(3, 4, 1, 1);
  df.data.setZero();
  const double weight = 0.7;
  EXPECT_NEAR(a.key_loss(f, weight, &df, &per_key), want, 1e-13 * want);
  EXPECT_NEAR(per_key[2], (f.data.col(6) - keys[2].v).squaredNorm(), 1e-14);
  EXPECT_EQ(df.data.col(2), Eigen::Vector3d::Zero());  // no position term for key 2
  // The gradient against central differences, every entry of f.
  const double h = 1e-6;
  for (Eigen::Index i = 0; i < f.data.size(); ++i) {
    physics::Streams up = f, down = f;
    up.data.data()[i] += h;
    down.data.data()[i] -= h;
    const double fd = weight * (a.key_loss(up, 0, nullptr, nullptr) - a.key_loss(down, 0, nullptr, nullptr)) / (2 * h);
    EXPECT_NEAR(df.data.data()[i], fd, 1e-8) << i;
  }
}

// f = g + D N cannot leave the value free at a key that fixes the slope (D = D' = 0 fixes both).
TEST(Ansatz, ExactFormNeedsAPositionAtEveryKey) {
  std::vector<UnitKey> keys = random_keys(3, true, false, 1);
  keys[1].has_position = false;
  keys[1].has_velocity = true;
  EXPECT_THROW(Ansatz(keys, KeyMode::exact), Error);
  EXPECT_NO_THROW(Ansatz(keys, KeyMode::soft));
}

}  // namespace
}  // namespace pinnbake::fit
