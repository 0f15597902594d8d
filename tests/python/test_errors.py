"""Errors: the library's typed errors as Python exceptions with the CLI's one-line messages."""
import pytest

import shaft
from conftest import SOURCE, cli_error, run_tool, tool


def test_hierarchy():
    assert issubclass(shaft.InputError, shaft.Error) and issubclass(shaft.InputError, ValueError)
    assert issubclass(shaft.RuntimeFailure, shaft.Error)
    assert issubclass(shaft.Cancelled, KeyboardInterrupt)
    assert not issubclass(shaft.Cancelled, Exception)  # `except Exception` does not swallow Ctrl-C


@pytest.mark.parametrize("override", ["density.mu=oops", "density.sigma=-1", "domain.voxl_size=0.1",
                                      "density.model=\"fancy\""])
def test_recipe_messages_match_shaft_bake(work, override):
    code, err = run_tool(tool("shaft-bake"), SOURCE / "grids/default.recipe.json", "--set", override, "-o",
                         work / "never.vdb", check=False)
    assert code == 2
    with pytest.raises(shaft.InputError) as e:
        shaft.bake(SOURCE / "grids/default.recipe.json", overrides=[override])
    assert str(e.value) == cli_error(err, "shaft-bake")
    assert not (work / "never.vdb").exists()


@pytest.mark.parametrize("override", ["model.k_c=-1", "camera.fov=500", "lights[0].typo=1", "render.preset=fast",
                                      "volume.path=missing.vdb"])
def test_scene_messages_match_shaft_render(work, scene_file, override):
    code, err = run_tool(tool("shaft-render"), scene_file, "--set", override, "-o", work / "never.exr", check=False)
    assert code == 2
    with pytest.raises(shaft.InputError) as e:
        scene = shaft.Scene(scene_file, overrides=[override])
        shaft.Renderer(scene, threads=2).render()  # a missing volume is found at the load
    assert str(e.value) == cli_error(err, "shaft-render")


def test_missing_files(work):
    with pytest.raises(shaft.InputError, match="nowhere.json"):
        shaft.Scene(work / "nowhere.json")
    with pytest.raises(shaft.InputError, match="nowhere.vdb"):
        shaft.read(work / "nowhere.vdb")
    bad = work / "not_a.vdb"
    bad.write_text("hello")
    with pytest.raises(shaft.InputError, match="not_a.vdb"):
        shaft.read(bad)


def test_unwritable_output(dust):
    g = shaft.read(dust)
    with pytest.raises(shaft.Error, match="/proc/forbidden"):
        g.write("/proc/forbidden/out.vdb")


def test_closed_and_open_file_objects(work):
    f = open(work / "x.txt", "w")
    f.close()
    with pytest.raises(TypeError, match="closed file object"):
        shaft.read(f)
    with open(work / "y.txt", "w") as g:
        with pytest.raises(TypeError, match="open file object"):
            shaft.Scene(g)


def test_threads_argument(scene_file):
    for bad in (0, -3):
        with pytest.raises(shaft.InputError, match="threads"):
            shaft.Renderer(scene_file, threads=bad)
    with pytest.raises(TypeError, match="threads"):
        shaft.Renderer(scene_file, threads="two")
