#!/usr/bin/python3
"""The speed/accuracy trade of shaft-render, measured (docs/trade.md).

For each scene: render the `reference` preset, every other preset, and each knob swept
alone from the `preview` preset; time every configuration (median of --runs renders) and
measure its error against the reference with `shaft-diff --json` (relative RMSE, bias and
max error over the lit region, libshaft/include/shaft/io/compare.h). Writes
docs/trade/trade.csv and docs/img/trade_<scene>.png, prints the observed convergence order
of the error in the march step, and reports every preset that another measured point beats
in both time and error (with --check that is an exit code of 1).

    /usr/bin/python3 bench/trade_study.py                 # the study of docs/trade.md
    /usr/bin/python3 bench/trade_study.py --quick         # smoke test: tiny images, 1 run, few values
    /usr/bin/python3 bench/trade_study.py --scenes fig5_mu2_thick --series preset,bake.voxel_size
                                                          # one knob (and the presets) against the reference
"""

import argparse
import csv
import json
import math
import os
import re
import statistics
import struct
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# Each knob alone, swept from `preview` (values in the knob's own unit, docs/render.md).
SWEEPS_COMMON = [
    ("render.step", [4, 2, 1, 0.5, 0.25]),                # voxels
    ("render.spp", [1, 2, 4, 8, 16]),                     # samples per pixel
    ("render.density_filter", ["nearest", "trilinear"]),
]
SWEEPS_SHADOW = [                                         # only where something casts a shadow
    ("render.shadow_map_size", [256, 512, 1024, 2048, 4096]),  # texels
    ("render.shadow_pcf", [0, 1, 2, 3]),                  # texels
    ("render.shadow", ["shadow_map", "exact"]),
]
SWEEPS_SHAFT = [("model.neighbours", [1, 2, 4]),         # the paper's model only
                ("render.light_cache", ["off", "voxels"])]
# The light cache pays where many samples share a voxel (more pixels per voxel, more spp):
# the presets and the spp series again with it on.
LIGHT_CACHE_SETS = ["render.light_cache=voxels"]
LIGHT_CACHE_SPP = [1, 4, 8, 16]
SWEEPS_PHYSICAL = [
    ("render.transmittance", ["volume", "march"]),
    ("render.light_volume_cell", [4, 2, 1, 0.5]),         # voxels
    ("render.min_transmittance", [1e-2, 1e-3, 1e-4]),
]
QUICK_SWEEPS = {  # --quick: the ends of each sweep
    "render.step": [2, 0.5], "render.spp": [1, 4], "render.shadow_map_size": [256, 2048],
    "render.shadow_pcf": [0, 2], "render.light_volume_cell": [2, 1], "render.min_transmittance": [1e-2, 1e-4],
    "render.lens_spp": [1, 4],
}

# The scenes: file, model, and how to make the grid it reads when it is missing.
SCENES = [
    {"name": "default", "scene": "grids/default_scene.json", "model": "shaft",
     "vdb": "grids/default_dust.vdb", "recipe": "grids/default.recipe.json"},
    # The voxel size at a fixed particle cell (docs/bake.md): the same recipe re-baked with
    # domain.unit = 0.02 (its own voxel size) at coarser voxels; the reference is the 0.02 bake.
    {"name": "fig5_mu2_thick", "scene": "grids/fig5_mu2_thick.json", "model": "shaft",
     "vdb": "grids/fig5_mu2.vdb", "recipe": "grids/fig5_mu2.recipe.json",
     "voxel_sweep": {"unit": 0.02, "values": [0.06, 0.04, 0.02, 0.01]}},
    {"name": "fog_paper", "scene": "bench/trade/fog_paper_scene.json", "model": "shaft",
     "vdb": "WORK/fog_paper.vdb", "recipe": "bench/trade/fog_paper.recipe.json"},
    # The same fog with docs/model.md's physical single scattering (σ_s = density_scale · d̄).
    {"name": "fog_physical", "scene": "bench/trade/fog_paper_scene.json", "model": "physical",
     "vdb": "WORK/fog_paper.vdb", "recipe": "bench/trade/fog_paper.recipe.json", "sets": ["model.name=physical"]},
]

