#!/usr/bin/python3
"""How converged the `reference` preset is in samples per pixel (docs/trade.md).

For each scene of the trade study, renders the `reference` preset at each --spp with two
seeds and measures the seed-to-seed difference with `shaft-diff --json` over the lit region.
Two independent estimates with noise σ each differ by √2·σ in RMS, so the noise of one
render is rel_rmse(seed 0, seed 1)/√2: the error floor the reference sets under every
error the trade study ranks. Also reports each spp against the highest, seed 0 both.

    /usr/bin/python3 bench/reference_spp.py --scenes fog_physical --spp 8,32,64
"""

import argparse
import json
import math
import os
import subprocess
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import trade_study  # noqa: E402  (the scenes, and how to bake their grids)

ROOT = trade_study.ROOT


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", default=os.path.join(ROOT, "build"))
    ap.add_argument("--scenes", default="", help="comma-separated scene names (default: all)")
    ap.add_argument("--spp", default="8,16,32,64", help="comma-separated samples per pixel")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--resolution", default="160x90")
    ap.add_argument("--lit-fraction", type=float, default=0.01)
    ap.add_argument("--work", default=os.path.join(ROOT, "build/reference_spp"))
    args = ap.parse_args()
    os.makedirs(args.work, exist_ok=True)
    render_exe, diff_exe = os.path.join(args.build, "shaft-render"), os.path.join(args.build, "shaft-diff")
    bake_exe = os.path.join(args.build, "shaft-bake")
    wanted = [s for s in args.scenes.split(",") if s]
    scenes = [s for s in trade_study.SCENES if not wanted or s["name"] in wanted]
    spps = [int(s) for s in args.spp.split(",")]
    w, h = args.resolution.split("x")

    def diff(a, b):
        p = subprocess.run([diff_exe, a, b, "--json", "--lit-fraction", str(args.lit_fraction)],
                           capture_output=True, text=True, check=True)
        return json.loads(p.stdout)

    print("| scene | spp | seconds | noise of one render (seed 0 vs 1, /√2) | against the top spp |")
    print("|---|---|---|---|---|")
    for sc in scenes:
        vdb = sc["vdb"].replace("WORK", args.work)
        vdb = vdb if os.path.isabs(vdb) else os.path.join(ROOT, vdb)
        if not os.path.exists(vdb):
            subprocess.run([bake_exe, os.path.join(ROOT, sc["recipe"]), "-o", vdb, "--quiet"], check=True)
        exrs = {}
        for spp in spps:
            for seed in (0, 1):
                exr = os.path.join(args.work, f"{sc['name']}_spp{spp}_seed{seed}.exr")
                cmd = [render_exe, os.path.join(ROOT, sc["scene"]), "-o", exr, "--preset", "reference",
                       "--threads", str(args.threads), "--quiet", "--set", f"volume.path={vdb}",
                       "--set", f"camera.resolution=[{w},{h}]", "--set", f"render.spp={spp}",
                       "--set", f"render.seed={seed}"]
                for s in sc.get("sets", []):
                    cmd += ["--set", s]
                t = time.time()
                subprocess.run(cmd, check=True)
                exrs[spp, seed] = (exr, time.time() - t)
        top = spps[-1]
        for spp in spps:
            noise = diff(exrs[spp, 0][0], exrs[spp, 1][0])["rel_rmse"] / math.sqrt(2)
            against = diff(exrs[spp, 0][0], exrs[top, 1][0])["rel_rmse"]
            print(f"| {sc['name']} | {spp} | {exrs[spp, 0][1]:.1f} | {noise:.4f} | {against:.4f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
