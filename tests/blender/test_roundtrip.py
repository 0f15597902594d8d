"""The add-on's export and import: what a .blend becomes, and export -> import -> export.

Builds a shot in Blender (a camera with VERTICAL sensor fit, non-square pixels and 50 %
resolution; point, spot and sun lights; a bevelled box, a two-material mesh, a mesh hidden
from the camera, one that casts no shadow, one disabled in renders; a translated, scaled
volume with a Principled Volume material), exports it and checks the scene against Blender's
own numbers (the camera frame from `Camera.view_frame`, evaluated bounding boxes, materials,
flags). Then imports it into an empty Blender scene, exports again, and compares the two
scenes to float tolerance (OBJ files compared by their vertices). Also: the headless command
line of docs/blender.md (exit 0, files beside the scene), and refusals (an area light, a
rotated volume, no camera) with exit status 2 and nothing written.

Usage: blender -b --factory-startup --python tests/blender/test_roundtrip.py -- --build BUILD
"""

import json
import math
import os
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import blender_fixtures as fx  # noqa: E402

import bpy  # noqa: E402
import numpy as np  # noqa: E402
from mathutils import Vector  # noqa: E402

from shaft_blender import exporter, importer  # noqa: E402

A = fx.args()
OUT = A["out"]
failures, check = fx.failures, fx.check
TOL = 1e-5


def build():
    fx.empty_scene()
    b = fx.box("bevelled", (-0.5, -0.5, 0), (0.5, 0.5, 1), (0.2, 0.4, 0.6), rotation=(0.1, 0.2, 0.3), modifier="BEVEL")
    b.modifiers["BEVEL"].width = 0.05
    two = fx.box("two_mats", (1, 0, 0), (2, 1, 0.5), (0.9, 0.1, 0.1))
    two.data.materials.append(fx.diffuse("green", (0.1, 0.9, 0.1)))
    for i, p in enumerate(two.data.polygons):
        p.material_index = i % 2
    hidden = fx.box("camera_hidden", (-2, 0, 0), (-1.5, 0.5, 2), (0.5, 0.5, 0.5))
    hidden.visible_camera = False
    noshadow = fx.box("no_shadow", (-3, -3, -0.1), (3, 3, 0), (0.7, 0.7, 0.7))
    noshadow.visible_shadow = False
    off = fx.box("disabled", (0, 2, 0), (1, 3, 1))
    off.hide_render = True
    fx.light("POINT", (1, -1, 2.5), energy=75.0, color=(1.0, 0.9, 0.8))
    fx.light("SPOT", (0, 0, 3), target=(0.3, 0.2, 0), energy=500.0, spot_size=math.radians(50), spot_blend=0.2)
    fx.light("SUN", (0, 0, 5), target=(1, 0.5, 0), energy=2.5)
    fx.camera((3, -4, 2), (0, 0, 0.5), lens=50.0, sensor_fit="VERTICAL", res=(160, 120), pixel_aspect=(1.0, 1.5))
    sc = bpy.context.scene
    sc.render.resolution_percentage = 50
    sc.camera.data.sensor_height = 20.0
    vol = fx.volume(os.path.join(OUT, "dust.vdb"), location=(0.1, -0.2, 0.3), scale=1.5, density=3.0)
    pv = vol.active_material.node_tree.nodes["Principled Volume"]
    pv.inputs["Anisotropy"].default_value = 0.3
    pv.inputs["Color"].default_value = (1, 1, 1, 1)


def load_obj(path):
    verts, faces = importer.read_obj(path)
    return np.array(verts), faces


def close(a, b):
    return np.allclose(np.asarray(a, float), np.asarray(b, float), rtol=TOL, atol=TOL)


