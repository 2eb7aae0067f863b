"""The render pool: spawned workers give the in-process bytes; size 0 renders in-process."""

from __future__ import annotations

import asyncio
import os

import numpy as np
import pytest

from app.domains import get_domain
from app.render import encode_frame
from app.render.cache import RenderCache
from app.render.clip import ClipStep, clip_format, decode_frames, encode_clip
from app.render.pool import RenderPool

pytestmark = pytest.mark.usefixtures("gl")


def blocked_step(dom, state) -> ClipStep:
    """Both pick the same mid block: the human gets it, the robot withdraws."""
    key = f"PICK {state.items('mid')[0]} mid"
    after, blocked = dom.step_outcome(state, key, key)
    assert blocked
    return ClipStep(dom.state_to_dict(state), dom.state_to_dict(after), key, key, blocked)


def test_spawned_workers_render_the_same_bytes_as_in_process():
    dom = get_domain("block_sorting")
    state = dom.initial_state("2")
    item = state.items("mid")[0]
    step = blocked_step(dom, state)
    cache = RenderCache()
    fmt = clip_format()
    pool = RenderPool(size=1, cache=cache, warm=("block_sorting",), clip_parts=2)
    jobs = []
    submit = pool._submit

    async def counted(*args):
        jobs.append(args[-1] if len(args) > 1 else "frame")
        return await submit(*args)

    pool._submit = counted
    pool.start()
    try:
        async def frames():
            info = await pool.worker_info()
            got = await pool.render("block_sorting", dom.state_to_dict(state), 160, 120,
                                    (f"human:{item}",), "png")
            jpeg = await pool.render("block_sorting", dom.state_to_dict(state), 160, 120)
            # two requests for one clip while it renders: one job, both get its bytes
            clips = await asyncio.gather(*(pool.clip("block_sorting", step, 160, 120, (),
                                                     (f"human:{item}",), fmt)
                                           for _ in range(2)))
            return info, got, jpeg, clips

        info, got, jpeg, clips = asyncio.run(frames())
    finally:
        pool.close()
    assert info["pid"] != str(os.getpid()) and info["renderer"]
    assert pool.info["renderer"] == info["renderer"]  # what /healthz reports
    assert got == encode_frame("block_sorting", state, 160, 120, (f"human:{item}",), "png")
    assert jpeg == encode_frame("block_sorting", state, 160, 120, (), "jpeg")
    whole = encode_clip("block_sorting", step, 160, 120, None, (), (f"human:{item}",), fmt)
    assert clips[0] == clips[1]
    if fmt == "mp4":  # rendered in two parts, remuxed: the same frames as the whole clip
        assert len(jobs) == 4  # two frames, two parts; the second request joined the render
        got, want = decode_frames(clips[0]), decode_frames(whole)
        assert len(got) == len(want)
        assert max(np.abs(a.astype(int) - b).mean() for a, b in zip(got, want, strict=True)) < 3
    else:
        assert clips[0] == whole and len(jobs) == 3
    assert not pool.started


def test_software_renderers_are_not_taken_for_a_gpu():
    from app.render.probe import is_gpu

    assert not is_gpu("llvmpipe (LLVM 15.0.6, 256 bits)")
    assert not is_gpu("softpipe")
    assert is_gpu("NVIDIA GeForce RTX 3060/PCIe/SSE2")


def test_size_zero_renders_in_process_and_caches():
    dom = get_domain("sandwich")
    state = dom.initial_state("3")
    cache = RenderCache()
    pool = RenderPool(size=0, cache=cache)
    pool.start()
    first = asyncio.run(pool.render("sandwich", dom.state_to_dict(state), 160, 120))
    again = asyncio.run(pool.render("sandwich", dom.state_to_dict(state), 160, 120))
    assert first == again == encode_frame("sandwich", state, 160, 120, (), "jpeg")
    assert (cache.hits, cache.misses, len(cache)) == (1, 1, 1)
    assert asyncio.run(pool.worker_info())["pid"] == str(os.getpid())


def test_workers_run_at_the_pools_nice_increment():
    pool = RenderPool(size=1, cache=RenderCache(), warm=("pizza",), nice=3)
    pool.start()
    try:
        pid = int(asyncio.run(pool.worker_info())["pid"])
        assert os.getpriority(os.PRIO_PROCESS, pid) == os.getpriority(os.PRIO_PROCESS, 0) + 3
    finally:
        pool.close()


