// Writes the one-property mutations of glTF files (tools/mutations.h) as self-contained files, the seeds
// that tools/fuzz.sh adds to the fuzzer's corpus. Usage: pinnbake_mutations OUT_DIR FILE...
// Each FILE gives OUT_DIR/<stem>.m<N>.gltf (or .glb), N counting its mutations; prints how many it wrote,
// and with --list first each file written and its mutation.
#include <filesystem>
#include <fstream>
#include <iostream>

#include "mutations.h"

int main(int argc, char** argv) {
  namespace fs = std::filesystem;
  const bool list = argc > 1 && std::string(argv[1]) == "--list";
  if (argc < 3 + list) {
    std::cerr << "usage: pinnbake_mutations [--list] OUT_DIR FILE...\n";
    return 1;
  }
  const fs::path out = argv[1 + list];
  fs::create_directories(out);
  std::size_t written = 0;
  for (int i = 2 + list; i < argc; ++i) {
    const fs::path file = argv[i];
    try {
      const pinnbake::mutations::Source src = pinnbake::mutations::read_source(file);
      const auto all = pinnbake::mutations::of(src.doc);
      for (std::size_t n = 0; n < all.size(); ++n) {
        const std::string name = file.stem().string() + ".m" + std::to_string(n) + (src.glb ? ".glb" : ".gltf");
        if (list) std::cout << name << "\t" << all[n].name << "\n";
        std::ofstream f(out / name, std::ios::binary);
        f << pinnbake::mutations::bytes(src, all[n].doc);
        ++written;
      }
    } catch (const std::exception& e) {  // not JSON, a missing .bin: nothing to mutate
      std::cerr << file.string() << ": skipped: " << e.what() << "\n";
    }
  }
  std::cout << written << " mutations\n";
  return 0;
}
