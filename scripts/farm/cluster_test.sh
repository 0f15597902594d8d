#!/usr/bin/env bash
# The farm path tested on a real Slurm: a throwaway cluster (munge, slurmctld, three slurmd
# "nodes") on loopback inside a private network + PID namespace, so that everything it
# starts dies with the namespace. It renders 3 frames × 4 tiles of a small shot through
# scripts/farm/shaft-farm with one task failing once (SHAFT_FARM_FAIL_ONCE), and checks that
# Slurm requeued that task, that every merge started after its frame's four tasks ended,
# and that every merged frame equals a single-process render bit for bit. Then it bakes a
# turbulent 6-frame sequence with `shaft-farm bake` (3 chunks, one failing once) and checks
# each frame against the same frame baked alone.
# Usage (as root): cluster_test.sh BUILD_DIR [WORK_DIR]
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)

if [ "${1:-}" != "--inside" ]; then
  build=$(cd "${1:?usage: cluster_test.sh BUILD_DIR [WORK_DIR]}" && pwd)
  work=${2:-$build/farm-cluster-test}
  [ "$(id -u)" = 0 ] || { echo "cluster_test: needs root (network and PID namespaces, Slurm as root)" >&2; exit 1; }
  for b in unshare ip munged slurmctld slurmd sbatch squeue scontrol sinfo; do
    command -v "$b" >/dev/null || { echo "cluster_test: $b missing (bash scripts/setup-debian.sh installs it)" >&2; exit 1; }
  done
  rm -rf "$work" && mkdir -p "$work"
  # PID 1 of the namespace is the inner shell: when it exits, the kernel kills every daemon;
  # --kill-child: when timeout stops unshare, that shell goes too.
  exec timeout -k 5 240 unshare --net --pid --fork --mount-proc --kill-child bash "$0" --inside "$build" "$work"
fi

