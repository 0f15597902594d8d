"""Renderer and Frame: the CLI's files, numpy views, and every invalidation case against a
fresh Renderer, bit for bit."""
import json
import threading
import time

import numpy as np
import OpenImageIO as oiio
import pytest

import shaft
from conftest import SMALL, SOURCE, run_tool, tool

# Header attributes that hold the run, not the image: timings, date, the command line.
RUN_ATTRIBUTES = {"shaft:render_seconds", "shaft:setup_seconds", "shaft:sun05_table_seconds", "shaft:date",
                  "shaft:command_line"}


def exr_contents(path):
    """Every channel's pixels (as bytes) and every header attribute of an EXR."""
    inp = oiio.ImageInput.open(str(path))
    assert inp, oiio.geterror()
    spec = inp.spec()
    pixels = inp.read_image(oiio.FLOAT)
    inp.close()
    attrs = {a.name: a.value for a in spec.extra_attribs}
    return list(spec.channelnames), (spec.x, spec.y, spec.width, spec.height, spec.full_width, spec.full_height), \
        pixels.tobytes(), attrs


def layers(frame):
    return {k: np.array(v) for k, v in frame.layers.items()}


def assert_same(a, b):
    for k in a.layers:
        assert np.array_equal(a.layers[k], b.layers[k]), k
        assert a.layers[k].tobytes() == b.layers[k].tobytes(), k


@pytest.mark.parametrize("extra", [[], ["model.name=physical"], ["render.preset=draft"]])
def test_cli_and_module_write_the_same_exr(work, scene_file, extra):
    sets = SMALL + extra
    cli = work / "cli.exr"
    args = [tool("shaft-render"), scene_file, "-o", cli, "-q", "--threads", "2"]
    for s in sets:
        args += ["--set", s]
    run_tool(*args)
    scene = shaft.Scene(scene_file, overrides=sets)
    mine = work / "module.exr"
    shaft.Renderer(scene, threads=1).render().write_exr(mine)
    # shaft-diff --exact: every channel bit for bit, same windows.
    code, err = run_tool(tool("shaft-diff"), "--exact", cli, mine, check=False)
    assert code == 0, err
    c_names, c_win, c_px, c_attrs = exr_contents(cli)
    m_names, m_win, m_px, m_attrs = exr_contents(mine)
    assert (c_names, c_win) == (m_names, m_win) and c_px == m_px
    assert c_attrs.keys() == m_attrs.keys()
    for k in c_attrs:
        if k not in RUN_ATTRIBUTES:
            assert c_attrs[k] == m_attrs[k], k
    assert "shaft:fingerprint" in c_attrs and c_attrs["shaft:scene"] == json.dumps(scene.resolved, separators=(",", ":"))


def test_layers_are_views(scene_file):
    scene = shaft.Scene(scene_file, overrides=SMALL)
    f = shaft.Renderer(scene, threads=2).render()
    b = f.beauty
    assert b.shape == (90, 160, 4) and b.dtype == np.float32 and not b.flags.writeable
    assert np.shares_memory(b, f.layers["beauty"])  # both views of the frame's own buffer
    assert f.io.shape == (90, 160, 3) and f.is_.shape == (90, 160, 3)
    assert f.depth.shape == (90, 160) and f.steps.shape == (90, 160)
    g = shaft.read(scene["volume.path"])
    assert f.medium["active_voxels"] == g.active_voxels and f.medium["direction_grid"] == "direction"
    for got, want in zip(f.medium["world_bounds"], g.world_bounds):
        assert got == pytest.approx(want)
    del f
    assert np.isfinite(b[..., :3]).all() and b[..., :3].max() > 0  # the view keeps the frame alive
    with pytest.raises(ValueError):
        b[0, 0, 0] = 1


def test_thread_counts_agree(scene_file):
    scene = shaft.Scene(scene_file, overrides=SMALL)
    assert_same(shaft.Renderer(scene, threads=1).render(), shaft.Renderer(scene, threads=2).render())


def rebake(work, name, mu):
    path = work / name
    shaft.bake({"domain": {"min": [-0.6, -0.6, 0.3], "max": [0.6, 0.6, 1.5]}, "density": {"mu": mu}},
               threads=2).write(path)
    return path


