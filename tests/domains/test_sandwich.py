"""Sandwich domain: every appendix reward case, feature signs, options, collapsing, collisions."""

from __future__ import annotations

import numpy as np
import pytest

from app.domains import Action, get_domain

DOM = get_domain("sandwich")
STEP = -0.3  # the appendix step cost, added to every case (spec-notes "Rewards")
FEATURES = DOM.feature_names


def arrange(which: int = 1, robot_from: str | None = None, **where: list[str]):
    """Initial state `which` with the named items moved to the named locations."""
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


FULL = ["ham", "bacon", "tomato1", "cucumber1"]
# (case, initial state, arrangement, agent, action key, the appendix's number)
CASES = [
    ("pick_needed_storage", 1, {}, "robot", "PICK ham storage", 2),
    ("put_needed_workspace", 1, {"robot_hand": ["ham"]}, "robot", "PUT ham workspace", 3),
    ("pick_needed_workspace", 1, {"workspace": ["ham"]}, "robot", "PICK ham workspace", -2),
    ("pick_needed_workspace_full", 1, {"workspace": FULL}, "robot", "PICK ham workspace", -0.1),
    ("put_needed_storage", 1, {"robot_hand": ["ham"]}, "robot", "PUT ham storage", -1),
    ("satisfied_toward", 1, {"sandwich": ["cheese1"]}, "robot", "PICK cheese storage", -5),
    ("satisfied_toward", 1, {"workspace": ["cheese1"]}, "robot", "PICK cheese storage", -5),
    (
        "satisfied_toward",
        1,
        {"sandwich": ["cheese1"], "robot_hand": ["cheese2"]},
        "robot",
        "PUT cheese2 workspace",
        -5,
    ),
    (
        "satisfied_away",
        1,
        {"sandwich": ["cheese1"], "robot_hand": ["cheese2"]},
        "robot",
        "PUT cheese2 storage",
        -3,
    ),
    (
        "satisfied_away",
        1,
        {"workspace": ["cheese1", "cheese2"]},
        "robot",
        "PICK cheese workspace",
        -3,
    ),
    ("nontarget_toward", 1, {}, "robot", "PICK beef_patty storage", -10),
    (
        "nontarget_toward",
        1,
        {"robot_hand": ["beef_patty"]},
        "robot",
        "PUT beef_patty workspace",
        -10,
    ),
    ("nontarget_away", 1, {"workspace": ["beef_patty"]}, "robot", "PICK beef_patty workspace", -2),
    ("nontarget_away", 1, {"robot_hand": ["beef_patty"]}, "robot", "PUT beef_patty storage", -2),
    ("wait_holding", 1, {"robot_hand": ["ham"]}, "robot", "WAIT", -5),
    ("wait_needed_unavailable", 1, {}, "robot", "WAIT", -5),
    ("wait", 6, {"workspace": ["bread_slice1", "cheese1", "ham", "tomato1"]}, "robot", "WAIT", 0),
    ("pick_needed", 1, {"workspace": ["ham"]}, "human", "PICK ham workspace", 2),
    ("put_needed_product", 1, {"human_hand": ["ham"]}, "human", "PUT ham sandwich", 3),
    ("put_needed_workspace", 1, {"human_hand": ["ham"]}, "human", "PUT ham workspace", -1),
    (
        "satisfied_toward",
        1,
        {"sandwich": ["cheese1"], "workspace": ["cheese2"]},
        "human",
        "PICK cheese2 workspace",
        -5,
    ),
    (
        "satisfied_toward",
        1,
        {"sandwich": ["cheese1"], "human_hand": ["cheese2"]},
        "human",
        "PUT cheese2 sandwich",
        -5,
    ),
    (
        "satisfied_away",
        1,
        {"sandwich": ["cheese1"], "human_hand": ["cheese2"]},
        "human",
        "PUT cheese2 workspace",
        -3,
    ),
    (
        "nontarget_toward",
        1,
        {"workspace": ["beef_patty"]},
        "human",
        "PICK beef_patty workspace",
        -10,
    ),
    (
        "nontarget_toward",
        1,
        {"human_hand": ["beef_patty"]},
        "human",
        "PUT beef_patty sandwich",
        -10,
    ),
    ("nontarget_away", 1, {"human_hand": ["beef_patty"]}, "human", "PUT beef_patty workspace", -2),
    ("wait", 1, {}, "human", "WAIT", 0),
]


