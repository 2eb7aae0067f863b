"""The sessions: the live table, one session's record, pictures, clips and charts, and
exclusion and withdrawal."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import Form, HTTPException, Query, Request
from fastapi import Path as PathParam
from fastapi.responses import HTMLResponse, Response
from sqlalchemy import select
from sqlalchemy.orm import Session
from starlette.concurrency import run_in_threadpool

from app.admin import audit, live_charts, monitor, visibility
from app.admin.access import audit_now, session_of, study_of
from app.admin.deps import (
    DB,
    AdminDep,
    PostAdminDep,
    ReadDB,
    require_admin_role,
)
from app.admin.paging import page_of
from app.admin.rendering import NO_STORE, page, see_other
from app.admin.routers import admin_router
from app.admin.withdraw import withdraw_session
from app.db import models as m
from app.db.admin_models import EXCLUSION_REASONS, SessionExclusion
from app.export.answers import session_answers
from app.study.images import clip_ref, session_image_state, stored_clip_step
from app.web.images import clip_bytes, clip_response, jpeg_response

router = admin_router()


@router.get("/studies/{study_id}/sessions", response_class=HTMLResponse)
def sessions_partial(request: Request, db: ReadDB, admin: AdminDep, study_id: str,
                     q: Annotated[str, Query(max_length=200)] = "",
                     offset: Annotated[int, Query(ge=0, le=10**9)] = 0) -> HTMLResponse:
    """The sessions table and cell counts alone (htmx refresh every few seconds)."""
    study_of(db, study_id, admin)
    rows = visibility.session_rows(admin, monitor.session_rows(db, study_id))
    return page(request, "_sessions.html", study_id=study_id, q=q,
                 paged=page_of([r for r in rows if r.matches(q)], offset),
                 cells=monitor.cell_counts(rows))


@router.get("/sessions/{session_id}", response_class=HTMLResponse)
def session_page(request: Request, db: ReadDB, admin: AdminDep, session_id: int) -> HTMLResponse:
    """One session: live render, step history, curves, event log, exclusion, withdrawal."""
    sess = session_of(db, session_id, admin)
    version = db.get(m.StudyVersion, sess.study_version_id)
    exclusion = db.scalar(select(SessionExclusion)
                          .where(SessionExclusion.session_id == session_id))
    audit_now(db, admin, "view_session", f"session:{session_id}", study=version.study_id)
    return page(
        request, "session.html", sess=sess, study_id=version.study_id, exclusion=exclusion,
        events=monitor.events(db, session_id), reasons=EXCLUSION_REASONS,
        assignment=db.scalar(select(m.Assignment).where(m.Assignment.session_id == session_id)),
        **_live_context(db, sess),
    )


@router.get("/sessions/{session_id}/replay", response_class=HTMLResponse)
def session_replay(request: Request, db: ReadDB, admin: AdminDep, session_id: int) -> HTMLResponse:
    """Every recorded step of a session as its clip, in order (regenerated from stored states)."""
    sess = session_of(db, session_id, admin)
    return page(request, "replay.html", sess=sess,
                 history=monitor.step_history(db, session_id))


@router.get("/sessions/{session_id}/live", response_class=HTMLResponse)
def session_live(request: Request, db: ReadDB, admin: AdminDep, session_id: int,
                 since: Annotated[str, Query(max_length=40)] = "") -> Response:
    """The live part of the session page (htmx polls it); 204 while nothing changed (the
    stamp alone is read then: two small queries)."""
    sess = session_of(db, session_id, admin)
    if since and since == monitor.live_stamp(db, sess):
        return Response(status_code=204, headers=NO_STORE)
    return page(request, "_live.html", sess=sess, **_live_context(db, sess))


LIVE_STEPS = 20  # steps the live part lists (newest last)


def _live_context(db: Session, sess: m.StudySession) -> dict[str, Any]:
    """What the live part shows: status, the pending step, answers, the last steps, chart
    versions (the whole history is the replay page's)."""
    history = monitor.step_history(db, sess.id, last=LIVE_STEPS)
    config = db.get(m.StudyVersion, sess.study_version_id).config
    return {"history": history, "last": history[-1] if history else None,
            "steps": monitor.step_count(db, sess.id),
            "pending": monitor.pending_step(db, sess),
            "current_ref": monitor.current_render(db, sess),
            "answers": session_answers(db, sess.id, config),
            "blocks": live_charts.block_versions(db, sess.id),
            "stamp": monitor.live_stamp(db, sess)}


@router.get("/sessions/{session_id}/img/{ref}.jpg")
async def session_image(request: Request, db: ReadDB, admin: AdminDep, session_id: int,
                        ref: Annotated[str, PathParam(max_length=40)]) -> Response:
    """A rendered state of a session, authorised by the admin login (no participant token);
    each image served is audited."""
    def lookup() -> tuple:
        session_of(db, session_id, admin)
        db.commit()  # image_state reads in its own (read-only) transaction
        found = session_image_state(db, session_id, ref)
        audit_now(db, admin, "view_image", f"session:{session_id}", ref=ref)
        return found

    domain, state, highlight = await run_in_threadpool(lookup)
    return await jpeg_response(request, domain, state, highlight)



@router.get("/sessions/{session_id}/clip/{ref}.{fmt}")
async def session_clip(request: Request, db: ReadDB, admin: AdminDep, session_id: int,
                       ref: Annotated[str, PathParam(max_length=40)],
                       fmt: Annotated[str, PathParam(pattern="^(mp4|webp)$")]) -> Response:
    """A step's motion clip, authorised by the admin login (no participant token); audited.

    The same bytes as the participant's clip of that step (same cache key); 404 for a ref that
    names no recorded step, 503 when it cannot be rendered (the page keeps the still poster).
    """
    def lookup() -> tuple:
        session_of(db, session_id, admin)
        parsed = clip_ref(ref)
        found = stored_clip_step(db, session_id, *parsed) if parsed else None
        db.commit()
        if found is None:
            raise HTTPException(404, f"session {session_id} has no recorded step {ref!r}")
        audit_now(db, admin, "view_clip", f"session:{session_id}", ref=ref)
        return found

    domain, step, before, after = await run_in_threadpool(lookup)
    try:
        body = await clip_bytes(request.app, domain, step, (before, after), fmt)
    except Exception as exc:  # the poster (the After still) stays; the log says why
        raise HTTPException(503, "this clip cannot be rendered now") from exc
    return clip_response(body, fmt)


@router.get("/sessions/{session_id}/blocks/{block}/{chart}.svg")
def session_chart(db: ReadDB, admin: AdminDep, session_id: int, block: int, chart: str,
                  v: Annotated[str, Query(max_length=40)] = "") -> Response:
    """belief / l2 / f1 chart of one block of a session (all: the three in a row), as of the
    block's last learner update (drawn once per update); a URL naming that update (`v`) may be
    kept by the browser."""
    session_of(db, session_id, admin)
    found = live_charts.chart_svg(db, session_id, block, chart)
    if found is None:
        raise HTTPException(404, f"no chart {chart!r} of block {block}; charts: "
                                 f"{', '.join(live_charts.CHARTS)} or all, of a started block")
    svg, version = found
    cache = "private, max-age=86400, immutable" if v == version else "no-store"
    return Response(svg, media_type="image/svg+xml", headers={"Cache-Control": cache})


@router.post("/sessions/{session_id}/exclude")
def exclude(
    db: DB, admin: PostAdminDep, session_id: int,
    reason: Annotated[str, Form(max_length=16)],
    note: Annotated[str, Form(max_length=2000)] = "",
) -> Response:
    """Mark a session excluded (test / bot / inattentive / other) with a reason."""
    session_of(db, session_id, admin)
    if reason not in EXCLUSION_REASONS:
        valid = ", ".join(EXCLUSION_REASONS)
        raise HTTPException(422, f"unknown reason {reason!r}; valid: {valid}")
    row = db.scalar(select(SessionExclusion).where(SessionExclusion.session_id == session_id))
    if row is None:
        row = SessionExclusion(session_id=session_id, reason=reason, note=note,
                               excluded_by=admin.username)
        db.add(row)
    row.reason, row.note, row.excluded_by = reason, note, admin.username
    audit.record(db, admin.username, admin.role, "exclude", f"session:{session_id}",
                 reason=reason, note=note)
    db.commit()
    return see_other(f"/admin/sessions/{session_id}")


@router.post("/sessions/{session_id}/include")
def include(db: DB, admin: PostAdminDep, session_id: int) -> Response:
    """Undo an exclusion."""
    session_of(db, session_id, admin)
    row = db.scalar(select(SessionExclusion).where(SessionExclusion.session_id == session_id))
    if row is not None:
        db.delete(row)
        audit.record(db, admin.username, admin.role, "include", f"session:{session_id}")
        db.commit()
    return see_other(f"/admin/sessions/{session_id}")


@router.post("/sessions/{session_id}/withdraw")
def withdraw(
    db: DB, admin: PostAdminDep, session_id: int,
    confirm: Annotated[str, Form(max_length=32)] = "",
) -> Response:
    """Delete every row of the session (admin role; type WITHDRAW to confirm); audit kept."""
    sess = session_of(db, session_id, admin)
    require_admin_role(admin)
    if confirm != "WITHDRAW":
        raise HTTPException(422, "type WITHDRAW to confirm the deletion")
    study_id = db.get(m.StudyVersion, sess.study_version_id).study_id
    participant = sess.participant_id
    counts = withdraw_session(db, session_id)
    audit.record(db, admin.username, admin.role, "withdraw", f"session:{session_id}",
                 participant=participant, study=study_id, deleted=counts)
    db.commit()
    return see_other(f"/admin/studies/{study_id}")