# (name, change, what must be kept: medium, geometry, shadow maps)
CASES = [
    ("camera moved", {"camera.from": [-1.8, -1.3, 1.2], "camera.to": [1.1, 0.4, 0.8]}, (True, True, None)),
    ("camera fov", {"camera.fov": 45}, (True, True, True)),
    ("light moved", {"lights[0].direction": [-0.7, 0.3, -0.6]}, (True, True, False)),
    ("light colour", {"lights[0].color": [1, 0.5, 0.5]}, (True, True, False)),
    ("model c2", {"model.c2": [0.05, 0.04, 0.03]}, (True, True, True)),
    ("model gains", {"model.io_gain": 2.0, "model.is_gain": 0.5}, (True, True, True)),
    ("model k_c", {"model.k_c": 4}, (True, True, False)),
    ("render spp", {"render.spp": 2}, (True, True, True)),
    ("physical model", {"model.name": "physical"}, (False, True, None)),
    ("volume moved", {"volume.translate": [0.05, 0, 0]}, (False, True, False)),
    ("geometry", {"geometry[0].albedo": [0.2, 0.3, 0.4]}, (True, False, False)),
]


@pytest.mark.parametrize("name,change,kept", CASES, ids=[c[0] for c in CASES])
def test_invalidation(scene_file, name, change, kept):
    scene = shaft.Scene(scene_file, overrides=SMALL)
    r = shaft.Renderer(scene, threads=2)
    first = r.render()
    assert first.stats["rebuilt"] == {"medium": True, "geometry": True, "shadow_maps": True}
    scene.update(change)
    again = r.render()
    fresh = shaft.Renderer(scene.copy(), threads=2).render()
    assert_same(again, fresh)
    assert not all(np.array_equal(first.layers[k], again.layers[k]) for k in first.layers), "the change changed nothing"
    rebuilt = again.stats["rebuilt"]
    for what, keep in zip(("medium", "geometry", "shadow_maps"), kept):
        if keep is not None:
            assert rebuilt[what] == (not keep), (what, rebuilt)


def test_grids_rewritten_in_place(work, scene_file):
    """A re-bake to the same path (the authoring loop): the renderer sees the new file."""
    path = rebake(work, "loop.vdb", 0.5)
    scene = shaft.Scene(scene_file, overrides=SMALL)
    scene["volume.path"] = str(path)
    r = shaft.Renderer(scene, threads=2)
    first = r.render()
    time.sleep(0.01)
    rebake(work, "loop.vdb", 2.0)
    again = r.render()
    assert again.stats["rebuilt"]["medium"]
    assert_same(again, shaft.Renderer(scene.copy(), threads=2).render())
    assert not np.array_equal(first.beauty, again.beauty)
    # Unchanged: kept.
    assert not r.render().stats["rebuilt"]["medium"]


def test_gil_is_released(scene_file):
    scene = shaft.Scene(scene_file, overrides=["camera.resolution=[320,180]"])
    r = shaft.Renderer(scene, threads=1)
    r.render()
    ticks = 0
    stop = threading.Event()

    def count():
        nonlocal ticks
        while not stop.is_set():
            ticks += 1
            time.sleep(0.001)

    t = threading.Thread(target=count)
    t.start()
    start = time.monotonic()
    r.render()
    elapsed = time.monotonic() - start
    stop.set()
    t.join()
    # A thread holding the GIL for the render would let the counter tick ~once.
    assert ticks > 0.3 * elapsed / 0.001 * 0.5, (ticks, elapsed)


def test_progress_callback(scene_file):
    calls = []
    scene = shaft.Scene(scene_file, overrides=["camera.resolution=[320,180]"])
    start = time.monotonic()
    f = shaft.Renderer(scene, threads=2, progress=lambda *a: calls.append((time.monotonic(), a))).render()
    elapsed = time.monotonic() - start
    assert f.beauty.shape == (180, 320, 4)
    assert calls and calls[-1][1][0] == "rendering" and calls[-1][1][1] == calls[-1][1][2]  # ends at 100 %
    assert len(calls) <= elapsed * 10 + 3  # rate-limited: at most 10 a second, plus the last
    for _, (phase, done, total) in calls:
        assert isinstance(phase, str) and 0 <= done <= total


