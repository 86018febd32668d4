// GCC 12 false positive in its AVX-512 intrinsics under Eigen (bug 105593); must precede Eigen.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
// The replaced global operator delete below free()s what the replaced operator new malloc()s; GCC 12
// flags that free() (-Wmismatched-new-delete) in sanitizer builds without seeing the pairing.
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"

#include "nn/mlp.h"

#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <new>
#include <random>
#include <vector>

#include "core/error.h"

// Counts heap allocations while armed, to check that a warmed-up Workspace never allocates.
namespace {
std::atomic<bool> g_count_allocs{false};
std::atomic<long> g_allocs{0};
}  // namespace

void* operator new(std::size_t n) {
  if (g_count_allocs.load(std::memory_order_relaxed)) g_allocs.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }

namespace pinnbake::nn {
namespace {

// Finite-difference steps (input and parameter units) and the accepted error, relative to the larger of
// the compared magnitude and kAbsFloor (so values near zero are judged absolutely).
constexpr double kStepX = 1e-5;
constexpr double kStepP = 1e-5;
constexpr double kRelTol = 1e-6;
constexpr double kAbsFloor = 1e-2;
// The independent scalar reference and the vectorised tanh differ by round-off only.
constexpr double kRefTol = 1e-13;

double rel_err(double a, double b) { return std::abs(a - b) / std::max({std::abs(a), std::abs(b), kAbsFloor}); }

// Parameter offsets by the layout documented in mlp.h, recomputed here independently.
struct LayerSpan {
  int rows, cols;
  Eigen::Index w, b;
};
std::vector<LayerSpan> spans(const MlpShape& s) {
  std::vector<LayerSpan> out;
  Eigen::Index off = 0;
  int fan_in = s.inputs;
  for (int l = 0; l <= s.hidden_layers; ++l) {
    const int fan_out = l == s.hidden_layers ? s.outputs : s.width;
    out.push_back({fan_out, fan_in, off, off + static_cast<Eigen::Index>(fan_out) * fan_in});
    off += static_cast<Eigen::Index>(fan_out) * fan_in + fan_out;
    fan_in = fan_out;
  }
  return out;
}

// Plain scalar loops with std::tanh: the value stream's oracle.
Eigen::MatrixXd reference_value(const MlpShape& s, const Eigen::VectorXd& p, const Eigen::MatrixXd& x) {
  const auto sp = spans(s);
  Eigen::MatrixXd out(s.outputs, x.cols());
  for (Eigen::Index n = 0; n < x.cols(); ++n) {
    std::vector<double> a(x.data() + n * x.rows(), x.data() + (n + 1) * x.rows());
    for (std::size_t l = 0; l < sp.size(); ++l) {
      std::vector<double> z(sp[l].rows);
      for (int r = 0; r < sp[l].rows; ++r) {
        double acc = p[sp[l].b + r];
        for (int c = 0; c < sp[l].cols; ++c) acc += p[sp[l].w + static_cast<Eigen::Index>(c) * sp[l].rows + r] * a[c];
        z[r] = l + 1 < sp.size() ? std::tanh(acc) : acc;
      }
      a = z;
    }
    for (int r = 0; r < s.outputs; ++r) out(r, n) = a[r];
  }
  return out;
}

Eigen::VectorXd test_params(const Mlp& net, std::uint64_t seed, bool perturb_biases) {
  Eigen::VectorXd p(net.num_params());
  net.init_params(seed, p);
  if (perturb_biases) {
    std::mt19937_64 rng(seed * 7 + 1);
    std::uniform_real_distribution<double> u(-0.8, 0.8);
    for (const auto& sp : spans(net.shape()))
      for (int r = 0; r < sp.rows; ++r) p[sp.b + r] = u(rng);
  }
  return p;
}

Eigen::MatrixXd random_x(int d, int n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1.5, 1.5);
  Eigen::MatrixXd x(d, n);
  for (Eigen::Index k = 0; k < x.size(); ++k) x.data()[k] = u(rng);
  return x;
}

Eigen::MatrixXd run(const Mlp& net, const Eigen::VectorXd& p, const Eigen::MatrixXd& x, int order) {
  Workspace ws;
  net.forward(p, x, order, ws);
  return ws.out;
}

struct Case {
  int inputs, width, hidden;
};
const Case kCases[] = {{1, 16, 5}, {1, 16, 1}, {1, 7, 5}, {1, 7, 1}, {2, 16, 5}, {2, 16, 1}, {2, 7, 5}, {2, 7, 1}, {1, 7, 0}};

TEST(Mlp, ValueMatchesScalarReference) {
  for (const Case& c : kCases) {
    const MlpShape shape{c.inputs, c.width, c.hidden, 3};
    const Mlp net(shape);
    for (std::uint64_t seed : {1u, 2u, 3u}) {
      const Eigen::VectorXd p = test_params(net, seed, seed != 1);
      const Eigen::MatrixXd x = random_x(c.inputs, 13, seed + 100);
      const Eigen::MatrixXd ref = reference_value(shape, p, x);
      for (int order = 0; order <= 2; ++order) {
        const Eigen::MatrixXd out = run(net, p, x, order);
        ASSERT_EQ(out.rows(), 3);
        ASSERT_EQ(out.cols(), (1 + c.inputs * order) * 13);
        for (Eigen::Index k = 0; k < ref.size(); ++k)
          ASSERT_LE(std::abs(out.data()[k] - ref.data()[k]), kRefTol * std::max(1.0, std::abs(ref.data()[k])))
              << "width " << c.width << " depth " << c.hidden << " D " << c.inputs << " order " << order;
      }
    }
  }
}

TEST(Mlp, DerivativeStreamsMatchFiniteDifferences) {
  const int N = 11;
  for (const Case& c : kCases) {
    const MlpShape shape{c.inputs, c.width, c.hidden, 3};
    const Mlp net(shape);
    for (std::uint64_t seed : {4u, 5u, 6u}) {
      const Eigen::VectorXd p = test_params(net, seed, seed != 4);
      const Eigen::MatrixXd x = random_x(c.inputs, N, seed + 200);
      const Eigen::MatrixXd out2 = run(net, p, x, 2);
      for (int i = 0; i < c.inputs; ++i) {
        Eigen::MatrixXd xp = x, xm = x;
        xp.row(i).array() += kStepX;
        xm.row(i).array() -= kStepX;
        // f_x from f (order 0), f_xx from f_x (order 1, stream 1 + i).
        const Eigen::MatrixXd fx = (run(net, p, xp, 0) - run(net, p, xm, 0)) / (2 * kStepX);
        const Eigen::MatrixXd fp1 = run(net, p, xp, 1), fm1 = run(net, p, xm, 1);
        const Eigen::MatrixXd fxx =
            (fp1.middleCols((1 + i) * N, N) - fm1.middleCols((1 + i) * N, N)) / (2 * kStepX);
        const auto ad_x = out2.middleCols((1 + i) * N, N);
        const auto ad_xx = out2.middleCols((1 + c.inputs + i) * N, N);
        for (int r = 0; r < 3; ++r)
          for (int n = 0; n < N; ++n) {
            EXPECT_LE(rel_err(ad_x(r, n), fx(r, n)), kRelTol)
                << "f_x" << i << " width " << c.width << " depth " << c.hidden << " D " << c.inputs;
            EXPECT_LE(rel_err(ad_xx(r, n), fxx(r, n)), kRelTol)
                << "f_xx" << i << " width " << c.width << " depth " << c.hidden << " D " << c.inputs;
          }
      }
    }
  }
}

TEST(Mlp, LowerOrdersGiveTheSameLeadingStreams) {
  for (const Case& c : kCases) {
    const Mlp net({c.inputs, c.width, c.hidden, 3});
    const Eigen::VectorXd p = test_params(net, 9, true);
    const int N = 17;
    const Eigen::MatrixXd x = random_x(c.inputs, N, 9);
    const Eigen::MatrixXd o0 = run(net, p, x, 0), o1 = run(net, p, x, 1), o2 = run(net, p, x, 2);
    // Each column of a product accumulates over the same inner dimension in the same order, so the
    // streams agree to round-off; allow a few ulp for a different GEMM panel split.
    EXPECT_LE((o0 - o2.leftCols(N)).cwiseAbs().maxCoeff(), 1e-15);
    EXPECT_LE((o1 - o2.leftCols((1 + c.inputs) * N)).cwiseAbs().maxCoeff(), 1e-15);
  }
}

// Loss of the outputs and its adjoint, for the gradient checks.
struct Loss {
  bool linear;
  Eigen::MatrixXd C;  // linear: coefficients; nonlinear: per-entry weights
  double value(const Eigen::MatrixXd& out) const {
    return linear ? (C.array() * out.array()).sum() : (C.array() * out.array().square()).sum();
  }
  Eigen::MatrixXd adjoint(const Eigen::MatrixXd& out) const {
    return linear ? C : Eigen::MatrixXd(2.0 * C.array() * out.array());
  }
};

TEST(Mlp, ParameterGradientMatchesFiniteDifferences) {
  const int N = 6;
  for (const Case& c : kCases) {
    const Mlp net({c.inputs, c.width, c.hidden, 3});
    for (int order = 0; order <= 2; ++order) {
      for (bool linear : {true, false}) {
        const std::uint64_t seed = 31 + order + (linear ? 0 : 10);
        const Eigen::VectorXd p = test_params(net, seed, true);
        const Eigen::MatrixXd x = random_x(c.inputs, N, seed);
        const int S = 1 + c.inputs * order;
        Loss loss{linear, random_x(3, S * N, seed + 1)};
        if (!linear)  // per-stream weights, like a PINN loss's term weights
          for (int s = 0; s < S; ++s) loss.C.middleCols(s * N, N).array() = 0.3 + 0.5 * s;

        Workspace ws;
        net.forward(p, x, order, ws);
        ws.d_out = loss.adjoint(ws.out);
        Eigen::VectorXd g = Eigen::VectorXd::Zero(net.num_params());
        net.backward(p, ws, g);

        Eigen::VectorXd q = p;
        for (int k = 0; k < net.num_params(); ++k) {
          q[k] = p[k] + kStepP;
          const double lp = loss.value(run(net, q, x, order));
          q[k] = p[k] - kStepP;
          const double lm = loss.value(run(net, q, x, order));
          q[k] = p[k];
          const double fd = (lp - lm) / (2 * kStepP);
          ASSERT_LE(rel_err(g[k], fd), kRelTol) << "param " << k << " width " << c.width << " depth " << c.hidden
                                                 << " D " << c.inputs << " order " << order
                                                 << (linear ? " linear" : " nonlinear");
        }
      }
    }
  }
}

TEST(Mlp, BackwardAddsToGrad) {
  const Mlp net({1, 16, 2, 3});
  const Eigen::VectorXd p = test_params(net, 3, true);
  Workspace ws;
  net.forward(p, random_x(1, 5, 3), 2, ws);
  ws.d_out = random_x(3, 15, 4);
  Eigen::VectorXd g0 = Eigen::VectorXd::Zero(net.num_params());
  net.backward(p, ws, g0);
  Eigen::VectorXd g1 = Eigen::VectorXd::Constant(net.num_params(), 0.25);
  net.backward(p, ws, g1);
  EXPECT_LE((g1.array() - 0.25 - g0.array()).abs().maxCoeff(), 1e-15);
}

TEST(Mlp, WarmWorkspaceDoesNotAllocate) {
  for (int width : {16, 7}) {
    const Mlp net({2, width, 5, 3});
    const Eigen::VectorXd p = test_params(net, 3, true);
    const Eigen::MatrixXd x = random_x(2, 100, 3);
    Workspace ws;
    Eigen::VectorXd g = Eigen::VectorXd::Zero(net.num_params());
    net.forward(p, x, 2, ws);
    ws.d_out = ws.out;
    net.backward(p, ws, g);
    g_allocs = 0;
    g_count_allocs = true;
    for (int rep = 0; rep < 3; ++rep) {
      net.forward(p, x, 2, ws);
      ws.d_out = ws.out;
      net.backward(p, ws, g);
    }
    g_count_allocs = false;
    EXPECT_EQ(g_allocs.load(), 0) << "width " << width;
  }
}

TEST(Mlp, InitParams) {
  const MlpShape shape{1, 16, 5, 3};
  const Mlp net(shape);
  EXPECT_EQ(net.num_params(), 16 * 1 + 16 + 4 * (16 * 16 + 16) + 3 * 16 + 3);
  Eigen::VectorXd a(net.num_params()), b(net.num_params()), c(net.num_params());
  net.init_params(42, a);
  net.init_params(42, b);
  net.init_params(43, c);
  EXPECT_EQ(a, b);
  EXPECT_GT((a - c).cwiseAbs().maxCoeff(), 0.1);
  for (const auto& sp : spans(shape)) {
    const double bound = std::sqrt(6.0 / (sp.rows + sp.cols));
    const auto w = a.segment(sp.w, static_cast<Eigen::Index>(sp.rows) * sp.cols);
    EXPECT_LE(w.cwiseAbs().maxCoeff(), bound);
    // Uniform on [-bound, bound]: the extremes and the mean are near where they should be.
    if (w.size() >= 48) {
      EXPECT_GT(w.maxCoeff(), 0.8 * bound);
      EXPECT_LT(w.minCoeff(), -0.8 * bound);
      EXPECT_LT(std::abs(w.mean()), 0.25 * bound);
    }
    EXPECT_EQ(a.segment(sp.b, sp.rows).cwiseAbs().maxCoeff(), 0.0);
  }
}

TEST(Mlp, FlopsMatchHandCount) {
  // 1-2-1 net, order 2 (S = 3), n = 5: 15 stacked columns.
  // Forward: layer 0 (2x1) 2*15 = 30 multiply-adds, layer 1 (1x2) 30 -> 60 MACs = 120 FLOP.
  // Backward: weight gradients 30 + 30, input adjoint of layer 1 only 30 -> 90 MACs = 180 FLOP.
  const Mlp net({1, 2, 1, 1});
  EXPECT_EQ(net.flops(5, 2, false), 120.0);
  EXPECT_EQ(net.flops(5, 2, true), 300.0);
  // Order 0: 5 columns -> a third.
  EXPECT_EQ(net.flops(5, 0, true), 100.0);
}

TEST(Mlp, RejectsBadShapesAndSizes) {
  EXPECT_THROW(Mlp({0, 16, 5, 3}), Error);
  EXPECT_THROW(Mlp({1, 16, -1, 3}), Error);
  const Mlp net({1, 16, 2, 3});
  Workspace ws;
  EXPECT_THROW(net.forward(Eigen::VectorXd::Zero(3), Eigen::MatrixXd::Zero(1, 4), 2, ws), Error);
  const Eigen::VectorXd p = Eigen::VectorXd::Zero(net.num_params());
  EXPECT_THROW(net.forward(p, Eigen::MatrixXd::Zero(2, 4), 2, ws), Error);
  EXPECT_THROW(net.forward(p, Eigen::MatrixXd::Zero(1, 4), 3, ws), Error);
  net.forward(p, Eigen::MatrixXd::Zero(1, 4), 2, ws);
  ws.d_out = Eigen::MatrixXd::Zero(3, 4);
  Eigen::VectorXd g = Eigen::VectorXd::Zero(net.num_params());
  EXPECT_THROW(net.backward(p, ws, g), Error);
}

TEST(Mlp, TanhKeepsRelativeAccuracyNearZero) {
  // A 1-1-1 net with weight 1, bias 0 and output weight 1 returns tanh(x) itself.
  const Mlp net({1, 1, 1, 1});
  Eigen::VectorXd p(4);
  p << 1.0, 0.0, 1.0, 0.0;
  Eigen::MatrixXd x(1, 8);
  x << 1e-300, 1e-12, 3e-5, 0.01, 0.124, 0.126, 0.6, 25.0;
  const Eigen::MatrixXd out = run(net, p, x, 2);
  for (int n = 0; n < 8; ++n) {
    const double t = std::tanh(x(0, n));
    EXPECT_LE(std::abs(out(0, n) - t), 1e-14 * std::abs(t)) << x(0, n);
    EXPECT_LE(std::abs(out(0, 8 + n) - (1 - t * t)), 1e-14) << x(0, n);
    EXPECT_LE(std::abs(out(0, 16 + n) - (-2 * t * (1 - t * t))), 1e-14) << x(0, n);
  }
}


TEST(Mlp, Width16TanhKeepsRelativeAccuracyNearZero) {
  // The width-16 path has its own SIMD tanh. A 1-16-3 net with all first-layer weights 1, zero biases and
  // one-hot output rows returns tanh(x) of neurons 0, 7 and 15 (first, middle and last SIMD lane block).
  // 19 points: one full chunk of 16 plus a 3-point tail, so every column-block kernel runs.
  const Mlp net({1, 16, 1, 3});
  const auto sp = spans(net.shape());
  Eigen::VectorXd p = Eigen::VectorXd::Zero(net.num_params());
  p.segment(sp[0].w, 16).setOnes();
  const int picked[3] = {0, 7, 15};
  for (int r = 0; r < 3; ++r) p[sp[1].w + static_cast<Eigen::Index>(picked[r]) * 3 + r] = 1.0;
  Eigen::MatrixXd x(1, 19);
  x << 1e-300, 1e-12, 3e-5, 0.01, 0.124, 0.126, 0.6, 25.0, -1e-12, -0.124, -0.126, -0.6, -25.0, 800.0, -800.0,
      0.0, 2.5, -3.7, 0.3;
  const Eigen::MatrixXd out = run(net, p, x, 2);
  const int N = 19;
  for (int n = 0; n < N; ++n) {
    const double t = std::tanh(x(0, n));
    for (int r = 0; r < 3; ++r) {
      EXPECT_LE(std::abs(out(r, n) - t), 1e-14 * std::abs(t)) << x(0, n) << " output " << r;
      EXPECT_LE(std::abs(out(r, N + n) - (1 - t * t)), 1e-14) << x(0, n) << " output " << r;
      EXPECT_LE(std::abs(out(r, 2 * N + n) - (-2 * t * (1 - t * t))), 1e-14) << x(0, n) << " output " << r;
    }
  }
}

TEST(Mlp, ColumnsDoNotDependOnBatchSize) {
  // On the width-16 path each output column is one fixed operation sequence whatever the chunking and
  // kernel blocking, so a point evaluated in a batch of 37 (chunks 16 + 16 + 5) and alone gives the same
  // bits. (The generic path's Eigen GEMM and array exp split columns by batch size, so it is not held to this.)
  for (const Case& c : kCases) {
    if (c.width != 16) continue;
    const Mlp net({c.inputs, c.width, c.hidden, 3});
    const Eigen::VectorXd p = test_params(net, 12, true);
    const int N = 37;
    const Eigen::MatrixXd x = random_x(c.inputs, N, 12);
    const Eigen::MatrixXd all = run(net, p, x, 2);
    const int S = 1 + 2 * c.inputs;
    for (int n : {0, 7, 15, 16, 31, 36}) {
      const Eigen::MatrixXd one = run(net, p, x.col(n), 2);
      for (int s = 0; s < S; ++s)
        EXPECT_EQ(one.col(s), all.col(static_cast<Eigen::Index>(s) * N + n))
            << "point " << n << " stream " << s << " width " << c.width << " depth " << c.hidden << " D "
            << c.inputs;
    }
  }
}

TEST(Mlp, EvaluateGivesForwardsOutputsInBlocks) {
  // Batch sizes below, at and across block boundaries (the last block padded), every order and shape.
  for (const Case& c : kCases)
    for (int order = 0; order <= 2; ++order)
      for (int N : {1, kEvalBlock - 1, kEvalBlock, kEvalBlock + 1, 3 * kEvalBlock + 5}) {
        const Mlp net({c.inputs, c.width, c.hidden, 3});
        const Eigen::VectorXd p = test_params(net, 21, true);
        const Eigen::MatrixXd x = random_x(c.inputs, N, 21 + N);
        const Eigen::MatrixXd want = run(net, p, x, order);
        Workspace ws;
        Eigen::MatrixXd got;
        net.evaluate(p, x, order, ws, got);
        ASSERT_EQ(got.rows(), want.rows());
        ASSERT_EQ(got.cols(), want.cols());
        const std::string what = "width " + std::to_string(c.width) + " depth " + std::to_string(c.hidden) + " D " +
                                 std::to_string(c.inputs) + " order " + std::to_string(order) + " N " + std::to_string(N);
        if (c.width == 16)
          EXPECT_EQ(got, want) << what;  // the fast path: the same bits
        else
          EXPECT_LE((got - want).cwiseAbs().maxCoeff(), kRefTol * std::max(1.0, want.cwiseAbs().maxCoeff())) << what;
      }
}

TEST(Mlp, EvaluateKeepsItsWorkspaceSmallAndLeavesNoBackward) {
  const Mlp net({1, 16, 5, 3});
  const Eigen::VectorXd p = test_params(net, 4, true);
  Workspace ws;
  Eigen::MatrixXd out;
  net.evaluate(p, random_x(1, 1000, 4), 2, ws, out);
  // What a forward keeps grows with the points; evaluate's stays one block's.
  Eigen::Index doubles = ws.out.size() + ws.block.size();
  for (const auto& m : ws.cache) doubles += m.size();
  for (const auto& m : ws.scratch) doubles += m.size();
  EXPECT_LE(doubles * static_cast<Eigen::Index>(sizeof(double)), 96 * 1024);
  // A warm workspace and output do not allocate, whatever the batch's remainder. (operator new counts the
  // standard containers; Eigen's buffers are malloc'ed, so their addresses are compared instead.)
  const Eigen::MatrixXd x = random_x(1, 1000, 5);
  std::vector<const double*> buffers{out.data(), ws.out.data(), ws.block.data()};
  for (const auto& m : ws.cache) buffers.push_back(m.data());
  g_allocs = 0;
  g_count_allocs = true;
  net.evaluate(p, x, 2, ws, out);
  g_count_allocs = false;
  EXPECT_EQ(g_allocs.load(), 0);
  std::vector<const double*> after{out.data(), ws.out.data(), ws.block.data()};
  for (const auto& m : ws.cache) after.push_back(m.data());
  EXPECT_EQ(after, buffers);
  ws.d_out = Eigen::MatrixXd::Zero(3, 3 * 1000);
  Eigen::VectorXd g = Eigen::VectorXd::Zero(net.num_params());
  EXPECT_THROW(net.backward(p, ws, g), Error);
  EXPECT_THROW(net.evaluate(p, Eigen::MatrixXd::Zero(2, 4), 2, ws, out), Error);
  EXPECT_THROW(net.evaluate(p, Eigen::MatrixXd::Zero(1, 4), 3, ws, out), Error);
}

}  // namespace
}  // namespace pinnbake::nn

