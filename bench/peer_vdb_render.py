#!/usr/bin/python3
"""shaft-render's physical model side by side with OpenVDB's vdb_render (issue 5).

One command (from the repository root, after building shaft-bake, shaft-render, shaft-diff):

    /usr/bin/python3 bench/peer_vdb_render.py            # ~10-15 min on 2 cores
    /usr/bin/python3 bench/peer_vdb_render.py --quick    # a smoke run, ~1 min

1. checks what vdb_render computes (bench/peer_facts.py: closed forms on tiny grids);
2. bakes grids/fog.recipe.json with shaft-bake and sets up grids/fog_scene.json for both
   renderers (same grid, camera, light, resolution; the mapping is `vdb_render_args`);
3. renders both converged and checks that they agree within the stated tolerance;
4. sweeps vdb_render's -step/-shadowstep and shaft's render.step/light_volume_cell on 1
   and 2 threads, interleaving the runs (median of --runs), measures every image's error
   against one converged reference with shaft-diff, and reports shaft's speed-up at equal
   or lower error.
Writes docs/peer/peer.csv, docs/img/peer_time_error.png and the results section of
docs/peer.md (between its <!-- results --> markers).

    /usr/bin/python3 bench/peer_vdb_render.py --coarse --skip-facts --res 320x240 --runs 7 \
        [--before OLD/shaft-render]

only the cheap end, on 1 thread, in whole-process wall time at equal or lower error (its own
reference at --res; coarse_end()); prints, writes nothing.
"""
import argparse
import json
import math
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, HERE)
import exrio  # noqa: E402
import peer_facts  # noqa: E402

# Agreement of the two converged images (rel_rmse and |rel_bias| over the lit region, see
# docs/peer.md "Tolerance"): a failed check makes the script exit 1.
AGREE_RMSE = 2e-3
AGREE_BIAS = 1e-3
CUTOFF = 1e-9  # vdb_render -cutoff: keeps every density > 1e-9; ends rays at T < 1.8e-5


def vdb_render_args(scene, voxel):
    """vdb_render options that render `scene` (a resolved shaft scene: physical model,
    one directional light, no geometry) as shaft's physical model does. See docs/peer.md."""
    cam, model = scene["camera"], scene["model"]
    if model.get("name") != "physical" or model.get("g", 0.0) != 0.0:
        raise ValueError("vdb_render has no phase function: the scene needs model.name "
                         "\"physical\" with g = 0")
    lights = scene["lights"]
    if len(lights) != 1 or lights[0]["type"] != "directional":
        raise ValueError("vdb_render lights the fog with exactly one directional light")
    if scene.get("geometry"):
        raise ValueError("vdb_render renders the fog only: the scene must have no geometry")
    w, h = cam["resolution"]
    # shaft's fov is vertical, vdb_render's horizontal; both put pixel centres at i + 1/2
    hfov = 2 * math.degrees(math.atan(math.tan(math.radians(cam["fov"]) / 2) * w / h))
    light = lights[0]
    d = np.asarray(light["direction"], float)
    to_light = -d / np.linalg.norm(d)  # shaft: the direction light travels; vdb: toward it
    # vdb_render's radiance is C * (s/(s+a)) ... = the physical integral with phase 1/(4 pi)
    # and E = 4 pi C: C = E * colour / (4 pi)
    colour = np.asarray(light.get("color", [1, 1, 1]), float) * light["intensity"] / (4 * math.pi)
    s, a = model["density_scale"] * voxel, model.get("absorption", 0.0) * voxel  # per voxel
    vec = lambda v: ",".join(f"{x:.9g}" for x in v)  # noqa: E731
    return ["-res", f"{w}x{h}", "-translate", vec(cam["from"]), "-lookat", vec(cam["to"]),
            "-up", vec(cam["up"]), "-fov", f"{hfov:.9g}", "-light", vec(list(to_light) + list(colour)),
            "-scatter", vec([s] * 3), "-absorb", vec([a] * 3), "-gain", "0", "-cutoff", f"{CUTOFF:g}",
            "-name", scene["volume"].get("density_grid", "density"), "-compression", "none"]


