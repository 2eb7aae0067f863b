"""The participant flow as a server-owned state machine (oTree style; binding server contract).

The session row holds the position and the current page kind. Every submission names both; a
mismatch (stale tab, back button, replay, double click) raises StaleSubmission and changes nothing.
Everything one submission writes is committed in one transaction, with the session row locked
(``SELECT ... FOR UPDATE`` on PostgreSQL; SQLite transactions begin IMMEDIATE, see app.db.engine).
What each kind of page shows and does is its `PageKind`'s (app.study.registry); this module holds
the public entry points over them: start, the current page, apply a submission.
"""

from __future__ import annotations

from sqlalchemy import insert
from sqlalchemy.orm import Session

from app.db.base import utcnow
from app.db.models import Event
from app.study.current import current_page, page_after, page_at
from app.study.errors import GENERIC_REFUSAL, FlowError, StaleSubmission
from app.study.images import Clip, pending_clip
from app.study.kinds import Page
from app.study.registry import PAGE_KINDS
from app.study.sessions import (
    locked_with_episode,
    session_by_token,
    session_config,
    unfinished,
)
from app.study.starts import BOT_LABEL, start_many

__all__ = ["BOT_LABEL", "GENERIC_REFUSAL", "Clip", "FlowError", "Page", "StaleSubmission", "answer",
           "apply", "current_page", "page_at", "start_many", "submit", "unfinished"]


_APPLIED = "implied_applied"  # Session.info: (session row, config) the last `apply` committed
_INSERT_EVENT = insert(Event.__table__)


def log_submit(db: Session, session_id: int, kind: str, position: int, next_kind: str) -> None:
    """The submission's event row as a plain insert (no ORM object needs it: the unit of work's
    per-object bookkeeping saved), ids in the order the unit of work gave: last of the rows the
    submission added (an ORM row itself while any wait to be flushed)."""
    values = {"session_id": session_id, "kind": f"submit:{kind}", "position": position,
              "data": {"next": next_kind}}
    if db.new:
        db.add(Event(**values))
    else:
        db.execute(_INSERT_EVENT, values)


def submit(db: Session, token: str, position: int, kind: str, payload: dict) -> Page:
    """Apply one submission in one transaction and return the next page."""
    return answer(db, token, position, kind, payload)[0]


def answer(db: Session, token: str, position: int, kind: str,
           payload: dict) -> tuple[Page, Clip | None]:
    """Apply one submission; the next page and the clip to render ahead (see `apply`).

    The page is built after the commit (the write lock is held briefly) from the rows the
    transaction loaded, as they were committed: no read of the session, plan or episode again."""
    clip = apply(db, token, position, kind, payload)
    sess, cfg = db.info.pop(_APPLIED)
    return page_after(db, sess, cfg), clip


def apply(db: Session, token: str, position: int, kind: str, payload: dict,
          lab: bool = False) -> Clip | None:
    """Apply one submission in one transaction (a caller that redirects needs no next page);
    returns the clip of the step it decided when the study shows motion (to render ahead).
    The session row and config it committed stay on `db` for `answer`'s page.

    In lab mode the step pages are the operator console's (`app.lab.steps`, ``lab=True``)."""
    if not isinstance(payload, dict):
        raise FlowError(422, "payload must be an object")
    page_kind = PAGE_KINDS.get(kind)
    if page_kind is not None and page_kind.before_submit is not None:
        page_kind.before_submit(db, token)
    try:
        if page_kind is not None and page_kind.stage == "step":  # it reads the episode
            sess = locked_with_episode(db, token)
        else:
            sess = session_by_token(db, token, lock=True)
        if sess.position != position or sess.page_kind != kind:
            raise StaleSubmission(f"expected {sess.page_kind} at {sess.position}")
        if page_kind is None or page_kind.submit is None:
            raise FlowError(422, f"page {kind!r} takes no submission")
        cfg = session_config(db, sess)
        if cfg.lab is not None and page_kind.in_lab_by_operator and not lab:
            raise FlowError(409, f"lab mode: the {kind} of a step is recorded on the operator "
                                 "console (/admin/lab/<session>), not by the participant",
                            say="The experimenter records this step. Please follow the robot.")
        finish = page_kind.submit(db, sess, cfg, payload)
        sess.position += 1
        sess.last_activity = utcnow()
        log_submit(db, sess.id, kind, position, sess.page_kind)
        if finish is not None:  # work under a study-wide lock: everything else written first
            db.flush()
            finish()
        clip = pending_clip(db, sess) if page_kind.makes_clip and cfg.motion else None
        db.commit()
    except BaseException:
        db.rollback()
        raise
    db.info[_APPLIED] = (sess, cfg)
    return clip
