"""Grids: bake, write, read, from_numpy and dense arrays."""
import numpy as np
import pytest

import shaft
from conftest import SOURCE, run_tool, tool


def test_bake_writes_the_file_shaft_bake_writes(work):
    cli = work / "cli_bake.vdb"
    run_tool(tool("shaft-bake"), SOURCE / "grids/fog.recipe.json", "--seed", "7", "-o", cli, "-q")
    mine = work / "py_bake.vdb"
    shaft.bake(SOURCE / "grids/fog.recipe.json", seed=7, threads=1).write(mine)
    # Byte for byte but the file's UUID (36 characters after the 21-byte header start), which
    # OpenVDB makes random for every file.
    a, b = mine.read_bytes(), cli.read_bytes()
    assert len(a) == len(b) and a[:21] == b[:21] and a[57:] == b[57:]
    assert a[21:57] != b[21:57]  # the UUID is where this test expects it


def test_bake_dict_equals_bake_file():
    doc = {"domain": {"min": [-0.2, -0.2, -0.2], "max": [0.2, 0.2, 0.2]}, "density": {"mu": 1.0}}
    a = shaft.bake(doc, seed=3, threads=2)
    b = shaft.bake(doc, seed=3, threads=1)
    assert a.active_voxels == b.active_voxels > 0
    assert np.array_equal(a.density_array(), b.density_array())
    assert np.array_equal(a.direction_array(), b.direction_array())
    c = shaft.bake(doc, seed=4)
    assert not np.array_equal(a.density_array(), c.density_array())
    assert a.recipe["density"]["mu"] == 1.0 and a.recipe["seed"] == 3


def test_hashed_directions_read_as_the_stored_grid(work):
    """direction.store hashed (auto's choice for large still uniform/fibonacci bakes) stores no
    direction grid; direction_array() recomputes what the grid would hold, bit for bit,
    from the bake and from the file."""
    for unit, model in ((0.02, "uniform"), (0.05, "uniform"), (0.04, "fibonacci")):
        doc = {"domain": {"min": [-0.2, -0.2, -0.2], "max": [0.2, 0.2, 0.2], "unit": unit},
               "direction": {"model": model}}
        h = shaft.bake({**doc, "direction": {"model": model, "store": "hashed"}}, seed=5)
        g = shaft.bake({**doc, "direction": {"model": model, "store": "grid"}}, seed=5)
        box = ((-12, -12, -12), (12, 12, 12))  # one voxel beyond the dust on each side
        assert h.has_direction and np.array_equal(h.direction_array(box), g.direction_array(box)), (unit, model)
        h.write(work / "hashed.vdb")
        back = shaft.read(work / "hashed.vdb")
        assert back.has_direction and np.array_equal(back.direction_array(box), g.direction_array(box))


def test_baker_sequence_equals_frames_baked_alone():
    """shaft.Baker carries a turbulent flow's checkpoint from frame to frame (as shaft-bake
    --frames does): every frame equals shaft.bake of that frame alone, bit for bit, and past
    the first checkpoint the carried checkpoint is what the frame started from."""
    doc = {"domain": {"min": [-0.16, -0.16, -0.16], "max": [0.16, 0.16, 0.16], "voxel_size": 0.02},
           "motion": {"fps": 24, "wind": [0.05, 0, 0], "checkpoint": 0.05,
                      "turbulence": {"amplitude": 0.2, "length_scale": 0.2}}}
    baker = shaft.Baker(doc, threads=2)
    assert baker.recipe["motion"]["checkpoint"] == 0.05
    seq = {f: baker.bake(f) for f in range(1, 9)}
    for f in (2, 5, 8):
        alone = shaft.bake(doc, frame=f, threads=1)
        assert np.array_equal(seq[f].density_array(), alone.density_array()), f
        assert np.array_equal(seq[f].direction_array(), alone.direction_array()), f
    assert not np.array_equal(seq[2].density_array(), seq[8].density_array())
    with pytest.raises(shaft.InputError, match="motion.checkpoint"):
        shaft.Baker({"motion": {"checkpoint": -1}})
    with pytest.raises(TypeError, match="frame: expected an integer"):
        baker.bake(2.5)


def test_read_matches_bake(dust):
    g = shaft.read(dust)
    assert g.has_direction and g.voxel_size == pytest.approx(0.02)
    assert g.metadata["shaft:seed"] == 0
    d = g.density_array()
    (i0, j0, k0), (i1, j1, k1) = g.index_bounds
    assert d.shape == (i1 - i0 + 1, j1 - j0 + 1, k1 - k0 + 1) and d.dtype == np.float32
    assert np.count_nonzero(d) <= g.active_voxels
    sub = g.density_array(((i0, j0, k0), (i0 + 3, j0 + 4, k0 + 5)))
    assert np.array_equal(sub, d[:4, :5, :6])
    v = g.direction_array(((i0, j0, k0), (i0 + 3, j0 + 4, k0 + 5)))
    assert v.shape == (4, 5, 6, 3)
    n = np.linalg.norm(v.reshape(-1, 3), axis=1)
    assert np.all((np.abs(n - 1) < 1e-5) | (n == 0))