# Depth of field (issue 28): the aperture is a look, not an accuracy knob, so each aperture
# is a scene of its own (its reference has the same lens), and its samples
# (render.lens_spp, which the presets set) are swept on it. The default scene through a lens
# focused on the near dust, at a narrow and a wide aperture (world units).
for _a in (0.05, 0.15):
    SCENES.append({"name": f"default_dof{_a:g}", "scene": "grids/default_scene.json", "model": "shaft",
                   "vdb": "grids/default_dust.vdb", "recipe": "grids/default.recipe.json", "lens": True,
                   "sets": [f"camera.aperture={_a}", "camera.focus_distance=2"]})
# Motion blur (issue 28): the shutter is a look too. The default scene's dust blown sideways
# (the drift recipe's motion with a wind of 2.4 world units/s across the view, baked with
# its velocity grid) under Blender's default shutter of half a frame at 24 fps: the dust
# slides 0.05 world units (2.5 voxels) while the shutter is open. Its reference has the same
# shutter; the samples that serve it (render.lens_spp) are swept. The paper model's light
# cache holds still dust and is refused with moving dust: no light-cache series there.
SCENES.append({"name": "default_shutter", "scene": "grids/default_scene.json", "model": "shaft",
               "vdb": "WORK/default_wind.vdb", "recipe": "grids/drift.recipe.json",
               "bake_sets": ["--velocity", "--set", "motion.wind=[0,2.4,0]"], "lens": True, "moving": True,
               "sets": ["camera.shutter=[-0.25,0.25]"]})
SWEEPS_LENS = [("render.lens_spp", [1, 2, 4, 8, 16])]     # samples per pixel with a lens or a shutter

PRESETS = ["draft", "preview", "final"]
CSV_FIELDS = ["scene", "model", "series", "value", "seconds_median", "seconds_all", "rel_rmse", "rel_bias",
              "max_err", "steps", "total_seconds_median", "lit_pixels", "nonfinite"]


def exr_string_attributes(path):
    """The string attributes of an EXR header (OpenEXR file layout: magic, version, then
    name\\0 type\\0 int32 size, value, ... up to an empty name)."""
    with open(path, "rb") as f:
        data = f.read(1 << 20)
    if data[:4] != b"\x76\x2f\x31\x01":
        raise RuntimeError(f"{path}: not an EXR file")
    pos, attrs = 8, {}
    while True:
        end = data.index(b"\0", pos)
        name = data[pos:end].decode()
        if not name:
            return attrs
        tend = data.index(b"\0", end + 1)
        kind = data[end + 1:tend].decode()
        (size,) = struct.unpack_from("<i", data, tend + 1)
        value = data[tend + 5:tend + 5 + size]
        if kind == "string":
            attrs[name] = value.decode(errors="replace")
        pos = tend + 5 + size


def fmt_value(v):
    return json.dumps(v) if not isinstance(v, str) else v


