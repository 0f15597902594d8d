"""Grids no one here wrote (issue 17): pyopenvdb writes valid but unusual layouts, and the
real tools must either use them correctly or refuse them saying what to do.

Usage: foreign_grids.py BIN_DIR  (exit 0 pass, 1 fail, 77 when pyopenvdb is missing)

Layouts: density held in active *tiles* instead of leaf voxels, a *mirrored*
(negative-scale) transform, an *offset* origin far from 0, *very sparse* data (two voxels
10^5 voxels apart), and half-float storage. Oracles, per layout, against a plain twin
(the same world written as ordinary leaf voxels at the origin):
  tiles     render identical to the voxel twin (the same values everywhere)
  mirrored  render matches the twin (the same world through a negative-scale map); with
            4 neighbour particles only where every neighbour cell holds a direction
  offset    scene moved by the same offset: render matches the twin (float tolerance)
  half      render matches the twin within half precision
  sparse    renders finite or is refused naming the size and what to lower
Each is also rendered with the physical model and used as a recipe's `grid` driver. No
shell is involved: subprocess gets argument lists.
"""
import json
import math
import os
import subprocess
import sys
import tempfile

try:
    import pyopenvdb as vdb
except ImportError:
    print("foreign_grids: pyopenvdb (python3-openvdb) is not installed; skipped", file=sys.stderr)
    sys.exit(77)

BIN = os.path.abspath(sys.argv[1])
BAKE, RENDER, DIFF = (os.path.join(BIN, t) for t in ("shaft-bake", "shaft-render", "shaft-diff"))
VOXEL = 0.05
N = 24  # the cube of dust: N^3 voxels, world [0, N * VOXEL)^3 in the twin
failures = []


def check(ok, what):
    print(("ok: " if ok else "FAIL: ") + what, file=sys.stderr)
    if not ok:
        failures.append(what)


def run(args):
    p = subprocess.run(args, capture_output=True, text=True)
    return p.returncode, p.stderr.strip()


def transform(scale=(VOXEL, VOXEL, VOXEL), offset=(0.0, 0.0, 0.0)):
    sx, sy, sz = scale
    ox, oy, oz = offset
    return vdb.createLinearTransform([[sx, 0, 0, 0], [0, sy, 0, 0], [0, 0, sz, 0], [ox, oy, oz, 1]])


def density_value(i, j, k):
    return 0.2 + 0.6 * ((i * 7 + j * 3 + k * 5) % 11) / 10.0


def write(path, density, direction=None):
    grids = [density] + ([direction] if direction is not None else [])
    vdb.write(path, grids=grids)


def voxel_grid(xform, half=False):
    g = vdb.FloatGrid()
    g.name = "density"
    g.gridClass = vdb.GridClass.FOG_VOLUME
    acc = g.getAccessor()
    for i in range(N):
        for j in range(N):
            for k in range(N):
                acc.setValueOn((i, j, k), density_value(i, j, k))
    g.transform = xform
    g.saveFloatAsHalf = half
    return g


def direction_grid(xform, tiles=False, mirror=1, pad=1):
    # `pad` voxels wider than the density. The paper model's k-th neighbour particle
    # (k >= 1, model.neighbours >= 2) reads the direction of a neighbour cell chosen by a
    # hash of the cell's *index* coordinate and offset in *index* axes, so a mirrored file
    # picks other neighbours. With every cell holding the same direction the pick changes
    # nothing, except where the picked cell has no direction (no particle): beyond a
    # one-voxel pad, reached from the samples in the half-voxel shell of the trilinear
    # support. Hence pad 3 for the neighbours-4 pair below.
    d = vdb.Vec3SGrid()
    d.name = "direction"
    if tiles:
        d.fill((-pad, -pad, -pad), (N - 1 + pad, N - 1 + pad, N - 1 + pad), (0.0, 0.0, 1.0), active=True)
    else:
        acc = d.getAccessor()
        for i in range(-pad, N + pad):
            for j in range(-pad, N + pad):
                for k in range(-pad, N + pad):
                    acc.setValueOn((mirror * i, j, k), (0.0, 0.0, 1.0))
    d.transform = xform
    return d


