"""Grids no one here wrote: a Mantaflow smoke cache baked by Blender, used by shaft.

A tiny gas simulation (domain cube of edge 2 centred at (0, 0, 1), resolution 16, an inflow
sphere near the floor) is baked headless to OpenVDB by stepping the frames (the route that
works in Debian's Blender 3.4: bpy.ops.fluid.bake_all fails headless). Its cache files hold
five grids (density, flame, temperature, shadow: float; velocity: vec3s, staggered) whose
transform is local to the domain. Then:

  (a) the add-on exports the shot (camera, sun, the domain): the volume is the current
      frame's cache file placed at the domain's minimum corner; shaft-render renders it with
      the physical model; the dust lands inside the domain and where the flow rises;
  (b) a recipe uses the cache's density as its `grid` driver (in the cache's coordinates)
      and shaft-bake bakes it;
  (c) shaft-render renders that bake with the paper's model, placed like the cache;
  and the cache's other grids: `velocity` as the density grid is refused naming its type,
  `--list-grids` lists all five.

Usage: blender -b --factory-startup --python tests/blender/test_smoke_cache.py -- --build BUILD
"""

import json
import os
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import blender_fixtures as fx  # noqa: E402

import bpy  # noqa: E402
import numpy as np  # noqa: E402

from shaft_blender import exporter  # noqa: E402

A = fx.args()
OUT = A["out"]
BUILD = A["build"]
failures, check = fx.failures, fx.check
FRAMES = 12


def run(cmd):
    return subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


# ---- the simulation -------------------------------------------------------------------
fx.empty_scene()
sc = bpy.context.scene
cache = os.path.join(OUT, "cache")
bpy.ops.mesh.primitive_cube_add(size=2.0, location=(0, 0, 1))
domain = bpy.context.active_object
domain.name = "domain"
mod = domain.modifiers.new("Fluid", "FLUID")
mod.fluid_type = "DOMAIN"
ds = mod.domain_settings
ds.domain_type = "GAS"
ds.resolution_max = 16
ds.cache_directory = cache
ds.cache_data_format = "OPENVDB"
ds.cache_type = "REPLAY"
ds.cache_frame_start, ds.cache_frame_end = 1, FRAMES
bpy.ops.mesh.primitive_uv_sphere_add(radius=0.3, location=(0.2, -0.1, 0.4))
flow = bpy.context.active_object
flow.name = "flow"
fm = flow.modifiers.new("Fluid", "FLUID")
fm.fluid_type = "FLOW"
fm.flow_settings.flow_type = "SMOKE"
fm.flow_settings.flow_behavior = "INFLOW"
flow.hide_render = True  # the emitter is not part of the picture
sc.frame_start, sc.frame_end = 1, FRAMES
for f in range(1, FRAMES + 1):
    sc.frame_set(f)
path = os.path.join(cache, "data", "fluid_data_%04d.vdb" % FRAMES)
check(os.path.isfile(path), "Blender baked the smoke cache (%s)" % os.path.relpath(path, OUT))

r = run([os.path.join(BUILD, "shaft-render"), "--list-grids", path])
listing = r.stdout + r.stderr
check(r.returncode == 0 and all(g in listing for g in ("density", "velocity", "shadow", "temperature", "flame")),
      "--list-grids reads the cache's five grids:\n" + listing.strip())

# ---- (a) the exported shot, rendered with the physical model ---------------------------
fx.light("SUN", (0, 0, 5), target=(0.5, 0.3, 0), energy=5.0)
fx.camera((0.3, -4.5, 1.2), (0, 0, 1.0), lens=35, res=(64, 48))
scene_path = os.path.join(OUT, "smoke.json")
doc = exporter.export_scene(scene_path, log=lambda m: print(m, file=sys.stderr))
vol = doc["volume"]
check(os.path.normpath(os.path.join(OUT, vol["path"])) == path
      and np.allclose(vol["translate"], (-1 + 0.0625, -1 + 0.0625, 0.0625)) and abs(vol["scale"] - 1) < 1e-9,
      "export: the domain's cache for frame %d, placed at its minimum corner + half a cell (translate %s)"
      % (FRAMES, vol["translate"]))
# The transform trap, measured: on frame 1 the smoke sits on the emitter (it has not risen
# yet): the density centroid of the placed cache is the sphere's centre in x and y.
import pyopenvdb as vdb  # noqa: E402
g1 = vdb.read(os.path.join(cache, "data", "fluid_data_0001.vdb"), "density")
pts, wts = [], []
for item in g1.citerOnValues():
    if item.count == 1:
        pts.append(g1.transform.indexToWorld(item.min))
        wts.append(item.value)
cen = (np.array(pts) * np.array(wts)[:, None]).sum(0) / sum(wts) + np.array(vol["translate"])
check(np.abs(cen[:2] - np.array([0.2, -0.1])).max() < 0.01,
      "placement: frame 1's smoke centroid (%.4f, %.4f) is on the emitter (0.2, -0.1) (placed at the bare corner "
      "it would be %.4f off)" % (cen[0], cen[1], 0.0625))
check(doc["geometry"] == [], "export: the domain and the hidden emitter are not geometry")
doc["model"] = {"name": "physical", "density_scale": 4.0}
with open(scene_path, "w") as f:
    json.dump(doc, f)
r = run([os.path.join(BUILD, "shaft-render"), scene_path, "-o", os.path.join(OUT, "smoke_physical.exr")])
check(r.returncode == 0, "(a) shaft-render renders the cache with the physical model (exit %d)%s"
      % (r.returncode, "" if r.returncode == 0 else ": " + r.stderr[-400:]))
