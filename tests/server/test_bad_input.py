"""Bad input gets a clear 4xx and stores nothing."""

from __future__ import annotations

import numpy as np
import pytest

from tests.bots import Bot, run_session, submit
from tests.server.test_reliability import row_counts

API = "/api/v1"


def at(client, kind: str):
    record = run_session(client, "test_a", Bot(np.random.default_rng(5)), stop_at=kind)
    return record.token, record.final


def refused(client, token, page, payload, status=422):
    """Submit `payload`; assert `status` and that no table changed; return the JSON body."""
    before = row_counts(client.app)
    response = submit(client, token, page, payload)
    assert response.status_code == status, response.text
    assert row_counts(client.app) == before
    assert client.get(f"{API}/sessions/{token}").json() == page  # still on the same page
    return response.json()


def test_unknown_action_key(app_client):
    token, page = at(app_client, "action")
    body = refused(app_client, token, page, {"action": "PICK unicorn storage"})
    assert body["unknown"] == ["PICK unicorn storage"]
    assert set(body["allowed"]) == {a["key"] for a in page["context"]["human_actions"]}
    assert "legal" in body["detail"]


def labels_payload(page, drop_robot: int = 0, extra_human: str | None = None):
    ctx = page["context"]
    robot = {a["key"]: True for a in ctx["robot_unchosen"]}
    for key in list(robot)[:drop_robot]:
        del robot[key]
    human = {a["key"]: False for a in ctx["human_unchosen"]}
    if extra_human:
        human[extra_human] = True
    return {"feedback": "accept", "robot_labels": robot, "human_labels": human}


def test_missing_labels_are_listed(app_client):
    token, page = at(app_client, "feedback")
    if not page["context"]["robot_unchosen"]:
        pytest.skip("this state offers the robot a single action")
    body = refused(app_client, token, page, labels_payload(page, drop_robot=1))
    assert body["missing"] == [page["context"]["robot_unchosen"][0]["key"]]


def test_label_for_an_action_not_offered(app_client):
    token, page = at(app_client, "feedback")
    body = refused(app_client, token, page, labels_payload(page, extra_human="PUT moon sandwich"))
    assert body["unknown"] == ["PUT moon sandwich"]


@pytest.mark.parametrize("payload", [
    {"feedback": "maybe"},
    {"feedback": None},  # explicit feedback is required in Study A
    {"feedback": "accept", "robot_labels": "all good", "human_labels": {}},
    {"feedback": "accept", "surprise": 1},
])
def test_malformed_feedback(app_client, payload):
    token, page = at(app_client, "feedback")
    full = labels_payload(page)
    body = refused(app_client, token, page, {**full, **payload})
    assert body["detail"]


def test_non_boolean_label(app_client):
    token, page = at(app_client, "feedback")
    if not page["context"]["robot_unchosen"]:
        pytest.skip("this state offers the robot a single action")
    payload = labels_payload(page)
    first = page["context"]["robot_unchosen"][0]["key"]
    payload["robot_labels"][first] = "yes"
    body = refused(app_client, token, page, payload)
    assert body["invalid"] == [first]


@pytest.mark.parametrize("answers", [
    {"gender": "Robot", "age": 30, "robotics_familiarity": "3",
     "robot_interaction_frequency": "Daily"},
    {"gender": "Male", "age": 7, "robotics_familiarity": "3",
     "robot_interaction_frequency": "Daily"},
    {"gender": "Male", "age": "old", "robotics_familiarity": "3",
     "robot_interaction_frequency": "Daily"},
    {"gender": "Male"},
])
def test_bad_demographics(app_client, answers):
    token, page = at(app_client, "demographics")
    body = refused(app_client, token, page, answers)
    assert body["detail"]


def test_consent_must_be_true(app_client):
    token, page = at(app_client, "consent")
    refused(app_client, token, page, {"consent": False})
    refused(app_client, token, page, {"consent": "yes"})


def test_malformed_json_and_fields(app_client):
    token, page = at(app_client, "consent")
    before = row_counts(app_client.app)
    url = f"{API}/sessions/{token}/submit"
    for body in (b"{not json", b'{"position": "x", "kind": "consent"}', b"[]",
                 b'{"position": 1, "kind": "consent", "payload": [], "x": 1}'):
        response = app_client.post(url, content=body,
                                   headers={"content-type": "application/json"})
        assert response.status_code == 422, body
        assert response.json()["detail"]
    assert row_counts(app_client.app) == before


def test_oversized_body_is_413(app_client):
    token, page = at(app_client, "consent")
    before = row_counts(app_client.app)
    limit = app_client.app.state.settings.max_body_bytes
    response = submit(app_client, token, page, {"consent": True, "pad": "x" * (limit + 1)})
    assert response.status_code == 413
    assert str(limit) in response.json()["detail"]
    assert row_counts(app_client.app) == before


def test_unknown_session_and_study(app_client):
    before = row_counts(app_client.app)
    fake = "A" * 43
    assert app_client.get(f"{API}/sessions/{fake}").status_code == 404
    response = app_client.post(f"{API}/sessions/{fake}/submit",
                               json={"position": 0, "kind": "consent", "payload": {}})
    assert response.status_code == 404
    response = app_client.post(f"{API}/studies/nope/sessions", json={})
    assert response.status_code == 404
    assert row_counts(app_client.app) == before


def test_unknown_recruitment_key(app_client):
    before = row_counts(app_client.app)
    response = app_client.post(f"{API}/studies/test_a/sessions",
                               json={"recruitment": {"EMAIL": "a@b.c"}})
    assert response.status_code == 422
    assert response.json()["unknown"] == ["EMAIL"]
    assert row_counts(app_client.app) == before
