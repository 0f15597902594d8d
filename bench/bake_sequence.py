#!/usr/bin/env python3
"""Per-frame cost of a turbulent sequence bake (issue 28): does frame 240 cost what frame 2
costs? A small turbulent recipe (the drifting-dust motion of grids/drift.recipe.json at 24
fps, in a small box) is baked by `shaft-bake --frames`; a frame's cost is the time between
its file's appearance and the previous frame's (each frame is written through a temporary
name and renamed when done, so a file's mtime is when its frame ended).

Per-frame costs, in windows of W frames, interleaved R times to cancel the load's drift on
a shared machine: "early" bakes frames 1..W+1 and measures 2..W+1; "late" bakes N−W..N
and measures N−W+1..N (its first frame builds the checkpoints up to its time; the frames
after it carry them, exactly as in a sequence from frame 1). Printed: the median over the
repeats of each window's median and mean (the mean includes the frames that cross a
checkpoint and build it), and their ratio late/early. Then, unless --no-whole, the whole
sequence 1..N once with checkpoints and once tracing every frame to t = 0 directly (`--set
motion.checkpoint=1e9`, a checkpoint longer than the shot: the bake before checkpoints),
and with --ref once by another build.

    /usr/bin/python3 bench/bake_sequence.py [--build build] [--ref DIR] [--no-whole]
        [--frames 240] [--window 24] [--repeats 3] [--threads 1] [--size 0.64]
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


def bake(exe, path, out_dir, first, last, threads, extra):
    """Per-frame costs (s) of frames first..last baked by one process, and its wall time."""
    for f in os.listdir(out_dir):
        os.remove(os.path.join(out_dir, f))
    pattern = os.path.join(out_dir, "dust.####.vdb")
    t0 = time.time()
    r = subprocess.run([exe, path, "-o", pattern, "--frames", f"{first}-{last}", "--threads", str(threads), "-q"] +
                       extra, capture_output=True, text=True)
    total = time.time() - t0
    if r.returncode != 0:
        sys.exit(f"{exe}: exit {r.returncode}: {r.stderr.strip()}")
    ends = [os.stat(os.path.join(out_dir, f"dust.{f:04d}.vdb")).st_mtime_ns * 1e-9 for f in range(first, last + 1)]
    return [ends[0] - t0] + [b - a for a, b in zip(ends, ends[1:])], total


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--build", default=os.path.join(ROOT, "build"))
    p.add_argument("--ref", help="another build directory to bake the whole sequence with")
    p.add_argument("--frames", type=int, default=240)
    p.add_argument("--window", type=int, default=24, help="frames in each of the early/late windows")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--size", type=float, default=0.64, help="edge of the box domain, world units (voxel 0.02)")
    p.add_argument("--no-whole", action="store_true", help="skip the whole-sequence runs")
    a = p.parse_args()
    n, w = a.frames, a.window
    exe = os.path.join(a.build, "shaft-bake")
    with tempfile.TemporaryDirectory(prefix="bake-seq-") as tmp:
        path = os.path.join(tmp, "swirl.recipe.json")
        with open(path, "w") as f:
            json.dump(recipe(a.size), f)
        out = os.path.join(tmp, "out")
        os.makedirs(out)
        print(f"turbulent sequence at 24 fps, box {a.size} (voxel 0.02), {a.threads} thread(s), "
              f"load {os.getloadavg()[0]:.1f}")
        stats = {"early": [], "late": []}
        for _ in range(a.repeats):
            for name, first in (("early", 1), ("late", n - w)):
                costs, _ = bake(exe, path, out, first, first + w, a.threads, [])
                window = costs[1:]
                stats[name].append((statistics.median(window), statistics.fmean(window)))
        med = {k: statistics.median(m for m, _ in v) for k, v in stats.items()}
        mean = {k: statistics.median(x for _, x in v) for k, v in stats.items()}
        print(f"per frame, median of {a.repeats} interleaved repeats: frames 2..{w + 1}: median {med['early']:.3f} s, "
              f"mean {mean['early']:.3f} s; frames {n - w + 1}..{n}: median {med['late']:.3f} s, "
              f"mean {mean['late']:.3f} s; late/early: median {med['late'] / med['early']:.2f}x, "
              f"mean {mean['late'] / mean['early']:.2f}x")
        if not a.no_whole:
            runs = [("checkpoints", a.build, []), ("direct", a.build, ["--set", "motion.checkpoint=1e9"])]
            if a.ref:
                runs.append(("ref", a.ref, []))
            totals = {}
            for name, d, extra in runs:
                costs, totals[name] = bake(os.path.join(d, "shaft-bake"), path, out, 1, n, a.threads, extra)
                print(f"whole sequence 1..{n}, {name} ({d}{' ' + ' '.join(extra) if extra else ''}): {totals[name]:.1f} s; "
                      f"frame {n}: {costs[-1]:.3f} s")
            for name in totals:
                if name != "checkpoints":
                    print(f"whole sequence: {name}/checkpoints = {totals[name] / totals['checkpoints']:.2f}x")
        print(f"load after: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
