"""The endings: the completion page and the screen-out page (consent declined), each with its
code and the recruiter's return link. Neither takes a submission."""

from __future__ import annotations

from typing import Any

from app.study import completion
from app.study.kinds import PageKind
from app.study.sessions import View


def _complete_context(view: View) -> dict[str, Any]:
    code = view.sess.completion_code
    return {"completion_code": code, "redirect_url": completion.redirect_url(view.cfg, code)}


def _screened_out_context(view: View) -> dict[str, Any]:
    code = view.sess.completion_code
    return {"screen_out_code": code, "redirect_url": completion.redirect_url(view.cfg, code)}


KINDS = (
    PageKind("complete", "complete.html", _complete_context, "after"),
    PageKind("screened_out", "screened_out.html", _screened_out_context, "after",
             assigned=False),
)
