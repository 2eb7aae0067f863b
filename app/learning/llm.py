"""LLM implication baselines (sec. 5.1): an OpenAI-compatible chat endpoint labels unchosen actions.

The models ``llm``, ``llm_h``, ``llm_b``, ``llm_hb`` copy the direct evidence for chosen actions
and ask the model, once per step, to label that step's unchosen robot and human actions (appendix
prompts, `app.learning.prompts`). Earlier steps keep the labels the model gave when they were
current ("in the CURRENT step only"), so a step is asked about once per `LLMContext`. An answer that
is not valid JSON, misses an action or gives a label other than accepted/rejected, or a request
that fails, leaves those actions to the fixed rule; `info["fallbacks"]` records which and why.

The implication functions take ``llm=LLMContext(client, domain, goals, belief, feature_names)``:
an `Options` history carries neither the task goals nor the belief, so the caller supplies them.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import httpx
import numpy as np

from app.domains import get_domain
from app.domains.recipe import kind_of
from app.learning.evidence import Options
from app.learning.implication import fixed_labels
from app.learning.implications import register
from app.learning.prompts import (
    VARIANTS,
    PromptStep,
    belief_lines,
    build_prompt,
    parse_display_key,
    prompt_pieces,
)

__all__ = ["LLMClient", "LLMContext", "LLMError", "goal_text", "group_steps", "parse_answer"]


class LLMError(RuntimeError):
    """The endpoint could not be reached or answered with something other than a chat completion."""


class LLMClient:
    """A minimal OpenAI-compatible ``/chat/completions`` client: temperature 0, JSON answers.

    Answers are memoised by prompt, so re-asking the same question (a replay, a retried update)
    costs nothing and returns the same text.
    """

    def __init__(
        self,
        base_url: str,
        model: str,
        api_key: str = "",
        timeout: float = 60.0,
        json_mode: bool = True,
        transport: httpx.BaseTransport | None = None,
    ) -> None:
        self.base_url = base_url.rstrip("/")
        self.model = model
        self.api_key = api_key
        self.timeout = timeout
        self.json_mode = json_mode
        self.transport = transport
        self.cache: dict[str, str] = {}

    def _payload(self, prompt: str) -> dict[str, Any]:
        """Request body: one user message, deterministic decoding, JSON object answers."""
        body: dict[str, Any] = {
            "model": self.model,
            "messages": [{"role": "user", "content": prompt}],
            "temperature": 0,
        }
        if self.json_mode:
            body["response_format"] = {"type": "json_object"}
        return body

    def complete(self, prompt: str) -> str:
        """The assistant message text for `prompt`; LLMError when there is none."""
        digest = hashlib.sha256(prompt.encode()).hexdigest()
        if digest in self.cache:
            return self.cache[digest]
        headers = {"Authorization": f"Bearer {self.api_key}"} if self.api_key else {}
        try:
            with httpx.Client(timeout=self.timeout, transport=self.transport) as http:
                response = http.post(
                    f"{self.base_url}/chat/completions", json=self._payload(prompt), headers=headers
                )
            response.raise_for_status()
            text = response.json()["choices"][0]["message"]["content"]
        except (httpx.HTTPError, ValueError, KeyError, IndexError, TypeError) as exc:
            raise LLMError(f"{type(exc).__name__}: {exc}") from exc
        if not isinstance(text, str):
            raise LLMError(f"message content is {type(text).__name__}, not text")
        self.cache[digest] = text
        return text


@dataclass
class LLMContext:
    """What the LLM models need beyond the history: client, domain, task goals and the belief.

    `goals[i]` is the goal text of task i + 1 (`goal_text(domain, initial_state)`); a domain
    whose goal line is the same in every task needs none. `belief` is the samples (k, d)
    *before* the current step's update, used by llm_b and llm_hb with `feature_names` (the
    domain's). `memory` keeps the labels each step got when it was current.
    """

    client: LLMClient
    domain: str
    goals: Sequence[str] = ()
    belief: np.ndarray | None = None
    feature_names: Sequence[str] = ()
    memory: dict[str, dict[str, dict[str, bool]]] = field(default_factory=dict)

    def goal(self, task: int) -> str:
        """The goal line of 1-based `task`."""
        if not 0 < task <= len(self.goals):
            fixed = _fixed_goal(self.domain)
            if fixed is not None:
                return fixed
            n = len(self.goals)
            raise ValueError(f"LLMContext.goals has {n} entries; task {task} needs one")
        return self.goals[task - 1]


def goal_text(domain: Any, state: Any) -> str:
    """The prompt's goal wording for an episode starting in `state` of `domain`."""
    return prompt_pieces(domain.NAME).goal_text(state)


