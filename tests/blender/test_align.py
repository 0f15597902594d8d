"""Alignment of shaft's EXR with a Cycles render of the same exported scene.

A room built in Blender (a floor, walls, a rotated box with an Array modifier, small marker
cubes at known world points) under a sun, seen by a 28 mm camera (sensor fit AUTO, then a
VERTICAL fit with non-square pixels). The scene is exported with the add-on, rendered by
Cycles (Z pass, 1 sample through each pixel centre) and by shaft-render, and compared:

  * the same pixels hit geometry; surface depth agrees per pixel (Cycles' Z is the distance
    along the camera's axis, shaft's depth.Z the distance along the ray: converted with the
    pixel's ray cosine, computed from the exported camera);
  * the image offset between the two depth images, fitted by least squares to sub-pixel
    precision, is below 0.05 px;
  * each marker's centroid is at the same pixel in both renders and where the exported
    camera projects its world point (an independent pinhole computation);
  * the same room written by Blender's own OBJ exporter (default: Y-up) renders to the same
    depth with `"up_axis": "y"`.

Usage: blender -b --factory-startup --python tests/blender/test_align.py -- --build BUILD
"""

import json
import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import blender_fixtures as fx  # noqa: E402

import bpy  # noqa: E402
import numpy as np  # noqa: E402

from shaft_blender import exporter  # noqa: E402

A = fx.args()
OUT = A["out"]
failures, check = fx.failures, fx.check


MARKERS = [(-0.9, 1.4, 1.3), (0.7, 1.2, 1.0), (1.35, 1.45, 1.7), (-0.3, 1.0, 1.6)]  # >= 0.45 in front of the wall


def build(sensor_fit, res, pixel_aspect):
    fx.empty_scene()
    fx.box("floor", (-2, -3, -0.1), (2, 2, 0), (0.7, 0.7, 0.7))
    fx.box("back", (-2, 1.9, 0), (2, 2, 2.2), (0.6, 0.5, 0.4))
    fx.box("left", (-2.1, -3, 0), (-2, 2, 2.2), (0.4, 0.6, 0.4))
    slab = fx.box("slabs", (-0.15, -0.4, 0.2), (0.15, 0.4, 0.5), (0.3, 0.3, 0.8), rotation=(0, 0, math.radians(25)))
    arr = slab.modifiers.new("array", "ARRAY")  # the exporter must apply modifiers
    arr.count = 3
    arr.relative_offset_displace = (2.5, 0, 0)
    for i, p in enumerate(MARKERS):
        fx.box("marker%d" % i, tuple(c - 0.06 for c in p), tuple(c + 0.06 for c in p), (1, 1, 1))
    fx.light("SUN", (0, 0, 5), target=(0.8, 1.2, 0), energy=3.0)
    fx.camera((0.4, -2.6, 1.3), (0.05, 1.0, 0.8), lens=28.0, sensor_fit=sensor_fit, res=res, pixel_aspect=pixel_aspect)
    fx.volume(os.path.join(OUT, "dust.vdb"), location=(0, 0, 0.4))
    fx.cycles(samples=1)


def subpixel_offset(a, b, mask):
    """(dx, dy) such that b(x) ≈ a(x + d): least squares on the gradient of a, over `mask`
    pixels away from depth edges."""
    gy, gx = np.gradient(a)
    m = mask.copy()
    m[1:-1, 1:-1] &= mask[:-2, 1:-1] & mask[2:, 1:-1] & mask[1:-1, :-2] & mask[1:-1, 2:]
    m[[0, -1], :] = False
    m[:, [0, -1]] = False
    # Edges (depth jumps) are not linear; keep smooth regions only.
    lap = np.abs(np.gradient(gx, axis=1)) + np.abs(np.gradient(gy, axis=0))
    m &= lap < 0.02
    G = np.stack([gx[m], gy[m]], axis=1)
    d, *_ = np.linalg.lstsq(G, (b - a)[m], rcond=None)
    return d, int(m.sum())


