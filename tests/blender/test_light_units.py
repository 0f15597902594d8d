"""Light units: Blender's watts and sun strength against shaft's intensities, by rendering both.

A white-ish Lambertian floor (albedo 0.8), seen from above, lit in turn by a point light,
a spot light (a 70-degree cone with blend 0.4, so the soft edge crosses the image) and a
sun at 35 degrees. Cycles renders direct light only (0 bounces, black world); shaft renders
the exported scene, and its surface radiance (beauty - Io - Is) is compared per pixel with
Cycles' Combined pass. The add-on's rules (shaft_blender/convert.py):

  point, spot: intensity = watts / (4 pi);  sun: intensity = strength;
  spot: cone_angle = spot_size / 2, soft_edge from blend in cosine space.

Prints the relative error of each rule (median over the lit pixels) and fails above 1 %;
for the spot also the worst pixel inside the soft edge.

Usage: blender -b --factory-startup --python tests/blender/test_light_units.py -- --build BUILD
"""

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


def case(tag, kind, location, target, energy, **kw):
    fx.empty_scene()
    fx.box("floor", (-6, -6, -0.1), (6, 6, 0), (0.8, 0.8, 0.8))
    fx.light(kind, location, target=target, energy=energy, **kw)
    fx.camera((0, 0, 3.0), (0, 0.0001, 0), lens=20.0, res=(64, 64))
    dust = fx.volume(os.path.join(OUT, "dust.vdb"), location=(0, 0, 1.0))
    fx.cycles(samples=4, z=False)
    bpy.context.scene.cycles.light_sampling_threshold = 0.0
    scene = os.path.join(OUT, tag + ".json")
    doc = exporter.export_scene(scene, log=lambda m: print(m, file=sys.stderr))
    dust.hide_render = True
    cyc = fx.render_cycles(os.path.join(OUT, tag + "_cycles.exr"))
    c = fx.channel(cyc, "ViewLayer.Combined.R", "Combined.R")
    sh = fx.shaft_render(A["build"], scene, os.path.join(OUT, tag + "_shaft.exr"),
                         "--set", "model.io_gain=0", "--set", "model.is_gain=0", "--set", "render.shadow=none")
    s = sh["R"] - sh["Io.R"] - sh["Is.R"]
    return doc, c, s


def compare(tag, c, s, mask, tol=0.01):
    ratio = c[mask] / s[mask]
    med = float(np.median(ratio))
    err = abs(med - 1.0)
    spread = float(np.percentile(np.abs(ratio / med - 1), 95))
    check(mask.sum() > 100 and err < tol and spread < 0.02,
          "%s: Cycles / shaft surface radiance = %.4f (LIGHT-UNIT relative error %.2e), 95th pct spread %.2e, %d pixels"
          % (tag, med, err, spread, mask.sum()))
    return err


fx.bake_box_dust(A["build"], os.path.join(OUT, "dust.vdb"), (-0.2, -0.2, -0.2), (0.2, 0.2, 0.2), voxel=0.1)

doc, c, s = case("point", "POINT", (0.3, -0.2, 1.5), None, 100.0)
check(abs(doc["lights"][0]["intensity"] - 100.0 / (4 * math.pi)) < 1e-9, "point: 100 W -> intensity 100/(4 pi)")
compare("point", c, s, s > 0.02 * s.max())

doc, c, s = case("sun", "SUN", (0, 0, 5), (math.tan(math.radians(35)) * 5, 0, 0), 3.0)
compare("sun", c, s, s > 0.02 * s.max())

doc, c, s = case("spot", "SPOT", (0.2, 0.1, 2.0), (0.2, 0.1, 0), 200.0, spot_size=math.radians(70), spot_blend=0.4)
L = doc["lights"][0]
print("spot: cone_angle %.4f soft_edge %.4f" % (L["cone_angle"], L["soft_edge"]), file=sys.stderr)
compare("spot (all lit pixels)", c, s, s > 0.02 * s.max())
edge = (s > 0.05 * s.max()) & (s < 0.95 * s.max())
r = c[edge] / s[edge]
check(edge.sum() > 50 and np.percentile(np.abs(r - 1), 95) < 0.03,
      "spot: the soft edge (%d pixels): Cycles / shaft within 3%% at the 95th percentile (%.3g), worst %.3g"
      % (edge.sum(), np.percentile(np.abs(r - 1), 95), np.abs(r - 1).max()))
outside = s == 0
check(np.abs(c[outside]).max() < 1e-4 * c.max(), "spot: dark outside the cone in both (Cycles max %.2g)" % np.abs(c[outside]).max())
fx.finish(failures)
