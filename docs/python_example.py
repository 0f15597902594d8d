#!/usr/bin/python3
"""The worked example of docs/python.md: bake, render, tweak a knob, re-bake, render a
simulation's numpy density; the four frames side by side with matplotlib.

    PYTHONPATH=build/python /usr/bin/python3 docs/python_example.py docs/img/python_example.png --build build/

--resolution W,H and --voxel V make it small (docs/make_pictures.py --check).
"""
import pathlib
import sys
import tempfile
import time

from python_doc_setup import ROOT, setup


def main():
    a, shaft, plt, np = setup(__doc__)

    tmp = pathlib.Path(tempfile.mkdtemp(prefix="shaft-example-"))
    coarse = [f"domain.voxel_size={a.voxel}"] if a.voxel else []
    size = [f"camera.resolution=[{a.resolution}]"] if a.resolution else []
    shown = []

    def show(frame, title):
        e = frame.auto_exposure()
        rgb = np.clip(frame.beauty[..., :3] * 2.0 ** e, 0, 1) ** (1 / 2.2)
        shown.append((rgb, f"{title}\n{frame.stats['seconds']:.2f} s"))

    # --- the example (docs/python.md) ---
    recipe = ROOT / "grids/default.recipe.json"
    dust = tmp / "dust.vdb"
    shaft.bake(recipe, overrides=coarse, threads=2).write(dust)          # shaft-bake
    scene = shaft.Scene(ROOT / "grids/default_scene.json", overrides=size)
    scene["volume.path"] = str(dust)
    renderer = shaft.Renderer(scene, threads=2)
    show(renderer.render(), "default scene")

    scene.model.c2 = 0.1                       # a model knob: grids and shadow maps kept
    show(renderer.render(), "model.c2 = 0.1")

    shaft.bake(recipe, overrides=coarse + ["density.mu=2"], threads=2).write(dust)  # a recipe knob
    show(renderer.render(), "density.mu = 2 (re-baked)")

    # A simulation's density as numpy: a puff of d̄ in a 1.6 m cube in the beam, no direction field.
    n = 64 if not a.voxel else 16
    x = np.linspace(-1, 1, n)
    X, Y, Z = np.meshgrid(x, x, x, indexing="ij")
    d = np.exp(-3 * (X ** 2 + Y ** 2 + (1.5 * Z) ** 2)) * (0.6 + 0.4 * np.sin(6 * X) * np.cos(5 * Y))
    d = np.where(d > 0.05, d, 0).astype(np.float32)
    voxel = 1.6 / n
    puff = shaft.Grids.from_numpy(d, voxel_size=voxel, origin=(0.2, -0.7, 0.1))
    puff.write(tmp / "puff.vdb")
    scene.update({"volume.path": str(tmp / "puff.vdb"), "model.is_gain": 0, "model.c2": 0.03})
    show(renderer.render(), "numpy density (Grids.from_numpy)")
    # --- end of the example ---

    fig, axes = plt.subplots(2, 2, figsize=(10, 6.6))
    for ax, (rgb, title) in zip(axes.flat, shown):
        ax.imshow(rgb)
        ax.set_title(title, fontsize=9)
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(a.output, dpi=80)
    print(f"wrote {a.output}", file=sys.stderr)


if __name__ == "__main__":
    t = time.perf_counter()
    main()
