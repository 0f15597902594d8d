#!/usr/bin/env bash
# Renders every bundled scene (grids/*scene*.json, grids/fig5_*.json without the recipes)
# × preset (draft, preview, final) × model (shaft, physical) with two builds' shaft-render
# and compares each pair bit for bit (`shaft-diff --exact`, every channel of every layer).
#
#   scripts/check_identical.sh REF_BIN_DIR NEW_BIN_DIR [WORK_DIR]
#
# REF_BIN_DIR / NEW_BIN_DIR hold shaft-render (and shaft-bake, shaft-diff); the grids the
# scenes name are baked with REF_BIN_DIR's shaft-bake when grids/*.vdb is missing. Renders
# are small (SHAFT_CHECK_RESOLUTION, default [160,90]) and go to WORK_DIR (default
# out/identical: ref/ and new/). Each build uses a Sun05 table cache of its own. A case both
# builds refuse the same way (same exit code) counts as identical; the paper's model on a
# grid without directions (the fog) renders with model.is_gain=0. Exit 0 if every case is identical, 1 if any differs, 2 on bad arguments.
set -uo pipefail
if [ $# -lt 2 ] || [ ! -x "$1/shaft-render" ] || [ ! -x "$2/shaft-render" ]; then
  echo "usage: $0 REF_BIN_DIR NEW_BIN_DIR [WORK_DIR] (each with an executable shaft-render)" >&2
  exit 2
fi
ref=$(cd "$1" && pwd); new=$(cd "$2" && pwd)
root=$(cd "$(dirname "$0")/.." && pwd)
work=${3:-$root/out/identical}
resolution=${SHAFT_CHECK_RESOLUTION:-[160,90]}
mkdir -p "$work/ref" "$work/new" "$work/cache-ref" "$work/cache-new"
diff_tool="$new/shaft-diff"; [ -x "$diff_tool" ] || diff_tool="$ref/shaft-diff"

# The grids the bundled scenes read (scripts/demo.sh bakes the same).
for pair in default:default_dust fig5_mu2:fig5_mu2 fig5_mu0:fig5_mu0 fog:fog; do
  recipe=$root/grids/${pair%%:*}.recipe.json; grid=$root/grids/${pair##*:}.vdb
  if [ ! -f "$grid" ]; then
    echo "check_identical: baking $grid" >&2
    "$ref/shaft-bake" "$recipe" -q -o "$grid" || { echo "check_identical: cannot bake $grid" >&2; exit 2; }
  fi
done

cases=0; same=0; failed=0
for scene in "$root"/grids/*scene*.json "$root"/grids/fig5_*.json; do
  case "$scene" in *.recipe.json) continue ;; esac
  name=$(basename "$scene" .json)
  for preset in draft preview final; do
    for model in shaft physical; do
      id="$name.$preset.$model"; cases=$((cases + 1))
      args=("$scene" --preset "$preset" --set "model.name=$model" --set "camera.resolution=$resolution" -q)
      SHAFT_CACHE_DIR="$work/cache-ref" "$ref/shaft-render" "${args[@]}" -o "$work/ref/$id.exr" \
        2>"$work/ref/$id.log"; rc_ref=$?
      if [ "$rc_ref" -eq 2 ] && [ "$model" = shaft ] && grep -q 'model.is_gain=0' "$work/ref/$id.log"; then
        # A grid without directions (the fog): the paper's model without its I_s term.
        id="$id.no_is"; args+=(--set model.is_gain=0)
        SHAFT_CACHE_DIR="$work/cache-ref" "$ref/shaft-render" "${args[@]}" -o "$work/ref/$id.exr" \
          2>"$work/ref/$id.log"; rc_ref=$?
      fi
      SHAFT_CACHE_DIR="$work/cache-new" "$new/shaft-render" "${args[@]}" -o "$work/new/$id.exr" \
        2>"$work/new/$id.log"; rc_new=$?
      if [ "$rc_ref" -ne 0 ] || [ "$rc_new" -ne 0 ]; then
        if [ "$rc_ref" -eq "$rc_new" ]; then
          echo "same     $id (both exit $rc_ref: $(head -c 160 "$work/ref/$id.log" | head -n 1))"
          same=$((same + 1))
        else
          echo "DIFFERS  $id (exit $rc_ref vs $rc_new)"; failed=$((failed + 1))
        fi
        continue
      fi
      if "$diff_tool" --exact "$work/new/$id.exr" "$work/ref/$id.exr" >"$work/new/$id.diff" 2>&1; then
        echo "same     $id"; same=$((same + 1))
      else
        echo "DIFFERS  $id: $(head -n 1 "$work/new/$id.diff")"; failed=$((failed + 1))
      fi
    done
  done
done
echo "check_identical: $same of $cases identical, $failed differ ($ref vs $new)"
[ "$failed" -eq 0 ]
