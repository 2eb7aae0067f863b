"""The robot bridge and the lab step loop in-process (TestClient WebSocket as the executor):
refusals are logged and audited, answers stored once, presses attached by the documented rule."""

from __future__ import annotations

from sqlalchemy import func, select

from app.db.admin_models import AuditEntry
from app.db.lab_models import LabCommand, LabPress
from app.db.models import ExplicitFeedback, Step
from tests.bots import API, submit
from tests.lab.conftest import start_lab_session

JSON = {"X-Lab-Console": "1"}


def _post(client, sid: int, what: str, **data):
    return client.post(f"/admin/lab/{sid}/{what}", data={**data, "csrf_token": client.csrf},
                       headers=JSON)


def _answer(ws, kind: str, command: dict, **extra) -> dict:
    ws.send_json({"type": kind, "id": command["id"], "session": command["session"],
                  "step": {"episode": command["step"]["episode"], "t": command["step"]["t"]},
                  **extra})
    return ws.receive_json()


def _hello(ws, token: str) -> dict:
    ws.send_json({"type": "hello", "token": token, "executor": "test"})
    return ws.receive_json()


def _refusals(client) -> int:
    with client.app.state.sessionmaker() as db:
        return db.scalar(select(func.count()).select_from(AuditEntry)
                         .where(AuditEntry.action == "lab_refused"))


def test_a_wrong_device_token_is_refused_logged_and_audited(lab_client, caplog):
    import pytest
    from starlette.websockets import WebSocketDisconnect

    with lab_client.websocket_connect("/lab/ws") as ws:
        reply = _hello(ws, "dev_not-a-token-of-this-server")
        assert reply["type"] == "refused" and "device token" in reply["reason"]
        with pytest.raises(WebSocketDisconnect) as closed:
            ws.receive_json()
    assert closed.value.code == 4401
    assert _refusals(lab_client) == 1
    assert "lab bridge refused" in caplog.text


def test_a_step_through_the_bridge_and_the_button_rule(lab_client):
    client = lab_client
    token, sid, bot = start_lab_session(client)
    page = client.get(f"{API}/sessions/{token}").json()
    own = submit(client, token, page, bot.answer(page))  # lab mode: the console records steps
    assert own.status_code == 409 and "operator console" in own.json()["detail"]
    screen = client.get(f"/s/{token}")  # the participant's own screen during the steps
    assert screen.status_code == 200 and "Work with the robot" in screen.text
    assert 'id="step-form"' not in screen.text

    assert _post(client, sid, "press", button="accept", key="g").json()["attached"] == "none"
    with client.websocket_connect("/lab/ws") as ws:
        assert _hello(ws, client.device_token)["type"] == "welcome"
        key = page["context"]["human_actions"][0]["key"]
        entered = _post(client, sid, "action", action=key,
                        client_time="2026-12-23T15:00:00+00:00")
        assert entered.status_code == 200, entered.text
        command = ws.receive_json()
        assert command["type"] == "command" and command["id"] == entered.json()["command"]
        assert command["session"] == sid and command["step"]["t"] == 0
        assert command["action_text"] and command["human_action"] == key
        assert _answer(ws, "accepted", command) == {"type": "ack", "id": command["id"],
                                                    "status": "accepted"}
        moving = _post(client, sid, "action", action=key)
        assert moving.status_code == 409 and "robot" in moving.json()["detail"]
        assert _post(client, sid, "press", button="reject").json()["attached"] == "none"
        assert _answer(ws, "done", command)["status"] == "done"
        assert _answer(ws, "done", command)["status"] == "done"  # re-sent: stored once
        other = dict(command, session=sid + 1000)
        assert _answer(ws, "done", other)["type"] == "refused"
        assert _answer(ws, "failed", command, reason="late")["type"] == "refused"

        first = _post(client, sid, "press", button="reject", key="r").json()
        second = _post(client, sid, "press", button="accept", key="g").json()  # a double press
        assert first["attached"] == second["attached"] == "open"
        assert first["step"] == second["step"] == [command["step"]["episode"], 0]
        # a conforming executor pings every heartbeat; without it a slow machine's pauses read
        # as "offline" (offline_after_seconds), which is its own test below
        ws.send_json({"type": "ping"})
        assert ws.receive_json()["type"] == "pong"
        status = client.get(f"/admin/lab/{sid}/status.json").json()
        assert status["robot"]["status"] == "idle" and status["step"]["feedback"] == "accept"

        nxt = status["next_actions"][0]
        assert _post(client, sid, "action", action=nxt).status_code == 200  # closes step 0
        command2 = ws.receive_json()
        assert command2["step"]["t"] == 1
        late = _post(client, sid, "press", button="reject").json()  # judges step 0, closed
        assert late["attached"] == "closed" and late["step"] == first["step"]
        assert _answer(ws, "accepted", command)["status"] == "done"  # old step: stays done

    with client.app.state.sessionmaker() as db:
        steps = db.scalars(select(Step).where(Step.session_id == sid)).all()
        assert [s.t for s in steps] == [0] and steps[0].human_action == key
        assert steps[0].robot_action == command["action"]
        assert db.scalar(select(ExplicitFeedback.accepted)
                         .where(ExplicitFeedback.step_id == steps[0].id)) is True
        presses = db.scalars(select(LabPress).where(LabPress.session_id == sid)
                             .order_by(LabPress.id)).all()
        assert [(p.button, p.attached) for p in presses] == [
            ("accept", "none"), ("reject", "none"), ("reject", "open"), ("accept", "open"),
            ("reject", "closed")]
        row = db.scalar(select(LabCommand).where(LabCommand.uid == command["id"]))
        assert (row.status, row.deliveries) == ("done", 1) and row.finished_at is not None
    assert _refusals(client) == 2  # the other session's answer and the late failure
    with client.app.state.sessionmaker() as db:
        from app.export import tables

        exported = {name: list(rows) for name, rows in tables.stream(
            db, "lab_b", names=["lab_commands", "lab_presses"])}
    assert [c["uid"] for c in exported["lab_commands"]] == [command["id"], command2["id"]]
    assert exported["lab_commands"][0]["status"] == "done"
    assert [(p["button"], p["attached"]) for p in exported["lab_presses"]] == [
        (p.button, p.attached) for p in presses]


