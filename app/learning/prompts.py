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

from app.domains import get_plugin
from app.domains.plugin import PromptPieces

__all__ = [
    "VARIANTS",
    "PromptStep",
    "belief_lines",
    "build_prompt",
    "display_key",
    "parse_display_key",
    "prompt_pieces",
]

# variant name -> (with history, with belief)
VARIANTS: dict[str, tuple[bool, bool]] = {
    "llm": (False, False),
    "llm_h": (True, False),
    "llm_b": (False, True),
    "llm_hb": (True, True),
}


@dataclass(frozen=True)
class PromptStep:
    """One step as the prompt shows it: the state, both executed actions and the button press."""

    task: int  # 1-based task (episode) number within the domain
    step: int  # 0-based step within the task
    goal: str  # the domain's goal line, e.g. "1 cheese, 2 breads, ..."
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

def prompt_pieces(domain: str) -> PromptPieces:
    """`domain`'s prompt pieces; a domain without them raises ValueError (no LLM prompt)."""
    pieces = get_plugin(domain).prompts
    if pieces is None:
        raise ValueError(f"no LLM prompt for domain {domain!r} (its plugin has no 'prompts' "
                         "layer): evaluate it without the llm* methods")
    return pieces


def display_key(domain: str, key: str) -> str:
    """The action as the prompt prints it, with the domain's note ("PICK ham storage (meat)")."""
    note = prompt_pieces(domain).action_note(key) if key != "WAIT" else ""
    return f"{key} ({note})" if note else key


def parse_display_key(text: str) -> str:
    """Inverse of `display_key`: drop a trailing ``(type)`` the model may echo back."""
    return re.sub(r"\s*\([a-z]+\)\s*$", "", text.strip())


def _dimension_text(domain: str, feature: str) -> str:
    """How the belief section names one preference dimension."""
    return prompt_pieces(domain).dimension_text(feature)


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
    pieces = prompt_pieces(domain)
    if variant not in VARIANTS:
        raise ValueError(f"unknown LLM variant {variant!r}; valid: {', '.join(VARIANTS)}")
    with_history, with_belief = VARIANTS[variant]
    if with_belief and belief is None:
        raise ValueError(f"variant {variant!r} needs the belief lines")
    label = pieces.goal_label
    lines = [pieces.intro.replace("{collaboration}", _COLLABORATION), ""]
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
