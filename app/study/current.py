"""The page a session shows now: its kind's context with the study title and the progress."""

from __future__ import annotations

from sqlalchemy.orm import Session

from app.db.engine import read_only
from app.db.models import StudySession
from app.study.config import StudyConfig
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


def current_page(db: Session, token: str) -> Page:
    """The page the participant is on, read in a transaction of its own (unknown → 404)."""
    try:
        read_only(db)
        shown = page(db, session_by_token(db, token))
        db.commit()
    except BaseException:
        db.rollback()
        raise
    return shown