def compare_scenes(a, pa, b, pb):
    """Differences between two exported scenes (OBJ files compared by content)."""
    diffs = []
    for k in ("from", "to", "up", "fov", "resolution", "pixel_aspect"):
        ca, cb = np.asarray(a["camera"][k], float), np.asarray(b["camera"][k], float)
        if k in ("from", "to", "up"):  # to/up: the same direction is the same camera
            if k != "from":
                fa = ca - (np.asarray(a["camera"]["from"]) if k == "to" else 0)
                fb = cb - (np.asarray(b["camera"]["from"]) if k == "to" else 0)
                ca, cb = fa / np.linalg.norm(fa), fb / np.linalg.norm(fb)
        if not close(ca, cb):
            diffs.append("camera.%s %s vs %s" % (k, a["camera"][k], b["camera"][k]))
    if len(a["lights"]) != len(b["lights"]):
        diffs.append("%d vs %d lights" % (len(a["lights"]), len(b["lights"])))
    for i, (la, lb) in enumerate(zip(a["lights"], b["lights"])):
        if set(la) != set(lb):
            diffs.append("lights[%d] keys %s vs %s" % (i, sorted(la), sorted(lb)))
        for k in la:
            if k in lb and (la[k] != lb[k] if isinstance(la[k], (str, bool)) else not close(la[k], lb[k])):
                diffs.append("lights[%d].%s %s vs %s" % (i, k, la[k], lb[k]))
    ga = sorted(a["geometry"], key=lambda g: g["path"])
    gb = sorted(b["geometry"], key=lambda g: g["path"])
    if len(ga) != len(gb):
        diffs.append("%d vs %d geometry items" % (len(ga), len(gb)))
    # Match items by their vertex sets (names change on import: the OBJ file's stem).
    used = set()
    for x in ga:
        va, fa = load_obj(os.path.join(os.path.dirname(pa), x["path"]))
        match = None
        for j, y in enumerate(gb):
            if j in used:
                continue
            vb, fb = load_obj(os.path.join(os.path.dirname(pb), y["path"]))
            if va.shape == vb.shape and close(va, vb) and fa == fb:
                match = j
                break
        if match is None:
            diffs.append("geometry %s: no item with the same vertices and faces" % x["path"])
            continue
        used.add(match)
        y = gb[match]
        for k in ("albedo", "casts_shadow", "visible", "up_axis", "type"):
            if (x[k] != y[k]) if not isinstance(x[k], list) else not close(x[k], y[k]):
                diffs.append("geometry %s.%s %s vs %s" % (x["path"], k, x[k], y[k]))
    va, vb = a["volume"], b["volume"]
    if os.path.normpath(os.path.join(os.path.dirname(pa), va["path"])) != os.path.normpath(
            os.path.join(os.path.dirname(pb), vb["path"])):
        diffs.append("volume.path %s vs %s" % (va["path"], vb["path"]))
    for k in ("translate", "scale"):
        if not close(va[k], vb[k]):
            diffs.append("volume.%s %s vs %s" % (k, va[k], vb[k]))
    ma, mb = a.get("model", {}), b.get("model", {})
    for k in set(ma) | set(mb):
        if k not in ma or k not in mb or not (ma[k] == mb[k] if isinstance(ma[k], str) else close(ma[k], mb[k])):
            diffs.append("model.%s %s vs %s" % (k, ma.get(k), mb.get(k)))
    return diffs


fx.bake_box_dust(A["build"], os.path.join(OUT, "dust.vdb"), (-1, -1, -0.4), (1, 1, 0.6), voxel=0.1)
build()
sc = bpy.context.scene
pa = os.path.join(OUT, "a", "scene.json")
os.makedirs(os.path.dirname(pa), exist_ok=True)
a = exporter.export_scene(pa, log=lambda m: print(m, file=sys.stderr))

# ---- the export against Blender's own numbers ----------------------------------------------
cam = a["camera"]
check(cam["resolution"] == [80, 60], "camera: resolution at 50 %% = [80, 60] (%s)" % cam["resolution"])
check(abs(cam["pixel_aspect"] - 1 / 1.5) < 1e-12, "camera: pixel_aspect = 1/1.5 (%s)" % cam["pixel_aspect"])
frame = sc.camera.data.view_frame(scene=sc)  # the frame's corners in camera space
half_h = max(v.y for v in frame) / -frame[0].z
half_w = max(v.x for v in frame) / -frame[0].z
check(abs(math.tan(math.radians(cam["fov"]) / 2) - half_h) < 1e-6,
      "camera: fov %.6f deg is Blender's view frame (tan %.6f vs %.6f)" % (cam["fov"], math.tan(math.radians(cam["fov"]) / 2), half_h))
check(abs(half_w / half_h - 80 * cam["pixel_aspect"] / 60) < 1e-6,
      "camera: frame aspect %.6f = width * pixel_aspect / height" % (half_w / half_h))
mw = sc.camera.matrix_world
fwd = np.array(cam["to"]) - np.array(cam["from"])
check(close(cam["from"], mw.translation) and close(fwd / np.linalg.norm(fwd), -np.array(mw.col[2][:3])),
      "camera: position and viewing axis from the world matrix")
