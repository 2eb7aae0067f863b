"""Served motion clips: the feedback page's clip of a step belongs to its session, starts on the
Before picture and ends on the After picture, also in the blocked case; `motion = false`."""

from __future__ import annotations

import io

import numpy as np
import pytest
from PIL import Image

from tests.bots import Bot, run_session, start, submit

W, H = 160, 120


@pytest.fixture
def small_client(tmp_path, _migrated_templates):
    """The app on a SQLite copy with small pictures (clips render in-process on request)."""
    import shutil

    from app.main import create_app
    from tests.conftest import TestClient, make_settings

    path = tmp_path / "implied.sqlite"
    shutil.copyfile(_migrated_templates["sqlite"], path)
    settings = make_settings(f"sqlite:///{path}", tmp_path, render_width=W, render_height=H)
    with TestClient(create_app(settings)) as client:
        yield client


@pytest.fixture
def gl():
    from app.render.probe import render_status

    if render_status() != "ok":
        pytest.skip(f"no GL backend: {render_status()}")


def picture(client, url: str) -> np.ndarray:
    response = client.get(url)
    assert response.status_code == 200, response.text
    return np.asarray(Image.open(io.BytesIO(response.content)).convert("RGB"), dtype=int)


def clip_frames(client, ctx) -> list[np.ndarray]:
    from app.render.clip import clip_format, decode_frames

    response = client.get(f"{ctx['clip_url']}.{clip_format()}")
    assert response.status_code == 200, response.text
    assert response.headers["content-type"] in ("video/mp4", "image/webp")
    return [f.astype(int) for f in decode_frames(response.content)]


def close(a: np.ndarray, b: np.ndarray) -> bool:
    return float(np.abs(a - b).mean()) < 8  # JPEG stills against yuv420p frames at 160x120


def test_the_feedback_clip_runs_from_the_before_to_the_after_picture(small_client, gl):
    record = run_session(small_client, "test_a", Bot(np.random.default_rng(3)),
                         stop_at="feedback")
    ctx = record.final["context"]
    assert ctx["clip_url"].startswith(f"/s/{record.token}/clip/")
    frames = clip_frames(small_client, ctx)
    assert 15 <= len(frames) <= 31  # 1.5-2.5 s at 12 fps
    assert close(frames[0], picture(small_client, ctx["before_image_url"]))
    assert close(frames[-1], picture(small_client, ctx["after_image_url"]))
    gl_info = small_client.get("/healthz").json()["gl"]  # this process has rendered now
    assert gl_info["renderer"] and isinstance(gl_info["gpu"], bool)
    other, _ = start(small_client, "test_a")
    assert small_client.get(ctx["clip_url"].replace(record.token, other) + ".mp4"
                            ).status_code == 404
    ref = ctx["clip_url"].rsplit("/", 1)[1]
    episode = ref.split("t")[0]
    assert small_client.get(f"/s/{record.token}/clip/{episode}t0.mp4").status_code == 404
    assert small_client.get(f"/s/{record.token}/clip/{ref}.gif").status_code in (404, 422)
    html = small_client.get(f"/s/{record.token}").text
    assert "<video" in html and "data-clip" in html
    assert f'poster="{ctx["before_image_url"]}"' in html


def test_the_served_clip_is_made_at_clip_size_and_matches_the_stills_made_at_that_size(
        small_client, gl, monkeypatch):
    """Clips are capped at CLIP_SIZE (the browser scales them to the picture's box): their
    first and last frames are the Before and After stills rendered at the clip's size."""
    from app.render import render_png, view_rows
    from app.render.clip import clip_size
    from app.study.images import clip_step

    monkeypatch.setattr("app.render.clip.CLIP_SIZE", (120, 90))
    assert clip_size(W, H) == (120, 90) and clip_size(1280, 960) == (120, 90)
    record = run_session(small_client, "test_a", Bot(np.random.default_rng(6)),
                         stop_at="feedback")
    ctx = record.final["context"]
    with small_client.app.state.sessionmaker() as db:
        domain, step, before, after = clip_step(db, record.token, ctx["clip_url"].rsplit("/")[-1])
    frames = clip_frames(small_client, ctx)
    top, bottom = view_rows(domain, 90, "table")
    assert frames[0].shape == (bottom - top, 120, 3)
    for frame, state, tags in ((frames[0], "state_before", before),
                               (frames[-1], "state_after", after)):
        want = np.asarray(Image.open(io.BytesIO(render_png(domain, step[state], 120, 90, tags,
                                                           "table"))).convert("RGB"), dtype=int)
        assert close(frame, want)


def test_clip_size_keeps_the_shape_and_even_sides():
    from app.render.clip import clip_size

    assert clip_size(1280, 960) == (640, 480)
    assert clip_size(320, 240) == (320, 240)  # never enlarged
    assert clip_size(1000, 500) == (640, 320)
    assert all(v % 2 == 0 for v in clip_size(1279, 957))


