"""The render pool: spawned workers give the in-process bytes; size 0 renders in-process."""

from __future__ import annotations

import asyncio
import os

import pytest

from app.domains import get_domain
from app.render import encode_frame
from app.render.cache import RenderCache
from app.render.pool import RenderPool

pytestmark = pytest.mark.usefixtures("gl")


def test_spawned_workers_render_the_same_bytes_as_in_process():
    dom = get_domain("block_sorting")
    state = dom.initial_state("2")
    item = state.items("mid")[0]
    pool = RenderPool(size=1, cache=RenderCache(), warm=("block_sorting",))
    pool.start()
    try:
        async def frames():
            info = await pool.worker_info()
            got = await pool.render("block_sorting", dom.state_to_dict(state), 160, 120,
                                    (f"human:{item}",), "png")
            jpeg = await pool.render("block_sorting", dom.state_to_dict(state), 160, 120)
            return info, got, jpeg

        info, got, jpeg = asyncio.run(frames())
    finally:
        pool.close()
    assert info["pid"] != str(os.getpid()) and info["renderer"]
    assert got == encode_frame("block_sorting", state, 160, 120, (f"human:{item}",), "png")
    assert jpeg == encode_frame("block_sorting", state, 160, 120, (), "jpeg")
    assert not pool.started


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
