#!/usr/bin/python3
"""Issue 18: a frame's cost follows the lit, active voxels, not the volume's bounding box.

    /usr/bin/python3 bench/bench_fit.py [--build build] [--before OLD/shaft-render] [--runs 3]
                                        [--preset preview]

Renders the default scene (grids/default_scene.json; bake grids/default.recipe.json first)
three ways: the default dust; the same dust plus ONE far active voxel (d̄ = 0.5, 6 world units
beyond the dust, behind the camera, so it adds no sample on screen); plus FOUR far voxels
in different directions; plus one voxel 100 units away (bounding box ~50× the dust's
along one axis). A far voxel stretches the volume's bounding box. Before the fit, a
directional light's shadow map spanned that box, so its texels coarsened and the march proved
less darkness (more evaluated steps); with the map fitted to the active clusters, the steps
and the time stay those of the default dust.

Prints per variant and binary: evaluated march steps, shadow-map texel (from the log line),
render time (the tool's own timer) and whole-process wall time, medians of --runs interleaved
runs (this binary, then --before, alternating), and the images' relative RMS difference to
the default dust's image of the same binary (the far voxels are off-screen: 0 when the fit
holds the map unchanged).
"""
import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np
import pyopenvdb as vdb

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "bench"))
import exrio  # noqa: E402

# Far voxels (world coordinates): behind the camera (so never on screen), 4-6 units beyond
# the dust's bounds.
FAR = [(-8.0, 0.0, 1.0), (-8.0, 5.0, 2.0), (-6.0, -6.0, 0.5), (-5.0, 3.0, 7.0)]


def write_variant(src, dst, points):
    grids = vdb.readAllGridMetadata(src)
    out = []
    for meta in grids:
        g = vdb.read(src, meta.name)
        acc = g.getAccessor()
        for p in points:
            ijk = g.transform.worldToIndexCellCentered(p)
            if meta.name == "density":
                acc.setValueOn(ijk, 0.5)
            else:
                acc.setValueOn(ijk, (0.0, 0.0, 1.0))
        out.append(g)
    fm = vdb.readMetadata(src)
    vdb.write(dst, grids=out, metadata=fm)


def run(exe, scene, out, preset, extra=()):
    t0 = time.perf_counter()
    r = subprocess.run([exe, scene, "-o", out, "--preset", preset, *extra], stdout=subprocess.PIPE,
                       stderr=subprocess.STDOUT, text=True)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        sys.exit(f"{exe} {scene}: exit {r.returncode}: {r.stdout.strip()}")
    steps = int(re.search(r"(\d+) march steps", r.stdout).group(1))
    render = float(re.search(r"render ([0-9.]+) s", r.stdout).group(1))
    m = re.search(r"light 0 shadows: (.*)", r.stdout)
    return steps, render, wall, m.group(1) if m else "?"


def read_rgb(path):
    ch, _ = exrio.read_exr(path)
    return np.stack([ch[c] for c in ("R", "G", "B")])


def rel_rmse(a, b):
    x, y = read_rgb(a), read_rgb(b)
    return float(np.sqrt(np.mean((x - y) ** 2)) / max(1e-30, np.sqrt(np.mean(y ** 2))))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--build", default=os.path.join(ROOT, "build"))
    ap.add_argument("--before", help="another shaft-render (e.g. a copy of main's) to run interleaved")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--preset", default="preview")
    ap.add_argument("--reference", action="store_true",
                    help="also render each variant with render.shadow=exact (the shadow map's limit at zero "
                         "texel size, all else equal) and print each image's rel. RMSE against it")
    a = ap.parse_args()
    src = os.path.join(ROOT, "grids", "default_dust.vdb")
    if not os.path.exists(src):
        sys.exit(f"{src}: missing; bake it: build/shaft-bake grids/default.recipe.json -o grids/default_dust.vdb")
    exes = [("after", os.path.join(a.build, "shaft-render"))] + ([("before", a.before)] if a.before else [])
    with open(os.path.join(ROOT, "grids", "default_scene.json")) as f:
        base_doc = json.load(f)
    with tempfile.TemporaryDirectory(prefix="bench_fit_") as tmp:
        variants = [("default dust", []), ("+1 far voxel", FAR[:1]), ("+4 far voxels", FAR),
                    ("+1 at 100 units", [(-100.0, 0.0, 1.0)])]
        scenes = {}
        vi = {name: i for i, (name, _pts) in enumerate(variants)}  # file names: the variant's index
        for name, pts in variants:
            vpath = src if not pts else os.path.join(tmp, f"far{vi[name]}.vdb")
            if pts:
                write_variant(src, vpath, pts)
            doc = json.loads(json.dumps(base_doc))
            doc["volume"]["path"] = vpath
            scenes[name] = os.path.join(tmp, f"scene{vi[name]}.json")
            with open(scenes[name], "w") as f:
                json.dump(doc, f)
        res = {}
        for _ in range(a.runs):
            for name, _pts in variants:
                for tag, exe in exes:
                    out = os.path.join(tmp, f"{tag}_{vi[name]}.exr")
                    res.setdefault((name, tag), []).append(run(exe, scenes[name], out, a.preset))
        load = os.getloadavg()
        print(f"bench_fit: default scene, --preset {a.preset}, medians of {a.runs} interleaved runs; "
              f"load {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
        if a.reference:
            for name, pts in variants:
                run(exes[0][1], scenes[name], os.path.join(tmp, f"exact_{vi[name]}.exr"), a.preset,
                    ("--set", "render.shadow=exact"))
        print("rel RMSE: against the default dust's image of the same binary"
              + ("; vs exact: against the variant rendered with render.shadow=exact" if a.reference else ""))
        print(f"{'variant':<16}{'binary':<8}{'steps':>11}{'render s':>10}{'wall s':>8}{'rel RMSE':>10}"
              + (f"{'vs exact':>10}" if a.reference else "") + "  shadow map")
        for name, pts in variants:
            for tag, _exe in exes:
                r = res[(name, tag)]
                steps = r[0][0]
                rmse = rel_rmse(os.path.join(tmp, f"{tag}_{vi[name]}.exr"), os.path.join(tmp, f"{tag}_0.exr"))
                ref = (f"{rel_rmse(os.path.join(tmp, f'{tag}_{vi[name]}.exr'), os.path.join(tmp, f'exact_{vi[name]}.exr')):>10.2e}"
                       if a.reference else "")
                print(f"{name:<16}{tag:<8}{steps:>11}{statistics.median(x[1] for x in r):>10.3f}"
                      f"{statistics.median(x[2] for x in r):>8.3f}{rmse:>10.2e}{ref}  {r[0][3]}")


if __name__ == "__main__":
    main()
