"""Checks of the scene layer (``--render``) and of the motion clips (``--clips``); needs MuJoCo."""

from __future__ import annotations

import io
from collections.abc import Iterator

import numpy as np

from app.conformance.report import SKIP, Finding
from app.conformance.rules import Rollout, _finding, show
from app.domains.base import State, hands_of
from app.domains.plugin import DomainPlugin
from app.render.motion import FPS, plan_step, rest_slide

__all__ = ["check_motion", "check_scene"]

W, H = 160, 120
MAX_ITEMS = 12  # items whose move is checked for a visible change


def _rgb(png: bytes) -> np.ndarray:
    # deferred: loads PIL
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)


def _still(domain: str, state: State, highlight: tuple[str, ...] = ()) -> np.ndarray:
    """A picture of `state` rendered now (not from the cache), as RGB integers."""
    # deferred: loads OpenGL, mujoco; looked up when called (tests replace it)
    from app.render import encode_frame
    from app.render.renderer import in_render_thread

    return _rgb(in_render_thread(lambda: encode_frame(domain, state, W, H, highlight, "png")))


def _moves(runs: list[Rollout]) -> dict[str, tuple[State, State]]:
    """For each item, the first step of the rollouts that moved it: (before, after)."""
    found: dict[str, tuple[State, State]] = {}
    for run in runs:
        for (a, _, _), (b, _, _) in zip(run.steps, run.steps[1:], strict=False):
            for item in {i for _, items in a.locations for i in items} - set(found):
                if a.where(item) != b.where(item):
                    found[item] = (a, b)
    return found


def check_scene(plugin: DomainPlugin, runs: list[Rollout]) -> Iterator[Finding]:
    """Compiles with the rig, bodies and labels exist, pictures non-blank, moves visible."""
    g = "scene"
    if plugin.scene is None:
        yield Finding(g, "scene layer", SKIP, "no scene layer: a study serving participants "
                      "is refused at load")
        return
    # deferred: loads OpenGL, mujoco
    from app.render.renderer import domain_items, in_render_thread, render_frame, scene_renderer

    rules, scene, domain = plugin.rules, plugin.scene, plugin.id
    states = [s for run in runs for s, _, _ in run.steps]

    def compiles() -> str | None:
        in_render_thread(lambda: scene_renderer(domain))
        return None

    def bodies() -> str | None:
        known = set(domain_items(domain))
        for state in states:
            items = {i for _, here in state.locations for i in here}
            placed = set(scene.layout(state))
            if items - known:
                return f"no body for {sorted(items - known)} (not in any initial state)"
            if placed != items:
                return f"layout places {sorted(placed ^ items)} wrongly in {show(rules, state)}"
        return None

    def labels() -> str | None:
        sites = set(in_render_thread(lambda: scene_renderer(domain)).label_sites)
        missing = sorted(set(scene.PLACE_LABELS) - sites)
        return f"PLACE_LABELS without a label_<place> site: {missing}" if missing else None

    def nonblank() -> str | None:
        for sid in rules.initial_state_ids:
            rgb = _still(domain, rules.initial_state(sid))
            if rgb.std() < 5 or len(np.unique(rgb.reshape(-1, 3), axis=0)) < 20:
                return f"initial state {sid} renders (nearly) blank"
        return None

    def visible() -> str | None:
        moves = list(_moves(runs).items())[:MAX_ITEMS]
        if not moves:
            return "no item moved in the rollouts"
        for item, (before, after) in moves:
            def pair(b=before, a=after):
                return render_frame(domain, b, 320, 240), render_frame(domain, a, 320, 240)
            f0, f1 = in_render_thread(pair)
            u, v = np.round(f0.project(np.asarray(f0.positions[item]))[0]).astype(int)
            box = (slice(max(v - 3, 0), v + 4), slice(max(u - 3, 0), u + 4))
            diff = np.abs(f0.rgb[box].astype(int) - f1.rgb[box].astype(int)).mean()
            if diff < 8:
                return f"moving {item} ({before.where(item)} -> {after.where(item)}) does not " \
                       f"change its own pixels (mean change {diff:.1f}) in {show(rules, before)}"
        return None

    def repeatable() -> str | None:
        state = rules.initial_state(rules.initial_state_ids[0])
        if not np.array_equal(_still(domain, state), _still(domain, state)):
            return "two renders of the same state differ"
        return None

    yield _finding(g, "the scene compiles with the arm rig", compiles)
    yield _finding(g, "a body for every item of every reached state", bodies)
    yield _finding(g, "every place label has its site", labels)
    yield _finding(g, "every initial state renders a picture (not blank)", nonblank)
    yield _finding(g, "moving an item visibly changes its own pixels", visible)
    yield _finding(g, "re-rendering is byte-identical", repeatable)


