"""Cheaper stills (issue 26), the same pictures: a still renders only the boxes around what
differs from the scene's empty background, and a state's overlays share their layout.

The background way equals the whole render but for a few edge pixels rounded the other way
(each box goes through its slice of the frustum); the shared layout is pixel-identical to
drawing each overlay from scratch.
"""

from __future__ import annotations

import numpy as np
import pytest

from app.domains import domain_ids, get_domain
from app.domains.common_scene import REACH_MARK
from app.domains.paper import PAPER_DOMAINS
from app.render import scene_module, view_rows
from app.render.overlay import draw_overlay, draw_overlays
from app.render.renderer import BACKGROUNDS, merged_boxes, render_frame, scene_renderer
from app.study.images import marks
from tests.render.test_labels import random_joint_step

pytestmark = pytest.mark.usefixtures("gl")
DOMAINS = sorted(set(PAPER_DOMAINS) | set(domain_ids("scene")))
SIZES = [(1280, 960, "table"), (320, 240, "full")]


def reached(domain: str, count: int, seed: int = 26) -> list[tuple]:
    """(state, highlight of its last step) after seeded random steps, the robot holding
    something in some (its fingers then close: an arm posed otherwise than the background)."""
    dom = get_domain(domain)
    rng = np.random.default_rng(seed)
    found = []
    for k in range(count):
        state = dom.initial_state(dom.initial_state_ids[k % len(dom.initial_state_ids)])
        before, step = state, None
        for _ in range(int(rng.integers(1, 8))):
            before = state
            state, step = random_joint_step(dom, state, rng)
        found.append((state, marks(domain, dom.state_to_dict(before), step)))
    return found


@pytest.mark.parametrize("domain", DOMAINS)
def test_a_still_over_the_background_equals_the_whole_render_but_for_edge_pixels(domain):
    renderer = scene_renderer(domain)
    states = reached(domain, 8)
    hand = renderer.hands["robot"]
    assert any(state.items(hand) for state, _ in states)  # the fingers-closed case is in
    for width, height, view in SIZES:
        rows = view_rows(domain, height, view)
        for state, _ in states:
            whole = renderer.draw(renderer.pose(state), width, height, rows).rgb
            still = render_frame(domain, state, width, height, rows).rgb
            assert still.shape == whole.shape
            differ = (still != whole).any(axis=2)
            assert differ.sum() <= 30, (state.locations, differ.sum())
            assert np.abs(still.astype(int) - whole).mean() < 0.01


def test_the_still_does_not_depend_on_what_was_rendered_before():
    renderer = scene_renderer("sandwich")
    (a, _), (b, _) = reached("sandwich", 2, seed=3)
    rows = view_rows("sandwich", 960, "table")
    first = render_frame("sandwich", a, 1280, 960, rows).rgb
    renderer._backgrounds.clear()
    render_frame("sandwich", b, 1280, 960, rows)  # the background made for another state
    for width, height in [(200, 150), (160, 120), (320, 240), (640, 480), (300, 200)]:
        render_frame("sandwich", b, width, height)  # past the bound: the first one evicted
    assert len(renderer._backgrounds) == BACKGROUNDS
    assert np.array_equal(render_frame("sandwich", a, 1280, 960, rows).rgb, first)


def test_only_what_differs_from_the_background_is_rendered_again(monkeypatch):
    from app.render.renderer import SceneRenderer

    renderer = scene_renderer("block_sorting")
    state = reached("block_sorting", 1)[0][0]
    rows = view_rows("block_sorting", 960, "table")
    render_frame("block_sorting", state, 1280, 960, rows)
    drawn = []
    pixels = SceneRenderer._pixels
    monkeypatch.setattr(SceneRenderer, "_pixels", lambda self, w, h, box: drawn.append(box)
                        or pixels(self, w, h, box))
    frame = render_frame("block_sorting", state, 1280, 960, rows)
    area = sum((x1 - x0) * (y1 - y0) for x0, y0, x1, y1 in drawn)
    assert drawn and area < 0.5 * frame.rgb.shape[0] * frame.rgb.shape[1]
    for item in frame.positions:  # every item lies inside a box rendered again
        from app.render.overlay import item_box

        left, top, right, bottom = item_box(frame, item)
        top, bottom = top + rows[0], bottom + rows[0]
        assert any(x0 <= left + 1 and right - 1 <= x1 and y0 <= top + 1 and bottom - 1 <= y1
                   for x0, y0, x1, y1 in drawn), item
    assert renderer is scene_renderer("block_sorting")