def test_progress_callback_error_cancels(scene_file):
    scene = shaft.Scene(scene_file, overrides=["camera.resolution=[640,360]"])

    def stop(phase, done, total):
        raise RuntimeError("enough")

    start = time.monotonic()
    with pytest.raises(RuntimeError, match="enough"):
        shaft.Renderer(scene, threads=2, progress=stop).render()
    assert time.monotonic() - start < 5


def test_frame_of_a_sequence_matches_shaft_render_frames(work, scene_file, dust):
    """render(frame=N): volume.path's '#' run and the keys, as shaft-render --frames N."""
    seq = work / "seq"
    seq.mkdir(exist_ok=True)
    for f in (3, 7):
        (seq / f"dust.{f:04d}.vdb").write_bytes(dust.read_bytes())
    doc = json.loads(scene_file.read_text())
    doc["volume"]["path"] = str(seq / "dust.####.vdb")
    doc["keys"] = {"fps": 24, "start_frame": 1,
                   "camera.fov": [{"frame": 1, "value": 50}, {"frame": 9, "value": 42}],
                   "lights.0.intensity": [{"frame": 1, "value": 1}, {"frame": 9, "value": 4}]}
    path = work / "seq_scene.json"
    path.write_text(json.dumps(doc))
    run_tool(tool("shaft-render"), path, "--frames", "3,7", "-o", seq / "cli.####.exr", "-q", "--threads", "2",
             "--set", SMALL[0])
    scene = shaft.Scene(path, overrides=SMALL)
    r = shaft.Renderer(scene, threads=2)
    with pytest.raises(shaft.InputError, match="frame pattern"):
        r.render()
    with pytest.raises(shaft.InputError, match="frame 5: .*dust.0005.vdb does not exist"):
        r.render(frame=5)
    for f in (3, 7):
        mine = seq / f"module.{f:04d}.exr"
        r.render(frame=f).write_exr(mine)
        code, err = run_tool(tool("shaft-diff"), "--exact", seq / f"cli.{f:04d}.exr", mine, check=False)
        assert code == 0, err
        assert exr_contents(seq / f"cli.{f:04d}.exr")[3]["shaft:scene"] == exr_contents(mine)[3]["shaft:scene"]


def test_coarse_frame(scene_file):
    """render(scale=0.25): the frame of the same scene at a quarter of the resolution, from
    the kept grids and shadow maps."""
    scene = shaft.Scene(scene_file, overrides=["camera.resolution=[320,180]"])
    r = shaft.Renderer(scene, threads=2)
    r.render()
    coarse = r.render(scale=0.25)
    assert coarse.beauty.shape == (45, 80, 4)
    assert not any(coarse.stats["rebuilt"].values())
    small = shaft.Scene(scene_file, overrides=["camera.resolution=[80,45]"])
    assert_same(coarse, shaft.Renderer(small, threads=2).render())
    with pytest.raises(shaft.InputError, match="scale"):
        r.render(scale=1.5)


BUNDLED = {"default_scene.json": None, "wall_scene.json": None, "fog_scene.json": "fog.recipe.json",
           "fig5_mu0_thick.json": "fig5_mu0.recipe.json", "fig5_mu0_thin.json": "fig5_mu0.recipe.json",
           "fig5_mu2_thick.json": "fig5_mu2.recipe.json", "fig5_mu2_thin.json": "fig5_mu2.recipe.json"}


