#!/usr/bin/env bash
# The Slurm recipe of docs/cli.md run for real: starts a private single-node Slurm cluster (its own munged,
# slurmctld and slurmd on free non-default ports, every file in a scratch folder), submits
# `sbatch --wait --array=0-3` of `pinnbake bake INPUTS -o baked/ --shard $SLURM_ARRAY_TASK_ID/4`, stops
# the daemons, and checks that the shards took disjoint shares whose union is byte for byte a one-machine
# bake of the same inputs (reports compared without their "seconds" fields).
#
# Usage: run_shards.sh PINNBAKE TESTDATA_DIR
# Exit: 0 pass, 1 fail, 77 skip (ctest SKIP_RETURN_CODE): when the cluster cannot start (not root, Slurm or
# munge missing, slurmd not coming up) it skips with a message, except under CI=true, where it fails.
set -euo pipefail

pinnbake=$(realpath "$1")
testdata=$(realpath "$2")
inputs=(spring_appendix_a.glb spring_cubic.glb spring_keys5.gltf spring_linear.gltf multi_anim.glb demo.gltf chain.gltf)
shards=4

say() { echo "slurm shards [${SECONDS}s]: $*"; }
unavailable() {
  if [ "${CI:-}" = true ]; then
    say "FAIL (CI=true): $*"
    exit 1
  fi
  say "SKIP: $*"
  exit 77
}
fail() {
  say "FAIL: $*"
  exit 1
}

for tool in munged slurmctld slurmd sbatch sinfo; do
  command -v "$tool" >/dev/null 2>&1 || unavailable "$tool not found (cmake/setup.sh installs slurm-wlm and munge)"
done
[ "$(id -u)" -eq 0 ] || unavailable "needs root (munged, slurmctld and slurmd run as root here)"