@pytest.mark.parametrize(("case", "which", "where", "agent", "key", "number"), CASES)
def test_reward_case_has_the_papers_number(case, which, where, agent, key, number):
    state = arrange(which, **where)
    assert DOM.goal_case(state, agent, key) == case
    assert DOM.goal_reward(state, agent, key) == pytest.approx(STEP + number)


# A needed ham moved towards the sandwich while cheese, bread and veggie are still missing.
MEAT_FORWARD = {"cheese_before_meat": -1, "bread_before_meat": -1, "meat_before_veggie": 1}
FORWARD = {
    ("robot", "pick_needed_storage"),
    ("robot", "put_needed_workspace"),
    ("human", "pick_needed"),
    ("human", "put_needed_product"),
}


@pytest.mark.parametrize(("case", "which", "where", "agent", "key", "number"), CASES)
def test_reward_case_ordering_feature_signs(case, which, where, agent, key, number):
    state = arrange(which, **where)
    ordering = {k: v for k, v in phi(state, agent, key).items() if "before" in k}
    assert ordering == (MEAT_FORWARD if (agent, case) in FORWARD else {})


def test_cycling_a_workspace_item_back_is_penalised():
    state = arrange(1, robot_from="workspace", robot_hand=["ham"])
    assert DOM.goal_case(state, "robot", "PUT ham workspace") == "cycle_workspace"
    assert DOM.goal_reward(state, "robot", "PUT ham workspace") == pytest.approx(STEP - 4)
    ordering = {k: v for k, v in phi(state, "robot", "PUT ham workspace").items() if "before" in k}
    assert ordering == MEAT_FORWARD  # spec-notes: any put of a needed item into the workspace


def test_picking_from_the_workspace_remembers_the_source():
    state = DOM.step(arrange(1, workspace=["ham"]), "PICK ham workspace", "WAIT")
    assert DOM.state_to_dict(state)["robot_hand_from"] == "workspace"
    assert DOM.goal_reward(state, "robot", "PUT ham workspace") == pytest.approx(STEP - 4)
    back = DOM.step(state, "PUT ham storage", "WAIT")
    assert DOM.state_to_dict(back)["robot_hand_from"] is None


def test_completing_the_sandwich_earns_the_bonus():
    state = arrange(6, sandwich=["bread_slice1", "cheese1", "ham"], human_hand=["tomato1"])
    assert DOM.goal_reward(state, "human", "PUT tomato1 sandwich") == pytest.approx(STEP + 3 + 10)
    assert not DOM.is_complete(state)
    assert DOM.is_complete(DOM.step(state, "WAIT", "PUT tomato1 sandwich"))


@pytest.mark.parametrize(("location", "number"), [("workspace", -1), ("sandwich", -2)])
def test_placing_without_holding_has_the_papers_number(location, number):
    never_offered = Action(f"PUT {location}", "PUT", None, location)
    state = DOM.initial_state(1)
    assert never_offered not in DOM.feasible_actions(state, "human")
    assert DOM.goal_reward(state, "human", never_offered) == pytest.approx(STEP + number)


# --- features ------------------------------------------------------------------------------------


def test_moving_needed_cheese_first_supports_every_cheese_ordering():
    ordering = phi(DOM.initial_state(1), "robot", "PICK cheese storage")
    assert {k: v for k, v in ordering.items() if "before" in k} == {
        "cheese_before_bread": 1,
        "cheese_before_meat": 1,
        "cheese_before_veggie": 1,
    }


def test_moving_needed_meat_violates_orders_that_put_meat_later():
    state = arrange(1, workspace=["ham"])
    got = {k: v for k, v in phi(state, "human", "PICK ham workspace").items() if "before" in k}
    assert got == {"cheese_before_meat": -1, "bread_before_meat": -1, "meat_before_veggie": 1}


