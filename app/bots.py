"""Scripted participants (oTree-style bots): a payload for every page kind of the JSON API.

``Bot.answer(page)`` is a pure choice of payload for a page (random, or a SimulatedHuman's choices
when ``simulated=True``). `run_bot` walks one whole session with a bot over HTTP (``implied bots``
against a running server, the conformance kit on an in-process app); ``tests/bots.py`` drives
them through a test client.
"""

from __future__ import annotations

import argparse
import contextlib
import time
from collections import defaultdict
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from app.study.registry import PAGE_KINDS

API = "/api/v1"
GOAL_BETA = 2.0  # a random bot's inverse temperature on the goal reward alone (random_action)
UNIFORM = 0.25  # and its chance of a uniform draw instead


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
        return self.random_action(ctx)

    def random_action(self, ctx: dict[str, Any]) -> str:
        """A random legal action that still gets the task done: with chance `UNIFORM` any listed
        action, else one drawn with P(a) ∝ exp(β R_goal(s, a)), β = `GOAL_BETA` (no preference
        at all). A uniform draw alone mostly picks actions the task has no use for (its episodes
        end cut off); the goal reward alone waits forever when the robot fills the workspace
        with items the task does not need (the uniform share clears them)."""
        from app.domains import get_domain

        keys = [a["key"] for a in ctx["human_actions"]]
        if self.rng.random() < UNIFORM:
            return str(self.rng.choice(keys))
        dom = get_domain(ctx["domain"])
        state = dom.state_from_dict(ctx["state"])
        r_goal = np.array([dom.goal_reward(state, "human", k) for k in keys], float)
        logits = GOAL_BETA * (r_goal - r_goal.max())
        p = np.exp(logits) / np.exp(logits).sum()
        return keys[int(self.rng.choice(len(keys), p=p))]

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


def parse_server_timing(value: str) -> dict[str, float]:
    """{metric: ms} of a Server-Timing header (``app``, ``db``: app.web.middleware writes
    them; absent ones left out)."""
    out: dict[str, float] = {}
    for metric in value.split(","):
        name, *params = (p.strip() for p in metric.split(";"))
        for p in params:
            if p.startswith("dur="):
                with contextlib.suppress(ValueError):
                    out[name] = float(p[4:])
    return out


@dataclass
class Outcome:
    """What one bot session did: pass/fail, pages, its code, per-page timings (ms): the client's
    turnaround, and the server's own (``app``) and its database's (``db``) from Server-Timing."""

    index: int
    ok: bool = False
    pages: int = 0
    seconds: float = 0.0
    final: str = ""
    code: str | None = None
    error: str = ""
    checks: list[str] = field(default_factory=list)  # what a --prolific bot checked on the way
    timings: dict[str, list[float]] = field(default_factory=lambda: defaultdict(list))
    server: dict[str, list[float]] = field(default_factory=lambda: defaultdict(list))
    db: dict[str, list[float]] = field(default_factory=lambda: defaultdict(list))


def prolific_ids(rng: np.random.Generator, study_id: str | None) -> dict[str, str]:
    """Prolific-like recruitment ids: 24 hex characters each, the study's STUDY_ID if known."""
    def hex24() -> str:
        return bytes(rng.integers(0, 256, 12, dtype=np.uint8)).hex()

    return {"PROLIFIC_PID": hex24(), "STUDY_ID": study_id or hex24(), "SESSION_ID": hex24()}


RESUME_AT = "action"  # a --prolific bot reopens its link on the first page of this kind


def run_bot(args: argparse.Namespace, index: int, run_id: str,
            client: Any = None) -> Outcome:
    """One session from start to its last page; never raises (a failure is an outcome).

    `client` is an httpx.Client to use (e.g. a TestClient on an in-process app); by default one
    is opened on ``args.url``. With ``args.prolific`` (None, or the study's STUDY_ID: "" when not
    known) the start carries Prolific-like ids; a known STUDY_ID is first checked to be refused
    when wrong, and the link is reopened once mid-session, which must resume the same session on
    the same page.
    """
    import httpx

    end_pages = {name for name, kind in PAGE_KINDS.items() if kind.submit is None}
    out = Outcome(index)
    rng = np.random.default_rng([args.seed, index])
    bot = Bot(rng, simulated=args.simulated)
    prolific = getattr(args, "prolific", None)
    recruitment = prolific_ids(rng, prolific) if prolific is not None else {}
    started = time.perf_counter()
    opened = httpx.Client(base_url=args.url.rstrip("/"), timeout=args.timeout) \
        if client is None else contextlib.nullcontext(client)
    with opened as client:

        def call(name: str, method: str, url: str, ok: tuple[int, ...] = (), **kw: Any
                 ) -> httpx.Response:
            t0 = time.perf_counter()
            response = client.request(method, url, **kw)
            out.timings[name].append((time.perf_counter() - t0) * 1000)
            server = parse_server_timing(response.headers.get("server-timing", ""))
            for metric, into in (("app", out.server), ("db", out.db)):
                if metric in server:
                    into[name].append(server[metric])
            if response.status_code >= 400 and response.status_code not in ok:
                raise RuntimeError(f"{name}: HTTP {response.status_code} {response.text[:300]}")
            return response

        def start(ids: dict[str, str], name: str = "start session",
                  ok: tuple[int, ...] = ()) -> httpx.Response:
            return call(name, "POST", f"{API}/studies/{args.study}/sessions", ok=ok,
                        json={"recruitment": ids, "label": f"bot:{run_id}-{index}"})

        try:
            if prolific:  # a link of another Prolific study must be refused, and start nothing
                wrong = start({**recruitment, "STUDY_ID": prolific_ids(rng, None)["STUDY_ID"]},
                              "start, wrong STUDY_ID", ok=(422,))
                if wrong.status_code != 422 or "STUDY_ID" not in wrong.text:
                    raise RuntimeError(f"a wrong STUDY_ID was not refused (HTTP "
                                       f"{wrong.status_code})")
                out.checks.append("wrong STUDY_ID refused")
            data = start(recruitment).json()
            token, page = data["token"], data["page"]
            while page["kind"] not in end_pages:
                if out.pages >= args.max_pages:
                    raise RuntimeError(f"not finished after {args.max_pages} pages")
                if prolific is not None and page["kind"] == RESUME_AT and not any(
                        c.startswith("resumed") for c in out.checks):
                    again = start(recruitment, "start, reopened link").json()
                    if again["token"] != token or again["page"]["position"] != page["position"]:
                        raise RuntimeError("reopening the link did not resume the session on "
                                           f"its page (position {page['position']})")
                    out.checks.append(f"resumed by PROLIFIC_PID on {page['kind']}")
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