def test_robot_sim_never_moves_twice_for_one_command_id():
    import asyncio

    from app.lab.robot_sim import RobotSim, SimOptions

    command = {"type": "command", "id": "s1e1t0a1", "session": 1, "action": "WAIT",
               "step": {"episode": 1, "t": 0, "attempt": 1}, "blocked": True}

    async def deliver_three_times() -> RobotSim:
        sim = RobotSim("ws://unused", "token", SimOptions(time_scale=0.0))
        for _ in range(3):  # first delivery, a re-delivery while moving, one after done
            await sim._command(dict(command))
            await asyncio.sleep(0)
        await asyncio.gather(*sim._moving.values())
        await sim._command(dict(command))
        return sim

    sim = asyncio.run(deliver_three_times())
    assert sim.executions == ["s1e1t0a1"]
    assert sim.journal["s1e1t0a1"]["status"] == "done"
    assert sim.unacked["s1e1t0a1"]["type"] == "done"  # re-sent until the server acks it


def test_robot_sim_render_writes_the_clip_of_each_command_it_executes(tmp_path):
    """`implied robot-sim --render DIR`: one command, one clip (the project's clip renderer),
    written once although the command is delivered twice."""
    import argparse
    import asyncio
    import os

    import pytest

    from app.commands import robot_sim as command_line
    from app.domains import get_domain
    from app.lab.robot_sim import RobotSim, SimOptions
    from app.render.clip import clip_format, decode_frames
    from app.render.probe import render_status

    if (status := render_status()) != "ok":
        if os.environ.get("CI") or os.environ.get("IMPLIED_REQUIRE_GL"):
            pytest.fail(f"no headless GL backend on CI: {status}")
        pytest.skip(f"no headless GL backend: {status}")
    parser = argparse.ArgumentParser()
    command_line.add_arguments(parser)
    args = parser.parse_args(["--url", "ws://x", "--token", "t", "--render", str(tmp_path),
                              "--render-size", "160x120"])
    assert args.render == tmp_path and command_line.render_size(args.render_size) == (160, 120)
    with pytest.raises(SystemExit):
        command_line.render_size("160")
    dom = get_domain("block_sorting")
    state = dom.initial_state("2")
    key = f"PICK {state.items('mid')[0]} mid"
    after, blocked = dom.step_outcome(state, key, "WAIT")
    command = {"type": "command", "id": "s1e1t0a1", "session": 1, "action": key,
               "human_action": "WAIT", "blocked": blocked, "domain": "block_sorting",
               "step": {"episode": 1, "t": 0, "attempt": 1},
               "state_before": dom.state_to_dict(state), "state_after": dom.state_to_dict(after)}

    async def execute() -> RobotSim:
        sim = RobotSim("ws://unused", "token", SimOptions(time_scale=0.0, render_dir=tmp_path,
                                                          render_size=(160, 120)))
        for _ in range(2):
            await sim._command(dict(command))
        while sim._moving:
            await asyncio.gather(*sim._moving.values())
        return sim

    sim = asyncio.run(execute())
    fmt = clip_format()
    assert sim.clips == [tmp_path / f"s1e1t0a1.{fmt}"]
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"s1e1t0a1.{fmt}"]
    data = sim.clips[0].read_bytes()
    assert data[4:8] == b"ftyp" if fmt == "mp4" else data[:4] == b"RIFF"
    frames = decode_frames(data)
    assert len(frames) > 2 and frames[0].shape == (120, 160, 3)
    assert sim.journal["s1e1t0a1"]["status"] == "done"


def test_an_executor_silent_for_longer_than_offline_after_is_offline():
    import time

    from app.lab.hub import Connection, Hub

    async def attach() -> Hub:
        hub = Hub()
        hub.attach(Connection("lab_b", 1, "sim", websocket=None))
        return hub

    import asyncio

    hub = asyncio.run(attach())
    assert hub.online("lab_b", 1.5)
    hub.connection("lab_b").last_seen = time.monotonic() - 2.0
    assert not hub.online("lab_b", 1.5) and not hub.online("other", 1.5)


def test_perception_and_bridge_buttons_instead_of_the_console(lab_client):
    client = lab_client
    token, sid, _bot = start_lab_session(client)
    key = client.get(f"{API}/sessions/{token}").json()["context"]["human_actions"][-1]["key"]
    with client.websocket_connect("/lab/ws") as ws:
        assert _hello(ws, client.device_token)["type"] == "welcome"
        ws.send_json({"type": "human_action", "session": sid, "action": key})
        replies = {m["type"]: m for m in (ws.receive_json(), ws.receive_json())}
        command = replies["command"]
        assert replies["ack"]["command"] == command["id"] and command["human_action"] == key
        assert _answer(ws, "done", command)["status"] == "done"
        ws.send_json({"type": "press", "session": sid, "button": "reject", "key": "topic"})
        assert ws.receive_json()["attached"] == "open"
        ws.send_json({"type": "human_action", "session": sid + 99, "action": key})
        assert ws.receive_json()["type"] == "refused"
    with client.app.state.sessionmaker() as db:
        row = db.scalar(select(LabPress).where(LabPress.session_id == sid))
        assert (row.source, row.button, row.t) == ("bridge", "reject", 0)
