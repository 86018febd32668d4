#!/usr/bin/env bash
# Runs the libFuzzer target for a bounded time, seeded from testdata/ and ../shared/assets (glTF and GLB
# files up to 1 MiB) and their one-property mutations (tools/mutations.h, written by pinnbake_mutations).
# Usage: tools/fuzz.sh BUILD_DIR [SECONDS]   (default 120; CI runs the default)
# Build first: cmake -S . -B build-fuzz -DCMAKE_CXX_COMPILER=clang++ -DPINNBAKE_FUZZ=ON \
#   -DPINNBAKE_TESTS=OFF -DPINNBAKE_BENCH=OFF && cmake --build build-fuzz -j2 --target pinnbake_fuzz pinnbake_mutations
# The corpus grows in BUILD_DIR/fuzz-corpus between runs; a crash leaves BUILD_DIR/fuzz-crash-* and fails.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
build=$(cd "$1" && pwd)
seconds=${2:-120}
corpus=$build/fuzz-corpus
mkdir -p "$corpus"
assets=${PINNBAKE_ASSETS_DIR:-$here/../shared/assets}
seeds=()
for dir in "$here/testdata" "$assets"; do
  [ -d "$dir" ] || continue
  while IFS= read -r -d '' f; do seeds+=("$f"); done < <(find "$dir" -type f \( -name '*.gltf' -o -name '*.glb' \) -size -1024k -print0)
done
for f in "${seeds[@]}"; do cp "$f" "$corpus/seed-$(sha256sum "$f" | cut -c1-16)"; done
# Self-contained (buffers inlined), named <stem>.m<N>: a later run writes the same names again.
"$build/pinnbake_mutations" "$corpus" "${seeds[@]}" 2>/dev/null
# -timeout: a hang, not a slow input. Under the sanitizers and coverage one input of long rotation tracks
# (25,000 samples, the harness's file cap) takes seconds, several times as long on a loaded CI machine:
# a tighter timeout reports it as a crash.
ASAN_OPTIONS=detect_leaks=1:allocator_may_return_null=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
  "$build/pinnbake_fuzz" -max_total_time="$seconds" -timeout=90 -rss_limit_mb=2560 -max_len=1048576 \
  -print_final_stats=1 -artifact_prefix="$build/fuzz-crash-" "$corpus"
