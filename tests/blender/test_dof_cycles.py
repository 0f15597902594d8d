"""Depth of field against Cycles on one exported shot: the blur radius within 5 %.

A 100 mm camera at f/1, focused at 4 m, sees two small bright clusters: one 1.5 m deep
(out of focus: its circle of confusion is about 7 pixels in radius) and one on the plane in
focus. Cycles renders them as two tiny emissive spheres, shaft as two small boxes of dust in
the exported scene (the spheres removed, the dust shown), each with the lens and as a
pinhole. A thin lens spreads every point of a cluster over a uniform disc, so the lens's
image is the pinhole image convolved with that disc, and second moments add: the disc's
radius is R = sqrt(2 (M_lens - M_pinhole)), M the intensity-weighted mean squared distance
from the spot's centroid. Each renderer's R is computed from its own pair of images (the
clusters' shading differs between them and cancels), and compared:
  * shaft's R and Cycles' R within 5 % of each other (the issue's criterion);
  * both within 5 % of the thin lens's R = A |1 - z/f_d| / z * (lens / sensor) * W;
  * the cluster on the focal plane stays sharp (R below 0.6 px in both);
  * the pinhole spots sit where the camera projects the clusters (within 0.25 px).

Usage: blender -b --factory-startup --python tests/blender/test_dof_cycles.py -- --build BUILD
"""

import math
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import blender_fixtures as fx  # noqa: E402

import bpy  # noqa: E402

from shaft_blender import exporter  # noqa: E402

A = fx.args()
OUT = A["out"]
check = fx.check

LENS_MM, FSTOP, FOCUS = 100.0, 1.0, 4.0
RES = (128, 80)
CAM = (0.0, -4.0, 0.5)
# (centre, depth along the view): the view is +y from y = -4.
BLUR = (-0.10, -2.5, 0.52)     # depth 1.5
SHARP = (0.30, 0.0, 0.47)      # depth 4 = the focus distance
HALF = 0.005                   # half size of a dust box, radius of a sphere
VOXEL = 0.001
WINDOW = 15                    # pixels around a projected centre that hold its spot


def emissive_sphere(name, centre):
    bpy.ops.mesh.primitive_uv_sphere_add(radius=HALF, location=centre, segments=24, ring_count=12)
    ob = bpy.context.active_object
    ob.name = name
    mat, nt = fx.bare_material(name)
    e = nt.nodes.new("ShaderNodeEmission")
    e.inputs["Strength"].default_value = 10.0
    nt.links.new(e.outputs["Emission"], nt.nodes["Material Output"].inputs["Surface"])
    ob.data.materials.append(mat)
    return ob


def clusters_vdb(path):
    """One density grid holding both clusters: boxes of d̄ = 1, 10 voxels of 1 mm a side."""
    import pyopenvdb as vdb
    g = vdb.FloatGrid()
    g.name = "density"
    g.transform = vdb.createLinearTransform(voxelSize=VOXEL)
    for c in (BLUR, SHARP):
        lo = [int(round((x - HALF) / VOXEL)) for x in c]
        g.fill(tuple(lo), tuple(i + int(round(2 * HALF / VOXEL)) - 1 for i in lo), 1.0)
    vdb.write(path, grids=[g])
    return path


def moments(img, centre):
    """(centroid x, y, mean squared distance from it) of the spot within WINDOW of centre
    (pixel coordinates, x right, y down from the top-left corner)."""
    h, w = img.shape
    ys, xs = np.mgrid[0:h, 0:w] + 0.5
    near = (np.abs(xs - centre[0]) <= WINDOW) & (np.abs(ys - centre[1]) <= WINDOW)
    wgt = np.where(near, np.maximum(img, 0.0), 0.0)
    s = wgt.sum()
    cx, cy = (wgt * xs).sum() / s, (wgt * ys).sum() / s
    return cx, cy, (wgt * ((xs - cx) ** 2 + (ys - cy) ** 2)).sum() / s


def radius(lens_img, pin_img, centre):
    m_lens, m_pin = moments(lens_img, centre)[2], moments(pin_img, centre)[2]
    return math.sqrt(max(2.0 * (m_lens - m_pin), 0.0))


def luminance(img):
    r, g, b = (fx.channel(img, "%s" % c, "ViewLayer.Combined.%s" % c, "beauty.%s" % c) for c in "RGB")
    return r + g + b


