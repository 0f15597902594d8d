#!/usr/bin/env bash
# The animated picture of docs/animation.md: the default scene's dust drifting through the
# shaft (grids/drift.recipe.json: wind, settle and turbulence), baked and rendered as a
# sequence, the EXRs' previews assembled into docs/anim/drift.gif (320×180).
#   bash scripts/make_animation.sh [FRAMES (default 36)] [VOXEL (default 0.03)]
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
frames=${1:-36}
voxel=${2:-0.03}
build=${SHAFT_BUILD:-$root/build}
work=$(mktemp -d /tmp/shaft-anim.XXXXXX)
trap 'rm -rf "$work"' EXIT
# The GIF is assembled by Pillow (python3-pil, installed with python3-matplotlib by
# scripts/setup-debian.sh); Debian's python3, which has it.
py=/usr/bin/python3
"$py" -c "import PIL" 2>/dev/null || { echo "make_animation: needs Pillow for $py (apt-get install python3-pil)" >&2; exit 2; }

"$build/shaft-bake" "$root/grids/drift.recipe.json" --set domain.voxel_size="$voxel" \
  -o "$work/dust.####.vdb" --frames "1-$frames" --quiet
"$py" - "$root/grids/default_scene.json" "$work/scene.json" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
s["camera"]["resolution"] = [320, 180]
s["volume"] = {"path": "dust.####.vdb"}
json.dump(s, open(sys.argv[2], "w"), indent=1)
PY
"$build/shaft-render" "$work/scene.json" -o "$work/out.####.exr" --preview "$work/out.####.png" \
  --frames "1-$frames" 2>&1 | grep -E "first frame|error" >&2
mkdir -p "$root/docs/anim"
"$py" - "$work" "$root/docs/anim/drift.gif" <<'PY'
import glob, sys
from PIL import Image
frames = [Image.open(p).convert("RGB") for p in sorted(glob.glob(sys.argv[1] + "/out.*.png"))]
# One palette for the whole sequence (the first frame's), so colours do not shimmer.
pal = frames[0].quantize(colors=256, method=Image.Quantize.MEDIANCUT)
seq = [f.quantize(palette=pal, dither=Image.Dither.NONE) for f in frames]
seq[0].save(sys.argv[2], save_all=True, append_images=seq[1:], duration=83, loop=0, optimize=False)
PY
echo "make_animation: wrote docs/anim/drift.gif ($frames frames)" >&2
