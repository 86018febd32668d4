// The input checks' cost (gltf/schema.h) beside the loader's own JSON parse, which they follow: on the
// largest sample asset (InterpolationTest.gltf, from ../shared/assets) with the whole load for scale, and
// on synthetic documents of 1,000 to 100,000 nodes, accessors and bufferViews (cost linear in the size).
//
//   build/bench/load_bench
#include <benchmark/benchmark.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "gltf/load.h"
#include "gltf/schema.h"

namespace {

using namespace pinnbake;
namespace fs = std::filesystem;
using nlohmann::json;

const fs::path kAsset = fs::path(PINNBAKE_TESTDATA_DIR) / "../../shared/assets/InterpolationTest/InterpolationTest.gltf";

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// n nodes (one child each, TRS), n accessors and n bufferViews over one buffer.
std::string synthetic(int n) {
  json d = {{"asset", {{"version", "2.0"}}}, {"buffers", {{{"byteLength", 12 * n}}}}};
  for (int i = 0; i < n; ++i) {
    d["nodes"].push_back({{"name", "n" + std::to_string(i)}, {"translation", {1, 2, 3}}, {"rotation", {0, 0, 0, 1}}});
    if (i + 1 < n) d["nodes"][i]["children"] = {i + 1};
    d["bufferViews"].push_back({{"buffer", 0}, {"byteOffset", 12 * i}, {"byteLength", 12}});
    d["accessors"].push_back({{"bufferView", i}, {"componentType", 5126}, {"count", 1}, {"type", "VEC3"}, {"min", {0, 0, 0}}, {"max", {1, 1, 1}}});
  }
  return d.dump();
}

const std::string& text(int n) {
  static std::map<int, std::string> texts;
  auto it = texts.find(n);
  if (it == texts.end()) it = texts.emplace(n, n == 0 ? slurp(kAsset) : synthetic(n)).first;
  return it->second;
}

void Parse(benchmark::State& state) {
  const std::string& t = text(static_cast<int>(state.range(0)));
  for (auto _ : state) benchmark::DoNotOptimize(json::parse(t));
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations() * t.size()));
}

void Schema(benchmark::State& state) {
  const json doc = json::parse(text(static_cast<int>(state.range(0))));
  if (!gltf::check_schema(doc).empty()) state.SkipWithError("the document has findings");
  for (auto _ : state) benchmark::DoNotOptimize(gltf::check_schema(doc));
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations() * text(static_cast<int>(state.range(0))).size()));
}

void Load(benchmark::State& state) {
  if (!fs::exists(kAsset)) return state.SkipWithError("no ../shared/assets");
  for (auto _ : state) benchmark::DoNotOptimize(gltf::load(kAsset.string()));
}

}  // namespace

// Argument 0: the sample asset; otherwise the synthetic document's object count.
BENCHMARK(Parse)->ArgName("n")->Arg(0)->Arg(1000)->Arg(10000)->Arg(100000)->Unit(benchmark::kMicrosecond);
BENCHMARK(Schema)->ArgName("n")->Arg(0)->Arg(1000)->Arg(10000)->Arg(100000)->Unit(benchmark::kMicrosecond);
BENCHMARK(Load)->Unit(benchmark::kMicrosecond);

BENCHMARK_MAIN();
