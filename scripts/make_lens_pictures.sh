#!/usr/bin/env bash
# The motion-blur and depth-of-field pictures of docs/animation.md: frame 2 of the drifting
# dust (grids/drift.recipe.json baked with --velocity) in the default scene's room, the
# camera panning (camera.to keyed across frames 1-3), rendered sharp, with a shutter of half
# a frame, and with a wide lens focused on the near dust; docs/anim/lens_{sharp,blur,dof}.png.
#   bash scripts/make_lens_pictures.sh [SPP (default 16)] [VOXEL (default 0.03)] [APERTURE (default 0.15)] [FOCUS (default 2)]
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
spp=${1:-16}
voxel=${2:-0.03}
aperture=${3:-0.15}
focus=${4:-2}
build=${SHAFT_BUILD:-$root/build}
work=$(mktemp -d /tmp/shaft-lens.XXXXXX)
trap 'rm -rf "$work"' EXIT

"$build/shaft-bake" "$root/grids/drift.recipe.json" --set domain.voxel_size="$voxel" --velocity \
  -o "$work/dust.####.vdb" --frames 2 --quiet
/usr/bin/python3 - "$root/grids/default_scene.json" "$work/scene.json" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
s["camera"]["resolution"] = [320, 180]
s["volume"] = {"path": "dust.####.vdb"}
to = s["camera"]["to"]
# A pan: camera.to moves 0.3 world units a frame sideways (about 5 degrees a frame).
s["keys"] = {"fps": 12, "start_frame": 1,
             "camera.to": [{"frame": 1, "value": [to[0] - 0.06, to[1] - 0.3, to[2]]},
                           {"frame": 3, "value": [to[0] + 0.06, to[1] + 0.3, to[2]]}]}
json.dump(s, open(sys.argv[2], "w"), indent=1)
PY
mkdir -p "$root/docs/anim"
for look in sharp blur dof; do
  extra=()
  [ "$look" = blur ] && extra=(--set 'camera.shutter=[-0.25,0.25]')
  [ "$look" = dof ] && extra=(--set "camera.aperture=$aperture" --set "camera.focus_distance=$focus")
  "$build/shaft-render" "$work/scene.json" -o "$work/$look.####.exr" --preview "$work/$look.####.png" \
    --frames 2 --quiet --set render.spp="$spp" "${extra[@]}"
  cp "$work/$look.0002.png" "$root/docs/anim/lens_$look.png"
done
echo "make_lens_pictures: wrote docs/anim/lens_{sharp,blur,dof}.png ($spp spp)" >&2
