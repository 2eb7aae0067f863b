"""The frame cache's LRU bounds and the GL probe behind /healthz."""

from __future__ import annotations

import io
import os

import numpy as np
from PIL import Image

from app.domains.base import State
from app.render.cache import RenderCache, frame_key
from app.render.probe import check, render_status


def key(n: int):
    return frame_key("d", "1/1", State((("a", (f"x{n}",)),)), 16, 16, (), "png")


def test_least_recently_used_frames_are_evicted_first():
    cache = RenderCache(max_entries=2)
    cache.put(key(1), b"one")
    cache.put(key(2), b"two")
    assert cache.get(key(1)) == b"one"  # 1 is now the most recent
    cache.put(key(3), b"three")
    assert cache.get(key(2)) is None and cache.get(key(1)) == b"one" and len(cache) == 2


def test_the_byte_bound_is_kept():
    cache = RenderCache(max_bytes=10)
    cache.put(key(1), b"123456")
    cache.put(key(2), b"123456")
    assert cache.get(key(1)) is None and cache.get(key(2)) == b"123456"


def test_the_key_ignores_recipe_and_name_but_not_the_places():
    a = State((("a", ("x",)), ("b", ())), recipe=(("x", 1),), name="1")
    b = State((("a", ("x",)), ("b", ())), name="2")
    c = State((("a", ()), ("b", ("x",))))
    assert frame_key("d", "v", a, 1, 1, (), "png") == frame_key("d", "v", b, 1, 1, (), "png")
    assert frame_key("d", "v", a, 1, 1, (), "png") != frame_key("d", "v", c, 1, 1, (), "png")


def test_probe_reports_ok_here_and_names_a_bad_backend(gl, monkeypatch):
    assert render_status() == "ok"
    monkeypatch.setenv("MUJOCO_GL", "nonsense")
    assert "expected egl, osmesa" in render_status()
    check("osmesa")  # the fallback is installed too


def test_without_egl_the_probe_falls_back_to_osmesa(monkeypatch):
    import app.render.probe as probe

    real = probe.check

    def no_egl(backend: str) -> None:
        if backend == "egl":
            raise OSError("egl: no EGL device found")
        real(backend)

    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.setattr(probe, "check", no_egl)
    assert probe.usable_backend() == "osmesa"


def test_osmesa_renders_the_same_picture_in_a_fresh_process(gl):
    import subprocess
    import sys

    from app.domains import get_domain
    from app.render import encode_frame

    code = ("import sys; from app.domains import get_domain; from app.render import render_png; "
            "d = get_domain('block_sorting'); "
            "sys.stdout.buffer.write(render_png('block_sorting', d.initial_state('3'), 96, 72))")
    env = {**os.environ, "MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "osmesa"}
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, timeout=120)
    assert done.returncode == 0, done.stderr.decode()[-2000:]
    state = get_domain("block_sorting").initial_state("3")
    egl = encode_frame("block_sorting", state, 96, 72, (), "png")
    assert done.stdout[:8] == b"\x89PNG\r\n\x1a\n"
    here = np.asarray(Image.open(io.BytesIO(egl)).convert("RGB"), dtype=float)
    there = np.asarray(Image.open(io.BytesIO(done.stdout)).convert("RGB"), dtype=float)
    # Both are Mesa's llvmpipe here; a GPU EGL driver may differ by a few levels, not more.
    assert there.shape == here.shape and np.abs(there - here).mean() < 4


def test_the_health_check_leaves_rendering_working(gl):
    """/healthz probes EGL in the serving process: later GL contexts must still be made."""
    import threading

    from app.domains import get_domain
    from app.render.probe import render_status
    from app.render.renderer import render_frame

    state = get_domain("block_sorting").initial_state("3")
    frames = []

    def in_new_thread() -> None:  # a new thread makes a new GL context (eglChooseConfig)
        frames.append(render_frame("block_sorting", state, 96, 72).rgb.copy())

    for _ in range(2):
        assert render_status() == "ok"
        worker = threading.Thread(target=in_new_thread)
        worker.start()
        worker.join()
    assert len(frames) == 2 and np.array_equal(frames[0], frames[1])
