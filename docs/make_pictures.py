#!/usr/bin/python3
"""Regenerates every rendered picture of the docs from exactly the commands the docs show.

    /usr/bin/python3 docs/make_pictures.py                 # from the repository root: writes docs/img/*.png
    /usr/bin/python3 docs/make_pictures.py --check OUTDIR  # the suite's check (CTest `doc_pictures`)

Each entry below is a command as it is printed in a doc (README.md or docs/*.md). The
default mode runs them in order from the repository root, so each picture is what its
command makes. `--check` is what keeps the docs from rotting: it verifies that every command
still appears verbatim in its doc, then runs each one with the same tools at a small size —
bakes coarsened (`--set domain.voxel_size=...`), renders at 64×36 (`--set
camera.resolution=[64,36]`), every output path moved into OUTDIR — and fails if a command
fails or writes nothing.

Pictures made by the benchmarks (docs/img/trade_*.png: bench/trade_study.py;
docs/img/peer_*.png: bench/peer_vdb_render.py; docs/img/sun05_error.png:
docs/plot_sun05_error.py) come from measurements that take minutes to hours; their own
scripts regenerate them and the docs that show them give those commands.
"""
import argparse
import os
import pathlib
import shlex
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent

# (doc that shows the command, command). Order matters: bakes before the renders that read them.
COMMANDS = [
    ("README.md", "build/shaft-bake grids/default.recipe.json -o grids/default_dust.vdb"),
    ("docs/render.md", "build/shaft-bake grids/fig5_mu2.recipe.json -o grids/fig5_mu2.vdb"),
    ("docs/render.md", "build/shaft-bake grids/fig5_mu0.recipe.json -o grids/fig5_mu0.vdb"),
    ("README.md", "/usr/bin/python3 docs/make_bake_figure.py docs/img/bake_slices.png "
                  "\"μ=2, σ=0.1=grids/fig5_mu2.vdb\" \"μ=0.5, σ=0.5=grids/default_dust.vdb\" "
                  "\"μ=0, σ=0.1=grids/fig5_mu0.vdb\""),
    ("README.md", "build/shaft-render grids/default_scene.json -o out/default.exr --preview docs/img/render_default.png"),
    ("README.md", "build/shaft-render grids/default_scene.json -o out/physical.exr --preview docs/img/render_physical.png "
                  "--set model=physical --set 'lights=[{\"type\":\"directional\",\"direction\":[-0.78,0.2,-0.55],\"intensity\":3,\"color\":[1,0.93,0.8],\"distance\":100}]'"),
    ("docs/render.md", "build/shaft-render grids/fig5_mu2_thick.json -o out/fig5_mu2_thick.exr "
                       "--preview docs/img/render_fig5_mu2_thick.png"),
    ("docs/render.md", "build/shaft-render grids/fig5_mu0_thick.json -o out/fig5_mu0_thick.exr "
                       "--preview docs/img/render_fig5_mu0_thick.png"),
    ("docs/render.md", "build/shaft-render grids/fig5_mu2_thin.json -o out/fig5_mu2_thin.exr "
                       "--preview docs/img/render_fig5_mu2_thin.png"),
    ("docs/render.md", "build/shaft-render grids/fig5_mu0_thin.json -o out/fig5_mu0_thin.exr "
                       "--preview docs/img/render_fig5_mu0_thin.png"),
    ("docs/render.md", "build/shaft-render grids/fig5_mu0_thick.json -o out/fig5_mu0_thick_physical.exr "
                       "--preview docs/img/render_fig5_mu0_thick_physical.png --set model=physical"),
    ("docs/model.md", "build/shaft-render grids/default_scene.json -o out/motes_haze.exr "
                      "--preview docs/img/motes_haze.png --set camera.fov=20 --set model.neighbours=4"),
    ("docs/model.md", "build/shaft-render grids/default_scene.json -o out/motes_sparkle.exr "
                      "--preview docs/img/motes_sparkle.png --set camera.fov=20 --set model.neighbours=1 "
                      "--set model.k_s=0.5 --set model.phong_n=60 --set model.io_gain=0.05"),
    ("docs/physical.md", "build/shaft-render grids/default_scene.json -o out/physical_rayleigh_thin.exr "
                         "--preview docs/img/render_physical_rayleigh_thin.png --set model.name=physical "
                         "--set model.density_scale=[0.065,0.1,0.194] --set 'lights=[{\"type\":\"directional\",\"direction\":[-0.78,0.2,-0.55],\"intensity\":3,\"color\":[1,0.93,0.8],\"distance\":100}]'"),
    ("docs/physical.md", "build/shaft-render grids/default_scene.json -o out/physical_rayleigh.exr "
                         "--preview docs/img/render_physical_rayleigh.png --set model.name=physical "
                         "--set model.density_scale=[0.65,1,1.94] --set 'lights=[{\"type\":\"directional\",\"direction\":[-0.78,0.2,-0.55],\"intensity\":3,\"color\":[1,0.93,0.8],\"distance\":100}]'"),
    ("docs/python.md", "/usr/bin/python3 docs/python_example.py docs/img/python_example.png --build build/"),
    ("docs/python.md", "/usr/bin/python3 docs/python_progressive.py docs/img/python_progressive.png --build build/"),
]

