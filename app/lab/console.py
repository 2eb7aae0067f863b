"""The operator console ``/admin/lab/{session}`` (the session's experimenter or an admin).

The page polls its live part (``/live``, 204 while nothing changed); its buttons POST with the
CSRF token; a USB button box that types keys is read by the page (keys from the study's
``[lab]`` section) and each key becomes a press POST at once. A POST from the page's script
(``X-Lab-Console: 1``) gets JSON (4xx with the reason when refused); a plain form POST is
redirected back to the console.
"""

from __future__ import annotations

import hashlib
from typing import Annotated, Any
from urllib.parse import quote

from fastapi import APIRouter, Form, HTTPException, Request
from fastapi.responses import HTMLResponse, JSONResponse, RedirectResponse, Response
from sqlalchemy import select
from sqlalchemy.orm import Session

from app.admin import accounts, audit
from app.admin.deps import DB, AdminDep, PostAdminDep, ReadDB
from app.db.lab_models import FINAL
from app.db.models import Episode, Event, StudySession, StudyVersion
from app.domains import get_domain
from app.domains.feasible import feasible
from app.lab import lsl, outbox, steps
from app.lab.hub import hub_of
from app.study import panel
from app.study.flow import FlowError
from app.study.pending import pending_of
from app.study.registry import kind_of
from app.study.wording import action_entry, state_text
from app.web.templating import templates

router = APIRouter(prefix="/admin/lab", tags=["lab"], include_in_schema=False)
NO_STORE = {"Cache-Control": "no-store", "Referrer-Policy": "no-referrer"}
Text = Annotated[str, Form(max_length=2000)]


def _lab(db: Session, admin: Any, session_id: int) -> steps.LabSession:
    """The lab session, if this account may see its study (403 audited, 404, 409); rights come
    first, so another study's session says nothing about itself (not even its mode)."""
    study_id = db.scalar(select(StudyVersion.study_id).join(
        StudySession, StudySession.study_version_id == StudyVersion.id)
        .where(StudySession.id == session_id))
    if study_id is not None and not accounts.may_see(db, admin, study_id):
        db.rollback()
        with Session(db.get_bind()) as writer:
            audit.record(writer, admin.username, admin.role, "access_denied",
                         f"session:{session_id}", page="lab console")
            writer.commit()
        raise HTTPException(403, f"you are not named on study {study_id!r}")
    try:
        return steps.lab_session(db, session_id)
    except FlowError as exc:
        raise HTTPException(exc.status, exc.message) from None


# --- what the console shows -------------------------------------------------------------------


def robot_status(request: Request, db: Session, lab: steps.LabSession,
                 sess: StudySession) -> dict[str, Any]:
    """offline / idle / moving / failed, with the step's command (its newest attempt)."""
    online = hub_of(request.app).online(lab.study_id, lab.config.lab.offline_after_seconds)
    p = pending_of(sess)
    command = None if p is None else outbox.latest(db, sess.id, *p.step)
    state = "idle"
    if command is not None and command.status in outbox.OPEN:
        state = "moving" if command.status == "accepted" else "sent"
    elif command is not None and command.status in ("failed", "cancelled"):
        state = "failed"
    return {"status": "offline" if not online else state, "online": online,
            "command": None if command is None else {
                "id": command.uid, "action": command.action, "status": command.status,
                "text": command.payload.get("action_text"), "reason": command.reason,
                "deliveries": command.deliveries}}


