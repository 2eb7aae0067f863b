"""Media shared by participants and processes (issue 26): two participants in the same state
with the same actions get the same bytes from one render, also from another server process; a
render queue that does not move leaves the participant the stills and the step stored."""

from __future__ import annotations

import asyncio
import shutil

import numpy as np
import pytest
from sqlalchemy import select, update

from app.db.models import LearnerUpdate, Step, StudySession
from tests.bots import Bot, continue_session, start, submit

W, H = 160, 120


@pytest.fixture
def gl():
    from app.render.probe import render_status

    if render_status() != "ok":
        pytest.skip(f"no GL backend: {render_status()}")


@pytest.fixture
def settings(tmp_path, _migrated_templates):
    from tests.conftest import make_settings

    path = tmp_path / "implied.sqlite"
    shutil.copyfile(_migrated_templates["sqlite"], path)
    return make_settings(f"sqlite:///{path}", tmp_path, render_width=W, render_height=H)


def client_of(settings):
    from app.main import create_app
    from tests.conftest import TestClient

    return TestClient(create_app(settings))


@pytest.fixture
def draws(monkeypatch):
    """Counts of GL draws, by what was drawn (stills: one per state, clips: one per clip)."""
    import app.render.clip
    import app.render.pool

    counts = {"still": 0, "clip": 0}
    frames, clip = app.render.pool.encode_frames, app.render.clip.encode_clip

    def counted_frames(*args, **kwargs):
        counts["still"] += 1
        return frames(*args, **kwargs)

    def counted_clip(*args, **kwargs):
        counts["clip"] += 1
        return clip(*args, **kwargs)

    monkeypatch.setattr(app.render.pool, "encode_frames", counted_frames)
    monkeypatch.setattr(app.render.clip, "encode_clip", counted_clip)
    return counts


def twins_at_feedback(client) -> list[dict]:
    """Two participants (bots: neither holds a cell, so both get the first) with one seed, walked
    by identical bots to their first feedback page: the same states and actions."""
    tokens, pages = zip(*(start(client, "test_a", label=f"bot:twin{i}") for i in range(2)),
                        strict=True)
    with client.app.state.sessionmaker() as db:
        seed = db.scalar(select(StudySession.seed).where(StudySession.token == tokens[0]))
        db.execute(update(StudySession).where(StudySession.token == tokens[1]).values(seed=seed))
        db.commit()
    finals = []
    for token, page in zip(tokens, pages, strict=True):
        from tests.bots import SessionRecord

        record = continue_session(client, SessionRecord(token), page,
                                  Bot(np.random.default_rng(3)), stop_at="feedback")
        finals.append({"token": token, **record.final})
    return finals


def media(client, ctx: dict) -> list[bytes]:
    from app.render.clip import clip_format

    urls = [ctx["before_image_url"], ctx["after_image_url"], f"{ctx['clip_url']}.{clip_format()}"]
    found = [client.get(url) for url in urls]
    assert [r.status_code for r in found] == [200, 200, 200], [r.text for r in found]
    return [r.content for r in found]


def test_twins_get_byte_identical_media_from_one_render_also_in_another_process(
        settings, gl, draws):
    with client_of(settings) as first:
        one, two = twins_at_feedback(first)
        assert one["context"]["after_image_url"] != two["context"]["after_image_url"]
        assert one["context"]["robot_action"] == two["context"]["robot_action"]
        mine = media(first, one["context"])
        drawn = dict(draws)
        assert drawn == {"still": 2, "clip": 1}  # Before, After (one GL render each), the clip
        assert media(first, two["context"]) == mine and draws == drawn  # the twin: no draw
    with client_of(settings) as second:  # another process: its own memory, the shared store
        assert media(second, two["context"]) == mine and draws == drawn
        pool = second.app.state.media_pool
        assert pool.load()["clips_asked"] == 1 and pool.load()["clips_rendered"] == 0
        assert second.app.state.media_cache.store_hits == 3


def test_without_the_store_another_process_draws_again(settings, gl, draws):
    only_memory = settings.model_copy(update={"media_cache_bytes": 0})
    with client_of(only_memory) as first:
        one, _ = twins_at_feedback(first)
        media(first, one["context"])
    with client_of(only_memory) as second:
        media(second, one["context"])
    assert draws == {"still": 4, "clip": 2}


