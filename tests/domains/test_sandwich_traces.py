"""The paper's two printed sandwich traces (LLM-HB prompt) replay state by state."""

from __future__ import annotations

import pytest

from app.domains import get_domain
from tests.domains.paper_traces import INITIAL_OF_TASK, load_traces

DOM = get_domain("sandwich")
TRACES = load_traces("sandwich")
INITIAL = INITIAL_OF_TASK["sandwich"]  # prompt task -> the appendix initial state (its recipe)
UNORDERED = ("storage", "workspace")  # the prompts list these alphabetically
# The current step's state exactly as the paper prints it (Task 2, Step 4).
PRINTED_CURRENT = """\
- human_hand: (empty)
- robot_hand: (empty)
- sandwich: cheese2
- storage: bacon, beef_patty, bread_slice1, bread_slice2, bread_slice3, bread_slice4, cheese1, \
cheese4, cucumber1, cucumber2, cucumber3, ham, tomato1, tomato2
- workspace: cheese3"""


def _recorded(locations: dict[str, list[str]]) -> dict[str, list[str]]:
    """A trace state with storage and workspace order dropped (the sandwich keeps its order)."""
    return {
        loc: sorted(items) if loc in UNORDERED else list(items) for loc, items in locations.items()
    }


def _as_recorded(state) -> dict[str, list[str]]:
    data = DOM.state_to_dict(state)
    return _recorded({loc: data[loc] for loc in TRACES["tasks"][0]["steps"][0]["state"]})


def _replay(task: dict):
    """Replay `task` from its initial state, checking every recorded state; the final state."""
    state = DOM.initial_state(INITIAL[task["task"]])
    for step in task["steps"]:
        assert _as_recorded(state) == _recorded(step["state"]), (
            f"task {task['task']} {step['step']}"
        )
        state, blocked = DOM.step_outcome(state, step["robot"], step["human"])
        assert not blocked
    return state


@pytest.mark.parametrize("task", TRACES["tasks"], ids=lambda t: f"task{t['task']}")
def test_trace_replays_state_by_state(task):
    _replay(task)


@pytest.mark.parametrize("task", TRACES["tasks"], ids=lambda t: f"task{t['task']}")
def test_goal_text_matches_prompt(task):
    assert DOM.recipe_text(DOM.initial_state(INITIAL[task["task"]])) == task["goal"]


def test_task1_ends_complete_and_task2_does_not():
    first, second = TRACES["tasks"]
    assert DOM.is_complete(_replay(first))
    assert not DOM.is_complete(_replay(second))


def _current_state():
    current = TRACES["current"]
    state = _replay(TRACES["tasks"][1])
    assert _as_recorded(state) == _recorded(current["state"])
    return state, current


def test_current_step_unchosen_robot_actions_match_prompt():
    state, current = _current_state()
    keys = [a.key for a in DOM.feasible_actions(state, "robot")]
    assert [k for k in keys if k != current["robot"]] == current["unchosen_robot"]


def test_current_step_unchosen_human_actions_match_prompt():
    state, current = _current_state()
    keys = [a.key for a in DOM.feasible_actions(state, "human")]
    assert [k for k in keys if k != current["human"]] == current["unchosen_human"]


def test_current_step_executes_and_describe_prints_the_prompt_state():
    state, current = _current_state()
    assert DOM.describe(state) == PRINTED_CURRENT
    after = DOM.step(state, current["robot"], current["human"])
    assert DOM.state_to_dict(after)["human_hand"] == ["cheese3"]


@pytest.mark.parametrize("task", TRACES["tasks"], ids=lambda t: f"task{t['task']}")
def test_every_recorded_action_is_feasible_by_instance_key(task):
    state = DOM.initial_state(INITIAL[task["task"]])
    for step in task["steps"]:
        for agent in ("robot", "human"):
            assert DOM.legal(state, agent, step[agent]).verb == step[agent].split()[0]
        state = DOM.step(state, step["robot"], step["human"])


def _printed(state: dict[str, list[str]]) -> str:
    """A recorded state in the prompt's layout (the trace keeps the paper's printed order)."""
    return "\n".join(f"- {loc}: {', '.join(items) or '(empty)'}" for loc, items in state.items())


@pytest.mark.parametrize("task", TRACES["tasks"], ids=lambda t: f"task{t['task']}")
def test_describe_prints_every_recorded_state_as_the_prompt_does(task):
    state = DOM.initial_state(INITIAL[task["task"]])
    for step in task["steps"]:
        assert DOM.describe(state) == _printed(step["state"]), f"task {task['task']} {step['step']}"
        state = DOM.step(state, step["robot"], step["human"])
