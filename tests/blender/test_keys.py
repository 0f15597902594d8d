"""Keyframes: an animated Blender shot becomes shaft `keys`, comes back as fcurves, renders.

Builds frames 1-12 of a shot: a camera whose location, pan/tilt (Euler X and Z, no roll)
and focal length are keyframed with Blender's default Bezier easing; a point light whose
energy is keyed linearly 1 -> 4 -> (held) 8 -> 12, whose colour is keyed linearly, and whose
location eases; a static spot; a small marker cube at a known world point. Checks:

  * the export's tracks, evaluated as shaft-render does, equal Blender's own values at every
    frame (the camera's world matrix and view frame, the light's energy in watts / 4 pi,
    its colour and location), and the reduction rule: the linear energy keys come out as
    exactly the frames 1, 4, 8, 12 and the linear colour as 1, 12;
  * export -> import -> export gives the same keys (every track at every frame, to 1e-5);
  * `shaft-render --frames 1-12` renders the exported scene, and in every frame the marker
    covers the pixels whose rays from Blender's camera at that frame (its world matrix and
    view frame, intersected with the cube here) hit it, at most 2 edge pixels differing and
    the centroids within 0.05 px; its centroid is within 0.5 px of Blender's projection of
    the marker's centre (bpy_extras.object_utils.world_to_camera_view), while frame 1's
    camera misses later frames by pixels (the test can fail);
  * refusals: a camera whose roll changes over the range (headless: exit 2, one line,
    nothing written) and a spot whose cone is animated.

Usage: blender -b --factory-startup --python tests/blender/test_keys.py -- --build BUILD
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
from bpy_extras.object_utils import world_to_camera_view  # noqa: E402
from mathutils import Vector  # noqa: E402

from shaft_blender import exporter, importer  # noqa: E402
from shaft_blender import keys as K  # noqa: E402

A = fx.args()
OUT = A["out"]
failures, check = fx.failures, fx.check
MARKER = (0.2, 0.3, 0.6)
RES = (64, 48)
F0, F1 = 1, 12


def set_linear(idb):
    for fc in idb.animation_data.action.fcurves:
        for kp in fc.keyframe_points:
            kp.interpolation = "LINEAR"


def build():
    sc = fx.empty_scene()
    sc.frame_start, sc.frame_end = F0, F1
    sc.render.fps, sc.render.fps_base = 24, 1.0
    fx.box("marker", tuple(c - 0.05 for c in MARKER), tuple(c + 0.05 for c in MARKER), (1, 1, 1))
    cam = fx.camera((2.5, -3.0, 1.5), MARKER, lens=35.0, res=RES)
    cam.rotation_mode = "XYZ"
    cam.keyframe_insert("location", frame=F0)
    cam.keyframe_insert("rotation_euler", frame=F0)
    cam.data.keyframe_insert("lens", frame=F0)
    cam.location = (1.2, -3.4, 1.0)
    e = cam.rotation_euler.copy()
    cam.rotation_euler = (e[0] + 0.08, 0.0, e[2] - 0.12)  # tilt and pan; Euler Y (roll) stays 0
    cam.keyframe_insert("location", frame=F1)
    cam.keyframe_insert("rotation_euler", frame=F1)
    cam.data.lens = 45.0
    cam.data.keyframe_insert("lens", frame=F1)
    pt = fx.light("POINT", (1, -1, 2.5), energy=100.0)
    L = pt.data
    for f, w in ((1, 100.0), (4, 300.0), (8, 300.0), (12, 50.0)):
        L.energy = w
        L.keyframe_insert("energy", frame=f)
    L.color = (1, 1, 1)
    L.keyframe_insert("color", frame=1)
    L.color = (1, 0.5, 0.2)
    L.keyframe_insert("color", frame=12)
    set_linear(L)
    pt.keyframe_insert("location", frame=1)
    pt.location = (0.5, -0.5, 2.0)
    pt.keyframe_insert("location", frame=12)
    fx.light("SPOT", (0, 0, 3), target=(0.2, 0.3, 0), energy=200.0, spot_size=math.radians(60), spot_blend=0.2)
    fx.volume(os.path.join(OUT, "dust.vdb"))
    sc.frame_set(5)
    return sc


def blender_truth(sc):
    """Blender's own values at every frame: camera position, axis, up, vertical fov tan,
    marker pixel; the point light's energy, colour, location."""
    out = {}
    cam = sc.camera
    for f in range(F0, F1 + 1):
        sc.frame_set(f)
        mw = cam.matrix_world
        frame = cam.data.view_frame(scene=sc)
        half_h = max(v.y for v in frame) / -frame[0].z
        uv = world_to_camera_view(sc, cam, Vector(MARKER))
        pt = bpy.data.objects["point"]
        # Blender's camera rays through the pixel centres (its view frame at this frame).
        tr, br, bl, tl = (np.array(v) for v in frame)
        xs = (np.arange(RES[0]) + 0.5) / RES[0]
        ys = (np.arange(RES[1]) + 0.5) / RES[1]
        d = tl[None, None, :] + xs[None, :, None] * (tr - tl)[None, None, :] + ys[:, None, None] * (bl - tl)[None, None, :]
        R = np.array(mw.to_3x3())
        rays = d @ R.T
        out[f] = {"from": np.array(mw.translation), "axis": -np.array(mw.col[2][:3]), "up": np.array(mw.col[1][:3]),
                  "tan": half_h, "pixel": (uv.x * RES[0], (1 - uv.y) * RES[1]),
                  "energy": pt.data.energy, "color": np.array(pt.data.color), "pos": np.array(pt.matrix_world.translation),
                  "mask": box_hits(np.array(mw.translation), rays)}
    sc.frame_set(5)
    return out


