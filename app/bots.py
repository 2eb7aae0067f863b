"""Scripted participants (oTree-style bots): a payload for every page kind of the JSON API.

``Bot.answer(page)`` is a pure choice of payload for a page (random, or a SimulatedHuman's choices
when ``simulated=True``). `run_bot` walks one whole session with a bot over HTTP (``implied bots``
against a running server, the conformance kit on an in-process app); ``tests/bots.py`` drives
them through a test client.
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from app.study.registry import PAGE_KINDS

API = "/api/v1"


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


@dataclass
class Outcome:
    """What one bot session did: pass/fail, pages, its code, per-page timings (ms)."""

    index: int
    ok: bool = False
    pages: int = 0
    seconds: float = 0.0
    final: str = ""
    code: str | None = None
    error: str = ""
    timings: dict[str, list[float]] = field(default_factory=lambda: defaultdict(list))


def run_bot(args: argparse.Namespace, index: int, run_id: str,
            client: Any = None) -> Outcome:
    """One session from start to its last page; never raises (a failure is an outcome).

    `client` is an httpx.Client to use (e.g. a TestClient on an in-process app); by default one
    is opened on ``args.url``.
    """
    import contextlib

    import httpx

    end_pages = {name for name, kind in PAGE_KINDS.items() if kind.submit is None}
    out = Outcome(index)
    bot = Bot(np.random.default_rng([args.seed, index]), simulated=args.simulated)
    started = time.perf_counter()
    opened = httpx.Client(base_url=args.url.rstrip("/"), timeout=args.timeout) \
        if client is None else contextlib.nullcontext(client)
    with opened as client:

        def call(name: str, method: str, url: str, **kw: Any) -> httpx.Response:
            t0 = time.perf_counter()
            response = client.request(method, url, **kw)
            out.timings[name].append((time.perf_counter() - t0) * 1000)
            if response.status_code >= 400:
                raise RuntimeError(f"{name}: HTTP {response.status_code} {response.text[:300]}")
            return response

        try:
            data = call("start session", "POST", f"{API}/studies/{args.study}/sessions",
                        json={"recruitment": {}, "label": f"bot:{run_id}-{index}"}).json()
            token, page = data["token"], data["page"]
            while page["kind"] not in end_pages:
                if out.pages >= args.max_pages:
                    raise RuntimeError(f"not finished after {args.max_pages} pages")
                if not args.no_images:
                    for key in ("image_url", "before_image_url", "after_image_url"):
                        if key in page["context"]:
                            call("image", "GET", page["context"][key])
                body = {"position": page["position"], "kind": page["kind"],
                        "payload": bot.answer(page)}
                page = call(page["kind"], "POST", f"{API}/sessions/{token}/submit",
                            json=body).json()
                out.pages += 1
            out.final = page["kind"]
            out.code = page["context"].get("completion_code")
            out.ok = page["kind"] == "complete"
            if not out.ok:
                out.error = f"ended on {page['kind']}"
        except (httpx.HTTPError, RuntimeError, KeyError, ValueError) as exc:
            out.error = f"{type(exc).__name__}: {exc}"
    out.seconds = time.perf_counter() - started
    return out
