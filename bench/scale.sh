#!/bin/sh
# peak RSS and nodes/s of a 1k- and a 10k-node file and of a 1,000-file batch, each
# fit short (--lbfgs-iterations, default 20) so that the bake's own memory, not the fits, is measured.
# Inputs are generated into a scratch folder (never committed) by build/bench/springs_gen.
#   bench/scale.sh [--pinnbake BIN] [--iterations N] [--jobs J] [--only 1k|10k|batch]
set -eu
bin=build/pinnbake
gen=build/bench/springs_gen
iterations=20
jobs=2
only=""
while [ $# -gt 0 ]; do
  case "$1" in
    --pinnbake) bin=$2; shift 2 ;;
    --iterations) iterations=$2; shift 2 ;;
    --jobs) jobs=$2; shift 2 ;;
    --only) only=$2; shift 2 ;;
    *) echo "usage: bench/scale.sh [--pinnbake BIN] [--iterations N] [--jobs J] [--only 1k|10k|batch]" >&2; exit 1 ;;
  esac
done
scratch=${SCALE_DIR:-/tmp/pinnbake_scale}
mkdir -p "$scratch"
[ -f "$scratch/n1000.gltf" ] || "$gen" "$scratch/n1000.gltf" 1000
[ -f "$scratch/n10000.gltf" ] || "$gen" "$scratch/n10000.gltf" 10000
[ -d "$scratch/batch" ] || "$gen" --batch "$scratch/batch" 1000

# One row: label, units baked, then the bake's arguments; prints wall s, units/s, peak RSS MB, CPU s.
run() {
  label=$1; units=$2; shift 2
  rm -rf "$scratch/out"
  /usr/bin/time -f "%e %M %U %S" -o "$scratch/time.txt" "$bin" bake -q --jobs "$jobs" \
    --lbfgs-iterations "$iterations" "$@" >/dev/null 2>"$scratch/stderr.txt" || {
    echo "$label: bake failed:" >&2; cat "$scratch/stderr.txt" >&2; exit 1; }
  read -r wall rss user sys < "$scratch/time.txt"
  awk -v l="$label" -v u="$units" -v w="$wall" -v r="$rss" -v us="$user" -v sy="$sys" 'BEGIN {
    printf "| %s | %d | %.1f s | %.0f | %.0f MB | %.1f s |\n", l, u, w, u / w, r / 1024, us + sy }'
  sha=$(cd "$scratch/out" && find . -type f ! -name '*.report.json' | sort | xargs sha256sum | sha256sum | cut -c1-16)
  echo "  outputs (reports aside) sha256: $sha" >&2
}

echo "| bake | nodes | wall | nodes / s | peak RSS | CPU (user + sys) |"
echo "|---|---|---|---|---|---|"
[ -z "$only" ] || [ "$only" = 1k ] && run "1,000-node file" 1000 "$scratch/n1000.gltf" -o "$scratch/out/n1000.glb"
[ -z "$only" ] || [ "$only" = 10k ] && run "10,000-node file" 10000 "$scratch/n10000.gltf" -o "$scratch/out/n10000.glb"
[ -z "$only" ] || [ "$only" = batch ] && run "1,000 files of 1 node" 1000 "$scratch"/batch/*.gltf -o "$scratch/out/"
exit 0
