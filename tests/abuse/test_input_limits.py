"""Input no database can store is a 422 naming the field; malformed links and TOML refused."""

from __future__ import annotations

import json

import numpy as np
import pytest

from app.study import limits
from app.study.config import ProlificSpec
from tests.admin.conftest import csrf_of, login
from tests.bots import Bot, run_session, submit

API = "/api/v1/studies/test_a/sessions"


def _post(client, url: str, body: dict):
    """POST `body` as ASCII JSON (a lone surrogate travels as its \\u escape, as a client
    that sends it does; httpx's own json= cannot encode one)."""
    return client.post(url, content=json.dumps(body), headers={"content-type":
                                                               "application/json"})


@pytest.mark.parametrize("label", ["\ud800", "a\x00b"])
def test_a_start_label_no_database_can_store_is_a_422_naming_it(client, label):
    response = _post(client, API, {"recruitment": {}, "label": label})
    assert response.status_code == 422
    assert "label" in response.json()["detail"].split(":")[0], response.text


def test_a_huge_integer_or_bad_text_in_a_field_is_a_422_naming_it(client):
    record = run_session(client, "test_a", Bot(np.random.default_rng(0)), stop_at="demographics")
    page = record.final
    answers = Bot(np.random.default_rng(0)).answer(page)
    for bad, named in (({**answers, "age": 10**400}, "age"),
                       ({**answers, "client_time": "\ud800"}, "client_time"),
                       ({**answers, "client_time": "x\x00"}, "client_time")):
        response = _post(client, f"/api/v1/sessions/{record.token}/submit", {
            "position": page["position"], "kind": page["kind"], "payload": bad})
        assert response.status_code == 422, response.text
        assert response.json()["detail"].startswith(f"{named}:"), response.text
    assert submit(client, record.token, page, answers).status_code == 200  # nothing was stored


def test_recruitment_ids_are_checked_per_study():
    class Study:
        prolific = None

    lab, prolific = Study(), Study()
    prolific.prolific = ProlificSpec()
    hexid = "5f0123456789abcdef012345"
    assert limits.recruitment_problem(lab, {"PROLIFIC_PID": "lab-7"}) is None
    assert limits.recruitment_problem(lab, {"PROLIFIC_PID": "a\r\nb"})[0] == "PROLIFIC_PID"
    assert limits.recruitment_problem(lab, {"PROLIFIC_PID": "<b>x</b>"})[0] == "PROLIFIC_PID"
    assert limits.recruitment_problem(prolific, {"PROLIFIC_PID": hexid, "SESSION_ID": hexid}
                                      ) is None
    assert limits.recruitment_problem(prolific, {"PROLIFIC_PID": hexid, "STUDY_ID": "s1"}
                                      )[0] == "STUDY_ID"
    prolific.prolific = ProlificSpec(id_pattern=r"^P\d{4}$")  # another panel's ids
    assert limits.recruitment_problem(prolific, {"PROLIFIC_PID": "P1234"}) is None


def test_the_start_form_refuses_a_malformed_link_with_a_clear_page(client):
    studies = client.app.state.studies
    studies["test_a"] = studies["test_a"].model_copy(update={"prolific": ProlificSpec()})
    page = client.get("/start/test_a", params={"PROLIFIC_PID": "not-an-id"})
    assert page.status_code == 422
    assert "link" in page.text and "PROLIFIC_PID" in page.text and "<form" not in page.text
    ok = client.get("/start/test_a", params={"PROLIFIC_PID": "5f0123456789abcdef012345"})
    assert ok.status_code == 200 and "<form" in ok.text


def test_a_deeply_nested_or_huge_toml_upload_is_a_422(client):
    assert login(client, "alice").status_code == 303
    token = csrf_of(client)
    for source, words in (("a = " + "[" * 5000 + "]" * 5000, "nested"),
                          ("a = [[[[[[[[[[[[1]]]]]]]]]]]]", "nested")):
        response = client.post("/admin/studies/upload", data={"csrf_token": token,
                                                              "source": source})
        assert response.status_code == 422 and words in response.text, response.text[:300]
    with pytest.raises(ValueError, match="KiB"):
        limits.parse_toml("# " + "x" * limits.TOML_MAX_BYTES)