def _fixed_goal(domain: str) -> str | None:
    """The goal line of a domain whose goal does not depend on the initial state, else None."""
    dom = _rules(domain)
    texts = {prompt_pieces(domain).goal_text(dom.initial_state(w)) for w in dom.initial_state_ids}
    return texts.pop() if len(texts) == 1 else None


def _rules(domain: str) -> Any:
    return get_domain(domain)


def group_steps(history: Sequence[Options]) -> list[tuple[int, list[int]]]:
    """Indices of `history` per step, with its 1-based task; a task restarts when t goes back."""
    groups: list[tuple[int, list[int]]] = []
    task, last_t = 0, None
    for i, o in enumerate(history):
        if groups and o.t == last_t and all(history[j].collaborator != o.collaborator
                                            for j in groups[-1][1]):
            groups[-1][1].append(i)
            continue
        if last_t is None or o.t <= last_t:
            task += 1
        groups.append((task, [i]))
        last_t = o.t
    return groups


def _state_lines(text: str) -> tuple[str, ...]:
    """`dom.describe` lines ("- storage: ham") without their bullet."""
    return tuple(line.strip().removeprefix("- ") for line in text.splitlines() if line.strip())


def _executed(o: Options | None, after: tuple[str, ...]) -> str:
    """The executed key, with the picked instance when the key names a collapsed kind.

    ``PICK cucumber storage`` moved one cucumber; the next state's hand shows which, and the
    paper's prompts print that instance (``PICK cucumber2 storage``).
    """
    if o is None:
        return "(not recorded)"
    parts = o.chosen_key.split()
    hand = f"{o.collaborator}_hand: "
    held = [line.removeprefix(hand) for line in after if line.startswith(hand)]
    if parts[0] == "PICK" and len(parts) == 3 and held and kind_of(held[0]) == parts[1]:
        return " ".join([parts[0], held[0], parts[2]])
    return o.chosen_key


def _prompt_step(
    history: Sequence[Options], task: int, members: list[int], goal: str, after: str = ""
) -> PromptStep:
    """A `PromptStep` from the robot and human `Options` of one step (`after`: next state text)."""
    by_agent = {history[i].collaborator: history[i] for i in members}
    robot, human = by_agent.get("robot"), by_agent.get("human")
    first = history[members[0]]
    next_lines = _state_lines(after)
    return PromptStep(
        task=task,
        step=first.t,
        goal=goal,
        state_lines=_state_lines(first.state_text),
        robot=_executed(robot, next_lines),
        human=_executed(human, next_lines),
        feedback=robot.direct if robot else None,
        unchosen_robot=robot.unchosen if robot else (),
        unchosen_human=human.unchosen if human else (),
    )


def parse_answer(text: str) -> tuple[dict[str, dict[str, bool]], str | None]:
    """{"Robot": {key: accepted?}, "Human": {...}} from an answer, and why parts were unusable.

    Strict JSON (a surrounding Markdown code fence is tolerated); keys may carry the prompt's
    "(type)" suffix; labels other than "accepted"/"rejected" are dropped.
    """
    body = text.strip()
    if body.startswith("```"):
        body = body.strip("`").removeprefix("json").strip()
    try:
        data = json.loads(body)
    except json.JSONDecodeError as exc:
        return {"Robot": {}, "Human": {}}, f"invalid JSON: {exc.msg}"
    if not isinstance(data, dict):
        return {"Robot": {}, "Human": {}}, "answer is not a JSON object"
    out: dict[str, dict[str, bool]] = {"Robot": {}, "Human": {}}
    problems = []
    for agent in out:
        part = data.get(agent, {})
        if not isinstance(part, dict):
            problems.append(f"{agent} is not an object")
            continue
        for key, value in part.items():
            if value in ("accepted", "rejected"):
                out[agent][parse_display_key(str(key))] = value == "accepted"
            else:
                problems.append(f"bad label {value!r} for {key!r}")
    return out, "; ".join(problems) or None


