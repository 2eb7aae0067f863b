"""Scene layouts: every item somewhere sensible, and every body positioned exists in the model."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from app.domains import get_domain
from app.domains.common_scene import Look, anchors, scene_xml
from app.domains.paper import PAPER_DOMAINS as DOMAINS
from app.render.renderer import domain_items, scene_module

PLACES = {  # the named place bodies issue 3 asks for
    "sandwich": ("storage", "workspace", "sandwich", "robot_hand", "human_hand"),
    "pizza": ("storage", "workspace", "pizza", "robot_hand", "human_hand"),
    "block_sorting": ("left", "red", "mid", "green", "right", "robot_hand", "human_hand"),
}


def compiled(domain: str) -> mujoco.MjModel:
    scene = scene_module(domain)
    looks = {i: scene.look(i) for i in domain_items(domain)}
    return mujoco.MjModel.from_xml_string(scene_xml(scene.XML, looks))


def initial_states(domain: str):
    dom = get_domain(domain)
    return [dom.initial_state(w) for w in dom.initial_state_ids]


def walked_states(domain: str, steps: int = 8, seed: int = 0):
    """States reached by random feasible joint steps from each initial state."""
    dom = get_domain(domain)
    rng = np.random.default_rng(seed)
    for state in initial_states(domain):
        for _ in range(steps):
            robot = dom.feasible_actions(state, "robot")
            human = dom.feasible_actions(state, "human")
            state = dom.step(state, robot[rng.integers(len(robot))],
                             human[rng.integers(len(human))])
            yield state


@pytest.mark.parametrize("domain", DOMAINS)
def test_every_positioned_body_and_place_exists_in_the_compiled_model(domain):
    model = compiled(domain)
    bodies = {model.body(k).name for k in range(model.nbody)}
    scene = scene_module(domain)
    for state in [*initial_states(domain), *walked_states(domain)]:
        positioned = set(scene.layout(state))
        assert positioned <= bodies
        assert all(model.body_mocapid[model.body(i).id] >= 0 for i in positioned)
    assert set(PLACES[domain]) <= bodies
    sites = {model.site(k).name for k in range(model.nsite)}
    assert {f"label_{p}" for p in scene.PLACE_LABELS} <= sites


@pytest.mark.parametrize("domain", DOMAINS)
def test_every_item_of_a_state_gets_its_own_spot(domain):
    scene = scene_module(domain)
    for state in [*initial_states(domain), *walked_states(domain)]:
        placed = scene.layout(state)
        items = {i for _, here in state.locations for i in here}
        assert set(placed) == items
        spots = np.array([placed[i] for i in sorted(items)])
        gaps = np.linalg.norm(spots[:, None] - spots[None], axis=-1) + np.eye(len(spots))
        assert gaps.min() > 0.005, "two items drawn at the same place"
        assert scene.layout(state) == placed  # a pure function of the state


@pytest.mark.parametrize(("domain", "product"), [("sandwich", "sandwich"), ("pizza", "pizza")])
def test_product_items_sit_on_the_product_in_placement_order(domain, product):
    scene = scene_module(domain)
    state = initial_states(domain)[0]
    first, second = state.items("storage")[:2]
    state = state.move(first, product).move(second, product)
    placed = scene.layout(state)
    base = anchors(scene.XML)[f"{product}_base"]
    for item in (first, second):
        assert np.linalg.norm(np.subtract(placed[item][:2], base[:2])) < 0.13
        assert placed[item][2] > base[2]
    if domain == "sandwich":  # a pile: the later item lies on top of the earlier one
        assert placed[second][2] > placed[first][2]


@pytest.mark.parametrize("domain", DOMAINS)
def test_held_items_hang_under_the_agents_hand(domain):
    scene = scene_module(domain)
    state = initial_states(domain)[0]
    places = anchors(scene.XML)
    for hand in ("robot_hand", "human_hand"):
        item = next(i for _, here in state.locations for i in here)
        held = state.move(item, hand)
        x, y, z = scene.layout(held)[item]
        hx, hy, hz = places[f"{hand}_hold"]
        assert (x, y) == pytest.approx((hx, hy)) and hz - 0.15 < z < hz


def test_block_shapes_and_colours_differ():
    scene = scene_module("block_sorting")
    looks = [scene.look(b) for b in domain_items("block_sorting")]
    assert len({(lk.shape, lk.mesh) for lk in looks}) == 3
    assert len({lk.rgba for lk in looks}) == 3
    assert len(looks) == 9


def test_an_item_named_like_a_place_is_refused(tmp_path):
    scene = scene_module("sandwich")
    with pytest.raises(ValueError, match="clashes"):
        scene_xml(scene.XML, {"storage": Look("box", (0.01, 0.01, 0.01), (1, 1, 1, 1), "x")})


def test_the_platform_inserts_the_arm_rig_and_refuses_copies_of_it(tmp_path):
    from app.domains.common_scene import rigged
    from app.domains.rig import HOLD_SITES, POSITION_JOINTS

    model = compiled("sandwich")
    joints = {model.joint(k).name for k in range(model.njnt)}
    assert {j for names in POSITION_JOINTS.values() for j in names} <= joints
    assert "<body" not in scene_module("sandwich").XML.read_text().split("<rig", 1)[1]
    assert set(HOLD_SITES.values()) <= set(anchors(scene_module("pizza").XML))
    copied = tmp_path / "copied.xml"
    copied.write_text(scene_xml(scene_module("sandwich").XML, {}))  # rig bodies written out
    with pytest.raises(ValueError, match="defines the arm bodies itself"):
        rigged(copied)
    bare = tmp_path / "bare.xml"
    bare.write_text("<mujoco><worldbody/></mujoco>")
    with pytest.raises(ValueError, match="expected one <rig"):
        rigged(bare)
    far = tmp_path / "far.xml"
    far.write_text('<mujoco><worldbody><rig robot_base="0 0" robot_rest="3 0" human_base="1 0" '
                   'human_rest="0.5 0 0.3"/></worldbody></mujoco>')
    with pytest.raises(ValueError, match="out of the arm's reach"):
        rigged(far)


def test_a_scene_version_is_part_of_every_cache_key(monkeypatch):
    from app.render import frame_cache_key

    state = initial_states("sandwich")[0]
    key = frame_cache_key("sandwich", state, 64, 48, (), "png")
    monkeypatch.setattr(scene_module("sandwich"), "VERSION", "2")
    assert frame_cache_key("sandwich", state, 64, 48, (), "png") != key
