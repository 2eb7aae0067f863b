"""Block sorting against the appendix: layouts, reach, every reward case, features, options A-F."""

from __future__ import annotations

import re

import numpy as np
import pytest

from app.domains import get_domain
from app.domains.base import Action

DOM = get_domain("block_sorting")
STEP = -0.3  # spec-notes: every action pays the step cost

# The paper's w order: square, trapezoid, polygon for each colour.
PAPER_W = [
    "blue_square", "blue_trapezoid", "blue_polygon",
    "pink_square", "pink_trapezoid", "pink_polygon",
    "yellow_square", "yellow_trapezoid", "yellow_polygon",
]


def layout(**where: str | list[str]):
    """A state with the named blocks placed (a str for a hand), every other block in `left`."""
    data: dict[str, list[str]] = {
        loc: []
        for loc in ("left", "red", "mid", "green", "right", "robot_hand", "human_hand")
    }
    placed = set()
    for loc, items in where.items():
        data[loc] = [items] if isinstance(items, str) else list(items)
        placed.update(data[loc])
    data["left"] += [b for b in PAPER_W if b not in placed]
    return DOM.state_from_dict(data)


def all_sorted_but(**where: str | list[str]):
    """A state with the named blocks placed and every other block in the red bin."""
    placed = {b for v in where.values() for b in ([v] if isinstance(v, str) else v)}
    rest = [b for b in PAPER_W if b not in placed]
    return layout(**where, red=list(where.get("red", [])) + rest)


def phi(state, agent: str, key: str) -> dict[str, int]:
    """The non-zero features of an action, by block name."""
    f = DOM.features(state, agent, key)
    return {n: int(v) for n, v in zip(DOM.feature_names, f, strict=True) if v}


# --- vocabulary ---------------------------------------------------------------------------


def test_names_and_feature_order_are_the_papers() -> None:
    assert DOM.NAME == "block_sorting" and DOM.VERSION
    assert list(DOM.feature_names) == PAPER_W
    assert DOM.initial_state_ids == ("1", "2", "3", "4", "5", "6")


def test_initial_state_1_is_the_appendix_layout() -> None:
    d = DOM.state_to_dict(DOM.initial_state(1))
    assert d["left"] == ["blue_square", "pink_trapezoid", "yellow_polygon"]
    assert d["mid"] == ["pink_square", "blue_polygon", "yellow_trapezoid"]
    assert d["right"] == ["yellow_square", "blue_trapezoid", "pink_polygon"]


@pytest.mark.parametrize("which", [1, 2, 3, 4, 5, 6])
def test_initial_states_stage_all_nine_blocks(which: int) -> None:
    d = DOM.state_to_dict(DOM.initial_state(which))
    assert sorted(d["left"] + d["mid"] + d["right"]) == sorted(PAPER_W)
    assert d["red"] == d["green"] == d["robot_hand"] == d["human_hand"] == []
    assert DOM.initial_state(str(which)) == DOM.initial_state(which)


def test_initial_state_6_groups_by_colour() -> None:
    d = DOM.state_to_dict(DOM.initial_state(6))
    assert {b.split("_")[0] for b in d["left"]} == {"blue"}
    assert {b.split("_")[0] for b in d["mid"]} == {"pink"}
    assert {b.split("_")[0] for b in d["right"]} == {"yellow"}


@pytest.mark.parametrize("bad", [0, 7, "hawaiian"])
def test_unknown_initial_state_lists_valid_ids(bad) -> None:
    with pytest.raises(ValueError, match="valid: 1, 2, 3, 4, 5, 6"):
        DOM.initial_state(bad)


# --- state dicts --------------------------------------------------------------------------


def test_state_dict_round_trips_with_placement_order() -> None:
    s = DOM.step(DOM.initial_state(5), "PICK blue_square left", "PICK blue_trapezoid right")
    s = DOM.step(s, "PLACE blue_square mid", "PLACE blue_trapezoid mid")
    d = DOM.state_to_dict(s)
    assert d["mid"][-2:] == ["blue_trapezoid", "blue_square"]  # the human's place goes first
    assert DOM.state_from_dict(d) == s


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"robot_hand": ["blue_square", "pink_square"]}, "robot_hand"),
        ({"mid": ["blue_square", "blue_square"]}, "mid"),
        ({"red": ["purple_star"]}, "red"),
        ({"green": "blue_square"}, "green"),
        ({"table": []}, "table"),
        ({"left": []}, "blue_square"),
    ],
)
def test_bad_state_dict_names_the_field(change: dict, field: str) -> None:
    d = DOM.state_to_dict(DOM.initial_state(6)) | change
    with pytest.raises(ValueError, match=re.escape(repr(field))):
        DOM.state_from_dict(d)