kinds = [l["type"] for l in a["lights"]]
check(sorted(kinds) == ["directional", "point", "spot"], "lights: point, spot, sun exported (%s)" % kinds)
by = {l["type"]: l for l in a["lights"]}
check(abs(by["point"]["intensity"] - 75 / (4 * math.pi)) < 1e-9 and close(by["point"]["color"], (1, 0.9, 0.8)),
      "point: 75 W -> %.6f W/sr, colour kept" % by["point"]["intensity"])
check(abs(by["spot"]["cone_angle"] - 25) < 1e-6 and by["spot"]["axis_cosine"] is True,
      "spot: 50-degree spot_size -> cone_angle 25, axis_cosine")
d = np.array([0.3, 0.2, -3.0])
check(close(by["spot"]["direction"], d / np.linalg.norm(d)), "spot: direction toward its target")
d = np.array([1, 0.5, -5.0])
check(close(by["directional"]["direction"], d / np.linalg.norm(d)) and by["directional"]["intensity"] == 2.5,
      "sun: direction of travel and strength 2.5 W/m^2")
paths = sorted(g["path"] for g in a["geometry"])
check(len(a["geometry"]) == 5 and not any("disabled" in p for p in paths),
      "geometry: 5 items (two_mats split by material, disabled object left out): %s" % paths)
items = {os.path.basename(g["path"]): g for g in a["geometry"]}
check(all(os.path.isfile(os.path.join(OUT, "a", p)) for p in paths), "geometry: OBJ files beside the scene")
bev = items["scene_bevelled.obj"]
v, f = load_obj(os.path.join(OUT, "a", "scene_bevelled.obj"))
# Blender's own OBJ exporter (modifiers applied, world space, here in Z-up axes) is the
# independent reference for the vertices.
for ob in sc.objects:
    ob.select_set(ob.name == "bevelled")
ref_path = os.path.join(OUT, "bevelled_blender.obj")
bpy.ops.wm.obj_export(filepath=ref_path, export_selected_objects=True, export_materials=False,
                      forward_axis="Y", up_axis="Z", apply_modifiers=True)
rv, rf = load_obj(ref_path)
same = len(v) == len(rv) and close(np.array(sorted(map(tuple, v))), np.array(sorted(map(tuple, rv))))
check(len(v) > 8 and same, "bevelled box: modifier applied (%d vertices), the world-space vertices of Blender's "
      "own OBJ export (%d)" % (len(v), len(rv)))
check(close(bev["albedo"], (0.2, 0.4, 0.6)), "bevelled box: albedo = base colour")
mats = sorted(tuple(round(c, 6) for c in g["albedo"]) for n, g in items.items() if n.startswith("scene_two_mats"))
check(mats == [(0.1, 0.9, 0.1), (0.9, 0.1, 0.1)], "two-material mesh: one OBJ per material with its albedo (%s)" % mats)
check(items["scene_camera_hidden.obj"]["visible"] is False and items["scene_camera_hidden.obj"]["casts_shadow"] is True,
      "camera visibility off -> visible false, still casts shadows")
check(items["scene_no_shadow.obj"]["casts_shadow"] is False and items["scene_no_shadow.obj"]["visible"] is True,
      "shadow visibility off -> casts_shadow false")
vol = a["volume"]
check(close(vol["translate"], (0.1, -0.2, 0.3)) and abs(vol["scale"] - 1.5) < 1e-12
      and os.path.normpath(os.path.join(OUT, "a", vol["path"])) == os.path.join(OUT, "dust.vdb"),
      "volume: file (relative to the scene: %s), translate, scale" % vol["path"])
check(abs(a["model"]["density_scale"] - 3.0) < 1e-9 and abs(a["model"]["g"] - 0.3) < 1e-6
      and abs(a["model"]["absorption"]) < 1e-12,
      "volume material: Principled Volume density 3, white -> density_scale 3, absorption 0, g 0.3")
# Coloured media (docs/physical.md "Coloured scattering"): shaft's [r, g, b] coefficients
# to a Principled Volume's Density, Color and Absorption Color and back, per channel.
from shaft_blender import convert  # noqa: E402
for ds, ab in (([0.65, 1.0, 1.94], 0.0), ([0.3, 1.0, 3.0], [0.5, 0.2, 0.0]), (2.0, 0.5)):
    back = convert.principled_volume_to_shaft(*convert.shaft_to_principled_volume(ds, ab))
    check(close(back[0] if isinstance(back[0], list) else [back[0]] * 3, ds if isinstance(ds, list) else [ds] * 3)
          and close(back[1] if isinstance(back[1], list) else [back[1]] * 3, ab if isinstance(ab, list) else [ab] * 3),
          "volume material: density_scale %s, absorption %s -> Principled Volume -> %s" % (ds, ab, back))

