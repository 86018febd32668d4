#!/usr/bin/env bash
# Idempotent set-up for a fresh Debian 12 machine. Two purposes:
#   --runtime  the Debian packages that build the pinnbake CLI (README command 1, the demo)
#   --tests    (default) those, plus GoogleTest, Google Benchmark, Node.js and the npm packages the
#              conformance tests use (installed into BUILD_DIR/js, pinned in tests/js/package-lock.json)
#   --bench    what --tests installs, plus the PyTorch peers' Debian packages (python3-torch, python3-scipy,
#              python3-numpy for /usr/bin/python3): bench/peer.sh and build/bench/train_bench's peer column
# Usage: cmake/setup.sh [--runtime | --tests | --bench] [BUILD_DIR]   (default: --tests build)
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
purpose=tests
case "${1:-}" in
  --runtime) purpose=runtime; shift ;;
  --tests) shift ;;
  --bench) purpose=bench; shift ;;
  -*) echo "usage: cmake/setup.sh [--runtime | --tests | --bench] [BUILD_DIR]" >&2; exit 1 ;;
esac
build=${1:-$here/build}

packages=(build-essential cmake pkg-config libtinygltf-dev libeigen3-dev nlohmann-json3-dev libopenexr-dev
          libcli11-dev libssl-dev libstb-dev zlib1g-dev)
# slurm-wlm and munge: the tests' own Slurm cluster (tests/slurm/run_shards.sh); clang and libFuzzer: the
# fuzz target (tools/fuzz.sh); chromium: the HTML page's browser test (tests/js/page.test.mjs, headless).
# libpng-dev: the tests decode the PNGs with libpng, independently of pinnbake's encoder; openexr: its
# exrheader and exrinfo read the diagnostics EXRs in the tests, independently of pinnbake's OpenEXRCore.
# blender and python3-numpy: Blender plays the baked files (tests/blender/playback.py); its glTF importer
# needs numpy, which Debian's blender package does not depend on.
[ "$purpose" != runtime ] && packages+=(libgtest-dev libbenchmark-dev libpng-dev openexr nodejs npm slurm-wlm munge clang libclang-rt-14-dev chromium
                                       blender python3-numpy)
[ "$purpose" = bench ] && packages+=(python3-torch python3-scipy python3-numpy)
missing=()
for p in "${packages[@]}"; do
  # nodejs may come from another repository with npm inside it: accept any installed node + npm.
  if [ "$p" = npm ] && command -v npm >/dev/null 2>&1; then continue; fi
  if [ "$p" = nodejs ] && command -v node >/dev/null 2>&1; then continue; fi
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed' || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  echo "setup: installing ${missing[*]}" >&2
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >&2
fi
[ "$purpose" = runtime ] && exit 0

mkdir -p "$build/js"
cp "$here/tests/js/package.json" "$build/js/package.json"
[ -f "$here/tests/js/package-lock.json" ] && cp "$here/tests/js/package-lock.json" "$build/js/package-lock.json"
if [ ! -d "$build/js/node_modules/gltf-validator" ] || [ ! -d "$build/js/node_modules/three" ] || [ ! -d "$build/js/node_modules/@pixiv/three-vrm" ]; then
  echo "setup: installing gltf-validator, three and @pixiv/three-vrm into $build/js" >&2
  (cd "$build/js" && npm install --no-audit --no-fund --loglevel=error >&2)
fi