if r.returncode == 0:
    img = fx.read_exr(os.path.join(OUT, "smoke_physical.exr"))
    io = img["Io.R"]
    check(np.isfinite(io).all() and io.max() > 0, "(a) finite, not black (max Io %.3g)" % io.max())
    # Where the dust shows must be where the smoke is: project the cache's active voxels'
    # world bounds (file bounds + translate) and check the lit pixels lie inside.
    import pyopenvdb as vdb  # noqa: E402
    g = vdb.read(path, "density")
    lo, hi = g.evalActiveVoxelBoundingBox()
    xf = np.array([g.transform.indexToWorld(c) for c in ((lo[0] - 0.5, lo[1] - 0.5, lo[2] - 0.5),
                                                         (hi[0] + 0.5, hi[1] + 0.5, hi[2] + 0.5))])
    wlo, whi = xf.min(0) + np.array(vol["translate"]), xf.max(0) + np.array(vol["translate"])
    check((wlo >= np.array([-1, -1, 0]) - 1e-3).all() and (whi <= np.array([1, 1, 2]) + 1e-3).all(),
          "(a) the placed smoke %s..%s lies inside the domain [-1,1]x[-1,1]x[0,2]" % (wlo.round(3), whi.round(3)))
    act = g.activeVoxelCount()
    print("cache: %d active density voxels, voxel size %s, value range %s" % (act, g.transform.voxelSize(),
                                                                            g.evalMinMax()), file=sys.stderr)
    # The flow rises from (0.2, -0.1, 0.4): the image's brightest column is near its projection.
    cols = io.sum(0)
    cam = doc["camera"]
    px, _ = fx.project(cam, (0.2, -0.1, 1.0))
    check(abs(np.argmax(cols) + 0.5 - px) < 8, "(a) the brightest column %d is near the plume's projection x = %.1f"
          % (np.argmax(cols), px))

# Other grids of the cache: a vector grid as density is refused, naming the grid and type.
d2 = dict(doc, volume=dict(vol, density_grid="velocity"))
p2 = os.path.join(OUT, "smoke_velocity.json")
with open(p2, "w") as f:
    json.dump(d2, f)
r = run([os.path.join(BUILD, "shaft-render"), p2, "-o", os.path.join(OUT, "velocity.exr")])
check(r.returncode == 2 and "velocity" in r.stderr and not os.path.exists(os.path.join(OUT, "velocity.exr")),
      "the cache's velocity grid as density: refused (exit %d): %s" % (r.returncode, r.stderr.strip()[-300:]))

# ---- (b) the cache as the grid driver of a recipe ----------------------------------------
import pyopenvdb as vdb  # noqa: E402
g = vdb.read(path, "density")
vmax = float(g.evalMinMax()[1])
recipe = {"version": 1, "seed": 3,
          # The driver samples the cache in its own (domain-local) coordinates: bake there.
          "domain": {"shape": "box", "min": [0, 0, 0], "max": [2, 2, 2], "voxel_size": 0.04},
          "density": {"model": "lognormal", "mu": 0.5, "sigma": 0.5,
                      "drivers": [{"type": "white"}, {"type": "grid", "file": os.path.relpath(path, OUT),
                                                      "grid": "density", "min": 0.0, "max": vmax}]},
          "direction": {"model": "uniform"}}
rp = os.path.join(OUT, "from_cache.recipe.json")
with open(rp, "w") as f:
    json.dump(recipe, f)
baked = os.path.join(OUT, "from_cache.vdb")
r = run([os.path.join(BUILD, "shaft-bake"), rp, "-o", baked])
check(r.returncode == 0 and os.path.isfile(baked), "(b) shaft-bake with the cache as grid driver (exit %d)%s"
      % (r.returncode, "" if r.returncode == 0 else ": " + r.stderr[-400:]))
if r.returncode == 0:
    b = vdb.read(baked, "density")
    # Where the cache is empty the driver is 0, so the bake is 0 (multiply): the bake's
    # non-zero voxels lie where the cache has smoke.
    acc_b, acc_c = b.getConstAccessor(), g.getConstAccessor()
    bad = total = 0
    for item in b.citerOnValues():
        if item.value <= 0 or not item.active or item.count != 1:
            continue
        w = b.transform.indexToWorld(item.min)
        c = g.transform.worldToIndexCellCentered(w)
        total += 1
        # The driver is trilinear: a non-zero bake voxel has smoke within one cache voxel.
        near = max(acc_c.getValue((c[0] + i, c[1] + j, c[2] + k)) for i in (-1, 0, 1) for j in (-1, 0, 1)
                   for k in (-1, 0, 1))
        bad += near <= 0
    check(total > 100 and bad == 0, "(b) all %d non-zero bake voxels lie where the cache has smoke (%d do not)"
          % (total, bad))

    # ---- (c) render the bake, placed like the cache ---------------------------------------
    d3 = dict(doc, volume={"path": "from_cache.vdb", "translate": vol["translate"], "scale": 1.0},
              model={"name": "shaft"})
    p3 = os.path.join(OUT, "from_cache.json")
    with open(p3, "w") as f:
        json.dump(d3, f)
    r = run([os.path.join(BUILD, "shaft-render"), p3, "-o", os.path.join(OUT, "from_cache.exr")])
    check(r.returncode == 0, "(c) shaft-render renders the bake with the paper's model (exit %d)%s"
          % (r.returncode, "" if r.returncode == 0 else ": " + r.stderr[-400:]))
    if r.returncode == 0:
        img = fx.read_exr(os.path.join(OUT, "from_cache.exr"))
        check(np.isfinite(img["R"]).all() and img["Io.R"].max() > 0 and img["Is.R"].max() > 0,
              "(c) finite, Io and Is both lit")
fx.finish(failures)