def test_orderings_with_a_finished_type_are_zero():
    state = arrange(1, sandwich=["cheese1"])  # the one cheese is on the sandwich
    got = {k: v for k, v in phi(state, "robot", "PICK ham storage").items() if "before" in k}
    assert got == {"bread_before_meat": -1, "meat_before_veggie": 1}


@pytest.mark.parametrize(
    ("where", "agent", "key"),
    [
        ({"workspace": ["ham"]}, "robot", "PICK ham workspace"),
        ({"robot_hand": ["ham"]}, "robot", "PUT ham storage"),
        ({"sandwich": ["cheese1"]}, "robot", "PICK cheese storage"),
        ({}, "robot", "PICK beef_patty storage"),
        ({"human_hand": ["ham"]}, "human", "PUT ham workspace"),
        ({}, "robot", "WAIT"),
    ],
)
def test_actions_not_moving_a_needed_item_forward_have_zero_ordering(where, agent, key):
    assert not [k for k in phi(arrange(1, **where), agent, key) if "before" in k]


def test_workspace_features_follow_the_post_action_size():
    state = arrange(1, workspace=["ham", "bacon"], robot_hand=["tomato1"])
    got = {k: v for k, v in phi(state, "robot", "PUT tomato1 workspace").items() if "size" in k}
    assert got == {
        "workspace_size_le0": -1,
        "workspace_size_le1": -1,
        "workspace_size_le2": -1,
        "workspace_size_le3": 1,
    }
    took = {k: v for k, v in phi(state, "human", "PICK ham workspace").items() if "size" in k}
    assert took == {k: (1 if k.endswith(("le1", "le2", "le3")) else -1) for k in got}


def test_thresholds_at_or_above_the_remaining_targets_are_zero():
    state = arrange(6, sandwich=["bread_slice1", "cheese1"], workspace=["ham"])  # 2 remain
    got = {k: v for k, v in phi(state, "robot", "WAIT").items() if "size" in k}
    assert got == {"workspace_size_le0": -1, "workspace_size_le1": 1}


def test_features_are_shaped_and_callers_cannot_corrupt_them():
    state = DOM.initial_state(1)
    f = DOM.features(state, "robot", "PICK ham storage")
    assert f.shape == (10,)
    f[:] = 7.0
    assert DOM.features(state, "robot", "PICK ham storage")[0] == 0.0


# --- preference options --------------------------------------------------------------------------

PICK = {
    "bread": "PICK bread_slice storage",
    "cheese": "PICK cheese storage",
    "meat": "PICK ham storage",
    "veggie": "PICK tomato storage",
}
# option -> (earlier type, later type) pairs its words state
ORDERS = {
    "A": [("bread", "cheese"), ("cheese", "veggie"), ("veggie", "meat"), ("bread", "meat")],
    "B": [("bread", "meat"), ("meat", "veggie"), ("bread", "veggie")],
    "C": [("cheese", "meat"), ("meat", "bread"), ("meat", "veggie"), ("cheese", "bread")],
    "D": [("veggie", "meat")],
}


def test_feature_names_are_the_papers_order():
    assert FEATURES == (
        "cheese_before_bread",
        "cheese_before_meat",
        "cheese_before_veggie",
        "bread_before_meat",
        "bread_before_veggie",
        "meat_before_veggie",
        "workspace_size_le0",
        "workspace_size_le1",
        "workspace_size_le2",
        "workspace_size_le3",
    )


