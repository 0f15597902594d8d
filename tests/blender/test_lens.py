"""Blender's depth of field and motion blur exported to shaft's camera.

A 50 mm camera at f/2.8 focused by distance, then by a focus object (its depth along the view,
not its distance); the shutter at each of Cycles' three positions; a shutter beyond shaft's
[-1, 1] frames is refused; DOF and motion blur off export a pinhole with a closed shutter
(no keys at all: bit-identical to before). The exported scene renders with shaft-render.
A moving occluder's world matrix becomes its item's geometry.N.translate/rotate/scale keys.

Usage: blender -b --factory-startup --python tests/blender/test_lens.py -- --build BUILD
"""

import json
import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import blender_fixtures as fx  # noqa: E402

import bpy  # noqa: E402
from mathutils import Vector  # noqa: E402

from shaft_blender import exporter, importer  # noqa: E402
from shaft_blender import keys as K  # noqa: E402

A = fx.args()
OUT = A["out"]
check = fx.check


def export(name):
    p = os.path.join(OUT, name, "scene.json")
    os.makedirs(os.path.dirname(p), exist_ok=True)
    return exporter.export_scene(p, log=lambda m: print(m, file=sys.stderr)), p


fx.bake_box_dust(A["build"], os.path.join(OUT, "dust.vdb"), (-0.5, -0.5, 0), (0.5, 0.5, 1), voxel=0.1)
fx.empty_scene()
fx.light("POINT", (1, -1, 2.5), energy=75.0)
cam_ob = fx.camera((0, -4, 0.5), (0, 0, 0.5), lens=50.0, res=(48, 32))
fx.volume(os.path.join(OUT, "dust.vdb"))
sc = bpy.context.scene

# Off: no lens keys, no shutter.
doc, _ = export("off")
check(not any(k in doc["camera"] for k in ("aperture", "focus_distance", "shutter")),
      "DOF and motion blur off: a pinhole, no shutter (%s)" % sorted(doc["camera"]))

# Focus by distance: radius F / (2N) = 50 mm / 5.6 = 8.93 mm (Blender holds lens and f-stop as float32).
cam = cam_ob.data
cam.dof.use_dof = True
cam.dof.aperture_fstop = 2.8
cam.dof.focus_distance = 3.25
doc, p = export("distance")
check(math.isclose(doc["camera"]["aperture"], 0.05 / 5.6, rel_tol=1e-6),
      "aperture = 50 mm / (2 * 2.8) = %.6g m (%s)" % (0.05 / 5.6, doc["camera"]["aperture"]))
check(math.isclose(doc["camera"]["focus_distance"], 3.25, rel_tol=1e-6),
      "focus_distance 3.25 (%s)" % doc["camera"]["focus_distance"])
fx.shaft_render(A["build"], p, os.path.join(OUT, "distance.exr"), "--set", "render.spp=2")

# A scene unit of 1 cm: the same lens is 100 times larger in Blender units.
sc.unit_settings.scale_length = 0.01
doc, _ = export("centimetres")
check(math.isclose(doc["camera"]["aperture"], 5.0 / 5.6, rel_tol=1e-6),
      "unit scale 0.01: aperture %.6g Blender units (%s)" % (5.0 / 5.6, doc["camera"]["aperture"]))
sc.unit_settings.scale_length = 1.0

# Focus object: 3 units ahead and 1 to the side -> its depth along the view, 3.
target = bpy.data.objects.new("focus", None)
target.location = (1.0, -1.0, 0.5)
sc.collection.objects.link(target)
cam.dof.focus_object = target
doc, _ = export("object")
check(math.isclose(doc["camera"]["focus_distance"], 3.0, rel_tol=1e-6),
      "focus object: depth along the view 3 (%s)" % doc["camera"]["focus_distance"])

# Motion blur: Cycles' shutter positions.
sc.render.use_motion_blur = True
sc.render.motion_blur_shutter = 0.5
for position, want in (("CENTER", [-0.25, 0.25]), ("START", [0.0, 0.5]), ("END", [-0.5, 0.0])):
    sc.cycles.motion_blur_position = position
    doc, _ = export("shutter_" + position.lower())
    check(all(math.isclose(a, b, abs_tol=1e-7) for a, b in zip(doc["camera"]["shutter"], want)),
          "shutter 0.5 at %s: %s (%s)" % (position, want, doc["camera"]["shutter"]))