def test_the_blocked_clip_ends_on_the_state_the_flow_stored(small_client, gl, monkeypatch):
    """The robot reaches for the block the human takes: it withdraws; the clip's last frame is
    the picture of the stored state (which the After picture and the next step show)."""
    from app.study import beliefs

    def same_as_human(dom, state, *args, **kwargs):
        humans = [a.key for a in dom.feasible_actions(state, "human")]
        keys = [a.key for a in dom.feasible_actions(state, "robot")]
        wanted = next((k for k in humans if k.startswith("PICK") and k in keys), keys[-1])
        return {"key": wanted, "keys": keys, "probs": [1.0 / len(keys)] * len(keys)}

    monkeypatch.setattr(beliefs, "robot_choice", same_as_human)
    bot = Bot(np.random.default_rng(5))
    token, page = start(small_client, "test_a")
    for _ in range(400):
        if page["kind"] == "action" and page["context"]["domain"] == "block_sorting":
            picks = [a["key"] for a in page["context"]["human_actions"]
                     if a["key"].startswith("PICK") and a["key"].endswith(" mid")]
            if picks:
                page = submit(small_client, token, page, {"action": picks[0]}).json()
                break
        page = submit(small_client, token, page, bot.answer(page)).json()
    ctx = page["context"]
    assert page["kind"] == "feedback" and ctx["robot_blocked"]
    frames = clip_frames(small_client, ctx)
    after = picture(small_client, ctx["after_image_url"])
    assert close(frames[-1], after) and not close(frames[len(frames) // 2], after)
    page = submit(small_client, token, page, bot.answer(page)).json()  # the step is stored
    assert page["kind"] in ("action", "feedback", "condition_intro", "preference",
                            "post_study", "comparison", "complete", "instructions")
    stored = clip_frames(small_client, ctx)  # the same clip from the stored Step row
    assert len(stored) == len(frames) and close(stored[-1], after)


def test_a_clip_that_cannot_render_is_a_503_the_page_hides(small_client, monkeypatch):
    def broken(*args, **kwargs):
        raise RuntimeError("no GL context")

    from app.render.cache import RenderCache
    from app.web.images import media_pool

    monkeypatch.setattr("app.render.pool._clip_job", broken)
    # an empty cache: another test in this process may have rendered the same (seeded) step
    monkeypatch.setattr(media_pool(small_client.app), "cache", RenderCache())
    record = run_session(small_client, "test_a", Bot(np.random.default_rng(4)),
                         stop_at="feedback")
    response = small_client.get(record.final["context"]["clip_url"] + ".mp4")
    assert response.status_code == 503
    assert "cannot be shown" in response.json()["detail"]
    assert response.json()["retry"] is False and "Retry-After" not in response.headers


def test_motion_false_in_the_study_file_keeps_the_stills(tmp_path, _migrated_templates):
    import shutil

    from app.main import create_app
    from app.study.config import load_study_file
    from tests.conftest import SERVER_STUDIES, TestClient, make_settings

    text = (SERVER_STUDIES / "test_a.toml").read_text()
    assert load_study_file(SERVER_STUDIES / "test_a.toml")[0].motion is True  # the default
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("feedback_optional = false",
                                'feedback_optional = false\nmotion = "sometimes"'))
    with pytest.raises(ValueError, match="motion"):
        load_study_file(bad)
    still = tmp_path / "still.toml"
    still.write_text(text.replace("feedback_optional = false",
                                  "feedback_optional = false\nmotion = false"))
    assert load_study_file(still)[0].motion is False
    path = tmp_path / "implied.sqlite"
    shutil.copyfile(_migrated_templates["sqlite"], path)
    settings = make_settings(f"sqlite:///{path}", tmp_path, studies=[still])
    with TestClient(create_app(settings)) as client:
        record = run_session(client, "test_a", Bot(np.random.default_rng(3)),
                             stop_at="feedback")
        assert record.final["context"]["clip_url"] is None
        html = client.get(f"/s/{record.token}").text
        assert "<video" not in html and record.final["context"]["after_image_url"] in html


@pytest.mark.parametrize("late", [True, False])
def test_a_busy_or_late_clip_is_a_503_that_says_ask_again(small_client, monkeypatch, late):
    from app.render.pool import ClipBusy, ClipLate

    async def busy(*args, **kwargs):
        raise (ClipLate if late else ClipBusy)("busy")

    monkeypatch.setattr("app.web.images.clip_bytes", busy)
    record = run_session(small_client, "test_a", Bot(np.random.default_rng(4)),
                         stop_at="feedback")
    response = small_client.get(record.final["context"]["clip_url"] + ".mp4")
    assert response.status_code == 503
    assert response.json()["retry"] is True  # static/clip.js asks again: the clip renders on
    assert int(response.headers["Retry-After"]) > 0
    assert ("not ready" if late else "Too many") in response.json()["detail"]
