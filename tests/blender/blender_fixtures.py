"""Shared pieces of the Blender tests (run inside Blender: `blender -b --factory-startup
--python tests/blender/test_X.py -- ARGS`): a small room built from scratch, Cycles set up
for tiny exact renders, EXR reading, and running shaft's tools."""

import json
import math
import os
import subprocess
import sys

import bpy
import numpy as np
from mathutils import Vector

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, os.path.join(REPO, "tools", "blender"))

import OpenImageIO as oiio  # noqa: E402  (python3-openimageio; Blender uses the system Python)


def args():
    """--build DIR (shaft's build tree) and --out DIR (scratch) after `--`."""
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    out = {"build": os.path.join(REPO, "build"), "out": None}
    i = 0
    while i < len(argv):
        if argv[i] in ("--build", "--out"):
            out[argv[i][2:]] = os.path.abspath(argv[i + 1])
            i += 2
        else:
            i += 1
    if out["out"] is None:
        out["out"] = os.path.join(out["build"], "test_output", "blender_" + os.path.splitext(os.path.basename(sys.argv[-1]))[0])
    os.makedirs(out["out"], exist_ok=True)
    return out



def engine_setup():
    """The engine tests' start: args(), the build tree's module and a Sun05 cache of its own
    for the engine ($SHAFT_BUILD_DIR, $SHAFT_CACHE_DIR), the add-on registered. (out, build)."""
    a = args()
    os.environ["SHAFT_BUILD_DIR"] = a["build"]
    os.environ.setdefault("SHAFT_CACHE_DIR", os.path.join(a["build"], "test-cache"))
    import shaft_blender
    shaft_blender.register()
    return a["out"], a["build"]

def empty_scene():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    sc = bpy.context.scene
    world = bpy.data.worlds.new("black")
    world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.0
    sc.world = world
    return sc


def bare_material(name):
    """A node material holding only its Material Output: (material, node tree)."""
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    nt = mat.node_tree
    for n in list(nt.nodes):
        if n.type != "OUTPUT_MATERIAL":
            nt.nodes.remove(n)
    return mat, nt


def diffuse(name, color):
    mat, nt = bare_material(name)
    d = nt.nodes.new("ShaderNodeBsdfDiffuse")
    d.inputs["Color"].default_value = (color[0], color[1], color[2], 1)
    nt.links.new(d.outputs["BSDF"], nt.nodes["Material Output"].inputs["Surface"])
    return mat


def box(name, lo, hi, color=(0.8, 0.8, 0.8), rotation=(0, 0, 0), modifier=None):
    """A box mesh with its own object transform (so the exporter has to apply it)."""
    c = [(lo[i] + hi[i]) / 2 for i in range(3)]
    h = [(hi[i] - lo[i]) / 2 for i in range(3)]
    verts = [(sx, sy, sz) for sz in (-1, 1) for sy in (-1, 1) for sx in (-1, 1)]
    faces = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    me = bpy.data.meshes.new(name)
    me.from_pydata(verts, [], faces)
    ob = bpy.data.objects.new(name, me)
    ob.location = c
    ob.scale = h
    ob.rotation_euler = rotation
    me.materials.append(diffuse(name, color))
    if modifier:
        ob.modifiers.new(modifier, modifier)
    bpy.context.scene.collection.objects.link(ob)
    return ob


def camera(location, target, lens=35.0, sensor_fit="AUTO", res=(96, 64), pixel_aspect=(1, 1)):
    sc = bpy.context.scene
    cam = bpy.data.cameras.new("cam")
    cam.lens = lens
    cam.sensor_fit = sensor_fit
    ob = bpy.data.objects.new("cam", cam)
    ob.location = location
    d = Vector(target) - Vector(location)
    ob.rotation_euler = d.to_track_quat("-Z", "Y").to_euler()
    sc.collection.objects.link(ob)
    sc.camera = ob
    sc.render.resolution_x, sc.render.resolution_y = res
    sc.render.resolution_percentage = 100
    sc.render.pixel_aspect_x, sc.render.pixel_aspect_y = pixel_aspect
    return ob


def light(kind, location=(0, 0, 3), target=None, energy=100.0, **kw):
    L = bpy.data.lights.new(kind.lower(), kind)
    L.energy = energy
    if kind != "SUN":
        L.shadow_soft_size = 0.0
    else:
        L.angle = 0.0
    for k, v in kw.items():
        setattr(L, k, v)
    ob = bpy.data.objects.new(kind.lower(), L)
    ob.location = location
    if target is not None:
        ob.rotation_euler = (Vector(target) - Vector(location)).to_track_quat("-Z", "Y").to_euler()
    bpy.context.scene.collection.objects.link(ob)
    return ob


def volume(path, location=(0, 0, 0), scale=1.0, density=None):
    vol = bpy.data.volumes.new("dust")
    vol.filepath = path
    ob = bpy.data.objects.new("dust", vol)
    ob.location = location
    ob.scale = (scale, scale, scale)
    if density is not None:
        mat, nt = bare_material("dust")
        pv = nt.nodes.new("ShaderNodeVolumePrincipled")
        pv.name = "Principled Volume"
        pv.inputs["Density"].default_value = density
        nt.links.new(pv.outputs["Volume"], nt.nodes["Material Output"].inputs["Volume"])
        vol.materials.append(mat)
    bpy.context.scene.collection.objects.link(ob)
    return ob


