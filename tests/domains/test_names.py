"""Participant words (issue 11 item 5): every action of every domain, the state in words."""

from __future__ import annotations

import numpy as np
import pytest

from app.domains import get_domain, get_plugin
from app.domains.names import describe, held_text, item_name, place_name
from app.domains.paper import PAPER_DOMAINS as DOMAINS
from app.domains.paper import recipe_rows
from app.study.panel import goal, round_summary, session_percent
from app.study.wording import action_text, state_text
from tests.participant_words import internal_words


def walk_states(name: str, seed: int, steps: int = 60):
    """States of random joint walks from every initial state (every action kind shows up)."""
    dom = get_domain(name)
    rng = np.random.default_rng(seed)
    for initial in dom.initial_state_ids:
        state = dom.initial_state(initial)
        for _ in range(steps):
            yield dom, state
            if dom.is_complete(state):
                break
            robot = dom.feasible_actions(state, "robot")
            human = dom.feasible_actions(state, "human")
            pick = robot[rng.integers(len(robot))], human[rng.integers(len(human))]
            state = dom.step(state, *pick)


@pytest.mark.parametrize("name", DOMAINS)
def test_every_action_text_is_plain_and_tells_the_actions_apart(name):
    seen = set()
    for dom, state in walk_states(name, seed=3):
        for agent in ("robot", "human"):
            keys = [a.key for a in dom.feasible_actions(state, agent)]
            texts = [action_text(name, k) for k in keys]
            assert len(set(texts)) == len(texts), (keys, texts)  # one sentence per choice
            for key, text in zip(keys, texts, strict=True):
                assert internal_words(text) == [], (key, text)
                seen.add(key.split()[0])
    assert {"PICK", "WAIT"} <= seen and seen & {"PUT", "PLACE"}


@pytest.mark.parametrize("name", DOMAINS)
def test_the_state_in_words_names_every_place_without_keys(name):
    for dom, state in walk_states(name, seed=5, steps=25):
        text = state_text(name, dom.state_to_dict(state))
        assert internal_words(text) == [], text
        assert len(text.splitlines()) == len(get_plugin(name).words.names.describe_order)


def test_display_names_are_the_participant_words():
    assert item_name("sandwich", "bread_slice3") == "bread slice"
    assert item_name("sandwich", "beef_patty") == "beef patty"
    assert item_name("pizza", "greenpepper") == "green pepper"
    assert place_name("block_sorting", "mid").name == "the middle area"
    assert place_name("block_sorting", "red").name == "the red bin"
    assert action_text("sandwich", "PICK bread_slice storage") == \
        "Pick up a bread slice from the storage shelf"
    assert action_text("sandwich", "PUT cheese1 storage") == \
        "Put the cheese slice back on the storage shelf"
    assert action_text("block_sorting", "PLACE blue_square mid") == \
        "Put the blue square onto the middle area"
    assert action_text("block_sorting", "PICK pink_polygon red") == \
        "Take the pink polygon out of the red bin"
    assert action_text("pizza", "PLACE sauce2 pizza") == "Put the sauce on the pizza"
    assert action_text("pizza", "PICK unicorn_horn storage")  # unknown kinds: still no crash
    assert held_text("sandwich", ("cheese2",)) == "a cheese slice"
    assert held_text("sandwich", ()) == "nothing"
    lines = describe("sandwich", {"sandwich": ["bread_slice1", "cheese2"], "workspace": ["ham"]})
    assert "Sandwich (first added first): bread slice, cheese slice" in lines
    assert "Shared workspace (1 of 4 places used): ham" in lines


def test_recipe_rows_count_what_is_on_the_product():
    dom = get_domain("sandwich")
    state = dom.state_to_dict(dom.initial_state("1"))
    state["storage"].remove("bread_slice2")
    state["sandwich"] = ["bread_slice2"]
    rows = {r["text"]: r for r in recipe_rows(dom, get_plugin("sandwich").words.names, state)}
    assert rows["2 bread slices"]["done"] == 1 and not rows["2 bread slices"]["complete"]
    assert rows["1 cheese slice"]["done"] == 0
    assert set(rows) == {"1 cheese slice", "2 bread slices", "1 bacon", "1 ham",
                         "1 tomato slice", "1 cucumber slice"}
    g = goal(dom, state, None)
    assert (g["done"], g["total"], len(g["rows"])) == (1, 7, 6)
    assert g["progress"] == "On the sandwich" and g["preference_heading"] == ""


def test_block_sorting_goal_is_the_rule_and_the_count_in_bins():
    dom = get_domain("block_sorting")
    state = dom.state_to_dict(dom.initial_state("1"))
    rule = {"key": "A", "text": dom.preference_descriptions["A"], "reused": False}
    g = goal(dom, state, rule)
    assert g["rows"] == [] and g["progress"] == "In a bin"
    assert g["preference_heading"] == "your sorting rule"
    assert (g["done"], g["total"]) == (0, 9)
    state["red"] = [state["left"].pop()]
    summary = round_summary(dom, state, number=1, steps=3, cut_off=True, max_steps=3)
    assert summary["made"] == "Red bin: yellow polygon. Green bin: empty."


def test_session_progress_never_goes_down_over_a_plan():
    plan = [{"initial_states": ["p"]}, {"initial_states": ["1", "2"]},
            {"initial_states": ["3", "4"]}]
    pages = [("consent", 0, 0, 0), ("quiz", 0, 0, 0), ("practice_intro", 0, 0, 0)]
    pages += [(k, 0, 0, t) for t in range(3) for k in ("action", "feedback")]
    pages += [("task_done", 0, 0, 3), ("condition_intro", 1, 0, 0), ("preference", 1, 0, 0)]
    for b in (1, 2):
        for e in (0, 1):
            pages += [(k, b, e, t) for t in range(70) for k in ("action", "feedback")]
            pages.append(("round_done" if e == 0 else "task_done", b, e, 70))
    pages += [("comparison", 2, 1, 0), ("complete", 2, 1, 0)]
    values = [session_percent(plan, k, b, e, t, 60) for k, b, e, t in pages]
    assert values == sorted(values) and values[0] == 0 and values[-1] == 100
    assert session_percent(plan, "round_done", 1, 0, 5, 60) == 40  # 2 of 5 rounds


def test_the_session_bar_fills_by_the_typical_steps_a_round_not_the_cap():
    """Issue 23: 18 steps into the first of six 18-step rounds read 4 % (18 of 60 steps of a
    sixth), then 16 % at the round's end; by typical steps it is near the round's share."""
    plan = [{"initial_states": ["1", "2", "3"]}, {"initial_states": ["4", "5", "6"]}]
    assert session_percent(plan, "action", 0, 0, 9, 18) == 8  # half of a sixth
    assert session_percent(plan, "action", 0, 0, 18, 18) == 15  # a long round waits at 95 %
    assert session_percent(plan, "action", 0, 0, 40, 18) == 15
    assert session_percent(plan, "round_done", 0, 0, 40, 18) == 16
    # a block with longer rounds takes a larger part of the bar
    assert session_percent(plan, "round_done", 0, 2, 0, [10, 30]) == 25
    assert session_percent(plan, "action", 1, 0, 15, [10, 30]) == 37