class StuckClips:
    """A render pool whose clips never get a worker (a full queue): stills render as usual."""

    def __init__(self, cache) -> None:  # noqa: ANN001
        from app.render.pool import RenderPool

        self.released = asyncio.Event()
        pool = RenderPool(size=0, cache=cache, clip_backlog=1)

        async def never(key, args):  # noqa: ANN001
            await asyncio.wait_for(self.released.wait(), 60)  # fallback: fail, never hang
            return b"late"

        pool._render_clip = never
        self.pool = pool


def test_a_stuck_render_queue_gives_the_stills_within_the_bound_and_stores_the_step(
        settings, gl):
    from app.render.clip import clip_format

    bounded = settings.model_copy(update={"clip_wait_seconds": 0.05})
    with client_of(bounded) as client:
        stuck = StuckClips(client.app.state.media_cache)
        client.app.state.media_pool = stuck.pool
        one, two = twins_at_feedback(client)
        fmt = clip_format()
        for final in (one, two):  # the twin's request joins the first one's stuck render
            late = client.get(f"{final['context']['clip_url']}.{fmt}")
            assert late.status_code == 503 and "not ready" in late.json()["detail"]
        other = "webp" if fmt == "mp4" else "mp4"  # another clip: the backlog of 1 is full
        refused = client.get(f"{two['context']['clip_url']}.{other}")
        assert refused.status_code == 503 and "Too many" in refused.json()["detail"]
        for final in (one, two):
            for key in ("before_image_url", "after_image_url"):
                picture = client.get(final["context"][key])
                assert picture.status_code == 200 and picture.content[:2] == b"\xff\xd8"
        assert not stuck.released.is_set()  # all of it answered while the clip never rendered
        load = stuck.pool.load()
        assert (load["clips_late"], load["clips_refused"], load["clips_open"]) == (2, 1, 1)
        bot = Bot(np.random.default_rng(3))
        for final in (one, two):
            answered = submit(client, final["token"], final, bot.answer(final))
            assert answered.status_code == 200, answered.text
        with client.app.state.sessionmaker() as db:
            for final in (one, two):
                sid = db.scalar(select(StudySession.id)
                                .where(StudySession.token == final["token"]))
                steps = db.scalars(select(Step).where(Step.session_id == sid)).all()
                updates = db.scalars(select(LearnerUpdate)
                                     .where(LearnerUpdate.session_id == sid)).all()
                assert len(steps) == 1 and len(updates) == 1


def _server_process(root, kind: str):  # noqa: ANN001
    """A render pool on its own store instance of `root`, as another gunicorn worker has."""
    from app.render.cache import RenderCache
    from app.render.pool import RenderPool
    from app.render.store import MediaStore

    return RenderPool(size=0, cache=RenderCache(store=MediaStore(root)))


def _ask(pool, kind: str, highlight: tuple = ("human:x",)) -> bytes:  # noqa: ANN001
    """The still or the clip of one fixed step, asked of `pool` (in its own event loop)."""
    from app.domains import get_domain
    from app.render.clip import ClipStep

    dom = get_domain("block_sorting")
    state = dom.state_to_dict(dom.initial_state("1"))
    if kind == "still":
        return asyncio.run(pool.render("block_sorting", state, W, H, highlight, "jpeg"))
    after, blocked = dom.step_outcome(dom.initial_state("1"), "WAIT", "PICK pink_square mid")
    step = ClipStep.of({"state_before": state, "state_after": dom.state_to_dict(after),
                        "robot_action": "WAIT", "human_action": "PICK pink_square mid",
                        "robot_blocked": blocked})
    return asyncio.run(pool.clip("block_sorting", step, W, H, (), (), "mp4"))


@pytest.fixture
def slow_draws(monkeypatch):
    """Stills and clips "drawn" in 0.3 s each (no GL), counted, each draw's bytes its own."""
    import threading
    import time

    import app.render.pool

    counts = {"still": 0, "clip": 0}
    lock = threading.Lock()

    def drawn(kind: str) -> bytes:
        with lock:
            counts[kind] += 1
            n = counts[kind]
        time.sleep(0.3)
        return f"{kind} draw {n}".encode()

    monkeypatch.setattr(app.render.pool, "_variants_job",
                        lambda *args: [drawn("still") for _ in args[4]])
    monkeypatch.setattr(app.render.pool, "_clip_job", lambda *args: drawn("clip"))
    monkeypatch.setattr(app.render.pool, "_in_process", _in_a_thread)
    return counts


async def _in_a_thread(job):  # noqa: ANN001
    """The job in a thread of its own (this process's one render thread would queue the two
    "processes" one after the other: no overlap to test)."""
    return await asyncio.to_thread(job)


