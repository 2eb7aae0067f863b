"""Scripted participants (oTree-style bots): a payload for every page kind of the JSON API.

``Bot.answer(page)`` is a pure choice of payload for a page (random, or a SimulatedHuman's choices
when ``simulated=True``). ``implied bots`` drives them against a running server over HTTP;
``tests/bots.py`` drives them through a test client.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from app.study.registry import PAGE_KINDS


class Bot:
    """Answers every page kind; `feedback_skip` is the chance to give no optional feedback."""

    def __init__(self, rng: np.random.Generator, simulated: bool = False,
                 feedback_skip: float = 0.3) -> None:
        self.rng = rng
        self.simulated = simulated
        self.feedback_skip = feedback_skip
        self.option: str | None = None
        self._human: Any = None
        self._state: Any = None
        self._quiz_wrong: dict[str, set[str]] = {}

    def answer(self, page: dict[str, Any]) -> dict[str, Any]:
        """The payload for `page`: what its page kind's bot answers (a notice's is empty)."""
        kind = PAGE_KINDS.get(page["kind"])
        if kind is None or kind.bot is None:
            return {}
        return kind.bot(self, page["context"])

    def prefer(self, options: list[str]) -> str:
        """A preference option, drawn at random (the simulated human then follows it)."""
        self.option = str(self.rng.choice(options))
        self._human = None
        return self.option

    def quiz(self, ctx: dict[str, Any]) -> str:
        """The first choice not yet answered wrongly (a participant who learns from the hint)."""
        tried = self._quiz_wrong.setdefault(ctx["question"], set())
        if ctx.get("wrong_answer"):
            tried.add(ctx["wrong_answer"])
        return next(c for c in ctx["choices"] if c not in tried)

    def field(self, spec: dict[str, Any]) -> Any:
        """An answer to one survey field: a listed choice, a number in range, or text."""
        if spec["type"] == "select":
            return str(self.rng.choice(spec["choices"]))
        if spec["type"] == "number":
            low, high = spec.get("min") or 0, spec.get("max") or 100
            return int(self.rng.integers(int(low), int(high) + 1))
        return "bot answer <b>&</b>" if spec["required"] or self.rng.random() < 0.5 else ""

    def human(self, domain: str) -> Any:
        """The (Boltzmann) simulated human for the current task (simulated bots only)."""
        from app.domains import get_domain
        from app.learning.simulate import BoltzmannHuman

        if self._human is None or domain != self._human.domain.NAME:
            dom = get_domain(domain)
            option = self.option if self.option in dom.preference_options else next(
                iter(dom.preference_options))  # options need not be named A-F
            # β = 2: a brisk participant (server tests need sessions, not a calibrated human)
            self._human = BoltzmannHuman(dom, option, self.rng, beta=2.0)
        return self._human

    def action(self, ctx: dict[str, Any]) -> str:
        """The human's action key: the simulated human's choice, else a random legal one."""
        if self.simulated:
            human = self.human(ctx["domain"])
            self._state = human.domain.state_from_dict(ctx["state"])
            return human.choose(self._state)
        return str(self.rng.choice([a["key"] for a in ctx["human_actions"]]))

    def feedback(self, ctx: dict[str, Any]) -> dict[str, Any]:
        """The feedback payload: judgement of the robot's action and labels of the unchosen."""
        robot_keys = [a["key"] for a in ctx["robot_unchosen"]]
        human_keys = [a["key"] for a in ctx["human_unchosen"]]
        if self.simulated:
            human = self.human(ctx["domain"])  # judges in the state both agents chose in
            accepted, robot, own = human.respond(self._state, ctx["robot_action"]["key"],
                                                 ctx["human_action"]["key"])
        else:
            accepted = bool(self.rng.random() < 0.5)
            robot = {k: bool(self.rng.random() < 0.5) for k in robot_keys}
            own = {k: bool(self.rng.random() < 0.5) for k in human_keys}
        feedback: str | None = "accept" if accepted else "reject"
        if ctx["feedback_optional"] and self.rng.random() < self.feedback_skip:
            feedback = None
        if not ctx["label_unchosen"]:
            robot, own = {}, {}
        return {"feedback": feedback, "robot_labels": robot, "human_labels": own,
                "client_time": "2026-01-01T00:00:01+00:00"}
