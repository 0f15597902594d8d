"""The `shaft` Python module inside Blender 3.4 (its Python is Debian's 3.11): imported from
the build tree, it bakes, renders and writes the EXR shaft-render writes for the same scene.

Usage: blender -b --factory-startup --python tests/blender/test_python_module.py -- --build BUILD
"""
import json
import os
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import blender_fixtures as fx  # noqa: E402

A = fx.args()
OUT = A["out"]
check = fx.check
sys.path.insert(0, os.path.join(A["build"], "python"))
os.environ.setdefault("SHAFT_CACHE_DIR", os.path.join(A["build"], "test-cache"))
import shaft  # noqa: E402

check(sys.version_info[:2] == (3, 11), "Blender's Python is 3.11: %s" % sys.version.split()[0])
grids = shaft.bake({"domain": {"min": [-0.5, -0.5, 0.2], "max": [0.5, 0.5, 1.2]}}, seed=5, threads=2)
vdb = os.path.join(OUT, "dust.vdb")
grids.write(vdb)
check(shaft.read(vdb).active_voxels == grids.active_voxels > 0, "bake, write and read back: %d voxels" % grids.active_voxels)
doc = {"camera": {"from": [0, -3, 1], "to": [0, 0, 0.7], "resolution": [96, 54]},
       "lights": [{"type": "directional", "direction": [-0.5, 0.3, -0.8], "intensity": 3}],
       "geometry": [{"type": "quad", "corner": [-2, -2, 0], "u": [4, 0, 0], "v": [0, 4, 0]}],
       "volume": {"path": "dust.vdb"}}
scene_path = os.path.join(OUT, "scene.json")
with open(scene_path, "w") as f:
    json.dump(doc, f)
mine = os.path.join(OUT, "module.exr")
frame = shaft.Renderer(shaft.Scene(scene_path), threads=2).render()
frame.write_exr(mine)
check(frame.beauty.shape == (54, 96, 4) and float(frame.io.max()) > 0, "a frame with light in the dust")
cli = os.path.join(OUT, "cli.exr")
subprocess.run([os.path.join(A["build"], "shaft-render"), scene_path, "-o", cli, "-q"], check=True)
r = subprocess.run([os.path.join(A["build"], "shaft-diff"), "--exact", cli, mine], capture_output=True, text=True)
check(r.returncode == 0, "shaft-diff --exact: the module's EXR is shaft-render's: %s" % (r.stdout + r.stderr).strip())
try:
    shaft.Scene(scene_path)["model.k_c"] = -1
    check(False, "a bad value raises InputError")
except shaft.InputError as e:
    check("model.k_c" in str(e), "a bad value raises InputError: %s" % e)
fx.finish(fx.failures)
