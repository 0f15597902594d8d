"""Ctrl-C: SIGINT during a render or a bake cancels it (shaft.Cancelled, a KeyboardInterrupt)."""
import os
import signal
import threading
import time

import pytest

import shaft


def interrupt_after(seconds, sent):
    def fire():
        sent.append(time.monotonic())
        os.kill(os.getpid(), signal.SIGINT)

    t = threading.Timer(seconds, fire)
    t.start()
    return t


def test_ctrl_c_cancels_a_render(scene_file):
    # ~10 s of work on 2 threads: the signal comes well inside it.
    scene = shaft.Scene(scene_file, overrides=["camera.resolution=[1280,720]", "render.spp=4"])
    r = shaft.Renderer(scene, threads=2)
    sent = []
    timer = interrupt_after(1.0, sent)
    start = time.monotonic()
    with pytest.raises(KeyboardInterrupt) as e:
        r.render()
    stopped = time.monotonic()
    timer.join()
    assert isinstance(e.value, shaft.Cancelled) and str(e.value) == "interrupted"
    latency = stopped - sent[0]
    print(f"\nCtrl-C latency (render): {latency * 1e3:.0f} ms after the signal, {stopped - start:.2f} s into the render")
    assert 0 <= latency < 2.0
    # The renderer is still usable, and the cancel flag was cleared.
    scene["camera.resolution"] = [80, 45]
    assert r.render().beauty.shape == (45, 80, 4)


def test_ctrl_c_cancels_a_bake():
    sent = []
    timer = interrupt_after(0.5, sent)
    with pytest.raises(KeyboardInterrupt):
        # 200³ voxels of Gabor noise: seconds of work.
        shaft.bake({"domain": {"min": [-2, -2, -2], "max": [2, 2, 2], "voxel_size": 0.02},
                    "density": {"model": "gabor"}}, threads=2)
    latency = time.monotonic() - sent[0]
    timer.join()
    print(f"\nCtrl-C latency (bake): {latency * 1e3:.0f} ms")
    assert latency < 2.0
