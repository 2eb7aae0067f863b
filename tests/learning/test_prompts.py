"""The LLM-HB prompts rebuilt from the paper's traces equal the paper's printed prompts.

The paper text is normalised from LaTeX only as far as typesetting requires: ``\\_`` -> ``_``,
``\\{``/``\\}`` -> braces, ``\\textbar{}`` -> ``|``, ``\\hspace*{0.64em}`` -> two spaces
(1.28em four), ``\\par\\smallskip`` -> an empty line; the font switches (``\\ttfamily``,
bold) are dropped.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from app.domains.paper_prompts import BLOCK_GOAL, sandwich_goal_text
from app.learning.prompts import (
    PromptStep,
    belief_lines,
    build_prompt,
    display_key,
    parse_display_key,
)

DATA = Path(__file__).resolve().parents[1] / "data"
SHARED = Path("/work/shared")


def _first(*candidates: Path) -> Path:
    """The first existing path (the repo's tests/data copy, then the shared spec folder)."""
    return next((p for p in candidates if p.exists()), candidates[0])


PAPER = _first(DATA / "implied-paper.tex", SHARED / "paper" / "implied-paper.tex")
TRACES = _first(DATA / "paper_traces.json", SHARED / "data" / "paper_traces.json")
pytestmark = pytest.mark.skipif(
    not (PAPER.exists() and TRACES.exists()), reason=f"needs {PAPER} and {TRACES}"
)

_LINE = re.compile(
    r"\\noindent\\hspace\*\{([\d.]+)em\}\{\\(?:ttfamily|normalfont\\bfseries) (.*)\}\\par"
)


def _unescape(text: str) -> str:
    """Undo the LaTeX escapes the prompt boxes use."""
    for tex, plain in ((r"\textbar{}", "|"), (r"\_", "_"), (r"\{", "{"), (r"\}", "}")):
        text = text.replace(tex, plain)
    return text


def paper_prompts() -> list[str]:
    """The two printed prompt boxes (sandwich, block sorting) as plain text."""
    tex = PAPER.read_text()
    boxes = re.findall(r"\\begin\{promptbox\}(.*?)\\end\{promptbox\}", tex, re.S)
    prompts = []
    for box in boxes:
        lines = []
        for raw in box.splitlines():
            raw = raw.strip()
            match = _LINE.fullmatch(raw)
            if match:
                indent = round(float(match[1]) / 0.32)
                lines.append(" " * indent + _unescape(match[2]))
            elif raw == r"\par\smallskip":
                lines.append("")
        prompts.append("\n".join(lines))
    return prompts


def _state_lines(state: dict) -> tuple[str, ...]:
    """Trace state (location -> items, already in printed order) as prompt lines."""
    return tuple(f"{loc}: {', '.join(items) or '(empty)'}" for loc, items in state.items())


def _steps(domain: str) -> tuple[list[PromptStep], PromptStep, list[str]]:
    """The past steps, the current step and the printed belief lines of one trace."""
    trace = json.loads(TRACES.read_text())[domain]
    past = []
    for task in trace["tasks"]:
        goal = task["goal"]
        for step in task["steps"]:
            past.append(
                PromptStep(
                    task["task"], step["step"], goal, _state_lines(step["state"]),
                    step["robot"], step["human"], step["feedback"] == "positive",
                )
            )
    cur = trace["current"]
    current = PromptStep(
        past[-1].task, cur["step"], past[-1].goal, _state_lines(cur["state"]), cur["robot"],
        cur["human"], cur["feedback"] == "positive", tuple(cur["unchosen_robot"]),
        tuple(cur["unchosen_human"]),
    )
    return past, current, [f"- {line}" for line in cur["belief"]]


@pytest.mark.parametrize("index, domain", [(0, "sandwich"), (1, "block_sorting")])
def test_llm_hb_prompt_equals_paper(index: int, domain: str) -> None:
    past, current, belief = _steps(domain)
    built = build_prompt(domain, "llm_hb", current, past, belief)
    expected = paper_prompts()[index]
    assert built.splitlines() == expected.splitlines()


def test_goal_text_from_recipe_matches_paper() -> None:
    # initial states 1 and 2 of the appendix, in the appendix's own order
    one = [("bread", 2), ("cheese", 1), ("ham", 1), ("bacon", 1), ("tomato", 1), ("cucumber", 1)]
    two = [("bread", 2), ("cheese", 2), ("beef", 1), ("tomato", 1), ("cucumber", 1)]
    assert sandwich_goal_text(one) == "1 cheese, 2 breads, 1 bacon, 1 ham, 1 tomato, 1 cucumber"
    assert sandwich_goal_text(two) == "2 cheeses, 2 breads, 1 beef patty, 1 tomato, 1 cucumber"
    with pytest.raises(ValueError, match="unknown recipe classes"):
        sandwich_goal_text([("olive", 1)])


def test_reduced_variants_drop_their_parts() -> None:
    past, current, belief = _steps("sandwich")
    full = build_prompt("sandwich", "llm_hb", current, past, belief)
    only_h = build_prompt("sandwich", "llm_h", current, past, belief)
    only_b = build_prompt("sandwich", "llm_b", current, past, belief)
    bare = build_prompt("sandwich", "llm", current, past, belief)
    history, belief_head = "Below is the history", "Latest belief over preference"
    assert history in full and belief_head in full
    assert history in only_h and belief_head not in only_h
    assert history not in only_b and belief_head in only_b
    assert history not in bare and belief_head not in bare
    for prompt in (only_h, only_b, bare):  # same structure otherwise: intro and closing kept
        assert prompt.startswith(full[:200]) and prompt.endswith(full[-400:])
    assert "latest belief" not in only_h.split("Now, based on")[1].split("\n")[0]


def test_bad_inputs_raise() -> None:
    _, current, _ = _steps("block_sorting")
    with pytest.raises(ValueError, match="no LLM prompt for domain 'pizza'"):
        build_prompt("pizza", "llm", current)
    with pytest.raises(ValueError, match="unknown LLM variant"):
        build_prompt("block_sorting", "llm_x", current)
    with pytest.raises(ValueError, match="needs the belief"):
        build_prompt("block_sorting", "llm_b", current)


def test_display_keys_round_trip() -> None:
    assert display_key("sandwich", "PICK cheese3 workspace") == "PICK cheese3 workspace (cheese)"
    assert display_key("sandwich", "PICK bread_slice storage") == "PICK bread_slice storage (bread)"
    assert display_key("sandwich", "WAIT") == "WAIT"
    assert display_key("block_sorting", "PLACE blue_polygon red") == "PLACE blue_polygon red"
    for key in ("PUT beef_patty workspace", "WAIT", "PICK tomato storage"):
        assert parse_display_key(display_key("sandwich", key)) == key


def test_belief_lines_count_samples_per_category() -> None:
    d = 9
    cut = 1 / np.sqrt(d)
    samples = np.zeros((4, d))
    samples[:, 0] = [cut + 0.1, cut - 0.1, -cut + 0.1, -cut - 0.1]
    names = ["blue_square"] + [f"f{j}" for j in range(1, d)]
    lines = belief_lines("block_sorting", samples, names)
    assert lines[0] == (
        "- blue square to red bin: 1/4 strong accept, 1/4 weak accept, 1/4 weak reject, "
        "1/4 strong reject"
    )
    assert lines[1].endswith(
        "0/4 strong accept, 4/4 weak accept, 0/4 weak reject, 0/4 strong reject"
    )
    unit = np.array([[0.8, -0.6], [0.8, -0.6]])  # cut 1/sqrt(2) ~ 0.707: strong, weak
    sandwich = belief_lines("sandwich", unit, ["cheese_before_bread", "workspace_size_le1"])
    assert sandwich[0].startswith("- cheese before bread: 2/2 strong accept, 0/2 weak accept")
    assert sandwich[1] == (
        "- workspace at most 1 ingredient: 0/2 strong accept, 0/2 weak accept, 2/2 weak reject, "
        "0/2 strong reject"
    )


def test_block_goal_is_the_printed_one() -> None:
    assert f"Block-sorting goal: {BLOCK_GOAL}" in paper_prompts()[1]


def _belief_samples(lines: list[str], d: int) -> np.ndarray:
    """Samples (10, d) whose category counts are the printed ones (±0.9 strong, ±0.01 weak)."""
    samples = np.zeros((10, d))
    for j, line in enumerate(lines):
        counts = [int(n) for n in re.findall(r"(\d+)/10", line)]
        values = [0.9] * counts[0] + [0.01] * counts[1] + [-0.01] * counts[2] + [-0.9] * counts[3]
        samples[:, j] = values
    return samples


@pytest.mark.parametrize(
    "index, domain_name, starts", [(0, "sandwich", (1, 2)), (1, "block_sorting", (4, 3))]
)
def test_llm_model_sends_the_paper_prompt_from_real_domains(index, domain_name, starts) -> None:
    """Replay the traces in the domains, build Options, and capture what llm_hb sends."""
    from app.domains import get_domain
    from app.learning.evidence import options_for
    from app.learning.implication import get_implication
    from app.learning.llm import LLMContext, goal_text

    domain = get_domain(domain_name)
    trace = json.loads(TRACES.read_text())[domain_name]
    history = []
    for task, start in zip(trace["tasks"], starts, strict=True):
        state = domain.initial_state(start)
        for step in task["steps"] + ([trace["current"]] if task is trace["tasks"][-1] else []):
            good = step["feedback"] == "positive"
            history.append(options_for(domain, state, "robot", step["step"], step["robot"], good))
            history.append(options_for(domain, state, "human", step["step"], step["human"], True))
            state = domain.step(state, step["robot"], step["human"])

    class Capture:
        prompts: list[str] = []

        def complete(self, prompt: str) -> str:
            self.prompts.append(prompt)
            return "{}"

    client = Capture()
    goals = [goal_text(domain, domain.initial_state(s)) for s in starts]
    belief = _belief_samples(trace["current"]["belief"], len(domain.feature_names))
    ctx = LLMContext(client, domain_name, goals, belief, domain.feature_names)  # type: ignore[arg-type]
    get_implication("llm_hb")(history, None, None, llm=ctx)
    assert _order_free(client.prompts[-1]) == _order_free(paper_prompts()[index])


def _order_free(prompt: str) -> tuple[list[str], list[list[str]], dict]:
    """The prompt with the current step's action lists taken as sets.

    The domains list feasible actions in their own order, which need not be the order the paper's
    code printed them in; everything else must match line for line.
    """
    head, tail = prompt.split("- The unchosen actions:\n", 1)
    lists, rest = tail.split("\n\n", 1)
    shape = json.loads(rest.split("Return STRICT JSON only with this shape:\n", 1)[1])
    sets = [sorted(line.split(": ", 1)[1].split(", ")) for line in lists.splitlines()]
    return head.splitlines() + rest.split("{", 1)[0].splitlines(), sets, shape