def test_state_must_be_a_mapping() -> None:
    with pytest.raises(ValueError, match="mapping"):
        DOM.state_from_dict([["left", []]])  # type: ignore[arg-type]


# --- feasibility and steps ----------------------------------------------------------------


def test_empty_hands_pick_only_in_reach() -> None:
    s = layout(left=["blue_square"], red=["pink_square"], mid=["yellow_square"],
               green=["blue_polygon"], right=[p for p in PAPER_W if p not in
               ("blue_square", "pink_square", "yellow_square", "blue_polygon")])
    robot = {a.key for a in DOM.feasible_actions(s, "robot")}
    human = {a.key for a in DOM.feasible_actions(s, "human")}
    assert robot == {"PICK blue_square left", "PICK pink_square red", "PICK yellow_square mid",
                     "WAIT"}
    right = DOM.state_to_dict(s)["right"]
    assert human == {"PICK yellow_square mid", "PICK blue_polygon green", "WAIT"} | {
        f"PICK {b} right" for b in right
    }


def test_picks_are_listed_region_by_region_alphabetically_then_wait() -> None:
    keys = [a.key for a in DOM.feasible_actions(DOM.initial_state(1), "robot")]
    assert keys == [
        "PICK blue_square left", "PICK pink_trapezoid left", "PICK yellow_polygon left",
        "PICK blue_polygon mid", "PICK pink_square mid", "PICK yellow_trapezoid mid", "WAIT"]


def test_holding_places_only_in_reach_then_wait() -> None:
    s = layout(robot_hand="blue_polygon", human_hand="pink_square")
    assert [a.key for a in DOM.feasible_actions(s, "robot")] == [
        "PLACE blue_polygon left", "PLACE blue_polygon red", "PLACE blue_polygon mid", "WAIT"]
    assert [a.key for a in DOM.feasible_actions(s, "human")] == [
        "PLACE pink_square mid", "PLACE pink_square green", "PLACE pink_square right", "WAIT"]


def test_step_accepts_actions_or_keys() -> None:
    s = DOM.initial_state(4)
    by_key = DOM.step(s, "PICK blue_square left", "WAIT")
    by_action = DOM.step(s, Action("PICK blue_square left", "PICK", "blue_square", "left"),
                         DOM.feasible_actions(s, "human")[-1])
    assert by_key == by_action
    assert DOM.state_to_dict(by_key)["robot_hand"] == ["blue_square"]


@pytest.mark.parametrize(
    ("robot", "human", "bad"),
    [
        ("PICK blue_trapezoid right", "WAIT", "PICK blue_trapezoid right"),  # out of reach
        ("WAIT", "PICK blue_square left", "PICK blue_square left"),  # out of reach
        ("PLACE blue_square red", "WAIT", "PLACE blue_square red"),  # empty hand
        ("WAIT", "FLY blue_square", "FLY blue_square"),  # malformed
    ],
)
def test_illegal_actions_raise_listing_legal_keys(robot: str, human: str, bad: str) -> None:
    s = DOM.initial_state(4)
    with pytest.raises(ValueError, match=re.escape(repr(bad))) as err:
        DOM.step(s, robot, human)
    assert "legal:" in str(err.value) and "'WAIT'" in str(err.value)


def test_both_picking_the_same_mid_block_blocks_the_robot() -> None:
    s = DOM.initial_state(4)
    after, blocked = DOM.step_outcome(s, "PICK pink_square mid", "PICK pink_square mid")
    d = DOM.state_to_dict(after)
    assert blocked and d["human_hand"] == ["pink_square"] and d["robot_hand"] == []
    after, blocked = DOM.step_outcome(s, "PICK blue_polygon mid", "PICK pink_square mid")
    assert not blocked and DOM.state_to_dict(after)["robot_hand"] == ["blue_polygon"]


def test_handoff_through_mid() -> None:
    s = layout(robot_hand="blue_square")
    s = DOM.step(s, "PLACE blue_square mid", "WAIT")
    assert "PICK blue_square mid" in {a.key for a in DOM.feasible_actions(s, "human")}
    s = DOM.step(s, "WAIT", "PICK blue_square mid")
    assert DOM.state_to_dict(s)["human_hand"] == ["blue_square"]


