#!/usr/bin/env bash
# Fault tests of the real tools (issue 17): full disks, read-only and vanishing output
# directories, SIGKILL mid-write, two writers at once, and hostile path names. Registered
# as CTest tests (one per CASE) so they run once, not again in the sanitizer pass.
#
# Usage: faults.sh CASE BIN_DIR       CASE: full | readonly | vanished | killed | concurrent | names | longrun | renderlong
# Exit 0 pass, 1 fail, 77 skipped (the machine cannot make the fault: no mount namespace).
#
# Full disks are real: a size-limited tmpfs in a private mount namespace (unshare -m, as
# root). Where that is impossible the full-disk case falls back to a file size limit
# (ulimit -f: write() fails with EFBIG, the tools ignore SIGXFSZ).
set -uo pipefail
case_name=$1
bin=$(cd "$2" && pwd)
BAKE=$bin/shaft-bake
RENDER=$bin/shaft-render

fail() {
  echo "FAIL [$case_name]: $*" >&2
  exit 1
}
note() { echo "[$case_name] $*" >&2; }

# Re-run this script inside a private mount namespace when we may mount (root + unshare).
if [ "${SHAFT_FAULTS_NS:-}" != 1 ] && [ "$(id -u)" = 0 ] && command -v unshare >/dev/null &&
  unshare -m --propagation private true 2>/dev/null; then
  SHAFT_FAULTS_NS=1 exec unshare -m --propagation private bash "$0" "$@"
fi
can_mount=0
if [ "${SHAFT_FAULTS_NS:-}" = 1 ]; then can_mount=1; fi

work=$(mktemp -d "${TMPDIR:-/tmp}/shaft-faults.XXXXXX")
trap 'umount -R "$work"/* 2>/dev/null; rm -rf "$work"' EXIT
cd "$work" || exit 1

# A small recipe (about 1 MiB of .vdb uncompressed) and a scene that renders it.
cat >recipe.json <<'EOF'
{"domain": {"min": [0, 0, 0], "max": [1.28, 1.28, 1.28], "voxel_size": 0.02}, "seed": 3}
EOF
scene_json() { # $1 = volume path (JSON-escaped by the caller), $2 = width
  cat <<EOF
{"version": 1,
 "camera": {"from": [0.64, -3.0, 0.64], "to": [0.64, 0.64, 0.64], "fov": 40, "resolution": [$2, $(($2 * 3 / 4))]},
 "lights": [{"type": "spot", "position": [0.64, 0.64, 4.0], "direction": [0, 0, -1], "cone_angle": 20, "intensity": 10}],
 "volume": {"path": $1},
 "render": {"preset": "draft"}}
EOF
}
"$BAKE" recipe.json -o dust.vdb --quiet || fail "the baseline bake failed"
scene_json '"'"$work"'/dust.vdb"' 64 >scene.json
"$RENDER" scene.json -o base.exr --preview base.png --quiet || fail "the baseline render failed"

# expect CODE MESSAGE -- command...: runs it, checks exit code and a one-line error containing MESSAGE.
expect() {
  local code=$1 msg=$2
  shift 3
  "$@" 2>err.txt >/dev/null
  local got=$?
  [ "$got" = "$code" ] || fail "exit $got, expected $code: $* :: $(cat err.txt)"
  grep -qF -- "$msg" err.txt || fail "message lacks '$msg': $(cat err.txt)"
  local lines
  lines=$(grep -cv '^$' err.txt)
  [ "$lines" = 1 ] || fail "expected one line on stderr, got $lines: $(cat err.txt)"
  note "ok: exit $code: $(cat err.txt)"
}

no_temporaries() { # $1 = dir
  local left
  left=$(find "$1" -maxdepth 1 -name '*.tmp-shaft-*' | head -5)
  [ -z "$left" ] || fail "temporaries left in $1: $left"
}

# The previous outputs to protect: distinct contents, so replacing them shows.
seed_previous() { # $1 = dir
  printf 'previous vdb' >"$1/out.vdb"
  printf 'previous exr' >"$1/out.exr"
  printf 'previous png' >"$1/out.png"
}
check_previous() { # $1 = dir
  [ "$(cat "$1/out.vdb")" = "previous vdb" ] || fail "the previous .vdb was replaced"
  [ "$(cat "$1/out.exr")" = "previous exr" ] || fail "the previous .exr was replaced"
  [ "$(cat "$1/out.png")" = "previous png" ] || fail "the previous .png was replaced"
  no_temporaries "$1"
}