def random_field(shape, seed, dtype):
    rng = np.random.default_rng(seed)
    d = rng.random(shape).astype(dtype)
    d[d < 0.3] = 0  # inactive voxels
    v = rng.normal(size=shape + (3,))
    v /= np.linalg.norm(v, axis=-1, keepdims=True)
    return d, v.astype(dtype)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_from_numpy_round_trip(work, dtype):
    d, v = random_field((12, 7, 9), 1, dtype)
    g = shaft.Grids.from_numpy(d, v, voxel_size=0.05, origin=(1.0, -2.0, 0.5))
    assert g.active_voxels == np.count_nonzero(d)
    full = ((0, 0, 0), (11, 6, 8))
    assert np.array_equal(g.density_array(full), d.astype(np.float32))
    path = work / f"numpy_{np.dtype(dtype).name}.vdb"
    g.write(path)
    back = shaft.read(path)
    assert np.array_equal(back.density_array(full), d.astype(np.float32))
    dv = back.direction_array(full)
    active = d != 0
    assert np.array_equal(dv[active], v.astype(np.float32)[active])
    assert np.all(dv[~active] == 0)
    # The world placement: voxel [0, 0, 0] centred at the origin.
    (lo, hi) = back.world_bounds
    i = np.argwhere(active)
    assert lo == pytest.approx(tuple(np.array([1.0, -2.0, 0.5]) + 0.05 * (i.min(axis=0) - 0.5)))
    assert hi == pytest.approx(tuple(np.array([1.0, -2.0, 0.5]) + 0.05 * (i.max(axis=0) + 0.5)))


def test_from_numpy_renders(work, scene_file):
    """A simulation's density (a Gaussian puff) rendered in the default scene's room."""
    n = 48
    x = np.linspace(-1, 1, n)
    X, Y, Z = np.meshgrid(x, x, x, indexing="ij")
    d = np.exp(-4 * (X ** 2 + Y ** 2 + Z ** 2)).astype(np.float32)
    d[d < 0.05] = 0
    g = shaft.Grids.from_numpy(d, voxel_size=0.04, origin=(-0.94, -0.94, 0.3))
    path = work / "puff.vdb"
    g.write(path)
    scene = shaft.Scene(scene_file, overrides=["camera.resolution=[80,45]", "model.is_gain=0"])
    scene["volume.path"] = str(path)
    f = shaft.Renderer(scene, threads=2).render()
    assert np.all(np.isfinite(f.beauty)) and f.io.max() > 0


BAD = [
    (lambda: np.zeros((4, 4, 4), np.int64), {}, shaft.InputError, "dtype float32 or float64"),
    (lambda: np.ones((4, 4, 4), ">f4"), {}, shaft.InputError, "native byte order"),
    (lambda: np.ones((4, 8, 4), np.float32)[:, ::2, :], {}, shaft.InputError, "C-contiguous"),
    (lambda: np.ones((4, 4), np.float32), {}, shaft.InputError, "3-dimensional"),
    (lambda: np.ones((4, 0, 4), np.float32), {}, shaft.InputError, "dimension 1 is 0"),
    (lambda: np.full((4, 4, 4), np.nan, np.float32), {}, shaft.InputError, r"density\[0, 0, 0\] = nan"),
    (lambda: np.zeros((4, 4, 4), np.float32), {}, shaft.InputError, "every value is 0"),
    (lambda: np.ones((4, 4, 4), np.float32), {"voxel_size": -0.1}, shaft.InputError, "voxel_size -0.1"),
    (lambda: np.ones((4, 4, 4), np.float32), {"voxel_size": float("inf")}, shaft.InputError, "voxel_size"),
    (lambda: np.ones((4, 4, 4), np.float32), {"voxel_size": "big"}, TypeError, "voxel_size"),
    (lambda: np.ones((4, 4, 4), np.float32), {"origin": (0, 0)}, TypeError, "origin"),
    (lambda: np.ones((4, 4, 4), np.float32), {"origin": (0, float("nan"), 0)}, shaft.InputError, "origin"),
    (lambda: [[[1.0]]], {}, TypeError, "expected a numpy array, found list"),
    (lambda: np.ones((4, 4, 4), np.float32), {"direction": np.ones((4, 4, 4, 3), np.float32)}, shaft.InputError,
     r"direction\[0, 0, 0\] has length"),
    (lambda: np.ones((4, 4, 4), np.float32), {"direction": np.zeros((4, 4, 3, 3), np.float32)}, shaft.InputError,
     "does not match"),
    (lambda: np.ones((4, 4, 4), np.float32), {"direction": np.zeros((4, 4, 4), np.float32)}, shaft.InputError,
     "shape \\(nx, ny, nz, 3\\)"),
]


@pytest.mark.parametrize("make,kwargs,error,message", BAD)
def test_from_numpy_bad_input(make, kwargs, error, message):
    args = {"voxel_size": 0.1}
    args.update(kwargs)
    direction = args.pop("direction", None)
    with pytest.raises(error, match=message):
        shaft.Grids.from_numpy(make(), direction, **args)


def test_bad_bbox(dust):
    g = shaft.read(dust)
    with pytest.raises(shaft.InputError, match="bbox"):
        g.density_array(((5, 5, 5), (4, 9, 9)))
    with pytest.raises(TypeError, match="bbox"):
        g.density_array((1, 2, 3))
    with pytest.raises(shaft.InputError, match="dense array"):
        g.density_array(((0, 0, 0), (1 << 20, 1 << 20, 1 << 20)))
