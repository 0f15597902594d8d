#!/usr/bin/env python3
"""What motion blur and depth of field cost at equal noise (issue 28, "noise budget").

The drifting-dust shot (grids/drift.recipe.json baked with --velocity, the default scene's
room and light) at frame 2, rendered

  sharp    the pinhole, closed shutter (at the preset's spp; preview: 1),
  blur     camera.shutter [-0.25, 0.25] with the camera panning (camera.to keyed across
           the frames) and the dust moved by its velocity grid,
  dof      camera.aperture APERTURE focused at FOCUS (the near dust sharp, the window not),

the pictures of docs/animation.md at a smaller size, each at spp 1, 2, 3, 4, 6, 8, ... against a converged render of the same case (REF spp, another
seed). Noise = RMS(render - reference) / mean(reference) over the beauty. For each blurred
case the script prints the smallest spp whose noise is at most the sharp frame's, and the
median (of REPEAT runs) wall time of that render over the sharp frame's: the goal is <= 2.

    /usr/bin/python3 bench/lens_noise.py [--build build] [--res 160x90] [--ref 64] [--repeat 3]
                                         [--preset preview] [--max-spp 16]

Every render takes --preset (the sharp frame its spp); the blurred ones set render.spp and
render.lens_spp to each swept value, so the smallest one found is what the preset's
render.lens_spp should be.
"""
import argparse
import json
import os
import statistics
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
        sys.exit(f"lens_noise: {' '.join(cmd)} failed ({r.returncode}):\n{r.stderr}")
    return time.monotonic() - t0


def beauty(path):
    ch, _ = exrio.read_exr(path)
    return ch["R"] + ch["G"] + ch["B"]


def scene(case, res, aperture, focus):
    s = json.load(open(os.path.join(ROOT, "grids", "default_scene.json")))
    s["camera"]["resolution"] = res
    s["volume"] = {"path": "dust.####.vdb"}
    cam = s["camera"]
    # A pan: camera.to moves 0.3 world units per frame sideways (about 5 degrees a frame).
    to = cam["to"]
    s["keys"] = {"fps": 12, "start_frame": 1,
                 "camera.to": [{"frame": 1, "value": [to[0] - 0.06, to[1] - 0.3, to[2]]},
                               {"frame": 3, "value": [to[0] + 0.06, to[1] + 0.3, to[2]]}]}
    if case == "blur":
        cam["shutter"] = [-0.25, 0.25]
    if case == "dof":
        cam["aperture"] = aperture
        cam["focus_distance"] = focus
    return s


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", default=os.path.join(ROOT, "build"))
    ap.add_argument("--res", default="160x90")
    ap.add_argument("--ref", type=int, default=64, help="spp of the converged reference")
    ap.add_argument("--max-spp", type=int, default=16)
    ap.add_argument("--repeat", type=int, default=3, help="timed runs of the compared renders (median)")
    ap.add_argument("--voxel", type=float, default=0.04)
    ap.add_argument("--preset", default="preview", help="the preset of every render (its spp for the sharp frame)")
    ap.add_argument("--aperture", type=float, default=0.15)
    ap.add_argument("--focus", type=float, default=2.0)
    ap.add_argument("--out", default="")
    a = ap.parse_args()
    res = [int(v) for v in a.res.split("x")]
    work = a.out or tempfile.mkdtemp(prefix="shaft-lens-")
    os.makedirs(work, exist_ok=True)
    bake, render = os.path.join(a.build, "shaft-bake"), os.path.join(a.build, "shaft-render")
    run([bake, os.path.join(ROOT, "grids", "drift.recipe.json"), "--set", f"domain.voxel_size={a.voxel}",
         "--velocity", "-o", os.path.join(work, "dust.####.vdb"), "--frames", "2", "--quiet"])

    def render_case(case, spp, seed=0, tag=""):
        sp = os.path.join(work, f"{case}.json")
        json.dump(scene(case, res, a.aperture, a.focus), open(sp, "w"))
        out = os.path.join(work, f"{case}_{spp}{tag}.####.exr")
        t = run([render, sp, "-o", out, "--frames", "2", "--quiet", "--preset", a.preset, "--set", f"render.spp={spp}",
                 "--set", f"render.lens_spp={spp}", "--set", f"render.seed={seed}"])
        return beauty(out.replace("####", "0002")), t

    def timed(case, spp):
        return statistics.median(render_case(case, spp, tag="_t%d" % i)[1] for i in range(a.repeat))

    # The preset's own spp and lens_spp, as the schema declares them.
    knobs = json.loads(subprocess.run([render, "--schema"], capture_output=True, text=True, check=True).stdout)
    knobs = knobs["properties"]["render"]["properties"]
    sharp_spp, lens_spp = knobs["spp"]["presets"][a.preset], knobs["lens_spp"]["presets"][a.preset]
    print(f"{res[0]}x{res[1]}, preset {a.preset}, reference {a.ref} spp (seed 1), "
          "noise = RMS(render - reference) / mean(reference)")
    results = {}
    for case in ("sharp", "blur", "dof"):
        ref, _ = render_case(case, a.ref, seed=1, tag="_ref")
        rows = []
        sweep = [s for s in (1, 2, 3, 4, 6, 8, 12, 16, 24, 32, 48, 64) if sharp_spp <= s <= a.max_spp]
        for spp in [sharp_spp] if case == "sharp" else sweep:
            img, t = render_case(case, spp)
            rows.append((spp, float(np.sqrt(np.mean((img - ref) ** 2)) / np.mean(ref)), t))
            print(f"  {case:5s} spp {spp:3d}: noise {rows[-1][1]:.4f}  ({t:.2f} s)")
        results[case] = rows
    sharp_noise = results["sharp"][0][1]
    t_sharp = timed("sharp", sharp_spp)
    print(f"sharp {a.preset} ({sharp_spp} spp): noise {sharp_noise:.4f}, median {t_sharp:.2f} s over {a.repeat} runs")
    print(f"the {a.preset} preset's render.lens_spp: {lens_spp}")
    for case in ("blur", "dof"):
        ok = [r for r in results[case] if r[1] <= sharp_noise]
        if not ok:
            print(f"{case}: no spp up to {a.max_spp} reaches the sharp {a.preset}'s noise")
            continue
        spp = ok[0][0]
        t = timed(case, spp)
        print(f"{case}: {spp} spp for the sharp {a.preset}'s noise ({ok[0][1]:.4f}); median {t:.2f} s, "
              f"{t / t_sharp:.2f}x the sharp {a.preset}")


if __name__ == "__main__":
    main()
