"""Names that bite, through the Blender add-on (issue 17): a .blend, a volume file, object
names and an output directory holding spaces, both quotes, ';', $(...), backticks,
non-ASCII, '%', '#', a leading '-', and a scene name so long that the OBJ names beside it
pass NAME_MAX. The headless exporter writes the scene where asked (exit 0), every OBJ file
name fits in 255 bytes, the scene renders with shaft-render, the importer reads it back,
and no shell evaluates a name (no PWNED file appears).

Usage: blender -b --factory-startup --python tests/blender/test_names.py -- --build BUILD
"""

import json
import os
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import blender_fixtures as fx  # noqa: E402

import bpy  # noqa: E402
import numpy as np  # noqa: E402

from shaft_blender import importer  # noqa: E402

A = fx.args()
OUT = A["out"]
failures, check = fx.failures, fx.check


HOSTILE = "sp ace 'q' \"dq\" ; $(touch PWNED) `touch PWNED2` \u00fc\u65e5\u672c 50% #7"
D = os.path.join(OUT, HOSTILE, "-lead")
os.makedirs(os.path.join(D, "out 'x'"), exist_ok=True)
vdb = os.path.join(D, "-dust $(touch PWNED3).vdb")
fx.bake_box_dust(A["build"], vdb, (-0.5, -0.5, 0.0), (0.5, 0.5, 1.0), voxel=0.1)

fx.empty_scene()
fx.box("wall; $(touch PWNED4) \u00fc", (-2, 1, 0), (2, 1.2, 2), (0.6, 0.6, 0.6))
fx.box("-floor `x` %d", (-2, -2, -0.1), (2, 2, 0), (0.5, 0.5, 0.5))
fx.light("SPOT", (0, 0, 3), target=(0, 0, 0), energy=300.0)
fx.camera((0.5, -3.0, 1.0), (0, 0, 0.5), res=(32, 24))
fx.volume(vdb)
blend = os.path.join(D, "-shot ;$(touch PWNED5) \u00fc.blend")
bpy.ops.wm.save_as_mainfile(filepath=blend)

long_stem = "s" * 245  # + ".json" = 250 bytes; OBJ names beside it would pass 255
scene = os.path.join(D, "out 'x'", long_stem + ".json")
r = subprocess.run([bpy.app.binary_path, "-b", blend, "--factory-startup", "-noaudio", "--python",
                    os.path.join(fx.REPO, "tools", "blender", "shaft_export.py"), "--", "-o", scene],
                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=OUT)
check(r.returncode == 0 and os.path.isfile(scene), "headless export of a hostile .blend to a 250-byte name: exit %d %s"
      % (r.returncode, r.stderr[-400:] if r.returncode else ""))
if os.path.isfile(scene):
    doc = json.load(open(scene, encoding="utf-8"))
    names = [g["path"] for g in doc["geometry"]]
    sd = os.path.dirname(scene)
    check(len(names) == 2 and all(os.path.isfile(os.path.join(sd, n)) and len(os.fsencode(n)) <= 255 for n in names),
          "two OBJ files beside the scene, names within 255 bytes (%s)" % [len(os.fsencode(n)) for n in names])
    check(os.path.normpath(os.path.join(sd, doc["volume"]["path"])) == vdb, "volume path names the hostile .vdb (%s)"
          % doc["volume"]["path"])
    left = [n for n in os.listdir(sd) if n.endswith(".tmp")]
    check(not left, "no temporaries left beside the scene (%s)" % left)
    exr = os.path.join(D, "out 'x'", "-render $(touch PWNED6).exr")
    img = fx.shaft_render(A["build"], scene, exr, "--set", "render.preset=draft")
    check(img["R"].shape == (24, 32) and np.isfinite(img["R"]).all() and (img["depth.Z"] > 0).any(),
          "shaft-render renders it: surfaces seen")
    fx.empty_scene()
    importer.import_scene(scene, log=lambda m: print(m, file=sys.stderr))
    meshes = [o for o in bpy.context.scene.objects if o.type == "MESH"]
    vf = bpy.data.volumes[0].filepath if bpy.data.volumes else None
    check(len(meshes) == 2 and vf == vdb, "the importer reads it back (%d meshes, volume %s)" % (len(meshes), vf))
found = [os.path.join(dp, n) for dp, _, fs in os.walk(OUT) for n in fs if n.startswith("PWNED")]
found += [n for n in os.listdir(os.getcwd()) if n.startswith("PWNED")]
check(not found, "no shell evaluated a name (%s)" % found)
fx.finish(failures)
