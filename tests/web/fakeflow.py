"""A scripted stand-in for `app.study.flow` that follows the server contract, for page tests."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from app.study.flow import FlowError, Page, StaleSubmission

TOKEN = "tok_" + "x" * 40
PROGRESS = {"task": 1, "tasks": 2, "episode": 1, "episodes": 3, "step": 2, "max_steps": 60,
            "percent": 12}
INSTRUCTIONS = {"title": "How it works", "text": "Pick actions.\n\nJudge the robot."}


def panel(recipe: bool = True) -> dict[str, Any]:
    """A task panel context (app.study.panel.task_panel's shape)."""
    if recipe:
        rows = [{"text": "2 bread slices", "need": 2, "done": 1, "complete": False},
                {"text": "1 ham", "need": 1, "done": 1, "complete": True}]
        goal = {"text": "Make the sandwich with exactly these ingredients:", "rows": rows,
                "done": 2, "total": 3, "progress": "On the sandwich", "unit": "ingredients",
                "preference_heading": ""}
    else:
        goal = {"text": "Put all 9 blocks into the red bin or the green bin.", "rows": [],
                "done": 4, "total": 9, "progress": "In a bin", "unit": "blocks",
                "preference_heading": "your sorting rule"}
    return {"title": "Making a sandwich", "goal": goal,
            "preference": {"key": "A", "label": "A", "text": "Bread before cheese",
                           "reused": False},
            "instructions": INSTRUCTIONS}


def act(key: str, text: str | None = None) -> dict[str, str]:
    """A {"key", "text"} action entry."""
    return {"key": key, "text": text or f"Do {key.lower()}"}


FIELDS = [
    {"name": "age", "label": "Age", "type": "number", "choices": None, "required": True,
     "min": 18, "max": 100},
    {"name": "gender", "label": "Gender", "type": "select", "required": True, "min": None,
     "max": None, "choices": ["female", "male", "non-binary", "prefer not to say"]},
    {"name": "familiarity", "label": "Familiarity with robots", "type": "select",
     "required": True, "min": None, "max": None, "choices": [str(i) for i in range(1, 8)]},
    {"name": "country", "label": "Country", "type": "select", "required": False, "min": None,
     "max": None, "choices": [f"country {i}" for i in range(12)]},
    {"name": "comments", "label": "Comments", "type": "text", "choices": None,
     "required": False, "min": None, "max": None},
]

ROBOT_UNCHOSEN = [act("PICK cheese storage"), act("PICK bread_slice storage"), act("WAIT")]
HUMAN_UNCHOSEN = [act("PICK ham workspace"), act("WAIT")]


def contexts(study_b: bool = False) -> dict[str, dict[str, Any]]:
    """One contract-complete context per page kind."""
    base = {"study_title": "Robot study", "progress": dict(PROGRESS)}
    feedback = {
        "domain": "sandwich", "before_image_url": "/s/t/img/1_0.jpg",
        "after_image_url": "/s/t/img/1_1.jpg", "human_action": act("PUT ham sandwich"),
        "robot_action": act("PICK ham storage"), "robot_blocked": False,
        "robot_unchosen": ROBOT_UNCHOSEN, "human_unchosen": HUMAN_UNCHOSEN,
        "label_unchosen": not study_b, "label_shortcuts": not study_b,
        "feedback_optional": study_b, "panel": panel(),
        "state_text_before": "Storage shelf: ham.", "state_text_after": "Sandwich: ham.",
    }
    summary = {"number": 1, "steps": 12, "cut_off": False, "max_steps": 60,
               "made": "The sandwich has: bread slice, ham."}
    by_kind = {
        "consent": {"consent_text": "First paragraph.\n\nSecond paragraph.",
                    "consent_version": "v3"},
        "demographics": {"fields": FIELDS},
        "instructions": dict(INSTRUCTIONS),
        "preference": {"domain": "sandwich", "domain_title": "sandwich making",
                       "options": [{"key": k, "label": k, "description": f"Option {k} words"}
                                   for k in "ABCDEF"]},
        "action": {"domain": "sandwich", "state_text": "Storage: ham, cheese.",
                   "image_url": "/s/t/img/1_0.jpg",
                   "human_actions": [act("PUT ham sandwich"), *HUMAN_UNCHOSEN],
                   "forced_wait": False, "panel": panel()},
        "feedback": feedback,
        "post_study": {"fields": FIELDS[4:]},
        "comparison": {"fields": FIELDS[2:3]},
        "quiz": {"number": 1, "count": 2, "question": "When is an action acceptable?",
                 "choices": ["Always", "When it helps and fits my preference"],
                 "wrong_answer": None, "explanation": None,
                 "instructions_title": INSTRUCTIONS["title"],
                 "instructions_text": INSTRUCTIONS["text"]},
        "round_done": {"domain": "sandwich", "round": summary, "panel": panel()},
        "task_done": {"domain": "block_sorting", "round": summary, "panel": panel(False),
                      "rounds": [summary, {**summary, "number": 2, "cut_off": True}],
                      "last_task": False},
        "complete": {"completion_code": "C0DE42", "redirect_url": "https://example.org/done?cc=C0DE42"},
    }
    return {kind: {**base, **ctx} for kind, ctx in by_kind.items()}


@dataclass
class FakeFlow:
    """Serves `pages` in order; records what was submitted; validates like the contract says."""

    pages: list[Page]
    index: int = 0
    submitted: list[tuple[int, str, dict]] = field(default_factory=list)
    started: list[tuple[str, dict, str | None]] = field(default_factory=list)
    refuse: FlowError | None = None

    FlowError = FlowError
    StaleSubmission = StaleSubmission

    def start_session(self, db: Any, study_id: str, recruitment: dict, label: str | None) -> str:
        if study_id != "demo":
            raise FlowError(404, f"unknown study {study_id!r}")
        self.started.append((study_id, recruitment, label))
        return TOKEN

    def start_many(self, db: Any, requests: list) -> list:
        outcomes: list = []
        for r in requests:
            try:
                outcomes.append((self.start_session(db, r.study_id, r.recruitment, r.label),
                                 self.pages[self.index]))
            except FlowError as exc:
                outcomes.append(exc)
        return outcomes

    def unfinished(self, db: Any, study_id: str, token: str, recruitment: dict) -> bool:
        return study_id == "demo" and token == TOKEN and self.pages[self.index].kind != "complete"

    def current_page(self, db: Any, token: str) -> Page:
        if token != TOKEN:
            raise FlowError(404, "unknown session")
        return self.pages[self.index]

    def page_at(self, db: Any, token: str, position: int, kind: str) -> Page:
        page = self.current_page(db, token)
        if (position, kind) != (page.position, page.kind):
            raise StaleSubmission(f"expected {page.kind} at {page.position}")
        return page

    def submit(self, db: Any, token: str, position: int, kind: str, payload: dict) -> Page:
        page = self.current_page(db, token)
        if (position, kind) != (page.position, page.kind):
            raise StaleSubmission(f"expected {page.kind} at {page.position}")
        if self.refuse is not None:
            raise self.refuse
        self.submitted.append((position, kind, payload))
        self.index = min(self.index + 1, len(self.pages) - 1)
        return self.pages[self.index]

    def apply(self, db: Any, token: str, position: int, kind: str, payload: dict) -> None:
        self.submit(db, token, position, kind, payload)


def one_page_each(study_b: bool = False) -> list[Page]:
    """Every page kind once, positions 0..n-1, in flow order (the quiz and the round summaries
    last before the completion page, so the other pages keep their positions)."""
    order = ["consent", "demographics", "instructions", "preference", "action", "feedback",
             "comparison", "post_study", "quiz", "round_done", "task_done", "complete"]
    ctx = contexts(study_b)
    return [Page(kind, i, ctx[kind]) for i, kind in enumerate(order)]
