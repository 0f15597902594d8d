#!/usr/bin/env bash
# scripts/farm/shaft-farm without a cluster: the sbatch commands it would submit (array
# size, per-task dependencies), its tasks run by hand (fault injection → 75 once, bad input
# → 2, runtime failures → 75 then 3 after the retries, reruns skip finished tiles), its merge
# (bit-identical to a single-process render, refused when a tile is missing) and, when
# OpenImageIO's oiiotool is installed, an independent reassembly of the tiles.
# Usage: farm_tool_test.sh BUILD_DIR [WORK_DIR]
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
build=$(cd "${1:?usage: farm_tool_test.sh BUILD_DIR [WORK_DIR]}" && pwd)
work=${2:-$build/farm-tool-test}
farm=$here/shaft-farm
rm -rf "$work" && mkdir -p "$work"
fail() { echo "farm_tool_test: FAIL: $*" >&2; exit 1; }
expect_rc() {  # expect_rc CODE CMD...: runs CMD, fails unless it exits with CODE
  local want=$1 rc=0; shift
  "$@" >"$work/last.out" 2>"$work/last.err" || rc=$?
  [ "$rc" = "$want" ] || fail "$* exited $rc, expected $want: $(tail -3 "$work/last.err")"
}

shot=$work/shot
bash "$here/make_test_shot.sh" "$build" "$shot" 48 27
mkdir -p "$shot/out"

# ---- submit --dry-run: one array, one merge per frame on exactly its tasks -------------
expect_rc 0 "$farm" submit "$shot/shot.####.json" -o "$shot/out/shot.####.exr" --frames 1-3 --tiles 4 \
  --frames-per-task 1 --bin "$build" --dry-run
grep -q -- '--array=0-11 ' "$work/last.out" || fail "array: $(cat "$work/last.out")"
grep -q -- '--dependency=afterok:DRYRUN_4:DRYRUN_5:DRYRUN_6:DRYRUN_7 .*merge .* 2'"'"'$' "$work/last.out" ||
  fail "frame 2's merge dependency: $(cat "$work/last.out")"
[ "$(grep -c -- '--dependency' "$work/last.out")" = 3 ] || fail "expected 3 merge jobs"
# Two frames per task: frames 1-3 → 2 chunks × 4 tiles; frame 3 depends on tasks 4..7.
expect_rc 0 "$farm" submit "$shot/shot.####.json" -o "$shot/out/shot.####.exr" --frames 1-3 --tiles 4 \
  --frames-per-task 2 --bin "$build" --dry-run
grep -q -- '--array=0-7 ' "$work/last.out" || fail "chunked array: $(cat "$work/last.out")"
grep -q -- '--dependency=afterok:DRYRUN_4:DRYRUN_5:DRYRUN_6:DRYRUN_7 .* 3'"'"'$' "$work/last.out" ||
  fail "chunked frame 3's dependency: $(cat "$work/last.out")"
# Bad submissions: exit 2 with a message naming what is wrong.
expect_rc 2 "$farm" submit "$shot/shot.####.json" -o "$shot/out/shot.exr" --frames 1-3 --bin "$build" --dry-run
grep -q "need a '####' frame number in the output" "$work/last.err" || fail "$(cat "$work/last.err")"
expect_rc 2 "$farm" submit "$shot/shot.####.json" -o "$shot/out/shot.####.exr" --frames 1-4 --bin "$build" --dry-run
grep -q "shot.0004.json: scene of frame 4 does not exist" "$work/last.err" || fail "$(cat "$work/last.err")"
expect_rc 2 "$farm" submit "$shot/shot.####.json" -o "$shot/out/shot.####.exr" --frames 3-1 --bin "$build" --dry-run

# ---- the tasks by hand (the plan of the last good dry run: 2 frames × 4 tiles, 1 per task)
expect_rc 0 "$farm" submit "$shot/shot.####.json" -o "$shot/out/shot.####.exr" --frames 1-2 --tiles 4 \
  --bin "$build" --dry-run
