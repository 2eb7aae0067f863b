"""The paper's LLM prompt pieces of sandwich and block sorting (appendix "Prompts for LLM ...").

Each is a `PromptPieces` on its domain's plugin; `app.learning.prompts` assembles the prompt from
them and the text every domain shares (``{collaboration}``). Pizza has no printed prompt.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

from app.domains import sandwich
from app.domains.base import State
from app.domains.plugin import PromptPieces

__all__ = ["BLOCK_GOAL", "BLOCK_SORTING", "SANDWICH", "sandwich_goal_text"]

BLOCK_GOAL = "place all blocks into either the red bin or the green bin"

SANDWICH_INTRO = """\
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
{collaboration}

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

BLOCK_INTRO = """\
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

{collaboration}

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


def _sandwich_note(key: str) -> str:
    """The ingredient type the prompt appends to a sandwich action key ("meat")."""
    parts = key.split()
    return _SANDWICH_TYPES.get(re.sub(r"\d+$", "", parts[1]), "") if len(parts) >= 2 else ""


SANDWICH = PromptPieces(
    intro=SANDWICH_INTRO,
    goal_label="Sandwich recipe goal",
    goal_text=lambda state: sandwich_goal_text(state.recipe),
    action_note=_sandwich_note,
    dimension_text=lambda f: _SANDWICH_BELIEF.get(f, f.replace("_", " ")),
)


def _block_goal(state: State) -> str:
    return BLOCK_GOAL


BLOCK_SORTING = PromptPieces(
    intro=BLOCK_INTRO,
    goal_label="Block-sorting goal",
    goal_text=_block_goal,
    dimension_text=lambda f: f"{f.replace('_', ' ')} to red bin",
)
