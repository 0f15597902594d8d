"""docs/img/blender_composite.png: a room rendered by Cycles, shaft's dust composited over it.

Run inside Blender (docs/blender.md, "Walk-through"):

    blender -b --factory-startup --python docs/make_blender_figure.py -- [--build build] [--out DIR] [--quick]

It builds the shot in Blender (a room, a window in the left wall, a low sun through it, a
camera), bakes dust for the room with shaft-bake, exports the shot with the add-on, renders
the room with Cycles (beauty + Z) and the dust with shaft-render, and composites by depth:

    out = Cycles beauty + (Io + Is) where shaft's surface depth (converted to Cycles' planar
          Z) is not behind Cycles' Z, else Cycles beauty alone.

(shaft marches each ray only up to the first surface it hits, which is the surface Cycles
hits: tests/blender/test_align.py; the depth test guards against geometry only Blender sees.)
Writes blender_cycles.png (the room alone), blender_composite.png and the EXRs to --out.
"""

import json
import math
import os
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
sys.path.insert(0, os.path.join(REPO, "tools", "blender"))
sys.path.insert(0, os.path.join(REPO, "tests", "blender"))

import bpy  # noqa: E402
import numpy as np  # noqa: E402
import OpenImageIO as oiio  # noqa: E402

import blender_fixtures as fx  # noqa: E402
from shaft_blender import exporter  # noqa: E402

argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
build = os.path.join(REPO, "build")
out = os.path.join(REPO, "build", "blender_figure")
quick = "--quick" in argv
for i, a in enumerate(argv):
    if a == "--build":
        build = os.path.abspath(argv[i + 1])
    if a == "--out":
        out = os.path.abspath(argv[i + 1])
os.makedirs(out, exist_ok=True)
W, H = (160, 90) if quick else (480, 270)

# ---- the shot ---------------------------------------------------------------------------
fx.empty_scene()
sc = bpy.context.scene
sc.world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.02
fx.box("floor", (-2.2, -3, -0.1), (2.2, 2.2, 0), (0.55, 0.5, 0.45))
fx.box("ceiling", (-2.2, -3, 2.6), (2.2, 2.2, 2.7), (0.8, 0.8, 0.8))
fx.box("back", (-2.2, 2.1, 0), (2.2, 2.2, 2.6), (0.7, 0.65, 0.6))
fx.box("right", (2.1, -3, 0), (2.2, 2.2, 2.6), (0.6, 0.62, 0.66))
# The left wall with a window (y in [-0.6, 0.6], z in [0.9, 2.0]) and two mullions.
fx.box("left_low", (-2.2, -3, 0), (-2.1, 2.2, 0.9), (0.6, 0.62, 0.66))
fx.box("left_high", (-2.2, -3, 2.0), (-2.1, 2.2, 2.6), (0.6, 0.62, 0.66))
fx.box("left_front", (-2.2, -3, 0.9), (-2.1, -0.6, 2.0), (0.6, 0.62, 0.66))
fx.box("left_back", (-2.2, 0.6, 0.9), (-2.1, 2.2, 2.0), (0.6, 0.62, 0.66))
fx.box("mullion_v", (-2.2, -0.03, 0.9), (-2.1, 0.03, 2.0), (0.3, 0.25, 0.2))
fx.box("mullion_h", (-2.2, -0.6, 1.42), (-2.1, 0.6, 1.48), (0.3, 0.25, 0.2))
fx.box("table", (0.3, 0.4, 0), (1.3, 1.4, 0.7), (0.35, 0.22, 0.12))
sun_dir = np.array([1.0, 0.25, -0.6])
fx.light("SUN", tuple(-3 * sun_dir), target=(0, 0, 0), energy=6.0)
fx.camera((1.4, -2.8, 1.25), (-0.6, 0.6, 0.9), lens=24.0, res=(W, H))
# Dust: the room's air, where the sun can reach (shaft-bake, log-normal over white noise).
dust = os.path.join(out, "room_dust.vdb")
recipe = {"version": 1, "seed": 7,
          "domain": {"shape": "box", "min": [-2.05, -1.6, 0.02], "max": [1.0, 1.6, 2.2],
                     "voxel_size": 0.04 if quick else 0.02},
          "density": {"model": "lognormal", "mu": 2.0, "sigma": 0.1,
                      "drivers": [{"type": "white"}, {"type": "gabor", "contrast": 0.6}]},
          "direction": {"model": "uniform"}}