class Study:
    def __init__(self, args):
        self.args = args
        self.build = os.path.abspath(args.build)
        self.render_exe = os.path.join(self.build, "shaft-render")
        self.diff_exe = os.path.join(self.build, "shaft-diff")
        self.bake_exe = os.path.join(self.build, "shaft-bake")
        for exe in (self.render_exe, self.diff_exe, self.bake_exe):
            if not os.access(exe, os.X_OK):
                sys.exit(f"trade_study: {exe} not found; build first (scripts/build.sh)")
        self.work = os.path.abspath(args.work)
        os.makedirs(self.work, exist_ok=True)

    def log(self, msg):
        print(msg, flush=True)

    def grid(self, sc):
        vdb = sc["vdb"].replace("WORK", self.work)
        vdb = vdb if os.path.isabs(vdb) else os.path.join(ROOT, vdb)
        if not os.path.exists(vdb):
            self.log(f"  baking {os.path.relpath(vdb, ROOT)} from {sc['recipe']}")
            subprocess.run([self.bake_exe, os.path.join(ROOT, sc["recipe"]), "-o", vdb, "--quiet"] +
                           sc.get("bake_sets", []), check=True)
        return vdb

    def rebaked(self, sc, unit, voxel):
        """The scene's recipe baked at `voxel` with the particle cell fixed at `unit`."""
        vdb = os.path.join(self.work, f"{sc['name']}_unit{unit:g}_voxel{voxel:g}.vdb")
        if not os.path.exists(vdb):
            self.log(f"  baking {os.path.basename(vdb)} (domain.unit={unit:g}, domain.voxel_size={voxel:g})")
            subprocess.run([self.bake_exe, os.path.join(ROOT, sc["recipe"]), "-o", vdb, "--quiet",
                            "--set", f"domain.unit={unit}", "--set", f"domain.voxel_size={voxel}"], check=True)
        return vdb

    def render(self, sc, vdb, tag, preset, sets, runs):
        """Renders `runs` times; returns the EXR of the last run and the timings."""
        exr = exr_name(self.work, sc["name"], *tag)
        cmd = [self.render_exe, os.path.join(ROOT, sc["scene"]), "-o", exr, "--preset", preset,
               "--threads", str(self.args.threads), "--set", f"volume.path={vdb}"]
        if self.args.resolution:
            cmd += ["--set", f"camera.resolution=[{self.args.resolution[0]},{self.args.resolution[1]}]"]
        for s in sc.get("sets", []) + sets:
            cmd += ["--set", s]
        frame, total, steps = [], [], 0
        slow = tag == ("preset", "reference") or tag[0] == "convergence_step"
        if self.args.reuse_reference and slow and os.path.exists(exr):
            a = exr_string_attributes(exr)  # kept from an earlier run of this study
            seconds = float(a["shaft:render_seconds"])
            return exr, [seconds - float(a.get("shaft:sun05_table_seconds", 0))], [seconds], 0
        for _ in range(runs):
            p = subprocess.run(cmd, capture_output=True, text=True)
            if p.returncode != 0:
                raise RuntimeError(f"{' '.join(cmd)}\n{p.stderr.strip()}")
            m = re.search(r"(\d+) march steps", p.stderr)
            steps = int(m.group(1)) if m else 0
            a = exr_string_attributes(exr)
            seconds = float(a["shaft:render_seconds"])
            frame.append(seconds - float(a.get("shaft:sun05_table_seconds", 0)))
            total.append(seconds)
        return exr, frame, total, steps

    def diff(self, exr, ref):
        p = subprocess.run([self.diff_exe, exr, ref, "--json", "--lit-fraction", str(self.args.lit_fraction)],
                           capture_output=True, text=True)
        if p.returncode != 0:
            raise RuntimeError(p.stderr.strip())
        return json.loads(p.stdout)

    def configurations(self, sc):
        """(series, value, preset, sets) for every point of the study of scene `sc`."""
        yield ("preset", "reference", "reference", self.reference_sets())
        for c in self.all_configurations(sc):
            if not self.args.series or c[0] in self.args.series:
                yield c

    def all_configurations(self, sc):
        for p in PRESETS:
            yield ("preset", p, p, [])
        if self.args.only_presets:
            return
        sweeps = list(SWEEPS_COMMON)
        if scene_has_shadow_casters(os.path.join(ROOT, sc["scene"])):
            sweeps += SWEEPS_SHADOW
        sweeps += SWEEPS_SHAFT if sc["model"] == "shaft" else SWEEPS_PHYSICAL
        if sc.get("moving"):
            sweeps = [(k, v) for k, v in sweeps if k != "render.light_cache"]
        if sc.get("lens"):
            sweeps += SWEEPS_LENS
        # Convergence in the step alone: every other knob at the reference's values.
        for v in ([1] if self.args.quick else [2, 1, 0.5]):
            yield ("convergence_step", v, "reference", self.reference_sets() + [f"render.step={v}"])
        vs = sc.get("voxel_sweep")
        if vs and sc["model"] == "shaft":
            for v in (vs["values"][:1] if self.args.quick else vs["values"]):
                yield ("bake.voxel_size", v, "preview", [f"volume.path={self.rebaked(sc, vs['unit'], v)}"])
        for key, values in sweeps:
            if self.args.quick:
                values = QUICK_SWEEPS.get(key, values)
            for v in values:
                yield (key, v, "preview", [f"{key}={fmt_value(v)}"])
        if sc["model"] == "shaft" and not sc.get("moving"):
            for p in PRESETS:
                yield ("light_cache.preset", p, p, LIGHT_CACHE_SETS)
            for v in ([1, 4] if self.args.quick else LIGHT_CACHE_SPP):
                yield ("light_cache.spp", v, "preview", LIGHT_CACHE_SETS + [f"render.spp={v}"])

    def reference_sets(self):
        # Its own seed: with the renders' seed 0 an 8-spp render would trace exactly the
        # reference's sub-pixel rays and its noise would cancel (docs/trade.md, "The reference's
        # own noise"). The convergence series shares this seed, which isolates the step's error.
        # The preset's fine tables are ~5e-5 off in G0; exact quadrature costs ~1 ms per particle.
        return ["render.seed=1"] + (["render.sun05=exact"] if self.args.exact_sun05 else [])

    def run_scene(self, sc):
        vdb = self.grid(sc)
        rows, ref = [], None
        for series, value, preset, sets in self.configurations(sc):
            tag = (series, value)
            slow = series == "convergence_step" or (series == "preset" and value == "reference")
            runs = 1 if slow else self.args.runs
            exr, frame, total, steps = self.render(sc, vdb, tag, preset, sets, runs)
            if ref is None:
                ref = exr
            err = self.diff(exr, ref)
            row = {"scene": sc["name"], "model": sc["model"], "series": series, "value": value,
                   "seconds_median": statistics.median(frame), "seconds_all": ";".join(f"{t:.3f}" for t in frame),
                   "rel_rmse": err["rel_rmse"], "rel_bias": err["rel_bias"], "max_err": err["max_err"],
                   "steps": steps, "total_seconds_median": statistics.median(total),
                   "lit_pixels": err["lit_pixels"], "nonfinite": err["nonfinite"]}
            rows.append(row)
            self.log(f"  {series:24s} {str(value):>10s}  {row['seconds_median']:8.3f} s  rel_rmse "
                     f"{row['rel_rmse']:.4g}  bias {row['rel_bias']:+.3g}  max {row['max_err']:.3g}")
        return rows


