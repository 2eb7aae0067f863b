"""Scripted participants walking a whole session through the JSON API (oTree-style bots).

``Bot.answer(page)`` is a pure choice of payload for a page (random, or a SimulatedHuman's choices
when ``simulated=True``); ``run_session(client, study_id, bot)`` drives any client with
``get/post`` (TestClient, httpx.Client) to the completion page and returns what it submitted.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

API = "/api/v1"


@dataclass
class Submitted:
    """One accepted submission: the page answered and the payload sent."""

    kind: str
    position: int
    payload: dict[str, Any]
    context: dict[str, Any]


@dataclass
class SessionRecord:
    """What a bot did in one session."""

    token: str
    submissions: list[Submitted] = field(default_factory=list)
    final: dict[str, Any] = field(default_factory=dict)

    def of_kind(self, kind: str) -> list[Submitted]:
        """The submissions answering pages of `kind`."""
        return [s for s in self.submissions if s.kind == kind]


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

    def answer(self, page: dict[str, Any]) -> dict[str, Any]:
        """The payload for `page` (kinds of the server contract)."""
        kind, ctx = page["kind"], page["context"]
        if kind == "consent":
            return {"consent": True}
        if kind in ("demographics", "post_study", "comparison"):
            return {f["name"]: self._field(f) for f in ctx["fields"]}
        if kind == "preference":
            self.option = str(self.rng.choice([o["key"] for o in ctx["options"]]))
            self._human = None
            return {"option": self.option}
        if kind == "action":
            return {"action": self._action(ctx), "client_time": "2026-01-01T00:00:00+00:00"}
        if kind == "feedback":
            return self._feedback(ctx)
        return {}

    def _field(self, spec: dict[str, Any]) -> Any:
        if spec["type"] == "select":
            return str(self.rng.choice(spec["choices"]))
        if spec["type"] == "number":
            low, high = spec.get("min") or 0, spec.get("max") or 100
            return int(self.rng.integers(int(low), int(high) + 1))
        return "bot answer <b>&</b>" if spec["required"] or self.rng.random() < 0.5 else ""

    def human(self, domain: str) -> Any:
        """The SimulatedHuman for the current task (simulated bots only)."""
        from app.domains import get_domain
        from app.learning.simulate import SimulatedHuman

        if self._human is None or domain != self._human.domain.NAME:
            dom = get_domain(domain)
            option = self.option if self.option in dom.preference_options else "A"
            # β = 2: a brisk participant (server tests need sessions, not a calibrated human)
            self._human = SimulatedHuman(dom, option, self.rng, beta=2.0)
        return self._human

    def _action(self, ctx: dict[str, Any]) -> str:
        if self.simulated:
            human = self.human(ctx["domain"])
            self._state = human.domain.state_from_dict(ctx["state"])
            return human.choose(self._state)
        return str(self.rng.choice([a["key"] for a in ctx["human_actions"]]))

    def _feedback(self, ctx: dict[str, Any]) -> dict[str, Any]:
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


def start(client: Any, study_id: str, recruitment: dict[str, str] | None = None,
          label: str | None = None) -> tuple[str, dict[str, Any]]:
    """Start a session: (token, first page)."""
    body = {"recruitment": recruitment or {}, "label": label}
    response = client.post(f"{API}/studies/{study_id}/sessions", json=body)
    assert response.status_code == 201, response.text
    data = response.json()
    return data["token"], data["page"]


def submit(client: Any, token: str, page: dict[str, Any], payload: dict[str, Any]):
    """POST one submission for `page`; returns the raw response."""
    return client.post(f"{API}/sessions/{token}/submit",
                       json={"position": page["position"], "kind": page["kind"],
                             "payload": payload})


def run_session(client: Any, study_id: str, bot: Bot, recruitment: dict[str, str] | None = None,
                max_pages: int = 2000, stop_at: str | None = None) -> SessionRecord:
    """Walk a session to its completion page (or to the first page of kind `stop_at`)."""
    token, page = start(client, study_id, recruitment)
    record = SessionRecord(token)
    return continue_session(client, record, page, bot, max_pages, stop_at)


def continue_session(client: Any, record: SessionRecord, page: dict[str, Any], bot: Bot,
                     max_pages: int = 2000, stop_at: str | None = None) -> SessionRecord:
    """Walk on from `page` to completion (or to `stop_at`)."""
    for _ in range(max_pages):
        if page["kind"] == "complete" or page["kind"] == stop_at:
            record.final = page
            return record
        payload = bot.answer(page)
        response = submit(client, record.token, page, payload)
        assert response.status_code == 200, response.text
        record.submissions.append(Submitted(page["kind"], page["position"], payload,
                                            page["context"]))
        page = response.json()
    raise AssertionError(f"session did not complete within {max_pages} pages")
