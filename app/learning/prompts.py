"""The LLM baselines' prompts (appendix "Prompts for LLM Baselines"), filled from a step history.

The paper prints the ``LLM-HB`` prompt for both tasks; the other baselines "use the same prompt
structure but remove the corresponding information parts": ``LLM`` drops history and belief,
``LLM-H`` drops the belief, ``LLM-B`` drops the history. The final instruction sentence names the
information the model was given, so for the reduced variants the clause about the removed part is
dropped from that sentence too (the only wording not printed in the paper; docs/learning_sim.md).

Layout as printed: ``\\hspace*{0.64em}`` is two spaces, ``1.28em`` four, ``\\par\\smallskip`` an
empty line; bold lines are plain text (the model receives plain text).
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from app.domains import sandwich
from app.domains.recipe import kind_of

__all__ = [
    "VARIANTS",
    "PromptStep",
    "belief_lines",
    "build_prompt",
    "display_key",
    "parse_display_key",
    "sandwich_goal_text",
]

# variant name -> (with history, with belief)
VARIANTS: dict[str, tuple[bool, bool]] = {
    "llm": (False, False),
    "llm_h": (True, False),
    "llm_b": (False, True),
    "llm_hb": (True, True),
}

BLOCK_GOAL = "place all blocks into either the red bin or the green bin"


@dataclass(frozen=True)
class PromptStep:
    """One step as the prompt shows it: the state, both executed actions and the button press."""

    task: int  # 1-based task (episode) number within the domain
    step: int  # 0-based step within the task
    goal: str  # "1 cheese, 2 breads, ..." (sandwich) or BLOCK_GOAL
    state_lines: tuple[str, ...]  # "human_hand: (empty)", "storage: bacon, ham", ...
    robot: str  # executed robot action key
    human: str  # executed human action key
    feedback: bool | None  # explicit feedback on the robot action; None = not given
    unchosen_robot: tuple[str, ...] = ()
    unchosen_human: tuple[str, ...] = ()


# Printed word for word in both tasks' prompts (appendix).
_COLLABORATION = """\
In each step, you (Robot) and the human act simultaneously.
The human also gives explicit binary feedback (positive or negative) on your executed action.

The objective of the collaboration is to achieve the task goal efficiently while also ensuring \
that robot and human actions align with the human's preference for how the task should be \
performed.

In the collaboration, the human has a fixed latent preference that defines how the goal should be \
achieved, and the human consistently follows this preference when selecting actions and providing \
feedback.
The human's actions and explicit binary feedback to you reflect both task-goal progress and this \
preference."""

_SANDWICH_INTRO = f"""\
You are a robot collaborating with a human to make a sandwich together.

In the environment, there are three areas: the storage, the workspace, and the sandwich area.

The storage initially contains ingredient instances from four ingredient types: cheese, bread, \
meat, and veggies.
These ingredients are selected and used to make the sandwich.

The workspace starts empty. You (Robot) can:
- PICK ingredients from storage to your hand,
- PUT ingredients from your hand to workspace,
- PICK ingredients from workspace to your hand,
- PUT ingredients from your hand back to storage,
- WAIT.
The workspace can contain at most 4 ingredients.

The human can:
- PICK ingredients from workspace,
- PUT ingredients from hand to sandwich,
- PUT ingredients from hand back to workspace,
- WAIT.

You can only reach storage/workspace. The human can only reach workspace/sandwich.
{_COLLABORATION}

The goal of each sandwich-making task is to complete a specific target sandwich in as few steps as \
possible, and the task goal may change when a new task begins.

The human's preference over the collaboration specifies how the target sandwich should be made, \
and this preference does not change across tasks.
In particular, the human cares about the following aspects of the collaboration:

1) The order in which ingredient types are used (6 dimensions):
- cheese before bread
- cheese before meat
- cheese before veggie
- bread before meat
- bread before veggie
- meat before veggie
Here, ingredient types are cheese, bread, meat, and veggie. Each dimension reflects whether one \
ingredient type should generally be completed before another.
Example: 'cheese before bread' means required cheese ingredients should be placed before required \
bread ingredients.

2) How full the workspace should be during collaboration (4 dimensions):
- whether the human prefers the workspace to contain at most 0 ingredients,
- at most 1 ingredient,
- at most 2 ingredients,
- or at most 3 ingredients, whenever possible.

In each task, you know the target sandwich recipe goal, but you do not know the human's latent \
preference. Infer it from interaction history and feedback."""

