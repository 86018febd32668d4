// The trainers against the true optimum: bakes tools/corpus.h's tracks (keys on no single spring) with each
// optimiser (variable projection, the default, and L-BFGS, FitSettings::optimizer) and judges every fit
// against the oracle (fit/oracle.h) at the parameters it learned (the oracle searches its own, from there).
//   train_bench [tracks per kind = 4] [rotation tracks per kind = 2]
// Per optimiser: fit time (the report's seconds; median, p95), iterations (median, max), fits capped, the
// curve's largest distance from the oracle's over the clip in units of the keys' extent S (median, max,
// count within 1e-4), and the learned stiffness's and damping's relative distance from the oracle's.
// Rotation tracks fit the rotation vector (fit/rotation_fit.h's theta problem) with the same spring.
// The PyTorch peer (keyed_pinn.py) needs python3 with torch: without it the run says so and has no peer column.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "corpus.h"
#include "fit/oracle.h"
#include "fit/rotation_fit.h"
#include "fit/spring_fit.h"

namespace {

using namespace pinnbake;

struct Row {
  double ms = 0, distance = 0, dk = 0, dc = 0;
  int iterations = 0;
  bool capped = false;
};

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(std::min<double>(static_cast<double>(v.size()) - 1, std::floor(q * static_cast<double>(v.size()))))];
}

const fit::Parameter* param(const fit::FitReport& r, const std::string& name) {
  for (const auto& p : r.parameters)
    if (p.name == name) return &p;
  return nullptr;
}

}  // namespace

int main(int argc, char** argv) {
  const int per_kind = argc > 1 ? std::atoi(argv[1]) : 4, rot = argc > 2 ? std::atoi(argv[2]) : 2;
  const std::vector<corpus::Track> tracks = corpus::tracks(per_kind, rot);
  if (std::system("python3 -c 'import torch' >/dev/null 2>&1") != 0)
    std::printf("PyTorch peer: skipped (python3 cannot import torch on this machine)\n");
  const fit::Optimizer optimizers[] = {fit::Optimizer::varpro, fit::Optimizer::lbfgs};
  std::vector<Row> rows[2];
  std::printf("%-22s %5s %s\n", "track", "keys", "per optimiser: ms iterations distance dk dc [capped]");
  for (const corpus::Track& tr : tracks) {
    fit::FitSettings s;
    s.gravity = tr.gravity;
    if (tr.learn_anchor) s.anchor_mode = fit::AnchorMode::learned;
    const fit::FitSettings fs = tr.rotation ? fit::theta_settings(s) : s;
    std::printf("%-22s %5zu", tr.name.c_str(), tr.problem.keys.size());
    for (int o = 0; o < 2; ++o) {
      fit::FitSettings so = fs;
      so.optimizer = optimizers[o];
      const fit::Fit f = fit::fit_spring(tr.problem, so);
      if (!f.curve) {
        std::printf("  diverged");
        continue;
      }
      const fit::FitReport& rep = f.report;
      const fit::Scaling sc = f.curve->scaling();
      const std::vector<fit::UnitKey> keys = fit::unit_keys(tr.problem, sc);
      fit::OracleSpring os;
      const double omega = param(rep, "omega")->value[0], mass = param(rep, "mass")->value[0];
      os.omega2 = omega * omega * sc.T * sc.T;
      os.gamma = param(rep, "damping")->value[0] / mass * sc.T;
      const auto& a = param(rep, "anchor")->value;
      os.anchor = sc.y(Eigen::Vector3d(a[0], a[1], a[2]));
      os.gravity = Eigen::Vector3d(fs.gravity[0], fs.gravity[1], fs.gravity[2]) * (sc.T * sc.T / sc.S);
      os.learn_omega = param(rep, "omega")->source == "learned";
      os.learn_gamma = param(rep, "damping")->source == "learned";
      os.learn_anchor = param(rep, "anchor")->source == "learned";
      const fit::Optimum opt = fit::spring_optimum(keys, os);
      Row r;
      r.ms = 1e3 * rep.seconds;
      r.iterations = rep.adam_iterations + rep.lbfgs_iterations + rep.lm_iterations + rep.varpro_iterations;
      r.capped = rep.capped;
      std::vector<double> times;
      for (int i = 0; i <= 400; ++i) times.push_back(sc.t0 + sc.T * i / 400.0);
      std::vector<Eigen::Vector3d> pos;
      f.curve->evaluate(times, &pos);
      for (int i = 0; i <= 400; ++i)
        r.distance = std::max(r.distance, (sc.y(pos[static_cast<std::size_t>(i)]) - opt.at(i / 400.0)).norm());
      if (os.learn_omega) r.dk = std::abs(os.omega2 / opt.omega2 - 1);
      if (os.learn_gamma) r.dc = std::abs(os.gamma - opt.gamma) / std::max(opt.gamma, 1e-9);
      rows[o].push_back(r);
      std::printf("  %7.1f %4d %8.2e %8.1e %8.1e%s", r.ms, r.iterations, r.distance, r.dk, r.dc, r.capped ? " capped" : "");
    }
    std::printf("\n");
    std::fflush(stdout);
  }
  std::printf("\n%-22s %8s %8s %7s %7s %6s %9s %9s %7s %9s %9s\n", "optimiser", "ms p50", "ms p95", "it p50", "it max", "capped",
              "dist p50", "dist max", "<=1e-4", "dk max", "dc max");
  for (int o = 0; o < 2; ++o) {
    std::vector<double> ms, it, d, dk, dc;
    int capped = 0, within = 0;
    for (const Row& r : rows[o]) {
      ms.push_back(r.ms), it.push_back(r.iterations), d.push_back(r.distance), dk.push_back(r.dk), dc.push_back(r.dc);
      capped += r.capped;
      within += r.distance <= 1e-4;
    }
    std::printf("%-22s %8.1f %8.1f %7.0f %7.0f %6d %9.2e %9.2e %4d/%-3zu %9.1e %9.1e\n", fit::to_string(optimizers[o]), quantile(ms, 0.5),
                quantile(ms, 0.95), quantile(it, 0.5), quantile(it, 1), capped, quantile(d, 0.5), quantile(d, 1), within, rows[o].size(),
                quantile(dk, 1), quantile(dc, 1));
  }
  return 0;
}
