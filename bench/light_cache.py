#!/usr/bin/python3
"""What render.light_cache buys (docs/render.md "Light cache"), side by side in one run.

    /usr/bin/python3 bench/light_cache.py [--build build] [--runs 3] [--no-hd]

For the default scene (bake grids/default.recipe.json first) and each case (preset ×
resolution), renders with the cache off and on, runs interleaved, and prints the median
render seconds of each (the EXR's shaft:render_seconds: the frame without loading and
writing), the speed-up, how many samples shared each cache entry, and the cached image's
relative RMSE and bias against the exact one of the same knobs (shaft-diff --json): the
error the cache adds. Its error against the converged reference is in docs/trade.md.
"""
import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "bench"))
from exrio import read_exr  # noqa: E402


def render(exe, scene, out, preset, res, cache):
    cmd = [exe, scene, "-o", out, "--preset", preset, "--threads", "2",
           "--set", f"camera.resolution=[{res[0]},{res[1]}]", "--set", f"render.light_cache={cache}"]
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"{' '.join(cmd)}: exit {p.returncode}: {p.stderr.strip()}")
    _, attrs = read_exr(out)
    m = re.search(r"each shared by ([0-9.e+]+) samples", p.stderr)
    return float(attrs["shaft:render_seconds"]), float(m.group(1)) if m else None


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--build", default=os.path.join(ROOT, "build"))
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--no-hd", action="store_true", help="skip 1920x1080")
    a = ap.parse_args()
    scene = os.path.join(ROOT, "grids", "default_scene.json")
    if not os.path.exists(os.path.join(ROOT, "grids", "default_dust.vdb")):
        sys.exit("bake grids/default.recipe.json first (scripts/demo.sh does)")
    exe = os.path.join(a.build, "shaft-render")
    diff = os.path.join(a.build, "shaft-diff")
    cases = [("preview", (640, 360), a.runs), ("final", (640, 360), a.runs)]
    if not a.no_hd:
        cases += [("preview", (1920, 1080), 1), ("final", (1920, 1080), 1)]
    tmp = tempfile.mkdtemp(prefix="shaft_lc_")
    print("default scene, render seconds (median; 2 threads), cache off vs voxels, interleaved")
    print(f"{'case':22s}{'off':>9s}{'voxels':>9s}{'speed-up':>10s}{'samples/entry':>15s}{'rel_rmse':>10s}{'bias':>9s}")
    for preset, res, runs in cases:
        t = {"off": [], "voxels": []}
        share = None
        for _ in range(runs):
            for cache in ("off", "voxels"):
                s, sh = render(exe, scene, os.path.join(tmp, f"{cache}.exr"), preset, res, cache)
                t[cache].append(s)
                share = sh if sh is not None else share
        p = subprocess.run([diff, os.path.join(tmp, "voxels.exr"), os.path.join(tmp, "off.exr"), "--json"],
                           capture_output=True, text=True)
        err = json.loads(p.stdout)
        off, on = statistics.median(t["off"]), statistics.median(t["voxels"])
        print(f"{preset + ' ' + str(res[0]) + 'x' + str(res[1]):22s}{off:9.3f}{on:9.3f}{off / on:9.2f}x"
              f"{share if share else 0:15.3g}{err['rel_rmse']:10.4f}{err['rel_bias']:+9.4f}", flush=True)


if __name__ == "__main__":
    main()
