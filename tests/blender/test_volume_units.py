"""Volume density: Cycles' Principled Volume Density against shaft's density_scale, rendered.

A box of nearly uniform dust (d̄ ≈ 1, baked by shaft-bake) under a sun, no surfaces, black
world. Blender: the volume with a Principled Volume (Density D = 1.5, white, isotropic),
Cycles with single scattering only (volume bounces 0). shaft: the exported scene (the rule
gives density_scale = D) with the physical model, `reference` preset. The images are compared
over the pixels that see the dust: the mean ratio Cycles / shaft is the rule's error (plus
Cycles' sampling noise, measured by two seeds). A wrong scale shows: the same comparison with
density_scale doubled must fail.

Usage: blender -b --factory-startup --python tests/blender/test_volume_units.py -- --build BUILD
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
D = 0.6


dust = fx.bake_box_dust(A["build"], os.path.join(OUT, "box.vdb"), (-0.5, -0.5, -0.5), (0.5, 0.5, 0.5), voxel=0.05)
fx.empty_scene()
fx.light("SUN", (0, 0, 5), target=(0.6, 0.4, 0), energy=4.0)
fx.camera((0.2, -3.0, 0.4), (0, 0, 0), lens=50.0, res=(40, 30))
vob = fx.volume(dust, density=D)
pv = vob.active_material.node_tree.nodes["Principled Volume"]
pv.inputs["Color"].default_value = (1, 1, 1, 1)
scene = os.path.join(OUT, "volume.json")
doc = exporter.export_scene(scene, log=lambda m: print(m, file=sys.stderr))
check(abs(doc["model"]["density_scale"] - D) < 1e-6 and doc["model"]["absorption"] == 0,
      "export: Principled Volume Density %g, white -> density_scale %g" % (D, doc["model"]["density_scale"]))
doc["model"]["name"] = "physical"
with open(scene, "w") as f:
    json.dump(doc, f)
fx.cycles(samples=256, bounces=0, filter_width=0.01, z=False)
sc = bpy.context.scene
sc.cycles.volume_bounces = 0
sc.cycles.volume_step_rate = 0.25
sc.cycles.transparent_max_bounces = 8  # entering the volume's bounds is a transparent bounce
sc.cycles.light_sampling_threshold = 0.0
imgs = []
for seed in (0, 1):
    sc.cycles.seed = seed
    imgs.append(fx.channel(fx.render_cycles(os.path.join(OUT, "cycles_%d.exr" % seed)), "ViewLayer.Combined.R"))
c = 0.5 * (imgs[0] + imgs[1])
s = fx.shaft_render(A["build"], scene, os.path.join(OUT, "shaft.exr"), "--preset", "reference",
                    "--set", "render.spp=4")["R"]
mask = s > 0.1 * s.max()
ratio = c[mask].mean() / s[mask].mean()
noise = abs(imgs[0][mask].mean() - imgs[1][mask].mean()) / c[mask].mean()
print("Cycles seed-to-seed difference of the mean: %.2e" % noise, file=sys.stderr)
check(mask.sum() > 200 and abs(ratio - 1) < 0.03,
      "Cycles / shaft over %d dust pixels: %.4f (VOLUME-UNIT relative error %.2e)" % (mask.sum(), ratio, abs(ratio - 1)))
# Per pixel, the bright and the dim (self-shadowed) parts agree too: the extinction matches.
r = np.median(np.abs(c[mask] / s[mask] - 1))
check(r < 0.08, "per-pixel median |Cycles / shaft - 1| = %.3f" % r)
doc["model"]["density_scale"] = 2 * D
with open(scene, "w") as f:
    json.dump(doc, f)
s2 = fx.shaft_render(A["build"], scene, os.path.join(OUT, "shaft2.exr"), "--preset", "reference",
                     "--set", "render.spp=4")["R"]
check(abs(c[mask].mean() / s2[mask].mean() - 1) > 0.1, "doubling density_scale is detected (ratio %.3f)"
      % (c[mask].mean() / s2[mask].mean()))
fx.finish(failures)