plan=$shot/out/farm/plan.json
export SHAFT_FARM_FAIL_ONCE=2:1
expect_rc 75 "$farm" task "$plan" --index 5
grep -q 'frame 2 tile 1/4: injected transient failure' "$work/last.err" || fail "$(cat "$work/last.err")"
for i in $(seq 0 7); do expect_rc 0 "$farm" task "$plan" --index "$i"; done
grep -q 'frame 2 tile 3/4: done' "$work/last.err" || fail "task 7's log: $(cat "$work/last.err")"
unset SHAFT_FARM_FAIL_ONCE
expect_rc 0 "$farm" task "$plan" --index 5
grep -q 'is already this render' "$work/last.err" || fail "a rerun rendered again: $(cat "$work/last.err")"
expect_rc 2 "$farm" task "$plan" --index 8

for f in 1 2; do
  expect_rc 0 "$farm" merge "$plan" $f
  "$build/shaft-render" "$shot/shot.000$f.json" -o "$shot/single.000$f.exr" --quiet
  expect_rc 0 "$build/shaft-diff" --exact "$shot/out/shot.000$f.exr" "$shot/single.000$f.exr"
done

# OpenImageIO reassembles the tiles independently: sum of four images that are zero
# outside their data windows.
if command -v oiiotool >/dev/null; then
  t=$shot/out/farm/tiles
  oiiotool "$t/shot.0002.tile-0-of-4.exr" "$t/shot.0002.tile-1-of-4.exr" --add "$t/shot.0002.tile-2-of-4.exr" --add \
    "$t/shot.0002.tile-3-of-4.exr" --add -d float -o "$shot/oiio.0002.exr"
  expect_rc 0 "$build/shaft-diff" --exact "$shot/oiio.0002.exr" "$shot/out/shot.0002.exr"
else
  echo "farm_tool_test: oiiotool not installed; skipping the OpenImageIO cross-check" >&2
fi

# A missing tile: the merge refuses (exit 2), names the pixels, keeps the old frame.
before=$(md5sum <"$shot/out/shot.0001.exr")
rm "$shot/out/farm/tiles/shot.0001.tile-2-of-4.exr"
expect_rc 2 "$farm" merge "$plan" 1
grep -q 'shot.0001.tile-2-of-4.exr: no such tile file' "$work/last.err" || fail "$(cat "$work/last.err")"
[ "$(md5sum <"$shot/out/shot.0001.exr")" = "$before" ] || fail "a failed merge changed the frame"

# Bad input is not retried (exit 2); a runtime failure is (75) until --max-retries, then 3.
printf '{ "version": 1, "camera": { "fov": "wide" } }\n' >"$shot/broken.0001.json"
expect_rc 0 "$farm" submit "$shot/broken.####.json" -o "$shot/out/broken.####.exr" --tiles 2 --bin "$build" \
  --farm-dir "$work/broken" --dry-run
expect_rc 2 "$farm" task "$work/broken/plan.json" --index 0
grep -q 'bad input (exit 2); not retried' "$work/last.err" || fail "$(cat "$work/last.err")"
mkdir -p "$work/fakebin"
printf '#!/bin/sh\necho "shaft-render: error: disk full" >&2\nexit 3\n' >"$work/fakebin/shaft-render"
cp "$build/shaft-merge" "$work/fakebin/"
chmod +x "$work/fakebin/shaft-render"
expect_rc 0 "$farm" submit "$shot/shot.####.json" -o "$shot/out/io.####.exr" --frames 1 --tiles 2 \
  --bin "$work/fakebin" --farm-dir "$work/io" --max-retries 2 --dry-run
SLURM_RESTART_COUNT=1 expect_rc 75 "$farm" task "$work/io/plan.json" --index 0
SLURM_RESTART_COUNT=2 expect_rc 3 "$farm" task "$work/io/plan.json" --index 0