# A long run (PID) sampled every 50 ms until it ends: peak RSS after 20 frames (PROGRESS_CMD
# prints how many are done) and at the end, and the most open descriptors seen up to frame 20
# and over the whole run. One sample may catch a frame's files, the digests and the two grid
# reads open at once and another none of them, so the most seen may rise by a couple after
# frame 20 without a leak; a descriptor leaked per frame (or per ten) adds 18-180.
watch_long_run() {
  pid=$1
  hwm20='' hwm='' fd20='' fd_max=0 progress=0
  while kill -0 "$pid" 2>/dev/null; do
    h=$(awk '/^VmHWM:/ {print $2}' /proc/$pid/status 2>/dev/null)
    n=$(ls /proc/$pid/fd 2>/dev/null | wc -l)
    progress=$(eval "$2" 2>/dev/null)
    progress=${progress:-0}
    if [ -n "$h" ] && [ "$n" -gt 0 ]; then
      hwm=$h fd_max=$((n > fd_max ? n : fd_max))
      if [ -z "$hwm20" ] && [ "$progress" -ge 20 ]; then hwm20=$h fd20=$fd_max; fi
    fi
    sleep 0.05
  done
}

check_long_run() {
  [ -n "$hwm20" ] || fail "the run finished before frame 20 could be sampled"
  note "figures: after 20 frames peak RSS ${hwm20} KiB, at most ${fd20} fds; at ${progress} frames peak RSS ${hwm} KiB, at most ${fd_max} fds"
  [ "$hwm" -le $((hwm20 + hwm20 * 3 / 100 + 1024)) ] || fail "peak RSS grew from $hwm20 to $hwm KiB"
  [ "$fd_max" -le $((fd20 + 2)) ] || fail "file descriptors grew from $fd20 to $fd_max"
}

case $case_name in
full)
  mkdir full roomy
  if [ $can_mount = 1 ]; then
    mount -t tmpfs -o size=16k tmpfs full || fail "mount failed"
    seed_previous full
    head -c 1M /dev/zero >full/filler 2>/dev/null  # fill what is left: now nothing fits
    cap=()
    why="No space left on device"
  else
    note "no mount namespace: a file size limit (ulimit -f 8) stands in for the full disk"
    seed_previous full
    cap=(bash -c 'ulimit -f 8; exec "$@"' cap)
    why="File too large"
  fi
  expect 3 "$why" -- "${cap[@]}" "$BAKE" recipe.json -o full/out.vdb --quiet
  expect 3 "$why" -- "${cap[@]}" "$RENDER" scene.json -o full/out.exr --quiet
  if [ $can_mount = 1 ]; then
    expect 3 "$why" -- "$RENDER" scene.json -o roomy/out.exr --preview full/out.png --quiet
  else
    note "PNG on a full disk: needs the tmpfs (the file size limit stops the larger EXR first);"
    note "write_png_preview under a size limit is covered by ImageIo.WritersReportAFileSizeLimit"
  fi
  check_previous full
  if [ $can_mount = 1 ]; then
    # shaft's caches (Sun05 tables, input digests) on the full disk: nothing can be stored,
    # the render still succeeds and no temporary is left. The grid is left 2 s unchanged
    # first, so that its digests would be cached.
    sleep 2.1
    SHAFT_CACHE_DIR="$work/full/cache" "$RENDER" scene.json -o roomy/cached.exr --quiet 2>err.txt ||
      fail "caches on a full disk failed the render: $(cat err.txt)"
    left=$(find full -name '*.tmp-*' | head -5)
    [ -z "$left" ] || fail "cache temporaries left on the full disk: $left"
    [ -z "$(find full/cache -type f 2>/dev/null)" ] || fail "a cache file was stored on the full disk"
    note "ok: caches on a full disk: rendered, nothing stored, no temporaries"
  fi
  ;;

