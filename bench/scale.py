#!/usr/bin/python3
"""Production-size grids (issue 29): bake, load and render time and peak memory against the
active voxel count, both models.

    /usr/bin/python3 bench/scale.py [--sizes 1e6,1e7,1e8] [--runs 3] [--res 640x360] [--bin build]
                                    [--vdb-render] [--models paper,physical]
                                    [--store auto|grid|hashed|octahedral]

For each size the default dust recipe (grids/default.recipe.json) is baked on its box with
only domain.voxel_size changed so that the box holds about that many voxels; then
grids/default_scene.json renders it with the paper's model and with the physical model
(--runs times each, interleaved). Prints one table row per size and model: medians of the
bake's and the renders' wall time, the load phase (shaft-render's "time:" line), the peak
resident memory (/usr/bin/time -v) and bytes per active voxel, with the grid bytes held
after loading (shaft-render's "held:" report: density, direction, tables) and how the
directions are stored (--store: the recipe's direction.store, default auto = hashed for the
default recipe; docs/bake.md "Stored directions"). The grids go to
a temporary directory (--keep DIR to keep them); 1e8 takes about 1.7 GB of disk.

--vdb-render adds OpenVDB's vdb_render beside (Debian libopenvdb-tools), on the same grid, camera
and resolution, with the scene's directional light and the physical model's coefficients mapped as
bench/peer_vdb_render.py maps them (no geometry: vdb_render has none), at its default -step 1
and -shadowstep 3 voxels: its wall time, peak memory and bytes per active voxel, interleaved with
shaft's first run; once a size (its time grows about as N^(2/3): shadow rays at every step),
up to --vdb-max voxels (default 1e7).
"""
import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
BOX_VOLUME = 4.0 * 3.0 * 2.6  # grids/default.recipe.json's domain