@pytest.mark.parametrize("name", sorted(BUNDLED))
def test_bundled_scenes_cli_and_module_agree(work, dust, name):
    """Every bundled scene (grids/*.json), its grids baked coarse (voxel 0.08) by shaft-bake,
    at 96x54: shaft-render's EXR and the module's, bit for bit."""
    d = work / "bundled"
    d.mkdir(exist_ok=True)
    doc = json.loads((SOURCE / "grids" / name).read_text())
    vdb = d / doc["volume"]["path"]
    if not vdb.exists():
        recipe = BUNDLED[name]
        if recipe is None:
            vdb.write_bytes(dust.read_bytes())
        else:
            run_tool(tool("shaft-bake"), SOURCE / "grids" / recipe, "--set", "domain.voxel_size=0.08", "-o", vdb,
                     "-q")
    scene_path = d / name
    scene_path.write_text(json.dumps(doc))
    cli = d / (name + ".cli.exr")
    run_tool(tool("shaft-render"), scene_path, "--set", "camera.resolution=[96,54]", "-o", cli, "-q", "--threads",
             "2")
    mine = d / (name + ".module.exr")
    # One thread here, two there: the same bits (the fog scene has denormal-sized values,
    # which both must flush alike).
    shaft.Renderer(shaft.Scene(scene_path, overrides=["camera.resolution=[96,54]"]), threads=1).render().write_exr(mine)
    code, err = run_tool(tool("shaft-diff"), "--exact", cli, mine, check=False)
    assert code == 0, err


def test_fresh_process_bake_then_renders_match_shaft_render(work):
    """In a fresh process whose first job is a bake, renders (the first, a re-render, a new
    Renderer's) still give shaft-render's bits on the fog scene, whose physical model
    yields denormal-sized values, and a bake after them shaft-bake's file (the
    floating-point mode of the threads: docs/python.md)."""
    import subprocess
    import sys
    d = work / "fresh"
    d.mkdir(exist_ok=True)
    vdb = d / "fog.vdb"
    run_tool(tool("shaft-bake"), SOURCE / "grids/fog.recipe.json", "--set", "domain.voxel_size=0.08", "-o", vdb, "-q")
    (d / "fog_scene.json").write_text((SOURCE / "grids/fog_scene.json").read_text())
    sets = ["camera.resolution=[96,54]"]
    run_tool(tool("shaft-render"), d / "fog_scene.json", "--set", sets[0], "-o", d / "cli.exr", "-q")
    script = f"""
import shaft
shaft.bake({str(SOURCE / 'grids/fog.recipe.json')!r}, overrides=['domain.voxel_size=0.08'], threads=2)
s = shaft.Scene({str(d / 'fog_scene.json')!r}, overrides={sets!r})
r = shaft.Renderer(s, threads=2)
r.render().write_exr({str(d / 'a.exr')!r})
s['camera.fov'] = s.camera.fov + 1
r.render()
s['camera.fov'] = s.camera.fov - 1
r.render().write_exr({str(d / 'b.exr')!r})
shaft.Renderer(s.copy(), threads=1).render().write_exr({str(d / 'c.exr')!r})
shaft.bake({str(SOURCE / 'grids/fog.recipe.json')!r}, seed=7, threads=2).write({str(d / 'after.vdb')!r})
"""
    subprocess.run([sys.executable, "-c", script], check=True)
    # A bake after the renders is still shaft-bake's file (but its random UUID).
    run_tool(tool("shaft-bake"), SOURCE / "grids/fog.recipe.json", "--seed", "7", "-o", d / "cli_after.vdb", "-q")
    a, b = (d / "after.vdb").read_bytes(), (d / "cli_after.vdb").read_bytes()
    assert len(a) == len(b) and a[:21] == b[:21] and a[57:] == b[57:]
    for name in ("a.exr", "b.exr", "c.exr"):
        code, err = run_tool(tool("shaft-diff"), "--exact", d / "cli.exr", d / name, check=False)
        assert code == 0, (name, err)