def live_context(request: Request, db: Session, lab: steps.LabSession) -> dict[str, Any]:
    """Everything the live part shows (also the JSON status)."""
    sess = db.get(StudySession, lab.id)
    db.refresh(sess)
    ep = db.scalar(select(Episode).where(
        Episode.session_id == sess.id, Episode.block_index == sess.block_index,
        Episode.episode_index == sess.episode_index))
    robot = robot_status(request, db, lab, sess)
    ctx: dict[str, Any] = {"sess": sess, "page": sess.page_kind, "robot": robot,
                           "paused": steps.paused(db, sess.id), "episode": None, "step": None,
                           "next_actions": [], "undo_actions": [], "can_close": False,
                           "ends_round": False}
    if ep is not None and kind_of(sess.page_kind).in_lab_by_operator:
        dom = get_domain(ep.domain)
        p = pending_of(sess)
        now_state = p.state_after if p is not None else ep.current_state
        ctx["episode"] = {"id": ep.id, "domain": ep.domain, "practice": ep.practice,
                          "steps_done": ep.steps_done, "state_text": state_text(
                              ep.domain, ep.current_state),
                          "picture": f"e{ep.id}t{ep.steps_done}",
                          "panel": panel.task_panel(dom, now_state, title=ep.domain,
                                                    option=ep.true_option,
                                                    practice_text=_practice_text(lab),
                                                    reused=False)}
        finished = robot["command"] is not None and robot["command"]["status"] in FINAL
        resolved = p is not None and (p.lab_correction or {}).get("command") == (
            robot["command"] or {}).get("id")
        ctx["can_close"] = finished and (robot["command"]["status"] == "done" or resolved)
        if p is not None:
            ends = dom.is_complete(dom.state_from_dict(p.state_after)) or \
                ep.steps_done + 1 >= lab.config.max_steps
            ctx["ends_round"] = ends
            ctx["step"] = {"t": p.t, "human": action_entry(ep.domain, p.human_action),
                           "robot": action_entry(ep.domain, p.robot_action),
                           "blocked": p.robot_blocked,
                           "correction": (p.lab_correction or {}).get("what"),
                           "feedback": steps.decided_feedback(db, sess.id, *p.step)}
            ctx["undo_actions"] = [action_entry(ep.domain, k) for k in p.unchosen("human")]
        if p is None or not ctx["ends_round"]:
            state = dom.state_from_dict(now_state)
            ctx["next_actions"] = [action_entry(ep.domain, a.key)
                                   for a in feasible(dom, state, "human")]
    ctx["presses"] = [{"id": r.id, "button": r.button, "key": r.key, "source": r.source,
                       "server_time": r.server_time.isoformat(timespec="milliseconds"),
                       "step": None if r.t is None else f"{r.episode_id}/{r.t}",
                       "attached": r.attached} for r in steps.presses(db, sess.id, 12)]
    ctx["notes"] = [dict(d) for d in db.scalars(select(Event.data).where(
        Event.session_id == sess.id, Event.kind == "lab:note").order_by(Event.id.desc())
        .limit(5))]
    ctx["stamp"] = _stamp(ctx)
    return ctx


def _practice_text(lab: steps.LabSession) -> str:
    return lab.config.practice.preference_text if lab.config.practice else ""


def _stamp(ctx: dict[str, Any]) -> str:
    sess, robot = ctx["sess"], ctx["robot"]
    parts = [sess.position, sess.page_kind, robot["status"], ctx["paused"],
             robot["command"] and (robot["command"]["id"], robot["command"]["status"]),
             [p["id"] for p in ctx["presses"]], len(ctx["notes"]), ctx["step"]]
    return hashlib.sha256(repr(parts).encode()).hexdigest()[:16]


def _status_json(ctx: dict[str, Any]) -> dict[str, Any]:
    return {"page": ctx["page"], "position": ctx["sess"].position, "paused": ctx["paused"],
            "robot": ctx["robot"], "step": ctx["step"], "can_close": ctx["can_close"],
            "ends_round": ctx["ends_round"],
            "next_actions": [a["key"] for a in ctx["next_actions"]],
            "presses": ctx["presses"], "stamp": ctx["stamp"]}


def _render(request: Request, name: str, **context: Any) -> HTMLResponse:
    context.setdefault("admin", getattr(request.state, "admin", None))
    context.setdefault("csrf_token", getattr(request.state, "csrf_token", ""))
    return templates.TemplateResponse(request, f"admin/{name}", context, headers=NO_STORE)


