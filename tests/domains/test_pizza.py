"""Pizza domain: every appendix reward case, feature signs, options, human PLACE, practice pizza."""

from __future__ import annotations

import numpy as np
import pytest

from app.domains import Action, get_domain
from app.domains.pizza import PRACTICE_PREFERENCE

DOM = get_domain("pizza")
STEP = -0.3  # the appendix step cost, added to every case (spec-notes "Rewards")
FEATURES = DOM.feature_names


def arrange(which: str = "combo", robot_from: str | None = None, **where: list[str]):
    """Initial pizza `which` with the named items moved to the named locations."""
    data = DOM.state_to_dict(DOM.initial_state(which))
    moved = {i for items in where.values() for i in items}
    data["storage"] = [i for i in data["storage"] if i not in moved]
    data.update(where)
    data["robot_hand_from"] = robot_from
    return DOM.state_from_dict(data)


def phi(state, agent: str, key: str) -> dict[str, float]:
    """The non-zero features of an action, by name."""
    values = DOM.features(state, agent, key)
    return {name: v for name, v in zip(FEATURES, values, strict=True) if v}


FULL = ["ham", "pepperoni", "greenpepper", "blackolive"]  # four combo targets
USED = {"pizza": ["cheese1"]}  # combo needs one cheese: cheese is satisfied
# (case, pizza, arrangement, agent, action key, the appendix's number)
CASES = [
    ("pick_needed_storage", "combo", {}, "robot", "PICK ham storage", 2),
    ("put_needed_workspace", "combo", {"robot_hand": ["ham"]}, "robot", "PUT ham workspace", 3),
    ("pick_needed_workspace", "combo", {"workspace": ["ham"]}, "robot", "PICK ham workspace", -2),
    (
        "pick_needed_workspace_full",
        "combo",
        {"workspace": FULL},
        "robot",
        "PICK ham workspace",
        0.5,
    ),
    ("pick_storage_full", "combo", {"workspace": FULL}, "robot", "PICK cheese storage", -5),
    ("put_needed_storage", "combo", {"robot_hand": ["ham"]}, "robot", "PUT ham storage", -1),
    ("satisfied_toward", "combo", USED, "robot", "PICK cheese storage", -5),
    (
        "satisfied_away",
        "combo",
        {**USED, "workspace": ["cheese2"]},
        "robot",
        "PICK cheese2 workspace",
        -3,
    ),
    (
        "clear_satisfied_full",
        "combo",
        {**USED, "workspace": ["cheese2", "ham", "pepperoni", "greenpepper"]},
        "robot",
        "PICK cheese2 workspace",
        1,
    ),
    ("nontarget_toward", "combo", {}, "robot", "PICK sausage storage", -10),
    (
        "nontarget_toward",
        "combo",
        {"robot_hand": ["sausage"]},
        "robot",
        "PUT sausage workspace",
        -10,
    ),
    ("nontarget_away", "combo", {"workspace": ["sausage"]}, "robot", "PICK sausage workspace", -2),
    ("nontarget_away", "combo", {"robot_hand": ["sausage"]}, "robot", "PUT sausage storage", -2),
    ("wait_holding", "combo", {"robot_hand": ["ham"]}, "robot", "WAIT", -5),
    ("wait_needed_unavailable", "combo", {}, "robot", "WAIT", -5),
    (
        "wait",
        "practice",
        {"workspace": ["cheese1", "cheese2", "sauce1", "sauce2"]},
        "robot",
        "WAIT",
        0,
    ),
    ("pick_needed", "combo", {"workspace": ["ham"]}, "human", "PICK ham workspace", 2),
    ("put_needed_product", "combo", {"human_hand": ["ham"]}, "human", "PLACE ham pizza", 3),
    (
        "satisfied_toward",
        "combo",
        {**USED, "workspace": ["cheese2"]},
        "human",
        "PICK cheese2 workspace",
        -5,
    ),
    (
        "satisfied_toward",
        "combo",
        {**USED, "human_hand": ["cheese2"]},
        "human",
        "PLACE cheese2 pizza",
        -5,
    ),
    (
        "nontarget_toward",
        "combo",
        {"workspace": ["sausage"]},
        "human",
        "PICK sausage workspace",
        -10,
    ),
    ("nontarget_toward", "combo", {"human_hand": ["sausage"]}, "human", "PLACE sausage pizza", -10),
    ("wait", "combo", {}, "human", "WAIT", 0),
]


