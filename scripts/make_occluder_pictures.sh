#!/usr/bin/env bash
# The moving-occluder pictures of docs/animation.md: the default scene with a post outside
# its window sliding across the sunlight (geometry.21.translate keyed 0.6 world units a
# frame at 12 fps), frame 2 rendered with the shutter closed and with a shutter of half a
# frame (the post, its shadow and the shaft's edge blurred over the 4 shutter slices);
# docs/anim/occluder_{sharp,blur}.png.
#   bash scripts/make_occluder_pictures.sh [SPP (default 16)]
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
spp=${1:-16}
build=${SHAFT_BUILD:-$root/build}
work=$(mktemp -d /tmp/shaft-occluder.XXXXXX)
trap 'rm -rf "$work"' EXIT

grid=$root/grids/default_dust.vdb
[ -f "$grid" ] || "$build/shaft-bake" "$root/grids/default.recipe.json" -o "$grid" --quiet
/usr/bin/python3 - "$root/grids/default_scene.json" "$work/scene.json" "$grid" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
s["camera"]["resolution"] = [320, 180]
s["volume"] = {"path": sys.argv[3]}
s["geometry"].append({"type": "box", "min": [2.45, -0.12, 0.8], "max": [2.55, 0.12, 2.0],
                      "albedo": [0.5, 0.48, 0.45]})
n = len(s["geometry"]) - 1
s["keys"] = {"fps": 12, "start_frame": 1,
             "geometry.%d.translate" % n: [{"frame": 1, "value": [0, -0.6, 0]}, {"frame": 3, "value": [0, 0.6, 0]}]}
json.dump(s, open(sys.argv[2], "w"), indent=1)
PY
mkdir -p "$root/docs/anim"
for look in sharp blur; do
  extra=()
  [ "$look" = blur ] && extra=(--set 'camera.shutter=[-0.25,0.25]')
  "$build/shaft-render" "$work/scene.json" -o "$work/$look.####.exr" --preview "$work/$look.####.png" \
    --frames 2 --quiet --set render.spp="$spp" "${extra[@]}"
  cp "$work/$look.0002.png" "$root/docs/anim/occluder_$look.png"
done
echo "make_occluder_pictures: wrote docs/anim/occluder_{sharp,blur}.png ($spp spp)" >&2