def test_near_boxes_merge_far_ones_stay_apart_in_any_order():
    near = [(0, 0, 10, 10), (12, 0, 20, 10)]  # 20 pixels more as one box
    far = [(500, 500, 510, 510)]
    assert merged_boxes(near + far, 1000) == [(0, 0, 20, 10), (500, 500, 510, 510)]
    assert merged_boxes(far + near[::-1], 1000) == merged_boxes(near + far, 1000)
    assert merged_boxes(near + far, 10) == sorted(near + far)
    assert merged_boxes(near + far, 10**9) == [(0, 0, 510, 510)]
    assert merged_boxes([], 1000) == []


@pytest.mark.parametrize("domain", DOMAINS)
def test_overlays_laid_out_once_equal_overlays_drawn_from_scratch(domain):
    scene = scene_module(domain)
    for width, height, view in SIZES:
        rows = view_rows(domain, height, view)
        for state, highlight in reached(domain, 6, seed=5):
            frame = render_frame(domain, state, width, height, rows)
            variants = (highlight, (), (REACH_MARK,), highlight)
            shared = draw_overlays(frame, scene, state, variants)
            assert len(shared) == len(variants)
            for image, h in zip(shared, variants, strict=True):
                assert np.array_equal(np.asarray(image), np.asarray(draw_overlay(frame, scene,
                                                                                 state, h)))
            assert not np.array_equal(np.asarray(shared[0]), np.asarray(shared[1])) or not (
                highlight)


def test_the_legend_is_drawn_again_when_the_pixels_under_it_differ_else_pasted():
    from dataclasses import replace

    from PIL import Image, ImageDraw

    from app.render import overlay

    scene = scene_module("block_sorting")
    state, highlight = reached("block_sorting", 1, seed=9)[0]
    frame = render_frame("block_sorting", state, 1280, 960, view_rows("block_sorting", 960,
                                                                      "table"))
    overlay._LEGENDS.clear()
    fresh = np.asarray(draw_overlay(frame, scene, state, highlight))
    assert overlay._LEGENDS  # kept, and pasted the next time: the same picture
    assert np.array_equal(np.asarray(draw_overlay(frame, scene, state, highlight)), fresh)
    rgb = frame.rgb.copy()
    rgb[-60:] = (10, 200, 30)  # something else under the legend: drawn on it, not pasted
    other = replace(frame, rgb=rgb)
    pasted = np.asarray(draw_overlay(other, scene, state, highlight))
    overlay._LEGENDS.clear()
    assert np.array_equal(pasted, np.asarray(draw_overlay(other, scene, state, highlight)))
    assert not np.array_equal(pasted, fresh)
    # the legend changes no pixel outside the region compared and pasted
    image = Image.new("RGB", (1280, 738), (90, 60, 30))
    size, text_size = (image.height, image.width), overlay.label_sizes(960)[1]
    box = overlay._legend_box(scene.LEGEND, size, text_size)
    overlay._draw_legend(ImageDraw.Draw(image, "RGBA"), scene.LEGEND, box, text_size)
    changed = (np.asarray(image) != (90, 60, 30)).any(axis=2)
    left, top, right, bottom = overlay._legend_region(box, size)
    assert changed.any() and not changed[:top].any() and not changed[bottom:].any()
    assert not changed[:, :left].any() and not changed[:, right:].any()


def test_a_light_posed_otherwise_than_in_the_background_renders_the_whole_still(monkeypatch):
    from dataclasses import replace

    from app.render.renderer import SceneRenderer

    renderer = scene_renderer("pizza")
    state = reached("pizza", 1)[0][0]
    rows = view_rows("pizza", 480, "table")
    render_frame("pizza", state, 640, 480, rows)
    key = (640, 480, *rows)
    background = renderer._backgrounds[key]
    shifted = background.view.copy()
    shifted[0] += 0.5  # as if the first light followed a body that moved
    monkeypatch.setitem(renderer._backgrounds, key, replace(background, view=shifted))
    drawn = []
    pixels = SceneRenderer._pixels
    monkeypatch.setattr(SceneRenderer, "_pixels", lambda self, w, h, box: drawn.append(box)
                        or pixels(self, w, h, box))
    whole = render_frame("pizza", state, 640, 480, rows).rgb
    assert drawn == [(0, rows[0], 640, rows[1])]
    assert np.array_equal(whole, renderer.draw(renderer.pose(state), 640, 480, rows).rgb)
