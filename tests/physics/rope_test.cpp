#include "physics/rope.h"

#include <gtest/gtest.h>

#include <random>

#include "physics/chain.h"

namespace pinnbake::physics {
namespace {

// The unit constants of a chain on a window of length Tw, lengths scaled by S.
RopeConstants unit_constants(const ChainSpec& spec, double Tw, double S) {
  RopeConstants c;
  for (int i = 0; i < spec.nodes(); ++i) c.mu.push_back(spec.mass(i) / S);
  for (double l : spec.rest) c.rest.push_back(l / S);
  c.omega2 = std::pow(spec.wave_speed * Tw / S, 2);
  c.gamma = spec.damping * Tw;
  c.gravity = spec.gravity * (Tw * Tw / S);
  c.constitutive_scale = 10;
  return c;
}

// The integrator's static solution (an independent computation) zeroes both residuals.
TEST(Rope, HangingRestHasZeroResidual) {
  ChainSpec spec;
  spec.rest = {0.25, 0.25, 0.3, 0.2};
  spec.wave_speed = 20;
  const ChainState rest = hanging_rest(spec, Eigen::Vector3d(0, 1, 0));
  const double Tw = 0.25, S = 1.0;
  const Rope rope(unit_constants(spec, Tw, S));
  const int N = spec.nodes(), n = 3;
  Streams f(rope.outputs(), n, 1, 2);
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < N; ++i) f.value().block(3 * i, j, 3, 1) = rest.x[static_cast<std::size_t>(i)] / S;
    for (int s = 0; s + 1 < N; ++s) {
      const double strain = (rest.x[static_cast<std::size_t>(s + 1)] - rest.x[static_cast<std::size_t>(s)]).norm() /
                                spec.rest[static_cast<std::size_t>(s)] - 1;
      f.value()(3 * N + s, j) = rope.constants().omega2 * strain;
    }
  }
  const Evaluation e = rope.evaluate(f, nullptr, {1, 1}, nullptr, nullptr);
  EXPECT_LT(e.terms[0], 1e-18);
  EXPECT_LT(e.terms[1], 1e-18);
  // A wrong tension shows up in the momentum term.
  f.value()(3 * N, 0) *= 1.1;
  EXPECT_GT(rope.evaluate(f, nullptr, {1, 1}, nullptr, nullptr).terms[0], 1e-8);
}

// Free fall without tension: y'' = g, with damping y'' + gam y' = g.
TEST(Rope, FreeFallWithDampingHasZeroMomentumResidual) {
  RopeConstants c;
  c.mu = {0.5, 0.5};
  c.rest = {1};
  c.gamma = 0.7;
  c.gravity = Eigen::Vector3d(0, -2, 0);
  const Rope rope(c);
  Streams f(rope.outputs(), 1, 1, 2);
  f.value().block(0, 0, 3, 1) = Eigen::Vector3d(0, 0, 0);
  f.value().block(3, 0, 3, 1) = Eigen::Vector3d(0, -1, 0);
  f.d(0).block(3, 0, 3, 1) = Eigen::Vector3d(1, 2, 0);
  f.dd(0).block(3, 0, 3, 1) = c.gravity - c.gamma * Eigen::Vector3d(1, 2, 0);
  EXPECT_LT(rope.evaluate(f, nullptr, {1, 1}, nullptr, nullptr).terms[0], 1e-30);
}

double relative_error(double a, double b) { return std::abs(a - b) / std::max({std::abs(a), std::abs(b), 1e-8}); }

// A 4-node chain with every setting away from its default, both parameters learned.
RopeConstants test_constants() {
  RopeConstants c;
  c.mu = {0.1, 0.2, 0.25, 0.1};
  c.rest = {0.2, 0.3, 0.25};
  c.omega2 = 40;
  c.gamma = 0.3;
  c.gravity = Eigen::Vector3d(0.1, -0.5, 0.05);
  c.constitutive_scale = 3;
  c.residual_scale = 0.7;
  c.learn_omega = true;
  c.learn_gamma = true;
  return c;
}