class Bench:
    def __init__(self, args, work):
        self.a, self.work = args, work
        self.bin = lambda name: os.path.join(args.build, name)
        for tool in ("shaft-bake", "shaft-render", "shaft-diff"):
            if not os.access(self.bin(tool), os.X_OK):
                sys.exit(f"peer_vdb_render: {self.bin(tool)} is missing: build it first (README)")
        if shutil.which("vdb_render") is None:
            sys.exit("peer_vdb_render: vdb_render is not on PATH (Debian: libopenvdb-tools)")

    # --- the two renderers -------------------------------------------------------------
    def bake(self):
        self.vdb = os.path.join(self.work, "fog.vdb")
        subprocess.run([self.bin("shaft-bake"), os.path.join(ROOT, "grids", "fog.recipe.json"), "-q",
                        "-o", self.vdb], check=True)
        with open(os.path.join(ROOT, "grids", "fog.recipe.json")) as f:
            self.voxel = json.load(f)["domain"]["voxel_size"]
        with open(os.path.join(ROOT, "grids", "fog_scene.json")) as f:
            self.scene = json.load(f)
        self.scene["volume"]["path"] = self.vdb
        self.scene["camera"]["resolution"] = list(self.a.res)
        self.vdb_base = vdb_render_args(self.scene, self.voxel)

    def run_vdb(self, cfg, threads, out):
        step, shadow = cfg
        cmd = ["vdb_render", self.vdb, out] + self.vdb_base + [
            "-step", f"{step:g}", "-shadowstep", f"{shadow:g}", "-cpus", str(threads), "-v"]
        t0 = time.perf_counter()
        p = subprocess.run(cmd, check=True, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        done = re.findall(r"\.\.\.completed in ([0-9.eE+-]+) sec", p.stdout)
        return wall, float(done[1]) if len(done) > 1 else math.nan  # [0] reading, [1] rendering

    def run_shaft(self, cfg, threads, out):
        scene = json.loads(json.dumps(self.scene))
        scene["render"].update(cfg)
        path = out[:-4] + ".json"
        with open(path, "w") as f:
            json.dump(scene, f)
        t0 = time.perf_counter()
        p = subprocess.run([self.bin("shaft-render"), path, "-o", out, "--threads", str(threads)],
                           check=True, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        self.last_shaft_report = p.stderr
        attrs = exrio.read_exr(out)[1]
        return wall, float(attrs.get("shaft:render_seconds", "nan"))

    def diff(self, test, ref):
        p = subprocess.run([self.bin("shaft-diff"), test, ref, "--json"], check=True, capture_output=True,
                           text=True)
        return json.loads(p.stdout)

    # --- the steps -----------------------------------------------------------------------
    def reference(self):
        """vdb_render's first-order lattice rule at steps h and h/2, Richardson-extrapolated
        (2 I(h/2) - I(h)): the converged reference both renderers are measured against."""
        fine, half = self.a.ref_step, 2 * self.a.ref_step
        f_path, h_path = (os.path.join(self.work, f"vdb_ref_{s:g}.exr") for s in (fine, half))
        t_f = self.run_vdb((fine, fine), 2, f_path)[0]
        self.run_vdb((half, half), 2, h_path)
        f_img, h_img = exrio.read_exr(f_path)[0], exrio.read_exr(h_path)[0]
        self.ref = os.path.join(self.work, "reference.exr")
        exrio.write_exr(self.ref, {c: 2 * f_img[c] - h_img[c] for c in "RGB"})
        self.vdb_fine = f_path
        print(f"reference: vdb_render steps {half:g} and {fine:g} voxels, extrapolated "
              f"({t_f:.1f} s for the finer one)")
        return {"vdb_fine_vs_ref": self.diff(f_path, self.ref), "vdb_half_vs_ref": self.diff(h_path, self.ref)}

    def agreement(self):
        out = os.path.join(self.work, "shaft_converged.exr")
        # spp 1: the pixel centre, as vdb_render (more samples would average over the pixel)
        cfg = dict(step=self.a.ref_step, light_volume_cell=0.5, transmittance="volume", spp=1)
        self.run_shaft(cfg, 2, out)
        self.converged_report = self.last_shaft_report
        res = {"shaft_vs_ref": self.diff(out, self.ref), "shaft_vs_vdb_fine": self.diff(out, self.vdb_fine)}
        march = os.path.join(self.work, "shaft_converged_march.exr")
        self.run_shaft(dict(cfg, transmittance="march", light_volume_cell=self.a.ref_step), 2, march)
        res["shaft_march_vs_ref"] = self.diff(march, self.ref)
        r = res["shaft_vs_ref"]
        res["ok"] = r["rel_rmse"] <= AGREE_RMSE and abs(r["rel_bias"]) <= AGREE_BIAS
        return res

    def configs(self):
        q = self.a.quick
        # vdb_render's error is almost all in the shadow step (a right Riemann sum that skips
        # the sample's own voxel): a grid over both steps, plus its defaults (1, 3)
        if q:
            vdb = [(4, 4), (4, 1), (1, 3), (1, 1)]
        else:
            vdb = [(p, sh) for p in (4, 2) for sh in (4, 2, 1, 0.5)] + [(4, 0.25), (1, 3), (1, 1)]
        shaft = []
        for step in ((2, 1) if q else (8, 4, 2, 1, 0.5)):
            for cell in ((4, 1) if q else (8, 4, 2, 1)):
                shaft.append(dict(step=step, light_volume_cell=cell, transmittance="volume", spp=1))
        # marched shadow rays (light_volume_cell is then the shadow step): vdb_render's way
        shaft += [dict(step=s, light_volume_cell=s, transmittance="march", spp=1) for s in ((2,) if q else (2, 1))]
        return [("vdb_render", c) for c in vdb] + [("shaft-render", c) for c in shaft]

    def sweep(self):
        rows = []
        configs = self.configs()
        for threads in self.a.threads:
            times = {i: [] for i in range(len(configs))}
            for run in range(self.a.runs):
                # interleave: vdb, shaft, vdb, shaft, ...; the order rotates every run
                order = _interleave(configs)
                order = order[run % len(order):] + order[:run % len(order)]
                for i in order:
                    who, cfg = configs[i]
                    out = os.path.join(self.work, f"sweep_{i}_{threads}.exr")
                    fn = self.run_vdb if who == "vdb_render" else self.run_shaft
                    times[i].append(fn(cfg, threads, out))
                    if who == "shaft-render" and run == 0 and threads == self.a.threads[-1] and \
                            cfg.get("step") == 1 and cfg.get("light_volume_cell") == 2:
                        self.typical_report = self.last_shaft_report
                print(f"  threads {threads}: run {run + 1}/{self.a.runs} done", flush=True)
            for i, (who, cfg) in enumerate(configs):
                out = os.path.join(self.work, f"sweep_{i}_{threads}.exr")
                err = self.diff(out, self.ref)
                walls = [t[0] for t in times[i]]
                renders = [t[1] for t in times[i]]
                rows.append(dict(renderer=who, threads=threads, setting=_label(who, cfg),
                                 wall_s=statistics.median(walls), wall_min_s=min(walls), wall_max_s=max(walls),
                                 render_s=statistics.median(renders), runs=len(walls),
                                 rel_rmse=err["rel_rmse"], rel_bias=err["rel_bias"], max_err=err["max_err"]))
        return rows


def _interleave(configs):
    v = [i for i, c in enumerate(configs) if c[0] == "vdb_render"]
    s = [i for i, c in enumerate(configs) if c[0] != "vdb_render"]
    out = []
    while v or s:
        if v:
            out.append(v.pop(0))
        out += s[:2]
        s = s[2:]
    return out


def _label(who, cfg):
    if who == "vdb_render":
        return f"step {cfg[0]:g} / shadowstep {cfg[1]:g}"
    if cfg["transmittance"] == "march":
        return f"step {cfg['step']:g} / march {cfg['light_volume_cell']:g}"
    return f"step {cfg['step']:g} / cell {cfg['light_volume_cell']:g}"


def speedups(rows, key="wall_s"):
    """For every vdb_render point: the fastest shaft setting (same threads, by `key`) whose
    rel_rmse is at most vdb_render's, and the ratio of their median times."""
    out = []
    for v in (r for r in rows if r["renderer"] == "vdb_render"):
        cands = [s for s in rows if s["renderer"] == "shaft-render" and s["threads"] == v["threads"]
                 and s["rel_rmse"] <= v["rel_rmse"]]
        best = min(cands, key=lambda s: s[key]) if cands else None
        out.append((v, best, v[key] / best[key] if best else math.nan))
    return out


def vdb_front_fit(rows, threads, key="render_s"):
    """log(rel_rmse) = a + b log(time) over vdb_render's Pareto front (its error is first
    order in the shadow step, so b is close to -1): lets the page say what vdb_render would
    need for shaft's errors, beyond its measured settings (an extrapolation, labelled so)."""
    pts = sorted((r[key], r["rel_rmse"]) for r in rows if r["renderer"] == "vdb_render" and r["threads"] == threads)
    front, best = [], math.inf
    for t, e in pts:
        if e < best:
            front.append((t, e))
            best = e
    if len(front) < 2:
        return None
    x, y = np.log([f[0] for f in front]), np.log([f[1] for f in front])
    b, a = np.polyfit(x, y, 1)
    return a, b


def write_csv(rows, path):
    keys = list(rows[0])
    with open(path, "w") as f:
        f.write(",".join(keys) + "\n")
        for r in rows:
            f.write(",".join(f"{r[k]:.6g}" if isinstance(r[k], float) else str(r[k]) for k in keys) + "\n")


def plot(rows, path, ref_floor):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 4.8))
    styles = {("vdb_render", 1): ("tab:red", "o--"), ("vdb_render", 2): ("tab:red", "s-"),
              ("shaft-render", 1): ("tab:blue", "o--"), ("shaft-render", 2): ("tab:blue", "s-")}
    for (who, th), (col, fmt) in styles.items():
        pts = sorted((r["wall_s"], r["rel_rmse"]) for r in rows if r["renderer"] == who and r["threads"] == th)
        if not pts:
            continue
        # the lower envelope: a setting that is slower and worse than another is not a choice
        front, best = [], math.inf
        for t, e in pts:
            if e < best:
                front.append((t, e))
                best = e
        ax.plot([p[0] for p in pts], [p[1] for p in pts], fmt[0], color=col, alpha=0.3, ls="none")
        ax.plot([p[0] for p in front], [p[1] for p in front], fmt, color=col,
                label=f"{who}, {th} thread{'s' if th > 1 else ''}")
    ax.axhline(ref_floor, color="gray", lw=0.8, ls=":", label="converged shaft vs reference")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("wall time per image, s (median)")
    ax.set_ylabel("relative RMSE vs converged reference (lit region)")
    ax.set_title("fog_scene: time vs error (faint points: dominated settings)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def plot_images(ref, shaft, vdb_default, path):
    """The reference, shaft's converged image and their difference, and vdb_render at its
    default steps: what the numbers are about."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    lum = lambda p: sum(w * exrio.read_exr(p)[0][c] for w, c in zip((0.2126, 0.7152, 0.0722), "RGB"))  # noqa: E731
    r, s, v = lum(ref), lum(shaft), lum(vdb_default)
    top = np.percentile(r, 99.9)
    fig, ax = plt.subplots(1, 4, figsize=(12, 2.9))
    for a_, img, title in ((ax[0], r, "reference (vdb_render, extrapolated)"), (ax[1], s, "shaft, converged"),
                           (ax[3], v, "vdb_render at its defaults (1 / 3)")):
        a_.imshow(np.clip(img / top, 0, 1) ** (1 / 2.2), cmap="gray", vmin=0, vmax=1)
        a_.set_title(title, fontsize=8)
    d = ax[2].imshow((s - r) / top, cmap="RdBu_r", vmin=-1e-3, vmax=1e-3)
    ax[2].set_title("(shaft − reference) / peak, ±0.1 %", fontsize=8)
    fig.colorbar(d, ax=ax[2], fraction=0.04)
    for a_ in ax:
        a_.set_xticks([])
        a_.set_yticks([])
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def results_markdown(a, ref_info, agree, rows, sp, sp_render, report):
    L = []
    w, h = a.res
    L.append(f"Run: `bench/peer_vdb_render.py --res {w}x{h} --runs {a.runs}` on {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
             f"load average {os.getloadavg()[0]:.1f} at the end (2 cores, shared).\n")
    r = agree["shaft_vs_ref"]
    L.append("| converged image | rel_rmse | rel_bias | max_err |\n|---|---|---|---|")
    for k, name in (("vdb_half_vs_ref", f"vdb_render step {2 * a.ref_step:g}/{2 * a.ref_step:g} vs reference"),
                    ("vdb_fine_vs_ref", f"vdb_render step {a.ref_step:g}/{a.ref_step:g} vs reference"),
                    ("shaft_vs_ref", f"shaft step {a.ref_step:g}, cell 0.5 vs reference"),
                    ("shaft_vs_vdb_fine", f"shaft step {a.ref_step:g}, cell 0.5 vs vdb_render {a.ref_step:g}/{a.ref_step:g}"),
                    ("shaft_march_vs_ref", f"shaft step {a.ref_step:g}, march {a.ref_step:g} vs reference")):
        d = ref_info.get(k) or agree.get(k)
        L.append(f"| {name} | {d['rel_rmse']:.2e} | {d['rel_bias']:+.2e} | {d['max_err']:.2e} |")
    L.append(f"\nAgreement check (rel_rmse ≤ {AGREE_RMSE:g}, |rel_bias| ≤ {AGREE_BIAS:g}): "
             f"**{'passed' if agree['ok'] else 'FAILED'}** (rel_rmse {r['rel_rmse']:.2e}, rel_bias {r['rel_bias']:+.2e}).\n")
    L.append("| renderer | threads | setting | wall s (median) | render s | rel_rmse | rel_bias | max_err |")
    L.append("|---|---|---|---|---|---|---|---|")
    for x in rows:
        L.append(f"| {x['renderer']} | {x['threads']} | {x['setting']} | {x['wall_s']:.3f} | {x['render_s']:.3f} | "
                 f"{x['rel_rmse']:.2e} | {x['rel_bias']:+.2e} | {x['max_err']:.2e} |")
    L.append("\nShaft's speed-up at equal or lower error: for each vdb_render setting, the fastest shaft "
             "setting (same thread count) whose rel_rmse is at most vdb_render's; medians of whole-process wall "
             "times, and of the renderers' own render times (vdb_render -v \"ray-tracing completed\"; shaft's "
             "`shaft:render_seconds`, light volume included; neither counts process start, reading the grid or "
             "writing the image):\n")
    L.append("| threads | vdb_render setting | its rel_rmse | its wall s | shaft setting | shaft rel_rmse | shaft wall s "
             "| **speed-up, wall** | vdb render s | shaft setting (by render s) | shaft render s | **speed-up, render** |")
    L.append("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for (v, s, ratio), (_, s2, ratio2) in zip(sp, sp_render):
        if s is None:
            L.append(f"| {v['threads']} | {v['setting']} | {v['rel_rmse']:.2e} | {v['wall_s']:.2f} | none as accurate |"
                     " | | | | | | |")
            continue
        L.append(f"| {v['threads']} | {v['setting']} | {v['rel_rmse']:.2e} | {v['wall_s']:.2f} | {s['setting']} | "
                 f"{s['rel_rmse']:.2e} | {s['wall_s']:.3f} | **{ratio:.1f}×** | {v['render_s']:.2f} | {s2['setting']} | "
                 f"{s2['render_s']:.3f} | **{ratio2:.1f}×** |")
    L.append("\nAt shaft's own errors (vdb_render's front fitted as rel_rmse ∝ time^b and extrapolated "
             "past its finest setting, so an estimate):\n")
    L.append("| threads | b | shaft setting | shaft rel_rmse | shaft render s | vdb_render render s for that error | ratio |")
    L.append("|---|---|---|---|---|---|---|")
    for th in sorted({r["threads"] for r in rows}):
        fit = vdb_front_fit(rows, th)
        if fit is None:
            continue
        a_, b_ = fit
        shafts = [r for r in rows if r["renderer"] == "shaft-render" and r["threads"] == th]
        for r in sorted(shafts, key=lambda r: r["render_s"])[:3]:
            t_vdb = math.exp((math.log(r["rel_rmse"]) - a_) / b_)
            L.append(f"| {th} | {b_:.2f} | {r['setting']} | {r['rel_rmse']:.2e} | {r['render_s']:.3f} | {t_vdb:.1f} | "
                     f"{t_vdb / r['render_s']:.0f}× |")
    if report:
        L.append("\nshaft-render's report (stderr) for step 1 / cell 2, the last thread count:\n")
        L.append("```\n" + report.strip() + "\n```")
    return "\n".join(L) + "\n"


def splice(page, text):
    with open(page) as f:
        doc = f.read()
    a, b = "<!-- results -->", "<!-- /results -->"
    if a not in doc or b not in doc:
        raise SystemExit(f"{page}: no {a} ... {b} section to write the results into")
    head, rest = doc.split(a, 1)
    with open(page, "w") as f:
        f.write(head + a + "\n" + text + b + rest.split(b, 1)[1])


# --coarse: vdb_render's cheapest settings, and the shaft settings that could match their
# errors (render.step × render.light_volume_cell, voxels; the light volume costs nothing at
# these cells, the view march is the time).
COARSE_VDB = [(4, 4), (4, 2), (2, 4)]
COARSE_SHAFT = [(step, cell) for step in (4, 8, 16, 24) for cell in (8, 16)]


def coarse_end(a, b):
    """--coarse: the cheap end of the front in whole-process wall time on 1 thread, at equal
    or lower error. One converged reference at the run's resolution (reference(), steps
    --ref-step and twice it), vdb_render at its coarse settings and shaft at COARSE_SHAFT,
    every image's error against the reference, and for each vdb_render point the cheapest
    shaft setting (by median wall) whose rel_rmse is at most vdb_render's. With --before
    another shaft-render runs every shaft setting too, interleaved, so that the ratios
    before and after come from one run (each binary is matched by its own images' errors)."""
    ref_info = b.reference()
    shafts = [("now", b.bin("shaft-render"))] + ([("before", a.before)] if a.before else [])
    jobs = [("vdb", v) for v in COARSE_VDB] + [(label, sc) for label, _ in shafts for sc in COARSE_SHAFT]
    exe = dict(shafts)
    walls, phases = {}, {}
    path = lambda who, cfg: os.path.join(b.work, f"coarse_{who}_{cfg[0]:g}_{cfg[1]:g}.exr")  # noqa: E731
    # interleave: each vdb_render point, then a share of the shaft runs (both binaries side
    # by side); the order rotates every run
    vdb_jobs, shaft_jobs = jobs[:len(COARSE_VDB)], jobs[len(COARSE_VDB):]
    shaft_jobs = [j for sc in COARSE_SHAFT for j in shaft_jobs if j[1] == sc]
    per = math.ceil(len(shaft_jobs) / len(vdb_jobs))
    order = []
    for i, v in enumerate(vdb_jobs):
        order += [v] + shaft_jobs[i * per:(i + 1) * per]
    for run in range(a.runs):
        k = (run * len(order)) // max(1, a.runs)
        for who, cfg in order[k:] + order[:k]:
            if who == "vdb":
                walls.setdefault((who, cfg), []).append(b.run_vdb(cfg, 1, path(who, cfg))[0])
                continue
            b.bin = (lambda e: lambda name: e if name == "shaft-render" else os.path.join(a.build, name))(exe[who])
            shaft_cfg = dict(step=cfg[0], light_volume_cell=cfg[1], transmittance="volume", spp=1)
            walls.setdefault((who, cfg), []).append(b.run_shaft(shaft_cfg, 1, path(who, cfg))[0])
            m = re.search(r"shaft-render: time: (.*)", b.last_shaft_report)
            if m:
                phases.setdefault((who, cfg), []).append(m.group(1))
        print(f"  run {run + 1}/{a.runs} done", flush=True)
    b.bin = lambda name: os.path.join(a.build, name)
    err = {j: b.diff(path(*j), b.ref)["rel_rmse"] for j in jobs}
    wall = {j: statistics.median(walls[j]) for j in jobs}
    print(f"coarse end, {a.res[0]}x{a.res[1]}, 1 thread, median wall of {a.runs} interleaved runs "
          f"(load average {os.getloadavg()[0]:.2f}); rel_rmse against vdb_render steps {a.ref_step:g} and "
          f"{2 * a.ref_step:g}, extrapolated (step {a.ref_step:g} alone: "
          f"{ref_info['vdb_fine_vs_ref']['rel_rmse']:.2e}):")
    for v in COARSE_VDB:
        print(f"  vdb_render step {v[0]:g} / shadowstep {v[1]:g}: rel_rmse {err[('vdb', v)]:.2e}, "
              f"{wall[('vdb', v)]:.3f} s")
    for label, _ in shafts:
        print(f"  shaft-render [{label}]:")
        for sc in COARSE_SHAFT:
            j = (label, sc)
            print(f"    step {sc[0]:g} / cell {sc[1]:g}: rel_rmse {err[j]:.2e}, {wall[j]:.3f} s; "
                  f"e.g. time: {phases.get(j, ['?'])[-1]}")
    for label, _ in shafts:
        print(f"  equal or lower error, shaft-render [{label}]:")
        for v in COARSE_VDB:
            cands = [sc for sc in COARSE_SHAFT if err[(label, sc)] <= err[("vdb", v)]]
            vw = wall[("vdb", v)]
            if not cands:
                print(f"    vdb_render step {v[0]:g} / shadowstep {v[1]:g}: no shaft setting as accurate")
                continue
            sc = min(cands, key=lambda c: wall[(label, c)])
            sw = wall[(label, sc)]
            print(f"    vdb_render step {v[0]:g} / shadowstep {v[1]:g} ({err[('vdb', v)]:.2e}, {vw:.3f} s) vs "
                  f"step {sc[0]:g} / cell {sc[1]:g} ({err[(label, sc)]:.2e}, {sw:.3f} s): {vw / sw:.1f}x")
    if not a.keep:
        shutil.rmtree(b.work, ignore_errors=True)
    return 0


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--build", default=os.path.join(ROOT, "build"), help="folder with the shaft tools")
    p.add_argument("--res", default="128x96", help="image size WxH (default 128x96)")
    p.add_argument("--runs", type=int, default=3, help="timed runs per setting; the median is reported")
    p.add_argument("--threads", default="1,2", help="thread counts, comma-separated")
    p.add_argument("--ref-step", type=float, help="finest step of the reference, voxels (default 0.25; "
                   "--quick 0.5; --coarse 1, enough for its errors of 1e-2: docs/peer.md)")
    p.add_argument("--quick", action="store_true", help="smoke run: 48x36, 1 run, fewer settings, no docs")
    p.add_argument("--skip-facts", action="store_true", help="skip the vdb_render closed-form checks")
    p.add_argument("--keep", help="keep the images in this folder")
    p.add_argument("--coarse", action="store_true",
                   help="only the coarse end in wall time (1 thread) at equal error, see coarse_end(); with --before")
    p.add_argument("--before", help="with --coarse: another shaft-render, its runs interleaved")
    a = p.parse_args()
    if a.quick:
        a.res, a.runs = "48x36", 1
    if a.ref_step is None:
        a.ref_step = 0.5 if a.quick else 1.0 if a.coarse else 0.25
    a.res = tuple(int(x) for x in a.res.lower().split("x"))
    a.threads = [int(t) for t in a.threads.split(",")]

    if not a.skip_facts:
        print("vdb_render facts (bench/peer_facts.py):")
        if not peer_facts.verify()[1]:
            sys.exit("peer_vdb_render: a vdb_render fact failed; the comparison would not be like for like")
    work = a.keep or tempfile.mkdtemp(prefix="peer_")
    os.makedirs(work, exist_ok=True)
    b = Bench(a, work)
    b.bake()
    print("vdb_render " + " ".join(b.vdb_base))
    if a.coarse:
        return coarse_end(a, b)
    ref_info = b.reference()
    agree = b.agreement()
    for k in ("shaft_vs_ref", "shaft_vs_vdb_fine", "shaft_march_vs_ref"):
        d = agree[k]
        print(f"  {k}: rel_rmse {d['rel_rmse']:.3e} rel_bias {d['rel_bias']:+.3e} max_err {d['max_err']:.3e}")
    print(f"agreement (rel_rmse <= {AGREE_RMSE}, |rel_bias| <= {AGREE_BIAS}): {'ok' if agree['ok'] else 'FAILED'}")
    rows = b.sweep()
    sp, sp_render = speedups(rows), speedups(rows, "render_s")
    for (v, s, ratio), (_, s2, ratio2) in zip(sp, sp_render):
        print(f"  {v['threads']} thr  vdb {v['setting']:<26} err {v['rel_rmse']:.2e} {v['wall_s']:7.2f} s  ->  "
              + (f"shaft {s['setting']:<18} err {s['rel_rmse']:.2e} {s['wall_s']:6.3f} s  {ratio:5.1f}x wall, "
                 f"{ratio2:5.1f}x render ({s2['setting']})" if s else "none"))
    if not a.quick:
        os.makedirs(os.path.join(ROOT, "docs", "peer"), exist_ok=True)
        write_csv(rows, os.path.join(ROOT, "docs", "peer", "peer.csv"))
        plot(rows, os.path.join(ROOT, "docs", "img", "peer_time_error.png"), agree["shaft_vs_ref"]["rel_rmse"])
        splice(os.path.join(ROOT, "docs", "peer.md"),
               results_markdown(a, ref_info, agree, rows, sp, sp_render, getattr(b, "typical_report", "")))
        default = next(i for i, c in enumerate(b.configs()) if c == ("vdb_render", (1, 3)))
        plot_images(b.ref, os.path.join(work, "shaft_converged.exr"), os.path.join(work, f"sweep_{default}_{a.threads[0]}.exr"),
                    os.path.join(ROOT, "docs", "img", "peer_images.png"))
        print("wrote docs/peer/peer.csv, docs/img/peer_time_error.png, docs/img/peer_images.png, docs/peer.md (results)")
    if not a.keep:
        shutil.rmtree(work, ignore_errors=True)
    return 0 if agree["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
