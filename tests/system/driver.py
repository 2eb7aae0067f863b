"""Simulated participants over real HTTP: timed requests, a ledger of what each one submitted.

A participant answers with ``tests.bots.Bot``. In `resilient` mode (fault tests) it survives a
dead server: on a transport error it waits, asks for its current page and carries on from there.
A submission whose response never arrived counts as stored when the session moved past it.
"""

from __future__ import annotations

import threading
import time
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import httpx
import numpy as np

from tests.bots import API, Bot


class Recorder:
    """Thread-safe (endpoint, status, seconds) of every request, for asserts and percentiles."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.rows: list[tuple[str, int, float]] = []

    def add(self, endpoint: str, status: int, seconds: float) -> None:
        with self._lock:
            self.rows.append((endpoint, status, seconds))

    def server_errors(self) -> list[tuple[str, int, float]]:
        """Every 5xx answer."""
        return [r for r in self.rows if r[1] >= 500]

    def by_endpoint(self) -> dict[str, list[float]]:
        """Latencies (s) of successful requests per endpoint."""
        out: dict[str, list[float]] = defaultdict(list)
        for endpoint, status, seconds in self.rows:
            if status < 500:
                out[endpoint].append(seconds)
        return dict(out)


@dataclass
class Sent:
    """One submission: the page it answered and the payload; `acked` when a 200 came back."""

    kind: str
    position: int
    payload: dict[str, Any]
    acked: bool


@dataclass
class Ledger:
    """What the server must hold for one participant, in order: every acked submission and every
    unacked one the session moved past; and how the session ended."""

    token: str = ""
    sent: list[Sent] = field(default_factory=list)
    final: dict[str, Any] = field(default_factory=dict)
    resumed: int = 0  # times the session was picked up again after a transport error


class Participant:
    """One simulated participant driving one session through the JSON API."""

    def __init__(self, base_url: str, study_id: str, seed: int, recorder: Recorder,
                 resilient: bool = False, images: bool = False, patience: float = 60.0,
                 think: float = 0.0,
                 on_resume: Callable[[Ledger, dict, dict], None] | None = None) -> None:
        self.base = base_url
        self.study_id = study_id
        self.bot = Bot(np.random.default_rng(seed))
        self.recorder = recorder
        self.resilient = resilient
        self.images = images
        self.patience = patience
        self.think = think  # mean seconds a person spends on a page (exponential), 0: none
        self.think_rng = np.random.default_rng(seed + 7)
        self.on_resume = on_resume
        self.ledger = Ledger()
        self.client = httpx.Client(base_url=base_url, timeout=30.0)

    def _call(self, endpoint: str, method: str, url: str, **kwargs) -> httpx.Response:
        started = time.perf_counter()
        response = self.client.request(method, url, **kwargs)
        self.recorder.add(endpoint, response.status_code, time.perf_counter() - started)
        return response

    def _retrying(self, endpoint: str, method: str, url: str, **kwargs) -> httpx.Response:
        deadline = time.monotonic() + self.patience
        while True:
            try:
                return self._call(endpoint, method, url, **kwargs)
            except httpx.TransportError:
                if not self.resilient or time.monotonic() > deadline:
                    raise
                time.sleep(0.1)

    def run(self, max_pages: int = 500) -> Ledger:
        """Start a session and walk it to the completion page."""
        body = {"recruitment": {}, "label": None}
        response = self._retrying("start", "POST", f"{API}/studies/{self.study_id}/sessions",
                                  json=body)
        assert response.status_code == 201, response.text
        data = response.json()
        self.ledger.token, page = data["token"], data["page"]
        try:
            for _ in range(max_pages):
                if page["kind"] == "complete":
                    self.ledger.final = page
                    return self.ledger
                page = self._answer(page)
        finally:
            self.client.close()
        raise AssertionError(f"session {self.ledger.token[:6]}… did not complete")

    def _answer(self, page: dict[str, Any]) -> dict[str, Any]:
        token = self.ledger.token
        if self.images and page["kind"] == "action":
            self._retrying("image", "GET", page["context"]["image_url"])
        payload = self.bot.answer(page)
        if self.think:
            time.sleep(float(self.think_rng.exponential(self.think)))
        sent = Sent(page["kind"], page["position"], payload, acked=False)
        body = {"position": page["position"], "kind": page["kind"], "payload": payload}
        try:
            response = self._call(f"submit:{page['kind']}", "POST",
                                  f"{API}/sessions/{token}/submit", json=body)
        except httpx.TransportError:
            if not self.resilient:
                raise
            return self._resume(page, sent)
        assert response.status_code == 200, f"{response.status_code}: {response.text[:500]}"
        sent.acked = True
        self.ledger.sent.append(sent)
        return response.json()

    def _resume(self, page: dict[str, Any], sent: Sent) -> dict[str, Any]:
        """After a lost answer: fetch the current page; the submission was stored iff it moved."""
        response = self._retrying("get", "GET", f"{API}/sessions/{self.ledger.token}")
        assert response.status_code == 200, response.text
        current = response.json()
        self.ledger.resumed += 1
        if current["position"] == page["position"] + 1:
            self.ledger.sent.append(sent)
        else:
            assert current["position"] == page["position"], (
                f"resumed at {current['position']}, was at {page['position']}")
            assert current["kind"] == page["kind"]
        if self.on_resume:
            self.on_resume(self.ledger, page, current)
        return current


def run_participants(base_url: str, study_id: str, n: int, seed: int, recorder: Recorder,
                     **kwargs) -> list[Ledger]:
    """`n` participants at once (one thread each); re-raises the first failure."""
    ledgers: list[Ledger | None] = [None] * n
    errors: list[BaseException] = []

    def one(i: int) -> None:
        try:
            ledgers[i] = Participant(base_url, study_id, seed * 1000 + i, recorder,
                                     **kwargs).run()
        except BaseException as exc:  # collected and re-raised in the caller's thread
            errors.append(exc)

    threads = [threading.Thread(target=one, args=(i,), daemon=True) for i in range(n)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    if errors:
        raise errors[0]
    return [ledger for ledger in ledgers if ledger is not None]


def run_during(base_url: str, study_id: str, n: int, seed: int, recorder: Recorder,
               meanwhile: Callable[[], None], **kwargs) -> list[Ledger]:
    """`n` threads run whole sessions back to back while `meanwhile()` runs in this thread;
    then each finishes the session it is in."""
    stop = threading.Event()
    ledgers: list[Ledger] = []
    errors: list[BaseException] = []
    lock = threading.Lock()

    def one(i: int) -> None:
        k = 0
        try:
            while not stop.is_set():
                ledger = Participant(base_url, study_id, seed * 100_000 + i * 1000 + k, recorder,
                                     **kwargs).run()
                with lock:
                    ledgers.append(ledger)
                k += 1
        except BaseException as exc:  # collected and re-raised in the caller's thread
            errors.append(exc)

    threads = [threading.Thread(target=one, args=(i,), daemon=True) for i in range(n)]
    for thread in threads:
        thread.start()
    try:
        meanwhile()
    finally:
        stop.set()
    for thread in threads:
        thread.join()
    if errors:
        raise errors[0]
    return ledgers


def percentile(values: list[float], q: float) -> float:
    """The q-th percentile (0-100) of `values`, in milliseconds."""
    return float(np.percentile(np.asarray(values) * 1000, q)) if values else float("nan")