def scene_has_shadow_casters(path):
    with open(path) as f:
        text = f.read()
    doc = json.loads(re.sub(r"^\s*//.*$", "", text, flags=re.M))
    return any(g.get("casts_shadow", True) for g in doc.get("geometry", []))


def exr_name(work, scene, series, value):
    return os.path.join(work, f"{scene}__{series}={value}".replace("/", "_") + ".exr")


def pool_identical(rows, work):
    """Gives every row whose render was the same configuration (the same resolved scene in
    the EXR header, e.g. preview, render.step=1 and render.spp=1) the median of all their
    runs: on a shared machine one configuration's time varies more than 10% between series."""
    groups = {}
    for r in rows:
        path = exr_name(work, r["scene"], r["series"], r["value"])
        if not os.path.exists(path):
            return
        doc = json.loads(exr_string_attributes(path)["shaft:scene"])
        doc.get("render", {}).pop("preset", None)
        groups.setdefault(json.dumps(doc, sort_keys=True), []).append(r)
    for same in groups.values():
        if len(same) > 1:
            times = [float(t) for r in same for t in str(r["seconds_all"]).split(";") if t]
            for r in same:
                r["seconds_median"] = statistics.median(times)


def dominated_presets(rows, time_margin, err_margin):
    """Presets beaten by another measured point: time·(1 + margin) below and error below."""
    found = []
    for p in rows:
        if p["series"] != "preset" or p["value"] == "reference":
            continue
        for q in rows:
            if q is p or (q["series"] == "preset" and q["value"] == "reference"):
                continue
            if q["seconds_median"] * (1 + time_margin) < p["seconds_median"] and \
                    q["rel_rmse"] * (1 + err_margin) < p["rel_rmse"]:
                found.append((p, q))
                break
    return found


def pareto_front(points):
    """The points no other point beats in both time and error, by time."""
    front, best = [], math.inf
    for t, e, label in sorted(points):
        if e < best:
            front.append((t, e, label))
            best = e
    return front


def convergence_order(rows, series):
    """Slope of log(rel_rmse) vs log(step) over a step series (steps above the reference's)."""
    pts = [(float(r["value"]), r["rel_rmse"]) for r in rows
           if r["series"] == series and r["rel_rmse"] > 0 and float(r["value"]) > 0.25]
    if len(pts) < 2:
        return None, pts
    xs = [math.log(s) for s, _ in pts]
    ys = [math.log(e) for _, e in pts]
    mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
    slope = sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sum((x - mx) ** 2 for x in xs)
    return slope, pts