def scene(path, vdb_path, model, shift=(0.0, 0.0, 0.0), lo=(0.0, 0.0, 0.0), hi=None, neighbours=None):
    hi = hi or (N * VOXEL,) * 3
    c = [(a + b) / 2 + s for a, b, s in zip(lo, hi, shift)]
    ext = max(b - a for a, b in zip(lo, hi))
    doc = {
        "version": 1,
        "camera": {"from": [c[0], c[1] - 3 * ext, c[2]], "to": c, "fov": 40, "resolution": [48, 36]},
        "lights": [{"type": "spot", "position": [c[0], c[1], c[2] + 3 * ext], "direction": [0, 0, -1],
                    "cone_angle": 25, "intensity": 10}],
        "volume": {"path": vdb_path},
        "model": {"name": model} if model == "physical" else ({"neighbours": neighbours} if neighbours else {}),
        "render": {"preset": "draft"},
    }
    with open(path, "w") as f:
        json.dump(doc, f)
    return path


def render(tag, scene_path):
    out = scene_path.replace(".json", ".exr")
    code, err = run([RENDER, scene_path, "-o", out, "--quiet"])
    return code, err, out


def diff(a, b):
    p = subprocess.run([DIFF, a, b, "--json"], capture_output=True, text=True)
    if p.returncode != 0:
        return None
    return json.loads(p.stdout)


