// GCC 12's AVX-512 intrinsics trip -Wmaybe-uninitialized on their own `__Y = __Y` idiom once Eigen's
// kernels are inlined (GCC bug 105593, fixed in 12.3); the pragma must precede the first Eigen include.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"

#include "nn/mlp.h"

#include <cmath>
#include <string>

#include "core/error.h"

namespace pinnbake::nn {

namespace {

// The thesis width: compiled with 16-row matrix types so Eigen unrolls the small products.
constexpr int kFixedWidth = 16;

// Below this |z| the exp form of tanh loses relative accuracy (1 - 2/(1+e^{2z}) cancels), so a
// Taylor polynomial takes over. At 0.125 the truncated z^17 term is ~2e-18 relative and the exp
// form's cancellation costs at most ~8 ulp.
constexpr double kTanhSeriesBelow = 0.125;

// Odd Taylor coefficients of tanh: z^3 .. z^15.
constexpr double kT3 = -1.0 / 3.0;
constexpr double kT5 = 2.0 / 15.0;
constexpr double kT7 = -17.0 / 315.0;
constexpr double kT9 = 62.0 / 2835.0;
constexpr double kT11 = -1382.0 / 155925.0;
constexpr double kT13 = 21844.0 / 6081075.0;
constexpr double kT15 = -929569.0 / 638512875.0;

// SplitMix64 finaliser: a counter-based generator, so parameter k depends only on (seed, k).
std::uint64_t mix64(std::uint64_t z) {
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

double uniform01(std::uint64_t seed, std::uint64_t counter) {
  const std::uint64_t h = mix64(mix64(seed + 0x9E3779B97F4A7C15ULL) + (counter + 1) * 0x9E3779B97F4A7C15ULL);
  return static_cast<double>(h >> 11) * 0x1.0p-53;
}

void ensure(Eigen::MatrixXd& m, Eigen::Index rows, Eigen::Index cols) {
  // resize() keeps the buffer when the element count is unchanged, so a repeated batch size never allocates.
  if (m.rows() != rows || m.cols() != cols) m.resize(rows, cols);
}

// Cache layout in Workspace, for H hidden layers:
//   cache[l], l = 0..H        stacked input streams of layer l (cache[0] = x, e_i, 0)
//   cache[H + 1 + l]          layer l's s', s'', s''' side by side (width x 3N)
//   cache[2H + 1 + l]         layer l's stacked pre-activations z, z_i, z_ii (width x S*N)
//   scratch[0], scratch[1]    adjoint ping-pong (width x S*N)
//   scratch[2]                exp(2z) temporary (width x N)
struct Layout {
  int h;
  int act(int l) const { return l; }
  int deriv(int l) const { return h + 1 + l; }
  int pre(int l) const { return 2 * h + 1 + l; }
  int cache_size() const { return 3 * h + 1; }
};

// tanh and its first three derivatives over a contiguous array. The exp is Eigen's vectorised one; the
// rest is a plain loop the compiler vectorises (blend included).
void tanh_streams(const double* z, double* e, double* s, double* d1, double* d2, double* d3, Eigen::Index count,
                  int order) {
  Eigen::Map<Eigen::ArrayXd> ex(e, count);
  ex = (2.0 * Eigen::Map<const Eigen::ArrayXd>(z, count)).exp();
  for (Eigen::Index k = 0; k < count; ++k) {
    const double zz = z[k];
    const double q = 1.0 - 2.0 / (1.0 + e[k]);
    const double z2 = zz * zz;
    const double p =
        zz + zz * z2 * (kT3 + z2 * (kT5 + z2 * (kT7 + z2 * (kT9 + z2 * (kT11 + z2 * (kT13 + z2 * kT15))))));
    const double t = std::abs(zz) < kTanhSeriesBelow ? p : q;
    s[k] = t;
    const double sp = 1.0 - t * t;
    d1[k] = sp;
    if (order >= 1) {
      d2[k] = -2.0 * t * sp;
      d3[k] = -2.0 * sp * sp + 4.0 * t * t * sp;
    }
  }
}

template <int R>
struct Impl {
  using Mat = Eigen::Matrix<double, R, Eigen::Dynamic>;
  using MapM = Eigen::Map<Mat>;
  using CMapM = Eigen::Map<const Mat>;
  using Sq = Eigen::Matrix<double, R, R>;
  using Last = Eigen::Matrix<double, Eigen::Dynamic, R>;

  static void forward(const MlpShape& sh, const double* p, const Eigen::Ref<const Eigen::MatrixXd>& x, int order,
                      Workspace& ws) {
    const int D = sh.inputs, H = sh.hidden_layers, w = sh.width, N = static_cast<int>(x.cols());
    const int S = 1 + D * order;
    const Eigen::Index SN = static_cast<Eigen::Index>(S) * N;
    const Layout lay{H};
    ws.cache.resize(lay.cache_size());
    ws.scratch.resize(3);

    Eigen::MatrixXd& x0 = ws.cache[lay.act(0)];
    ensure(x0, D, SN);
    x0.leftCols(N) = x;
    x0.rightCols(SN - N).setZero();
    if (order >= 1)
      for (int i = 0; i < D; ++i) x0.block(i, static_cast<Eigen::Index>(1 + i) * N, 1, N).setOnes();

    ensure(ws.scratch[2], w, N);
    const Eigen::Index wn = static_cast<Eigen::Index>(w) * N;
    for (int l = 0; l < H; ++l) {
      const int fan_in = l == 0 ? D : w;
      Eigen::Map<const Eigen::MatrixXd> Wd(p, w, fan_in);
      Eigen::Map<const Eigen::VectorXd> b(p + static_cast<Eigen::Index>(w) * fan_in, w);
      p += static_cast<Eigen::Index>(w) * fan_in + w;

      Eigen::MatrixXd& zc = ws.cache[lay.pre(l)];
      Eigen::MatrixXd& dc = ws.cache[lay.deriv(l)];
      Eigen::MatrixXd& ac = ws.cache[lay.act(l + 1)];
      ensure(zc, w, SN);
      ensure(dc, w, 3 * static_cast<Eigen::Index>(N));
      ensure(ac, w, SN);
      MapM z(zc.data(), w, SN);
      if (l == 0) {
        z.noalias() = Wd * ws.cache[lay.act(0)];
      } else {
        Eigen::Map<const Sq> W(Wd.data(), w, w);
        z.noalias() = W * CMapM(ws.cache[lay.act(l)].data(), w, SN);
      }
      z.leftCols(N).colwise() += b;

      double* zp = zc.data();
      double* ap = ac.data();
      double* d1 = dc.data();
      double* d2 = d1 + wn;
      double* d3 = d2 + wn;
      tanh_streams(zp, ws.scratch[2].data(), ap, d1, d2, d3, wn, order);
      for (int i = 0; i < D && order >= 1; ++i) {
        const double* zi = zp + (1 + i) * wn;
        double* ai = ap + (1 + i) * wn;
        for (Eigen::Index k = 0; k < wn; ++k) ai[k] = d1[k] * zi[k];
        if (order == 2) {
          const double* zii = zp + (1 + D + i) * wn;
          double* aii = ap + (1 + D + i) * wn;
          for (Eigen::Index k = 0; k < wn; ++k) aii[k] = d2[k] * zi[k] * zi[k] + d1[k] * zii[k];
        }
      }
    }

    const int fan_in = H == 0 ? D : w;
    Eigen::Map<const Eigen::MatrixXd> Wd(p, sh.outputs, fan_in);
    Eigen::Map<const Eigen::VectorXd> b(p + static_cast<Eigen::Index>(sh.outputs) * fan_in, sh.outputs);
    ensure(ws.out, sh.outputs, SN);
    if (H == 0) {
      ws.out.noalias() = Wd * ws.cache[lay.act(0)];
    } else {
      Eigen::Map<const Last> W(Wd.data(), sh.outputs, w);
      ws.out.noalias() = W * CMapM(ws.cache[lay.act(H)].data(), w, SN);
    }
    ws.out.leftCols(N).colwise() += b;
    ws.n = N;
    ws.order = order;
    ws.streams = S;
  }

  static void backward(const MlpShape& sh, const double* params, Workspace& ws, double* grad) {
    const int D = sh.inputs, H = sh.hidden_layers, w = sh.width, N = ws.n, order = ws.order;
    const Eigen::Index SN = static_cast<Eigen::Index>(ws.streams) * N;
    const Eigen::Index wn = static_cast<Eigen::Index>(w) * N;
    const Layout lay{H};

    Eigen::Index off_last = 0;
    for (int l = 0; l < H; ++l) off_last += static_cast<Eigen::Index>(w) * (l == 0 ? D : w) + w;

    const int fan_last = H == 0 ? D : w;
    {
      Eigen::Map<Eigen::MatrixXd> dW(grad + off_last, sh.outputs, fan_last);
      Eigen::Map<Eigen::VectorXd> db(grad + off_last + static_cast<Eigen::Index>(sh.outputs) * fan_last, sh.outputs);
      const Eigen::MatrixXd& a = ws.cache[lay.act(H)];
      dW.noalias() += ws.d_out * a.transpose();
      db += ws.d_out.leftCols(N).rowwise().sum();
      if (H == 0) return;
      ensure(ws.scratch[0], w, SN);
      ensure(ws.scratch[1], w, SN);
      Eigen::Map<const Last> W(params + off_last, sh.outputs, w);
      MapM(ws.scratch[0].data(), w, SN).noalias() = W.transpose() * ws.d_out;
    }

    int cur = 0;
    Eigen::Index off = off_last;
    for (int l = H - 1; l >= 0; --l) {
      const int fan_in = l == 0 ? D : w;
      off -= static_cast<Eigen::Index>(w) * fan_in + w;
      double* G = ws.scratch[cur].data();
      const double* zp = ws.cache[lay.pre(l)].data();
      const double* d1 = ws.cache[lay.deriv(l)].data();
      const double* d2 = d1 + wn;
      const double* d3 = d2 + wn;

      // Adjoints of a+ -> adjoints of z, in place: element k of every stream is read before it is written,
      // and the value adjoint is not read by the stream terms.
      for (Eigen::Index k = 0; k < wn; ++k) G[k] *= d1[k];
      {
        for (int i = 0; i < D && order >= 1; ++i) {
          double* Gi = G + (1 + i) * wn;
          const double* zi = zp + (1 + i) * wn;
          if (order == 1) {
            for (Eigen::Index k = 0; k < wn; ++k) {
              const double Ai = Gi[k];
              G[k] += Ai * d2[k] * zi[k];
              Gi[k] = Ai * d1[k];
            }
          } else {
            double* Gii = G + (1 + D + i) * wn;
            const double* zii = zp + (1 + D + i) * wn;
            for (Eigen::Index k = 0; k < wn; ++k) {
              const double Ai = Gi[k], Aii = Gii[k];
              G[k] += Ai * d2[k] * zi[k] + Aii * (d3[k] * zi[k] * zi[k] + d2[k] * zii[k]);
              Gi[k] = Ai * d1[k] + 2.0 * Aii * d2[k] * zi[k];
              Gii[k] = Aii * d1[k];
            }
          }
        }
      }
      Eigen::Map<Eigen::MatrixXd> dW(grad + off, w, fan_in);
      Eigen::Map<Eigen::VectorXd> db(grad + off + static_cast<Eigen::Index>(w) * fan_in, w);
      MapM Gm(G, w, SN);
      if (l == 0) {
        dW.noalias() += Gm * ws.cache[lay.act(0)].transpose();
      } else {
        Eigen::Map<Sq> dWs(dW.data(), w, w);
        dWs.noalias() += Gm * CMapM(ws.cache[lay.act(l)].data(), w, SN).transpose();
        Eigen::Map<const Sq> W(params + off, w, w);
        MapM(ws.scratch[1 - cur].data(), w, SN).noalias() = W.transpose() * Gm;
        cur = 1 - cur;
      }
      db += Gm.leftCols(N).rowwise().sum();
    }
  }
};

}  // namespace

Mlp::Mlp(const MlpShape& shape) : shape_(shape) {
  if (shape.inputs < 1 || shape.width < 1 || shape.hidden_layers < 0 || shape.outputs < 1)
    fail(Exit::usage, "nn: MlpShape: inputs, width and outputs must be >= 1 and hidden_layers >= 0 (got " +
                          std::to_string(shape.inputs) + ", " + std::to_string(shape.width) + ", " +
                          std::to_string(shape.hidden_layers) + ", " + std::to_string(shape.outputs) + ")");
  int fan_in = shape.inputs;
  for (int l = 0; l < shape.hidden_layers; ++l) {
    num_params_ += shape.width * fan_in + shape.width;
    fan_in = shape.width;
  }
  num_params_ += shape.outputs * fan_in + shape.outputs;
}

void Mlp::init_params(std::uint64_t seed, Eigen::Ref<Eigen::VectorXd> params) const {
  if (params.size() != num_params_)
    fail(Exit::internal, "nn: Mlp::init_params: params has " + std::to_string(params.size()) +
                             " entries, the network " + std::to_string(num_params_));
  Eigen::Index k = 0;
  int fan_in = shape_.inputs;
  for (int l = 0; l <= shape_.hidden_layers; ++l) {
    const int fan_out = l == shape_.hidden_layers ? shape_.outputs : shape_.width;
    const double bound = std::sqrt(6.0 / (fan_in + fan_out));
    for (int j = 0; j < fan_out * fan_in; ++j, ++k)
      params[k] = bound * (2.0 * uniform01(seed, static_cast<std::uint64_t>(k)) - 1.0);
    for (int j = 0; j < fan_out; ++j, ++k) params[k] = 0.0;
    fan_in = fan_out;
  }
}

void Mlp::forward(const Eigen::Ref<const Eigen::VectorXd>& params, const Eigen::Ref<const Eigen::MatrixXd>& x,
                  int order, Workspace& ws) const {
  if (params.size() != num_params_)
    fail(Exit::internal, "nn: Mlp::forward: params has " + std::to_string(params.size()) + " entries, the network " +
                             std::to_string(num_params_));
  if (x.rows() != shape_.inputs)
    fail(Exit::internal, "nn: Mlp::forward: x has " + std::to_string(x.rows()) + " rows, the network " +
                             std::to_string(shape_.inputs) + " inputs");
  if (order < 0 || order > 2)
    fail(Exit::internal, "nn: Mlp::forward: order " + std::to_string(order) + " is not 0, 1 or 2");
  if (shape_.width == kFixedWidth)
    Impl<kFixedWidth>::forward(shape_, params.data(), x, order, ws);
  else
    Impl<Eigen::Dynamic>::forward(shape_, params.data(), x, order, ws);
}

void Mlp::backward(const Eigen::Ref<const Eigen::VectorXd>& params, Workspace& ws,
                   Eigen::Ref<Eigen::VectorXd> grad) const {
  if (params.size() != num_params_ || grad.size() != num_params_)
    fail(Exit::internal, "nn: Mlp::backward: params/grad have " + std::to_string(params.size()) + "/" +
                             std::to_string(grad.size()) + " entries, the network " + std::to_string(num_params_));
  const Eigen::Index SN = static_cast<Eigen::Index>(ws.streams) * ws.n;
  if (ws.streams == 0 || ws.d_out.rows() != shape_.outputs || ws.d_out.cols() != SN)
    fail(Exit::internal, "nn: Mlp::backward: d_out is " + std::to_string(ws.d_out.rows()) + "x" +
                             std::to_string(ws.d_out.cols()) + ", the last forward gave " +
                             std::to_string(shape_.outputs) + "x" + std::to_string(SN));
  if (shape_.width == kFixedWidth)
    Impl<kFixedWidth>::backward(shape_, params.data(), ws, grad.data());
  else
    Impl<Eigen::Dynamic>::backward(shape_, params.data(), ws, grad.data());
}

double Mlp::flops(int n, int order, bool with_backward) const {
  // Matrix products only (2 FLOP per multiply-add); the elementwise tanh work is not counted.
  const double cols = static_cast<double>(1 + shape_.inputs * order) * n;
  double fwd = 0, bwd = 0;
  int fan_in = shape_.inputs;
  for (int l = 0; l <= shape_.hidden_layers; ++l) {
    const int fan_out = l == shape_.hidden_layers ? shape_.outputs : shape_.width;
    const double macs = static_cast<double>(fan_out) * fan_in * cols;
    fwd += macs;
    bwd += macs;                // weight gradient
    if (l > 0) bwd += macs;     // adjoint of the layer input (the network input needs none)
    fan_in = fan_out;
  }
  return 2.0 * (fwd + (with_backward ? bwd : 0.0));
}

}  // namespace pinnbake::nn
