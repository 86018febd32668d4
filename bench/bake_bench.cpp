// The baker at scale: one file with 256 spring nodes (5 position keys over 1.5 periods each, a spread of
// frequencies), baked with the defaults (spring, exact keys, EXR diagnostics, report) at --jobs 1 and 2.
// Counters: nodes per second (wall time, the number a pipeline sees) and the speed-up of --jobs 2.
//
//   build/bench/bake_bench
#include <benchmark/benchmark.h>

#include <chrono>
#include <filesystem>

#include "bake/bake.h"
#include "springs256.h"

namespace {

using namespace pinnbake;
namespace fs = std::filesystem;

constexpr int kNodes = bench::kSprings;

fs::path make_asset() {
  const fs::path dir = fs::temp_directory_path() / "pinnbake_bake_bench";
  fs::create_directories(dir);
  const fs::path file = dir / "springs256.gltf";
  bench::write_springs(file, kNodes, "springs256.bin");
  return file;
}

void BakeSprings(benchmark::State& state) {
  static const fs::path input = make_asset();
  static double jobs1_seconds = 0;
  bake::BakeOptions o;
  o.inputs = {input.string()};
  o.output = (input.parent_path() / ("out" + std::to_string(state.range(0)) + ".glb")).string();
  o.jobs = static_cast<int>(state.range(0));
  o.quiet = true;
  double seconds = 0;
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    const bake::RunSummary s = bake::bake_all(o);
    seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (s.exit != Exit::ok || s.files[0].nodes.size() != kNodes) state.SkipWithError("bake failed");
    state.SetIterationTime(seconds);
  }
  if (state.range(0) == 1) jobs1_seconds = seconds;
  state.counters["nodes_per_s"] = kNodes / seconds;
  state.counters["ms_per_node"] = 1e3 * seconds / kNodes;
  if (state.range(0) > 1 && jobs1_seconds > 0) state.counters["speedup"] = jobs1_seconds / seconds;
}
BENCHMARK(BakeSprings)->ArgName("jobs")->Arg(1)->Arg(2)->Iterations(1)->UseManualTime()->Unit(benchmark::kSecond);

}  // namespace

BENCHMARK_MAIN();
