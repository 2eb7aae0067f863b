"""LSL markers: with `[lab] lsl_markers = true` each step event reaches a real LSL inlet, in order,
with the session, the step and the server time."""

from __future__ import annotations

import json
import warnings

import pytest

from tests.bots import API
from tests.lab.conftest import LAB_STUDY, OPERATOR, PASSWORD, login, walk_to_step
from tests.lab.test_bridge import JSON, _answer, _hello

pylsl = pytest.importorskip("pylsl")


def test_each_step_event_is_an_lsl_marker(tmp_path, _migrated_templates):
    import shutil

    import numpy as np

    from app.admin.auth import create_user
    from app.lab import devices
    from app.main import create_app
    from tests.bots import Bot, start
    from tests.conftest import make_settings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from fastapi.testclient import TestClient

    shutil.copyfile(_migrated_templates["sqlite"], tmp_path / "lsl.sqlite")
    db_url = f"sqlite:///{tmp_path / 'lsl.sqlite'}"  # (markers do not depend on the backend)
    study = tmp_path / "lab_lsl.toml"
    study.write_text(LAB_STUDY.read_text().replace('id = "lab_b"', 'id = "lab_lsl"')
                     + "lsl_markers = true\n")
    with TestClient(create_app(make_settings(db_url, tmp_path, studies=[study]))) as client:
        with client.app.state.sessionmaker() as db:
            create_user(db, OPERATOR, PASSWORD, "admin")
            device = devices.issue(db, "lab_lsl", "test")
            db.commit()
        csrf = login(client)
        token, page = start(client, "lab_lsl")
        bot = Bot(np.random.default_rng(1), feedback_skip=0.0)
        page = walk_to_step(client, token, bot, page)
        sid = _sid(client, token)

        def post(what: str, **data):
            response = client.post(f"/admin/lab/{sid}/{what}", data={**data, "csrf_token": csrf},
                                   headers=JSON)
            assert response.status_code == 200, response.text
            return response.json()

        post("pause")  # the first marker opens the study's outlet
        (info,) = pylsl.resolve_byprop("source_id", "implied-lab_lsl", timeout=10)
        assert info.type() == "Markers" and info.channel_format() == pylsl.cf_string
        inlet = pylsl.StreamInlet(info)
        inlet.open_stream(timeout=10)
        post("resume", confirm="yes")
        with client.websocket_connect("/lab/ws") as ws:
            assert _hello(ws, device)["type"] == "welcome"
            key = client.get(f"{API}/sessions/{token}").json()["context"]["human_actions"][0]
            post("action", action=key["key"])
            command = ws.receive_json()
            _answer(ws, "done", command)
            post("press", button="accept", key="g")
        markers = []
        while len(markers) < 5:
            sample, stamp = inlet.pull_sample(timeout=10)
            assert sample is not None, f"only {markers}"
            markers.append(json.loads(sample[0]))
    assert [m["event"] for m in markers] == ["resume", "human_action", "command_sent", "done",
                                             "press"]
    assert all(m["session"] == sid and m["server_time"] for m in markers)
    assert markers[2]["id"] == command["id"] and markers[4]["attached"] == "open"


def _sid(client, token: str) -> int:
    from tests.lab.conftest import session_id

    with client.app.state.sessionmaker() as db:
        return session_id(db, token)
