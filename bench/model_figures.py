#!/usr/bin/python3
"""The balance of the paper's two terms, measured (docs/render.md, "The balance of I_o and
I_s"): for the Fig. 5 scenes (a spot in sparse μ = 2 and dense μ = 0 dust, thick 25° and
thin 7° cones) and the default scene (a low sun through blinds), with both T_sp forms,
prints

  Is/Io   ΣI_s / ΣI_o over the image (the EXR's Is and Io layers; I_s already weighted by w)
  lit     width of the shaft, pixels: columns of the band profile above half its peak
  edge    width of the shaft's left edge, pixels: from 10 % to 90 % of the peak

The band profile is the mean of the volume's light (Io + Is) over the rows 40–60 % down
the image, where the Fig. 5 cameras see the shaft against black. Statements about the
balance in docs/render.md quote this table, so they cannot drift from the code.

    /usr/bin/python3 bench/model_figures.py                # 240×180 renders, `preview`
    /usr/bin/python3 bench/model_figures.py --width 480    # the scenes' own 480×360
"""

import argparse
import os
import subprocess
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "bench"))
from exrio import read_exr  # noqa: E402

SCENES = [
    ("fig5 mu=2 thick", "grids/fig5_mu2_thick.json", "grids/fig5_mu2.vdb", "grids/fig5_mu2.recipe.json"),
    ("fig5 mu=0 thick", "grids/fig5_mu0_thick.json", "grids/fig5_mu0.vdb", "grids/fig5_mu0.recipe.json"),
    ("fig5 mu=2 thin", "grids/fig5_mu2_thin.json", "grids/fig5_mu2.vdb", "grids/fig5_mu2.recipe.json"),
    ("fig5 mu=0 thin", "grids/fig5_mu0_thin.json", "grids/fig5_mu0.vdb", "grids/fig5_mu0.recipe.json"),
    ("default (sun)", "grids/default_scene.json", "grids/default_dust.vdb", "grids/default.recipe.json"),
]


def crossing(row, level, start, stop, step):
    """Sub-pixel position where `row` first rises through `level`, scanning start → stop."""
    for x in range(start, stop, step):
        a, b = row[x - step], row[x]
        if a < level <= b:
            return (x - step) + step * (level - a) / (b - a)
    return float("nan")


def profile_metrics(io, is_):
    h, w = io.shape
    band = (io + is_)[int(0.4 * h):int(0.6 * h)].mean(axis=0)
    peak = band.max()
    if not peak > 0:
        return float("nan"), float("nan")
    lit = float((band > 0.5 * peak).sum())
    # The left edge: scan from the left up to the peak's column.
    xp = int(np.argmax(band))
    edge = crossing(band, 0.9 * peak, 1, xp + 1, 1) - crossing(band, 0.1 * peak, 1, xp + 1, 1)
    return lit, edge


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", default=os.path.join(ROOT, "build"))
    ap.add_argument("--work", default="/tmp/shaft_model_figures")
    ap.add_argument("--width", type=int, default=240, help="image width (height keeps the scene's aspect)")
    ap.add_argument("--preset", default="preview")
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    os.makedirs(args.work, exist_ok=True)
    render, bake = os.path.join(args.build, "shaft-render"), os.path.join(args.build, "shaft-bake")
    for exe in (render, bake):
        if not os.access(exe, os.X_OK):
            sys.exit(f"model_figures: {exe} not found; build first")
    print(f"| scene | T_sp | Is/Io | lit (px of {args.width}) | edge 10-90 % (px) |")
    print("|---|---|---|---|---|")
    for name, scene, vdb, recipe in SCENES:
        vdb_path = os.path.join(ROOT, vdb)
        if not os.path.exists(vdb_path):
            subprocess.run([bake, os.path.join(ROOT, recipe), "-o", vdb_path, "--quiet"], check=True)
        for tsp in ("paper", "sun05"):
            out = os.path.join(args.work, f"{os.path.basename(scene)[:-5]}_{tsp}.exr")
            height = args.width * 3 // 4 if "fig5" in scene else args.width * 9 // 16
            cmd = [render, os.path.join(ROOT, scene), "-o", out, "--quiet", "--preset", args.preset,
                   "--threads", str(args.threads), "--set", f"volume.path={vdb_path}",
                   "--set", f"camera.resolution=[{args.width},{height}]", "--set", f"model.t_sp={tsp}"]
            subprocess.run(cmd, check=True)
            ch, _ = read_exr(out)
            io = ch["Io.R"] + ch["Io.G"] + ch["Io.B"]
            is_ = ch["Is.R"] + ch["Is.G"] + ch["Is.B"]
            ratio = is_.sum() / io.sum() if io.sum() > 0 else float("nan")
            lit, edge = profile_metrics(io, is_) if "fig5" in scene else (float("nan"), float("nan"))
            fmt = lambda v: "–" if v != v else f"{v:.1f}"  # noqa: E731
            print(f"| {name} | {tsp} | {ratio:.3g} | {fmt(lit)} | {fmt(edge)} |", flush=True)


if __name__ == "__main__":
    main()