def timed(cmd):
    """Runs cmd under /usr/bin/time -v: (stderr text, peak RSS bytes, wall seconds)."""
    p = subprocess.run(["/usr/bin/time", "-v"] + cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if p.returncode != 0:
        sys.exit("%s: %s failed (exit %d): %s" % (os.path.basename(sys.argv[0]), cmd[0], p.returncode,
                                                 p.stderr.strip()[-500:]))
    rss = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", p.stderr).group(1)) * 1024
    m = re.search(r"Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): (?:(\d+):)?(\d+):([\d.]+)", p.stderr)
    wall = int(m.group(1) or 0) * 3600 + int(m.group(2)) * 60 + float(m.group(3))
    return p.stderr, rss, wall


def size_bytes(text):
    num, unit = text.split()
    return float(num) * {"B": 1, "KiB": 2**10, "MiB": 2**20, "GiB": 2**30, "TiB": 2**40}[unit]


def vdb_render_cmd(grid, voxel, res, out):
    """vdb_render's command line for the default scene's physical render of `grid`."""
    sys.path.insert(0, HERE)
    from peer_vdb_render import vdb_render_args
    with open(os.path.join(ROOT, "grids/default_scene.json")) as f:
        scene = json.load(f)
    scene["camera"]["resolution"] = list(res)
    scene["model"] = {"name": "physical", "density_scale": 1.0, "g": 0.0}
    scene["lights"] = [l for l in scene["lights"] if l["type"] == "directional"][:1]
    scene["geometry"] = []
    return ["vdb_render", grid, out] + vdb_render_args(scene, voxel) + ["-cpus", "2"]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", default="1e6,1e7,1e8")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--res", default="640x360")
    ap.add_argument("--bin", default=os.path.join(ROOT, "build"))
    ap.add_argument("--keep", default="")
    ap.add_argument("--vdb-render", action="store_true", help="vdb_render beside, on the same grid")
    ap.add_argument("--vdb-max", type=float, default=1e7, help="largest size vdb_render runs at")
    ap.add_argument("--models", default="paper,physical")
    ap.add_argument("--store", default="", help="direction.store for the bakes (default: the recipe's, auto)")
    a = ap.parse_args()
    w, h = a.res.split("x")
    work = a.keep or tempfile.mkdtemp(prefix="shaft_scale_")
    os.makedirs(work, exist_ok=True)
    print("| target voxels | active voxels | model | bake s / peak GB | file GB | render s (load s) | peak GB "
          "| bytes/voxel | held: density / direction / tables MiB | directions |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    store = ["--set", "direction.store=" + a.store] if a.store else []
    for n in [float(s) for s in a.sizes.split(",")]:
        voxel = (BOX_VOLUME / n) ** (1.0 / 3.0)
        grid = os.path.join(work, "dust_%.0e%s.vdb" % (n, "_" + a.store if a.store else ""))
        bakes = []
        for _ in range(a.runs if not os.path.exists(grid) else 0):
            err, rss, wall = timed([os.path.join(a.bin, "shaft-bake"), os.path.join(ROOT, "grids/default.recipe.json"),
                                    "--set", "domain.voxel_size=%.6g" % voxel, "-q", "-o", grid] + store)
            bakes.append((wall, rss))
        bake = "%.1f / %.2f" % (statistics.median(b[0] for b in bakes), statistics.median(b[1] for b in bakes) / 1e9) \
            if bakes else "(kept)"
        file_gb = os.path.getsize(grid) / 1e9
        rows = {}
        for _ in range(a.runs):
            if a.vdb_render and n <= a.vdb_max and "vdb_render" not in rows:  # once a size: minutes each
                err, rss, wall = timed(vdb_render_cmd(grid, voxel, (int(w), int(h)), os.path.join(work, "vdb.exr")))
                rows["vdb_render"] = [(wall, float("nan"), rss, None, None)]
            for model in ["shaft" if m == "paper" else m for m in a.models.split(",")]:
                err, rss, wall = timed([os.path.join(a.bin, "shaft-render"), os.path.join(ROOT, "grids/default_scene.json"),
                                        "--set", "volume.path=" + grid, "--set", "camera.resolution=[%s,%s]" % (w, h),
                                        "--set", "model.name=" + model, "-o", os.path.join(work, "out.exr")])
                load = float(re.search(r"time: load ([\d.]+) s", err).group(1))
                voxels = int(re.search(r"grid \"density\": (\d+) active voxels", err).group(1))
                held = re.search(r"held: density ([\d.]+ \w+), direction ([\d.]+ \w+), tables ([\d.]+ \w+)", err)
                dirs = re.search(r"direction grid: (.*?); particle cell", err).group(1)
                dirs = "hashed" if dirs.startswith("hashed") else "octahedral" if "octahedral" in dirs else \
                    "not read" if "not read" in dirs else "none" if dirs == "none" else "grid"
                rows.setdefault(model, []).append((wall, load, rss, voxels, [size_bytes(held.group(i)) for i in (1, 2, 3)],
                                                   dirs))
        voxels = next(rs[0][3] for m, rs in rows.items() if m != "vdb_render")
        for model, rs in rows.items():
            wall = statistics.median(r[0] for r in rs)
            load = statistics.median(r[1] for r in rs)
            rss = statistics.median(r[2] for r in rs)
            if model == "vdb_render":
                print("| %.0e | %d | vdb_render | | | %.2f | %.2f | %.1f | | |" % (
                    n, voxels, wall, rss / 1e9, rss / voxels))
                continue
            held = rs[0][4]
            print("| %.0e | %d | %s | %s | %.2f | %.2f (%.2f) | %.2f | %.1f | %.0f / %.0f / %.0f | %s |" % (
                n, voxels, "paper" if model == "shaft" else model, bake, file_gb, wall, load, rss / 1e9,
                rss / voxels, held[0] / 2**20, held[1] / 2**20, held[2] / 2**20, rs[0][5]))
        sys.stdout.flush()
        if not a.keep:
            os.remove(grid)


if __name__ == "__main__":
    main()