def cycles(samples=1, bounces=0, filter_width=0.01, z=True):
    """Cycles for tiny exact renders: CPU, fixed seed, no denoising, a pixel filter of 0.01 px
    (each sample goes through the pixel centre, like shaft's spp = 1)."""
    sc = bpy.context.scene
    sc.render.engine = "CYCLES"
    c = sc.cycles
    c.device = "CPU"
    c.samples = samples
    c.use_adaptive_sampling = False
    c.use_denoising = False
    c.seed = 0
    c.max_bounces = bounces
    c.diffuse_bounces = bounces
    c.glossy_bounces = bounces
    c.transmission_bounces = bounces
    c.volume_bounces = 0
    c.transparent_max_bounces = 0
    c.caustics_reflective = False
    c.caustics_refractive = False
    c.filter_width = filter_width
    c.sample_clamp_direct = 0
    c.sample_clamp_indirect = 0
    sc.render.threads_mode = "FIXED"
    sc.render.threads = 2
    sc.view_layers[0].use_pass_z = z
    sc.render.film_transparent = False
    sc.view_settings.view_transform = "Standard"
    sc.render.image_settings.file_format = "OPEN_EXR_MULTILAYER"
    sc.render.image_settings.color_depth = "32"
    sc.render.image_settings.exr_codec = "ZIP"


def render_cycles(path):
    sc = bpy.context.scene
    sc.render.filepath = path
    bpy.ops.render.render(write_still=True)
    return read_exr(path)


def read_exr(path):
    """{channel name: H x W float array} of an EXR file."""
    inp = oiio.ImageInput.open(path)
    if inp is None:
        raise RuntimeError("cannot open %s: %s" % (path, oiio.geterror()))
    spec = inp.spec()
    data = inp.read_image(0, 0, 0, spec.nchannels, "float")
    inp.close()
    data = np.asarray(data).reshape(spec.height, spec.width, spec.nchannels)
    return {name: data[:, :, i] for i, name in enumerate(spec.channelnames)}


def channel(img, *names):
    for n in names:
        if n in img:
            return img[n]
    raise KeyError("none of %s in %s" % (names, sorted(img)))


def camera_rays(cam):
    """Unit ray directions (H x W x 3) through the pixel centres of shaft's camera (the
    pinhole of docs/render.md, computed here independently of the renderer)."""
    frm, to, up = (np.array(cam[k], float) for k in ("from", "to", "up"))
    w, h = cam["resolution"]
    f = to - frm
    f /= np.linalg.norm(f)
    r = np.cross(f, up)
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    t = math.tan(math.radians(cam["fov"]) / 2)
    aspect = w * cam.get("pixel_aspect", 1.0) / h
    xs = (2 * (np.arange(w) + 0.5) / w - 1) * t * aspect
    ys = (1 - 2 * (np.arange(h) + 0.5) / h) * t
    d = f[None, None, :] + xs[None, :, None] * r[None, None, :] + ys[:, None, None] * u[None, None, :]
    return d / np.linalg.norm(d, axis=2)[:, :, None], f


def project(cam, p):
    """Pixel coordinates (x right, y down, from the top-left corner) of world point p."""
    frm, to, up = (np.array(cam[k], float) for k in ("from", "to", "up"))
    w, h = cam["resolution"]
    f = to - frm
    f /= np.linalg.norm(f)
    r = np.cross(f, up)
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    q = np.array(p) - frm
    t = math.tan(math.radians(cam["fov"]) / 2)
    aspect = w * cam.get("pixel_aspect", 1.0) / h
    x = (q @ r) / (q @ f) / (t * aspect)
    y = (q @ u) / (q @ f) / t
    return (x + 1) * w / 2, (1 - y) * h / 2


def run(cmd, **kw):
    r = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)
    if r.returncode != 0:
        raise RuntimeError("%s failed (%d):\n%s%s" % (" ".join(cmd), r.returncode, r.stdout, r.stderr))
    return r


def bake_box_dust(build, path, lo, hi, voxel=0.05, mu=-3.0, sigma=0.05, seed=0):
    """A box of nearly uniform dust (log-normal with x in [0, 10]: d̄ = Φ((ln x − μ)/σ) ≈ 1 for
    most voxels at μ = −3) written by shaft-bake."""
    recipe = {"version": 1, "seed": seed,
              "domain": {"shape": "box", "min": list(lo), "max": list(hi), "voxel_size": voxel},
              "density": {"model": "lognormal", "mu": mu, "sigma": sigma}}
    rp = path + ".recipe.json"
    with open(rp, "w") as f:
        json.dump(recipe, f)
    run([os.path.join(build, "shaft-bake"), rp, "-o", path, "--quiet"])
    return path


def shaft_render(build, scene, out, *extra):
    run([os.path.join(build, "shaft-render"), scene, "-o", out, "--quiet", *extra])
    return read_exr(out)


# The checks of a test script: each prints ok/FAIL; finish(failures) turns them into the exit status.
failures = []


def check(cond, msg):
    print(("ok   " if cond else "FAIL ") + msg, file=sys.stderr)
    if not cond:
        failures.append(msg)


def finish(failures):
    """Exit status for CTest (Blender itself would exit 0)."""
    sys.stdout.flush()
    sys.stderr.flush()
    if failures:
        for f in failures:
            print("FAIL: " + f, file=sys.stderr)
        sys.stderr.flush()
        os._exit(1)
    print("PASS", file=sys.stderr)
    sys.stderr.flush()
    os._exit(0)