readonly)
  mkdir ro
  seed_previous ro
  if [ $can_mount = 1 ]; then
    mount --bind ro ro && mount -o remount,bind,ro ro || fail "read-only bind mount failed"
  elif [ "$(id -u)" != 0 ]; then
    chmod 555 ro
  else
    note "root without a mount namespace: cannot make a directory read-only"
    exit 77
  fi
  expect 3 "ro/out.vdb: cannot create a file in ro" -- "$BAKE" recipe.json -o ro/out.vdb --quiet
  expect 3 "ro/out.exr: cannot create a file in ro" -- "$RENDER" scene.json -o ro/out.exr --quiet
  expect 3 "ro/out.png: cannot create a file in ro" -- "$RENDER" scene.json -o base2.exr --preview ro/out.png --quiet
  check_previous ro
  [ ! -e base2.exr ] || fail "the EXR was written although the preview could not be"
  ;;

vanished)
  # The output directory is removed while the tool works: exit 3 at the write, no file.
  run_and_remove() { # $1 = what to wait for in stderr, rest = command
    local wait_for=$1
    shift
    rm -rf out && mkdir out
    "$@" 2>err.txt &
    local pid=$!
    for _ in $(seq 400); do grep -q "$wait_for" err.txt 2>/dev/null && break; sleep 0.025; done
    rm -rf out
    wait $pid
    echo $?
  }
  # The first "baking" line is printed 0.5 s in: the bake must outlast it by far (about 1.5 s
  # of baking at 0.0035, where 0.005 finished in 0.6 s and raced the removal).
  code=$(run_and_remove baking "$BAKE" recipe.json -o out/x.vdb --set domain.voxel_size=0.0035)
  [ "$code" = 3 ] || fail "bake: exit $code, expected 3: $(tail -1 err.txt)"
  grep -q "out/x.vdb: output directory out does not exist (removed during the run?)" err.txt ||
    fail "bake message: $(tail -1 err.txt)"
  note "ok: bake: $(tail -1 err.txt)"
  scene_json '"'"$work"'/dust.vdb"' 640 >slow.json
  code=$(run_and_remove render "$RENDER" slow.json -o out/x.exr --set render.preset=final)
  [ "$code" = 3 ] || fail "render: exit $code, expected 3: $(tail -1 err.txt)"
  grep -q "out/x.exr: output directory out does not exist" err.txt || fail "render message: $(tail -1 err.txt)"
  note "ok: render: $(tail -1 err.txt)"
  [ ! -e out ] || fail "the removed directory came back"
  ;;

killed)
  # SIGKILL while the .vdb is being written (a scheduler's kill): the temporary left
  # behind is hidden, never named like an output, and the rerun sweeps it.
  mkdir k
  printf 'previous vdb' >k/out.vdb
  caught=0
  for attempt in 1 2 3 4 5 6 7 8; do
    "$BAKE" recipe.json -o k/out.vdb --set domain.voxel_size=0.006 --set output.compression=\"zip\" --quiet &
    pid=$!
    for _ in $(seq 4000); do
      if find k -maxdepth 1 -name '.out.vdb.tmp-shaft-*' -size +0 | grep -q .; then
        kill -KILL $pid
        break
      fi
      kill -0 $pid 2>/dev/null || break
      sleep 0.005
    done
    wait $pid
    code=$?
    if [ $code = 137 ] && find k -maxdepth 1 -name '.out.vdb.tmp-shaft-*' | grep -q .; then
      caught=1
      break
    fi
    note "attempt $attempt: the write finished before the kill (exit $code); again"
  done
  [ $caught = 1 ] || fail "never caught the bake mid-write"
  [ "$(cat k/out.vdb)" = "previous vdb" ] || fail "the killed run replaced the output"
  listed=$(cd k && ls -- *.vdb)
  [ "$listed" = out.vdb ] || fail "a glob for outputs sees: $listed"
  note "left by the kill: $(cd k && ls -A)"
  "$BAKE" recipe.json -o k/out.vdb --quiet || fail "the rerun failed"
  no_temporaries k
  "$RENDER" --list-grids k/out.vdb >/dev/null || fail "the rerun's output does not read"
  cmp -s <(tail -c +58 k/out.vdb) <(tail -c +58 dust.vdb) || fail "the rerun's output differs from a clean bake"
  note "ok: the rerun swept the temporary and wrote a complete file"
  ;;

