#include "bake/report.h"

#include <gtest/gtest.h>

namespace pinnbake::bake {
namespace {

NodeResult node(std::string name, int index, NodeStatus status) {
  NodeResult n;
  n.name = std::move(name);
  n.node = index;
  n.status = status;
  n.fit.method = Method::spring;
  return n;
}

TEST(Report, UnnamedNodesShowTheirIndexAndControlCharactersAreEscaped) {
  EXPECT_EQ(table_name(node("", 7, NodeStatus::ok)), "#7");
  EXPECT_EQ(table_name(node("Arm.L", 0, NodeStatus::ok)), "Arm.L");
  EXPECT_EQ(table_name(node("a\nb\tc\rd\\e", 0, NodeStatus::ok)), "a\\nb\\tc\\rd\\\\e");
  EXPECT_EQ(table_name(node(std::string("x\x01y\x7f", 4), 0, NodeStatus::ok)), "x\\x01y\\x7f");
  EXPECT_EQ(table_name(node("Grüße", 0, NodeStatus::ok)), "Grüße");  // UTF-8 passes through
}

TEST(Report, TotalsCountEveryStatusOnceAndTheTableAgrees) {
  FileResult f;
  f.input = "in.gltf";
  f.output = "out.glb";
  f.nodes = {node("a", 0, NodeStatus::ok), node("b", 1, NodeStatus::capped), node("c", 2, NodeStatus::capped),
             node("d", 3, NodeStatus::kept), node("", 4, NodeStatus::missed_keys), node("f\ng", 5, NodeStatus::fell_back)};
  f.nodes[3].fit.kept = true;
  f.nodes[3].fit.method = Method::resample;  // as fit_unit leaves a kept unit
  f.nodes[5].fit.fell_back = true;
  const nlohmann::json j = report_json({f});
  for (const nlohmann::json& t : {j["totals"], j["files"][0]["totals"]}) {
    EXPECT_EQ(t["nodes"], 6);
    EXPECT_EQ(t["ok"], 1);
    EXPECT_EQ(t["capped"], 2);
    EXPECT_EQ(t["kept"], 1);
    EXPECT_EQ(t["missed_keys"], 1);
    EXPECT_EQ(t["fell_back"], 1);
  }
  EXPECT_EQ(j["schema"], kReportSchema);
  const nlohmann::json& nodes = j["files"][0]["nodes"];
  EXPECT_EQ(nodes[1]["status"], "capped");
  EXPECT_EQ(nodes[3]["status"], "kept");
  EXPECT_EQ(nodes[3]["model"], "resample");
  EXPECT_TRUE(nodes[3]["parameters"].is_null());  // kept: no physics was fitted
  EXPECT_EQ(nodes[4]["name"], "");                // the report keeps the name as it is
  const std::string table = summary_table(f);
  EXPECT_NE(table.find("6 tracks: 1 ok, 2 capped, 1 kept, 1 missed keys, 1 fell back"), std::string::npos) << table;
  EXPECT_NE(table.find("  #4 "), std::string::npos) << table;
  EXPECT_NE(table.find("  f\\ng "), std::string::npos) << table;
  // One line per node, a header, the file line and the totals: no name broke a line.
  EXPECT_EQ(std::count(table.begin(), table.end(), '\n'), 9) << table;
}

// What the report says of how a curve was made and how far it moved: the solver, each parameter's source
// (and why a held one is held), the deviation from the original in degrees for a rotation.
TEST(Report, ParametersSayHowTheyWereMadeAndTheDeviationIsInDegreesForRotations) {
  FileResult f;
  f.nodes = {node("lid", 0, NodeStatus::ok), node("far", 1, NodeStatus::implausible)};
  NodeResult& lid = f.nodes[0];
  lid.path = gltf::Path::rotation;
  lid.fit.report.solver = "closed-form";
  lid.fit.report.parameters = {{"omega", "omega", "rad/s", {0.008}, false, "held", "not identifiable from 2 key(s)"},
                               {"inertia", "I", "kg m^2", {1}, false, "given"},
                               {"damping", "c", "N m s/rad", {0.5}, true, "learned"}};
  lid.deviation = {M_PI / 36, M_PI};  // 5 degrees of 180
  lid.deviation_measured = true;
  const nlohmann::json j = report_json({f});
  const nlohmann::json& n = j["files"][0]["nodes"][0];
  EXPECT_EQ(n["solver"], "closed-form");
  EXPECT_EQ(n["parameters"]["omega"]["source"], "held");
  EXPECT_EQ(n["parameters"]["omega"]["why"], "not identifiable from 2 key(s)");
  EXPECT_FALSE(n["parameters"]["inertia"].contains("why"));
  EXPECT_EQ(n["parameters"]["damping"]["source"], "learned");
  EXPECT_NEAR(n["max_deviation"]["value"].get<double>(), 5, 1e-12);
  EXPECT_EQ(n["max_deviation"]["unit"], "deg");
  EXPECT_NEAR(n["max_deviation"]["extent"].get<double>(), 180, 1e-12);
  EXPECT_NEAR(n["max_deviation"]["fraction"].get<double>(), 1.0 / 36, 1e-15);
  EXPECT_TRUE(j["files"][0]["nodes"][1]["max_deviation"].is_null());  // not measured
  EXPECT_EQ(j["files"][0]["nodes"][1]["status"], "implausible");
  EXPECT_EQ(j["totals"]["implausible"], 1);
  const std::string table = summary_table(f);
  EXPECT_NE(table.find("closed-form"), std::string::npos) << table;
  EXPECT_NE(table.find("2.78%"), std::string::npos) << table;  // moved: 5 / 180
  EXPECT_NE(table.find("omega=0.008 held, c=0.5 learned"), std::string::npos) << table;  // given ones are not listed
  EXPECT_NE(table.find("1 implausible"), std::string::npos) << table;
}

// The optimiser that ran says how far even when it took no step: a spring-bone chain whose windows start
// at their optimum (Levenberg-Marquardt, 0 iterations, stop optimality) has iterations.lm 0, not no lm.
TEST(Report, AnOptimiserThatTookNoStepReportsZeroIterations) {
  FileResult f;
  f.nodes = {node("hair", 0, NodeStatus::ok), node("arm", 1, NodeStatus::ok)};
  f.nodes[0].fit.method = Method::rope;
  fit::FitReport& hair = f.nodes[0].fit.report;
  hair.solver = "trained";
  hair.optimizer = "levenberg-marquardt";
  hair.windows = {{0, 0.25, 0, fit::kStopOptimality}};
  hair.stop = fit::kStopOptimality;
  f.nodes[1].fit.report.solver = "trained";
  f.nodes[1].fit.report.optimizer = "lbfgs";
  f.nodes[1].fit.report.lbfgs_iterations = 12;
  const nlohmann::json j = report_json({f});
  const nlohmann::json& n = j["files"][0]["nodes"];
  ASSERT_TRUE(n[0]["iterations"].contains("lm"));
  EXPECT_EQ(n[0]["iterations"]["lm"], 0);
  EXPECT_FALSE(n[0]["iterations"].contains("varpro"));
  EXPECT_FALSE(n[1]["iterations"].contains("lm"));
  EXPECT_FALSE(n[1]["iterations"].contains("varpro"));
  EXPECT_EQ(n[1]["iterations"]["lbfgs"], 12);
}

// How training ended: null untrained; the optimiser and its stop for a trained fit; a chain's windows in
// order, each with its times, iterations and stop.
TEST(Report, StopSaysWhyTrainingEndedAndAChainListsItsWindows) {
  FileResult f;
  f.nodes = {node("lid", 0, NodeStatus::ok), node("arm", 1, NodeStatus::ok), node("hair", 2, NodeStatus::capped)};
  f.nodes[0].fit.report.solver = "closed-form";
  fit::FitReport& arm = f.nodes[1].fit.report;
  arm.solver = "trained";
  arm.optimizer = "variable-projection";
  arm.stop = fit::kStopOptimality;
  arm.varpro_iterations = 7;
  f.nodes[2].fit.method = Method::rope;
  fit::FitReport& hair = f.nodes[2].fit.report;
  hair.solver = "trained";
  hair.optimizer = "lbfgs";
  hair.windows = {{0, 0.25, 40, fit::kStopField}, {0.25, 0.5, 1000, fit::kStopIterations}};
  hair.stop = fit::kStopIterations;
  const nlohmann::json j = report_json({f});
  const nlohmann::json& n = j["files"][0]["nodes"];
  EXPECT_TRUE(n[0]["stop"].is_null());
  EXPECT_FALSE(n[0].contains("optimizer"));
  EXPECT_FALSE(n[0].contains("windows"));
  EXPECT_EQ(n[1]["stop"], "optimality");
  EXPECT_EQ(n[1]["optimizer"], "variable-projection");
  EXPECT_EQ(n[1]["iterations"]["varpro"], 7);
  EXPECT_FALSE(n[1].contains("windows"));
  EXPECT_EQ(n[2]["stop"], "iterations");
  ASSERT_EQ(n[2]["windows"].size(), 2u);
  EXPECT_EQ(n[2]["windows"][0], (nlohmann::json{{"start", 0.0}, {"end", 0.25}, {"iterations", 40}, {"stop", "field"}}));
  EXPECT_EQ(n[2]["windows"][1], (nlohmann::json{{"start", 0.25}, {"end", 0.5}, {"iterations", 1000}, {"stop", "iterations"}}));
}

}  // namespace
}  // namespace pinnbake::bake
