#include "test_util.h"

#include <nlohmann/json.hpp>

#include <array>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <random>
#include <sstream>
#include <sys/wait.h>
#include <unistd.h>

namespace fs = std::filesystem;

namespace pinnbake::test {

fs::path testdata(const std::string& name) { return fs::path(PINNBAKE_TESTDATA_DIR) / name; }
// PINNBAKE_ASSETS_DIR in the environment wins (a checkout elsewhere), then the configured ../shared/assets.
fs::path assets_dir() {
  if (const char* env = std::getenv("PINNBAKE_ASSETS_DIR"); env && *env) return fs::path(env);
  return fs::path(PINNBAKE_ASSETS_DIR);
}
bool have_assets() { return fs::is_directory(assets_dir()); }

TempDir::TempDir() {
  std::random_device rd;
  for (int attempt = 0;; ++attempt) {
    path = fs::temp_directory_path() / ("pinnbake-test-" + std::to_string(::getpid()) + "-" + std::to_string(rd()));
    if (fs::create_directory(path)) break;
    if (attempt > 100) throw std::runtime_error("cannot create temp dir");
  }
}
TempDir::~TempDir() {
  std::error_code ec;
  fs::remove_all(path, ec);
}

std::string quote(const std::string& s) {
  std::string q = "'";
  for (char c : s) {
    if (c == '\'') q += "'\\''";
    else q += c;
  }
  return q + "'";
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

RunResult run(const std::string& command_line) {
  TempDir tmp;
  const auto out = tmp / "out", err = tmp / "err";
  const std::string cmd = "(" + command_line + ") </dev/null >" + quote(out.string()) + " 2>" + quote(err.string());
  const int status = std::system(cmd.c_str());
  RunResult r;
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + (WIFSIGNALED(status) ? WTERMSIG(status) : 0);
  r.out = slurp(out);
  r.err = slurp(err);
  return r;
}

RunResult pinnbake(const std::string& args) { return run(quote(PINNBAKE_EXE) + " " + args); }

bool have_node_tools() {
  return std::system("command -v node >/dev/null 2>&1") == 0 &&
         fs::is_directory(fs::path(PINNBAKE_JS_DIR) / "node_modules" / "gltf-validator") &&
         fs::is_directory(fs::path(PINNBAKE_JS_DIR) / "node_modules" / "three");
}

ValidatorReport validate_with_khronos(const fs::path& file) {
  ValidatorReport rep;
  const auto script = fs::path(PINNBAKE_JS_SCRIPTS) / "validate.mjs";
  const RunResult r = run("PINNBAKE_JS_DIR=" + quote(PINNBAKE_JS_DIR) + " node " + quote(script.string()) + " " +
                          quote(fs::absolute(file).string()));
  rep.raw = r.out + r.err;
  if (r.exit_code != 0) return rep;
  const auto j = nlohmann::json::parse(r.out, nullptr, false);
  if (j.is_discarded()) return rep;
  const auto& issues = j["issues"];
  rep.errors = issues.value("numErrors", -1);
  rep.warnings = issues.value("numWarnings", -1);
  rep.infos = issues.value("numInfos", -1);
  rep.hints = issues.value("numHints", -1);
  for (const auto& m : issues["messages"]) {
    const int severity = m.value("severity", -1);
    if (severity == 0) rep.error_codes.push_back(m.value("code", ""));
    if (severity == 1) rep.warning_codes.push_back(m.value("code", ""));
  }
  return rep;
}

}  // namespace pinnbake::test