_BLOCK_INTRO = f"""\
You are a robot collaborating with a human to sort the blocks on the table together.

In the environment, there are nine unique blocks:
- blue square
- blue polygon
- blue trapezoid
- pink square
- pink polygon
- pink trapezoid
- yellow square
- yellow polygon
- yellow trapezoid

From left to right, there are five areas: left panel, red bin, middle panel, green bin, right panel.

The blocks are initially placed in the left panel, the middle panel, or the right panel.

You can only reach the left panel, the middle panel, and the red bin.
The human can only reach the middle panel, the right panel, and the green bin.
The middle panel can be reached by both you and the human.

Both you and the human can pick blocks from and place blocks into reachable areas. All areas can \
contain any number of blocks.

{_COLLABORATION}

The goal of each block-sorting task is to place all blocks into either the red bin or the green \
bin in as few steps as possible.

The human's preference over the collaboration specifies how the blocks should be sorted, and this \
preference does not change across tasks.
In particular, the human cares about which bin each block should be sorted into.

There are 9 preference dimensions, one for each unique block type:
- blue square
- blue trapezoid
- blue polygon
- pink square
- pink trapezoid
- pink polygon
- yellow square
- yellow trapezoid
- yellow polygon
For each block type, a positive preference means the human prefers that block in the red bin, \
while a negative preference means the human prefers that block in the green bin.

In each task, you know the sorting goal, but you do not know the human's latent preference. Infer \
it from interaction history and feedback."""

_LABEL_RULES = """\
Label each unchosen action as:
- accepted: accepted behavior with respect to both task-goal progress and inferred human \
preference.
- rejected: rejected behavior with respect to task-goal progress and/or inferred human preference.

Rules:
1) Only include unique action keys from the provided unchosen actions of you ("Robot") and the \
human ("Human").
2) Every label must be exactly 'accepted' or 'rejected'.
3) Return JSON only."""

_INSTRUCTION = (
    "Now, based on the {basis}, predict the human feedback for each action that you and the "
    "human did not choose, in the CURRENT step only, considering both the task goal and the "
    "human's preference."
)
_BASIS = {
    (True, True): "collaboration history (states, actions, human feedback), and the latest belief "
    "over the human's preference before the CURRENT step",
    (True, False): "collaboration history (states, actions, human feedback)",
    (False, True): "CURRENT step (state, actions, human feedback), and the latest belief over the "
    "human's preference before the CURRENT step",
    (False, False): "CURRENT step (state, actions, human feedback)",
}

_DOMAINS = {
    "sandwich": (_SANDWICH_INTRO, "Sandwich recipe goal"),
    "block_sorting": (_BLOCK_INTRO, "Block-sorting goal"),
}

# Sandwich item kind or goal class -> ingredient type printed after each action key,
# "PICK ham storage (meat)"; the domain's own tables (app/domains/sandwich.py).
_SANDWICH_TYPES = {
    **sandwich.CLASS_TYPE,
    **{kind: sandwich.CLASS_TYPE[c] for kind, c in sandwich.GOAL_CLASS.items()},
}

# Recipe goal classes in the order the sandwich prompt lists them, with singular/plural words;
# an item kind that names its class differently (bread_slice -> bread) is accepted as an alias.
_SANDWICH_GOAL_WORDS = sandwich.CLASS_WORDS
_GOAL_ALIASES = {kind: c for kind, c in sandwich.GOAL_CLASS.items() if kind != c}

# Belief dimension wording per feature name (prompt "Latest belief over preference ...").
_SANDWICH_BELIEF = {
    "workspace_size_le0": "workspace at most 0 ingredients",
    "workspace_size_le1": "workspace at most 1 ingredient",
    "workspace_size_le2": "workspace at most 2 ingredients",
    "workspace_size_le3": "workspace at most 3 ingredients",
}


def display_key(domain: str, key: str) -> str:
    """The action as the prompt prints it: sandwich keys get their ingredient type appended."""
    parts = key.split()
    if domain != "sandwich" or len(parts) < 2:
        return key
    kind = _SANDWICH_TYPES.get(kind_of(parts[1]))
    return f"{key} ({kind})" if kind else key


def parse_display_key(text: str) -> str:
    """Inverse of `display_key`: drop a trailing ``(type)`` the model may echo back."""
    return re.sub(r"\s*\([a-z]+\)\s*$", "", text.strip())


def sandwich_goal_text(recipe: Sequence[tuple[str, int]]) -> str:
    """`Sandwich recipe goal` words from (goal class, count) pairs, in the prompt's class order."""
    counts = {_GOAL_ALIASES.get(name, name): n for name, n in recipe}
    unknown = set(counts) - set(_SANDWICH_GOAL_WORDS)
    if unknown:
        known = ", ".join(_SANDWICH_GOAL_WORDS)
        raise ValueError(f"unknown recipe classes {sorted(unknown)}; known: {known}")
    words = []
    for name, (one, many) in _SANDWICH_GOAL_WORDS.items():
        n = counts.get(name, 0)
        if n:
            words.append(f"{n} {one if n == 1 else many}")
    return ", ".join(words)


def _dimension_text(domain: str, feature: str) -> str:
    """How the belief section names one preference dimension."""
    if domain == "sandwich":
        return _SANDWICH_BELIEF.get(feature, feature.replace("_", " "))
    return f"{feature.replace('_', ' ')} to red bin"