def test_complete_only_when_all_binned_and_hands_empty() -> None:
    assert not DOM.is_complete(all_sorted_but(robot_hand="blue_square"))
    assert not DOM.is_complete(all_sorted_but(mid="blue_square"))
    assert DOM.is_complete(all_sorted_but(green="blue_square"))


# --- rewards: every appendix case (step cost -0.3 included) and its feature signs -----------

REWARD_CASES = [
    # (case, state, agent, action, case reward, {block: feature sign})
    ("robot waits empty-handed", {}, "robot", "WAIT", 0.0, {}),
    ("human waits empty-handed", {}, "human", "WAIT", 0.0, {}),
    ("robot waits holding", {"robot_hand": "blue_square"}, "robot", "WAIT", -1.0, {}),
    ("human waits holding", {"human_hand": "blue_square"}, "human", "WAIT", -1.0, {}),
    ("robot picks from left", {}, "robot", "PICK pink_square left", 0.8, {}),
    ("robot picks from mid", {"mid": "pink_square"}, "robot", "PICK pink_square mid", 0.8,
     {"pink_square": 1}),
    ("human picks from mid", {"mid": "pink_square"}, "human", "PICK pink_square mid", 0.8,
     {"pink_square": -1}),
    ("human picks from right", {"right": "pink_square"}, "human", "PICK pink_square right", 0.8,
     {}),
    ("robot picks from red", {"red": "yellow_polygon"}, "robot", "PICK yellow_polygon red", -0.6,
     {"yellow_polygon": -1}),
    ("human picks from green", {"green": "yellow_polygon"}, "human",
     "PICK yellow_polygon green", -0.6, {"yellow_polygon": 1}),
    ("robot places in red", {"robot_hand": "blue_trapezoid"}, "robot",
     "PLACE blue_trapezoid red", 1.5, {"blue_trapezoid": 1}),
    ("human places in green", {"human_hand": "blue_trapezoid"}, "human",
     "PLACE blue_trapezoid green", 1.5, {"blue_trapezoid": -1}),
    ("robot places in mid", {"robot_hand": "pink_polygon"}, "robot", "PLACE pink_polygon mid",
     0.3, {"pink_polygon": -1}),
    ("human places in mid", {"human_hand": "pink_polygon"}, "human", "PLACE pink_polygon mid",
     0.3, {"pink_polygon": 1}),
    ("robot places in left", {"robot_hand": "pink_polygon"}, "robot", "PLACE pink_polygon left",
     -0.5, {}),
    ("human places in right", {"human_hand": "pink_polygon"}, "human",
     "PLACE pink_polygon right", -0.5, {}),
    ("robot places empty-handed", {}, "robot", "PLACE pink_polygon red", -1.0, {}),
    ("human places empty-handed", {}, "human", "PLACE pink_polygon green", -1.0, {}),
]


@pytest.mark.parametrize(
    ("state", "agent", "key", "case", "signs"),
    [pytest.param(s, a, k, r, f, id=c) for c, s, a, k, r, f in REWARD_CASES],
)
def test_reward_case_and_feature_signs(state, agent, key, case, signs) -> None:
    s = layout(**state)
    assert DOM.goal_reward(s, agent, key) == pytest.approx(STEP + case)
    assert phi(s, agent, key) == signs


def test_feasible_reward_cases_are_offered() -> None:
    offered = 0
    for case, state, agent, key, _, _ in REWARD_CASES:
        if "empty-handed" in case and "PLACE" in key:
            assert key not in {a.key for a in DOM.feasible_actions(layout(**state), agent)}
        else:
            offered += key in {a.key for a in DOM.feasible_actions(layout(**state), agent)}
    assert offered == len(REWARD_CASES) - 2


@pytest.mark.parametrize(("agent", "bin_"), [("robot", "red"), ("human", "green")])
def test_completing_placement_earns_the_bonus(agent: str, bin_: str) -> None:
    s = all_sorted_but(**{f"{agent}_hand": "yellow_square"})
    key = f"PLACE yellow_square {bin_}"
    assert DOM.goal_reward(s, agent, key) == pytest.approx(STEP + 1.5 + 10)
    assert DOM.goal_reward(s, agent, "PLACE yellow_square mid") == pytest.approx(STEP + 0.3)
    other = "human" if agent == "robot" else "robot"
    assert DOM.goal_reward(s, other, "WAIT") == pytest.approx(STEP)
    assert DOM.is_complete(DOM.step(s, *((key, "WAIT") if agent == "robot" else ("WAIT", key))))