@router.get("/{session_id}", response_class=HTMLResponse)
def console(request: Request, db: ReadDB, admin: AdminDep, session_id: int,
            picture: int = 1) -> HTMLResponse:
    """The console page (``?picture=0``: no state picture, e.g. on a slow console machine)."""
    lab = _lab(db, admin, session_id)
    return _render(request, "lab.html", lab=lab, keys=lab.config.lab, picture=bool(picture),
                   **live_context(request, db, lab))


@router.get("/{session_id}/live", response_class=HTMLResponse)
def live(request: Request, db: ReadDB, admin: AdminDep, session_id: int, since: str = "",
         picture: int = 1) -> Response:
    """The live part; 204 while nothing changed since `since`."""
    lab = _lab(db, admin, session_id)
    ctx = live_context(request, db, lab)
    if since and since == ctx["stamp"]:
        return Response(status_code=204, headers=NO_STORE)
    return _render(request, "_lab_live.html", lab=lab, picture=bool(picture), **ctx)


@router.get("/{session_id}/status.json")
def status(request: Request, db: ReadDB, admin: AdminDep, session_id: int) -> JSONResponse:
    """The live state as JSON (scripts, tests)."""
    lab = _lab(db, admin, session_id)
    return JSONResponse(_status_json(live_context(request, db, lab)), headers=NO_STORE)


# --- what the operator does -------------------------------------------------------------------


def _done(request: Request, session_id: int, result: dict[str, Any] | None = None) -> Response:
    if request.headers.get("X-Lab-Console") == "1":
        return JSONResponse({"ok": True, **(result or {})}, headers=NO_STORE)
    return RedirectResponse(f"/admin/lab/{session_id}", status_code=303, headers=NO_STORE)


def _refused(request: Request, session_id: int, exc: FlowError) -> Response:
    if request.headers.get("X-Lab-Console") == "1":
        return JSONResponse({"detail": exc.message, **exc.detail}, status_code=exc.status,
                            headers=NO_STORE)
    return RedirectResponse(f"/admin/lab/{session_id}?error={quote(exc.message[:300])}",
                            status_code=303, headers=NO_STORE)


def _do(request: Request, db: Session, admin: Any, session_id: int, work) -> Response:
    lab = _lab(db, admin, session_id)
    db.commit()
    try:
        result = work(lab)
    except FlowError as exc:
        db.rollback()
        return _refused(request, session_id, exc)
    return _done(request, session_id, result)


@router.post("/{session_id}/action")
def action(request: Request, db: DB, admin: PostAdminDep, session_id: int,
           action: Annotated[str, Form(max_length=120)],
           client_time: Annotated[str | None, Form(max_length=64)] = None) -> Response:
    """One tap: the participant's action (closes the open step first); the robot command
    leaves as soon as the flow has chosen it."""
    def work(lab: steps.LabSession) -> dict[str, Any]:
        command = steps.enter_action(db, session_id, action, admin.username, client_time)
        lsl.mark(request.app, lab.study_id, "human_action", session=session_id, action=action,
                 command=command.uid, source="console")  # before the command's own marker
        hub_of(request.app).wake(lab.study_id)
        return {"command": command.uid}

    return _do(request, db, admin, session_id, work)


@router.post("/{session_id}/undo")
def undo(request: Request, db: DB, admin: PostAdminDep, session_id: int,
         action: Annotated[str, Form(max_length=120)]) -> Response:
    """Within the step: the participant really did `action`."""
    return _do(request, db, admin, session_id,
               lambda lab: steps.replace_action(db, session_id, action, admin.username))


@router.post("/{session_id}/close")
def close(request: Request, db: DB, admin: PostAdminDep, session_id: int) -> Response:
    """Close the open step without a next action (the round's last step)."""
    def work(lab: steps.LabSession) -> None:
        steps.close_step(db, session_id, admin.username)
        lsl.mark(request.app, lab.study_id, "step_closed", session=session_id)

    return _do(request, db, admin, session_id, work)


