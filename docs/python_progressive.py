#!/usr/bin/python3
"""docs/python.md's progressive render: a camera move on the default scene rendered with
render(progressive=f), the images f receives (every 4th pixel, every 2nd) and the refined
frame, side by side at the refined frame's exposure, each with the seconds from the call.

    /usr/bin/python3 docs/python_progressive.py docs/img/python_progressive.png --build build/

--resolution W,H and --voxel V make it small (docs/make_pictures.py --check).
"""
import pathlib
import sys
import tempfile
import time

from python_doc_setup import ROOT, setup


def main():
    a, shaft, plt, np = setup(__doc__)

    tmp = pathlib.Path(tempfile.mkdtemp(prefix="shaft-progressive-"))
    dust = tmp / "dust.vdb"
    coarse = [f"domain.voxel_size={a.voxel}"] if a.voxel else []
    shaft.bake(ROOT / "grids/default.recipe.json", overrides=coarse, threads=2).write(dust)
    size = [f"camera.resolution=[{a.resolution}]"] if a.resolution else []
    scene = shaft.Scene(ROOT / "grids/default_scene.json", overrides=size)
    scene["volume.path"] = str(dust)
    renderer = shaft.Renderer(scene, threads=2)
    renderer.render()
    cam = scene["camera.from"]
    scene["camera.from"] = [cam[0] + 0.05, cam[1], cam[2]]  # the camera moved: grids and shadow maps kept
    seen = []
    t = time.perf_counter()
    refined = renderer.render(progressive=lambda f: seen.append((f, time.perf_counter() - t)))
    seen.append((refined, time.perf_counter() - t))
    e = refined.auto_exposure()
    fig, axes = plt.subplots(1, 3, figsize=(15, 3.2))
    for ax, (f, s), what in zip(axes, seen, ("every 4th pixel", "every 2nd pixel", "refined: every pixel")):
        ax.imshow(np.clip(f.beauty[..., :3] * 2.0 ** e, 0, 1) ** (1 / 2.2), interpolation="nearest")
        ax.set_title(f"{what}, {f.width}x{f.height}: {s:.2f} s", fontsize=9)
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(a.output, dpi=80)
    print(f"wrote {a.output}", file=sys.stderr)


if __name__ == "__main__":
    main()
