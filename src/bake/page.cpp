#include "bake/page.h"

#include <filesystem>
#include <map>

#include "bake/report.h"
#include "core/error.h"
#include "core/fs.h"
#include "diag/exr.h"
#include "diag/report_fields.h"
#include "gltf/load.h"
#include "gltf/write.h"

namespace pinnbake::bake {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

bool exists(const std::string& p) {
  std::error_code ec;
  return !p.empty() && fs::is_regular_file(p, ec);
}

// A path a report names, as written (relative to where the bake ran), else the same file name beside the
// report: a bake folder copied elsewhere (a CI artifact) still finds its files. "" when neither exists.
std::string beside(const json& value, const std::string& report) {
  if (!value.is_string()) return "";
  const std::string p = value.get<std::string>();
  if (exists(p)) return p;
  const std::string near = (fs::path(report).parent_path() / fs::path(p).filename()).string();
  return exists(near) ? near : "";
}

json read_json(const std::string& path) {
  try {
    return json::parse(read_file(path));
  } catch (const json::exception& e) {
    fail(Exit::bad_input, path + ": not a pinnbake report (" + e.what() + ")");
  }
}

// The report's entry for `s.baked` and what it names: the original (unless given), the EXR.
void read_report(const std::string& rpath, PageSources& s) {
  const json r = read_json(rpath);
  if (!r.is_object() || !r.contains(field::kFiles) || !r[field::kFiles].is_array())
    fail(Exit::bad_input, rpath + ": not a pinnbake report (no \"files\" list)");
  // The entry of this output; a combined report of a batch has one per input.
  const json* entry = nullptr;
  for (const json& f : r[field::kFiles]) {
    const json* out = f.is_object() && f.contains(field::kOutput) && f[field::kOutput].is_object() ? &f[field::kOutput] : nullptr;
    if (out && out->contains(field::kPath) && (*out)[field::kPath].is_string() &&
        (same_file((*out)[field::kPath].get<std::string>(), s.baked) || beside((*out)[field::kPath], rpath) == s.baked))
      entry = &f;
  }
  if (!entry && r[field::kFiles].size() == 1) entry = &r[field::kFiles][0];
  if (!entry) fail(Exit::bad_input, rpath + ": no entry for " + s.baked);
  s.file = *entry;
  if (!s.file.contains(field::kNodes) || !s.file[field::kNodes].is_array()) fail(Exit::bad_input, rpath + ": files[].nodes is not a list");
  if (s.original.empty() && s.file.contains(field::kInput) && s.file[field::kInput].is_object())
    s.original = beside(s.file[field::kInput].value(field::kPath, json()), rpath);
  s.diagnostics = beside(s.file.value(field::kDiagnostics, json()), rpath);
}

}  // namespace

void require_three() {
  if (diag::three_modules().empty())
    fail(Exit::usage, "this pinnbake was built without three.js, which --html and view embed: run cmake/setup.sh (npm "
                      "package three into BUILD/js), re-run cmake and rebuild");
}

PageSources bake_page_sources(FileResult& r) {
  PageSources s;
  s.baked = r.output;
  s.original = r.input;
  s.baked_glb = std::move(r.output_glb);
  s.original_glb = std::move(r.input_glb);
  s.file = file_json(r);
  s.diagnostics = r.diagnostics;
  s.losses = std::move(r.losses);
  return s;
}

PageSources view_page_sources(const std::string& baked, const std::string& original, const std::string& report) {
  if (!exists(baked)) fail(Exit::bad_input, baked + ": no such file");
  if (!original.empty() && !exists(original)) fail(Exit::bad_input, original + ": no such file");
  PageSources s;
  s.baked = baked;
  s.original = original;
  std::string rpath = report;
  if (rpath.empty()) {
    const std::string guess = fs::path(baked).replace_extension("").string() + ".report.json";
    if (exists(guess)) rpath = guess;
  } else if (!exists(rpath)) {
    fail(Exit::bad_input, rpath + ": no such file");
  }
  s.file = {{field::kNodes, json::array()}};
  if (!rpath.empty()) read_report(rpath, s);
  s.baked_glb = page_glb(gltf::load(s.baked));
  if (!s.original.empty()) s.original_glb = page_glb(gltf::load(s.original));
  if (!s.diagnostics.empty()) s.losses = diag::read_loss_layers(s.diagnostics);
  return s;
}

std::string page_glb(const gltf::Asset& asset, const std::vector<gltf::Track>& replacements, const gltf::WriteOptions& options) {
  return gltf::serialize(asset, replacements, "page.glb", options).main;
}

diag::PageModel page_model(const std::string& gltf_path, const std::string& glb, const std::string& page_path,
                           long long embed_bytes, const std::string& role, PageFile& copy) {
  diag::PageModel m;
  copy = {};
  m.label = fs::path(gltf_path).filename().string();
  if (static_cast<long long>(glb.size()) <= embed_bytes) {
    m.glb = glb;
    return m;
  }
  std::error_code ec;
  const fs::path page_dir = fs::absolute(page_path, ec).parent_path();
  const fs::path gltf_dir = fs::absolute(gltf_path, ec).parent_path();
  if (fs::equivalent(page_dir, gltf_dir, ec)) {
    m.link = fs::path(gltf_path).filename().generic_string();
    return m;
  }
  // Elsewhere: a relative link would reach out of the page's folder (which a server rooted there, or a
  // copied folder, does not have), and a .gltf's resources with it. Its one-file form goes beside the page.
  const std::string name = fs::path(page_path).stem().string() + "." + role + ".glb";
  copy = {(fs::path(page_path).parent_path() / name).string(), glb};
  m.link = name;
  return m;
}

long long write_page(const PageSources& s, const std::string& page_path, long long embed_bytes) {
  require_three();
  diag::Page page;
  page.title = fs::path(s.baked).filename().string();
  std::vector<PageFile> copies(2);
  page.baked = page_model(s.baked, s.baked_glb, page_path, embed_bytes, "baked", copies[0]);
  if (!s.original.empty()) page.original = page_model(s.original, s.original_glb, page_path, embed_bytes, "original", copies[1]);
  for (const PageFile& c : copies)
    for (const std::string& input : {s.baked, s.original})
      if (!c.path.empty() && !input.empty() && same_file(c.path, input))
        fail(Exit::bad_input, c.path + ": the page's copy would overwrite the input " + input + ": write the page elsewhere");
  page.file = s.file;
  std::map<std::string, const diag::LayerLosses*> layers;  // EXR layer name -> its losses
  for (const diag::LayerLosses& l : s.losses) layers[l.layer] = &l;
  const json& nodes = page.file[field::kNodes];
  for (std::size_t i = 0; i < nodes.size(); ++i) {
    diag::PageNode n;
    const json layer = nodes[i].is_object() ? nodes[i].value(field::kLayer, json()) : json();
    if (layer.is_string() && layers.count(layer.get<std::string>())) n.losses = diag::losses_json(*layers[layer.get<std::string>()]);
    page.nodes.push_back(std::move(n));
  }
  const std::string html = diag::html_page(page);
  const fs::path parent = fs::path(page_path).parent_path();
  if (!parent.empty()) {
    std::error_code ec;
    fs::create_directories(parent, ec);
    if (ec) fail(Exit::io, page_path + ": cannot create its folder: " + ec.message());
  }
  // The files the page links first: a reader never finds a page whose links are missing.
  for (const PageFile& c : copies)
    if (!c.path.empty()) write_file_atomic(c.path, c.bytes);
  write_file_atomic(page_path, html);
  return static_cast<long long>(html.size());
}

}  // namespace pinnbake::bake