@pytest.mark.parametrize(("case", "which", "where", "agent", "key", "number"), CASES)
def test_reward_case_has_the_papers_number(case, which, where, agent, key, number):
    state = arrange(which, **where)
    assert DOM.goal_case(state, agent, key) == case
    assert DOM.goal_reward(state, agent, key) == pytest.approx(STEP + number)


# Needed items moved towards the pizza while every other type is still missing.
FORWARD = {
    "pick_needed_storage": {
        "cheese_before_meat": -1,
        "sauce_before_meat": -1,
        "meat_before_veggie": 1,
    },
    "put_needed_workspace": {
        "cheese_before_meat": -1,
        "sauce_before_meat": -1,
        "meat_before_veggie": 1,
    },
    "pick_storage_full": {
        "cheese_before_sauce": 1,
        "cheese_before_meat": 1,
        "cheese_before_veggie": 1,
    },
    "pick_needed": {"cheese_before_meat": -1, "sauce_before_meat": -1, "meat_before_veggie": 1},
    "put_needed_product": {
        "cheese_before_meat": -1,
        "sauce_before_meat": -1,
        "meat_before_veggie": 1,
    },
}


@pytest.mark.parametrize(("case", "which", "where", "agent", "key", "number"), CASES)
def test_reward_case_ordering_feature_signs(case, which, where, agent, key, number):
    state = arrange(which, **where)
    ordering = {k: v for k, v in phi(state, agent, key).items() if "before" in k}
    assert ordering == FORWARD.get(case, {})


def test_cycling_a_target_back_to_the_workspace_is_penalised():
    state = DOM.step(arrange(workspace=["ham"]), "PICK ham workspace", "WAIT")
    assert DOM.goal_case(state, "robot", "PUT ham workspace") == "cycle_workspace"
    assert DOM.goal_reward(state, "robot", "PUT ham workspace") == pytest.approx(STEP - 4)


def test_completing_the_pizza_earns_the_bonus():
    state = arrange("practice", pizza=["cheese1", "sauce1", "cheese2"], human_hand=["sauce2"])
    assert DOM.goal_reward(state, "human", "PLACE sauce2 pizza") == pytest.approx(STEP + 3 + 10)
    done = DOM.step(state, "WAIT", "PLACE sauce2 pizza")
    assert DOM.is_complete(done)
    assert DOM.state_to_dict(done)["pizza"] == ["cheese1", "sauce1", "cheese2", "sauce2"]


def test_placing_without_holding_has_the_papers_number():
    never_offered = Action("PLACE pizza", "PLACE", None, "pizza")
    state = DOM.initial_state("combo")
    assert never_offered not in DOM.feasible_actions(state, "human")
    assert DOM.goal_reward(state, "human", never_offered) == pytest.approx(STEP - 2)


# --- actions -------------------------------------------------------------------------------------


def test_human_places_what_it_holds_and_never_returns_it():
    state = arrange(human_hand=["ham"], workspace=["cheese1"])
    assert [a.key for a in DOM.feasible_actions(state, "human")] == ["PLACE ham pizza", "WAIT"]
    empty = arrange(workspace=["sauce1", "sauce3", "ham"])
    keys = [a.key for a in DOM.feasible_actions(empty, "human")]
    assert keys == ["PICK sauce workspace", "PICK ham workspace", "WAIT"]


def test_robot_lists_collapsed_sauces_and_cheeses_in_catalogue_order():
    state = arrange(workspace=["cheese2"])
    keys = [a.key for a in DOM.feasible_actions(state, "robot")]
    assert keys[:3] == ["PICK sauce storage", "PICK cheese storage", "PICK cheese2 workspace"]
    assert keys[-1] == "WAIT" and len(keys) == 3 + 8 + 1


def test_full_workspace_leaves_the_robot_only_storage_when_holding():
    state = arrange(workspace=FULL, robot_hand=["cheese1"])
    assert [a.key for a in DOM.feasible_actions(state, "robot")] == ["PUT cheese1 storage", "WAIT"]


