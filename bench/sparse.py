#!/usr/bin/python3
"""A sparse shot of a large grid (render.load_clip): the view of a part of it,
rendered with the load clipped to what the render can read and with every leaf read.

    /usr/bin/python3 bench/sparse.py [--grid G.vdb] [--runs 3] [--res 320x180] [--fov 12]
                                     [--to X,Y,Z] [--models paper,physical] [--bin build]

grids/default_scene.json with its volume replaced by --grid (default: the 1e8-voxel bake of
the default recipe bench/scale.py keeps, /tmp/scale2/keep/dust_1e+08.vdb) and its camera
narrowed to --fov degrees toward --to (default: a corner of the dust's box). For each model,
render.load_clip auto and off run interleaved, --runs times each. Prints medians: the leaves
read (shaft-render's "read N of M leaves" line; off reads all), the load and render phases
("time:" line), the wall time and the peak resident memory (/usr/bin/time -v), and whether
the first run's EXRs are identical (shaft-diff --exact).
"""
import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, HERE)
from scale import timed  # noqa: E402  (runs under /usr/bin/time -v: stderr, peak RSS, wall)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--grid", default="/tmp/scale2/keep/dust_1e+08.vdb")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--res", default="320x180")
    ap.add_argument("--fov", type=float, default=12.0)
    ap.add_argument("--to", default="1.5,1.0,0.5")
    ap.add_argument("--models", default="paper,physical")
    ap.add_argument("--bin", default=os.path.join(ROOT, "build"))
    a = ap.parse_args()
    w, h = a.res.split("x")
    work = tempfile.mkdtemp(prefix="shaft_sparse_")
    print("grid %s, %sx%s, fov %g toward (%s)" % (a.grid, w, h, a.fov, a.to))
    print("| model | load_clip | leaves read | load s | render s | wall s | peak GB | image |")
    print("|---|---|---|---|---|---|---|---|")
    for model in ["shaft" if m == "paper" else m for m in a.models.split(",")]:
        rows = {"auto": [], "off": []}
        for run in range(a.runs):
            for clip in ("auto", "off"):
                out = os.path.join(work, "%s_%s_%d.exr" % (model, clip, run))
                err, rss, wall = timed([os.path.join(a.bin, "shaft-render"), os.path.join(ROOT, "grids/default_scene.json"),
                                        "--set", "volume.path=" + a.grid, "--set", "camera.resolution=[%s,%s]" % (w, h),
                                        "--set", "camera.fov=%g" % a.fov, "--set", "camera.to=[%s]" % a.to,
                                        "--set", "model.name=" + model, "--set", "render.load_clip=" + clip, "-o", out])
                t = re.search(r"time: load ([\d.]+) s, render ([\d.]+) s", err)
                leaves = re.search(r"read (\d+) of (\d+) leaves", err)
                rows[clip].append((float(t.group(1)), float(t.group(2)), wall, rss,
                                   (int(leaves.group(1)), int(leaves.group(2))) if leaves else None))
        same = subprocess.run([os.path.join(a.bin, "shaft-diff"), "--exact", os.path.join(work, "%s_auto_0.exr" % model),
                               os.path.join(work, "%s_off_0.exr" % model)], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL).returncode == 0
        total = next((r[4][1] for r in rows["auto"] if r[4]), None)
        for clip in ("auto", "off"):
            rs = rows[clip]
            read = rs[0][4][0] if rs[0][4] else total
            print("| %s | %s | %s of %s | %.3f | %.2f | %.2f | %.3f | %s |" % (
                "paper" if model == "shaft" else model, clip, read, total,
                statistics.median(r[0] for r in rs), statistics.median(r[1] for r in rs),
                statistics.median(r[2] for r in rs), statistics.median(r[3] for r in rs) / 1e9,
                "identical" if same else "DIFFERS"))
        sys.stdout.flush()


if __name__ == "__main__":
    main()
