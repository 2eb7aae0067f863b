"""A lab's plugin scene with what a box cannot hold gets whole renders (issue 26).

Stills and clip frames render only the boxes of what moved (app/render/renderer.py). That is
right only while nothing a moving body does shows outside its box: a shadow, a reflection, a
light following it, a visible site. Such a scene is rendered whole, exactly like `draw`.
"""

from __future__ import annotations

import numpy as np
import pytest

from app.render import renderer as renderer_module
from app.render import view_rows
from app.render.renderer import SceneRenderer, domain_items
from tests.render.test_stills import reached

pytestmark = pytest.mark.usefixtures("gl")
DOMAIN = "pizza"
SHADOW = [('shadowsize="0"', 'shadowsize="1024"'), ('castshadow="false"', 'castshadow="true"')]
MIRROR = [("<asset>", '<asset><material name="mirror" reflectance="0.6"/>'),
          ('name="floor"', 'name="floor" material="mirror"'),
          ('name="table"', 'name="table" material="mirror"')]


def aimed() -> list[tuple[str, str]]:
    """A spotlight in the world following the first item."""
    item = domain_items(DOMAIN)[0]
    return [("<worldbody>", f'<worldbody><light name="spot" mode="targetbody" target="{item}" '
                            'pos="0 -0.5 1.5" diffuse="0.3 0.3 0.3"/>')]


def renderer_with(monkeypatch, edits: list[tuple[str, str]]) -> SceneRenderer:
    """The pizza scene with `edits` made to its MJCF (a stand-in for a lab's own scene file)."""
    original = renderer_module.scene_xml

    def edited(path, looks):
        xml = original(path, looks)
        for old, new in edits:
            assert old in xml, old
            xml = xml.replace(old, new, 1)
        return xml

    monkeypatch.setattr(renderer_module, "scene_xml", edited)
    renderer = SceneRenderer(DOMAIN)
    monkeypatch.setattr(renderer_module, "scene_xml", original)
    return renderer


def counting(monkeypatch) -> list:
    """Record every box `_pixels` renders."""
    drawn: list = []
    pixels = SceneRenderer._pixels
    monkeypatch.setattr(SceneRenderer, "_pixels", lambda self, w, h, box: drawn.append(box)
                        or pixels(self, w, h, box))
    return drawn


def test_shadows_and_reflections_are_not_drawn_so_boxes_suffice_with_them(monkeypatch):
    plain = SceneRenderer(DOMAIN)
    both = renderer_with(monkeypatch, SHADOW + MIRROR)
    try:
        assert plain.boxes_suffice and both.boxes_suffice
        rows = view_rows(DOMAIN, 480, "table")
        for state, _ in reached(DOMAIN, 3):
            expected = plain.draw(plain.pose(state), 640, 480, rows).rgb
            assert np.array_equal(both.draw(both.pose(state), 640, 480, rows).rgb, expected)
    finally:
        plain.context.free()
        both.context.free()


@pytest.mark.parametrize("leak", ["shadow", "reflection", "aimed light"])
def test_a_scene_whose_moving_bodies_show_outside_their_boxes_is_rendered_whole(monkeypatch,
                                                                                  leak):
    if leak == "shadow":
        monkeypatch.setattr(renderer_module, "SHADOWS", True)
    if leak == "reflection":
        monkeypatch.setattr(renderer_module, "REFLECTIONS", True)
    edits = {"shadow": SHADOW, "reflection": MIRROR, "aimed light": aimed()}[leak]
    renderer = renderer_with(monkeypatch, edits)
    try:
        assert not renderer.boxes_suffice
        rows = view_rows(DOMAIN, 480, "table")
        states = [state for state, _ in reached(DOMAIN, 2)]
        drawn = counting(monkeypatch)
        for state in states:
            still = renderer.render(state, 640, 480, rows).rgb
            assert np.array_equal(still, renderer.draw(renderer.pose(state), 640, 480, rows).rgb)
        assert set(drawn) == {(0, rows[0], 640, rows[1])}
        drawn.clear()
        qpos = renderer.rest_qpos(states[0])
        positions = renderer.scene.layout(states[0])
        geoms = renderer.moving_geoms(positions)
        first = renderer.render_moving(positions, qpos, 640, 480, rows, geoms)
        renderer.render_moving(positions, qpos, 640, 480, rows, geoms, previous=first)
        assert drawn == [(0, rows[0], 640, rows[1])] * 2
    finally:
        renderer.context.free()


def test_the_shipped_scenes_render_by_boxes():
    from app.domains import domain_ids

    for domain in domain_ids("scene"):
        assert renderer_module.scene_renderer(domain).boxes_suffice, domain
