"""The built-in robot bridge: the executor's WebSocket ``/lab/ws`` (protocol: app.lab.protocol).

The handler only moves frames; each database step (device check, answers, outbox reads) runs in
the thread pool in a transaction of its own. Refusals (unknown token, an answer for another
session or an old step, a bad frame) are answered with ``refused``, logged and audited.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from typing import Any

from fastapi import APIRouter, WebSocket, WebSocketDisconnect
from sqlalchemy import select
from sqlalchemy.orm import Session
from starlette.concurrency import run_in_threadpool

from app.admin import audit
from app.db.models import StudySession, StudyVersion
from app.lab import devices, lsl, outbox, steps
from app.lab.hub import POLL_SECONDS, WAKE, Connection, hub_of
from app.lab.protocol import ANSWERS, VERSION, ProtocolError, answer_fields, dumps, parse
from app.study.flow import FlowError
from app.study.pages.step import FEEDBACK
from app.study.pending import pending_of

log = logging.getLogger(__name__)
router = APIRouter(tags=["lab"])
HELLO_SECONDS = 5.0
CLOSE_REFUSED, CLOSE_REPLACED, CLOSE_PROTOCOL = 4401, 4409, 4400


def _audit(factory: Any, actor: str, target: str | None, **detail: Any) -> None:
    """One refusal in the audit log (its own transaction) and the server log."""
    log.warning("lab bridge refused (%s, %s): %s", actor, target, detail)
    with factory() as writer:
        audit.record(writer, actor, "device", "lab_refused", target, **detail)
        writer.commit()


def _hello(factory: Any, token: object) -> tuple[int, str] | None:
    """(device id, study id) of a token, or None (audited)."""
    with factory() as db:
        device = devices.device_for(db, token)
        found = None if device is None else (device.id, device.study_id)
        db.commit()
    if found is None:
        _audit(factory, "unknown device", None, reason="unknown or revoked device token")
    return found


def _recover(factory: Any, study_id: str) -> None:
    """Commands for pending steps whose command a crash kept from being written."""
    with factory() as db:
        rows = db.scalars(select(StudySession).join(
            StudyVersion, StudyVersion.id == StudySession.study_version_id).where(
            StudyVersion.study_id == study_id, StudySession.page_kind == FEEDBACK.name,
            StudySession.status == "active")).all()
        for sess in rows:
            p = pending_of(sess)
            if p is not None and outbox.latest(db, sess.id, *p.step) is None:
                outbox.ensure(db, sess, study_id)
        db.commit()


def _due(factory: Any, study_id: str, skip: set[str]) -> list[dict[str, Any]]:
    """Payloads of the study's open commands not yet sent on this connection (paused held)."""
    with factory() as db:
        commands = outbox.undelivered(db, study_id, skip, held=set())
        held = {c.session_id for c in commands if steps.paused(db, c.session_id)}
        due = [dict(c.payload) for c in commands if c.session_id not in held]
        db.commit()
    return due


def _sent(factory: Any, uid: str) -> None:
    with factory() as db:
        outbox.mark_sent(db, uid)
        db.commit()


def _answer(factory: Any, conn: Connection, message: dict[str, Any]) -> dict[str, Any]:
    """Store an accepted/done/failed answer; the reply frame (ack or refused)."""
    try:
        uid, session, episode, t, reason = answer_fields(message)
    except ProtocolError as exc:
        _audit(factory, f"device:{conn.device_id}", f"study:{conn.study_id}", reason=str(exc))
        return {"type": "refused", "id": message.get("id"), "reason": str(exc)}
    with factory() as db:
        try:
            status = outbox.record_answer(db, conn.study_id, conn.device_id, message["type"],
                                          uid, session, episode, t, reason)
            db.commit()
        except outbox.Refused as exc:
            db.rollback()
            _audit(factory, f"device:{conn.device_id}", f"session:{session}", id=uid,
                   answer=message["type"], reason=str(exc))
            return {"type": "refused", "id": uid, "reason": str(exc)}
    return {"type": "ack", "id": uid, "status": status}


def _check_own(db: Session, conn: Connection, session: object) -> None:
    """Refuse (403) a message about a session that is not a lab session of this device's study."""
    lab = steps.lab_session(db, session) if isinstance(session, int) else None
    if lab is None or lab.study_id != conn.study_id:
        raise FlowError(403, f"session {session!r} is not of this device's study")


def _press(factory: Any, conn: Connection, message: dict[str, Any]) -> dict[str, Any]:
    """A button press published by the lab's side of the bridge."""
    session = message.get("session")
    with factory() as db:
        try:
            _check_own(db, conn, session)
            row = steps.press(db, session, message.get("button"), "bridge",
                              key=message.get("key"), client_time=message.get("time"))
        except FlowError as exc:
            db.rollback()
            _audit(factory, f"device:{conn.device_id}", f"session:{session}",
                   message="press", reason=exc.message)
            return {"type": "refused", "id": None, "reason": exc.message}
    return {"type": "ack", "press": row.id, "attached": row.attached}


