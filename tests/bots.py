"""Scripted participants walking a whole session through the JSON API (oTree-style bots).

``Bot.answer(page)`` is a pure choice of payload for a page (random, or a SimulatedHuman's choices
when ``simulated=True``); ``run_session(client, study_id, bot)`` drives any client with
``get/post`` (TestClient, httpx.Client) to the completion page and returns what it submitted.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from app.bots import Bot

API = "/api/v1"
__all__ = ["API", "Bot", "SessionRecord", "Submitted", "continue_session", "run_session",
           "start", "submit"]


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