scratch=$(mktemp -d "${TMPDIR:-/tmp}/pinnbake-slurm.XXXXXX")
pids=()
cleanup() {
  local status=$?
  # Our own daemons only, by the ids we started them with (newest first: slurmd, slurmctld, munged).
  for ((i = ${#pids[@]} - 1; i >= 0; i--)); do kill "${pids[i]}" 2>/dev/null || true; done
  for pid in "${pids[@]}"; do
    for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
    kill -9 "$pid" 2>/dev/null || true
  done
  if [ "$status" -ne 0 ] && [ "$status" -ne 77 ]; then
    for log in "$scratch"/*.log; do [ -f "$log" ] && { echo "--- $log"; tail -n 20 "$log"; }; done
  fi
  rm -rf "$scratch"
  exit "$status"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# Two free TCP ports (another cluster or another run of this test may hold some).
used=$(ss -Htan 2>/dev/null | awk '{print $4}' | sed 's/.*://' | sort -u)
ports=()
for _ in $(seq 200); do
  p=$((20000 + RANDOM % 20000))
  grep -qx "$p" <<<"$used" || [[ " ${ports[*]} " == *" $p "* ]] || ports+=("$p")
  [ ${#ports[@]} -eq 2 ] && break
done
[ ${#ports[@]} -eq 2 ] || unavailable "no two free TCP ports found"

# A private munged: own key, socket, pid, log and seed in the scratch folder.
mkdir -m 700 "$scratch/munge"
head -c 1024 /dev/urandom >"$scratch/munge/munge.key"
chmod 400 "$scratch/munge/munge.key"
socket="$scratch/munge/munge.socket"
munged --foreground --force --socket="$socket" --key-file="$scratch/munge/munge.key" \
  --pid-file="$scratch/munge/munged.pid" --log-file="$scratch/munged.log" --seed-file="$scratch/munge/seed" \
  >>"$scratch/munged.log" 2>&1 &
pids+=($!)
for _ in $(seq 50); do [ -S "$socket" ] && break; sleep 0.1; done
[ -S "$socket" ] || unavailable "munged did not start: $(tail -n 3 "$scratch/munged.log" | tr '\n' ' ')"

host=$(hostname -s)
mkdir -p "$scratch/state" "$scratch/spool"
export SLURM_CONF="$scratch/slurm.conf"
cat >"$SLURM_CONF" <<EOF
ClusterName=pinnbaketest
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
SlurmctldPort=${ports[0]}
SlurmdPort=${ports[1]}
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$socket
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
MpiDefault=none
ReturnToService=2
StateSaveLocation=$scratch/state
SlurmdSpoolDir=$scratch/spool
SlurmctldPidFile=$scratch/slurmctld.pid
SlurmdPidFile=$scratch/slurmd.pid
SlurmctldLogFile=$scratch/slurmctld.log
SlurmdLogFile=$scratch/slurmd.log
NodeName=$host CPUs=$(nproc) State=UNKNOWN
PartitionName=pinnbake Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF

slurmctld -D -i >>"$scratch/slurmctld.log" 2>&1 &
pids+=($!)
slurmd -D >>"$scratch/slurmd.log" 2>&1 &
pids+=($!)
state=""
for _ in $(seq 150); do
  state=$(sinfo -h -N -o %T 2>/dev/null | head -n 1 || true)
  [ "$state" = idle ] && break
  kill -0 "${pids[2]}" 2>/dev/null || break
  sleep 0.2
done
[ "$state" = idle ] || unavailable "the node did not come up (state '${state:-none}'): $(tail -n 3 "$scratch/slurmd.log" | tr '\n' ' ')"
say "cluster up: $host, ports ${ports[*]}"

# The docs/cli.md recipe, one task per shard; each task runs in its own folder's parent (baked/ is shared).
args=()
for f in "${inputs[@]}"; do args+=("$testdata/$f"); done
mkdir -p "$scratch/sharded" "$scratch/single"
cat >"$scratch/job.sh" <<EOF
#!/usr/bin/env bash
#SBATCH --array=0-$((shards - 1))
#SBATCH --output=$scratch/job-%a.out
set -e
cd "$scratch/sharded"
"$pinnbake" bake $(printf '%q ' "${args[@]}") -o baked/ --shard "\$SLURM_ARRAY_TASK_ID/$shards"
EOF
say "submitting"
sbatch --wait --quiet "$scratch/job.sh" || fail "sbatch --wait: a task failed: $(cat "$scratch"/job-*.out | tr '\n' ' ')"

# The daemons are no longer needed: stop them now (the trap covers every other way out).
for ((i = ${#pids[@]} - 1; i >= 0; i--)); do kill "${pids[i]}" 2>/dev/null || true; done

# Every input baked by exactly one task: each task's "wrote" lines name its outputs.
for ((i = 0; i < shards; i++)); do
  [ -f "$scratch/job-$i.out" ] || fail "task $i left no output"
done
dups=$(cat "$scratch"/job-*.out | grep -E '^  wrote ' | sort | uniq -d)
[ -z "$dups" ] || fail "written by more than one task: $dups"
baked=$(grep -lE '^  wrote ' "$scratch"/job-*.out | wc -l)
[ "$baked" -eq "$shards" ] || fail "only $baked of $shards tasks baked something"

say "tasks done; one-machine bake"
(cd "$scratch/single" && "$pinnbake" bake "${args[@]}" -o baked/ --quiet) || fail "the one-machine bake failed"

strip_seconds() { sed -E 's/"seconds": *[-+0-9.eE]+/"seconds": 0/' "$1"; }
(cd "$scratch/single/baked" && find . -type f | sort) >"$scratch/single.list"
(cd "$scratch/sharded/baked" && find . -type f | sort) >"$scratch/sharded.list"
diff -u "$scratch/single.list" "$scratch/sharded.list" || fail "the shards wrote other files than the one-machine bake"
[ "$(wc -l <"$scratch/single.list")" -ge "${#inputs[@]}" ] || fail "fewer outputs than inputs"
while read -r f; do
  a="$scratch/single/baked/$f" b="$scratch/sharded/baked/$f"
  case "$f" in
    *.report.json) cmp -s <(strip_seconds "$a") <(strip_seconds "$b") || fail "$f differs (seconds aside)" ;;
    *) cmp -s "$a" "$b" || fail "$f differs" ;;
  esac
done <"$scratch/single.list"
say "PASS: ${#inputs[@]} inputs in $shards shards, $(wc -l <"$scratch/single.list") files identical to the one-machine bake"