with open(dust + ".recipe.json", "w") as f:
    json.dump(recipe, f, indent=1)
fx.run([os.path.join(build, "shaft-bake"), dust + ".recipe.json", "-o", dust, "--quiet"])
fx.volume(dust)

# ---- export, render both ----------------------------------------------------------------
scene_path = os.path.join(out, "room.json")
sc["shaft_model"] = json.dumps({"io_gain": 0.02, "is_gain": 0.5})
doc = exporter.export_scene(scene_path, log=lambda m: print(m, file=sys.stderr))
bpy.data.objects["dust"].hide_render = True  # the dust is shaft's
fx.cycles(samples=16 if quick else 96, bounces=4, filter_width=1.5)
sc.cycles.volume_bounces = 0
try:  # Debian's Blender has OpenImageDenoise on x86-64 CPUs with SSE4.1
    sc.cycles.use_denoising = not quick
    sc.cycles.denoiser = "OPENIMAGEDENOISE"
except (AttributeError, TypeError):
    sc.cycles.use_denoising = False
cyc = fx.render_cycles(os.path.join(out, "room_cycles.exr"))
rgb_c = np.stack([fx.channel(cyc, "ViewLayer.Combined." + c) for c in "RGB"], axis=2)
zc = fx.channel(cyc, "ViewLayer.Depth.Z")
sh = fx.shaft_render(build, scene_path, os.path.join(out, "room_shaft.exr"), "--preset", "preview")
dust_rgb = np.stack([sh["Io." + c] + sh["Is." + c] for c in "RGB"], axis=2)
dirs, fwd = fx.camera_rays(doc["camera"])
ds = sh["depth.Z"]
hit_s = np.isfinite(ds) & (ds > 0)
zs = np.where(hit_s, ds * (dirs @ fwd), np.inf)  # shaft's ray distance -> Cycles' planar Z
zcc = np.where(zc < 1e9, zc, np.inf)
visible = zs <= zcc * (1 + 1e-4)  # the dust reaches at least as far as what Cycles shows
agree = np.isclose(zs, zcc, rtol=1e-3) | (np.isinf(zs) & np.isinf(zcc))
print("depth: shaft and Cycles agree at %.2f %% of pixels; dust kept at %.2f %%"
      % (100 * agree.mean(), 100 * visible.mean()), file=sys.stderr)
comp = rgb_c + dust_rgb * visible[:, :, None]


def save_png(path, img):
    x = np.clip(img, 0, None)
    x = x / (1 + x / 4.0)  # a soft shoulder above 1
    x = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(np.clip(x, 0.0031308, None), 1 / 2.4) - 0.055)
    x = (np.clip(x, 0, 1) * 255 + 0.5).astype(np.uint8)
    o = oiio.ImageOutput.create(path)
    o.open(path, oiio.ImageSpec(x.shape[1], x.shape[0], 3, "uint8"))
    o.write_image(x)
    o.close()


save_png(os.path.join(out, "blender_cycles.png"), rgb_c)
save_png(os.path.join(out, "blender_composite.png"), comp)
if not quick:
    img = os.path.join(HERE, "img")
    both = np.concatenate([rgb_c, np.ones((H, 4, 3)), comp], axis=1)
    save_png(os.path.join(img, "blender_composite.png"), both)
    print("wrote docs/img/blender_composite.png", file=sys.stderr)
sys.stderr.flush()
os._exit(0)