# render.light_cache (the paper model's per-voxel diffuse I_s) kept across renders:
# (name, change, whether the light cache is kept). Every row is compared with a fresh
# Renderer bit for bit, so a cache wrongly kept shows as a different image.
LIGHT_CACHE = SMALL + ["render.light_cache=voxels"]
LIGHT_CACHE_CASES = [
    ("camera fov", {"camera.fov": 45}, True),
    ("camera moved", {"camera.from": [-1.85, -1.3, 1.2]}, True),
    ("render spp", {"render.spp": 2}, True),
    ("render seed", {"render.seed": 3}, True),
    ("model io_gain", {"model.io_gain": 2.0}, True),
    ("model io_weight", {"model.io_weight": "density"}, True),
    ("model k_s (specular: per sample)", {"model.k_s": 0.5}, True),
    ("model c2", {"model.c2": 0.05}, False),
    ("model c1", {"model.c1": 0.2}, False),
    ("model is_gain", {"model.is_gain": 0.5}, False),
    ("model k_d", {"model.k_d": 0.5}, False),
    ("model exponent", {"model.exponent": 0.6}, False),
    ("model k_c", {"model.k_c": 4}, False),
    ("model neighbours", {"model.neighbours": 3}, False),
    ("model t_sp_max", {"model.t_sp_max": 2.0}, False),
    ("model t_sp", {"model.t_sp": "sun05"}, False),
    ("model units", {"model.units": "radiometric"}, False),
    ("light intensity", {"lights[0].intensity": 2.0}, False),
    ("light moved", {"lights[0].direction": [-0.7, 0.3, -0.6]}, False),
    ("volume moved", {"volume.translate": [0.05, 0, 0]}, False),
]


# In radiometric units the local σ_s = density_scale·d̄ scales I_s too (io_reference cancels).
LIGHT_CACHE_RADIOMETRIC = [
    ("radiometric density_scale", {"model.density_scale": 2.0}, False),
    ("radiometric camera fov", {"camera.fov": 45}, True),
]


@pytest.mark.parametrize("name,change,kept", LIGHT_CACHE_CASES + LIGHT_CACHE_RADIOMETRIC,
                         ids=[c[0] for c in LIGHT_CACHE_CASES + LIGHT_CACHE_RADIOMETRIC])
def test_light_cache_kept_or_rebuilt(scene_file, name, change, kept):
    units = ["model.units=radiometric"] if name.startswith("radiometric") else []
    scene = shaft.Scene(scene_file, overrides=LIGHT_CACHE + units)
    r = shaft.Renderer(scene, threads=2)
    first = r.render()
    assert first.stats["rebuilt"]["light_cache"] and first.stats["cached_voxels"] > 0
    scene.update(change)
    again = r.render()
    fresh = shaft.Renderer(scene.copy(), threads=2).render()
    assert_same(again, fresh)
    assert not all(np.array_equal(first.layers[k], again.layers[k]) for k in first.layers), "the change changed nothing"
    assert again.stats["rebuilt"]["light_cache"] == (not kept), again.stats["rebuilt"]
    if kept:  # only the entries the first frame did not need are computed
        assert again.stats["cached_voxels"] < fresh.stats["cached_voxels"]
    else:
        assert again.stats["cached_voxels"] == fresh.stats["cached_voxels"]


def test_light_cache_kept_across_camera_moves_and_back(scene_file):
    """A camera there and back: the frame back is the first frame's, bit for bit, and needs
    no new entry; a knob that feeds the cache and back rebuilds it (the same bits again)."""
    scene = shaft.Scene(scene_file, overrides=LIGHT_CACHE)
    r = shaft.Renderer(scene, threads=2)
    first = r.render()
    cam = scene["camera.from"]
    scene["camera.from"] = [cam[0] + 0.1, cam[1] - 0.1, cam[2]]
    moved = r.render()
    assert_same(moved, shaft.Renderer(scene.copy(), threads=2).render())
    scene["camera.from"] = cam
    back = r.render()
    assert_same(back, first)
    assert back.stats["cached_voxels"] == 0 and not back.stats["rebuilt"]["light_cache"]
    scene["model.c2"] = 0.05
    r.render()
    scene["model.c2"] = 0.03
    again = r.render()
    assert again.stats["rebuilt"]["light_cache"]
    assert_same(again, first)
    assert r.counts["light_cache_reused"] >= 1


# The physical model's light volumes kept across renders: (name, change, kept).
LIGHT_VOLUME_CASES = [
    ("camera moved", {"camera.from": [-1.85, -1.3, 1.2]}, True),
    ("model g (phase)", {"model.g": 0.4}, True),
    ("render min_transmittance", {"render.min_transmittance": 0.05}, True),
    ("model density_scale", {"model.density_scale": 3.0}, False),
    ("model absorption", {"model.absorption": 1.0}, False),
    ("render light_volume_cell", {"render.light_volume_cell": 1.0}, False),
    ("render density_filter", {"render.density_filter": "nearest"}, False),
    ("light moved", {"lights[0].direction": [-0.7, 0.3, -0.6]}, False),
]


