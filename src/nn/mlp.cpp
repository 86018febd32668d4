// GCC 12's AVX-512 intrinsics trip -Wmaybe-uninitialized on their own `__Y = __Y` idiom once Eigen's
// kernels are inlined (GCC bug 105593, fixed in 12.3); the pragma must precede the first Eigen include.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"

#include "nn/mlp.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "core/error.h"

namespace pinnbake::nn {

namespace {

// The thesis width, served by the hand-blocked fast path below (16 rows = whole SIMD packets).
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
//   scratch[2]                generic path: exp(2z) temporary (width x N); fast path: the last layer's
//                             padded outputs (whole packets x S*N)
//   scratch[3]                fast path only: the padded output adjoints (whole packets x S*N)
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

// ---------------------------------------------------------------------------------------------------------
// Width-16 fast path. At the thesis size (16x16 weights times 16 x 3N columns, N ~ 100) Eigen's GEMM spends
// as much time packing as multiplying, and the separate tanh / stream passes stream every layer through L2.
// Here each 16-row column is NP SIMD packets; products are register-blocked kernels reading the
// column-major operands in place, and points are processed in chunks so a chunk's pre-activations,
// activations and adjoints stay in L1 between the product and the elementwise work. Every output column
// is computed by the same operation sequence whatever the blocking, chunking or ISA tail handling, so
// streams agree across orders and results do not depend on N's remainder; there is no threading, so the
// floating-point order is fixed.
namespace fast {

using Eigen::internal::padd;
using Eigen::internal::pcmp_lt;
using Eigen::internal::pdiv;
using Eigen::internal::pexp;
using Eigen::internal::pmadd;
using Eigen::internal::pmul;
using Eigen::internal::pselect;
using Eigen::internal::pset1;
using Eigen::internal::psub;
using Packet = Eigen::internal::packet_traits<double>::type;
constexpr int kPS = static_cast<int>(sizeof(Packet) / sizeof(double));
constexpr int kW = kFixedWidth;
constexpr int kNP = kW / kPS;  // packets per 16-row column
// Accumulator packets a kernel keeps live: half the register file (32 zmm with AVX-512, 16 otherwise),
// which is also enough independent FMA chains to cover the FMA latency.
constexpr int kAccRegs = kPS == 8 ? 16 : 8;
// Points per chunk: 16 points x 5 streams x 16 rows x 8 bytes = 10 KB per array, L1-resident.
constexpr int kChunk = 16;
static_assert(kPS >= 2 && kW % kPS == 0, "fast path needs SIMD packets dividing the width");

inline Packet ld(const double* p) { return Eigen::internal::ploadu<Packet>(p); }
inline void st(double* p, const Packet& v) { Eigen::internal::pstoreu(p, v); }

// tanh by the same split as tanh_streams: 1 - 2/(1+e^{2z}) (Eigen's vectorised exp), Taylor below
// kTanhSeriesBelow. A NaN fails the comparison and takes the exp branch, like the scalar path.
inline Packet ptanh(const Packet& z) {
  const Packet one = pset1<Packet>(1.0), two = pset1<Packet>(2.0);
  const Packet q = psub(one, pdiv(two, padd(one, pexp(pmul(two, z)))));
  const Packet z2 = pmul(z, z);
  Packet s = pset1<Packet>(kT15);
  s = pmadd(s, z2, pset1<Packet>(kT13));
  s = pmadd(s, z2, pset1<Packet>(kT11));
  s = pmadd(s, z2, pset1<Packet>(kT9));
  s = pmadd(s, z2, pset1<Packet>(kT7));
  s = pmadd(s, z2, pset1<Packet>(kT5));
  s = pmadd(s, z2, pset1<Packet>(kT3));
  const Packet p = pmadd(pmul(z, z2), s, z);
  const Packet small = pcmp_lt(Eigen::internal::pabs(z), pset1<Packet>(kTanhSeriesBelow));
  return pselect(small, p, q);
}

// out[:, c] = bias + Wm in[:, c] for c < C. Wm: (RP*kPS) x K column-major; in: columns of ldin doubles
// (first K used); out: columns of RP*kPS doubles. bias may be null (zero).
template <int RP, int C>
inline void mm_block(const double* Wm, int K, const double* in, int ldin, double* out, const double* bias) {
  constexpr int R = RP * kPS;
  Packet acc[C][RP];
  for (int r = 0; r < RP; ++r) {
    const Packet b0 = bias ? ld(bias + r * kPS) : pset1<Packet>(0.0);
    for (int c = 0; c < C; ++c) acc[c][r] = b0;
  }
  for (int k = 0; k < K; ++k) {
    Packet w[RP];
    for (int r = 0; r < RP; ++r) w[r] = ld(Wm + k * R + r * kPS);
    for (int c = 0; c < C; ++c) {
      const Packet s = pset1<Packet>(in[c * ldin + k]);
      for (int r = 0; r < RP; ++r) acc[c][r] = pmadd(w[r], s, acc[c][r]);
    }
  }
  for (int c = 0; c < C; ++c)
    for (int r = 0; r < RP; ++r) st(out + c * R + r * kPS, acc[c][r]);
}

template <int RP>
void mm_cols(const double* Wm, int K, const double* in, int ldin, double* out, const double* bias, int count) {
  constexpr int R = RP * kPS;
  constexpr int C = kAccRegs / RP > 0 ? kAccRegs / RP : 1;
  int c = 0;
  for (; c + C <= count; c += C) mm_block<RP, C>(Wm, K, in + c * ldin, ldin, out + c * R, bias);
  if constexpr (C >= 4)
    if (c + 2 <= count) {
      mm_block<RP, 2>(Wm, K, in + c * ldin, ldin, out + c * R, bias);
      c += 2;
    }
  for (; c < count; ++c) mm_block<RP, 1>(Wm, K, in + c * ldin, ldin, out + c * R, bias);
}

// dW[:, kb .. kb+KB) += sum_c G[:, c] A[kb .. kb+KB, c]^T, columns in order c = 0 .. count-1.
// dW: (RP*kPS) x K column-major; G: columns of RP*kPS doubles; A: columns of K doubles.
template <int RP, int KB>
inline void outer_block(double* dW, Eigen::Index K, Eigen::Index kb, const double* G, const double* A, int count) {
  constexpr int R = RP * kPS;
  Packet acc[KB][RP];
  for (int k = 0; k < KB; ++k)
    for (int r = 0; r < RP; ++r) acc[k][r] = ld(dW + (kb + k) * R + r * kPS);
  for (int c = 0; c < count; ++c) {
    Packet g[RP];
    for (int r = 0; r < RP; ++r) g[r] = ld(G + c * R + r * kPS);
    for (int k = 0; k < KB; ++k) {
      const Packet s = pset1<Packet>(A[c * K + kb + k]);
      for (int r = 0; r < RP; ++r) acc[k][r] = pmadd(g[r], s, acc[k][r]);
    }
  }
  for (int k = 0; k < KB; ++k)
    for (int r = 0; r < RP; ++r) st(dW + (kb + k) * R + r * kPS, acc[k][r]);
}

template <int RP>
void outer(double* dW, int K, const double* G, const double* A, int count) {
  constexpr int KB = kAccRegs / RP > 0 ? kAccRegs / RP : 1;
  Eigen::Index kb = 0;
  for (; kb + KB <= K; kb += KB) outer_block<RP, KB>(dW, K, kb, G, A, count);
  for (; kb < K; ++kb) outer_block<RP, 1>(dW, K, kb, G, A, count);
}

struct Dims {
  int D, H, N, S, order;
  Eigen::Index col(int stream, int point) const { return static_cast<Eigen::Index>(stream) * N + point; }
};

// Activation of points [j0, j0+cnt) of one hidden layer: a = tanh(z) and the chain rule into the
// derivative streams (the same formulas as the generic path, with FMAs).
void activate(const Dims& d, const double* z, double* a, int j0, int cnt) {
  const Packet one = pset1<Packet>(1.0), m2 = pset1<Packet>(-2.0);
  for (int j = j0; j < j0 + cnt; ++j)
    for (int p = 0; p < kNP; ++p) {
      const Eigen::Index o0 = d.col(0, j) * kW + p * kPS;
      const Packet t = ptanh(ld(z + o0));
      st(a + o0, t);
      if (d.order == 0) continue;
      const Packet d1 = psub(one, pmul(t, t));
      const Packet d2 = pmul(pmul(m2, t), d1);
      for (int i = 0; i < d.D; ++i) {
        const Eigen::Index oi = d.col(1 + i, j) * kW + p * kPS;
        const Packet zi = ld(z + oi);
        st(a + oi, pmul(d1, zi));
        if (d.order == 2) {
          const Eigen::Index oii = d.col(1 + d.D + i, j) * kW + p * kPS;
          st(a + oii, pmadd(d1, ld(z + oii), pmul(pmul(d2, zi), zi)));
        }
      }
    }
}

// Adjoints of a hidden layer's outputs -> adjoints of its pre-activations, in place in G, for points
// [j0, j0+cnt); t = tanh(z) is the layer's value stream, the derivatives of tanh are rebuilt from it.
// db accumulates the value-stream adjoints (the bias gradient) in point order.
void adjoint(const Dims& d, double* G, const double* z, const double* a, int j0, int cnt, Packet* db) {
  const Packet one = pset1<Packet>(1.0), m2 = pset1<Packet>(-2.0), two = pset1<Packet>(2.0),
               four = pset1<Packet>(4.0);
  for (int j = j0; j < j0 + cnt; ++j)
    for (int p = 0; p < kNP; ++p) {
      const Eigen::Index o0 = d.col(0, j) * kW + p * kPS;
      const Packet t = ld(a + o0);
      const Packet d1 = psub(one, pmul(t, t));
      Packet g0 = pmul(ld(G + o0), d1);
      if (d.order >= 1) {
        const Packet d2 = pmul(pmul(m2, t), d1);
        // -2 d1^2 + 4 t^2 d1
        const Packet d3 = pmadd(pmul(m2, d1), d1, pmul(pmul(four, pmul(t, t)), d1));
        for (int i = 0; i < d.D; ++i) {
          const Eigen::Index oi = d.col(1 + i, j) * kW + p * kPS;
          const Packet zi = ld(z + oi), ai = ld(G + oi);
          if (d.order == 1) {
            g0 = pmadd(pmul(ai, d2), zi, g0);
            st(G + oi, pmul(ai, d1));
          } else {
            const Eigen::Index oii = d.col(1 + d.D + i, j) * kW + p * kPS;
            const Packet zii = ld(z + oii), aii = ld(G + oii);
            const Packet curv = pmadd(pmul(d3, zi), zi, pmul(d2, zii));
            g0 = padd(g0, pmadd(pmul(ai, d2), zi, pmul(aii, curv)));
            st(G + oi, pmadd(ai, d1, pmul(pmul(two, aii), pmul(d2, zi))));
            st(G + oii, pmul(aii, d1));
          }
        }
      }
      st(G + o0, g0);
      db[p] = padd(db[p], g0);
    }
}

constexpr int out_packets(int outputs) { return (outputs + kPS - 1) / kPS; }

// The fast path covers width 16 with at least one hidden layer, at most 16 inputs (the first layer's
// gradient block lives on the stack) and up to two output packets.
bool applies(const MlpShape& sh) {
  return sh.width == kW && sh.hidden_layers >= 1 && sh.inputs <= kW && out_packets(sh.outputs) <= 2;
}

template <int OP>
void last_forward(const Dims& d, int O, const double* WL, const double* bL, const double* aH, Workspace& ws) {
  constexpr int R = OP * kPS;
  alignas(64) double Wp[R * kW] = {};
  alignas(64) double bp[R] = {};
  for (int k = 0; k < kW; ++k)
    for (int r = 0; r < O; ++r) Wp[k * R + r] = WL[k * O + r];
  for (int r = 0; r < O; ++r) bp[r] = bL[r];
  const Eigen::Index SN = d.col(d.S, 0);
  Eigen::MatrixXd& pad = ws.scratch[2];
  ensure(pad, R, SN);
  mm_cols<OP>(Wp, kW, aH, kW, pad.data(), bp, d.N);
  mm_cols<OP>(Wp, kW, aH + d.col(1, 0) * kW, kW, pad.data() + d.col(1, 0) * R, nullptr,
              static_cast<int>(SN - d.N));
  ensure(ws.out, O, SN);
  ws.out = pad.topRows(O);
}

void forward(const MlpShape& sh, const double* p, const Eigen::Ref<const Eigen::MatrixXd>& x, int order,
             Workspace& ws) {
  const Dims d{sh.inputs, sh.hidden_layers, static_cast<int>(x.cols()), 1 + sh.inputs * order, order};
  const Eigen::Index SN = d.col(d.S, 0);
  const Layout lay{d.H};
  ws.cache.resize(lay.cache_size());
  ws.scratch.resize(4);

  Eigen::MatrixXd& x0 = ws.cache[lay.act(0)];
  ensure(x0, d.D, SN);
  x0.leftCols(d.N) = x;
  x0.rightCols(SN - d.N).setZero();
  if (order >= 1)
    for (int i = 0; i < d.D; ++i) x0.block(i, d.col(1 + i, 0), 1, d.N).setOnes();

  const double* in = x0.data();
  int K = d.D;
  for (int l = 0; l < d.H; ++l) {
    const double* Wl = p;
    const double* bl = p + kW * K;
    p += kW * K + kW;
    Eigen::MatrixXd& zc = ws.cache[lay.pre(l)];
    Eigen::MatrixXd& ac = ws.cache[lay.act(l + 1)];
    ensure(zc, kW, SN);
    ensure(ac, kW, SN);
    for (int j0 = 0; j0 < d.N; j0 += kChunk) {
      const int cnt = std::min(kChunk, d.N - j0);
      for (int s = 0; s < d.S; ++s)
        mm_cols<kNP>(Wl, K, in + d.col(s, j0) * K, K, zc.data() + d.col(s, j0) * kW, s == 0 ? bl : nullptr, cnt);
      activate(d, zc.data(), ac.data(), j0, cnt);
    }
    in = ac.data();
    K = kW;
  }
  if (out_packets(sh.outputs) == 1)
    last_forward<1>(d, sh.outputs, p, p + sh.outputs * kW, in, ws);
  else
    last_forward<2>(d, sh.outputs, p, p + sh.outputs * kW, in, ws);
  ws.n = d.N;
  ws.order = order;
  ws.streams = d.S;
}

// Last layer of backward: its weight and bias gradients, and the adjoint of the last hidden activation
// into G (kW x SN).
template <int OP>
void last_backward(const Dims& d, int O, const double* WL, const double* aH, Workspace& ws, double* gW, double* gb,
                   double* G) {
  constexpr int R = OP * kPS;
  const Eigen::Index SN = d.col(d.S, 0);
  Eigen::MatrixXd& pad = ws.scratch[3];
  ensure(pad, R, SN);
  pad.topRows(O) = ws.d_out;
  if (O < R) pad.bottomRows(R - O).setZero();
  alignas(64) double WT[kW * R] = {};  // W_L^T, kW x R, zero beyond column O
  for (int k = 0; k < kW; ++k)
    for (int r = 0; r < O; ++r) WT[r * kW + k] = WL[k * O + r];
  alignas(64) double dW[R * kW] = {};
  constexpr int KB = kAccRegs / OP;
  static_assert(kW % KB == 0);
  for (int kb = 0; kb < kW; kb += KB) outer_block<OP, KB>(dW, kW, kb, pad.data(), aH, static_cast<int>(SN));
  for (int k = 0; k < kW; ++k)
    for (int r = 0; r < O; ++r) gW[k * O + r] += dW[k * R + r];
  for (int r = 0; r < O; ++r) {
    double sum = 0;
    for (int j = 0; j < d.N; ++j) sum += ws.d_out(r, j);
    gb[r] += sum;
  }
  mm_cols<kNP>(WT, O, pad.data(), R, G, nullptr, static_cast<int>(SN));
}

void backward(const MlpShape& sh, const double* params, Workspace& ws, double* grad) {
  const Dims d{sh.inputs, sh.hidden_layers, ws.n, ws.streams, ws.order};
  const Eigen::Index SN = d.col(d.S, 0);
  const Layout lay{d.H};
  const int O = sh.outputs;
  Eigen::Index off = 0;
  for (int l = 0; l < d.H; ++l) off += kW * (l == 0 ? d.D : kW) + kW;

  ensure(ws.scratch[0], kW, SN);
  ensure(ws.scratch[1], kW, SN);
  const double* aH = ws.cache[lay.act(d.H)].data();
  if (out_packets(O) == 1)
    last_backward<1>(d, O, params + off, aH, ws, grad + off, grad + off + O * kW, ws.scratch[0].data());
  else
    last_backward<2>(d, O, params + off, aH, ws, grad + off, grad + off + O * kW, ws.scratch[0].data());

  int cur = 0;
  for (int l = d.H - 1; l >= 0; --l) {
    const int K = l == 0 ? d.D : kW;
    off -= kW * K + kW;
    const double* Wl = params + off;
    double* G = ws.scratch[cur].data();
    double* Gprev = ws.scratch[1 - cur].data();
    const double* z = ws.cache[lay.pre(l)].data();
    const double* a = ws.cache[lay.act(l + 1)].data();
    const double* ain = ws.cache[lay.act(l)].data();
    alignas(64) double WT[kW * kW];
    if (l > 0)
      for (int k = 0; k < kW; ++k)
        for (int r = 0; r < kW; ++r) WT[r * kW + k] = Wl[k * kW + r];
    // Gradients of this call start from zero and are added to grad at the end ("adds to grad").
    alignas(64) double dW[kW * kW] = {};
    Packet db[kNP];
    for (int p = 0; p < kNP; ++p) db[p] = pset1<Packet>(0.0);
    for (int j0 = 0; j0 < d.N; j0 += kChunk) {
      const int cnt = std::min(kChunk, d.N - j0);
      adjoint(d, G, z, a, j0, cnt, db);
      for (int s = 0; s < d.S; ++s) {
        const Eigen::Index c = d.col(s, j0);
        outer<kNP>(dW, K, G + c * kW, ain + c * K, cnt);
        if (l > 0) mm_cols<kNP>(WT, kW, G + c * kW, kW, Gprev + c * kW, nullptr, cnt);
      }
    }
    for (int k = 0; k < kW * K; ++k) grad[off + k] += dW[k];
    alignas(64) double dbs[kW];
    for (int p = 0; p < kNP; ++p) st(dbs + p * kPS, db[p]);
    for (int r = 0; r < kW; ++r) grad[off + kW * K + r] += dbs[r];
    cur = 1 - cur;
  }
}

}  // namespace fast

// Any other shape: Eigen's GEMM for the products, then whole-array elementwise passes.
namespace generic {

// The last layer at its parameters p over its input streams act (fan-in x S N) into ws.out.
void output_layer(const MlpShape& sh, const double* p, const Eigen::MatrixXd& act, int N, Workspace& ws) {
  const int fan_in = sh.hidden_layers == 0 ? sh.inputs : sh.width;
  Eigen::Map<const Eigen::MatrixXd> W(p, sh.outputs, fan_in);
  Eigen::Map<const Eigen::VectorXd> b(p + static_cast<Eigen::Index>(sh.outputs) * fan_in, sh.outputs);
  ensure(ws.out, sh.outputs, act.cols());
  ws.out.noalias() = W * act;
  ws.out.leftCols(N).colwise() += b;
}

void forward(const MlpShape& sh, const double* p, const Eigen::Ref<const Eigen::MatrixXd>& x, int order,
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
  int fan_in = D;
  for (int l = 0; l < H; ++l) {
    Eigen::Map<const Eigen::MatrixXd> W(p, w, fan_in);
    Eigen::Map<const Eigen::VectorXd> b(p + static_cast<Eigen::Index>(w) * fan_in, w);
    p += static_cast<Eigen::Index>(w) * fan_in + w;
    fan_in = w;

    Eigen::MatrixXd& zc = ws.cache[lay.pre(l)];
    Eigen::MatrixXd& dc = ws.cache[lay.deriv(l)];
    Eigen::MatrixXd& ac = ws.cache[lay.act(l + 1)];
    ensure(zc, w, SN);
    ensure(dc, w, 3 * static_cast<Eigen::Index>(N));
    ensure(ac, w, SN);
    zc.noalias() = W * ws.cache[lay.act(l)];
    zc.leftCols(N).colwise() += b;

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

  output_layer(sh, p, ws.cache[lay.act(H)], N, ws);
  ws.n = N;
  ws.order = order;
  ws.streams = S;
}

void backward(const MlpShape& sh, const double* params, Workspace& ws, double* grad) {
  const int D = sh.inputs, H = sh.hidden_layers, w = sh.width, N = ws.n, order = ws.order;
  const Eigen::Index SN = static_cast<Eigen::Index>(ws.streams) * N;
  const Eigen::Index wn = static_cast<Eigen::Index>(w) * N;
  const Layout lay{H};

  Eigen::Index off = 0;
  for (int l = 0; l < H; ++l) off += static_cast<Eigen::Index>(w) * (l == 0 ? D : w) + w;

  const int fan_last = H == 0 ? D : w;
  Eigen::Map<Eigen::MatrixXd> dWL(grad + off, sh.outputs, fan_last);
  Eigen::Map<Eigen::VectorXd> dbL(grad + off + static_cast<Eigen::Index>(sh.outputs) * fan_last, sh.outputs);
  dWL.noalias() += ws.d_out * ws.cache[lay.act(H)].transpose();
  dbL += ws.d_out.leftCols(N).rowwise().sum();
  // Without hidden layers the last layer's input is the network input, which needs no adjoint.
  if (H == 0) return;
  ensure(ws.scratch[0], w, SN);
  ensure(ws.scratch[1], w, SN);
  ws.scratch[0].noalias() = Eigen::Map<const Eigen::MatrixXd>(params + off, sh.outputs, w).transpose() * ws.d_out;

  int cur = 0;
  for (int l = H - 1; l >= 0; --l) {
    const int fan_in = l == 0 ? D : w;
    off -= static_cast<Eigen::Index>(w) * fan_in + w;
    Eigen::MatrixXd& Gm = ws.scratch[cur];
    double* G = Gm.data();
    const double* zp = ws.cache[lay.pre(l)].data();
    const double* d1 = ws.cache[lay.deriv(l)].data();
    const double* d2 = d1 + wn;
    const double* d3 = d2 + wn;

    // Adjoints of a+ -> adjoints of z, in place: element k of every stream is read before it is written,
    // and the value adjoint is not read by the stream terms.
    for (Eigen::Index k = 0; k < wn; ++k) G[k] *= d1[k];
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
    Eigen::Map<Eigen::MatrixXd> dW(grad + off, w, fan_in);
    Eigen::Map<Eigen::VectorXd> db(grad + off + static_cast<Eigen::Index>(w) * fan_in, w);
    dW.noalias() += Gm * ws.cache[lay.act(l)].transpose();
    // The network input needs no adjoint.
    if (l > 0) {
      ws.scratch[1 - cur].noalias() = Eigen::Map<const Eigen::MatrixXd>(params + off, w, w).transpose() * Gm;
      cur = 1 - cur;
    }
    db += Gm.leftCols(N).rowwise().sum();
  }
}

}  // namespace generic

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

void Mlp::check(const Eigen::Ref<const Eigen::VectorXd>& params, const Eigen::Ref<const Eigen::MatrixXd>& x, int order,
                const char* what) const {
  // The message is built only on failure: a warm forward does not allocate.
  const auto where = [what] { return std::string("nn: Mlp::") + what + ": "; };
  if (params.size() != num_params_)
    fail(Exit::internal, where() + "params has " + std::to_string(params.size()) + " entries, the network " +
                             std::to_string(num_params_));
  if (x.rows() != shape_.inputs)
    fail(Exit::internal, where() + "x has " + std::to_string(x.rows()) + " rows, the network " +
                             std::to_string(shape_.inputs) + " inputs");
  if (order < 0 || order > 2) fail(Exit::internal, where() + "order " + std::to_string(order) + " is not 0, 1 or 2");
}

void Mlp::run_forward(const double* params, const Eigen::Ref<const Eigen::MatrixXd>& x, int order,
                      Workspace& ws) const {
  if (fast::applies(shape_))
    fast::forward(shape_, params, x, order, ws);
  else
    generic::forward(shape_, params, x, order, ws);
}

void Mlp::forward(const Eigen::Ref<const Eigen::VectorXd>& params, const Eigen::Ref<const Eigen::MatrixXd>& x,
                  int order, Workspace& ws) const {
  check(params, x, order, "forward");
  run_forward(params.data(), x, order, ws);
}

void Mlp::evaluate(const Eigen::Ref<const Eigen::VectorXd>& params, const Eigen::Ref<const Eigen::MatrixXd>& x,
                   int order, Workspace& ws, Eigen::MatrixXd& out) const {
  check(params, x, order, "evaluate");
  const Eigen::Index N = x.cols(), S = 1 + static_cast<Eigen::Index>(shape_.inputs) * order;
  out.resize(shape_.outputs, S * N);
  // Every block is a whole kEvalBlock points (the last padded with copies of its last point), so the
  // workspace keeps one size and is never reallocated between blocks or calls.
  ensure(ws.block, shape_.inputs, kEvalBlock);
  for (Eigen::Index j0 = 0; j0 < N; j0 += kEvalBlock) {
    const Eigen::Index cnt = std::min<Eigen::Index>(kEvalBlock, N - j0);
    ws.block.leftCols(cnt) = x.middleCols(j0, cnt);
    for (Eigen::Index j = cnt; j < kEvalBlock; ++j) ws.block.col(j) = x.col(j0 + cnt - 1);
    run_forward(params.data(), ws.block, order, ws);
    for (Eigen::Index s = 0; s < S; ++s) out.middleCols(s * N + j0, cnt) = ws.out.middleCols(s * kEvalBlock, cnt);
  }
  ws.n = ws.order = ws.streams = 0;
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
  if (fast::applies(shape_))
    fast::backward(shape_, params.data(), ws, grad.data());
  else
    generic::backward(shape_, params.data(), ws, grad.data());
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

std::vector<std::vector<int>> Mlp::neuron_blocks() const {
  std::vector<std::vector<int>> blocks;
  int at = 0, fan_in = shape_.inputs;
  for (int l = 0; l <= shape_.hidden_layers; ++l) {
    const int fo = l == shape_.hidden_layers ? shape_.outputs : shape_.width;
    for (int i = 0; i < fo; ++i) {
      std::vector<int> b;
      for (int k = 0; k < fan_in; ++k) b.push_back(at + i + fo * k);  // W_l(i, k), column-major
      b.push_back(at + fo * fan_in + i);                              // b_l(i)
      blocks.push_back(std::move(b));
    }
    at += fo * fan_in + fo;
    fan_in = fo;
  }
  return blocks;
}

void Mlp::jacobian(const Eigen::Ref<const Eigen::VectorXd>& params, const Eigen::Ref<const Eigen::MatrixXd>& x, int order,
                   Eigen::MatrixXd& J) const {
  check(params, x, order, "jacobian");
  const int O = shape_.outputs, S = 1 + shape_.inputs * order, C = O * S;
  const Eigen::Index N = x.cols();
  // One unit seed per (output, stream) at every point, then the columns into jacobian's layout.
  Eigen::MatrixXd seeds(C, static_cast<Eigen::Index>(C) * N), Jt(num_params_, static_cast<Eigen::Index>(C) * N);
  for (Eigen::Index j = 0; j < N; ++j) seeds.middleCols(j * C, C).setIdentity();
  jacobian_products(params, x, order, seeds, Jt);
  J.resize(num_params_, static_cast<Eigen::Index>(C) * N);
  for (Eigen::Index j = 0; j < N; ++j)
    for (int s = 0; s < S; ++s)
      for (int o = 0; o < O; ++o) J.col((s * N + j) * O + o) = Jt.col(j * C + o + O * s);
}

void Mlp::jacobian_products(const Eigen::Ref<const Eigen::VectorXd>& params, const Eigen::Ref<const Eigen::MatrixXd>& x,
                            int order, const Eigen::Ref<const Eigen::MatrixXd>& seeds, Eigen::Ref<Eigen::MatrixXd> Jt) const {
  check(params, x, order, "jacobian_products");
  const int D = shape_.inputs, O = shape_.outputs, H = shape_.hidden_layers, S = 1 + D * order;
  const Eigen::Index N = x.cols();
  if (seeds.rows() != static_cast<Eigen::Index>(O) * S || N == 0 || seeds.cols() % N != 0)
    fail(Exit::internal, "nn: Mlp::jacobian_products: seeds must be (outputs * streams) x (R * points)");
  const Eigen::Index R = seeds.cols() / N;
  if (Jt.rows() != num_params_ || Jt.cols() != seeds.cols()) fail(Exit::internal, "nn: Mlp::jacobian_products: Jt must be num_params x seeds' columns");
  // Per layer: the offset of W in params, its fan-in and fan-out.
  std::vector<int> off, fin, fout;
  int at = 0, fan_in = D;
  for (int l = 0; l <= H; ++l) {
    const int fo = l == H ? O : shape_.width;
    off.push_back(at), fin.push_back(fan_in), fout.push_back(fo);
    at += fo * fan_in + fo;
    fan_in = fo;
  }
  const auto u = [](int i) { return static_cast<std::size_t>(i); };
  auto W = [&](int l) { return Eigen::Map<const Eigen::MatrixXd>(params.data() + off[u(l)], fout[u(l)], fin[u(l)]); };
  auto b = [&](int l) { return Eigen::Map<const Eigen::VectorXd>(params.data() + off[u(l)] + fout[u(l)] * fin[u(l)], fout[u(l)]); };
  // Per point: A[l] the streams into layer l (fan-in x S), Z[l] its pre-activations, T[l] tanh and its
  // first three derivatives at Z[l]'s value column.
  std::vector<Eigen::MatrixXd> A(u(H + 1)), Z(u(H)), T(u(H));
  std::vector<Eigen::MatrixXd> abar(u(S)), zbar(u(S));
  for (Eigen::Index j = 0; j < N; ++j) {
    A[0].setZero(D, S);
    A[0].col(0) = x.col(j);
    for (int i = 0; i < D && order >= 1; ++i) A[0](i, 1 + i) = 1;
    for (int l = 0; l < H; ++l) {
      Z[u(l)] = W(l) * A[u(l)];
      Z[u(l)].col(0) += b(l);
      T[u(l)].resize(fout[u(l)], 4);
      for (int i = 0; i < fout[u(l)]; ++i) {
        const double t = std::tanh(Z[u(l)](i, 0)), s1 = 1 - t * t, s2 = -2 * t * s1;
        T[u(l)](i, 0) = t, T[u(l)](i, 1) = s1, T[u(l)](i, 2) = s2, T[u(l)](i, 3) = -2 * (s1 * s1 + t * s2);
      }
      Eigen::MatrixXd& a = A[u(l + 1)];
      a.resize(fout[u(l)], S);
      a.col(0) = T[u(l)].col(0);
      for (int i = 0; i < D && order >= 1; ++i) {
        a.col(1 + i) = T[u(l)].col(1).cwiseProduct(Z[u(l)].col(1 + i));
        if (order >= 2)
          a.col(1 + D + i) = T[u(l)].col(2).cwiseProduct(Z[u(l)].col(1 + i).cwiseAbs2()) + T[u(l)].col(1).cwiseProduct(Z[u(l)].col(1 + D + i));
      }
    }
    // Reverse from point j's seeds (seed row o + O s: output o's stream s); the last layer is linear.
    auto Jp = Jt.middleCols(j * R, R);
    const auto seed = seeds.middleCols(j * R, R);
    for (int k = 0; k < fin[u(H)]; ++k) {
      auto block = Jp.middleRows(off[u(H)] + k * O, O);
      block = A[u(H)](k, 0) * seed.topRows(O);
      for (int s = 1; s < S; ++s) block += A[u(H)](k, s) * seed.middleRows(static_cast<Eigen::Index>(O) * s, O);
    }
    Jp.middleRows(off[u(H)] + O * fin[u(H)], O) = seed.topRows(O);
    for (int s = 0; s < S; ++s) abar[u(s)].noalias() = W(H).transpose() * seed.middleRows(static_cast<Eigen::Index>(O) * s, O);
    for (int l = H - 1; l >= 0; --l) {
      const auto s1 = T[u(l)].col(1).array(), s2 = T[u(l)].col(2).array(), s3 = T[u(l)].col(3).array();
      zbar[0] = abar[0].array().colwise() * s1;
      for (int i = 0; i < D && order >= 1; ++i) {
        const auto z1 = Z[u(l)].col(1 + i).array();
        zbar[u(1 + i)] = abar[u(1 + i)].array().colwise() * s1;
        zbar[0].array() += abar[u(1 + i)].array().colwise() * (s2 * z1);
        if (order >= 2) {
          const auto z2 = Z[u(l)].col(1 + D + i).array();
          const Eigen::MatrixXd& a2 = abar[u(1 + D + i)];
          zbar[u(1 + D + i)] = a2.array().colwise() * s1;
          zbar[u(1 + i)].array() += a2.array().colwise() * (2 * s2 * z1);
          zbar[0].array() += a2.array().colwise() * (s3 * z1 * z1 + s2 * z2);
        }
      }
      const int fo = fout[u(l)];
      for (int k = 0; k < fin[u(l)]; ++k) {
        auto block = Jp.middleRows(off[u(l)] + k * fo, fo);
        block = A[u(l)](k, 0) * zbar[0];
        for (int st = 1; st < S; ++st)
          if (A[u(l)](k, st) != 0) block += A[u(l)](k, st) * zbar[u(st)];
      }
      Jp.middleRows(off[u(l)] + fo * fin[u(l)], fo) = zbar[0];
      if (l > 0)
        for (int st = 0; st < S; ++st) abar[u(st)].noalias() = W(l).transpose() * zbar[u(st)];
    }
  }
}

}  // namespace pinnbake::nn
