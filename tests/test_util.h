// Shared helpers for the tests: paths, temp folders, running the CLI, and the two independent
// conformance oracles (the Khronos glTF-Validator and three.js), both run through Node.js.
#pragma once

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include "core/error.h"

namespace pinnbake::test {

// A file's bytes, "" when it cannot be read (a missing output then fails the comparison, not the test run).
std::string slurp(const std::filesystem::path& p);
std::filesystem::path testdata(const std::string& name);  // PINNBAKE_TESTDATA_DIR / name
std::filesystem::path assets_dir();                       // ../shared/assets (may not exist)
bool have_assets();                                       // false: the test should GTEST_SKIP() with a message

// A fresh empty folder under the system temp dir, removed when the object dies.
struct TempDir {
  TempDir();
  ~TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  std::filesystem::path path;
  std::filesystem::path operator/(const std::string& name) const { return path / name; }
};

struct RunResult {
  int exit_code = -1;
  std::string out;  // stdout
  std::string err;  // stderr
};
// Runs a command line through /bin/sh with stdin from /dev/null, capturing stdout and stderr.
RunResult run(const std::string& command_line);
// Runs the pinnbake CLI with the given arguments (already shell-quoted where needed).
RunResult pinnbake(const std::string& args);
std::string quote(const std::string& s);  // shell single-quote

// Khronos glTF-Validator on a file (external resources resolved). Counts per severity and the issue codes.
struct ValidatorReport {
  int errors = -1, warnings = -1, infos = -1, hints = -1;
  std::vector<std::string> error_codes, warning_codes;
  std::string raw;  // the JSON report, for failure messages
};
ValidatorReport validate_with_khronos(const std::filesystem::path& file);
bool have_node_tools();  // node and the npm packages in PINNBAKE_JS_DIR

// Under CI=true (.ci/run), where cmake/setup.sh installed every tool and ../shared/assets is beside the
// checkout, a test never skips for want of them: it fails, naming what is missing.
inline bool in_ci() {
  const char* ci = std::getenv("CI");
  return ci && std::string(ci) == "true";
}
#define PINNBAKE_SKIP_UNLESS(condition, message)                                   \
  if (!(condition)) {                                                              \
    if (::pinnbake::test::in_ci()) {                                               \
      GTEST_FAIL() << message << " (required under CI=true: run cmake/setup.sh)"; \
    } else {                                                                       \
      GTEST_SKIP() << message;                                                     \
    }                                                                              \
  }

// Guards a check that needs node and the npm packages: true when they are there. Otherwise the check can
// never pass silently: in CI (CI=true, which has them) the test fails, locally it is marked skipped
// (GTEST_SKIP) and the caller leaves only that check out.
inline bool node_tools(const std::string& check) {
  if (have_node_tools()) return true;
  if (in_ci()) {
    ADD_FAILURE() << "node or its modules missing in CI (run cmake/setup.sh): cannot run " << check;
  } else {
    [&] { GTEST_SKIP() << "node or its modules missing: " << check << " skipped (run cmake/setup.sh)"; }();
  }
  return false;
}

// The message of the pinnbake::Error that f() throws; the test fails when it throws none or another code.
template <class F>
std::string error_message(F&& f, Exit code) {
  try {
    f();
  } catch (const Error& e) {
    EXPECT_EQ(static_cast<int>(e.code()), static_cast<int>(code)) << e.what();
    return e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "not a pinnbake::Error: " << e.what();
    return "";
  }
  ADD_FAILURE() << "no pinnbake::Error thrown";
  return "";
}

}  // namespace pinnbake::test
