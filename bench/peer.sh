#!/usr/bin/env bash
# Side-by-side benchmark against a PyTorch peer (the thesis's PINN as a script, given by --peer PATH or
# PINNBAKE_PEER) on
# the thesis's appendix A: x0 = (3, 5, 0) m, v0 = (5, 3, 0) m/s, omega = 1 rad/s, T = 3 s. Both sides run in
# this one invocation, alternating, so they share the machine's load.
#
#   peer:     L-BFGS float64, 100 collocation points, 1 thread (its best recipe, README of the peer):
#             training seconds until the max position error over 300 times in [0, 3] s first is <= 1e-3 m
#   pinnbake: the whole process `pinnbake bake testdata/spring_appendix_a.glb -o a.glb --jobs 1` as a user
#             runs it (start, load, fit, sample, write, EXR, report), wall time; its written curve is
#             checked against the same 300 times and must be within 1e-3 m. Twice per run: again over the
#             outputs of the run before (a re-bake: the unchanged glTF and EXR are kept, core/fs.h), and
#             to a new output path (the first bake of an input)
#
# Also: `pinnbake --version` (process start), the fit's own seconds (report) and the rest, page faults and
# CPU time per process (getrusage of the children). With --before OLD_PINNBAKE a second binary runs
# interleaved with the first, for before/after tables measured in the same run.
#
# Not part of CI: it needs Debian's python3-torch and python3-numpy (apt-get install python3-torch
# python3-numpy); it installs nothing. Figures are medians; the machine is shared, so run it when quiet.
#
# Usage: bench/peer.sh [--pinnbake BIN] [--before BIN] [--runs N] [--peer-runs N] [--peer PATH]
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
pinnbake=$here/build/pinnbake
before=""
runs=21
peer_runs=3
peer=${PINNBAKE_PEER:-}
while [ $# -gt 0 ]; do
  case "$1" in
    --pinnbake) pinnbake=$2; shift 2 ;;
    --before) before=$2; shift 2 ;;
    --runs) runs=$2; shift 2 ;;
    --peer-runs) peer_runs=$2; shift 2 ;;
    --peer) peer=$2; shift 2 ;;
    *) echo "usage: bench/peer.sh [--pinnbake BIN] [--before BIN] [--runs N] [--peer-runs N] [--peer PATH]" >&2; exit 1 ;;
  esac
done
python=/usr/bin/python3
"$python" -c 'import torch, numpy' 2>/dev/null ||
  { echo "bench/peer.sh: needs Debian's python3-torch and python3-numpy (apt-get install python3-torch python3-numpy)" >&2; exit 1; }
[ -f "$peer" ] || { echo "bench/peer.sh: no peer at $peer (--peer PATH)" >&2; exit 1; }
[ -x "$pinnbake" ] || { echo "bench/peer.sh: no pinnbake at $pinnbake (build it, or --pinnbake BIN)" >&2; exit 1; }

exec "$python" - "$pinnbake" "$before" "$runs" "$peer_runs" "$peer" "$here/testdata/spring_appendix_a.glb" <<'EOF'
import json, os, resource, statistics, struct, subprocess, sys, tempfile, time
import numpy as np

pinnbake, before, runs, peer_runs, peer, glb = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), sys.argv[5], sys.argv[6]
X0, V0, T, TARGET = np.array([3.0, 5.0, 0.0]), np.array([5.0, 3.0, 0.0]), 3.0, 1e-3
times = np.linspace(0.0, T, 300)
truth = np.outer(np.cos(times), X0) + np.outer(np.sin(times), V0)  # omega = 1

