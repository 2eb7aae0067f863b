"""The page a session shows now: its kind's context with the study title and the progress."""

from __future__ import annotations

from sqlalchemy.orm import Session

from app.db.engine import read_only, reading
from app.db.models import StudySession
from app.study.config import StudyConfig
from app.study.errors import StaleSubmission
from app.study.kinds import Page
from app.study.progress import progress
from app.study.registry import kind_of
from app.study.sessions import View, session_by_token, session_config


def page_of(view: View) -> Page:
    """The page of the session in `view`, built from its page kind."""
    sess = view.sess
    kind = kind_of(sess.page_kind)
    context = {"study_title": view.cfg.title, "progress": progress(view, kind)}
    if view.cfg.lab is not None:
        context["lab"] = True  # the step pages are the operator console's (app.lab)
    context.update(kind.context(view))
    return Page(sess.page_kind, sess.position, context)


def page(db: Session, sess: StudySession) -> Page:
    """The page of a loaded session row."""
    return page_of(View(db, sess, session_config(db, sess)))


def first_page(db: Session, sess: StudySession, cfg: StudyConfig) -> Page:
    """The page of a session that has just been created (`sess` need not be ORM-loaded)."""
    return page_of(View(db, sess, cfg))


def page_after(db: Session, sess: StudySession, cfg: StudyConfig) -> Page:
    """The page of a session whose submission has just committed, built from the rows that
    transaction loaded (the session row, its episode; the plan is cached): what a fresh read
    would show, without reading it again. A read it still needs is a reader's transaction."""
    try:
        with reading():
            shown = page_of(View(db, sess, cfg))
        db.commit()  # ends the reader's transaction, if the page began one
    except BaseException:
        db.rollback()
        raise
    return shown


def current_page(db: Session, token: str) -> Page:
    """The page the participant is on, read in a transaction of its own (unknown → 404)."""
    return page_at(db, token)


def page_at(db: Session, token: str, position: int | None = None,
            kind: str | None = None) -> Page:
    """The page a POST at (`position`, `kind`) answers, built once: the envelope is checked
    against the session row first, so a stale one (StaleSubmission) builds nothing."""
    try:
        read_only(db)
        sess = session_by_token(db, token)
        if position is not None and (sess.position, sess.page_kind) != (position, kind):
            raise StaleSubmission(f"expected {sess.page_kind} at {sess.position}")
        shown = page(db, sess)
        db.commit()
    except BaseException:
        db.rollback()
        raise
    return shown
