"""`implied ros-bridge`'s executor against a rosbridge-v2 JSON test server (no real ROS): a
command goes out on /implied/command once, ROS's done comes back and is stored, a button on
/implied/press is a press, the emergency stop calls /implied/stop."""

from __future__ import annotations

import asyncio
import json
import threading
from contextlib import closing

import httpx
import numpy as np
import pytest
from sqlalchemy import create_engine, select
from sqlalchemy.orm import Session

from app.db.lab_models import LabCommand, LabPress
from tests.bots import Bot, start
from tests.lab.conftest import LAB_STUDY_ID, OPERATOR, PASSWORD, walk_to_step
from tests.lab.test_faults import wait_until
from tests.system.adminlogin import operator_client

pytest.importorskip("roslibpy")
pytestmark = pytest.mark.slow


def test_ros_bridge_relays_commands_answers_buttons_and_stop(lab_live):
    from app.lab.rosbridge import RosExecutor, serve
    from tests.lab.rosbridge_server import RosbridgeServer

    ros = RosbridgeServer()
    loop = asyncio.new_event_loop()
    executor = RosExecutor(lab_live.url.replace("http", "ws") + "/lab/ws",
                           lab_live.device_token, ros_port=ros.port)
    thread = threading.Thread(target=loop.run_until_complete, args=(serve(executor),),
                              daemon=True)
    thread.start()
    engine = create_engine(lab_live.db_url)
    try:
        wait_until(executor.connected.is_set, what="ros-bridge connected to the server")
        wait_until(lambda: len(ros.subscribers) >= 3, what="ros-bridge subscribed")
        bot = Bot(np.random.default_rng(4), feedback_skip=0.0)
        with httpx.Client(base_url=lab_live.url, timeout=60) as participant, \
                closing(operator_client(lab_live.url, OPERATOR, PASSWORD)) as operator:
            token, page = start(participant, LAB_STUDY_ID)
            page = walk_to_step(participant, token, bot, page)
            with Session(engine) as db:
                from app.db.models import StudySession

                sid = db.scalar(select(StudySession.id).where(StudySession.token == token))
            key = page["context"]["human_actions"][0]["key"]
            uid = operator.post(f"/admin/lab/{sid}/action", data={"action": key}).json()[
                "command"]

            def stored() -> str | None:
                with Session(engine) as db:
                    return db.scalar(select(LabCommand.status).where(LabCommand.uid == uid))

            wait_until(lambda: stored() == "done", what="ROS's done stored")
            ros.publish_soon("/implied/press", {"session": sid, "button": "reject",
                                                "key": "red"})

            def press() -> LabPress | None:
                with Session(engine) as db:
                    return db.scalar(select(LabPress).where(LabPress.session_id == sid))

            row = wait_until(press, what="the ROS button press stored")
            assert (row.source, row.button, row.attached, row.t) == ("bridge", "reject",
                                                                      "open", 0)
            assert operator.post(f"/admin/lab/{sid}/stop").status_code == 200
            wait_until(lambda: any(o.get("op") == "call_service" for o in ros.ops),
                       what="stop service called")
    finally:
        ros.close()  # first: rosbridge closes its side, roslibpy's connection ends cleanly
        loop.call_soon_threadsafe(executor.stop)
        thread.join(15)
        loop.close()
        engine.dispose()
    published = [json.loads(o["msg"]["data"]) for o in ros.ops
                 if o.get("op") == "publish" and o["topic"] == "/implied/command"]
    assert [c["id"] for c in published] == [uid]  # once
    assert published[0]["action"] and published[0]["session"] == sid
    ops = {(o["op"], o.get("topic") or o.get("service")) for o in ros.ops}
    assert {("advertise", "/implied/command"), ("subscribe", "/implied/answer"),
            ("subscribe", "/implied/press"), ("subscribe", "/implied/human_action"),
            ("call_service", "/implied/stop")} <= ops
    assert executor.executions == [uid]
