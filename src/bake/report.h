// Stage 7 of a bake: the JSON report (schema in docs/report.md) and the terminal summary.
// Everything in the report but "seconds" is reproducible; non-finite numbers are written as null.
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "bake/bake.h"

namespace pinnbake::bake {

// 4: per node max_deviation (the written curve against the original), status implausible, parameters'
// source (given, estimated, learned, held) and why, the fit's solver.
constexpr int kReportSchema = 4;

nlohmann::json file_json(const FileResult& file);
// {"pinnbake": version, "schema": kReportSchema, "files": [...], "totals": {...}}
nlohmann::json report_json(const std::vector<FileResult>& files);
void write_report(const std::string& path, const std::vector<FileResult>& files);

// A node's name for the table: "#<index>" when unnamed, control characters (and backslashes) escaped C-style.
std::string table_name(const NodeResult& n);

// The written curve's distance from the original as one line for the EXR and the page: "0.116 deg (0.0643 %
// of the extent)"; "" where it was not measured.
std::string deviation_text(const NodeResult& n);

// A fixed-width table, one row per baked track, and a totals line.
std::string summary_table(const FileResult& file);

}  // namespace pinnbake::bake
