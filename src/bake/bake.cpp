#include "bake/bake.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <mutex>
#include <optional>
#include <set>

#include "bake/page.h"
#include "bake/report.h"
#include "bake/rope.h"
#include "bake/sample.h"
#include "bake/select.h"
#include "core/clock.h"
#include "core/fs.h"
#include "core/parallel.h"
#include "core/text.h"
#include "diag/exr.h"
#include "diag/svg.h"
#include "gltf/evaluate.h"
#include "gltf/extract.h"
#include "gltf/validate.h"
#include "bake/vrm.h"
#include "gltf/vrm.h"
#include "gltf/write.h"
#include "physics/torsion.h"

namespace pinnbake::bake {

namespace fs = std::filesystem;

namespace {

std::string fmt_count(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.12g", v);
  return buf;
}

std::string with_suffix(const std::string& output, const std::string& suffix) {
  return fs::path(output).replace_extension("").string() + suffix;
}

void check_output_name(const std::string& input, const std::string& output) {
  if (gltf::output_format(output).empty())
    fail(Exit::usage, output + ": output must end in .glb or .gltf (the format follows the extension)");
  if (same_file(input, output)) fail(Exit::usage, output + ": output would overwrite the input");
}

long long file_bytes(const std::string& path) {
  std::error_code ec;
  const auto n = fs::file_size(path, ec);
  return ec ? 0 : static_cast<long long>(n);
}

// Key misses of the written curve (float32 as stored) against the original key values (rotations: angles).
void measure_keys(const gltf::Track& original, const gltf::Track& written, NodeResult* n) {
  const size_t c = static_cast<size_t>(original.components);
  std::vector<double> v(c);
  double sum = 0;
  n->max_key_miss = 0;
  for (size_t k = 0; k < original.times.size(); ++k) {
    gltf::evaluate(written, original.times[k], v.data());
    const double d = value_distance(original.path, v.data(), &original.values[k * c], original.components);
    const double d2 = d * d;
    n->max_key_miss = std::max(n->max_key_miss, d);
    sum += d2;
  }
  n->rms_key_miss = std::sqrt(sum / static_cast<double>(original.times.size()));
}

std::vector<std::array<double, 3>> points(const std::vector<double>& values) {
  std::vector<std::array<double, 3>> p(values.size() / 3);
  for (size_t i = 0; i < p.size(); ++i) p[i] = {values[3 * i], values[3 * i + 1], values[3 * i + 2]};
  return p;
}

// Rotations are plotted as their rotation vectors (radians) relative to the fitted anchor orientation.
std::vector<std::array<double, 3>> plot_points(const std::vector<double>& values, const NodeResult& n) {
  const fit::Parameter* anchor = n.fit.report.parameter("anchor");
  if (n.path != gltf::Path::rotation || !anchor || anchor->value.size() != 4) return points(values);
  std::vector<Eigen::Quaterniond> q;
  for (size_t i = 0; i + 3 < values.size(); i += 4) q.push_back(physics::from_xyzw(&values[i]));
  std::vector<std::array<double, 3>> p;
  for (const Eigen::Vector3d& v : physics::rotation_vectors(physics::from_xyzw(anchor->value.data()), q)) p.push_back({v[0], v[1], v[2]});
  return p;
}

std::string make_plot(const NodeResult& n, const gltf::Track& original, const gltf::Track& written) {
  diag::PlotData d;
  d.title = n.name.empty() ? "nodes[" + std::to_string(n.node) + "]" : n.name;
  d.times = written.times;
  d.baked = plot_points(written.values, n);  // the written samples, at their own times
  std::vector<double> orig;
  for (double t : d.times) {
    const std::vector<double> v = gltf::evaluate(original, t);
    orig.insert(orig.end(), v.begin(), v.end());
  }
  d.original = plot_points(orig, n);
  d.keys = plot_points(original.values, n);
  d.key_times = original.times;
  std::string sub = n.fit.model();
  char buf[128];
  if (n.fit.fitted()) {
    sub += std::string(" ") + fit::to_string(n.fit.settings.fit.keys);
    for (const fit::Parameter& p : n.fit.report.parameters)
      if (p.learned && p.value.size() == 1) {
        std::snprintf(buf, sizeof buf, "  %s=%.4g %s", p.symbol.c_str(), p.value[0], p.unit.c_str());
        sub += buf;
      }
  }
  std::snprintf(buf, sizeof buf, "  max key miss %.3g", n.max_key_miss);
  d.subtitle = sub + buf;
  // Rotations as angle against time per axis; translations as their path in space.
  return n.path == gltf::Path::rotation ? diag::time_plot_svg(d, "rotation vector (rad)") : diag::plot_svg(d);
}

// Frames of a rope's strobe plot, evenly spaced over the clip (both ends included).
constexpr int kStrobeFrames = 12;

// A rope's strobe plot: the chain as the written tracks play it at kStrobeFrames frames, and every key of
// a chain node (as the input plays it) as a dot.
std::string make_strobe(const gltf::Asset& asset, const std::vector<gltf::Track>& tracks, const NodeResult& n,
                        const std::vector<gltf::Track>& written) {
  const UnitFit& f = n.fit;
  std::vector<gltf::Track> played = tracks;
  for (const gltf::Track& w : written) {
    if (w.channel < 0) {
      played.push_back(w);
      continue;
    }
    for (gltf::Track& t : played)
      if (t.animation == w.animation && t.channel == w.channel) t = w;
  }
  diag::StrobeData d;
  d.title = n.name.empty() ? "nodes[" + std::to_string(n.node) + "]" : n.name;
  const double t0 = f.unit.start, t1 = f.unit.end;
  for (int k = 0; k < kStrobeFrames; ++k) d.times.push_back(t0 + (t1 - t0) * k / (kStrobeFrames - 1.0));
  for (const auto& frame : chain_world_positions(asset, played, f.unit.animation, f.unit.nodes, d.times)) {
    d.frames.emplace_back();
    for (const Eigen::Vector3d& x : frame) d.frames.back().push_back({x[0], x[1], x[2]});
  }
  for (const gltf::Track& t : tracks) {
    if (t.animation != f.unit.animation || t.path != gltf::Path::translation ||
        std::find(f.unit.nodes.begin(), f.unit.nodes.end(), t.node) == f.unit.nodes.end())
      continue;
    for (const auto& at : chain_world_positions(asset, tracks, f.unit.animation, {t.node}, t.times)) d.keys.push_back({at[0][0], at[0][1], at[0][2]});
  }
  char buf[96];
  std::snprintf(buf, sizeof buf, "rope, %d nodes, %d frames over %.4g s (light to dark)", static_cast<int>(f.unit.nodes.size()),
                kStrobeFrames, t1 - t0);
  d.subtitle = buf;
  return diag::strobe_svg(d);
}

// The spill file's folder: the diagnostics file's, or (before the bake creates it) its nearest existing
// ancestor, so that no folder is created for a bake that fails.
std::string existing_folder(const std::string& file) {
  fs::path dir = fs::absolute(fs::path(file)).parent_path();
  std::error_code ec;
  while (!dir.empty() && !fs::is_directory(dir, ec) && dir.has_parent_path() && dir.parent_path() != dir) dir = dir.parent_path();
  return dir.string();
}

// What sample_track() will write for a LINEAR/STEP track at most: every key plus the frame grid.
double linear_samples(const gltf::Track& t, double fps) {
  return static_cast<double>(t.key_count()) + (t.times.back() - t.times.front()) * fps + 1;
}

}  // namespace

namespace {

// Everything of a bake between loading and writing: the tracks, the per-track results and replacements.
struct Baked {
  std::vector<gltf::Track> tracks;
  std::vector<NodeResult> nodes;
  std::vector<gltf::Track> replacements;
  std::vector<int> written_index;  // per node result: into replacements, -1 when nothing is written
  std::map<int, int> tracks_per_node;
  Diagnostics diagnostics;
  std::vector<gltf::VrmSpring> springs;  // the file's VRM springs (gltf/vrm.h), when a rope asked for them
  std::set<int> baked_springs;  // those a rope replaced (indices into springs): they leave the output's extension
};

// What the writer changes in the root extensions: the baked springs go (bake/vrm.h).
gltf::WriteOptions write_options(const gltf::Asset& asset, const Baked& b) {
  gltf::WriteOptions wo;
  if (!b.baked_springs.empty()) {
    auto [name, extension] = gltf::baked_removed(asset, b.springs, b.baked_springs);
    wo.root_extensions[name] = std::move(extension);
  }
  return wo;
}

// The config's colliders (bake/config.h) on the nodes of this file that they name, given to every rope
// that is no VRM spring (a spring keeps its own); a warning names one whose node is not in the file when the
// file bakes such a rope.
void attach_colliders(const gltf::Asset& asset, const Config& config, std::vector<FitUnit>& units, Diagnostics& diagnostics) {
  const auto plain_rope = [](const FitUnit& u) { return u.method == Method::rope && !u.spring; };
  if (config.colliders.empty() || std::none_of(units.begin(), units.end(), plain_rope)) return;
  std::vector<gltf::VrmCollider> found;
  for (const ConfigCollider& c : config.colliders) {
    const auto& nodes = asset.model.nodes;
    const auto it = std::find_if(nodes.begin(), nodes.end(), [&](const tinygltf::Node& n) { return n.name == c.node; });
    if (it == nodes.end()) {
      diagnostics.warn(c.where + ": no node named '" + c.node + "' in " + asset.path + ": not used");
      continue;
    }
    gltf::VrmCollider v;
    v.node = static_cast<int>(it - nodes.begin());
    v.capsule = c.capsule;
    v.offset = c.offset;
    v.tail = c.tail;
    v.radius = c.radius;
    found.push_back(v);
  }
  for (FitUnit& u : units)
    if (plain_rope(u)) u.colliders = found;
}

// `spill`, when given, takes every fit's waterfall as the fit finishes (NodeResult::spilled); without
// one no EXR is written and the fits record no waterfall.
Baked bake_asset(const gltf::Asset& asset, const BakeOptions& options, const Config& config, const Progress& progress,
                 diag::PlaneSpill* spill = nullptr) {
  Baked b;
  const std::vector<std::pair<int, int>> none;
  gltf::require_valid(asset, &none);  // structure now; key data once the baked channels are known
  b.tracks = gltf::extract_tracks(asset);
  const std::vector<gltf::Track>& tracks = b.tracks;

  Diagnostics& diagnostics = b.diagnostics;
  const auto settings_of = [&](int node) {
    NodeSettings s = resolve_settings(config, asset, node, options.cli_settings, options.limits, &diagnostics.warnings);
    // Nothing would read the waterfall: the fits skip its rows.
    if (!spill) s.fit.diagnostics = false;
    return s;
  };
  // The VRM springs (checked: a bad one fails the file): read when the file has them.
  std::vector<gltf::VrmSpring>& springs = b.springs;
  springs = gltf::read_springs(asset, diagnostics);
  // A spring's first joint is a rope top by itself (--vrm-springs auto, the default) when --nodes names no
  // node or names it, unless another method is set for it (on the command line, in a config file or its extras).
  const auto vrm_top = [&](int node) {
    if (spring_from(springs, node) == nullptr) return false;
    const NodeSettings ns = settings_of(node);
    const bool other = (options.cli_settings.count("method") || node_sets(config, asset, node, "method")) && ns.method != Method::rope;
    return ns.vrm_springs && !other;
  };
  // A node without keys is a rope top (moved by its ancestors) when its settings say so; without --nodes
  // only when its own extras or config entry names the method, not every node by a blanket --method rope.
  const RopeTopTest rope_top = [&](int node) {
    return vrm_top(node) ||
           ((!options.nodes.empty() || node_sets(config, asset, node, "method")) && settings_of(node).method == Method::rope);
  };
  std::vector<int> unkeyed_tops;
  const std::vector<int> selected =
      select_tracks(asset, tracks, options.nodes, parse_paths(options.paths), diagnostics, rope_top, &unkeyed_tops);
  {
    std::vector<std::pair<int, int>> baked;
    for (int i : selected) baked.emplace_back(tracks[static_cast<size_t>(i)].animation, tracks[static_cast<size_t>(i)].channel);
    gltf::require_valid(asset, &baked);
  }

  // Settings resolve per node, before any fit, so a bad value fails the file before work is spent.
  std::map<int, NodeSettings> per_node;
  for (int i : selected) {
    const int node = tracks[static_cast<size_t>(i)].node;
    if (!per_node.count(node)) per_node.emplace(node, settings_of(node));
  }
  for (int node : unkeyed_tops) per_node.emplace(node, settings_of(node));
  for (auto& [node, ns] : per_node)
    if (vrm_top(node)) ns.method = Method::rope;

  // Sample budgets, checked before any fit for what is known up front (LINEAR/STEP output); cubic
  // refinement stops at the per-track budget by itself and is counted after sampling.
  const CostLimits& limits = options.limits;
  {
    double file_samples = 0;
    for (int i : selected) {
      const gltf::Track& t = tracks[static_cast<size_t>(i)];
      const NodeSettings& ns = per_node.at(t.node);
      const bool step = t.interpolation == gltf::Interpolation::step;
      const double n = ns.output == OutputMode::linear || step ? linear_samples(t, ns.fps) : t.key_count();
      if (n > static_cast<double>(limits.max_samples))
        fail(Exit::bad_input, asset.path + ": " + t.where() + ": " + node_label(asset, t.node) + ": " + fmt_count(n) +
                                  " samples at --fps " + fmt_count(ns.fps) + " exceed --max-samples " +
                                  std::to_string(limits.max_samples));
      file_samples += n;
    }
    if (file_samples > static_cast<double>(limits.max_file_samples))
      fail(Exit::bad_input, asset.path + ": " + fmt_count(file_samples) + " output samples exceed --max-file-samples " +
                                std::to_string(limits.max_file_samples));
  }
  std::vector<FitUnit> units = make_units(asset, tracks, selected, per_node, springs, unkeyed_tops, &diagnostics);
  attach_colliders(asset, config, units, diagnostics);
  // Every spring no unit bakes is named, with why (one its joints do not let a rope bake was named when read).
  for (std::size_t k = 0; k < springs.size(); ++k) {
    const gltf::VrmSpring& sp = springs[k];
    if (!sp.bakeable || std::any_of(units.begin(), units.end(), [&](const FitUnit& u) { return u.vrm_spring == static_cast<int>(k); }))
      continue;
    const int top = sp.joints.front().node;
    const NodeSettings ns = per_node.count(top) ? per_node.at(top) : settings_of(top);
    const char* why = !ns.vrm_springs                 ? "--vrm-springs off"
                      : ns.method != Method::rope && per_node.count(top) ? "its first joint is baked with another --method"
                      : !per_node.count(top) && !options.nodes.empty()   ? "--nodes does not name its first joint"
                                                                          : "no animation moves its first joint (or its chain overlaps another rope's)";
    diagnostics.warn(asset.path + ": " + sp.where() + ": not baked (" + why + "): left to the VRM viewer");
  }

  std::vector<UnitFit> fits(units.size());
  std::vector<diag::SpilledPlanes> spilled(units.size());
  std::vector<std::vector<Sampled>> samples(units.size());
  std::vector<std::optional<Deviation>> deviations(units.size());  // worst output's, where measured
  std::mutex progress_mutex;
  int done = 0;
  parallel_for(options.jobs > 0 ? options.jobs : hardware_jobs(), static_cast<int>(units.size()), [&](int i) {
    UnitFit& f = fits[static_cast<size_t>(i)];
    f = fit_unit(asset, tracks, units[static_cast<size_t>(i)]);
    if (spill && f.report.waterfall.rows() > 0) {
      spilled[static_cast<size_t>(i)] = spill->add(f.report);
    } else if (!spill) {  // no EXR is written (--no-diagnostics, bake_memory): nothing reads the planes
      std::vector<std::vector<float>>().swap(f.report.waterfall.planes);
      std::vector<std::vector<double>>().swap(f.report.chain.planes);
    }
    // Sampled here, as each fit finishes, so that a bake holds the fitted models of the fits in flight
    // only (the samples wait for the glTF write). Every output is sampled before any is kept: a unit
    // falls back as a whole.
    if (!f.kept) {
      std::vector<Sampled>& sampled = samples[static_cast<size_t>(i)];
      for (const UnitOutput& o : f.outputs) {
        if (!o.model) break;
        sampled.push_back(sample_track(o.original(tracks), *o.model, f.settings, f.method == Method::resample,
                                       limits.max_samples));
        if (!sampled.back().finite) {
          f.fell_back = true;
          f.message = "the fitted curve is not finite in float32: original curve kept";
          break;
        }
      }
      if (sampled.size() != f.outputs.size()) f.fell_back = true;
      for (UnitOutput& o : f.outputs) o.model.reset();  // sampled (or fallen back): not needed again
      // How far the written curves moved from the originals: the keyed tracks of a physics fit (a rope's
      // new channels have no original curve to be compared with).
      if (!f.fell_back && f.fitted() && f.method != Method::rope) {
        Deviation worst;
        for (size_t k = 0; k < f.outputs.size(); ++k) {
          if (f.outputs[k].track < 0) continue;
          const Deviation d = measure_deviation(f.outputs[k].original(tracks), sampled[k].track);
          if (d.fraction() >= worst.fraction()) worst = d;
        }
        deviations[static_cast<size_t>(i)] = worst;
      }
    }
    if (progress) {
      std::lock_guard<std::mutex> lock(progress_mutex);
      progress(++done, static_cast<int>(units.size()), asset.path);
    }
  });

  for (int t : selected) ++b.tracks_per_node[tracks[static_cast<size_t>(t)].node];
  for (const FitUnit& u : units)
    if (u.tracks.empty()) ++b.tracks_per_node[u.nodes.front()];

  std::vector<gltf::Track>& replacements = b.replacements;
  std::vector<int>& written_index = b.written_index;
  written_index.assign(fits.size(), -1);  // first output's index into replacements
  long long total_samples = 0;
  std::set<int> unbaked_springs;  // springs with a unit that did not fit
  for (size_t i = 0; i < fits.size(); ++i) {
    UnitFit& f = fits[i];
    NodeResult n;
    n.spilled = std::move(spilled[i]);
    n.node = f.unit.nodes.front();
    n.name = asset.model.nodes[static_cast<size_t>(n.node)].name;
    n.animation = f.unit.animation;
    // A rope top without keys: its chain's channels, new in the animation; reported as the top's output path.
    std::string where = asset.path + ": animations[" + std::to_string(n.animation) + "]";
    if (f.unit.tracks.empty()) {
      n.path = f.settings.rope_output == RopeOutput::rotation ? gltf::Path::rotation : gltf::Path::translation;
      n.interpolation = gltf::to_string(gltf::Interpolation::linear);
    } else {
      const gltf::Track& first = tracks[static_cast<size_t>(f.unit.tracks.front())];
      n.channel = first.channel;
      n.path = first.path;
      n.interpolation = gltf::to_string(first.interpolation);
      where = asset.path + ": " + first.where();
    }
    for (const std::string& w : f.warnings) diagnostics.warn(w);
    if (f.kept) {  // the writer keeps the input's channel, accessors and all
      for (const UnitOutput& o : f.outputs) {
        n.keys += tracks[static_cast<size_t>(o.track)].key_count();
        n.samples += tracks[static_cast<size_t>(o.track)].key_count();
      }
      n.status = NodeStatus::kept;
      n.fit = std::move(f);
      b.nodes.push_back(std::move(n));
      continue;
    }
    if (deviations[i]) {
      n.deviation = *deviations[i];
      n.deviation_measured = true;
    }
    // A curve that meets the keys but strays this far between them is no in-between an animator would
    // accept: the input's channel passes through, and the report says why.
    const bool implausible = n.deviation_measured && n.deviation.fraction() > f.settings.max_deviation &&
                             n.deviation.max > f.settings.key_tolerance;
    if (implausible) {
      for (const UnitOutput& o : f.outputs) {
        n.keys += tracks[static_cast<size_t>(o.track)].key_count();
        n.samples += tracks[static_cast<size_t>(o.track)].key_count();
      }
      n.status = NodeStatus::implausible;
      f.message = "the fitted curve moved " + deviation_text(n) + " from the original between the keys, beyond --max-deviation " +
                  format_number("%g", f.settings.max_deviation) + ": original curve kept" +
                  (f.message.empty() ? "" : "; " + f.message);
      diagnostics.warn(where + ": " + node_label(asset, n.node) + ": " + f.message);
      n.fit = std::move(f);
      b.nodes.push_back(std::move(n));
      continue;
    }
    std::vector<Sampled>& sampled = samples[i];
    for (size_t k = 0; k < f.outputs.size(); ++k) {
      const gltf::Track& original = f.outputs[k].original(tracks);
      const bool added = f.outputs[k].track < 0;  // a new channel has no keys to meet
      if (!added) n.keys += original.key_count();
      if (f.fell_back) {
        if (!added) n.samples += original.key_count();
        continue;
      }
      total_samples += sampled[k].track.key_count();
      if (!added) {
        NodeResult m;
        measure_keys(original, sampled[k].track, &m);
        n.max_key_miss = std::max(n.max_key_miss, m.max_key_miss);
        n.rms_key_miss = std::max(n.rms_key_miss, m.rms_key_miss);
      }
      n.samples += sampled[k].track.key_count();
      n.max_cubic_deviation = std::max(n.max_cubic_deviation, sampled[k].max_deviation);
      if (k == 0) {
        n.interpolation = gltf::to_string(sampled[k].track.interpolation);
        written_index[i] = static_cast<int>(replacements.size());
      }
      replacements.push_back(std::move(sampled[k].track));
    }
    // A rope writes its chain's channels anew (no keys to meet): its keys are the top's, the unit's tracks.
    if (n.keys == 0)
      for (int t : f.unit.tracks) n.keys += tracks[static_cast<size_t>(t)].key_count();
    if (f.fell_back) {
      n.status = NodeStatus::fell_back;
      diagnostics.warn(where + ": " + node_label(asset, n.node) + ": " + f.message);
    } else if (n.max_key_miss > f.settings.key_tolerance) {
      n.status = NodeStatus::missed_keys;
    } else if (n.interpolation == "CUBICSPLINE" && n.max_cubic_deviation > f.settings.tolerance) {
      n.status = NodeStatus::tolerance_not_met;
    } else if (f.fitted() && f.report.capped) {
      n.status = NodeStatus::capped;
    }
    const bool baked = !f.fell_back && f.fitted();
    if (f.unit.vrm_spring >= 0 && !baked) unbaked_springs.insert(f.unit.vrm_spring);
    if (f.unit.vrm_spring >= 0 && baked) {
      b.baked_springs.insert(f.unit.vrm_spring);
    }
    n.fit = std::move(f);
    b.nodes.push_back(std::move(n));
  }

  // A spring baked in one animation but not in another stays for the viewer: without it the other clip
  // would play the chain rigid.
  for (int s : unbaked_springs)
    if (b.baked_springs.erase(s))
      diagnostics.warn(asset.path + ": " + springs[static_cast<size_t>(s)].where() +
                       ": kept in the extension: its bake failed in one of the animations that move it");
  if (total_samples > limits.max_file_samples)
    fail(Exit::bad_input, asset.path + ": " + std::to_string(total_samples) + " output samples exceed --max-file-samples " +
                              std::to_string(limits.max_file_samples));

  return b;
}

}  // namespace

FileResult bake_file(const std::string& input, const std::string& output, const BakeOptions& options,
                     const Config& config, const Progress& progress, gltf::OutputClaims* claims) {
  const auto start = Clock::now();
  check_output_name(input, output);
  FileResult result;
  result.input = input;
  result.output = output;
  const gltf::Asset asset = gltf::load(input);
  const std::string diagnostics_path = options.diagnostics.empty() ? with_suffix(output, ".loss.exr") : options.diagnostics;
  std::optional<diag::PlaneSpill> spill;
  if (!options.no_diagnostics) spill.emplace(existing_folder(diagnostics_path));
  Baked b = bake_asset(asset, options, config, progress, spill ? &*spill : nullptr);
  result.input_bytes = static_cast<long long>(asset.file_bytes);
  result.input_sha256 = asset.file_sha256;
  result.nodes = std::move(b.nodes);
  const std::vector<gltf::Track>& tracks = b.tracks;
  const std::vector<gltf::Track>& replacements = b.replacements;
  const std::vector<int>& written_index = b.written_index;
  Diagnostics& diagnostics = b.diagnostics;
  // What EXR layers and plot files are named after; a node animated by several animations gets one
  // per animation; a rotation's are <node>_rotation.<term>.
  auto label = [&](const NodeResult& n) {
    const std::string base = b.tracks_per_node[n.node] > 1 ? n.name + "_anim" + std::to_string(n.animation) : n.name;
    return n.path == gltf::Path::rotation && !n.fit.unit.tracks.empty() ? base + "_rotation" : base;
  };

  const fs::path parent = fs::path(output).parent_path();
  if (!parent.empty()) {
    std::error_code ec;
    fs::create_directories(parent, ec);
    if (ec) fail(Exit::io, output + ": cannot create its folder: " + ec.message());
  }
  gltf::WriteOptions wo = write_options(asset, b);
  wo.embed = options.embed;
  wo.keep_original = options.keep_original;
  wo.claims = claims;
  std::string main;  // the output file's bytes
  result.written = gltf::write(asset, replacements, output, wo, &main);
  for (const std::string& p : result.written) result.output_bytes += file_bytes(p);
  result.output_sha256 = sha256_hex(main);
  if (!options.html.empty()) {
    // A .glb output is its own GLB form.
    result.output_glb = gltf::output_format(output) == ".glb" ? std::move(main) : page_glb(asset, replacements, wo);
    result.input_glb = page_glb(asset);
  }

  if (!options.no_diagnostics) {
    std::vector<diag::NodeDiagnostics> nd;
    std::vector<size_t> owner;
    std::string mode, models;
    std::uint64_t seed = 0;
    for (size_t i = 0; i < result.nodes.size(); ++i) {
      const NodeResult& n = result.nodes[i];
      if (!is_physics(n.fit.method) || n.fit.report.waterfall.rows() == 0) continue;
      nd.push_back({label(n), n.node, &n.fit.report, n.fit.model(), to_string(n.status), n.spilled.spill ? &n.spilled : nullptr,
                    deviation_text(n)});
      owner.push_back(i);
      if (mode.empty()) {
        mode = fit::to_string(n.fit.settings.fit.keys);
        seed = n.fit.settings.fit.seed;
      }
      const std::string model = n.fit.model();
      if (("," + models + ",").find("," + model + ",") == std::string::npos) models += (models.empty() ? "" : ",") + model;
    }
    if (!nd.empty()) {
      result.diagnostics = diagnostics_path;
      diag::ExrHeader h{PINNBAKE_VERSION, models, mode, seed, fs::path(input).filename().string()};
      const std::vector<std::string> layers =
          diag::write_loss_exr(result.diagnostics, h, nd, options.html.empty() ? nullptr : &result.losses);
      for (size_t k = 0; k < owner.size(); ++k) result.nodes[owner[k]].layer = layers[k];
    }
  }
  for (NodeResult& n : result.nodes) n.spilled = {};
  spill.reset();  // the spill's space goes back before the next input of a batch

  if (!options.plots.empty()) {  // the page draws its own plots from the glTFs
    std::error_code ec;
    fs::create_directories(options.plots, ec);
    if (ec) fail(Exit::io, options.plots + ": cannot create the plot folder: " + ec.message());
    const std::string stem = fs::path(output).stem().string();
    std::vector<size_t> plotted;
    std::vector<std::string> labels;
    for (size_t i = 0; i < result.nodes.size(); ++i)
      // A rope's outputs are its chain's channels: its plot is the chain's strobe.
      if (written_index[i] >= 0 &&
          (result.nodes[i].fit.method == Method::rope ? result.nodes[i].fit.fitted()
                                                      : result.nodes[i].path == gltf::Path::translation ||
                                                            (result.nodes[i].path == gltf::Path::rotation && result.nodes[i].fit.fitted()))) {
        plotted.push_back(i);
        labels.push_back(label(result.nodes[i]));
      }
    const std::vector<std::string> names = diag::layer_names(labels);  // the EXR's layer names, where both exist
    for (size_t k = 0; k < plotted.size(); ++k) {
      NodeResult& n = result.nodes[plotted[k]];
      const size_t first = static_cast<size_t>(written_index[plotted[k]]);
      std::string svg;
      if (n.fit.method == Method::rope)
        svg = make_strobe(asset, tracks, n,
                          std::vector<gltf::Track>(replacements.begin() + static_cast<std::ptrdiff_t>(first),
                                                   replacements.begin() + static_cast<std::ptrdiff_t>(first + n.fit.outputs.size())));
      else
        svg = make_plot(n, tracks[static_cast<size_t>(n.fit.outputs.front().track)], replacements[first]);
      n.plot = (fs::path(options.plots) / (stem + "." + names[k] + ".svg")).string();
      write_file_atomic(n.plot, svg);
    }
  }

  // Each warning once (several tracks of a node share its settings' warnings).
  std::set<std::string> seen;
  for (std::string& w : diagnostics.warnings)
    if (seen.insert(w).second) result.warnings.push_back(std::move(w));
  result.seconds = seconds_since(start);
  return result;
}

std::string bake_memory(const std::string& bytes, const std::string& name, const BakeOptions& options) {
  const gltf::Asset asset = gltf::load_memory(bytes, name);
  const Baked b = bake_asset(asset, options, Config{}, {});
  return gltf::serialize(asset, b.replacements, "memory.glb", write_options(asset, b)).main;
}

std::vector<std::string> shard_inputs(std::vector<std::string> inputs, const Shard& shard) {
  std::sort(inputs.begin(), inputs.end());
  std::vector<std::string> out;
  for (size_t i = 0; i < inputs.size(); ++i)
    if (static_cast<int>(i % static_cast<size_t>(shard.count)) == shard.index) out.push_back(inputs[i]);
  return out;
}

RunSummary bake_all(const BakeOptions& options, const Progress& progress) {
  if (options.inputs.empty()) fail(Exit::usage, "bake: no input files");
  if (options.output.empty()) fail(Exit::usage, "bake: -o OUT is required");
  if (!kJobsRange.contains(options.jobs))
    fail(Exit::usage, "--jobs: " + std::to_string(options.jobs) + " is out of range " + kJobsRange.text() +
                          " (0: all hardware threads)");
  check_cli_caps(options.cli_settings, options.limits);  // bad CLI values fail before any input is read
  parse_paths(options.paths);

  std::error_code ec;
  const bool to_folder = options.inputs.size() > 1 || fs::is_directory(options.output, ec) ||
                         options.output.back() == '/';
  if (to_folder) {
    if (!options.diagnostics.empty())
      fail(Exit::usage, "--diagnostics PATH names one file: with several inputs the EXRs go beside each output");
    if (!options.html.empty())
      fail(Exit::usage, "--html PATH names one page: with several inputs or an output folder, run `pinnbake view` on each output");
    // Outputs, and their .bin / .report.json / .loss.exr beside them, are named by the input's stem.
    std::set<std::string> stems;
    for (const std::string& in : options.inputs)
      if (!stems.insert(fs::path(in).stem().string()).second)
        fail(Exit::usage, in + ": another input has the stem '" + fs::path(in).stem().string() +
                              "': their outputs in " + options.output + " would overwrite each other");
  }
  if (!options.html.empty()) {
    require_three();  // before any fit: the page could not be written
    if (same_file(options.html, options.output) || same_file(options.html, options.inputs.front()))
      fail(Exit::usage, options.html + ": --html would overwrite the " +
                            (same_file(options.html, options.output) ? "output" : "input"));
  }
  const Config config = options.config.empty() ? Config{} : load_config(options.config);

  RunSummary summary;
  const std::vector<std::string> inputs = shard_inputs(options.inputs, options.shard);
  if (to_folder && !inputs.empty()) {
    fs::create_directories(options.output, ec);
    if (ec) fail(Exit::io, options.output + ": cannot create the output folder: " + ec.message());
  }
  const bool combined = to_folder && !options.report.empty();
  gltf::OutputClaims claims;  // one folder: no input's output replaces another's resource
  for (const std::string& in : inputs) {
    const std::string out = to_folder ? (fs::path(options.output) / fs::path(in).filename()).string() : options.output;
    FileResult r;
    auto failed = [&](Exit code, const std::string& message) {
      r = FileResult{};
      r.input = in;
      r.output = out;
      r.error = code;
      r.error_message = message;
    };
    try {
      r = bake_file(in, out, options, config, progress, to_folder ? &claims : nullptr);
    } catch (const Error& e) {
      failed(e.code(), e.what());
    } catch (const std::exception& e) {
      failed(Exit::internal, in + ": internal error: " + e.what());
    }
    if (r.error == Exit::usage && !to_folder) throw Error(r.error, r.error_message);
    if (!combined) {
      r.report = options.report.empty() || to_folder ? with_suffix(out, ".report.json") : options.report;
      if (r.error == Exit::ok) write_report(r.report, {r});
      else r.report.clear();
    }
    if (!options.html.empty() && r.error == Exit::ok) {
      try {
        write_page(bake_page_sources(r), options.html, options.limits.html_embed_bytes);
        r.page = options.html;
      } catch (const Error& e) {
        r.error = e.code();
        r.error_message = e.what();
      }
    }
    if (r.error != Exit::ok && summary.exit == Exit::ok) summary.exit = r.error;
    summary.files.push_back(std::move(r));
  }
  if (combined) {
    summary.report = options.report;
    write_report(summary.report, summary.files);
  }
  if (summary.exit == Exit::ok && options.strict)
    for (const FileResult& f : summary.files)
      for (const NodeResult& n : f.nodes)
        if (strict_failure(n.status)) summary.exit = Exit::strict;
  return summary;
}

}  // namespace pinnbake::bake
