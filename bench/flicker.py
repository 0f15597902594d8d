#!/usr/bin/env python3
"""Flicker of animated dust (issue 14): the mean absolute frame-to-frame difference of the
rendered image over the lit region, relative to its mean, for

  still     a motion recipe with no wind (every frame must be the same image: 0),
  drift V   wind carrying the dust V voxels per frame (should shrink toward 0 with V),
  reseed    the still recipe with a new seed every frame (the worst case).

Each case bakes FRAMES frames with `shaft-bake --frames` and renders them with one
`shaft-render --frames` process (so the per-frame render times are printed as well).

    python3 bench/flicker.py [--build build] [--frames 5] [--voxel 0.04] [--out DIR]
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import exrio  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def run(cmd):
    t0 = time.monotonic()
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"flicker: {' '.join(cmd)} failed ({r.returncode}):\n{r.stderr}")
    return time.monotonic() - t0, r.stderr


def beauty(path):
    ch, _ = exrio.read_exr(path)
    return ch["R"] + ch["G"] + ch["B"], ch


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", default=os.path.join(ROOT, "build"))
    ap.add_argument("--frames", type=int, default=5)
    ap.add_argument("--voxel", type=float, default=0.04, help="voxel size of the baked dust (world units)")
    ap.add_argument("--fps", type=float, default=24.0)
    ap.add_argument("--speeds", default="0.1,0.03,0.01", help="drift speeds, voxels per frame")
    ap.add_argument("--out", default="", help="keep the files here (default: a temporary directory)")
    args = ap.parse_args()
    bake = os.path.join(args.build, "shaft-bake")
    render = os.path.join(args.build, "shaft-render")
    work = args.out or tempfile.mkdtemp(prefix="shaft-flicker-")
    os.makedirs(work, exist_ok=True)
    with open(os.path.join(ROOT, "grids", "default.recipe.json")) as f:
        recipe = json.load(f)
    recipe["domain"]["voxel_size"] = args.voxel
    with open(os.path.join(ROOT, "grids", "default_scene.json")) as f:
        scene = json.load(f)
    scene["camera"]["resolution"] = [320, 180]
    frames = f"1-{args.frames}"

    cases = [("still", 0.0)] + [(f"drift {float(v):g} voxel/frame", float(v)) for v in args.speeds.split(",")] + [
        ("reseed every frame", None)]
    results = []
    for i, (name, speed) in enumerate(cases):
        d = os.path.join(work, f"case{i}")
        os.makedirs(d, exist_ok=True)
        r = dict(recipe)
        if speed is not None:
            r["motion"] = {"fps": args.fps, "wind": [speed * args.voxel * args.fps, 0, 0]}
        rpath = os.path.join(d, "recipe.json")
        with open(rpath, "w") as f:
            json.dump(r, f)
        bake_s = 0.0
        if speed is None:  # a new seed per frame: independent stills
            for fr in range(1, args.frames + 1):
                s, _ = run([bake, rpath, "-q", "--seed", str(fr), "-o", os.path.join(d, f"dust.{fr:04d}.vdb")])
                bake_s += s
        else:
            bake_s, _ = run([bake, rpath, "-q", "-o", os.path.join(d, "dust.####.vdb"), "--frames", frames])
        sc = dict(scene)
        sc["volume"] = {"path": "dust.####.vdb"}
        spath = os.path.join(d, "scene.json")
        with open(spath, "w") as f:
            json.dump(sc, f)
        render_s, log = run([render, spath, "-o", os.path.join(d, "out.####.exr"), "--frames", frames])
        summary = [l for l in log.splitlines() if "first frame" in l]
        imgs = [beauty(os.path.join(d, f"out.{fr:04d}.exr"))[0] for fr in range(1, args.frames + 1)]
        results.append((name, imgs, bake_s / args.frames, summary[-1] if summary else ""))

    # The lit region: where the still image's dust is bright (above 10% of its 99th
    # percentile), the same mask for every case.
    still = np.mean(results[0][1], axis=0)
    mask = still > 0.1 * np.percentile(still, 99)
    print(f"flicker over {int(mask.sum())} lit pixels of 320x180, {args.frames} frames, voxel {args.voxel}, "
          f"{args.fps:g} fps (files in {work})")
    print(f"{'case':28s} {'flicker':>10s}  {'bake/frame':>10s}  render")
    for name, imgs, bake_per_frame, summary in results:
        diffs = [np.abs(imgs[k + 1] - imgs[k])[mask].mean() for k in range(len(imgs) - 1)]
        mean = np.mean([im[mask].mean() for im in imgs])
        print(f"{name:28s} {np.mean(diffs) / mean:10.3e}  {bake_per_frame:9.2f}s  {summary.replace('shaft-render: ', '')}")


if __name__ == "__main__":
    main()
