"""Rendered frames: right size, not blank, deterministic, showing what moved; cache and threads."""

from __future__ import annotations

import io
import threading

import numpy as np
import pytest
from PIL import Image

from app.domains import get_domain
from app.domains.paper import PAPER_DOMAINS as DOMAINS
from app.render import CACHE, render_jpeg, render_png

pytestmark = pytest.mark.usefixtures("gl", "fresh_cache")
W, H = 160, 120


def pixels(frame: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(frame)).convert("RGB"), dtype=np.int16)


def states(domain: str):
    dom = get_domain(domain)
    return [dom.initial_state(w) for w in dom.initial_state_ids]


@pytest.mark.parametrize("domain", DOMAINS)
def test_every_initial_state_renders_a_non_blank_frame_of_the_requested_size(domain):
    for k, state in enumerate(states(domain)):
        width, height = (W, H) if k else (200, 90)  # one odd aspect ratio per domain
        image = Image.open(io.BytesIO(render_png(domain, state, width, height)))
        assert image.format == "PNG" and image.size == (width, height)
        rgb = np.asarray(image.convert("RGB"), dtype=float)
        assert rgb.std() > 20 and len(np.unique(rgb.reshape(-1, 3), axis=0)) > 50


@pytest.mark.parametrize("domain", DOMAINS)
def test_moving_one_item_changes_the_image_where_it_was_and_where_it_went(domain):
    from app.render.overlay import item_box
    from app.render.renderer import render_frame

    dom = get_domain(domain)
    before = dom.initial_state(dom.initial_state_ids[0])
    item = next(i for _, here in before.locations for i in here)
    target = "human_hand" if domain == "block_sorting" else "workspace"
    after = before.move(item, target)
    a, b = pixels(render_png(domain, before, 320, 240)), pixels(render_png(domain, after, 320, 240))
    changed = np.abs(a - b).sum(axis=2) > 40
    for state in (before, after):
        left, top, right, bottom = (round(v) for v in item_box(render_frame(domain, state, 320,
                                                                            240), item))
        region = changed[max(top, 0):bottom + 1, max(left, 0):right + 1]
        assert region.mean() > 0.2, f"{item} region barely changed in {state.where(item)}"
    assert changed.mean() < 0.2  # and the rest of the picture stayed put


@pytest.mark.parametrize("domain", DOMAINS)
def test_the_same_state_renders_byte_identically(domain):
    state = states(domain)[-1]
    first = render_png(domain, state, W, H, ("robot:" + state.locations[0][1][0],))
    CACHE.clear()
    other = next(d for d in DOMAINS if d != domain)
    render_png(other, states(other)[0], W, H)  # another scene in the same GL context between
    again = render_png(domain, state, W, H, ("robot:" + state.locations[0][1][0],))
    assert again == first
    jpeg = render_jpeg(domain, state, W, H)
    CACHE.clear()
    assert render_jpeg(domain, state, W, H) == jpeg


def test_a_cache_hit_returns_identical_bytes_without_rendering(monkeypatch):
    state = states("sandwich")[0]
    first = render_jpeg("sandwich", state, W, H)
    monkeypatch.setattr("app.render.encode_frame", lambda *a: pytest.fail("rendered again"))
    hits = CACHE.hits
    assert render_jpeg("sandwich", get_domain("sandwich").state_to_dict(state), W, H) == first
    assert CACHE.hits == hits + 1


def test_highlight_and_format_are_part_of_the_picture():
    state = states("block_sorting")[0]
    item = state.items("left")[0]
    plain = render_png("block_sorting", state, W, H)
    assert render_png("block_sorting", state, W, H, (f"robot:{item}",)) != plain
    jpeg = render_jpeg("block_sorting", state, W, H)
    assert jpeg[:3] == b"\xff\xd8\xff" and Image.open(io.BytesIO(jpeg)).size == (W, H)
    assert np.abs(pixels(jpeg) - pixels(plain)).mean() < 12  # the same picture, lossy


def test_bad_requests_say_what_is_allowed():
    from app.render import render_image

    state = states("pizza")[0]
    with pytest.raises(ValueError, match="format 'gif'"):
        render_image("pizza", state, W, H, fmt="gif")
    with pytest.raises(ValueError, match="allowed up to"):
        render_png("pizza", state, 5000, 100)
    with pytest.raises(ValueError, match="unknown domain"):
        render_png("soup", state)


def test_each_thread_renders_with_its_own_context_to_the_same_bytes():
    from app.render import encode_frame

    state = states("sandwich")[1]
    here = encode_frame("sandwich", state, W, H, (), "png")
    there: list[bytes] = []
    thread = threading.Thread(target=lambda: there.append(
        encode_frame("sandwich", state, W, H, (), "png")))
    thread.start()
    thread.join(timeout=60)
    assert there == [here]


def test_renders_from_many_threads_share_one_render_thread():
    from concurrent.futures import ThreadPoolExecutor

    dom = get_domain("pizza")
    state = dom.initial_state("meat")
    want = render_png("pizza", state, W, H)
    CACHE.clear()
    with ThreadPoolExecutor(4) as threads:
        got = list(threads.map(lambda _: render_png("pizza", state, W, H), range(4)))
    assert got == [want] * 4
    assert [t.name for t in threading.enumerate()].count("render") == 1


@pytest.mark.parametrize("domain", DOMAINS)
def test_a_view_renders_only_its_rows_and_they_match_the_whole_frame(domain):
    """The table view goes through a slice of the camera's frustum: the same pixels as those
    rows of the whole frame (a handful of edge pixels may round the other way)."""
    from app.render import view_rows
    from app.render.renderer import render_frame

    state = states(domain)[0]
    width, height = 320, 240
    top, bottom = view_rows(domain, height, "table")
    whole = render_frame(domain, state, width, height)
    rows = render_frame(domain, state, width, height, (top, bottom))
    assert rows.rgb.shape == (bottom - top, width, 3)
    diff = np.abs(rows.rgb.astype(int) - whole.rgb[top:bottom]).sum(axis=2)
    assert (diff > 30).mean() < 1e-3
    item = next(iter(whole.positions))  # projections are in the view's own pixels
    assert np.allclose(rows.project(np.asarray(whole.positions[item][:3])),
                       whole.project(np.asarray(whole.positions[item][:3])) - (0, top))
    with pytest.raises(ValueError, match="rows"):
        render_frame(domain, state, width, height, (0, height + 2))