namespace pinnbake::nn {
namespace {

// The Jacobian contracted with any output adjoint is the gradient backward gives: J vec(d_out) (columns are
// out's flat index), for every shape, input count and order.
TEST(Mlp, JacobianContractsToTheBackwardGradient) {
  for (const Case& c : kCases) {
    const Mlp net({c.inputs, c.width, c.hidden, 3});
    for (int order = 0; order <= 2; ++order) {
      const Eigen::VectorXd p = test_params(net, 71 + order, true);
      const Eigen::MatrixXd x = random_x(c.inputs, 5, 72 + order);
      Workspace ws;
      net.forward(p, x, order, ws);
      ws.d_out = random_x(3, static_cast<int>(ws.out.cols()), 73 + order);
      Eigen::VectorXd g = Eigen::VectorXd::Zero(net.num_params());
      net.backward(p, ws, g);
      Eigen::MatrixXd J;
      net.jacobian(p, x, order, J);
      const Eigen::VectorXd via_j = J * Eigen::Map<const Eigen::VectorXd>(ws.d_out.data(), ws.d_out.size());
      EXPECT_LE((via_j - g).cwiseAbs().maxCoeff(), 1e-11 * (1 + g.cwiseAbs().maxCoeff()))
          << "width " << c.width << " depth " << c.hidden << " D " << c.inputs << " order " << order;
    }
  }
}

// Each column of jacobian_products is the gradient backward gives for an adjoint that is that column's
// seeds at its own point and zero at every other: a seed applied at the wrong point, stream or output
// moves that column away from the backward gradient.
TEST(Mlp, JacobianProductsArePerPointBackwardGradients) {
  constexpr int kSeeds = 2;
  for (const Case& c : kCases) {
    const Mlp net({c.inputs, c.width, c.hidden, 3});
    for (int order = 0; order <= 2; ++order) {
      const Eigen::VectorXd p = test_params(net, 81 + order, true);
      const int n = 4, S = 1 + c.inputs * order;
      const Eigen::MatrixXd x = random_x(c.inputs, n, 82 + order);
      const Eigen::MatrixXd seeds = random_x(3 * S, kSeeds * n, 83 + order);
      Eigen::MatrixXd Jt(net.num_params(), kSeeds * n);
      net.jacobian_products(p, x, order, seeds, Jt);
      Workspace ws;
      net.forward(p, x, order, ws);
      for (int j = 0; j < n; ++j)
        for (int r = 0; r < kSeeds; ++r) {
          ws.d_out.setZero(3, S * n);
          for (int s = 0; s < S; ++s) ws.d_out.col(s * n + j) = seeds.col(kSeeds * j + r).segment(3 * s, 3);
          Eigen::VectorXd g = Eigen::VectorXd::Zero(net.num_params());
          net.backward(p, ws, g);
          EXPECT_LE((Jt.col(kSeeds * j + r) - g).cwiseAbs().maxCoeff(), 1e-11 * (1 + g.cwiseAbs().maxCoeff()))
              << "width " << c.width << " depth " << c.hidden << " D " << c.inputs << " order " << order << " point " << j;
        }
    }
  }
}

}  // namespace
}  // namespace pinnbake::nn