def box_hits(origin, rays):
    """Which rays hit the marker cube (slab test), computed here from Blender's camera."""
    lo, hi = np.array(MARKER) - 0.05, np.array(MARKER) + 0.05
    with np.errstate(divide="ignore", invalid="ignore"):
        t0 = (lo - origin) / rays
        t1 = (hi - origin) / rays
    tmin = np.nanmax(np.minimum(t0, t1), axis=2)
    tmax = np.nanmin(np.maximum(t0, t1), axis=2)
    return (tmax >= tmin) & (tmax > 0)


def keys_equal(ka, kb, tol=1e-5):
    """Differences between two scenes' keys, every track evaluated at every frame."""
    diffs = []
    ta, tb = set(K.tracks(ka)), set(K.tracks(kb))
    if ta != tb:
        diffs.append("tracks %s vs %s" % (sorted(ta), sorted(tb)))
    for k in ("fps", "start_frame"):
        if abs(ka.get(k, 0) - kb.get(k, 0)) > 1e-9:
            diffs.append("keys.%s %s vs %s" % (k, ka.get(k), kb.get(k)))
    for t in sorted(ta & tb):
        for f in range(F0 - 1, F1 + 2):
            a, b = np.array(K.track_at(ka, t, f)), np.array(K.track_at(kb, t, f))
            if not np.allclose(a, b, rtol=tol, atol=tol):
                diffs.append("%s at frame %d: %s vs %s" % (t, f, a, b))
                break
    return diffs


fx.bake_box_dust(A["build"], os.path.join(OUT, "dust.vdb"), (-0.6, -0.6, 0.0), (0.9, 0.9, 1.2), voxel=0.1)
sc = build()
truth = blender_truth(sc)
pa = os.path.join(OUT, "a", "shot.json")
os.makedirs(os.path.dirname(pa), exist_ok=True)
a = exporter.export_scene(pa, log=lambda m: print(m, file=sys.stderr))
keys = a.get("keys", {})
check(keys.get("fps") == 24 and keys.get("start_frame") == 1, "keys: fps 24, start_frame 1 (%s, %s)"
      % (keys.get("fps"), keys.get("start_frame")))
