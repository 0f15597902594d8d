"""Blender 3.4 imports shaft-bake's dust.####.vdb as a volume sequence (headless):
`blender -b --factory-startup --python tests/blender/test_vdb_sequence.py -- --build DIR --out DIR`.
Bakes three frames of a small moving recipe with a velocity grid, imports the first file
with Blender's own operator (sequence detection on), and checks that Blender sees a
three-frame sequence whose frame f loads dust.000f.vdb with the density, direction and
velocity grids."""

import json
import os
import subprocess
import sys

import bpy


def args():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    repo = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    out = {"build": os.path.join(repo, "build"), "out": None}
    for i, a in enumerate(argv[:-1]):
        if a in ("--build", "--out"):
            out[a[2:]] = os.path.abspath(argv[i + 1])
    out["out"] = out["out"] or os.path.join(out["build"], "test_output", "blender_vdb_sequence")
    os.makedirs(out["out"], exist_ok=True)
    return out


def fail(msg):
    print("blender_vdb_sequence: FAIL: " + msg, file=sys.stderr)
    sys.exit(1)


def main():
    a = args()
    d = a["out"]
    for f in os.listdir(d):
        if f.endswith(".vdb"):
            os.remove(os.path.join(d, f))
    recipe = {"domain": {"min": [0, 0, 0], "max": [0.4, 0.4, 0.4], "voxel_size": 0.02},
              "motion": {"fps": 24, "wind": [0.2, 0, 0]}}
    rpath = os.path.join(d, "recipe.json")
    with open(rpath, "w") as fh:
        json.dump(recipe, fh)
    subprocess.run([os.path.join(a["build"], "shaft-bake"), rpath, "-q", "--velocity", "--frames", "1-3",
                    "-o", os.path.join(d, "dust.####.vdb")], check=True)

    bpy.ops.wm.read_factory_settings(use_empty=True)
    names = [f"dust.{f:04d}.vdb" for f in (1, 2, 3)]
    bpy.ops.object.volume_import(filepath=os.path.join(d, names[0]), directory=d + os.sep,
                                 files=[{"name": n} for n in names])
    vols = [o for o in bpy.data.objects if o.type == "VOLUME"]
    if len(vols) != 1:
        fail(f"expected one volume object, got {len(vols)}")
    vol = vols[0].data
    if not vol.is_sequence:
        fail("the volume is not a sequence")
    if vol.frame_duration != 3:
        fail(f"sequence length {vol.frame_duration}, expected 3")
    scene = bpy.context.scene
    for f in (1, 2, 3):
        scene.frame_set(vol.frame_start + f - 1)
        vol.grids.load()
        path = bpy.path.abspath(vol.grids.frame_filepath)
        if os.path.basename(path) != names[f - 1]:
            fail(f"frame {f} loads {path}, expected {names[f - 1]}")
        grids = {g.name for g in vol.grids}
        if not {"density", "direction", "velocity"} <= grids:
            fail(f"frame {f}: grids {sorted(grids)}; expected density, direction, velocity")
    print("blender_vdb_sequence: ok: 3-frame sequence, grids density/direction/velocity per frame")


main()
