"""Start floods: per-address and per-study buckets; require_recruitment."""

from __future__ import annotations

import pytest

from app.study import limits
from app.study.flow import FlowError
from app.web.start_limits import Bucket, StartLimits

API = "/api/v1/studies/test_a/sessions"


def test_a_bucket_gives_its_burst_then_refills_at_its_rate():
    bucket = Bucket(capacity=3, rate=2.0, stamp=0.0)
    assert [bucket.take(0.0) for _ in range(4)] == [0, 0, 0, 0.5]
    assert bucket.take(0.5) == 0 and bucket.take(0.5) > 0


def test_a_refused_address_does_not_drain_the_study():
    limits_ = StartLimits(address_burst=2, address_per_minute=1, study_burst=3,
                          study_per_second=0.001)
    assert [limits_.check("s", "1.1.1.1") for _ in range(4)][:2] == [0, 0]
    assert limits_.check("s", "1.1.1.1") > 0  # the address is spent ...
    assert limits_.check("s", "2.2.2.2") == 0  # ... the study still had one start left
    assert limits_.check("s", "3.3.3.3") > 0  # now the study is spent too


def test_starts_are_limited_per_address_but_other_addresses_go_on(app_client):
    app = app_client.app
    app.state.settings = app.state.settings.model_copy(update={
        "start_burst_per_address": 3, "trusted_proxy_header": "X-Forwarded-For",
        "trusted_proxies": ["testclient"]})
    app.state.start_limits = None
    flood = [app_client.post(API, json={"recruitment": {}},
                             headers={"X-Forwarded-For": "198.51.100.7"}) for _ in range(4)]
    assert [r.status_code for r in flood] == [201, 201, 201, 429]
    assert int(flood[-1].headers["Retry-After"]) >= 1 and "try again" in flood[-1].text
    other = app_client.post(API, json={"recruitment": {}},
                            headers={"X-Forwarded-For": "198.51.100.8"})
    assert other.status_code == 201
    form = app_client.post("/start/test_a", data={"label": ""},
                           headers={"X-Forwarded-For": "198.51.100.7"})
    assert form.status_code == 429 and "Please wait" in form.text


def test_require_recruitment_refuses_a_start_without_a_pid(app_client):
    class Study:
        prolific = None
        require_recruitment = True

    with pytest.raises(FlowError) as refused:
        limits.check_start(Study(), {}, None)
    assert refused.value.status == 422 and refused.value.detail == {"missing": ["PROLIFIC_PID"]}
    limits.check_start(Study(), {"PROLIFIC_PID": "lab-7"}, None)
    studies = app_client.app.state.studies
    studies["test_a"] = studies["test_a"].model_copy(update={"require_recruitment": True})
    page = app_client.get("/start/test_a")
    assert page.status_code == 422 and "PROLIFIC_PID" in page.text


def test_the_sessions_table_is_paginated_so_a_flood_cannot_bloat_it(client):
    from app.study.starts import StartRequest, start_many
    from tests.admin.conftest import login

    with client.app.state.sessionmaker() as db:
        start_many(db, [StartRequest("test_a", {}) for _ in range(105)])
    assert login(client, "alice").status_code == 303
    first = client.get("/admin/studies/test_a").text
    assert "Sessions (105)" in first and first.count('<tr class="session') == 100
    assert "Showing 1–100 of 105" in first and "offset=100" in first
    rest = client.get("/admin/studies/test_a/sessions", params={"offset": 100}).text
    assert rest.count('<tr class="session') == 5 and "Newer" in rest and "Older" not in rest
    assert "offset=100" in rest  # the htmx refresh stays on this page