# --check: how much coarser each bake is, and the render size.
CHECK_VOXEL = {"default.recipe.json": 0.1, "fig5_mu2.recipe.json": 0.08, "fig5_mu0.recipe.json": 0.08}
CHECK_RESOLUTION = "[64,36]"


def docs_text(doc):
    return (ROOT / doc).read_text(encoding="utf-8")


def normalise(text):
    """Joins lines continued with a backslash and collapses runs of spaces."""
    return " ".join(text.replace("\\\n", " ").split())


def check_commands_in_docs():
    missing = []
    for doc, cmd in COMMANDS:
        if normalise(cmd) not in normalise(docs_text(doc)):
            missing.append(f"{doc}: the command is not shown there any more: {cmd}")
    return missing


def small_variant(cmd, bindir, outdir):
    """The command with the tools from `bindir`, every output in `outdir`, at a small size."""
    args = shlex.split(cmd)
    out = []
    vdb_out = None
    for a in args:
        if a.startswith("build/"):
            a = os.path.join(bindir, a[len("build/"):])
        elif a.startswith(("docs/img/", "out/")) or (a.startswith("grids/") and a.endswith(".vdb")):
            a = os.path.join(outdir, os.path.basename(a))
        elif "=grids/" in a and a.endswith(".vdb"):  # make_bake_figure.py NAME=FILE
            name, path = a.rsplit("=", 1)
            a = name + "=" + os.path.join(outdir, os.path.basename(path))
        out.append(a)
    tool = os.path.basename(out[0])
    if tool == "shaft-bake":
        recipe = os.path.basename(args[1])
        out += ["--set", f"domain.voxel_size={CHECK_VOXEL[recipe]}", "--quiet"]
    elif tool == "shaft-render":
        scene = ROOT / args[1]
        import json
        with open(scene, encoding="utf-8") as f:
            vdb = json.load(f)["volume"]["path"]
        vdb_out = os.path.join(outdir, os.path.basename(vdb))
        out += ["--set", f"camera.resolution={CHECK_RESOLUTION}", "--set", f"volume.path={vdb_out}", "--quiet"]
    elif len(args) > 1 and args[1].endswith(("python_example.py", "python_progressive.py")):
        out += ["--resolution", CHECK_RESOLUTION.strip("[]"), "--voxel", str(CHECK_VOXEL["default.recipe.json"])]
    return out


def outputs_of(argv):
    outs = []
    for i, a in enumerate(argv):
        if a in ("-o", "--preview") and i + 1 < len(argv):
            outs.append(argv[i + 1])
    if len(argv) > 2 and argv[1].endswith(("make_bake_figure.py", "python_example.py", "python_progressive.py")):
        outs.append(argv[2])
    return outs


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--check", metavar="OUTDIR", help="verify the docs show every command, then run each small")
    ap.add_argument("--bin", default=str(ROOT / "build"), help="folder of the built tools (--check)")
    a = ap.parse_args()
    if a.check:
        a.check, a.bin = os.path.abspath(a.check), os.path.abspath(a.bin)
        problems = check_commands_in_docs()
        os.makedirs(a.check, exist_ok=True)
        for doc, cmd in COMMANDS:
            argv = small_variant(cmd, a.bin, a.check)
            for o in outputs_of(argv):
                if os.path.exists(o):
                    os.remove(o)
            r = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True)
            if r.returncode != 0:
                problems.append(f"{doc}: exit {r.returncode}: {' '.join(argv)}\n{r.stderr.strip()}")
                continue
            for o in outputs_of(argv):
                if not os.path.exists(o) or os.path.getsize(o) == 0:
                    problems.append(f"{doc}: {cmd}: wrote no {o}")
            if "warning" in r.stderr:
                problems.append(f"{doc}: {cmd}: the bundled scene warns:\n{r.stderr.strip()}")
        for p in problems:
            print("doc_pictures:", p, file=sys.stderr)
        print(f"doc_pictures: {len(COMMANDS)} commands, {len(problems)} problems", file=sys.stderr)
        return 1 if problems else 0
    os.makedirs(ROOT / "out", exist_ok=True)
    for doc, cmd in COMMANDS:
        print("+", cmd, file=sys.stderr)
        subprocess.run(shlex.split(cmd), cwd=ROOT, check=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
