"""The endings: the completion page and the screen-out page (consent declined), each with its
code and the recruiter's return link. Neither takes a submission."""

from __future__ import annotations

from typing import Any

from sqlalchemy import select

from app.db.models import RecruitmentId
from app.study import completion
from app.study.kinds import PageKind
from app.study.sessions import View


def _redirect(view: View, code: str | None) -> str | None:
    """The completion redirect; none to Prolific for a session that did not come from Prolific
    (no PROLIFIC_PID: a lab pilot or a direct link), which would land on an error there."""
    if view.cfg.prolific is not None and not view.db.scalar(
            select(RecruitmentId.id).where(RecruitmentId.participant_id == view.sess.participant_id,
                                           RecruitmentId.name == "PROLIFIC_PID").limit(1)):
        return None
    return completion.redirect_url(view.cfg, code)


def _complete_context(view: View) -> dict[str, Any]:
    code = view.sess.completion_code
    return {"completion_code": code, "redirect_url": _redirect(view, code)}


def _screened_out_context(view: View) -> dict[str, Any]:
    code = view.sess.completion_code
    return {"screen_out_code": code, "redirect_url": _redirect(view, code)}


KINDS = (
    PageKind("complete", "complete.html", _complete_context, "after"),
    PageKind("screened_out", "screened_out.html", _screened_out_context, "after",
             assigned=False),
)
