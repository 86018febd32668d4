// The pinnbake command line: a thin layer over src/bake. Every error is one line on stderr and a
// documented exit code (src/core/error.h, docs/cli.md "Exit codes").
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cstdio>
#include <functional>
#include <iostream>
#include <map>
#include <string_view>
#include <nlohmann/json.hpp>

#include "bake/bake.h"
#include "explore/explore.h"
#include "bake/page.h"
#include "bake/report.h"
#include "core/error.h"
#include "core/parallel.h"
#include "diag/exr.h"
#include "diag/png.h"
#include "gltf/extract.h"
#include "gltf/inspect.h"
#include "gltf/load.h"
#include "gltf/validate.h"

namespace {

using namespace pinnbake;

int run_inspect(const std::string& input, bool json) {
  const gltf::Asset asset = gltf::load(input);
  gltf::require_valid(asset);
  const gltf::Summary summary = gltf::inspect(asset, gltf::extract_tracks(asset));
  if (json) std::cout << gltf::to_json(summary).dump(2) << "\n";
  else std::cout << gltf::to_text(summary);
  return 0;
}

nlohmann::json diag_json(const diag::ExrSummary& s) {
  nlohmann::json nodes = nlohmann::json::array();
  for (const diag::NodeSummary& n : s.nodes) {
    nlohmann::json loss = nlohmann::json::object();
    for (std::size_t i = 0; i < n.final_loss.names.size(); ++i) loss[n.final_loss.names[i]] = n.final_loss.values[i];
    nodes.push_back({{"layer", n.layer},
                     {"name", n.name},
                     {"node", n.node},
                     {"rows", n.rows},
                     {"columns", n.columns},
                     {"final_loss", loss},
                     {"worst_time", n.worst_time},
                     {"worst_total", n.worst_total},
                     {"iterations", n.iterations.empty() ? 0 : n.iterations.back()},
                     {"params", n.params},
                     {"counts", n.counts},
                     {"solver", n.solver},
                     {"optimizer", n.optimizer},
                     {"stop", n.stop},
                     {"max_deviation", n.deviation},
                     {"model", n.model},
                     {"status", n.status}});
    if (n.u.empty()) continue;
    nlohmann::json chain = nlohmann::json::object();
    for (const diag::NodeSummary::ChainWorst& c : n.chain) chain[c.term] = {{"max", c.value}, {"time", c.time}, {"u", c.u}};
    nodes.back()["chain"] = {{"rows", n.u.size()}, {"worst", chain}};
  }
  return {{"version", s.header.version}, {"model", s.header.model}, {"mode", s.header.mode},
          {"seed", s.header.seed},       {"input", s.header.input},  {"width", s.width},
          {"height", s.height},          {"clamped", s.clamped},     {"nodes", nodes}};
}

int run_diag(const std::string& file, bool json, const std::string& png_dir) {
  const diag::ExrSummary s = diag::read_loss_exr(file);
  if (!png_dir.empty())
    for (const std::string& p : diag::write_waterfall_pngs(file, png_dir)) std::fprintf(stderr, "  wrote %s\n", p.c_str());
  if (json) {
    std::cout << diag_json(s).dump(2) << "\n";
    return 0;
  }
  std::printf("%s: pinnbake %s, %s %s, seed %llu, input %s, %d nodes\n", file.c_str(), s.header.version.c_str(),
              s.header.model.c_str(), s.header.mode.c_str(), s.header.seed, s.header.input.c_str(),
              static_cast<int>(s.nodes.size()));
  std::printf("  %-20s %5s %-20s %11s %9s  %s\n", "layer", "node", "name", "total", "worst t", "final loss terms");
  for (const diag::NodeSummary& n : s.nodes) {
    std::string terms;
    char buf[96];
    for (std::size_t i = 0; i < n.final_loss.names.size(); ++i)
      if (n.final_loss.names[i] != "total") {
        std::snprintf(buf, sizeof buf, "%s%s=%.4g", terms.empty() ? "" : " ", n.final_loss.names[i].c_str(), n.final_loss.values[i]);
        terms += buf;
      }
    std::printf("  %-20.20s %5d %-20.20s %11.4g %9.4g  %s\n", n.layer.c_str(), n.node, n.name.c_str(),
                n.final_loss.get("total"), n.worst_time, terms.c_str());
  }
  for (const diag::NodeSummary& n : s.nodes) {
    if (n.u.empty()) continue;
    std::string worst;
    char buf[128];
    for (const diag::NodeSummary::ChainWorst& c : n.chain) {
      std::snprintf(buf, sizeof buf, "%s%s max %.4g at t=%.4g s u=%.3g", worst.empty() ? "" : "; ", c.term.c_str(), c.value, c.time, c.u);
      worst += buf;
    }
    std::printf("  %s.tu (time x %d chain nodes): %s\n", n.layer.c_str(), static_cast<int>(n.u.size()), worst.c_str());
  }
  if (s.clamped) std::printf("  %d values were non-finite or out of float range and were clamped\n", s.clamped);
  return 0;
}

// A one-line progress bar on a terminal; nothing otherwise.
struct ProgressBar {
  bool enabled = false;
  void operator()(int done, int total, const std::string& file) const {
    if (!enabled) return;
    constexpr int kWidth = 30;
    const int filled = total ? done * kWidth / total : kWidth;
    std::fprintf(stderr, "\r  %s [%s%s] %d/%d", file.c_str(), std::string(static_cast<size_t>(filled), '#').c_str(),
                 std::string(static_cast<size_t>(kWidth - filled), '.').c_str(), done, total);
    if (done == total) std::fprintf(stderr, "\r\033[K");
    std::fflush(stderr);
  }
};

int run_explore(const explore::ExploreOptions& o) {
  ProgressBar bar;
  bar.enabled = isatty(STDERR_FILENO);
  const std::string label = o.scene.empty() ? "explore" : o.scene;
  const explore::ExploreSummary s = explore::explore(o, [&](int d, int t) { bar(d, t, label); });
  std::fprintf(stderr, "pinnbake explore: %d runs fitted, %d reused from %s/runs.csv\n", s.ran, s.reused, o.output.c_str());
  if (!s.ranking.empty()) std::fputs(s.ranking.c_str(), stdout);
  for (const std::string& p : s.written) std::fprintf(stderr, "  wrote %s\n", p.c_str());
  return 0;
}

int run_bake(const bake::BakeOptions& options) {
  ProgressBar bar;
  bar.enabled = !options.quiet && isatty(STDERR_FILENO);
  const bake::RunSummary summary = bake::bake_all(options, [&bar](int d, int t, const std::string& f) { bar(d, t, f); });
  // --quiet: silence on success; warnings become one line pointing at the report(s), which hold each once.
  std::size_t warnings = 0;
  std::string where;
  for (const bake::FileResult& f : summary.files) {
    warnings += f.warnings.size();
    if (!f.warnings.empty() && where.empty()) where = summary.report.empty() ? f.report : summary.report;
  }
  if (options.quiet && warnings > 0)
    std::fprintf(stderr, "pinnbake: %zu warning%s: see %s\n", warnings, warnings == 1 ? "" : "s",
                 summary.files.size() > 1 && summary.report.empty() ? "the reports" : where.c_str());
  for (const bake::FileResult& f : summary.files) {
    if (!options.quiet)
      for (const std::string& w : f.warnings) std::fprintf(stderr, "pinnbake: warning: %s\n", w.c_str());
    if (f.error != Exit::ok) {
      std::fprintf(stderr, "pinnbake: error: %s\n", f.error_message.c_str());
      continue;
    }
    if (options.quiet) continue;
    std::fputs(bake::summary_table(f).c_str(), stderr);
    std::vector<std::string> paths = f.written;
    if (!f.diagnostics.empty()) paths.push_back(f.diagnostics);
    if (!f.report.empty()) paths.push_back(f.report);
    for (const bake::NodeResult& n : f.nodes)
      if (!n.plot.empty()) paths.push_back(n.plot);
    if (!f.page.empty()) paths.push_back(f.page);
    for (const std::string& p : paths) std::fprintf(stderr, "  wrote %s\n", p.c_str());
  }
  if (!summary.report.empty() && !options.quiet) std::fprintf(stderr, "  wrote %s\n", summary.report.c_str());
  if (summary.exit == Exit::strict)
    std::fprintf(stderr, "pinnbake: error: --strict: a track fell back or missed a key by more than --key-tolerance\n");
  return static_cast<int>(summary.exit);
}

int run_view(const std::string& baked, const std::string& original, const std::string& report, const std::string& page,
             long long embed_bytes) {
  bake::require_three();
  const long long bytes = bake::write_page(bake::view_page_sources(baked, original, report), page, embed_bytes);
  std::fprintf(stderr, "  wrote %s (%lld bytes)\n", page.c_str(), bytes);
  return 0;
}

constexpr const char* kPerNode = " [per node]";

std::string setting_help(const bake::SettingSpec& s) {
  const bake::NodeSettings defaults;
  std::string h = s.help + " (default " + s.show(defaults);
  if (s.range) h += ", range " + s.range->text();
  return h + ")" + kPerNode;
}

// `pinnbake`, `pinnbake --help` and an unknown command: the commands, one line each.
std::string usage(const CLI::App& app) {
  std::string out = "usage: pinnbake COMMAND [ARGS] [OPTIONS]\n\ncommands:\n";
  for (const CLI::App* c : app.get_subcommands([](const CLI::App*) { return true; })) {
    std::string name = c->get_name();
    name.resize(std::max<std::size_t>(name.size(), 9), ' ');
    out += "  " + name + " " + c->get_description() + "\n";
  }
  return out + "\n`pinnbake COMMAND --help` shows a command's options; `pinnbake --version` the version.\n"
               "Exit codes: 0 ok, 1 usage, 2 bad input, 3 I/O, 4 --strict failure, 5 internal error.\n";
}

// explore's options; explore_texts receives each parameter's text as given.
void add_explore_options(CLI::App* explorec, explore::ExploreOptions& eo, std::string& study,
                         std::map<std::string, std::string>& explore_texts) {
  explorec->add_option("SCENE", eo.scene, "glTF file: rank settings on its nodes' tracks instead (default: the thesis's studies)")
      ->type_name("FILE");
  explorec->add_option("-o", eo.output, "output folder: runs.csv, runs.json, FINDINGS.md, SVG figures (a rerun skips runs already in runs.csv)")
      ->required()->type_name("DIR");
  explorec->add_option("--study", study, "weights (loss weights), grid (points x keys x placement x realism x mode) or all (default all)")
      ->type_name("weights|grid|all");
  explorec->add_flag("--quick", eo.quick, "a subset of each study (a few dozen runs per seed, for CI)");
  explorec->add_flag("--network-alone", eo.network_alone,
                     "run the network alone, the closed-form start off, as the thesis trains it (default: the path the bake takes)");
  explorec->add_option("--nodes", eo.nodes, "with SCENE: node name globs or indices (default every animated node)")
      ->delimiter(',')->type_name("GLOB,...");
  for (const explore::ExploreSpec& e : explore::explore_specs())
    explorec->add_option("--" + e.name, explore_texts[e.name], e.help + " (default " + e.show(eo) + ", range " + e.range.text() + ")")
        ->type_name(e.value);
}

// bake's options, per-run options and settings in the groups of `bake --help`; texts and limit_texts
// receive each setting's and limit's text as given. Settings and limits are made only where made("--name"):
// the ~90 of them (CLI11 options with their help texts) were ~0.4 ms of every bake's start, and one not
// on the command line changes nothing in its parse.
void add_bake_options(CLI::App* bakec, bake::BakeOptions& o, std::string& shard, std::map<std::string, std::string>& texts,
                      std::map<std::string, std::string>& limit_texts, const std::function<bool(const std::string&)>& made) {
  // bake --help: per-run options and settings in the groups below, in this order; settings marked.
  const std::string io = "Input/output", selection = "Selection", diagnostics = "Diagnostics", batch = "Batch";
  bakec->footer(std::string("Options marked") + kPerNode +
                " are settings: they may also come from --config FILE.json and from a node's extras.pinnbake\n"
                "(command line > node extras > config nodes globs > config defaults > built-in); "
                "`pinnbake options` prints them as a table.");
  bakec->add_option("IN", o.inputs, "input glTF files (.gltf or .glb)")->required()->type_name("FILE...")->group(io);
  bakec->add_option("-o", o.output, "output file (one input) or folder (several inputs); the format follows the extension")
      ->required()->type_name("OUT")->group(io);
  bakec->add_option("--config", o.config, "JSON config: {\"defaults\": {...}, \"nodes\": {\"GLOB\": {...}}}")->type_name("FILE")->group(io);
  bakec->add_flag("--keep-original", o.keep_original, "add the baked animation beside the original one")->group(io);
  bakec->add_flag("--embed", o.embed, ".gltf output: buffers as data URIs instead of a sibling .bin")->group(io);
  bakec->add_option("--nodes", o.nodes, "node name globs or indices, comma-separated (default: every animated node)")
      ->delimiter(',')->type_name("GLOB,...")->group(selection);
  bakec->add_option("--paths", o.paths, "channel paths to bake: translation,rotation,scale,weights or all (default translation)")
      ->delimiter(',')->type_name("PATH,...")->group(selection);
  for (const std::string& group : bake::kSettingGroups)
    for (const bake::SettingSpec& s : bake::setting_specs())
      if (s.group == group && made("--" + s.name))
        bakec->add_option("--" + s.name, texts[s.name], setting_help(s))->type_name(s.value)->group(group);
  bakec->add_option("--report", o.report, "JSON report path (default OUT.report.json; several inputs: one combined report)")
      ->type_name("FILE")->group(diagnostics);
  bakec->add_option("--diagnostics", o.diagnostics, "EXR loss diagnostics path (default OUT.loss.exr)")->type_name("FILE")->group(diagnostics);
  bakec->add_flag("--no-diagnostics", o.no_diagnostics, "do not write the EXR diagnostics (the fits then record no training waterfall)")->group(diagnostics);
  bakec->add_option("--html", o.html, "self-contained HTML page: both animations in 3D, the summary table, plots and waterfalls")
      ->type_name("PAGE.html")->group(diagnostics);
  bakec->add_option("--plots", o.plots, "folder for an SVG plot per baked translation track (its path) and fitted rotation track (angle against time)")->type_name("DIR")->group(diagnostics);
  bakec->add_flag("--strict", o.strict, "exit 4 when a track fell back, missed a key by more than --key-tolerance or did not meet --tolerance")
      ->group(diagnostics);
  bakec->add_flag("-q,--quiet", o.quiet, "print nothing on success; warnings become one line pointing at the report")
      ->group(diagnostics);
  bakec->add_option("--jobs", o.jobs, "parallel fits, 0: all hardware threads (default 0, range " + bake::kJobsRange.text() + ")")
      ->type_name("N")->group(batch);
  bakec->add_option("--shard", shard, "bake the I-th of N shares of the sorted inputs, 0 <= I < N (default 0/1)")
      ->type_name("I/N")->group(batch);
  for (const bake::LimitSpec& l : bake::limit_specs())
    if (made("--" + l.name))
      bakec->add_option("--" + l.name, limit_texts[l.name], l.help + " (default " + l.show(o.limits) + ", range " + l.range.text() + ")")
          ->type_name(l.value)->group(batch);
}

int main_impl(int argc, char** argv) {
  // `pinnbake --version` needs no parser: CLI11's App and subcommands and the exception it reports the
  // version by were 14 of the page faults of a start that is mostly page faults (bench/README.md).
  if (argc == 2 && std::string_view(argv[1]) == "--version") {
    std::fputs("pinnbake " PINNBAKE_VERSION "\n", stdout);
    return 0;
  }
  CLI::App app{"pinnbake " PINNBAKE_VERSION ": bake physics (spring PINNs) into glTF 2.0 animation."};
  app.set_version_flag("--version", "pinnbake " PINNBAKE_VERSION);
  app.require_subcommand(1);

  std::string input;
  bool json = false;
  CLI::App* inspect = app.add_subcommand("inspect", "show animations, animated nodes and their tracks");
  inspect->add_option("IN", input, "glTF file (.gltf or .glb)")->required();
  inspect->add_flag("--json", json, "machine-readable output");

  bake::BakeOptions o;
  std::string shard = "0/1";
  CLI::App* bakec = app.add_subcommand("bake", "fit a model per selected track and write dense samplers");

  std::string exr, png_dir;
  CLI::App* diagc = app.add_subcommand("diag", "summarise a loss-diagnostics EXR written by bake; --png renders it");
  diagc->add_option("FILE", exr, "OUT.loss.exr")->required()->type_name("FILE");
  diagc->add_flag("--json", json, "machine-readable output");
  diagc->add_option("--png", png_dir, "folder for one PNG per node: each loss term's waterfall and the loss history")
      ->type_name("DIR");

  std::string view_in, view_original, view_report, view_page, view_embed;
  CLI::App* viewc = app.add_subcommand("view", "write the self-contained HTML page of an existing bake");
  viewc->add_option("BAKED", view_in, "baked glTF (.glb or .gltf); its report and diagnostics are found beside it")
      ->required()->type_name("FILE");
  viewc->add_option("--original", view_original, "the input of the bake (default: the report's input, when it exists)")
      ->type_name("IN");
  viewc->add_option("--report", view_report, "the bake's JSON report (default BAKED.report.json, when it exists)")->type_name("FILE");
  viewc->add_option("-o", view_page, "the page to write")->required()->type_name("PAGE.html");

  explore::ExploreOptions eo;
  std::string study = "all";
  CLI::App* explorec = app.add_subcommand("explore", "the thesis's parameter study on pinnbake's fit, or settings ranked for a node");

  CLI::App* optionsc = app.add_subcommand("options", "print the table of per-node settings (Markdown)");
  app.set_help_flag();  // after the commands, which keep their own --help: the top-level help is usage()

  if (argc < 2 || std::string(argv[1]) == "-h" || std::string(argv[1]) == "--help") {
    std::fputs(usage(app).c_str(), argc < 2 ? stderr : stdout);
    return argc < 2 ? static_cast<int>(Exit::usage) : 0;
  }
  const std::string verb = argv[1];
  const auto verbs = app.get_subcommands([&](const CLI::App* c) { return c->get_name() == verb; });
  if (verb[0] != '-' && verbs.empty()) {
    std::fprintf(stderr, "pinnbake: error: unknown command '%s'\n%s", argv[1], usage(app).c_str());
    return static_cast<int>(Exit::usage);
  }

  // The options of explore, bake and view are made only for the command that runs: bake's ~100 options
  // and their help texts were 20 of the 29 heap pages `pinnbake --version` faulted in, at ~30 us a fault
  // here (bench/README.md, "Process start"). The usage above needs only the commands' names.
  std::map<std::string, std::string> explore_texts, texts, limit_texts;  // option -> its text as given
  if (verb == "explore") add_explore_options(explorec, eo, study, explore_texts);
  // An option is on the command line as "--name" or "--name=VALUE"; a help request makes them all.
  const bool help = std::any_of(argv + 2, argv + argc, [](const char* a) {
    return std::string_view(a) == "-h" || std::string_view(a) == "--help";
  });
  const auto named = [&](const std::string& flag) {
    return help || std::any_of(argv + 2, argv + argc, [&](const char* arg) {
             const std::string_view a = arg;
             return a.substr(0, flag.size()) == flag && (a.size() == flag.size() || a[flag.size()] == '=');
           });
  };
  if (verb == "bake") add_bake_options(bakec, o, shard, texts, limit_texts, named);
  const bake::LimitSpec* embed_spec = nullptr;
  for (const bake::LimitSpec& l : bake::limit_specs())
    if (l.name == "html-embed-bytes") embed_spec = &l;
  if (verb == "view")
    viewc->add_option("--" + embed_spec->name, view_embed,
                      embed_spec->help + " (default " + embed_spec->show(o.limits) + ", range " + embed_spec->range.text() + ")")
        ->type_name(embed_spec->value);
  bool limits_table = false;
  optionsc->add_flag("--limits", limits_table, "print the table of input and cost limits instead");

  try {
    app.parse(argc, argv);
  } catch (const CLI::Success& e) {
    return app.exit(e);  // --help, --version
  } catch (const CLI::ParseError& e) {
    std::fprintf(stderr, "pinnbake: error: %s (see pinnbake --help)\n", e.what());
    return static_cast<int>(Exit::usage);
  }

  if (inspect->parsed()) return run_inspect(input, json);
  if (diagc->parsed()) return run_diag(exr, json, png_dir);
  if (viewc->parsed()) {
    if (viewc->count("--" + embed_spec->name)) embed_spec->set(o.limits, view_embed);
    return run_view(view_in, view_original, view_report, view_page, o.limits.html_embed_bytes);
  }
  if (explorec->parsed()) {
    for (const explore::ExploreSpec& e : explore::explore_specs())
      if (explorec->count("--" + e.name)) e.set(eo, explore_texts[e.name]);
    eo.study = explore::parse_study(study);
    if (!eo.scene.empty() && (explorec->count("--study") || eo.quick))
      fail(Exit::usage, "explore: --study and --quick are for the thesis's studies, not with a SCENE");
    if (eo.scene.empty() && !eo.nodes.empty()) fail(Exit::usage, "explore: --nodes needs a SCENE");
    return run_explore(eo);
  }
  if (optionsc->parsed()) {
    std::cout << (limits_table ? bake::limits_markdown() : bake::settings_markdown());
    return 0;
  }
  const auto given = [&](const std::string& name) {
    const CLI::Option* opt = bakec->get_option_no_throw("--" + name);
    return opt && opt->count() > 0;
  };
  for (const bake::LimitSpec& l : bake::limit_specs())
    if (given(l.name)) l.set(o.limits, limit_texts[l.name]);
  for (const bake::SettingSpec& s : bake::setting_specs())
    if (given(s.name)) o.cli_settings[s.name] = bake::cli_value(texts[s.name]);
  o.shard = bake::parse_shard(shard);
  return run_bake(o);
}

}  // namespace

int main(int argc, char** argv) {
  pinnbake::keep_heap();
  // A bake's heap (its options too) on one huge page; not for the short commands (~0.2 ms to zero it).
  if (argc > 1 && std::string_view(argv[1]) == "bake") pinnbake::heap_on_huge_page();
  try {
    return main_impl(argc, argv);
  } catch (const pinnbake::Error& e) {
    std::fprintf(stderr, "pinnbake: error: %s\n", e.what());
    return static_cast<int>(e.code());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "pinnbake: internal error: %s\n", e.what());
    return static_cast<int>(pinnbake::Exit::internal);
  }
}
