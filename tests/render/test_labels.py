"""Labels sit on the right objects (issue 23): every label drawn on a picture lies on or next to
what it names and overlaps no other label, on every domain's initial states and on 20 states a
seeded random rollout reaches per domain, with that step's moves highlighted.

"Next to" is within `overlay.reach`: one item label's line height (27 px in the 1280 x 960
frame, 13.5 CSS px as the step pages show it), less than a third of the shelf's spot spacing,
and no item of another kind nearer to the label than its own; an item label that finds no such
spot sits farther out with a leader line that must end on an item of its kind.

No pixels are rendered: the frame's projection (the renderer's camera and the scene's layout)
is all the overlay lays labels out from (`SceneRenderer.projection`, `overlay.layout`).
"""

from __future__ import annotations

import numpy as np
import pytest

from app.domains import domain_ids, get_domain
from app.domains.common_scene import REACH_MARK
from app.domains.paper import PAPER_DOMAINS
from app.render import scene_module, view_rows
from app.render.overlay import _ring, item_box, label_sizes, layout, parse_highlight, reach
from app.render.placement import Box, distance, overlaps
from app.render.renderer import scene_renderer
from app.study.images import marks

pytestmark = pytest.mark.usefixtures("gl")
WIDTH, HEIGHT = 1280, 960  # the step pages' picture (app.study.images: the table view of it)
REACHED = 20  # random reached states per domain
# every domain with a scene: the paper's and the example plugin's (installed for the tests)
DOMAINS = sorted(set(PAPER_DOMAINS) | set(domain_ids("scene")))


def random_joint_step(dom, state, rng: np.random.Generator) -> tuple:
    """(state after, the step as `marks` reads it) of a random robot and human action."""
    robot = rng.choice(dom.feasible_actions(state, "robot"))
    human = rng.choice(dom.feasible_actions(state, "human"))
    after, blocked = dom.step_outcome(state, robot, human)
    return after, {"robot_action": str(robot), "human_action": str(human),
                   "robot_blocked": blocked, "state_after": dom.state_to_dict(after)}


def reached_states(domain: str, count: int, seed: int = 23):
    """(state, highlight) at the end of `count` seeded random rollouts of 1–25 steps through
    the domain's rules, highlighted as the step pages' After picture marks that last step."""
    dom = get_domain(domain)
    rng = np.random.default_rng(seed)
    found = []
    for _ in range(count):
        state = dom.initial_state(dom.initial_state_ids[rng.integers(len(dom.initial_state_ids))])
        step: dict = {}
        before = state
        for _ in range(int(rng.integers(1, 26))):
            if dom.is_complete(state):
                break
            before = state
            state, step = random_joint_step(dom, state, rng)
        highlight = marks(domain, dom.state_to_dict(before), step) if step else ()
        found.append((state, highlight))
    return found


def cases(domain: str):
    """Every initial state (also as the who-reaches-what picture) and the reached states."""
    dom = get_domain(domain)
    initial = [(dom.initial_state(w), ()) for w in dom.initial_state_ids]
    reach = [(dom.initial_state(dom.initial_state_ids[0]), (REACH_MARK,))]
    return initial + reach + reached_states(domain, REACHED)


