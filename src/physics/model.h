// The physics a fit enforces, behind one interface so the spring f(t), the rope (one network per time
// window, f(tau) -> every node's position and every segment's tension) and the rotational spring share the
// trainer (fit/train.h). A model sees the network output after the key constraint as
// typed derivative Streams at the collocation points and returns its named loss terms with per-point
// squared residuals and, when asked, the adjoints of the weighted terms with respect to the streams and to
// its learnable parameters. Everything is nondimensional (fit/problem.h gives the scaling).
//
// Learnable physical parameters are unconstrained reals theta (e.g. log omega^2), so any optimiser step
// keeps the physical values valid (positive stiffness, non-negative damping).
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

namespace pinnbake::physics {

// Derivative streams of a vector field y(x), x in R^D, over n points, up to order 2, in the layout of
// nn::Workspace::out: block 0 the value, block 1 + i the first derivative d/dx_i, block 1 + D + i the pure
// second derivative d2/dx_i^2 (mixed second derivatives are not carried). Each block is rows x n.
struct Streams {
  Eigen::MatrixXd data;  // rows x (count() * n)
  int n = 0;
  int dims = 1;
  int order = 2;

  Streams() = default;
  Streams(int rows, int points, int input_dims, int derivative_order)
      : data(Eigen::MatrixXd::Zero(rows, count(input_dims, derivative_order) * points)), n(points),
        dims(input_dims), order(derivative_order) {}

  static int count(int dims, int order) { return 1 + dims * order; }
  int count() const { return count(dims, order); }
  int rows() const { return static_cast<int>(data.rows()); }

  // Zeroed streams of the same shape as `like` (reuses this one's memory when the size matches).
  void zero_like(const Streams& like) {
    data.setZero(like.data.rows(), like.data.cols());
    n = like.n;
    dims = like.dims;
    order = like.order;
  }

  auto block(int s) { return data.middleCols(static_cast<Eigen::Index>(s) * n, n); }
  auto block(int s) const { return data.middleCols(static_cast<Eigen::Index>(s) * n, n); }
  auto value() { return block(0); }
  auto value() const { return block(0); }
  auto d(int i) { return block(1 + i); }
  auto d(int i) const { return block(1 + i); }
  auto dd(int i) { return block(1 + dims + i); }
  auto dd(int i) const { return block(1 + dims + i); }
};

// One evaluation of a model's loss terms.
struct Evaluation {
  std::vector<double> terms;  // per term (Model::terms() order): the mean squared residual
  Eigen::MatrixXd pointwise;  // terms x n: each point's squared residual (the waterfall's pixels)
};

// The least-squares form of a model's term 0, for Gauss-Newton training (fit/train.h): per point
//     r(:, j) = sum_s coef[s] f_s(:, j) - c(theta)      (the same coefficients at every point and output)
// with term 0 = mean_j |r(:, j)|^2 (times its weight).
struct LinearResidual {
  std::vector<double> coef;  // per stream
  Eigen::MatrixXd r;         // outputs x n
  Eigen::MatrixXd dtheta;    // (outputs n) x num_params: d r(o, j) / d theta in row o + outputs j
};

// The general (nonlinear) least-squares form of a model's whole weighted loss, for Gauss-Newton training
// (fit/train.h, Optimizer::lm): per point j a residual vector r(:, j) of `rows` entries with
//     sum_i weights[i] term_i = mean_j |r(:, j)|^2
// (each term's weight, mean over nodes and scale folded into its rows), and its Jacobian blocks: with
// respect to the network outputs' streams at the same point (a small dense block per point; the
// prescribed rows after the outputs are not differentiated) and to the model's parameters theta.
struct LeastSquares {
  int rows = 0;              // residuals per point
  Eigen::MatrixXd r;         // rows x n
  // rows x (K n), K = outputs * count(): point j's block is columns [j K, (j + 1) K), its column o + outputs s
  // the derivative with respect to f_s(o, j) (stream s, output row o).
  Eigen::MatrixXd dstreams;
  Eigen::MatrixXd dtheta;    // (rows n) x num_params: d r(k, j) / d theta in row k + rows j
};

class Model {
 public:
  virtual ~Model() = default;
  virtual int inputs() const = 0;   // network inputs D: 1 (t) or 2 (t, u)
  virtual int outputs() const = 0;  // network outputs per point
  // Loss term names, e.g. {"momentum", "energy"}; term 0 is the residual the report's rms_residual is of.
  virtual std::vector<std::string> terms() const = 0;
  virtual int num_params() const = 0;  // learnable parameters
  virtual std::vector<double> initial_params() const = 0;

  // f: streams of order 2 over the points. weights: one per term; a term whose weight is 0 may be skipped
  // (then reported as 0). With df and dtheta non-null, ADDS sum_i w_i dL_i/df to *df (same shape as f)
  // and the same weighted derivative with respect to theta to dtheta[0 .. num_params).
  virtual Evaluation evaluate(const Streams& f, const double* theta, const std::vector<double>& weights, Streams* df,
                              double* dtheta) const = 0;
  // The LinearResidual of term 0 at f, when the loss is that term alone (the other weights 0) and the
  // residual is linear in the streams; false otherwise (the default).
  virtual bool linear_residual(const Streams&, const double*, const std::vector<double>&, LinearResidual*) const {
    return false;
  }
  // The LeastSquares of the weighted loss at f (order 2); false when the loss is not a sum of squares of
  // smooth residuals (the default).
  virtual bool least_squares(const Streams&, const double*, const std::vector<double>&, LeastSquares*) const { return false; }
};

}  // namespace pinnbake::physics