def run(cmd):
    """Wall seconds, page faults and CPU seconds of one child process."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode != 0:
        sys.exit(f"bench/peer.sh: {' '.join(cmd)} exited {p.returncode}: {p.stderr.decode()[-500:]}")
    faults = (r1.ru_minflt - r0.ru_minflt) + (r1.ru_majflt - r0.ru_majflt)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    return wall, faults, cpu, p.stdout

def baked_error(path):
    """Max distance of the written translation curve (LINEAR samples, glTF Appendix C) from the truth."""
    data = open(path, "rb").read()
    jlen = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20:20 + jlen])
    binary = data[20 + jlen + 8:]
    def floats(i):
        a = doc["accessors"][i]; v = doc["bufferViews"][a["bufferView"]]
        n = {"SCALAR": 1, "VEC3": 3}[a["type"]]
        off = v.get("byteOffset", 0) + a.get("byteOffset", 0)
        return np.frombuffer(binary, "<f4", a["count"] * n, off).reshape(a["count"], n).astype(float)
    anim = doc["animations"][0]
    ch = next(c for c in anim["channels"] if c["target"]["path"] == "translation")
    s = anim["samplers"][ch["sampler"]]
    if s.get("interpolation", "LINEAR") != "LINEAR":
        sys.exit("bench/peer.sh: expected LINEAR output")
    t, x = floats(s["input"])[:, 0], floats(s["output"])
    got = np.stack([np.interp(times, t, x[:, k]) for k in range(3)], axis=1)
    return float(np.max(np.linalg.norm(got - truth, axis=1)))

def bake(binary, out):
    wall, faults, cpu, _ = run([binary, "bake", glb, "-o", out, "--jobs", "1", "--quiet"])
    report = json.load(open(out[:-4] + ".report.json"))
    fit = report["files"][0]["nodes"][0]["seconds"]
    return dict(wall=wall, faults=faults, cpu=cpu, fit=fit, rest=wall - fit,
                iters=report["files"][0]["nodes"][0]["iterations"]["lbfgs"], err=baked_error(out))

def version(binary):
    wall, faults, cpu, _ = run([binary, "--version"])
    return dict(wall=wall, faults=faults, cpu=cpu)

def peer_run():
    _, _, _, out = run([sys.executable, peer, "--points", "100", "--epochs", "0", "--lbfgs-iters", "600", "--float64",
                        "--eval-every", "10", "--threads", "1", "--seed", "0"])
    hit = json.loads(out.decode().strip().splitlines()[-1])["first_max_err_below_1e-3"]
    if not hit:
        sys.exit("bench/peer.sh: the peer did not reach 1e-3 m")
    return hit["train_s"]

binaries = [("after", pinnbake)] + ([("before", before)] if before else [])
samples = {name: {"bake": [], "version": [], "fresh": []} for name, _ in binaries}
peer_s = []
with tempfile.TemporaryDirectory() as tmp:
    for name, b in binaries:  # warm the page cache
        bake(b, os.path.join(tmp, name + ".glb")); version(b)
    peer_every = max(1, runs // max(1, peer_runs))
    for i in range(runs):
        for name, b in (binaries if i % 2 == 0 else binaries[::-1]):
            samples[name]["version"].append(version(b))
            samples[name]["bake"].append(bake(b, os.path.join(tmp, name + ".glb")))
            # The first bake of an input: no earlier output to replace (or to keep, unchanged).
            fresh = os.path.join(tmp, f"{name}-{i}.glb")
            samples[name]["fresh"].append(bake(b, fresh))
            for suffix in (".glb", ".loss.exr", ".report.json"):
                os.remove(fresh[:-4] + suffix)
        if len(peer_s) < peer_runs and i % peer_every == 0:
            peer_s.append(peer_run())
while len(peer_s) < peer_runs:
    peer_s.append(peer_run())

med = lambda rows, key: statistics.median(r[key] for r in rows)
peer_med = statistics.median(peer_s)
cols = [name for name, _ in binaries][::-1]  # before first
print(f"appendix A, {runs} runs of each pinnbake, {len(peer_s)} of the peer (medians; load {os.getloadavg()[0]:.1f})")
print("| figure | " + " | ".join(cols) + " |")
print("|---|" + "---|" * len(cols))
def row(label, fn):
    print(f"| {label} | " + " | ".join(fn(samples[c]) for c in cols) + " |")
row("whole `pinnbake bake` (wall), again over its outputs", lambda s: f"{1e3 * med(s['bake'], 'wall'):.1f} ms")
row("whole `pinnbake bake` (wall), to a new output", lambda s: f"{1e3 * med(s['fresh'], 'wall'):.1f} ms")
row("peer L-BFGS to 1e-3 m / whole bake, again / new output", lambda s: f"{peer_med / med(s['bake'], 'wall'):.0f}x / {peer_med / med(s['fresh'], 'wall'):.0f}x")
row("`pinnbake --version` (wall)", lambda s: f"{1e3 * med(s['version'], 'wall'):.1f} ms")
row("`pinnbake --version` page faults", lambda s: f"{med(s['version'], 'faults'):.0f}")
row("fit (report seconds)", lambda s: f"{1e3 * med(s['bake'], 'fit'):.1f} ms, {med(s['bake'], 'iters'):.0f} iterations")
row("everything else (whole - fit)", lambda s: f"{1e3 * med(s['bake'], 'rest'):.1f} ms")
row("everything else beyond the start (whole - fit - `--version`), again / new output",
    lambda s: f"{1e3 * (med(s['bake'], 'rest') - med(s['version'], 'wall')):.1f} / "
              f"{1e3 * (med(s['fresh'], 'rest') - med(s['version'], 'wall')):.1f} ms")
row("page faults per bake", lambda s: f"{med(s['bake'], 'faults'):.0f}")
row("CPU per bake (user + sys)", lambda s: f"{1e3 * med(s['bake'], 'cpu'):.1f} ms")
row("max error of the written curve", lambda s: f"{max(r['err'] for r in s['bake']):.2e} m")
print(f"peer (thesis_pinn.py, L-BFGS float64, 100 points, 1 thread): {peer_med:.2f} s to 1e-3 m "
      f"(runs: {', '.join(f'{p:.2f}' for p in peer_s)})")
for c in cols:
    worst = max(r["err"] for r in samples[c]["bake"])
    if worst > TARGET:
        sys.exit(f"bench/peer.sh: {c}: the baked curve is {worst:.3g} m off the truth (> {TARGET} m)")
EOF