lights = {l["type"]: i for i, l in enumerate(a["lights"])}
P = "lights.%d." % lights["point"]
want = {"camera.from", "camera.to", "camera.fov", P + "intensity", P + "color", P + "position"}
check(set(K.tracks(keys)) == want, "tracks: camera from/to/fov, the point light's intensity/colour/position, "
      "nothing for the static spot (%s)" % sorted(K.tracks(keys)))
up = np.array(a["camera"]["up"])
worst = {"from": 0.0, "axis": 0.0, "up": 0.0, "tan": 0.0, "energy": 0.0, "color": 0.0, "pos": 0.0}
for f, t in truth.items():
    frm = np.array(K.track_at(keys, "camera.from", f))
    axis = np.array(K.track_at(keys, "camera.to", f)) - frm
    axis /= np.linalg.norm(axis)
    r = np.cross(axis, up)
    rebuilt_up = np.cross(r / np.linalg.norm(r), axis)
    worst["from"] = max(worst["from"], np.abs(frm - t["from"]).max())
    worst["axis"] = max(worst["axis"], np.abs(axis - t["axis"]).max())
    worst["up"] = max(worst["up"], np.abs(rebuilt_up - t["up"]).max())
    worst["tan"] = max(worst["tan"], abs(math.tan(math.radians(K.track_at(keys, "camera.fov", f)[0]) / 2) - t["tan"]))
    worst["energy"] = max(worst["energy"], abs(K.track_at(keys, P + "intensity", f)[0] * 4 * math.pi - t["energy"])
                          / t["energy"])
    worst["color"] = max(worst["color"], np.abs(np.array(K.track_at(keys, P + "color", f)) - t["color"]).max())
    worst["pos"] = max(worst["pos"], np.abs(np.array(K.track_at(keys, P + "position", f)) - t["pos"]).max())
check(all(v < 2e-6 for v in worst.values()), "every frame: keys = Blender's camera (world matrix, view frame, roll "
      "with the one up vector) and light (energy/4pi, colour, location); worst %s"
      % ", ".join("%s %.1e" % kv for kv in worst.items()))
frames_of = lambda t: [k["frame"] for k in keys.get(t, [])]  # noqa: E731
check(frames_of(P + "intensity") == [1, 4, 8, 12], "linear energy keys reduce to frames 1, 4, 8, 12 (%s)"
      % frames_of(P + "intensity"))
check(frames_of(P + "color") == [1, 12], "linear colour keys reduce to frames 1, 12 (%s)" % frames_of(P + "color"))
check(frames_of("camera.from") == list(range(1, 13)), "eased camera: a key at every frame (%s)" % frames_of("camera.from"))
check(abs(sc.frame_current - 5) == 0 and np.allclose(a["camera"]["from"], truth[5]["from"], atol=1e-6),
      "the export leaves the scene at its current frame; static values are frame 5's")

# ---- export -> import -> export ---------------------------------------------------------
fx.empty_scene()
importer.import_scene(pa, log=lambda m: print(m, file=sys.stderr))
sc2 = bpy.context.scene
check((sc2.frame_start, sc2.frame_end, sc2.render.fps) == (1, 12, 24),
      "import: frame range 1-12 at 24 fps (%d-%d, %d)" % (sc2.frame_start, sc2.frame_end, sc2.render.fps))
sc2.frame_set(5)
pb = os.path.join(OUT, "b", "shot.json")
os.makedirs(os.path.dirname(pb), exist_ok=True)
b = exporter.export_scene(pb, log=lambda m: print(m, file=sys.stderr))
diffs = keys_equal(keys, b.get("keys", {}))
check(not diffs, "round trip export -> import -> export: the same keys at every frame (%s)"
      % ("; ".join(diffs[:4]) or "no differences"))
check(np.allclose(a["camera"]["up"], b["camera"]["up"], atol=1e-6) and
      np.allclose(a["camera"]["from"], b["camera"]["from"], atol=1e-5),
      "round trip: the same static camera (up %s vs %s)" % (a["camera"]["up"], b["camera"]["up"]))