def _human_action(factory: Any, conn: Connection, message: dict[str, Any]) -> dict[str, Any]:
    """The participant's action as the lab's perception saw it (instead of the console tap)."""
    session = message.get("session")
    with factory() as db:
        try:
            _check_own(db, conn, session)
            command = steps.enter_action(db, session, message.get("action"),
                                         f"perception:device{conn.device_id}",
                                         client_time=message.get("time"))
        except FlowError as exc:
            db.rollback()
            _audit(factory, f"device:{conn.device_id}", f"session:{session}",
                   message="human_action", reason=exc.message)
            return {"type": "refused", "id": None, "reason": exc.message}
    return {"type": "ack", "human_action": message.get("action"), "command": command.uid}


async def _sender(ws: WebSocket, conn: Connection, factory: Any) -> None:
    """Deliver due commands and control messages on this connection until it closes."""
    while True:
        try:
            item = await asyncio.wait_for(conn.queue.get(), POLL_SECONDS)
        except TimeoutError:
            item = WAKE
        if item is not WAKE:
            await conn.send(dumps(item))
            continue
        for payload in await run_in_threadpool(_due, factory, conn.study_id, set(conn.sent)):
            await conn.send(dumps(payload))
            lsl.mark(ws.app, conn.study_id, "command_sent", id=payload["id"],
                     session=payload["session"], step=payload["step"], action=payload["action"])
            conn.sent.add(payload["id"])
            await run_in_threadpool(_sent, factory, payload["id"])


@router.websocket("/lab/ws")
async def bridge(ws: WebSocket) -> None:
    """One executor: hello (token) → welcome → commands out, answers in, until it closes."""
    factory = ws.app.state.sessionmaker
    await ws.accept()
    try:
        hello = parse(await asyncio.wait_for(ws.receive_text(), HELLO_SECONDS))
        if hello["type"] != "hello":
            raise ProtocolError('the first message must be {"type": "hello", "token": ...}')
    except (ProtocolError, TimeoutError, WebSocketDisconnect) as exc:
        with contextlib.suppress(Exception):
            await ws.send_text(dumps({"type": "refused", "id": None, "reason": str(exc)}))
            await ws.close(CLOSE_PROTOCOL)
        return
    found = await run_in_threadpool(_hello, factory, hello.get("token"))
    if found is None:
        await ws.send_text(dumps({"type": "refused", "id": None,
                                  "reason": "unknown or revoked device token"}))
        await ws.close(CLOSE_REFUSED)
        return
    device_id, study_id = found
    conn = Connection(study_id, device_id, str(hello.get("executor", ""))[:64], ws)
    hub = hub_of(ws.app)
    old = hub.attach(conn)
    if old is not None:
        with contextlib.suppress(Exception):
            await old.websocket.close(CLOSE_REPLACED)
    await run_in_threadpool(_recover, factory, study_id)
    lab = _lab_of(ws.app, study_id)
    await ws.send_text(dumps({"type": "welcome", "protocol": VERSION, "study": study_id,
                              "heartbeat_seconds": lab.heartbeat_seconds if lab else 0.5}))
    sender = asyncio.create_task(_sender(ws, conn, factory))
    try:
        await _receive(ws, conn, factory)
    finally:
        sender.cancel()
        with contextlib.suppress(asyncio.CancelledError, Exception):
            await sender
        hub.detach(conn)


async def _receive(ws: WebSocket, conn: Connection, factory: Any) -> None:
    while True:
        try:
            text = await ws.receive_text()
        except (WebSocketDisconnect, RuntimeError):
            return
        conn.last_seen = time.monotonic()
        try:
            message = parse(text)
        except ProtocolError as exc:
            await conn.send(dumps({"type": "refused", "id": None, "reason": str(exc)}))
            continue
        kind = message["type"]
        if kind == "ping":
            await conn.send(dumps({"type": "pong"}))
        elif kind in ANSWERS:
            reply = await run_in_threadpool(_answer, factory, conn, message)
            await conn.send(dumps(reply))
            if reply["type"] == "ack":
                lsl.mark(ws.app, conn.study_id, kind, id=reply["id"],
                         session=message.get("session"), step=message.get("step"),
                         reason=message.get("reason"))
        elif kind == "press":
            reply = await run_in_threadpool(_press, factory, conn, message)
            await conn.send(dumps(reply))
            if reply["type"] == "ack":
                lsl.mark(ws.app, conn.study_id, "press", session=message.get("session"),
                         button=message.get("button"), attached=reply["attached"],
                         source="bridge")
        elif kind == "human_action":
            reply = await run_in_threadpool(_human_action, factory, conn, message)
            await conn.send(dumps(reply))
            conn.queue.put_nowait(WAKE)
            if reply["type"] == "ack":
                lsl.mark(ws.app, conn.study_id, "human_action", session=message.get("session"),
                         action=message.get("action"), command=reply["command"],
                         source="perception")
        else:
            await conn.send(dumps({"type": "refused", "id": message.get("id"),
                                   "reason": f"unknown type {kind!r}; allowed: ping, "
                                             f"{', '.join(ANSWERS)}, press, human_action"}))


def _lab_of(app: Any, study_id: str):
    config = getattr(app.state, "studies", {}).get(study_id)
    return None if config is None else config.lab
