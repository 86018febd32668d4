// A small tanh MLP y = N(x), x in R^D (the fits use D = 1, time; the streams below are general), with its
// input derivatives propagated forward analytically and the exact parameter gradient of any loss
// of those outputs computed by hand-written reverse mode. Double precision, no allocation per call
// once a Workspace has seen a batch size.
//
// Streams. One forward pass over N points evaluates S "streams", each an (outputs x N) block:
//   stream 0            value            N(x)
//   stream 1 + i        first derivative dN/dx_i,     i < D        (order >= 1)
//   stream 1 + D + i    pure second      d2N/dx_i^2,  i < D        (order == 2)
// so S = 1 + D * order. Mixed second derivatives are not needed by any model (spring: f, f_t, f_tt;
// rope: f, f_t, f_u, f_tt, f_uu) and are not computed.
//
// Parameters live outside the network, in one flat vector owned by the optimiser. Layout, for layer
// l = 0 .. L-1 (L = hidden_layers + 1): W_l (rows = fan-out, cols = fan-in, column-major) followed by
// b_l. Layers 0 .. L-2 are followed by tanh; the last layer is linear.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

namespace pinnbake::nn {

struct MlpShape {
  int inputs = 1;         // D
  int width = 16;         // neurons per hidden layer
  int hidden_layers = 5;  // tanh layers: the thesis net is Linear(1,16), 4 x Linear(16,16), Linear(16,3)
  int outputs = 3;
};

struct Workspace;

class Mlp {
 public:
  explicit Mlp(const MlpShape& shape);
  const MlpShape& shape() const { return shape_; }
  int num_params() const { return num_params_; }

  // Glorot-uniform weights, zero biases, from a counter-based generator: the same seed gives the same
  // parameters on every machine and thread count.
  void init_params(std::uint64_t seed, Eigen::Ref<Eigen::VectorXd> params) const;

  // x: D x N. Fills ws.out (outputs x S*N, stream s in columns [s*N, (s+1)*N)) and keeps what
  // backward needs. order in {0, 1, 2}.
  void forward(const Eigen::Ref<const Eigen::VectorXd>& params, const Eigen::Ref<const Eigen::MatrixXd>& x,
               int order, Workspace& ws) const;

  // Reverse mode through the last forward: reads ws.d_out (same shape as ws.out, dLoss/dout) and
  // ADDS dLoss/dparams to grad. Requires the last forward to have been run with the same params.
  void backward(const Eigen::Ref<const Eigen::VectorXd>& params, Workspace& ws,
                Eigen::Ref<Eigen::VectorXd> grad) const;

  // forward's outputs into out (outputs x S*N, the layout of ws.out) without keeping what backward needs:
  // kEvalBlock points at a time, so ws stays ~70 KB at the thesis size whatever N, where a forward keeps
  // ~6 KB per point (and each fresh page of it costs a page fault). Bit-identical to forward on the
  // width-16 fast path; on the generic path Eigen may order a product's sums differently (last bits).
  // Leaves ws unusable by backward until the next forward.
  void evaluate(const Eigen::Ref<const Eigen::VectorXd>& params, const Eigen::Ref<const Eigen::MatrixXd>& x,
                int order, Workspace& ws, Eigen::MatrixXd& out) const;

  // The Jacobian of every output stream with respect to the parameters, by reverse mode per point with one
  // seed per (output, stream): J is num_params x (outputs * S * N), its column (s N + j) outputs + o the
  // flat column-major index of forward's out(o, s N + j) (so J viewed as (outputs num_params) x (S N) has
  // row p + num_params o). For Gauss-Newton training (fit/train.h); the generic path, any shape.
  void jacobian(const Eigen::Ref<const Eigen::VectorXd>& params, const Eigen::Ref<const Eigen::MatrixXd>& x, int order,
                Eigen::MatrixXd& J) const;
  // Per point j the products of its Jacobian's transpose with R seeds: seeds is (outputs * S) x (R N), point
  // j's seeds in columns [j R, (j + 1) R), row o + outputs s the weight on out(o, s N + j); Jt is
  // num_params x (R N) (sized by the caller), column j R + r = sum_c d out_c(j) / d params * seeds(c, j R + r). One reverse pass
  // per point with R seeds: a least-squares model with fewer residuals per point than outputs * S (the
  // rope: 28 against 93) gets its residual Jacobian without the full one (jacobian is this with unit seeds).
  void jacobian_products(const Eigen::Ref<const Eigen::VectorXd>& params, const Eigen::Ref<const Eigen::MatrixXd>& x,
                         int order, const Eigen::Ref<const Eigen::MatrixXd>& seeds, Eigen::Ref<Eigen::MatrixXd> Jt) const;

  // Per neuron (every layer, the outputs' too) the parameter indices it owns: its incoming weights and its
  // bias. A block preconditioner's blocks (nn::LmOptions::blocks): the Gauss-Newton matrix couples a
  // neuron's weights through its shared inputs more than it couples different neurons.
  std::vector<std::vector<int>> neuron_blocks() const;

  // Multiply-add count of one forward (+ backward) pass over n points at the given order, for the
  // benchmark's GFLOP/s (2 FLOP per multiply-add).
  double flops(int n, int order, bool with_backward) const;

 private:
  void check(const Eigen::Ref<const Eigen::VectorXd>& params, const Eigen::Ref<const Eigen::MatrixXd>& x, int order,
             const char* what) const;
  void run_forward(const double* params, const Eigen::Ref<const Eigen::MatrixXd>& x, int order, Workspace& ws) const;

  MlpShape shape_;
  int num_params_ = 0;
};

// Points per block of Mlp::evaluate: the fast path's chunk, so a block's arrays stay in L1.
constexpr int kEvalBlock = 16;

// Scratch memory of forward/backward; one per thread. Sized on first use, reused after.
struct Workspace {
  Eigen::MatrixXd out;    // outputs x (S*N)
  Eigen::MatrixXd d_out;  // outputs x (S*N), filled by the caller before backward
  int n = 0;              // points of the last forward
  int order = 0;          // order of the last forward
  int streams = 0;        // S of the last forward
  // Implementation caches (per layer pre-activations and stacked streams); opaque to callers.
  std::vector<Eigen::MatrixXd> cache;
  std::vector<Eigen::MatrixXd> scratch;
  Eigen::MatrixXd block;  // evaluate: one block of input points, the last one padded

  auto stream(int s) { return out.middleCols(static_cast<Eigen::Index>(s) * n, n); }
  auto d_stream(int s) { return d_out.middleCols(static_cast<Eigen::Index>(s) * n, n); }
};

}  // namespace pinnbake::nn