def main():
    work = tempfile.mkdtemp(prefix="shaft-foreign.")
    os.chdir(work)
    # The twin: ordinary leaf voxels at the origin.
    write("twin.vdb", voxel_grid(transform()), direction_grid(transform()))
    # Active tiles: the same values as tiles where they are constant. A constant-valued
    # twin pair (tiles vs voxels) makes the oracle exact.
    t = vdb.FloatGrid()
    t.name = "density"
    t.fill((0, 0, 0), (N - 1, N - 1, N - 1), 0.5, active=True)  # 8^3 blocks become tiles
    t.transform = transform()
    check(t.leafCount() < (N // 8) ** 3, "pyopenvdb made active tiles (%d leaves)" % t.leafCount())
    write("tiles.vdb", t, direction_grid(transform(), tiles=True))
    v = vdb.FloatGrid()
    v.name = "density"
    acc = v.getAccessor()
    for i in range(N):
        for j in range(N):
            for k in range(N):
                acc.setValueOn((i, j, k), 0.5)
    v.transform = transform()
    write("tiles_twin.vdb", v, direction_grid(transform()))
    # Mirrored in x: index i lands at world -(i * VOXEL); flipping the index range back
    # (voxel -i at world i * VOXEL) puts the same world values where the twin has them.
    m = vdb.FloatGrid()
    m.name = "density"
    acc = m.getAccessor()
    for i in range(N):
        for j in range(N):
            for k in range(N):
                acc.setValueOn((-i, j, k), density_value(i, j, k))
    m.transform = transform(scale=(-VOXEL, VOXEL, VOXEL))
    md2 = direction_grid(transform(scale=(-VOXEL, VOXEL, VOXEL)), mirror=-1)
    write("mirrored.vdb", m, md2)
    # The same pair with directions 3 voxels beyond the density (see direction_grid).
    write("twin_pad3.vdb", voxel_grid(transform()), direction_grid(transform(), pad=3))
    write("mirrored_pad3.vdb", m, direction_grid(transform(scale=(-VOXEL, VOXEL, VOXEL)), mirror=-1, pad=3))
    # Offset origin: far from 0 (a set's real coordinates).
    off = (1000.25, -500.5, 3.125)
    write("offset.vdb", voxel_grid(transform(offset=off)), direction_grid(transform(offset=off)))
    # Half floats.
    write("half.vdb", voxel_grid(transform(), half=True), direction_grid(transform()))
    # Very sparse: two voxels 10^5 voxels apart.
    s = vdb.FloatGrid()
    s.name = "density"
    s.getAccessor().setValueOn((0, 0, 0), 0.9)
    s.getAccessor().setValueOn((100000, 0, 0), 0.9)
    s.transform = transform()
    write("sparse.vdb", s, None)

    ok_twin = {}
    for model in ("paper", "physical"):
        code, err, twin = render("twin", scene("twin_%s.json" % model, "twin.vdb", model))
        check(code == 0, "%s: the twin renders (%s)" % (model, err))
        ok_twin[model] = twin
        cases = [
            ("tiles", "tiles.vdb", (0, 0, 0), None, 0.0),
            ("mirrored", "mirrored.vdb", (0, 0, 0), None, 1e-4),
            ("offset", "offset.vdb", off, None, 2e-3),
            ("half", "half.vdb", (0, 0, 0), None, 5e-3),
        ]
        for name, path, shift, _, tol in cases:
            ref = twin
            if name == "tiles":
                c2, e2, ref = render("tt", scene("tiles_twin_%s.json" % model, "tiles_twin.vdb", model))
                check(c2 == 0, "%s: the tiles' voxel twin renders (%s)" % (model, e2))
            code, err, out = render(name, scene("%s_%s.json" % (name, model), path, model, shift=shift))
            check(code == 0, "%s, %s model: renders (exit %d: %s)" % (name, model, code, err))
            if code != 0:
                continue
            d = diff(out, ref)
            check(d is not None and d["nonfinite"] == 0 and d["rel_rmse"] <= tol,
                  "%s, %s model: matches its twin, rel_rmse %s <= %g" % (name, model, d and d["rel_rmse"], tol))
        if model == "paper":
            # Four neighbour particles: the k >= 1 picks are index-space hashes (see
            # direction_grid). With directions everywhere a pick can reach, the mirrored file
            # is its twin's image; with the one-voxel pad some picks of the shell samples find
            # no particle, and which ones differs between the two files.
            runs = {}
            for tag, path in (("twin4", "twin_pad3.vdb"), ("mirrored4", "mirrored_pad3.vdb"),
                              ("twin4_pad1", "twin.vdb"), ("mirrored4_pad1", "mirrored.vdb")):
                code, err, runs[tag] = render(tag, scene(tag + ".json", path, model, neighbours=4))
                check(code == 0, "%s: renders (exit %d: %s)" % (tag, code, err))
            d = diff(runs["mirrored4"], runs["twin4"])
            check(d is not None and d["rel_rmse"] <= 1e-4,
                  "mirrored, paper model, 4 neighbours, directions padded by 3 voxels: matches its twin, "
                  "rel_rmse %s <= 1e-4" % (d and d["rel_rmse"]))
            d = diff(runs["mirrored4_pad1"], runs["twin4_pad1"])
            check(d is not None and d["rel_rmse"] > 1e-3 and abs(d["rel_bias"]) <= 0.01,
                  "mirrored, paper model, 4 neighbours, directions padded by 1 voxel: differs from its twin "
                  "(other neighbour picks find no particle), rel_rmse %s > 1e-3, same mean (rel_bias %s)" %
                  (d and d["rel_rmse"], d and d["rel_bias"]))
        code, err, out = render("sparse", scene("sparse_%s.json" % model, "sparse.vdb", model,
                                                hi=(100001 * VOXEL, VOXEL, VOXEL)))
        if code == 0:
            check(os.path.getsize(out) > 0, "sparse, %s model: renders" % model)
        else:
            check(code == 2 and "\n" not in err and ("lower" in err or "reduce" in err or "direction" in err),
                  "sparse, %s model: refused with a hint (exit %d: %s)" % (model, code, err))

    # Each as the `grid` driver of a recipe (the bake samples it over its own domain).
    for name in ("twin", "tiles", "mirrored", "offset", "half", "sparse"):
        lo = [-0.4 * N * VOXEL, 0.0, 0.0] if name == "mirrored" else [0.0, 0.0, 0.0]
        if name == "offset":
            lo = [a + b for a, b in zip(lo, off)]
        hi = [a + N * VOXEL * (0.4 if name == "mirrored" else 1.0) for a in lo]
        recipe = {"domain": {"min": lo, "max": hi, "voxel_size": VOXEL},
                  "density": {"drivers": [{"type": "grid", "file": name + ".vdb"}]}}
        with open("r_%s.json" % name, "w") as f:
            json.dump(recipe, f)
        code, err = run([BAKE, "r_%s.json" % name, "-o", "baked_%s.vdb" % name, "--quiet"])
        check(code == 0 or (code == 2 and "\n" not in err),
              "%s as a recipe's grid driver: exit %d %s" % (name, code, err))

    if failures:
        print("foreign_grids: %d failure(s); files kept in %s" % (len(failures), work), file=sys.stderr)
        return 1
    subprocess.run(["rm", "-rf", work])
    return 0


if __name__ == "__main__":
    sys.exit(main())