def test_render_before_start_is_refused():
    dom = get_domain("pizza")
    pool = RenderPool(size=1, cache=RenderCache())
    with pytest.raises(RuntimeError, match="before start"):
        asyncio.run(pool.render("pizza", dom.state_to_dict(dom.initial_state("combo"))))
    with pytest.raises(ValueError, match="pool size -1"):
        RenderPool(size=-1)


def test_a_killed_worker_is_respawned_and_the_frame_still_comes():
    import signal

    dom = get_domain("sandwich")
    state = dom.state_to_dict(dom.initial_state("5"))
    pool = RenderPool(size=1, cache=RenderCache(), warm=())
    pool.start()
    try:
        async def kill_then_render():
            victim = (await pool.worker_info())["pid"]
            os.kill(int(victim), signal.SIGKILL)
            await asyncio.sleep(0.2)
            frame = await pool.render("sandwich", state, 96, 72)
            return victim, (await pool.worker_info())["pid"], frame

        victim, survivor, frame = asyncio.run(kill_then_render())
    finally:
        pool.close()
    assert survivor != victim and frame[:3] == b"\xff\xd8\xff"


def test_clips_beyond_the_backlog_are_refused_not_queued():
    from app.render.pool import ClipBusy

    dom = get_domain("block_sorting")
    pool = RenderPool(size=0, cache=RenderCache(), clip_backlog=0)
    with pytest.raises(ClipBusy):
        asyncio.run(pool.clip("block_sorting", blocked_step(dom, dom.initial_state("2")),
                              160, 120))
    assert pool.clips_refused == 1


def test_waiting_stills_go_to_a_free_worker_before_waiting_clip_parts():
    """One job per worker; the rest wait in the parent, stills first, then in arrival order."""
    from concurrent.futures import Future

    from app.render.pool import CLIP, STILL, _Dispatcher

    started: list[str] = []
    running: dict[str, Future] = {}

    def job(name: str):
        def start() -> Future:
            started.append(name)
            running[name] = Future()
            return running[name]
        return start

    dispatcher = _Dispatcher(workers=1)
    first = dispatcher.submit(CLIP, job("clip part 1"))
    second = dispatcher.submit(CLIP, job("clip part 2"))
    late = dispatcher.submit(STILL, job("still"))
    gone = dispatcher.submit(STILL, job("timed out"))
    assert gone.cancel()  # a job whose caller gave up is never started
    assert started == ["clip part 1"]
    running["clip part 1"].set_result(b"1")
    assert first.result() == b"1" and started == ["clip part 1", "still"]
    running["still"].set_exception(RuntimeError("broken"))
    with pytest.raises(RuntimeError, match="broken"):
        late.result()
    assert started == ["clip part 1", "still", "clip part 2"]
    waiting = dispatcher.submit(STILL, job("after close"))
    dispatcher.fail_waiting(RuntimeError("closed"))
    with pytest.raises(RuntimeError, match="closed"):
        waiting.result()
    running["clip part 2"].set_result(b"2")
    assert second.result() == b"2" and started[-1] == "clip part 2"


def test_concurrent_requests_for_a_still_share_one_render_and_variants_share_the_gl_frame(
        monkeypatch):
    """The feedback page's After picture is asked for while the prefetch renders it: one job.
    A state's tagged and untagged pictures come from one GL render, byte for byte as alone."""
    from app.render.renderer import render_frame

    dom = get_domain("pizza")
    state = dom.initial_state("combo")
    item = state.items("storage")[0]
    renders = []
    monkeypatch.setattr("app.render.renderer.render_frame",
                        lambda *a, **k: (renders.append(1), render_frame(*a, **k))[1])
    pool = RenderPool(size=0, cache=RenderCache())
    tags = (f"robot:{item}",)

    async def ask():
        return await asyncio.gather(
            pool.render_variants("pizza", dom.state_to_dict(state), 160, 120, (tags, ()),
                                 "png", "table"),
            pool.render("pizza", dom.state_to_dict(state), 160, 120, tags, "png", "table"))

    (tagged, plain), joined = asyncio.run(ask())
    assert len(renders) == 1 and joined == tagged
    assert tagged == encode_frame("pizza", state, 160, 120, tags, "png", "table")
    assert plain == encode_frame("pizza", state, 160, 120, (), "png", "table") != tagged


def test_a_scene_that_fails_in_warm_up_is_logged_and_the_others_still_warm(caplog):
    from app.render.pool import _init_worker
    from app.render.renderer import scene_renderer

    _init_worker(("no_such_domain", "block_sorting"), 0)  # in this process: must not raise
    assert "the scene of domain 'no_such_domain' does not compile" in caplog.text
    assert scene_renderer("block_sorting").domain == "block_sorting"  # warmed after the failure