k2 = json.loads(json.dumps(keys))
k2["camera.fov"][6]["value"] *= 1.0001
check(keys_equal(keys, k2), "the key comparison notices a 0.01 % change of one fov key")

# ---- shaft-render --frames: the marker where Blender projects it, per frame ---------------
seq = os.path.join(OUT, "frames")
os.makedirs(seq, exist_ok=True)
fx.run([os.path.join(A["build"], "shaft-render"), pa, "-o", os.path.join(seq, "f.####.exr"), "--frames",
        "%d-%d" % (F0, F1), "--quiet", "--set", "model.is_gain=0", "--set", "render.preset=draft"])
worst_px, first_miss, worst_c, worst_mask = 0.0, 0.0, 0.0, 0
for f, t in truth.items():
    img = fx.read_exr(os.path.join(seq, "f.%04d.exr" % f))
    d = img["depth.Z"]
    hit = np.isfinite(d) & (d > 0)
    ys, xs = np.nonzero(hit)
    if len(xs) == 0:
        check(False, "frame %d: the marker is not in the image" % f)
        continue
    cx, cy = xs.mean() + 0.5, ys.mean() + 0.5
    ms = t["mask"]
    my, mx = np.nonzero(ms)
    worst_c = max(worst_c, math.hypot(cx - mx.mean() - 0.5, cy - my.mean() - 0.5))
    worst_mask = max(worst_mask, int((ms != hit).sum()))
    err = math.hypot(cx - t["pixel"][0], cy - t["pixel"][1])
    worst_px = max(worst_px, err)
    first_miss = max(first_miss, math.hypot(cx - truth[F0]["pixel"][0], cy - truth[F0]["pixel"][1]))
check(worst_mask <= 2 and worst_c < 0.05, "shaft-render --frames 1-12: the marker covers the pixels whose rays from "
      "Blender's camera hit it (worst %d pixels differ, centroids %.3f px apart)" % (worst_mask, worst_c))
check(worst_px < 0.5, "... and its centroid is at Blender's projection of its centre within %.3f px "
      "(the silhouette's centroid is not the centre's projection exactly)" % worst_px)
check(first_miss > 3, "... and the camera moves: frame 1's projection misses later frames by up to %.1f px" % first_miss)
print("KEYS ALIGNMENT over %d frames: silhouettes differ by at most %d px, centroids by %.3f px; centre projection %.3f px"
      % (len(truth), worst_mask, worst_c, worst_px), file=sys.stderr)

# ---- refusals -------------------------------------------------------------------------------
sc = build()
cam = sc.camera
cam.rotation_euler[1] = 0.3  # roll at the last frame
cam.keyframe_insert("rotation_euler", frame=F1)
blend = os.path.join(OUT, "roll.blend")
bpy.ops.wm.save_as_mainfile(filepath=blend)
out = os.path.join(OUT, "roll.json")
r = subprocess.run([bpy.app.binary_path, "-b", blend, "--factory-startup", "-noaudio", "--python",
                    os.path.join(fx.REPO, "tools", "blender", "shaft_export.py"), "--", "-o", out],
                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
lines = [l for l in r.stderr.splitlines() if "shaft_export: error" in l]
check(r.returncode == 2 and len(lines) == 1 and "roll" in lines[0] and not os.path.exists(out),
      "a camera whose roll changes: exit %d, %s" % (r.returncode, lines[0] if lines else r.stderr[-300:]))
sc = build()
spot = bpy.data.objects["spot"].data
spot.keyframe_insert("spot_size", frame=1)
spot.spot_size = math.radians(40)
spot.keyframe_insert("spot_size", frame=12)
try:
    exporter.export_scene(os.path.join(OUT, "cone.json"), log=lambda m: None)
    check(False, "an animated spot cone is refused")
except exporter.ExportError as e:
    check("cone_angle" in str(e), "an animated spot cone is refused: %s" % e)
fx.finish(failures)