concurrent)
  same_image() {
    "$bin"/shaft-diff "$1" "$2" --json 2>/dev/null |
      python3 -c 'import json, sys; d = json.load(sys.stdin); sys.exit(0 if d["max_err"] == 0 and d["rel_rmse"] == 0 else 1)'
  }
  # Two runs writing one output at once (an overlapping retry): always one complete file
  # from one of them. Different seeds make the two candidates distinguishable; the bytes
  # after the header's random UUID (offset 57) must equal one run's exactly.
  "$BAKE" recipe.json -o a.vdb --seed 1 --quiet && "$BAKE" recipe.json -o b.vdb --seed 2 --quiet || fail "references"
  cmp -s <(tail -c +58 a.vdb) <(tail -c +58 b.vdb) && fail "seeds 1 and 2 bake the same file: the test cannot tell them apart"
  mkdir c
  wins_a=0 wins_b=0
  for round in $(seq 8); do
    "$BAKE" recipe.json -o c/out.vdb --seed 1 --quiet &
    p1=$!
    "$BAKE" recipe.json -o c/out.vdb --seed 2 --quiet &
    p2=$!
    wait $p1 || fail "round $round: the first writer failed"
    wait $p2 || fail "round $round: the second writer failed"
    if cmp -s <(tail -c +58 c/out.vdb) <(tail -c +58 a.vdb); then
      wins_a=$((wins_a + 1))
    elif cmp -s <(tail -c +58 c/out.vdb) <(tail -c +58 b.vdb); then
      wins_b=$((wins_b + 1))
    else
      fail "round $round: the output is neither run's file (a mix or a truncation)"
    fi
    no_temporaries c
  done
  note "ok: 8 rounds, seed 1 won $wins_a, seed 2 won $wins_b, never a mix"
  # The same for EXR outputs of two renders (different seeds); compared by pixels.
  "$RENDER" scene.json -o ra.exr --seed 1 --quiet && "$RENDER" scene.json -o rb.exr --seed 2 --quiet || fail "refs"
  same_image ra.exr rb.exr && fail "seeds 1 and 2 render the same image: the test cannot tell them apart"
  for round in 1 2 3 4; do
    "$RENDER" scene.json -o c/out.exr --seed 1 --quiet &
    p1=$!
    "$RENDER" scene.json -o c/out.exr --seed 2 --quiet &
    p2=$!
    wait $p1 && wait $p2 || fail "round $round: a render failed"
    same_image c/out.exr ra.exr || same_image c/out.exr rb.exr || fail "round $round: the EXR is neither render's"
    no_temporaries c
  done
  note "ok: 4 rounds of two renders onto one EXR, always one complete image"
  ;;