def run_case(tag, sensor_fit, res, pixel_aspect):
    build(sensor_fit, res, pixel_aspect)
    scene_path = os.path.join(OUT, tag + ".json")
    doc = exporter.export_scene(scene_path, log=lambda m: print(m, file=sys.stderr))
    cam = doc["camera"]
    bpy.data.objects["dust"].hide_render = True  # surfaces only in Cycles (shaft's depth is the surfaces')
    cyc = fx.render_cycles(os.path.join(OUT, tag + "_cycles.exr"))
    zc = fx.channel(cyc, "ViewLayer.Depth.Z", "Depth.Z", "Z")
    sh = fx.shaft_render(A["build"], scene_path, os.path.join(OUT, tag + "_shaft.exr"), "--set", "model.is_gain=0")
    ds = sh["depth.Z"]
    h, w = ds.shape
    check((w, h) == tuple(cam["resolution"]) and zc.shape == ds.shape,
          "%s: both images %dx%d (Cycles %s)" % (tag, cam["resolution"][0], cam["resolution"][1], zc.shape))
    dirs, fwd = fx.camera_rays(cam)
    cosine = dirs @ fwd
    hit_c = zc < 1e9  # Cycles writes 1e10 where nothing is hit
    hit_s = np.isfinite(ds) & (ds > 0)
    same = hit_c == hit_s
    check(same.mean() > 0.999, "%s: the same pixels hit geometry (%d of %d differ)" % (tag, (~same).sum(), same.size))
    both = hit_c & hit_s
    planar = ds * cosine  # shaft's ray distance -> distance along the camera axis
    rel = np.abs(zc - planar)[both] / zc[both]
    bad = rel > 1e-3
    check(bad.mean() < 0.01, "%s: depth agrees per pixel within 0.1%% at %.2f%% of hit pixels (max rel %.2g, median %.2g)"
          % (tag, 100 * (1 - bad.mean()), rel.max(), np.median(rel)))
    ray_rel = np.median(np.abs(zc - ds)[both] / zc[both])
    print("%s: Cycles Z vs shaft ray distance unconverted: median rel diff %.3g (so Z is planar)" % (tag, ray_rel),
          file=sys.stderr)
    d, n = subpixel_offset(zc, planar, both)
    check(np.hypot(*d) < 0.05, "%s: image offset Cycles -> shaft (%.2e, %.2e) px over %d pixels" % (tag, d[0], d[1], n))
    # Markers: their pixels are the ones in front of the wall behind them.
    worst = 0.0
    for i, p in enumerate(MARKERS):
        px, py = fx.project(cam, p)
        dist = np.linalg.norm(np.array(p) - np.array(cam["from"])) * abs(
            np.dot((np.array(p) - np.array(cam["from"])) / np.linalg.norm(np.array(p) - np.array(cam["from"])), fwd))
        win = (slice(max(0, int(py) - 6), int(py) + 7), slice(max(0, int(px) - 6), int(px) + 7))
        cents = []
        for z in (zc, planar):
            sub = z[win]
            m = np.abs(sub - dist) < 0.09  # the marker's front faces (0.06 from its centre)
            ys, xs = np.nonzero(m)
            cents.append((xs.mean() + win[1].start + 0.5, ys.mean() + win[0].start + 0.5) if len(xs) else (np.nan, np.nan))
        dcs = math.hypot(cents[0][0] - cents[1][0], cents[0][1] - cents[1][1])
        dpc = math.hypot(cents[0][0] - px, cents[0][1] - py)
        worst = max(worst, dcs)
        check(dcs < 0.01 and dpc < 0.75, "%s: marker %d at (%.2f, %.2f) px: Cycles centroid (%.2f, %.2f), shaft (%.2f, %.2f)"
              % (tag, i, px, py, cents[0][0], cents[0][1], cents[1][0], cents[1][1]))
    print("%s: ALIGNMENT offset %.2e px (fitted), marker centroids differ by at most %.3f px" % (tag, np.hypot(*d), worst),
          file=sys.stderr)
    return doc, scene_path, planar, both


def yup_case(doc, scene_path, planar, both):
    """The same scene with the room written by Blender's own OBJ exporter (its default axes)."""
    path = os.path.join(OUT, "room_blender_default.obj")
    for ob in bpy.context.scene.objects:
        ob.select_set(ob.type == "MESH")
    bpy.ops.wm.obj_export(filepath=path, export_selected_objects=True, export_materials=False)  # defaults: Y up
    with open(path) as f:
        head = f.read()
    geo = [{"type": "obj", "path": os.path.basename(path), "up_axis": "y"}]
    d2 = dict(doc, geometry=geo)
    p2 = os.path.join(OUT, "yup.json")
    with open(p2, "w") as f:
        json.dump(d2, f)
    ds = fx.shaft_render(A["build"], p2, os.path.join(OUT, "yup_shaft.exr"), "--set", "model.is_gain=0")["depth.Z"]
    dirs, fwd = fx.camera_rays(doc["camera"])
    p = ds * (dirs @ fwd)
    rel = np.abs(p - planar)[both] / planar[both]
    check("v " in head and np.median(rel) < 1e-5 and (rel > 1e-4).mean() < 0.005,
          "Blender's default (Y-up) OBJ export read with up_axis y: same depth (median rel %.2g)" % np.median(rel))
    d2["geometry"] = [dict(geo[0], up_axis="z")]
    with open(p2, "w") as f:
        json.dump(d2, f)
    try:
        ds = fx.shaft_render(A["build"], p2, os.path.join(OUT, "yup_wrong.exr"), "--set", "model.is_gain=0")["depth.Z"]
        differs = np.median(np.abs(ds * (dirs @ fwd) - planar)[both]) > 0.05
    except RuntimeError:
        differs = True  # e.g. refused: the camera sees none of the volume
    check(differs, "the same file read as Z-up is a different scene (up_axis matters)")


fx.bake_box_dust(A["build"], os.path.join(OUT, "dust.vdb"), (-1, -1, -0.4), (1, 1, 0.6), voxel=0.1)
doc, sp, planar, both = run_case("auto", "AUTO", (120, 80), (1, 1))
yup_case(doc, sp, planar, both)
run_case("vertical_aspect", "VERTICAL", (90, 80), (2, 1))
run_case("portrait", "AUTO", (60, 96), (1, 1))
fx.finish(failures)
