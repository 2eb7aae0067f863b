"""Reliability in the lab: the executor drops mid-action, the server is killed (-9) while the
robot moves; afterwards every command is executed once, stored once and the session goes on."""

from __future__ import annotations

import asyncio
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import closing

import httpx
import numpy as np
import pytest
from sqlalchemy import create_engine, select
from sqlalchemy.orm import Session

from app.db.lab_models import LabCommand
from app.db.models import Step
from app.lab.robot_sim import RobotSim, SimOptions
from tests.bots import Bot, start
from tests.lab.conftest import LAB_STUDY_ID, OPERATOR, PASSWORD, walk_to_step
from tests.system.adminlogin import operator_client

pytestmark = pytest.mark.slow


def wait_until(check: Callable[[], object], timeout: float = 30.0, what: str = "") -> object:
    """Poll `check` until it is true (bounded; the bound is generous, not a timing claim)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        found = check()
        if found:
            return found
        time.sleep(0.05)
    raise AssertionError(f"not within {timeout} s: {what}")


class SimThread:
    """robot-sim's executor on an event loop of its own (the test can count what it moved)."""

    def __init__(self, url: str, token: str, options: SimOptions) -> None:
        self.loop = asyncio.new_event_loop()
        self.ready = threading.Event()
        self.thread = threading.Thread(target=self._run, args=(url, token, options), daemon=True)
        self.thread.start()
        self.ready.wait(10)

    def _run(self, url: str, token: str, options: SimOptions) -> None:
        asyncio.set_event_loop(self.loop)
        self.sim = RobotSim(url, token, options)
        self.ready.set()
        self.loop.run_until_complete(self.sim.run())

    def do(self, coro) -> None:
        asyncio.run_coroutine_threadsafe(coro, self.loop).result(10)

    def outcome(self, uid: str) -> str | None:
        return self.sim.journal.get(uid, {}).get("status")

    def close(self) -> None:
        self.loop.call_soon_threadsafe(self.sim.stop)
        self.thread.join(10)
        self.loop.close()


@pytest.fixture
def rig(lab_live) -> Iterator[dict]:
    engine = create_engine(lab_live.db_url)
    sim = SimThread(lab_live.url.replace("http", "ws") + "/lab/ws", lab_live.device_token,
                    SimOptions(time_scale=1.0))
    try:
        yield {"server": lab_live, "engine": engine, "sim": sim}
    finally:
        sim.close()
        engine.dispose()


def _command(engine, uid: str) -> LabCommand:
    with Session(engine) as db:
        return db.scalar(select(LabCommand).where(LabCommand.uid == uid))


def test_a_drop_and_a_kill_9_neither_lose_nor_repeat_a_robot_action(rig):
    server, engine, sim = rig["server"], rig["engine"], rig["sim"]
    wait_until(sim.sim.connected.is_set, what="robot-sim connected")
    bot = Bot(np.random.default_rng(2), feedback_skip=0.0)
    with httpx.Client(base_url=server.url, timeout=60) as participant, \
            closing(operator_client(server.url, OPERATOR, PASSWORD)) as operator:
        token, page = start(participant, LAB_STUDY_ID)
        page = walk_to_step(participant, token, bot, page)
        with Session(engine) as db:
            from app.db.models import StudySession

            sid = db.scalar(select(StudySession.id).where(StudySession.token == token))

        def enter() -> str:
            status = operator.get(f"/admin/lab/{sid}/status.json").json()
            response = operator.post(f"/admin/lab/{sid}/action",
                                     data={"action": status["next_actions"][0]})
            assert response.status_code == 200, response.text
            return response.json()["command"]

        # 1. the executor's connection drops while the robot moves
        first = enter()
        wait_until(lambda: first in sim.sim.executions, what="first command moving")
        sim.do(sim.sim.drop(hold=True))
        wait_until(lambda: operator.get(f"/admin/lab/{sid}/status.json").json()["robot"][
            "status"] == "offline", what="console shows offline")
        wait_until(lambda: sim.outcome(first) == "done", what="motion finished offline")
        assert _command(engine, first).status != "done"  # the outcome has not arrived yet
        sim.loop.call_soon_threadsafe(sim.sim.release)
        wait_until(lambda: _command(engine, first).status == "done", what="done stored")

        # 2. the server is killed (-9) while the robot moves, and restarted
        second = enter()  # closes step 0, sends step 1's command
        wait_until(lambda: second in sim.sim.executions, what="second command moving")
        server.kill()
        wait_until(lambda: sim.outcome(second) == "done", what="motion finished in the outage")
        server.start()
        wait_until(lambda: _command(engine, second).status == "done", what="done after restart")
        third = enter()  # the session goes on: closes step 1
        wait_until(lambda: third in sim.sim.executions, what="third command moving")

    assert sim.sim.executions == [first, second, third]  # each command moved once
    for uid in (first, second):  # (re-delivered on reconnect unless the done came first)
        row = _command(engine, uid)
        assert row.status == "done" and row.finished_at is not None
    with Session(engine) as db:
        steps = db.scalars(select(Step.t).where(Step.session_id == sid)).all()
    assert sorted(steps) == [0, 1]