def _clip_steps(plugin: DomainPlugin, runs: list[Rollout]) -> list[dict]:
    """Stored-step dicts of the first rollout of every initial state (every step)."""
    rules = plugin.rules
    steps = []
    for run in [r for r in runs if r.seed == runs[0].seed]:
        for state, r, h in run.steps[:-1]:
            after, blocked = rules.step_outcome(state, r, h)
            steps.append({"state_before": rules.state_to_dict(state),
                          "state_after": rules.state_to_dict(after), "robot_action": r,
                          "human_action": h, "robot_blocked": blocked})
    return steps


def check_motion(plugin: DomainPlugin, runs: list[Rollout]) -> Iterator[Finding]:
    """IK reaches every hold point, clips start and end on the stills, nothing passes through."""
    g = "motion"
    if plugin.scene is None:
        yield Finding(g, "motion clips", SKIP, "no scene layer")
        return
    # deferred: loads OpenGL, PIL, mujoco, scipy, sqlalchemy
    from app.render.clip import ClipStep, clip_frames
    from app.render.renderer import in_render_thread, scene_renderer
    from app.study.images import marks

    domain, scene = plugin.id, plugin.scene
    hands = hands_of(plugin.rules)
    steps = _clip_steps(plugin, runs)
    renderer = in_render_thread(lambda: scene_renderer(domain))

    def poses(data: dict) -> list:
        step = ClipStep.of(data)
        before, after = step.states(domain)
        plan = plan_step(scene, renderer.looks, before, after, step.robot_action,
                         step.human_action, step.robot_blocked, hands)
        ik = renderer.ik
        q = ik.rest_qpos(rest_slide(before, renderer.looks, hands["robot"]))
        out = []
        for t in plan.times(FPS):
            q, holds = ik.pose(q, plan, t)
            out.append((q.copy(), plan.positions(t, holds), plan))
        return out

    def reach() -> str | None:
        for data in steps:
            try:
                poses(data)
            except ValueError as error:
                return f"step ({data['robot_action']}, {data['human_action']}) from " \
                       f"{data['state_before']}: {error}"
        return None

    picked = [d for d in steps if d["robot_action"] != "WAIT" or d["human_action"] != "WAIT"][:3]

    def stills() -> str | None:
        for data in picked:
            step = ClipStep.of(data)
            tags = marks(domain, step.before, data)
            frames = in_render_thread(lambda s=step, t=tags: clip_frames(domain, s, W, H, 4, (), t))
            before, after = step.states(domain)
            if not np.array_equal(np.asarray(frames[0]).astype(int), _still(domain, before)):
                return f"the clip of ({step.robot_action}, {step.human_action}) does not start " \
                       "on the Before picture"
            if not np.array_equal(np.asarray(frames[-1]).astype(int),
                                  _still(domain, after, tuple(tags))):
                return f"the clip of ({step.robot_action}, {step.human_action}) does not end " \
                       "on the After picture"
        return None

    def penetration() -> str | None:
        # deferred: loads OpenGL, mujoco
        import mujoco

        model = renderer.ik.model
        data = mujoco.MjData(model)
        for step in picked:
            sampled = poses(step)
            plan = sampled[0][2]
            items = {n: model.geom(n).id for n in plan.before}
            carriers = {h.item: h.agent for h in plan.hands.values() if h.item}
            seen = []
            for q, positions, _ in sampled:
                for name in items:
                    data.mocap_pos[model.body_mocapid[model.body(name).id]] = positions[name]
                data.qpos[:] = q
                mujoco.mj_kinematics(model, data)
                found = set()
                for name, gid in items.items():
                    for other in range(model.ngeom):
                        if model.geom_bodyid[other] == model.geom_bodyid[gid]:
                            continue
                        if mujoco.mj_geomDistance(model, data, gid, other, 0.01, None) < -0.001:
                            found.add((name, model.geom(other).name))
                seen.append(found)
            allowed = seen[0] | seen[-1]
            for found in seen:
                bad = {(a, b) for a, b in found - allowed
                       if not (a in carriers and b.startswith(carriers[a]))}
                if bad:
                    return f"step ({step['robot_action']}, {step['human_action']}): " \
                           f"{sorted(bad)[:3]} pass through each other"
        return None

    yield _finding(g, "inverse kinematics reaches every hold point along the rollouts", reach)
    yield _finding(g, "clips start on the Before and end on the After picture", stills)
    yield _finding(g, "no item passes through another body", penetration)