build=$2 work=$3
farm=$here/shaft-farm
t_start=$(date +%s)
fail() { echo "cluster_test: FAIL: $*" >&2; for f in "$work"/slurm/*.log; do echo "== $f" >&2; tail -5 "$f" >&2; done; exit 1; }
note() { echo "cluster_test: $* ($(( $(date +%s) - t_start )) s)" >&2; }

ip link set lo up
ip addr add 127.0.0.2/8 dev lo  # with 127.0.0.1 alone Slurm cannot resolve its address

# ---- munge: root, private socket; every directory on the path world-executable --------
s=$work/slurm
mkdir -p "$s/spool" "$s/state"
chmod 755 "$work" "$s"
p=$work; while [ "$p" != / ]; do chmod o+x "$p"; p=$(dirname "$p"); done
dd if=/dev/urandom of="$s/munge.key" bs=128 count=1 status=none
chmod 600 "$s/munge.key"
munged --socket="$s/munge.socket.2" --key-file="$s/munge.key" --pid-file="$s/munged.pid" \
  --log-file="$s/munged.log" --seed-file="$s/munged.seed" -f
host=$(hostname)
cat >"$s/slurm.conf" <<EOF
ClusterName=shafttest
SlurmctldHost=localhost(127.0.0.1)
SlurmctldPort=16817
SlurmdPort=16818
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$s/munge.socket.2
StateSaveLocation=$s/state
SlurmdSpoolDir=$s/spool/%n
SlurmctldPidFile=$s/slurmctld.pid
SlurmdPidFile=$s/slurmd-%n.pid
SlurmctldLogFile=$s/slurmctld.log
SlurmdLogFile=$s/slurmd-%n.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
SlurmdParameters=config_overrides
ReturnToService=2
MinJobAge=600
RequeueExit=75
SchedulerParameters=sched_interval=1
NodeName=n[1-3] NodeHostname=$host NodeAddr=127.0.0.1 Port=16821-16823 CPUs=2 RealMemory=2000
PartitionName=render Nodes=n[1-3] Default=YES MaxTime=INFINITE State=UP
EOF
export SLURM_CONF=$s/slurm.conf
slurmctld -f "$SLURM_CONF"
for n in n1 n2 n3; do slurmd -f "$SLURM_CONF" -N $n; done
for _ in $(seq 100); do
  [ "$(sinfo -h -t idle -o %D 2>/dev/null)" = 3 ] && break
  sleep 0.2
done
[ "$(sinfo -h -t idle -o %D)" = 3 ] || fail "the three nodes did not come up: $(sinfo 2>&1)"
note "cluster up: $(sinfo -h -o '%D nodes %T')"

# ---- the shot ---------------------------------------------------------------------
shot=$work/shot
bash "$here/make_test_shot.sh" "$build" "$shot" 64 36
mkdir -p "$shot/out"
export SHAFT_FARM_FAIL_ONCE=2:1  # frame 2, tile 1 fails once with 75
sub=$("$farm" submit "$shot/shot.####.json" -o "$shot/out/shot.####.exr" --frames 1-3 --tiles 4 --bin "$build" \
  --sbatch-args "-c 1" --hold)
array=$(python3 -c 'import json,sys; print(json.loads(sys.argv[1])["array"])' "$sub")
merges=$(python3 -c 'import json,sys; print(" ".join(json.loads(sys.argv[1])["merges"]))' "$sub")
note "submitted array $array, merges $merges"
# Each merge depends on exactly its frame's four tasks (frame k: tasks 4(k-1) .. 4(k-1)+3).
k=0
for m in $merges; do
  dep=$(scontrol show job "$m" | grep -o 'Dependency=[^ ]*')
  want="afterok:${array}_$((4 * k))"
  for t in 1 2 3; do want+="(unfulfilled),afterok:${array}_$((4 * k + t))"; done
  [ "$dep" = "Dependency=${want}(unfulfilled)" ] || fail "merge $m: $dep, expected Dependency=${want}(unfulfilled)"
  k=$((k + 1))
done
scontrol release "$array" $merges

# ---- wait: nudge requeued tasks past their BeginTime hold ------------------------------
# A requeued task waits ~120 s (Reason=BeginTime): its old job credential is revoked, and a
# credential made in the same second as that revocation counts as revoked too ("Job
# credential revoked", the task killed as non-startable). So each held task is moved, once,
# to 2 s from now rather than to now.
declare -A nudged=()
nudge_requeued() {
  local j
  for j in $(squeue -h -t pending -o '%i %r' | awk '$2 == "BeginTime" { print $1 }'); do
    [ -n "${nudged[$j]:-}" ] && continue
    scontrol update jobid="$j" StartTime=now+2 2>/dev/null && nudged[$j]=1 || true
  done
}
deadline=$(( $(date +%s) + 110 ))
while :; do
  left=$(squeue -h -o '%i %T' | wc -l)
  [ "$left" = 0 ] && break
  [ "$(date +%s)" -lt "$deadline" ] || fail "jobs still queued after 110 s: $(squeue -o '%i %T %r')"
  nudge_requeued
  sleep 0.3
done
note "all jobs left the queue"

# ---- checks -------------------------------------------------------------------------
jobinfo() { scontrol show job -o "$1"; }
field() { grep -o " $2=[^ ]*" <<<"$1" | head -1 | cut -d= -f2-; }
epoch() { date -d "$1" +%s; }
for i in $(seq 0 11); do
  info=$(jobinfo "${array}_$i")
  [ "$(field "$info" JobState)" = COMPLETED ] || fail "task $i: $(field "$info" JobState) (exit $(field "$info" ExitCode))"
  restarts=$(field "$info" Restarts)
  if [ "$i" = 5 ]; then
    [ "$restarts" = 1 ] || fail "task 5 (frame 2 tile 1) was requeued $restarts times, expected once"
  else
    [ "$restarts" = 0 ] || fail "task $i was requeued $restarts times, expected never"
  fi
done
log5=$(ls "$shot"/out/farm/logs/render-${array}_5.out)
grep -q 'frame 2 tile 1/4: injected transient failure' "$log5" || fail "task 5's log lacks the injected failure"
grep -q 'task 5 (restart 1' "$log5" || fail "task 5's log lacks its retry"
grep -q 'frame 2 tile 1/4: done' "$log5" || fail "task 5's log lacks the finished retry"
k=0
for m in $merges; do
  frame=$((k + 1))
  info=$(jobinfo "$m")
  [ "$(field "$info" JobState)" = COMPLETED ] || fail "merge of frame $frame: $(field "$info" JobState)"
  mstart=$(epoch "$(field "$info" StartTime)")
  for t in 0 1 2 3; do
    tend=$(epoch "$(field "$(jobinfo "${array}_$((4 * k + t))")" EndTime)")
    [ "$mstart" -ge "$tend" ] || fail "merge of frame $frame started at $mstart before task $((4 * k + t)) ended ($tend)"
  done
  "$build/shaft-render" "$shot/shot.000$frame.json" -o "$shot/single.000$frame.exr" --quiet
  "$build/shaft-diff" --exact "$shot/out/shot.000$frame.exr" "$shot/single.000$frame.exr" >/dev/null ||
    fail "frame $frame: $("$build/shaft-diff" --exact "$shot/out/shot.000$frame.exr" "$shot/single.000$frame.exr")"
  k=$((k + 1))
done
note "3 merged frames bit-identical to single-process renders"

# A rerun of a finished task renders nothing: its tiles already hold this render.
"$farm" task "$shot/out/farm/plan.json" --index 5 2>"$work/rerun.log" || fail "rerun of task 5 failed"
grep -q 'is already this render' "$work/rerun.log" || fail "rerun rendered again: $(cat "$work/rerun.log")"
# ---- names that bite, through Slurm itself: '%' (Slurm's log-name patterns), quotes,
# $(...), non-ASCII, '#' in a directory, a leading '-'. The logs must land in that directory
# under their expanded names, the frame where asked, and no shell may evaluate a name.
cd "$work"
weird="$work/sp ace 'q' ; \$(touch PWNED) ü 50% #7/-lead"
mkdir -p "$weird/out"
cp "$shot/dust.vdb" "$weird/-dust \$(touch PWNED2).vdb"
python3 - "$shot/shot.0001.json" "$weird/-shot ;\$(x).0001.json" <<'PY'
import json, sys
doc = json.load(open(sys.argv[1]))
doc["volume"]["path"] = "-dust $(touch PWNED2).vdb"
json.dump(doc, open(sys.argv[2], "w"))
PY
unset SHAFT_FARM_FAIL_ONCE
sub=$("$farm" submit "$weird/-shot ;\$(x).####.json" -o "$weird/out/-f 50%.####.exr" --frames 1 --tiles 2 \
  --bin "$build" --sbatch-args "-c 1")
array=$(python3 -c 'import json,sys; print(json.loads(sys.argv[1])["array"])' "$sub")
deadline=$(( $(date +%s) + 40 ))
while [ "$(squeue -h | wc -l)" != 0 ]; do
  [ "$(date +%s)" -lt "$deadline" ] || fail "hostile-name jobs still queued after 40 s: $(squeue -o '%i %T %r')"
  sleep 0.3
done
[ -s "$weird/out/-f 50%.0001.exr" ] || fail "hostile names: the frame is not where asked: $(ls "$weird/out")"
for i in 0 1; do
  [ -s "$weird/out/farm/logs/render-${array}_$i.out" ] ||
    fail "hostile names: task $i's log is not where asked: $(ls "$weird/out/farm/logs")"
done
"$build/shaft-render" "$weird/-shot ;\$(x).0001.json" -o "$weird/single.exr" --quiet
"$build/shaft-diff" --exact "$weird/out/-f 50%.0001.exr" "$weird/single.exr" >/dev/null || fail "hostile names: merged frame differs"
found=$(find "$work" / -maxdepth 1 -name 'PWNED*' 2>/dev/null; find "$work" -name 'PWNED*')
[ -z "$found" ] || fail "a shell evaluated a name: $found"
note "hostile names through Slurm: logs and frame where asked"

# ---- a turbulent sequence bake through Slurm: 6 frames in 3 chunks, the second chunk
# failing once; every frame equals the same frame baked alone, bit for bit.
cat >"$work/swirl.recipe.json" <<'EOF'
{ "version": 1, "seed": 5,
  "domain": { "min": [0, 0, 0], "max": [0.3, 0.3, 0.3], "voxel_size": 0.02 },
  "direction": { "model": "uniform" },
  "motion": { "fps": 12, "wind": [0.05, 0, 0], "checkpoint": 0.1,
              "turbulence": { "amplitude": 0.1, "length_scale": 0.3 } } }
EOF
mkdir -p "$work/grids"
export SHAFT_FARM_FAIL_ONCE=3:bake
sub=$("$farm" bake "$work/swirl.recipe.json" -o "$work/grids/swirl.####.vdb" --frames 1-6 --frames-per-task 2 \
  --bin "$build" --sbatch-args "-c 1")
unset SHAFT_FARM_FAIL_ONCE
array=$(python3 -c 'import json,sys; print(json.loads(sys.argv[1])["array"])' "$sub")
deadline=$(( $(date +%s) + 60 ))
while [ "$(squeue -h | wc -l)" != 0 ]; do
  [ "$(date +%s)" -lt "$deadline" ] || fail "bake jobs still queued after 60 s: $(squeue -o '%i %T %r')"
  nudge_requeued
  sleep 0.3
done
for i in 0 1 2; do
  info=$(jobinfo "${array}_$i")
  [ "$(field "$info" JobState)" = COMPLETED ] || fail "bake task $i: $(field "$info" JobState)"
  want=0; [ "$i" = 1 ] && want=1
  [ "$(field "$info" Restarts)" = $want ] || fail "bake task $i was requeued $(field "$info" Restarts) times, expected $want"
done
grep -q 'bake frames 3..4: injected transient failure' "$work/grids/farm/logs/bake-${array}_1.out" ||
  fail "bake task 1's log lacks the injected failure"
for f in 1 2 3 4 5 6; do
  "$build/shaft-bake" "$work/swirl.recipe.json" -q -o "$work/alone.####.vdb" --frames $f
  # Bit for bit past the file's random UUID (bytes 21..56 of an OpenVDB header).
  cmp -i 57 "$work/grids/swirl.000$f.vdb" "$work/alone.000$f.vdb" || fail "farm-baked frame $f differs from it baked alone"
done
note "6 farm-baked frames (one chunk retried) bit-identical to frames baked alone"
note "PASS"
