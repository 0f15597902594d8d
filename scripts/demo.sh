#!/usr/bin/env bash
# The README's main command: installs what is missing, builds, bakes the bundled default
# dust and prints a summary of the grids.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup-debian.sh
scripts/build.sh
mkdir -p out
./build/shaft-bake grids/default.recipe.json -o grids/default_dust.vdb
./build/shaft-bake grids/fig5_mu2.recipe.json -q -o grids/fig5_mu2.vdb
./build/shaft-bake grids/fig5_mu0.recipe.json -q -o grids/fig5_mu0.vdb
./build/shaft-bake grids/fog.recipe.json -q -o grids/fog.vdb   # the fog of grids/fog_scene.json (docs/peer.md)
if [ -x build/shaft-render ] && [ -f grids/default_scene.json ]; then
  ./build/shaft-render grids/default_scene.json -o out/default.exr --preview out/default.png
  echo "demo: wrote out/default.exr and out/default.png" >&2
else
  ./build/shaft-render --list-grids grids/default_dust.vdb 2>/dev/null || vdb_print -l grids/default_dust.vdb
fi
