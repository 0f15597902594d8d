"""200 re-renders in one process: resident memory and file descriptors stay flat."""
import os

import numpy as np

import shaft


def rss_bytes():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def open_fds():
    return len(os.listdir("/proc/self/fd"))


def test_200_renders_flat(work, scene_file):
    scene = shaft.Scene(scene_file, overrides=["camera.resolution=[32,18]", "render.preset=draft"])
    r = shaft.Renderer(scene, threads=2)
    out = work / "long.exr"

    def turn(i):
        # Alternate a camera move, a light move and a model knob: each path of the renderer.
        scene["camera.fov"] = 48 + i % 5
        scene["lights[0].intensity"] = 3 + i % 3
        scene["model.io_gain"] = 1 + (i % 4) * 0.25
        f = r.render()
        assert np.isfinite(f.beauty).all()
        if i % 10 == 0:
            f.write_exr(out)

    for i in range(20):  # warm-up: caches, allocator pools
        turn(i)
    rss0, fds0 = rss_bytes(), open_fds()
    for i in range(200):
        turn(i)
    rss1, fds1 = rss_bytes(), open_fds()
    print(f"\n200 renders: RSS {rss0 / 2**20:.1f} -> {rss1 / 2**20:.1f} MiB, fds {fds0} -> {fds1}")
    assert fds1 == fds0
    # A leak of one frame's buffers per render (32×18×12 floats, 27 KiB, plus a shadow map of
    # 256² × 4 floats × 6 faces, 6 MiB, per light rebuild) would add megabytes.
    assert rss1 - rss0 < 8 * 2**20
