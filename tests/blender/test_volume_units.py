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

# Blender's units for the paper model (model.units radiometric, the exporter's default): in the
# optically thin limit its I_o is the single scattering Cycles renders. A thin box (Density
# D_THIN: optical depth ~0.02 across it, so Cycles' extinction is a ~2 % effect) rendered by
# Cycles and by the paper model (I_o only: the neighbour term has no Cycles counterpart); in
# the library's paper units the same dust is far brighter.
D_THIN = 0.02
pv.inputs["Density"].default_value = D_THIN
thin = os.path.join(OUT, "thin.json")
doc = exporter.export_scene(thin, log=lambda m: None)
check(doc["model"]["units"] == "radiometric", "export: a Blender scene renders in radiometric units")
sc.render.engine = "CYCLES"
sc.cycles.samples = 128
thin_imgs = []
for seed in (0, 1):
    sc.cycles.seed = seed
    thin_imgs.append(fx.channel(fx.render_cycles(os.path.join(OUT, "cycles_thin_%d.exr" % seed)), "ViewLayer.Combined.R"))
ct = 0.5 * (thin_imgs[0] + thin_imgs[1])
io = fx.shaft_render(A["build"], thin, os.path.join(OUT, "paper_thin.exr"), "--preset", "final",
                     "--set", "model.is_gain=0")["Io.R"]
# The extinction the paper model leaves out, from shaft's physical model of the same dust.
phys = fx.shaft_render(A["build"], thin, os.path.join(OUT, "physical_thin.exr"), "--preset", "reference",
                       "--set", "render.spp=4", "--set", "model.name=physical")["R"]
m = io > 0.1 * io.max()
ratio = ct[m].mean() / io[m].mean()
expected = phys[m].mean() / io[m].mean()
thin_noise = abs(thin_imgs[0][m].mean() - thin_imgs[1][m].mean()) / ct[m].mean()
print("thin: Cycles seed-to-seed difference of the mean: %.2e" % thin_noise, file=sys.stderr)
# Tolerance: at this density Cycles renders 2.0 % below shaft's physical model (measured;
# 0.3 % at Density 0.6 above), its seed-to-seed noise is 0.3 %.
check(m.sum() > 200 and abs(ratio / expected - 1) < 0.03,
      "thin dust (Density %g): Cycles / paper-model I_o over %d pixels = %.4f; the physical model's extinction "
      "predicts %.4f (relative difference %.2e)" % (D_THIN, m.sum(), ratio, expected, abs(ratio / expected - 1)))
paper = fx.shaft_render(A["build"], thin, os.path.join(OUT, "paper_units.exr"), "--preset", "final",
                        "--set", "model.is_gain=0", "--set", "model.units=paper")["Io.R"]
check(paper[m].mean() / io[m].mean() > 50, "in paper units the same dust is %.0fx brighter"
      % (paper[m].mean() / io[m].mean()))
fx.finish(failures)
