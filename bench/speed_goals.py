#!/usr/bin/python3
"""Issue 18's wall-clock goals, end to end (process start, loading, tables, render, writing).

    /usr/bin/python3 bench/speed_goals.py [--build build] [--before OLD/shaft-render] [--runs 5]

Prints, for the default scene (grids/default_scene.json; bake grids/default.recipe.json
first), the median wall time of whole `shaft-render` processes:
  * preview 640x360 on 2 threads with shaft's caches warm (the Sun05 tables and the input
    digests), and cold (an empty SHAFT_CACHE_DIR per run: the tables built and the grid
    hashed, what the first process on a machine pays),
  * preview on 1 thread (the 2-thread speed-up),
  * final 640x360 and final 1920x1080 (one run),
and, with --before, the same for another binary, its runs interleaved with this one's so that
the ratios are measured side by side on the same (noisy, shared) machine.

Every run also reports (no --quiet) the frame's phases, the report's `time:` line (load,
digests, render, write exr; older binaries: fingerprint and input hashes): the table of
phase medians shows where each binary's seconds go, "before frame" being the wall time not
in any phase (process start, dynamic linking, the scene parse, the Embree geometry). The
whole-process 2-thread speed-up is the 1-thread preview's median wall over the 2-thread one.
The load average is printed: figures from a machine busy with other work are not the goals'.
"""
import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def run(exe, args, env_extra=None):
    """Wall seconds of one whole process, and its phases {name: seconds} from the `time:` line."""
    env = dict(os.environ)
    env.update(env_extra or {})
    t0 = time.perf_counter()
    r = subprocess.run([exe] + args, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    dt = time.perf_counter() - t0
    if r.returncode != 0:
        sys.exit(f"{exe} {' '.join(args)}: exit {r.returncode}: {r.stderr.strip()}")
    phases = {}
    for line in r.stderr.splitlines():
        if line.startswith("shaft-render: time: "):
            for name, sec in re.findall(r"([a-z][a-z ]*?) ([0-9.]+) s", line[len("shaft-render: time: "):]):
                phases[name.strip()] = float(sec)
    return dt, phases


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--build", default=os.path.join(ROOT, "build"))
    ap.add_argument("--before", help="another shaft-render to compare with (runs interleaved)")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--no-hd", action="store_true", help="skip the 1920x1080 final")
    ap.add_argument("--preview-only", action="store_true", help="only the preview cases (no final renders)")
    a = ap.parse_args()
    scene = os.path.join(ROOT, "grids", "default_scene.json")
    if not os.path.exists(os.path.join(ROOT, "grids", "default_dust.vdb")):
        sys.exit("bake grids/default.recipe.json first (scripts/demo.sh does)")
    exes = [("now", os.path.join(a.build, "shaft-render"))]
    if a.before:
        exes.append(("before", a.before))
    tmp = tempfile.mkdtemp(prefix="shaft_speed_")
    out = os.path.join(tmp, "x.exr")
    warm = {"SHAFT_CACHE_DIR": os.path.join(tmp, "warm")}
    for _, exe in exes:  # fill the warm cache (and the page cache) once
        run(exe, [scene, "-o", out, "--preset", "preview", "--quiet"], warm)

    def cold():
        return {"SHAFT_CACHE_DIR": tempfile.mkdtemp(dir=tmp)}

    cases = [
        ("preview 640x360, 2 threads, warm cache", ["--preset", "preview", "--threads", "2"], lambda: warm, a.runs),
        ("preview 640x360, 2 threads, cold cache", ["--preset", "preview", "--threads", "2"], cold, a.runs),
        ("preview 640x360, 1 thread, warm cache", ["--preset", "preview", "--threads", "1"], lambda: warm, a.runs),
        ("final 640x360, 2 threads, warm cache", ["--preset", "final", "--threads", "2"], lambda: warm, 3),
    ]
    if a.preview_only:
        cases = cases[:3]
    elif not a.no_hd:
        cases.append(("final 1920x1080, 2 threads, warm cache",
                      ["--preset", "final", "--threads", "2", "--set", "camera.resolution=[1920,1080]"], lambda: warm, 1))
    res, phases = {}, {}
    for name, args, env, n in cases:
        for _ in range(n):
            for label, exe in exes:
                dt, ph = run(exe, [scene, "-o", out] + args, env())
                res.setdefault((name, label), []).append(dt)
                for k, v in ph.items():
                    phases.setdefault((name, label, k), []).append(v)
                phases.setdefault((name, label, "before frame"), []).append(dt - sum(ph.values()))
    print(f"load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f} "
          f"on {os.cpu_count()} cores")
    print(f"default scene, whole shaft-render processes, median wall seconds ({a.runs} runs; final 640: 3, HD: 1)")
    head = f"{'case':44s}" + "".join(f"{label:>10s}" for label, _ in exes) + ("   before/now" if a.before else "")
    print(head)
    med = {}
    for name, _, _, _ in cases:
        m = {label: statistics.median(res[(name, label)]) for label, _ in exes}
        med[name] = m
        line = f"{name:44s}" + "".join(f"{m[label]:10.3f}" for label, _ in exes)
        if a.before:
            line += f"   {m['before'] / m['now']:9.2f}x"
        print(line)
    print("\nphases (the report's time: line; median seconds)")
    for name, _, _, _ in cases[:3]:
        for label, _ in exes:
            keys = [k for (c, l, k) in phases if c == name and l == label]
            order = ["before frame"] + [k for k in dict.fromkeys(keys) if k != "before frame"]
            text = ", ".join(f"{k} {statistics.median(phases[(name, label, k)]):.3f}" for k in order)
            print(f"  {name} [{label}]: {text}")
    print()
    for label, _ in exes:
        one = med["preview 640x360, 1 thread, warm cache"][label]
        two = med["preview 640x360, 2 threads, warm cache"][label]
        print(f"2-thread speed-up of the whole preview process ({label}): {one / two:.2f}x")
    print("goals (issue 18): preview <= 1 s, final 640x360 <= 10 s, 2-thread speed-up >= 1.8x")

if __name__ == "__main__":
    main()
