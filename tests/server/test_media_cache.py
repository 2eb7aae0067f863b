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