@pytest.mark.parametrize("kind", ["still", "clip"])
def test_two_processes_missing_one_key_draw_it_once(tmp_path, slow_draws, kind):
    """Two server processes (separate store instances on one directory, each its own event
    loop) miss the same key at once: one claims and draws it, the other waits for the stored
    entry; both answer the same bytes; no claim is left behind."""
    from concurrent.futures import ThreadPoolExecutor

    pools = [_server_process(tmp_path, kind) for _ in range(2)]
    with ThreadPoolExecutor(2) as threads:
        answers = list(threads.map(lambda pool: _ask(pool, kind), pools))
    assert slow_draws[kind] == 1 and answers[0] == answers[1] == f"{kind} draw 1".encode()
    assert sum(p.load()[f"{kind}s_rendered"] for p in pools) == 1
    assert not list(tmp_path.glob("*/.claim-*"))
    assert _ask(_server_process(tmp_path, kind), kind) == answers[0]  # a third: stored
    assert slow_draws[kind] == 1


def test_a_claim_that_is_not_kept_is_drawn_by_the_waiter(tmp_path, slow_draws):
    """A claim of a process that died (left behind) holds a waiter only `claim_wait` s, and a
    stale one none: the key is drawn and stored; a released claim lets the next one draw."""
    import os
    import time

    from app.render import frame_cache_key
    from app.render.store import MediaStore

    pool = _server_process(tmp_path, "still")
    pool.claim_wait = 0.2
    store = pool.cache.store
    from app.domains import get_domain

    dom = get_domain("block_sorting")
    key = frame_cache_key("block_sorting", dom.initial_state("1"), W, H, ("human:x",), "jpeg")
    other = MediaStore(tmp_path)
    assert other.claim(key) and not store.claim(key)  # the other process's, fresh
    began = time.monotonic()
    assert _ask(pool, "still") == b"still draw 1"
    assert 0.2 <= time.monotonic() - began < 5 and slow_draws["still"] == 1
    assert not store.claim(key)  # the other process's claim stays its own
    claim = next(tmp_path.glob("*/.claim-*"))
    os.utime(claim, (time.time() - 3600,) * 2)  # left by a process that died an hour ago
    assert store.claim(key)  # taken over
    store.release(key)
    assert not claim.exists() and store.get(key) == b"still draw 1"


def test_a_stored_picture_is_served_byte_identical_with_its_cache_headers(settings, gl, draws):
    """The GET of a stored picture answers the store's bytes, immutable, also from a process
    that never drew nor looked it up (its first GET of that token's picture)."""
    from app.render import as_state, frame_cache_key
    from app.study.images import read_image_state

    with client_of(settings) as first:
        one, _ = twins_at_feedback(first)
        url = one["context"]["after_image_url"]
        served = [first.get(url) for _ in range(2)]
        state = first.app.state
        domain, found, marks_ = read_image_state(state.engine, state.sessionmaker, one["token"],
                                                 url.rsplit("/", 1)[1].removesuffix(".jpg"))
        key = frame_cache_key(domain, as_state(domain, found), W, H, marks_, "jpeg", "table")
        stored = state.media_cache.store.path(key).read_bytes()
    assert [r.content for r in served] == [stored, stored] and draws["still"] == 1
    with client_of(settings) as second:
        again = second.get(url)
    assert again.content == stored and draws["still"] == 1
    for answer in (*served, again):
        assert answer.headers["cache-control"] == "private, max-age=86400, immutable"
        assert answer.headers["content-type"] == "image/jpeg"


def test_an_entry_stored_under_a_claim_never_released_is_served_at_once(tmp_path, slow_draws):
    """The drawer stored the entry and died before releasing its claim: the waiter serves the
    stored bytes as soon as they are there, without waiting out its bound or drawing."""
    import threading
    import time

    from app.domains import get_domain
    from app.render import frame_cache_key
    from app.render.store import MediaStore

    dom = get_domain("block_sorting")
    key = frame_cache_key("block_sorting", dom.initial_state("1"), W, H, ("human:y",), "jpeg")
    other = MediaStore(tmp_path)
    assert other.claim(key)
    threading.Timer(0.3, other.put, (key, b"drawn there")).start()
    pool = _server_process(tmp_path, "still")
    pool.claim_wait = 30.0
    began = time.monotonic()
    assert _ask(pool, "still", ("human:y",)) == b"drawn there"
    assert slow_draws["still"] == 0 and time.monotonic() - began < 10
