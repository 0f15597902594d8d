#!/usr/bin/env python3
"""Flicker of animated dust (issue 14): the mean absolute frame-to-frame difference of the
rendered image over the lit region, relative to its mean, for

  still     a motion recipe with no wind (every frame must be the same image: 0),
  drift V   wind carrying the dust V voxels per frame (should shrink toward 0 with V),
  naive V   for contrast, what a per-voxel hash sampled at a moving point does: the still
            grid moved rigidly by V voxels per frame (volume.translate) and read with
            nearest lookups, so each sample's value jumps when it crosses a voxel face,
  reseed    the still recipe with a new seed every frame (the worst case).

Figures for the beauty and for the Is layer alone (the particles' sparkle, the part the
issue asks to move with the dust). Continuous motion changes every sample a little, so
its flicker falls linearly with V; jumps change a fraction V of the samples completely,
so theirs falls only as sqrt(V) (pixels average many samples). The printed slopes
d log(flicker) / d log(V) tell the two apart: about 1 for smooth motion, 1/2 for jumps.

Each shaft case bakes FRAMES frames with `shaft-bake --frames` and renders them with one
`shaft-render --frames` process (so the per-frame render times are printed as well).

    /usr/bin/python3 bench/flicker.py [--build build] [--frames 5] [--voxel 0.04] [--out DIR]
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


def layers(path):
    """The beauty and the Is layer (each summed over R, G, B)."""
    ch, _ = exrio.read_exr(path)
    return ch["R"] + ch["G"] + ch["B"], ch["Is.R"] + ch["Is.G"] + ch["Is.B"]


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

    speeds = [float(v) for v in args.speeds.split(",")]
    cases = [("still", "drift", 0.0)] + [(f"drift {v:g} voxel/frame", "drift", v) for v in speeds] + \
            [(f"naive {v:g} voxel/frame", "naive", v) for v in speeds] + [("reseed every frame", "reseed", None)]
    results = []
    for i, (name, kind, speed) in enumerate(cases):
        d = os.path.join(work, f"case{i}")
        os.makedirs(d, exist_ok=True)
        r = json.loads(json.dumps(recipe))
        if kind == "drift":
            r["motion"] = {"fps": args.fps, "wind": [speed * args.voxel * args.fps, 0, 0]}
        rpath = os.path.join(d, "recipe.json")
        with open(rpath, "w") as f:
            json.dump(r, f)
        bake_s, summary = 0.0, ""
        sc = json.loads(json.dumps(scene))
        if kind == "drift":
            bake_s, _ = run([bake, rpath, "-q", "-o", os.path.join(d, "dust.####.vdb"), "--frames", frames])
            sc["volume"] = {"path": "dust.####.vdb"}
            spath = os.path.join(d, "scene.json")
            with open(spath, "w") as f:
                json.dump(sc, f)
            _, log = run([render, spath, "-o", os.path.join(d, "out.####.exr"), "--frames", frames])
            summary = ([l for l in log.splitlines() if "first frame" in l] or [""])[-1]
        else:  # one process per frame: a new seed (reseed) or a moved grid (naive)
            if kind == "naive":
                bake_s, _ = run([bake, rpath, "-q", "-o", os.path.join(d, "dust.vdb")])
            for fr in range(1, args.frames + 1):
                vdb = os.path.join(d, f"dust.{fr:04d}.vdb" if kind == "reseed" else "dust.vdb")
                if kind == "reseed":
                    s_, _ = run([bake, rpath, "-q", "--seed", str(fr), "-o", vdb])
                    bake_s += s_
                sc["volume"] = {"path": os.path.basename(vdb)}
                if kind == "naive":
                    sc["volume"]["translate"] = [speed * args.voxel * (fr - 1), 0, 0]
                    sc.setdefault("render", {})["density_filter"] = "nearest"
                spath = os.path.join(d, f"scene.{fr:04d}.json")
                with open(spath, "w") as f:
                    json.dump(sc, f)
                run([render, spath, "-q", "-o", os.path.join(d, f"out.{fr:04d}.exr")])
            if kind == "naive":
                bake_s *= 1.0 / args.frames
        imgs = [layers(os.path.join(d, f"out.{fr:04d}.exr")) for fr in range(1, args.frames + 1)]
        results.append((name, kind, speed, imgs, bake_s / args.frames, summary))

    # The lit region: where the still image's dust is bright (above 10% of its 99th
    # percentile), the same mask for every case.
    still = np.mean([im[0] for im in results[0][3]], axis=0)
    mask = still > 0.1 * np.percentile(still, 99)

    def flicker(imgs, layer):
        diffs = [np.abs(imgs[k + 1][layer] - imgs[k][layer])[mask].mean() for k in range(len(imgs) - 1)]
        mean = np.mean([im[layer][mask].mean() for im in imgs])
        return float(np.mean(diffs) / mean) if mean > 0 else 0.0

    print(f"flicker over {int(mask.sum())} lit pixels of 320x180, {args.frames} frames, voxel {args.voxel}, "
          f"{args.fps:g} fps (files in {work})")
    print(f"{'case':28s} {'beauty':>10s} {'Is layer':>10s}  {'bake/frame':>10s}  render")
    fig = {}
    for name, kind, speed, imgs, bake_per_frame, summary in results:
        fb, fi = flicker(imgs, 0), flicker(imgs, 1)
        fig[(kind, speed)] = (fb, fi)
        print(f"{name:28s} {fb:10.3e} {fi:10.3e}  {bake_per_frame:9.2f}s  {summary.replace('shaft-render: ', '')}")
    if len(speeds) >= 2:
        lo, hi = min(speeds), max(speeds)
        for kind in ("drift", "naive"):
            a, b = fig[(kind, lo)][1], fig[(kind, hi)][1]
            if a > 0 and b > 0:
                print(f"slope d log(flicker)/d log(V), Is layer, {kind}: {np.log(b / a) / np.log(hi / lo):.2f}")
        re = fig[("reseed", None)][1]
        print(f"Is layer, reseed / drift {hi:g}: {re / max(fig[('drift', hi)][1], 1e-30):.1f}x; "
              f"reseed / drift {lo:g}: {re / max(fig[('drift', lo)][1], 1e-30):.1f}x")


if __name__ == "__main__":
    main()
