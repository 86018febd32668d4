#include "bake/report.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "core/fs.h"
#include "core/text.h"
#include "diag/report_fields.h"

namespace pinnbake::bake {

using nlohmann::json;

namespace {

json finite_or_null(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

// Rotations' deviations are reported in degrees, translations' in scene units.
double deviation_scale(const NodeResult& n) { return n.path == gltf::Path::rotation ? 180 / M_PI : 1; }

// The written curve's distance from the original and as a fraction of its extent.
json deviation_json(const NodeResult& n) {
  if (!n.deviation_measured) return nullptr;
  const double scale = deviation_scale(n);
  return {{field::kValue, finite_or_null(n.deviation.max * scale)},
          {field::kUnit, n.path == gltf::Path::rotation ? "deg" : "scene units"},
          {field::kExtent, finite_or_null(n.deviation.extent * scale)},
          {field::kFraction, finite_or_null(n.deviation.fraction())}};
}

json node_json(const NodeResult& n) {
  const fit::FitReport& r = n.fit.report;
  json j = {
      {field::kName, n.name},
      {field::kNode, n.node},
      {field::kAnimation, n.animation},
      {field::kChannel, n.channel >= 0 ? json(n.channel) : json(nullptr)},
      {field::kPath, gltf::to_string(n.path)},
      {field::kModel, n.fit.model()},
      {field::kMode, is_physics(n.fit.method) ? json(fit::to_string(n.fit.settings.fit.keys)) : json(nullptr)},
      {field::kStatus, to_string(n.status)},
      {field::kMessage, n.fit.message},
      {field::kKeys, n.keys},
      {field::kSamples, n.samples},
      {field::kHolds, n.fit.holds},
      {field::kInterpolation, n.interpolation},
      {field::kMaxKeyMiss, finite_or_null(n.max_key_miss)},
      {field::kRmsKeyMiss, finite_or_null(n.rms_key_miss)},
      {field::kMaxCubicDeviation, finite_or_null(n.max_cubic_deviation)},
      {field::kMaxDeviation, deviation_json(n)},
      {field::kLayer, n.layer.empty() ? json(nullptr) : json(n.layer)},
      {field::kPlot, n.plot.empty() ? json(nullptr) : json(n.plot)},
      {field::kWarnings, n.fit.warnings},
      {field::kSettings, settings_json(n.fit.settings)},
  };
  if (n.fit.fitted()) {
    j[field::kMaxVelocityMiss] = finite_or_null(r.max_velocity_miss);
    j[field::kRmsResidual] = finite_or_null(r.rms_residual);
    json params = json::object();
    for (const fit::Parameter& p : r.parameters) {
      json v = json::array();
      for (double x : p.value) v.push_back(finite_or_null(x));
      params[p.name] = {{field::kValue, p.value.size() == 1 ? v[0] : v}, {field::kUnit, p.unit}, {field::kLearned, p.learned}, {field::kSource, p.source}};
      if (!p.why.empty()) params[p.name][field::kWhy] = p.why;
    }
    j[field::kParameters] = params;
    json loss = json::object();
    for (std::size_t i = 0; i < r.final_loss.names.size(); ++i) loss[r.final_loss.names[i]] = finite_or_null(r.final_loss.values[i]);
    j[field::kFinalLoss] = loss;
    j[field::kSolver] = r.solver.empty() ? json(nullptr) : json(r.solver);
  } else {
    j[field::kSolver] = nullptr;
    for (const char* k : {field::kMaxVelocityMiss, field::kRmsResidual, field::kParameters, field::kFinalLoss}) j[k] = nullptr;
  }
  j[field::kIterations] = {{field::kAdam, r.adam_iterations}, {field::kLbfgs, r.lbfgs_iterations}, {field::kEvaluations, r.evaluations}};
  if (r.lm_iterations > 0 || r.trained_by(fit::Optimizer::lm)) j[field::kIterations][field::kLm] = r.lm_iterations;
  if (r.varpro_iterations > 0 || r.trained_by(fit::Optimizer::varpro)) j[field::kIterations][field::kVarpro] = r.varpro_iterations;
  if (!r.optimizer.empty()) j[field::kOptimizer] = r.optimizer;
  j[field::kStop] = r.stop.empty() ? json(nullptr) : json(r.stop);
  if (!r.windows.empty()) {
    json windows = json::array();
    for (const fit::WindowStop& w : r.windows)
      windows.push_back({{field::kStart, w.start}, {field::kEnd, w.end}, {field::kIterations, w.iterations}, {field::kStop, w.stop}});
    j[field::kWindows] = std::move(windows);
  }
  j[field::kSeconds] = finite_or_null(r.seconds);
  return j;
}

struct Counts {
  int nodes = 0, ok = 0, capped = 0, kept = 0, missed = 0, fell_back = 0, tolerance_not_met = 0, implausible = 0;
  void add(const FileResult& f) {
    for (const NodeResult& n : f.nodes) {
      ++nodes;
      switch (n.status) {
        case NodeStatus::ok: ++ok; break;
        case NodeStatus::capped: ++capped; break;
        case NodeStatus::kept: ++kept; break;
        case NodeStatus::missed_keys: ++missed; break;
        case NodeStatus::fell_back: ++fell_back; break;
        case NodeStatus::tolerance_not_met: ++tolerance_not_met; break;
        case NodeStatus::implausible: ++implausible; break;
      }
    }
  }
  json to_json() const {
    return {{"nodes", nodes},         {"ok", ok},         {"capped", capped},
            {"kept", kept},           {"missed_keys", missed}, {"fell_back", fell_back},
            {"tolerance_not_met", tolerance_not_met}, {"implausible", implausible}};
  }
};


}  // namespace

std::string deviation_text(const NodeResult& n) {
  if (!n.deviation_measured) return "";
  return format_number("%.3g", n.deviation.max * deviation_scale(n)) +
         (n.path == gltf::Path::rotation ? " deg (" : " scene units (") +
         format_number("%.3g", 100 * std::min(n.deviation.fraction(), 1e6)) + " % of the extent)";
}

std::string table_name(const NodeResult& n) {
  if (n.name.empty()) return "#" + std::to_string(n.node);
  std::string out;
  for (unsigned char ch : n.name) {
    if (ch == '\n') out += "\\n";
    else if (ch == '\t') out += "\\t";
    else if (ch == '\r') out += "\\r";
    else if (ch == '\\') out += "\\\\";
    else if (ch < 0x20 || ch == 0x7f) {
      char hex[8];
      std::snprintf(hex, sizeof hex, "\\x%02x", static_cast<unsigned>(ch));
      out += hex;
    }
    else out += static_cast<char>(ch);
  }
  return out;
}

json file_json(const FileResult& f) {
  Counts c;
  c.add(f);
  json j = {
      {field::kInput, {{field::kPath, f.input}, {field::kBytes, f.input_bytes}, {field::kSha256, f.input_sha256}}},
      {field::kStatus, f.error == Exit::ok ? "ok" : "error"},
      {field::kWarnings, f.warnings},
      {field::kSeconds, finite_or_null(f.seconds)},
      {field::kTotals, c.to_json()},
  };
  if (f.error != Exit::ok) {
    j[field::kError] = {{field::kExitCode, static_cast<int>(f.error)}, {field::kMessage, f.error_message}};
    j[field::kOutput] = nullptr;
  } else {
    json files = json::array();
    for (const std::string& p : f.written) files.push_back(p);
    j[field::kOutput] = {{field::kPath, f.output}, {field::kBytes, f.output_bytes}, {field::kSha256, f.output_sha256}, {field::kFiles, files}};
  }
  j[field::kDiagnostics] = f.diagnostics.empty() ? json(nullptr) : json(f.diagnostics);
  json nodes = json::array();
  for (const NodeResult& n : f.nodes) nodes.push_back(node_json(n));
  j[field::kNodes] = nodes;
  return j;
}

json report_json(const std::vector<FileResult>& files) {
  Counts c;
  double seconds = 0;
  long long bytes = 0;
  int failed = 0;
  json list = json::array();
  for (const FileResult& f : files) {
    c.add(f);
    seconds += f.seconds;
    bytes += f.output_bytes;
    failed += f.error != Exit::ok;
    list.push_back(file_json(f));
  }
  json totals = c.to_json();
  totals[field::kFiles] = files.size();
  totals["failed_files"] = failed;
  totals["output_bytes"] = bytes;
  totals[field::kSeconds] = finite_or_null(seconds);
  return {{field::kPinnbake, PINNBAKE_VERSION}, {field::kSchema, kReportSchema}, {field::kFiles, list}, {field::kTotals, totals}};
}

void write_report(const std::string& path, const std::vector<FileResult>& files) {
  write_file_atomic(path, report_json(files).dump(2) + "\n");
}

std::string summary_table(const FileResult& f) {
  std::string out = f.input + " -> " + f.output + "\n";
  char line[768];
  std::snprintf(line, sizeof line, "  %-24s %-11s %-11s %-11s %5s %7s %10s %8s %6s %7s  %-11s %s\n", "node", "path", "model",
                "solver", "keys", "samples", "key miss", "moved", "iters", "ms", "status", "parameters");
  out += line;
  Counts c;
  c.add(f);
  for (const NodeResult& n : f.nodes) {
    const fit::FitReport& r = n.fit.report;
    const bool fitted = n.fit.fitted();
    // The physics that is not simply given: learned, estimated from the keys, or held for want of keys.
    std::string params;
    if (fitted)
      for (const fit::Parameter& p : r.parameters)
        if (p.source != "given" && p.source != "measured" && p.value.size() == 1 && p.name != "stiffness" && p.name != "torsion_stiffness")
          params += (params.empty() ? "" : ", ") + p.symbol + "=" + format_number("%.5g", p.value[0]) + " " + p.source;
    const std::string moved =
        n.deviation_measured ? format_number("%.3g", 100 * std::min(n.deviation.fraction(), 1e6)) + "%" : "-";
    std::snprintf(line, sizeof line, "  %-24.24s %-11s %-11s %-11s %5d %7d %10s %8s %6d %7.1f  %-11s %s\n",
                  table_name(n).c_str(), gltf::to_string(n.path), n.fit.model().c_str(),
                  fitted && !r.solver.empty() ? r.solver.c_str() : "-", n.keys, n.samples,
                  format_number("%.3g", n.max_key_miss).c_str(), moved.c_str(), r.adam_iterations + r.lbfgs_iterations + r.lm_iterations + r.varpro_iterations,
                  1e3 * r.seconds, to_string(n.status), params.empty() ? "-" : params.c_str());
    out += line;
  }
  std::snprintf(line, sizeof line,
                "  %d tracks: %d ok, %d capped, %d kept, %d missed keys, %d fell back, %d tolerance not met, %d implausible; "
                "%lld bytes written in %.2f s\n",
                c.nodes, c.ok, c.capped, c.kept, c.missed, c.fell_back, c.tolerance_not_met, c.implausible, f.output_bytes,
                f.seconds);
  out += line;
  return out;
}

}  // namespace pinnbake::bake