@pytest.mark.parametrize("name,change,kept", LIGHT_VOLUME_CASES, ids=[c[0] for c in LIGHT_VOLUME_CASES])
def test_light_volumes_kept_or_rebuilt(scene_file, name, change, kept):
    scene = shaft.Scene(scene_file, overrides=SMALL + ["model.name=physical", "model.density_scale=2"])
    r = shaft.Renderer(scene, threads=2)
    first = r.render()
    assert first.stats["rebuilt"]["light_volumes"]
    scene.update(change)
    again = r.render()
    assert_same(again, shaft.Renderer(scene.copy(), threads=2).render())
    assert not all(np.array_equal(first.layers[k], again.layers[k]) for k in first.layers), "the change changed nothing"
    assert again.stats["rebuilt"]["light_volumes"] == (not kept), again.stats["rebuilt"]


def assert_lattice(coarse, full, step, phase):
    """coarse is every step-th pixel of full from (phase, phase), bit for bit."""
    for k in full.layers:
        assert coarse.layers[k].tobytes() == np.ascontiguousarray(full.layers[k][phase::step, phase::step]).tobytes(), k


@pytest.mark.parametrize("extra", [[], ["render.light_cache=voxels"]], ids=["exact", "light cache"])
def test_progressive_render(scene_file, extra):
    """render(progressive=f): f gets every 4th pixel of the frame (from (2, 2)), then every
    2nd (from (0, 0)), each level rendering only the pixels the one before did not; the
    frame returned is the plain render's, bit for bit, with its counts."""
    scene = shaft.Scene(scene_file, overrides=["camera.resolution=[320,180]"] + extra)
    got = []
    r = shaft.Renderer(scene, threads=2)
    refined = r.render(progressive=got.append)
    assert [g.beauty.shape for g in got] == [(45, 80, 4), (90, 160, 4)]
    plain = shaft.Renderer(scene.copy(), threads=2).render()
    assert_same(refined, plain)
    for k in ("pixels", "camera_rays", "steps", "neighbours", "shadow_queries", "segment_queries"):
        assert refined.stats[k] == plain.stats[k], k
    assert got[0].stats["pixels"] == 80 * 45 and got[1].stats["pixels"] == 160 * 90
    assert_lattice(got[0], plain, 4, 2)
    assert_lattice(got[1], plain, 2, 0)
    assert got[0].stats["rebuilt"]["shadow_maps"] and refined.stats["rebuilt"]["shadow_maps"]  # the union of the levels
    half = []
    assert_same(r.render(progressive=half.append, coarse=0.5), plain)
    assert [h.beauty.shape for h in half] == [(90, 160, 4)]
    assert_lattice(half[0], plain, 2, 1)
    third = []
    assert_same(r.render(progressive=third.append, coarse=1 / 3), plain)
    assert [t.beauty.shape for t in third] == [(60, 107, 4)]
    assert_lattice(third[0], plain, 3, 1)
    # A light moved: the first level rebuilds the shadow maps, the frame is a fresh renderer's.
    scene["lights[0].direction"] = [d + 0.05 * (i == 1) for i, d in enumerate(scene["lights[0].direction"])]
    moved = r.render(progressive=got.append)
    assert moved.stats["rebuilt"]["shadow_maps"]
    assert_same(moved, shaft.Renderer(scene.copy(), threads=2).render())
    # The scene changed by f while the levels render: the frame is the scene's at the call.
    before = scene.copy()
    changed = r.render(progressive=lambda f: scene.update({"model.c2": 0.2}))
    assert_same(changed, shaft.Renderer(before, threads=2).render())
    with pytest.raises(TypeError, match="progressive"):
        r.render(progressive=3)
    with pytest.raises(shaft.InputError, match="coarse"):
        r.render(progressive=got.append, coarse=1.0)
    with pytest.raises(shaft.InputError, match="progressive and scale"):
        r.render(progressive=got.append, scale=0.5)

    def stop(frame):
        raise RuntimeError("changed")

    with pytest.raises(RuntimeError, match="changed"):
        r.render(progressive=stop)
