// libFuzzer target (CMake -DPINNBAKE_FUZZ=ON, clang): one input's bytes through the whole bake in memory,
// load -> validate -> extract -> select -> settings (node extras) -> fit -> sample -> write. A pinnbake
// Error is a clean refusal and fine; anything else (a crash, a sanitizer report, another exception,
// a timeout or an out-of-memory) is a bug. Run by tools/fuzz.sh; every crash becomes a regression test.
#include <cstddef>
#include <cstdint>
#include <string>

#include "bake/bake.h"
#include "core/error.h"

namespace {

// Small networks and budgets so that an iteration costs milliseconds; the input's node extras still
// parse and are capped. Odd sizes bake cubic output, even ones linear.
pinnbake::bake::BakeOptions options(bool cubic) {
  pinnbake::bake::BakeOptions o;
  o.paths = {"all"};
  o.jobs = 1;
  // Cubic refinement of a wild curve runs to the sample budget, at a hundred times the release build's
  // cost under the sanitizers: these keep every input within seconds.
  o.limits.max_samples = 4000;
  o.limits.max_file_samples = 25000;
  o.limits.max_width = 8;
  o.limits.max_layers = 2;
  o.limits.max_iterations = 20;
  o.limits.fit_seconds = 1;
  o.limits.max_chain_seconds = 20;  // a chain's integration grows with its clip, whatever the budget
  o.limits.max_rope_windows = 100;
  o.cli_settings = {{"width", 4}, {"hidden-layers", 1}, {"lbfgs-iterations", 10}, {"collocation", 16}};
  if (cubic) o.cli_settings["output"] = "cubic";
  return o;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const pinnbake::bake::BakeOptions linear = options(false), cubic = options(true);
  try {
    pinnbake::bake::bake_memory(std::string(reinterpret_cast<const char*>(data), size), "fuzz.gltf",
                                size % 2 ? cubic : linear);
  } catch (const pinnbake::Error&) {
  }
  return 0;
}