void check_gradients(bool inextensible) {
  RopeConstants c = test_constants();
  c.inextensible = inextensible;
  const Rope rope(c);
  const int n = 5;
  Streams f(rope.outputs(), n, 1, 2);
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int k = 0; k < f.data.size(); ++k) f.data(k) = u(rng);
  const std::vector<double> theta0 = rope.initial_params();
  const std::vector<double> w = {0.8, 1.3};
  auto loss = [&](const Streams& s, const std::vector<double>& th) {
    const Evaluation e = rope.evaluate(s, th.data(), w, nullptr, nullptr);
    return w[0] * e.terms[0] + w[1] * e.terms[1];
  };
  Streams df;
  df.zero_like(f);
  std::vector<double> dth(theta0.size(), 0.0);
  rope.evaluate(f, theta0.data(), w, &df, dth.data());
  const double h = 1e-5;
  for (int k = 0; k < f.data.size(); ++k) {
    Streams p = f, m = f;
    p.data(k) += h;
    m.data(k) -= h;
    const double fd = (loss(p, theta0) - loss(m, theta0)) / (2 * h);
    EXPECT_LT(relative_error(df.data(k), fd), 1e-6) << "stream entry " << k;
  }
  ASSERT_EQ(static_cast<int>(dth.size()), inextensible ? 1 : 2);
  for (std::size_t i = 0; i < theta0.size(); ++i) {
    auto tp = theta0, tm = theta0;
    tp[i] += h;
    tm[i] -= h;
    EXPECT_LT(relative_error(dth[i], (loss(f, tp) - loss(f, tm)) / (2 * h)), 1e-6) << "theta " << i;
  }
}

// A following chain (VRM's spring bones): per-node damping, the stretch damping on each lower node, and
// prescribed external-acceleration rows after the tensions, which the adjoint must leave alone.
TEST(Rope, AdjointsMatchFiniteDifferencesFollowing) {
  RopeConstants c;
  c.mu = {0, 0.2, 0.3, 0.25};
  c.rest = {0.2, 0.3, 0.25};
  c.omega2 = 40;
  c.gravity = Eigen::Vector3d(0.1, -0.5, 0.05);
  c.constitutive_scale = 3;
  c.residual_scale = 0.7;
  c.follow = true;
  c.node_gamma = {0, 0.3, 0.5, 0.9};
  c.forced = true;
  const Rope rope(c);
  const int n = 4, N = 4;
  Streams f(rope.outputs() + 3 * N, n, 1, 2);
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int k = 0; k < f.data.size(); ++k) f.data(k) = u(rng);
  const std::vector<double> w = {0.8, 1.3};
  auto loss = [&](const Streams& s) {
    const Evaluation e = rope.evaluate(s, nullptr, w, nullptr, nullptr);
    return w[0] * e.terms[0] + w[1] * e.terms[1];
  };
  Streams df;
  df.zero_like(f);
  rope.evaluate(f, nullptr, w, &df, nullptr);
  const double h = 1e-5;
  for (int k = 0; k < f.data.size(); ++k) {
    const int row = static_cast<int>(k % f.data.rows());
    if (row >= rope.outputs()) continue;  // prescribed rows: no adjoint wanted
    Streams p = f, m = f;
    p.data(k) += h;
    m.data(k) -= h;
    EXPECT_LT(relative_error(df.data(k), (loss(p) - loss(m)) / (2 * h)), 1e-6) << "stream entry " << k;
  }
  // The forcing rows enter the residual: a node's residual vector moves by minus the change of its row.
  const Eigen::MatrixXd r0 = rope.momentum_residuals(f, nullptr);
  Streams g = f;
  g.data(rope.outputs() + 3 * 2 + 1, 0) += 0.25;
  EXPECT_NEAR(rope.momentum_residuals(g, nullptr)(3 * 2 + 1, 0) - r0(3 * 2 + 1, 0), -0.25, 1e-12);
}

