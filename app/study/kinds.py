"""What a page kind is (oTree's Page): its name, template, context, form, submission, bot answer.

One `PageKind` holds everything about one kind of participant page; the families in
`app.study.pages` define them and `app.study.registry` collects them, so the flow, the web forms,
the templates, the progress rules and the bots all read the same object.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

# Where a page sits in the session, for the progress bar and the progress line:
# before the first task, a block's intro, inside a task before its rounds (the preference),
# a step of a round, a round's or task's summary, after the last task.
Stage = Literal["before", "intro", "task", "step", "round_over", "after"]

Context = Callable[[Any], dict[str, Any]]  # (app.study.sessions.View) -> the page's context
Submit = Callable[[Any, Any, Any, dict], Callable[[], None] | None]  # (db, sess, cfg, payload)
Form = Callable[[Mapping[str, str], Mapping[str, Any]], dict]  # (form fields, context) -> payload
BotAnswer = Callable[[Any, dict[str, Any]], dict[str, Any]]  # (app.bots.Bot, context) -> payload


@dataclass(frozen=True)
class PageKind:
    """One kind of participant page: everything the app needs to show, parse and apply it.

    `submit` changes the session (sets the next `page_kind`) and may return work to run last,
    under a study-wide lock; `form` reads the page's HTML form into the payload the JSON API
    sends; `bot` is what a scripted participant answers; `before_submit` runs before the session
    row is locked (the action page waits there for the previous learner update)."""

    name: str
    template: str
    context: Context
    stage: Stage
    submit: Submit | None = None
    form: Form | None = None
    bot: BotAnswer | None = None
    before_submit: Callable[[Any, str], None] | None = None
    assigned: bool = True  # False: shown before the session has a plan (consent, screen-out)
    in_lab_by_operator: bool = False  # lab mode: submitted on the operator console (app.lab)
    makes_clip: bool = False  # its submission decides a step whose clip can render ahead


@dataclass(frozen=True)
class Page:
    """What the participant sees now: kind, the position every POST must carry, the context."""

    kind: str
    position: int
    context: dict = field(default_factory=dict)
