#!/usr/bin/env python3
"""Per-frame cost of a turbulent sequence bake (issue 28): does frame 240 cost what frame 2
costs? One `shaft-bake --frames 1-N` process per build bakes a small turbulent recipe (the
drifting-dust motion of grids/drift.recipe.json at 24 fps, in a small box); a frame's cost
is the time between its file's appearance and the previous frame's (each frame is written
through a temporary name and renamed when done, so a file's mtime is when its frame ended).

Printed, per build: the median and the mean cost of the first frames (2..W+1) and of the
last W, their ratio, and the whole sequence's wall time. Means include the checkpoint
frames (a frame that crosses a checkpoint also builds it); W spans several checkpoints.
With --ref, the reference build bakes the same sequence (today's direct trace to t = 0).

    /usr/bin/python3 bench/bake_sequence.py [--build build] [--ref /work/wt/ref/build]
        [--frames 240] [--window 24] [--threads 1] [--size 0.48]
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def recipe(size):
    return {
        "version": 1, "seed": 0,
        "domain": {"shape": "box", "min": [0, 0, 0], "max": [size, size, size], "voxel_size": 0.02, "unit": 0.02},
        "density": {"model": "lognormal", "mu": 0.5, "sigma": 0.5, "x_min": 0.0, "x_max": 10.0,
                    "drivers": [{"type": "white"}]},
        "direction": {"model": "uniform"},
        "motion": {"fps": 24, "wind": [0.06, 0.02, 0.0], "settle": 0.01,
                   "turbulence": {"amplitude": 0.04, "length_scale": 1.0, "time_scale": 3.0}},
    }


def bake(exe, path, out_dir, frames, threads):
    pattern = os.path.join(out_dir, "dust.####.vdb")
    t0 = time.time()
    r = subprocess.run([exe, path, "-o", pattern, "--frames", f"1-{frames}", "--threads", str(threads), "-q"],
                       capture_output=True, text=True)
    total = time.time() - t0
    if r.returncode != 0:
        sys.exit(f"{exe}: exit {r.returncode}: {r.stderr.strip()}")
    ends = [os.stat(os.path.join(out_dir, f"dust.{f:04d}.vdb")).st_mtime_ns * 1e-9 for f in range(1, frames + 1)]
    costs = [ends[0] - t0] + [b - a for a, b in zip(ends, ends[1:])]
    return costs, total


def report(name, costs, total, w):
    first, last = costs[1:w + 1], costs[-w:]
    med_f, med_l = statistics.median(first), statistics.median(last)
    mean_f, mean_l = statistics.fmean(first), statistics.fmean(last)
    n = len(costs)
    print(f"{name}: frames 2..{w + 1}: median {med_f:.3f} s, mean {mean_f:.3f} s; "
          f"frames {n - w + 1}..{n}: median {med_l:.3f} s, mean {mean_l:.3f} s; "
          f"last/first: median {med_l / med_f:.2f}x, mean {mean_l / mean_f:.2f}x; whole sequence {total:.1f} s")
    return total


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--build", default=os.path.join(ROOT, "build"))
    p.add_argument("--ref", help="a reference build directory to compare with (e.g. main's)")
    p.add_argument("--frames", type=int, default=240)
    p.add_argument("--window", type=int, default=24, help="frames in each of the first/last windows")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--size", type=float, default=0.48, help="edge of the box domain, world units (voxel 0.02)")
    a = p.parse_args()
    with tempfile.TemporaryDirectory(prefix="bake-seq-") as tmp:
        path = os.path.join(tmp, "swirl.recipe.json")
        with open(path, "w") as f:
            json.dump(recipe(a.size), f)
        print(f"turbulent sequence: frames 1-{a.frames} at 24 fps, box {a.size} (voxel 0.02), "
              f"{a.threads} thread(s), load {os.getloadavg()[0]:.1f}")
        builds = [("build", a.build)] + ([("ref", a.ref)] if a.ref else [])
        totals = {}
        for name, d in builds:
            out = os.path.join(tmp, name)
            os.makedirs(out)
            costs, total = bake(os.path.join(d, "shaft-bake"), path, out, a.frames, a.threads)
            totals[name] = report(f"{name} ({d})", costs, total, a.window)
        if a.ref:
            print(f"whole sequence: ref/build = {totals['ref'] / totals['build']:.2f}x")


if __name__ == "__main__":
    main()