@router.post("/{session_id}/press")
def press(request: Request, db: DB, admin: PostAdminDep, session_id: int,
          button: Annotated[str, Form(max_length=8)],
          key: Annotated[str | None, Form(max_length=32)] = None,
          client_time: Annotated[str | None, Form(max_length=64)] = None) -> Response:
    """One button press from the button box (typed keys read by the console page)."""
    def work(lab: steps.LabSession) -> dict[str, Any]:
        row = steps.press(db, session_id, button, "console", key=key, client_time=client_time)
        lsl.mark(request.app, lab.study_id, "press", session=session_id, button=button,
                 attached=row.attached, step=None if row.t is None else [row.episode_id, row.t],
                 client_time=client_time, source="console")
        return {"press": row.id, "attached": row.attached,
                "step": None if row.t is None else [row.episode_id, row.t]}

    return _do(request, db, admin, session_id, work)


@router.post("/{session_id}/note")
def add_note(request: Request, db: DB, admin: PostAdminDep, session_id: int,
             text: Text) -> Response:
    """A free-text note on the current step."""
    return _do(request, db, admin, session_id,
               lambda lab: steps.note(db, session_id, text, admin.username))


@router.post("/{session_id}/pause")
def pause(request: Request, db: DB, admin: PostAdminDep, session_id: int) -> Response:
    """Pause: no next step and no command leaves until resumed."""
    def work(lab: steps.LabSession) -> None:
        steps.set_paused(db, session_id, True, admin.username, "pause")
        lsl.mark(request.app, lab.study_id, "pause", session=session_id)

    return _do(request, db, admin, session_id, work)


@router.post("/{session_id}/stop")
def stop(request: Request, db: DB, admin: PostAdminDep, session_id: int) -> Response:
    """Emergency stop: ``stop`` to the executor, the session paused (audited)."""
    def work(lab: steps.LabSession) -> dict[str, Any]:
        steps.set_paused(db, session_id, True, admin.username, "emergency stop")
        sent = hub_of(request.app).send(lab.study_id, {"type": "stop", "session": session_id})
        lsl.mark(request.app, lab.study_id, "stop", session=session_id, delivered=sent)
        audit.record(db, admin.username, admin.role, "lab_stop", f"session:{session_id}",
                     delivered=sent)
        db.commit()
        return {"delivered": sent}

    return _do(request, db, admin, session_id, work)


@router.post("/{session_id}/resume")
def resume(request: Request, db: DB, admin: PostAdminDep, session_id: int,
           confirm: Annotated[str, Form(max_length=16)] = "") -> Response:
    """Resume after pause or stop: needs ``confirm=yes`` (the console asks first)."""
    def work(lab: steps.LabSession) -> None:
        if confirm != "yes":
            raise FlowError(422, "resuming needs confirm=yes: check the robot and the "
                                 "workspace first", {"missing": ["confirm"]})
        steps.set_paused(db, session_id, False, admin.username, "resume")
        hub_of(request.app).wake(lab.study_id)
        lsl.mark(request.app, lab.study_id, "resume", session=session_id)

    return _do(request, db, admin, session_id, work)


@router.post("/{session_id}/retry")
def retry(request: Request, db: DB, admin: PostAdminDep, session_id: int) -> Response:
    """Send a failed robot action again (the step's next attempt)."""
    def work(lab: steps.LabSession) -> dict[str, Any]:
        command = steps.retry(db, session_id, admin.username)
        hub_of(request.app).wake(lab.study_id)
        return {"command": command.uid}

    return _do(request, db, admin, session_id, work)


@router.post("/{session_id}/correct")
def correct(request: Request, db: DB, admin: PostAdminDep, session_id: int,
            what: Annotated[str, Form(max_length=16)]) -> Response:
    """After a failure: what really happened (as_intended | no_effect)."""
    return _do(request, db, admin, session_id,
               lambda lab: steps.correct(db, session_id, what, admin.username))