# ---- shaft-farm bake: one array of frame chunks; a chunk's task bakes its frames in order,
# skips the finished ones on a rerun, and each frame equals the same frame baked alone.
cat >"$shot/swirl.recipe.json" <<'EOF'
{ "version": 1, "seed": 5,
  "domain": { "min": [0, 0, 0], "max": [0.3, 0.3, 0.3], "voxel_size": 0.02 },
  "direction": { "model": "uniform" },
  "motion": { "fps": 12, "wind": [0.05, 0, 0], "checkpoint": 0.1,
              "turbulence": { "amplitude": 0.1, "length_scale": 0.3 } } }
EOF
mkdir -p "$shot/grids"
expect_rc 0 "$farm" bake "$shot/swirl.recipe.json" -o "$shot/grids/swirl.####.vdb" --frames 1-5 --frames-per-task 2 \
  --bin "$build" --dry-run
grep -q -- '--array=0-2 .*--job-name=shaft-bake' "$work/last.out" || fail "bake array: $(cat "$work/last.out")"
bplan=$shot/grids/farm/bake-plan.json
export SHAFT_FARM_FAIL_ONCE=3:bake
expect_rc 75 "$farm" task "$bplan" --index 1
grep -q 'bake frames 3..4: injected transient failure' "$work/last.err" || fail "$(cat "$work/last.err")"
for i in 0 1 2; do expect_rc 0 "$farm" task "$bplan" --index "$i"; done
unset SHAFT_FARM_FAIL_ONCE
expect_rc 0 "$farm" task "$bplan" --index 1
grep -q '0 frame(s) written, 2 skipped' "$work/last.err" || fail "a bake rerun baked again: $(cat "$work/last.err")"
expect_rc 2 "$farm" task "$bplan" --index 3
for f in 4 5; do
  "$build/shaft-bake" "$shot/swirl.recipe.json" -q -o "$shot/alone.####.vdb" --frames $f
  # Bit for bit past the file's random UUID (bytes 21..56 of an OpenVDB header).
  cmp -i 57 "$shot/grids/swirl.000$f.vdb" "$shot/alone.000$f.vdb" || fail "farm-baked frame $f differs from it baked alone"
done
expect_rc 2 "$farm" bake "$shot/swirl.recipe.json" -o "$shot/grids/swirl.vdb" --frames 1-5 --bin "$build" --dry-run
grep -q "expected one run of '#'" "$work/last.err" || fail "$(cat "$work/last.err")"
expect_rc 2 "$farm" bake "$shot/nothing.json" -o "$shot/grids/swirl.####.vdb" --bin "$build" --dry-run
grep -q "nothing.json: recipe does not exist" "$work/last.err" || fail "$(cat "$work/last.err")"
printf '{ "version": 1, "domain": { "voxel_size": -1 } }\n' >"$shot/bad.recipe.json"
expect_rc 0 "$farm" bake "$shot/bad.recipe.json" -o "$shot/grids/bad.####.vdb" --bin "$build" --farm-dir "$work/badbake" \
  --dry-run
expect_rc 2 "$farm" task "$work/badbake/bake-plan.json" --index 0
grep -q 'bad input (exit 2); not retried' "$work/last.err" || fail "$(cat "$work/last.err")"