# shaft-render reads it.
ea = fx.shaft_render(A["build"], pa, os.path.join(OUT, "a.exr"), "--set", "camera.resolution=[16,12]")
check(ea["R"].shape == (12, 16) and np.isfinite(ea["R"]).all(), "shaft-render renders the exported scene")
spec = fx.oiio.ImageInput.open(os.path.join(OUT, "a.exr"))
par = spec.spec().getattribute("PixelAspectRatio")
spec.close()
check(par is not None and abs(par - 1 / 1.5) < 1e-6,
      "the EXR's pixelAspectRatio is the camera's pixel aspect 1/1.5, as OpenImageIO reads it (%s)" % par)

# ---- export -> import -> export --------------------------------------------------------
fx.empty_scene()
importer.import_scene(pa, log=lambda m: print(m, file=sys.stderr))
pb = os.path.join(OUT, "b", "scene.json")
os.makedirs(os.path.dirname(pb), exist_ok=True)
b = exporter.export_scene(pb, log=lambda m: print(m, file=sys.stderr))
diffs = compare_scenes(a, pa, b, pb)
check(not diffs, "round trip export -> import -> export: same scene to %g (%s)" % (TOL, "; ".join(diffs) or "no differences"))
eb = fx.shaft_render(A["build"], pb, os.path.join(OUT, "b.exr"), "--set", "camera.resolution=[16,12]")
rel = np.abs(eb["R"] - ea["R"]).max() / max(ea["R"].max(), 1e-30)
check(rel < 1e-3, "the round-tripped scene renders the same image (max rel diff %.2g)" % rel)
# The comparison can fail: a changed light is found.
b2 = json.loads(json.dumps(b))
b2["lights"][0]["intensity"] *= 1.001
check(compare_scenes(a, pa, b2, pb), "the comparison notices a 0.1 % change of a light")

# ---- the headless command line and its refusals -----------------------------------------
blend = os.path.join(OUT, "shot.blend")
fx.empty_scene()
build()
bpy.ops.wm.save_as_mainfile(filepath=blend)
script = os.path.join(fx.REPO, "tools", "blender", "shaft_export.py")


def headless(blend_file, out_json, *extra):
    r = subprocess.run([bpy.app.binary_path, "-b", blend_file, "--factory-startup", "-noaudio", "--python", script,
                        "--", "-o", out_json, *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    return r.returncode, r.stderr


pc = os.path.join(OUT, "c", "shot scene; $(x).json")  # a name a shell would mangle
os.makedirs(os.path.dirname(pc), exist_ok=True)
code, err = headless(blend, pc)
check(code == 0 and os.path.isfile(pc), "headless export: exit %d, wrote %s" % (code, os.path.basename(pc)))
if code == 0:
    c = json.load(open(pc))
    check(not compare_scenes(a, pa, c, pc), "headless export = in-process export")
    check(all(os.path.isfile(os.path.join(os.path.dirname(pc), g["path"])) for g in c["geometry"]),
          "headless export: OBJ files beside the scene")


def refused(tag, mutate, expect):
    fx.empty_scene()
    build()
    mutate()
    bf = os.path.join(OUT, tag + ".blend")
    bpy.ops.wm.save_as_mainfile(filepath=bf)
    out = os.path.join(OUT, tag + ".json")
    code, err = headless(bf, out)
    line = [l for l in err.splitlines() if "shaft_export: error" in l]
    check(code == 2 and line and expect in line[0] and not os.path.exists(out),
          "%s: refused with exit %d: %s" % (tag, code, line[0] if line else err[-300:]))


def area():
    fx.light("AREA", (0, 0, 2), energy=10)


def rotate_volume():
    bpy.data.objects["dust"].rotation_euler = (0, 0, 0.5)


def no_camera():
    bpy.context.scene.camera = None


def ortho():
    bpy.context.scene.camera.data.type = "ORTHO"


refused("area_light", area, "area lights have no shaft equivalent")
refused("rotated_volume", rotate_volume, "is rotated")
refused("no_camera", no_camera, "no active camera")
refused("ortho_camera", ortho, "perspective")
code, err = headless(os.path.join(OUT, "area_light.blend"), os.path.join(OUT, "area_skip.json"), "--skip-unsupported")
check(code == 0 and "skipped" in err, "--skip-unsupported: the area light is skipped with a warning")
fx.finish(failures)