def belief_lines(
    domain: str,
    samples: np.ndarray,
    feature_names: Sequence[str],
    strong: float | None = None,
) -> list[str]:
    """Per dimension, how many belief samples strongly/weakly accept or reject it.

    The paper does not give the cut between weak and strong; we call a component strong when its
    magnitude exceeds an equal share of the unit norm, 1/sqrt(d) (override with `strong`). A
    component of exactly zero counts as a weak accept.
    """
    samples = np.atleast_2d(np.asarray(samples, dtype=float))
    k, d = samples.shape
    cut = 1.0 / math.sqrt(d) if strong is None else strong
    lines = []
    for j, feature in enumerate(feature_names):
        col = samples[:, j]
        counts = (
            int(np.sum(col > cut)),
            int(np.sum((col >= 0) & (col <= cut))),
            int(np.sum((col < 0) & (col >= -cut))),
            int(np.sum(col < -cut)),
        )
        lines.append(
            f"- {_dimension_text(domain, feature)}: {counts[0]}/{k} strong accept, "
            f"{counts[1]}/{k} weak accept, {counts[2]}/{k} weak reject, "
            f"{counts[3]}/{k} strong reject"
        )
    return lines


def _feedback_word(feedback: bool | None) -> str:
    """positive / negative, or "none" when the participant gave no explicit feedback."""
    if feedback is None:
        return "none"
    return "positive" if feedback else "negative"


def _history_step(domain: str, step: PromptStep) -> list[str]:
    """A past step: state, executed actions and the button press (no labels, as printed)."""
    return [
        f"Step {step.step}",
        "  State:",
        *(f"    - {line}" for line in step.state_lines),
        "  Executed actions:",
        f"    - You (Robot): {display_key(domain, step.robot)}",
        f"    - Human: {display_key(domain, step.human)}",
        f"  Human explicit feedback for your action: {_feedback_word(step.feedback)}",
    ]


def _history(domain: str, label: str, past: Sequence[PromptStep]) -> list[str]:
    """The "Below is the history ..." section, one block per task."""
    lines = ["Below is the history of the collaboration tasks between you and the human:", ""]
    task = None
    for step in past:
        if step.task != task:
            task = step.task
            lines += [f"Task {task}:", f"{label}: {step.goal}", ""]
        lines += [*_history_step(domain, step), ""]
    return lines


def _json_shape(domain: str, robot: Sequence[str], human: Sequence[str]) -> list[str]:
    """The expected answer with "accepted|rejected" placeholders."""
    lines = ["{"]
    for name, keys, last in (("Robot", robot, False), ("Human", human, True)):
        lines.append(f'  "{name}": {{')
        for i, key in enumerate(keys):
            comma = "," if i < len(keys) - 1 else ""
            lines.append(f'    "{display_key(domain, key)}": "accepted|rejected"{comma}')
        lines.append("  }" if last else "  },")
    lines.append("}")
    return lines


def _action_list(domain: str, keys: Sequence[str]) -> str:
    """Comma-separated displayed keys; "(none)" when an agent had no alternative."""
    return ", ".join(display_key(domain, k) for k in keys) or "(none)"


def build_prompt(
    domain: str,
    variant: str,
    current: PromptStep,
    past: Sequence[PromptStep] = (),
    belief: Sequence[str] | None = None,
) -> str:
    """The full prompt text for one step; `past` and `belief` are used only if `variant` has them.

    `belief` is the list from `belief_lines` (the belief *before* the current step's update).
    """
    if domain not in _DOMAINS:
        raise ValueError(f"no LLM prompt for domain {domain!r}; available: {', '.join(_DOMAINS)}")
    if variant not in VARIANTS:
        raise ValueError(f"unknown LLM variant {variant!r}; valid: {', '.join(VARIANTS)}")
    with_history, with_belief = VARIANTS[variant]
    if with_belief and belief is None:
        raise ValueError(f"variant {variant!r} needs the belief lines")
    intro, label = _DOMAINS[domain]
    lines = [intro, ""]
    if with_history and past:
        lines += _history(domain, label, past)
    lines += [
        f"Current step (Task {current.task}, Step {current.step}):",
        "",
        f"{label}: {current.goal}",
        "",
        "- State:",
        *(f"    - {line}" for line in current.state_lines),
        "- Executed actions:",
        f"    - You (Robot): {display_key(domain, current.robot)}",
        f"    - Human: {display_key(domain, current.human)}",
        f"- Human explicit feedback for your action: {_feedback_word(current.feedback)}",
        "",
    ]
    if with_belief:
        lines += [
            "Latest belief over preference before incorporating the CURRENT step:",
            *belief,
            "",
        ]
    lines += [
        "- The unchosen actions:",
        f"  Your unchosen actions: {_action_list(domain, current.unchosen_robot)}",
        f"  Human unchosen actions: {_action_list(domain, current.unchosen_human)}",
        "",
        _INSTRUCTION.format(basis=_BASIS[(with_history, with_belief)]),
        "",
        _LABEL_RULES,
        "",
        "Return STRICT JSON only with this shape:",
        *_json_shape(domain, current.unchosen_robot, current.unchosen_human),
    ]
    return "\n".join(lines)