names)
  # Paths that bite, through bake and render: spaces, both quotes, ';', $(...), backticks,
  # non-ASCII, a leading '-', a name near NAME_MAX and a path over 1,000 bytes. Nothing may
  # be evaluated by a shell (no PWNED file appears) and every output lands where asked.
  json() { python3 -c 'import json, sys; print(json.dumps(sys.argv[1]))' "$1"; }
  weird='sp ace '"'"'q'"'"' "dq" ; $(touch PWNED) `touch PWNED2` ü日本 & | > <'
  d="$work/$weird/-lead dir"
  mkdir -p "$d" || fail "mkdir"
  cp recipe.json "$d/-recipe \$(touch PWNED3).json"
  vdbname='-dust;$(touch PWNED4).vdb'
  (cd "$d" && "$BAKE" -o "$vdbname" --quiet -- "-recipe \$(touch PWNED3).json") || fail "bake in a hostile directory"
  [ -s "$d/$vdbname" ] || fail "the bake's output is not where asked"
  scene_json "$(json "$vdbname")" 32 >"$d/-scene 'x' \"y\".json"
  (cd "$d" && "$RENDER" -o "-out ü \`x\`.exr" --preview "-prev;|.png" --quiet -- "-scene 'x' \"y\".json") ||
    fail "render in a hostile directory"
  [ -s "$d/-out ü \`x\`.exr" ] && [ -s "$d/-prev;|.png" ] || fail "the render's outputs are not where asked"
  # Absolute hostile paths, a 255-byte file name (its temporary must be shortened).
  long=$(printf 'n%.0s' $(seq 251))  # + .vdb = 255 bytes, NAME_MAX
  "$BAKE" "$d/-recipe \$(touch PWNED3).json" -o "$d/$long.vdb" --quiet || fail "bake to a 255-byte name"
  scene_json "$(json "$d/$long.vdb")" 32 >"$d/long.json"
  "$RENDER" "$d/long.json" -o "$d/$long.exr" --preview "$d/$long.png" --quiet || fail "render to 255-byte names"
  [ -s "$d/$long.exr" ] && [ -s "$d/$long.png" ] || fail "long-name outputs missing"
  # A path over 1,000 bytes (five 200-byte directories).
  deep="$d"
  for i in 1 2 3 4 5; do deep="$deep/$(printf "$i%.0s" $(seq 200))"; done
  mkdir -p "$deep" || fail "mkdir deep"
  "$BAKE" recipe.json -o "$deep/x.vdb" --quiet || fail "bake to a ${#deep}-byte path"
  scene_json "$(json "$deep/x.vdb")" 32 >"$deep/s.json"
  "$RENDER" "$deep/s.json" -o "$deep/x.exr" --quiet || fail "render to a ${#deep}-byte path"
  # --set values are data, never code.
  "$RENDER" scene.json -o "$d/set.exr" --quiet --set 'render.preset=$(touch PWNED5)' 2>err.txt
  [ $? = 2 ] || fail "a hostile --set value was not refused as bad input"
  found=$(find "$work" / -maxdepth 1 -name 'PWNED*' 2>/dev/null; find "$work" -name 'PWNED*')
  [ -z "$found" ] || fail "a shell evaluated a name: $found"
  no_temporaries "$d"
  note "ok: hostile names through bake and render (path lengths up to ${#deep} bytes)"
  ;;

longrun)
  # 200 frames baked in one process (shaft-bake --frames): peak RSS after the first 20
  # frames stays within 3%, and the open file descriptors do not grow.
  mkdir seq
  "$BAKE" recipe.json -o 'seq/f.####.vdb' --frames 1-200 --set domain.voxel_size=0.03 2>bake.err &
  watch_long_run $! "grep -o 'frame [0-9]* (' bake.err | tail -1 | tr -dc 0-9"
  wait $pid || fail "the sequence bake failed: $(tail -2 bake.err)"
  [ "$(ls seq | wc -l)" = 200 ] || fail "expected 200 frames, found $(ls seq | wc -l)"
  check_long_run
  ;;

renderlong)
  # 200 frames rendered in one process (shaft-render --frames, the camera and the light keyed
  # so that every frame differs): peak RSS after the first 20 frames stays within 3%, the open
  # file descriptors do not grow. Progress is read from the finished EXRs.
  mkdir rseq
  cat >long.json <<EOF
{"version": 1,
 "camera": {"from": [0.64, -3.0, 0.64], "to": [0.64, 0.64, 0.64], "fov": 40, "resolution": [32, 24]},
 "lights": [{"type": "spot", "position": [0.64, 0.64, 4.0], "direction": [0, 0, -1], "cone_angle": 20, "intensity": 10}],
 "volume": {"path": "$work/dust.vdb"},
 "render": {"preset": "draft"},
 "keys": {"camera.from": [{"frame": 1, "value": [0.64, -3.0, 0.64]}, {"frame": 200, "value": [2.5, -2.0, 1.2]}],
          "lights.0.intensity": [{"frame": 1, "value": 10}, {"frame": 200, "value": 2}]}}
EOF
  "$RENDER" long.json -o 'rseq/f.####.exr' --frames 1-200 --quiet 2>render.err &
  watch_long_run $! "ls rseq | grep -c 'exr\$'"
  wait $pid || fail "the sequence render failed: $(tail -2 render.err)"
  [ "$(ls rseq | grep -c '\.exr$')" = 200 ] || fail "expected 200 frames, found $(ls rseq | wc -l)"
  check_long_run
  ;;

*)
  fail "unknown case $case_name"
  ;;
esac
echo "PASS [$case_name]"
