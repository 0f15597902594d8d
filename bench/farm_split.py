#!/usr/bin/env python3
"""The cost of splitting a frame into tiles (docs/farm.md), measured side by side:

1. For 1, 4 and 16 tiles per frame: the summed wall time of the tile processes (run one
   after another, as a farm's tasks would each run) against one process rendering the
   frame, with the setup each process repeats (shaft:setup_seconds from the headers).
2. shaft-merge's time and peak memory on a 4K (and 8K) frame of 16 tiles with 12 float
   layers of incompressible values (bench_merge_tiles), against the frame's own size.

  python3 bench/farm_split.py [--build build] [--scene grids/default_scene.json] [--repeats 3]
Prints medians over the repeats; the machine is shared, so only ratios from one run count.
"""
import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time

def cpu_children():
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def header_seconds(path, key):
    # The attribute is plain text in the EXR header: name, "string", length, value.
    data = open(path, "rb").read(1 << 20)
    i = data.find(key.encode() + b"\0string\0")
    if i < 0:
        return float("nan")
    j = i + len(key) + 1 + 7
    n = int.from_bytes(data[j:j + 4], "little")
    return float(data[j + 4:j + 4 + n].decode())


def split_run(a, tiles, out_dir):
    """Summed wall, CPU and setup time of rendering the frame as `tiles` processes."""
    wall = setup = 0.0
    c0 = cpu_children()
    for i in range(tiles):
        out = os.path.join(out_dir, f"t{i}.exr")
        cmd = [os.path.join(a.build, "shaft-render"), a.scene, "-o", out, "--quiet", "--threads", str(a.threads)]
        cmd += a.render_args.split() if a.render_args else []
        if tiles > 1:
            cmd += ["--tile", f"{i}/{tiles}"]
        t0 = time.monotonic()
        subprocess.run(cmd, check=True)
        wall += time.monotonic() - t0
        setup += header_seconds(out, "shaft:setup_seconds")
    return wall, cpu_children() - c0, setup


def merge_run(a, w, h, tiles, work):
    d = os.path.join(work, f"merge{w}x{h}")
    os.makedirs(d, exist_ok=True)
    subprocess.run([os.path.join(a.build, "bench_merge_tiles"), str(w), str(h), str(tiles), d], check=True)
    paths = [os.path.join(d, f"tile{i}.exr") for i in range(tiles)]
    size = sum(os.path.getsize(p) for p in paths)
    runs = []
    for _ in range(a.repeats):
        t0 = time.monotonic()
        r = subprocess.run(["/usr/bin/time", "-f", "%M", os.path.join(a.build, "shaft-merge"), *paths, "-o",
                            os.path.join(d, "merged.exr"), "--quiet"], capture_output=True, text=True, check=True)
        runs.append((time.monotonic() - t0, int(r.stderr.strip().splitlines()[-1]) * 1024))
    for p in paths + [os.path.join(d, "merged.exr")]:
        os.remove(p)
    secs = statistics.median(r[0] for r in runs)
    rss = statistics.median(r[1] for r in runs)
    frame = 12 * 4 * w * h
    print(f"merge {w}x{h}, {tiles} tiles ({size / 2**20:.0f} MiB of EXR): {secs:.2f} s, peak RSS "
          f"{rss / 2**20:.1f} MiB; the frame's 12 float layers would take {frame / 2**20:.0f} MiB "
          f"({frame / rss:.0f}x more)")


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--build", default="build")
    p.add_argument("--scene", default="grids/default_scene.json")
    p.add_argument("--render-args", default="", help="more shaft-render options, e.g. '--preset final'")
    p.add_argument("--tiles", default="1,4,16")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--merge-sizes", default="3840x2160,7680x4320")
    a = p.parse_args()
    with tempfile.TemporaryDirectory(prefix="farm_split.") as work:
        results = {}
        for rep in range(a.repeats):
            for n in [int(t) for t in a.tiles.split(",")]:  # interleaved: load drifts hit all alike
                results.setdefault(n, []).append(split_run(a, n, work))
        base = [statistics.median(r[k] for r in results[1]) for k in range(3)] if 1 in results else None
        print(f"scene {a.scene} {a.render_args}, {a.threads} threads per process, median of {a.repeats}")
        for n, runs in results.items():
            wall, cpu, setup = (statistics.median(r[k] for r in runs) for k in range(3))
            ratio = f" = {wall / base[0]:.2f}x / {cpu / base[1]:.2f}x one process" if base else ""
            print(f"{n:3d} tile(s): summed task wall {wall:7.2f} s, CPU {cpu:7.2f} s{ratio}; "
                  f"summed setup {setup:6.2f} s")
        for size in a.merge_sizes.split(","):
            if size:
                w, h = (int(v) for v in size.split("x"))
                merge_run(a, w, h, 16, work)


if __name__ == "__main__":
    main()