def _ask(
    ctx: LLMContext, variant: str, history: Sequence[Options], groups: list, g: int
) -> tuple[dict[str, dict[str, bool]], str | None]:
    """One LLM call for step group `g`: parsed labels per agent and the problem, if any."""
    with_history, with_belief = VARIANTS[variant]
    task, members = groups[g]
    current = _prompt_step(history, task, members, ctx.goal(task))
    past = []
    if with_history:
        for h, (t, members_h) in enumerate(groups[:g]):
            nxt = groups[h + 1]
            after = history[nxt[1][0]].state_text if nxt[0] == t else ""
            past.append(_prompt_step(history, t, members_h, ctx.goal(t), after))
    belief = None
    if with_belief:
        if ctx.belief is None:
            raise ValueError(f"{variant} needs LLMContext.belief (samples before the update)")
        belief = belief_lines(ctx.domain, ctx.belief, ctx.feature_names)
    prompt = build_prompt(ctx.domain, variant, current, past, belief)
    try:
        return parse_answer(ctx.client.complete(prompt))
    except LLMError as exc:
        return {"Robot": {}, "Human": {}}, f"request failed: {exc}"


def _fingerprint(variant: str, history: Sequence[Options], task: int, members: list[int]) -> str:
    """Identity of one step for the memory: variant, task, t, agents, keys, choices, feedback."""
    parts = [variant, str(task)] + [
        json.dumps([history[i].t, history[i].collaborator, history[i].keys, history[i].chosen,
                    history[i].direct])
        for i in members
    ]
    return "|".join(parts)


def _label_llm(variant: str, history: Sequence[Options], llm: Any) -> tuple[list, dict[str, Any]]:
    """Labels for every `Options`: remembered for past steps, asked for new ones, fixed fallback."""
    if not isinstance(llm, LLMContext):
        raise ValueError(f"implication {variant!r} needs llm=LLMContext(client, domain, ...)")
    rule = fixed_labels(history)
    labels: list[dict[str, bool]] = [dict(r) for r in rule]
    groups = group_steps(history)
    fallbacks: list[dict[str, Any]] = []
    calls = 0
    for g, (task, members) in enumerate(groups):
        wanted = [i for i in members if rule[i]]
        if not wanted:
            continue
        key = _fingerprint(variant, history, task, members)
        if key not in llm.memory:
            answer, problem = _ask(llm, variant, history, groups, g)
            calls += 1
            step_labels = {}
            for i in members:
                agent = "Robot" if history[i].collaborator == "robot" else "Human"
                given = answer[agent]
                missing = [k for k in rule[i] if k not in given]
                if missing:
                    reason = problem or "missing actions"
                    fallbacks.append({"task": task, "t": history[i].t, "agent": agent,
                                      "fixed_keys": missing, "reason": reason})
                step_labels[history[i].collaborator] = {
                    k: given.get(k, v) for k, v in rule[i].items()
                }
            llm.memory[key] = step_labels
        for i in wanted:
            labels[i] = dict(llm.memory[key][history[i].collaborator])
    return labels, {"model": variant, "llm_calls": calls, "fallbacks": fallbacks}


def _model(variant: str):  # noqa: ANN202 - the shared implication signature
    """The registered implication function of one LLM variant."""

    def label(history, config, rng, llm=None):  # noqa: ANN001, ARG001 - shared signature
        return _label_llm(variant, history, llm)

    label.__name__ = variant
    label.__doc__ = f"`{variant}`: unchosen actions labelled by an LLM (appendix prompt)."
    return label


for _variant in VARIANTS:
    register(_variant, _model(_variant))
