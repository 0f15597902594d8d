"""The SHAFT render engine (tools/blender/shaft_blender/engine.py): F12 on a small scene (a
floor, a box occluder, a sun, a baked dust box) writes Combined, Io, Is and Depth; Io, Is and
Combined are bit for bit shaft-render's on the exporter's scene of the same frame; Depth is
Blender's Z (shaft's ray distance times the pixel's ray cosine, 1e10 where nothing is hit);
the same without the module (the shaft-render subprocess); a missing .vdb, a .vdb without a
density grid and an area light each fail the render with a one-line report.

Usage: blender -b --factory-startup --python tests/blender/test_engine.py -- --build BUILD --out OUT
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import blender_fixtures as fx  # noqa: E402
import bpy  # noqa: E402
import numpy as np  # noqa: E402

OUT, BUILD = fx.engine_setup()
check = fx.check
from shaft_blender import engine, exporter  # noqa: E402
check(engine.find_module() is not None, "the shaft module is found under $SHAFT_BUILD_DIR/python")

VDB = fx.bake_box_dust(BUILD, os.path.join(OUT, "dust.vdb"), (-0.6, -0.6, 0.0), (0.6, 0.6, 1.2), voxel=0.06)


def build_scene():
    sc = fx.empty_scene()
    fx.box("floor", (-2, -2, -0.1), (2, 2, 0.0))
    fx.box("blocker", (-0.8, -0.8, 1.6), (0.1, 0.8, 1.7))
    fx.light("SUN", location=(0, 0, 4), target=(0.3, 0.2, 0), energy=3.0)
    fx.camera((0.5, -4.0, 1.4), (0, 0, 0.5), lens=35, res=(64, 36))
    vol = fx.volume(VDB)
    sc.render.engine = "SHAFT"
    sc.render.threads_mode = "FIXED"
    sc.render.threads = 2
    sc.render.image_settings.file_format = "OPEN_EXR_MULTILAYER"
    sc.render.image_settings.color_depth = "32"
    sc.render.image_settings.exr_codec = "ZIP"
    return sc, vol


def render(sc, name):
    """(EXR channels, None) of an F12 render to OUT/name, or (None, the error's text)."""
    path = os.path.join(OUT, name)
    if os.path.exists(path):
        os.unlink(path)
    sc.render.filepath = path
    try:
        bpy.ops.render.render(write_still=True)
    except RuntimeError as e:
        return None, str(e)
    return fx.read_exr(path), None


def layer(img, prefix, names):
    return np.stack([img[prefix + n] for n in names], axis=2)


sc, vol = build_scene()
img, err = render(sc, "engine.exr")
check(err is None, "F12 with engine SHAFT renders: %s" % err)
names = sorted({k.split(".")[1] for k in img}) if img else []
check(names == ["Combined", "Depth", "Io", "Is"], "passes Combined, Depth, Io, Is in the EXR: %s" % names)

# The exporter's scene of the same frame, rendered by shaft-render.
doc = exporter.export_scene(os.path.join(OUT, "exported", "scene.json"), sc, log=lambda m: None)
ref = fx.shaft_render(BUILD, os.path.join(OUT, "exported", "scene.json"), os.path.join(OUT, "cli.exr"), "--threads", "2")
for ours, theirs, chans in (("Io", "Io.", "RGB"), ("Is", "Is.", "RGB"), ("Combined", "", "RGBA")):
    a = layer(img, "ViewLayer.%s." % ours, chans)
    b = layer(ref, theirs, chans)
    differ = int(np.count_nonzero(a != b))
    check(differ == 0 and float(b.max()) > 0,
          "%s = shaft-render's %s bit for bit (%d of %d values differ; max %.4g)" % (ours, theirs or "beauty", differ, a.size, b.max()))
io = layer(ref, "Io.", "RGB")
check(float(io.max()) > 0 and float((io.sum(axis=2) == 0).mean()) < 0.95, "light in the dust: Io max %.4g" % io.max())

# Depth: Blender's Z, from an independent pinhole (the fixtures' camera rays).
rays, fwd = fx.camera_rays(doc["camera"])
t = ref["depth.Z"]
want = np.where(np.isfinite(t), t * (rays @ fwd), 1e10)
z = img["ViewLayer.Depth.Z"]
hit = np.isfinite(t)
rel = np.abs(z[hit] - want[hit]) / want[hit]
check(hit.any() and (~hit).any() and np.all(z[~hit] == 1e10) and float(rel.max()) < 1e-6,
      "Depth = ray distance x cosine (max relative difference %.2g over %d hit pixels), 1e10 on %d misses"
      % (rel.max() if hit.any() else -1, hit.sum(), (~hit).sum()))

# The exporter's output errors name the user's path, not a temporary file.
os.makedirs(os.path.join(OUT, "a dir.json"), exist_ok=True)
for target in (os.path.join(OUT, "dust.vdb", "scene.json"), os.path.join(OUT, "a dir.json")):
    try:
        exporter.export_scene(target, sc, log=lambda m: None)
        msg = None
    except exporter.ExportError as e:
        msg = str(e)
    check(msg is not None and (target in msg or os.path.dirname(target) in msg) and ".tmp" not in msg,
          "export to %s refused naming it: %s" % (os.path.basename(target), msg))

# Resolution percentage and pixel aspect: the render result's size is Blender's, the pixels
# the export's.
sc.render.resolution_percentage = 50
sc.render.pixel_aspect_x = 2.0
small, err = render(sc, "small.exr")
exporter.export_scene(os.path.join(OUT, "small", "scene.json"), sc, log=lambda m: None)
want = fx.shaft_render(BUILD, os.path.join(OUT, "small", "scene.json"), os.path.join(OUT, "cli_small.exr"))
check(err is None and small["ViewLayer.Io.R"].shape == (18, 32)
      and np.array_equal(layer(small, "ViewLayer.Io.", "RGB"), layer(want, "Io.", "RGB")),
      "50 %% with 2:1 pixels: a 32x18 result = shaft-render's: %s" % err)
sc.render.resolution_percentage = 100
sc.render.pixel_aspect_x = 1.0

# Without the module: the shaft-render subprocess gives the same pixels.
os.environ["SHAFT_BLENDER_NO_MODULE"] = "1"
img2, err = render(sc, "subprocess.exr")
del os.environ["SHAFT_BLENDER_NO_MODULE"]
check(err is None and all(np.array_equal(img2[k], img[k]) for k in img),
      "without the module (shaft-render subprocess): the same EXR pixels: %s" % err)

# `blender -b shot.blend -a` over frames 1-2 of an animated occluder: each frame is the
# depsgraph's (the shadow moves) and equals shaft-render on the exporter's scene of that frame.
blocker = bpy.data.objects["blocker"]
sc.frame_start, sc.frame_end = 1, 2
for f, x in ((1, 0.0), (2, 0.5)):
    blocker.location.x = x
    blocker.keyframe_insert("location", frame=f)
blend = os.path.join(OUT, "shot.blend")
bpy.ops.wm.save_as_mainfile(filepath=blend)
fx.run([bpy.app.binary_path, "-b", "--factory-startup", "-noaudio", blend, "--python-expr",
        "import sys; sys.path.insert(0, %r); import shaft_blender; shaft_blender.register()" % os.path.join(fx.REPO, "tools", "blender"),
        "-o", os.path.join(OUT, "seq_####"), "-a"], env=dict(os.environ))
frames = []
for f in (1, 2):
    sc.frame_set(f)
    exporter.export_scene(os.path.join(OUT, "exported_%d" % f, "scene.json"), sc, log=lambda m: None)
    want = fx.shaft_render(BUILD, os.path.join(OUT, "exported_%d" % f, "scene.json"), os.path.join(OUT, "cli_%d.exr" % f))
    got = fx.read_exr(os.path.join(OUT, "seq_%04d.exr" % f))
    frames.append(layer(got, "ViewLayer.Io.", "RGB"))
    check(np.array_equal(frames[-1], layer(want, "Io.", "RGB")) and np.array_equal(layer(got, "ViewLayer.Is.", "RGB"), layer(want, "Is.", "RGB")),
          "blender -b shot.blend -a, frame %d: Io and Is = shaft-render on that frame's export" % f)
check(not np.array_equal(frames[0], frames[1]), "the animated occluder moves its shadow (%d of %d Io values differ)"
      % (np.count_nonzero(frames[0] != frames[1]), frames[0].size))
sc.frame_set(1)
for f in (1, 2):
    blocker.keyframe_delete("location", frame=f)

# A volume sequence (shaft-bake's seq.####.vdb of a drifting recipe): F12 at frames 1-3
# renders each frame's own file: Io and Is = shaft-render of the frame-1 export with volume.path set
# by hand to that frame's file, and the three frames differ.
import json  # noqa: E402
recipe = os.path.join(OUT, "drift.recipe.json")
with open(recipe, "w") as fh:
    json.dump({"domain": {"min": [-0.6, -0.6, 0.0], "max": [0.6, 0.6, 1.2], "voxel_size": 0.06},
               "motion": {"fps": 24, "wind": [2.0, 0, 0]}}, fh)
fx.run([os.path.join(BUILD, "shaft-bake"), recipe, "-q", "--frames", "1-3", "-o", os.path.join(OUT, "seq.####.vdb")])
vol.data.filepath = os.path.join(OUT, "seq.0001.vdb")
vol.data.is_sequence = True
vol.data.frame_start, vol.data.frame_duration, vol.data.frame_offset = 1, 3, 0
sc.frame_set(1)
base = exporter.export_scene(os.path.join(OUT, "seq_export", "scene.json"), sc, log=lambda m: None)
seq = []
for f in (1, 2, 3):
    sc.frame_set(f)
    got, err = render(sc, "vol_%d.exr" % f)
    doc = json.loads(json.dumps(base))
    doc["volume"]["path"] = os.path.join(OUT, "seq.%04d.vdb" % f)
    sp = os.path.join(OUT, "seq_export", "frame_%d.json" % f)
    with open(sp, "w") as fh:
        json.dump(doc, fh)
    want = fx.shaft_render(BUILD, sp, os.path.join(OUT, "seq_cli_%d.exr" % f))
    seq.append(np.concatenate([layer(got, "ViewLayer.Io.", "RGB"), layer(got, "ViewLayer.Is.", "RGB")], axis=2)
               if got else None)
    check(err is None and np.array_equal(seq[-1], np.concatenate([layer(want, "Io.", "RGB"), layer(want, "Is.", "RGB")], axis=2)),
          "volume sequence, frame %d: Io and Is = shaft-render on seq.%04d.vdb: %s" % (f, f, err))
check(all(x is not None for x in seq) and not np.array_equal(seq[0], seq[1]) and not np.array_equal(seq[1], seq[2]),
      "the three frames of the sequence differ (%s Io/Is values differ between frames 1-2, 2-3)"
      % [int(np.count_nonzero(seq[i] != seq[i + 1])) for i in (0, 1)] if all(x is not None for x in seq) else "")
vol.data.is_sequence = False
vol.data.filepath = VDB
sc.frame_set(1)


def refused(what, needle):
    img, err = render(sc, "bad.exr")
    line = (err or "").strip()
    check(img is None and "shaft:" in line and needle in line and len(line.splitlines()) == 1
          and not os.path.exists(os.path.join(OUT, "bad.exr")),
          "%s: a failed render with one line naming %r: %r" % (what, needle, line))


missing = os.path.join(OUT, "no such dust.vdb")
vol.data.filepath = missing
refused("a missing .vdb", "no such dust.vdb")

import pyopenvdb  # noqa: E402  (python3-openvdb)
g = pyopenvdb.FloatGrid()
g.name = "temperature"
g.fill((0, 0, 0), (4, 4, 4), 1.0)
nodensity = os.path.join(OUT, "temperature.vdb")
pyopenvdb.write(nodensity, grids=[g])
vol.data.filepath = nodensity
refused("a .vdb without a density grid", "density")

vol.data.filepath = VDB
saved = {k: os.environ.get(k) for k in ("SHAFT_BLENDER_NO_MODULE", "SHAFT_BUILD_DIR", "PATH")}
os.environ.update({"SHAFT_BLENDER_NO_MODULE": "1", "SHAFT_BUILD_DIR": os.path.join(OUT, "nowhere"), "PATH": "/nonexistent"})
refused("neither the module nor shaft-render", "neither the shaft Python module nor shaft-render found")
for k, v in saved.items():
    if v is None:
        os.environ.pop(k, None)
    else:
        os.environ[k] = v
fx.light("AREA", location=(1, 1, 3), energy=10.0)
refused("an area light", "area")

fx.finish(fx.failures)