# ---- names that bite (issue 17), bake -> render -> tiles -> merge: spaces, quotes, ';',
# $(...), backticks, non-ASCII, '%' (Slurm's log-name patterns), '#' in a directory, a
# leading '-', and an output name so long that its tile names pass NAME_MAX. The sbatch --wrap commands of a dry run are run through
# sh -c, as Slurm runs them: every output lands where asked and no shell evaluates a name.
cd "$work"
weird="$work/sp ace 'q' \"dq\" ; \$(touch PWNED) \`touch PWNED2\` ü日本 50% #7/-lead"
mkdir -p "$weird/out"
vdb='-dust $(touch PWNED3).vdb'
cp "$shot/dust.recipe.json" "$weird/-recipe \$(touch PWNED4).json"
(cd "$weird" && "$build/shaft-bake" -q -o "$vdb" -- "-recipe \$(touch PWNED4).json") || fail "bake in the hostile directory"
long=$(printf 'o%.0s' $(seq 240))
/usr/bin/python3 - "$shot" "$weird" "$vdb" <<'PY'
import json, sys
shot, weird, vdb = sys.argv[1:]
for f in (1, 2):
    doc = json.load(open(f"{shot}/shot.000{f}.json"))
    doc["volume"]["path"] = vdb
    json.dump(doc, open(f"{weird}/-shot ;$(x) ü.000{f}.json", "w"))
PY
scene="$weird/-shot ;\$(x) ü.####.json"
out="$weird/out/-$long.####.exr"
expect_rc 0 "$farm" submit "$scene" -o "$out" --frames 1-2 --tiles 2 --bin "$build" --dry-run
/usr/bin/python3 - "$work/last.out" "$weird/out/farm/logs" >"$work/wraps" <<'PY' ||
import shlex, sys
lines = [l for l in open(sys.argv[1]) if l.startswith("sbatch ")]
logs = sys.argv[2]
for l in lines:
    args = shlex.split(l)
    outs = [a[len("--output="):] for a in args if a.startswith("--output=")]
    # Slurm expands '%' patterns in --output: the directory's own '%' must come doubled.
    if not outs or not outs[0].startswith(logs.replace("%", "%%") + "/"):
        sys.exit("bad --output: %s" % outs)
    wrap = [a[len("--wrap="):] for a in args if a.startswith("--wrap=")][0]
    sys.stdout.write(wrap + "\0")
PY
  fail "the dry run's sbatch commands: $(cat "$work/last.out")"
n=0
while IFS= read -r -d '' wrap; do
  if [ $n = 0 ]; then
    for i in 0 1 2 3; do
      SLURM_ARRAY_TASK_ID=$i sh -c "$wrap" 2>"$work/wrap.err" || fail "task $i through sh -c: $(tail -3 "$work/wrap.err")"
    done
  else
    sh -c "$wrap" 2>"$work/wrap.err" || fail "merge through sh -c: $(tail -3 "$work/wrap.err")"
  fi
  n=$((n + 1))
done <"$work/wraps"
[ $n = 3 ] || fail "expected one array and two merges, found $n sbatch commands"
for f in 1 2; do
  [ -s "$weird/out/-$long.000$f.exr" ] || fail "frame $f is not where asked: $(ls "$weird/out")"
  "$build/shaft-render" "$weird/-shot ;\$(x) ü.000$f.json" -o "$weird/single.000$f.exr" --quiet
  expect_rc 0 "$build/shaft-diff" --exact "$weird/out/-$long.000$f.exr" "$weird/single.000$f.exr"
done
for t in "$weird/out/farm/tiles/"*; do
  b=$(basename "$t")
  [ "$(printf '%s' "$b" | wc -c)" -le 255 ] || fail "tile name over NAME_MAX: $b"
done
[ "$(ls "$weird/out/farm/tiles" | wc -l)" = 4 ] || fail "expected 4 tiles: $(ls "$weird/out/farm/tiles")"
found=$(find "$work" "$build" -maxdepth 1 -name 'PWNED*'; find "$work" -name 'PWNED*')
[ -z "$found" ] || fail "a shell evaluated a name: $found"
# A '\' in the farm directory would turn off Slurm's log patterns: refused.
mkdir -p "$work/back\\slash"
expect_rc 2 "$farm" submit "$scene" -o "$out" --frames 1-2 --tiles 2 --bin "$build" --farm-dir "$work/back\\slash/farm" \
  --dry-run
grep -q "turns off Slurm's file name patterns" "$work/last.err" || fail "$(cat "$work/last.err")"
echo "farm_tool_test: PASS" >&2