PAPER_WORDS = {
    "A": "Bread before cheese before veggie before meat",
    "B": "Bread before meat before veggie",
    "C": "Cheese before meat before bread and veggie",
    "D": "Veggie before meat",
    "E": "Prefer more than two ingredients in the workspace",
    "F": "Prefer at most two ingredients in the workspace",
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
    state = DOM.initial_state(1)
    for early, late in ORDERS[option]:
        first = w @ DOM.features(state, "robot", PICK[early])
        second = w @ DOM.features(state, "robot", PICK[late])
        assert first > second, (option, early, late)


@pytest.mark.parametrize(("option", "more"), [("E", True), ("F", False)])
def test_workspace_options_prefer_the_size_their_words_say(option, more):
    w = DOM.preference_options[option]
    state = arrange(1, workspace=["ham", "bacon"], robot_hand=["tomato1"])  # 2 -> 3 or stay 2
    fuller = w @ DOM.features(state, "robot", "PUT tomato1 workspace")
    emptier = w @ DOM.features(state, "robot", "PUT tomato1 storage")
    assert (fuller > emptier) if more else (emptier > fuller)


# --- actions, collapsing, collisions -------------------------------------------------------------


def test_robot_holding_may_put_back_or_stage_then_wait():
    state = arrange(1, robot_hand=["cheese2"])
    keys = [a.key for a in DOM.feasible_actions(state, "robot")]
    assert keys == ["PUT cheese2 storage", "PUT cheese2 workspace", "WAIT"]
    full = arrange(1, robot_hand=["cheese2"], workspace=FULL)
    assert [a.key for a in DOM.feasible_actions(full, "robot")] == ["PUT cheese2 storage", "WAIT"]


def test_human_holding_may_return_or_add_then_wait():
    state = arrange(1, human_hand=["ham"])
    keys = [a.key for a in DOM.feasible_actions(state, "human")]
    assert keys == ["PUT ham workspace", "PUT ham sandwich", "WAIT"]


def test_collapsed_key_moves_the_lowest_instance_and_instance_keys_work():
    state = DOM.initial_state(1)
    assert "PICK cheese3 storage" not in [a.key for a in DOM.feasible_actions(state, "robot")]
    low = DOM.step(state, "PICK cheese storage", "WAIT")
    assert DOM.state_to_dict(low)["robot_hand"] == ["cheese1"]
    chosen = DOM.step(state, "PICK cheese3 storage", "WAIT")
    assert DOM.state_to_dict(chosen)["robot_hand"] == ["cheese3"]
    assert DOM.goal_reward(state, "robot", "PICK cheese3 storage") == DOM.goal_reward(
        state, "robot", "PICK cheese storage"
    )


def test_both_picking_the_only_item_blocks_the_robot():
    state = arrange(1, workspace=["cheese1"])
    after, blocked = DOM.step_outcome(state, "PICK cheese1 workspace", "PICK cheese1 workspace")
    data = DOM.state_to_dict(after)
    assert blocked and data["human_hand"] == ["cheese1"] and data["robot_hand"] == []
    assert DOM.step(state, "PICK cheese1 workspace", "PICK cheese1 workspace") == after


def test_both_picking_a_collapsed_kind_take_different_instances():
    state = arrange(1, workspace=["cheese1", "cheese2"])
    after, blocked = DOM.step_outcome(state, "PICK cheese workspace", "PICK cheese workspace")
    data = DOM.state_to_dict(after)
    assert not blocked and data["human_hand"] == ["cheese1"] and data["robot_hand"] == ["cheese2"]


def test_both_filling_the_last_slot_blocks_the_robot():
    state = arrange(
        1, workspace=["ham", "bacon", "tomato1"], robot_hand=["cheese1"], human_hand=["cucumber1"]
    )
    after, blocked = DOM.step_outcome(state, "PUT cheese1 workspace", "PUT cucumber1 workspace")
    data = DOM.state_to_dict(after)
    assert blocked and data["robot_hand"] == ["cheese1"] and len(data["workspace"]) == 4


def test_illegal_action_lists_the_legal_keys():
    state = DOM.initial_state(1)
    with pytest.raises(ValueError, match="legal: .*PICK ham storage.*WAIT"):
        DOM.step(state, "PICK ham workspace", "WAIT")
    with pytest.raises(ValueError, match="illegal human action 'PICK ham storage'"):
        DOM.step(state, "WAIT", "PICK ham storage")
    with pytest.raises(ValueError, match="legal"):
        DOM.goal_reward(state, "robot", "PICK cheese9 storage")
    with pytest.raises(ValueError, match="unknown agent"):
        DOM.feasible_actions(state, "dog")


def test_step_does_not_mutate_and_keeps_placement_order():
    state = arrange(1, human_hand=["ham"], sandwich=["cheese1"])
    before = DOM.state_to_dict(state)
    after = DOM.step(state, "WAIT", "PUT ham sandwich")
    assert DOM.state_to_dict(state) == before
    assert DOM.state_to_dict(after)["sandwich"] == ["cheese1", "ham"]


# --- greedy rollouts and initial states ----------------------------------------------------------


def greedy(state, agent):
    """The first action with the highest goal reward."""
    return max(DOM.feasible_actions(state, agent), key=lambda a: DOM.goal_reward(state, agent, a))


@pytest.mark.parametrize("which", DOM.initial_state_ids)
def test_goal_greedy_agents_complete_every_initial_state(which):
    state, steps = DOM.initial_state(which), 0
    targets = sum(n for _, n in state.recipe)
    while not DOM.is_complete(state):
        assert steps < 3 * targets, f"not complete after {steps} steps"
        state = DOM.step(state, greedy(state, "robot"), greedy(state, "human"))
        steps += 1


def test_initial_states_are_the_appendix_recipes():
    assert DOM.initial_state_ids == ("1", "2", "3", "4", "5", "6")
    assert DOM.recipe_text(DOM.initial_state(5)) == "1 cheese, 2 breads, 2 tomatoes, 1 cucumber"
    assert DOM.recipe_text(DOM.initial_state("6")) == "1 cheese, 1 bread, 1 ham, 1 tomato"
    data = DOM.state_to_dict(DOM.initial_state(3))
    assert len(data["storage"]) == 16 and not data["workspace"] and not data["sandwich"]
    with pytest.raises(ValueError, match="valid: 1, 2, 3, 4, 5, 6"):
        DOM.initial_state(7)


# --- dicts ---------------------------------------------------------------------------------------


def test_state_dict_round_trips():
    for state in (
        DOM.initial_state(2),
        arrange(4, robot_from="workspace", robot_hand=["ham"], sandwich=["cheese2", "bacon"]),
        arrange(5, workspace=["tomato2", "bread_slice3"], human_hand=["cheese4"]),
    ):
        data = DOM.state_to_dict(state)
        assert DOM.state_from_dict(data) == state
        assert set(data) == {
            "storage",
            "workspace",
            "sandwich",
            "robot_hand",
            "human_hand",
            "recipe",
            "robot_hand_from",
            "name",
        }


def _bad(**changes):
    data = DOM.state_to_dict(DOM.initial_state(1))
    data.update(changes)
    return data


@pytest.mark.parametrize(
    ("data", "field"),
    [
        (_bad(workspace="ham"), "workspace"),
        (_bad(storage=DOM.state_to_dict(DOM.initial_state(1))["storage"][1:]), "bacon"),
        (_bad(sandwich=["bacon"]), "sandwich"),
        (_bad(sandwich=["pickle"]), "sandwich"),
        (_bad(recipe={"pickle": 1}), "recipe"),
        (_bad(recipe={"cheese": 5}), "recipe"),
        (_bad(recipe={}), "recipe"),
        (_bad(name=3), "name"),
        (_bad(colour="red"), "colour"),
        (_bad(robot_hand_from="workspace"), "robot_hand_from"),
    ],
)
def test_bad_state_dict_names_the_field(data, field):
    with pytest.raises(ValueError, match=field):
        DOM.state_from_dict(data)


def test_hand_and_workspace_capacities_are_checked():
    base = DOM.state_to_dict(DOM.initial_state(1))
    two = dict(base, storage=base["storage"][2:], robot_hand=base["storage"][:2])
    with pytest.raises(ValueError, match="robot_hand"):
        DOM.state_from_dict(two)
    five = dict(base, storage=base["storage"][5:], workspace=base["storage"][:5])
    with pytest.raises(ValueError, match="workspace"):
        DOM.state_from_dict(five)
    missing = {k: v for k, v in base.items() if k != "human_hand"}
    with pytest.raises(ValueError, match="human_hand"):
        DOM.state_from_dict(missing)