// The collider term (a sphere and a capsule as prescribed shape rows after the forcing rows): the squared
// depth of each contact, exact, and its adjoint on the positions. Fails when the term misses the reach, the
// capsule's nearest point or the rows' place.
TEST(Rope, ColliderTermIsTheSquaredDepthWithItsAdjoint) {
  RopeConstants c;
  c.mu = {0, 0.2, 0.3};
  c.rest = {0.2, 0.3};
  c.omega2 = 40;
  c.gravity = Eigen::Vector3d(0, -0.5, 0);
  c.forced = true;
  c.colliders = 2;
  c.contacts = {{1, 0, 0.3}, {2, 1, 0.25}, {2, 0, 0.1}};
  const Rope rope(c);
  ASSERT_EQ(rope.terms().size(), 3u);
  const int N = 3, C0 = c.collider_row();
  ASSERT_EQ(C0, rope.outputs() + 3 * N);
  Streams f(C0 + 12, 1, 1, 2);
  f.value().block(3, 0, 3, 1) = Eigen::Vector3d(0.2, 0, 0);   // node 1: 0.2 from the sphere's centre, reach 0.3
  f.value().block(6, 0, 3, 1) = Eigen::Vector3d(1, 0.15, 0);  // node 2: 0.15 above the capsule's segment, reach 0.25
  f.value().block(C0 + 6, 0, 3, 1) = Eigen::Vector3d(0, 0, 0);   // the capsule from the origin...
  f.value().block(C0 + 9, 0, 3, 1) = Eigen::Vector3d(2, 0, 0);   // ... along x by 2
  const Evaluation e = rope.evaluate(f, nullptr, {0, 0, 1}, nullptr, nullptr);
  // 0.1^2 + 0.1^2; node 2 is 1.01 from the sphere (reach 0.1): outside.
  EXPECT_NEAR(e.terms[2], 0.02, 1e-15);
  EXPECT_NEAR(e.pointwise(2, 0), 0.02, 1e-15);
  const std::vector<double> w = {0.8, 1.3, 7};
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-0.01, 0.01);
  for (int k = 0; k < f.data.size(); ++k) f.data(k) += u(rng);
  auto loss = [&](const Streams& s) {
    const Evaluation ev = rope.evaluate(s, nullptr, w, nullptr, nullptr);
    return w[0] * ev.terms[0] + w[1] * ev.terms[1] + w[2] * ev.terms[2];
  };
  Streams df;
  df.zero_like(f);
  rope.evaluate(f, nullptr, w, &df, nullptr);
  const double h = 1e-6;
  for (int k = 0; k < f.data.size(); ++k) {
    if (k % f.data.rows() >= rope.outputs()) continue;  // prescribed rows: no adjoint wanted
    Streams p = f, m = f;
    p.data(k) += h;
    m.data(k) -= h;
    EXPECT_LT(relative_error(df.data(k), (loss(p) - loss(m)) / (2 * h)), 1e-6) << "stream entry " << k;
  }
}

// Regression (ASan, the collider test's chain with the term's weight 0): the pointwise rows stopped at two
// when the collider term was off, and the waterfall, which reads one row per term, read past them.
TEST(Rope, ColliderTermOffStillHasItsPointwiseRow) {
  RopeConstants c;
  c.mu = {0, 0.2, 0.3};
  c.rest = {0.2, 0.3};
  c.omega2 = 40;
  c.colliders = 1;
  c.contacts = {{1, 0, 0.3}};
  const Rope rope(c);
  Streams f(c.collider_row() + 6, 4, 1, 2);
  f.value().block(3, 0, 3, 4).colwise() = Eigen::Vector3d(0.2, 0, 0);  // inside the sphere's reach
  for (const std::vector<double>& w : {std::vector<double>{1, 1, 0}, std::vector<double>{1, 1}, std::vector<double>{1, 1, 2}}) {
    const Evaluation e = rope.evaluate(f, nullptr, w, nullptr, nullptr);
    ASSERT_EQ(e.terms.size(), 3u);
    ASSERT_EQ(e.pointwise.rows(), 3);
    ASSERT_EQ(e.pointwise.cols(), 4);
    // Off: the term and its row are zero; on: 0.1^2 at every point.
    EXPECT_NEAR(e.pointwise.row(2).sum(), w.size() > 2 && w[2] != 0 ? 4 * 0.01 : 0.0, 1e-15) << w.size();
  }
}

