"""Motion clips: every action kind of every domain starts on the Before still, ends on the After
still, moves items towards their targets, passes no item through another body; MP4 and WebP."""

from __future__ import annotations

import io
from functools import cache

import numpy as np
import pytest
from PIL import Image

from app.domains import get_domain
from app.domains.paper import PAPER_DOMAINS as DOMAINS
from app.render import render_png
from app.render.clip import (
    ClipStep,
    clip_frames,
    decode_frames,
    encode_clip,
    encode_mp4,
    encode_webp,
    h264_available,
)

pytestmark = pytest.mark.usefixtures("gl", "fresh_cache")
W, H = 160, 120
TEST_FPS = 4  # few frames: the first and last are what the stills are compared with
KINDS = ("robot_pick", "robot_put", "human_pick", "human_put", "wait", "blocked")
CASES = [(d, k) for d in DOMAINS for k in KINDS]


def kind_of_step(dom, state, robot: str, human: str) -> set[str]:
    """The action kinds a joint step shows (a step can show several)."""
    after, blocked = dom.step_outcome(state, robot, human)
    kinds = set()
    if blocked:
        kinds.add("blocked")
    for agent in ("robot", "human"):
        hand = f"{agent}_hand"
        if set(after.items(hand)) - set(state.items(hand)):
            kinds.add(f"{agent}_pick")
        elif set(state.items(hand)) - set(after.items(hand)):
            kinds.add(f"{agent}_put")
    if robot == human == "WAIT":
        kinds.add("wait")
    return kinds


@cache
def example(domain: str, kind: str) -> tuple[ClipStep, tuple[str, ...]]:
    """The first step of seeded random play that shows `kind`, and the After still's tags."""
    from app.study.images import marks

    dom = get_domain(domain)
    rng = np.random.default_rng(7)
    for episode in range(40):
        state = dom.initial_state(dom.initial_state_ids[episode % len(dom.initial_state_ids)])
        for _ in range(12):
            robots = [a.key for a in dom.feasible_actions(state, "robot")]
            humans = [a.key for a in dom.feasible_actions(state, "human")]
            played = (robots[rng.integers(len(robots))], humans[rng.integers(len(humans))])
            pairs = {"wait": [("WAIT", "WAIT")],
                     "blocked": [(r, h) for r in robots for h in humans]}.get(kind, [played])
            for robot, human in pairs:
                if kind in kind_of_step(dom, state, robot, human):
                    after, blocked = dom.step_outcome(state, robot, human)
                    data = {"state_before": dom.state_to_dict(state),
                            "state_after": dom.state_to_dict(after), "robot_action": robot,
                            "human_action": human, "robot_blocked": blocked}
                    step = ClipStep.of(data)
                    return step, marks(domain, step.before, data)
            state = dom.step(state, *played)
    raise AssertionError(f"no {kind} step found in {domain}")


def still(domain: str, state: dict, highlight=()) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(render_png(domain, state, W, H, highlight)))
                      .convert("RGB"))


