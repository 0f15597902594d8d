#!/usr/bin/python3
"""Issue 26's authoring loop in one process (`import shaft`) against the CLI's two processes.

    PYTHONPATH=build/python /usr/bin/python3 bench/interactive.py [--build build] [--runs 5] [--threads 2]

The default scene (grids/default_scene.json with grids/default.recipe.json baked into a
temporary directory) at its own 640x360 preview, on --threads threads. After the first
frame, each round makes four changes in turn, each once in this process (a Renderer kept
across frames) and once as the command line would (fresh processes), interleaved so that
both see the same (noisy, shared) machine:
  * camera moved     camera.from shifted: shaft-render once
  * camera, cache    the same move with render.light_cache=voxels (the module keeps the
                     per-voxel light cache across camera moves; the CLI computes it anew)
  * camera, physical the same move with model.name=physical (the module keeps the light
                     volumes; the CLI builds them anew)
  * light moved      lights[0].direction turned: shaft-render once
  * model knob       model.c2 and model.io_gain changed: shaft-render once
  * recipe knob      density.mu changed: re-bake + write + frame; shaft-bake then shaft-render
For the four changes of issue 26 the module also makes the change again (another value)
and renders progressively (render(progressive=f)): the seconds from the change (for the
recipe knob: from the start of the re-bake) to f's first image (every 4th pixel, 160x90),
to its second (every 2nd, 320x180) and to the refined frame, the plain render's bits,
printed against the issue's goals and the CLI's time for the same change.
The median of --runs rounds is printed for each, with the ratio CLI / module, and the first
frame of a fresh process (python3 start, import, load, set-up, frame) against one
shaft-render process (both without writing: the module's frame is not written, the CLI
writes its EXR, which is what it exists to do; the module's write_exr is timed apart).
The load average is printed: figures from a machine busy with other work are not the goals'.
"""
import argparse
import json
import os
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--build", default=str(ROOT / "build"))
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    build = pathlib.Path(args.build).resolve()
    sys.path.insert(0, str(build / "python"))
    import shaft

    tmp = pathlib.Path(tempfile.mkdtemp(prefix="shaft-interactive-"))
    threads = str(args.threads)
    recipe = ROOT / "grids/default.recipe.json"
    vdb = tmp / "default_dust.vdb"
    subprocess.run([build / "shaft-bake", recipe, "-o", vdb, "-q", "--threads", threads], check=True)
    scene_path = tmp / "scene.json"
    scene_path.write_text((ROOT / "grids/default_scene.json").read_text())
    base = json.loads(scene_path.read_text())
    # The CLI's own copy of the scene and grids: its re-bakes do not touch the module's file.
    (tmp / "cli").mkdir()
    cli_scene = tmp / "cli/scene.json"
    cli_scene.write_text(scene_path.read_text())
    cli_vdb = tmp / "cli/default_dust.vdb"
    cli_vdb.write_bytes(vdb.read_bytes())

    # The light-cache and physical rows' own scene and grids, never re-baked (the recipe knob
    # rewrites the others' files): the module's renderers and the CLI read these.
    (tmp / "fixed").mkdir()
    fixed_scene = tmp / "fixed/scene.json"
    fixed_scene.write_text(scene_path.read_text())
    (tmp / "fixed/default_dust.vdb").write_bytes(vdb.read_bytes())

    def cli_render(sets, out, scene_file=cli_scene):
        cmd = [build / "shaft-render", scene_file, "-o", out, "-q", "--threads", threads]
        for s in sets:
            cmd += ["--set", s]
        t = time.perf_counter()
        subprocess.run(cmd, check=True)
        return time.perf_counter() - t

    def cli_bake(mu, out):
        t = time.perf_counter()
        subprocess.run([build / "shaft-bake", recipe, "--set", f"density.mu={mu}", "-o", out, "-q", "--threads",
                        threads], check=True)
        return time.perf_counter() - t

    # The first frame of a fresh process.
    first_py = (
        "import sys, time; t = time.perf_counter(); sys.path.insert(0, %r); import shaft; "
        "r = shaft.Renderer(shaft.Scene(%r), threads=%d); r.render(); print(time.perf_counter() - t)"
        % (str(build / "python"), str(scene_path), args.threads))

    scene = shaft.Scene(scene_path)
    r = shaft.Renderer(scene, threads=args.threads)
    r.render()
    cam0, light0 = base["camera"]["from"], base["lights"][0]["direction"]
    lc_scene = shaft.Scene(fixed_scene, overrides=["render.light_cache=voxels"])
    lc = shaft.Renderer(lc_scene, threads=args.threads)
    lc.render()
    ph_scene = shaft.Scene(fixed_scene, overrides=["model.name=physical"])
    ph = shaft.Renderer(ph_scene, threads=args.threads)
    ph.render()
    rows = ("camera moved", "light moved", "model knob", "recipe knob", "camera, cache", "camera, physical",
            "first frame", "write exr")
    goals = {"camera moved": 0.30, "light moved": 0.35, "model knob": 0.30, "recipe knob": 0.9}
    times = {k: [] for k in rows}
    cli = {k: [] for k in rows}
    prog = {k: {"first": [], "quarter": [], "refined": []} for k in goals}  # progressive: the three images
    rebuilt = {}
    setup = {k: [] for k in rows}  # the library's set-up part of the frame (shadow maps, light volumes)

    def plain(key, renderer, change):
        """The change, then a plain render: seconds from the change to the frame."""
        t = time.perf_counter()
        change()
        f = renderer.render()
        times[key].append(time.perf_counter() - t)
        rebuilt[key] = f.stats["rebuilt"]
        setup[key].append(f.stats["setup_seconds"])
        return f

    def progressive(key, change):
        """The change (another value), then render(progressive=f): seconds from the change to
        the 1/16 image, the 1/4 one and the refined frame (the plain render's bits)."""
        seen = []
        t = time.perf_counter()
        change()
        f = r.render(progressive=lambda c: seen.append(time.perf_counter()))
        end = time.perf_counter()
        for name, v in zip(("first", "quarter", "refined"), (seen[0], seen[1], end)):
            prog[key][name].append(v - t)
        return f

    def rebake(mu):
        shaft.bake(recipe, overrides=[f"density.mu={mu}"], threads=args.threads).write(vdb)

    for i in range(args.runs):
        sgn = 1 if i % 2 == 0 else -1
        cam = [cam0[0] + 0.05 * sgn, cam0[1], cam0[2]]
        plain("camera moved", r, lambda: scene.__setitem__("camera.from", cam))
        cli["camera moved"].append(cli_render([f"camera.from={json.dumps(cam)}"], tmp / "cli.exr"))
        f = progressive("camera moved", lambda: scene.__setitem__("camera.from", [cam0[0] + 0.03 * sgn, cam0[1],
                                                                                   cam0[2]]))
        t = time.perf_counter()
        f.write_exr(tmp / "module.exr")
        times["write exr"].append(time.perf_counter() - t)
        # a camera move with the light cache on, to a place not seen before
        lc_cam = [cam0[0] + 0.04 * (i + 1) * sgn, cam0[1], cam0[2]]
        plain("camera, cache", lc, lambda: lc_scene.__setitem__("camera.from", lc_cam))
        cli["camera, cache"].append(cli_render([f"camera.from={json.dumps(lc_cam)}", "render.light_cache=voxels"],
                                               tmp / "cli.exr", fixed_scene))
        # a camera move with the physical model
        plain("camera, physical", ph, lambda: ph_scene.__setitem__("camera.from", cam))
        cli["camera, physical"].append(cli_render([f"camera.from={json.dumps(cam)}", "model.name=physical"],
                                                  tmp / "cli.exr", fixed_scene))
        # light moved
        light = [light0[0], light0[1] + 0.05 * sgn, light0[2]]
        plain("light moved", r, lambda: scene.__setitem__("lights[0].direction", light))
        cli["light moved"].append(cli_render([f"lights[0].direction={json.dumps(light)}"], tmp / "cli.exr"))
        progressive("light moved", lambda: scene.__setitem__("lights[0].direction",
                                                             [light0[0], light0[1] + 0.03 * sgn, light0[2]]))
        # model knob
        knobs = {"model.c2": 0.03 + 0.01 * (i % 2), "model.io_gain": 1.0 + 0.25 * (i % 2)}
        plain("model knob", r, lambda: scene.update(knobs))
        cli["model knob"].append(cli_render([f"{k}={v}" for k, v in knobs.items()], tmp / "cli.exr"))
        progressive("model knob", lambda: scene.update({"model.c2": 0.035 + 0.01 * (i % 2)}))
        # recipe knob: re-bake in process, write where the scene reads, frame
        mu = 0.5 + 0.1 * (i % 2 + 1)
        plain("recipe knob", r, lambda: rebake(mu))
        cli["recipe knob"].append(cli_bake(mu, cli_vdb) + cli_render([], tmp / "cli.exr"))
        progressive("recipe knob", lambda: rebake(mu + 0.05))
        # first frame of a fresh process
        t = time.perf_counter()
        subprocess.run([sys.executable, "-c", first_py], check=True, capture_output=True)
        times["first frame"].append(time.perf_counter() - t)
        cli["first frame"].append(cli_render([], tmp / "cli.exr"))
    med = statistics.median
    print(f"bench/interactive.py: default scene 640x360 preview, {args.threads} threads, medians of {args.runs} "
          f"interleaved rounds; load average {os.getloadavg()[0]:.2f}")
    print(f"{'change':<16} {'module s':>8} {'set-up s':>8} {'CLI s':>6} {'CLI/mod':>7}   kept by the module")
    for k in rows:
        m = med(times[k])
        c = med(cli[k]) if cli[k] else float("nan")
        kept = rebuilt.get(k)
        kept_text = ", ".join(w for w, v in kept.items() if not v) if kept else ""
        ratio = f"{c / m:7.2f}" if c == c else f"{'':>7}"
        ctext = f"{c:6.3f}" if c == c else f"{'':>6}"
        su = f"{med(setup[k]):8.3f}" if setup[k] else f"{'':>8}"
        print(f"{k:<16} {m:8.3f} {su} {ctext} {ratio}   {kept_text}")
    print("progressive (render(progressive=f)), seconds from the change; the refined frame is the plain render's bits")
    print(f"{'change':<16} {'1/16 img':>8} {'1/4 img':>8} {'refined':>8} {'goal':>6} {'CLI/refined':>11}")
    for k, g in goals.items():
        p = {n: med(v) for n, v in prog[k].items()}
        print(f"{k:<16} {p['first']:8.3f} {p['quarter']:8.3f} {p['refined']:8.3f} {g:6.2f} {med(cli[k]) / p['refined']:11.2f}")


if __name__ == "__main__":
    main()