// The least-squares form (physics/model.h LeastSquares): its mean squared residual is the weighted loss, and
// its Jacobian blocks are the residuals' derivatives with respect to every output stream and theta. Fails
// when a row's scale, a coupling through a segment's direction, the stretch damping, a contact's depth or a
// parameter's chain rule is wrong, or when a prescribed row is taken for an output.
void check_least_squares(RopeConstants c, const std::vector<double>& w, double spread, std::uint64_t seed) {
  const Rope rope(c);
  const int n = 3, O = rope.outputs();
  const int rows = c.collider_row() + 6 * c.colliders;
  Streams f(rows, n, 1, 2);
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-spread, spread);
  for (int k = 0; k < f.data.size(); ++k) f.data(k) += u(rng);
  std::vector<double> theta = rope.initial_params();
  for (double& t : theta) t += 0.3;
  const std::vector<double> w_eval = w;
  auto loss = [&](const Streams& s, const std::vector<double>& th) {
    const Evaluation e = rope.evaluate(s, th.data(), w_eval, nullptr, nullptr);
    double l = 0;
    for (std::size_t i = 0; i < e.terms.size(); ++i) l += w[i] * e.terms[i];
    return l;
  };
  LeastSquares ls;
  ASSERT_TRUE(rope.least_squares(f, theta.data(), w, &ls));
  ASSERT_EQ(ls.r.cols(), n);
  EXPECT_NEAR(ls.r.colwise().squaredNorm().mean(), loss(f, theta), 1e-12 * std::max(1.0, loss(f, theta)));
  const int K = 3 * O, R = ls.rows;
  const double h = 1e-6;
  LeastSquares lp, lm;
  for (int st = 0; st < 3; ++st)
    for (int o = 0; o < O; ++o)
      for (int j = 0; j < n; ++j) {
        Streams p = f, m = f;
        p.block(st)(o, j) += h;
        m.block(st)(o, j) -= h;
        rope.least_squares(p, theta.data(), w, &lp);
        rope.least_squares(m, theta.data(), w, &lm);
        const Eigen::VectorXd fd = (lp.r.col(j) - lm.r.col(j)) / (2 * h);
        const Eigen::VectorXd an = ls.dstreams.col(static_cast<Eigen::Index>(j) * K + o + O * st);
        EXPECT_LT((fd - an).norm(), 1e-6 * std::max(1.0, fd.norm())) << "stream " << st << " row " << o << " point " << j;
        // Other points do not see this entry.
        for (int q = 0; q < n; ++q) {
          if (q == j) continue;
          EXPECT_LT((lp.r.col(q) - lm.r.col(q)).norm(), 1e-14);
        }
      }
  ASSERT_EQ(static_cast<int>(ls.dtheta.cols()), static_cast<int>(theta.size()));
  for (std::size_t i = 0; i < theta.size(); ++i) {
    auto tp = theta, tm = theta;
    tp[i] += h;
    tm[i] -= h;
    rope.least_squares(f, tp.data(), w, &lp);
    rope.least_squares(f, tm.data(), w, &lm);
    for (int j = 0; j < n; ++j) {
      const Eigen::VectorXd fd = (lp.r.col(j) - lm.r.col(j)) / (2 * h);
      const Eigen::VectorXd an = ls.dtheta.middleRows(static_cast<Eigen::Index>(R) * j, R).col(static_cast<Eigen::Index>(i));
      EXPECT_LT((fd - an).norm(), 1e-6 * std::max(1.0, fd.norm())) << "theta " << i << " point " << j;
    }
  }
}

TEST(Rope, LeastSquaresFormMatchesLossAndFiniteDifferences) { check_least_squares(test_constants(), {0.8, 1.3}, 1, 5); }

TEST(Rope, LeastSquaresFormMatchesLossAndFiniteDifferencesInextensible) {
  RopeConstants c = test_constants();
  c.inextensible = true;
  check_least_squares(c, {0.8, 1.3}, 1, 6);
}

TEST(Rope, LeastSquaresFormMatchesLossAndFiniteDifferencesFollowing) {
  RopeConstants c = test_constants();
  c.learn_omega = c.learn_gamma = false;
  c.follow = true;
  c.node_gamma = {0, 0.3, 0.5, 0.9};
  c.forced = true;
  check_least_squares(c, {0.8, 1.3}, 1, 7);
}

// Contacts: the chain placed inside the shapes (a sphere at the origin, a capsule along x) so every contact
// penetrates; their rows are the depths.
TEST(Rope, LeastSquaresFormMatchesLossAndFiniteDifferencesColliders) {
  RopeConstants c = test_constants();
  c.forced = true;
  c.colliders = 2;
  c.contacts = {{1, 0, 0.9}, {2, 1, 0.8}, {3, 0, 0.7}, {3, 1, 0.01}};
  check_least_squares(c, {0.8, 1.3, 7}, 0.2, 8);
}

TEST(Rope, AdjointsMatchFiniteDifferences) { check_gradients(false); }
TEST(Rope, AdjointsMatchFiniteDifferencesInextensible) { check_gradients(true); }

}  // namespace
}  // namespace pinnbake::physics