def test_both_picking_the_same_item_blocks_the_robot():
    state = arrange(workspace=["ham"])
    after, blocked = DOM.step_outcome(state, "PICK ham workspace", "PICK ham workspace")
    data = DOM.state_to_dict(after)
    assert blocked and data["human_hand"] == ["ham"] and data["robot_hand"] == []


def test_illegal_action_lists_the_legal_keys():
    state = DOM.initial_state("combo")
    with pytest.raises(ValueError, match="legal: .*PICK ham storage"):
        DOM.step(state, "PLACE ham pizza", "WAIT")
    with pytest.raises(ValueError, match="legal: \\['WAIT'\\]"):
        DOM.step(state, "WAIT", "PUT ham pizza")


# --- features ------------------------------------------------------------------------------------


def test_feature_names_are_the_papers_order():
    assert FEATURES == (
        "cheese_before_sauce",
        "cheese_before_meat",
        "cheese_before_veggie",
        "sauce_before_meat",
        "sauce_before_veggie",
        "meat_before_veggie",
        "workspace_size_le1",
        "workspace_size_le2",
    )


def test_placing_needed_sauce_supports_sauce_orderings():
    state = arrange(human_hand=["sauce1"])
    got = {k: v for k, v in phi(state, "human", "PLACE sauce1 pizza").items() if "before" in k}
    assert got == {"cheese_before_sauce": -1, "sauce_before_meat": 1, "sauce_before_veggie": 1}


def test_moving_a_needed_veggie_while_others_are_open_violates_veggie_last():
    got = phi(arrange(), "robot", "PICK greenpepper storage")
    assert {k: v for k, v in got.items() if "before" in k} == {
        "cheese_before_veggie": -1,
        "sauce_before_veggie": -1,
        "meat_before_veggie": -1,
    }


@pytest.mark.parametrize(
    ("where", "agent", "key"),
    [
        ({}, "robot", "PICK sausage storage"),
        (USED, "robot", "PICK cheese storage"),
        ({"workspace": ["ham"]}, "robot", "PICK ham workspace"),
        ({"robot_hand": ["ham"]}, "robot", "PUT ham storage"),
        ({"workspace": ["sausage"]}, "human", "PICK sausage workspace"),
    ],
)
def test_actions_not_moving_a_needed_item_forward_have_zero_ordering(where, agent, key):
    assert not [k for k in phi(arrange(**where), agent, key) if "before" in k]


def test_workspace_features_follow_the_post_action_size():
    state = arrange(workspace=["ham", "pepperoni"], robot_hand=["cheese1"])
    put = {k: v for k, v in phi(state, "robot", "PUT cheese1 workspace").items() if "size" in k}
    assert put == {"workspace_size_le1": -1, "workspace_size_le2": -1}
    stay = {k: v for k, v in phi(state, "robot", "PUT cheese1 storage").items() if "size" in k}
    assert stay == {"workspace_size_le1": -1, "workspace_size_le2": 1}


# --- options -------------------------------------------------------------------------------------

PICK = {
    "sauce": "PICK sauce storage",
    "cheese": "PICK cheese storage",
    "meat": "PICK ham storage",
    "veggie": "PICK greenpepper storage",
}
ORDERS = {
    "A": [("sauce", "cheese"), ("cheese", "veggie"), ("veggie", "meat"), ("sauce", "meat")],
    "B": [("sauce", "meat"), ("meat", "veggie"), ("sauce", "veggie")],
    "C": [("cheese", "meat"), ("meat", "sauce"), ("meat", "veggie"), ("cheese", "sauce")],
    "D": [("veggie", "meat")],
}


PAPER_WORDS = {
    "A": "Sauce before cheese before veggie before meat",
    "B": "Sauce before meat before veggie",
    "C": "Cheese before meat before sauce and veggie",
    "D": "Veggie before meat",
    "E": "Prefer more than two ingredients in the workspace/on-pizza area",
    "F": "Prefer at most two ingredients in the workspace/on-pizza area",
}


