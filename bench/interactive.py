#!/usr/bin/python3
"""Issue 26's authoring loop in one process (`import shaft`) against the CLI's two processes.

    PYTHONPATH=build/python /usr/bin/python3 bench/interactive.py [--build build] [--runs 5] [--threads 2]

The default scene (grids/default_scene.json with grids/default.recipe.json baked into a
temporary directory) at its own 640x360 preview, on --threads threads. After the first
frame, each round makes four changes in turn, each once in this process (a Renderer kept
across frames) and once as the command line would (fresh processes), interleaved so that
both see the same (noisy, shared) machine:
  * camera moved     camera.from shifted: shaft-render once; and in process a progressive
                     render of a camera move (render(progressive=f)): the time to its first,
                     coarse image (160x90, f called) and to the refined frame, the plain
                     render's bits (no CLI counterpart)
  * camera, cache    the same move with render.light_cache=voxels (the module keeps the
                     per-voxel light cache across camera moves; the CLI computes it anew)
  * camera, physical the same move with model.name=physical (the module keeps the light
                     volumes; the CLI builds them anew)
  * light moved      lights[0].direction turned: shaft-render once
  * model knob       model.c2 and model.io_gain changed: shaft-render once
  * recipe knob      density.mu changed: re-bake + write + frame; shaft-bake then shaft-render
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
    times = {k: [] for k in ("camera moved", "first image", "refined", "camera, cache", "camera, physical",
                             "light moved", "model knob", "recipe knob", "first frame", "write exr")}
    cli = {k: [] for k in times}
    rebuilt = {}
    setup = {k: [] for k in times}  # the library's set-up part of the frame (shadow maps, light volumes)
    for i in range(args.runs):
        sgn = 1 if i % 2 == 0 else -1
        # camera moved
        cam = [cam0[0] + 0.05 * sgn, cam0[1], cam0[2]]
        scene["camera.from"] = cam
        t = time.perf_counter()
        f = r.render()
        times["camera moved"].append(time.perf_counter() - t)
        rebuilt["camera moved"] = f.stats["rebuilt"]
        setup["camera moved"].append(f.stats["setup_seconds"])
        cli["camera moved"].append(cli_render([f"camera.from={json.dumps(cam)}"], tmp / "cli.exr"))
        # a progressive render of a camera move: its first (coarse) image, then the refined one
        scene["camera.from"] = [cam0[0] + 0.03 * sgn, cam0[1], cam0[2]]
        seen = []
        t = time.perf_counter()
        f = r.render(progressive=lambda c: seen.append((time.perf_counter(), c)))
        times["refined"].append(time.perf_counter() - t)
        times["first image"].append(seen[0][0] - t)
        rebuilt["first image"] = seen[0][1].stats["rebuilt"]
        rebuilt["refined"] = f.stats["rebuilt"]
        setup["first image"].append(seen[0][1].stats["setup_seconds"])
        setup["refined"].append(f.stats["setup_seconds"])
        t = time.perf_counter()
        f.write_exr(tmp / "module.exr")
        times["write exr"].append(time.perf_counter() - t)
        # a camera move with the light cache on, to a place not seen before
        lc_cam = [cam0[0] + 0.04 * (i + 1) * sgn, cam0[1], cam0[2]]
        lc_scene["camera.from"] = lc_cam
        t = time.perf_counter()
        f = lc.render()
        times["camera, cache"].append(time.perf_counter() - t)
        rebuilt["camera, cache"] = f.stats["rebuilt"]
        setup["camera, cache"].append(f.stats["setup_seconds"])
        cli["camera, cache"].append(cli_render([f"camera.from={json.dumps(lc_cam)}", "render.light_cache=voxels"],
                                               tmp / "cli.exr", fixed_scene))
        # a camera move with the physical model
        ph_scene["camera.from"] = cam
        t = time.perf_counter()
        f = ph.render()
        times["camera, physical"].append(time.perf_counter() - t)
        rebuilt["camera, physical"] = f.stats["rebuilt"]
        setup["camera, physical"].append(f.stats["setup_seconds"])
        cli["camera, physical"].append(cli_render([f"camera.from={json.dumps(cam)}", "model.name=physical"],
                                                  tmp / "cli.exr", fixed_scene))
        # light moved
        light = [light0[0], light0[1] + 0.05 * sgn, light0[2]]
        scene["lights[0].direction"] = light
        t = time.perf_counter()
        f = r.render()
        times["light moved"].append(time.perf_counter() - t)
        rebuilt["light moved"] = f.stats["rebuilt"]
        setup["light moved"].append(f.stats["setup_seconds"])
        cli["light moved"].append(cli_render([f"lights[0].direction={json.dumps(light)}"], tmp / "cli.exr"))
        # model knob
        knobs = {"model.c2": 0.03 + 0.01 * (i % 2), "model.io_gain": 1.0 + 0.25 * (i % 2)}
        scene.update(knobs)
        t = time.perf_counter()
        f = r.render()
        times["model knob"].append(time.perf_counter() - t)
        rebuilt["model knob"] = f.stats["rebuilt"]
        setup["model knob"].append(f.stats["setup_seconds"])
        cli["model knob"].append(cli_render([f"{k}={v}" for k, v in knobs.items()], tmp / "cli.exr"))
        # recipe knob: re-bake in process, write where the scene reads, frame
        mu = 0.5 + 0.1 * (i % 2 + 1)
        t = time.perf_counter()
        shaft.bake(recipe, overrides=[f"density.mu={mu}"], threads=args.threads).write(vdb)
        f = r.render()
        times["recipe knob"].append(time.perf_counter() - t)
        rebuilt["recipe knob"] = f.stats["rebuilt"]
        setup["recipe knob"].append(f.stats["setup_seconds"])
        cli["recipe knob"].append(cli_bake(mu, cli_vdb) + cli_render([], tmp / "cli.exr"))
        # first frame of a fresh process
        t = time.perf_counter()
        subprocess.run([sys.executable, "-c", first_py], check=True, capture_output=True)
        times["first frame"].append(time.perf_counter() - t)
        cli["first frame"].append(cli_render([], tmp / "cli.exr"))
    print(f"bench/interactive.py: default scene 640x360 preview, {args.threads} threads, medians of {args.runs} "
          f"interleaved rounds; load average {os.getloadavg()[0]:.2f}")
    print(f"{'change':<14} {'module s':>9} {'set-up s':>9} {'CLI s':>8} {'CLI/module':>10}   kept by the module")
    for k in times:
        m = statistics.median(times[k])
        c = statistics.median(cli[k]) if cli[k] else float("nan")
        kept = rebuilt.get(k)
        kept_text = ", ".join(w for w, v in kept.items() if not v) if kept else ""
        ratio = f"{c / m:10.2f}" if c == c else f"{'':>10}"
        ctext = f"{c:8.3f}" if c == c else f"{'':>8}"
        su = f"{statistics.median(setup[k]):9.3f}" if setup[k] else f"{'':>9}"
        print(f"{k:<14} {m:9.3f} {su} {ctext} {ratio}   {kept_text}")


if __name__ == "__main__":
    main()