def problems(domain: str, state, highlight) -> list[str]:
    """What is wrong with the labels of `state`'s table picture: a label farther than `reach`
    from everything it may name, outside the picture, or overlapping another label."""
    scene = scene_module(domain)
    rows = view_rows(domain, HEIGHT, "table")
    frame = scene_renderer(domain).projection(state, WIDTH, HEIGHT, rows)
    near = reach(HEIGHT)
    small = label_sizes(HEIGHT)[0]
    labels = layout(frame, scene, state, highlight)
    kinds: dict[str, list[Box]] = {}
    for _, items in state.locations:
        for item in items:
            kinds.setdefault(frame.looks[item].label, []).append(item_box(frame, item))
    places = {}
    for place in scene.PLACE_LABELS:
        if place in frame.anchors:
            u, v = frame.project(frame.anchors[place])[0]
            places[place] = [(u, v, u, v)]
    tagged: dict[str, list[Box]] = {}  # a tag names the highlighted item it frames
    for agent, item in map(parse_highlight, highlight):  # (REACH_MARK names no item)
        if item in frame.positions:
            tagged.setdefault(frame.looks[item].label, []).append(
                _ring(item_box(frame, item), agent, small))
    found = []
    height, width = frame.rgb.shape[:2]
    for k, label in enumerate(labels):
        if label.kind == "item":
            named = kinds[label.name]  # every instance of its kind, found independently
        elif label.kind == "place":
            named = places[label.name]
        elif label.kind == "pile":  # under its place's name, line by line
            named = [o.box for o in labels[:k] if o.name == label.name
                     and o.kind in ("place", "pile")]
        elif label.kind == "reach":  # who reaches a place: beside that place's name
            named = [o.box for o in labels if o.kind == "place" and o.box in label.targets]
            assert named, label
        else:
            named = tagged[label.name]
        gap = min(distance(label.box, b) for b in named)
        if label.leader is not None:  # farther out, with a line to what it names
            end = label.leader[1]
            if not any(b[0] <= end[0] <= b[2] and b[1] <= end[1] <= b[3] for b in named):
                found.append(f"{label.text!r}: its line ends on no {label.name}")
        elif gap > near + 1:  # 1 px: plates are pasted at whole pixels
            found.append(f"{label.kind} {label.text!r} is {gap:.0f} px from what it names")
        elif label.kind == "item":  # and no other kind's item nearer than its own
            other = [(n, distance(label.box, b)) for n, boxes in kinds.items()
                     if n != label.name for b in boxes]
            found += [f"{label.text!r} is nearer to a {n} ({d:.0f} px) than to a "
                      f"{label.name} ({gap:.0f} px)" for n, d in other if d < gap]
        left, top, right, bottom = label.box
        if left < 0 or top < 0 or right > width or bottom > height:
            found.append(f"{label.kind} {label.text!r} leaves the picture: {label.box}")
        found += [f"{label.text!r} overlaps {other.text!r}" for other in labels[k + 1:]
                  if overlaps(label.box, other.box)]
    return found


@pytest.mark.parametrize("domain", DOMAINS)
def test_every_label_is_next_to_what_it_names_and_overlaps_no_other(domain):
    bad = {f"{state}": p for state, highlight in cases(domain)
           if (p := problems(domain, state, highlight))}
    assert not bad, bad


def test_a_scattered_kind_gets_a_label_beside_each_run_of_it():
    """Issue 23's picture: two tomato slices on different shelf rows, three cucumber slices in a
    row; one "tomato slice" beside each tomato and one "cucumber slice ×3" for the row."""
    dom = get_domain("sandwich")
    state = dom.initial_state(dom.initial_state_ids[0])
    frame = scene_renderer("sandwich").projection(state, WIDTH, HEIGHT,
                                                  view_rows("sandwich", HEIGHT, "table"))
    labels = {}
    for label in layout(frame, scene_module("sandwich"), state):
        labels.setdefault(label.text, []).append(label)
    tomatoes = [item_box(frame, i) for i in state.items("storage") if i.startswith("tomato")]
    assert len(tomatoes) == 2 and len(labels["tomato slice"]) == 2
    for box in tomatoes:
        assert min(distance(label.box, box) for label in labels["tomato slice"]) <= reach(HEIGHT)
    assert "cucumber slice ×3" in labels and "tomato slice ×2" not in labels


@pytest.mark.parametrize("domain", DOMAINS)
def test_the_who_reaches_what_picture_says_it_beside_every_place_it_tints(domain):
    """Every place the scene says someone reaches gets its words beside its name, in the
    colour of who reaches it, and no item labels crowd it."""
    scene = scene_module(domain)
    dom = get_domain(domain)
    state = dom.initial_state(dom.initial_state_ids[0])
    frame = scene_renderer(domain).projection(state, WIDTH, HEIGHT,
                                              view_rows(domain, HEIGHT, "table"))
    labels = layout(frame, scene, state, (REACH_MARK,))
    said = [label.name for label in labels if label.kind == "reach"]
    assert sorted(said) == sorted(scene.REACH.values())
    assert not [label for label in labels if label.kind in ("item", "tag")]
