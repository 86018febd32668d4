// Writes the scale bench's inputs (bench/scale.sh): springs_gen FILE.gltf N writes one file with N spring
// nodes (bench/springs256.h, node n as in the 256-node file); springs_gen --batch DIR N writes N files
// DIR/s0000.gltf ... with one spring each (node n of the same family), for the batch bake.
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "springs256.h"

int main(int argc, char** argv) {
  namespace fs = std::filesystem;
  const bool batch = argc == 4 && std::string(argv[1]) == "--batch";
  if (argc != 3 && !batch) {
    std::fprintf(stderr, "usage: springs_gen FILE.gltf N | springs_gen --batch DIR N\n");
    return 1;
  }
  const int n = std::atoi(argv[batch ? 3 : 2]);
  if (n < 1) {
    std::fprintf(stderr, "springs_gen: N must be a positive count\n");
    return 1;
  }
  if (!batch) {
    const fs::path file(argv[1]);
    pinnbake::bench::write_springs(file, n, file.stem().string() + ".bin");
    return 0;
  }
  const fs::path dir(argv[2]);
  fs::create_directories(dir);
  for (int i = 0; i < n; ++i) {
    char stem[32];
    std::snprintf(stem, sizeof stem, "s%04d", i);
    pinnbake::bench::write_springs(dir / (std::string(stem) + ".gltf"), 1, std::string(stem) + ".bin");
  }
  return 0;
}