def knob_value(rows):
    """What each knob buys from `preview`: for each swept value that costs more and errs less,
    the slope −Δlog(err)/Δlog(time) (1: the error halves when the time doubles), best first."""
    base = next(r for r in rows if r["series"] == "preset" and r["value"] == "preview")
    out = []
    for r in rows:
        if r["series"] in ("preset", "convergence_step"):
            continue
        dt = math.log(max(r["seconds_median"], 1e-6) / max(base["seconds_median"], 1e-6))
        if r["rel_rmse"] <= 0 or r["rel_rmse"] >= base["rel_rmse"]:
            continue
        de = math.log(base["rel_rmse"] / r["rel_rmse"])
        out.append((de / dt if dt > 0.05 else math.inf, r, de, dt))
    return sorted(out, key=lambda x: -x[0])


def plot_scene(rows, path, title):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 5.5), dpi=110)
    series = [s for s in dict.fromkeys(r["series"] for r in rows) if s != "preset"]
    for s in series:
        pts = [(r["seconds_median"], r["rel_rmse"], r["value"]) for r in rows if r["series"] == s and r["rel_rmse"] > 0]
        if not pts:
            continue
        line, = ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", ms=4, lw=1.2, label=s)
        for t, e, v in (pts[0], pts[-1]):
            ax.annotate(str(v), (t, e), textcoords="offset points", xytext=(4, -9), fontsize=7, color=line.get_color())
    pts = [(r["seconds_median"], r["rel_rmse"], f"{r['series']}={r['value']}") for r in rows if r["rel_rmse"] > 0]
    front = pareto_front(pts)
    ax.step([p[0] for p in front], [p[1] for p in front], "k--", where="post", lw=1, label="Pareto front")
    for r in rows:
        if r["series"] == "preset" and r["rel_rmse"] > 0:
            ax.plot(r["seconds_median"], r["rel_rmse"], "*", ms=14, mfc="gold", mec="k", zorder=5)
            ax.annotate(r["value"], (r["seconds_median"], r["rel_rmse"]), textcoords="offset points",
                        xytext=(7, 5), fontsize=9, weight="bold")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("render time, s (median; Sun05 table build excluded)")
    ax.set_ylabel("relative RMSE vs reference (lit region)")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.25)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def load_csv(path):
    """Rows of a trade.csv by scene, numbers as numbers."""
    by_scene = {}
    with open(path) as f:
        for r in csv.DictReader(f):
            for k in ("seconds_median", "total_seconds_median", "rel_rmse", "rel_bias", "max_err"):
                r[k] = float(r[k])
            for k in ("steps", "lit_pixels", "nonfinite"):
                r[k] = int(r[k])
            by_scene.setdefault(r["scene"], []).append(r)
    return by_scene


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", default=os.path.join(ROOT, "build"), help="build folder with the tools")
    ap.add_argument("--scenes", default="", help="comma-separated scene names (default: all available)")
    ap.add_argument("--runs", type=int, default=3, help="renders per configuration; the median time is kept")
    ap.add_argument("--threads", type=int, default=2, help="shaft-render --threads (0: all cores)")
    ap.add_argument("--resolution", default="160x90", help="WxH of every render ('' keeps the scene's)")
    ap.add_argument("--lit-fraction", type=float, default=0.01, help="shaft-diff --lit-fraction")
    ap.add_argument("--quick", action="store_true", help="smoke test: 64x36, 1 run, the ends of each sweep")
    ap.add_argument("--check", action="store_true", help="exit 1 when a preset is dominated")
    ap.add_argument("--time-margin", type=float, default=0.10, help="noise allowance in time for the check")
    ap.add_argument("--err-margin", type=float, default=0.0, help="allowance in error for the check")
    ap.add_argument("--exact-sun05", action="store_true", help="reference with render.sun05=exact (hours)")
    ap.add_argument("--only-presets", action="store_true", help="render the presets and the reference only")
    ap.add_argument("--series", default="",
                    help="comma-separated series to render besides the reference (e.g. preset,bake.voxel_size); "
                         "writes the CSV and plots to --work unless --csv / --img-dir are given")
    ap.add_argument("--reuse-reference", action="store_true",
                    help="keep the reference and convergence_step EXRs already in --work "
                         "(only while the reference preset is unchanged)")
    ap.add_argument("--csv", default=os.path.join(ROOT, "docs/trade/trade.csv"))
    ap.add_argument("--img-dir", default=os.path.join(ROOT, "docs/img"))
    ap.add_argument("--work", default=os.path.join(ROOT, "build/trade"), help="folder for the EXRs")
    ap.add_argument("--from-csv", default="", help="render nothing: plot and check the rows of this CSV")
    args = ap.parse_args()
    args.series = [s for s in args.series.split(",") if s]
    if args.quick or args.series:
        if args.quick:
            args.runs, args.resolution = 1, "64x36"
        if args.csv == ap.get_default("csv"):
            args.csv = os.path.join(args.work, "trade.csv")
        if args.img_dir == ap.get_default("img_dir"):
            args.img_dir = args.work
    args.resolution = [int(x) for x in args.resolution.split("x")] if args.resolution else None

    study = Study(args) if not args.from_csv else None
    loaded = load_csv(args.from_csv) if args.from_csv else {}
    if loaded:
        args.csv = args.from_csv
    log = print if study is None else study.log
    wanted = [s for s in args.scenes.split(",") if s]
    scenes = [s for s in SCENES if (not wanted or s["name"] in wanted) and (not loaded or s["name"] in loaded)]
    if wanted and len(scenes) != len(wanted):
        sys.exit(f"trade_study: unknown or unavailable scene in {wanted}; have {[s['name'] for s in SCENES]}")

    all_rows, problems = [], []
    t0 = time.time()
    for sc in scenes:
        log(f"{sc['name']} ({sc['model']} model, {sc['scene']}):")
        rows = loaded[sc["name"]] if loaded else study.run_scene(sc)
        pool_identical(rows, os.path.abspath(args.work))
        all_rows += rows
        os.makedirs(args.img_dir, exist_ok=True)
        plot_scene(rows, os.path.join(args.img_dir, f"trade_{sc['name']}.png"),
                   f"{sc['name']} ({sc['model']} model), {'x'.join(map(str, args.resolution or []))}")
        for series, what in (("convergence_step", "reference knobs"), ("render.step", "preview knobs")):
            slope, pts = convergence_order(rows, series)
            if slope is not None:
                log(f"  convergence ({what}): rel_rmse ~ step^{slope:.2f} over steps {[p[0] for p in pts]}")
        for slope, r, de, dt in knob_value(rows):
            log(f"  from preview, {r['series']}={r['value']}: error x{math.exp(-de):.3g} for time "
                      f"x{math.exp(dt):.3g}" + (f" (slope {slope:.2f})" if math.isfinite(slope) else " (free)"))
        for p, q in dominated_presets(rows, args.time_margin, args.err_margin):
            msg = (f"{sc['name']}: preset {p['value']} ({p['seconds_median']:.3g} s, rel_rmse {p['rel_rmse']:.3g}) "
                   f"is dominated by {q['series']}={q['value']} ({q['seconds_median']:.3g} s, {q['rel_rmse']:.3g})")
            problems.append(msg)
        if any(r["nonfinite"] for r in rows):
            problems.append(f"{sc['name']}: non-finite pixels in a render")

    if not loaded:
        os.makedirs(os.path.dirname(args.csv), exist_ok=True)
        with open(args.csv, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=CSV_FIELDS)
            w.writeheader()
            for r in all_rows:
                w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    log(f"{'read' if loaded else 'wrote'} {os.path.relpath(args.csv, ROOT)}; {len(scenes)} plot(s) in "
              f"{os.path.relpath(args.img_dir, ROOT)}; {time.time() - t0:.0f} s")
    log("\n| scene | preset | time, s | rel_rmse | rel_bias | max_err |\n|---|---|---|---|---|---|")
    for r in all_rows:
        if r["series"] == "preset":
            log(f"| {r['scene']} | {r['value']} | {r['seconds_median']:.3g} | {r['rel_rmse']:.3g} | "
                      f"{r['rel_bias']:+.3g} | {r['max_err']:.3g} |")
    for m in problems:
        log("DOMINATED: " + m if "dominated" in m else "PROBLEM: " + m)
    if not problems:
        log("every preset is on the measured Pareto front (within the margins)")
    return 1 if (args.check and problems) else 0


if __name__ == "__main__":
    sys.exit(main())
