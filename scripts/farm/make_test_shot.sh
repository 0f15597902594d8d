#!/usr/bin/env bash
# Writes a small shot for the farm tests into DIR: a baked 20³ dust box (dust.vdb) and three
# scene files (shot.0001.json .. shot.0003.json) whose camera moves from frame to frame.
# I_s is off: no process spends its first second building the Sun05 table, so the farm
# tests stay fast (the region tests cover I_s).
# Usage: make_test_shot.sh BUILD_DIR DIR [WIDTH HEIGHT]
set -euo pipefail
build=$1 dir=$2 w=${3:-64} h=${4:-36}
mkdir -p "$dir"
cat >"$dir/dust.recipe.json" <<'EOF'
{
  "version": 1,
  "seed": 3,
  "domain": { "shape": "box", "min": [-0.5, -0.5, 0.0], "max": [0.5, 0.5, 1.0], "voxel_size": 0.05 },
  "density": { "model": "lognormal", "mu": 0.5, "sigma": 0.5, "x_min": 0.0, "x_max": 10.0,
               "drivers": [ { "type": "white" } ] },
  "direction": { "model": "uniform" }
}
EOF
"$build/shaft-bake" "$dir/dust.recipe.json" -q -o "$dir/dust.vdb"
for f in 1 2 3; do
  x=$(awk "BEGIN { print -0.3 + 0.3 * $f }")
  cat >"$dir/shot.000$f.json" <<EOF
{
  "version": 1,
  "camera": { "from": [$x, -2.6, 0.7], "to": [0, 0, 0.5], "fov": 45, "resolution": [$w, $h] },
  "lights": [ { "type": "spot", "position": [0.2, 0.1, 2.5], "direction": [0, 0, -1], "cone_angle": 30,
                "intensity": 8.0 } ],
  "geometry": [
    { "type": "quad", "corner": [-2, -2, 0], "u": [4, 0, 0], "v": [0, 4, 0], "casts_shadow": false },
    { "type": "box", "min": [-0.1, -1, 1.6], "max": [0.05, 1, 1.65] }
  ],
  "volume": { "path": "dust.vdb" },
  "model": { "is_gain": 0 },
  "render": { "preset": "draft", "spp": 2, "seed": $f }
}
EOF
done
