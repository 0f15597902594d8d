"""docs/img/blender_composite.png: a room made in Blender, its dust authored and baked in
Blender's panel and rendered by the SHAFT engine over Cycles on F12, beside Cycles' own volume
render of the same grid.

Run inside Blender (docs/blender.md, the picture at the top and "Brightness"):

    blender -b --factory-startup --python docs/make_blender_figure.py -- [--build build] [--out DIR] [--quick]

It builds the shot (a room, a window in the left wall, a low sun through it, a camera, a
Volume object in a collection of its own), sets the volume's dust recipe in its panel
properties and runs *Bake dust*, runs *Add shaft dust pass*, and renders F12 three ways:
  1. the room alone (Cycles, the compositor off);
  2. F12 as a user gets it: Cycles' room + shaft's dust (Io + Is) from the dust pass, no gain
     set (the paper model in Blender's units, model.units radiometric);
  3. Cycles' own volume render of the same grid (its Principled Volume, Density DENSITY,
     single scattering), from which shaft's dust took its density_scale.
and prints the brightness of the dust against the sunlit floor for 2 and 3 (docs/blender.md
"Brightness"). Writes the PNGs and EXRs to --out.
"""

import json
import math
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
sys.path.insert(0, os.path.join(REPO, "tools", "blender"))
sys.path.insert(0, os.path.join(REPO, "tests", "blender"))

import bpy  # noqa: E402
import numpy as np  # noqa: E402
import OpenImageIO as oiio  # noqa: E402

import blender_fixtures as fx  # noqa: E402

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
DENSITY = 8.0  # the Principled Volume's Density: σ_s = 8·d per metre, for Cycles and for shaft alike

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
# Dust: the room's air, where the sun can reach, authored in the volume's recipe panel.
import shaft_blender  # noqa: E402
os.environ["SHAFT_BUILD_DIR"] = build
os.environ.setdefault("SHAFT_CACHE_DIR", os.path.join(build, "test-cache"))
shaft_blender.register()
vob = fx.volume(os.path.join(out, "none.vdb"), density=DENSITY)
coll = bpy.data.collections.new("dust")
sc.collection.children.link(coll)
coll.objects.link(vob)
sc.collection.objects.unlink(vob)
bpy.context.view_layer.objects.active = vob
rec = vob.data.shaft_recipe
rec.seed = 7
rec.domain.min, rec.domain.max = (-2.05, -1.6, 0.02), (1.0, 1.6, 2.2)
rec.domain.voxel_size = 0.04 if quick else 0.02
rec.density.mu, rec.density.sigma = 2.0, 0.1
rec.density.drivers.add().type = "white"
g = rec.density.drivers.add()
g.type, g.contrast = "gabor", 0.6
bpy.ops.wm.save_as_mainfile(filepath=os.path.join(out, "room.blend"))
assert bpy.ops.shaft.bake_dust() == {"FINISHED"}, "Bake dust failed"

# ---- F12 three ways ---------------------------------------------------------------------
fx.cycles(samples=16 if quick else 96, bounces=4, filter_width=1.5)
sc.cycles.volume_bounces = 0
sc.cycles.transparent_max_bounces = 8
try:  # Debian's Blender has OpenImageDenoise on x86-64 CPUs with SSE4.1
    sc.cycles.use_denoising = not quick
    sc.cycles.denoiser = "OPENIMAGEDENOISE"
except (AttributeError, TypeError):
    sc.cycles.use_denoising = False
assert bpy.ops.scene.shaft_add_dust_pass() == {"FINISHED"}
dust_scene = bpy.data.scenes[sc.name + " shaft dust"]
dust_scene.shaft_render_knobs.preset = "preview"


def f12(name, compositing):
    sc.render.use_compositing = compositing
    img = fx.render_cycles(os.path.join(out, name))
    return np.stack([fx.channel(img, "ViewLayer.Combined." + c) if "ViewLayer.Combined.R" in img
                     else fx.channel(img, "Composite.Combined." + c) if "Composite.Combined.R" in img
                     else fx.channel(img, c) for c in "RGB"], axis=2)


sc.render.image_settings.file_format = "OPEN_EXR"  # F12's composited image (single layer)
room = f12("room_cycles.exr", False)
comp = f12("room_shaft.exr", True)
sc.view_layers[0].layer_collection.children["dust"].exclude = False  # Cycles renders the volume
# A volume costs Cycles ~100x the room (480x270, 96 samples at 2-voxel steps: hours on 2
# cores): 16 samples at 4-voxel steps, no denoiser; the brightness is a mean over many pixels.
sc.cycles.samples = 16
sc.cycles.volume_step_rate = 4.0
sc.cycles.use_denoising = False
cyc_vol = f12("room_cycles_volume.exr", False)

# Brightness: the dust over the floor's sun patch. The patch: the room's brightest 3 % of
# pixels; the shaft: of the pixels whose background is dark (the room's darker half, where
# Cycles' volume dims little behind the dust), the 20 % where shaft's dust adds the most.
lum = lambda x: x @ np.array([0.2126, 0.7152, 0.0722])  # noqa: E731
patch = lum(room) >= np.quantile(lum(room), 0.97)
added = lum(comp - room)
dark = lum(room) <= np.median(lum(room))
beam = dark & (added >= np.quantile(added[dark], 0.80))
floor = lum(room)[patch].mean()
shaft_dust = added[beam].mean()
cycles_dust = lum(cyc_vol - room)[beam].mean()
print("brightness: floor sun patch %.4f; dust in the shaft: shaft %.4f (dust/floor %.3f), Cycles' volume %.4f "
      "(dust/floor %.3f); shaft / Cycles %.3f" % (floor, shaft_dust, shaft_dust / floor, cycles_dust,
                                                  cycles_dust / floor, shaft_dust / cycles_dust), file=sys.stderr)


def save_png(path, img):
    x = np.clip(img, 0, None)
    x = x / (1 + x / 4.0)  # a soft shoulder above 1
    x = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(np.clip(x, 0.0031308, None), 1 / 2.4) - 0.055)
    x = (np.clip(x, 0, 1) * 255 + 0.5).astype(np.uint8)
    o = oiio.ImageOutput.create(path)
    o.open(path, oiio.ImageSpec(x.shape[1], x.shape[0], 3, "uint8"))
    o.write_image(x)
    o.close()


save_png(os.path.join(out, "blender_cycles.png"), room)
save_png(os.path.join(out, "blender_composite.png"), comp)
save_png(os.path.join(out, "blender_cycles_volume.png"), cyc_vol)
if not quick:
    img = os.path.join(HERE, "img")
    gap = np.ones((H, 4, 3))
    save_png(os.path.join(img, "blender_composite.png"), np.concatenate([room, gap, comp, gap, cyc_vol], axis=1))
    print("wrote docs/img/blender_composite.png", file=sys.stderr)
sys.stderr.flush()
os._exit(0)