@pytest.mark.parametrize(("domain", "kind"), CASES)
def test_the_clip_starts_on_the_before_still_and_ends_on_the_after_still(domain, kind):
    step, tags = example(domain, kind)
    frames = clip_frames(domain, step, W, H, TEST_FPS, (), tags)
    assert 6 <= len(frames) <= 11  # 1.5-2.5 s at 4 fps
    assert np.array_equal(np.asarray(frames[0]), still(domain, step.before))
    assert np.array_equal(np.asarray(frames[-1]), still(domain, step.after, tags))
    middle = np.asarray(frames[len(frames) // 2], dtype=int)
    assert np.abs(middle - np.asarray(frames[0], dtype=int)).sum(axis=2).max() > 60 or (
        kind == "wait" and not tags)  # something moves (the arms) unless both wait


@pytest.mark.parametrize(("domain", "kind"), CASES)
def test_moved_items_move_monotonically_towards_their_targets(domain, kind):
    from app.render.motion import FPS

    step, _ = example(domain, kind)
    plan, poses = _poses(domain, step)
    moving = [h.item for h in plan.hands.values() if h.item] + [s.item for s in plan.settling]
    for item in moving:
        target = np.asarray(plan.after[item][:2])
        gaps = [np.linalg.norm(np.asarray(pos[item][:2]) - target) for _, _, pos in poses]
        assert all(b <= a + 1e-9 for a, b in zip(gaps, gaps[1:], strict=False)), item
        assert gaps[-1] < 1e-9
        if plan.before[item] != plan.after[item] and kind != "blocked":
            assert gaps[0] > 0.02
    assert 1.5 <= plan.duration <= 2.5 and len(plan.times(FPS)) >= 18


@pytest.mark.parametrize(("domain", "kind"), CASES)
def test_no_item_passes_through_another_body(domain, kind):
    """Signed geom distances (mj_geomDistance) stay above -1 mm along the clip, except the
    carried item against its carrier's hand and overlaps the still layouts already have."""
    import mujoco

    step, _ = example(domain, kind)
    plan, poses = _poses(domain, step)
    ik = _ik(domain)
    model, data = ik.model, mujoco.MjData(ik.model)
    items = {name: model.geom(name).id for name in plan.before}
    carriers = {h.item: h.agent for h in plan.hands.values() if h.item}

    def overlaps(q, positions) -> set[tuple[str, str]]:
        for name in items:
            data.mocap_pos[model.body_mocapid[model.body(name).id]] = positions[name]
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        found = set()
        for name, g in items.items():
            for other in range(model.ngeom):
                if model.geom_bodyid[other] == model.geom_bodyid[g]:
                    continue
                if mujoco.mj_geomDistance(model, data, g, other, 0.01, None) < -0.001:
                    found.add((name, model.geom(other).name))
        return found

    seen = [overlaps(q, positions) for _, q, positions in poses]
    allowed = seen[0] | seen[-1]  # the layouts' own overlaps (toppings on a pizza ring)
    for (t, _, _), found in zip(poses, seen, strict=True):
        bad = {(a, b) for a, b in found - allowed
               if not (a in carriers and b.startswith(carriers[a]))}
        assert not bad, f"t={t:.2f}: {sorted(bad)}"


@cache
def _ik(domain: str):
    import mujoco

    from app.domains.common_scene import scene_xml
    from app.render.motion import ArmIK
    from app.render.renderer import domain_items, scene_module

    scene = scene_module(domain)
    looks = {i: scene.look(i) for i in domain_items(domain)}
    return ArmIK(mujoco.MjModel.from_xml_string(scene_xml(scene.XML, looks)))


def _poses(domain: str, step: ClipStep, samples: int = 24):
    """(plan, [(t, qpos, positions)]) at the clip's 12 fps frame times or `samples` times."""
    from app.render.motion import FPS, plan_step, rest_slide
    from app.render.renderer import domain_items, scene_module

    scene = scene_module(domain)
    looks = {i: scene.look(i) for i in domain_items(domain)}
    before, after = step.states(domain)
    plan = plan_step(scene, looks, before, after, step.robot_action, step.human_action,
                     step.robot_blocked)
    ik = _ik(domain)
    q = ik.rest_qpos(rest_slide(before, looks))
    times = sorted(set(plan.times(FPS)) | set(np.linspace(0, plan.duration, samples)))
    poses = []
    for t in times:
        q, holds = ik.pose(q, plan, t)
        poses.append((t, q.copy(), plan.positions(t, holds)))
    return plan, poses


@pytest.mark.skipif(not h264_available(), reason="PyAV without an H.264 encoder")
def test_the_mp4_decodes_to_the_stills_and_is_byte_identical_when_made_again():
    step, tags = example("sandwich", "robot_pick")
    clip = encode_clip("sandwich", step, W, H, TEST_FPS, (), tags, "mp4")
    assert clip[4:8] == b"ftyp"
    frames = decode_frames(clip)
    assert len(frames) == len(clip_frames("sandwich", step, W, H, TEST_FPS, (), tags))
    before, after = still("sandwich", step.before), still("sandwich", step.after, tags)
    changed = np.abs(before.astype(int) - after).sum(axis=2) > 60  # where the step shows
    for got, want, other in ((frames[0], before, after), (frames[-1], after, before)):
        error = np.abs(got.astype(int) - want)
        assert error.mean() < 8  # yuv420p at 160x120 blurs the labels a little
        assert error[changed].mean() < np.abs(got.astype(int) - other)[changed].mean() / 3
    render_png("pizza", get_domain("pizza").initial_state("combo"), W, H)  # another scene
    assert encode_clip("sandwich", step, W, H, TEST_FPS, (), tags, "mp4") == clip


def test_the_webp_fallback_holds_the_same_frames():
    step, tags = example("block_sorting", "human_put")
    images = clip_frames("block_sorting", step, W, H, TEST_FPS, (), tags)
    frames = decode_frames(encode_webp(images, TEST_FPS))
    assert len(frames) == len(images)
    assert np.abs(frames[-1].astype(int) - np.asarray(images[-1])).mean() < 8
    with pytest.raises(ValueError, match="even"):
        encode_mp4([Image.new("RGB", (161, 120))], TEST_FPS)


def test_an_unreachable_target_is_an_error_not_a_wrong_picture():
    ik = _ik("sandwich")
    with pytest.raises(ValueError, match="cannot reach"):
        ik.solve(ik.rest_qpos(0.0), {"robot": np.array([3.0, 3.0, 0.1])})


@pytest.mark.parametrize("domain", DOMAINS)
def test_frames_redrawn_in_boxes_equal_frames_drawn_whole(domain, monkeypatch):
    from app.render.renderer import SceneRenderer

    step, tags = example(domain, "robot_pick")
    boxed = clip_frames(domain, step, 320, 240, 12, (), tags, view="table")
    whole_render = SceneRenderer.render_moving
    monkeypatch.setattr(SceneRenderer, "render_moving",
                        lambda self, *args: whole_render(self, *args[:6], None))
    whole = clip_frames(domain, step, 320, 240, 12, (), tags, view="table")
    assert len(boxed) == len(whole) > 18
    for a, b in zip(boxed, whole, strict=True):  # but for a few edge pixels rounded otherwise
        differ = (np.asarray(a) != np.asarray(b)).any(axis=2)
        assert differ.sum() <= 20, differ.sum()
    assert np.array_equal(np.asarray(boxed[-1]), np.asarray(whole[-1]))


@pytest.mark.parametrize("kind", ["robot_pick", "human_put", "blocked"])
def test_the_plan_reads_the_hands_from_the_domain_not_their_names(kind):
    """Hands called 'gripper' / 'palm' (rules.hands): the same plan as the default names."""
    from types import SimpleNamespace

    from app.domains.base import State
    from app.render.motion import plan_step, rest_slide
    from app.render.renderer import domain_items, scene_module

    domain = "block_sorting"
    names = {"robot_hand": "gripper", "human_hand": "palm"}
    back = {v: k for k, v in names.items()}

    def renamed(state, table):
        return State(tuple((table.get(loc, loc), items) for loc, items in state.locations),
                     state.recipe, state.name)

    step, _ = example(domain, kind)
    real = scene_module(domain)
    scene = SimpleNamespace(XML=real.XML, layout=lambda s: real.layout(renamed(s, back)))
    looks = {i: real.look(i) for i in domain_items(domain)}
    before, after = step.states(domain)
    plain = plan_step(real, looks, before, after, step.robot_action, step.human_action,
                      step.robot_blocked)
    named = plan_step(scene, looks, renamed(before, names), renamed(after, names),
                      step.robot_action, step.human_action, step.robot_blocked,
                      {"robot": "gripper", "human": "palm"})
    assert named.duration == plain.duration
    assert {a: (h.kind, h.item) for a, h in named.hands.items()} == \
        {a: (h.kind, h.item) for a, h in plain.hands.items()}
    assert rest_slide(renamed(before, names), looks, "gripper") == rest_slide(before, looks)
