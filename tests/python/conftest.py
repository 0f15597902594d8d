"""Fixtures of the `shaft` module's tests (docs/python.md): the built tools and module of
one build tree (SHAFT_BUILD_DIR, set by CTest; PYTHONPATH=<build>/python) and the default
dust baked once per session by the real shaft-bake."""
import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

SOURCE = Path(__file__).resolve().parents[2]
BUILD = Path(os.environ.get("SHAFT_BUILD_DIR", SOURCE / "build"))
# The tools and the module use a Sun05 table cache of the build tree's own (as the gtest
# suite), never the user's ~/.cache/shaft.
os.environ.setdefault("SHAFT_CACHE_DIR", str(BUILD / "test-cache"))

import shaft  # noqa: E402  (after the environment is set)


def tool(name):
    return str(BUILD / name)


def run_tool(*args, check=True):
    """Runs a built tool; returns (exit code, stderr)."""
    p = subprocess.run([str(a) for a in args], capture_output=True, text=True)
    if check and p.returncode != 0:
        raise AssertionError(f"{args}: exit {p.returncode}: {p.stderr}")
    return p.returncode, p.stderr


def cli_error(stderr, tool_name):
    """The one-line message of `TOOL: error: MESSAGE` on stderr."""
    prefix = f"{tool_name}: error: "
    lines = [line for line in stderr.splitlines() if line.startswith(prefix)]
    assert lines, stderr
    return lines[-1][len(prefix):]


@pytest.fixture(scope="session")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("shaft-python")


@pytest.fixture(scope="session")
def dust(work):
    """The default recipe baked by shaft-bake (the bundled default scene's grids)."""
    path = work / "default_dust.vdb"
    run_tool(tool("shaft-bake"), SOURCE / "grids/default.recipe.json", "-o", path, "-q", "--threads", "2")
    return path


@pytest.fixture(scope="session")
def scene_file(work, dust):
    """The bundled default scene beside its grids (volume.path default_dust.vdb)."""
    path = work / "default_scene.json"
    shutil.copy(SOURCE / "grids/default_scene.json", path)
    assert json.loads(path.read_text())["volume"]["path"] == "default_dust.vdb"
    return path


SMALL = ["camera.resolution=[160,90]"]