fx.empty_scene()
fx.light("SUN", (0, -3, 3), target=(0, 0, 0.5), energy=3.0)
cam_ob = fx.camera(CAM, (0.0, 0.0, 0.5), lens=LENS_MM, res=RES)
cam = cam_ob.data
cam.sensor_width = 36.0
dust = fx.volume(clusters_vdb(os.path.join(OUT, "clusters.vdb")))
dust.hide_render = True
spheres = [emissive_sphere("sphere%d" % i, c) for i, c in enumerate((BLUR, SHARP))]

# Cycles: the spheres, with the lens and as a pinhole.
fx.cycles(samples=256, filter_width=1.0)
bpy.context.scene.cycles.pixel_filter_type = "BOX"  # samples spread over each pixel, as shaft's are
cam.dof.use_dof = True
cam.dof.aperture_fstop = FSTOP
cam.dof.focus_distance = FOCUS
cyc_lens = luminance(fx.render_cycles(os.path.join(OUT, "cycles_lens.exr")))
cam.dof.use_dof = False
cyc_pin = luminance(fx.render_cycles(os.path.join(OUT, "cycles_pinhole.exr")))

# shaft: the exported shot with the dust instead of the spheres.
for ob in spheres:
    bpy.data.objects.remove(ob, do_unlink=True)
dust.hide_render = False
cam.dof.use_dof = True
scene_path = os.path.join(OUT, "shot", "scene.json")
os.makedirs(os.path.dirname(scene_path), exist_ok=True)
doc = exporter.export_scene(scene_path, log=lambda m: print(m, file=sys.stderr))
aperture = doc["camera"]["aperture"]
check(math.isclose(aperture, LENS_MM / 1000.0 / (2 * FSTOP), rel_tol=1e-6),
      "exported aperture radius %.6g m = 100 mm / (2 * 1.0)" % aperture)
spp = ["--set", "render.spp=64", "--set", "render.step=0.25", "--set", "model.name=physical",
       "--set", "model.density_scale=50"]
shaft_lens = luminance(fx.shaft_render(A["build"], scene_path, os.path.join(OUT, "shaft_lens.exr"), *spp))
shaft_pin = luminance(fx.shaft_render(A["build"], scene_path, os.path.join(OUT, "shaft_pinhole.exr"), *spp,
                                      "--set", "camera.aperture=0"))

# The thin lens: a point at depth z spreads over a disc of radius A |1 - z/f_d| at depth z,
# which the camera images at (lens / sensor width) * W / z pixels per world unit.
px_per_unit = LENS_MM / cam.sensor_width * RES[0]
cams = doc["camera"]
for name, c in (("blur", BLUR), ("sharp", SHARP)):
    z = c[1] - CAM[1]
    want = aperture * abs(1 - z / FOCUS) / z * px_per_unit
    centre = fx.project(cams, c)
    r_cyc = radius(cyc_lens, cyc_pin, centre)
    r_shaft = radius(shaft_lens, shaft_pin, centre)
    print("%s cluster at depth %.2f: thin lens R %.3f px, Cycles %.3f, shaft %.3f" % (name, z, want, r_cyc, r_shaft),
          file=sys.stderr)
    for who, img in (("Cycles", cyc_pin), ("shaft", shaft_pin)):
        cx, cy, _ = moments(img, centre)
        check(math.hypot(cx - centre[0], cy - centre[1]) < 0.25,
              "%s pinhole: the %s spot at (%.2f, %.2f), projected (%.2f, %.2f)" % (who, name, cx, cy, *centre))
    if want > 1.0:
        check(abs(r_shaft / r_cyc - 1) < 0.05, "%s: shaft's blur radius %.3f px within 5 %% of Cycles' %.3f"
              % (name, r_shaft, r_cyc))
        for who, r in (("Cycles", r_cyc), ("shaft", r_shaft)):
            check(abs(r / want - 1) < 0.05, "%s: %s's blur radius %.3f px within 5 %% of the thin lens's %.3f"
                  % (name, who, r, want))
    else:
        for who, r in (("Cycles", r_cyc), ("shaft", r_shaft)):
            check(r < 0.6, "%s: %s keeps the cluster on the focal plane sharp (R %.3f px)" % (name, who, r))

fx.finish(fx.failures)
