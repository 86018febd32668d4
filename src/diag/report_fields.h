// The bake report's JSON field names (docs/report.md), defined once: bake/report.cpp writes the report with
// them, bake/page.cpp and diag/html.cpp read it with them, and the HTML page's script gets the names its
// per-track data is keyed by from the page itself (diag/html.cpp emits page_fields() into the page), so the
// writer, the readers and the script cannot spell a field two ways.
// Here, in diag, because the page (diag) reads what bake writes and bake sits above diag; header only, so
// including it links nothing.
#pragma once

namespace pinnbake::field {

// The report and each file entry.
inline constexpr const char* kPinnbake = "pinnbake";
inline constexpr const char* kSchema = "schema";
inline constexpr const char* kFiles = "files";
inline constexpr const char* kTotals = "totals";
inline constexpr const char* kInput = "input";
inline constexpr const char* kOutput = "output";
inline constexpr const char* kPath = "path";
inline constexpr const char* kBytes = "bytes";
inline constexpr const char* kSha256 = "sha256";
inline constexpr const char* kStatus = "status";
inline constexpr const char* kError = "error";
inline constexpr const char* kExitCode = "exit_code";
inline constexpr const char* kWarnings = "warnings";
inline constexpr const char* kSeconds = "seconds";
inline constexpr const char* kDiagnostics = "diagnostics";
inline constexpr const char* kNodes = "nodes";

// Each entry of a file's "nodes" (a baked track).
inline constexpr const char* kName = "name";
inline constexpr const char* kNode = "node";
inline constexpr const char* kAnimation = "animation";
inline constexpr const char* kChannel = "channel";
// kPath: "translation" | "rotation" | ...
inline constexpr const char* kModel = "model";
inline constexpr const char* kMode = "mode";
// kStatus: ok | capped | kept | ...
inline constexpr const char* kMessage = "message";
inline constexpr const char* kKeys = "keys";
inline constexpr const char* kSamples = "samples";
inline constexpr const char* kHolds = "holds";
inline constexpr const char* kInterpolation = "interpolation";
inline constexpr const char* kMaxKeyMiss = "max_key_miss";
inline constexpr const char* kRmsKeyMiss = "rms_key_miss";
inline constexpr const char* kMaxCubicDeviation = "max_cubic_deviation";
inline constexpr const char* kMaxDeviation = "max_deviation";
inline constexpr const char* kLayer = "layer";
inline constexpr const char* kPlot = "plot";
inline constexpr const char* kSettings = "settings";
inline constexpr const char* kMaxVelocityMiss = "max_velocity_miss";
inline constexpr const char* kRmsResidual = "rms_residual";
inline constexpr const char* kParameters = "parameters";
inline constexpr const char* kFinalLoss = "final_loss";
inline constexpr const char* kSolver = "solver";
inline constexpr const char* kIterations = "iterations";
inline constexpr const char* kOptimizer = "optimizer";
inline constexpr const char* kStop = "stop";        // fit/result.h kStops
inline constexpr const char* kWindows = "windows";  // a chain's training windows

// Inside "max_deviation".
inline constexpr const char* kValue = "value";
inline constexpr const char* kUnit = "unit";
inline constexpr const char* kExtent = "extent";
inline constexpr const char* kFraction = "fraction";
// Inside each of "parameters" (kValue, kUnit too).
inline constexpr const char* kLearned = "learned";
inline constexpr const char* kSource = "source";
inline constexpr const char* kWhy = "why";
// Inside "iterations".
inline constexpr const char* kAdam = "adam";
inline constexpr const char* kLbfgs = "lbfgs";
inline constexpr const char* kLm = "lm";
inline constexpr const char* kVarpro = "varpro";
inline constexpr const char* kEvaluations = "evaluations";
// Inside each of "windows" (kIterations and kStop too).
inline constexpr const char* kStart = "start";
inline constexpr const char* kEnd = "end";

// The node fields the page's script reads from its per-track data (diag/html.cpp tracks_json keys them by
// these names and emits this list into the page as data.fields: the script reads row[F.node], never
// row.node).
inline constexpr const char* kPageFields[] = {kNode, kAnimation, kPath, kModel, kSolver, kFinalLoss};

}  // namespace pinnbake::field