sc.cycles.motion_blur_position = "START"
sc.render.motion_blur_shutter = 1.5
try:
    export("long_shutter")
    check(False, "a shutter of 1.5 frames from the frame start is refused")
except exporter.ExportError as e:
    check("within [-1, 1] frames" in str(e), "a shutter beyond [-1, 1] frames is refused: %s" % e)

# Export -> import -> export keeps the lens and the shutter.
sc.render.motion_blur_shutter = 0.5
sc.cycles.motion_blur_position = "CENTER"
cam.dof.focus_object = None
a, _ = export("before_import")
importer.import_scene(os.path.join(OUT, "before_import", "scene.json"))
b, _ = export("after_import")
for k in ("aperture", "focus_distance", "shutter"):
    va, vb = a["camera"][k], b["camera"][k]
    same = all(math.isclose(x, y, rel_tol=1e-5, abs_tol=1e-7) for x, y in zip(va, vb)) if isinstance(va, list) \
        else math.isclose(va, vb, rel_tol=1e-5)
    check(same, "export -> import -> export: camera.%s %s == %s" % (k, va, vb))

# A moving occluder: its world matrix over frames 1-5 becomes keys on its item (the OBJ in
# object space). shaft's rule (the importer's geometry_mesh: scale, rotations about X, Y, Z,
# translate) applied to the OBJ with the keys at every frame lands on Blender's world
# vertices; the scene renders a motion-blurred frame with shaft-render --frames.
sc.frame_start, sc.frame_end = 1, 5
occ = fx.box("occluder", (-0.3, -0.2, 1.4), (0.3, 0.2, 1.5), rotation=(0.1, 0.2, 0.3))
for f in (1, 5):
    if f == 5:
        occ.location.x += 0.5
        occ.rotation_euler.z += 0.6
        occ.scale.x *= 1.5
    for path in ("location", "rotation_euler", "scale"):
        occ.keyframe_insert(path, frame=f)
sc.frame_set(3)
doc, p = export("moving")
items = [i for i, g in enumerate(doc["geometry"]) if "occluder" in g["path"]]
check(len(items) == 1, "the occluder is one item (%s)" % items)
i = items[0]
keys = doc.get("keys", {})
want = {"geometry.%d.%s" % (i, k) for k in ("translate", "rotate", "scale")}
check(want <= set(keys), "keys %s (%s)" % (sorted(want), sorted(keys)))
worst = 0.0
for f in range(1, 6):
    sc.frame_set(f)
    g = dict(doc["geometry"][i])
    for k in ("translate", "rotate", "scale"):
        g[k] = K.track_at(keys, "geometry.%d.%s" % (i, k), f)
    verts, _ = importer.geometry_mesh(g, os.path.dirname(p))
    mw = occ.evaluated_get(bpy.context.evaluated_depsgraph_get()).matrix_world
    truth = sorted(tuple(mw @ v.co) for v in occ.data.vertices)
    worst = max(worst, max(max(abs(a - b) for a, b in zip(u, w)) for u, w in zip(sorted(map(tuple, verts)), truth)))
check(worst < 1e-5, "frames 1-5: the keyed item's vertices = Blender's world vertices (worst %.1e)" % worst)
sc.frame_set(3)
render = [os.path.join(A["build"], "shaft-render"), p, "--frames", "3", "--quiet", "--set", "render.lens_spp=8"]
fx.run(render + ["-o", os.path.join(OUT, "open.####.exr")])
fx.run(render + ["-o", os.path.join(OUT, "closed.####.exr"), "--set", "camera.shutter=[0,0]"])
io_open, io_closed = (fx.read_exr(os.path.join(OUT, n + ".0003.exr"))["Io.R"] for n in ("open", "closed"))
differ = int((io_open != io_closed).sum())
check(differ > 0, "frame 3 renders with the shutter open and closed; the moving occluder's shadow differs in %d "
      "Io values" % differ)

fx.finish(fx.failures)