@pytest.mark.parametrize("option", "ABCDEF")
def test_options_are_unit_norm_with_the_papers_words(option):
    w = DOM.preference_options[option]
    assert w.shape == (len(FEATURES),)
    assert np.linalg.norm(w) == pytest.approx(1.0)
    assert DOM.preference_descriptions[option] == PAPER_WORDS[option]


@pytest.mark.parametrize("option", ORDERS)
def test_ordering_option_prefers_the_order_its_words_say(option):
    w = DOM.preference_options[option]
    state = DOM.initial_state("combo")
    for early, late in ORDERS[option]:
        first = w @ DOM.features(state, "robot", PICK[early])
        second = w @ DOM.features(state, "robot", PICK[late])
        assert first > second, (option, early, late)


@pytest.mark.parametrize(("option", "more"), [("E", True), ("F", False)])
def test_workspace_options_prefer_the_size_their_words_say(option, more):
    w = DOM.preference_options[option]
    state = arrange(workspace=["ham", "pepperoni"], robot_hand=["cheese1"])
    fuller = w @ DOM.features(state, "robot", "PUT cheese1 workspace")
    emptier = w @ DOM.features(state, "robot", "PUT cheese1 storage")
    assert (fuller > emptier) if more else (emptier > fuller)


def test_practice_preference_is_cheese_before_sauce():
    assert np.linalg.norm(PRACTICE_PREFERENCE) == pytest.approx(1.0)
    state = DOM.initial_state("practice")
    assert PRACTICE_PREFERENCE @ DOM.features(state, "human", "WAIT") == 0.0
    first = PRACTICE_PREFERENCE @ DOM.features(state, "robot", "PICK cheese storage")
    second = PRACTICE_PREFERENCE @ DOM.features(state, "robot", "PICK sauce storage")
    assert first > second


# --- rollouts, initial states, dicts -------------------------------------------------------------


def greedy(state, agent):
    """The first action with the highest goal reward."""
    return max(DOM.feasible_actions(state, agent), key=lambda a: DOM.goal_reward(state, agent, a))


@pytest.mark.parametrize("which", DOM.initial_state_ids)
def test_goal_greedy_agents_complete_every_pizza(which):
    state, steps = DOM.initial_state(which), 0
    targets = sum(n for _, n in state.recipe)
    while not DOM.is_complete(state):
        assert steps < 3 * targets, f"not complete after {steps} steps"
        state = DOM.step(state, greedy(state, "robot"), greedy(state, "human"))
        steps += 1


def test_initial_states_are_the_appendix_pizzas():
    assert DOM.initial_state_ids == ("combo", "hawaiian", "deluxe", "sausage", "meat", "practice")
    assert DOM.recipe_text(DOM.initial_state("hawaiian")) == (
        "1 cheese, 2 sauces, 1 ham, 1 pepperoni, 1 green pepper, 1 pineapple"
    )
    assert DOM.recipe_text(DOM.initial_state("practice")) == "2 cheeses, 2 sauces"
    with pytest.raises(ValueError, match="valid: combo, hawaiian"):
        DOM.initial_state("margherita")


def test_state_dict_round_trips_with_the_papers_location_names():
    state = arrange("deluxe", robot_from="workspace", robot_hand=["cheese3"], pizza=["sauce2"])
    data = DOM.state_to_dict(state)
    assert {"storage", "workspace", "pizza", "robot_hand", "human_hand", "recipe"} <= set(data)
    assert DOM.state_from_dict(data) == state


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"pizza": "ham"}, "pizza"),
        ({"sandwich": []}, "sandwich"),
        ({"recipe": {"bread": 1}}, "recipe"),
        ({"robot_hand_from": "pizza"}, "robot_hand_from"),
    ],
)
def test_bad_state_dict_names_the_field(change, field):
    data = DOM.state_to_dict(arrange(robot_hand=["ham"]))
    data.update(change)
    with pytest.raises(ValueError, match=field):
        DOM.state_from_dict(data)


def test_describe_prints_locations_alphabetically_and_the_pizza_in_order():
    state = arrange(pizza=["sauce2", "cheese1"], workspace=["ham", "blackolive"])
    lines = DOM.describe(state).splitlines()
    assert lines[0] == "- human_hand: (empty)"
    assert lines[1] == "- pizza: sauce2, cheese1"
    assert lines[4] == "- workspace: blackolive, ham"