def test_both_final_placements_earn_the_bonus() -> None:
    s = all_sorted_but(robot_hand="blue_square", human_hand="pink_square")
    assert DOM.goal_reward(s, "robot", "PLACE blue_square red") == pytest.approx(STEP + 1.5 + 10)
    assert DOM.goal_reward(s, "human", "PLACE pink_square green") == pytest.approx(
        STEP + 1.5 + 10)
    assert DOM.is_complete(DOM.step(s, "PLACE blue_square red", "PLACE pink_square green"))


def test_no_bonus_while_a_block_is_still_staged() -> None:
    s = all_sorted_but(robot_hand="blue_square", mid="pink_square")
    assert DOM.goal_reward(s, "robot", "PLACE blue_square red") == pytest.approx(STEP + 1.5)


# --- preference options A-F --------------------------------------------------------------

COLOURS, SHAPES = ("blue", "pink", "yellow"), ("square", "polygon", "trapezoid")


def described_bins(words: str) -> dict[str, str]:
    """Read an option's words ("Blue and yellow blocks to red; ...") into {block: bin}."""
    bins: dict[str, str] = {}
    for clause in words.lower().split(";"):
        subject, _, target = clause.strip().partition(" to ")
        if target not in ("red", "green"):
            continue  # "all other blocks either"
        for part in re.split(r",| and ", subject.replace(" blocks", "")):
            words_ = part.split()
            if len(words_) == 2:  # one block: "blue square"
                bins["_".join(words_)] = target
            elif words_[0] in COLOURS:  # a colour: "pink"
                bins.update({f"{words_[0]}_{s}": target for s in SHAPES})
            else:  # a shape: "squares"
                bins.update({f"{c}_{words_[0].rstrip('s')}": target for c in COLOURS})
    return bins


def sort_score(w: np.ndarray, bins: dict[str, str]) -> float:
    """w·φ summed over placing each block in its bin (robot places red, human places green)."""
    total = 0.0
    for block, target in bins.items():
        agent = "robot" if target == "red" else "human"
        s = layout(**{f"{agent}_hand": block})
        total += float(w @ DOM.features(s, agent, f"PLACE {block} {target}"))
    return total


def test_option_words_are_the_papers() -> None:
    assert DOM.preference_descriptions["A"] == "Blue and yellow blocks to red; pink blocks to green"
    assert DOM.preference_descriptions["E"].startswith("Blue square to red; pink polygon and")
    assert described_bins(DOM.preference_descriptions["C"])["pink_trapezoid"] == "green"


@pytest.mark.parametrize("option", list("ABCDEF"))
def test_option_is_unit_norm(option: str) -> None:
    w = DOM.preference_options[option]
    assert w.shape == (9,)
    assert np.linalg.norm(w) == pytest.approx(1.0)


@pytest.mark.parametrize("option", list("ABCDEF"))
def test_option_prefers_its_described_sorting(option: str) -> None:
    w = DOM.preference_options[option]
    bins = described_bins(DOM.preference_descriptions[option])
    assert len(bins) in (3, 9)
    opposite = {b: "green" if t == "red" else "red" for b, t in bins.items()}
    assert sort_score(w, bins) > sort_score(w, opposite)
    for block, target in bins.items():  # and block by block
        assert sort_score(w, {block: target}) > sort_score(w, {block: opposite[block]})
    either = [b for b in PAPER_W if b not in bins]
    for block in either:
        assert sort_score(w, {block: "red"}) == sort_score(w, {block: "green"}) == 0.0


def test_opposite_options_are_negations() -> None:
    opts = DOM.preference_options
    assert np.allclose(opts["A"], -opts["B"]) and np.allclose(opts["C"], -opts["D"])


# --- goal-greedy collaboration ------------------------------------------------------------


def greedy(state, agent: str) -> str:
    """The first action with the highest goal reward."""
    actions = DOM.feasible_actions(state, agent)
    return max(actions, key=lambda a: DOM.goal_reward(state, agent, a)).key


@pytest.mark.parametrize("which", [1, 2, 3, 4, 5, 6])
def test_goal_greedy_pair_completes(which: int) -> None:
    s, bonus = DOM.initial_state(which), 0.0
    bound = 2 * len(PAPER_W) + 2  # every block needs at most a pick and a place per agent
    for _ in range(bound):
        if DOM.is_complete(s):
            break
        r, h = greedy(s, "robot"), greedy(s, "human")
        bonus = max(DOM.goal_reward(s, "robot", r), DOM.goal_reward(s, "human", h))
        s = DOM.step(s, r, h)
    assert DOM.is_complete(s)
    assert bonus > 10  # the completing step paid the bonus
